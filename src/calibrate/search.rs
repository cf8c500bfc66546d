//! The search around argmin's executor: the log of evaluations with its observers (the JSONL
//! file and the progress, [`super::observe`]), the memo of repeated parameter vectors, and the
//! evaluation budget and convergence test as a solver's `terminate()` ([`Budgeted`]).
//!
//! argmin's Nelder–Mead may ask for several costs in one iteration (a reflection, then a
//! contraction or a shrink), and the budget counts evaluations, not iterations. Once the budget
//! is spent (or the search has closed in) within an iteration, [`Search`] simulates nothing
//! more: the costs it still gives are +inf, worse than any point, and [`Budgeted`] ends the run
//! when the iteration returns.

use std::collections::HashMap;
use std::sync::Mutex;

use argmin::core::{
    CostFunction, Error, KV, Problem as ArgminProblem, SendAlias, Solver, State, SyncAlias,
    TerminationReason, TerminationStatus,
};

use super::objective::{Evaluation, Phase, Simulator, closed_in};
use super::space::Space;
use super::store::Halt;

/// Told of every evaluation as it is logged, in order (design, solver, confirmation,
/// sensitivity).
pub trait Observer: Sync {
    /// `e` was just appended to `log` (which ends with it).
    fn evaluated(&self, e: &Evaluation, log: &[Evaluation]);

    /// A warning about an evaluation (one that could not be stored).
    fn note(&self, _message: &str) {}
}

/// The run was stopped by a failed write ([`Halt`]): no evaluation starts after it, and the
/// evaluation in flight is not logged (some of its points were not simulated or not stored).
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[error("the calibration stopped at a failed write")]
pub struct Halted;

/// Why the search stopped before its optimizer did.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stop {
    /// The evaluations were spent.
    Budget,
    /// Its last evaluations closed in on its best point (`[solver] x_tolerance`).
    Converged,
}

/// Evaluations that count against the budget (design and solver) in `log`.
pub fn budget_used(log: &[Evaluation]) -> usize {
    log.iter().filter(|e| e.phase.in_budget()).count()
}

/// The best evaluation of the search (design and solver; the first of equal scores).
pub fn best(log: &[Evaluation]) -> Option<&Evaluation> {
    log.iter()
        .filter(|e| e.phase.in_search())
        .min_by(|a, b| a.score_deg.total_cmp(&b.score_deg))
}

/// The limits of a search.
#[derive(Clone, Debug)]
pub struct Limits {
    /// Evaluations, the initial design included.
    pub budget: usize,
    /// Evaluations the convergence test looks at.
    pub window: usize,
    /// The convergence test's tolerance, unit-cube coordinates (0: off).
    pub x_tolerance: f64,
}

/// The log of a calibration's evaluations, the memo of the search, and the observers.
pub struct Record<'o> {
    space: Space,
    limits: Limits,
    log: Mutex<Vec<Evaluation>>,
    memo: Mutex<HashMap<Vec<u64>, f64>>,
    observers: Vec<Box<dyn Observer + 'o>>,
    stopped: Mutex<Option<Stop>>,
    halt: Halt,
}

impl<'o> Record<'o> {
    /// An empty record for a search of `space` within `limits`.
    pub fn new(space: Space, limits: Limits) -> Self {
        Record {
            space,
            limits,
            log: Mutex::new(Vec::new()),
            memo: Mutex::new(HashMap::new()),
            observers: Vec::new(),
            stopped: Mutex::new(None),
            halt: Halt::default(),
        }
    }

    /// Stops the evaluations once `halt` is set (a store or log write failed).
    pub fn halt_on(mut self, halt: Halt) -> Self {
        self.halt = halt;
        self
    }

    /// Adds an observer of every evaluation.
    pub fn observe(mut self, o: impl Observer + 'o) -> Self {
        self.observers.push(Box::new(o));
        self
    }

