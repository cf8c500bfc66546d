//! `[executor]` of calibration and study files: where the independent simulations run, in
//! this process (`local`, the default) or as Slurm job arrays (`slurm`).
//!
//! ```toml
//! [executor]
//! kind = "slurm"
//! partition = "compute"
//! account = "proj42"
//! time = "04:00:00"
//! cpus_per_task = 4
//! mem = "4G"
//! throttle = 32
//! max_array = 1000
//! sbatch_lines = ["--qos=normal"]
//! prelude = ["module load rust"]
//! workdir = "/scratch/me/drumcal"
//! retries = 2
//! poll_s = 10.0
//! ```

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use super::ConfigError;

/// Which executor runs the simulations.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ExecutorKind {
    /// In this process, on its thread pool.
    #[default]
    Local,
    /// As Slurm job arrays (`sbatch`, `squeue`, `scontrol`, `scancel`).
    Slurm,
}

impl std::str::FromStr for ExecutorKind {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "local" => Ok(ExecutorKind::Local),
            "slurm" => Ok(ExecutorKind::Slurm),
            _ => Err(format!("{s:?}: give local or slurm")),
        }
    }
}

fn default_cpus() -> u32 {
    1
}
fn default_max_array() -> usize {
    1000
}
fn default_retries() -> u32 {
    2
}
fn default_poll() -> f64 {
    5.0
}

/// `[executor]`: the executor and its Slurm settings (ignored by `local`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExecutorSpec {
    /// `local` or `slurm`.
    #[serde(default)]
    pub kind: ExecutorKind,
    /// `--partition`.
    #[serde(default)]
    pub partition: Option<String>,
    /// `--account`.
    #[serde(default)]
    pub account: Option<String>,
    /// `--time` of each task (Slurm's formats, e.g. `04:00:00`, `1-00:00:00`, `90`).
    #[serde(default)]
    pub time: Option<String>,
    /// `--cpus-per-task` (also the threads of each task's simulation).
    #[serde(default = "default_cpus")]
    pub cpus_per_task: u32,
    /// `--mem` of each task (e.g. `4G`).
    #[serde(default)]
    pub mem: Option<String>,
    /// Tasks of one array running at once (`--array=0-N%throttle`).
    #[serde(default)]
    pub throttle: Option<u32>,
    /// Largest array submitted; a bigger batch is split.
    #[serde(default = "default_max_array")]
    pub max_array: usize,
    /// Extra `#SBATCH` lines, without the `#SBATCH ` (e.g. `--qos=normal`).
    #[serde(default)]
    pub sbatch_lines: Vec<String>,
    /// Shell lines run by each task before drumcal (e.g. `module load ...`).
    #[serde(default)]
    pub prelude: Vec<String>,
    /// Working directory of the tasks (`--chdir`), on the shared filesystem.
    #[serde(default)]
    pub workdir: Option<PathBuf>,
    /// Submissions again of a task that ended without its result.
    #[serde(default = "default_retries")]
    pub retries: u32,
    /// Seconds between two looks at the queue.
    #[serde(default = "default_poll")]
    pub poll_s: f64,
}

impl Default for ExecutorSpec {
    fn default() -> Self {
        ExecutorSpec {
            kind: ExecutorKind::Local,
            partition: None,
            account: None,
            time: None,
            cpus_per_task: default_cpus(),
            mem: None,
            throttle: None,
            max_array: default_max_array(),
            sbatch_lines: Vec::new(),
            prelude: Vec::new(),
            workdir: None,
            retries: default_retries(),
            poll_s: default_poll(),
        }
    }
}

/// A value that goes on an `#SBATCH` line as given: no line break, not empty.
fn one_line(v: &str) -> bool {
    !v.trim().is_empty() && !v.contains(['\n', '\r'])
}

