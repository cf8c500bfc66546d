//! The binary end to end: exit codes, JSON shapes, errors that name the input.

use super::{drumcal, simulate_in};
use std::path::Path;

use drumcal::vision::synthetic::{BedSurface, DrumScene, Effects, bed_photo};

#[test]
fn verify_json_has_exactly_the_documented_keys() {
    let (code, stdout, _) = drumcal(&["verify", "--json", "--only", "incline"]);
    assert_eq!(code, 0);
    let v: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();
    let obj = v.as_object().unwrap();
    assert_eq!(obj.keys().collect::<Vec<_>>(), ["checks"]);
    let check = v["checks"][0].as_object().unwrap();
    let mut keys: Vec<&str> = check.keys().map(|k| k.as_str()).collect();
    keys.sort();
    assert_eq!(
        keys,
        [
            "name",
            "pass",
            "quantity",
            "reference",
            "rel_error",
            "simulated",
            "tolerance"
        ]
    );
    let (code, _, stderr) = drumcal(&["verify", "--only", "nothing_like_this"]);
    assert_eq!(code, 2);
    assert!(stderr.contains("nothing_like_this"), "{stderr}");
    assert!(
        stderr.contains("damping (co3)"),
        "the groups and their checks: {stderr}"
    );
    // A check's own name selects its group.
    let (code, stdout, _) = drumcal(&["verify", "--json", "--only", "co5"]);
    assert_eq!(code, 0);
    let v: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();
    let names: Vec<&str> = v["checks"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["name"].as_str().unwrap())
        .collect();
    assert!(
        !names.is_empty() && names.iter().all(|n| n.starts_with("co5")),
        "{names:?}"
    );
}

#[test]
fn measure_repose_on_photos_with_a_bad_one() {
    let dir = tempfile::tempdir().unwrap();
    let scene = DrumScene::centred(500, 500);
    let surface = BedSurface {
        angle_deg: 30.0,
        fill_fraction: 0.3,
        ..Default::default()
    };
    for k in 0..3 {
        let (img, _) = bed_photo(&scene, &surface, &Effects::default(), 40 + k);
        img.save(dir.path().join(format!("p{k}.png"))).unwrap();
    }
    std::fs::write(dir.path().join("broken.png"), b"not a png").unwrap();
    let c = format!("{},{}", scene.circle.cx, scene.circle.cy);
    let r = scene.circle.radius.to_string();
    let folder = dir.path().to_str().unwrap();
    let (code, stdout, stderr) = drumcal(&[
        "measure",
        "repose",
        folder,
        "--drum-center",
        &c,
        "--drum-radius",
        &r,
        "--json",
    ]);
    assert_eq!(code, 2, "a photo that is not an image is bad input: exit 2");
    assert!(stderr.contains("broken.png"), "{stderr}");
    let v: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();
    assert_eq!(v["images"].as_array().unwrap().len(), 3);
    let mean = v["mean_deg"].as_f64().unwrap();
    assert!((mean - 30.0).abs() < 0.5, "{mean}");
    // Only bad photos: the table is not printed empty, and the error says none was measured.
    let bad = tempfile::tempdir().unwrap();
    std::fs::write(bad.path().join("broken.png"), b"not a png").unwrap();
    std::fs::write(bad.path().join("empty.png"), b"").unwrap();
    let (code, stdout, stderr) = drumcal(&[
        "measure",
        "repose",
        bad.path().to_str().unwrap(),
        "--drum-center",
        &c,
        "--drum-radius",
        &r,
    ]);
    assert_eq!(code, 2, "{stderr}");
    assert!(stdout.trim().is_empty(), "{stdout}");
    assert!(
        stderr.contains("broken.png")
            && stderr.contains("empty.png")
            && stderr.contains("2 of 2 photos cannot be used as given")
            && stderr.contains("nothing is reported"),
        "{stderr}"
    );
}

