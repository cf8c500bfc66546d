//! One calibration from start to report: settle the beds, evaluate the initial design, run the
//! optimizer within the budget, confirm the best candidates on more beds, probe the optimum for
//! the sensitivity note, write the outputs.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use argmin::core::{Executor, State, TerminationReason};
use argmin::solver::neldermead::NelderMead;
use argmin::solver::particleswarm::{Particle, ParticleSwarm};
use indicatif::{ProgressBar, ProgressStyle};
use rand_xoshiro::Xoshiro256PlusPlus;
use rand_xoshiro::rand_core::SeedableRng;
use rayon::prelude::*;

use super::bayes::{self, Bayesian};
use super::confirm::{self, Confirmation};
use super::objective::{Beds, Evaluation, Phase, Problem};
use super::observe::{JsonLines, Progress, say};
use super::point::{self, BedError};
use super::report::{self, Outcome, ReportError, SearchEnd, Sensitivity, SensitivityRow};
use super::search::{Budgeted, Halted, Limits, Record, Search, Stop};
use super::space::{latin_hypercube, random_vector};
use super::store::{Cached, Store, StoreError, file_in_the_way};
use super::uncertainty;
use crate::config::calibration::{Calibration, Method, SimulationSpec};
use crate::drum::fill::bed_key;
use crate::drum::steady::RollingState;
use crate::output::safe::{self, Sink, WriteError};
use crate::output::term;

/// Where a calibration writes and what it may reuse.
#[derive(Clone, Debug)]
pub struct RunOptions {
    /// Results folder of this calibration (`OUT/NAME`).
    pub out: PathBuf,
    /// Settled-bed cache.
    pub cache: PathBuf,
    /// Require stored evaluations to resume from.
    pub resume: bool,
    /// Show progress bars.
    pub progress: bool,
    /// Where the store writes its entries: the disk ([`safe::Disk`]), in tests a disk that
    /// fills up ([`safe::FillingDisk`]).
    pub sink: Arc<dyn Sink>,
}

/// Why a calibration stopped or fitted nothing. Failed evaluations are not errors: they are
/// penalized and reported.
#[derive(Debug, thiserror::Error)]
pub enum CalibrateError {
    /// `[solver] prior` names no readable calibration.
    #[error(
        "[solver] prior = {name:?}: {}: {why}; run that calibration first (in a batch: list it \
         before this one) or correct the name",
        .path.display()
    )]
    Prior {
        /// The value given.
        name: String,
        /// Where it was looked for.
        path: PathBuf,
        /// What was wrong.
        why: String,
    },
    /// `--resume` with nothing stored.
    #[error("--resume: no stored evaluations in {}; run without --resume to start", .0.display())]
    NothingToResume(PathBuf),
    /// A file stands where a folder of the results goes.
    #[error(
        "{} is a file, not a folder: move it away ({what} {} goes there)",
        file.display(),
        path.display()
    )]
    InTheWay {
        /// Which folder.
        what: &'static str,
        /// Where.
        path: PathBuf,
        /// The file in the way (`path` or a folder above it).
        file: PathBuf,
    },
    /// The store could not be opened.
    #[error(transparent)]
    Store(#[from] StoreError),
    /// A write of the store or of the log failed: the run stopped there, since nothing it
    /// computed after could be kept ([`Stopped`]).
    #[error(transparent)]
    Stopped(Box<Stopped>),
    /// A folder could not be made.
    #[error("cannot create {what} {}: {source}", path.display())]
    Folder {
        /// Which folder.
        what: &'static str,
        /// Where.
        path: PathBuf,
        /// The system's error.
        source: std::io::Error,
    },
    /// A settled bed could not be made.
    #[error(transparent)]
    Bed(#[from] BedError),
    /// The optimizer could not be set up.
    #[error("the optimizer could not be set up: {0}")]
    Optimizer(String),
    /// The search made no evaluation.
    #[error("no evaluation was made")]
    NoEvaluation,
    /// The outputs could not be written.
    #[error(transparent)]
    Report(#[from] ReportError),
    /// The best evaluation failed at some operating point: its reports are written, without a
    /// fitted material.
    #[error(
        "no material fitted: the best evaluation, number {index}, failed at {failed} of {points} \
         operating points (first: {first}), and every other one scored worse. Fix those points' \
         settings and run again (stored evaluations are reused); every evaluation's errors are \
         in {}",
        log.display()
    )]
    NotFitted {
        /// The best evaluation's number.
        index: usize,
        /// Points it failed at.
        failed: usize,
        /// Points in all.
        points: usize,
        /// The first failure, `point: message`.
        first: String,
        /// The JSONL log.
        log: PathBuf,
    },
}

/// The error of a folder or file `path` (`what`) that could not be made: the file in the way
/// when there is one.
fn folder<'p>(
    what: &'static str,
    path: &'p Path,
) -> impl FnOnce(std::io::Error) -> CalibrateError + 'p {
    move |source| match file_in_the_way(path) {
        Some(file) => CalibrateError::InTheWay {
            what,
            path: path.to_path_buf(),
            file,
        },
        None => CalibrateError::Folder {
            what,
            path: path.to_path_buf(),
            source,
        },
    }
}

/// A calibration stopped by a failed write, with what the rest of it would need.
#[derive(Debug)]
pub struct Stopped {
    /// The write that failed.
    pub write: WriteError,
    /// The store's folder.
    pub store: PathBuf,
    /// Evaluations stored there (intact, reused by the next run).
    pub stored: usize,
    /// Point evaluations the rest of the run would store, at most.
    pub points_left: usize,
    /// Bytes of one store entry.
    pub entry_bytes: usize,
    /// Estimated bytes of the reports and the log.
    pub reports_bytes: usize,
}

