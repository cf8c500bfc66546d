//! The measurement of one photo, the serializable reports (the JSON the CLI prints) and their
//! statistics: plain data that the repose measurement fills and its overlay draws (a leaf of
//! both, so that neither imports the other).

use serde::Serialize;

use super::fit::ImageLine;
use super::surface::SurfaceShape;
use super::{CircleSource, DrumCircle};

/// The repose measurement of one photo.
#[derive(Debug, Clone, PartialEq)]
pub struct ReposeMeasurement {
    /// Drum circle used (given or detected), pixels.
    pub circle: DrumCircle,
    /// Repose angle, degrees (module sign convention).
    pub angle_deg: f64,
    /// The fitted line, image coordinates.
    pub line: ImageLine,
    /// Boundary points used by the fit (those in the fit window), image pixels.
    pub boundary: Vec<(f64, f64)>,
    /// Every boundary point inside the wall margin, whatever the window: the surface the
    /// cubic and the fluctuation describe, image pixels.
    pub surface: Vec<(f64, f64)>,
    /// The cubic fit of `surface` (`None` when too few points).
    pub shape: Option<SurfaceShape>,
    /// RMS perpendicular residual, pixels.
    pub residual_px: f64,
    /// Grey level of the threshold (after illumination correction).
    pub threshold: u8,
    /// Whether the bed was the light class.
    pub bed_is_light: bool,
    /// Where the circle came from.
    pub circle_source: CircleSource,
    /// How far the circle reaches outside the photo, pixels (0: inside; the part outside is
    /// clipped, up to 3 % of the radius).
    pub overflow_px: f64,
}

/// One photo's repose angle, as printed by `drumcal measure repose --json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ImageAngle {
    /// The photo file, as given.
    pub file: String,
    /// Repose angle, degrees (module sign convention).
    pub angle_deg: f64,
    /// Boundary points used in the fit.
    pub points: usize,
    /// RMS perpendicular distance of the points from the fitted line, pixels.
    pub residual_px: f64,
    /// Tangent angle of the surface's cubic fit at the drum centre, degrees (null: no cubic).
    pub central_tangent_deg: Option<f64>,
    /// Largest tangent angle of the cubic along the surface, degrees (null: no cubic).
    pub max_tangent_deg: Option<f64>,
}

/// `{"window":..,"images":[...],"mean_deg":..,"std_deg":..,"fluctuation_r":..}`; photos that
/// failed are not listed (see the batch's failures). Statistics are null when undefined.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ReposeReport {
    /// Half-width W of the central fit window, fraction of the drum radius; null: the whole
    /// chord.
    pub window: Option<f64>,
    /// Per-photo results in input order.
    pub images: Vec<ImageAngle>,
    /// Mean angle over the photos, degrees.
    pub mean_deg: Option<f64>,
    /// Sample standard deviation (n - 1) over the photos, degrees.
    pub std_deg: Option<f64>,
    /// Interface fluctuation over the photos, units of the drum radius (see
    /// [`super::surface::interface_fluctuation`]; null below two photos).
    pub fluctuation_r: Option<f64>,
}

/// One lifter pass: the angle at which the pocket emptied.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DischargePass {
    /// Lifter number, 1-based (lifter 1 has the manifest's phase at t = 0).
    pub lifter: usize,
    /// Revolution index of the pass (0 for the first turn after t = 0; negative before).
    pub revolution: i64,
    /// Final discharge angle, degrees (9 o'clock = 0, in the rotation sense).
    pub angle_deg: f64,
    /// The last frame in which the pocket still held material.
    pub file_before: String,
    /// The first frame in which it was empty.
    pub file_after: String,
}

/// `{"passes":[...],"mean_deg":..,"std_deg":..}`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DischargeReport {
    /// Passes in time order.
    pub passes: Vec<DischargePass>,
    /// Mean discharge angle over the passes, degrees.
    pub mean_deg: Option<f64>,
    /// Sample standard deviation (n - 1) over the passes, degrees.
    pub std_deg: Option<f64>,
}

/// Mean and sample standard deviation (n - 1): `None` for no values; the standard deviation
/// is `None` for fewer than two values.
pub fn mean_and_std(values: &[f64]) -> (Option<f64>, Option<f64>) {
    if values.is_empty() {
        return (None, None);
    }
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    let std = (values.len() >= 2)
        .then(|| (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt());
    (Some(mean), std)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn repose_json_has_exactly_the_documented_shape() {
        let (mean_deg, std_deg) = mean_and_std(&[30.0, 32.0]);
        let r = ReposeReport {
            window: Some(0.2),
            images: vec![ImageAngle {
                file: "a.png".into(),
                angle_deg: 30.0,
                points: 12,
                residual_px: 1.5,
                central_tangent_deg: Some(33.0),
                max_tangent_deg: None,
            }],
            mean_deg,
            std_deg,
            fluctuation_r: None,
        };
        let json = serde_json::to_string(&r).unwrap();
        let expected_start = r#"{"window":0.2,"images":[{"file":"a.png","angle_deg":30.0,"points":12,"residual_px":1.5,"central_tangent_deg":33.0,"max_tangent_deg":null}],"mean_deg":31.0,"std_deg":1.41"#;
        assert!(json.starts_with(expected_start), "{json}");
        assert!(
            json.ends_with(r#","fluctuation_r":null}"#) && json.matches(':').count() == 11,
            "{json}"
        );
    }

    #[test]
    fn statistics_of_empty_and_single_inputs() {
        assert_eq!(mean_and_std(&[]), (None, None));
        assert_eq!(mean_and_std(&[4.0]), (Some(4.0), None));
        let r = DischargeReport {
            passes: vec![],
            mean_deg: None,
            std_deg: None,
        };
        assert_eq!(
            serde_json::to_string(&r).unwrap(),
            r#"{"passes":[],"mean_deg":null,"std_deg":null}"#
        );
    }
}
