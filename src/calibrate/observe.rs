//! The observers of a calibration's evaluations: the JSONL log (`evaluations.jsonl`) and the
//! progress (a bar on a terminal, a line per evaluation otherwise).

use std::io::{Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use indicatif::ProgressBar;

use super::objective::Evaluation;
use super::search::{Observer, best, budget_used};
use super::store::Halt;
use crate::output::safe::{self, WriteError};

/// Prints a line above the progress bar, or on stderr when the bar is hidden (not a terminal).
pub fn say(pb: &ProgressBar, msg: String) {
    if pb.is_hidden() {
        eprintln!("{msg}");
    } else {
        pb.println(msg);
    }
}

/// The log of a run's evaluations, `evaluations.jsonl`: written live, each record one write
/// of a whole line, into a temporary next to it ([`safe::temporary_of`]) that replaces the
/// file when the run ends ([`JsonLines::finish`], also on an error). A kill leaves the
/// previous run's log whole (and a temporary the next run sweeps away); the next run logs
/// again every evaluation it takes from the store. A failed write stops the run ([`Halt`]).
pub struct JsonLines {
    path: PathBuf,
    tmp: PathBuf,
    /// The open temporary and the bytes of whole lines in it; `None` once finished.
    file: Mutex<Option<(std::fs::File, u64)>>,
    halt: Halt,
}

impl JsonLines {
    /// Starts the log of `path` (the file itself is replaced when the log finishes); a failed
    /// write is reported to `halt`.
    pub fn create(path: &Path, halt: Halt) -> std::io::Result<Self> {
        let tmp = safe::temporary_of(path);
        Ok(JsonLines {
            path: path.to_path_buf(),
            file: Mutex::new(Some((std::fs::File::create(&tmp)?, 0))),
            tmp,
            halt,
        })
    }

    /// The log file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Syncs the log and puts it in place of the file (once; later calls do nothing).
    pub fn finish(&self) -> Result<(), WriteError> {
        let mut slot = self.file.lock().unwrap_or_else(|p| p.into_inner());
        let Some((f, len)) = slot.take() else {
            return Ok(());
        };
        let r = f
            .sync_all()
            .and_then(|()| std::fs::rename(&self.tmp, &self.path));
        r.map_err(|source| {
            let _ = std::fs::remove_file(&self.tmp);
            WriteError {
                path: self.path.clone(),
                bytes: len as usize,
                source,
            }
        })
    }
}

impl Drop for JsonLines {
    fn drop(&mut self) {
        let _ = self.finish();
    }
}

impl Observer for &JsonLines {
    fn evaluated(&self, e: &Evaluation, _log: &[Evaluation]) {
        let mut slot = self.file.lock().unwrap_or_else(|p| p.into_inner());
        let Some((f, len)) = slot.as_mut() else {
            return;
        };
        let mut line = serde_json::to_string(e).expect("serialisable");
        line.push('\n');
        match f.write_all(line.as_bytes()) {
            Ok(()) => *len += line.len() as u64,
            Err(source) => {
                // Keep the log whole lines: cut what part of this one got written.
                let _ = f.set_len(*len);
                let _ = f.seek(SeekFrom::Start(*len));
                self.halt.fail(WriteError {
                    path: self.path.clone(),
                    bytes: line.len(),
                    source,
                });
            }
        }
    }
}

/// The pace of the evaluations computed by this run (those from the store or a prior take no
/// time and are left out): wall time since the first computed one began, over their count.
/// It holds for any executor (a batch's evaluations share its wall time).
#[derive(Clone, Copy, Debug)]
pub struct Pace {
    /// When the last evaluation was reported (at first, when the run started).
    last: Instant,
    /// When the first computed evaluation began (the report before it).
    first: Option<Instant>,
    /// Computed evaluations reported.
    computed: usize,
}

impl Pace {
    /// The pace of a run that starts at `now`.
    pub fn new(now: Instant) -> Self {
        Pace {
            last: now,
            first: None,
            computed: 0,
        }
    }

    /// An evaluation reported at `now`; `computed`: simulated by this run.
    pub fn observe(&mut self, now: Instant, computed: bool) {
        if computed {
            self.first.get_or_insert(self.last);
            self.computed += 1;
        }
        self.last = now;
    }

    /// The time `left` more evaluations take at the pace so far (`None` before any computed).
    pub fn eta(&self, now: Instant, left: usize) -> Option<Duration> {
        let first = self.first?;
        let each = now.saturating_duration_since(first).as_secs_f64() / self.computed as f64;
        Some(Duration::from_secs_f64(each * left as f64))
    }
}

/// A duration for a progress line: seconds, minutes or hours.
pub fn human(d: Duration) -> String {
    let s = d.as_secs_f64();
    if s < 90.0 {
        format!("{s:.0} s")
    } else if s < 5400.0 {
        format!("{:.0} min", s / 60.0)
    } else {
        format!("{:.1} h", s / 3600.0)
    }
}

/// The search's progress bar (position: the budget used; message: the best MAE and the
/// budget's ETA), or, when it is hidden, a line per evaluation on stderr; failed points are
/// reported either way.
pub struct Progress {
    /// The bar.
    pub bar: ProgressBar,
    /// The calibration's name.
    pub name: String,
    /// The evaluation budget.
    pub budget: usize,
    /// The pace of the computed evaluations, for the ETA.
    pub pace: Mutex<Pace>,
}

impl Progress {
    /// The progress of a search of `budget` evaluations named `name`, starting now.
    pub fn new(bar: ProgressBar, name: &str, budget: usize) -> Self {
        Progress {
            bar,
            name: name.to_string(),
            budget,
            pace: Mutex::new(Pace::new(Instant::now())),
        }
    }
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
        let now = Instant::now();
        let eta = {
            let mut pace = self.pace.lock().unwrap_or_else(|p| p.into_inner());
            pace.observe(now, !e.reused && e.phase.in_budget());
            pace.eta(now, self.budget.saturating_sub(used))
        };
        // At most: a bayesian search may stop sooner on its expected gain.
        let eta = match eta {
            Some(d) if e.phase.in_search() && used < self.budget => {
                format!(", budget ETA {}", human(d))
            }
            _ => String::new(),
        };
        if e.phase.in_search() {
            self.bar.set_position(used as u64);
            if let Some(b) = best {
                self.bar.set_message(format!(
                    "best MAE {:.2} deg{eta}",
                    b.mae_deg.unwrap_or(b.score_deg)
                ));
            }
        }
        if self.bar.is_hidden() {
            // No bar (stderr is not a terminal: a log file, a batch job): a line each.
            let best = best.map_or(f64::NAN, |b| b.score_deg);
            eprintln!(
                "{}: evaluation {} ({:?}{}): score {:.2} deg, best {best:.2} deg, {:.0} s{}{eta}",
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

#[cfg(test)]
mod tests {

    use super::*;
    use crate::calibrate::objective::Phase;

    fn eval(index: usize) -> Evaluation {
        Evaluation::fixture(index, Phase::Design)
    }

    #[test]
    fn the_eta_counts_only_the_evaluations_this_run_computed() {
        let t0 = Instant::now();
        let at = |s: u64| t0 + Duration::from_secs(s);
        let mut pace = Pace::new(t0);
        // Ten from the store at once: no pace yet.
        for _ in 0..10 {
            pace.observe(at(5), false);
        }
        assert_eq!(pace.eta(at(5), 30), None);
        // Two computed, 600 s each, after the stored ones ended at 5 s.
        pace.observe(at(605), true);
        pace.observe(at(1205), true);
        assert_eq!(pace.eta(at(1205), 28), Some(Duration::from_secs(600 * 28)));
        // A stored one between them adds nothing to the count, its time stays in the pace.
        pace.observe(at(1205), false);
        pace.observe(at(1805), true);
        assert_eq!(pace.eta(at(1805), 1), Some(Duration::from_secs(600)));
        assert_eq!(human(Duration::from_secs(45)), "45 s");
        assert_eq!(human(Duration::from_secs(600)), "10 min");
        assert_eq!(human(Duration::from_secs(600 * 28)), "4.7 h");
    }

    #[test]
    fn the_log_replaces_the_old_one_whole_when_it_finishes() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("evaluations.jsonl");
        std::fs::write(&path, "{\"index\":1}\n{\"index\":2}\n").unwrap();
        let log = JsonLines::create(&path, Halt::default()).unwrap();
        let obs = &log;
        obs.evaluated(&eval(1), &[]);
        // Until it finishes (a kill now), the previous run's log stays whole.
        assert_eq!(
            std::fs::read_to_string(&path).unwrap(),
            "{\"index\":1}\n{\"index\":2}\n"
        );
        obs.evaluated(&eval(2), &[]);
        obs.evaluated(&eval(3), &[]);
        drop(log);
        let text = std::fs::read_to_string(&path).unwrap();
        let idx: Vec<u64> = text
            .lines()
            .map(|l| {
                serde_json::from_str::<serde_json::Value>(l).unwrap()["index"]
                    .as_u64()
                    .unwrap()
            })
            .collect();
        assert_eq!(idx, [1, 2, 3]);
        assert_eq!(
            std::fs::read_dir(dir.path()).unwrap().count(),
            1,
            "no temporary"
        );
    }
}