impl Stopped {
    /// Estimated bytes the rest of the run needs: its entries and its reports.
    pub fn bytes_needed(&self) -> usize {
        self.points_left * self.entry_bytes + self.reports_bytes
    }
}

/// `n` bytes for a person: "640 bytes", "12.3 kB", "4.5 MB".
fn human_bytes(n: usize) -> String {
    match n {
        0..1_000 => format!("{n} bytes"),
        1_000..1_000_000 => format!("{:.1} kB", n as f64 / 1e3),
        _ => format!("{:.1} MB", n as f64 / 1e6),
    }
}

impl std::fmt::Display for Stopped {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "calibration stopped: {}. ", self.write)?;
        if self.write.is_disk_full() {
            write!(
                f,
                "The rest of this calibration needs about {} there: up to {} more point \
                 evaluations of {} each in {}, and about {} for the reports. ",
                human_bytes(self.bytes_needed()),
                self.points_left,
                human_bytes(self.entry_bytes),
                self.store.display(),
                human_bytes(self.reports_bytes)
            )?;
        }
        write!(
            f,
            "The {} evaluations stored in {} are intact: the same command continues from them",
            self.stored,
            self.store.display()
        )
    }
}

/// The failed write is in the message, not a `source`: it would be printed twice.
impl std::error::Error for Stopped {}

/// Rough bytes of a calibration's reports and log: the two plots and tables (the demo's are
/// 330 kB), report.html with its photos and frames (about 0.5 MB), a log line and a CSV row
/// per evaluation.
fn reports_bytes(cal: &Calibration, evaluations: usize) -> usize {
    1_200_000 + evaluations * (512 + 256 * cal.points.len())
}

/// The error of a run stopped by a failed write of `store` or of its log: what the rest of
/// the run (by the budget, the confirmation and the sensitivity) would need.
fn halted(cal: &Calibration, record: &Record, store: &Store, pb: &ProgressBar) -> CalibrateError {
    pb.finish_and_clear();
    let write = store.halt().take().unwrap_or_else(|| WriteError {
        path: store.dir().to_path_buf(),
        bytes: 0,
        source: std::io::Error::other("a write failed"),
    });
    let log = record.evaluations();
    let s = &cal.solver;
    let after = if s.confirm_candidates > 0 {
        s.confirm_candidates * s.confirm_beds
    } else {
        0
    } + if s.sensitivity {
        2 * cal.parameters.len()
    } else {
        0
    };
    let after_done = log
        .iter()
        .filter(|e| matches!(e.phase, Phase::Confirm | Phase::Sensitivity))
        .count();
    let left =
        s.evaluations.saturating_sub(record.budget_used()) + after.saturating_sub(after_done);
    let entry_bytes = match store.entry_bytes() {
        0 => write.bytes,
        n => n,
    };
    CalibrateError::Stopped(Box::new(Stopped {
        store: store.dir().to_path_buf(),
        stored: Store::count_in(store.dir()).good,
        points_left: left * cal.points.len(),
        entry_bytes,
        reports_bytes: reports_bytes(cal, log.len() + left),
        write,
    }))
}

/// A progress bar, registered while it lives as the one [`term::line`] prints above (the
/// Slurm executor's lines).
struct Bar {
    pb: ProgressBar,
    _drawn: term::Drawn,
}

impl std::ops::Deref for Bar {
    type Target = ProgressBar;
    fn deref(&self) -> &ProgressBar {
        &self.pb
    }
}

fn bar(len: u64, show: bool, template: &str) -> Bar {
    let pb = if show {
        let pb = ProgressBar::new(len);
        pb.set_style(ProgressStyle::with_template(template).expect("valid template"));
        pb
    } else {
        ProgressBar::hidden()
    };
    Bar {
        _drawn: term::drawn(&pb),
        pb,
    }
}

/// Runs `cal`; errors are about the setup (a bed that cannot be filled, an unwritable
/// folder) — failed evaluations are penalized inside.
pub fn calibrate(cal: &Calibration, opts: &RunOptions) -> Result<Outcome, CalibrateError> {
    calibrate_with(cal, opts, None)
}

