//! `drumcal verify [--json] [--only NAME]`

use clap::Args;
use serde::Serialize;

use super::CliError;
use drumcal::verify::{self, Check};

/// Arguments of `verify`.
#[derive(Debug, Args)]
pub struct VerifyArgs {
    /// Print `{"checks":[...]}` on stdout instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Run only the groups whose name, or whose checks' names, contain this (e.g. `rolling`,
    /// `hertz`, `co3`); an unknown one lists them.
    #[arg(long)]
    pub only: Option<String>,
}

#[derive(Serialize)]
struct Report<'a> {
    checks: &'a [Check],
}

/// Runs the suite; exit 1 when any check fails.
pub fn run(args: VerifyArgs) -> Result<(), CliError> {
    let start = std::time::Instant::now();
    let checks = verify::run(args.only.as_deref());
    if checks.is_empty() {
        let names: Vec<String> = verify::SUITES
            .iter()
            .map(|s| format!("{} ({})", s.name, s.rows))
            .collect();
        return Err(CliError::BadInput(anyhow::anyhow!(
            "--only {:?} matches no check group or check name; groups (their checks' names) \
             are: {}",
            args.only.unwrap_or_default(),
            names.join(", ")
        )));
    }
    if args.json {
        let s = serde_json::to_string(&Report { checks: &checks })
            .map_err(|e| CliError::Other(e.into()))?;
        println!("{s}");
    } else {
        print!("{}", verify::table(&checks));
    }
    let failed: Vec<&Check> = checks.iter().filter(|c| !c.pass).collect();
    eprintln!(
        "{} checks, {} failed, {:.1} s",
        checks.len(),
        failed.len(),
        start.elapsed().as_secs_f64()
    );
    if failed.is_empty() {
        Ok(())
    } else {
        let names: Vec<String> = failed
            .iter()
            .map(|c| format!("{} ({})", c.name, c.quantity))
            .collect();
        Err(CliError::Failed(format!(
            "verification failed: {}",
            names.join("; ")
        )))
    }
}
