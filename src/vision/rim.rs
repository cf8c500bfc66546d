//! Detecting the drum circle from the rim when the manifest does not give it.
//!
//! 1. Edge points: Sobel gradient, after a light blur, of at least a quarter of the 99.5th
//!    percentile of its magnitude (the bed's particle edges are often the strongest in the
//!    photo, and a faint rim lies well below them).
//! 2. RANSAC over circles through three points whose gradients are radial (within 25 degrees),
//!    scored by the sectors of the circle (of 72) that hold inliers, then by the inliers (a rim
//!    goes round, the bed's edges cover an arc at most); algebraic least squares on the
//!    inliers.
//! 3. The polar profile: the mean radial gradient in 1-px rings from 0.85 to 1.1 of that radius,
//!    per sector; an edge of a sector is a local maximum of its profile above three times the
//!    profile's lower quartile. Averaging along the arc finds a rim whose single pixels are too
//!    faint for step 1.
//! 4. The centre from the rim's outer edge, the outermost edge of every sector (the bed never
//!    hides it): a circle fitted to the edges' sub-pixel radii without outliers, twice more to
//!    the edge nearest it.
//! 5. The radius of the shell's inner surface: the innermost ring, within 8 % inside the most
//!    complete one, that holds an edge round at least half the circle (the bed may lie over the
//!    rest of it), as the median of the sectors' edge radii. Some ring must go round at least
//!    3/4 of the circle, or no rim was found.
//!
//! A drum filling the frame: the circle may reach outside the image by up to
//! [`super::MAX_OVERFLOW_FRAC`] of its radius; "round the circle" then counts only the sectors
//! that lie in the image. A drawn outline ring (a few px of red or grey over the rim) has two
//! complete edges; step 5 takes the inner one, the drum's inner circle.

use image::{GrayImage, ImageBuffer, Luma};
use imageproc::filter::gaussian_blur_f32;
use imageproc::gradients::{horizontal_sobel, vertical_sobel};
use nalgebra::{DMatrix, DVector};

use super::error::PhotoProblem;
use super::synthetic::{Draws, SplitMix64};
use super::{DrumCircle, MAX_OVERFLOW_FRAC};
use rand_xoshiro::rand_core::SeedableRng;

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

/// The image's Sobel gradients after a light blur (x, y).
struct Gradients {
    hx: ImageBuffer<Luma<i16>, Vec<i16>>,
    hy: ImageBuffer<Luma<i16>, Vec<i16>>,
}

fn gradients(grey: &GrayImage) -> Gradients {
    let smooth = gaussian_blur_f32(grey, 1.0);
    Gradients {
        hx: horizontal_sobel(&smooth),
        hy: vertical_sobel(&smooth),
    }
}

