//! Nelder–Mead and the bayesian method side by side on the 4-parameter budget check (SYNTHETIC
//! data whose truth only `budget_study.rs` knows), judged on the confirmed MAE.
//!
//!     cargo run --release --example compare_methods [-- --out results/compare] [--methods nelder-mead,bayesian] [--cheaper] [--fresh]
//!
//! `--fresh`: the confirmed MAE leaves out the search's own bed (3 beds, not 4). Nelder–Mead's
//! answer is the lowest score on that bed, one draw of its noise chosen for being low, so a
//! confirmation that includes it is biased in its favour; the truth's is not.
//! `--cheaper`: the methods other than Nelder–Mead run with warm start and sequential
//! measurement (`warm_start = true`, `target_stderr_deg = 1.0`; guide 4.3).
//! Each method runs the check's calibration file (its budget, its seed; confirmation and
//! sensitivity off) into OUT/METHOD/ (a re-run reuses the store). Then, for every evaluation
//! count k, the method's answer after k evaluations (Nelder–Mead: the lowest score so far; the
//! bayesian method: the evaluation its model scores best) is simulated again on 3 more beds
//! (fill seeds seed + 1 ... + 3), and its confirmed MAE is the MAE of its angles averaged over the
//! 4 beds. The floor is the truth's confirmed MAE on the same beds + 0.1 deg; the command prints
//! when each method first reaches it and from which evaluation on its answer stays there, in
//! evaluations and in the wall time of those evaluations,
//! and whether the truth lies in each interval the bayesian run reports. Wall times are those of
//! the evaluations computed in this run: 0 for a re-run that takes them all from the store.

#[path = "common/args.rs"]
mod args;

#[allow(dead_code)]
#[path = "budget_study.rs"]
mod budget_study;

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;

use drumcal::calibrate::objective::{Evaluation, Simulator};
use drumcal::calibrate::space::Space;
use drumcal::calibrate::store::{Cached, Store};
use drumcal::calibrate::{RunOptions, bayes, calibrate, solve};
use drumcal::config::calibration::{Calibration, Method};
use drumcal::output::safe::Disk;

/// More beds for the confirmed MAE.
const BEDS: u64 = 3;

/// MAE of per-point angles averaged over bed sets.
fn mae_of_mean(cal: &Calibration, sets: &[Vec<Option<f64>>]) -> f64 {
    let mut total = 0.0;
    for (i, p) in cal.points.iter().enumerate() {
        let a: Vec<f64> = sets.iter().map(|s| s[i].unwrap_or(f64::NAN)).collect();
        let mean = a.iter().sum::<f64>() / a.len() as f64;
        total += if mean.is_finite() {
            (mean - p.measured_mean_deg).abs()
        } else {
            cal.solver.penalty_deg
        };
    }
    total / cal.points.len() as f64
}

/// Angles at `u` on bed sets `first` ..= BEDS (0: the search's, from the store when evaluated).
fn confirmed(cal: &Calibration, sim: &impl Simulator, u: &[f64], first: usize) -> f64 {
    let sets: Vec<Vec<Option<f64>>> = (first..=BEDS as usize)
        .map(|s| {
            sim.measure(u, s)
                .points
                .iter()
                .map(|p| p.result.angle_deg)
                .collect()
        })
        .collect();
    mae_of_mean(cal, &sets)
}

