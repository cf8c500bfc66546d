//! What warm start and sequential measurement save, and whether they change the angles
//! (issue 31, item 3), on the points of `calibration/checks/budget_4param.toml`.
//!
//!     nice cargo run --release --example warm_start -- [WARM_START_S] [TARGET_STDERR_DEG]
//!
//! (defaults 0.3 s and 1.0 deg; one thread, as the machine is shared). For three parameter
//! sets (the truth of `examples/budget_study.rs` and two far from it) and every point:
//! - relaxation after the switch (repose points): the drum is started from the point's
//!   rolling state with the trial material and the direct surface angle is sampled every
//!   0.02 s for 1.2 s; the late level is its mean over 0.6-1.2 s, and the relaxation time the
//!   start of the first 0.2 s window from which every window mean stays within
//!   max(0.5 deg, 2 x the spread of the late window means) of the late level (the tolerance
//!   is printed: a slumping bed's window means swing by degrees);
//! - cold (today: the bed at rest, the full warm-up) against warm (the rolling state,
//!   WARM_START_S): mean, std, standard error and samples of the measured angle, whether the
//!   means agree within 2 combined standard errors, and the CPU time of each (the process's
//!   user + system time, steadier than wall time on a shared machine);
//! - warm with sequential measurement at TARGET_STDERR_DEG: samples, standard error reached,
//!   CPU time.

use std::path::Path;
use std::time::Instant;

use drumcal::calibrate::point;
use drumcal::config::calibration::{Calibration, Measurement, Parameter, SimulationSpec};
use drumcal::dem::World;
use drumcal::drum::geometry::DrumGeometry;
use drumcal::drum::measure::surface_angle;
use drumcal::drum::run::{Observer, run};
use drumcal::drum::steady::warm_world;

/// The truth of the budget check and two sets far from it (low and high friction).
const SETS: [(&str, [f64; 4]); 3] = [
    ("truth", [0.41, 0.55, 3.2e-5, 6.0e-5]),
    ("low", [0.15, 0.2, 3.0e-6, 3.0e-6]),
    ("high", [0.75, 0.75, 1.5e-4, 1.5e-4]),
];
const PARAMS: [Parameter; 4] = [
    Parameter::SlidingFrictionPp,
    Parameter::SlidingFrictionPw,
    Parameter::RollingFrictionPp,
    Parameter::RollingFrictionPw,
];

/// The direct surface angle every `interval` s.
struct Trace {
    interval: f64,
    samples: Vec<(f64, f64)>,
}

