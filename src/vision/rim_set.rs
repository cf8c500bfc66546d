//! One drum circle for a photo set: a fixed camera sees the drum at the same place in every
//! photo, so the rim is detected once, on the set's first photos, and only checked on the others.
//!
//! 1. [`SetCircle::detect`]: the rim detected ([`detect_drum_circle`]) on up to
//!    [`SET_SAMPLE`] photos; where they agree (centre and radius within a pixel plus 0.5 % of
//!    the radius), their median circle is the set's.
//! 2. [`SetCircle::matches`]: a cheap check of each photo: the share of 360 directions in
//!    which the grey profile across the circle has a radial edge at the circle
//!    ([`rim_support`]) is at least [`MIN_SUPPORT_RATIO`] of its lowest share on the sample
//!    photos. A photo that fails it (the camera or drum moved) has its rim detected afresh.

use image::GrayImage;
use rayon::prelude::*;

use super::DrumCircle;
use super::rim::{RimOptions, detect_drum_circle};

/// Photos of a set that the rim is detected on.
pub const SET_SAMPLE: usize = 3;

/// A photo matches the set's circle when its rim support is at least this share of the
/// support on the sample photos (a shift of 3 px halves it on a sharp rim).
pub const MIN_SUPPORT_RATIO: f64 = 0.8;

/// Fewest directions with an edge at the circle for a set circle (the bed may cover half of
/// the rim, the frame a quarter).
const MIN_SUPPORT: f64 = 0.25;

/// Directions sampled round the circle.
const DIRECTIONS: usize = 360;
/// Radial samples either side of the circle, pixels.
const REACH: i32 = 6;
/// Samples along the tangent averaged into one radial sample (noise).
const TANGENTIAL: i32 = 5;

/// The drum circle of a photo set and its rim support on the sample photos.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SetCircle {
    /// The set's circle: the median of the sample photos' detected circles.
    pub circle: DrumCircle,
    /// The lowest [`rim_support`] of the circle on the sample photos.
    pub support: f64,
    /// The sample photos' detected circles that agreed.
    pub agreeing: usize,
}

impl SetCircle {
    /// The set's circle from the rims detected on `sample` (the set's first photos, at most
    /// [`SET_SAMPLE`] are used); `None` when fewer than two of them (one, for a single photo)
    /// have a detected rim, when those disagree, or when the rim is too faint to check.
    pub fn detect(sample: &[GrayImage], opts: &RimOptions) -> Option<SetCircle> {
        let sample = &sample[..sample.len().min(SET_SAMPLE)];
        let found: Vec<DrumCircle> = sample
            .par_iter()
            .filter_map(|g| detect_drum_circle(g, opts).ok())
            .collect();
        if found.is_empty() || found.len() < sample.len().min(2) {
            return None;
        }
        let median = |f: fn(&DrumCircle) -> f64| {
            let mut v: Vec<f64> = found.iter().map(f).collect();
            v.sort_by(f64::total_cmp);
            v[v.len() / 2]
        };
        let circle = DrumCircle {
            cx: median(|c| c.cx),
            cy: median(|c| c.cy),
            radius: median(|c| c.radius),
        };
        let tol = 1.0 + 0.005 * circle.radius;
        let agree = found.iter().all(|c| {
            (c.cx - circle.cx).hypot(c.cy - circle.cy) <= tol
                && (c.radius - circle.radius).abs() <= tol
        });
        if !agree {
            return None;
        }
        let support = sample
            .iter()
            .map(|g| rim_support(g, &circle))
            .fold(f64::INFINITY, f64::min);
        (support >= MIN_SUPPORT).then_some(SetCircle {
            circle,
            support,
            agreeing: found.len(),
        })
    }

    /// Whether `grey` shows the rim on the set's circle (module docs, step 2).
    pub fn matches(&self, grey: &GrayImage) -> bool {
        rim_support(grey, &self.circle) >= MIN_SUPPORT_RATIO * self.support
    }

    /// The set's circle for the photo `grey` if it fits the photo and the photo shows the rim
    /// on it; `None`: detect this photo's rim afresh.
    pub fn circle_for(&self, grey: &GrayImage) -> Option<DrumCircle> {
        let (w, h) = grey.dimensions();
        (self.circle.measurable_in(w, h) && self.matches(grey)).then_some(self.circle)
    }
}