    /// The limits of the search.
    pub fn limits(&self) -> &Limits {
        &self.limits
    }

    /// Evaluations so far, in order.
    pub fn evaluations(&self) -> Vec<Evaluation> {
        self.log.lock().expect("log lock").clone()
    }

    /// Evaluations that count against the budget.
    pub fn budget_used(&self) -> usize {
        budget_used(&self.log.lock().expect("log lock"))
    }

    /// The best evaluation of the search so far.
    pub fn best(&self) -> Option<Evaluation> {
        best(&self.log.lock().expect("log lock")).cloned()
    }

    /// Why the search was stopped ([`Budgeted`]), if it was.
    pub fn stopped(&self) -> Option<Stop> {
        *self.stopped.lock().expect("stop lock")
    }

    /// Whether the search must make no more evaluations: its budget is spent, or its last
    /// `window` evaluations all lie within `x_tolerance` of its best in every coordinate.
    pub fn limit_reached(&self) -> Option<Stop> {
        let log = self.log.lock().expect("log lock");
        let search: Vec<&Evaluation> = log.iter().filter(|e| e.phase.in_search()).collect();
        if budget_used(&log) >= self.limits.budget {
            Some(Stop::Budget)
        } else if closed_in(&search, self.limits.window, self.limits.x_tolerance) {
            Some(Stop::Converged)
        } else {
            None
        }
    }

    /// Measures `u` on bed set `set` with `sim`, logs it for `phase` and tells the observers
    /// (no memo: the confirmation and sensitivity probes are logged every time); nothing once
    /// a write has failed ([`Halted`]).
    pub fn evaluate(
        &self,
        sim: &impl Simulator,
        u: &[f64],
        phase: Phase,
        set: usize,
    ) -> Result<Evaluation, Halted> {
        if self.halt.is_set() {
            return Err(Halted);
        }
        let m = sim.measure(u, set);
        if self.halt.is_set() {
            return Err(Halted);
        }
        Ok(self.log_measured(sim, m, phase, set))
    }

    /// Logs a measurement for `phase` and tells the observers.
    fn log_measured(
        &self,
        sim: &impl Simulator,
        m: super::objective::Measured,
        phase: Phase,
        set: usize,
    ) -> Evaluation {
        for n in m.points.iter().filter_map(|s| s.note.as_deref()) {
            self.observers.iter().for_each(|o| o.note(n));
        }
        let mut log = self.log.lock().expect("log lock");
        let bed_seed = sim.problem().bed_seed(set);
        let e = m.into_evaluation(sim.problem().cal, log.len() + 1, phase, bed_seed);
        log.push(e.clone());
        for o in &self.observers {
            o.evaluated(&e, &log);
        }
        e
    }

    /// Scores a batch for the search (solver phase): recalled vectors from the memo, the
    /// others, as many as the budget has room for, simulated side by side and logged in the
    /// batch's order (so the log does not depend on which finishes first); +inf for those
    /// beyond a limit, which is then marked reached.
    pub fn search_batch(&self, sim: &impl Simulator, us: &[Vec<f64>]) -> Result<Vec<f64>, Halted> {
        if self.halt.is_set() {
            return Err(Halted);
        }
        let mut out: Vec<Option<f64>> = us.iter().map(|u| self.recall(u)).collect();
        let todo: Vec<usize> = (0..us.len()).filter(|&k| out[k].is_none()).collect();
        let room = match self.limit_reached() {
            Some(_) => 0,
            None => self.limits.budget.saturating_sub(self.budget_used()),
        };
        if todo.len() > room {
            let stop = self.limit_reached().unwrap_or(Stop::Budget);
            *self.stopped.lock().expect("stop lock") = Some(stop);
        }
        let run: Vec<usize> = todo.iter().copied().take(room).collect();
        sim.prepare(&run.iter().map(|&k| (us[k].clone(), 0)).collect::<Vec<_>>());
        let measured: Vec<super::objective::Measured> = {
            use rayon::prelude::*;
            run.par_iter().map(|&k| sim.measure(&us[k], 0)).collect()
        };
        if self.halt.is_set() {
            return Err(Halted);
        }
        for (&k, m) in run.iter().zip(measured) {
            let s = self.log_measured(sim, m, Phase::Solver, 0).score_deg;
            self.remember(&us[k], s);
            out[k] = Some(s);
        }
        Ok(out
            .into_iter()
            .map(|s| s.unwrap_or(f64::INFINITY))
            .collect())
    }