#[test]
fn a_negative_flag_value_is_named_not_taken_for_a_flag() {
    for (flag, value, says) in [
        (
            "--fill",
            "-0.1",
            "--fill -0.1: give the fill level as a fraction in (0, 1)",
        ),
        ("--rpm", "-5", "--rpm -5: give the drum speed in rpm"),
        ("--seconds", "-1", "--seconds -1: give a positive duration"),
    ] {
        let mut args = vec!["simulate", "--drum", "0L+0I", "--fill", "0.1", "--rpm", "5"];
        args.extend(["--seconds", "1"]);
        let k = args.iter().position(|a| *a == flag).unwrap();
        args[k + 1] = value;
        let (code, _, stderr) = drumcal(&args);
        assert_eq!(code, 2, "{flag} {value}: {stderr}");
        assert!(
            stderr.contains(says) && !stderr.contains("unexpected argument"),
            "{stderr}"
        );
    }
}

#[test]
fn a_manifest_without_a_drum_length_is_an_error_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let m = dir.path().join("m.toml");
    std::fs::write(
        &m,
        "[drum]\nconfiguration = \"0L+0I\"\ndiameter_m = 0.2\n[photos]\nfiles = [\"a.png\"]\n\
         [operating_point]\nmaterial = \"beech\"\nmoisture_percent = 0\nfill_percent = 15\n\
         speed_rpm = 5\n[measured]\nangle_mean_deg = 30.0\n",
    )
    .unwrap();
    let c = dir.path().join("c.toml");
    std::fs::write(
        &c,
        "material = \"dry\"\n[[experiment]]\nmanifest = \"m.toml\"\n[parameters]\n\
         sliding_friction_pp = { min = 0.1, max = 0.8 }\n",
    )
    .unwrap();
    let (code, _, stderr) = drumcal(&["calibrate", c.to_str().unwrap()]);
    assert_eq!(code, 2, "{stderr}");
    assert!(
        stderr.contains("m.toml") && stderr.contains("length_m is missing"),
        "{stderr}"
    );
}

#[test]
fn bad_scenario_input_exits_2_naming_the_field() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("s.toml");
    std::fs::write(&p, "[operating]\nfill = 0.1\nrpm = 5\n[run]\nseconds = 1\n[drum]\nconfiguration = \"12L+2I\"\n").unwrap();
    let (code, _, stderr) = drumcal(&["simulate", p.to_str().unwrap()]);
    assert_eq!(code, 2, "{stderr}");
    assert!(
        stderr.contains("s.toml") && stderr.contains("12L+2I"),
        "{stderr}"
    );
    let (code, _, stderr) =
        drumcal(&["simulate", "--drum", "0L+0I", "--fill", "0.1", "--rpm", "5"]);
    assert_eq!(code, 2);
    assert!(stderr.contains("revolutions or seconds"), "{stderr}");
    let (code, _, stderr) = drumcal(&[
        "simulate",
        p.to_str().unwrap(),
        "--drum",
        "0L+0I",
        "--progress-interval=-1",
    ]);
    assert_eq!(code, 2);
    assert!(stderr.contains("--progress-interval -1"), "{stderr}");
}

