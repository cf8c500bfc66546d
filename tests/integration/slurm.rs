//! The Slurm executor against a real Slurm (one node on localhost: `ci/slurm-up.sh`, which
//! `.ci/run` calls first). These tests fail, not skip, without it: a calibration and a study
//! through Slurm give the local executor's answers, a cancelled task is submitted again, a
//! driver killed with -9 re-attaches to its jobs, `--dry-run` submits nothing.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use super::drumcal;

/// The files of `dir` named `*.EXT`, sorted (none when `dir` is missing).
fn files(dir: &Path, ext: &str) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .map(|d| {
            d.filter_map(Result::ok)
                .map(|e| e.path())
                .filter(|p| p.is_file() && p.extension().is_some_and(|x| x == ext))
                .collect()
        })
        .unwrap_or_default();
    v.sort();
    v
}

/// Panics unless Slurm's commands are there and the node takes work.
fn cluster() {
    let up = Command::new("sinfo")
        .args(["-h", "-o", "%t"])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).to_string());
    let ok = up.as_deref().is_some_and(|s| {
        s.split_whitespace()
            .any(|t| ["idle", "mix", "alloc"].contains(&t))
    }) && Command::new("sbatch")
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());
    assert!(
        ok,
        "Slurm is not up here (sinfo said {up:?}): run ci/slurm-up.sh as root first (it \
         installs slurm-wlm and munge and starts a one-node cluster)"
    );
}

/// A calibration of two points on a small drum (`measure_s` of simulation each) with
/// `executor` as its `[executor]` lines.
fn tiny(root: &Path, name: &str, measure_s: f64, executor: &str) -> PathBuf {
    tiny_with(root, name, measure_s, "sensitivity = false\n", executor)
}

/// [`tiny`] with `solver` as its last `[solver]` lines.
fn tiny_with(root: &Path, name: &str, measure_s: f64, solver: &str, executor: &str) -> PathBuf {
    let point = |rpm: f64, mean: f64| {
        format!(
            "[[experiment]]\ndrum = {{ configuration = \"0L+0I\", diameter_m = 0.1, length_m = \
             0.03 }}\nparticles = 40\nrpm = {rpm}\nmeasured = {{ mean_deg = {mean} }}\n"
        )
    };
    let p = root.join(format!("{name}.toml"));
    std::fs::write(
        &p,
        format!(
            "name = \"{name}\"\nmaterial = \"dry\"\n{}{}[parameters]\nsliding_friction_pp = \
             {{ min = 0.1, max = 0.8 }}\n[solver]\nevaluations = 5\ninitial_points = 3\n\
             {solver}x_tolerance = 0.0\n[simulation]\nwarmup_s = 0.1\n\
             measure_s = {measure_s}\nframe_interval_s = 0.1\nframe_size = 64\n\
             [executor]\npoll_s = 0.3\n{executor}",
            point(10.0, 30.0),
            point(20.0, 33.0)
        ),
    )
    .unwrap();
    p
}

fn calibrate_args<'a>(file: &'a str, out: &'a str, cache: &'a str) -> Vec<&'a str> {
    vec!["calibrate", file, "--out", out, "--cache", cache]
}

/// calibration.json without its wall times.
fn answer(res: &Path) -> serde_json::Value {
    fn strip(v: &mut serde_json::Value) {
        match v {
            serde_json::Value::Object(m) => {
                m.retain(|k, _| !k.contains("wall"));
                m.values_mut().for_each(strip);
            }
            serde_json::Value::Array(a) => a.iter_mut().for_each(strip),
            _ => {}
        }
    }
    let text = std::fs::read_to_string(res.join("calibration.json")).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    strip(&mut v);
    v
}

fn jobs(res: &Path) -> serde_json::Value {
    let p = res.join("slurm/jobs.json");
    std::fs::read_to_string(&p)
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or(serde_json::json!({ "arrays": [] }))
}

fn arrays(res: &Path) -> Vec<serde_json::Value> {
    jobs(res)["arrays"].as_array().cloned().unwrap_or_default()
}