    /// Remembers the search's score `s` of `u`.
    fn remember(&self, u: &[f64], s: f64) {
        let key = self.memo_key(u);
        self.memo.lock().expect("memo lock").insert(key, s);
    }

    fn memo_key(&self, u: &[f64]) -> Vec<u64> {
        self.space.values(u).iter().map(|v| v.to_bits()).collect()
    }

    /// The score of a parameter vector already evaluated in the search (same values after
    /// rounding, `Space::values`).
    fn recall(&self, u: &[f64]) -> Option<f64> {
        self.memo
            .lock()
            .expect("memo lock")
            .get(&self.memo_key(u))
            .copied()
    }

    /// Evaluates `u` for the search (`phase` design or solver), or recalls its score.
    fn search_score(&self, sim: &impl Simulator, u: &[f64], phase: Phase) -> Result<f64, Halted> {
        if let Some(s) = self.recall(u) {
            return Ok(s);
        }
        let s = self.evaluate(sim, u, phase, 0)?.score_deg;
        self.remember(u, s);
        Ok(s)
    }

    /// Logs an earlier calibration's evaluation at `u` ([`Phase::Prior`]: every point comes
    /// from the prior store, outside the budget) and remembers it for the search.
    pub fn evaluate_prior(&self, sim: &impl Simulator, u: &[f64]) -> Result<f64, Halted> {
        let s = self.evaluate(sim, u, Phase::Prior, 0)?.score_deg;
        self.remember(u, s);
        Ok(s)
    }

    /// Evaluates the initial design, in order (counted in the budget, remembered for the
    /// solver); returns the scores.
    pub fn evaluate_design(
        &self,
        sim: &impl Simulator,
        points: &[Vec<f64>],
    ) -> Result<Vec<f64>, Halted> {
        // Those not recalled, all at once (one job array on a cluster).
        let todo: Vec<(Vec<f64>, usize)> = points
            .iter()
            .filter(|u| self.recall(u).is_none())
            .map(|u| (u.clone(), 0))
            .collect();
        if !self.halt.is_set() {
            sim.prepare(&todo);
        }
        points
            .iter()
            .map(|u| self.search_score(sim, u, Phase::Design))
            .collect()
    }
}

/// The cost function argmin runs: the memo, then (within the limits) an evaluation logged for
/// the solver; +inf without simulating once a limit is reached.
pub struct Search<'r, 'o, S> {
    record: &'r Record<'o>,
    sim: &'r S,
    batched: bool,
}

impl<'r, 'o, S: Simulator> Search<'r, 'o, S> {
    /// The search of `sim`, logged in `record`.
    pub fn new(record: &'r Record<'o>, sim: &'r S) -> Self {
        Search {
            record,
            sim,
            batched: false,
        }
    }

    /// Evaluates the vectors of one `bulk_cost` side by side ([`Record::search_batch`]); off,
    /// they are evaluated one after the other, each with the limits checked before it.
    pub fn batched(mut self) -> Self {
        self.batched = true;
        self
    }
}

impl<S: Simulator> CostFunction for Search<'_, '_, S> {
    type Param = Vec<f64>;
    type Output = f64;

