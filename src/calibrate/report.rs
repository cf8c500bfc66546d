//! The outputs of a calibration in `results/NAME/`: `calibration.json`, the fitted material
//! TOML, MAE tables (Markdown + CSV) per operating point and per plot, PNG plots of measured vs
//! simulated angles over speed and of the objective over evaluations, and the sensitivity note.
//! Every file is written whole through a temporary and renamed (`output::safe::write_atomic`):
//! a kill while they are written leaves each the old one or the new one, never a part.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use plotters::prelude::*;
use serde::Serialize;

use super::confirm::Confirmation;
use super::objective::{Evaluation, Phase};
use super::space::Space;
use crate::config::calibration::Calibration;
use crate::output::safe::{WriteError, write_atomic};

/// The outcome of a calibration (also written as `calibration.json`).
#[derive(Clone, Debug)]
pub struct Outcome {
    /// The calibration.
    pub name: String,
    /// Best evaluation.
    pub best: Evaluation,
    /// All evaluations in order.
    pub evaluations: Vec<Evaluation>,
    /// Sensitivity near the optimum.
    pub sensitivity: Option<Sensitivity>,
    /// The confirmation on more beds (`[solver] confirm_candidates > 0`); `best` is then its
    /// chosen candidate with the angles averaged over the beds.
    pub confirmation: Option<Confirmation>,
    /// How the search ended.
    pub stopped: SearchEnd,
    /// Wall time, s.
    pub wall_s: f64,
    /// Files written.
    pub files: Vec<PathBuf>,
    /// Fitted values at a bound of their range.
    pub at_bound: Vec<super::uncertainty::AtBound>,
    /// What the data say about the fit (`None`: too few evaluations for a model).
    pub uncertainty: Option<super::uncertainty::Uncertainty>,
    /// The frame kept of each point of the best evaluation on the search's beds (`None`: a
    /// discharge point, or an entry stored before frames were kept), for report.html.
    pub frames: Vec<Option<super::point::KeptFrame>>,
}

/// How a search ended.
#[derive(Clone, Debug, PartialEq)]
pub enum SearchEnd {
    /// The evaluations were spent.
    Budget,
    /// Its last evaluations closed in on its best point (`[solver] x_tolerance`).
    Converged,
    /// The optimizer's own test (Nelder–Mead: the simplex costs agreed within
    /// `tolerance_deg`).
    Tolerance,
    /// The optimizer ran its most iterations.
    Iterations,
    /// The surrogate expected less than `min_gain_deg` from another evaluation.
    Gain,
    /// The optimizer stopped with this error or reason.
    Other(String),
}

impl SearchEnd {
    /// The name `calibration.json` gives it (`search_stopped`).
    pub fn name(&self) -> &str {
        match self {
            SearchEnd::Budget => "budget",
            SearchEnd::Converged => "converged",
            SearchEnd::Tolerance => "tolerance",
            SearchEnd::Iterations => "iterations",
            SearchEnd::Gain => "expected-gain",
            SearchEnd::Other(why) => why,
        }
    }
}

/// Why an output of a calibration could not be written.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// A file could not be written or removed.
    #[error("cannot write {}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The system's error.
        source: std::io::Error,
    },
    /// A CSV table could not be written.
    #[error("cannot write {}: {source}", path.display())]
    Csv {
        /// The file.
        path: PathBuf,
        /// The CSV writer's error.
        source: csv::Error,
    },
    /// A plot could not be drawn or written.
    #[error(transparent)]
    Plot(#[from] crate::plot::PlotError),
    /// A file could not be written (atomically: the old one, if any, is kept).
    #[error(transparent)]
    Write(#[from] WriteError),
}

fn io_at(path: &Path) -> impl FnOnce(std::io::Error) -> ReportError + '_ {
    move |source| ReportError::Io {
        path: path.to_path_buf(),
        source,
    }
}

fn csv_at(path: &Path) -> impl Fn(csv::Error) -> ReportError + '_ {
    move |source| ReportError::Csv {
        path: path.to_path_buf(),
        source,
    }
}

/// What a calibration will run, printed before its first simulation: the material, the fitted
/// parameters, the budget and method, and per operating point the drum, speed, particle count
/// and simulated seconds.
pub fn plan(cal: &Calibration) -> String {
    let mut s = String::new();
    let s_ = &cal.solver;
    let fitted: Vec<String> = cal
        .parameters
        .iter()
        .map(|p| {
            format!(
                "{} in [{}, {}]{}",
                p.name(),
                p.min,
                p.max,
                if p.log { " (log)" } else { "" }
            )
        })
        .collect();
    let _ = writeln!(
        s,
        "{}: material {}, fitting {}",
        cal.name,
        cal.material.name,
        fitted.join(", ")
    );
    let extra = if s_.confirm_candidates > 0 {
        s_.confirm_candidates * s_.confirm_beds
    } else {
        0
    } + if s_.sensitivity {
        2 * cal.parameters.len()
    } else {
        0
    };
    let design = s_.design_size(cal.parameters.len());
    let _ = writeln!(
        s,
        "  {} evaluations ({design} in the initial design), {}; up to {extra} more after the \
         search (confirmation, sensitivity); each evaluation simulates every point",
        s_.evaluations,
        s_.method.name()
    );
    for (i, p) in cal.points.iter().enumerate() {
        let g = &p.geometry;
        let _ = writeln!(
            s,
            "  point {} \"{}\": {:?}, drum {} {:.0} mm x {:.0} mm, {} rpm, {} particles, {} s \
             simulated ({} s warm-up + {} s measured, a frame every {} s)",
            i + 1,
            p.name,
            p.kind,
            g.name,
            2000.0 * g.radius,
            1000.0 * g.length,
            p.rpm,
            p.particles,
            // Rounded so that 0.1 + 0.2 reads 0.3.
            ((p.warmup_s + p.measure_s) * 1e9).round() / 1e9,
            p.warmup_s,
            p.measure_s,
            p.frame_interval_s
        );
        if let Some(w) = p.window {
            let _ = writeln!(
                s,
                "    its photos and frames measured over the central window |x - cx| <= {w} R"
            );
        }
        if !p.view.is_front() {
            let _ = writeln!(
                s,
                "    its photos and frames seen {} (the whole bed's shadow on a backlight)",
                p.view
            );
        }
    }
    s
}

