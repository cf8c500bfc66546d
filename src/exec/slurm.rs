//! The Slurm executor: each batch of tasks becomes one job array (split at `max_array`),
//! submitted with `sbatch --parsable`, followed with `squeue` and, for a task that ended
//! without its result, `scontrol show job` (no accounting database needed). Every array is
//! recorded in `slurm/jobs.json` (atomically) with the key of each task, so that a driver
//! started again (after a `kill -9`) re-attaches to its arrays still in the queue instead of
//! submitting them again. A task that ends without its result (failed, timed out, cancelled)
//! is submitted again up to `retries` times, then reported failed.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Mutex;
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};

use super::Task;
use super::interrupt;
use super::task::{EXIT_DISK_FULL, EXIT_WRITE, JobFile};
use crate::config::executor::ExecutorSpec;
use crate::output::{safe, term};

/// Why the executor could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum SlurmError {
    /// A Slurm command is missing or refused the settings.
    #[error("{0}")]
    Setup(String),
    /// The executor's folder could not be made.
    #[error("cannot create {}: {source}", path.display())]
    Folder {
        /// The folder.
        path: PathBuf,
        /// The system's error.
        source: std::io::Error,
    },
}

/// One submitted job array.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ArrayRecord {
    /// Slurm's job id of the array.
    pub job_id: String,
    /// The job file its tasks read.
    pub job_file: PathBuf,
    /// The batch script submitted.
    pub script: PathBuf,
    /// The key of each task, by array index.
    pub keys: Vec<String>,
    /// Which submission of its key each task is (1: the first).
    pub tries: Vec<u32>,
}

/// `slurm/jobs.json`: every array this results folder submitted.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Jobs {
    /// In the order submitted.
    pub arrays: Vec<ArrayRecord>,
}

/// The file of the job bookkeeping in the executor's folder.
pub const JOBS_FILE: &str = "jobs.json";

/// A Slurm executor writing its job files, scripts, logs and bookkeeping in one folder.
pub struct Slurm {
    spec: ExecutorSpec,
    dir: PathBuf,
    job_name: String,
    binary: PathBuf,
    detach: bool,
    jobs: Mutex<Jobs>,
}

/// `s` quoted for the shell.
fn quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', "'\\''"))
}

/// The job states of a task that is over (`squeue`'s long names).
const ENDED: &[&str] = &[
    "COMPLETED",
    "CANCELLED",
    "FAILED",
    "TIMEOUT",
    "NODE_FAIL",
    "PREEMPTED",
    "BOOT_FAIL",
    "DEADLINE",
    "OUT_OF_MEMORY",
    "SPECIAL_EXIT",
    "REVOKED",
];

impl Slurm {
    /// The executor of `spec` in `dir` (absolute, on the shared filesystem; created), its
    /// arrays named `job_name`, its tasks running `binary`; with `detach` an interrupted
    /// driver leaves its jobs running. Reads the arrays recorded in `dir/jobs.json`.
    pub fn new(
        spec: ExecutorSpec,
        dir: &Path,
        job_name: &str,
        binary: PathBuf,
        detach: bool,
    ) -> Result<Self, SlurmError> {
        let mut s = Self::unopened(spec, dir, job_name, binary, detach);
        std::fs::create_dir_all(dir).map_err(|source| SlurmError::Folder {
            path: dir.to_path_buf(),
            source,
        })?;
        safe::sweep_temporaries(dir);
        let path = dir.join(JOBS_FILE);
        let jobs = match std::fs::read(&path) {
            Err(_) => Jobs::default(),
            Ok(b) => serde_json::from_slice(&b).unwrap_or_else(|e| {
                term::line(&format!(
                    "slurm: {} is unreadable ({e}): the arrays it recorded are not re-attached \
                     (see `squeue --me` for any still running)",
                    path.display()
                ));
                Jobs::default()
            }),
        };
        s.jobs = Mutex::new(jobs);
        Ok(s)
    }

    /// The executor without its folder (nothing read or written): for `--dry-run`'s script.
    pub fn unopened(
        spec: ExecutorSpec,
        dir: &Path,
        job_name: &str,
        binary: PathBuf,
        detach: bool,
    ) -> Self {
        Slurm {
            spec,
            dir: dir.to_path_buf(),
            job_name: job_name.to_string(),
            binary,
            detach,
            jobs: Mutex::new(Jobs::default()),
        }
    }

