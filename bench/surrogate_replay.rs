//! Replays the surrogate model on a calibration's logged evaluations: the noise it reads per
//! point, its answer, its next proposal, the uncertainty, and how long the model takes.
//!
//!     cargo run --release --example surrogate_replay -- CALIBRATION.toml RESULTS/NAME/evaluations.jsonl [N]
//!
//! N: use only the first N evaluations (default all). `--truth name=value,...` (a synthetic
//! check's hidden material) says whether each interval holds it; `--answers` prints the answer
//! after every evaluation count from the design on.

use std::path::Path;
use std::time::Instant;

use drumcal::calibrate::objective::Evaluation;
use drumcal::calibrate::{bayes, surrogate, uncertainty};
use drumcal::config::calibration::Calibration;

fn main() -> anyhow::Result<()> {
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    let answers = args.iter().any(|a| a == "--answers");
    args.retain(|a| a != "--answers");
    let mut truth = std::collections::BTreeMap::<String, f64>::new();
    if let Some(i) = args.iter().position(|a| a == "--truth") {
        let list = args.get(i + 1).cloned().unwrap_or_default();
        for kv in list.split(',').filter(|s| !s.is_empty()) {
            let (k, v) = kv
                .split_once('=')
                .ok_or_else(|| anyhow::anyhow!("--truth {kv}: give name=value"))?;
            truth.insert(k.to_string(), v.parse()?);
        }
        args.drain(i..(i + 2).min(args.len()));
    }
    let [cal, log, rest @ ..] = args.as_slice() else {
        anyhow::bail!("usage: surrogate_replay CALIBRATION.toml EVALUATIONS.jsonl [N]");
    };
    let cal = Calibration::load(Path::new(cal))?;
    let mut evals: Vec<Evaluation> = std::fs::read_to_string(log)?
        .lines()
        .filter(|l| !l.trim().is_empty())
        .map(serde_json::from_str)
        .collect::<Result<_, _>>()?;
    if let Some(n) = rest.first() {
        evals.truncate(n.parse()?);
    }
    let t = Instant::now();
    let model = surrogate::Model::fit(&cal, &evals);
    let fit_s = t.elapsed().as_secs_f64();
    println!("{} evaluations; model fitted in {fit_s:.2} s", evals.len());
    for (p, n) in cal.points.iter().zip(model.noise_deg()) {
        println!(
            "  {}: noise {}",
            p.name,
            n.map_or("-".into(), |n| format!("{n:.3} deg"))
        );
    }
    let t = Instant::now();
    let prop = surrogate::propose(&model, &bayes::search_points(&evals), 1, cal.solver.seed);
    println!(
        "next: {:?}, expected gain {:.4} deg over {:.3} deg ({:.2} s)",
        prop.points,
        prop.gain_deg,
        prop.target_deg,
        t.elapsed().as_secs_f64()
    );
    if answers {
        let start = 2 * cal.parameters.len() + 1;
        for k in start..=evals.len() {
            if let Some(a) = bayes::answer(&cal, &evals[..k]) {
                println!("  k {k:>3}: answer {:>3} {:?}", a.index, a.parameters);
            }
        }
    }
    let Some(best) = bayes::answer(&cal, &evals) else {
        anyhow::bail!("no evaluation to answer with");
    };
    println!(
        "answer: evaluation {} {:?} MAE {:?}",
        best.index, best.parameters, best.mae_deg
    );
    let t = Instant::now();
    match uncertainty::assess(&cal, &evals, &best) {
        Ok(u) => {
            println!(
                "uncertainty ({:.2} s): {}",
                t.elapsed().as_secs_f64(),
                u.definition
            );
            for (k, i) in &u.intervals {
                let g = u.intervals_given_others[k];
                let holds = truth.get(k).map_or(String::new(), |t| {
                    let inside = i.low <= *t && *t <= i.high;
                    format!(
                        ", truth {t:.4e} {}",
                        if inside { "inside" } else { "OUTSIDE" }
                    )
                });
                println!(
                    "  {k}: [{:.4e}, {:.4e}], others held [{:.4e}, {:.4e}]: {}{holds}",
                    i.low,
                    i.high,
                    g.low,
                    g.high,
                    u.identifiability[k].name()
                );
            }
            println!("  correlation: {:?}", u.correlation);
        }
        Err(e) => println!("uncertainty: {e}"),
    }
    Ok(())
}
