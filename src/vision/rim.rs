//! Detecting the drum circle from the rim when the manifest does not give it.
//!
//! Edge points (Sobel gradient above half the 99.5th percentile of the gradient magnitude,
//! after a light blur) -> RANSAC over circles through three points, counting only points whose
//! gradient is radial (within 25 degrees) -> algebraic least-squares refinement on the inliers
//! -> choice of the innermost concentric edge that goes round at least 3/4 of the circle (the inner
//! edge of the rim, i.e. the shell's inner surface).

use image::GrayImage;
use imageproc::filter::gaussian_blur_f32;
use imageproc::gradients::{horizontal_sobel, vertical_sobel};
use nalgebra::{DMatrix, DVector};

use super::DrumCircle;
use super::error::PhotoProblem;
use super::synthetic::SplitMix64;

/// Rim detection settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RimOptions {
    /// Smallest drum radius considered, as a fraction of the image's smaller side.
    pub min_radius_frac: f64,
    /// RANSAC hypotheses drawn.
    pub iterations: usize,
    /// Seed of the RANSAC sampler (detection is deterministic for a given seed).
    pub seed: u64,
}

impl Default for RimOptions {
    fn default() -> Self {
        RimOptions {
            min_radius_frac: 0.2,
            iterations: 3000,
            seed: 0x5eed,
        }
    }
}

#[derive(Debug, Clone, Copy)]
struct EdgePoint {
    x: f64,
    y: f64,
    /// Unit gradient.
    gx: f64,
    gy: f64,
}

const COS_RADIAL: f64 = 0.906; // cos 25 deg
const SECTORS: usize = 72;

fn edge_points(grey: &GrayImage) -> Vec<EdgePoint> {
    let smooth = gaussian_blur_f32(grey, 1.0);
    let (hx, hy) = (horizontal_sobel(&smooth), vertical_sobel(&smooth));
    let mags: Vec<f64> = hx
        .pixels()
        .zip(hy.pixels())
        .map(|(a, b)| f64::from(a[0]).hypot(f64::from(b[0])))
        .collect();
    let mut sorted: Vec<f64> = mags.iter().copied().step_by(7).collect();
    sorted.sort_by(f64::total_cmp);
    let p995 = sorted
        .get(sorted.len() * 995 / 1000)
        .copied()
        .unwrap_or(0.0);
    let level = (0.5 * p995).max(16.0);
    let w = grey.width() as usize;
    let mut pts: Vec<EdgePoint> = mags
        .iter()
        .enumerate()
        .filter(|&(_, &m)| m >= level)
        .map(|(i, &m)| EdgePoint {
            x: (i % w) as f64,
            y: (i / w) as f64,
            gx: f64::from(hx.as_raw()[i]) / m,
            gy: f64::from(hy.as_raw()[i]) / m,
        })
        .collect();
    let cap = 40_000;
    if pts.len() > cap {
        let step = pts.len().div_ceil(cap);
        pts = pts.into_iter().step_by(step).collect();
    }
    pts
}

fn radial(p: &EdgePoint, cx: f64, cy: f64) -> bool {
    let (dx, dy) = (p.x - cx, p.y - cy);
    let d = dx.hypot(dy);
    d > 0.0 && (p.gx * dx + p.gy * dy).abs() >= COS_RADIAL * d
}

fn circumcircle(a: &EdgePoint, b: &EdgePoint, c: &EdgePoint) -> Option<(f64, f64, f64)> {
    let d = 2.0 * (a.x * (b.y - c.y) + b.x * (c.y - a.y) + c.x * (a.y - b.y));
    if d.abs() < 1e-9 {
        return None;
    }
    let (a2, b2, c2) = (
        a.x * a.x + a.y * a.y,
        b.x * b.x + b.y * b.y,
        c.x * c.x + c.y * c.y,
    );
    let ux = (a2 * (b.y - c.y) + b2 * (c.y - a.y) + c2 * (a.y - b.y)) / d;
    let uy = (a2 * (c.x - b.x) + b2 * (a.x - c.x) + c2 * (b.x - a.x)) / d;
    Some((ux, uy, (a.x - ux).hypot(a.y - uy)))
}

/// Algebraic (Kasa) least-squares circle `x^2 + y^2 + D x + E y + F = 0` through `pts`.
fn fit_circle(pts: &[&EdgePoint]) -> Option<(f64, f64, f64)> {
    if pts.len() < 3 {
        return None;
    }
    let a = DMatrix::from_fn(pts.len(), 3, |i, j| match j {
        0 => pts[i].x,
        1 => pts[i].y,
        _ => 1.0,
    });
    let b = DVector::from_iterator(pts.len(), pts.iter().map(|p| -(p.x * p.x + p.y * p.y)));
    let s = a.svd(true, true).solve(&b, 1e-12).ok()?;
    let (cx, cy) = (-s[0] / 2.0, -s[1] / 2.0);
    let r2 = cx * cx + cy * cy - s[2];
    (r2 > 0.0).then(|| (cx, cy, r2.sqrt()))
}

