//! `drumcal calibrate FILE... [--out DIR] [--resume]`: one calibration per file, then a combined
//! summary table across them. The --out folder is locked for the whole run (one calibration
//! run per folder at a time).

use std::fmt::Write as _;
use std::path::PathBuf;

use clap::Args;

use super::CliError;
use drumcal::calibrate::solve::{CalibrateError, RunOptions, calibrate_with, results_dir};
use drumcal::calibrate::store::{Store, file_in_the_way};
use drumcal::calibrate::{Outcome, report};
use drumcal::config::calibration::{Calibration, Parameter};
use drumcal::config::executor::ExecutorKind;
use drumcal::output::safe::{self, FolderLock, LockError};

/// Arguments of `calibrate`.
#[derive(Debug, Args)]
pub struct CalibrateArgs {
    /// Calibration files (TOML), e.g. one per moisture level.
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
    /// Results folder; each calibration writes OUT/NAME/.
    #[arg(long, default_value = "results")]
    pub out: PathBuf,
    /// Continue from the stored evaluations (an error if no file has any; a file without any
    /// starts afresh). A plain re-run also reuses everything stored.
    #[arg(long)]
    pub resume: bool,
    /// Settled-bed cache folder.
    #[arg(long, default_value = "results/cache")]
    pub cache: PathBuf,
    /// Print `calibration.json` of each file on stdout, with its `calibration` name added (one
    /// JSON object per line; a failed one is `{"calibration": .., "error": ..}`).
    #[arg(long)]
    pub json: bool,
    /// Print where each calibration stands (running or stopped) from its log: the budget
    /// used, the best, the answer now with its intervals; simulates and writes nothing.
    #[arg(long)]
    pub status: bool,
    /// Where the simulations run.
    #[command(flatten)]
    pub exec: super::ExecutorArgs,
}

