//! Synthetic bed photos: discs below a straight or S-shaped free surface.

use image::RgbImage;

use super::{Canvas, Draws, DrumScene, Effects, SeedableRng, SplitMix64, hex_lattice};
use crate::vision::fit::{ImageLine, fit_line};
use crate::vision::{DrumCircle, RotationSense};

/// The free surface to draw.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BedSurface {
    /// Inclination of the surface's mean line, degrees, positive rising towards the side the
    /// drum carries the bed up (module convention).
    pub angle_deg: f64,
    /// Area of the drum cross-section below the mean line, fraction 0..1.
    pub fill_fraction: f64,
    /// Amplitude of the S-shape, pixels: the surface is the mean line plus
    /// `s_amplitude_px * sin(pi (x - cx) / R)` (0 = straight).
    pub s_amplitude_px: f64,
    /// Particles drawn in the empty part of the drum (airborne).
    pub airborne: usize,
}

impl Default for BedSurface {
    fn default() -> Self {
        BedSurface {
            angle_deg: 30.0,
            fill_fraction: 0.3,
            s_amplitude_px: 0.0,
            airborne: 0,
        }
    }
}

/// The drawn surface, to compare measurements with.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurfaceTruth {
    /// The drum circle, pixels.
    pub circle: DrumCircle,
    /// The mean line (image coordinates).
    pub line: ImageLine,
    /// S-shape amplitude, pixels.
    pub s_amplitude_px: f64,
    /// Rotation sense (for the sign of angles).
    pub sense: RotationSense,
}

impl SurfaceTruth {
    /// y of the true surface at image x, pixels.
    pub fn y_at(&self, x: f64) -> f64 {
        self.line.y_at(x)
            + self.s_amplitude_px
                * (std::f64::consts::PI * (x - self.circle.cx) / self.circle.radius).sin()
    }

    /// Repose angle (degrees) of the least-squares line of the true surface over the points
    /// of the surface closer than `(1 - wall_margin) R` to the centre: the truth for a
    /// measurement with the same wall margin over the whole chord.
    pub fn ls_angle_deg(&self, wall_margin: f64) -> f64 {
        let r_keep = self.circle.radius * (1.0 - wall_margin);
        let pts: Vec<(f64, f64)> = (0..=(8.0 * self.circle.radius) as usize)
            .map(|i| self.circle.cx - self.circle.radius + 0.25 * i as f64)
            .map(|x| (x, self.y_at(x)))
            .filter(|&(x, y)| (x - self.circle.cx).hypot(y - self.circle.cy) < r_keep)
            .collect();
        fit_line(&pts, 2).map_or(f64::NAN, |l| l.repose_angle_deg(self.sense))
    }
}

/// Signed distance below the centre (pixels, positive down) of a chord that leaves the
/// fraction `fill` of the circle's area below it.
pub fn fill_offset(radius: f64, fill: f64) -> f64 {
    let area = |d: f64| {
        radius * radius * (d / radius).clamp(-1.0, 1.0).acos()
            - d * (radius * radius - d * d).max(0.0).sqrt()
    };
    let target = fill.clamp(0.0, 1.0) * std::f64::consts::PI * radius * radius;
    let (mut lo, mut hi) = (-radius, radius);
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        if area(mid) > target {
            lo = mid
        } else {
            hi = mid
        }
    }
    0.5 * (lo + hi)
}

/// The mean surface line for a scene and surface.
pub(super) fn mean_line(scene: &DrumScene, surface: &BedSurface) -> ImageLine {
    let c = scene.circle;
    let alpha = surface.angle_deg.to_radians();
    let slope = scene.sense.mirror_sign() * alpha.tan();
    let d = fill_offset(c.radius, surface.fill_fraction);
    // The line at perpendicular distance d below the centre: y = cy + d / cos(alpha) + slope (x - cx).
    ImageLine {
        slope,
        intercept: c.cy + d / alpha.cos() - slope * c.cx,
    }
}

/// Draw discs of the bed below `truth`'s surface and `airborne` discs above it.
pub(super) fn draw_bed(
    canvas: &mut Canvas,
    scene: &DrumScene,
    truth: &SurfaceTruth,
    airborne: usize,
    rng: &mut SplitMix64,
) {
    let c = scene.circle;
    let level = scene.levels().particle;
    let d = scene.particle_diameter_px;
    let r = d / 2.0;
    for (x, y) in hex_lattice(c.cx, c.cy, c.radius, 1.04 * d, rng) {
        if (x - c.cx).hypot(y - c.cy) <= c.radius - r && y > truth.y_at(x) {
            canvas.disc(x, y, r, level, rng.range(0.88, 1.06) as f32);
        }
    }
    let mut placed = 0;
    let mut tries = 0;
    while placed < airborne && tries < 10_000 {
        tries += 1;
        let (x, y) = (
            rng.range(c.cx - c.radius, c.cx + c.radius),
            rng.range(c.cy - c.radius, c.cy + c.radius),
        );
        if (x - c.cx).hypot(y - c.cy) < c.radius - 3.0 * d && y < truth.y_at(x) - 3.0 * d {
            canvas.disc(x, y, r, level, 1.0);
            placed += 1;
        }
    }
}

/// A photo of a drum with a bed below `surface`, and the truth.
pub fn bed_photo(
    scene: &DrumScene,
    surface: &BedSurface,
    effects: &Effects,
    seed: u64,
) -> (RgbImage, SurfaceTruth) {
    let mut rng = SplitMix64::seed_from_u64(seed);
    let truth = SurfaceTruth {
        circle: scene.circle,
        line: mean_line(scene, surface),
        s_amplitude_px: surface.s_amplitude_px,
        sense: scene.sense,
    };
    let mut canvas = Canvas::drum(scene);
    draw_bed(&mut canvas, scene, &truth, surface.airborne, &mut rng);
    (canvas.finish(scene, effects, &mut rng), truth)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fill_offset_matches_half_and_small_fills() {
        assert!(fill_offset(100.0, 0.5).abs() < 1e-6);
        // A 10 % fill leaves the chord about 0.69 R below the centre.
        let d = fill_offset(100.0, 0.1);
        let area = 100f64.powi(2) * (d / 100.0).acos() - d * (100f64.powi(2) - d * d).sqrt();
        assert!(
            (area / (std::f64::consts::PI * 1e4) - 0.1).abs() < 1e-9,
            "{d}"
        );
        assert!(d > 62.0 && d < 75.0, "{d}");
        assert!(fill_offset(100.0, 0.9) + d < 1e-6);
    }

    #[test]
    fn straight_truth_angle_is_the_drawn_angle_for_both_senses() {
        for sense in [RotationSense::Clockwise, RotationSense::Counterclockwise] {
            let scene = DrumScene {
                sense,
                ..DrumScene::centred(300, 300)
            };
            let surface = BedSurface {
                angle_deg: 35.0,
                ..Default::default()
            };
            let truth = SurfaceTruth {
                circle: scene.circle,
                line: mean_line(&scene, &surface),
                s_amplitude_px: 0.0,
                sense,
            };
            assert!((truth.ls_angle_deg(0.08) - 35.0).abs() < 1e-6);
        }
    }
}