/// The angle changes of one parameter moved across a step around the optimum.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SensitivityRow {
    /// Parameter name.
    pub parameter: String,
    /// Lower value probed.
    pub low: f64,
    /// Upper value probed.
    pub high: f64,
    /// Simulated angle at `high` minus at `low`, per operating point, degrees.
    pub angle_change_deg: Vec<Option<f64>>,
}

impl SensitivityRow {
    /// Parameter `name` probed at `low` and `high`: its two values and every angle's change.
    pub fn between(name: &str, low: &Evaluation, high: &Evaluation) -> Self {
        SensitivityRow {
            parameter: name.to_string(),
            low: low.parameters[name],
            high: high.parameters[name],
            angle_change_deg: low
                .angles
                .iter()
                .zip(&high.angles)
                .map(|(x, y)| Some((*y)? - (*x)?))
                .collect(),
        }
    }
}

/// The unit-cube points a step `h` below and above `centre` along coordinate `j`, clipped to
/// the cube (one-sided at a bound).
pub fn probe_pair(centre: &[f64], j: usize, h: f64) -> (Vec<f64>, Vec<f64>) {
    let (mut lo, mut hi) = (centre.to_vec(), centre.to_vec());
    lo[j] = (lo[j] - h).max(0.0);
    hi[j] = (hi[j] + h).min(1.0);
    (lo, hi)
}

/// The sensitivity note.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Sensitivity {
    /// One row per fitted parameter.
    pub rows: Vec<SensitivityRow>,
    /// Noise of each point's simulated mean angle at the optimum (its standard error), deg.
    pub noise_deg: Vec<f64>,
    /// Whether each parameter moves some angle by more than that point's threshold.
    pub determined: Vec<bool>,
    /// One line per undetermined parameter.
    pub warnings: Vec<String>,
}

/// Smallest angle change taken as a real effect, degrees.
pub const MIN_EFFECT_DEG: f64 = 0.2;

/// The change a point's angle must exceed to count: max(`MIN_EFFECT_DEG`, 2 x its noise).
fn threshold_deg(noise: f64) -> f64 {
    (2.0 * noise).max(MIN_EFFECT_DEG)
}

/// Builds the note: a parameter is determined when it moves at least one angle by more than
/// max(0.2 deg, 2 x that point's noise). `samples` are the frames or passes behind each
/// point's simulated mean at the optimum; for an undetermined parameter the warning names the
/// point that came closest and the samples it would need (see [`closest_point`]).
pub fn sensitivity_from(
    rows: Vec<SensitivityRow>,
    noise: &[f64],
    samples: &[usize],
    cal: &Calibration,
) -> Sensitivity {
    let mut determined = Vec::new();
    let mut warnings = Vec::new();
    for r in &rows {
        let mut max = 0.0f64;
        let ok = r
            .angle_change_deg
            .iter()
            .zip(noise)
            .any(|(c, &n)| c.is_some_and(|c| c.abs() > threshold_deg(n)));
        for c in r.angle_change_deg.iter().flatten() {
            max = max.max(c.abs());
        }
        if !ok {
            let remedy = match closest_point(&r.angle_change_deg, noise, samples) {
                Some(c) => format!(
                    "closest is {} ({:+.2} deg against a threshold of {:.2}): if that change is \
                     real (one probe's change is uncertain by +- {:.2} deg), a standard error \
                     below {:.2} deg there, about {} samples of its simulated mean instead of \
                     {} (a `measure_s` that long, and a `target_stderr_deg` below it), would \
                     determine it",
                    cal.points[c.point].name,
                    c.change_deg,
                    threshold_deg(noise[c.point]),
                    std::f64::consts::SQRT_2 * noise[c.point],
                    c.change_deg.abs() / 2.0,
                    c.samples_needed,
                    samples[c.point]
                ),
                None => format!(
                    "no point moves it by more than {MIN_EFFECT_DEG} deg, so longer measurement \
                     would not either: it needs an operating point of another kind (a fill \
                     level, speed or drum that responds to it) or a direct measurement"
                ),
            };
            warnings.push(format!(
                "{}: moving it from {} to {} changes no simulated angle by more than its noise \
                 (largest change {max:.2} deg over {} points): the data do not determine it; \
                 {remedy}",
                r.parameter,
                r.low,
                r.high,
                cal.points.len()
            ));
        }
        determined.push(ok);
    }
    Sensitivity {
        rows,
        noise_deg: noise.to_vec(),
        determined,
        warnings,
    }
}

/// The point of an undetermined parameter that needs the fewest samples to see its change.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Closest {
    /// Index of the operating point.
    pub point: usize,
    /// Its angle change across the probe, degrees.
    pub change_deg: f64,
    /// Samples (frames or passes) that bring twice its standard error below that change.
    pub samples_needed: usize,
}

/// Among the points whose change exceeds `MIN_EFFECT_DEG` (where only noise hides it), the one
/// with the largest change over its noise; the standard error falls as one over the root of
/// the samples, so k samples at error n reach |change| / 2 at k (2 n / |change|)^2. None when
/// no change exceeds `MIN_EFFECT_DEG`: then more samples cannot help.
pub fn closest_point(changes: &[Option<f64>], noise: &[f64], samples: &[usize]) -> Option<Closest> {
    changes
        .iter()
        .zip(noise)
        .zip(samples)
        .enumerate()
        .filter_map(|(i, ((c, &n), &k))| {
            let c = (*c)?;
            (c.abs() > MIN_EFFECT_DEG && n > 0.0).then_some((i, c, n, k))
        })
        .max_by(|a, b| (a.1.abs() / a.2).total_cmp(&(b.1.abs() / b.2)))
        .map(|(i, c, n, k)| {
            let need = k.max(1) as f64 * (2.0 * n / c.abs()).powi(2);
            Closest {
                point: i,
                change_deg: c,
                // Strictly below: one more than the break-even count.
                samples_needed: need.floor() as usize + 1,
            }
        })
}

