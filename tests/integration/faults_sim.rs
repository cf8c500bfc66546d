//! simulate / study / analyze under faults (issue 28): whole files replaced atomically, one
//! run per folder, sealed checkpoints and summaries, cached beds checked, and messages that
//! name the culprit with exit 2 for bad input.

use std::io::BufRead;
use std::path::{Path, PathBuf};

use super::drumcal;
use drumcal::config::material::MaterialFile;
use drumcal::drum::auto_dt;
use drumcal::drum::fill;
use drumcal::drum::geometry::DrumGeometry;

/// A 40-particle run of 0.3 s (about 0.4 s of wall time once its bed is cached).
const SMALL: &str = "[drum]\nconfiguration = \"4L+0I\"\ndiameter_m = 0.12\nlength_m = 0.03\n\
    [operating]\nparticles = 40\nrpm = 30\n[run]\nseconds = 0.3\n\
    [output]\ntimeseries_interval = 0.01\n";

struct Case {
    dir: tempfile::TempDir,
    scen: PathBuf,
}

impl Case {
    fn new(scenario: &str) -> Case {
        let dir = tempfile::tempdir().unwrap();
        let scen = dir.path().join("small.toml");
        std::fs::write(&scen, scenario).unwrap();
        Case { dir, scen }
    }

    fn path(&self, name: &str) -> PathBuf {
        self.dir.path().join(name)
    }

    /// `simulate` into `out` (a name in the case's folder, or a path): (exit code, stderr).
    fn simulate(&self, out: &Path, extra: &[&str]) -> (i32, String) {
        let cache = self.path("cache");
        let mut args = vec![
            "simulate",
            self.scen.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--cache",
            cache.to_str().unwrap(),
            "--checkpoint-interval",
            "0.12",
        ];
        args.extend_from_slice(extra);
        let (code, _, stderr) = drumcal(&args);
        (code, stderr)
    }
}

fn json(p: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

fn temporaries(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains(".tmp"))
        .collect()
}

#[test]
fn an_edited_checkpoint_is_discarded_and_an_edited_summary_does_not_skip_the_run() {
    let c = Case::new(SMALL);
    let a = c.path("a");
    let (code, stderr) = c.simulate(&a, &[]);
    assert_eq!(code, 0, "{stderr}");
    let whole = json(&a.join("summary.json"));
    // As if killed after the last checkpoint, then `time = 100` edited into it: once taken
    // as a complete run (0 steps).
    std::fs::remove_file(a.join("summary.json")).unwrap();
    let cp = a.join("checkpoint.json");
    let mut v = json(&cp);
    v["world"]["time"] = serde_json::json!(100.0);
    std::fs::write(&cp, serde_json::to_vec(&v).unwrap()).unwrap();
    let (code, stderr) = c.simulate(&a, &["--resume"]);
    assert_eq!(code, 0, "{stderr}");
    assert!(
        stderr.contains("checkpoint.json does not match its checksum")
            && stderr.contains("starts afresh"),
        "{stderr}"
    );
    let s = json(&a.join("summary.json"));
    assert_eq!(s["total_steps"], whole["total_steps"], "{s}");
    assert!(s.get("resumed_from_s").is_none(), "{s}");
    // A summary edited by hand to look complete (the run itself is not) is not trusted:
    // `--resume` continues the run instead of saying there is nothing to resume.
    let mut forged = json(&a.join("summary.json"));
    forged["total_simulated_s"] = serde_json::json!(1.0);
    std::fs::write(a.join("summary.json"), serde_json::to_vec(&forged).unwrap()).unwrap();
    let (code, stderr) = c.simulate(&a, &["--resume"]);
    assert_eq!(code, 0, "{stderr}");
    assert!(
        !stderr.contains("nothing to resume") && stderr.contains("resuming at t = 0.24"),
        "{stderr}"
    );
    // The summary it writes is sealed again: now the run counts as complete.
    let (_, stderr) = c.simulate(&a, &["--resume"]);
    assert!(stderr.contains("nothing to resume"), "{stderr}");
}