/// The edge points that circle hypotheses are drawn from.
fn edge_points(g: &Gradients) -> Vec<EdgePoint> {
    let (hx, hy) = (&g.hx, &g.hy);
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
    // Hypotheses come from edges down to a quarter of the strongest (the bed's, often), which
    // keeps a faint rim.
    let level = (0.25 * p995).max(16.0);
    let w = hx.width() as usize;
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

/// An edge in a sector's profile is a local maximum at least this many times the profile's
/// lower quartile (the sector's background: the front plate outside the rim, as the bed may
/// fill the inner part of the annulus)...
const EDGE_OVER_BACKGROUND: f64 = 3.0;
/// ... and at least this mean radial gradient (Sobel units: 4 per grey level of a sharp step).
const EDGE_FLOOR: f64 = 16.0;

/// The mean magnitude of the radial gradient in 1-px rings `lo..hi` round a centre, per ring
/// and per sector of `SECTORS`.
struct PolarProfile {
    centre: (f64, f64),
    lo: f64,
    /// Per ring: per sector, the mean (None where the ring's sector lies outside the image).
    mean: Vec<[Option<f64>; SECTORS]>,
}

impl PolarProfile {
    fn new(g: &Gradients, centre: (f64, f64), lo: f64, hi: f64) -> PolarProfile {
        let (cx, cy) = centre;
        let lo = lo.max(1.0);
        let nbins = (hi - lo).ceil().max(1.0) as usize;
        let mut sum = vec![[(0.0f64, 0u32); SECTORS]; nbins];
        let (w, h) = (g.hx.width(), g.hx.height());
        let x0 = (cx - hi).floor().max(0.0) as u32;
        let x1 = ((cx + hi).ceil().max(0.0) as u32).min(w);
        let y0 = (cy - hi).floor().max(0.0) as u32;
        let y1 = ((cy + hi).ceil().max(0.0) as u32).min(h);
        for y in y0..y1 {
            for x in x0..x1 {
                let (dx, dy) = (f64::from(x) - cx, f64::from(y) - cy);
                let d = dx.hypot(dy);
                if d < lo || d >= lo + nbins as f64 {
                    continue;
                }
                let (gx, gy) = (
                    f64::from(g.hx.get_pixel(x, y)[0]),
                    f64::from(g.hy.get_pixel(x, y)[0]),
                );
                let cell = &mut sum[(d - lo) as usize][sector_of(dx, dy)];
                cell.0 += (gx * dx + gy * dy).abs() / d;
                cell.1 += 1;
            }
        }
        let mean = sum
            .iter()
            .map(|ring| ring.map(|(s, n)| (n > 0).then(|| s / f64::from(n))))
            .collect();
        PolarProfile { centre, lo, mean }
    }

    /// The radius of ring `i`'s middle, pixels.
    fn radius_of(&self, i: usize) -> f64 {
        self.lo + i as f64 + 0.5
    }

    /// The profile of sector `s` along the rings (0 where it lies outside the image).
    fn sector(&self, s: usize) -> Vec<f64> {
        self.mean
            .iter()
            .map(|ring| ring[s].unwrap_or(0.0))
            .collect()
    }

    /// Whether each ring of each sector holds an edge: a local maximum of the sector's profile
    /// above its background.
    fn edges(&self) -> Vec<[bool; SECTORS]> {
        let n = self.mean.len();
        let mut edge = vec![[false; SECTORS]; n];
        for s in 0..SECTORS {
            let v = self.sector(s);
            let mut known: Vec<f64> = self.mean.iter().filter_map(|ring| ring[s]).collect();
            if known.is_empty() {
                continue;
            }
            known.sort_by(f64::total_cmp);
            let level = (EDGE_OVER_BACKGROUND * known[known.len() / 4]).max(EDGE_FLOOR);
            for i in 0..n {
                let left = if i > 0 { v[i - 1] } else { 0.0 };
                let right = v.get(i + 1).copied().unwrap_or(0.0);
                edge[i][s] = v[i] >= level && v[i] >= left && v[i] >= right;
            }
        }
        edge
    }

    /// The sub-pixel radius (parabola through the ring and its neighbours) of every edge of
    /// sector `s`, inside out.
    fn edge_radii(&self, s: usize, edges: &[[bool; SECTORS]]) -> Vec<f64> {
        let v = self.sector(s);
        let n = v.len();
        (1..n.saturating_sub(1))
            .filter(|&i| edges[i][s])
            .map(|i| {
                let (a, b, c) = (v[i - 1], v[i], v[i + 1]);
                let curv = a - 2.0 * b + c;
                let shift = if curv < 0.0 {
                    0.5 * (a - c) / curv
                } else {
                    0.0
                };
                self.radius_of(i) + shift.clamp(-0.5, 0.5)
            })
            .collect()
    }

    /// Per sector, the edge radius that `pick` chooses among the sector's edges (inside out).
    fn picked_radii(&self, pick: impl Fn(&[f64]) -> Option<f64>) -> Vec<(usize, f64)> {
        let edges = self.edges();
        (0..SECTORS)
            .filter_map(|s| pick(&self.edge_radii(s, &edges)).map(|r| (s, r)))
            .collect()
    }

    /// [`PolarProfile::picked_radii`] as image points (at the sectors' middles).
    fn edge_points(&self, pick: impl Fn(&[f64]) -> Option<f64>) -> Vec<(f64, f64)> {
        let (cx, cy) = self.centre;
        self.picked_radii(pick)
            .into_iter()
            .map(|(s, r)| {
                let theta = (s as f64 + 0.5) / SECTORS as f64 * std::f64::consts::TAU
                    - std::f64::consts::PI;
                (cx + r * theta.cos(), cy + r * theta.sin())
            })
            .collect()
    }
}

/// How far inside the rim's most complete edge its inner edge may lie, as a fraction of the
/// radius (the rim's width: 2 % in the synthetic photos; in the rendered frames 4 px, 2 % of
/// the demo photos' 188 px).
const RIM_BAND: f64 = 0.08;

/// The profile of rings `lo..hi` round `centre`, per ring the sectors that hold an edge in a
/// 3-px band round it, and per ring the sectors that lie in the image.
fn ring_coverage(
    g: &Gradients,
    centre: (f64, f64),
    (lo, hi): (f64, f64),
) -> (PolarProfile, Vec<usize>, Vec<usize>) {
    let profile = PolarProfile::new(g, centre, lo, hi);
    let edge = profile.edges();
    let n = edge.len();
    let cover = (0..n)
        .map(|i| {
            (0..SECTORS)
                .filter(|&s| (i.saturating_sub(1)..(i + 2).min(n)).any(|j| edge[j][s]))
                .count()
        })
        .collect();
    let visible = profile
        .mean
        .iter()
        .map(|ring| ring.iter().filter(|m| m.is_some()).count().max(1))
        .collect();
    (profile, cover, visible)
}

/// The centre of the rim's outer edge near `start`: in every sector the outermost edge of the
/// annulus `lo..hi` (the rim's outer edge, which the bed never hides), a circle fitted to them
/// without outliers, then twice more to the edge nearest that circle in every sector. The
/// outermost edge is the same edge in every sector even when `start` is a few pixels off,
/// which would make the nearest edge the inner one in some sectors and the outer in others.
fn outer_edge_centre(g: &Gradients, start: (f64, f64), (lo, hi): (f64, f64)) -> Option<(f64, f64)> {
    let profile = PolarProfile::new(g, start, lo, hi);
    let points = profile.edge_points(|found| found.last().copied());
    let mut c = fit_circle_xy(&points).and_then(|f| refit_without_outliers(&points, f))?;
    for _ in 0..2 {
        let profile = PolarProfile::new(g, (c.0, c.1), lo, hi);
        let r = c.2;
        let points = profile.edge_points(|found| nearest(found, r, 1.5));
        match fit_circle_xy(&points).and_then(|f| refit_without_outliers(&points, f)) {
            Some(f) => c = f,
            None => break,
        }
    }
    Some((c.0, c.1))
}

/// The radius among `found` nearest `r`, if within `reach`.
fn nearest(found: &[f64], r: f64, reach: f64) -> Option<f64> {
    found
        .iter()
        .copied()
        .filter(|rr| (rr - r).abs() <= reach)
        .min_by(|a, b| (a - r).abs().total_cmp(&(b - r).abs()))
}

/// The circle fitted again to the points within a pixel (or three median deviations) of the
/// `first` fit (where the bed lies over the rim, its edge lies inside the circle); None with
/// points in fewer than half the sectors.
fn refit_without_outliers(
    points: &[(f64, f64)],
    first: (f64, f64, f64),
) -> Option<(f64, f64, f64)> {
    let (cx, cy, r) = first;
    let off = |p: &(f64, f64)| ((p.0 - cx).hypot(p.1 - cy) - r).abs();
    let mut dev: Vec<f64> = points.iter().map(off).collect();
    dev.sort_by(f64::total_cmp);
    let keep = (3.0 * dev.get(dev.len() / 2)?).max(1.0);
    let kept: Vec<(f64, f64)> = points.iter().filter(|p| off(p) <= keep).copied().collect();
    if kept.len() * 2 < SECTORS {
        return None;
    }
    fit_circle_xy(&kept)
}

/// The sector of `SECTORS` that the direction (dx, dy) from the centre falls in.
fn sector_of(dx: f64, dy: f64) -> usize {
    ((dy.atan2(dx) + std::f64::consts::PI) / std::f64::consts::TAU * SECTORS as f64) as usize
        % SECTORS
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

/// Algebraic (Kasa) least-squares circle through edge points.
fn fit_circle(pts: &[&EdgePoint]) -> Option<(f64, f64, f64)> {
    fit_circle_xy(&pts.iter().map(|p| (p.x, p.y)).collect::<Vec<_>>())
}

/// Algebraic (Kasa) least-squares circle `x^2 + y^2 + D x + E y + F = 0` through `pts`.
fn fit_circle_xy(pts: &[(f64, f64)]) -> Option<(f64, f64, f64)> {
    if pts.len() < 3 {
        return None;
    }
    let a = DMatrix::from_fn(pts.len(), 3, |i, j| match j {
        0 => pts[i].0,
        1 => pts[i].1,
        _ => 1.0,
    });
    let b = DVector::from_iterator(pts.len(), pts.iter().map(|p| -(p.0 * p.0 + p.1 * p.1)));
    let s = a.svd(true, true).solve(&b, 1e-12).ok()?;
    let (cx, cy) = (-s[0] / 2.0, -s[1] / 2.0);
    let r2 = cx * cx + cy * cy - s[2];
    (r2 > 0.0).then(|| (cx, cy, r2.sqrt()))
}

/// Detect the drum's inner circle (centre and radius, pixels) from the rim.
///
/// Fails with [`PhotoProblem::RimNotFound`] when no circle of at least
/// `min_radius_frac * min(width, height)` fitting inside the image has an edge round at least
/// 3/4 of its circumference (module documentation: the steps).
pub fn detect_drum_circle(grey: &GrayImage, opts: &RimOptions) -> Result<DrumCircle, PhotoProblem> {
    let (w, h) = (f64::from(grey.width()), f64::from(grey.height()));
    let grads = &gradients(grey);
    let pts = edge_points(grads);
    if pts.len() < 30 {
        return Err(PhotoProblem::RimNotFound(format!(
            "only {} edge points",
            pts.len()
        )));
    }
    let r_min = opts.min_radius_frac * w.min(h);
    // Circles reaching out of the frame by up to the clipping allowance (and a pixel).
    let fits = |cx: f64, cy: f64, r: f64| {
        let out = 1.0 + MAX_OVERFLOW_FRAC * r;
        r >= r_min
            && cx - r >= -out
            && cy - r >= -out
            && cx + r <= w - 1.0 + out
            && cy + r <= h - 1.0 + out
    };
    let score_set: Vec<&EdgePoint> = pts.iter().step_by(pts.len().div_ceil(6000)).collect();
    let mut rng = SplitMix64::seed_from_u64(opts.seed);
    // The best hypothesis (centre x, y, radius) and its score.
    type Scored = ((f64, f64, f64), (usize, usize));
    let mut best: Option<Scored> = None;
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
        // Score: the sectors that hold inliers (a rim goes round; the edges of the bed and its
        // particles cover an arc at most), then the inliers.
        let tol = 2.0 + 0.005 * r;
        let mut sectors = [false; SECTORS];
        let mut inliers = 0;
        for p in &score_set {
            if ((p.x - cx).hypot(p.y - cy) - r).abs() < tol && radial(p, cx, cy) {
                sectors[sector_of(p.x - cx, p.y - cy)] = true;
                inliers += 1;
            }
        }
        let score = (sectors.iter().filter(|&&s| s).count(), inliers);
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
    // The centre from the rim's outer edge (the hypothesis' centre can be a pixel or two off,
    // which smears the rings into each other), then the rings round it.
    let (lo, hi) = (0.85 * r, 1.1 * r);
    if let Some(c) = outer_edge_centre(grads, (cx, cy), (lo, hi)) {
        (cx, cy) = c;
    }
    // The rings from the unblurred gradient: a drawn outline ring of 2 px keeps its two edges
    // apart (the blur merges them into one at the stronger, often the outer, edge); averaging
    // along the arc keeps the noise down.
    let sharp = &Gradients {
        hx: horizontal_sobel(grey),
        hy: vertical_sobel(grey),
    };
    let (profile, cover, visible) = ring_coverage(sharp, (cx, cy), (lo, hi));
    // Coverage as a share of the sectors in the image (a drum filling the frame).
    let share = |i: usize| cover[i] as f64 / visible[i] as f64;
    if !(0..cover.len()).any(|i| share(i) >= 0.75) {
        return Err(PhotoProblem::RimNotFound(format!(
            "the best circle (centre {cx:.0},{cy:.0}, radius {r:.0} px) has edges round less than \
             three quarters of it"
        )));
    }
    // The shell's inner surface: the innermost ring within `RIM_BAND` of the most complete one
    // that is itself a ring (a peak of coverage) round at least half the circle (the bed may
    // hide the rest); its radius is the median over the sectors, as the bed's edge lies inside
    // it where the bed covers the rim.
    // (Of equally complete rings, the innermost: `max_by_key` keeps the last of the reversed.)
    let most = (0..cover.len())
        .rev()
        .max_by(|&i, &j| share(i).total_cmp(&share(j)))
        .unwrap_or(0);
    let band = profile.radius_of(most) * (1.0 - RIM_BAND);
    let peak = |i: usize| {
        share(i) >= 0.5
            && (i == 0 || share(i) >= share(i - 1))
            && (i + 1 >= cover.len() || share(i) >= share(i + 1))
    };
    let inner = (0..=most).find(|&i| profile.radius_of(i) >= band && peak(i));
    let r_ring = profile.radius_of(inner.unwrap_or(most));
    let mut radii: Vec<f64> = profile
        .picked_radii(|found| nearest(found, r_ring, 2.0))
        .into_iter()
        .map(|e| e.1)
        .collect();
    radii.sort_by(f64::total_cmp);
    r = if radii.len() * 4 >= SECTORS {
        radii[radii.len() / 2]
    } else {
        r_ring
    };
    let found = DrumCircle { cx, cy, radius: r };
    if !found.measurable_in(grey.width(), grey.height()) {
        return Err(PhotoProblem::DrumOutsideImage {
            circle: found,
            width: grey.width(),
            height: grey.height(),
            given: false,
        });
    }
    Ok(found)
}
