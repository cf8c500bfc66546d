//! Stage 5: least-squares line through the free-surface points, and the repose angle.

use nalgebra::{DMatrix, DVector};

use super::error::PhotoProblem;
use super::{DrumCircle, RotationSense};

/// Which boundary points the line is fitted to.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case", tag = "window", content = "fraction")]
pub enum FitWindow {
    /// Every boundary point inside the wall margin (the whole chord minus the margins): the
    /// study's method and the default.
    WholeChord,
    /// Only the columns with |x - cx| <= W R about the drum centre (W the half-width as a
    /// fraction of the drum radius R, 0 < W <= 1; e.g. 0.2: the central D/5 that drum testers
    /// fit, ASTM D8648), still inside the wall margin.
    Central(f64),
}

impl FitWindow {
    /// The half-width W of a central window, `None` for the whole chord (as reported).
    pub fn half_width(self) -> Option<f64> {
        match self {
            FitWindow::WholeChord => None,
            FitWindow::Central(w) => Some(w),
        }
    }

    /// The window of an optional half-width: `None` is the whole chord.
    pub fn from_half_width(w: Option<f64>) -> FitWindow {
        w.map_or(FitWindow::WholeChord, FitWindow::Central)
    }

    /// True for a usable half-width: finite, 0 < W <= 1 (always true for the whole chord).
    pub fn is_valid(self) -> bool {
        self.half_width().is_none_or(|w| w > 0.0 && w <= 1.0)
    }
}

/// A line `y = intercept + slope * x` in image pixels (y down).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct ImageLine {
    /// dy/dx in image coordinates (y down).
    pub slope: f64,
    /// y at x = 0, pixels.
    pub intercept: f64,
}

impl ImageLine {
    /// y of the line at `x`, pixels.
    pub fn y_at(&self, x: f64) -> f64 {
        self.intercept + self.slope * x
    }

    /// Inclination in degrees, positive when the line rises towards the side the drum carries
    /// the bed up (the left for clockwise rotation).
    pub fn repose_angle_deg(&self, sense: RotationSense) -> f64 {
        (sense.mirror_sign() * self.slope).atan().to_degrees()
    }

    /// End points of the chord this line cuts from `circle`, or `None` if it misses it.
    pub fn chord(&self, circle: &DrumCircle) -> Option<((f64, f64), (f64, f64))> {
        // Points p0 + s d on the line, d unit; solve |p - c| = R.
        let norm = (1.0 + self.slope * self.slope).sqrt();
        let d = (1.0 / norm, self.slope / norm);
        let p0 = (0.0, self.intercept);
        let (ox, oy) = (p0.0 - circle.cx, p0.1 - circle.cy);
        let b = ox * d.0 + oy * d.1;
        let c = ox * ox + oy * oy - circle.radius * circle.radius;
        let disc = b * b - c;
        if disc <= 0.0 {
            return None;
        }
        let (s1, s2) = (-b - disc.sqrt(), -b + disc.sqrt());
        Some((
            (p0.0 + s1 * d.0, p0.1 + s1 * d.1),
            (p0.0 + s2 * d.0, p0.1 + s2 * d.1),
        ))
    }
}

/// Result of the line fit.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SurfaceFit {
    /// The fitted line.
    pub line: ImageLine,
    /// The points the final fit used, image pixels.
    pub used: Vec<(f64, f64)>,
    /// Root mean square perpendicular distance of the used points from the line, pixels.
    pub residual_px: f64,
}

/// Ordinary least squares `y = a + b x` (y is the scanned coordinate, so its errors dominate),
/// solved with an SVD. Needs at least `min_points` points spanning more than one column.
pub fn fit_line(points: &[(f64, f64)], min_points: usize) -> Result<ImageLine, PhotoProblem> {
    let needed = min_points.max(2);
    if points.len() < needed {
        return Err(PhotoProblem::NoSurface {
            points: points.len(),
            needed,
        });
    }
    // Centre x for conditioning.
    let xm = points.iter().map(|p| p.0).sum::<f64>() / points.len() as f64;
    let a = DMatrix::from_fn(
        points.len(),
        2,
        |i, j| if j == 0 { 1.0 } else { points[i].0 - xm },
    );
    let b = DVector::from_iterator(points.len(), points.iter().map(|p| p.1));
    let sol = a
        .svd(true, true)
        .solve(&b, 1e-9)
        .map_err(|_| PhotoProblem::NoSurface {
            points: points.len(),
            needed,
        })?;
    if !sol.iter().all(|v| v.is_finite()) || points.iter().all(|p| (p.0 - points[0].0).abs() < 0.5)
    {
        return Err(PhotoProblem::NoSurface {
            points: points.len(),
            needed,
        });
    }
    Ok(ImageLine {
        slope: sol[1],
        intercept: sol[0] - sol[1] * xm,
    })
}

