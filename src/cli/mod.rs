//! Command-line interface: argument parsing and the commands, one file each. Commands only
//! parse, validate and call the library.

pub mod analyze;
pub mod bench;
pub mod calibrate;
pub mod liggghts;
pub mod measure;
pub mod simulate;
pub mod study;
pub mod task;
pub mod values;
pub mod verify;

use clap::{Parser, Subcommand};

/// Exit code for a check or measurement that failed.
pub const EXIT_FAILED: i32 = 1;
/// Exit code for bad input (file, field or value).
pub const EXIT_BAD_INPUT: i32 = 2;

/// An error of a command, with the exit code it maps to.
#[derive(Debug)]
pub enum CliError {
    /// A check or measurement failed (exit 1).
    Failed(String),
    /// Bad input: the message names the file, field and value (exit 2).
    BadInput(anyhow::Error),
    /// Anything else (exit 1).
    Other(anyhow::Error),
    /// A failure with its own exit code (a Slurm task's failed write, which its driver reads).
    Exit(i32, String),
}

impl CliError {
    /// The process exit code.
    pub fn exit_code(&self) -> i32 {
        match self {
            CliError::Failed(_) | CliError::Other(_) => EXIT_FAILED,
            CliError::BadInput(_) => EXIT_BAD_INPUT,
            CliError::Exit(code, _) => *code,
        }
    }
}

impl std::fmt::Display for CliError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            CliError::Failed(m) | CliError::Exit(_, m) => write!(f, "{m}"),
            CliError::BadInput(e) => write!(f, "bad input: {e:#}"),
            CliError::Other(e) => write!(f, "{e:#}"),
        }
    }
}

/// drumcal: fit DEM contact parameters from rotating-drum photos and run drum studies.
#[derive(Debug, Parser)]
#[command(name = "drumcal", version, about)]
pub struct Cli {
    /// Worker threads (default: all cores; at most 4 per core, more are capped with a warning).
    #[arg(long, global = true)]
    pub threads: Option<usize>,
    /// The command.
    #[command(subcommand)]
    pub command: Command,
}

/// The commands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run the engine's verification suite (Chung & Ooi 1-8, rolling resistance, incline,
    /// energy) and print reference vs simulated values.
    Verify(verify::VerifyArgs),
    /// Simulate a drum: fill (or load the cached settled bed), rotate, write outputs.
    Simulate(simulate::SimulateArgs),
    /// Measure particle-timesteps per second on the standard drums.
    Bench(bench::BenchArgs),
    /// Analyse a finished simulate run: trajectory, central-zone residence time, porosity.
    Analyze(analyze::AnalyzeArgs),
    /// Run a grid of drum studies and write study-level tables and plots.
    Study(study::StudyArgs),
    /// Fit sliding and rolling friction to measured angles (one calibration per file).
    Calibrate(calibrate::CalibrateArgs),
    /// Measure angles in drum photos (or rendered frames).
    Measure {
        /// Which measurement.
        #[command(subcommand)]
        what: measure::MeasureCommand,
    },
    /// Read another code's input into a drumcal material file.
    Import {
        /// From which code.
        #[command(subcommand)]
        what: liggghts::ImportCommand,
    },
    /// Write a drumcal material as another code's input lines.
    Export {
        /// For which code.
        #[command(subcommand)]
        what: liggghts::ExportCommand,
    },
    /// One task of a Slurm job array (run by the batch scripts of `--executor slurm`).
    #[command(hide = true)]
    Task(task::TaskArgs),
}

/// Refuses a file where the settled-bed cache folder should be (the beds could not be kept,
/// and nobody would say).
pub fn cache_folder(cache: &std::path::Path) -> Result<(), CliError> {
    if cache.exists() && !cache.is_dir() {
        return Err(CliError::BadInput(anyhow::anyhow!(
            "--cache {}: a file, not a folder; give the folder of the settled beds",
            cache.display()
        )));
    }
    Ok(())
}

