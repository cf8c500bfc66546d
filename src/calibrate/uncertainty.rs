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
    /// Per parameter, the values consistent with the data when the others keep their fitted
    /// values (narrow here but wide in `intervals`: determined only together with another).
    pub intervals_given_others: BTreeMap<String, Interval>,
    /// Per parameter, how well it is determined.
    pub identifiability: BTreeMap<String, Verdict>,
    /// The region's margin on the misfit (the 90 % quantile of chi-squared with as many
    /// degrees of freedom as parameters): the region is the parameters whose misfit lies
    /// within it of the least misfit.
    pub misfit_margin: f64,
    /// The least misfit over the samples (chi-squared, [`super::surrogate::Model::misfit`]).
    pub best_misfit: f64,
    /// The best predicted score, degrees.
    pub best_predicted_deg: f64,
    /// How the region is defined, in words.
    pub definition: String,
    /// The picture of the region over two parameters (particle–particle sliding and rolling
    /// friction when both are fitted).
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

/// Interval width (unit-cube coordinates) up to which a parameter is determined: on its own
/// (`intervals`), or else with the others held (`intervals_given_others`: weak).
const DETERMINED_WIDTH: f64 = 0.35;
/// Points of the line along each parameter's axis.
const AXIS_GRID: usize = 200;
/// The region's confidence level.
const LEVEL: &str = "90 %";

/// The grid stretch `(first, last)` of a line's misfits `dl` at or below `limit`, widened to
/// hold the fit's grid point `c`: the hull, not the run about `c`, which shrinks to `c` alone
/// when the fit's neighbours lie above the limit.
fn line_interval(dl: &[f64], c: usize, limit: f64) -> (usize, usize) {
    let inside: Vec<usize> = (0..dl.len()).filter(|&k| dl[k] <= limit).collect();
    (
        inside.first().map_or(c, |&k| k.min(c)),
        inside.last().map_or(c, |&k| k.max(c)),
    )
}

/// The 90 % quantile of chi-squared with `k` degrees of freedom (a table to 6, beyond it the
/// Wilson–Hilferty approximation, within 0.1 % there).
pub fn chi2_90(k: usize) -> f64 {
    const TABLE: [f64; 6] = [
        2.705_543, 4.605_170, 6.251_389, 7.779_440, 9.236_357, 10.644_641,
    ];
    if (1..=6).contains(&k) {
        return TABLE[k - 1];
    }
    let k = k.max(1) as f64;
    let h = 2.0 / (9.0 * k);
    k * (1.0 - h + 1.281_551_6 * h.sqrt()).powi(3)
}
/// Grid of the score map, per axis.
const MAP_GRID: usize = 41;