/// Bilinear grey level at (x, y), or `None` outside the image.
fn sample(grey: &GrayImage, x: f64, y: f64) -> Option<f64> {
    let (w, h) = (f64::from(grey.width()), f64::from(grey.height()));
    if !(x >= 0.0 && y >= 0.0 && x <= w - 1.0 && y <= h - 1.0) {
        return None;
    }
    let (x0, y0) = (x.floor() as u32, y.floor() as u32);
    let (x1, y1) = (
        (x0 + 1).min(grey.width() - 1),
        (y0 + 1).min(grey.height() - 1),
    );
    let (fx, fy) = (x - f64::from(x0), y - f64::from(y0));
    let v = |x, y| f64::from(grey.get_pixel(x, y)[0]);
    Some(
        (v(x0, y0) * (1.0 - fx) + v(x1, y0) * fx) * (1.0 - fy)
            + (v(x0, y1) * (1.0 - fx) + v(x1, y1) * fx) * fy,
    )
}

/// The share of the directions round `circle` (of those whose profile lies in the image) in
/// which the grey profile across the circle has an edge at the circle: its radial derivative
/// has a local maximum of magnitude within 1 px of the radius, at least 2 grey levels per pixel
/// and at least twice the median magnitude over the profile (`REACH` px either side).
pub fn rim_support(grey: &GrayImage, circle: &DrumCircle) -> f64 {
    let n = (2 * REACH + 1) as usize;
    let (mut seen, mut edges) = (0usize, 0usize);
    let mut profile = vec![0.0; n];
    'dirs: for k in 0..DIRECTIONS {
        let theta = k as f64 / DIRECTIONS as f64 * std::f64::consts::TAU;
        let (ux, uy) = (theta.cos(), theta.sin());
        for (i, t) in (-REACH..=REACH).enumerate() {
            let r = circle.radius + f64::from(t);
            let mut sum = 0.0;
            for s in -(TANGENTIAL / 2)..=TANGENTIAL / 2 {
                let (x, y) = (
                    circle.cx + r * ux - f64::from(s) * uy,
                    circle.cy + r * uy + f64::from(s) * ux,
                );
                let Some(v) = sample(grey, x, y) else {
                    continue 'dirs;
                };
                sum += v;
            }
            profile[i] = sum / f64::from(TANGENTIAL);
        }
        seen += 1;
        let d: Vec<f64> = (1..n - 1)
            .map(|i| (profile[i + 1] - profile[i - 1]).abs() / 2.0)
            .collect();
        let mut sorted = d.clone();
        sorted.sort_by(f64::total_cmp);
        let level = (2.0 * sorted[sorted.len() / 2]).max(2.0);
        // d[j] is the derivative at offset j + 1 - REACH: offsets -1, 0, 1 are j = REACH - 2..=REACH.
        let centre = (REACH - 1) as usize;
        let edge = (centre - 1..=centre + 1).any(|j| {
            d[j] >= level
                && d[j] >= d.get(j.wrapping_sub(1)).copied().unwrap_or(0.0)
                && d[j] >= d.get(j + 1).copied().unwrap_or(0.0)
        });
        edges += usize::from(edge);
    }
    if seen == 0 {
        0.0
    } else {
        edges as f64 / seen as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::Luma;

    /// A dark disc of `radius` at (cx, cy) on a light background.
    fn disc(w: u32, h: u32, c: DrumCircle) -> GrayImage {
        GrayImage::from_fn(w, h, |x, y| {
            let d = (f64::from(x) - c.cx).hypot(f64::from(y) - c.cy);
            Luma([if d < c.radius { 40 } else { 180 }])
        })
    }

    #[test]
    fn support_is_high_on_the_circle_and_low_a_few_pixels_off() {
        let c = DrumCircle {
            cx: 150.0,
            cy: 140.0,
            radius: 100.0,
        };
        let img = disc(300, 280, c);
        assert!(rim_support(&img, &c) > 0.95, "{}", rim_support(&img, &c));
        let moved = DrumCircle { cx: 154.0, ..c };
        let off = rim_support(&img, &moved);
        assert!(off < 0.8 * 0.95, "{off}");
        let bigger = DrumCircle { radius: 104.0, ..c };
        assert!(rim_support(&img, &bigger) < 0.1);
        // Uniform image: no edge anywhere.
        let flat = GrayImage::from_pixel(300, 280, Luma([90]));
        assert_eq!(rim_support(&flat, &c), 0.0);
    }
}
