//! The calibration objective as an argmin `CostFunction` over the unit cube: for a parameter
//! vector, every operating point is simulated (in parallel) from its settled bed, measured with
//! the photo pipeline, and scored by the mean absolute error in degrees. Failures are
//! penalized and logged, never raised; the evaluation budget is enforced here.

use std::collections::{BTreeMap, HashMap};
use std::io::Write;
use std::sync::Mutex;
use std::time::Instant;

use argmin::core::{CostFunction, Error};
use indicatif::ProgressBar;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::config::Calibration;
use super::point::{self, PointResult};
use super::space::Space;
use super::store::{Store, StoredPoint};
use crate::drum::fill::SettledBed;

/// What an evaluation was for.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Phase {
    /// The space-filling initial design.
    Design,
    /// Asked for by the optimizer.
    Solver,
    /// Around the optimum, for the sensitivity note (outside the budget).
    Sensitivity,
    /// A best candidate of the search on another settled bed (outside the budget).
    Confirm,
}

impl Phase {
    /// Part of the search: counts against the budget and may be its best.
    pub fn in_search(self) -> bool {
        matches!(self, Phase::Design | Phase::Solver)
    }
}

/// One evaluation of the objective.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Evaluation {
    /// 1-based, in the order evaluated.
    pub index: usize,
    /// Why it was evaluated.
    pub phase: Phase,
    /// Unit-cube coordinates.
    pub unit: Vec<f64>,
    /// Parameter values.
    pub parameters: BTreeMap<String, f64>,
    /// Simulated angle per operating point (`None`: failed).
    pub angles: Vec<Option<f64>>,
    /// Simulated standard deviation per operating point.
    pub stds: Vec<Option<f64>>,
    /// Frames or passes measured per point.
    pub samples: Vec<usize>,
    /// The score the optimizer sees (weighted MAE with penalties), degrees.
    pub score_deg: f64,
    /// Plain mean absolute error over the points that worked, degrees (`None`: none did).
    pub mae_deg: Option<f64>,
    /// Every point came from the store.
    pub reused: bool,
    /// Wall time of the points computed now, s.
    pub wall_s: f64,
    /// Errors of failed points, `point: message`.
    pub errors: Vec<String>,
    /// Fill seed of the beds when they are not the search's (`[simulation] seed`): the
    /// confirmation's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bed_seed: Option<u64>,
}

/// Prints a line above the progress bar, or on stderr when the bar is hidden (not a terminal).
pub fn say(pb: &ProgressBar, msg: String) {
    if pb.is_hidden() {
        eprintln!("{msg}");
    } else {
        pb.println(msg);
    }
}

/// The error that ends a solver run when the budget is spent.
#[derive(Debug, thiserror::Error)]
#[error("evaluation budget of {0} spent")]
pub struct BudgetSpent(pub usize);

/// The error that ends a solver run when the search has closed in on a point (see
/// `[solver] x_tolerance`).
#[derive(Debug, thiserror::Error)]
#[error(
    "converged: the last {window} evaluations lie within {tolerance} of the best point in \
     every unit-cube coordinate"
)]
pub struct Converged {
    /// Evaluations looked at.
    pub window: usize,
    /// The tolerance, unit-cube coordinates.
    pub tolerance: f64,
}

/// Whether the last `window` of the evaluations `search` (in order) all lie within `tol` of
/// the best of them (the first of equal scores) in every unit-cube coordinate; false while
/// fewer than `window` were made, and with `tol` or `window` 0.
pub fn closed_in(search: &[&Evaluation], window: usize, tol: f64) -> bool {
    if tol <= 0.0 || window == 0 || search.len() < window {
        return false;
    }
    let best = search
        .iter()
        .min_by(|a, b| a.score_deg.total_cmp(&b.score_deg))
        .expect("not empty");
    search[search.len() - window..].iter().all(|e| {
        e.unit
            .iter()
            .zip(&best.unit)
            .all(|(a, b)| (a - b).abs() <= tol)
    })
}

/// Settled beds, one per operating point, each with its cache key.
pub type Beds = Vec<(SettledBed, String)>;