/// [`calibrate`], the points missing from the store made by `remote` (a Slurm cluster) when
/// given, else in this process.
pub fn calibrate_with(
    cal: &Calibration,
    opts: &RunOptions,
    remote: Option<Arc<dyn super::store::Remote>>,
) -> Result<Outcome, CalibrateError> {
    let t0 = Instant::now();
    let evaluations_dir = opts.out.join("evaluations");
    let counts = Store::count_in(&evaluations_dir);
    if opts.resume && counts.good == 0 {
        return Err(CalibrateError::NothingToResume(evaluations_dir));
    }
    std::fs::create_dir_all(&opts.out).map_err(folder("the results folder", &opts.out))?;
    // The temporaries of a run killed while it wrote its reports or its log.
    safe::sweep_temporaries(&opts.out);
    // With a remote executor its tasks may be writing into the store right now (a driver
    // started again while its jobs run): their temporaries are theirs.
    let store = Store::open_with(&evaluations_dir, opts.sink.clone(), remote.is_none())?;
    let mut problem = search_problem(cal, opts)?;

    let budget = cal.solver.evaluations;
    let pb = bar(
        budget as u64,
        opts.progress,
        "{spinner} [{elapsed_precise}] evaluation {pos}/{len} {wide_bar} {msg}",
    );
    let dir = evaluations_dir.display();
    if counts.good > 0 {
        // Only those made with this calibration's settings can be asked for again.
        let matching = counts.matching(&Store::settings_of(cal));
        let what = match matching {
            0 => "none of them was made with this calibration's settings (its points, drum, \
                  material or [simulation]), so none is expected to be reused"
                .to_string(),
            m if m == counts.good => "all were made with this calibration's settings and are \
                                       reused wherever the search asks for their parameters"
                .to_string(),
            m => format!(
                "{m} of them were made with this calibration's settings and are reused wherever \
                 the search asks for their parameters; the other {} are kept, unused",
                counts.good - m
            ),
        };
        say(
            &pb,
            format!(
                "{}: {} stored point evaluations in {dir}; {what}",
                cal.name, counts.good
            ),
        );
    }
    if counts.tampered > 0 {
        say(
            &pb,
            format!(
                "{}: {} stored evaluations in {dir} did not match their checksum (edited or \
                 corrupted, or written before checksums) and are computed again",
                cal.name, counts.tampered
            ),
        );
    }
    let unreadable = counts.unreadable;
    if unreadable > 0 {
        say(
            &pb,
            format!(
                "{}: {unreadable} files in {} are not readable evaluations (truncated or \
                 foreign); the points they held are computed again",
                cal.name,
                evaluations_dir.display()
            ),
        );
    }
    let prior = match &cal.solver.prior {
        Some(name) => Some(load_prior(name, &opts.out)?),
        None => None,
    };
    let n = problem.space.dim();
    let k = cal.solver.design_size(n);
    // The convergence test looks at the last simplex (n + 1) or the last swarm (k).
    let window = match cal.solver.method {
        Method::NelderMead => n + 1,
        Method::ParticleSwarm => k,
        Method::Bayesian => (n + 1).max(bayes::batch_size(cal)),
    };
    let log_path = opts.out.join("evaluations.jsonl");
    let log =
        JsonLines::create(&log_path, store.halt().clone()).map_err(folder("the log", &log_path))?;
    let record = Record::new(
        problem.space.clone(),
        Limits {
            budget,
            window,
            x_tolerance: cal.solver.x_tolerance,
        },
    )
    .halt_on(store.halt().clone())
    .observe(&log)
    .observe(Progress::new(pb.clone(), &cal.name, budget));
    let search_result = {
        let mut cached = Cached::new(&problem, store.clone()).with_remote(remote.clone());
        let mut ranked: Vec<(f64, Vec<f64>)> = Vec::new();
        if let Some((prior_store, prior_evals, path)) = &prior {
            cached = cached.with_prior(prior_store.clone());
            let units = prior_units(&problem.space, prior_evals);
            for u in &units {
                if cached.has_all(&problem.trial(u), 0) {
                    let Ok(s) = record.evaluate_prior(&cached, u) else {
                        return Err(halted(cal, &record, &store, &pb));
                    };
                    ranked.push((s, u.clone()));
                }
            }
            say(
                &pb,
                format!(
                    "{}: {} of the {} evaluations in {} are the same simulations and start the \
                     search{}",
                    cal.name,
                    ranked.len(),
                    units.len(),
                    path.display(),
                    if ranked.len() >= k {
                        " (no initial design needed)"
                    } else {
                        ""
                    }
                ),
            );
        }
        if ranked.len() < k {
            let design = latin_hypercube(k, n, cal.solver.seed);
            let Ok(costs) = record.evaluate_design(&cached, &design) else {
                return Err(halted(cal, &record, &store, &pb));
            };
            ranked.extend(costs.into_iter().zip(design));
        }
        ranked.sort_by(|a, b| a.0.total_cmp(&b.0));
        ranked.truncate(ranked.len().max(k).min(match cal.solver.method {
            Method::ParticleSwarm => k,
            _ => usize::MAX,
        }));
        search(cal, &record, &cached, &ranked)
    };
    if store.halt().is_set() {
        return Err(halted(cal, &record, &store, &pb));
    }
    let stopped_by = match (record.stopped(), search_result) {
        // Whatever the solver says, a search that used its whole budget ended by it.
        _ if record.budget_used() >= budget => SearchEnd::Budget,
        (Some(Stop::Budget), _) => SearchEnd::Budget,
        (Some(Stop::Converged), _) => {
            say(
                &pb,
                format!(
                    "{}: converged: the last {window} evaluations lie within {} of the best \
                     point in every unit-cube coordinate after {} evaluations",
                    cal.name,
                    cal.solver.x_tolerance,
                    record.budget_used()
                ),
            );
            SearchEnd::Converged
        }
        (None, Ok(Some(TerminationReason::SolverExit(why)))) if why == bayes::GAIN_STOP => {
            say(
                &pb,
                format!(
                    "{}: the model expects less than {} deg of gain from another evaluation: \
                     stopped after {} evaluations",
                    cal.name,
                    cal.solver.min_gain_deg,
                    record.budget_used()
                ),
            );
            SearchEnd::Gain
        }
        (None, Ok(Some(TerminationReason::SolverConverged))) => SearchEnd::Tolerance,
        (None, Ok(Some(TerminationReason::MaxItersReached))) => SearchEnd::Iterations,
        (None, Ok(other)) => SearchEnd::Other(format!("{other:?}")),
        (None, Err(e)) => {
            say(
                &pb,
                format!("optimizer stopped: {e}; reporting the best evaluation so far"),
            );
            SearchEnd::Other(format!("optimizer error: {e}"))
        }
    };
    pb.finish_and_clear();
    // Under noise the surrogate's answer is the evaluation its model scores best, not the
    // lowest draw of the noise.
    let search_best = match cal.solver.method {
        Method::Bayesian => bayes::answer(cal, &record.evaluations()).or_else(|| record.best()),
        _ => record.best(),
    }
    .ok_or(CalibrateError::NoEvaluation)?;
    // Even the best evaluation failed at some point: nothing to fit, confirm or probe. The
    // reports are written (they show why), without a fitted material, and the run fails.
    let failed = !search_best.errors.is_empty();
    // A confirmation that cannot start (a bed that cannot be filled) is reported, and the
    // search's best is written as without one: the search is not lost.
    let confirmed = match cal.solver.confirm_candidates {
        _ if failed => None,
        0 => None,
        _ => match confirmation(&mut problem, &record, &store, opts, remote.clone()) {
            Ok(c) => Some(c),
            Err(Interrupted::Halted(_)) => return Err(halted(cal, &record, &store, &pb)),
            Err(Interrupted::Bed(e)) => {
                eprintln!(
                    "{}: confirmation skipped, reporting the search's best: {e}",
                    cal.name
                );
                None
            }
        },
    };
    let (best, confirmation) = match confirmed {
        Some(c) => {
            let chosen = record
                .evaluations()
                .into_iter()
                .find(|e| e.index == c.chosen().evaluation)
                .expect("the chosen candidate is a logged evaluation");
            (chosen, Some(c))
        }
        None => (search_best, None),
    };
    let sensitivity = if cal.solver.sensitivity && !failed {
        let cached = Cached::new(&problem, store.clone()).with_remote(remote.clone());
        match sensitivity(&record, &cached, &best, opts.progress) {
            Ok(s) => Some(s),
            Err(Halted) => return Err(halted(cal, &record, &store, &pb)),
        }
    } else {
        None
    };
    // A failed write of the log at the last evaluation: no evaluation is left to stop.
    if store.halt().is_set() {
        return Err(halted(cal, &record, &store, &pb));
    }
    log.finish().map_err(ReportError::from)?;
    let evaluations = record.evaluations();
    let best = match &confirmation {
        Some(c) => c.reported(&best),
        None => best,
    };
    let at_bound = uncertainty::at_bound(cal, &best);
    for w in uncertainty::at_bound_warnings(cal, &at_bound) {
        eprintln!("warning: {w}");
    }
    let uncertainty = match uncertainty::assess(cal, &evaluations, &best) {
        Ok(u) => Some(u),
        Err(why) => {
            eprintln!("{}: no uncertainty: {why}", cal.name);
            None
        }
    };
    // The best's frames as stored by the search (on its beds), for report.html.
    let frames = Cached::new(&problem, store.clone()).frames_at(&best.unit);
    let mut outcome = Outcome {
        name: cal.name.clone(),
        best,
        evaluations,
        sensitivity,
        confirmation,
        stopped: stopped_by,
        wall_s: t0.elapsed().as_secs_f64(),
        files: Vec::new(),
        at_bound,
        uncertainty,
        frames,
    };
    outcome.files = report::write_all(cal, &outcome, &opts.out)?;
    if let Some(first) = outcome.best.errors.first() {
        return Err(CalibrateError::NotFitted {
            index: outcome.best.index,
            failed: outcome.best.errors.len(),
            points: cal.points.len(),
            first: first.clone(),
            log: log_path,
        });
    }
    Ok(outcome)
}