/// RMS perpendicular distance of `points` from `line`, pixels.
pub fn rms_residual(points: &[(f64, f64)], line: &ImageLine) -> f64 {
    if points.is_empty() {
        return 0.0;
    }
    let ss: f64 = points
        .iter()
        .map(|&(x, y)| (y - line.y_at(x)).powi(2))
        .sum();
    (ss / points.len() as f64).sqrt() / (1.0 + line.slope * line.slope).sqrt()
}

/// Fit the free-surface line over the chosen window: all `points`, or those of the columns
/// within the central window about the drum centre `circle.cx`.
pub fn fit_surface_line(
    points: &[(f64, f64)],
    circle: &DrumCircle,
    window: FitWindow,
    min_points: usize,
) -> Result<SurfaceFit, PhotoProblem> {
    let used: Vec<_> = match window {
        FitWindow::WholeChord => points.to_vec(),
        FitWindow::Central(w) => {
            let half = w * circle.radius;
            points
                .iter()
                .copied()
                .filter(|&(x, _)| (x - circle.cx).abs() <= half)
                .collect()
        }
    };
    let line = fit_line(&used, min_points)?;
    let residual_px = rms_residual(&used, &line);
    Ok(SurfaceFit {
        line,
        used,
        residual_px,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exact_line_is_recovered_with_zero_residual_and_signed_angle() {
        let pts: Vec<_> = (0..50)
            .map(|i| (f64::from(i), 10.0 + 0.5 * f64::from(i)))
            .collect();
        let line = fit_line(&pts, 20).unwrap();
        assert!((line.slope - 0.5).abs() < 1e-9 && (line.intercept - 10.0).abs() < 1e-9);
        assert!(rms_residual(&pts, &line) < 1e-9);
        let cw = line.repose_angle_deg(RotationSense::Clockwise);
        assert!((cw - 0.5f64.atan().to_degrees()).abs() < 1e-9);
        assert!((line.repose_angle_deg(RotationSense::Counterclockwise) + cw).abs() < 1e-12);
    }

    #[test]
    fn residual_is_perpendicular_distance() {
        // Points alternating +-1 px vertically about a 45 degree line: perpendicular 1/sqrt 2.
        let pts: Vec<_> = (0..40)
            .map(|i| {
                (
                    f64::from(i),
                    f64::from(i) + if i % 2 == 0 { 1.0 } else { -1.0 },
                )
            })
            .collect();
        let line = fit_line(&pts, 2).unwrap();
        assert!((rms_residual(&pts, &line) - 0.5f64.sqrt()).abs() < 0.01);
    }

    #[test]
    fn too_few_or_single_column_points_are_refused() {
        let pts = vec![(1.0, 2.0); 30];
        assert!(matches!(
            fit_line(&pts, 20),
            Err(PhotoProblem::NoSurface { .. })
        ));
        assert!(matches!(
            fit_line(&pts[..5], 20),
            Err(PhotoProblem::NoSurface { points: 5, .. })
        ));
    }

    #[test]
    fn central_window_is_the_columns_within_w_r_of_the_drum_centre() {
        // A steep line (45 degrees) offset from the centre: the window is about x = cx in
        // columns, not about the middle of the chord (which lies off the centre column).
        let circle = DrumCircle {
            cx: 200.0,
            cy: 200.0,
            radius: 100.0,
        };
        let pts: Vec<_> = (100..=300)
            .map(|x| (f64::from(x), 250.0 + (f64::from(x) - 200.0)))
            .collect();
        let fit = fit_surface_line(&pts, &circle, FitWindow::Central(0.2), 2).unwrap();
        let xs: Vec<f64> = fit.used.iter().map(|p| p.0).collect();
        assert_eq!(xs.len(), 41, "{xs:?}");
        assert_eq!((xs[0], xs[40]), (180.0, 220.0));
        assert!((fit.line.slope - 1.0).abs() < 1e-9);
        assert!(FitWindow::Central(1.0).is_valid() && FitWindow::WholeChord.is_valid());
        for w in [0.0, -0.1, 1.01, f64::NAN, f64::INFINITY] {
            assert!(!FitWindow::Central(w).is_valid(), "{w}");
        }
    }

    #[test]
    fn central_window_ignores_bent_ends() {
        // A horizontal chord through a circle of radius 100 at (100, 100), bent up near the
        // ends; the central half sees only the straight part.
        let circle = DrumCircle {
            cx: 100.0,
            cy: 100.0,
            radius: 100.0,
        };
        let pts: Vec<_> = (5..195)
            .map(|x| {
                let x = f64::from(x);
                let bend = ((x - 100.0).abs() - 60.0).max(0.0);
                (x, 120.0 - 0.8 * bend)
            })
            .collect();
        let whole = fit_surface_line(&pts, &circle, FitWindow::WholeChord, 20).unwrap();
        let central = fit_surface_line(&pts, &circle, FitWindow::Central(0.5), 20).unwrap();
        assert!(central.line.slope.abs() < 1e-9 && central.residual_px < 1e-9);
        assert!(central.used.len() < whole.used.len());
        assert!((central.line.intercept - 120.0).abs() < 1e-9);
    }
}