#[derive(Serialize)]
struct CalibrationJson<'a> {
    parameters: &'a BTreeMap<String, f64>,
    /// Null when some operating point of the best evaluation could not be measured (then
    /// nothing is fitted).
    mae_deg: Option<f64>,
    mae_by_plot: BTreeMap<String, f64>,
    /// The best evaluation's failed operating points (`point: message`); when there are any,
    /// no material was fitted.
    #[serde(skip_serializing_if = "<[String]>::is_empty")]
    failed_points: &'a [String],
    evaluations: usize,
    evaluations_computed: usize,
    evaluations_reused: usize,
    /// How the search ended (`Outcome::stopped`) when it ended before spending its budget.
    #[serde(skip_serializing_if = "Option::is_none")]
    search_stopped: Option<&'a str>,
    wall_s: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    confirmation: Option<&'a Confirmation>,
    /// The optimizer (`[solver] method`).
    method: &'a str,
    /// Fitted values at a bound of their range (empty: none).
    at_bound: &'a [super::uncertainty::AtBound],
    /// Per parameter, the values consistent with the data (absent: no model).
    #[serde(skip_serializing_if = "Option::is_none")]
    uncertainty: Option<&'a BTreeMap<String, super::uncertainty::Interval>>,
    /// The same with the other parameters held at their fitted values.
    #[serde(skip_serializing_if = "Option::is_none")]
    uncertainty_given_others: Option<&'a BTreeMap<String, super::uncertainty::Interval>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    correlation: Option<&'a BTreeMap<String, BTreeMap<String, f64>>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    identifiability: Option<&'a BTreeMap<String, super::uncertainty::Verdict>>,
    /// How the region is defined, its noise and best predicted score.
    #[serde(skip_serializing_if = "Option::is_none")]
    uncertainty_model: Option<UncertaintyModel<'a>>,
}

/// The model behind `uncertainty` in `calibration.json`.
#[derive(Serialize)]
struct UncertaintyModel<'a> {
    misfit_margin: f64,
    best_misfit: f64,
    best_predicted_deg: f64,
    definition: &'a str,
}

/// MAE per plot of an evaluation (points that failed are left out).
pub fn mae_by_plot(cal: &Calibration, e: &Evaluation) -> BTreeMap<String, f64> {
    let mut groups: BTreeMap<String, (f64, usize)> = BTreeMap::new();
    for (p, a) in cal.points.iter().zip(&e.angles) {
        if let Some(a) = a {
            let g = groups.entry(p.plot.clone()).or_default();
            g.0 += (a - p.measured_mean_deg).abs();
            g.1 += 1;
        }
    }
    groups
        .into_iter()
        .map(|(k, (s, n))| (k, s / n as f64))
        .collect()
}

/// Half-width (unit-cube coordinates, in every parameter) of the neighbourhood of the best
/// point whose evaluations estimate the objective's noise there: 1 % of each search range.
pub const NOISE_RADIUS: f64 = 0.01;

/// The MAE of the search's evaluations near the best point: what the objective's noise does
/// there. A chaotic drum answers a change of 1e-5 in a coefficient with a different angle, so a
/// long search finds ever lower draws of this noise; the best MAE is the lowest of them.
#[derive(Clone, Debug, PartialEq)]
pub struct NoiseNearBest {
    /// Evaluations (design and solver, the best included) within `NOISE_RADIUS` of the best.
    pub count: usize,
    /// Their mean MAE, degrees.
    pub mean_deg: f64,
    /// Their sample standard deviation, degrees.
    pub std_deg: f64,
    /// Smallest and largest MAE among them, degrees.
    pub range_deg: (f64, f64),
}

/// The noise estimate near `best`, or `None` with fewer than 3 such evaluations.
pub fn noise_near_best(evals: &[Evaluation], best: &Evaluation) -> Option<NoiseNearBest> {
    let near: Vec<f64> = evals
        .iter()
        .filter(|e| e.phase.in_search())
        .filter(|e| {
            e.unit.len() == best.unit.len()
                && e.unit
                    .iter()
                    .zip(&best.unit)
                    .all(|(a, b)| (a - b).abs() <= NOISE_RADIUS)
        })
        .filter_map(|e| e.mae_deg)
        .collect();
    if near.len() < 3 {
        return None;
    }
    let n = near.len() as f64;
    let mean = near.iter().sum::<f64>() / n;
    let var = near.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
    let lo = near.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = near.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    Some(NoiseNearBest {
        count: near.len(),
        mean_deg: mean,
        std_deg: var.sqrt(),
        range_deg: (lo, hi),
    })
}

fn opt(x: Option<f64>, digits: usize) -> String {
    x.map_or("-".into(), |v| format!("{v:.digits$}"))
}