    /// The score at `u` plus the penalty outside the cube ([`super::objective::cost_of`]).
    fn cost(&self, u: &Self::Param) -> Result<f64, Error> {
        let outside = Space::outside(u) * self.sim.problem().cal.solver.penalty_deg;
        if let Some(s) = self.record.recall(u) {
            return Ok(s + outside);
        }
        if let Some(stop) = self.record.limit_reached() {
            // Ends the run when this iteration returns (`Budgeted::terminate`).
            *self.record.stopped.lock().expect("stop lock") = Some(stop);
            return Ok(f64::INFINITY);
        }
        // A failed write ends the run with an error (the caller reports the write).
        Ok(self.record.search_score(self.sim, u, Phase::Solver)? + outside)
    }

    /// A population (the particle swarm) is evaluated in order, one vector after the other:
    /// the budget, the memo and the log order then do not depend on which thread finishes
    /// first, so a calibration is reproducible. Each evaluation still runs its operating
    /// points in parallel.
    fn parallelize(&self) -> bool {
        false
    }

    fn bulk_cost<P>(&self, params: &[P]) -> Result<Vec<f64>, Error>
    where
        P: std::borrow::Borrow<Vec<f64>> + SyncAlias,
        f64: SendAlias,
        Self: SyncAlias,
    {
        if !self.batched {
            return params.iter().map(|p| self.cost(p.borrow())).collect();
        }
        let penalty = self.sim.problem().cal.solver.penalty_deg;
        let us: Vec<Vec<f64>> = params.iter().map(|p| p.borrow().clone()).collect();
        let scores = self.record.search_batch(self.sim, &us)?;
        Ok(scores
            .into_iter()
            .zip(&us)
            .map(|(s, u)| s + Space::outside(u) * penalty)
            .collect())
    }
}

/// A solver whose run also ends when the search's budget is spent or the search has closed
/// in ([`Record::limit_reached`]): checked before the solver's own test, like a budget that
/// overrides whatever the solver says.
pub struct Budgeted<'r, 'o, S> {
    inner: S,
    record: &'r Record<'o>,
}

impl<'r, 'o, S> Budgeted<'r, 'o, S> {
    /// `inner` within the limits of `record`.
    pub fn new(inner: S, record: &'r Record<'o>) -> Self {
        Budgeted { inner, record }
    }
}

/// The reason argmin reports for a search stopped by its limits.
pub fn reason(stop: Stop) -> TerminationReason {
    TerminationReason::SolverExit(
        match stop {
            Stop::Budget => "evaluation budget spent",
            Stop::Converged => "converged (x_tolerance)",
        }
        .into(),
    )
}

impl<O, I: State, S: Solver<O, I>> Solver<O, I> for Budgeted<'_, '_, S> {
    fn name(&self) -> &str {
        self.inner.name()
    }

    fn init(&mut self, problem: &mut ArgminProblem<O>, state: I) -> Result<(I, Option<KV>), Error> {
        self.inner.init(problem, state)
    }

    fn next_iter(
        &mut self,
        problem: &mut ArgminProblem<O>,
        state: I,
    ) -> Result<(I, Option<KV>), Error> {
        self.inner.next_iter(problem, state)
    }

    /// A limit met within the last iteration, else the budget, the optimizer's own test and
    /// convergence in x: the order in which they are met, since the optimizer's test runs
    /// between its iterations and the convergence test before its next evaluation.
    fn terminate(&mut self, state: &I) -> TerminationStatus {
        if let Some(stop) = self.record.stopped() {
            return TerminationStatus::Terminated(reason(stop));
        }
        let limit = self.record.limit_reached();
        if limit == Some(Stop::Budget) {
            *self.record.stopped.lock().expect("stop lock") = limit;
            return TerminationStatus::Terminated(reason(Stop::Budget));
        }
        let own = self.inner.terminate(state);
        if own.terminated() {
            return own;
        }
        match limit {
            Some(stop) => {
                *self.record.stopped.lock().expect("stop lock") = Some(stop);
                TerminationStatus::Terminated(reason(stop))
            }
            None => TerminationStatus::NotTerminated,
        }
    }
}

