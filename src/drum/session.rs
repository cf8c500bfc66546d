//! A drum run's life in its output folder: its identity (the inputs' hash), whether the folder
//! holds a finished run, resuming from its checkpoint, and clearing what an earlier run left.

use std::path::{Path, PathBuf};

use super::fill;
use super::run::RunCheckpoint;
use crate::output::safe::Unseal;

/// Files a run writes into its folder (besides numbered snapshots and frames).
pub const RUN_FILES: [&str; 6] = [
    "checkpoint.json",
    "checkpoint.json.tmp",
    "summary.json",
    "timeseries.csv",
    "samples.json",
    "samples.bin",
];

/// Errors of resuming a run.
#[derive(Debug, thiserror::Error)]
pub enum SessionError {
    /// The checkpoint cannot be read (truncated, or not a checkpoint).
    #[error("{}: not a readable checkpoint ({cause}); remove it to start afresh", path.display())]
    Unreadable {
        /// The checkpoint.
        path: PathBuf,
        /// serde's message.
        cause: String,
    },
    /// The checkpoint's content does not match its checksum: edited by hand or corrupted (or
    /// written before checkpoints were sealed).
    #[error(
        "{} does not match its checksum (edited or corrupted)",
        path.display()
    )]
    Tampered {
        /// The checkpoint.
        path: PathBuf,
    },
    /// The checkpoint is another run's.
    #[error(
        "{} belongs to a run with other inputs; use another --out or start afresh without \
         --resume",
        path.display()
    )]
    OtherRun {
        /// The checkpoint.
        path: PathBuf,
    },
}

/// The run's identity: the settled bed (`bed_key`) and everything else that changes the
/// trajectory or the outputs (`outputs` is the output settings' `Debug` form).
pub fn run_key(
    bed_key: &str,
    rpm: f64,
    duration: f64,
    dt: f64,
    outputs: &dyn std::fmt::Debug,
) -> String {
    format!(
        "{:016x}",
        fill::stable_hash(
            format!(
                "{bed_key}|{}|{}|{}|{outputs:?}",
                rpm.to_bits(),
                duration.to_bits(),
                dt.to_bits(),
            )
            .as_bytes()
        )
    )
}

/// `out/summary.json`, if readable and sealed: one edited by hand (or corrupted, or written
/// before summaries were sealed) does not count, so it cannot make a run pass for finished.
fn summary_of(out: &Path) -> Option<serde_json::Value> {
    std::fs::read(out.join("summary.json"))
        .ok()
        .and_then(|b| crate::output::safe::unseal(&b).ok())
}

/// Whether `out/summary.json` is that of a finished run of the inputs `key`.
pub fn completed(out: &Path, key: &str) -> bool {
    summary_of(out)
        .is_some_and(|v| v["run_key"] == key && v["error"].is_null() && v["complete"] == true)
}

/// Whether the run in `out` reached its end without error (its sealed `summary.json` says so).
pub fn finished(out: &Path) -> bool {
    summary_of(out).is_some_and(|v| v["error"].is_null() && v["complete"] == true)
}

/// The checkpoint of the run `key` in `out`, if there is one (`None`: start afresh).
pub fn checkpoint(out: &Path, key: &str) -> Result<Option<RunCheckpoint>, SessionError> {
    let path = out.join("checkpoint.json");
    let Ok(bytes) = std::fs::read(&path) else {
        return Ok(None);
    };
    let cp: RunCheckpoint = crate::output::safe::unseal(&bytes).map_err(|e| match e {
        Unseal::Tampered => SessionError::Tampered { path: path.clone() },
        Unseal::Unreadable(cause) => SessionError::Unreadable {
            path: path.clone(),
            cause,
        },
    })?;
    if cp.key != key {
        return Err(SessionError::OtherRun { path });
    }
    Ok(Some(cp))
}

/// Removes `out/analysis.json` and the files `analysis_files` of `out/analysis/`: they describe
/// another run, or a shorter part of this one.
pub fn clear_analysis(out: &Path, analysis_files: &[&str]) -> std::io::Result<()> {
    remove_if_there(&out.join("analysis.json"))?;
    for f in analysis_files {
        remove_if_there(&out.join("analysis").join(f))?;
    }
    // The folder too, when nothing else is in it (an error only says it is not empty).
    let _ = std::fs::remove_dir(out.join("analysis"));
    Ok(())
}

fn remove_if_there(p: &Path) -> std::io::Result<()> {
    match std::fs::remove_file(p) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(e),
        _ => Ok(()),
    }
}

/// Removes the files a run writes into `out` (only those: the folder may hold others), its
/// analysis included.
pub fn clear_run_outputs(out: &Path, analysis_files: &[&str]) -> std::io::Result<()> {
    for f in RUN_FILES {
        remove_if_there(&out.join(f))?;
    }
    clear_analysis(out, analysis_files)?;
    // Numbered snapshots and frames, and their collections.
    let ours = |name: &str| {
        let numbered = |prefix: &str, ext: &[&str]| {
            name.strip_prefix(prefix).is_some_and(|rest| {
                rest.split_once('.').is_some_and(|(n, e)| {
                    !n.is_empty() && n.bytes().all(|b| b.is_ascii_digit()) && ext.contains(&e)
                })
            })
        };
        numbered("particles_", &["vtp"])
            || numbered("walls_", &["vtp"])
            || numbered("frame_", &["png", "json"])
            || name == "particles.pvd"
            || name == "walls.pvd"
    };
    for sub in ["vtk", "frames"] {
        let Ok(entries) = std::fs::read_dir(out.join(sub)) else {
            continue;
        };
        for e in entries.flatten() {
            if e.file_name().to_str().is_some_and(ours) {
                remove_if_there(&e.path())?;
            }
        }
    }
    Ok(())
}