#[test]
fn a_folder_in_use_is_refused_naming_the_other_process() {
    let c = Case::new(SMALL);
    let a = c.path("a");
    std::fs::create_dir_all(&a).unwrap();
    // pid 1 is alive on every system: a live run holding the folder.
    std::fs::write(a.join(".drumcal.lock"), "1\nsimulate other.toml\n").unwrap();
    let (code, stderr) = c.simulate(&a, &[]);
    assert_eq!(code, 2, "{stderr}");
    assert!(
        stderr.contains("in use by another drumcal run (pid 1, simulate other.toml)"),
        "{stderr}"
    );
    assert!(!a.join("timeseries.csv").exists(), "nothing written");
    // A lock left by a dead process is taken over, and released at the end.
    std::fs::write(a.join(".drumcal.lock"), "4294967\nsimulate killed.toml\n").unwrap();
    let (code, stderr) = c.simulate(&a, &[]);
    assert_eq!(code, 0, "{stderr}");
    assert!(!a.join(".drumcal.lock").exists());
    // analyze writes into the run folder: refused the same way.
    std::fs::write(a.join(".drumcal.lock"), "1\nsimulate other.toml\n").unwrap();
    let (code, _, stderr) = drumcal(&["analyze", a.to_str().unwrap()]);
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains("pid 1"), "{stderr}");
    // A study's folder.
    let study = c.path("s.toml");
    std::fs::write(
        &study,
        "moisture = [\"dry\"]\nfill = [0.01]\nrpm = [60.0]\ngeometry = [\"0L+0I\"]\nrevolutions = 2\n",
    )
    .unwrap();
    let out = c.path("results");
    std::fs::create_dir_all(out.join("s")).unwrap();
    std::fs::write(out.join("s/.drumcal.lock"), "1\nstudy s.toml\n").unwrap();
    let (code, _, stderr) = drumcal(&[
        "study",
        study.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains("pid 1, study s.toml"), "{stderr}");
}

#[test]
fn temporaries_of_a_killed_run_are_swept_and_none_are_left() {
    let c = Case::new(SMALL);
    let a = c.path("a");
    std::fs::create_dir_all(&a).unwrap();
    // A temporary of a dead process (a pid beyond pid_max).
    std::fs::write(a.join(".summary.json.tmp4294967"), "half").unwrap();
    let (code, stderr) = c.simulate(&a, &[]);
    assert_eq!(code, 0, "{stderr}");
    assert!(temporaries(&a).is_empty(), "{:?}", temporaries(&a));
    assert!(temporaries(&c.path("cache")).is_empty());
}

#[test]
fn resume_without_its_time_series_names_the_missing_file() {
    let c = Case::new(SMALL);
    let a = c.path("a");
    let (code, stderr) = c.simulate(&a, &[]);
    assert_eq!(code, 0, "{stderr}");
    std::fs::remove_file(a.join("summary.json")).unwrap();
    std::fs::remove_file(a.join("timeseries.csv")).unwrap();
    let (code, stderr) = c.simulate(&a, &["--resume"]);
    assert_eq!(code, 2, "{stderr}");
    assert!(
        stderr.contains("timeseries.csv is missing") && stderr.contains("without --resume"),
        "{stderr}"
    );
    // The checkpoint is kept for when the file is put back.
    assert!(a.join("checkpoint.json").exists());
}

#[test]
fn bad_output_folders_and_values_exit_2_naming_them() {
    let c = Case::new(SMALL);
    // --out a file.
    let f = c.path("afile");
    std::fs::write(&f, "x").unwrap();
    let (code, stderr) = c.simulate(&f, &[]);
    assert_eq!(code, 2, "{stderr}");
    assert!(
        stderr.contains("afile") && stderr.contains("is a file"),
        "{stderr}"
    );
    // study --out a file.
    let study = c.path("s.toml");
    std::fs::write(
        &study,
        "moisture = [\"dry\"]\nfill = [0.01]\nrpm = [60.0]\ngeometry = [\"0L+0I\"]\nrevolutions = 2\n",
    )
    .unwrap();
    let (code, _, stderr) = drumcal(&[
        "study",
        study.to_str().unwrap(),
        "--out",
        f.to_str().unwrap(),
    ]);
    assert_eq!(code, 2, "{stderr}");
    assert!(
        stderr.contains("afile") && stderr.contains("is a file") && !stderr.contains("os error 20"),
        "{stderr}"
    );
    // A study whose file leaves the grid empty names the file and the key, not the flags.
    std::fs::write(
        &study,
        "moisture = [\"dry\"]\nfill = []\nrpm = [60.0]\ngeometry = [\"0L+0I\"]\nrevolutions = 2\n",
    )
    .unwrap();
    let out = c.path("results");
    let (code, _, stderr) = drumcal(&[
        "study",
        study.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 2, "{stderr}");
    assert!(
        stderr.contains("s.toml") && stderr.contains("fill = []") && !stderr.contains("--fill"),
        "{stderr}"
    );
    // A time step that blows up: the stable one is named.
    let (code, stderr) = c.simulate(&c.path("dt"), &["--dt", "1"]);
    assert_eq!(code, 2, "{stderr}");
    assert!(
        stderr.contains("dt = 1 s") && stderr.contains("stable step") && stderr.contains("--dt"),
        "{stderr}"
    );
    // The step it suggests is accepted.
    let stable = stderr
        .split("give dt <= ")
        .nth(1)
        .and_then(|r| r.split_whitespace().next())
        .unwrap_or_else(|| panic!("{stderr}"));
    let flags = drumcal::config::scenario::Overrides {
        dt: Some(stable.parse().unwrap()),
        ..Default::default()
    };
    let s = drumcal::config::scenario::Scenario::load(Some(&c.scen), &flags).unwrap();
    drumcal::simulation::check_dt(&s).unwrap();
    // A drum 5 mm long: the length is named, with the smallest that holds a layer.
    let short = c.path("short.toml");
    std::fs::write(&short, SMALL.replace("length_m = 0.03", "length_m = 0.005")).unwrap();
    let (code, _, stderr) = drumcal(&[
        "simulate",
        short.to_str().unwrap(),
        "--out",
        c.path("short").to_str().unwrap(),
    ]);
    assert_eq!(code, 2, "{stderr}");
    assert!(
        stderr.contains("[drum] length_m = 0.005") && !stderr.contains("does not fit"),
        "{stderr}"
    );
    let min: f64 = stderr
        .split("give length_m = ")
        .nth(1)
        .and_then(|r| r.split_whitespace().next())
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("{stderr}"));
    // That length is accepted (the scenario loads and fills).
    let ok = SMALL
        .replace("length_m = 0.03", &format!("length_m = {min}"))
        .replace("particles = 40", "particles = 10");
    let s = drumcal::config::parse_toml::<drumcal::config::scenario::ScenarioFile>(&ok, "t")
        .and_then(|f| f.resolve("t", Path::new(".")))
        .unwrap();
    fill::place(&s.geometry, &s.material, s.particles, 1).unwrap();
    // A duration whose step count is absurd is refused naming the flag.
    let (code, stderr) = c.simulate(&c.path("long"), &["--seconds", "1e12"]);
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains("--seconds 1000000000000"), "{stderr}");
    let (code, stderr) = c.simulate(&c.path("long"), &["--revolutions", "1e12"]);
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains("--revolutions"), "{stderr}");
}