#[test]
fn measure_discharge_needs_its_drum_and_fails_when_no_lifter_discharges() {
    let dir = tempfile::tempdir().unwrap();
    let scene = DrumScene::centred(300, 300);
    let (img, _) = bed_photo(&scene, &BedSurface::default(), &Effects::default(), 7);
    let photo = dir.path().join("plain.png");
    img.save(&photo).unwrap();
    let c = format!("{},{}", scene.circle.cx, scene.circle.cy);
    let r = scene.circle.radius.to_string();
    let args = [
        "measure",
        "discharge",
        photo.to_str().unwrap(),
        "--rpm",
        "5",
        "--frame-rate",
        "10",
        "--drum-center",
        &c,
        "--drum-radius",
        &r,
    ];
    // No drum given: no silent default geometry.
    let (code, _, stderr) = drumcal(&args);
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains("--configuration"), "{stderr}");
    // A plain drum's photo has no discharge: a failed measurement, not a success.
    let mut with_drum = args.to_vec();
    with_drum.extend(["--configuration", "10L+0I"]);
    let (code, stdout, stderr) = drumcal(&with_drum);
    assert_eq!(code, 1, "{stderr}");
    assert!(stdout.trim().is_empty(), "no empty table: {stdout}");
    assert!(
        stderr.contains("no lifter was seen discharging") && stderr.contains("10 lifters"),
        "{stderr}"
    );
    // Without the circle's flags the rim is detected, and the command says where (before it
    // reports that nothing discharged).
    let detect: Vec<&str> = with_drum
        .iter()
        .copied()
        .filter(|a| !a.starts_with("--drum-") && *a != c.as_str() && *a != r.as_str())
        .collect();
    let (code, _, stderr) = drumcal(&detect);
    assert_eq!(code, 1, "{stderr}");
    let (centre, radius) = suggested_circle(&stderr);
    assert!(
        stderr.contains("drum circle detected from the rim in 1 photos")
            && (centre[0] - scene.circle.cx).hypot(centre[1] - scene.circle.cy) < 1.0
            && (radius - scene.circle.radius).abs() < 1.0,
        "{stderr}"
    );
    // A missing photo is bad input, named.
    let missing = dir.path().join("nope.png");
    let mut gone = with_drum.clone();
    gone[2] = missing.to_str().unwrap();
    let (code, _, stderr) = drumcal(&gone);
    assert_eq!(code, 2, "{stderr}");
    assert!(
        stderr.contains("nope.png") && stderr.contains("does not exist"),
        "{stderr}"
    );
}

#[test]
fn simulate_resumes_from_its_checkpoint_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let scen = dir.path().join("small.toml");
    std::fs::write(
        &scen,
        "[drum]\nconfiguration = \"4L+0I\"\ndiameter_m = 0.12\nlength_m = 0.03\n\
         [operating]\nparticles = 40\nrpm = 30\n[run]\nseconds = 0.3\n\
         [output]\nsnapshot_interval = 0.1\nframe_interval = 0.1\ntimeseries_interval = 0.01\nframe_size = 64\n",
    )
    .unwrap();
    let cache = dir.path().join("cache");
    let run = |out: &str, extra: &[&str]| {
        let out = dir.path().join(out);
        let mut args = vec![
            "simulate",
            scen.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--cache",
            cache.to_str().unwrap(),
            "--checkpoint-interval",
            "0.12",
        ];
        args.extend_from_slice(extra);
        let (code, _, stderr) = drumcal(&args);
        assert_eq!(code, 0, "{stderr}");
        (out, stderr)
    };
    let (a, quiet) = run("a", &[]);
    assert!(
        !quiet.contains("simulate: t ="),
        "a short run logs no line: {quiet}"
    );
    // As if killed after its last checkpoint (t = 0.24 s), before the end: no summary yet.
    // Resuming recomputes 0.24..0.3 s.
    std::fs::remove_file(a.join("summary.json")).unwrap();
    // An unfinished run cannot be analysed (its analysis would pass for the whole run's).
    let (code, _, stderr) = drumcal(&["analyze", a.to_str().unwrap()]);
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains("not a finished run"), "{stderr}");
    let (_, stderr) = run("a", &["--resume"]);
    assert!(stderr.contains("resuming at t = 0.24"), "{stderr}");
    // Not on a terminal (as here), progress comes as lines, every --progress-interval s.
    let (b, log) = run("b", &["--progress-interval", "0"]);
    assert!(
        log.contains("simulate: t = ") && log.contains("% of the steps, ETA"),
        "{log}"
    );
    let csv = |d: &std::path::Path| std::fs::read_to_string(d.join("timeseries.csv")).unwrap();
    let bin = |d: &std::path::Path| std::fs::read(d.join("samples.bin")).unwrap();
    assert_eq!(csv(&a), csv(&b), "resumed time series differs");
    assert!(!bin(&b).is_empty());
    assert!(bin(&a) == bin(&b), "resumed samples differ");
    let summary = |d: &std::path::Path| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(d.join("summary.json")).unwrap()).unwrap()
    };
    let (sa, sb) = (summary(&a), summary(&b));
    assert!(
        (sa["resumed_from_s"].as_f64().unwrap() - 0.24).abs() < 1e-3,
        "{sa}"
    );
    assert_eq!(sa["total_steps"], sb["steps"], "{sa}\n{sb}");
    assert!(sa["steps"].as_u64() < sb["steps"].as_u64());
    // A complete run is left as it is.
    let (_, stderr) = run("a", &["--resume"]);
    assert!(stderr.contains("nothing to resume"), "{stderr}");
    assert!(bin(&a) == bin(&b) && csv(&a) == csv(&b));
    // A fresh run into the folder clears the earlier run's checkpoint and outputs first.
    std::fs::write(a.join("vtk/particles_00099.vtp"), "stale").unwrap();
    let (_, _) = run("a", &[]);
    assert!(!a.join("vtk/particles_00099.vtp").exists());
    assert_eq!(csv(&a), csv(&b));
    let pvd = std::fs::read_to_string(a.join("vtk/particles.pvd")).unwrap();
    assert_eq!(pvd.matches("<DataSet").count(), 4, "{pvd}");
    // A checkpoint of other inputs is refused with exit 2.
    std::fs::copy(a.join("checkpoint.json"), dir.path().join("c.json")).unwrap();
    let other = dir.path().join("other");
    std::fs::create_dir_all(&other).unwrap();
    std::fs::copy(dir.path().join("c.json"), other.join("checkpoint.json")).unwrap();
    let (code, _, stderr) = drumcal(&[
        "simulate",
        scen.to_str().unwrap(),
        "--out",
        other.to_str().unwrap(),
        "--cache",
        cache.to_str().unwrap(),
        "--resume",
        "--rpm",
        "20",
    ]);
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains("other inputs"), "{stderr}");
}

