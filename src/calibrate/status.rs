//! `drumcal calibrate FILE --status`: where a calibration stands, running or stopped, from its
//! log alone (simulates nothing, takes no lock, writes nothing): the evaluations so far, the
//! best, the answer it would give now with every parameter's interval and verdict, and the
//! budget's ETA at the pace of its computed evaluations.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use super::objective::{Evaluation, Phase};
use super::search::{best, budget_used};
use super::{bayes, uncertainty};
use crate::config::calibration::{Calibration, Method};
use crate::output::safe::LOCK_FILE;

/// The log to read in `dir` (a calibration's results folder): the newest of the finished log
/// `evaluations.jsonl` and the live ones a run writes beside it (`.evaluations.jsonl.tmpPID`).
pub fn log_of(dir: &Path) -> Option<PathBuf> {
    let entries = std::fs::read_dir(dir).ok()?;
    entries
        .filter_map(Result::ok)
        .filter(|e| {
            let n = e.file_name().to_string_lossy().to_string();
            let file = crate::output::safe::temporary_owner(&n).map_or(n.as_str(), |(f, _)| f);
            file == "evaluations.jsonl"
        })
        .filter_map(|e| Some((e.metadata().ok()?.modified().ok()?, e.path())))
        .max_by_key(|(t, _)| *t)
        .map(|(_, p)| p)
}

/// The evaluations of a log: whole lines only (a line being written is left out).
pub fn read_log(path: &Path) -> Result<Vec<Evaluation>, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let lines: Vec<&str> = text.lines().collect();
    let mut out = Vec::new();
    for (i, line) in lines.iter().enumerate() {
        match serde_json::from_str::<Evaluation>(line) {
            Ok(e) => out.push(e),
            // The last line of a live log may be half written.
            Err(_) if i + 1 == lines.len() && !text.ends_with('\n') => {}
            Err(e) => return Err(format!("{} line {}: {e}", path.display(), i + 1)),
        }
    }
    Ok(out)
}