#[test]
fn a_run_longer_than_a_day_is_announced_with_its_cost() {
    let c = Case::new(SMALL);
    // 1e6 s of 40 particles: 3.7e10 steps, about 17 days at 1e6 particle-steps/s.
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_drumcal"))
        .args([
            "simulate",
            c.scen.to_str().unwrap(),
            "--out",
            c.path("long").to_str().unwrap(),
            "--cache",
            c.path("cache").to_str().unwrap(),
            "--seconds",
            "1e6",
        ])
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let stderr = child.stderr.take().unwrap();
    let mut seen = String::new();
    for line in std::io::BufReader::new(stderr).lines() {
        let line = line.unwrap();
        seen.push_str(&line);
        seen.push('\n');
        if line.contains("warning") || line.starts_with("simulate:") {
            break;
        }
    }
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(
        seen.contains("warning: this run is expected to take about") && seen.contains("days"),
        "{seen}"
    );
}

/// A hard link to `path` holding "old": a writer that writes in place changes it, one that
/// writes a temporary and renames it over `path` leaves it.
fn witness(path: &Path) -> PathBuf {
    let w = path.with_extension("witness");
    std::fs::write(&w, "old").unwrap();
    std::fs::hard_link(&w, path).unwrap();
    w
}

#[test]
fn output_files_are_replaced_whole_not_written_in_place() {
    let d = tempfile::tempdir().unwrap();
    let pvd = d.path().join("particles.pvd");
    let w1 = witness(&pvd);
    drumcal::output::vtk::write_collection_pvd(&pvd, &[(0.0, "particles_00000.vtp".into())])
        .unwrap();
    let vtp = d.path().join("particles_00000.vtp");
    let w2 = witness(&vtp);
    let frame = drumcal::output::vtk::ParticleFrame {
        time_s: 0.0,
        ids: vec![0],
        positions: vec![[0.0; 3]],
        radii: vec![0.005],
        velocities: vec![[0.0; 3]],
        angular_velocities: vec![[0.0; 3]],
        materials: vec![0],
    };
    drumcal::output::vtk::write_particles_vtp(&vtp, &frame).unwrap();
    let png = d.path().join("frame_00000.png");
    let w3 = witness(&png);
    let meta = drumcal::render::FrameMeta {
        pixel_scale: 100.0,
        centre_px: [2.0, 2.0],
        drum_radius_px: 1.5,
        width: 4,
        height: 4,
        time_s: 0.0,
        rotation_angle_rad: 0.0,
    };
    drumcal::render::write_frame(&png, &image::RgbImage::new(4, 4), &meta).unwrap();
    for (w, p) in [(w1, pvd), (w2, vtp), (w3, png)] {
        assert_eq!(
            std::fs::read_to_string(&w).unwrap(),
            "old",
            "{}",
            p.display()
        );
        assert!(std::fs::metadata(&p).unwrap().len() > 3, "{}", p.display());
    }
    assert!(temporaries(d.path()).is_empty());
}

