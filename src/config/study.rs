//! Study files (`drumcal study FILE`): a grid of drum runs, the guide's parameter study (5.5:
//! 2 moistures x 3 fill levels x 4 speeds x 4 drums = 96 runs by default).
//!
//! ```toml
//! name = "study"                                  # results go to OUT/NAME
//! moisture = ["dry", "wet"]                       # material names or files
//! fill = [0.10, 0.15, 0.20]
//! rpm = [3.0, 5.0, 10.0, 15.0]
//! geometry = ["0L+0I", "10L+0I", "10L+1I", "10L+4I"]
//! revolutions = 7.0                               # 7 for the trajectories; >= 2 for porosity
//! seed = 1
//! ```

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::{ConfigError, read_toml};

fn default_moisture() -> Vec<String> {
    vec!["dry".into(), "wet".into()]
}
fn default_fill() -> Vec<f64> {
    vec![0.10, 0.15, 0.20]
}
fn default_rpm() -> Vec<f64> {
    vec![3.0, 5.0, 10.0, 15.0]
}
fn default_geometry() -> Vec<String> {
    ["0L+0I", "10L+0I", "10L+1I", "10L+4I"]
        .map(String::from)
        .to_vec()
}
fn default_revolutions() -> f64 {
    7.0
}
fn default_seed() -> u64 {
    1
}

/// The study file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StudyFile {
    /// Results folder name (default: the file stem).
    #[serde(default)]
    pub name: Option<String>,
    /// Materials (one per moisture level).
    #[serde(default = "default_moisture")]
    pub moisture: Vec<String>,
    /// Fill levels (fractions).
    #[serde(default = "default_fill")]
    pub fill: Vec<f64>,
    /// Drum speeds, rpm.
    #[serde(default = "default_rpm")]
    pub rpm: Vec<f64>,
    /// Drum configurations.
    #[serde(default = "default_geometry")]
    pub geometry: Vec<String>,
    /// Revolutions per run.
    #[serde(default = "default_revolutions")]
    pub revolutions: f64,
    /// Filling seed.
    #[serde(default = "default_seed")]
    pub seed: u64,
    /// Where the runs are simulated (`local` or `slurm`).
    #[serde(default)]
    pub executor: super::executor::ExecutorSpec,
}

impl StudyFile {
    /// Reads and checks a study file (the runs themselves are checked by the study).
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let file: StudyFile = read_toml(path)?;
        file.validate(&path.display().to_string())?;
        Ok(file)
    }

    /// Checks the values that are the file's alone; `file` names it in errors.
    pub fn validate(&self, file: &str) -> Result<(), ConfigError> {
        self.executor.validate(file)?;
        if !(self.revolutions >= 2.0 && self.revolutions.is_finite()) {
            return Err(ConfigError::new(
                file,
                format!(
                    "revolutions = {}: the porosity average needs the whole 2nd revolution; \
                     give at least 2 (7 for the trajectories)",
                    self.revolutions
                ),
            ));
        }
        Ok(())
    }
}