/// The `--executor`, `--dry-run` and `--detach` flags of `calibrate` and `study`.
#[derive(Debug, Clone, clap::Args)]
pub struct ExecutorArgs {
    /// Where the simulations run: `local` (this process) or `slurm` (job arrays; the
    /// results folder, the cache and drumcal must be on a filesystem the nodes share).
    /// Default: the file's `[executor] kind`, else local.
    #[arg(long, value_parser = parse_kind)]
    pub executor: Option<drumcal::config::executor::ExecutorKind>,
    /// Print the batch script of the first job array that would be submitted; submit and
    /// simulate nothing.
    #[arg(long)]
    pub dry_run: bool,
    /// On Ctrl-C, leave the submitted Slurm jobs running (else they are cancelled); the
    /// same command again (with --resume for a calibration) re-attaches to them.
    #[arg(long)]
    pub detach: bool,
}

/// The Slurm executor of `spec` writing in `dir` (its arrays named `job_name`), checked
/// against the cluster (`sbatch --test-only`), with Ctrl-C handled; `what` names the file
/// of the settings in errors.
pub fn slurm_executor(
    spec: &drumcal::config::executor::ExecutorSpec,
    dir: &std::path::Path,
    job_name: &str,
    detach: bool,
    what: &std::path::Path,
) -> Result<std::sync::Arc<drumcal::exec::slurm::Slurm>, CliError> {
    if let Some(w) = &spec.workdir {
        if !w.is_dir() {
            return Err(CliError::BadInput(anyhow::anyhow!(
                "{}: [executor] workdir = {:?}: not a folder here; give a folder of the \
                 filesystem the nodes share",
                what.display(),
                w.display().to_string()
            )));
        }
    }
    let binary = std::env::current_exe().map_err(|e| CliError::Other(e.into()))?;
    let slurm = drumcal::exec::slurm::Slurm::new(spec.clone(), dir, job_name, binary, detach)
        .map_err(|e| CliError::BadInput(e.into()))?;
    slurm
        .check()
        .map_err(|e| CliError::BadInput(anyhow::anyhow!("{}: {e}", what.display())))?;
    Ok(std::sync::Arc::new(slurm))
}

/// `--dry-run`: prints the batch script of an array of `n` tasks (`what` says of what) that
/// the Slurm executor of `spec` would submit from `dir`.
pub fn dry_run(
    spec: &drumcal::config::executor::ExecutorSpec,
    dir: &std::path::Path,
    job_name: &str,
    n: usize,
    what: &str,
) -> Result<(), CliError> {
    let binary = std::env::current_exe().map_err(|e| CliError::Other(e.into()))?;
    let dir = drumcal::exec::absolute(dir);
    let slurm = drumcal::exec::slurm::Slurm::unopened(spec.clone(), &dir, job_name, binary, false);
    eprintln!(
        "dry run: the first job array ({what}: {n} tasks) would be submitted with this script \
         (sbatch --parsable {}); nothing submitted, nothing simulated",
        dir.join("job-1.sh").display()
    );
    print!("{}", slurm.script(&dir.join("job-1.json"), n));
    Ok(())
}

fn parse_kind(s: &str) -> Result<drumcal::config::executor::ExecutorKind, String> {
    s.parse()
}

/// Parses nothing; runs the parsed command.
pub fn run(cli: Cli) -> Result<(), CliError> {
    if cli.threads == Some(0) {
        return Err(CliError::BadInput(anyhow::anyhow!(
            "--threads 0: give at least 1 thread"
        )));
    }
    // Every thread is created up front and has its own stack: a typo like 100000 would
    // exhaust memory long before it did any work.
    let threads = cli.threads.map(|n| {
        let (n, warning) = values::capped_threads(n, values::cores(), "--threads");
        if let Some(w) = warning {
            eprintln!("{w}");
        }
        n
    });
    // The whole command runs inside the pool, so the stepping loop is itself a worker thread:
    // each parallel stage then starts without handing work over to another thread.
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads.unwrap_or(0))
        .build()
        .map_err(|e| CliError::Other(e.into()))?;
    pool.install(|| match cli.command {
        Command::Verify(a) => verify::run(a),
        Command::Simulate(a) => simulate::run_command(a),
        Command::Bench(a) => bench::run_command(a),
        Command::Measure { what } => measure::run(what),
        Command::Calibrate(a) => calibrate::run_command(a, threads),
        Command::Analyze(a) => analyze::run_command(a),
        Command::Study(a) => study::run_command(a),
        Command::Import { what } => liggghts::run_import(what),
        Command::Export { what } => liggghts::run_export(what),
        Command::Task(a) => task::run_command(a),
    })
}