/// The MAE tables as Markdown, with the noise of the objective near the best point when the
/// search sampled it (`noise_near_best`) and the confirmation on more beds when there was one.
pub fn mae_markdown(
    cal: &Calibration,
    best: &Evaluation,
    evals: &[Evaluation],
    confirmation: Option<&Confirmation>,
    stopped: &SearchEnd,
) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "# Calibration {}: measured vs simulated angles\n",
        cal.name
    );
    match confirmation {
        None => {
            let _ = writeln!(
                s,
                "Best evaluation {} of the run; parameters:\n",
                best.index
            );
        }
        Some(c) => {
            let _ = writeln!(
                s,
                "Evaluation {} of the search, chosen by the confirmation (below) as the best of \
                 {} candidates on average over {} settled beds; the simulated angles are its \
                 means over the beds ± their standard deviation over the beds. Parameters:\n",
                best.index,
                c.candidates.len(),
                c.seeds.len()
            );
        }
    }
    let _ = writeln!(s, "| parameter | value |\n|---|---|");
    for (k, v) in &best.parameters {
        let _ = writeln!(s, "| {k} | {v} |");
    }
    let searched = evals.iter().filter(|e| e.phase.in_search()).count();
    let why = search_end_words(cal, stopped);
    let _ = writeln!(s, "\nThe search ended after {searched} evaluations: {why}.");
    let _ = writeln!(
        s,
        "\n## Per operating point\n\n| point | plot | rpm | measured (deg) | simulated (deg) | \
         abs. error (deg) |\n|---|---|---|---|---|---|"
    );
    for (p, (a, sd)) in cal.points.iter().zip(best.angles.iter().zip(&best.stds)) {
        let meas = match p.measured_std_deg {
            Some(sd) => format!("{:.2} ± {sd:.2}", p.measured_mean_deg),
            None => format!("{:.2}", p.measured_mean_deg),
        };
        let sim = match (a, sd) {
            (Some(a), Some(sd)) => format!("{a:.2} ± {sd:.2}"),
            (Some(a), None) => format!("{a:.2}"),
            _ => "failed".into(),
        };
        let _ = writeln!(
            s,
            "| {} | {} | {} | {meas} | {sim} | {} |",
            cell(&p.name),
            cell(&p.plot),
            p.rpm,
            opt(a.map(|a| (a - p.measured_mean_deg).abs()), 2)
        );
    }
    let _ = writeln!(
        s,
        "\n## Per plot\n\n| plot | points | MAE (deg) |\n|---|---|---|"
    );
    let by_plot = mae_by_plot(cal, best);
    for (k, v) in &by_plot {
        let n = cal.points.iter().filter(|p| &p.plot == k).count();
        let _ = writeln!(s, "| {} | {n} | {v:.2} |", cell(k));
    }
    let measured = best.angles.iter().filter(|a| a.is_some()).count();
    if measured == cal.points.len() {
        let _ = writeln!(
            s,
            "\nOverall MAE: {} deg over {} points.",
            opt(best.mae_deg, 2),
            cal.points.len()
        );
    } else {
        let _ = writeln!(
            s,
            "\nNo material fitted: {} of {} points failed in the best evaluation (MAE {} deg \
             over the {measured} measured).",
            cal.points.len() - measured,
            cal.points.len(),
            opt(best.mae_deg, 2)
        );
    }
    if let Some(c) = confirmation {
        confirmation_markdown(&mut s, c, cal.solver.weight_by_std);
    }
    let _ = writeln!(s, "\n## Noise of the objective near the best point\n");
    match noise_near_best(evals, best) {
        Some(nz) => {
            let _ = writeln!(
                s,
                "{} evaluations of the search lie within {NOISE_RADIUS} of the best point in \
                 every coordinate of the unit search cube (1 % of each range, log range for \
                 rolling friction). Their MAE is {:.2} ± {:.2} deg (from {:.2} to {:.2}): \
                 nearly the same coefficients score that differently because the drum is \
                 chaotic. The best MAE is the lowest such draw; a rerun from another bed, or a \
                 longer search, should expect about {:.2} deg at these coefficients. A lower \
                 noise needs longer measurement per point (`measure_s`) or more points, not \
                 more evaluations.",
                nz.count, nz.mean_deg, nz.std_deg, nz.range_deg.0, nz.range_deg.1, nz.mean_deg
            );
        }
        None => {
            let _ = writeln!(
                s,
                "Fewer than 3 evaluations lie within {NOISE_RADIUS} of the best point in every \
                 coordinate of the unit search cube: the search did not sample the noise there."
            );
        }
    }
    s
}

/// Why the search ended, in words (mae.md, report.html).
pub fn search_end_words(cal: &Calibration, stopped: &SearchEnd) -> String {
    match stopped {
        SearchEnd::Budget => "its budget was spent".to_string(),
        SearchEnd::Converged => format!(
            "its last evaluations lay within {} of its best point in every unit-cube \
             coordinate (`[solver] x_tolerance`)",
            cal.solver.x_tolerance
        ),
        SearchEnd::Tolerance => "the optimizer's own test ended it (Nelder–Mead: the simplex \
                                 costs agreed within `tolerance_deg`)"
            .to_string(),
        SearchEnd::Iterations => "the optimizer ran its most iterations".to_string(),
        SearchEnd::Gain => format!(
            "the model expected less than {} deg of improvement from another evaluation \
             (`[solver] min_gain_deg`)",
            cal.solver.min_gain_deg
        ),
        SearchEnd::Other(why) => why.clone(),
    }
}

fn confirmation_markdown(s: &mut String, c: &Confirmation, weighted: bool) {
    let seeds: Vec<String> = c.seeds.iter().map(|x| x.to_string()).collect();
    let _ = writeln!(
        s,
        "\n## Confirmation on more beds\n\nThe {} best distinct points of the search, simulated \
         again from beds filled with seeds {} (the search's first). The choice is the lowest {} \
         of the angles averaged over the beds (a failure on any bed is penalized).\n",
        c.candidates.len(),
        seeds.join(", "),
        if weighted {
            "score (the objective: each point's error weighted by 1/std, `weight_by_std`)"
        } else {
            "MAE"
        }
    );
    let _ = write!(s, "| evaluation | parameters |");
    for x in &seeds {
        let _ = write!(s, " MAE bed {x} (deg) |");
    }
    let score_head = if weighted {
        " score of the mean angles (deg) |"
    } else {
        ""
    };
    let _ = writeln!(
        s,
        " mean ± std (deg) | MAE of the mean angles (deg) |{score_head}\n|---|---|{}---|---|{}",
        "---|".repeat(seeds.len()),
        if weighted { "---|" } else { "" }
    );
    for (i, k) in c.candidates.iter().enumerate() {
        let params: Vec<String> = k
            .parameters
            .iter()
            .map(|(n, v)| format!("{n} = {v:.4e}"))
            .collect();
        let mark = if i == c.chosen { " **chosen**" } else { "" };
        let _ = write!(s, "| {}{mark} | {} |", k.evaluation, params.join(", "));
        for m in &k.mae_deg_by_bed {
            let _ = write!(s, " {} |", opt(*m, 2));
        }
        let _ = write!(
            s,
            " {} | {} |",
            mean_std(&k.mae_deg_by_bed),
            opt(k.mae_deg, 2)
        );
        if weighted {
            let _ = write!(s, " {:.2} |", k.score_deg);
        }
        s.push('\n');
    }
    let first = &c.candidates[0];
    let _ = writeln!(
        s,
        "\nThe search's best, evaluation {}, had an MAE of {} deg on its bed and {} on average \
         over the beds: the bed-by-bed spread is the noise that one simulation carries.",
        first.evaluation,
        opt(first.mae_deg_by_bed[0], 2),
        mean_std(&first.mae_deg_by_bed)
    );
}