#[test]
fn bench_json_has_exactly_its_keys() {
    let dir = tempfile::tempdir().unwrap();
    let cache = dir.path().join("cache");
    let cache = cache.to_str().unwrap();
    // The exact shape, in its order.
    let (code, stdout, stderr) = drumcal(&[
        "--threads",
        "2",
        "bench",
        "--seconds",
        "0.3",
        "--json",
        "--cache",
        cache,
    ]);
    assert_eq!(code, 0, "{stderr}");
    let v: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();
    let keys = [
        "case",
        "particles",
        "threads",
        "dt",
        "steps",
        "wall_s",
        "particle_steps_per_s",
    ];
    assert_eq!(v.as_object().unwrap().len(), keys.len(), "{stdout}");
    let at: Vec<usize> = keys
        .iter()
        .map(|k| stdout.find(&format!("\"{k}\":")).expect(k))
        .collect();
    assert!(at.is_sorted(), "keys out of order: {stdout}");
    assert_eq!(v["case"], "plain");
    assert_eq!(v["threads"], 2);
    let particles = v["particles"].as_f64().unwrap();
    assert!((3300.0..3700.0).contains(&particles), "{particles}");
    let steps = v["steps"].as_f64().unwrap();
    let rate = v["particle_steps_per_s"].as_f64().unwrap();
    let wall = v["wall_s"].as_f64().unwrap();
    assert!(steps > 0.0 && wall >= 0.3, "{stdout}");
    assert!(
        (rate - particles * steps / wall).abs() < 1e-6 * rate,
        "{stdout}"
    );

    // A bad --seconds names itself.
    let (code, _, stderr) = drumcal(&["bench", "--seconds", "0", "--cache", cache]);
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains("--seconds"), "{stderr}");
    // The machine probes are the `scaling` example now.
    let (code, _, stderr) = drumcal(&["bench", "--scaling", "--cache", cache]);
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains("--scaling"), "{stderr}");
}