/// Runs the command; `threads` is the global --threads flag.
pub fn run_command(args: CalibrateArgs, threads: Option<usize>) -> Result<(), CliError> {
    // Read and validate every file (and measure their photos) before simulating anything.
    let mut cals = Vec::new();
    for f in &args.files {
        cals.push(Calibration::load(f).map_err(|e| CliError::BadInput(e.into()))?);
    }
    for (i, c) in cals.iter().enumerate() {
        if cals[..i].iter().any(|d| d.name == c.name) {
            return Err(CliError::BadInput(anyhow::anyhow!(
                "{}: name {:?} is also used by an earlier file; results would overwrite each \
                 other (set `name = ...` in one of them)",
                c.file.display(),
                c.name
            )));
        }
    }
    if args.status {
        for c in &cals {
            let s = drumcal::calibrate::status::status(c, &args.out)
                .map_err(|e| CliError::BadInput(anyhow::anyhow!(e)))?;
            print!("{s}");
        }
        return Ok(());
    }
    let kind = |c: &Calibration| args.exec.executor.unwrap_or(c.executor.kind);
    if args.exec.dry_run {
        for c in &cals {
            if kind(c) != ExecutorKind::Slurm {
                return Err(CliError::BadInput(anyhow::anyhow!(
                    "--dry-run prints the Slurm batch script, and {} runs locally: give \
                     --executor slurm (or [executor] kind = \"slurm\")",
                    c.file.display()
                )));
            }
            let k = c.solver.design_size(c.parameters.len());
            super::dry_run(
                &c.executor,
                &results_dir(&args.out, c).join("slurm"),
                &format!("drumcal-{}", c.name),
                k * c.points.len(),
                &format!(
                    "{}: the initial design, {k} evaluations x {} points",
                    c.name,
                    c.points.len()
                ),
            )?;
        }
        return Ok(());
    }
    // The folders, before any work: a run that could not write would lose its evaluations.
    let bad = |m: String| CliError::BadInput(anyhow::anyhow!(m));
    if args.out.exists() && !args.out.is_dir() {
        return Err(bad(format!(
            "--out {}: a file, not a folder; give the folder for the results",
            args.out.display()
        )));
    }
    super::cache_folder(&args.cache)?;
    // A file where a calibration's results or its store go.
    for c in &cals {
        let store = results_dir(&args.out, c).join("evaluations");
        if let Some(file) = file_in_the_way(&store) {
            return Err(bad(format!(
                "{} is a file, not a folder: move it away (calibration {:?} of {} writes its \
                 results in {} and stores its evaluations in {})",
                file.display(),
                c.name,
                c.file.display(),
                results_dir(&args.out, c).display(),
                store.display()
            )));
        }
    }
    // --resume: at least one calibration has stored evaluations (else --out is likely
    // mistyped); those without any (a batch stopped before they began) start afresh.
    let stored =
        |c: &Calibration| Store::count_in(&results_dir(&args.out, c).join("evaluations")).good > 0;
    // Slurm jobs recorded by a driver stopped before any result came in are resumed too.
    let jobs = |c: &Calibration| {
        results_dir(&args.out, c)
            .join("slurm")
            .join(drumcal::exec::slurm::JOBS_FILE)
            .exists()
    };
    if args.resume && !cals.iter().any(|c| stored(c) || jobs(c)) {
        return Err(bad(format!(
            "--resume: no stored evaluations under {} for {}; run without --resume to start",
            args.out.display(),
            cals.iter()
                .map(|c| c.name.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        )));
    }
    for (flag, dir) in [("--cache", &args.cache), ("--out", &args.out)] {
        std::fs::create_dir_all(dir).map_err(|e| {
            bad(format!(
                "{flag} {}: cannot create it ({e}); give a writable folder",
                dir.display()
            ))
        })?;
    }
    // One run per --out at a time: a second one would compute the same evaluations and
    // garble the logs. Held until this command returns.
    let files: Vec<String> = args.files.iter().map(|f| f.display().to_string()).collect();
    let _lock =
        FolderLock::acquire(&args.out, &format!("calibrate {}", files.join(" "))).map_err(|e| {
            match e {
                LockError::Busy { .. } => bad(format!("--out {}: {e}", args.out.display())),
                LockError::Io { .. } => bad(format!(
                    "--out {}: {e}; give a writable folder",
                    args.out.display()
                )),
            }
        })?;
    // The summary temporaries of a run killed while it wrote them.
    safe::sweep_temporaries(&args.out);
    let mut outcomes: Vec<(Calibration, Outcome)> = Vec::new();
    let mut failures = Vec::new();
    let names: Vec<String> = cals.iter().map(|c| c.name.clone()).collect();
    for (i, cal) in cals.into_iter().enumerate() {
        let resume = args.resume && stored(&cal);
        if args.resume && !resume {
            if jobs(&cal) {
                eprintln!(
                    "{}: nothing stored yet; its recorded Slurm jobs still in the queue are \
                     re-attached",
                    cal.name
                );
            } else {
                eprintln!("{}: nothing stored yet, starting afresh", cal.name);
            }
        }
        let opts = RunOptions {
            out: results_dir(&args.out, &cal),
            cache: args.cache.clone(),
            resume,
            progress: true,
            sink: std::sync::Arc::new(safe::Disk),
        };
        eprint!("{}", report::plan(&cal));
        eprintln!(
            "calibrating {} ({} points, {} parameters, budget {}) -> {} (interrupt it any \
             time: the same command continues from the stored evaluations)",
            cal.name,
            cal.points.len(),
            cal.parameters.len(),
            cal.solver.evaluations,
            opts.out.display()
        );
        // On Slurm, the points missing from the store are made by array tasks.
        let remote: Option<std::sync::Arc<dyn drumcal::calibrate::store::Remote>> = match kind(&cal)
        {
            ExecutorKind::Local => None,
            ExecutorKind::Slurm => {
                let out = drumcal::exec::absolute(&opts.out);
                let slurm = super::slurm_executor(
                    &cal.executor,
                    &out.join("slurm"),
                    &format!("drumcal-{}", cal.name),
                    args.exec.detach,
                    &cal.file,
                )?;
                Some(std::sync::Arc::new(drumcal::exec::SlurmPoints {
                    slurm,
                    calibration: drumcal::exec::absolute(&cal.file),
                    name: cal.name.clone(),
                    cache: drumcal::exec::absolute(&args.cache),
                    store: out.join("evaluations"),
                }))
            }
        };
        let run = || calibrate_with(&cal, &opts, remote.clone());
        let r = match (threads, cal.simulation.threads) {
            (None, Some(n)) => rayon::ThreadPoolBuilder::new()
                .num_threads({
                    let what = format!("{}: [simulation] threads =", cal.file.display());
                    let (n, warning) =
                        super::values::capped_threads(n, super::values::cores(), &what);
                    if let Some(w) = warning {
                        eprintln!("{w}");
                    }
                    n
                })
                .build()
                .map_err(|e| CliError::Other(e.into()))?
                .install(run),
            _ => run(),
        };
        match r {
            Ok(o) => {
                print_outcome(&cal, &o, args.json);
                outcomes.push((cal, o));
            }
            Err(e) => {
                // A failed write (a full disk) would stop the next calibrations too.
                let halted = matches!(e, CalibrateError::Stopped(_));
                let e = anyhow::Error::from(e);
                eprintln!("{}: calibration failed: {e:#}", cal.name);
                if args.json {
                    let v =
                        serde_json::json!({ "calibration": cal.name, "error": format!("{e:#}") });
                    println!("{v}");
                }
                failures.push(format!("{}: {e:#}", cal.name));
                if halted {
                    for name in &names[i + 1..] {
                        failures.push(format!(
                            "{name}: not started (the calibration before stopped at a failed \
                             write)"
                        ));
                    }
                    break;
                }
            }
        }
    }
    if args.files.len() > 1 {
        match write_summary(&args.out, &outcomes, &failures) {
            Ok(files) => eprintln!("combined summary: {}", files.join(", ")),
            Err(e) if failures.is_empty() => return Err(CliError::Other(e)),
            // Not in place of the calibrations' own failures.
            Err(e) => eprintln!("combined summary not written: {e:#}"),
        }
    }
    if failures.is_empty() {
        Ok(())
    } else {
        Err(CliError::Failed(format!(
            "{} of {} calibrations failed: {}",
            failures.len(),
            failures.len() + outcomes.len(),
            failures.join("; ")
        )))
    }
}

fn print_outcome(cal: &Calibration, o: &Outcome, json: bool) {
    if json {
        if let Ok(mut v) = std::fs::read_to_string(results_dir_of(o))
            .map_err(anyhow::Error::from)
            .and_then(|s| Ok(serde_json::from_str::<serde_json::Value>(&s)?))
        {
            // Which file's line this is, in a batch.
            if let Some(m) = v.as_object_mut() {
                m.insert("calibration".into(), cal.name.clone().into());
            }
            println!("{v}");
        }
        return;
    }
    let reused = o.evaluations.iter().filter(|e| e.reused).count();
    println!(
        "{}: MAE {} deg after {} evaluations ({} computed, {} reused) in {:.0} s",
        cal.name,
        o.best.mae_deg.map_or("-".into(), |m| format!("{m:.2}")),
        o.evaluations.len(),
        o.evaluations.len() - reused,
        reused,
        o.wall_s
    );
    for (k, v) in &o.best.parameters {
        println!("  {k} = {v}");
    }
    if let Some(c) = &o.confirmation {
        let first = &c.candidates[0];
        let fmt = |m: Option<f64>| m.map_or("-".into(), |m| format!("{m:.2}"));
        println!(
            "  confirmed on {} beds: evaluation {} chosen of {} candidates (MAE of its \
             bed-averaged angles above); the search's best, evaluation {}, had an MAE of {} deg on its \
             bed and {} averaged",
            c.seeds.len(),
            c.chosen().evaluation,
            c.candidates.len(),
            first.evaluation,
            fmt(first.mae_deg_by_bed[0]),
            fmt(first.mae_deg)
        );
    }
    if let Some(s) = &o.sensitivity {
        for w in &s.warnings {
            println!("  warning: {w}");
        }
    }
    for f in &o.files {
        println!("  wrote {}", f.display());
    }
}

fn results_dir_of(o: &Outcome) -> PathBuf {
    o.files
        .iter()
        .find(|f| f.ends_with("calibration.json"))
        .cloned()
        .unwrap_or_default()
}

/// `OUT/summary.md` and `OUT/summary.csv`: one row per calibration.
fn write_summary(
    out: &std::path::Path,
    outcomes: &[(Calibration, Outcome)],
    failures: &[String],
) -> anyhow::Result<Vec<String>> {
    let mut names: Vec<Parameter> = Vec::new();
    for (c, _) in outcomes {
        for p in &c.parameters {
            if !names.contains(&p.parameter) {
                names.push(p.parameter);
            }
        }
    }
    let mut md = String::from("# Calibration summary\n\n| calibration | material |");
    for n in &names {
        let _ = write!(md, " {n} |");
    }
    md.push_str(" MAE (deg) | worst plot (deg) | evaluations | wall (s) |\n|---|---|");
    md.push_str(&"---|".repeat(names.len() + 4));
    md.push('\n');
    let csv_path = out.join("summary.csv");
    let mut w = csv::Writer::from_writer(Vec::new());
    let mut head = vec!["calibration".to_string(), "material".into()];
    head.extend(names.iter().map(|n| n.name().to_string()));
    head.extend(["mae_deg".into(), "evaluations".into(), "wall_s".into()]);
    w.write_record(&head)?;
    for (c, o) in outcomes {
        let by_plot = report::mae_by_plot(c, &o.best);
        let worst = by_plot
            .iter()
            .max_by(|a, b| a.1.total_cmp(b.1))
            .map_or("-".into(), |(k, v)| format!("{v:.2} ({})", report::cell(k)));
        let _ = write!(
            md,
            "| {} | {} |",
            report::cell(&c.name),
            report::cell(&c.material.name)
        );
        let mut row = vec![c.name.clone(), c.material.name.clone()];
        for n in &names {
            let v = o
                .best
                .parameters
                .get(n.name())
                .map_or_else(|| n.get(&c.material), |v| *v);
            let fixed = if o.best.parameters.contains_key(n.name()) {
                ""
            } else {
                " (fixed)"
            };
            let _ = write!(md, " {v}{fixed} |");
            row.push(v.to_string());
        }
        let mae = o.best.mae_deg.unwrap_or(o.best.score_deg);
        let _ = writeln!(
            md,
            " {mae:.2} | {worst} | {} | {:.0} |",
            o.evaluations.len(),
            o.wall_s
        );
        row.extend([
            mae.to_string(),
            o.evaluations.len().to_string(),
            format!("{:.1}", o.wall_s),
        ]);
        w.write_record(&row)?;
    }
    let csv = w.into_inner().map_err(|e| e.into_error())?;
    if !failures.is_empty() {
        md.push_str("\nFailed (no row above):\n\n");
        for f in failures {
            let _ = writeln!(md, "- {f}");
        }
    }
    let md_path = out.join("summary.md");
    safe::write_atomic(&md_path, md.as_bytes())?;
    safe::write_atomic(&csv_path, &csv)?;
    Ok(vec![
        md_path.display().to_string(),
        csv_path.display().to_string(),
    ])
}
