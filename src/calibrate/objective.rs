//! The calibration problem in argmin's shape: for a parameter vector (a point of the unit cube)
//! every operating point is simulated (in parallel) from its settled bed, measured with the
//! photo pipeline, and scored by the mean absolute error in degrees; failures are penalized,
//! never raised. [`Problem`] only computes; the evaluation store is a caching layer over it
//! ([`super::store::Cached`], the same [`Simulator`] trait), and the log, memo, budget and
//! observers are the search's ([`super::search`]).

use std::collections::BTreeMap;
use std::time::Instant;

use argmin::core::{CostFunction, Error};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::point::{self, PointResult};
use super::space::Space;
use crate::config::calibration::Calibration;
use crate::config::material::MaterialFile;
use crate::drum::fill::SettledBed;
use crate::drum::steady::RollingState;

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
    /// An earlier calibration's evaluation of the same simulations (`[solver] prior`),
    /// scored against this one's measurements (outside the budget: nothing is simulated).
    Prior,
}

impl Phase {
    /// Part of the search: may be its best, and is data of its model.
    pub fn in_search(self) -> bool {
        matches!(self, Phase::Design | Phase::Solver | Phase::Prior)
    }

    /// Counts against the budget.
    pub fn in_budget(self) -> bool {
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
    /// Standard error of each point's simulated mean angle over its correlated frames or
    /// passes, degrees (the noise of the angle; empty in logs from before it).
    #[serde(default)]
    pub stderrs: Vec<Option<f64>>,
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

#[cfg(test)]
impl Evaluation {
    /// A one-point evaluation for tests: at the cube's centre, angle 30 deg (3 samples), score
    /// and MAE 1 deg, 0.5 s, computed.
    pub(crate) fn fixture(index: usize, phase: Phase) -> Evaluation {
        Evaluation {
            index,
            phase,
            unit: vec![0.5],
            parameters: BTreeMap::new(),
            angles: vec![Some(30.0)],
            stds: vec![None],
            stderrs: vec![],
            samples: vec![3],
            score_deg: 1.0,
            mae_deg: Some(1.0),
            reused: false,
            wall_s: 0.5,
            errors: Vec::new(),
            bed_seed: None,
        }
    }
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

/// Settled beds, one per operating point, each with its cache key.
pub type Beds = Vec<(SettledBed, String)>;

/// A parameter vector ready to simulate.
#[derive(Clone, Debug)]
pub struct Trial {
    /// Unit-cube coordinates, clamped into the cube.
    pub unit: Vec<f64>,
    /// Parameter values by name.
    pub parameters: BTreeMap<String, f64>,
    /// The starting material with the values set.
    pub material: MaterialFile,
}

/// One operating point simulated (or looked up) at a trial.
#[derive(Clone, Debug)]
pub struct Simulated {
    /// Angle, spread, samples, error.
    pub result: PointResult,
    /// Taken from the evaluation store, not simulated now.
    pub reused: bool,
    /// A warning for the user (an evaluation that could not be stored).
    pub note: Option<String>,
}

/// Every operating point at one trial, scored.
#[derive(Clone, Debug)]
pub struct Measured {
    /// The trial.
    pub trial: Trial,
    /// One per operating point.
    pub points: Vec<Simulated>,
    /// Weighted MAE with penalties, degrees.
    pub score_deg: f64,
    /// Plain MAE over the points that worked, degrees.
    pub mae_deg: Option<f64>,
    /// Wall time of the points computed now (0 when all were stored), s.
    pub wall_s: f64,
}

impl Measured {
    /// The log entry of this measurement of `cal`'s points: evaluation `index` (1-based), made
    /// for `phase`, on beds filled with `bed_seed` (`None`: the search's).
    pub fn into_evaluation(
        self,
        cal: &Calibration,
        index: usize,
        phase: Phase,
        bed_seed: Option<u64>,
    ) -> Evaluation {
        let errors = cal
            .points
            .iter()
            .zip(&self.points)
            .filter_map(|(p, s)| s.result.error.as_ref().map(|e| format!("{}: {e}", p.name)))
            .collect();
        Evaluation {
            index,
            phase,
            unit: self.trial.unit,
            parameters: self.trial.parameters,
            angles: self.points.iter().map(|s| s.result.angle_deg).collect(),
            stds: self.points.iter().map(|s| s.result.std_deg).collect(),
            stderrs: self.points.iter().map(|s| s.result.stderr_deg).collect(),
            samples: self.points.iter().map(|s| s.result.samples).collect(),
            score_deg: self.score_deg,
            mae_deg: self.mae_deg,
            reused: self.points.iter().all(|s| s.reused),
            wall_s: self.wall_s,
            errors,
            bed_seed,
        }
    }
}

/// Simulates operating points at trial parameter vectors: the problem itself, or a caching
/// layer over it.
pub trait Simulator: Sync {
    /// The problem simulated.
    fn problem(&self) -> &Problem<'_>;

    /// Operating point `i` at `trial`, from bed set `set` (0: the search's).
    fn point(&self, i: usize, trial: &Trial, set: usize) -> Simulated;

    /// Told what is about to be measured: unit-cube points `u` on bed sets `set`. An executor
    /// that simulates elsewhere (a cluster) fills the store with them here, all at once, so
    /// that the measurements that follow find every point stored; in-process, nothing to do.
    fn prepare(&self, _requests: &[(Vec<f64>, usize)]) {}

    /// Every operating point at unit-cube point `u` (clamped into the cube) from bed set
    /// `set`, in parallel, scored.
    fn measure(&self, u: &[f64], set: usize) -> Measured {
        self.prepare(&[(u.to_vec(), set)]);
        let pb = self.problem();
        let trial = pb.trial(u);
        let t0 = Instant::now();
        let points: Vec<Simulated> = (0..pb.cal.points.len())
            .into_par_iter()
            .map(|i| self.point(i, &trial, set))
            .collect();
        let angles: Vec<Option<f64>> = points.iter().map(|s| s.result.angle_deg).collect();
        let (score_deg, mae_deg) = score(pb.cal, &angles);
        let wall_s = if points.iter().all(|s| s.reused) {
            0.0
        } else {
            t0.elapsed().as_secs_f64()
        };
        Measured {
            trial,
            points,
            score_deg,
            mae_deg,
            wall_s,
        }
    }
}

/// The calibration problem: the operating points, the search space and the settled beds.
pub struct Problem<'a> {
    /// The calibration.
    pub cal: &'a Calibration,
    /// Search space.
    pub space: Space,
    /// Bed sets: the search's first, then the confirmation's, with their fill seeds.
    beds: Vec<(Option<u64>, Beds)>,
    /// Rolling steady states of each bed set's points (warm start), when given.
    rolling: Vec<Vec<Option<RollingState>>>,
}

impl<'a> Problem<'a> {
    /// The problem of `cal` on the search's settled `beds` (one per point, with its cache key).
    pub fn new(cal: &'a Calibration, beds: Beds) -> Self {
        assert_eq!(beds.len(), cal.points.len(), "one bed per point");
        Problem {
            cal,
            space: Space {
                parameters: cal.parameters.clone(),
            },
            beds: vec![(None, beds)],
            rolling: Vec::new(),
        }
    }

    /// Gives bed set `set` its points' rolling states (`[simulation] warm_start`; one per
    /// point, made from its beds, `None` for a point that starts cold); without them a
    /// warm-started point makes its own each time.
    pub fn set_rolling(&mut self, set: usize, states: Vec<Option<RollingState>>) {
        assert_eq!(states.len(), self.cal.points.len(), "one state per point");
        if self.rolling.len() <= set {
            self.rolling.resize(set + 1, Vec::new());
        }
        self.rolling[set] = states;
    }

    /// The rolling state of point `i` in bed set `set`, when given.
    pub fn rolling(&self, set: usize, i: usize) -> Option<&RollingState> {
        self.rolling
            .get(set)
            .and_then(|s| s.get(i))
            .and_then(Option::as_ref)
    }

    /// Adds a set of beds (one per point, with its cache key) filled with `seed`; returns the
    /// index to evaluate on.
    pub fn add_beds(&mut self, seed: u64, beds: Beds) -> usize {
        assert_eq!(beds.len(), self.cal.points.len(), "one bed per point");
        self.beds.push((Some(seed), beds));
        self.beds.len() - 1
    }

    /// The bed of point `i` in set `set`, with its cache key.
    pub fn bed(&self, set: usize, i: usize) -> (&SettledBed, &str) {
        let (bed, key) = &self.beds[set].1[i];
        (bed, key)
    }

    /// Fill seed of bed set `set` when it is not the search's.
    pub fn bed_seed(&self, set: usize) -> Option<u64> {
        self.beds[set].0
    }

    /// The trial at unit-cube point `u` (clamped into the cube).
    pub fn trial(&self, u: &[f64]) -> Trial {
        let values = self.space.values(u);
        Trial {
            unit: u.iter().map(|x| x.clamp(0.0, 1.0)).collect(),
            parameters: self
                .space
                .parameters
                .iter()
                .map(|p| p.name().to_string())
                .zip(values.iter().copied())
                .collect(),
            material: self.space.material(&self.cal.material, &values),
        }
    }
}

impl Simulator for Problem<'_> {
    fn problem(&self) -> &Problem<'_> {
        self
    }