/// The `scaling` example (bench/scaling.rs), built by `cargo test` beside the tests (not by
/// `cargo test --test integration` alone: then it says so and checks nothing).
fn scaling_probe() -> Option<std::path::PathBuf> {
    let exe = std::env::current_exe().ok()?;
    let p = exe.parent()?.parent()?.join("examples").join("scaling");
    if p.exists() {
        Some(p)
    } else {
        eprintln!(
            "{} not built (cargo build --release --example scaling): not checked",
            p.display()
        );
        None
    }
}

#[test]
fn the_scaling_probe_reports_its_own_rates() {
    let Some(probe) = scaling_probe() else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let cache = dir.path().join("cache");
    let cache = cache.to_str().unwrap();
    let run = |args: &[&str]| {
        let out = std::process::Command::new(&probe)
            .args(args)
            .args(["--cache", cache])
            .output()
            .expect("runs");
        (
            out.status.code().unwrap_or(-1),
            String::from_utf8_lossy(&out.stdout).into_owned(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
        )
    };
    // One thread has nothing to compare with; a bad --seconds or --rounds names itself.
    for (args, named) in [
        (vec!["--threads", "1"], "--threads"),
        (vec!["--seconds", "0"], "--seconds"),
        (vec!["--rounds", "0"], "--rounds"),
    ] {
        let (code, _, stderr) = run(&args);
        assert_eq!(code, 2, "{args:?}: {stderr}");
        assert!(stderr.contains(named), "{args:?}: {stderr}");
    }
    // Its ratios are those of its own rates, and the work of the chunks is counted.
    let (code, stdout, stderr) = run(&[
        "--threads",
        "2",
        "--seconds",
        "0.2",
        "--rounds",
        "1",
        "--json",
    ]);
    assert_eq!(code, 0, "{stderr}");
    let s: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();
    let get = |k: &str| s[k].as_f64().unwrap_or_else(|| panic!("{k} in {stdout}"));
    assert_eq!(s["threads"], 2);
    let particles = get("particles");
    assert!((3300.0..3700.0).contains(&particles), "{particles}");
    let (one, copies, parallel) = (get("one_thread"), get("copies"), get("parallel"));
    assert!(one > 0.0 && copies > 0.0 && parallel > 0.0, "{stdout}");
    // A ratio of two timings of a loop on two cores (about 2): other tests running beside
    // it on this machine can slow either side, so only its sanity is checked.
    let compute = get("compute_speedup");
    assert!(compute > 0.0 && compute < 10.0, "{stdout}");
    let close = |a: f64, b: f64| (a - b).abs() < 1e-9 * b.abs();
    assert!(close(get("copies_speedup"), copies / one), "{stdout}");
    assert!(close(get("parallel_speedup"), parallel / one), "{stdout}");
    assert!(
        close(get("parallel_of_copies"), parallel / copies),
        "{stdout}"
    );
    // Per step, the chunks' work fits in the wall time of the threads that did it.
    for (work, threads) in [("work_one_thread", 1.0), ("work_copy", 1.0)] {
        let w = get(work);
        assert!(w > 0.0 && w < threads * 1.0, "{work} = {w} s per step");
    }
    assert!(
        get("work_parallel") > 0.0 && get("overhead_parallel") > 0.0,
        "{stdout}"
    );
    // Per copy and per thread: a time per chunk against the one-thread run's, and the
    // parallel run's threads' shares of the chunks add up to all of them.
    let list = |k: &str| -> Vec<f64> {
        let v = s[k].as_array().unwrap_or_else(|| panic!("{k} in {stdout}"));
        v.iter().map(|x| x.as_f64().unwrap()).collect()
    };
    let copies_chunk = list("chunk_time_copies");
    assert_eq!(copies_chunk.len(), 2, "{stdout}");
    let (chunk, share) = (list("chunk_time_parallel"), list("chunk_share_parallel"));
    assert!(
        (1..=2).contains(&chunk.len()) && share.len() == chunk.len(),
        "{stdout}"
    );
    assert!(
        copies_chunk.iter().chain(&chunk).all(|&x| x > 0.0),
        "{stdout}"
    );
    assert!((share.iter().sum::<f64>() - 1.0).abs() < 1e-9, "{stdout}");
}

#[test]
fn study_checks_its_whole_grid_before_simulating() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let dry = "moisture = [\"dry\"]";
    let cases = [
        // 1.04 % and 1 % were one folder ("F1") once: the second run got the first's results.
        (
            dry,
            "fill = [0.01, 0.0100001]",
            "60.0",
            "share the run folder",
        ),
        (dry, "fill = [0.1, 1.5]", "60.0", "fill = 1.5"),
        (
            "moisture = [\"dry\", \"soggy\"]",
            "fill = [0.1]",
            "60.0",
            "moisture \"soggy\": material = \"soggy\" is not a shipped material",
        ),
        // A study runs revolutions, which a drum at rest has none of.
        (
            dry,
            "fill = [0.1]",
            "40.0, 0.0",
            "revolutions needs rpm > 0",
        ),
    ];
    for (k, (moisture, fill, rpm, expect)) in cases.iter().enumerate() {
        let p = dir.path().join(format!("s{k}.toml"));
        std::fs::write(
            &p,
            format!("{moisture}\n{fill}\nrpm = [{rpm}]\ngeometry = [\"0L+0I\"]\nrevolutions = 2\n"),
        )
        .unwrap();
        let (code, _, stderr) =
            drumcal(&["study", p.to_str().unwrap(), "--out", out.to_str().unwrap()]);
        assert_eq!(code, 2, "{stderr}");
        assert!(
            stderr.contains(expect)
                && stderr.contains(&format!("s{k}.toml"))
                && !stderr.contains("<command line>"),
            "{stderr}"
        );
        assert!(!out.exists(), "nothing simulated, nothing written");
    }
}