impl Observer for Trace {
    fn interval(&self) -> f64 {
        self.interval
    }
    fn observe(&mut self, world: &World, geometry: &DrumGeometry) -> std::io::Result<()> {
        let p = &world.particles;
        if let Some(f) = surface_angle(&p.position, &p.radius, geometry.radius, 0.15) {
            self.samples.push((world.time, f.angle_deg));
        }
        Ok(())
    }
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

/// The process's CPU time (user + system), s.
fn cpu_s() -> f64 {
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    // The fields after the command name (in parentheses): utime and stime are the 12th and
    // 13th, in clock ticks of 1/100 s.
    let rest = stat.rsplit(')').next().unwrap_or_default();
    let f: Vec<f64> = rest
        .split_whitespace()
        .skip(11)
        .take(2)
        .filter_map(|v| v.parse().ok())
        .collect();
    f.iter().sum::<f64>() / 100.0
}

/// (relaxation time s, offset of the first window from the late level deg, late level deg,
/// tolerance deg).
fn relaxation(trace: &[(f64, f64)], t0: f64) -> (f64, f64, f64, f64) {
    let (win, late) = (0.2, 0.6);
    let at = |a: f64, b: f64| -> Vec<f64> {
        trace
            .iter()
            .filter(|(t, _)| *t - t0 >= a - 1e-9 && *t - t0 < b - 1e-9)
            .map(|x| x.1)
            .collect()
    };
    let end = trace.last().map_or(0.0, |x| x.0 - t0);
    let level = mean(&at(late, end + 1e-6));
    let starts: Vec<f64> = (0..)
        .map(|k| k as f64 * 0.02)
        .take_while(|s| s + win <= end + 1e-6)
        .collect();
    let means: Vec<(f64, f64)> = starts.iter().map(|&s| (s, mean(&at(s, s + win)))).collect();
    let late_means: Vec<f64> = means.iter().filter(|m| m.0 >= late).map(|m| m.1).collect();
    let lm = mean(&late_means);
    let spread = (late_means.iter().map(|v| (v - lm).powi(2)).sum::<f64>()
        / late_means.len().max(1) as f64)
        .sqrt();
    let tol = (2.0 * spread).max(0.5);
    let mut tau = 0.0;
    for (s, m) in &means {
        if (m - level).abs() > tol {
            tau = s + 0.02;
        }
    }
    (tau, means.first().map_or(0.0, |m| m.1 - level), level, tol)
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let warm_s: f64 = args.first().map_or(Ok(0.3), |a| a.parse())?;
    let target: f64 = args.get(1).map_or(Ok(1.0), |a| a.parse())?;
    rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build_global()?;
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let cal = Calibration::load(&root.join("calibration/checks/budget_4param.toml"))?;
    let cache = root.join("target/warm_start_cache");
    let cold = cal.simulation.clone();
    let warm = SimulationSpec {
        warm_start: true,
        warm_start_s: warm_s,
        ..cold.clone()
    };
    let seq = SimulationSpec {
        target_stderr_deg: Some(target),
        ..warm.clone()
    };
    println!("warm_start_s = {warm_s} s, target_stderr_deg = {target} (one thread)");
    let mut prepared = Vec::new();
    for p in &cal.points {
        let bed = point::bed(p, &cal.material, &cold, Some(&cache))?;
        let t = Instant::now();
        let state = point::rolling(p, &cal.material, &warm, &bed, Some(&cache))?;
        println!(
            "{}: {} particles, rolling state over {:.2} s {} ({:.1} s wall)",
            p.name,
            p.particles,
            state.time,
            if state.from_cache {
                "from the cache"
            } else {
                "made"
            },
            t.elapsed().as_secs_f64()
        );
        prepared.push((bed, state));
    }
    let mut totals = [0.0f64; 3];
    for (name, values) in SETS {
        let mut trial = cal.material.clone();
        for (k, v) in PARAMS.iter().zip(values) {
            k.set(&mut trial, v);
        }
        println!("\n== {name}: {values:?}");
        for (p, (bed, state)) in cal.points.iter().zip(&prepared) {
            let dt = point::time_step(p, &cal.material, &cold);
            if point::warm_lead(p, &warm).is_none() {
                println!(
                    "{}: starts cold also with warm start (its warm-up, {} s, is no longer \
                     than the warm lead)",
                    p.name, p.warmup_s
                );
            }
            if p.kind == Measurement::Repose {
                let mut w = warm_world(&p.geometry, &trial, bed, state, p.rpm, dt)?;
                let mut tr = Trace {
                    interval: 0.02,
                    samples: Vec::new(),
                };
                let t0 = w.time;
                {
                    let mut obs: [&mut dyn Observer; 1] = [&mut tr];
                    run(&mut w, &p.geometry, 1.2, &mut obs, None, None, |_, _| {})?;
                }
                let (tau, offset, level, tol) = relaxation(&tr.samples, t0);
                println!(
                    "{}: relaxation {tau:.2} s (first 0.2 s {offset:+.2} deg from the late \
                     level {level:.2} deg, tolerance {tol:.2} deg; direct surface angle)",
                    p.name
                );
            }
            let mut cpu = [0.0; 3];
            let mut timed = |k: usize, f: &dyn Fn() -> point::PointResult| {
                let t = cpu_s();
                let r = f();
                cpu[k] = cpu_s() - t;
                totals[k] += cpu[k];
                r
            };
            let c = timed(0, &|| {
                point::simulate(p, &cal.material, &trial, bed, &cold, None)
            });
            let h = timed(1, &|| {
                point::simulate_from(p, &cal.material, &trial, bed, Some(state), &warm, None)
            });
            let s = timed(2, &|| {
                point::simulate_from(p, &cal.material, &trial, bed, Some(state), &seq, None)
            });
            let f = |r: &point::PointResult, cpu: f64| {
                format!(
                    "{:.2} +- {:.2} (se {:.2}, n {}) {cpu:.1} s",
                    r.angle_deg.unwrap_or(f64::NAN),
                    r.std_deg.unwrap_or(f64::NAN),
                    r.stderr_deg.unwrap_or(f64::NAN),
                    r.samples,
                )
            };
            let agree = match (c.angle_deg, h.angle_deg, c.stderr_deg, h.stderr_deg) {
                (Some(a), Some(b), Some(sa), Some(sb)) => {
                    let z = (a - b).abs() / (sa * sa + sb * sb).sqrt().max(1e-9);
                    format!(
                        "diff {:+.2} deg = {z:.1} se: {}",
                        b - a,
                        if z <= 2.0 { "agree" } else { "DIFFER" }
                    )
                }
                _ => "no angle".into(),
            };
            println!(
                "{}: cold {} | warm {} | {agree} | warm+seq {}",
                p.name,
                f(&c, cpu[0]),
                f(&h, cpu[1]),
                f(&s, cpu[2])
            );
        }
    }
    let n = SETS.len() as f64;
    println!(
        "\nCPU per evaluation (4 points, summed, one thread): cold {:.1} s, warm {:.1} s, \
         warm + sequential {:.1} s",
        totals[0] / n,
        totals[1] / n,
        totals[2] / n
    );
    Ok(())
}
