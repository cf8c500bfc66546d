//! Executors of the independent simulations of a calibration or a study: in this process
//! (`local`, the default: the thread pool) or on a Slurm cluster ([`slurm`]). The seam is the
//! store: the Slurm executor has each missing point evaluation (or study run) made by a task
//! of a job array, which writes it atomically into the evaluation store (or the run's folder);
//! the driver's own pass then finds everything done and reads it, so the answers are the
//! local executor's by construction.
//!
//! - [`task`]: what one array task runs (`drumcal task JOBFILE INDEX`), and the job file.
//! - [`slurm`]: `sbatch`, `squeue`/`scontrol`, `scancel`; the job bookkeeping
//!   (`slurm/jobs.json`), resubmission of lost tasks, re-attaching after a restart.
//! - [`interrupt`]: Ctrl-C of a driver waiting on its jobs.

pub mod interrupt;
pub mod slurm;
pub mod task;

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use crate::calibrate::store::{Filled, Remote, RemotePoint, Store};
use crate::output::safe::WriteError;
use crate::study::{RemoteRuns, Run, complete};
use task::TaskSpec;

/// One task for an executor: what it makes and the key of its result.
#[derive(Clone, Debug, PartialEq)]
pub struct Task {
    /// The store key of a point evaluation, or a study run's name.
    pub key: String,
    /// What the task runs.
    pub spec: TaskSpec,
}

/// The point evaluations of one calibration made on Slurm.
pub struct SlurmPoints {
    /// The executor.
    pub slurm: Arc<slurm::Slurm>,
    /// The calibration file (absolute).
    pub calibration: PathBuf,
    /// The calibration's name (checked by the task).
    pub name: String,
    /// The settled-bed cache (absolute, shared).
    pub cache: PathBuf,
    /// The evaluation store (absolute, shared).
    pub store: PathBuf,
}

impl Remote for SlurmPoints {
    fn fill(&self, todo: Vec<RemotePoint>) -> Filled {
        let tasks: Vec<Task> = todo
            .into_iter()
            .map(|p| Task {
                key: p.key.clone(),
                spec: TaskSpec::Point {
                    calibration: self.calibration.clone(),
                    name: self.name.clone(),
                    cache: self.cache.clone(),
                    store: self.store.clone(),
                    point: p.point,
                    unit: p.unit,
                    bed_seed: p.bed_seed,
                    key: p.key,
                },
            })
            .collect();
        let store = match Store::attach(&self.store) {
            Ok(s) => s,
            Err(e) => {
                let why = format!("slurm: {e}");
                return Filled {
                    failures: tasks.into_iter().map(|t| (t.key, why.clone())).collect(),
                    write_failed: None,
                };
            }
        };
        let ran = self
            .slurm
            .run(tasks, &|t: &Task| store.get(&t.key).is_some());
        Filled {
            failures: ran.failures,
            write_failed: ran.write_failed.map(|w| WriteError {
                path: self.store.join(format!("{}.json", w.key)),
                bytes: 0,
                source: std::io::Error::new(
                    if w.disk_full {
                        std::io::ErrorKind::StorageFull
                    } else {
                        std::io::ErrorKind::Other
                    },
                    w.why,
                ),
            }),
        }
    }
}

/// The runs of one study made on Slurm.
pub struct SlurmRuns {
    /// The executor.
    pub slurm: Arc<slurm::Slurm>,
    /// The study file (absolute).
    pub study: PathBuf,
    /// The study file as read (to tell a complete run).
    pub file: crate::config::study::StudyFile,
    /// The settled-bed cache (absolute, shared).
    pub cache: PathBuf,
}

impl RemoteRuns for SlurmRuns {
    fn run(&self, runs: Vec<(Run, PathBuf)>) -> HashMap<String, String> {
        let tasks = runs
            .into_iter()
            .map(|(r, dir)| Task {
                key: r.name.clone(),
                spec: TaskSpec::StudyRun {
                    study: self.study.clone(),
                    cache: self.cache.clone(),
                    dir: absolute(&dir),
                    run: task::absolute_material(r),
                },
            })
            .collect();
        self.slurm
            .run(tasks, &|t: &Task| match &t.spec {
                TaskSpec::StudyRun { dir, run, .. } => complete(dir, run, &self.file),
                TaskSpec::Point { .. } => false,
            })
            .failures
    }
}

/// `p` made absolute against the current folder (the tasks may run elsewhere).
pub fn absolute(p: &Path) -> PathBuf {
    std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf())
}
