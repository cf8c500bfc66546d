//! The command line of the examples: `--name VALUE` options and `--flag` switches.

// Each example uses some of these.
#![allow(dead_code)]

use std::path::PathBuf;

/// The arguments after the program's name.
pub struct Args(Vec<String>);

impl Args {
    /// This process's arguments.
    pub fn from_env() -> Self {
        Args(std::env::args().skip(1).collect())
    }

    /// The value after `name`, if given.
    pub fn value(&self, name: &str) -> Option<String> {
        self.0
            .iter()
            .position(|a| a == name)
            .and_then(|i| self.0.get(i + 1).cloned())
    }

    /// Whether the switch `name` is given.
    pub fn flag(&self, name: &str) -> bool {
        self.0.iter().any(|a| a == name)
    }

    /// The path after `name`, else `default`.
    pub fn path_or(&self, name: &str, default: PathBuf) -> PathBuf {
        self.value(name).map_or(default, PathBuf::from)
    }
}
