//! A finished calibration of SYNTHETIC data against the truth it was made from (issue 33):
//! the seed twin's by default, whose truth `make_seed_twin.rs` reveals here, after the fit.
//!
//!     cargo run --release --example truth_report [-- --cal calibration/seed_twin.toml]
//!           [--results results/reference/seed_twin] [--truth NAME=VALUE,...] [--threads 2]
//!
//! It reads the calibration's `calibration.json` (the fit, its intervals and verdicts) and its
//! evaluation store, simulates the truth once on the calibration's own beds (stored in
//! RESULTS/truth/, so a second run is free): the truth's MAE there is the twin's noise floor,
//! what a perfect fit would score on those beds. It writes RESULTS/against_truth.md and .json:
//! each parameter's fit, interval and verdict against the truth, with the targets of issue 33
//! (the truth inside every interval; a parameter called determined within 10 % of it, rolling
//! friction within a factor 1.5); the MAE per plot of the fit and of the truth; the
//! evaluations, their thread time, the calendar span of the store and the particle-steps spent.

#[path = "common/args.rs"]
mod args;

#[allow(dead_code)]
#[path = "make_seed_twin.rs"]
mod make_seed_twin;

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;
use std::sync::Arc;
use std::time::SystemTime;

use drumcal::calibrate::RunOptions;
use drumcal::calibrate::objective::{Phase, Simulator};
use drumcal::calibrate::point;
use drumcal::calibrate::report::mae_by_plot;
use drumcal::calibrate::solve;
use drumcal::calibrate::space::Space;
use drumcal::calibrate::store::{Cached, Store, StoredPoint};
use drumcal::config::calibration::{Calibration, OperatingPoint};
use drumcal::output::safe::Disk;
use serde_json::{Value, json};

/// The stored point evaluations of a store folder, each with when it was written (none when
/// the folder is not there: the store is not always kept beside a report).
fn stored(dir: &Path) -> anyhow::Result<Vec<(StoredPoint, SystemTime)>> {
    if !dir.is_dir() {
        eprintln!("{}: no store, so no cost figures", dir.display());
        return Ok(Vec::new());
    }
    let store = Store::attach(dir)?;
    store
        .entries()
        .into_iter()
        .map(|e| {
            let written = std::fs::metadata(store.path(&e.key))?.modified()?;
            Ok((e, written))
        })
        .collect()
}