#[cfg(test)]
mod tests {
    use std::sync::atomic::{AtomicUsize, Ordering};

    use argmin::core::Executor;
    use argmin::solver::neldermead::NelderMead;

    use super::*;
    use crate::calibrate::objective::{Problem, Simulated, Trial};
    use crate::calibrate::point::PointResult;
    use crate::config::calibration::{Calibration, CalibrationFile};
    use crate::drum::fill::SettledBed;

    fn cal(evaluations: usize, x_tolerance: f64) -> Calibration {
        let text = format!(
            "material = \"dry\"\n[[experiment]]\nname = \"a\"\n\
             drum = {{ configuration = \"0L+0I\", diameter_m = 0.2, length_m = 0.05 }}\n\
             fill = 0.15\nrpm = 5\nmeasured = {{ mean_deg = 30.0 }}\n\
             [parameters]\nsliding_friction_pp = {{ min = 0.1, max = 0.8 }}\n\
             rolling_friction_pp = {{ min = 1e-6, max = 1e-4 }}\n\
             [solver]\nevaluations = {evaluations}\nx_tolerance = {x_tolerance}\n"
        );
        let f: CalibrationFile = crate::config::parse_toml(&text, "<test>").unwrap();
        f.resolve(std::path::Path::new("calibration/test.toml"))
            .unwrap()
    }