#[test]
fn a_study_run_in_parts_reports_every_finished_run_of_its_grid() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    // A material file beside the study file, named relative to it.
    std::fs::create_dir(dir.path().join("mat")).unwrap();
    let dry = std::fs::read_to_string("calibration/materials/beech_dry.toml").unwrap();
    std::fs::write(dir.path().join("mat/m.toml"), dry).unwrap();
    let p = dir.path().join("parts.toml");
    std::fs::write(
        &p,
        "moisture = [\"mat/m.toml\"]\nfill = [0.01]\nrpm = [60.0, 40.0]\n\
         geometry = [\"0L+0I\"]\nrevolutions = 2\n",
    )
    .unwrap();
    let study = |rpm: &str| {
        let (code, _, stderr) = drumcal(&[
            "study",
            p.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--rpm",
            rpm,
        ]);
        assert_eq!(code, 0, "{stderr}");
        std::fs::read_to_string(out.join("parts/summary.csv")).unwrap()
    };
    assert_eq!(
        study("60").lines().count(),
        2,
        "header and the one finished run"
    );
    let both = study("40");
    assert_eq!(both.lines().count(), 3, "both finished runs: {both}");
    // eps_s over t / T: a panel per operating point, read from each run's series.
    let eps = image::open(out.join("parts/eps_s_vs_time.png")).unwrap();
    assert_eq!(
        (eps.width(), eps.height()),
        drumcal::analysis::plots::figure_size(2)
    );
    // A run's series gone: the report is still written, and the study fails naming the file.
    let series: Vec<_> = std::fs::read_dir(out.join("parts"))
        .unwrap()
        .map(|e| e.unwrap().path().join("analysis/porosity_eps_s.csv"))
        .filter(|p| p.exists())
        .collect();
    assert_eq!(series.len(), 2, "{series:?}");
    std::fs::remove_file(&series[0]).unwrap();
    std::fs::remove_file(out.join("parts/summary.csv")).unwrap();
    let (code, _, stderr) =
        drumcal(&["study", p.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert_eq!(code, 1, "{stderr}");
    assert!(
        stderr.contains("1 run failed")
            && stderr.contains("porosity_eps_s.csv")
            && stderr.contains("drumcal analyze"),
        "{stderr}"
    );
    let table = std::fs::read_to_string(out.join("parts/summary.csv")).unwrap();
    assert_eq!(table.lines().count(), 3, "{table}");
}

#[test]
fn measure_takes_the_drum_circle_from_rendered_frames() {
    let dir = tempfile::tempdir().unwrap();
    let (out, code, stderr) = simulate_in(
        dir.path(),
        "[drum]\nconfiguration = \"0L+0I\"\ndiameter_m = 0.2\nlength_m = 0.04\n\
         [operating]\nparticles = 300\nrpm = 20\n[run]\nseconds = 0.6\n\
         [output]\nsnapshot_interval = 0.0\nframe_interval = 0.3\nframe_size = 300\n",
    );
    assert_eq!(code, 0, "{stderr}");
    let frames = out.join("frames");
    let (_, _, stderr) = drumcal(&["measure", "repose", frames.to_str().unwrap()]);
    assert!(
        stderr.contains("drum circle from the frames' .json files") && !stderr.contains("rim"),
        "{stderr}"
    );
}

#[test]
fn measure_without_a_circle_says_which_one_it_detected() {
    // Two of the demo's photos, without their manifest: the rim is detected in each, and the
    // command says where, in the form its flags take.
    let photos =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("experiments/demo/repose_f15_5rpm/photos");
    let a = photos.join("photo_000.jpg");
    let b = photos.join("photo_001.jpg");
    let (code, stdout, stderr) = drumcal(&[
        "measure",
        "repose",
        a.to_str().unwrap(),
        b.to_str().unwrap(),
        "--json",
    ]);
    assert_eq!(code, 0, "{stderr}");
    let v: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();
    assert_eq!(v["images"].as_array().unwrap().len(), 2, "{stdout}");
    assert!(
        stderr.contains("drum circle detected from the rim in 2 photos"),
        "{stderr}"
    );
    // The flags it suggests give the manifest's circle (199.5, 199.5, 188) within half a pixel.
    let (centre, radius) = suggested_circle(&stderr);
    assert!(
        (centre[0] - 199.5).hypot(centre[1] - 199.5) < 0.5 && (radius - 188.0).abs() < 0.5,
        "{stderr}"
    );
}

/// The circle in the `--drum-center X,Y --drum-radius R` that `measure` suggests on stderr
/// after detecting the rim.
fn suggested_circle(stderr: &str) -> ([f64; 2], f64) {
    let flag = |name: &str| -> Vec<f64> {
        let at = stderr
            .find(name)
            .unwrap_or_else(|| panic!("{name} in {stderr}"))
            + name.len();
        let word = stderr[at..].split_whitespace().next().unwrap();
        let word = word.trim_end_matches(',');
        word.split(',').map(|x| x.parse().unwrap()).collect()
    };
    let (centre, radius) = (flag("--drum-center "), flag("--drum-radius "));
    ([centre[0], centre[1]], radius[0])
}

#[cfg(unix)]
#[test]
fn a_closed_pipe_ends_the_command_quietly_without_a_panic() {
    // As `drumcal verify --json | head -c 10`: the reader is gone before the checks print.
    use std::os::unix::process::ExitStatusExt;
    use std::process::{Command, Stdio};
    let mut child = Command::new(env!("CARGO_BIN_EXE_drumcal"))
        .args(["verify", "--json"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert_eq!(out.status.signal(), Some(libc::SIGPIPE), "{:?}", out.status);
}