/// The objective; shared by reference with argmin.
pub struct Objective<'a> {
    /// The calibration.
    pub cal: &'a Calibration,
    /// Search space.
    pub space: Space,
    /// Bed sets: the search's first, then the confirmation's, with their fill seeds.
    beds: Vec<(Option<u64>, Beds)>,
    store: Store,
    log: Mutex<Vec<Evaluation>>,
    memo: Mutex<HashMap<Vec<u64>, f64>>,
    log_file: Mutex<Option<std::fs::File>>,
    progress: ProgressBar,
}

/// Score of simulated angles against the measurements: (score with penalties, plain MAE).
pub fn score(cal: &Calibration, angles: &[Option<f64>]) -> (f64, Option<f64>) {
    let (mut num, mut den, mut plain, mut ok) = (0.0, 0.0, 0.0, 0usize);
    for (p, a) in cal.points.iter().zip(angles) {
        let w = if cal.solver.weight_by_std {
            1.0 / p.measured_std_deg.unwrap_or(1.0).max(0.1)
        } else {
            1.0
        };
        let d = match a {
            Some(a) => {
                let d = (a - p.measured_mean_deg).abs();
                plain += d;
                ok += 1;
                d
            }
            None => cal.solver.penalty_deg,
        };
        num += w * d;
        den += w;
    }
    (num / den, (ok > 0).then(|| plain / ok as f64))
}

impl<'a> Objective<'a> {
    /// The objective of `cal`, with settled `beds` (one per point, with its cache key), the
    /// `store`, appending every evaluation to `log_path` (JSON lines).
    pub fn new(
        cal: &'a Calibration,
        beds: Beds,
        store: Store,
        log_path: Option<&std::path::Path>,
        progress: ProgressBar,
    ) -> std::io::Result<Self> {
        let log_file = match log_path {
            Some(p) => Some(std::fs::File::create(p)?),
            None => None,
        };
        Ok(Objective {
            cal,
            space: Space {
                parameters: cal.parameters.clone(),
            },
            beds: vec![(None, beds)],
            store,
            log: Mutex::new(Vec::new()),
            memo: Mutex::new(HashMap::new()),
            log_file: Mutex::new(log_file),
            progress,
        })
    }

    /// Evaluations so far, in order.
    pub fn evaluations(&self) -> Vec<Evaluation> {
        self.log.lock().expect("log lock").clone()
    }

    /// Evaluations that count against the budget (design and solver).
    pub fn budget_used(&self) -> usize {
        self.log
            .lock()
            .expect("log lock")
            .iter()
            .filter(|e| e.phase.in_search())
            .count()
    }

    /// The best evaluation so far (design and solver).
    pub fn best(&self) -> Option<Evaluation> {
        self.log
            .lock()
            .expect("log lock")
            .iter()
            .filter(|e| e.phase.in_search())
            .min_by(|a, b| a.score_deg.total_cmp(&b.score_deg))
            .cloned()
    }

    /// Whether the last `window` search evaluations all lie within `[solver] x_tolerance`
    /// of the best search evaluation in every unit-cube coordinate (false while fewer were
    /// made, or with the tolerance 0).
    pub fn converged(&self, window: usize) -> bool {
        let log = self.log.lock().expect("log lock");
        let search: Vec<&Evaluation> = log.iter().filter(|e| e.phase.in_search()).collect();
        closed_in(&search, window, self.cal.solver.x_tolerance)
    }

    /// Adds a set of beds (one per point, with its cache key) filled with `seed`; returns the
    /// index to evaluate on.
    pub fn add_beds(&mut self, seed: u64, beds: Beds) -> usize {
        assert_eq!(beds.len(), self.cal.points.len(), "one bed per point");
        self.beds.push((Some(seed), beds));
        self.beds.len() - 1
    }

    /// Evaluates unit-cube point `u` (clamped into the cube) on the search's beds: every
    /// operating point from the store or simulated now. Distinct parameter vectors are
    /// evaluated once per run.
    pub fn evaluate(&self, u: &[f64], phase: Phase) -> Evaluation {
        self.evaluate_on(u, phase, 0)
    }

