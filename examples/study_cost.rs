//! The cost of the study's full calibration (issue 33), projected from measured point times.
//!
//!     cargo run --release --example study_cost [-- --store DIR] [--cal FILE] [--evaluations N]
//!           [--nodes 1,2,4,8,16] [--cores 32] [--fastest]
//!
//! The measured rate: every point evaluation in the store (default: the seed twin's,
//! `results/reference/seed_twin/evaluations`, made with `calibration/seed_twin.toml`) gives
//! particle-steps per second of its wall time on one thread (each point of an evaluation runs
//! on its own thread): particles x simulated time / dt, the simulated time being its warm-up
//! (the warm start's lead or the cold warm-up) plus the frames it measured. Repose and
//! discharge points get their own median rate (`--fastest`: their fastest run's, the rate of a
//! core nothing else wants, as a cluster node's is: wall times here include other work).
//!
//! The projection: the study's 24 operating points per moisture level (the plain drum at fill
//! 10, 15 and 20 % and the three lifter drums (10L+0I, 10L+1I, 10L+4I) at 20 %, each at 3, 5, 10 and 15 rpm), timed
//! with the seed twin's settings (repose: the warm start's lead and the full `measure_s`;
//! discharge: half a revolution cold, half a revolution measured), `N` evaluations per level
//! (default: as many as the twin's finished run logged in `evaluations.jsonl` beside its store,
//! else its budget plus its 8 confirmation and sensitivity probes), two levels. On
//! this machine the points share its threads; on a cluster of nodes of `--cores` each, through
//! the Slurm executor, every round (the initial design at once, then `batch` proposals) is one
//! job array of one-thread tasks, so a round takes its longest point (or more waves of
//! them when the tasks outnumber the cores) plus the executor's overhead (4 s an array and
//! 1.2 s a task, measured in docs/performance.md).

#[path = "common/args.rs"]
mod args;

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use drumcal::calibrate::point;
use drumcal::calibrate::store::Store;
use drumcal::config::calibration::{Calibration, CalibrationFile, Measurement, OperatingPoint};

/// Slurm overhead, s (docs/performance.md, "The Slurm executor").
const ARRAY_S: f64 = 4.0;
const TASK_S: f64 = 1.2;

fn steps(p: &OperatingPoint, cal: &Calibration, simulated: f64) -> f64 {
    point::particle_steps(p, &cal.material, &cal.simulation, simulated)
}