    /// The executor's folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The arrays submitted so far (this run's and those recorded before it).
    pub fn jobs(&self) -> Jobs {
        self.jobs.lock().expect("jobs lock").clone()
    }

    /// The batch script of an array of `n` tasks reading `job_file`.
    pub fn script(&self, job_file: &Path, n: usize) -> String {
        let s = &self.spec;
        let mut out = String::from("#!/bin/bash\n");
        let mut line = |l: String| {
            out.push_str("#SBATCH ");
            out.push_str(&l);
            out.push('\n');
        };
        line(format!("--job-name={}", self.job_name));
        let throttle = s.throttle.map(|t| format!("%{t}")).unwrap_or_default();
        line(format!("--array=0-{}{throttle}", n.saturating_sub(1)));
        line(format!("--output={}/%A_%a.out", self.dir.display()));
        line(format!("--cpus-per-task={}", s.cpus_per_task));
        for (flag, v) in [
            ("partition", &s.partition),
            ("account", &s.account),
            ("time", &s.time),
            ("mem", &s.mem),
        ] {
            if let Some(v) = v {
                line(format!("--{flag}={v}"));
            }
        }
        if let Some(w) = &s.workdir {
            line(format!("--chdir={}", w.display()));
        }
        for l in &s.sbatch_lines {
            line(l.trim().trim_start_matches("#SBATCH").trim().to_string());
        }
        for l in &s.prelude {
            out.push_str(l);
            out.push('\n');
        }
        out.push_str(&format!(
            "export RAYON_NUM_THREADS=${{SLURM_CPUS_PER_TASK:-{}}}\n",
            s.cpus_per_task
        ));
        out.push_str(&format!(
            "exec {} task {} \"$SLURM_ARRAY_TASK_ID\"\n",
            quote(&self.binary.display().to_string()),
            quote(&job_file.display().to_string())
        ));
        out
    }

    /// Checks that `sbatch` is there and takes the settings (`sbatch --test-only`, nothing
    /// submitted).
    pub fn check(&self) -> Result<(), SlurmError> {
        let script = self.script(&self.dir.join("job-check.json"), 1);
        let path = self.dir.join("check.sh");
        safe::write_atomic(&path, script.as_bytes())
            .map_err(|e| SlurmError::Setup(e.to_string()))?;
        let out = Command::new("sbatch")
            .arg("--test-only")
            .arg(&path)
            .output()
            .map_err(|e| {
                SlurmError::Setup(format!(
                    "--executor slurm: cannot run sbatch ({e}): run on a machine of the \
                     cluster with Slurm's commands on PATH (for a local test cluster: \
                     ci/slurm-up.sh), or give --executor local"
                ))
            })?;
        let _ = std::fs::remove_file(&path);
        if out.status.success() {
            return Ok(());
        }
        Err(SlurmError::Setup(format!(
            "--executor slurm: sbatch refuses the [executor] settings: {}",
            String::from_utf8_lossy(&out.stderr).trim()
        )))
    }

    fn save(&self, jobs: &Jobs) {
        let path = self.dir.join(JOBS_FILE);
        let bytes = serde_json::to_vec_pretty(jobs).expect("serialisable");
        if let Err(e) = safe::write_atomic(&path, &bytes) {
            term::line(&format!(
                "slurm: {e}: a restarted driver will not re-attach to the jobs since"
            ));
        }
    }

    /// Submits `tasks` (each with its try number) as one array: its job id.
    fn submit(&self, tasks: &[(&Task, u32)]) -> Result<String, String> {
        let mut jobs = self.jobs.lock().expect("jobs lock");
        let mut seq = jobs.arrays.len() + 1;
        while self.dir.join(format!("job-{seq}.json")).exists() {
            seq += 1;
        }
        let job_file = self.dir.join(format!("job-{seq}.json"));
        let script_path = self.dir.join(format!("job-{seq}.sh"));
        let job = JobFile {
            tasks: tasks.iter().map(|(t, _)| t.spec.clone()).collect(),
        };
        let bytes = serde_json::to_vec_pretty(&job).expect("serialisable");
        safe::write_atomic(&job_file, &bytes).map_err(|e| e.to_string())?;
        let script = self.script(&job_file, tasks.len());
        safe::write_atomic(&script_path, script.as_bytes()).map_err(|e| e.to_string())?;
        let out = Command::new("sbatch")
            .arg("--parsable")
            .arg(&script_path)
            .output()
            .map_err(|e| format!("cannot run sbatch: {e}"))?;
        if !out.status.success() {
            return Err(format!(
                "sbatch {} failed: {}",
                script_path.display(),
                String::from_utf8_lossy(&out.stderr).trim()
            ));
        }
        let stdout = String::from_utf8_lossy(&out.stdout);
        let id = stdout
            .trim()
            .split(';')
            .next()
            .unwrap_or_default()
            .to_string();
        if id.is_empty() || !id.chars().all(|c| c.is_ascii_digit()) {
            return Err(format!("sbatch answered {:?}, not a job id", stdout.trim()));
        }
        jobs.arrays.push(ArrayRecord {
            job_id: id.clone(),
            job_file,
            script: script_path,
            keys: tasks.iter().map(|(t, _)| t.key.clone()).collect(),
            tries: tasks.iter().map(|(_, n)| *n).collect(),
        });
        self.save(&jobs);
        term::line(&format!(
            "slurm: submitted job array {id} ({} tasks); follow it with `squeue -j {id}`, task \
             logs in {}/{id}_INDEX.out",
            tasks.len(),
            self.dir.display()
        ));
        Ok(id)
    }

