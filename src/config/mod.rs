//! Input files: materials and scenarios (TOML, serde). Every error names the file, the field
//! and the value, and says what would fix it.

pub mod calibration;
pub mod drum;
pub mod executor;
pub mod experiment;
pub mod liggghts;
pub mod material;
pub mod scenario;
pub mod study;

use std::path::Path;

use thiserror::Error;

/// A number for a name or a label: up to 4 decimals, trailing zeros dropped (`10`, `0.3`,
/// `1.04`), so that values that differ in the first decimals get different names.
pub fn short(v: f64) -> String {
    let s = format!("{v:.4}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    s.to_string()
}

/// A configuration error, with the file it came from.
#[derive(Debug, Error, Clone, PartialEq)]
#[error("{file}: {message}")]
pub struct ConfigError {
    /// The file (or `<builtin NAME>`, `<command line>`).
    pub file: String,
    /// What is wrong: field, value, and the fix.
    pub message: String,
}

impl ConfigError {
    /// An error in `file`.
    pub fn new(file: impl Into<String>, message: impl Into<String>) -> Self {
        ConfigError {
            file: file.into(),
            message: message.into(),
        }
    }
}

/// Reads and parses a TOML file into `T` (unknown keys are errors where `T` denies them).
pub fn read_toml<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, ConfigError> {
    let file = path.display().to_string();
    let text = std::fs::read_to_string(path)
        .map_err(|e| ConfigError::new(&file, format!("cannot read the file: {e}")))?;
    parse_toml(&text, &file)
}

/// Parses TOML text; `file` names its origin in errors.
pub fn parse_toml<T: serde::de::DeserializeOwned>(
    text: &str,
    file: &str,
) -> Result<T, ConfigError> {
    toml::from_str(text).map_err(|e| ConfigError::new(file, e.to_string().trim_end().to_string()))
}
