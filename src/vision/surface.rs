//! The shape of the free surface beside its fitted line: a cubic y(x) through the boundary
//! points (its tangent angle at the drum centre and the steepest tangent along the surface),
//! and over a set of photos the interface fluctuation. Reported, not used by the calibration.

use nalgebra::{DMatrix, DVector};
use serde::Serialize;

use super::{DrumCircle, RotationSense};

/// Fewest boundary points for a cubic fit (four coefficients, and enough columns that the
/// cubic describes the surface rather than its noise).
pub const MIN_CUBIC_POINTS: usize = 20;

/// A cubic fit `y = c0 + c1 t + c2 t^2 + c3 t^3` of the boundary, t = (x - cx) / R (image
/// pixels, y down), and the tangent angles it gives.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SurfaceShape {
    /// Coefficients c0..c3, pixels (t is dimensionless).
    pub coefficients: [f64; 4],
    /// Tangent angle of the cubic at the drum centre x = cx, degrees (repose convention).
    pub central_tangent_deg: f64,
    /// Largest tangent angle of the cubic over the columns the points span, degrees.
    pub max_tangent_deg: f64,
    /// RMS vertical distance of the points from the cubic, pixels.
    pub residual_px: f64,
}

/// Least-squares cubic through `points` (image pixels) about the centre of `circle`; `None`
/// below [`MIN_CUBIC_POINTS`] points or when the columns span too little for a cubic.
pub fn fit_cubic(
    points: &[(f64, f64)],
    circle: &DrumCircle,
    sense: RotationSense,
) -> Option<SurfaceShape> {
    if points.len() < MIN_CUBIC_POINTS || circle.radius <= 0.0 {
        return None;
    }
    let r = circle.radius;
    let ts: Vec<f64> = points.iter().map(|p| (p.0 - circle.cx) / r).collect();
    let (t_lo, t_hi) = ts
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &t| {
            (a.min(t), b.max(t))
        });
    // Fewer than 8 distinct pixel columns cannot pin four coefficients.
    if (t_hi - t_lo) * r < 8.0 {
        return None;
    }
    let a = DMatrix::from_fn(points.len(), 4, |i, j| ts[i].powi(j as i32));
    let b = DVector::from_iterator(points.len(), points.iter().map(|p| p.1));
    let c = a.svd(true, true).solve(&b, 1e-12).ok()?;
    if !c.iter().all(|v| v.is_finite()) {
        return None;
    }
    let coefficients = [c[0], c[1], c[2], c[3]];
    let cubic = |t: f64| c[0] + t * (c[1] + t * (c[2] + t * c[3]));
    let residual_px = (points
        .iter()
        .zip(&ts)
        .map(|(p, &t)| (p.1 - cubic(t)).powi(2))
        .sum::<f64>()
        / points.len() as f64)
        .sqrt();
    let angle = |t: f64| {
        let slope = (c[1] + 2.0 * c[2] * t + 3.0 * c[3] * t * t) / r;
        (sense.mirror_sign() * slope).atan().to_degrees()
    };
    // The tangent angle is monotonic in the slope, a quadratic in t: its extremes lie at the
    // ends of the span or at the vertex.
    let mut candidates = vec![t_lo, t_hi];
    if c[3] != 0.0 {
        let vertex = -c[2] / (3.0 * c[3]);
        if (t_lo..=t_hi).contains(&vertex) {
            candidates.push(vertex);
        }
    }
    Some(SurfaceShape {
        coefficients,
        central_tangent_deg: angle(0.0),
        max_tangent_deg: candidates
            .into_iter()
            .map(angle)
            .fold(f64::NEG_INFINITY, f64::max),
        residual_px,
    })
}

/// Width of the columns the fluctuation compares, as a fraction of the drum radius.
pub const FLUCTUATION_BIN: f64 = 0.01;

