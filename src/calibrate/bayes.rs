//! The surrogate-based search (`[solver] method = "bayesian"`, guide 4.3.5) as an argmin
//! solver: each iteration fits the points' Gaussian processes to every evaluation logged so far
//! ([`super::surrogate`]), proposes `batch` points of highest expected improvement of the
//! score, and evaluates them through the problem (the memo, store, log and budget of
//! [`super::search`]). It stops when the improvement the model expects of its best proposal
//! falls below `min_gain_deg`, or on the budget ([`super::search::Budgeted`]). Its last
//! evaluation (the last of the budget, or the one after the gain fell too low) is the model's
//! recommendation ([`super::surrogate::recommend`]) when that has not been evaluated: the
//! parameters it is surest fit, simulated once, so that the answer can be a point the
//! expected improvement never had reason to visit.

use argmin::core::{
    CostFunction, Error, IterState, KV, Problem, Solver, SyncAlias, TerminationReason,
    TerminationStatus,
};

use super::objective::Evaluation;
use super::search::Record;
use super::surrogate::{MIN_SPACING, Model, near, propose, recommend};
use crate::config::calibration::Calibration;

/// The argmin state of the search: the best unit-cube point and its score.
pub type BayesState = IterState<Vec<f64>, (), (), (), (), f64>;

/// The reason a search stopped on its expected gain, as argmin reports it.
pub const GAIN_STOP: &str = "expected gain below min_gain_deg";

/// The surrogate-based solver.
pub struct Bayesian<'r, 'o> {
    cal: &'r Calibration,
    record: &'r Record<'o>,
    batch: usize,
    round: u64,
    stopped_gain: Option<f64>,
}

impl<'r, 'o> Bayesian<'r, 'o> {
    /// The search of `cal` over the evaluations logged in `record` (the initial design among
    /// them), `batch` points per iteration.
    pub fn new(cal: &'r Calibration, record: &'r Record<'o>, batch: usize) -> Self {
        Bayesian {
            cal,
            record,
            batch: batch.max(1),
            round: 0,
            stopped_gain: None,
        }
    }
}

/// The search's evaluations (design and solver) in `log`.
pub fn search_points(log: &[Evaluation]) -> Vec<Vec<f64>> {
    log.iter()
        .filter(|e| e.phase.in_search())
        .map(|e| e.unit.clone())
        .collect()
}

impl<O> Solver<O, BayesState> for Bayesian<'_, '_>
where
    O: CostFunction<Param = Vec<f64>, Output = f64> + SyncAlias,
{
    fn name(&self) -> &str {
        "bayesian"
    }

    fn next_iter(
        &mut self,
        problem: &mut Problem<O>,
        state: BayesState,
    ) -> Result<(BayesState, Option<KV>), Error> {
        let log = self.record.evaluations();
        let left = self
            .record
            .limits()
            .budget
            .saturating_sub(self.record.budget_used());
        let q = self.batch.min(left.max(1));
        let model = Model::fit(self.cal, &log);
        let evaluated = search_points(&log);
        let seed = self.cal.solver.seed ^ self.round.wrapping_mul(0x2545_F491);
        let mut proposal = propose(&model, &evaluated, q, seed);
        self.round += 1;
        let low_gain =
            proposal.points.is_empty() || proposal.gain_deg < self.cal.solver.min_gain_deg;
        // The last round (of the budget, or of a gain too low to go on) evaluates the
        // recommendation first, when it is new.
        let last = low_gain || left <= q;
        let fresh = last
            .then(|| recommend(&model, &evaluated, seed))
            .flatten()
            .filter(|r| !near(r, &evaluated, MIN_SPACING));
        if low_gain {
            self.stopped_gain = Some(proposal.gain_deg);
            match fresh {
                Some(r) => proposal.points = vec![r],
                None => return Ok((state, None)),
            }
        } else if let Some(r) = fresh {
            proposal.points.insert(0, r);
            proposal.points.truncate(q);
        }
        let costs = problem.bulk_cost(&proposal.points)?;
        let (i, c) = costs
            .iter()
            .enumerate()
            .min_by(|a, b| a.1.total_cmp(b.1))
            .map(|(i, c)| (i, *c))
            .expect("a batch of at least one point");
        let state = state.param(proposal.points[i].clone()).cost(c);
        Ok((state, None))
    }

    fn terminate(&mut self, _state: &BayesState) -> TerminationStatus {
        match self.stopped_gain {
            Some(_) => {
                TerminationStatus::Terminated(TerminationReason::SolverExit(GAIN_STOP.into()))
            }
            None => TerminationStatus::NotTerminated,
        }
    }
}

/// The search's answer under noise: the evaluation of the search (design and solver, no failed
/// point) of least misfit on the model of every evaluation in `log`.
pub fn answer(cal: &Calibration, log: &[Evaluation]) -> Option<Evaluation> {
    let model = Model::fit(cal, log);
    let search: Vec<&Evaluation> = log.iter().filter(|e| e.phase.in_search()).collect();
    super::surrogate::best_predicted(&model, &search).map(|i| search[i].clone())
}

/// Points proposed at a time: `[solver] batch`, else the parallel slots of this machine (its
/// cores over the points one evaluation simulates side by side), at least 1.
pub fn batch_size(cal: &Calibration) -> usize {
    cal.solver.batch.unwrap_or_else(|| {
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        (cores / cal.points.len().clamp(1, cores)).max(1)
    })
}