/// The optimizer from the `ranked` initial design (best first), within the budget and the
/// convergence test of `record`: argmin's termination reason, or its error.
fn search(
    cal: &Calibration,
    record: &Record,
    cached: &Cached,
    ranked: &[(f64, Vec<f64>)],
) -> Result<Option<TerminationReason>, argmin::core::Error> {
    let n = cal.parameters.len();
    let k = ranked.len();
    let budget = cal.solver.evaluations as u64;
    let cost = Search::new(record, cached);
    match cal.solver.method {
        Method::NelderMead => {
            let simplex: Vec<Vec<f64>> = ranked.iter().take(n + 1).map(|r| r.1.clone()).collect();
            let solver = NelderMead::new(simplex).with_sd_tolerance(cal.solver.tolerance_deg)?;
            Executor::new(cost, Budgeted::new(solver, record))
                .configure(|s| s.max_iters(budget))
                .ctrlc(false)
                .run()
                .map(|r| r.state().get_termination_reason().cloned())
        }
        Method::Bayesian => {
            let solver = Bayesian::new(cal, record, bayes::batch_size(cal));
            Executor::new(cost.batched(), Budgeted::new(solver, record))
                .configure(|s| {
                    s.param(ranked[0].1.clone())
                        .cost(ranked[0].0)
                        .max_iters(budget)
                })
                .ctrlc(false)
                .run()
                .map(|r| r.state().get_termination_reason().cloned())
        }
        Method::ParticleSwarm => {
            let mut rng = Xoshiro256PlusPlus::seed_from_u64(cal.solver.seed ^ 0x5157);
            let swarm: Vec<Particle<Vec<f64>, f64>> = ranked
                .iter()
                .map(|(c, u)| Particle::new(u.clone(), *c, random_vector(&mut rng, n, -0.25, 0.25)))
                .collect();
            let solver = ParticleSwarm::new((vec![0.0; n], vec![1.0; n]), k)
                .with_rng_generator(Xoshiro256PlusPlus::seed_from_u64(cal.solver.seed));
            Executor::new(cost, Budgeted::new(solver, record))
                .configure(|s| s.population(swarm).max_iters(budget))
                .ctrlc(false)
                .run()
                .map(|r| r.state().get_termination_reason().cloned())
        }
    }
}