/// Waits (at most 120 s) until `f` holds.
fn until(what: &str, mut f: impl FnMut() -> bool) {
    let t0 = Instant::now();
    while !f() {
        assert!(t0.elapsed() < Duration::from_secs(120), "timed out: {what}");
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn spawn(args: &[&str]) -> Child {
    super::drumcal_command()
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn finish(child: Child) -> (i32, String) {
    let out = child.wait_with_output().unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// The ids of the running tasks of array `id` (`ID_INDEX`).
fn running(id: &str) -> Vec<String> {
    let out = Command::new("squeue")
        .args(["-h", "-j", id, "-t", "RUNNING", "-o", "%i"])
        .output()
        .unwrap();
    String::from_utf8_lossy(&out.stdout)
        .split_whitespace()
        .map(String::from)
        .collect()
}

/// Whether array `id` has tasks in the queue.
fn queued(id: &str) -> bool {
    let out = Command::new("squeue")
        .args([
            "-h",
            "-j",
            id,
            "-t",
            "PENDING,RUNNING,COMPLETING",
            "-o",
            "%i",
        ])
        .output()
        .unwrap();
    !String::from_utf8_lossy(&out.stdout).trim().is_empty()
}

#[test]
fn a_calibration_through_slurm_is_the_local_one_even_with_a_task_cancelled() {
    cluster();
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path();
    // One task at a time, so that one is caught running; the confirmation on another bed
    // set and the sensitivity probes too.
    let file = tiny_with(
        root,
        "cal",
        1.0,
        "confirm_candidates = 2\nconfirm_beds = 1\nsensitivity = true\n",
        "throttle = 1\n",
    );
    let (f, cache) = (file.to_str().unwrap(), root.join("cache"));
    let cache = cache.to_str().unwrap();
    let local = root.join("local");
    let (code, _, stderr) = drumcal(&calibrate_args(f, local.to_str().unwrap(), cache));
    assert_eq!(code, 0, "{stderr}");
    let want = answer(&local.join("cal"));

    let plain = root.join("slurm");
    let mut args = calibrate_args(f, plain.to_str().unwrap(), cache);
    args.extend(["--executor", "slurm"]);
    let (code, _, stderr) = drumcal(&args);
    assert_eq!(code, 0, "{stderr}");
    assert_eq!(answer(&plain.join("cal")), want, "{stderr}");
    // The design in one array, one per Nelder-Mead evaluation, the confirmation's two
    // candidates on the other bed set in one, the sensitivity's two probes in one (less a
    // probe that lands on a point already stored).
    let a = arrays(&plain.join("cal"));
    let sizes: Vec<usize> = a
        .iter()
        .map(|a| a["keys"].as_array().unwrap().len())
        .collect();
    assert_eq!(sizes[..4], [6, 2, 2, 4], "{a:?}");
    assert!(sizes.len() == 5 && sizes[4] <= 4, "{a:?}");
    let read = |d: &Path, f: &str| std::fs::read_to_string(d.join("cal").join(f)).unwrap();
    let log = read(&plain, "evaluations.jsonl");
    assert!(
        log.contains("\"phase\":\"confirm\"") && log.contains("\"phase\":\"sensitivity\""),
        "{log}"
    );
    assert_eq!(
        read(&plain, "sensitivity.md"),
        read(&local, "sensitivity.md")
    );
    assert!(stderr.contains("slurm: submitted job array"), "{stderr}");

    // A task cancelled while it runs is submitted again, and the answer does not change.
    let out = root.join("cancel");
    let res = out.join("cal");
    let mut args = calibrate_args(f, out.to_str().unwrap(), cache);
    args.extend(["--executor", "slurm"]);
    let child = spawn(&args);
    let mut id = String::new();
    until("the first array", || {
        if let Some(a) = arrays(&res).first() {
            id = a["job_id"].as_str().unwrap().to_string();
        }
        !id.is_empty()
    });
    let mut task = String::new();
    until("a running task", || {
        task = running(&id).into_iter().next().unwrap_or_default();
        !task.is_empty()
    });
    let ok = Command::new("scancel").arg(&task).status().unwrap();
    assert!(ok.success());
    let (code, stderr) = finish(child);
    assert_eq!(code, 0, "{stderr}");
    assert!(
        stderr.contains(&format!("task {task} (")) && stderr.contains("ended without its result"),
        "{task} in {stderr}"
    );
    assert!(stderr.contains("CANCELLED"), "{stderr}");
    let again = arrays(&res)
        .iter()
        .flat_map(|a| a["tries"].as_array().unwrap().clone())
        .filter(|t| t.as_u64() == Some(2))
        .count();
    assert_eq!(
        again,
        1,
        "one task submitted a second time: {:?}",
        jobs(&res)
    );
    assert_eq!(answer(&res), want);
}

#[test]
fn a_driver_killed_with_9_is_resumed_without_submitting_its_jobs_again() {
    cluster();
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path();
    let file = tiny(root, "kill", 0.6, "throttle = 1\n");
    let (out, cache) = (root.join("out"), root.join("cache"));
    let res = out.join("kill");
    let args = |extra: &[&'static str]| {
        let mut a: Vec<String> = ["calibrate", file.to_str().unwrap(), "--out"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        a.extend([out.display().to_string(), "--cache".into()]);
        a.push(cache.display().to_string());
        a.extend(["--executor".into(), "slurm".into()]);
        a.extend(extra.iter().map(|s| s.to_string()));
        a
    };
    let first = args(&[]);
    let mut child = spawn(&first.iter().map(String::as_str).collect::<Vec<_>>());
    let stored = || files(&res.join("evaluations"), "json").len();
    until("the design's array and its first result", || {
        !arrays(&res).is_empty() && stored() >= 1
    });
    // A second driver on the same folder is refused while the first runs.
    let (code, _, stderr) = drumcal(&first.iter().map(String::as_str).collect::<Vec<_>>());
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains("pid"), "{stderr}");
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    let id = arrays(&res)[0]["job_id"].as_str().unwrap().to_string();
    assert!(
        stored() < 6 && queued(&id),
        "killed while its array ran: {} stored",
        stored()
    );

    let resumed = args(&["--resume"]);
    let (code, _, stderr) = drumcal(&resumed.iter().map(String::as_str).collect::<Vec<_>>());
    assert_eq!(code, 0, "{stderr}");
    assert!(
        stderr.contains(&format!("re-attaching to job arrays {id}")),
        "{stderr}"
    );
    // Every point submitted once: the killed driver's array was not submitted again.
    let a = arrays(&res);
    let keys: Vec<String> = a
        .iter()
        .flat_map(|a| a["keys"].as_array().unwrap().clone())
        .map(|k| k.as_str().unwrap().to_string())
        .collect();
    let mut distinct = keys.clone();
    distinct.sort();
    distinct.dedup();
    assert_eq!(distinct.len(), keys.len(), "a key submitted twice: {a:?}");
    assert_eq!(keys.len(), 10, "5 evaluations x 2 points: {a:?}");
    assert_eq!(stored(), 10);
    // One task log per task submitted.
    assert_eq!(files(&res.join("slurm"), "out").len(), 10);
    let j = answer(&res);
    assert_eq!(j["evaluations"].as_u64(), Some(5), "{j}");
}

#[test]
fn ctrl_c_of_a_driver_cancels_its_jobs_and_says_so() {
    cluster();
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path();
    let file = tiny(root, "int", 0.6, "throttle = 1\n");
    let (out, cache) = (root.join("out"), root.join("cache"));
    let res = out.join("int");
    let mut args = calibrate_args(
        file.to_str().unwrap(),
        out.to_str().unwrap(),
        cache.to_str().unwrap(),
    );
    args.extend(["--executor", "slurm"]);
    let child = spawn(&args);
    until("the first array", || !arrays(&res).is_empty());
    let id = arrays(&res)[0]["job_id"].as_str().unwrap().to_string();
    let ok = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(ok.success());
    let (code, stderr) = finish(child);
    assert_eq!(code, 130, "{stderr}");
    assert!(
        stderr.contains(&format!("cancelled Slurm jobs {id} (scancel)")),
        "{stderr}"
    );
    until("the array gone from the queue", || !queued(&id));

    // With --detach the jobs are left running, and a resumed driver picks them up.
    let mut args = calibrate_args(
        file.to_str().unwrap(),
        out.to_str().unwrap(),
        cache.to_str().unwrap(),
    );
    args.extend(["--executor", "slurm", "--detach"]);
    let child = spawn(&args);
    until("a second array", || arrays(&res).len() >= 2);
    let id = arrays(&res)[1]["job_id"].as_str().unwrap().to_string();
    let ok = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(ok.success());
    let (code, stderr) = finish(child);
    assert_eq!(code, 130, "{stderr}");
    assert!(
        stderr.contains(&format!("--detach: Slurm jobs {id} left running")),
        "{stderr}"
    );
    assert!(queued(&id), "still in the queue");
    args.pop();
    args.push("--resume");
    let (code, _, stderr) = drumcal(&args);
    assert_eq!(code, 0, "{stderr}");
    assert!(
        stderr.contains(&format!("re-attaching to job arrays {id}")),
        "{stderr}"
    );
}

#[test]
fn a_study_through_slurm_writes_the_local_summary() {
    cluster();
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("grid.toml");
    std::fs::write(
        &p,
        "moisture = [\"dry\"]\nfill = [0.01]\nrpm = [60.0, 40.0]\ngeometry = [\"0L+0I\"]\n\
         revolutions = 2\n[executor]\npoll_s = 0.3\n",
    )
    .unwrap();
    let cache = dir.path().join("cache");
    let run = |out: &str, extra: &[&str]| {
        let out = dir.path().join(out);
        let mut args = vec![
            "study",
            p.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--cache",
            cache.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        let (code, _, stderr) = drumcal(&args);
        assert_eq!(code, 0, "{stderr}");
        (out, stderr)
    };
    let (local, _) = run("local", &[]);
    let (slurm, stderr) = run("slurm", &["--executor", "slurm"]);
    let csv = |d: &Path| std::fs::read_to_string(d.join("grid/summary.csv")).unwrap();
    assert_eq!(csv(&local), csv(&slurm), "{stderr}");
    assert_eq!(csv(&slurm).lines().count(), 3);
    let a = arrays(&slurm.join("grid"));
    assert_eq!(a.len(), 1, "both runs in one array: {a:?}");
    assert!(
        stderr.contains("complete, skipped"),
        "the study's own pass finds the runs done: {stderr}"
    );
}

#[test]
fn a_dry_run_prints_the_script_and_submits_nothing_and_bad_settings_name_their_key() {
    cluster();
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path();
    let file = tiny(
        root,
        "dry",
        0.2,
        "partition = \"debug\"\nthrottle = 3\nprelude = [\"echo prelude-ran\"]\n",
    );
    let out = root.join("out");
    let cache = root.join("cache");
    let mut args = calibrate_args(
        file.to_str().unwrap(),
        out.to_str().unwrap(),
        cache.to_str().unwrap(),
    );
    args.extend(["--executor", "slurm", "--dry-run"]);
    let (code, stdout, stderr) = drumcal(&args);
    assert_eq!(code, 0, "{stderr}");
    for part in [
        "#SBATCH --partition=debug",
        "#SBATCH --array=0-5%3",
        "echo prelude-ran",
        "task ",
    ] {
        assert!(stdout.contains(part), "{part:?} in {stdout}");
    }
    assert!(stderr.contains("nothing submitted"), "{stderr}");
    assert!(!out.exists() && !cache.exists(), "nothing written");
    // A study's dry run too.
    let p = root.join("grid.toml");
    std::fs::write(
        &p,
        "moisture = [\"dry\"]\nfill = [0.01]\nrpm = [60.0, 40.0]\ngeometry = [\"0L+0I\"]\n\
         revolutions = 2\n[executor]\nkind = \"slurm\"\nthrottle = 1\n",
    )
    .unwrap();
    let (code, stdout, stderr) = drumcal(&[
        "study",
        p.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--dry-run",
    ]);
    assert_eq!(code, 0, "{stderr}");
    assert!(stdout.contains("#SBATCH --array=0-1%1"), "{stdout}");
    assert!(!out.exists());

    // Bad values: exit 2, naming the key; a partition the cluster does not have, too.
    for (lines, key) in [
        ("kind = \"pbs\"\n", "kind"),
        ("throttle = 0\n", "throttle"),
        ("time = \"4h\"\n", "time"),
        ("colour = 1\n", "colour"),
        ("partition = \"nope\"\n", "partition"),
    ] {
        let file = tiny(root, "bad", 0.2, lines);
        let (code, _, stderr) = drumcal(&[
            "calibrate",
            file.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--cache",
            cache.to_str().unwrap(),
            "--executor",
            "slurm",
        ]);
        assert_eq!(code, 2, "{lines}: {stderr}");
        assert!(stderr.contains(key), "{key} in {stderr}");
    }
    assert!(
        !out.join("bad/evaluations").exists()
            || std::fs::read_dir(out.join("bad/evaluations"))
                .unwrap()
                .next()
                .is_none(),
        "nothing simulated"
    );
    // --executor takes local or slurm only.
    let (code, _, stderr) = drumcal(&["calibrate", file.to_str().unwrap(), "--executor", "pbs"]);
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains("local or slurm"), "{stderr}");
}

#[test]
fn a_task_that_keeps_failing_is_scored_as_a_failed_run_and_the_search_goes_on() {
    cluster();
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path();
    // The first task of every array dies in its prelude, before drumcal starts, each time.
    let file = tiny(
        root,
        "dies",
        0.2,
        "retries = 1\nprelude = ['[ \"$SLURM_ARRAY_TASK_ID\" = 0 ] && exit 3']\n",
    );
    let (out, cache) = (root.join("out"), root.join("cache"));
    let mut args = calibrate_args(
        file.to_str().unwrap(),
        out.to_str().unwrap(),
        cache.to_str().unwrap(),
    );
    args.extend(["--executor", "slurm"]);
    let (code, _, stderr) = drumcal(&args);
    // The best evaluation has no failed point: the fit is made.
    assert_eq!(code, 0, "{stderr}");
    assert!(
        stderr.contains("no result after 2 submissions to Slurm"),
        "{stderr}"
    );
    assert!(stderr.contains("submitting it again (2 of 2)"), "{stderr}");
    let res = out.join("dies");
    let log = std::fs::read_to_string(res.join("evaluations.jsonl")).unwrap();
    let evals: Vec<serde_json::Value> = log
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    // The whole budget: the search went on past the failed points.
    assert_eq!(evals.len(), 5, "{log}");
    let failed: Vec<u64> = evals
        .iter()
        .filter(|e| !e["errors"].as_array().unwrap().is_empty())
        .map(|e| e["index"].as_u64().unwrap())
        .collect();
    // The design's first evaluation and both Nelder-Mead ones each lost one point.
    assert_eq!(failed, [1, 4, 5], "{log}");
    for e in evals
        .iter()
        .filter(|e| failed.contains(&e["index"].as_u64().unwrap()))
    {
        assert_eq!(e["errors"].as_array().unwrap().len(), 1, "{e}");
        assert!(
            e["score_deg"].as_f64().unwrap() > 45.0,
            "the penalty in it: {e}"
        );
    }
    assert!(log.contains("no result after 2 submissions"), "{log}");
    assert!(log.contains("FAILED"), "the task's state: {log}");
    // Each array's first task submitted again alone.
    let sizes: Vec<usize> = arrays(&res)
        .iter()
        .map(|a| a["keys"].as_array().unwrap().len())
        .collect();
    assert_eq!(sizes, [6, 1, 2, 1, 2, 1]);
    // A failed task stores nothing: a later run asks for it again.
    assert_eq!(files(&res.join("evaluations"), "json").len(), 7);
}

#[test]
fn a_task_that_cannot_write_its_result_stops_the_run_as_a_local_write_failure_does() {
    cluster();
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path();
    let file = tiny(root, "nowrite", 0.2, "");
    let (out, cache) = (root.join("out"), root.join("cache"));
    let local = calibrate_args(
        file.to_str().unwrap(),
        out.to_str().unwrap(),
        cache.to_str().unwrap(),
    );
    let (code, _, stderr) = drumcal(&local);
    assert_eq!(code, 0, "{stderr}");
    let store = out.join("nowrite/evaluations");
    let entries = || files(&store, "json");
    let before = entries();
    // One entry replaced by a folder: writing it again (a rename onto it) fails, as on a full
    // disk, while the search asks for it.
    let blocked = before[0].clone();
    std::fs::remove_file(&blocked).unwrap();
    let _ = std::fs::remove_file(blocked.with_extension("png"));
    std::fs::create_dir_all(blocked.join("in_the_way")).unwrap();
    let (local_code, _, local_err) = drumcal(&local);
    assert_ne!(local_code, 0, "{local_err}");
    let mut slurm = local.clone();
    slurm.extend(["--executor", "slurm"]);
    let (code, _, stderr) = drumcal(&slurm);
    // The same stop as the local run's: not a failed run scored with the penalty.
    assert_eq!(code, local_code, "{stderr}");
    let name = blocked.file_name().unwrap().to_str().unwrap();
    assert!(stderr.contains(name), "names the file: {stderr}");
    assert!(stderr.contains("could not write it"), "{stderr}");
    assert!(!stderr.contains("scored as a failed run"), "{stderr}");
    // Submitted once, not again; everything else stored is kept.
    let sizes: Vec<usize> = arrays(&out.join("nowrite"))
        .iter()
        .map(|a| a["keys"].as_array().unwrap().len())
        .collect();
    assert_eq!(sizes, [1], "{stderr}");
    assert_eq!(entries().len(), before.len() - 1);
}