    /// A drum whose angle is a smooth function of the unit coordinates (no simulation),
    /// counting what it is asked to simulate.
    struct Smooth<'a> {
        problem: Problem<'a>,
        simulated: AtomicUsize,
    }

    impl Simulator for Smooth<'_> {
        fn problem(&self) -> &Problem<'_> {
            &self.problem
        }

        fn point(&self, _i: usize, trial: &Trial, _set: usize) -> Simulated {
            self.simulated.fetch_add(1, Ordering::Relaxed);
            let (x, y) = (trial.unit[0] - 0.3, trial.unit[1] - 0.6);
            Simulated {
                result: PointResult {
                    angle_deg: Some(30.0 + 20.0 * (x * x + y * y)),
                    std_deg: Some(1.0),
                    stderr_deg: None,
                    samples: 10,
                    failed_frames: 0,
                    wall_s: 0.0,
                    error: None,
                    frame: None,
                },
                reused: false,
                note: None,
            }
        }
    }

    fn bed() -> (SettledBed, String) {
        let b = SettledBed {
            key: "k".into(),
            radii: Vec::new(),
            positions: Vec::new(),
            settle_time: 0.0,
            note: None,
        };
        (b, "k".into())
    }

    /// Runs the design and Nelder–Mead like `solve`; returns the record's stop, argmin's reason
    /// and the points simulated.
    fn run(cal: &Calibration) -> (Record<'static>, Option<TerminationReason>, usize) {
        let sim = Smooth {
            problem: Problem::new(cal, vec![bed()]),
            simulated: AtomicUsize::new(0),
        };
        let record = Record::new(
            sim.problem.space.clone(),
            Limits {
                budget: cal.solver.evaluations,
                window: 3,
                x_tolerance: cal.solver.x_tolerance,
            },
        );
        let design = crate::calibrate::space::latin_hypercube(5, 2, 1);
        let mut costs: Vec<(f64, Vec<f64>)> = record
            .evaluate_design(&sim, &design)
            .unwrap()
            .into_iter()
            .zip(design)
            .collect();
        costs.sort_by(|a, b| a.0.total_cmp(&b.0));
        // A repeated design point is recalled, not evaluated again.
        record.evaluate_design(&sim, &[costs[0].1.clone()]).unwrap();
        assert_eq!(record.budget_used(), 5);
        let simplex = costs.iter().take(3).map(|c| c.1.clone()).collect();
        let solver = NelderMead::new(simplex).with_sd_tolerance(1e-12).unwrap();
        let r = Executor::new(Search::new(&record, &sim), Budgeted::new(solver, &record))
            .configure(|s| s.max_iters(1000))
            .ctrlc(false)
            .run()
            .unwrap();
        let reason = r.state().get_termination_reason().cloned();
        let n = sim.simulated.load(Ordering::Relaxed);
        (record, reason, n)
    }

    #[test]
    fn the_budget_ends_the_run_at_exactly_its_evaluations() {
        for budget in [6, 7, 11, 16] {
            let cal = cal(budget, 0.0);
            let (record, reason, simulated) = run(&cal);
            assert_eq!(record.budget_used(), budget, "budget {budget}");
            assert_eq!(simulated, budget, "no simulation past the budget");
            assert_eq!(record.stopped(), Some(Stop::Budget));
            assert_eq!(reason, Some(super::reason(Stop::Budget)));
            let idx: Vec<usize> = record.evaluations().iter().map(|e| e.index).collect();
            assert_eq!(idx, (1..=budget).collect::<Vec<_>>());
        }
    }

    /// `Smooth`, with a write that fails at its `fail_at`-th point.
    struct FailingWrite<'a> {
        inner: Smooth<'a>,
        fail_at: usize,
        halt: Halt,
    }

    impl Simulator for FailingWrite<'_> {
        fn problem(&self) -> &Problem<'_> {
            &self.inner.problem
        }

        fn point(&self, i: usize, trial: &Trial, set: usize) -> Simulated {
            let s = self.inner.point(i, trial, set);
            if self.inner.simulated.load(Ordering::Relaxed) == self.fail_at {
                self.halt.fail(crate::output::safe::WriteError {
                    path: "store/x.json".into(),
                    bytes: 100,
                    source: std::io::Error::from_raw_os_error(28),
                });
            }
            s
        }
    }

    #[test]
    fn a_failed_write_starts_no_further_evaluation() {
        let cal = cal(20, 0.0);
        let halt = Halt::default();
        let sim = FailingWrite {
            inner: Smooth {
                problem: Problem::new(&cal, vec![bed()]),
                simulated: AtomicUsize::new(0),
            },
            fail_at: 3,
            halt: halt.clone(),
        };
        let limits = Limits {
            budget: 20,
            window: 3,
            x_tolerance: 0.0,
        };
        let record = Record::new(sim.inner.problem.space.clone(), limits).halt_on(halt.clone());
        let design = crate::calibrate::space::latin_hypercube(5, 2, 1);
        assert_eq!(record.evaluate_design(&sim, &design), Err(Halted));
        // Two evaluations logged; the third, during which the write failed, is not; none
        // after it was simulated.
        assert_eq!(record.evaluations().len(), 2);
        assert_eq!(sim.inner.simulated.load(Ordering::Relaxed), 3);
        // The optimizer's cost ends the run with an error instead of simulating.
        let cost = Search::new(&record, &sim);
        assert!(cost.cost(&vec![0.5, 0.5]).is_err());
        assert_eq!(sim.inner.simulated.load(Ordering::Relaxed), 3);
        assert!(halt.take().is_some_and(|e| e.is_disk_full()));
    }

    #[test]
    fn a_search_closed_in_on_its_best_stops_before_its_budget() {
        let cal = cal(200, 0.02);
        let (record, reason, simulated) = run(&cal);
        assert_eq!(record.stopped(), Some(Stop::Converged));
        assert_eq!(reason, Some(super::reason(Stop::Converged)));
        assert!(record.budget_used() < 200 && simulated == record.budget_used());
        let log = record.evaluations();
        let search: Vec<&Evaluation> = log.iter().collect();
        assert!(closed_in(&search, 3, 0.02));
        let b = record.best().unwrap();
        assert!(
            (b.unit[0] - 0.3).abs() < 0.05 && (b.unit[1] - 0.6).abs() < 0.05,
            "{b:?}"
        );
    }
}