/// `mean ± std` of the values present (std only with two or more), or `-`.
fn mean_std(x: &[Option<f64>]) -> String {
    let v: Vec<f64> = x.iter().flatten().copied().collect();
    if v.is_empty() {
        return "-".into();
    }
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    if v.len() < 2 {
        return format!("{m:.2}");
    }
    let sd = (v.iter().map(|a| (a - m).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
    format!("{m:.2} ± {sd:.2}")
}

/// A CSV table in memory, written atomically by [`csv_finish`].
fn csv_start() -> csv::Writer<Vec<u8>> {
    csv::Writer::from_writer(Vec::new())
}

/// Writes the table of `w` to `path` atomically.
fn csv_finish(w: csv::Writer<Vec<u8>>, path: &Path) -> Result<(), ReportError> {
    let bytes = w.into_inner().map_err(|e| ReportError::Io {
        path: path.to_path_buf(),
        source: e.into_error(),
    })?;
    Ok(write_atomic(path, &bytes)?)
}

fn mae_csv(cal: &Calibration, best: &Evaluation, path: &Path) -> Result<(), ReportError> {
    let at = csv_at(path);
    let mut w = csv_start();
    w.write_record([
        "point",
        "plot",
        "kind",
        "geometry",
        "fill_percent",
        "moisture_percent",
        "rpm",
        "measured_mean_deg",
        "measured_std_deg",
        "simulated_deg",
        "simulated_std_deg",
        "abs_error_deg",
    ])
    .map_err(&at)?;
    for (p, (a, sd)) in cal.points.iter().zip(best.angles.iter().zip(&best.stds)) {
        let f = |x: Option<f64>| x.map_or(String::new(), |v| v.to_string());
        w.write_record([
            p.name.clone(),
            p.plot.clone(),
            format!("{:?}", p.kind).to_lowercase(),
            p.geometry.name.clone(),
            f(p.fill_percent),
            p.moisture_percent.to_string(),
            p.rpm.to_string(),
            p.measured_mean_deg.to_string(),
            f(p.measured_std_deg),
            f(*a),
            f(*sd),
            f(a.map(|a| (a - p.measured_mean_deg).abs())),
        ])
        .map_err(&at)?;
    }
    csv_finish(w, path)
}

fn evaluations_csv(
    cal: &Calibration,
    evals: &[Evaluation],
    path: &Path,
) -> Result<(), ReportError> {
    let at = csv_at(path);
    let mut w = csv_start();
    let mut head = vec!["index".to_string(), "phase".into()];
    head.extend(cal.parameters.iter().map(|p| p.name().to_string()));
    head.extend([
        "score_deg".into(),
        "mae_deg".into(),
        "reused".into(),
        "wall_s".into(),
        "bed_seed".into(),
    ]);
    head.extend(cal.points.iter().map(|p| format!("angle:{}", p.name)));
    w.write_record(&head).map_err(&at)?;
    for e in evals {
        let mut row = vec![e.index.to_string(), format!("{:?}", e.phase).to_lowercase()];
        row.extend(
            cal.parameters
                .iter()
                .map(|p| e.parameters[p.name()].to_string()),
        );
        row.extend([
            e.score_deg.to_string(),
            e.mae_deg.map_or(String::new(), |v| v.to_string()),
            e.reused.to_string(),
            format!("{:.3}", e.wall_s),
            e.bed_seed.map_or(String::new(), |v| v.to_string()),
        ]);
        row.extend(
            e.angles
                .iter()
                .map(|a| a.map_or(String::new(), |v| v.to_string())),
        );
        w.write_record(&row).map_err(&at)?;
    }
    csv_finish(w, path)
}

/// The sensitivity note as Markdown.
pub fn sensitivity_markdown(cal: &Calibration, s: &Sensitivity) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "# Sensitivity near the optimum ({})\n\nEach parameter is moved by ± {} of its search \
         range (log range for rolling friction) around the best point, the others held; the \
         table gives simulated angle at the upper value minus at the lower one, degrees. A \
         parameter is determined when it moves some angle by more than max({MIN_EFFECT_DEG} \
         deg, 2 x the standard error of that point's simulated mean).\n",
        cal.name, cal.solver.sensitivity_step
    );
    let _ = write!(out, "| parameter | low | high |");
    for p in &cal.points {
        let _ = write!(out, " {} |", cell(&p.name));
    }
    let _ = writeln!(out, " determined |");
    let _ = writeln!(out, "|---|---|---|{}---|", "---|".repeat(cal.points.len()));
    for (r, d) in s.rows.iter().zip(&s.determined) {
        let _ = write!(out, "| {} | {} | {} |", r.parameter, r.low, r.high);
        for c in &r.angle_change_deg {
            let _ = write!(out, " {} |", opt(*c, 2));
        }
        let _ = writeln!(out, " {} |", if *d { "yes" } else { "**no**" });
    }
    let _ = write!(out, "| noise (std. error) | | |");
    for n in &s.noise_deg {
        let _ = write!(out, " {n:.2} |");
    }
    let _ = writeln!(out, " |");
    if s.warnings.is_empty() {
        let _ = writeln!(out, "\nEvery fitted parameter is determined by the data.");
    } else {
        let _ = writeln!(out, "\n## Warnings\n");
        for w in &s.warnings {
            let _ = writeln!(out, "- {w}");
        }
    }
    out
}