fn main() -> anyhow::Result<()> {
    let args = args::Args::from_env();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let out = args.path_or("--out", root.join("results/compare"));
    let cheaper = args.flag("--cheaper");
    let first = usize::from(args.flag("--fresh"));
    let methods = args
        .value("--methods")
        .unwrap_or_else(|| "nelder-mead,bayesian".into());
    let file = root.join("calibration/checks/budget_4param.toml");
    let base = Calibration::load(&file)?;
    let cache = root.join("results/cache");
    let space = Space {
        parameters: base.parameters.clone(),
    };
    let truth: BTreeMap<&str, f64> = budget_study::TRUTH
        .iter()
        .map(|(p, v)| (p.name(), *v))
        .collect();
    let truth_values: Vec<f64> = base
        .parameters
        .iter()
        .map(|p| truth[p.parameter.name()])
        .collect();
    let truth_unit = space.unit(&truth_values);

    let mut rows = Vec::new();
    let mut floor = None;
    for m in methods.split(',') {
        let method = match m {
            "nelder-mead" => Method::NelderMead,
            "particle-swarm" => Method::ParticleSwarm,
            "bayesian" => Method::Bayesian,
            other => anyhow::bail!("--methods: unknown method {other:?}"),
        };
        let mut cal = base.clone();
        cal.name = m.to_string();
        cal.solver.method = method;
        cal.solver.confirm_candidates = 0;
        cal.solver.sensitivity = false;
        if cheaper && method != Method::NelderMead {
            cal.simulation.warm_start = true;
            cal.simulation.target_stderr_deg = Some(1.0);
        }
        let dir = out.join(m);
        eprintln!("{m}: calibrating into {}", dir.display());
        let outcome = calibrate(
            &cal,
            &RunOptions {
                out: dir.clone(),
                cache: cache.clone(),
                resume: false,
                progress: true,
                sink: Arc::new(Disk),
            },
        )?;
        let search: Vec<Evaluation> = outcome
            .evaluations
            .iter()
            .filter(|e| e.phase.in_search())
            .cloned()
            .collect();
        // The search's beds and BEDS more, each with its warm start's rolling states (cached).
        let opts = RunOptions {
            out: dir.clone(),
            cache: cache.clone(),
            resume: false,
            progress: false,
            sink: Arc::new(Disk),
        };
        let mut problem = solve::search_problem(&cal, &opts)?;
        for k in 1..=BEDS {
            solve::add_bed_set(&mut problem, cal.simulation.seed + k, &opts)?;
        }
        let store = Store::open(&dir.join("evaluations"))?;
        let sim = Cached::new(&problem, store);
        let floor = *floor.get_or_insert_with(|| {
            let f = confirmed(&cal, &sim, &truth_unit, first);
            eprintln!("the truth's confirmed MAE on these beds: {f:.3} deg");
            f
        });
        // The answer after each evaluation count, and its confirmed MAE (computed once per
        // distinct answer).
        let mut memo: BTreeMap<usize, f64> = BTreeMap::new();
        let mut reached = None;
        let mut curve = Vec::new();
        for k in 1..=search.len() {
            let answer = match method {
                Method::Bayesian => bayes::answer(&cal, &search[..k]),
                _ => search[..k]
                    .iter()
                    .min_by(|a, b| a.score_deg.total_cmp(&b.score_deg))
                    .cloned(),
            };
            let Some(a) = answer else { continue };
            let c = *memo
                .entry(a.index)
                .or_insert_with(|| confirmed(&cal, &sim, &a.unit, first));
            curve.push((k, a.index, c));
            if reached.is_none() && c <= floor + 0.1 {
                let wall: f64 = search[..k].iter().map(|e| e.wall_s).sum();
                reached = Some((k, wall));
            }
        }
        // From which k the answer stays at the floor to the end of the run.
        let stays = curve
            .iter()
            .rposition(|c| c.2 > floor + 0.1)
            .map_or(curve.first().map(|c| c.0), |i| {
                curve.get(i + 1).map(|c| c.0)
            })
            .map(|k| (k, search[..k].iter().map(|e| e.wall_s).sum::<f64>()));
        let wall_all: f64 = search.iter().map(|e| e.wall_s).sum();
        println!(
            "\n{m}: {} evaluations ({:.0} s of simulation), search end: {}",
            search.len(),
            wall_all,
            outcome.stopped.name()
        );
        println!("  k  answer  confirmed MAE (deg)");
        for (k, i, c) in &curve {
            println!("  {k:>2}  {i:>6}  {c:.3}");
        }
        if let Some(u) = &outcome.uncertainty {
            for (p, iv) in &u.intervals {
                let t = truth[p.as_str()];
                println!(
                    "  {p}: fit {:.4e}, interval [{:.4e}, {:.4e}] ({}), truth {t:.4e} {}",
                    outcome.best.parameters[p],
                    iv.low,
                    iv.high,
                    u.identifiability[p].name(),
                    if iv.low <= t && t <= iv.high {
                        "inside"
                    } else {
                        "OUTSIDE"
                    }
                );
            }
        }
        rows.push((
            m.to_string(),
            reached,
            stays,
            search.len(),
            wall_all,
            curve.last().map(|c| c.2),
        ));
    }
    let floor = floor.unwrap_or(f64::NAN);
    println!(
        "\nfloor: the truth's confirmed MAE {:.3} + 0.1 = {:.3} deg ({} beds per point{})",
        floor,
        floor + 0.1,
        BEDS as usize + 1 - first,
        if first == 1 {
            ", the search's left out"
        } else {
            ""
        }
    );
    println!(
        "| method | evaluations to the floor | their wall time (s) | at the floor from then on | their wall time (s) | evaluations run | wall time (s) | final confirmed MAE (deg) |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    let show = |r: Option<(usize, f64)>| {
        r.map_or(("not reached".to_string(), "-".to_string()), |(k, w)| {
            (k.to_string(), format!("{w:.0}"))
        })
    };
    for (m, reached, stays, n, wall, last) in rows {
        let (k, w) = show(reached);
        let (ks, ws) = show(stays);
        println!(
            "| {m} | {k} | {w} | {ks} | {ws} | {n} | {wall:.0} | {} |",
            last.map_or("-".into(), |l| format!("{l:.3}"))
        );
    }
    Ok(())
}