    /// [`Objective::evaluate`] on bed set `set` (0: the search's; see [`Objective::add_beds`]).
    pub fn evaluate_on(&self, u: &[f64], phase: Phase, set: usize) -> Evaluation {
        let (bed_seed, beds) = &self.beds[set];
        let values = self.space.values(u);
        let trial = self.space.material(&self.cal.material, &values);
        let parameters: BTreeMap<String, f64> = self
            .space
            .parameters
            .iter()
            .map(|p| p.name.clone())
            .zip(values.iter().copied())
            .collect();
        let t0 = Instant::now();
        let results: Vec<(PointResult, bool)> = self
            .cal
            .points
            .par_iter()
            .zip(beds)
            .map(|(p, (bed, bed_key))| {
                let key = Store::key(p, &trial, &self.cal.simulation, bed_key);
                if let Some(s) = self.store.get(&key) {
                    return (s.result, true);
                }
                let r = point::simulate(
                    p,
                    &self.cal.material,
                    &trial,
                    bed,
                    &self.cal.simulation,
                    None,
                );
                let stored = StoredPoint {
                    key,
                    point: p.name.clone(),
                    parameters: parameters.clone(),
                    result: r.clone(),
                };
                if let Err(e) = self.store.put(&stored) {
                    say(
                        &self.progress,
                        format!("warning: could not store an evaluation: {e}"),
                    );
                }
                (r, false)
            })
            .collect();
        let angles: Vec<Option<f64>> = results.iter().map(|(r, _)| r.angle_deg).collect();
        let (score_deg, mae_deg) = score(self.cal, &angles);
        let errors = self
            .cal
            .points
            .iter()
            .zip(&results)
            .filter_map(|(p, (r, _))| r.error.as_ref().map(|e| format!("{}: {e}", p.name)))
            .collect::<Vec<_>>();
        let mut log = self.log.lock().expect("log lock");
        let e = Evaluation {
            index: log.len() + 1,
            phase,
            unit: u.iter().map(|x| x.clamp(0.0, 1.0)).collect(),
            parameters,
            angles,
            stds: results.iter().map(|(r, _)| r.std_deg).collect(),
            samples: results.iter().map(|(r, _)| r.samples).collect(),
            score_deg,
            mae_deg,
            reused: results.iter().all(|(_, reused)| *reused),
            wall_s: if results.iter().all(|(_, r)| *r) {
                0.0
            } else {
                t0.elapsed().as_secs_f64()
            },
            errors,
            bed_seed: *bed_seed,
        };
        for err in &e.errors {
            say(
                &self.progress,
                format!("evaluation {} penalized: {err}", e.index),
            );
        }
        if let Some(f) = self.log_file.lock().expect("log file lock").as_mut() {
            let _ = writeln!(f, "{}", serde_json::to_string(&e).expect("serialisable"));
        }
        log.push(e.clone());
        drop(log);
        if phase.in_search() {
            self.progress.set_position(self.budget_used() as u64);
            if let Some(b) = self.best() {
                self.progress.set_message(format!(
                    "best MAE {:.2} deg",
                    b.mae_deg.unwrap_or(b.score_deg)
                ));
            }
        }
        if self.progress.is_hidden() {
            // No bar (stderr is not a terminal: a log file, a batch job): a line each.
            let best = self.best().map_or(f64::NAN, |b| b.score_deg);
            eprintln!(
                "{}: evaluation {} ({:?}{}): score {:.2} deg, best {best:.2} deg, {:.0} s{}",
                self.cal.name,
                e.index,
                e.phase,
                if phase.in_search() {
                    format!(
                        ", {}/{} of the budget",
                        self.budget_used(),
                        self.cal.solver.evaluations
                    )
                } else {
                    String::new()
                },
                e.score_deg,
                e.wall_s,
                if e.reused { ", stored" } else { "" }
            );
        }
        e
    }

    fn memo_key(&self, u: &[f64]) -> Vec<u64> {
        self.space.values(u).iter().map(|v| v.to_bits()).collect()
    }
}

