//! The observers of a calibration's evaluations: the JSONL log (`evaluations.jsonl`) and the
//! progress (a bar on a terminal, a line per evaluation otherwise).

use std::io::Write;
use std::path::Path;
use std::sync::Mutex;

use indicatif::ProgressBar;

use super::objective::Evaluation;
use super::search::{Observer, best, budget_used};

/// Prints a line above the progress bar, or on stderr when the bar is hidden (not a terminal).
pub fn say(pb: &ProgressBar, msg: String) {
    if pb.is_hidden() {
        eprintln!("{msg}");
    } else {
        pb.println(msg);
    }
}

/// Appends every evaluation to a file as a JSON line.
pub struct JsonLines {
    file: Mutex<std::fs::File>,
}

impl JsonLines {
    /// Creates (truncates) `path`.
    pub fn create(path: &Path) -> std::io::Result<Self> {
        Ok(JsonLines {
            file: Mutex::new(std::fs::File::create(path)?),
        })
    }
}

impl Observer for JsonLines {
    fn evaluated(&self, e: &Evaluation, _log: &[Evaluation]) {
        let mut f = self.file.lock().expect("log file lock");
        let _ = writeln!(f, "{}", serde_json::to_string(e).expect("serialisable"));
    }
}

/// The search's progress bar (position: the budget used; message: the best MAE), or, when it
/// is hidden, a line per evaluation on stderr; failed points are reported either way.
pub struct Progress {
    /// The bar.
    pub bar: ProgressBar,
    /// The calibration's name.
    pub name: String,
    /// The evaluation budget.
    pub budget: usize,
}

impl Observer for Progress {
    fn evaluated(&self, e: &Evaluation, log: &[Evaluation]) {
        for err in &e.errors {
            say(
                &self.bar,
                format!("evaluation {} penalized: {err}", e.index),
            );
        }
        let used = budget_used(log);
        let best = best(log);
        if e.phase.in_search() {
            self.bar.set_position(used as u64);
            if let Some(b) = best {
                self.bar.set_message(format!(
                    "best MAE {:.2} deg",
                    b.mae_deg.unwrap_or(b.score_deg)
                ));
            }
        }
        if self.bar.is_hidden() {
            // No bar (stderr is not a terminal: a log file, a batch job): a line each.
            let best = best.map_or(f64::NAN, |b| b.score_deg);
            eprintln!(
                "{}: evaluation {} ({:?}{}): score {:.2} deg, best {best:.2} deg, {:.0} s{}",
                self.name,
                e.index,
                e.phase,
                if e.phase.in_search() {
                    format!(", {used}/{} of the budget", self.budget)
                } else {
                    String::new()
                },
                e.score_deg,
                e.wall_s,
                if e.reused { ", stored" } else { "" }
            );
        }
    }

    fn note(&self, message: &str) {
        say(&self.bar, message.to_string());
    }
}
