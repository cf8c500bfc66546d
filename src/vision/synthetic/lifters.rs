//! Synthetic frames of a drum with L-lifters whose pockets empty at a known tip angle.

use image::RgbImage;

use super::bed::{SurfaceTruth, draw_bed};
use super::{BedSurface, Canvas, Draws, DrumScene, Effects, SeedableRng, SplitMix64};
use crate::vision::LifterGeometry;

/// Lifters and their (known) discharge behaviour.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LifterScene {
    /// Lifter dimensions; the pixel scale is `scene.circle.radius / geometry.drum_radius_m`.
    pub geometry: LifterGeometry,
    /// Mounting angle of lifter 1 at t = 0, degrees.
    pub phase_deg: f64,
    /// Drum speed, rpm (positive in the scene's rotation sense).
    pub speed_rpm: f64,
    /// Tip angle (degrees) at which the last particle leaves a pocket.
    pub discharge_tip_deg: f64,
    /// Tip-angle span (degrees) over which the pocket empties, linearly in particle count.
    pub emptying_span_deg: f64,
    /// The bed in the drum bottom.
    pub bed: BedSurface,
}

/// Fraction of a pocket's particles still held at tip angle `tip_deg` (any turn): 1 from
/// -90 deg (6 o'clock, inside the bed) up to `discharge - span`, then falling linearly to 0 at
/// `discharge`, and 0 until the lifter is back at 6 o'clock.
pub fn pocket_fill_fraction(tip_deg: f64, discharge_deg: f64, span_deg: f64) -> f64 {
    let phi = (tip_deg + 90.0).rem_euclid(360.0) - 90.0;
    if phi >= discharge_deg {
        0.0
    } else if phi <= discharge_deg - span_deg {
        1.0
    } else {
        (discharge_deg - phi) / span_deg
    }
}

/// A frame at time `t_s`: drum, bed, lifter plates, and each pocket holding the particles
/// that [`pocket_fill_fraction`] says (those nearest the corner of the L stay longest).
pub fn lifter_frame(
    scene: &DrumScene,
    lifters: &LifterScene,
    t_s: f64,
    effects: &Effects,
    seed: u64,
) -> RgbImage {
    let mut rng = SplitMix64::seed_from_u64(seed);
    let c = scene.circle;
    let truth = SurfaceTruth {
        s_amplitude_px: 0.0,
        s_cubic_px: 0.0,
        ..SurfaceTruth::of(scene, &lifters.bed)
    };
    let mut canvas = Canvas::drum(scene);
    draw_bed(&mut canvas, scene, &truth, lifters.bed.airborne, &mut rng);
    let g = &lifters.geometry;
    let levels = scene.levels();
    let d = scene.particle_diameter_px;
    let placed: Vec<_> = (0..g.count)
        .map(|k| {
            g.place(
                &c,
                scene.sense,
                g.mounting_angle_deg(k, t_s, lifters.phase_deg, lifters.speed_rpm),
            )
        })
        .collect();
    for l in &placed {
        let tip_deg = l.mounting_rad.to_degrees() + g.tip_offset_deg();
        let fill = pocket_fill_fraction(
            tip_deg,
            lifters.discharge_tip_deg,
            lifters.emptying_span_deg,
        );
        // Square packing against both legs, inside the shell.
        let mut slots = Vec::new();
        let first = 0.5 * l.thickness + 0.5 * d;
        let (mut i, mut u) = (0, first);
        while u <= l.tip_len - 0.25 * d {
            let mut v = l.v_tip + first;
            while (v * v + u * u).sqrt() <= c.radius - 0.5 * d {
                let x = c.cx + v * l.e_r.0 + u * l.e_t.0;
                let y = c.cy + v * l.e_r.1 + u * l.e_t.1;
                slots.push(((u - first).hypot(v - l.v_tip - first), x, y));
                v += d;
            }
            i += 1;
            u = first + f64::from(i) * d;
        }
        slots.sort_by(|a, b| a.0.total_cmp(&b.0));
        let keep = (fill * slots.len() as f64).ceil() as usize;
        for &(_, x, y) in slots.iter().take(keep) {
            canvas.disc(x, y, 0.5 * d, levels.particle, rng.range(0.9, 1.05) as f32);
        }
    }
    for l in &placed {
        let t = l.thickness.max(1.0);
        canvas.segment(l.mount, l.corner, t, levels.plate);
        canvas.segment(l.corner, l.tip, t, levels.plate);
    }
    canvas.finish(scene, effects, &mut rng)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fill_fraction_is_full_then_linear_then_empty() {
        assert_eq!(pocket_fill_fraction(-80.0, 130.0, 30.0), 1.0);
        assert_eq!(pocket_fill_fraction(100.0, 130.0, 30.0), 1.0);
        assert!((pocket_fill_fraction(115.0, 130.0, 30.0) - 0.5).abs() < 1e-12);
        assert_eq!(pocket_fill_fraction(130.0, 130.0, 30.0), 0.0);
        assert_eq!(pocket_fill_fraction(260.0, 130.0, 30.0), 0.0);
        assert_eq!(pocket_fill_fraction(360.0 + 20.0, 130.0, 30.0), 1.0);
    }
}