/// The objective by reference, as argmin takes it (the executor consumes its problem, and the
/// log must outlive a run that ends by spending the budget), with the number of evaluations
/// the convergence test looks at (`Objective::converged`).
pub struct Cost<'o, 'a>(pub &'o Objective<'a>, pub usize);

impl CostFunction for Cost<'_, '_> {
    type Param = Vec<f64>;
    type Output = f64;

    /// Score at `u` plus a penalty of `penalty_deg` per unit distance outside the cube (the
    /// simulation runs at the clamped point), so the simplex stays inside the bounds.
    fn cost(&self, u: &Self::Param) -> Result<f64, Error> {
        let o = self.0;
        let outside = Space::outside(u) * o.cal.solver.penalty_deg;
        let key = o.memo_key(u);
        if let Some(&s) = o.memo.lock().expect("memo lock").get(&key) {
            return Ok(s + outside);
        }
        if o.budget_used() >= o.cal.solver.evaluations {
            return Err(BudgetSpent(o.cal.solver.evaluations).into());
        }
        if o.converged(self.1) {
            return Err(Converged {
                window: self.1,
                tolerance: o.cal.solver.x_tolerance,
            }
            .into());
        }
        let s = o.evaluate(u, Phase::Solver).score_deg;
        o.memo.lock().expect("memo lock").insert(key, s);
        Ok(s + outside)
    }

    /// A population (the particle swarm) is evaluated in order, one vector after the other:
    /// the budget check, the memo of repeated vectors and the log order then do not depend on
    /// which thread finishes first, so a calibration is reproducible. Each evaluation still
    /// runs its operating points in parallel.
    fn parallelize(&self) -> bool {
        false
    }
}

impl Objective<'_> {
    /// Evaluates the initial design (counted in the budget, remembered for the solver).
    pub fn evaluate_design(&self, points: &[Vec<f64>]) -> Vec<f64> {
        points
            .iter()
            .map(|u| {
                let key = self.memo_key(u);
                if let Some(&s) = self.memo.lock().expect("memo lock").get(&key) {
                    return s;
                }
                let s = self.evaluate(u, Phase::Design).score_deg;
                self.memo.lock().expect("memo lock").insert(key, s);
                s
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn eval(unit: [f64; 2], score_deg: f64) -> Evaluation {
        Evaluation {
            index: 0,
            phase: Phase::Solver,
            unit: unit.to_vec(),
            parameters: BTreeMap::new(),
            angles: Vec::new(),
            stds: Vec::new(),
            samples: Vec::new(),
            score_deg,
            mae_deg: Some(score_deg),
            reused: false,
            wall_s: 0.0,
            errors: Vec::new(),
            bed_seed: None,
        }
    }

    #[test]
    fn the_search_has_closed_in_when_its_last_points_sit_at_its_best() {
        let far = eval([0.9, 0.1], 3.0);
        let best = eval([0.5, 0.5], 1.0);
        let near = |dx: f64, s: f64| eval([0.5 + dx, 0.5 - dx], s);
        let (a, b, c) = (near(0.004, 1.2), near(-0.008, 1.1), near(0.0095, 1.3));
        // The best inside the window and every other point of it within 0.01.
        assert!(closed_in(&[&far, &best, &a, &b, &c], 4, 0.01));
        // One coordinate 0.012 off.
        let off = near(0.012, 1.4);
        assert!(!closed_in(&[&far, &best, &a, &b, &off], 4, 0.01));
        // A window reaching back to the far point.
        assert!(!closed_in(&[&far, &best, &a, &b, &c], 5, 0.01));
        // Fewer evaluations than the window, the test off, an empty window.
        assert!(!closed_in(&[&best, &a], 3, 0.01));
        assert!(!closed_in(&[&far, &best, &a, &b, &c], 4, 0.0));
        assert!(!closed_in(&[&far, &best, &a, &b, &c], 0, 0.01));
        // The best may lie before the window: the window must sit around it.
        assert!(closed_in(&[&far, &best, &a, &b, &c], 3, 0.01));
        let lower_far = eval([0.1, 0.9], 0.5);
        assert!(!closed_in(&[&lower_far, &best, &a, &b, &c], 4, 0.01));
    }
}