/// The settled bed of point `p` filled with `sim.seed` (from `cache` when there), with its
/// cache key.
pub fn keyed_bed(
    cal: &Calibration,
    p: &crate::config::calibration::OperatingPoint,
    sim: &SimulationSpec,
    cache: &Path,
) -> Result<(crate::drum::fill::SettledBed, String), BedError> {
    let b = point::bed(p, &cal.material, sim, Some(cache))?;
    let k = bed_key(
        &p.geometry,
        &cal.material,
        p.particles,
        sim.seed,
        point::time_step(p, &cal.material, sim),
    );
    Ok((b, k))
}

/// The problem of `cal` on its search's beds (fill seed `[simulation] seed`), with its warm
/// start's rolling states: settled and turned once, then taken from the cache `opts.cache`.
pub fn search_problem<'a>(
    cal: &'a Calibration,
    opts: &RunOptions,
) -> Result<Problem<'a>, BedError> {
    let beds = settle_beds(cal, &cal.simulation, opts)?;
    let rolling = rolling_states(cal, &cal.simulation, &beds, opts)?;
    let mut problem = Problem::new(cal, beds);
    if let Some(states) = rolling {
        problem.set_rolling(0, states);
    }
    Ok(problem)
}

/// Adds to `problem` the bed set of fill seed `seed` (settled, and turned for the warm start
/// when it is on; from the cache `opts.cache` when there): its index, as the confirmation's
/// beds are made.
pub fn add_bed_set(problem: &mut Problem, seed: u64, opts: &RunOptions) -> Result<usize, BedError> {
    let cal = problem.cal;
    let sim = SimulationSpec {
        seed,
        ..cal.simulation.clone()
    };
    let beds = settle_beds(cal, &sim, opts)?;
    let rolling = rolling_states(cal, &sim, &beds, opts)?;
    let set = problem.add_beds(seed, beds);
    if let Some(states) = rolling {
        problem.set_rolling(set, states);
    }
    Ok(set)
}

/// Settled beds of every point filled with `sim.seed`, with their cache keys (identical ones
/// come from the cache after the first).
fn settle_beds(
    cal: &Calibration,
    sim: &SimulationSpec,
    opts: &RunOptions,
) -> Result<Beds, BedError> {
    let pb = bar(
        cal.points.len() as u64,
        opts.progress,
        &format!(
            "{{spinner}} settling beds (seed {}) {{pos}}/{{len}} [{{elapsed_precise}}]",
            sim.seed
        ),
    );
    let beds = cal
        .points
        .par_iter()
        .map(|p| {
            let b = keyed_bed(cal, p, sim, &opts.cache);
            pb.inc(1);
            b
        })
        .collect::<Result<Vec<_>, BedError>>()?;
    pb.finish_and_clear();
    Ok(beds)
}

/// With `[simulation] warm_start`, the rolling steady state of every point that starts warm
/// ([`point::warm_lead`]) from its bed in `beds` (made once, then from the cache); `None`
/// when warm start is off.
fn rolling_states(
    cal: &Calibration,
    sim: &SimulationSpec,
    beds: &Beds,
    opts: &RunOptions,
) -> Result<Option<Vec<Option<RollingState>>>, BedError> {
    if !sim.warm_start {
        return Ok(None);
    }
    let pb = bar(
        cal.points.len() as u64,
        opts.progress,
        &format!(
            "{{spinner}} rolling states for the warm start (seed {}) {{pos}}/{{len}} \
             [{{elapsed_precise}}]",
            sim.seed
        ),
    );
    let states = cal
        .points
        .par_iter()
        .zip(beds)
        .map(|(p, (bed, _))| {
            let s = point::warm_lead(p, sim)
                .map(|_| point::rolling(p, &cal.material, sim, bed, Some(&opts.cache)))
                .transpose();
            pb.inc(1);
            s
        })
        .collect::<Result<Vec<_>, BedError>>()?;
    pb.finish_and_clear();
    Ok(Some(states))
}

