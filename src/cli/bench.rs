//! `drumcal bench [--case plain|flighted] [--seconds S] [--dt DT] [--json]`: the engine's
//! throughput on a benchmark drum. The machine probes (one thread against copies and threads,
//! hypervisor steal, per-thread chunk times) are the `scaling` example in bench/scaling.rs.

use std::path::PathBuf;

use clap::{Args, ValueEnum};
use serde::Serialize;

use super::simulate::settled;
use super::{CliError, values};
use drumcal::dem::WorldSettings;
use drumcal::drum::drum_world_with;
use drumcal::simulation::{BenchCase, WARM_UP_S, run_for};

/// The benchmark cases.
#[derive(Debug, Clone, Copy, ValueEnum, Serialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum Case {
    /// 0L+0I, dry beech, F 10 %, 5 rpm.
    Plain,
    /// 10L+4I, dry beech, F 20 %, 5 rpm.
    Flighted,
}

impl From<Case> for BenchCase {
    fn from(c: Case) -> BenchCase {
        match c {
            Case::Plain => BenchCase::Plain,
            Case::Flighted => BenchCase::Flighted,
        }
    }
}

/// Arguments of `bench`.
#[derive(Debug, Args)]
pub struct BenchArgs {
    /// Which drum.
    #[arg(long, value_enum, default_value = "plain")]
    pub case: Case,
    /// Wall-clock seconds to measure (after a warm-up of 1 s).
    #[arg(long, default_value_t = 10.0, allow_hyphen_values = true,
          value_parser = values::above_up_to(0.0, 86400.0, "give the wall seconds to measure, more than 0 and at most 86400 (a day)"))]
    pub seconds: f64,
    /// Time step, s (default automatic), e.g. to compare codes at one dt.
    #[arg(long, allow_hyphen_values = true,
          value_parser = values::positive("give a positive time step (s)"))]
    pub dt: Option<f64>,
    /// Print exactly one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
    /// Folder of the settled-bed cache.
    #[arg(long, default_value = "results/cache")]
    pub cache: PathBuf,
    /// Renumber the particles in space order every this many steps (0: never), to measure
    /// what renumbering gives; the default is the engine's.
    #[arg(long)]
    pub sort_interval: Option<u64>,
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

/// Runs the benchmark.
pub fn run_command(args: BenchArgs) -> Result<(), CliError> {
    if !(args.seconds.is_finite() && args.seconds > 0.0) {
        return Err(CliError::BadInput(anyhow::anyhow!(
            "--seconds {} must be positive",
            args.seconds
        )));
    }
    super::cache_folder(&args.cache)?;
    let s = BenchCase::from(args.case)
        .scenario(args.dt)
        .map_err(|e| CliError::BadInput(e.into()))?;
    let bed = settled(&s, &args.cache)?;
    let mut settings = WorldSettings::default();
    if let Some(k) = args.sort_interval {
        settings.sort_interval = (k > 0).then_some(k);
    }
    let failed = |e: drumcal::dem::SimError| CliError::Failed(e.to_string());
    let mut world =
        drum_world_with(&s.geometry, &s.material, &bed, s.rpm, s.dt, settings).map_err(failed)?;
    run_for(&mut world, WARM_UP_S).map_err(failed)?;
    let t0 = world.stage_times();
    let (steps, wall) = run_for(&mut world, args.seconds).map_err(failed)?;
    let t1 = world.stage_times();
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
         rebuilds {:.0} %; peak memory {:.0} MB; contact law: {}",
        per(world.candidate_pairs()),
        per(touching),
        per(wall_contacts),
        pct(t1.pairs, t0.pairs),
        pct(t1.gather_walls, t0.gather_walls),
        pct(t1.kick_drift, t0.kick_drift),
        pct(t1.neighbours, t0.neighbours),
        peak_memory_mb().unwrap_or(f64::NAN),
        drumcal::dem::simd::pair_law_name()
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