    fn point(&self, i: usize, trial: &Trial, set: usize) -> Simulated {
        let (bed, _) = self.bed(set, i);
        let result = point::simulate_from(
            &self.cal.points[i],
            &self.cal.material,
            &trial.material,
            bed,
            self.rolling(set, i),
            &self.cal.simulation,
            None,
        );
        Simulated {
            result,
            reused: false,
            note: None,
        }
    }
}

/// The optimizer's cost at `u` with `sim`: the score on the search's beds plus a penalty of
/// `penalty_deg` per unit distance outside the cube (the simulation runs at the clamped point),
/// so the simplex stays inside the bounds.
pub fn cost_of(sim: &impl Simulator, u: &[f64]) -> f64 {
    let outside = Space::outside(u) * sim.problem().cal.solver.penalty_deg;
    sim.measure(u, 0).score_deg + outside
}

impl CostFunction for Problem<'_> {
    type Param = Vec<f64>;
    type Output = f64;

    /// Simulates and scores every operating point at `u` ([`cost_of`]).
    fn cost(&self, u: &Self::Param) -> Result<f64, Error> {
        Ok(cost_of(self, u))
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
            stderrs: Vec::new(),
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
    fn an_evaluation_logged_before_stderrs_still_loads() {
        let mut v = serde_json::to_value(eval([0.5, 0.5], 1.0)).unwrap();
        v.as_object_mut().unwrap().remove("stderrs");
        let e: Evaluation = serde_json::from_value(v).unwrap();
        assert_eq!(e, eval([0.5, 0.5], 1.0));
        assert!(e.stderrs.is_empty());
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
