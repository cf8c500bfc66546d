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
    /// The S of a cascading bed, pixels: `s_cubic_px * t^3` (t = (x - cx) / R) taken off the
    /// surface's rise, so that a positive value flattens both ends while the tangent at the
    /// drum centre stays the mean line's `angle_deg` (0 = straight).
    pub s_cubic_px: f64,
    /// The whole surface moved down by this many pixels (up when negative): a photo's
    /// jitter about the mean surface of a fluctuating interface.
    pub shift_px: f64,
    /// Particles drawn in the empty part of the drum (airborne).
    pub airborne: usize,
}

impl Default for BedSurface {
    fn default() -> Self {
        BedSurface {
            angle_deg: 30.0,
            fill_fraction: 0.3,
            s_amplitude_px: 0.0,
            s_cubic_px: 0.0,
            shift_px: 0.0,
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
    /// Cubic S, pixels (see [`BedSurface::s_cubic_px`]).
    pub s_cubic_px: f64,
    /// Rotation sense (for the sign of angles).
    pub sense: RotationSense,
}

impl SurfaceTruth {
    /// The truth of a scene's surface (its shift already in the mean line).
    pub(super) fn of(scene: &DrumScene, surface: &BedSurface) -> Self {
        let mut line = mean_line(scene, surface);
        line.intercept += surface.shift_px;
        SurfaceTruth {
            circle: scene.circle,
            line,
            s_amplitude_px: surface.s_amplitude_px,
            s_cubic_px: surface.s_cubic_px,
            sense: scene.sense,
        }
    }

    /// y of the true surface at image x, pixels.
    pub fn y_at(&self, x: f64) -> f64 {
        let t = (x - self.circle.cx) / self.circle.radius;
        self.line.y_at(x) + self.s_amplitude_px * (std::f64::consts::PI * t).sin()
            - self.sense.mirror_sign() * self.s_cubic_px * t.powi(3)
    }

    /// Repose angle (degrees) of the tangent of the true surface at the drum centre.
    pub fn central_tangent_deg(&self) -> f64 {
        // d/dx of s sin(pi t) at t = 0 is s pi / R; the cubic's slope vanishes there.
        let slope =
            self.line.slope + self.s_amplitude_px * std::f64::consts::PI / self.circle.radius;
        ImageLine {
            slope,
            intercept: 0.0,
        }
        .repose_angle_deg(self.sense)
    }

    /// Repose angle (degrees) of the least-squares line of the true surface over the points
    /// of the surface closer than `(1 - wall_margin) R` to the centre: the truth for a
    /// measurement with the same wall margin over the whole chord.
    pub fn ls_angle_deg(&self, wall_margin: f64) -> f64 {
        self.window_angle_deg(wall_margin, 1.0)
    }

    /// As [`Self::ls_angle_deg`] over the columns within `half_width` R of the drum centre:
    /// the truth for a central-window measurement.
    pub fn window_angle_deg(&self, wall_margin: f64, half_width: f64) -> f64 {
        let (c, r) = (self.circle, self.circle.radius);
        let r_keep = r * (1.0 - wall_margin);
        let pts: Vec<(f64, f64)> = (0..=(8.0 * r) as usize)
            .map(|i| c.cx - r + 0.25 * i as f64)
            .filter(|x| (x - c.cx).abs() <= half_width * r)
            .map(|x| (x, self.y_at(x)))
            .filter(|&(x, y)| (x - c.cx).hypot(y - c.cy) < r_keep)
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
    let truth = SurfaceTruth::of(scene, surface);
    let mut canvas = Canvas::drum(scene);
    draw_bed(&mut canvas, scene, &truth, surface.airborne, &mut rng);
    (canvas.finish(scene, effects, &mut rng), truth)
}

/// How the interface of an averaged photo ramps from the empty drum to the bed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum InterfaceRamp {
    /// A step blurred by a Gaussian of this standard deviation, pixels (an erf ramp).
    Gaussian(f64),
    /// A step blurred by a box this wide, pixels (a linear ramp).
    Box(f64),
}

impl InterfaceRamp {
    /// Fraction of the bed level at `dy` pixels below the surface: 1/2 on the surface.
    fn weight(self, dy: f64) -> f64 {
        match self {
            InterfaceRamp::Gaussian(sigma) => 0.5 * (1.0 + erf(dy / (sigma * 2f64.sqrt()))),
            InterfaceRamp::Box(width) => (0.5 + dy / width).clamp(0.0, 1.0),
        }
    }
}

/// Error function, Abramowitz and Stegun 7.1.26 (absolute error below 1.5e-7).
fn erf(x: f64) -> f64 {
    let t = 1.0 / (1.0 + 0.327_591_1 * x.abs());
    let poly = t
        * (0.254_829_592
            + t * (-0.284_496_736
                + t * (1.421_413_741 + t * (-1.453_152_027 + t * 1.061_405_429))));
    (1.0 - poly * (-x * x).exp()).copysign(x)
}

/// An averaged photo (the mean of many frames, as drum testers export): the bed a uniform
/// plateau at the mean grey of a packed bed (four fifths particle, one fifth gaps), the empty
/// drum its own level, and across the true surface a grey ramp in the vertical whose
/// mid-level lies on the surface. `surface.airborne` is ignored; the effects apply as in
/// [`bed_photo`].
pub fn averaged_bed_photo(
    scene: &DrumScene,
    surface: &BedSurface,
    ramp: InterfaceRamp,
    effects: &Effects,
    seed: u64,
) -> (RgbImage, SurfaceTruth) {
    let mut rng = SplitMix64::seed_from_u64(seed);
    let truth = SurfaceTruth::of(scene, surface);
    let mut canvas = Canvas::drum(scene);
    let l = scene.levels();
    let bed = f64::from(0.8 * l.particle + 0.2 * l.interior);
    let empty = f64::from(l.interior);
    let c = scene.circle;
    for y in 0..canvas.h {
        for x in 0..canvas.w {
            let (fx, fy) = (f64::from(x), f64::from(y));
            if (fx - c.cx).hypot(fy - c.cy) < c.radius {
                let w = ramp.weight(fy - truth.y_at(fx));
                canvas.v[(y * canvas.w + x) as usize] = (empty + w * (bed - empty)) as f32;
            }
        }
    }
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
    fn erf_and_ramps_are_half_way_on_the_surface() {
        assert!(erf(0.0).abs() < 1e-9 && (erf(1.0) - 0.842_700_79).abs() < 2e-7);
        assert!((erf(-2.0) + 0.995_322_27).abs() < 2e-7);
        for ramp in [InterfaceRamp::Gaussian(10.0), InterfaceRamp::Box(30.0)] {
            assert!((ramp.weight(0.0) - 0.5).abs() < 1e-7);
            assert!(ramp.weight(-60.0) < 1e-6 && ramp.weight(60.0) > 1.0 - 1e-6);
        }
    }

    #[test]
    fn cubic_s_keeps_the_central_tangent_and_flattens_the_whole_chord() {
        for sense in [RotationSense::Clockwise, RotationSense::Counterclockwise] {
            let scene = DrumScene {
                sense,
                ..DrumScene::centred(600, 600)
            };
            let surface = BedSurface {
                angle_deg: 40.0,
                fill_fraction: 0.4,
                s_cubic_px: 100.0,
                shift_px: 7.0,
                ..Default::default()
            };
            let truth = SurfaceTruth::of(&scene, &surface);
            assert!((truth.central_tangent_deg() - 40.0).abs() < 1e-9);
            let whole = truth.ls_angle_deg(0.08);
            let central = truth.window_angle_deg(0.08, 0.2);
            assert!(
                whole < 37.0 && (central - 40.0).abs() < 0.5,
                "{whole} {central}"
            );
            let straight = SurfaceTruth::of(
                &scene,
                &BedSurface {
                    s_cubic_px: 0.0,
                    ..surface
                },
            );
            let cx = scene.circle.cx;
            assert!((straight.y_at(cx) - mean_line(&scene, &surface).y_at(cx) - 7.0).abs() < 1e-9);
        }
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
            let truth = SurfaceTruth::of(&scene, &surface);
            assert!((truth.ls_angle_deg(0.08) - 35.0).abs() < 1e-6);
            assert!((truth.central_tangent_deg() - 35.0).abs() < 1e-9);
        }
    }
}