impl ExecutorSpec {
    /// Checks the values; `file` names the file in errors.
    pub fn validate(&self, file: &str) -> Result<(), ConfigError> {
        let err = |key: &str, why: String| ConfigError::new(file, format!("[executor] {key}{why}"));
        for (key, v) in [
            ("partition", &self.partition),
            ("account", &self.account),
            ("time", &self.time),
            ("mem", &self.mem),
        ] {
            if let Some(v) = v {
                if !one_line(v) || v.contains(char::is_whitespace) {
                    return Err(err(
                        key,
                        format!(" = {v:?}: give one word for sbatch --{key}"),
                    ));
                }
            }
        }
        if let Some(t) = &self.time {
            let ok = t
                .split(['-', ':'])
                .all(|p| !p.is_empty() && p.chars().all(|c| c.is_ascii_digit()));
            if !ok {
                return Err(err(
                    "time",
                    format!(
                        " = {t:?}: give a Slurm time limit: minutes (\"90\"), \"HH:MM:SS\" or \
                         \"D-HH:MM:SS\""
                    ),
                ));
            }
        }
        if self.cpus_per_task == 0 {
            return Err(err("cpus_per_task", " = 0: give at least 1".into()));
        }
        if self.max_array == 0 {
            return Err(err(
                "max_array",
                " = 0: give at least 1 task per array".into(),
            ));
        }
        if self.throttle == Some(0) {
            return Err(err(
                "throttle",
                " = 0: give at least 1 task running at once (or leave it out)".into(),
            ));
        }
        if !(self.poll_s.is_finite() && self.poll_s > 0.0) {
            return Err(err(
                "poll_s",
                format!(" = {}: give a positive number of seconds", self.poll_s),
            ));
        }
        for (key, lines) in [
            ("sbatch_lines", &self.sbatch_lines),
            ("prelude", &self.prelude),
        ] {
            if let Some(l) = lines.iter().find(|l| !one_line(l)) {
                return Err(err(
                    key,
                    format!(": {l:?}: give one non-empty line per entry"),
                ));
            }
        }
        if let Some(w) = &self.workdir {
            if w.as_os_str().is_empty() {
                return Err(err(
                    "workdir",
                    " = \"\": give a folder on the shared filesystem".into(),
                ));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Deserialize)]
    struct F {
        executor: ExecutorSpec,
    }

    fn parse(text: &str) -> Result<ExecutorSpec, String> {
        let f: F = crate::config::parse_toml(&format!("[executor]\n{text}"), "f.toml")
            .map_err(|e| e.to_string())?;
        f.executor.validate("f.toml").map_err(|e| e.to_string())?;
        Ok(f.executor)
    }

    #[test]
    fn the_documented_example_parses_and_bad_values_name_their_key() {
        let doc = include_str!("executor.rs");
        let start = doc.find("//! [executor]\n").unwrap();
        let block: String = doc[start..]
            .lines()
            .take_while(|l| !l.starts_with("//! ```"))
            .map(|l| format!("{}\n", l.trim_start_matches("//!").trim_start()))
            .collect();
        let f: F = crate::config::parse_toml(&block, "doc").unwrap();
        f.executor.validate("doc").unwrap();
        assert_eq!(f.executor.kind, ExecutorKind::Slurm);
        assert_eq!(f.executor.throttle, Some(32));
        assert_eq!(parse("").unwrap(), ExecutorSpec::default());
        for (text, key) in [
            ("kind = \"pbs\"", "kind"),
            ("zzz = 1", "zzz"),
            ("time = \"4h\"", "time"),
            ("cpus_per_task = 0", "cpus_per_task"),
            ("max_array = 0", "max_array"),
            ("throttle = 0", "throttle"),
            ("poll_s = 0.0", "poll_s"),
            ("partition = \"a b\"", "partition"),
            ("prelude = [\"a\\nb\"]", "prelude"),
        ] {
            let e = parse(text).unwrap_err();
            assert!(e.contains(key), "{text}: {e}");
        }
    }
}