/// What `--status` prints for `cal` with its results under `out`.
pub fn status(cal: &Calibration, out: &Path) -> Result<String, String> {
    let dir = super::solve::results_dir(out, cal);
    let log = log_of(&dir).ok_or_else(|| {
        format!(
            "{}: no evaluations logged in {} (has `drumcal calibrate {}` started, with this \
             --out?)",
            cal.name,
            dir.display(),
            cal.file.display()
        )
    })?;
    let evals = read_log(&log)?;
    let mut s = String::new();
    let lock = std::fs::read_to_string(out.join(LOCK_FILE)).ok();
    let holder = lock
        .as_deref()
        .map(|t| t.lines().take(2).collect::<Vec<_>>().join(", "));
    let _ = writeln!(
        s,
        "{}: {} ({})",
        cal.name,
        match &holder {
            Some(h) => format!("a run holds {} (pid {h})", out.display()),
            None => "no run holds the folder now".to_string(),
        },
        log.display()
    );
    let budget = cal.solver.evaluations;
    let used = budget_used(&evals);
    let computed: Vec<&Evaluation> = evals
        .iter()
        .filter(|e| e.phase.in_budget() && !e.reused && e.wall_s > 0.0)
        .collect();
    let _ = write!(
        s,
        "  {used}/{budget} of the budget ({} computed, {} from the store)",
        computed.len(),
        evals.iter().filter(|e| e.reused).count()
    );
    // Confirmation or sensitivity runs logged: the search is over, whatever budget is left.
    let after: Vec<&Evaluation> = evals
        .iter()
        .filter(|e| matches!(e.phase, Phase::Confirm | Phase::Sensitivity))
        .collect();
    if !after.is_empty() {
        let _ = write!(
            s,
            "; the search has ended, {} evaluations after it so far (confirmation, sensitivity)",
            after.len()
        );
    } else if !computed.is_empty() && used < budget {
        let each = computed.iter().map(|e| e.wall_s).sum::<f64>() / computed.len() as f64;
        let left = (budget - used) as f64 * each;
        let _ = write!(
            s,
            "; {:.0} s an evaluation, about {} for the rest of the budget",
            each,
            super::observe::human(std::time::Duration::from_secs_f64(left))
        );
    }
    s.push('\n');
    let Some(top) = best(&evals) else {
        return Ok(s + "  no evaluation of the search yet\n");
    };
    let _ = writeln!(
        s,
        "  best so far: evaluation {}, score {:.2} deg",
        top.index, top.score_deg
    );
    let search: Vec<Evaluation> = evals
        .iter()
        .filter(|e| e.phase.in_search())
        .cloned()
        .collect();
    let answer = match cal.solver.method {
        Method::Bayesian => bayes::answer(cal, &search).unwrap_or_else(|| top.clone()),
        _ => top.clone(),
    };
    let _ = writeln!(
        s,
        "  the answer now: evaluation {} (score {:.2} deg on its bed)",
        answer.index, answer.score_deg
    );
    match uncertainty::assess(cal, &evals, &answer) {
        Ok(u) => {
            for (name, value) in &answer.parameters {
                let (i, held) = (&u.intervals[name], &u.intervals_given_others[name]);
                let _ = writeln!(
                    s,
                    "    {name} = {value}: {} [{:.4e}, {:.4e}] (others held [{:.4e}, {:.4e}])",
                    u.identifiability[name].name(),
                    i.low,
                    i.high,
                    held.low,
                    held.high
                );
            }
        }
        Err(why) => {
            for (name, value) in &answer.parameters {
                let _ = writeln!(s, "    {name} = {value}");
            }
            let _ = writeln!(s, "  no interval yet: {why}");
        }
    }
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn eval(index: usize, phase: Phase, wall_s: f64) -> Evaluation {
        Evaluation {
            unit: vec![0.1 * index as f64],
            parameters: [("sliding_friction_pp".to_string(), 0.1 * index as f64)].into(),
            angles: vec![Some(30.0 + index as f64)],
            score_deg: 5.0 - index as f64,
            mae_deg: None,
            wall_s,
            ..Evaluation::fixture(index, phase)
        }
    }

    #[test]
    fn the_status_counts_the_budget_its_pace_and_an_ended_search() {
        let d = tempfile::tempdir().unwrap();
        let text = "name = \"st\"\nmaterial = \"dry\"\n[[experiment]]\ndrum = { configuration = \
            \"0L+0I\", diameter_m = 0.2, length_m = 0.05 }\nfill = 0.15\nrpm = 10.0\n\
            measured = { mean_deg = 30 }\n[parameters]\nsliding_friction_pp = { min = 0.1, max = \
            0.8 }\n[solver]\nevaluations = 10\n";
        let f: crate::config::calibration::CalibrationFile =
            crate::config::parse_toml(text, "<test>").unwrap();
        let cal = f.resolve(&d.path().join("st.toml")).unwrap();
        let dir = d.path().join("st");
        std::fs::create_dir_all(&dir).unwrap();
        let write = |evals: &[Evaluation]| {
            let lines: Vec<String> = evals
                .iter()
                .map(|e| serde_json::to_string(e).unwrap() + "\n")
                .collect();
            std::fs::write(dir.join("evaluations.jsonl"), lines.concat()).unwrap();
        };
        let mut evals = vec![
            eval(1, Phase::Design, 100.0),
            eval(2, Phase::Design, 300.0),
            eval(3, Phase::Solver, 200.0),
        ];
        write(&evals);
        let s = status(&cal, d.path()).unwrap();
        assert!(s.contains("st: no run holds the folder now"), "{s}");
        // 200 s each over 3 computed, 7 left of 10.
        assert!(
            s.contains("3/10 of the budget (3 computed, 0 from the store); 200 s an evaluation, about 23 min"),
            "{s}"
        );
        assert!(
            s.contains("best so far: evaluation 3, score 2.00 deg"),
            "{s}"
        );
        // Sensitivity probes logged: the search is over (a stop on the gain or the parameters).
        evals.push(eval(4, Phase::Sensitivity, 100.0));
        write(&evals);
        let s = status(&cal, d.path()).unwrap();
        assert!(
            s.contains("the search has ended, 1 evaluations after it") && !s.contains("about"),
            "{s}"
        );
    }

    #[test]
    fn the_newest_log_is_read_and_a_half_written_last_line_left_out() {
        let d = tempfile::tempdir().unwrap();
        assert_eq!(log_of(d.path()), None);
        let done = d.path().join("evaluations.jsonl");
        std::fs::write(&done, "").unwrap();
        assert_eq!(log_of(d.path()), Some(done.clone()));
        std::thread::sleep(std::time::Duration::from_millis(20));
        let live = d.path().join(".evaluations.jsonl.tmp123");
        let e = Evaluation {
            wall_s: 2.0,
            ..Evaluation::fixture(1, Phase::Design)
        };
        let line = serde_json::to_string(&e).unwrap();
        std::fs::write(&live, format!("{line}\n{}", &line[..20])).unwrap();
        assert_eq!(log_of(d.path()), Some(live.clone()));
        assert_eq!(read_log(&live).unwrap(), vec![e.clone()]);
        // A broken line that is not the last one is an error naming it.
        std::fs::write(&live, format!("{}\n{line}\n", &line[..20])).unwrap();
        let err = read_log(&live).unwrap_err();
        assert!(err.contains("line 1"), "{err}");
    }
}
