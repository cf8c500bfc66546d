//! How sure a calibration is of its answer (guide 4.3.6): for every fitted parameter an interval
//! of the values consistent with the data within their noise, the correlation between the
//! parameters over that region, a verdict per parameter, and the fitted values that lie at a
//! bound of their search range.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use super::objective::Evaluation;
use crate::config::calibration::Calibration;

/// Values of one parameter consistent with the data.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Interval {
    /// Lowest value in the region.
    pub low: f64,
    /// Highest value in the region.
    pub high: f64,
}

/// How well the operating points determine a parameter.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Verdict {
    /// Its interval is a small part of its search range.
    Determined,
    /// Its interval is a large part of its range, but not all of it.
    Weak,
    /// Values across (nearly) the whole range fit as well as the best.
    Undetermined,
}

impl Verdict {
    /// Its name in `calibration.json` and the reports.
    pub fn name(self) -> &'static str {
        match self {
            Verdict::Determined => "determined",
            Verdict::Weak => "weak",
            Verdict::Undetermined => "undetermined",
        }
    }
}

/// A fitted value within 2 % of its search range of a bound.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AtBound {
    /// The parameter.
    pub parameter: String,
    /// `"min"` or `"max"`.
    pub bound: String,
    /// The fitted value.
    pub value: f64,
    /// The bound it lies at.
    pub limit: f64,
}

/// The model's predicted score over two parameters (the others at their fitted values).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ScoreMap {
    /// Parameter on the horizontal axis.
    pub x: String,
    /// Parameter on the vertical axis.
    pub y: String,
    /// Grid values of `x` (parameter units), increasing.
    pub x_values: Vec<f64>,
    /// Grid values of `y`, increasing.
    pub y_values: Vec<f64>,
    /// Whether each axis is logarithmic (searched in log space).
    pub log: (bool, bool),
    /// Predicted score, degrees, `score_deg[iy][ix]`.
    pub score_deg: Vec<Vec<f64>>,
    /// Whether each grid point lies in the region consistent with the data.
    pub within: Vec<Vec<bool>>,
    /// The fitted (x, y).
    pub fitted: (f64, f64),
    /// The evaluated points, (x, y) in parameter units.
    pub evaluated: Vec<(f64, f64)>,
}

/// What the data say about the fitted parameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Uncertainty {
    /// Per parameter, the values consistent with the data.
    pub intervals: BTreeMap<String, Interval>,
    /// Correlation between the parameters over the region (unit-cube coordinates).
    pub correlation: BTreeMap<String, BTreeMap<String, f64>>,
    /// Per parameter, how well it is determined.
    pub identifiability: BTreeMap<String, Verdict>,
    /// Noise of the score near the best (one standard deviation), degrees: the region is the
    /// parameters whose predicted score is within it of the best predicted score.
    pub noise_deg: f64,
    /// The best predicted score, degrees.
    pub best_predicted_deg: f64,
    /// How the region is defined, in words.
    pub definition: String,
    /// The picture of the region over the first two parameters.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub map: Option<ScoreMap>,
}

/// Fitted values of `best` within 2 % of their range of a bound (in the coordinates searched:
/// log space for log parameters).
pub fn at_bound(cal: &Calibration, best: &Evaluation) -> Vec<AtBound> {
    cal.parameters
        .iter()
        .zip(&best.unit)
        .filter_map(|(p, &u)| {
            let name = p.parameter.name().to_string();
            let value = best.parameters.get(&name).copied()?;
            let (bound, limit) = if u <= 0.02 {
                ("min", p.min)
            } else if u >= 0.98 {
                ("max", p.max)
            } else {
                return None;
            };
            Some(AtBound {
                parameter: name,
                bound: bound.into(),
                value,
                limit,
            })
        })
        .collect()
}

/// The warning for fits at a bound, one line each (empty when none is).
pub fn at_bound_warnings(cal: &Calibration, bounds: &[AtBound]) -> Vec<String> {
    bounds
        .iter()
        .map(|b| {
            let widen = if b.bound == "min" { "lower" } else { "raise" };
            format!(
                "{}: fitted {} = {:.4e} lies at its {} ({:.4e}): the best fit may lie beyond; \
                 {widen} the bound in [parameters] and calibrate again",
                cal.name, b.parameter, b.value, b.bound, b.limit
            )
        })
        .collect()
}