    /// Whether job `id` still has tasks in the queue (`None`: `squeue` could not tell).
    fn active(id: &str) -> Option<bool> {
        let out = Command::new("squeue")
            .args(["-h", "-j", id, "-o", "%T"])
            .output()
            .ok()?;
        if out.status.success() {
            let states = String::from_utf8_lossy(&out.stdout);
            return Some(
                states
                    .split_whitespace()
                    .any(|s| !ENDED.contains(&s.trim_end_matches('+'))),
            );
        }
        // A job purged from the controller's memory is over.
        String::from_utf8_lossy(&out.stderr)
            .contains("Invalid job id")
            .then_some(false)
    }

    /// What Slurm says of task `index` of array `id`: its state and exit code, and the exit
    /// code as a number when Slurm knows it.
    fn task_state(id: &str, index: usize) -> (String, Option<i32>) {
        let out = Command::new("scontrol")
            .args(["show", "job", "-o", &format!("{id}_{index}")])
            .output();
        let Some(out) = out.ok().filter(|o| o.status.success()) else {
            return ("state no longer known to Slurm".into(), None);
        };
        let text = String::from_utf8_lossy(&out.stdout);
        let field = |name: &str| {
            text.split_whitespace()
                .find_map(|w| w.strip_prefix(name))
                .map(str::to_string)
        };
        match (field("JobState="), field("ExitCode=")) {
            (Some(s), Some(c)) => {
                let code = c.split(':').next().and_then(|n| n.parse().ok());
                (format!("{s}, exit code {c}"), code)
            }
            (Some(s), None) => (s, None),
            _ => ("state unknown".into(), None),
        }
    }

    /// Waits until none of `ids` has a task in the queue, telling how many of `tasks` are
    /// `done` when it changes; a signal meanwhile cancels them (unless detached) and exits.
    fn wait(&self, ids: &[String], tasks: &[Task], done: &(dyn Fn(&Task) -> bool + Sync)) {
        interrupt::waiting(true);
        let (mut told, mut unsure_since) = (usize::MAX, None::<Instant>);
        let mut told_at = Instant::now();
        loop {
            self.on_signal(ids);
            let states: Vec<Option<bool>> = ids.iter().map(|id| Self::active(id)).collect();
            let queued = states.iter().filter(|s| **s != Some(false)).count();
            if states.iter().any(Option::is_none) {
                let since = *unsure_since.get_or_insert_with(Instant::now);
                if since.elapsed() > Duration::from_secs(60) {
                    term::line(&format!(
                        "slurm: squeue has not answered for a minute; still waiting on jobs {}",
                        ids.join(", ")
                    ));
                    unsure_since = Some(Instant::now());
                }
            } else {
                unsure_since = None;
            }
            let n = tasks.iter().filter(|t| done(t)).count();
            // Each change, at most every 10 s, and the first and the last.
            let due = told == usize::MAX
                || n == tasks.len()
                || queued == 0
                || told_at.elapsed() >= Duration::from_secs(10);
            if n != told && due {
                told_at = Instant::now();
                term::line(&format!(
                    "slurm: {n}/{} results in (jobs {}: {queued} in the queue)",
                    tasks.len(),
                    ids.join(", ")
                ));
                told = n;
            }
            if queued == 0 {
                break;
            }
            let until = Instant::now() + Duration::from_secs_f64(self.spec.poll_s);
            while Instant::now() < until {
                self.on_signal(ids);
                std::thread::sleep(Duration::from_millis(100));
            }
        }
        interrupt::waiting(false);
    }

