//! One calibration from start to report: settle the beds, evaluate the initial design, run the
//! optimizer within the budget, probe the optimum for the sensitivity note, write the outputs.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context as _;
use argmin::core::{Executor, State, TerminationReason};
use argmin::solver::neldermead::NelderMead;
use argmin::solver::particleswarm::{Particle, ParticleSwarm};
use indicatif::{ProgressBar, ProgressStyle};
use rand_xoshiro::Xoshiro256PlusPlus;
use rand_xoshiro::rand_core::SeedableRng;
use rayon::prelude::*;

use super::config::{Calibration, Method, SimulationSpec};
use super::confirm::{self, Confirmation};
use super::objective::{Beds, BudgetSpent, Converged, Cost, Evaluation, Objective, Phase, say};
use super::point;
use super::report::{self, Sensitivity, SensitivityRow};
use super::space::{latin_hypercube, random_vector};
use super::store::Store;
use crate::drum::fill::bed_key;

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
}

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
            SearchEnd::Other(why) => why,
        }
    }
}

fn bar(len: u64, show: bool, template: &str) -> ProgressBar {
    if !show {
        return ProgressBar::hidden();
    }
    let pb = ProgressBar::new(len);
    pb.set_style(ProgressStyle::with_template(template).expect("valid template"));
    pb
}

