//! `drumcal bench [--case plain|flighted] [--seconds S] [--dt DT] [--json]`

use std::path::PathBuf;
use std::time::Instant;

use clap::{Args, ValueEnum};
use serde::Serialize;

use super::CliError;
use super::simulate::{ScenarioFlags, scenario, settled};
use crate::drum::drum_world;

/// The benchmark cases.
#[derive(Debug, Clone, Copy, ValueEnum, Serialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum Case {
    /// 0L+0I, dry beech, F 10 %, 5 rpm.
    Plain,
    /// 10L+4I, dry beech, F 20 %, 5 rpm.
    Flighted,
}

/// Arguments of `bench`.
#[derive(Debug, Args)]
pub struct BenchArgs {
    /// Which drum.
    #[arg(long, value_enum, default_value = "plain")]
    pub case: Case,
    /// Wall-clock seconds to measure (after a warm-up of 1 s).
    #[arg(long, default_value_t = 10.0)]
    pub seconds: f64,
    /// Time step, s (default automatic), e.g. to compare codes at one dt.
    #[arg(long)]
    pub dt: Option<f64>,
    /// Print exactly one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
    /// Folder of the settled-bed cache.
    #[arg(long, default_value = "results/cache")]
    pub cache: PathBuf,
}

#[derive(Serialize)]
struct BenchReport {
    case: Case,
    particles: usize,
    threads: usize,
    dt: f64,
    steps: u64,
    wall_s: f64,
    particle_steps_per_s: f64,
}

fn peak_memory_mb() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}

/// Jiffies (1/100 s) the hypervisor has taken from this VM's CPUs so far (`steal` of the `cpu`
/// line of /proc/stat), where the system reports it.
fn steal_jiffies() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/stat").ok()?;
    let line = s.lines().find(|l| l.starts_with("cpu "))?;
    line.split_whitespace().nth(8)?.parse().ok()
}

/// Runs the benchmark.
pub fn run_command(args: BenchArgs) -> Result<(), CliError> {
    if !(args.seconds.is_finite() && args.seconds > 0.0) {
        return Err(CliError::BadInput(anyhow::anyhow!(
            "--seconds {} must be positive",
            args.seconds
        )));
    }
    let (drum, fill) = match args.case {
        Case::Plain => ("0L+0I", 0.10),
        Case::Flighted => ("10L+4I", 0.20),
    };
    let flags = ScenarioFlags {
        drum: Some(drum.into()),
        material: Some("dry".into()),
        fill: Some(fill),
        rpm: Some(5.0),
        revolutions: Some(1.0),
        dt: args.dt,
        ..Default::default()
    };
    let s = scenario(None, &flags).map_err(|e| CliError::BadInput(e.into()))?;
    let bed = settled(&s, &args.cache)?;
    let mut world = drum_world(&s.geometry, &s.material, &bed, s.rpm, s.dt)
        .map_err(|e| CliError::Failed(e.to_string()))?;
    let fail = |e: crate::dem::SimError| CliError::Failed(e.to_string());
    let warm = Instant::now();
    while warm.elapsed().as_secs_f64() < 1.0 {
        world.run(50).map_err(fail)?;
    }
    let t0 = world.stage_times();
    let steal0 = steal_jiffies();
    let start = Instant::now();
    let mut steps = 0u64;
    while start.elapsed().as_secs_f64() < args.seconds {
        world.run(50).map_err(fail)?;
        steps += 50;
    }
    let wall = start.elapsed().as_secs_f64();
    let t1 = world.stage_times();
    // Cores the host took back meanwhile: on a shared VM a figure taken under steal is disturbed.
    let steal = steal0
        .zip(steal_jiffies())
        .map(|(a, b)| (b.saturating_sub(a)) as f64 / 100.0 / wall);
    let report = BenchReport {
        case: args.case,
        particles: world.particles.len(),
        threads: rayon::current_num_threads(),
        dt: world.dt,
        steps,
        wall_s: wall,
        particle_steps_per_s: world.particles.len() as f64 * steps as f64 / wall,
    };
    let pct = |a: f64, b: f64| 100.0 * (a - b) / wall;
    let (touching, wall_contacts) = world.contact_count();
    let per = |k: usize| k as f64 / world.particles.len().max(1) as f64;
    let detail = format!(
        "per particle at the end: {:.2} candidate pairs, {:.2} touching pairs, {:.2} wall \
         contacts; stages: pairs {:.0} %, gather+walls+kicks {:.0} %, first kick/drift {:.0} %, neighbour \
         rebuilds {:.0} %; peak memory {:.0} MB; hypervisor steal {} cores",
        per(world.candidate_pairs()),
        per(touching),
        per(wall_contacts),
        pct(t1.pairs, t0.pairs),
        pct(t1.gather_walls, t0.gather_walls),
        pct(t1.kick_drift, t0.kick_drift),
        pct(t1.neighbours, t0.neighbours),
        peak_memory_mb().unwrap_or(f64::NAN),
        steal.map_or("unknown".to_string(), |c| format!("{c:.2}"))
    );
    if args.json {
        println!("{}", serde_json::to_string(&report).expect("serialisable"));
        eprintln!("{detail}");
    } else {
        println!(
            "case {:?}: {} particles, {} threads, dt {:.3e} s, {} steps in {:.2} s: {:.3e} \
             particle-timesteps/s ({:.3e} per thread)",
            report.case,
            report.particles,
            report.threads,
            report.dt,
            report.steps,
            report.wall_s,
            report.particle_steps_per_s,
            report.particle_steps_per_s / report.threads as f64
        );
        println!("{detail}");
    }
    Ok(())
}