fn main() -> anyhow::Result<()> {
    let args = args::Args::from_env();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let cal_file = args.path_or("--cal", root.join("calibration/seed_twin.toml"));
    let results = args.path_or("--results", root.join("results/reference/seed_twin"));
    if let Some(t) = args.value("--threads") {
        rayon::ThreadPoolBuilder::new()
            .num_threads(t.parse()?)
            .build_global()?;
    }
    let cal = Calibration::load(&cal_file)?;
    let json_path = results.join("calibration.json");
    let fit: Value = serde_json::from_slice(&std::fs::read(&json_path).map_err(|e| {
        anyhow::anyhow!(
            "{}: {e}: the calibration has not ended (run `drumcal calibrate {}` to its end first)",
            json_path.display(),
            cal_file.display()
        )
    })?)?;
    let truth: BTreeMap<String, f64> = match args.value("--truth") {
        Some(t) => t
            .split(',')
            .map(|kv| {
                let (k, v) = kv
                    .split_once('=')
                    .ok_or_else(|| anyhow::anyhow!("--truth: {kv:?} is not NAME=VALUE"))?;
                Ok((k.to_string(), v.parse::<f64>()?))
            })
            .collect::<anyhow::Result<_>>()?,
        None => make_seed_twin::truth()
            .iter()
            .map(|(p, v)| (p.name().to_string(), *v))
            .collect(),
    };
    let space = Space {
        parameters: cal.parameters.clone(),
    };
    let names = space.names();
    for n in &names {
        anyhow::ensure!(truth.contains_key(n), "--truth: no value for {n}");
    }

    // The truth on the calibration's own beds (and rolling states), stored apart.
    let problem = solve::search_problem(
        &cal,
        &RunOptions {
            out: results.clone(),
            cache: root.join("results/cache"),
            resume: false,
            progress: true,
            sink: Arc::new(Disk),
        },
    )?;
    let values: Vec<f64> = names.iter().map(|n| truth[n]).collect();
    let unit = space.unit(&values);
    let store = Store::open(&results.join("truth"))?;
    let sim = Cached::new(&problem, store);
    eprintln!(
        "the truth on the calibration's beds (stored in {})",
        results.join("truth").display()
    );
    let at_truth = sim
        .measure(&unit, 0)
        .into_evaluation(&cal, 0, Phase::Confirm, None);

    // The fit.
    let fitted: BTreeMap<String, f64> = serde_json::from_value(fit["parameters"].clone())?;
    let mae_fit = fit["mae_deg"].as_f64().unwrap_or(f64::NAN);
    let mae_truth = at_truth.mae_deg.unwrap_or(f64::NAN);
    let plots_fit: BTreeMap<String, f64> =
        serde_json::from_value(fit["mae_by_plot"].clone()).unwrap_or_default();
    let plots_truth = mae_by_plot(&cal, &at_truth);

    let mut md = String::new();
    let _ = writeln!(
        md,
        "# {} against its truth (SYNTHETIC)\n\nWritten by `cargo run --release --example \
         truth_report` from `{}` and its store. The truth was hidden from the calibration.\n",
        cal.name,
        json_path.strip_prefix(root).unwrap_or(&json_path).display()
    );
    let _ = writeln!(
        md,
        "| parameter | truth | fit | interval (90 %) | truth inside | verdict | fit / truth | target |\n|---|---|---|---|---|---|---|---|"
    );
    let mut rows = Vec::new();
    let mut all_inside = true;
    let mut determined_ok = true;
    for n in &names {
        let t = truth[n];
        let f = fitted.get(n).copied().unwrap_or(f64::NAN);
        let lo = fit["uncertainty"][n]["low"].as_f64().unwrap_or(f64::NAN);
        let hi = fit["uncertainty"][n]["high"].as_f64().unwrap_or(f64::NAN);
        let verdict = fit["identifiability"][n]
            .as_str()
            .unwrap_or("none")
            .to_string();
        let inside = lo <= t && t <= hi;
        let rolling = n.starts_with("rolling");
        let ratio = f / t;
        let close = if rolling {
            (1.0 / 1.5..=1.5).contains(&ratio)
        } else {
            (ratio - 1.0).abs() <= 0.10
        };
        let target = if verdict == "determined" {
            if close { "met" } else { "missed" }
        } else {
            "(not determined: no closeness target)"
        };
        all_inside &= inside;
        determined_ok &= verdict != "determined" || close;
        let _ = writeln!(
            md,
            "| {n} | {t:.4e} | {f:.4e} | [{lo:.4e}, {hi:.4e}] | {} | {verdict} | {ratio:.3} | {target} |",
            if inside { "yes" } else { "**no**" }
        );
        rows.push(json!({
            "parameter": n, "truth": t, "fit": f, "low": lo, "high": hi,
            "truth_inside": inside, "identifiability": verdict, "fit_over_truth": ratio,
            "within_target": close,
        }));
    }
    let _ = writeln!(
        md,
        "\nThe truth lies inside {} interval; the parameters called determined are {}.\n",
        if all_inside { "every" } else { "not every" },
        if determined_ok {
            "within their targets (10 %; rolling friction a factor 1.5), or none is"
        } else {
            "not all within their targets"
        }
    );
    let floor_met = mae_fit <= mae_truth;
    let _ = writeln!(
        md,
        "**MAE**: the fit {mae_fit:.3} deg, the truth on the same beds {mae_truth:.3} deg (the \
         noise floor): {}.\n\n| plot | fit MAE (deg) | truth MAE (deg) |\n|---|---|---|",
        if floor_met {
            "at or below the floor"
        } else {
            "above the floor"
        }
    );
    for (k, v) in &plots_truth {
        let _ = writeln!(
            md,
            "| {k} | {:.3} | {v:.3} |",
            plots_fit.get(k).copied().unwrap_or(f64::NAN)
        );
    }
    // The fit's simulated angles, from mae.csv (point, ..., simulated_deg in column 10).
    let fit_angles: BTreeMap<String, String> = std::fs::read_to_string(results.join("mae.csv"))
        .unwrap_or_default()
        .lines()
        .skip(1)
        .filter_map(|l| {
            let c: Vec<&str> = l.split(',').collect();
            let a: f64 = c.get(9)?.parse().ok()?;
            Some((c[0].to_string(), format!("{a:.2}")))
        })
        .collect();
    let _ = writeln!(
        md,
        "\n| point | measured (deg) | the fit (deg) | the truth on the calibration's beds (deg) |\n|---|---|---|---|"
    );
    for (p, a) in cal.points.iter().zip(&at_truth.angles) {
        let _ = writeln!(
            md,
            "| {} | {:.2} +- {:.2} | {} | {} |",
            p.name,
            p.measured_mean_deg,
            p.measured_std_deg.unwrap_or(f64::NAN),
            fit_angles.get(&p.name).map_or("-", String::as_str),
            a.map_or("failed".into(), |a| format!("{a:.2}"))
        );
    }
    // The sensitivity near the fit (which points move which parameter), as the run wrote it.
    if let Ok(text) = std::fs::read_to_string(results.join("sensitivity.md")) {
        let body: Vec<&str> = text.lines().skip_while(|l| l.starts_with("# ")).collect();
        let _ = writeln!(
            md,
            "\n## Sensitivity near the fit (sensitivity.md)\n{}",
            body.join("\n")
        );
    }

    // What it cost: every point evaluation the calibration's store holds.
    let by_name: BTreeMap<&str, &OperatingPoint> =
        cal.points.iter().map(|p| (p.name.as_str(), p)).collect();
    let entries = stored(&results.join("evaluations"))?;
    let (mut thread_s, mut steps, mut simulated) = (0.0, 0.0, 0.0);
    for (e, _) in &entries {
        if let Some(p) = by_name.get(e.point.as_str()) {
            let r = &e.result;
            let s = point::simulated_s(p, &cal.simulation, r.samples, r.failed_frames);
            thread_s += r.wall_s;
            simulated += s;
            steps += point::particle_steps(p, &cal.material, &cal.simulation, s);
        }
    }
    let first = entries.iter().map(|e| e.1).min();
    let last = entries.iter().map(|e| e.1).max();
    let span_h = match (first, last) {
        (Some(a), Some(b)) => b.duration_since(a).unwrap_or_default().as_secs_f64() / 3600.0,
        _ => 0.0,
    };
    let evaluations = fit["evaluations"].as_u64().unwrap_or(0);
    if entries.is_empty() {
        let _ = writeln!(
            md,
            "\n**Cost**: {evaluations} evaluations; their store is not kept beside this report, so \
             no thread time or particle-steps are given."
        );
    } else {
        let _ = writeln!(
            md,
            "\n**Cost**: {evaluations} evaluations ({} point runs stored); {:.2} thread-hours of \
             simulation (each point on one thread; {:.0} s simulated, {:.3e} particle-steps, \
             {:.2e} particle-steps per thread-second); the stored runs span {span_h:.1} h of \
             calendar time from the first to the last (interrupted and resumed runs included).",
            entries.len(),
            thread_s / 3600.0,
            simulated,
            steps,
            steps / thread_s.max(1e-9)
        );
    }
    let out_md = results.join("against_truth.md");
    std::fs::write(&out_md, &md)?;
    let report = json!({
        "calibration": cal.name,
        "parameters": rows,
        "truth_inside_every_interval": all_inside,
        "determined_within_target": determined_ok,
        "mae_deg": mae_fit,
        "truth_mae_deg": mae_truth,
        "mae_at_or_below_floor": floor_met,
        "mae_by_plot": plots_fit,
        "truth_mae_by_plot": plots_truth,
        "truth_angles_deg": at_truth.angles,
        "evaluations": evaluations,
        "point_runs": entries.len(),
        "thread_hours": thread_s / 3600.0,
        "simulated_s": simulated,
        "particle_steps": steps,
        "calendar_span_h": span_h,
    });
    std::fs::write(
        results.join("against_truth.json"),
        serde_json::to_string_pretty(&report)?,
    )?;
    print!("{md}");
    eprintln!("wrote {}", out_md.display());
    Ok(())
}