/// Runs `cal`; errors are about the setup (a bed that cannot be filled, an unwritable
/// folder) — failed evaluations are penalized inside.
pub fn calibrate(cal: &Calibration, opts: &RunOptions) -> anyhow::Result<Outcome> {
    let t0 = Instant::now();
    let (stored, unreadable) = Store::count_in(&opts.out.join("evaluations"));
    if opts.resume && stored == 0 {
        anyhow::bail!(
            "--resume: no stored evaluations in {}; run without --resume to start",
            opts.out.join("evaluations").display()
        );
    }
    std::fs::create_dir_all(&opts.out)
        .with_context(|| format!("cannot create the results folder {}", opts.out.display()))?;
    let store = Store::open(&opts.out.join("evaluations"))?;
    let beds = settle_beds(cal, &cal.simulation, opts)?;

    let budget = cal.solver.evaluations;
    let pb = bar(
        budget as u64,
        opts.progress,
        "{spinner} [{elapsed_precise}] evaluation {pos}/{len} {wide_bar} {msg} ETA {eta}",
    );
    if stored > 0 {
        say(
            &pb,
            format!(
                "{}: {stored} stored point evaluations in {} are reused",
                cal.name,
                opts.out.join("evaluations").display()
            ),
        );
    }
    if unreadable > 0 {
        say(
            &pb,
            format!(
                "{}: {unreadable} files in {} are not readable evaluations (truncated or \
                 foreign); the points they held are computed again",
                cal.name,
                opts.out.join("evaluations").display()
            ),
        );
    }
    let mut obj = Objective::new(
        cal,
        beds,
        store,
        Some(&opts.out.join("evaluations.jsonl")),
        pb.clone(),
    )?;
    let n = obj.space.dim();
    let k = cal
        .solver
        .initial_points
        .unwrap_or(2 * n + 1)
        .clamp(n + 1, budget);
    let design = latin_hypercube(k, n, cal.solver.seed);
    let costs = obj.evaluate_design(&design);
    let mut ranked: Vec<(f64, Vec<f64>)> = costs.into_iter().zip(design).collect();
    ranked.sort_by(|a, b| a.0.total_cmp(&b.0));

    let result = match cal.solver.method {
        Method::NelderMead => {
            let simplex: Vec<Vec<f64>> = ranked.iter().take(n + 1).map(|r| r.1.clone()).collect();
            let solver = NelderMead::new(simplex).with_sd_tolerance(cal.solver.tolerance_deg)?;
            Executor::new(Cost(&obj, n + 1), solver)
                .configure(|s| s.max_iters(budget as u64))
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
            Executor::new(Cost(&obj, k), solver)
                .configure(|s| s.population(swarm).max_iters(budget as u64))
                .ctrlc(false)
                .run()
                .map(|r| r.state().get_termination_reason().cloned())
        }
    };
    let stopped = match result {
        // Whatever the solver says, a search that used its whole budget ended by it.
        _ if obj.budget_used() >= budget => SearchEnd::Budget,
        Ok(Some(TerminationReason::SolverConverged)) => SearchEnd::Tolerance,
        Ok(Some(TerminationReason::MaxItersReached)) => SearchEnd::Iterations,
        Ok(other) => SearchEnd::Other(format!("{other:?}")),
        Err(e) if e.downcast_ref::<BudgetSpent>().is_some() => SearchEnd::Budget,
        Err(e) if e.downcast_ref::<Converged>().is_some() => {
            say(
                &pb,
                format!("{}: {e} after {} evaluations", cal.name, obj.budget_used()),
            );
            SearchEnd::Converged
        }
        Err(e) => {
            say(
                &pb,
                format!("optimizer stopped: {e}; reporting the best evaluation so far"),
            );
            SearchEnd::Other(format!("optimizer error: {e}"))
        }
    };
    pb.finish_and_clear();
    let search_best = obj
        .best()
        .ok_or_else(|| anyhow::anyhow!("no evaluation was made"))?;
    // Even the best evaluation failed at some point: nothing to fit, confirm or probe. The
    // reports are written (they show why), without a fitted material, and the run fails.
    let failed = !search_best.errors.is_empty();
    // A confirmation that cannot start (a bed that cannot be filled) is reported, and the
    // search's best is written as without one: the search is not lost.
    let confirmed = match cal.solver.confirm_candidates {
        _ if failed => None,
        0 => None,
        _ => match confirmation(&mut obj, opts) {
            Ok(c) => Some(c),
            Err(e) => {
                eprintln!(
                    "{}: confirmation skipped, reporting the search's best: {e:#}",
                    cal.name
                );
                None
            }
        },
    };
    let (best, confirmation) = match confirmed {
        Some(c) => {
            let chosen = obj
                .evaluations()
                .into_iter()
                .find(|e| e.index == c.chosen().evaluation)
                .expect("the chosen candidate is a logged evaluation");
            (chosen, Some(c))
        }
        None => (search_best, None),
    };
    let sensitivity =
        (cal.solver.sensitivity && !failed).then(|| sensitivity(&obj, &best, opts.progress));
    let evaluations = obj.evaluations();
    let best = match &confirmation {
        Some(c) => c.reported(&best),
        None => best,
    };
    let mut outcome = Outcome {
        name: cal.name.clone(),
        best,
        evaluations,
        sensitivity,
        confirmation,
        stopped,
        wall_s: t0.elapsed().as_secs_f64(),
        files: Vec::new(),
    };
    outcome.files = report::write_all(cal, &outcome, &opts.out)?;
    if !outcome.best.errors.is_empty() {
        return Err(not_fitted(cal, &outcome.best, opts));
    }
    Ok(outcome)
}

/// The error of a calibration whose best evaluation `b` failed at some operating point (its
/// reports are written, without a fitted material).
fn not_fitted(cal: &Calibration, b: &Evaluation, opts: &RunOptions) -> anyhow::Error {
    anyhow::anyhow!(
        "no material fitted: the best evaluation, number {}, failed at {} of {} operating \
         points (first: {}), and every other one scored worse. Fix those points' settings \
         and run again (stored evaluations are reused); every evaluation's errors are in {}",
        b.index,
        b.errors.len(),
        cal.points.len(),
        b.errors[0],
        opts.out.join("evaluations.jsonl").display()
    )
}