type DrawResult<'a> = Result<(), Box<dyn std::error::Error + 'a>>;

/// Measured angle (with error bars) and simulated angle over rpm, one panel per plot group.
pub fn plot_angles(cal: &Calibration, best: &Evaluation, path: &Path) -> Result<(), ReportError> {
    let mut groups: BTreeMap<&str, Vec<usize>> = BTreeMap::new();
    for (i, p) in cal.points.iter().enumerate() {
        groups.entry(&p.plot).or_default().push(i);
    }
    let cols = groups.len().min(3);
    let rows = groups.len().div_ceil(cols);
    let (w, h) = (460 * cols as u32, 380 * rows as u32);
    crate::plot::png(path, w, h, |root| -> DrawResult {
        let panels = root.split_evenly((rows, cols));
        for (panel, (name, idx)) in panels.iter().zip(&groups) {
            let mut lo = f64::INFINITY;
            let mut hi = f64::NEG_INFINITY;
            let (mut rmin, mut rmax) = (f64::INFINITY, f64::NEG_INFINITY);
            for &i in idx {
                let p = &cal.points[i];
                let sd = p.measured_std_deg.unwrap_or(0.0);
                lo = lo.min(p.measured_mean_deg - sd);
                hi = hi.max(p.measured_mean_deg + sd);
                if let Some(a) = best.angles[i] {
                    lo = lo.min(a);
                    hi = hi.max(a);
                }
                rmin = rmin.min(p.rpm);
                rmax = rmax.max(p.rpm);
            }
            let pad = ((hi - lo) * 0.15).max(1.0);
            let rpad = ((rmax - rmin) * 0.1).max(1.0);
            let mut chart = ChartBuilder::on(panel)
                .caption(*name, ("sans-serif", 18))
                .margin(12)
                .x_label_area_size(40)
                .y_label_area_size(50)
                .build_cartesian_2d((rmin - rpad)..(rmax + rpad), (lo - pad)..(hi + pad))?;
            chart
                .configure_mesh()
                .x_desc("drum speed (rpm)")
                .y_desc("angle (deg)")
                .label_style(("sans-serif", 13))
                .draw()?;
            let mut pts: Vec<(f64, f64, f64)> = idx
                .iter()
                .map(|&i| {
                    let p = &cal.points[i];
                    (
                        p.rpm,
                        p.measured_mean_deg,
                        p.measured_std_deg.unwrap_or(0.0),
                    )
                })
                .collect();
            pts.sort_by(|a, b| a.0.total_cmp(&b.0));
            chart
                .draw_series(pts.iter().map(|&(x, m, s)| {
                    ErrorBar::new_vertical(x, m - s, m, m + s, BLACK.filled(), 8)
                }))?
                .label("measured (mean ± std)")
                .legend(|(x, y)| Circle::new((x + 10, y), 4, BLACK.filled()));
            let mut sim: Vec<(f64, f64)> = idx
                .iter()
                .filter_map(|&i| best.angles[i].map(|a| (cal.points[i].rpm, a)))
                .collect();
            sim.sort_by(|a, b| a.0.total_cmp(&b.0));
            chart
                .draw_series(LineSeries::new(sim.iter().copied(), RED.stroke_width(2)))?
                .label("simulated")
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RED.stroke_width(2)));
            chart.draw_series(
                sim.iter()
                    .map(|&(x, y)| Circle::new((x, y), 4, RED.filled())),
            )?;
            crate::plot::legend(&mut chart, SeriesLabelPosition::UpperLeft)?;
        }
        Ok(())
    })?;
    Ok(())
}

/// The score of every evaluation and the running best.
pub fn plot_objective(evals: &[Evaluation], path: &Path) -> Result<(), ReportError> {
    let used: Vec<&Evaluation> = evals.iter().filter(|e| e.phase.in_search()).collect();
    let n = used.len().max(1) as f64;
    let ymax = used
        .iter()
        .map(|e| e.score_deg)
        .fold(1.0f64, f64::max)
        .min(used.iter().map(|e| e.score_deg).fold(0.0, f64::max) * 1.1 + 0.5);
    crate::plot::png(path, 800, 480, |root| -> DrawResult {
        let mut chart = ChartBuilder::on(&root)
            .caption("objective over evaluations", ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(55)
            .build_cartesian_2d(0.0..n + 1.0, 0.0..ymax)?;
        chart
            .configure_mesh()
            .x_desc("evaluation")
            .x_label_formatter(&|x| format!("{x:.0}"))
            .y_desc("score: mean absolute error (deg)")
            .label_style(("sans-serif", 13))
            .draw()?;
        let colour = |e: &Evaluation| match e.phase {
            Phase::Design => BLUE,
            Phase::Prior => GREEN,
            _ => BLACK,
        };
        chart
            .draw_series(used.iter().enumerate().map(|(i, e)| {
                Circle::new(
                    ((i + 1) as f64, e.score_deg.min(ymax)),
                    4,
                    colour(e).filled(),
                )
            }))?
            .label("evaluation (blue: initial design)")
            .legend(|(x, y)| Circle::new((x + 10, y), 4, BLACK.filled()));
        let mut best = f64::INFINITY;
        let running: Vec<(f64, f64)> = used
            .iter()
            .enumerate()
            .map(|(i, e)| {
                best = best.min(e.score_deg);
                ((i + 1) as f64, best.min(ymax))
            })
            .collect();
        chart
            .draw_series(LineSeries::new(running, RED.stroke_width(2)))?
            .label("best so far")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RED.stroke_width(2)));
        crate::plot::legend(&mut chart, SeriesLabelPosition::MiddleRight)?;
        Ok(())
    })?;
    Ok(())
}

