//! `drumcal analyze RUN_DIR [--json]`: trajectories, central-zone residence time and bulk
//! porosity of a finished `simulate` run (guide 5).

use std::path::PathBuf;

use clap::Args;

use super::{CliError, values};
use drumcal::analysis::ZoneRule;
use drumcal::analysis::run::{AnalysisSummary, AnalyzeOptions, analyze_run};

/// Arguments of `analyze`.
#[derive(Debug, Args)]
pub struct AnalyzeArgs {
    /// The folder of a `simulate` run (with samples.json and samples.bin).
    pub run: PathBuf,
    /// Print exactly one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
    /// Seed that picks the trajectory particle.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Time-averaged solid fraction above which a cell belongs to the dynamic bed.
    #[arg(long, default_value_t = 0.25, allow_hyphen_values = true,
          value_parser = values::inside(0.0, 1.0, "give a solid fraction in (0, 1), e.g. 0.25"))]
    pub threshold: f64,
}

/// Runs the command.
pub fn run_command(args: AnalyzeArgs) -> Result<(), CliError> {
    if !(args.threshold > 0.0 && args.threshold < 1.0) {
        return Err(CliError::BadInput(anyhow::anyhow!(
            "--threshold {}: give a solid fraction in (0, 1), e.g. 0.25",
            args.threshold
        )));
    }
    // (A folder without samples gets read_samples' own message.)
    if args.run.join("samples.json").exists() && !drumcal::drum::session::finished(&args.run) {
        return Err(CliError::BadInput(anyhow::anyhow!(
            "{}: not a finished run (its summary.json is missing, says it failed or is \
             incomplete, or does not match its checksum); finish it first (`drumcal simulate ... --out {} --resume`)",
            args.run.display(),
            args.run.display()
        )));
    }
    let opts = AnalyzeOptions {
        seed: args.seed,
        zones: ZoneRule {
            threshold: args.threshold,
            ..ZoneRule::default()
        },
    };
    let (summary, files) =
        analyze_run(&args.run, &opts).map_err(|e| CliError::BadInput(e.into()))?;
    if args.json {
        println!("{}", serde_json::to_string(&summary).expect("serialisable"));
    } else {
        print_summary(&summary, &files);
    }
    Ok(())
}

/// The analysis in a line, and the files written, on stderr.
pub fn print_summary(summary: &AnalysisSummary, files: &[PathBuf]) {
    eprintln!(
        "tau_N {:.3}, sigma {:.3}, sigma/tau_N {:.3}, time-averaged porosity (2nd revolution) \
         {:.3}",
        summary.tau_n, summary.sigma, summary.sigma_over_tau_n, summary.porosity_mean
    );
    for f in files {
        eprintln!("  wrote {}", f.display());
    }
}