/// Settled beds of every point filled with `sim.seed`, with their cache keys (identical ones
/// come from the cache after the first).
fn settle_beds(cal: &Calibration, sim: &SimulationSpec, opts: &RunOptions) -> anyhow::Result<Beds> {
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
            let b = point::bed(p, &cal.material, sim, Some(&opts.cache));
            pb.inc(1);
            b.map(|b| {
                let k = bed_key(
                    &p.geometry,
                    &cal.material,
                    p.particles,
                    sim.seed,
                    point::time_step(p, &cal.material, sim),
                );
                (b, k)
            })
        })
        .collect::<Result<Vec<_>, String>>()
        .map_err(anyhow::Error::msg)?;
    pb.finish_and_clear();
    Ok(beds)
}

/// Evaluates the best `confirm_candidates` of the search on `confirm_beds` more bed sets
/// (fill seeds `seed + 1, ...`) and chooses the best on average ([`confirm`]).
fn confirmation(obj: &mut Objective, opts: &RunOptions) -> anyhow::Result<Confirmation> {
    let cal = obj.cal;
    let cands = confirm::candidates(&obj.evaluations(), cal.solver.confirm_candidates);
    let mut seeds = vec![cal.simulation.seed];
    let mut sets = Vec::new();
    for k in 1..=cal.solver.confirm_beds as u64 {
        let sim = SimulationSpec {
            seed: cal.simulation.seed.wrapping_add(k),
            ..cal.simulation.clone()
        };
        let beds = settle_beds(cal, &sim, opts)?;
        sets.push(obj.add_beds(sim.seed, beds));
        seeds.push(sim.seed);
    }
    let pb = bar(
        (cands.len() * sets.len()) as u64,
        opts.progress,
        "{spinner} [{elapsed_precise}] confirmation {pos}/{len} {wide_bar} {msg} ETA {eta}",
    );
    let mut combined = Vec::new();
    for c in &cands {
        let others: Vec<Evaluation> = sets
            .iter()
            .map(|&set| {
                let e = obj.evaluate_on(&c.unit, Phase::Confirm, set);
                pb.inc(1);
                e
            })
            .collect();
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
fn sensitivity(obj: &Objective, best: &Evaluation, progress: bool) -> Sensitivity {
    let cal = obj.cal;
    let n = obj.space.dim();
    let h = cal.solver.sensitivity_step;
    let pb = bar(
        2 * n as u64,
        progress,
        "{spinner} sensitivity {pos}/{len} [{elapsed_precise}] ETA {eta}",
    );
    let mut rows = Vec::new();
    for j in 0..n {
        let mut lo = best.unit.clone();
        let mut hi = best.unit.clone();
        lo[j] = (lo[j] - h).max(0.0);
        hi[j] = (hi[j] + h).min(1.0);
        let a = obj.evaluate(&lo, Phase::Sensitivity);
        pb.inc(1);
        let b = obj.evaluate(&hi, Phase::Sensitivity);
        pb.inc(1);
        let p = &obj.space.parameters[j];
        let (vlo, vhi) = (a.parameters[&p.name], b.parameters[&p.name]);
        let changes: Vec<Option<f64>> = a
            .angles
            .iter()
            .zip(&b.angles)
            .map(|(x, y)| match (x, y) {
                (Some(x), Some(y)) => Some(y - x),
                _ => None,
            })
            .collect();
        rows.push(SensitivityRow {
            parameter: p.name.clone(),
            low: vlo,
            high: vhi,
            angle_change_deg: changes,
        });
    }
    pb.finish_and_clear();
    // The noise of a simulated mean angle: its standard error over the frames or passes.
    let noise: Vec<f64> = best
        .stds
        .iter()
        .zip(&best.samples)
        .map(|(s, &k)| s.map_or(0.0, |s| s / (k.max(1) as f64).sqrt()))
        .collect();
    report::sensitivity_from(rows, &noise, cal)
}

/// The results folder of a calibration in `out`.
pub fn results_dir(out: &Path, cal: &Calibration) -> PathBuf {
    out.join(&cal.name)
}
