//! `analyze` on a run folder: read the samples, compute porosity, zones and residence times,
//! draw the trajectory, write CSV, PNG and `analysis.json`.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::AnalysisError;
use super::plots::{plot_distribution, plot_eps_s};
use super::porosity::porosity_report;
use super::record::read_samples;
use super::trajectory::{TrajectoryOptions, plot_trajectory, write_trajectory_csv};
use super::zones::{ZoneRule, analyze_residence};

/// Errors of [`analyze_run`], each naming the run folder's file or the analysis step.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The run's samples cannot be read (the message names the file and the fix).
    #[error("{0}")]
    Samples(String),
    /// An analysis step failed.
    #[error(transparent)]
    Analysis(#[from] AnalysisError),
    /// Writing into the run folder failed.
    #[error("cannot write {}: {source}", path.display())]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The io error.
        source: std::io::Error,
    },
    /// Another run holds the run folder, or it cannot be locked.
    #[error(transparent)]
    Lock(#[from] crate::output::safe::LockError),
    /// Writing a CSV file failed.
    #[error("cannot write {}: {source}", path.display())]
    Csv {
        /// The file.
        path: PathBuf,
        /// The csv error.
        source: csv::Error,
    },
}

/// What `analyze --json` prints (and `analysis.json` holds).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AnalysisSummary {
    /// Mean fraction of time in the central zone.
    pub tau_n: f64,
    /// Population standard deviation of the per-particle fractions.
    pub sigma: f64,
    /// sigma / tau_n (0 when tau_n is 0).
    pub sigma_over_tau_n: f64,
    /// Time-averaged eps_s over the 2nd revolution.
    pub porosity_mean: f64,
    /// Temporal porosity distribution over 10 intervals of [0, 1].
    pub porosity_distribution: Vec<f64>,
}

/// Options of the analysis.
#[derive(Clone, Debug)]
pub struct AnalyzeOptions {
    /// Seed that picks the trajectory particle.
    pub seed: u64,
    /// Zone rule of the dynamic bed.
    pub zones: ZoneRule,
}

impl Default for AnalyzeOptions {
    fn default() -> Self {
        AnalyzeOptions {
            seed: 1,
            zones: ZoneRule::default(),
        }
    }
}

/// The files [`analyze_run`] writes into `dir/analysis/` (a fresh `simulate` removes them).
pub const ANALYSIS_FILES: [&str; 8] = [
    "porosity_eps_s.csv",
    "porosity_distribution.csv",
    "porosity_eps_s.png",
    "porosity_distribution.png",
    "zones.png",
    "residence.csv",
    "trajectory.png",
    "trajectory.csv",
];

/// Analyses the run in `dir`; writes into `dir/analysis/` and `dir/analysis.json`. Residence
/// times are evaluated after the first revolution (the bed's start-up) when the run has at
/// least two, else over the whole run.
pub fn analyze_run(
    dir: &Path,
    opts: &AnalyzeOptions,
) -> Result<(AnalysisSummary, Vec<PathBuf>), RunError> {
    let (header, samples) = read_samples(dir).map_err(|e| RunError::Samples(format!("{e:#}")))?;
    // One writer of the run folder at a time (nested inside `simulate`'s own lock).
    let _lock =
        crate::output::safe::FolderLock::acquire(dir, &format!("analyze {}", dir.display()))?;
    let drum = &header.drum;
    let out = dir.join("analysis");
    std::fs::create_dir_all(&out).map_err(|source| RunError::Io {
        path: out.clone(),
        source,
    })?;
    crate::output::safe::sweep_temporaries(dir);
    crate::output::safe::sweep_temporaries(&out);
    let mut files = Vec::new();
    let porosity = porosity_report(&samples, drum)?;
    let p = out.join("porosity_eps_s.csv");
    porosity.write_eps_s_csv(&p)?;
    files.push(p);
    let p = out.join("porosity_distribution.csv");
    porosity.write_distribution_csv(&p)?;
    files.push(p);
    let p = out.join("porosity_eps_s.png");
    plot_eps_s(&porosity, &p)?;
    files.push(p);
    let p = out.join("porosity_distribution.png");
    plot_distribution(&porosity.distribution, &p)?;
    files.push(p);
    let t0 = samples.times[0];
    let start = (samples.revolutions(drum.period) >= 2.0).then_some(t0 + drum.period);
    let (zones, residence) = analyze_residence(&samples, drum, &opts.zones, start)?;
    let p = out.join("zones.png");
    zones.write_png(&p)?;
    files.push(p);
    let p = out.join("residence.csv");
    let csv_err = |source| RunError::Csv {
        path: p.clone(),
        source,
    };
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(["particle", "tau_n"]).map_err(csv_err)?;
    for (i, t) in residence.per_particle.iter().enumerate() {
        w.write_record([i.to_string(), t.to_string()])
            .map_err(csv_err)?;
    }
    let bytes = w
        .into_inner()
        .map_err(|e| csv_err(std::io::Error::other(e.to_string()).into()))?;
    super::porosity::write_whole(&p, &bytes)?;
    files.push(p);
    let p = out.join("trajectory.png");
    let t = plot_trajectory(
        &samples,
        drum,
        &TrajectoryOptions {
            seed: opts.seed,
            ..TrajectoryOptions::default()
        },
        &p,
    )?;
    if t.truncated {
        eprintln!(
            "trajectory: the run covers {:.2} revolutions, fewer than 7; all of it is drawn",
            t.revolutions_drawn
        );
    }
    files.push(p);
    let p = out.join("trajectory.csv");
    write_trajectory_csv(&samples, drum, &t, &p)?;
    files.push(p);
    let summary = AnalysisSummary {
        tau_n: residence.tau_n,
        sigma: residence.sigma,
        sigma_over_tau_n: residence.sigma_over_tau_n,
        porosity_mean: porosity.mean_rev2,
        porosity_distribution: porosity.distribution.to_vec(),
    };
    let p = dir.join("analysis.json");
    let json = serde_json::to_string(&summary).expect("serialisable") + "\n";
    crate::output::safe::write_atomic(&p, json.as_bytes()).map_err(|e| RunError::Io {
        path: p.clone(),
        source: e.into(),
    })?;
    files.push(p);
    Ok((summary, files))
}
