//! `drumcal task JOBFILE [INDEX]` (hidden): one task of a Slurm job array, as the batch script
//! the driver submitted runs it (INDEX defaults to `$SLURM_ARRAY_TASK_ID`).

use std::path::PathBuf;

use clap::Args;

use super::CliError;
use drumcal::exec::task::{EXIT_DISK_FULL, EXIT_WRITE, TaskError, run_task};

/// Arguments of `task`.
#[derive(Debug, Args)]
pub struct TaskArgs {
    /// The job file the driver wrote (OUT/NAME/slurm/job-N.json).
    pub job_file: PathBuf,
    /// Which of its tasks (default: $SLURM_ARRAY_TASK_ID).
    pub index: Option<usize>,
}

/// Runs the command.
pub fn run_command(args: TaskArgs) -> Result<(), CliError> {
    let index = match args.index {
        Some(i) => i,
        None => std::env::var("SLURM_ARRAY_TASK_ID")
            .ok()
            .and_then(|v| v.parse().ok())
            .ok_or_else(|| {
                CliError::BadInput(anyhow::anyhow!(
                    "task {}: give the task INDEX (or run it as a task of a Slurm job array, \
                     which sets SLURM_ARRAY_TASK_ID)",
                    args.job_file.display()
                ))
            })?,
    };
    run_task(&args.job_file, index, &mut |l| println!("{l}")).map_err(|e| match e {
        TaskError::BadInput(m) => CliError::BadInput(anyhow::anyhow!(m)),
        TaskError::Failed(m) => CliError::Failed(m),
        TaskError::Write { message, disk_full } => CliError::Exit(
            if disk_full {
                EXIT_DISK_FULL
            } else {
                EXIT_WRITE
            },
            message,
        ),
    })
}
