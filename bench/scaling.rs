//! The machine probe of `drumcal bench`'s case: how a run scales on this machine. One thread
//! alone, then as many independent one-thread copies at once as `--threads` (what the machine
//! gives that many separate jobs), then one run on `--threads` threads; `--seconds` each,
//! `--rounds` times, with the hypervisor's steal and the per-copy and per-thread chunk times.
//!
//!     cargo run --release --example scaling -- --threads 2 [--case plain|flighted]
//!         [--seconds S] [--rounds R] [--dt DT] [--json] [--cache DIR]

use std::path::PathBuf;
use std::sync::Barrier;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::{Parser, ValueEnum};
use drumcal::dem::World;
use drumcal::drum::drum_world;
use drumcal::simulation::{BenchCase, WARM_UP_S, run_for};
use serde::Serialize;

/// The benchmark cases (those of `drumcal bench`).
#[derive(Debug, Clone, Copy, ValueEnum, Serialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
enum Case {
    /// 0L+0I, dry beech, F 10 %, 5 rpm.
    Plain,
    /// 10L+4I, dry beech, F 20 %, 5 rpm.
    Flighted,
}

/// How `drumcal bench`'s run scales on this machine.
#[derive(Debug, Parser)]
struct Args {
    /// Threads of the parallel run, and copies run at once (2 or more).
    #[arg(long, default_value_t = 2)]
    threads: usize,
    /// Which drum.
    #[arg(long, value_enum, default_value = "plain")]
    case: Case,
    /// Wall-clock seconds each run is timed (after a warm-up of 1 s).
    #[arg(long, default_value_t = 10.0, allow_negative_numbers = true)]
    seconds: f64,
    /// Rounds of the three runs (the medians are reported).
    #[arg(long, default_value_t = 3)]
    rounds: usize,
    /// Time step, s (default automatic).
    #[arg(long, allow_negative_numbers = true)]
    dt: Option<f64>,
    /// Print exactly one JSON object on stdout.
    #[arg(long)]
    json: bool,
    /// Folder of the settled-bed cache.
    #[arg(long, default_value = "results/cache")]
    cache: PathBuf,
}