/// The interface fluctuation of a set of photos, in units of the drum radius: in columns
/// [`FLUCTUATION_BIN`] R wide about each photo's drum centre, the mean boundary height
/// `(y - cy) / R` of each photo; per column the sample standard deviation over the photos;
/// averaged over the columns that every photo covers. `None` for fewer than two photos or
/// when no column is common to all.
pub fn interface_fluctuation(profiles: &[(DrumCircle, &[(f64, f64)])]) -> Option<f64> {
    if profiles.len() < 2 {
        return None;
    }
    // Per photo, the mean height in each bin (keyed by the bin index).
    let binned: Vec<std::collections::BTreeMap<i64, f64>> = profiles
        .iter()
        .map(|(c, pts)| {
            let mut sums: std::collections::BTreeMap<i64, (f64, u32)> = Default::default();
            for &(x, y) in *pts {
                let k = ((x - c.cx) / c.radius / FLUCTUATION_BIN).round() as i64;
                let e = sums.entry(k).or_default();
                e.0 += (y - c.cy) / c.radius;
                e.1 += 1;
            }
            sums.into_iter()
                .map(|(k, (s, n))| (k, s / f64::from(n)))
                .collect()
        })
        .collect();
    let n = profiles.len() as f64;
    let stds: Vec<f64> = binned[0]
        .keys()
        .filter_map(|k| {
            let hs: Vec<f64> = binned
                .iter()
                .map(|b| b.get(k).copied())
                .collect::<Option<_>>()?;
            let mean = hs.iter().sum::<f64>() / n;
            Some((hs.iter().map(|h| (h - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt())
        })
        .collect();
    (!stds.is_empty()).then(|| stds.iter().sum::<f64>() / stds.len() as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    const C: DrumCircle = DrumCircle {
        cx: 300.0,
        cy: 250.0,
        radius: 200.0,
    };

    fn cubic_points(c: [f64; 4]) -> Vec<(f64, f64)> {
        (-150..=150)
            .map(|i| {
                let t = f64::from(i) / 200.0;
                (
                    C.cx + f64::from(i),
                    c[0] + c[1] * t + c[2] * t * t + c[3] * t * t * t,
                )
            })
            .collect()
    }

    #[test]
    fn an_exact_cubic_gives_its_central_and_steepest_tangents() {
        // y = 260 + 120 t + 30 t^2 - 90 t^3: slope (120 + 60 t - 270 t^2) / 200, steepest at
        // its vertex t = 60 / 540 (inside the span of +-0.75).
        let c = [260.0, 120.0, 30.0, -90.0];
        let s = fit_cubic(&cubic_points(c), &C, RotationSense::Clockwise).unwrap();
        for (got, want) in s.coefficients.iter().zip(c) {
            assert!((got - want).abs() < 1e-6, "{:?}", s.coefficients);
        }
        assert!(s.residual_px < 1e-6);
        let deg = |slope: f64| slope.atan().to_degrees();
        assert!((s.central_tangent_deg - deg(120.0 / 200.0)).abs() < 1e-6);
        let tv = 60.0 / 540.0;
        let steepest = deg((120.0 + 60.0 * tv - 270.0 * tv * tv) / 200.0);
        assert!((s.max_tangent_deg - steepest).abs() < 1e-6, "{s:?}");
        assert!(s.max_tangent_deg > s.central_tangent_deg);
        // Mirrored sense: the angles change sign, the steepest is then the left end t = -0.75.
        let m = fit_cubic(&cubic_points(c), &C, RotationSense::Counterclockwise).unwrap();
        assert!((m.central_tangent_deg + s.central_tangent_deg).abs() < 1e-6);
        let end = deg(-(120.0 - 60.0 * 0.75 - 270.0 * 0.5625) / 200.0);
        assert!((m.max_tangent_deg - end).abs() < 1e-6, "{m:?}");
    }

    #[test]
    fn too_few_or_too_narrow_points_give_no_cubic() {
        let pts = cubic_points([0.0, 1.0, 0.0, 0.0]);
        assert!(fit_cubic(&pts[..10], &C, RotationSense::Clockwise).is_none());
        let column: Vec<_> = (0..40).map(|i| (C.cx + f64::from(i % 4), 1.0)).collect();
        assert!(fit_cubic(&column, &C, RotationSense::Clockwise).is_none());
    }

    #[test]
    fn fluctuation_is_the_mean_per_column_std_in_units_of_r() {
        // Three photos of the same surface shifted by -4, 0 and +4 px (std 4 px = 0.02 R), the
        // third drum seen 10 px to the right (columns are taken about each drum's centre).
        let base = cubic_points([260.0, 120.0, 0.0, -60.0]);
        let shifted = |dy: f64, dx: f64| -> Vec<(f64, f64)> {
            base.iter().map(|&(x, y)| (x + dx, y + dy)).collect()
        };
        let (a, b, c) = (shifted(-4.0, 0.0), shifted(0.0, 0.0), shifted(4.0, 10.0));
        let moved = DrumCircle {
            cx: C.cx + 10.0,
            ..C
        };
        let f = interface_fluctuation(&[(C, &a), (C, &b), (moved, &c)]).unwrap();
        assert!((f - 0.02).abs() < 1e-9, "{f}");
        assert_eq!(interface_fluctuation(&[(C, &a)]), None);
        assert_eq!(interface_fluctuation(&[(C, &a), (C, &[])]), None);
        let same = interface_fluctuation(&[(C, &a), (C, &a)]).unwrap();
        assert!(same.abs() < 1e-12);
    }
}