    /// After Ctrl-C or SIGTERM: cancels `ids` (or, detached, leaves them), says so, exits.
    fn on_signal(&self, ids: &[String]) {
        let Some(sig) = interrupt::received() else {
            return;
        };
        let list = ids.join(", ");
        if self.detach {
            term::line(&format!(
                "interrupted: --detach: Slurm jobs {list} left running; their results go into \
                 the store (a study: the run folders), and the same command again (with \
                 --resume for a calibration) re-attaches to them"
            ));
        } else {
            let ok = Command::new("scancel")
                .args(ids)
                .status()
                .is_ok_and(|s| s.success());
            if ok {
                term::line(&format!(
                    "interrupted: cancelled Slurm jobs {list} (scancel); the results already in \
                     are kept, and the same command continues from them"
                ));
            } else {
                term::line(&format!(
                    "interrupted: scancel {list} failed: cancel them yourself (`scancel {}`)",
                    ids.join(" ")
                ));
            }
        }
        // No destructor runs on exit: the folder locks go first.
        crate::output::safe::release_held_locks();
        std::process::exit(128 + sig);
    }

    /// Makes every task of `tasks` not yet `done`: re-attaches to the recorded arrays still
    /// in the queue that hold some of them, submits the others as arrays, waits, and submits
    /// again those that ended without their result, up to `retries` times. Returns the
    /// failures, by key, with why; a task that could not write its result (exit code
    /// [`EXIT_WRITE`] or [`EXIT_DISK_FULL`]) ends it at once: nothing more is submitted.
    pub fn run(&self, tasks: Vec<Task>, done: &(dyn Fn(&Task) -> bool + Sync)) -> Ran {
        let mut failures = HashMap::new();
        let mut pending: Vec<Task> = tasks.into_iter().filter(|t| !done(t)).collect();
        if pending.is_empty() {
            return Ran {
                failures,
                write_failed: None,
            };
        }
        // Where each key's last task ran, and what Slurm said of it.
        let mut last: HashMap<String, (String, usize)> = HashMap::new();
        let mut state: HashMap<String, String> = HashMap::new();
        let mut tries: HashMap<String, u32> = HashMap::new();
        let recorded: Vec<ArrayRecord> = self
            .jobs
            .lock()
            .expect("jobs lock")
            .arrays
            .iter()
            .filter(|a| a.keys.iter().any(|k| pending.iter().any(|t| &t.key == k)))
            .cloned()
            .collect();
        let mut attach = Vec::new();
        for a in &recorded {
            if Self::active(&a.job_id) != Some(false) {
                for (i, k) in a.keys.iter().enumerate() {
                    last.insert(k.clone(), (a.job_id.clone(), i));
                    tries.insert(k.clone(), 1);
                }
                attach.push(a.job_id.clone());
            }
        }
        if !attach.is_empty() {
            term::line(&format!(
                "slurm: re-attaching to job arrays {} (recorded in {}, still in the queue): \
                 their tasks are not submitted again",
                attach.join(", "),
                self.dir.join(JOBS_FILE).display()
            ));
            self.wait(&attach, &pending, done);
            pending.retain(|t| !done(t));
        }
        let allowed = self.spec.retries + 1;
        while !pending.is_empty() {
            let (go, spent): (Vec<Task>, Vec<Task>) = pending
                .into_iter()
                .partition(|t| tries.get(&t.key).copied().unwrap_or(0) < allowed);
            for t in spent {
                let n = tries.get(&t.key).copied().unwrap_or(0);
                let at = match last.get(&t.key) {
                    Some((id, i)) => format!(
                        "last: task {id}_{i}, {}; its log: {}/{id}_{i}.out",
                        state.get(&t.key).map_or("", String::as_str),
                        self.dir.display()
                    ),
                    None => state.get(&t.key).cloned().unwrap_or_default(),
                };
                let why = format!("no result after {n} submissions to Slurm ({at})");
                term::line(&format!("slurm: {}: {why}; scored as a failed run", t.key));
                failures.insert(t.key, why);
            }
            if go.is_empty() {
                break;
            }
            let mut ids = Vec::new();
            for chunk in go.chunks(self.spec.max_array) {
                let numbered: Vec<(&Task, u32)> = chunk
                    .iter()
                    .map(|t| {
                        let n = tries.entry(t.key.clone()).or_insert(0);
                        *n += 1;
                        (t, *n)
                    })
                    .collect();
                match self.submit(&numbered) {
                    Ok(id) => {
                        for (i, t) in chunk.iter().enumerate() {
                            last.insert(t.key.clone(), (id.clone(), i));
                        }
                        ids.push(id);
                    }
                    Err(e) => {
                        term::line(&format!("slurm: {e}"));
                        for t in chunk {
                            last.remove(&t.key);
                            state.insert(t.key.clone(), e.clone());
                        }
                    }
                }
            }
            if ids.is_empty() {
                // Nothing went in: wait a poll before trying again.
                std::thread::sleep(Duration::from_secs_f64(self.spec.poll_s));
            } else {
                self.wait(&ids, &go, done);
            }
            pending = go.into_iter().filter(|t| !done(t)).collect();
            for t in &pending {
                let Some((id, i)) = last.get(&t.key) else {
                    continue;
                };
                let (s, code) = Self::task_state(id, *i);
                if let Some(c @ (EXIT_WRITE | EXIT_DISK_FULL)) = code {
                    let why = format!(
                        "a Slurm task could not write it (task {id}_{i}, {s}; its log: {}/{id}_{i}.out)",
                        self.dir.display()
                    );
                    term::line(&format!("slurm: {}: {why}; the run stops", t.key));
                    return Ran {
                        failures,
                        write_failed: Some(WriteFailed {
                            key: t.key.clone(),
                            why,
                            disk_full: c == EXIT_DISK_FULL,
                        }),
                    };
                }
                let n = tries.get(&t.key).copied().unwrap_or(0);
                let next = if n < allowed {
                    format!("; submitting it again ({} of {allowed})", n + 1)
                } else {
                    String::new()
                };
                term::line(&format!(
                    "slurm: task {id}_{i} ({}) ended without its result ({s}; log {}/{id}_{i}.out){next}",
                    t.key,
                    self.dir.display()
                ));
                state.insert(t.key.clone(), s);
            }
        }
        Ran {
            failures,
            write_failed: None,
        }
    }
}