fn main() {
    let args = Args::parse();
    // Bad flags exit 2, like drumcal's; anything else 1.
    let bad = if args.threads < 2 {
        Some(format!(
            "--threads {}: the probe compares 1 thread with more: give --threads 2 or more",
            args.threads
        ))
    } else if args.rounds == 0 {
        Some("--rounds 0: give at least 1 round".to_string())
    } else if !(args.seconds.is_finite() && args.seconds > 0.0) {
        Some(format!("--seconds {} must be positive", args.seconds))
    } else {
        None
    };
    if let Some(why) = bad {
        eprintln!("error: bad input: {why}");
        std::process::exit(2);
    }
    let run = || -> Result<()> {
        let case = match args.case {
            Case::Plain => BenchCase::Plain,
            Case::Flighted => BenchCase::Flighted,
        };
        let s = case.scenario(args.dt)?;
        let bed = s.settled_bed(Some(&args.cache), |_| {})?;
        let make =
            || -> Result<World> { Ok(drum_world(&s.geometry, &s.material, &bed, s.rpm, s.dt)?) };
        scaling(&args, &make)
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(args.threads)
        .build()
        .expect("a thread pool");
    if let Err(e) = pool.install(run) {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}

/// Jiffies (1/100 s) the hypervisor has taken from this VM's CPUs so far (`steal` of the `cpu`
/// line of /proc/stat), where the system reports it.
fn steal_jiffies() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/stat").ok()?;
    let line = s.lines().find(|l| l.starts_with("cpu "))?;
    line.split_whitespace().nth(8)?.parse().ok()
}

/// What `bench --scaling` reports: medians over the rounds.
#[derive(Serialize)]
struct ScalingReport {
    case: Case,
    particles: usize,
    threads: usize,
    dt: f64,
    rounds: usize,
    seconds: f64,
    /// Particle-timesteps per second of one thread alone.
    one_thread: f64,
    /// The summed rate of `threads` independent one-thread copies run at once.
    copies: f64,
    /// The rate of one run on `threads` threads.
    parallel: f64,
    /// copies / one_thread, per round: what the machine gives `threads` separate jobs.
    copies_speedup: f64,
    /// parallel / one_thread, per round.
    parallel_speedup: f64,
    /// parallel / copies, per round: how much of that the one parallel run reaches.
    parallel_of_copies: f64,
    /// Time inside the stages' chunks per step, summed over threads, s: one thread alone, a
    /// copy (mean of the copies), the parallel run.
    work_one_thread: f64,
    work_copy: f64,
    work_parallel: f64,
    /// Wall time per step of the parallel run beyond work_parallel / threads, s: waiting at
    /// the ends of stages and the serial parts of a step.
    overhead_parallel: f64,
    /// Cores the hypervisor took back during the copies and during the parallel run.
    steal_copies: Option<f64>,
    steal_parallel: Option<f64>,
    /// What the machine gives `threads` copies of a loop of register arithmetic (no memory
    /// traffic at all) over one copy alone: below `threads` when busy cores run slower.
    compute_speedup: f64,
    /// Per copy: its time per chunk over the one-thread run's (a core that runs slower while
    /// the other does not shows here, with nothing shared between the copies).
    chunk_time_copies: Vec<f64>,
    /// Per thread of the parallel run (the calling thread first): its time per chunk over the
    /// one-thread run's, and its share of the chunks (the threads take chunks from each other,
    /// so a slower one runs fewer).
    chunk_time_parallel: Vec<f64>,
    chunk_share_parallel: Vec<f64>,
}

/// Iterations per second of a chain of register arithmetic, for `seconds`.
fn compute_rate(seconds: f64) -> f64 {
    let start = Instant::now();
    let (mut x, mut iterations) = (1.0_f64, 0u64);
    while start.elapsed().as_secs_f64() < seconds {
        for _ in 0..10_000 {
            x = std::hint::black_box(x * 1.000_000_1 + 1e-9);
        }
        iterations += 10_000;
    }
    iterations as f64 / start.elapsed().as_secs_f64()
}

/// The summed rate of `threads` copies of `compute_rate` at once over one alone.
fn compute_speedup(threads: usize, seconds: f64) -> f64 {
    let alone = compute_rate(seconds);
    let barrier = Barrier::new(threads);
    let together: f64 = std::thread::scope(|sc| {
        let copies: Vec<_> = (0..threads)
            .map(|_| {
                sc.spawn(|| {
                    barrier.wait();
                    compute_rate(seconds)
                })
            })
            .collect();
        copies
            .into_iter()
            .map(|c| c.join().expect("a compute copy panicked"))
            .sum()
    });
    together / alone
}

/// The median (of a non-empty list).
fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// Cores the hypervisor took back while `f` ran, with `f`'s result.
fn with_steal<T>(f: impl FnOnce() -> T) -> (T, Option<f64>) {
    let (s0, t0) = (steal_jiffies(), Instant::now());
    let out = f();
    let wall = t0.elapsed().as_secs_f64();
    let steal = s0
        .zip(steal_jiffies())
        .map(|(a, b)| b.saturating_sub(a) as f64 / 100.0 / wall);
    (out, steal)
}

/// `f` inside a pool of one thread.
fn on_one_thread<T: Send>(f: impl FnOnce() -> T + Send) -> Result<T> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .context("a one-thread pool")?;
    Ok(pool.install(f))
}

/// One timed run: particle-timesteps per second, and work and wall time per step, s.
struct Timed {
    rate: f64,
    work: f64,
    wall: f64,
    /// Per thread (per copy, for the copies): time per chunk, s, and share of the chunks.
    threads: Vec<(f64, f64)>,
}

/// A world of the case, warmed up, counting its chunk times from now on.
fn warmed(make: &impl Fn() -> Result<World>) -> Result<World> {
    let mut w = make()?;
    run_for(&mut w, WARM_UP_S)?;
    w.time_work(true);
    Ok(w)
}

