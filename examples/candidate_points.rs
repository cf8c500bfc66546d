//! Which operating points would determine what a finished calibration could not (issue 33):
//! the sensitivity probe of `drumcal calibrate`, run at its answer on other points.
//!
//!     cargo run --release --example candidate_points [-- --cal FILE] [--fit calibration.json]
//!           [--parameters NAME,...] [--out DIR] [--threads 2]
//!
//! FILE is a calibration file of the candidate points (default
//! `calibration/checks/seed_twin_candidates.toml`) with the fitted calibration's `[parameters]`
//! ranges and `[simulation]` settings, or the ones to try; their `measured` values are not
//! used. At the fit's parameters (`--fit`, default the seed twin's `calibration.json`), each of
//! `--parameters` (default: those the fit calls undetermined or weak) is moved by
//! ± `[solver] sensitivity_step` of its range, the others held, and every candidate point is
//! simulated on the beds of the candidates' file (its `[simulation] seed`; the calibration's
//! beds where drum, fill and seed are the same). It writes DIR/sensitivity.md (default
//! `results/candidates/NAME/`), the same table, threshold and warnings as a calibration's, and
//! keeps every simulated point in DIR/evaluations/, so an interrupted run resumes.

#[path = "common/args.rs"]
mod args;

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;

use drumcal::calibrate::RunOptions;
use drumcal::calibrate::objective::{Phase, Simulator};
use drumcal::calibrate::report::{self, SensitivityRow};
use drumcal::calibrate::solve;
use drumcal::calibrate::space::Space;
use drumcal::calibrate::store::{Cached, Store};
use drumcal::config::calibration::Calibration;
use drumcal::output::safe::Disk;
use serde_json::Value;

fn main() -> anyhow::Result<()> {
    let args = args::Args::from_env();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let cal_file = args.path_or(
        "--cal",
        root.join("calibration/checks/seed_twin_candidates.toml"),
    );
    let fit_file = args.path_or(
        "--fit",
        root.join("results/reference/seed_twin/calibration.json"),
    );
    if let Some(t) = args.value("--threads") {
        rayon::ThreadPoolBuilder::new()
            .num_threads(t.parse()?)
            .build_global()?;
    }
    let cal = Calibration::load(&cal_file)?;
    let out = args.path_or("--out", root.join("results/candidates").join(&cal.name));
    let fit: Value = serde_json::from_slice(
        &std::fs::read(&fit_file).map_err(|e| anyhow::anyhow!("{}: {e}", fit_file.display()))?,
    )?;
    let fitted: BTreeMap<String, f64> = serde_json::from_value(fit["parameters"].clone())
        .map_err(|e| anyhow::anyhow!("{}: `parameters`: {e}", fit_file.display()))?;
    let space = Space {
        parameters: cal.parameters.clone(),
    };
    let names = space.names();
    let values = names
        .iter()
        .map(|n| {
            fitted.get(n).copied().ok_or_else(|| {
                anyhow::anyhow!(
                    "{}: no fitted value of {n}, a parameter of {}: the candidates' \
                     [parameters] must be the fitted calibration's",
                    fit_file.display(),
                    cal_file.display()
                )
            })
        })
        .collect::<anyhow::Result<Vec<f64>>>()?;
    let probed: Vec<String> = match args.value("--parameters") {
        Some(list) => list.split(',').map(str::to_string).collect(),
        None => names
            .iter()
            .filter(|n| fit["identifiability"][n.as_str()].as_str() != Some("determined"))
            .cloned()
            .collect(),
    };
    for n in &probed {
        anyhow::ensure!(
            names.contains(n),
            "--parameters: {n} is not a parameter of {} ({})",
            cal_file.display(),
            names.join(", ")
        );
    }

    let problem = solve::search_problem(
        &cal,
        &RunOptions {
            out: out.clone(),
            cache: root.join("results/cache"),
            resume: false,
            progress: true,
            sink: Arc::new(Disk),
        },
    )?;
    let sim = Cached::new(&problem, Store::open(&out.join("evaluations"))?);
    let centre = space.unit(&values);
    let h = cal.solver.sensitivity_step;
    let measure = |unit: &[f64]| {
        sim.measure(unit, 0)
            .into_evaluation(&cal, 0, Phase::Sensitivity, None)
    };
    eprintln!(
        "at the fit of {}: {} candidate points, probing {}",
        fit_file.display(),
        cal.points.len(),
        probed.join(", ")
    );
    let mut rows = Vec::new();
    let mut probes = Vec::new();
    for n in &probed {
        let j = names.iter().position(|m| m == n).unwrap_or_default();
        let (lo, hi) = report::probe_pair(&centre, j, h);
        let (a, b) = (measure(&lo), measure(&hi));
        rows.push(SensitivityRow::between(n, &a, &b));
        probes.extend([("low", a), ("high", b)]);
    }
    // The noise of a point's simulated mean, as the calibration's probe takes it (std over the
    // frames or passes / sqrt(their number)), but from the probes themselves (root mean
    // square), which lie a step from the fit: no run at the fit itself is needed.
    let k = cal.points.len();
    let (mut noise, mut samples) = (vec![0.0; k], vec![0usize; k]);
    for i in 0..k {
        let se: Vec<(f64, usize)> = probes
            .iter()
            .filter_map(|(_, e)| Some((e.stds[i]?, e.samples[i])))
            .collect();
        let m = se.len().max(1) as f64;
        noise[i] = (se
            .iter()
            .map(|(s, k)| s * s / (*k).max(1) as f64)
            .sum::<f64>()
            / m)
            .sqrt();
        samples[i] = (se.iter().map(|(_, k)| *k as f64).sum::<f64>() / m).round() as usize;
    }
    let s = report::sensitivity_from(rows, &noise, &samples, &cal);
    let mut md = report::sensitivity_markdown(&cal, &s).replace(
        "Every fitted parameter is determined by the data.",
        "Every probed parameter moves some candidate point beyond its noise.",
    );
    md.push_str("\n| probe | parameters | angles (deg) | samples |\n|---|---|---|---|\n");
    for (side, e) in &probes {
        let angles: Vec<String> = e
            .angles
            .iter()
            .map(|a| a.map_or("failed".into(), |a| format!("{a:.2}")))
            .collect();
        let values: Vec<String> = probed
            .iter()
            .map(|n| format!("{n} {}", e.parameters[n]))
            .collect();
        let k: Vec<String> = e.samples.iter().map(usize::to_string).collect();
        md.push_str(&format!(
            "| {} | {} | {} | {} |\n",
            side,
            values.join(", "),
            angles.join(", "),
            k.join(", ")
        ));
    }
    std::fs::create_dir_all(&out)?;
    let path = out.join("sensitivity.md");
    std::fs::write(&path, &md)?;
    print!("{md}");
    eprintln!("wrote {}", path.display());
    Ok(())
}