#[test]
fn a_corrupted_or_impossible_cached_bed_is_settled_again_with_a_note() {
    let g = DrumGeometry::configuration("0L+0I", 0.12, 0.04, 0.0, 18.0).unwrap();
    let m = MaterialFile::builtin("dry").unwrap();
    let dt = auto_dt(&g, &m, None);
    let dir = tempfile::tempdir().unwrap();
    let a = fill::settled_bed(&g, &m, 30, 3, dt, Some(dir.path()), |_| {}).unwrap();
    assert!(a.note.is_none());
    let file = dir
        .path()
        .join(format!("bed-{}.json", fill::bed_key(&g, &m, 30, 3, dt)));
    // Edited by hand: its checksum no longer matches.
    let mut v = json(&file);
    v["positions"][0][0] = serde_json::json!(0.001);
    std::fs::write(&file, serde_json::to_vec(&v).unwrap()).unwrap();
    let b = fill::settled_bed(&g, &m, 30, 3, dt, Some(dir.path()), |_| {}).unwrap();
    let note = b.note.clone().unwrap();
    assert!(
        note.contains(&file.display().to_string()) && note.contains("checksum"),
        "{note}"
    );
    assert_eq!(b.positions, a.positions);
    // Sealed, but with a particle outside the drum (once blamed on the time step).
    let mut bad = a.clone();
    bad.positions[0] = [0.5, 0.0, 0.02];
    std::fs::write(&file, drumcal::output::safe::seal(&bad).unwrap()).unwrap();
    let c = fill::settled_bed(&g, &m, 30, 3, dt, Some(dir.path()), |_| {}).unwrap();
    let note = c.note.clone().unwrap();
    assert!(note.contains("outside the drum"), "{note}");
    assert_eq!(c.positions, a.positions);
    // The file was rewritten: the next call loads it quietly.
    let d = fill::settled_bed(&g, &m, 30, 3, dt, Some(dir.path()), |_| {}).unwrap();
    assert!(d.note.is_none());
}

#[test]
fn an_output_folder_under_a_read_only_one_exits_2_naming_it() {
    use std::os::unix::fs::PermissionsExt;
    let c = Case::new(SMALL);
    let ro = c.path("ro");
    std::fs::create_dir(&ro).unwrap();
    std::fs::set_permissions(&ro, std::fs::Permissions::from_mode(0o555)).unwrap();
    // Root writes anyway: nothing to check there.
    if std::fs::write(ro.join("probe"), "x").is_ok() {
        return;
    }
    let (code, stderr) = c.simulate(&ro.join("x"), &[]);
    std::fs::set_permissions(&ro, std::fs::Permissions::from_mode(0o755)).unwrap();
    assert_eq!(code, 2, "{stderr}");
    assert!(
        stderr.contains("ro/x") && stderr.contains("give --out a folder you can write"),
        "{stderr}"
    );
}

#[test]
fn a_full_disk_at_the_end_names_the_file_keeps_the_checkpoint_and_leaves_no_temporary() {
    use drumcal::simulation::{Event, SimulateOptions, simulate};
    if !Path::new("/dev/full").exists() {
        return;
    }
    let c = Case::new(SMALL);
    let out = c.path("a");
    let s = drumcal::config::scenario::Scenario::load(Some(&c.scen), &Default::default()).unwrap();
    let opts = SimulateOptions {
        out: out.clone(),
        cache: c.path("cache"),
        resume: false,
        checkpoint_interval: 0.12,
    };
    // Once the run steps (after the sweep of old temporaries), the summary's temporary is
    // made a link to /dev/full: its write fails with "No space left on device".
    let tmp = drumcal::output::safe::temporary_of(&out.join("summary.json"));
    let e = simulate(&s, &opts, &mut |e| {
        if let Event::Running { .. } = e {
            std::os::unix::fs::symlink("/dev/full", &tmp).unwrap();
        }
    })
    .unwrap_err();
    let msg = e.to_string();
    assert!(
        msg.contains("is full") && msg.contains("summary.json"),
        "{msg}"
    );
    assert!(!e.is_bad_input());
    assert!(!out.join("summary.json").exists());
    assert!(temporaries(&out).is_empty(), "{:?}", temporaries(&out));
    // What was computed is kept: the run continues from its last checkpoint.
    let again = SimulateOptions {
        resume: true,
        ..opts
    };
    let mut resumed = None;
    simulate(&s, &again, &mut |e| {
        if let Event::Resuming { t, .. } = e {
            resumed = Some(t);
        }
    })
    .unwrap();
    assert!((resumed.unwrap() - 0.24).abs() < 1e-3, "{resumed:?}");
    assert!(drumcal::drum::session::finished(&out));
}