/// How sure the fit `best` is, from the surrogate model of every evaluation in `evals`
/// ([`super::surrogate`]): the region of the unit cube whose posterior expected score lies
/// within one evaluation's noise of the best predicted score, sampled (uniformly and about the
/// fit) and summarised per parameter. Any method's evaluations will do.
pub fn assess(
    cal: &Calibration,
    evals: &[Evaluation],
    best: &Evaluation,
) -> Result<Uncertainty, String> {
    use super::surrogate::{Model, cloud, uniform_points};
    let n = cal.parameters.len();
    let usable = evals.iter().filter(|e| e.errors.is_empty()).count();
    if usable < n + 3 {
        return Err(format!(
            "{usable} evaluations without a failed point; a model of {n} parameters needs at \
             least {}",
            n + 3
        ));
    }
    let model = Model::fit(cal, evals);
    if model.noise_deg().iter().any(Option::is_none) {
        return Err("some operating point has fewer than 3 measured evaluations".into());
    }
    let centre: Vec<f64> = best.unit.iter().map(|u| u.clamp(0.0, 1.0)).collect();
    let seed = cal.solver.seed ^ 0x0A55;
    let mut samples = vec![centre.clone()];
    samples.extend(uniform_points(8192, n, seed));
    samples.extend(cloud(&centre, 0.05, 4096, seed ^ 1));
    samples.extend(cloud(&centre, 0.15, 4096, seed ^ 2));
    let p = model.predict(&samples);
    let scores = model.expected_score(&p, samples.len());
    let best_predicted = scores.iter().copied().fold(f64::INFINITY, f64::min);
    // The likelihood-ratio region: misfit within chi-squared(n, 90 %) of the least.
    let misfit = model.misfit(&p, samples.len());
    let best_misfit = misfit.iter().copied().fold(f64::INFINITY, f64::min);
    let margin = chi2_90(n);
    let threshold = best_misfit + margin;
    let region: Vec<&Vec<f64>> = samples
        .iter()
        .zip(&misfit)
        .filter(|(_, d)| **d <= threshold)
        .map(|(u, _)| u)
        .collect();
    let space = super::space::Space {
        parameters: cal.parameters.clone(),
    };
    let names = space.names();
    let mut intervals = BTreeMap::new();
    let mut intervals_given_others = BTreeMap::new();
    let mut identifiability = BTreeMap::new();
    for (j, name) in names.iter().enumerate() {
        let (lo, hi) = region
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), u| {
                (a.min(u[j]), b.max(u[j]))
            });
        let (lo, hi) = (lo.min(centre[j]), hi.max(centre[j]));
        let mut at = centre.clone();
        at[j] = lo;
        let low = space.values(&at)[j];
        at[j] = hi;
        let high = space.values(&at)[j];
        intervals.insert(name.clone(), Interval { low, high });
        // Along the parameter's axis through the fit: the values inside the line's region,
        // as their hull with the fit (the fit's own neighbours may lie outside it when the
        // line's least misfit is elsewhere: a stretch grown from the fit would then shrink to
        // the fit alone and read as determined).
        let line: Vec<Vec<f64>> = (0..=AXIS_GRID)
            .map(|k| {
                let mut u = centre.clone();
                u[j] = k as f64 / AXIS_GRID as f64;
                u
            })
            .collect();
        // The conditional region: one degree of freedom, from the line's least misfit.
        let pl = model.predict(&line);
        let dl = model.misfit(&pl, line.len());
        let line_best = dl.iter().copied().fold(f64::INFINITY, f64::min);
        let c = ((centre[j] * AXIS_GRID as f64).round() as usize).min(AXIS_GRID);
        let (a, b) = line_interval(&dl, c, line_best + chi2_90(1));
        let (ca, cb) = (
            (a as f64 / AXIS_GRID as f64).min(centre[j]),
            (b as f64 / AXIS_GRID as f64).max(centre[j]),
        );
        at[j] = ca;
        let clow = space.values(&at)[j];
        at[j] = cb;
        let chigh = space.values(&at)[j];
        intervals_given_others.insert(
            name.clone(),
            Interval {
                low: clow,
                high: chigh,
            },
        );
        let verdict = if hi - lo <= DETERMINED_WIDTH {
            Verdict::Determined
        } else if cb - ca <= DETERMINED_WIDTH {
            Verdict::Weak
        } else {
            Verdict::Undetermined
        };
        identifiability.insert(name.clone(), verdict);
    }
    let mut correlation = BTreeMap::new();
    let k = region.len() as f64;
    let mean: Vec<f64> = (0..n)
        .map(|j| region.iter().map(|u| u[j]).sum::<f64>() / k)
        .collect();
    for (a, na) in names.iter().enumerate() {
        let mut row = BTreeMap::new();
        for (b, nb) in names.iter().enumerate() {
            let cov = |x: usize, y: usize| {
                region
                    .iter()
                    .map(|u| (u[x] - mean[x]) * (u[y] - mean[y]))
                    .sum::<f64>()
                    / k
            };
            let r = if a == b {
                1.0
            } else {
                let d = (cov(a, a) * cov(b, b)).sqrt();
                if d > 0.0 { cov(a, b) / d } else { 0.0 }
            };
            row.insert(nb.clone(), (r * 1e4).round() / 1e4);
        }
        correlation.insert(na.clone(), row);
    }
    let map = (n >= 2).then(|| score_map(cal, &model, &space, &centre, threshold, evals));
    Ok(Uncertainty {
        intervals,
        intervals_given_others,
        correlation,
        identifiability,
        misfit_margin: margin,
        best_misfit,
        best_predicted_deg: best_predicted,
        definition: format!(
            "the {LEVEL} likelihood-ratio region: the parameters whose misfit (the sum over \
             the points of the squared difference of measured and predicted angle over its \
             variance: the Gaussian-process model's of the predicted angle plus the noise of \
             one evaluation, each measured angle being one filling's draw) lies within {margin:.3} (chi-squared, {n} degrees of freedom, \
             {LEVEL}) of the least ({best_misfit:.3}), sampled at {} points of the unit cube \
             ({} inside); with the other parameters held at their fitted values, the hull of \
             the values within {:.3} (one degree of freedom) of the least along the line, and \
             the fit; a parameter is \
             determined when its interval spans at most {:.0} % of its search range, weak when \
             it does so only with the others held (a trade-off with another), undetermined \
             otherwise",
            samples.len(),
            region.len(),
            chi2_90(1),
            DETERMINED_WIDTH * 100.0,
        ),
        map,
    })
}