/// The kind of a point, as its rate is listed.
fn kind(p: &OperatingPoint) -> &'static str {
    match p.kind {
        Measurement::Repose => "repose",
        Measurement::Discharge => "discharge",
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    if v.is_empty() {
        return f64::NAN;
    }
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// The study's 24 points of one level as a calibration file (angles are placeholders: only the
/// drums, fills, speeds and run lengths matter here), with `twin`'s material and simulation.
fn study(twin: &Calibration, twin_file: &Path, material: &str) -> anyhow::Result<Calibration> {
    let sim = &twin.simulation;
    let mut t = String::new();
    let _ = write!(
        t,
        "name = \"study_cost\"\nmaterial = \"materials/{material}.toml\"\n\n"
    );
    for fill in [0.1, 0.15, 0.2] {
        for rpm in [3.0, 5.0, 10.0, 15.0] {
            let _ = write!(
                t,
                "[[experiment]]\nname = \"repose_f{:.0}_{rpm:.0}rpm\"\n\
                 drum = {{ configuration = \"0L+0I\", diameter_m = 0.5, length_m = 0.15 }}\n\
                 fill = {fill}\nrpm = {rpm}\nmeasured = {{ mean_deg = 30.0 }}\n\n",
                fill * 100.0
            );
        }
    }
    for drum in ["10L+0I", "10L+1I", "10L+4I"] {
        for rpm in [3.0, 5.0, 10.0, 15.0] {
            let half = 30.0 / rpm;
            let _ = write!(
                t,
                "[[experiment]]\nname = \"discharge_{drum}_{rpm:.0}rpm\"\nkind = \"discharge\"\n\
                 drum = {{ configuration = \"{drum}\", diameter_m = 0.5, length_m = 0.15 }}\n\
                 fill = 0.2\nrpm = {rpm}\nplot = \"{drum}\"\nmeasured = {{ mean_deg = 120.0 }}\n\
                 warmup_s = {half}\nmeasure_s = {half}\nframe_interval_s = {}\n\n",
                if rpm < 10.0 { 0.05 } else { 0.02 }
            );
        }
    }
    let _ = write!(
        t,
        "[parameters]\nsliding_friction_pp = {{ min = 0.1, max = 0.8 }}\n\n\
         [simulation]\nwarmup_s = {}\nmeasure_s = {}\nframe_interval_s = {}\n\
         warm_start = {}\nwarm_start_s = {}\nseed = 1\n",
        sim.warmup_s, sim.measure_s, sim.frame_interval_s, sim.warm_start, sim.warm_start_s
    );
    let file: CalibrationFile = drumcal::config::parse_toml(&t, "<study_cost>")?;
    Ok(file.resolve(twin_file)?)
}

fn hours(s: f64) -> String {
    if s >= 3600.0 * 48.0 {
        format!("{:.1} d", s / 86400.0)
    } else {
        format!("{:.1} h", s / 3600.0)
    }
}

/// The evaluations a finished run logged: the lines of `evaluations.jsonl` beside its store.
fn logged_evaluations(store: &Path) -> Option<usize> {
    let log = std::fs::read_to_string(store.parent()?.join("evaluations.jsonl")).ok()?;
    let n = log.lines().filter(|l| !l.trim().is_empty()).count();
    (n > 0).then_some(n)
}

fn main() -> anyhow::Result<()> {
    let args = args::Args::from_env();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let cal_file = args.path_or("--cal", root.join("calibration/seed_twin.toml"));
    let store = args.path_or(
        "--store",
        root.join("results/reference/seed_twin/evaluations"),
    );
    let twin = Calibration::load(&cal_file)?;
    let (evaluations, counted): (usize, &str) = match args.value("--evaluations") {
        Some(n) => (n.parse()?, "--evaluations"),
        None => match logged_evaluations(&store) {
            Some(n) => (n, "as many as the twin's finished run logged"),
            None => (
                twin.solver.evaluations + 8,
                "the twin's budget plus 8 probes",
            ),
        },
    };
    let nodes: Vec<usize> = args
        .value("--nodes")
        .unwrap_or_else(|| "1,2,4,8,16".into())
        .split(',')
        .map(str::parse)
        .collect::<Result<_, _>>()?;
    let cores: usize = args.value("--cores").map_or(Ok(32), |c| c.parse())?;
    let fastest = args.flag("--fastest");

    // The measured rates.
    let by_name: BTreeMap<&str, &OperatingPoint> =
        twin.points.iter().map(|p| (p.name.as_str(), p)).collect();
    let mut rates: BTreeMap<&str, Vec<f64>> = BTreeMap::new();
    let (mut runs, mut total_steps, mut total_s) = (0, 0.0, 0.0);
    let entries = if store.is_dir() {
        Store::attach(&store)?.entries()
    } else {
        Vec::new()
    };
    for e in &entries {
        let (r, Some(p)) = (&e.result, by_name.get(e.point.as_str())) else {
            continue;
        };
        if r.angle_deg.is_none() || r.wall_s <= 0.0 {
            continue;
        }
        let sim = point::simulated_s(p, &twin.simulation, r.samples, r.failed_frames);
        let ps = steps(p, &twin, sim);
        rates.entry(kind(p)).or_default().push(ps / r.wall_s);
        (runs, total_steps, total_s) = (runs + 1, total_steps + ps, total_s + r.wall_s);
    }
    anyhow::ensure!(
        runs > 0,
        "{}: no stored point evaluation of {} to time",
        store.display(),
        cal_file.display()
    );
    println!(
        "Measured: {runs} point evaluations in {} ({total_steps:.3e} particle-steps in \
         {total_s:.0} thread-s)\n",
        store.display(),
    );
    println!("| point kind | runs | particle-steps/s on one thread (median, min-max) |");
    println!("|---|---|---|");
    let mut rate = BTreeMap::new();
    for (k, v) in &rates {
        let (lo, hi) = v
            .iter()
            .fold((f64::INFINITY, 0.0_f64), |(a, b), &x| (a.min(x), b.max(x)));
        println!(
            "| {k} | {} | {:.3e} ({lo:.2e}-{hi:.2e}) |",
            v.len(),
            median(v.clone())
        );
        rate.insert(*k, if fastest { hi } else { median(v.clone()) });
    }

    println!(
        "\nRates used ({}): {}",
        if fastest {
            "each kind's fastest run"
        } else {
            "medians"
        },
        rate.iter()
            .map(|(k, r)| format!("{k} {r:.3e}"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    // The study's points at those rates, for each moisture level (the wet spheres are larger:
    // fewer of them fill the drum).
    let levels = ["beech_dry", "beech_wet"].map(|m| study(&twin, &cal_file, m));
    let [dry, wet] = levels;
    let (dry, wet) = (dry?, wet?);
    let rate_of = |p: &OperatingPoint| rate.get(kind(p)).copied().unwrap_or(f64::NAN);
    let cost = |st: &Calibration, p: &OperatingPoint| {
        let sim = point::warm_lead(p, &st.simulation).unwrap_or(p.warmup_s) + p.measure_s;
        (sim, steps(p, st, sim) / rate_of(p))
    };
    println!(
        "\n| study point | simulated (s) | particles dry / wet | dt dry / wet (s) | projected dry / wet (thread-s) |"
    );
    println!("|---|---|---|---|---|");
    let mut per_eval = [0.0; 2];
    let mut longest = [0.0_f64; 2];
    for (p, q) in dry.points.iter().zip(&wet.points) {
        let ((sim, a), (_, b)) = (cost(&dry, p), cost(&wet, q));
        println!(
            "| {} | {sim:.1} | {} / {} | {:.2e} / {:.2e} | {a:.0} / {b:.0} |",
            p.name,
            p.particles,
            q.particles,
            point::time_step(p, &dry.material, &dry.simulation),
            point::time_step(q, &wet.material, &wet.simulation)
        );
        per_eval[0] += a;
        per_eval[1] += b;
        longest = [longest[0].max(a), longest[1].max(b)];
    }
    let total = (per_eval[0] + per_eval[1]) * evaluations as f64;
    let here_threads = 2.0;
    println!(
        "\nOne evaluation (24 points): {:.0} thread-s dry, {:.0} wet; longest point {:.0} s dry. \
         {evaluations} evaluations ({counted}) at each of the 2 moisture levels: {} of one thread.",
        per_eval[0],
        per_eval[1],
        longest[0],
        hours(total)
    );
    println!("\n| where | cores | evaluations at once | wall, dry level | wall, both levels |");
    println!("|---|---|---|---|---|");
    println!(
        "| this VM | 2 | 1 | {} | {} |",
        hours(per_eval[0] * evaluations as f64 / here_threads),
        hours(total / here_threads)
    );
    let design = twin.solver.design_size(twin.parameters.len());
    let points = dry.points.len();
    for n in nodes {
        let c = n * cores;
        // Proposals per round: as many evaluations as the cores hold (at least 1).
        let q = (c / points).max(1);
        let rounds = |evals: usize, per: usize| evals.div_ceil(per);
        let level = |per_eval: f64, longest: f64| {
            let round_s = |evals: usize| {
                let tasks = evals * points;
                // Waves of one task per core; each wave as long as the longest point.
                let waves = tasks.div_ceil(c);
                let work = evals as f64 * per_eval / c as f64;
                (waves as f64 * longest).max(work) + ARRAY_S + TASK_S * tasks as f64 / c as f64
            };
            let after = evaluations.saturating_sub(design);
            round_s(design) + rounds(after, q) as f64 * round_s(q.min(after.max(1)))
        };
        println!(
            "| {n} node{} of {cores} | {c} | design {design} at once, then {q} | {} | {} |",
            if n == 1 { "" } else { "s" },
            hours(level(per_eval[0], longest[0])),
            hours(level(per_eval[0], longest[0]) + level(per_eval[1], longest[1]))
        );
    }
    Ok(())
}