/// Times `world` for `seconds`.
fn timed(world: &mut World, seconds: f64) -> Result<Timed> {
    let (steps, wall) = run_for(world, seconds)?;
    let steps_f = steps.max(1) as f64;
    let by_thread = world.work_by_thread();
    let chunks = by_thread.iter().map(|t| t.1).sum::<u64>().max(1) as f64;
    Ok(Timed {
        rate: world.particles.len() as f64 * steps as f64 / wall,
        work: world.stage_times().work / steps_f,
        wall: wall / steps_f,
        threads: by_thread
            .iter()
            .map(|&(s, n)| (s / n.max(1) as f64, n as f64 / chunks))
            .collect(),
    })
}

/// `bench --scaling`: one thread alone, then `threads` one-thread copies at once, then one
/// run on `threads` threads (the command's pool), `rounds` times.
fn scaling(args: &Args, make: &(impl Fn() -> Result<World> + Sync)) -> Result<()> {
    let threads = rayon::current_num_threads();
    if threads < 2 {
        bail!("the probe compares 1 thread with more, and the pool has {threads}");
    }
    let secs = args.seconds;
    let (mut one, mut copies, mut parallel) = (vec![], vec![], vec![]);
    let (mut steal_copies, mut steal_parallel) = (vec![], vec![]);
    let mut compute = vec![];
    let (mut particles, mut dt) = (0, 0.0);
    for round in 1..=args.rounds {
        one.push(on_one_thread(|| {
            let mut w = warmed(make)?;
            (particles, dt) = (w.particles.len(), w.dt);
            timed(&mut w, secs)
        })??);
        // The copies step together: each warms up, then all start timing at once.
        let barrier = Barrier::new(threads);
        let (runs, steal) = with_steal(|| {
            std::thread::scope(|sc| {
                let copies: Vec<_> = (0..threads)
                    .map(|_| {
                        sc.spawn(|| {
                            on_one_thread(|| {
                                let w = warmed(make);
                                barrier.wait();
                                timed(&mut w?, secs)
                            })?
                        })
                    })
                    .collect();
                copies
                    .into_iter()
                    .map(|c| c.join().expect("a benchmark copy panicked"))
                    .collect::<Result<Vec<Timed>>>()
            })
        });
        let runs = runs?;
        copies.push(Timed {
            rate: runs.iter().map(|r| r.rate).sum(),
            work: runs.iter().map(|r| r.work).sum::<f64>() / threads as f64,
            wall: runs.iter().map(|r| r.wall).sum::<f64>() / threads as f64,
            threads: runs.iter().flat_map(|r| r.threads.clone()).collect(),
        });
        steal_copies.extend(steal);
        let mut w = warmed(make)?;
        let (r, steal) = with_steal(|| timed(&mut w, secs));
        parallel.push(r?);
        steal_parallel.extend(steal);
        compute.push(compute_speedup(threads, (0.25 * secs).min(1.0)));
        // Progress on stderr, also with --json (whose stdout is the one object).
        eprintln!(
            "round {round}/{}: 1 thread {:.3e}, {threads} copies {:.3e}, {threads} threads \
             {:.3e} particle-timesteps/s; {threads} copies of pure arithmetic {:.2}x one",
            args.rounds,
            one[round - 1].rate,
            copies[round - 1].rate,
            parallel[round - 1].rate,
            compute[round - 1]
        );
    }
    let ratio =
        |a: &[Timed], b: &[Timed]| median(a.iter().zip(b).map(|(x, y)| x.rate / y.rate).collect());
    let med = |v: &[Timed], f: fn(&Timed) -> f64| median(v.iter().map(f).collect());
    let opt_median = |v: Vec<f64>| (!v.is_empty()).then(|| median(v));
    // Per thread (or copy) m, the medians over the rounds of its time per chunk over that
    // round's one-thread run's, and of its share of the chunks.
    let per_thread = |runs: &[Timed]| {
        let k = runs.iter().map(|t| t.threads.len()).min().unwrap_or(0);
        let over_rounds = |f: &dyn Fn(&Timed, &Timed, usize) -> f64| -> Vec<f64> {
            (0..k)
                .map(|m| median(runs.iter().zip(&one).map(|(t, o)| f(t, o, m)).collect()))
                .collect()
        };
        let alone = |o: &Timed| o.threads.first().map_or(f64::NAN, |x| x.0);
        (
            over_rounds(&|t, o, m| t.threads[m].0 / alone(o)),
            over_rounds(&|t, _, m| t.threads[m].1),
        )
    };
    let (chunk_time_copies, _) = per_thread(&copies);
    let (chunk_time_parallel, chunk_share_parallel) = per_thread(&parallel);
    let report = ScalingReport {
        case: args.case,
        particles,
        threads,
        dt,
        rounds: args.rounds,
        seconds: secs,
        one_thread: med(&one, |t| t.rate),
        copies: med(&copies, |t| t.rate),
        parallel: med(&parallel, |t| t.rate),
        copies_speedup: ratio(&copies, &one),
        parallel_speedup: ratio(&parallel, &one),
        parallel_of_copies: ratio(&parallel, &copies),
        work_one_thread: med(&one, |t| t.work),
        work_copy: med(&copies, |t| t.work),
        work_parallel: med(&parallel, |t| t.work),
        overhead_parallel: median(
            parallel
                .iter()
                .map(|t| t.wall - t.work / threads as f64)
                .collect(),
        ),
        steal_copies: opt_median(steal_copies),
        steal_parallel: opt_median(steal_parallel),
        compute_speedup: median(compute),
        chunk_time_copies,
        chunk_time_parallel,
        chunk_share_parallel,
    };
    if args.json {
        println!("{}", serde_json::to_string(&report).expect("serialisable"));
        return Ok(());
    }
    let cores = |s: Option<f64>| s.map_or("unknown".to_string(), |c| format!("{c:.2}"));
    let us = |s: f64| format!("{:.0} us", s * 1e6);
    println!(
        "case {:?}: {} particles, dt {:.3e} s; medians of {} rounds of {} s runs; work = time \
         inside the stages' chunks per step, summed over threads",
        report.case, report.particles, report.dt, report.rounds, report.seconds
    );
    println!(
        "  1 thread alone:               {:.3e} particle-timesteps/s, work {}",
        report.one_thread,
        us(report.work_one_thread)
    );
    println!(
        "  {threads} one-thread copies at once: {:.3e} in all, {:.2}x one thread, work {} per \
         copy (hypervisor steal {} cores)",
        report.copies,
        report.copies_speedup,
        us(report.work_copy),
        cores(report.steal_copies)
    );
    println!(
        "  1 run on {threads} threads:           {:.3e}, {:.2}x one thread, {:.2} of the copies; \
         work {}, waiting and serial parts {} per step (steal {} cores)",
        report.parallel,
        report.parallel_speedup,
        report.parallel_of_copies,
        us(report.work_parallel),
        us(report.overhead_parallel),
        cores(report.steal_parallel)
    );
    let times = |v: &[f64]| {
        v.iter()
            .map(|x| format!("{x:.2}x"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let shares = |v: &[f64]| {
        v.iter()
            .map(|x| format!("{:.0} %", 100.0 * x))
            .collect::<Vec<_>>()
            .join(", ")
    };
    println!(
        "  time per chunk against 1 thread alone: per copy {}; per thread of the {threads}-thread \
         run {} ({} of the chunks)",
        times(&report.chunk_time_copies),
        times(&report.chunk_time_parallel),
        shares(&report.chunk_share_parallel)
    );
    println!(
        "  for reference, {threads} copies of a loop of register arithmetic at once: {:.2}x one \
         alone (below {threads} where busy cores run slower)",
        report.compute_speedup
    );
    Ok(())
}