/// The model's expected score over two parameters ([`map_axes`]), the others at the fit.
/// The two parameters of the score map: particle–particle sliding and rolling friction when
/// both are fitted (the known trade-off), else the first two.
fn map_axes(cal: &Calibration) -> (usize, usize) {
    use crate::config::calibration::Parameter;
    let at = |q: Parameter| cal.parameters.iter().position(|p| p.parameter == q);
    match (
        at(Parameter::SlidingFrictionPp),
        at(Parameter::RollingFrictionPp),
    ) {
        (Some(a), Some(b)) => (a, b),
        _ => (0, 1),
    }
}

fn score_map(
    cal: &Calibration,
    model: &super::surrogate::Model,
    space: &super::space::Space,
    centre: &[f64],
    threshold: f64,
    evals: &[Evaluation],
) -> ScoreMap {
    let g = MAP_GRID;
    let (a, b) = map_axes(cal);
    let axis: Vec<f64> = (0..g).map(|i| i as f64 / (g - 1) as f64).collect();
    let mut grid = Vec::with_capacity(g * g);
    for &y in &axis {
        for &x in &axis {
            let mut u = centre.to_vec();
            u[a] = x;
            u[b] = y;
            grid.push(u);
        }
    }
    let p = model.predict(&grid);
    let s = model.expected_score(&p, grid.len());
    let d = model.misfit(&p, grid.len());
    let value = |j: usize, t: f64| {
        let mut u = centre.to_vec();
        u[j] = t;
        space.values(&u)[j]
    };
    let score_deg: Vec<Vec<f64>> = s.chunks(g).map(|r| r.to_vec()).collect();
    let within = d
        .chunks(g)
        .map(|r| r.iter().map(|v| *v <= threshold).collect())
        .collect();
    let names = (
        cal.parameters[a].parameter.name(),
        cal.parameters[b].parameter.name(),
    );
    ScoreMap {
        x: names.0.into(),
        y: names.1.into(),
        x_values: axis.iter().map(|&t| value(a, t)).collect(),
        y_values: axis.iter().map(|&t| value(b, t)).collect(),
        log: (cal.parameters[a].log, cal.parameters[b].log),
        score_deg,
        within,
        fitted: (value(a, centre[a]), value(b, centre[b])),
        evaluated: evals
            .iter()
            .filter(|e| e.phase.in_search())
            .filter_map(|e| Some((*e.parameters.get(names.0)?, *e.parameters.get(names.1)?)))
            .collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calibrate::objective::Phase;

    /// Two plain-drum points measured at 30 and 34 deg; sliding and rolling friction free.
    fn cal() -> Calibration {
        cal_measured(&[(5, 30.0), (15, 34.0)])
    }

    /// Plain-drum points (rpm, measured mean); sliding and rolling friction free.
    fn cal_measured(points: &[(u32, f64)]) -> Calibration {
        let mut text = String::from("name = \"u\"\nmaterial = \"dry\"\n");
        for &(rpm, mean) in points {
            text += &format!(
                "[[experiment]]\ndrum = {{ configuration = \"0L+0I\", diameter_m = 0.2, \
                 length_m = 0.05 }}\nfill = 0.15\nrpm = {rpm}\nmeasured = {{ mean_deg = \
                 {mean} }}\n"
            );
        }
        text += "[parameters]\nsliding_friction_pp = { min = 0.1, max = 0.8 }\n\
                 rolling_friction_pp = { min = 1e-6, max = 1e-4 }\n";
        let f: crate::config::calibration::CalibrationFile =
            crate::config::parse_toml(&text, "<test>").unwrap();
        f.resolve(std::path::Path::new("u.toml")).unwrap()
    }

    fn eval(cal: &Calibration, u: Vec<f64>, angles: Vec<Option<f64>>) -> Evaluation {
        let space = super::super::space::Space {
            parameters: cal.parameters.clone(),
        };
        let values = space.values(&u);
        Evaluation {
            index: 0,
            phase: Phase::Design,
            parameters: cal
                .parameters
                .iter()
                .zip(values)
                .map(|(p, v)| (p.parameter.name().to_string(), v))
                .collect(),
            unit: u,
            stderrs: Vec::new(),
            stds: vec![None; angles.len()],
            samples: vec![10; angles.len()],
            angles,
            score_deg: 0.0,
            mae_deg: Some(0.0),
            reused: false,
            wall_s: 0.0,
            errors: vec![],
            bed_seed: None,
        }
    }

    #[test]
    fn a_fit_within_two_percent_of_a_bound_is_flagged_with_the_way_out() {
        let c = cal();
        let at = |u: Vec<f64>| at_bound(&c, &eval(&c, u, vec![None, None]));
        assert!(at(vec![0.5, 0.5]).is_empty());
        let low = at(vec![0.01, 0.5]);
        assert_eq!(low.len(), 1);
        assert_eq!(
            (low[0].parameter.as_str(), low[0].bound.as_str()),
            ("sliding_friction_pp", "min")
        );
        assert_eq!(low[0].limit, 0.1);
        let high = at(vec![0.5, 0.99]);
        assert_eq!(
            (high[0].parameter.as_str(), high[0].bound.as_str()),
            ("rolling_friction_pp", "max")
        );
        let w = at_bound_warnings(&c, &high);
        assert!(
            w[0].contains("raise the bound") && w[0].contains("rolling_friction_pp"),
            "{w:?}"
        );
        assert!(at_bound_warnings(&c, &low)[0].contains("lower the bound"));
    }

    #[test]
    fn a_parameter_the_angles_follow_is_determined_and_one_they_ignore_is_not() {
        let c = cal();
        // Both angles follow sliding friction (u0) only, with 0.3 deg of seeded noise: the
        // measured 30 / 34 deg are met at u0 = 0.5.
        let pts = super::super::surrogate::uniform_points(30, 2, 9);
        let mut rng = 0x1234_5678_u64;
        let mut noise = || {
            rng = rng
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((rng >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 0.6
        };
        let evals: Vec<Evaluation> = pts
            .iter()
            .map(|u| {
                let a = 20.0 + 20.0 * u[0];
                eval(
                    &c,
                    u.clone(),
                    vec![Some(a + noise()), Some(a + 4.0 + noise())],
                )
            })
            .collect();
        let best = eval(&c, vec![0.5, 0.5], vec![Some(30.0), Some(34.0)]);
        let u = assess(&c, &evals, &best).unwrap();
        assert_eq!(
            u.identifiability["sliding_friction_pp"],
            Verdict::Determined,
            "{u:?}"
        );
        assert_eq!(
            u.identifiability["rolling_friction_pp"],
            Verdict::Undetermined,
            "{u:?}"
        );
        let s = u.intervals["sliding_friction_pp"];
        // The truth, 0.1 + 0.5 * 0.7, inside a narrow interval.
        assert!(
            s.low <= 0.45 && 0.45 <= s.high && s.high - s.low < 0.2,
            "{s:?}"
        );
        assert_eq!(u.misfit_margin, chi2_90(2));
        assert!(u.best_misfit.is_finite());
        let m = u.map.as_ref().unwrap();
        assert_eq!(
            (m.score_deg.len(), m.score_deg[0].len()),
            (MAP_GRID, MAP_GRID)
        );
        assert!(m.log == (false, true) && m.evaluated.len() == 30);
        assert!(m.within.iter().flatten().any(|w| *w));
        // Too few evaluations for a model: said, not guessed.
        assert!(
            assess(&c, &evals[..3], &best)
                .unwrap_err()
                .contains("needs at least 5")
        );
    }

    /// Seeded standard normal draws.
    fn draws(n: usize, seed: u64) -> Vec<f64> {
        let z = super::super::surrogate::uniform_points(n, 2, seed);
        z.iter()
            .map(|u| (-2.0 * u[0].ln()).sqrt() * (std::f64::consts::TAU * u[1]).cos())
            .collect()
    }

    #[test]
    fn the_region_holds_the_truth_when_the_measured_angles_are_one_filling_draws() {
        // Four points whose angles follow both parameters (the valley of the sliding-rolling
        // trade-off), 1 deg of noise in every evaluation and in every "lab" angle: the lab
        // filled its drum once. Over 8 labs the 90 % region holds the truth (0.5, 0.5) in
        // nearly all.
        let slopes = [(20.0, 6.0), (16.0, 8.0), (12.0, 10.0), (18.0, 3.0)];
        let angle = |k: usize, u: &[f64]| 20.0 + slopes[k].0 * u[0] + slopes[k].1 * u[1];
        let pts = super::super::surrogate::uniform_points(32, 2, 21);
        let mut held = 0;
        for lab in 0..8u64 {
            let z = draws(4, 100 + lab);
            let measured: Vec<(u32, f64)> = (0..4)
                .map(|k| (5 + 5 * k as u32, angle(k, &[0.5, 0.5]) + z[k]))
                .collect();
            let c = cal_measured(&measured);
            let noise = draws(32 * 4, 200 + lab);
            let evals: Vec<Evaluation> = pts
                .iter()
                .enumerate()
                .map(|(j, u)| {
                    let a = (0..4)
                        .map(|k| Some(angle(k, u) + noise[4 * j + k]))
                        .collect();
                    eval(&c, u.clone(), a)
                })
                .collect();
            let best = super::super::bayes::answer(&c, &evals).unwrap();
            let u = assess(&c, &evals, &best).unwrap();
            let space = super::super::space::Space {
                parameters: c.parameters.clone(),
            };
            let truth = space.values(&[0.5, 0.5]);
            let inside = c.parameters.iter().zip(&truth).all(|(p, t)| {
                let i = u.intervals[p.parameter.name()];
                i.low <= *t && *t <= i.high
            });
            held += usize::from(inside);
        }
        eprintln!("the truth inside the region for {held} of 8 labs");
        assert!(
            held >= 6,
            "the truth inside the region for {held} of 8 labs"
        );
    }

    #[test]
    fn the_interval_along_a_line_is_its_whole_region_even_when_the_fit_lies_outside_it() {
        // The least misfit at 20-40, the fit at 100 with its neighbours above the limit.
        let mut dl = vec![10.0; 201];
        for v in &mut dl[20..=40] {
            *v = 0.5;
        }
        dl[100] = 4.0;
        assert_eq!(line_interval(&dl, 100, 0.5 + 2.706), (20, 100));
        // A fit inside a run of its own: the run (and any other inside point) is held.
        dl[99] = 1.0;
        dl[101] = 1.0;
        dl[100] = 1.0;
        assert_eq!(line_interval(&dl, 100, 3.2), (20, 101));
        // Nothing inside but the fit: the fit alone.
        assert_eq!(line_interval(&[9.0, 1.0, 9.0], 1, 2.0), (1, 1));
    }
}