/// The fitted material: `cal`'s with `best`'s parameters, named `<material>_calibrated`.
fn write_material(cal: &Calibration, best: &Evaluation, p: &Path) -> Result<(), ReportError> {
    let values: Vec<f64> = cal
        .parameters
        .iter()
        .map(|q| best.parameters[q.name()])
        .collect();
    let space = Space {
        parameters: cal.parameters.clone(),
    };
    let mut fitted = space.material(&cal.material, &values);
    fitted.name = format!("{}_calibrated", cal.material.name);
    let header = format!(
        "# {} calibrated by `drumcal calibrate {}`: {}; MAE {} deg.\n",
        cal.material.name,
        cal.file.display(),
        cal.parameters
            .iter()
            .map(|q| format!("{} = {}", q.name(), best.parameters[q.name()]))
            .collect::<Vec<_>>()
            .join(", "),
        opt(best.mae_deg, 2)
    );
    Ok(write_atomic(p, (header + &fitted.to_toml()).as_bytes())?)
}

/// `text` as a Markdown table cell: its `|` escaped (a point named `a | b` stays one cell).
pub fn cell(text: &str) -> String {
    text.replace('|', "\\|")
}

/// Writes every output; returns the files.
pub fn write_all(cal: &Calibration, o: &Outcome, dir: &Path) -> Result<Vec<PathBuf>, ReportError> {
    let mut files = Vec::new();
    let best = &o.best;
    let reused = o.evaluations.iter().filter(|e| e.reused).count();
    let json = CalibrationJson {
        parameters: &best.parameters,
        // No fit to give an error of when some point failed.
        mae_deg: best.mae_deg.filter(|_| best.errors.is_empty()),
        mae_by_plot: mae_by_plot(cal, best),
        failed_points: &best.errors,
        evaluations: o.evaluations.len(),
        evaluations_computed: o.evaluations.len() - reused,
        evaluations_reused: reused,
        search_stopped: (o.stopped != SearchEnd::Budget).then_some(o.stopped.name()),
        wall_s: o.wall_s,
        confirmation: o.confirmation.as_ref(),
        method: cal.solver.method.name(),
        at_bound: &o.at_bound,
        uncertainty: o.uncertainty.as_ref().map(|u| &u.intervals),
        uncertainty_given_others: o.uncertainty.as_ref().map(|u| &u.intervals_given_others),
        correlation: o.uncertainty.as_ref().map(|u| &u.correlation),
        identifiability: o.uncertainty.as_ref().map(|u| &u.identifiability),
        uncertainty_model: o.uncertainty.as_ref().map(|u| UncertaintyModel {
            misfit_margin: u.misfit_margin,
            best_misfit: u.best_misfit,
            best_predicted_deg: u.best_predicted_deg,
            definition: &u.definition,
        }),
    };
    let p = dir.join("calibration.json");
    let text = serde_json::to_string_pretty(&json).expect("serialisable") + "\n";
    write_atomic(&p, text.as_bytes())?;
    files.push(p);
    let p = dir.join("material.toml");
    if best.errors.is_empty() {
        write_material(cal, best, &p)?;
        files.push(p);
    } else if p.exists() {
        // An earlier run's fit would read as this one's.
        std::fs::remove_file(&p).map_err(io_at(&p))?;
    }
    let p = dir.join("mae.md");
    let md = mae_markdown(
        cal,
        best,
        &o.evaluations,
        o.confirmation.as_ref(),
        &o.stopped,
    );
    write_atomic(&p, md.as_bytes())?;
    files.push(p);
    let p = dir.join("mae.csv");
    mae_csv(cal, best, &p)?;
    files.push(p);
    let p = dir.join("evaluations.csv");
    evaluations_csv(cal, &o.evaluations, &p)?;
    files.push(p);
    let p = dir.join("angles.png");
    plot_angles(cal, best, &p)?;
    files.push(p);
    let p = dir.join("objective.png");
    plot_objective(&o.evaluations, &p)?;
    files.push(p);
    if let Some(s) = &o.sensitivity {
        let p = dir.join("sensitivity.md");
        write_atomic(&p, sensitivity_markdown(cal, s).as_bytes())?;
        files.push(p);
    }
    let p = dir.join("report.html");
    write_atomic(&p, super::html::report(cal, o)?.as_bytes())?;
    files.push(p);
    Ok(files)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn eval(index: usize, phase: Phase, unit: [f64; 2], mae: f64) -> Evaluation {
        Evaluation {
            index,
            phase,
            unit: unit.to_vec(),
            parameters: BTreeMap::new(),
            angles: vec![],
            stds: vec![],
            stderrs: vec![],
            samples: vec![],
            score_deg: mae,
            mae_deg: Some(mae),
            reused: false,
            wall_s: 0.0,
            errors: vec![],
            bed_seed: None,
        }
    }

    #[test]
    fn an_undetermined_parameter_names_the_point_and_samples_that_would_determine_it() {
        // Point 1 has the larger change but point 2 the larger change over its noise; point 0
        // moves by less than MIN_EFFECT_DEG, where no sample count helps.
        let changes = [Some(0.15), Some(0.9), Some(0.6), None];
        let noise = [0.01, 0.6, 0.2, 0.1];
        let samples = [20, 5, 10, 10];
        let c = closest_point(&changes, &noise, &samples).unwrap();
        assert_eq!(c.point, 2);
        // 10 samples at 0.2 deg; 0.3 deg needs 10 x (0.4 / 0.6)^2 = 4.44, so 5.
        assert_eq!(c.samples_needed, 5);
        // A change of exactly twice the noise breaks even: one sample more than the count.
        let c = closest_point(&[Some(0.8)], &[0.4], &[9]).unwrap();
        assert_eq!(c.samples_needed, 10);
        assert_eq!(
            closest_point(&[Some(0.19), None], &[0.01, 0.1], &[5, 5]),
            None
        );

        let text = "material = \"dry\"\n[[experiment]]\nname = \"slow\"\ndrum = { configuration \
                    = \"0L+0I\", diameter_m = 0.2, length_m = 0.05 }\nfill = 0.15\nrpm = 5.0\n\
                    measured = { mean_deg = 30.0 }\n[[experiment]]\nname = \"fast\"\ndrum = { \
                    configuration = \"0L+0I\", diameter_m = 0.2, length_m = 0.05 }\nfill = 0.15\n\
                    rpm = 15.0\nmeasured = { mean_deg = 35.0 }\n[parameters]\n\
                    sliding_friction_pp = { min = 0.1, max = 0.8 }\n\
                    rolling_friction_pp = { min = 1e-6, max = 3e-4 }\n";
        let f: crate::config::calibration::CalibrationFile =
            crate::config::parse_toml(text, "<test>").unwrap();
        let cal = f.resolve(Path::new("t.toml")).unwrap();
        let row = |name: &str, changes: [f64; 2]| SensitivityRow {
            parameter: name.into(),
            low: 0.4,
            high: 0.5,
            angle_change_deg: changes.map(Some).to_vec(),
        };
        let s = sensitivity_from(
            vec![
                row("sliding_friction_pp", [2.0, 0.1]),
                row("rolling_friction_pp", [0.1, 0.5]),
            ],
            &[0.3, 0.5],
            &[8, 8],
            &cal,
        );
        assert_eq!(s.determined, [true, false]);
        assert_eq!(s.warnings.len(), 1);
        let w = &s.warnings[0];
        // 8 samples at 0.5 deg; 0.25 deg needs 8 x (1.0 / 0.5)^2 = 32, so 33.
        assert!(w.starts_with("rolling_friction_pp:"), "{w}");
        assert!(w.contains("closest is fast (+0.50 deg"), "{w}");
        assert!(w.contains("about 33 samples"), "{w}");
        assert!(w.contains("instead of 8"), "{w}");
        let s = sensitivity_from(
            vec![row("rolling_friction_pp", [0.1, -0.15])],
            &[0.3, 0.5],
            &[8, 8],
            &cal,
        );
        assert!(
            s.warnings[0].contains("no point moves it by more than 0.2 deg"),
            "{}",
            s.warnings[0]
        );
    }

    #[test]
    fn every_output_is_written_whole_or_not_at_all() {
        let text = "material = \"dry\"\n[[experiment]]\ndrum = { configuration = \"0L+0I\", \
                    diameter_m = 0.2, length_m = 0.05 }\nfill = 0.15\nrpm = 10.0\nmeasured = \
                    { mean_deg = 30.0 }\n[parameters]\nsliding_friction_pp = { min = 0.1, max \
                    = 0.8 }\n";
        let f: crate::config::calibration::CalibrationFile =
            crate::config::parse_toml(text, "<test>").unwrap();
        let cal = f.resolve(Path::new("t.toml")).unwrap();
        let mut best = eval(1, Phase::Design, [0.5, 0.5], 0.4);
        best.parameters = BTreeMap::from([("sliding_friction_pp".into(), 0.45)]);
        best.angles = vec![Some(30.4)];
        best.stds = vec![Some(0.5)];
        best.samples = vec![10];
        let row = SensitivityRow {
            parameter: "sliding_friction_pp".into(),
            low: 0.4,
            high: 0.5,
            angle_change_deg: vec![Some(1.0)],
        };
        let o = Outcome {
            name: "t".into(),
            best: best.clone(),
            evaluations: vec![best],
            sensitivity: Some(sensitivity_from(vec![row], &[0.1], &[10], &cal)),
            confirmation: None,
            stopped: SearchEnd::Budget,
            wall_s: 1.0,
            files: Vec::new(),
            at_bound: Vec::new(),
            uncertainty: None,
            frames: vec![None],
        };
        let dir = tempfile::tempdir().unwrap();
        let files = write_all(&cal, &o, dir.path()).unwrap();
        assert_eq!(files.len(), 9);
        for f in &files {
            // A write that fails (here: its temporary cannot be made) leaves the file of the
            // run before whole, where a direct write would have truncated it first.
            let before = std::fs::read(f).unwrap();
            let tmp = crate::output::safe::temporary_of(f);
            std::fs::create_dir(&tmp).unwrap();
            let e = write_all(&cal, &o, dir.path()).unwrap_err().to_string();
            assert!(e.contains(&f.display().to_string()), "{e}");
            assert_eq!(std::fs::read(f).unwrap(), before, "{}", f.display());
            std::fs::remove_dir(&tmp).unwrap();
        }
        let names: Vec<String> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        assert!(names.iter().all(|n| !n.starts_with('.')), "{names:?}");
    }

    #[test]
    fn noise_near_best_takes_the_search_evaluations_within_the_radius_only() {
        let best = eval(4, Phase::Solver, [0.5, 0.5], 1.0);
        let evals = vec![
            eval(1, Phase::Design, [0.9, 0.1], 0.1),     // far: excluded
            eval(2, Phase::Solver, [0.505, 0.495], 2.0), // near
            eval(3, Phase::Solver, [0.5, 0.52], 0.2),    // 0.02 off in one coordinate
            best.clone(),
            eval(5, Phase::Solver, [0.495, 0.509], 3.0), // near
            eval(6, Phase::Sensitivity, [0.5, 0.5], 0.0), // not part of the search
        ];
        let nz = noise_near_best(&evals, &best).expect("three near evaluations");
        assert_eq!(nz.count, 3);
        assert!((nz.mean_deg - 2.0).abs() < 1e-12);
        assert!((nz.std_deg - 1.0).abs() < 1e-12, "sample std of 1, 2, 3");
        assert_eq!(nz.range_deg, (1.0, 3.0));
        assert!(
            noise_near_best(&evals[..4], &best).is_none(),
            "only two near"
        );
    }
}
