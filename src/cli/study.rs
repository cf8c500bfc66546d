//! `drumcal study STUDY.toml`: a grid of drum runs (guide 5.5; the file: `config::study`), each
//! simulated and analysed into its own folder, runs already complete skipped; then study-level
//! tables and plots (`study::run_study`).

use std::path::PathBuf;

use clap::Args;

use super::simulate::Shown;
use super::{CliError, values};
use drumcal::config::executor::ExecutorKind;
use drumcal::study::{StudyEvent, StudyOptions, run_study_with};

pub use drumcal::config::study::StudyFile;

/// Arguments of `study`.
#[derive(Debug, Args)]
pub struct StudyArgs {
    /// The study file (TOML).
    pub file: PathBuf,
    /// Results folder; the study writes OUT/NAME/.
    #[arg(long, default_value = "results")]
    pub out: PathBuf,
    /// Only these materials (repeatable).
    #[arg(long)]
    pub moisture: Vec<String>,
    /// Only these fill levels (repeatable).
    #[arg(long, allow_hyphen_values = true,
          value_parser = values::inside(0.0, 1.0, "give a fill level of the study as a fraction in (0, 1), e.g. 0.1"))]
    pub fill: Vec<f64>,
    /// Only these speeds (repeatable).
    #[arg(long, allow_hyphen_values = true,
          value_parser = values::non_negative("give a speed of the study in rpm, >= 0"))]
    pub rpm: Vec<f64>,
    /// Only these geometries (repeatable).
    #[arg(long)]
    pub geometry: Vec<String>,
    /// Settled-bed cache folder.
    #[arg(long, default_value = "results/cache")]
    pub cache: PathBuf,
    /// Where the runs are simulated.
    #[command(flatten)]
    pub exec: super::ExecutorArgs,
}

/// Runs the command.
pub fn run_command(args: StudyArgs) -> Result<(), CliError> {
    super::cache_folder(&args.cache)?;
    let file = StudyFile::load(&args.file).map_err(|e| CliError::BadInput(e.into()))?;
    let name = file.name.clone().unwrap_or_else(|| {
        args.file
            .file_stem()
            .map_or("study".into(), |s| s.to_string_lossy().into_owned())
    });
    let slurm_dir = drumcal::exec::absolute(&args.out.join(&name).join("slurm"));
    let kind = args.exec.executor.unwrap_or(file.executor.kind);
    if args.exec.dry_run {
        if kind != ExecutorKind::Slurm {
            return Err(CliError::BadInput(anyhow::anyhow!(
                "--dry-run prints the Slurm batch script, and {} runs locally: give --executor \
                 slurm (or [executor] kind = \"slurm\")",
                args.file.display()
            )));
        }
        let count = |all: usize, only: usize| if only == 0 { all } else { only.min(all) };
        let n = count(file.moisture.len(), args.moisture.len())
            * count(file.fill.len(), args.fill.len())
            * count(file.rpm.len(), args.rpm.len())
            * count(file.geometry.len(), args.geometry.len());
        return super::dry_run(
            &file.executor,
            &slurm_dir,
            &format!("drumcal-{name}"),
            n,
            &format!("study {name}: the selected runs, at most; those complete are skipped"),
        );
    }
    // On Slurm, the runs to simulate are array tasks (not when --out is a file: the study
    // says so itself).
    let remote = match kind {
        ExecutorKind::Slurm if !args.out.exists() || args.out.is_dir() => {
            let slurm = super::slurm_executor(
                &file.executor,
                &slurm_dir,
                &format!("drumcal-{name}"),
                args.exec.detach,
                &args.file,
            )?;
            Some(drumcal::exec::SlurmRuns {
                slurm,
                study: drumcal::exec::absolute(&args.file),
                file: file.clone(),
                cache: drumcal::exec::absolute(&args.cache),
            })
        }
        _ => None,
    };
    let opts = StudyOptions {
        out: args.out,
        cache: args.cache,
        moisture: args.moisture,
        fill: args.fill,
        rpm: args.rpm,
        geometry: args.geometry,
    };
    // Each run's progress on a fresh display (a spinner, then its bar).
    let mut shown: Option<Shown> = None;
    let remote = remote
        .as_ref()
        .map(|r| r as &dyn drumcal::study::RemoteRuns);
    run_study_with(&args.file, &file, &opts, remote, &mut |e| match e {
        StudyEvent::Line(line) => {
            shown = None;
            eprintln!("{line}");
        }
        StudyEvent::Simulation(e) => shown
            .get_or_insert_with(|| Shown::new(super::simulate::PROGRESS_INTERVAL_S))
            .event(e),
        StudyEvent::Analyzed { summary, files } => super::analyze::print_summary(summary, files),
    })
    .map_err(|e| {
        if e.is_bad_input() {
            CliError::BadInput(e.into())
        } else {
            CliError::Failed(e.to_string())
        }
    })
}