/// Why the confirmation did not finish.
#[derive(Debug, thiserror::Error)]
enum Interrupted {
    /// A bed of another seed could not be filled (the confirmation is skipped).
    #[error(transparent)]
    Bed(#[from] BedError),
    /// A write failed (the run stops).
    #[error(transparent)]
    Halted(#[from] Halted),
}

/// Evaluates the best `confirm_candidates` of the search on `confirm_beds` more bed sets
/// (fill seeds `seed + 1, ...`) and chooses the best on average ([`confirm`]).
fn confirmation(
    problem: &mut Problem,
    record: &Record,
    store: &Store,
    opts: &RunOptions,
    remote: Option<Arc<dyn super::store::Remote>>,
) -> Result<Confirmation, Interrupted> {
    let cal = problem.cal;
    let cands = confirm::candidates(&record.evaluations(), cal.solver.confirm_candidates);
    let mut seeds = vec![cal.simulation.seed];
    let mut sets = Vec::new();
    for k in 1..=cal.solver.confirm_beds as u64 {
        let seed = cal.simulation.seed.wrapping_add(k);
        sets.push(add_bed_set(problem, seed, opts)?);
        seeds.push(seed);
    }
    let cached = Cached::new(problem, store.clone()).with_remote(remote);
    let pb = bar(
        (cands.len() * sets.len()) as u64,
        opts.progress,
        "{spinner} [{elapsed_precise}] confirmation {pos}/{len} {wide_bar} {msg} ETA {eta}",
    );
    // Every candidate on every set at once (one job array on a cluster).
    let requests: Vec<(Vec<f64>, usize)> = cands
        .iter()
        .flat_map(|c| sets.iter().map(|&set| (c.unit.clone(), set)))
        .collect();
    super::objective::Simulator::prepare(&cached, &requests);
    let mut combined = Vec::new();
    for c in &cands {
        let others = sets
            .iter()
            .map(|&set| {
                let e = record.evaluate(&cached, &c.unit, Phase::Confirm, set);
                pb.inc(1);
                e
            })
            .collect::<Result<Vec<Evaluation>, Halted>>();
        let others = others.inspect_err(|_| pb.finish_and_clear())?;
        let m = confirm::combine(cal, c, &others);
        pb.set_message(format!(
            "evaluation {}: MAE {:.2} on its bed, {:.2} averaged over {} beds",
            c.index,
            c.mae_deg.unwrap_or(c.score_deg),
            m.mae_deg.unwrap_or(m.score_deg),
            seeds.len()
        ));
        combined.push(m);
    }
    pb.finish_and_clear();
    Ok(confirm::choose(seeds, combined))
}

/// Central (or one-sided at a bound) differences of every simulated angle with respect to
/// every fitted parameter, a `sensitivity_step` of its range around the optimum.
fn sensitivity(
    record: &Record,
    cached: &Cached,
    best: &Evaluation,
    progress: bool,
) -> Result<Sensitivity, Halted> {
    let problem = super::objective::Simulator::problem(cached);
    let cal = problem.cal;
    let n = problem.space.dim();
    let h = cal.solver.sensitivity_step;
    let pb = bar(
        2 * n as u64,
        progress,
        "{spinner} sensitivity {pos}/{len} [{elapsed_precise}] ETA {eta}",
    );
    let probes = |j: usize| report::probe_pair(&best.unit, j, h);
    // Every probe at once (one job array on a cluster).
    let requests: Vec<(Vec<f64>, usize)> = (0..n)
        .flat_map(|j| {
            let (lo, hi) = probes(j);
            [(lo, 0), (hi, 0)]
        })
        .collect();
    super::objective::Simulator::prepare(cached, &requests);
    let mut rows = Vec::new();
    for j in 0..n {
        let (lo, hi) = probes(j);
        let a = record
            .evaluate(cached, &lo, Phase::Sensitivity, 0)
            .inspect_err(|_| pb.finish_and_clear())?;
        pb.inc(1);
        let b = record
            .evaluate(cached, &hi, Phase::Sensitivity, 0)
            .inspect_err(|_| pb.finish_and_clear())?;
        pb.inc(1);
        let p = &problem.space.parameters[j];
        rows.push(SensitivityRow::between(p.name(), &a, &b));
    }
    pb.finish_and_clear();
    // The noise of a simulated mean angle: its standard error over the frames or passes.
    let noise: Vec<f64> = best
        .stds
        .iter()
        .zip(&best.samples)
        .map(|(s, &k)| s.map_or(0.0, |s| s / (k.max(1) as f64).sqrt()))
        .collect();
    Ok(report::sensitivity_from(rows, &noise, &best.samples, cal))
}

/// The earlier calibration `name` (`[solver] prior`): its store and logged evaluations, and
/// its folder (beside `out`, this calibration's results folder, or a path).
fn load_prior(name: &str, out: &Path) -> Result<(Store, Vec<Evaluation>, PathBuf), CalibrateError> {
    let given = Path::new(name);
    let dir = if given.is_absolute() {
        given.to_path_buf()
    } else {
        out.parent().unwrap_or(Path::new(".")).join(given)
    };
    let fail = |why: String| CalibrateError::Prior {
        name: name.to_string(),
        path: dir.clone(),
        why,
    };
    let log = dir.join("evaluations.jsonl");
    let text = std::fs::read_to_string(&log)
        .map_err(|e| fail(format!("cannot read {}: {e}", log.display())))?;
    let evals = text
        .lines()
        .filter(|l| !l.trim().is_empty())
        .map(serde_json::from_str::<Evaluation>)
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| fail(format!("{} is not an evaluation log: {e}", log.display())))?;
    let store = Store::open(&dir.join("evaluations")).map_err(|e| fail(e.to_string()))?;
    Ok((store, evals, dir))
}

/// The distinct search points of an earlier calibration's log in this calibration's unit cube:
/// those on the search's beds whose values of this calibration's parameters are all given and
/// inside its ranges.
fn prior_units(space: &super::space::Space, evals: &[Evaluation]) -> Vec<Vec<f64>> {
    let mut seen = std::collections::HashSet::new();
    evals
        .iter()
        .filter(|e| e.phase.in_search() && e.bed_seed.is_none() && e.errors.is_empty())
        .filter_map(|e| {
            let values: Option<Vec<f64>> = space
                .parameters
                .iter()
                .map(|p| e.parameters.get(p.parameter.name()).copied())
                .collect();
            let u = space.unit(&values?);
            u.iter()
                .all(|x| (-1e-9..=1.0 + 1e-9).contains(x))
                .then(|| u.iter().map(|x| x.clamp(0.0, 1.0)).collect::<Vec<f64>>())
        })
        .filter(|u| {
            seen.insert(
                space
                    .values(u)
                    .iter()
                    .map(|v| v.to_bits())
                    .collect::<Vec<_>>(),
            )
        })
        .collect()
}

/// The results folder of a calibration in `out`.
pub fn results_dir(out: &Path, cal: &Calibration) -> PathBuf {
    out.join(&cal.name)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::calibration::CalibrationFile;

    /// Two points on a small drum with short runs (well under a second each).
    fn tiny() -> Calibration {
        let point = |rpm: f64, mean: f64| {
            format!(
                "[[experiment]]\ndrum = {{ configuration = \"0L+0I\", diameter_m = 0.1, \
                 length_m = 0.03 }}\nparticles = 40\nrpm = {rpm}\nmeasured = {{ mean_deg = \
                 {mean} }}\n"
            )
        };
        let text = format!(
            "name = \"tiny\"\nmaterial = \"dry\"\n{}{}[parameters]\nsliding_friction_pp = \
             {{ min = 0.1, max = 0.8 }}\n[solver]\nevaluations = 6\ninitial_points = 3\n\
             sensitivity = false\nx_tolerance = 0.0\n[simulation]\nwarmup_s = 0.1\n\
             measure_s = 0.2\nframe_interval_s = 0.1\nframe_size = 64\n",
            point(10.0, 30.0),
            point(20.0, 33.0)
        );
        let f: CalibrationFile = crate::config::parse_toml(&text, "<test>").unwrap();
        f.resolve(Path::new("tiny.toml")).unwrap()
    }

    fn options(out: &Path, cache: &Path, sink: Arc<dyn Sink>) -> RunOptions {
        RunOptions {
            out: out.to_path_buf(),
            cache: cache.to_path_buf(),
            resume: false,
            progress: false,
            sink,
        }
    }

    /// Every file under `dir`, recursively.
    fn files(dir: &Path) -> Vec<PathBuf> {
        let mut out = Vec::new();
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                out.extend(files(&p));
            } else {
                out.push(p);
            }
        }
        out
    }

    #[test]
    fn a_full_disk_stops_the_run_at_its_first_failed_store_write_and_loses_nothing_stored() {
        let cal = tiny();
        let root = tempfile::tempdir().unwrap();
        let cache = root.path().join("cache");
        // The run on a roomy disk: the size of an entry, and the answer.
        let full_out = root.path().join("roomy");
        let full = calibrate(&cal, &options(&full_out, &cache, Arc::new(safe::Disk))).unwrap();
        // What one point takes on disk: its entry and the frame kept beside it.
        let size = |p: &Path| std::fs::metadata(p).map_or(0, |m| m.len() as usize);
        let json = |p: &PathBuf| p.extension().is_some_and(|x| x == "json");
        let entry = files(&full_out.join("evaluations"))
            .iter()
            .filter(|p| json(p))
            .map(|p| size(p) + size(&p.with_extension("png")))
            .max()
            .unwrap();
        // The best evaluation's frames came back from the store into the report.
        assert!(full.frames.iter().all(Option::is_some), "{:?}", full.frames);
        let html = std::fs::read_to_string(full_out.join("report.html")).unwrap();
        assert_eq!(
            super::super::html::data_uris(&html).len(),
            2,
            "a frame per point"
        );
        assert!(!html.contains("no-frame"));

        // Room for two entries: the first evaluation (two points) is stored, the second's
        // first write fails.
        let out = root.path().join("full");
        let disk = Arc::new(safe::FillingDisk::new(2 * entry + entry / 2));
        let e = calibrate(&cal, &options(&out, &cache, disk)).unwrap_err();
        let CalibrateError::Stopped(s) = &e else {
            panic!("not stopped: {e}");
        };
        assert!(s.write.is_disk_full(), "{e}");
        let store = out.join("evaluations");
        assert_eq!(s.store, store);
        assert_eq!(s.stored, 2);
        // Evaluations 2 to 6 are left, two points each.
        assert_eq!(s.points_left, 10);
        // One point's entry and frame (frames of other parameters compress differently).
        assert!(
            s.entry_bytes.abs_diff(entry) < entry / 4,
            "{s:?} against {entry}"
        );
        let msg = e.to_string();
        for part in [
            "is full",
            &store.display().to_string(),
            "needs about",
            "up to 10 more point evaluations",
            "The 2 evaluations stored",
        ] {
            assert!(msg.contains(part), "{part:?} in {msg}");
        }
        // What was stored is intact; no temporary is left anywhere; the log holds the one
        // evaluation made before the disk filled (none started after).
        let roomy = Store::open(&full_out.join("evaluations")).unwrap();
        let kept = Store::open(&store).unwrap();
        let names: Vec<PathBuf> = files(&out);
        assert!(
            names
                .iter()
                .all(|p| !p.file_name().unwrap().to_string_lossy().contains(".tmp")),
            "{names:?}"
        );
        let entries: Vec<&PathBuf> = names
            .iter()
            .filter(|p| p.starts_with(&store) && json(p))
            .collect();
        assert_eq!(entries.len(), 2);
        for p in entries {
            let key = p.file_stem().unwrap().to_str().unwrap();
            // The same simulation as on the roomy disk (all but its wall time).
            let (mut a, b) = (kept.get(key).unwrap(), roomy.get(key).unwrap());
            a.result.wall_s = b.result.wall_s;
            assert_eq!(a, b);
        }
        let log = std::fs::read_to_string(out.join("evaluations.jsonl")).unwrap();
        assert_eq!(log.lines().count(), 1, "{log}");

        // Space freed: the same run continues from the stored entries to the same answer.
        let again = calibrate(&cal, &options(&out, &cache, Arc::new(safe::Disk))).unwrap();
        assert!(again.evaluations[0].reused);
        assert!(
            again.frames.iter().all(Option::is_some),
            "{:?}",
            again.frames
        );
        assert_eq!(again.best, {
            let mut b = full.best.clone();
            b.reused = again.best.reused;
            b.wall_s = again.best.wall_s;
            b
        });
        assert_eq!(again.evaluations.len(), full.evaluations.len());
    }

    #[test]
    fn the_bayesian_search_is_the_same_at_any_thread_count_and_reports_its_uncertainty() {
        let mut cal = tiny();
        cal.solver.method = Method::Bayesian;
        cal.solver.evaluations = 8;
        cal.solver.batch = Some(2);
        cal.solver.min_gain_deg = 0.0;
        let root = tempfile::tempdir().unwrap();
        let cache = root.path().join("cache");
        let run = |threads: usize, name: &str| {
            let out = root.path().join(name);
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| calibrate(&cal, &options(&out, &cache, Arc::new(safe::Disk))))
                .unwrap()
        };
        let (a, b) = (run(1, "one"), run(2, "two"));
        let key = |o: &Outcome| {
            o.evaluations
                .iter()
                .map(|e| {
                    (
                        e.phase,
                        e.unit.clone(),
                        e.angles.clone(),
                        e.score_deg.to_bits(),
                    )
                })
                .collect::<Vec<_>>()
        };
        assert_eq!(key(&a), key(&b));
        assert_eq!(a.best.unit, b.best.unit);
        // The design (3), then the solver's batches within the budget of 8.
        let phases: Vec<Phase> = a.evaluations.iter().map(|e| e.phase).collect();
        assert_eq!(phases.len(), 8, "{phases:?}");
        assert!(
            phases[3..].iter().all(|p| *p == Phase::Solver),
            "{phases:?}"
        );
        let json: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(root.path().join("one/calibration.json")).unwrap(),
        )
        .unwrap();
        assert_eq!(json["method"], "bayesian");
        let u = &json["uncertainty"]["sliding_friction_pp"];
        let (lo, hi) = (u["low"].as_f64().unwrap(), u["high"].as_f64().unwrap());
        let fit = a.best.parameters["sliding_friction_pp"];
        assert!(
            lo <= fit && fit <= hi && (0.1..=0.8).contains(&lo),
            "{lo} {fit} {hi}"
        );
        assert!(json["identifiability"]["sliding_friction_pp"].is_string());
        assert!(json["at_bound"].is_array());
    }

    #[test]
    fn a_prior_calibration_of_the_same_simulations_starts_the_search_without_a_design() {
        let root = tempfile::tempdir().unwrap();
        let cache = root.path().join("cache");
        let opts = |name: &str| options(&root.path().join(name), &cache, Arc::new(safe::Disk));
        let dry = tiny();
        let first = calibrate(&dry, &opts("tiny")).unwrap();
        // The next level: the same drums, material and settings, other measured angles.
        let mut wet = tiny();
        wet.name = "wet".into();
        for p in &mut wet.points {
            p.measured_mean_deg += 3.0;
        }
        wet.solver.prior = Some("tiny".into());
        wet.solver.method = Method::Bayesian;
        wet.solver.batch = Some(1);
        let next = calibrate(&wet, &opts("wet")).unwrap();
        let carried: Vec<&Evaluation> = next
            .evaluations
            .iter()
            .filter(|e| e.phase == Phase::Prior)
            .collect();
        let space = super::super::space::Space {
            parameters: dry.parameters.clone(),
        };
        let distinct = super::prior_units(&space, &first.evaluations);
        assert_eq!(carried.len(), distinct.len());
        assert!(carried.iter().all(|e| e.reused && e.wall_s == 0.0));
        // Scored against the new measurements.
        let e = carried[0];
        let (score, _) = super::super::objective::score(&wet, &e.angles);
        assert_eq!(e.score_deg, score);
        // No design: the budget went to the solver.
        assert!(!next.evaluations.iter().any(|e| e.phase == Phase::Design));
        assert_eq!(
            next.evaluations
                .iter()
                .filter(|e| e.phase == Phase::Solver)
                .count(),
            wet.solver.evaluations.min(
                next.evaluations
                    .iter()
                    .filter(|e| e.phase.in_budget())
                    .count()
            )
        );
        // A prior of other simulations (another restitution) carries nothing.
        let mut other = wet.clone();
        other.name = "other".into();
        crate::config::calibration::Parameter::RestitutionPp.set(&mut other.material, 0.3);
        let o = calibrate(&other, &opts("other")).unwrap();
        assert!(!o.evaluations.iter().any(|e| e.phase == Phase::Prior));
        assert!(o.evaluations.iter().any(|e| e.phase == Phase::Design));
        // A prior that does not exist: the value and where it was looked for.
        let mut missing = wet.clone();
        missing.solver.prior = Some("nowhere".into());
        let err = calibrate(&missing, &opts("missing"))
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("prior = \"nowhere\"") && err.contains("evaluations.jsonl"),
            "{err}"
        );
    }
}