/// Detect the drum's inner circle (centre and radius, pixels) from the rim.
///
/// Fails with [`PhotoProblem::RimNotFound`] when no circle of at least
/// `min_radius_frac * min(width, height)` fitting inside the image is supported by edge points
/// around at least 3/4 of its circumference.
pub fn detect_drum_circle(grey: &GrayImage, opts: &RimOptions) -> Result<DrumCircle, PhotoProblem> {
    let (w, h) = (f64::from(grey.width()), f64::from(grey.height()));
    let pts = edge_points(grey);
    if pts.len() < 30 {
        return Err(PhotoProblem::RimNotFound(format!(
            "only {} edge points",
            pts.len()
        )));
    }
    let r_min = opts.min_radius_frac * w.min(h);
    let fits = |cx: f64, cy: f64, r: f64| {
        r >= r_min && cx - r >= -2.0 && cy - r >= -2.0 && cx + r <= w + 1.0 && cy + r <= h + 1.0
    };
    let score_set: Vec<&EdgePoint> = pts.iter().step_by(pts.len().div_ceil(6000)).collect();
    let mut rng = SplitMix64::new(opts.seed);
    let mut best: Option<((f64, f64, f64), usize)> = None;
    for _ in 0..opts.iterations {
        let (a, b, c) = (
            &pts[rng.below(pts.len())],
            &pts[rng.below(pts.len())],
            &pts[rng.below(pts.len())],
        );
        let Some((cx, cy, r)) = circumcircle(a, b, c) else {
            continue;
        };
        if !fits(cx, cy, r) || ![a, b, c].iter().all(|p| radial(p, cx, cy)) {
            continue;
        }
        let tol = 2.0 + 0.005 * r;
        let score = score_set
            .iter()
            .filter(|p| ((p.x - cx).hypot(p.y - cy) - r).abs() < tol && radial(p, cx, cy))
            .count();
        if best.is_none_or(|(_, s)| score > s) {
            best = Some(((cx, cy, r), score));
        }
    }
    let Some(((mut cx, mut cy, mut r), _)) = best else {
        return Err(PhotoProblem::RimNotFound(
            "no circle hypothesis fits in the image".into(),
        ));
    };
    // Refine on all inliers with shrinking tolerance.
    for tol in [4.0 + 0.01 * r, 2.0 + 0.004 * r, 1.5 + 0.002 * r] {
        let inl: Vec<&EdgePoint> = pts
            .iter()
            .filter(|p| ((p.x - cx).hypot(p.y - cy) - r).abs() < tol && radial(p, cx, cy))
            .collect();
        if let Some(c) = fit_circle(&inl) {
            (cx, cy, r) = c;
        }
    }
    // Concentric edges near r (rim outer and inner edge): keep the innermost well-covered one.
    let (lo, hi) = (0.85 * r, 1.1 * r);
    let nbins = (hi - lo).ceil() as usize + 1;
    let mut cover = vec![[false; SECTORS]; nbins];
    for p in pts.iter().filter(|p| radial(p, cx, cy)) {
        let d = (p.x - cx).hypot(p.y - cy);
        if d >= lo && d < hi {
            let sector = (((p.y - cy).atan2(p.x - cx) + std::f64::consts::PI)
                / std::f64::consts::TAU
                * SECTORS as f64) as usize
                % SECTORS;
            cover[(d - lo) as usize][sector] = true;
        }
    }
    // Coverage of a 3-px band around each bin.
    let coverage = |i: usize| {
        (0..SECTORS)
            .filter(|&s| (i.saturating_sub(1)..(i + 2).min(nbins)).any(|j| cover[j][s]))
            .count()
    };
    let Some(inner) = (0..nbins).find(|&i| coverage(i) * 4 >= 3 * SECTORS) else {
        return Err(PhotoProblem::RimNotFound(format!(
            "the best circle (centre {cx:.0},{cy:.0}, radius {r:.0} px) has edges round less than \
             three quarters of it"
        )));
    };
    let r_inner = lo + inner as f64 + 0.5;
    let band: Vec<&EdgePoint> = pts
        .iter()
        .filter(|p| ((p.x - cx).hypot(p.y - cy) - r_inner).abs() < 2.0 && radial(p, cx, cy))
        .collect();
    if let Some((x, y, rr)) = fit_circle(&band).filter(|c| (c.2 - r_inner).abs() < 3.0) {
        (cx, cy, r) = (x, y, rr);
    } else {
        r = r_inner;
    }
    Ok(DrumCircle { cx, cy, radius: r })
}