/// What [`Slurm::run`] made of its tasks.
#[derive(Debug, Default)]
pub struct Ran {
    /// The tasks that ended without their result every time, by key, with why.
    pub failures: HashMap<String, String>,
    /// The task whose result could not be written, which ended the run.
    pub write_failed: Option<WriteFailed>,
}

/// A task that could not write its result.
#[derive(Debug, Clone, PartialEq)]
pub struct WriteFailed {
    /// The task's key.
    pub key: String,
    /// Where and how, with the task's log.
    pub why: String,
    /// The task said the disk or quota is full.
    pub disk_full: bool,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_script_carries_the_settings() {
        let spec = ExecutorSpec {
            kind: crate::config::executor::ExecutorKind::Slurm,
            partition: Some("compute".into()),
            account: Some("p42".into()),
            time: Some("01:00:00".into()),
            cpus_per_task: 4,
            mem: Some("4G".into()),
            throttle: Some(8),
            sbatch_lines: vec!["--qos=low".into(), "#SBATCH --exclusive".into()],
            prelude: vec!["module load rust".into()],
            workdir: Some("/scratch/x".into()),
            ..ExecutorSpec::default()
        };
        let dir = tempfile::tempdir().unwrap();
        let s = Slurm::new(
            spec,
            dir.path(),
            "drumcal-x",
            "/opt/it's/drumcal".into(),
            false,
        )
        .unwrap();
        let text = s.script(Path::new("/r/job-1.json"), 12);
        for part in [
            "#!/bin/bash\n",
            "#SBATCH --job-name=drumcal-x\n",
            "#SBATCH --array=0-11%8\n",
            "#SBATCH --cpus-per-task=4\n",
            "#SBATCH --partition=compute\n",
            "#SBATCH --account=p42\n",
            "#SBATCH --time=01:00:00\n",
            "#SBATCH --mem=4G\n",
            "#SBATCH --chdir=/scratch/x\n",
            "#SBATCH --qos=low\n",
            "#SBATCH --exclusive\n",
            "module load rust\n",
            "exec '/opt/it'\\''s/drumcal' task '/r/job-1.json' \"$SLURM_ARRAY_TASK_ID\"\n",
        ] {
            assert!(text.contains(part), "{part:?} in\n{text}");
        }
        assert!(text.contains(&format!("--output={}/%A_%a.out", dir.path().display())));
        // The prelude runs before drumcal.
        assert!(text.find("module load").unwrap() < text.find("exec ").unwrap());
    }
}
