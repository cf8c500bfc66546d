//! Calibration end to end on a reduced drum: photos generated from a known material are fitted
//! back, the outputs have the documented shape, and a re-run recomputes nothing.

use std::path::Path;

use drumcal::calibrate::synthetic::render_photos;
use drumcal::config::calibration::{Calibration, CalibrationFile, Parameter};

use super::drumcal;

/// `drumcal calibrate FILES... --out ROOT/results --cache ROOT/cache EXTRA...`.
fn calibrate(root: &Path, files: &[&str], extra: &[&str]) -> (i32, String, String) {
    let out = root.join("results");
    let cache = root.join("cache");
    let mut args = vec!["calibrate"];
    args.extend_from_slice(files);
    args.extend_from_slice(&[
        "--out",
        out.to_str().unwrap(),
        "--cache",
        cache.to_str().unwrap(),
    ]);
    args.extend_from_slice(extra);
    drumcal(&args)
}

/// A small plain drum (150 mm, 40 mm long) and short runs.
const DRUM: &str = "drum = { configuration = \"0L+0I\", diameter_m = 0.15, length_m = 0.04 }";
const SIM: &str = "[simulation]\nwarmup_s = 0.6\nmeasure_s = 1.0\nframe_interval_s = 0.1\n\
                   frame_size = 300\nseed = 3\n";

#[test]
fn calibration_from_generated_photos_recovers_the_angle_and_resumes_without_rework() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path();
    // The "lab": photos of the drum simulated with sliding friction 0.45 and its own bed seed.
    let gen_text = format!(
        "material = \"dry\"\n[[experiment]]\n{DRUM}\nfill = 0.2\nrpm = 12.0\nmeasured = \
         {{ mean_deg = 0.0 }}\n[parameters]\nsliding_friction_pp = {{ min = 0.1, max = 0.8 }}\n{SIM}"
    );
    let gen_file: CalibrationFile = drumcal::config::parse_toml(&gen_text, "<gen>").unwrap();
    let gen_cal = gen_file.resolve(&root.join("gen.toml")).unwrap();
    let mut truth = gen_cal.material.clone();
    Parameter::SlidingFrictionPp.set(&mut truth, 0.45);
    let lab = root.join("experiments/p1");
    let manifest = render_photos(
        &gen_cal.points[0],
        &truth,
        &gen_cal.simulation,
        77,
        &lab,
        90,
        "test",
    )
    .unwrap();
    assert!(manifest.exists());
    let photos = std::fs::read_dir(lab.join("photos")).unwrap().count();
    assert_eq!(photos, 11, "1.0 s of frames every 0.1 s, both ends");

    // The calibration reads only the manifest and its photos. It spends its whole budget
    // (`x_tolerance = 0`: no early stop), so that the re-run below has every evaluation to reuse.
    let cal_path = root.join("fit.toml");
    std::fs::write(
        &cal_path,
        format!(
            "name = \"fit\"\nmaterial = \"dry\"\n[[experiment]]\nmanifest = \
             \"experiments/p1/manifest.toml\"\n{DRUM}\nfill = 0.2\n[parameters]\n\
             sliding_friction_pp = {{ min = 0.1, max = 0.8 }}\n[solver]\nevaluations = 14\n\
             initial_points = 4\nsensitivity = false\nx_tolerance = 0.0\n{SIM}"
        ),
    )
    .unwrap();
    let cal = Calibration::load(&cal_path).unwrap();
    assert_eq!(cal.points[0].photos, 11);
    assert_eq!(cal.points[0].rpm, 12.0, "speed taken from the manifest");
    let out = root.join("results");
    let (code, stdout, stderr) = calibrate(root, &[cal_path.to_str().unwrap()], &[]);
    assert_eq!(code, 0, "{stdout}\n{stderr}");
    let res = out.join("fit");
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(res.join("calibration.json")).unwrap())
            .unwrap();
    let mut keys: Vec<&str> = j.as_object().unwrap().keys().map(|k| k.as_str()).collect();
    keys.sort();
    assert_eq!(
        keys,
        [
            "at_bound",
            "correlation",
            "evaluations",
            "evaluations_computed",
            "evaluations_reused",
            "identifiability",
            "mae_by_plot",
            "mae_deg",
            "method",
            "parameters",
            "uncertainty",
            "uncertainty_given_others",
            "uncertainty_model",
            "wall_s"
        ]
    );
    assert_eq!(j["method"], "nelder-mead");
    // A line per evaluation (stderr is not a terminal), with the budget's ETA while some is left.
    assert!(
        stderr.contains("fit: evaluation 1 (Design, 1/14 of the budget): score ")
            && stderr.contains(" s, budget ETA "),
        "{stderr}"
    );
    let last = stderr
        .lines()
        .find(|l| l.contains("14/14 of the budget"))
        .expect("the budget's last evaluation");
    assert!(
        !last.contains("ETA"),
        "none once the budget is spent: {last}"
    );
    // One parameter, 14 evaluations: the model's interval holds the fit.
    let fit = j["parameters"]["sliding_friction_pp"].as_f64().unwrap();
    let u = &j["uncertainty"]["sliding_friction_pp"];
    assert!(
        u["low"].as_f64().unwrap() <= fit && fit <= u["high"].as_f64().unwrap(),
        "{u}"
    );
    let mae = j["mae_deg"].as_f64().unwrap();
    assert!(mae < 0.5, "MAE {mae} deg");
    assert_eq!(j["evaluations"].as_u64(), Some(14));
    assert_eq!(j["evaluations_reused"].as_u64(), Some(0));
    let fitted = j["parameters"]["sliding_friction_pp"].as_f64().unwrap();
    for f in [
        "material.toml",
        "mae.md",
        "mae.csv",
        "evaluations.csv",
        "angles.png",
        "objective.png",
    ] {
        assert!(res.join(f).exists(), "{f}");
    }
    // The fitted material file is a valid material with the fitted value.
    let m = drumcal::config::material::MaterialFile::load(&res.join("material.toml")).unwrap();
    assert_eq!(m.particle_particle.sliding_friction, fitted);
    let png = image::open(res.join("angles.png")).unwrap();
    assert!(png.width() > 300);
    // report.html: self-contained, its tags nested; the manifest's first photo (measured
    // now) beside the best evaluation's kept frame, both PNGs that decode.
    let html = std::fs::read_to_string(res.join("report.html")).unwrap();
    assert_eq!(
        drumcal::calibrate::html::check_page(&html),
        Vec::<String>::new()
    );
    let uris = drumcal::calibrate::html::data_uris(&html);
    assert_eq!(uris.len(), 2, "a photo and a frame");
    for u in uris {
        let img = drumcal::calibrate::html::decode_data_uri(u).expect("a PNG");
        assert!(img.width() >= 200, "{}", img.width());
    }
    assert!(html.contains("Photo photo_000.jpg (the first of 11), measured now: "));
    assert!(!html.contains("no-frame"));

    // A re-run (here with --resume) takes every evaluation from the store: same answer.
    let (code, stdout, stderr) = calibrate(root, &[cal_path.to_str().unwrap()], &["--resume"]);
    assert_eq!(code, 0, "{stdout}\n{stderr}");
    let k: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(res.join("calibration.json")).unwrap())
            .unwrap();
    assert_eq!(k["evaluations_computed"].as_u64(), Some(0));
    // Nothing computed: no pace to give an ETA from.
    assert!(
        stderr.contains(", stored") && !stderr.contains("budget ETA"),
        "{stderr}"
    );
    assert_eq!(k["evaluations_reused"].as_u64(), Some(14));
    assert_eq!(k["parameters"], j["parameters"]);
    assert_eq!(k["mae_deg"], j["mae_deg"]);
}

#[test]
fn calibration_file_errors_name_the_field() {
    let dir = tempfile::tempdir().unwrap();
    let write = |name: &str, text: &str| {
        let p = dir.path().join(name);
        std::fs::write(&p, text).unwrap();
        p
    };
    let base = format!(
        "material = \"dry\"\n[[experiment]]\n{DRUM}\nfill = 0.2\nrpm = 10.0\nmeasured = \
         {{ mean_deg = 30.0 }}\n"
    );
    let cases = [
        (
            format!("{base}[parameters]\nsliding_friction_pw = {{ min = 0.5, max = 0.2 }}\n"),
            "sliding_friction_pw: min = 0.5, max = 0.2",
        ),
        (
            format!("{base}[parameters]\nstiffness = {{ min = 0.1, max = 0.2 }}\n"),
            "stiffness cannot be fitted",
        ),
        (
            format!(
                "{base}[parameters]\nsliding_friction_pp = {{ min = 0.1, max = 0.8 }}\n\
                 [fixed]\nrestitution = 0.5\n"
            ),
            "[fixed] \"restitution\" is not a contact parameter; use one of sliding_friction_pp, \
             sliding_friction_pw, rolling_friction_pp, rolling_friction_pw, restitution_pp, \
             restitution_pw",
        ),
        (
            format!("{base}[parameters]\nrolling_friction_pp = {{ min = 0.0, max = 1e-4 }}\n"),
            "must be positive for a log-space search",
        ),
        (
            format!(
                "{base}[parameters]\nsliding_friction_pp = {{ min = 0.1, max = 0.8 }}\n\
                 [fixed]\nsliding_friction_pp = 0.3\n"
            ),
            "both fitted",
        ),
        (
            format!(
                "{base}[parameters]\nsliding_friction_pp = {{ min = 0.1, max = 0.8 }}\n[solver]\nevaluations = 2\n"
            ),
            "evaluations = 2 is too small",
        ),
        (
            format!(
                "{base}[parameters]\nsliding_friction_pp = {{ min = 0.1, max = 0.8 }}\n[solver]\n\
                 confirm_candidates = 2\nconfirm_beds = 0\n"
            ),
            "confirm_candidates = 2 and confirm_beds = 0",
        ),
        (
            format!("{base}[parameters]\nsliding_friction_pp = {{ min = 0.1, max = 0.8 }}\n")
                .replace("fill = 0.2", "fill = 20"),
            "fill = 20 must be a fraction",
        ),
        (
            format!("{base}[parameters]\nsliding_friction_pp = {{ min = 0.1, max = 0.8 }}\n")
                .replace("measured = { mean_deg = 30.0 }", "manifest = \"nope.toml\""),
            "nope.toml",
        ),
        (
            format!(
                "{base}[parameters]\nsliding_friction_pp = {{ min = 0.1, max = 0.8 }}\n[solver]\n\
                 initial_points = 1\n"
            ),
            "initial_points = 1",
        ),
        (
            format!("{base}[parameters]\nsliding_friction_pp = {{ min = 0.1, max = 0.8 }}\n")
                .replace("mean_deg = 30.0 }", "mean_deg = 30.0, std_deg = -4.2 }"),
            "std_deg = -4.2",
        ),
        (
            format!(
                "{base}[parameters]\nsliding_friction_pp = {{ min = 0.1, max = 0.8 }}\n\
                 [simulation]\nholdup_step_deg = -1\n"
            ),
            "[simulation] holdup_step_deg = -1 must be an angle from 0 (at the frames) to 10",
        ),
        (
            format!("{base}[parameters]\nsliding_friction_pp = {{ min = 0.1, max = 0.8 }}\n")
                .replace("mean_deg = 30.0", "mean_deg = 3000"),
            "mean_deg = 3000",
        ),
        (
            format!("{base}[parameters]\nsliding_friction_pp = {{ min = 0.1, max = 0.8 }}\n")
                .replace("fill = 0.2", "fill = 0.2\nmoisture_percent = -5"),
            "moisture_percent = -5",
        ),
    ];
    for (i, (text, expect)) in cases.iter().enumerate() {
        let p = write(&format!("c{i}.toml"), text);
        let (code, _, stderr) = drumcal(&["calibrate", p.to_str().unwrap()]);
        assert_eq!(code, 2, "case {i}: {stderr}");
        assert!(stderr.contains(expect), "case {i}: {stderr}");
        assert!(
            stderr.contains(&format!("c{i}.toml")),
            "names the file: {stderr}"
        );
    }
    // --resume with nothing stored is refused (a typo in --out would otherwise start over).
    let p = write(
        "ok.toml",
        &format!("{base}[parameters]\nsliding_friction_pp = {{ min = 0.1, max = 0.8 }}\n"),
    );
    let out = dir.path().join("empty");
    let (code, _, stderr) = drumcal(&[
        "calibrate",
        p.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--resume",
    ]);
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains("no stored evaluations"), "{stderr}");
    assert!(!out.exists(), "a refused --resume leaves no folder behind");
}

#[test]
fn batch_writes_one_result_per_file_and_a_combined_summary() {
    let dir = tempfile::tempdir().unwrap();
    // The wet file uses the particle swarm (3 particles, budget 6: the design and at most one
    // more swarm's worth; a particle pushed onto a bound that was already simulated is not
    // simulated again). The dry file confirms its 2 best points on 1 more bed.
    let files: Vec<String> = [("dry", 28.0, "nelder-mead", 3), ("wet", 33.0, "particle-swarm", 6)]
        .iter()
        .map(|(m, angle, method, evals)| {
            let confirm = if *m == "dry" {
                "confirm_candidates = 2\nconfirm_beds = 1\n"
            } else {
                ""
            };
            let p = dir.path().join(format!("{m}.toml"));
            std::fs::write(
                &p,
                format!(
                    "material = \"{m}\"\n[[experiment]]\n{DRUM}\nfill = 0.2\nrpm = 12.0\n\
                     measured = {{ mean_deg = {angle}, std_deg = 1.0 }}\n[parameters]\n\
                     sliding_friction_pp = {{ min = 0.2, max = 0.7 }}\n[solver]\nmethod = \"{method}\"\n\
                     evaluations = {evals}\n{confirm}\
                     sensitivity = false\n[simulation]\nwarmup_s = 0.2\nmeasure_s = 0.2\n\
                     frame_size = 200\n"
                ),
            )
            .unwrap();
            p.display().to_string()
        })
        .collect();
    let out = dir.path().join("results");
    let (code, stdout, stderr) = calibrate(dir.path(), &[&files[0], &files[1]], &[]);
    assert_eq!(code, 0, "{stdout}\n{stderr}");
    // The dry run: 3 in the budget and 2 confirmations.
    for (m, evals) in [("dry", 5..=5), ("wet", 4..=6)] {
        let j: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(out.join(m).join("calibration.json")).unwrap(),
        )
        .unwrap();
        let n = j["evaluations"].as_u64().unwrap();
        assert!(evals.contains(&n), "{m}: {j}");
        assert_eq!(j.get("confirmation").is_some(), m == "dry", "{m}: {j}");
    }
    // The confirmation: 2 candidates on the search bed (seed 1) and on a bed of seed 2; the
    // reported parameters and MAE are the chosen candidate's, its angles averaged over both.
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("dry/calibration.json")).unwrap())
            .unwrap();
    let c = &j["confirmation"];
    assert_eq!(c["seeds"], serde_json::json!([1, 2]), "{c}");
    let cands = c["candidates"].as_array().unwrap();
    assert_eq!(cands.len(), 2, "{c}");
    let chosen = &cands[c["chosen"].as_u64().unwrap() as usize];
    assert_eq!(chosen["parameters"], j["parameters"], "{j}");
    assert_eq!(chosen["mae_deg"], j["mae_deg"], "{j}");
    for k in cands {
        assert_eq!(k["mae_deg_by_bed"].as_array().unwrap().len(), 2, "{k}");
        assert!(k["score_deg"].as_f64().unwrap() >= chosen["score_deg"].as_f64().unwrap());
    }
    let by_bed: Vec<f64> = chosen["mae_deg_by_bed"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    let angle = chosen["angles_deg"][0].as_f64().unwrap();
    // One point: the MAE of the mean angle lies between the per-bed errors' extremes.
    let mae = j["mae_deg"].as_f64().unwrap();
    assert!(((angle - 28.0).abs() - mae).abs() < 1e-9, "{j}");
    assert!(mae <= by_bed[0].max(by_bed[1]) + 1e-9, "{j}");
    let md = std::fs::read_to_string(out.join("dry/mae.md")).unwrap();
    assert!(md.contains("## Confirmation on more beds"), "{md}");
    assert!(md.contains("**chosen**"), "{md}");
    let csv = std::fs::read_to_string(out.join("dry/evaluations.csv")).unwrap();
    assert_eq!(
        csv.lines().filter(|l| l.contains(",confirm,")).count(),
        2,
        "{csv}"
    );
    // A re-run of the dry file computes nothing, confirmation included.
    let (code, stdout, stderr) = calibrate(dir.path(), &[&files[0]], &[]);
    assert_eq!(code, 0, "{stdout}\n{stderr}");
    assert!(
        stdout.contains("confirmed on 2 beds: evaluation"),
        "{stdout}"
    );
    let k: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("dry/calibration.json")).unwrap())
            .unwrap();
    assert_eq!(k["evaluations_computed"].as_u64(), Some(0), "{k}");
    assert_eq!(k["confirmation"], j["confirmation"]);
    // The swarm is reproducible: a second run from scratch evaluates the same vectors in the
    // same order with the same scores (only the wall time may differ).
    let again = dir.path().join("again");
    std::fs::create_dir(&again).unwrap();
    let (code, stdout, stderr) = calibrate(&again, &[&files[1]], &[]);
    assert_eq!(code, 0, "{stdout}\n{stderr}");
    let without_wall_time = |root: &Path| -> Vec<String> {
        let csv = std::fs::read_to_string(root.join("results/wet/evaluations.csv")).unwrap();
        let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
        let wall = header.iter().position(|h| *h == "wall_s").unwrap();
        csv.lines()
            .map(|l| {
                let mut f: Vec<&str> = l.split(',').collect();
                f.remove(wall);
                f.join(",")
            })
            .collect()
    };
    assert_eq!(without_wall_time(dir.path()), without_wall_time(&again));
    let md = std::fs::read_to_string(out.join("summary.md")).unwrap();
    assert!(
        md.contains("| dry | beech_dry |") && md.contains("| wet | beech_wet |"),
        "{md}"
    );
    let csv = std::fs::read_to_string(out.join("summary.csv")).unwrap();
    assert_eq!(csv.lines().count(), 3, "{csv}");
    assert!(
        csv.starts_with("calibration,material,sliding_friction_pp,mae_deg"),
        "{csv}"
    );
}

#[test]
fn a_point_that_cannot_be_measured_is_penalized_and_logged_and_only_failures_fit_nothing() {
    let dir = tempfile::tempdir().unwrap();
    // 0.1 s of a flighted drum: no lifter empties, so no discharge angle can be taken.
    let p = dir.path().join("pen.toml");
    std::fs::write(
        &p,
        "name = \"pen\"\nmaterial = \"dry\"\n[[experiment]]\nkind = \"discharge\"\ndrum = { \
         configuration = \"4L+0I\", diameter_m = 0.15, length_m = 0.04 }\nparticles = 60\nrpm = \
         12.0\nmeasured = { mean_deg = 120.0 }\nwarmup_s = 0.05\nmeasure_s = 0.1\n\
         frame_interval_s = 0.05\n[parameters]\nsliding_friction_pw = { min = 0.2, max = 0.7 }\n\
         [solver]\nevaluations = 3\nsensitivity = false\npenalty_deg = 90.0\n[simulation]\n\
         frame_size = 200\n",
    )
    .unwrap();
    let out = dir.path().join("results");
    let (code, stdout, stderr) = calibrate(dir.path(), &[p.to_str().unwrap()], &[]);
    // Every evaluation failed: no fit, a failed run (exit 1) that says so, and the reports.
    assert_eq!(code, 1, "{stdout}\n{stderr}");
    assert!(
        stderr.contains("penalized") && stderr.contains("no lifter emptied"),
        "{stderr}"
    );
    assert!(
        stderr.contains("no material fitted") && stderr.contains("failed at 1 of 1"),
        "{stderr}"
    );
    assert!(!out.join("pen").join("material.toml").exists());
    assert!(out.join("pen").join("mae.md").exists());
    let log = std::fs::read_to_string(out.join("pen").join("evaluations.jsonl")).unwrap();
    assert_eq!(log.lines().count(), 3);
    for line in log.lines() {
        let e: serde_json::Value = serde_json::from_str(line).unwrap();
        assert_eq!(e["score_deg"].as_f64(), Some(90.0), "{e}");
        assert!(
            e["errors"][0]
                .as_str()
                .unwrap()
                .contains("no lifter emptied")
        );
    }
    let j: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("pen").join("calibration.json")).unwrap(),
    )
    .unwrap();
    assert!(j["mae_deg"].is_null(), "{j}");
    assert!(
        j["failed_points"][0]
            .as_str()
            .unwrap()
            .contains("no lifter emptied"),
        "{j}"
    );
}

#[test]
fn a_search_that_has_closed_in_on_its_best_stops_before_its_budget() {
    let dir = tempfile::tempdir().unwrap();
    // A tolerance of 0.45 of the range: the simplex of one parameter (two points) is that
    // close to its best after a few steps, long before the budget of 12 (the cost tolerance
    // is set out of reach, so that only the new test can end the search early).
    let p = dir.path().join("close.toml");
    std::fs::write(
        &p,
        format!(
            "material = \"dry\"\n[[experiment]]\n{DRUM}\nfill = 0.2\nrpm = 12.0\n\
             measured = {{ mean_deg = 18.5, std_deg = 1.0 }}\n[parameters]\n\
             sliding_friction_pp = {{ min = 0.2, max = 0.7 }}\n[solver]\nevaluations = 12\n\
             initial_points = 3\nx_tolerance = 0.45\ntolerance_deg = 1e-6\n\
             sensitivity = false\n[simulation]\n\
             warmup_s = 0.2\nmeasure_s = 0.2\nframe_size = 200\n"
        ),
    )
    .unwrap();
    let (code, stdout, stderr) = calibrate(dir.path(), &[p.to_str().unwrap()], &[]);
    assert_eq!(code, 0, "{stdout}\n{stderr}");
    assert!(
        stdout.contains("converged: the last 2 evaluations")
            || stderr.contains("converged: the last 2 evaluations"),
        "{stdout}\n{stderr}"
    );
    let j: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.path().join("results/close/calibration.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(j["search_stopped"], "converged", "{j}");
    let n = j["evaluations"].as_u64().unwrap();
    assert!((4..12).contains(&n), "{j}");

    // An impossible tolerance is refused, naming the key.
    let text = std::fs::read_to_string(&p).unwrap();
    std::fs::write(&p, text.replace("x_tolerance = 0.45", "x_tolerance = 0.7")).unwrap();
    let (code, stdout, stderr) = calibrate(dir.path(), &[p.to_str().unwrap()], &[]);
    assert_ne!(code, 0, "{stdout}");
    assert!(stderr.contains("x_tolerance = 0.7"), "{stderr}");
}

#[test]
fn point_and_plot_names_keep_the_decimals_of_fill_and_moisture() {
    // A fill of 0.3 % and a moisture of 18.5 % were named "f0%" and "w18%" (rounded), so two
    // points could share a name.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("names.toml");
    let experiment = |fill: f64| {
        format!(
            "[[experiment]]\n{DRUM}\nfill = {fill}\nrpm = 2.5\nmoisture_percent = 18.5\n\
             measured = {{ mean_deg = 30.0 }}\n"
        )
    };
    std::fs::write(
        &path,
        format!(
            "material = \"dry\"\n{}{}[parameters]\n\
             sliding_friction_pp = {{ min = 0.1, max = 0.8 }}\n",
            experiment(0.003),
            experiment(0.004)
        ),
    )
    .unwrap();
    let cal = Calibration::load(&path).unwrap();
    let names: Vec<(&str, &str)> = cal
        .points
        .iter()
        .map(|p| (p.name.as_str(), p.plot.as_str()))
        .collect();
    assert_eq!(
        names,
        [
            ("repose 0l+0i f0.3% 2.5rpm", "repose w18.5% F0.3%"),
            ("repose 0l+0i f0.4% 2.5rpm", "repose w18.5% F0.4%")
        ]
    );
}

/// A calibration of two points on a small drum with short runs (about a second in all), with
/// `measure_s` of its simulation.
fn tiny(root: &Path, measure_s: f64) -> std::path::PathBuf {
    let point = |rpm: f64, mean: f64| {
        format!(
            "[[experiment]]\ndrum = {{ configuration = \"0L+0I\", diameter_m = 0.1, length_m = \
             0.03 }}\nparticles = 40\nrpm = {rpm}\nmeasured = {{ mean_deg = {mean} }}\n"
        )
    };
    let p = root.join("tiny.toml");
    std::fs::write(
        &p,
        format!(
            "name = \"tiny\"\nmaterial = \"dry\"\n{}{}[parameters]\nsliding_friction_pp = \
             {{ min = 0.1, max = 0.8 }}\n[solver]\nevaluations = 5\ninitial_points = 3\n\
             sensitivity = false\nx_tolerance = 0.0\n[simulation]\nwarmup_s = 0.1\n\
             measure_s = {measure_s}\nframe_interval_s = 0.1\nframe_size = 64\n",
            point(10.0, 30.0),
            point(20.0, 33.0)
        ),
    )
    .unwrap();
    p
}

fn calibration_json(res: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(res.join("calibration.json")).unwrap()).unwrap()
}

#[test]
fn sigterm_and_ctrl_c_of_a_calibration_remove_its_lock_and_the_rerun_continues() {
    use std::os::unix::process::ExitStatusExt;
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path();
    let file = tiny(root, 5.0);
    let out = root.join("results");
    let lock = out.join(".drumcal.lock");
    let store = out.join("tiny/evaluations");
    // --status before anything ran: nothing logged, named.
    let status = || calibrate(root, &[file.to_str().unwrap()], &["--status"]);
    let (code, _, stderr) = status();
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains("no evaluations logged in"), "{stderr}");
    // SIGTERM; SIGINT (Ctrl-C); SIGINT to a run started with it ignored (a background job of
    // a script), which goes on until a SIGTERM.
    for (sig, name, ignored) in [
        (libc::SIGTERM, "TERM", false),
        (libc::SIGINT, "INT", false),
        (libc::SIGTERM, "INT ignored, then TERM", true),
    ] {
        let mut cmd = super::drumcal_command();
        if ignored {
            // SAFETY: only an async-signal-safe call between fork and exec.
            unsafe {
                std::os::unix::process::CommandExt::pre_exec(&mut cmd, || {
                    libc::signal(libc::SIGINT, libc::SIG_IGN);
                    Ok(())
                });
            }
        }
        let mut child = cmd
            .args(["calibrate", file.to_str().unwrap(), "--out"])
            .arg(&out)
            .arg("--cache")
            .arg(root.join("cache"))
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap();
        // Signalled while it simulates (its lock taken, its beds settled, its log begun).
        let live = out
            .join("tiny")
            .join(format!(".evaluations.jsonl.tmp{}", child.id()));
        let t0 = std::time::Instant::now();
        while !(lock.exists() && live.exists()) {
            assert!(
                t0.elapsed().as_secs() < 120,
                "SIG{name}: the run never started"
            );
            std::thread::sleep(std::time::Duration::from_millis(50));
        }
        std::thread::sleep(std::time::Duration::from_millis(300));
        assert!(
            lock.exists() && child.try_wait().unwrap().is_none(),
            "SIG{name}: still running"
        );
        if ignored {
            // SAFETY: a signal to our own child.
            assert_eq!(unsafe { libc::kill(child.id() as i32, libc::SIGINT) }, 0);
            std::thread::sleep(std::time::Duration::from_millis(300));
            assert!(
                lock.exists() && child.try_wait().unwrap().is_none(),
                "an ignored SIGINT stays ignored"
            );
        }
        // SAFETY: a signal to our own child.
        assert_eq!(unsafe { libc::kill(child.id() as i32, sig) }, 0);
        let status = child.wait().unwrap();
        assert_eq!(status.signal(), Some(sig), "SIG{name}: {status:?}");
        assert!(!lock.exists(), "SIG{name}: the lock is removed");
    }
    // --status of the killed run: its live log, no holder.
    let (code, stdout, stderr) = status();
    assert_eq!(code, 0, "{stderr}");
    assert!(
        stdout.contains("tiny: no run holds the folder now")
            && stdout.contains(".evaluations.jsonl.tmp")
            && stdout.contains("/5 of the budget"),
        "{stdout}"
    );
    // The store is intact: the same command runs to the end from it.
    assert!(store.exists());
    let (code, stdout, stderr) = calibrate(root, &[file.to_str().unwrap()], &[]);
    assert_eq!(code, 0, "{stdout}\n{stderr}");
    assert!(!lock.exists());
    // --status of the finished run: from its log, simulating and writing nothing.
    let before: Vec<_> = std::fs::read_dir(out.join("tiny"))
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    let (code, stdout, stderr) = status();
    assert_eq!(code, 0, "{stderr}");
    for part in [
        "tiny: no run holds the folder now",
        "evaluations.jsonl",
        "5/5 of the budget",
        "best so far: evaluation ",
        "the answer now: evaluation ",
        "sliding_friction_pp = ",
    ] {
        assert!(stdout.contains(part), "{part:?} in {stdout}");
    }
    let after: Vec<_> = std::fs::read_dir(out.join("tiny"))
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(before, after, "nothing written");
}

#[test]
fn a_second_run_on_an_out_folder_in_use_is_refused_and_a_dead_runs_lock_taken_over() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path();
    let file = tiny(root, 0.2);
    let out = root.join("results");
    std::fs::create_dir_all(&out).unwrap();
    let lock = out.join(".drumcal.lock");
    // A live holder (pid 1 always exists).
    std::fs::write(&lock, "1\ncalibrate other.toml\n").unwrap();
    let (code, _, stderr) = calibrate(root, &[file.to_str().unwrap()], &[]);
    assert_eq!(code, 2, "{stderr}");
    for part in [
        "--out",
        &out.display().to_string(),
        "pid 1",
        "calibrate other.toml",
        "give another --out",
    ] {
        assert!(stderr.contains(part), "{part:?} in {stderr}");
    }
    assert!(!out.join("tiny").exists(), "nothing done");
    // The lock of a process that is gone (a kill -9) is taken over, and released at the end.
    std::fs::write(&lock, "4294967\ncalibrate killed.toml\n").unwrap();
    let (code, stdout, stderr) = calibrate(root, &[file.to_str().unwrap()], &[]);
    assert_eq!(code, 0, "{stdout}\n{stderr}");
    assert!(out.join("tiny/calibration.json").exists());
    assert!(!lock.exists());
}

#[test]
fn stored_evaluations_are_counted_by_what_matches_and_an_edited_one_is_computed_again() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path();
    let file = tiny(root, 0.2);
    let arg = [file.to_str().unwrap()];
    let res = root.join("results/tiny");
    let store = res.join("evaluations");
    // The store's folder a file: named, with what to do (it said "File exists (os error 17)").
    std::fs::create_dir_all(&res).unwrap();
    std::fs::write(&store, "").unwrap();
    let (code, _, stderr) = calibrate(root, &arg, &[]);
    assert_eq!(code, 2, "{stderr}");
    assert!(
        stderr.contains(&format!(
            "{} is a file, not a folder: move it away",
            store.display()
        )),
        "{stderr}"
    );
    std::fs::remove_file(&store).unwrap();
    let (code, stdout, stderr) = calibrate(root, &arg, &[]);
    assert_eq!(code, 0, "{stdout}\n{stderr}");
    let first = calibration_json(&res);
    let computed = first["evaluations_computed"].as_u64().unwrap();
    // The entries (beside them, the frames kept of their points: KEY.png).
    let json = |p: &std::path::PathBuf| p.extension().is_some_and(|x| x == "json");
    let first_entries: Vec<std::path::PathBuf> = std::fs::read_dir(&store)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(json)
        .collect();
    let entries = first_entries.len();
    assert_eq!(entries as u64, 2 * computed);

    // measure_s changed: none of the stored entries can be asked for, and it says so.
    tiny(root, 0.3);
    let (code, stdout, stderr) = calibrate(root, &arg, &["--resume"]);
    assert_eq!(code, 0, "{stdout}\n{stderr}");
    assert!(
        stderr.contains(&format!(
            "{entries} stored point evaluations in {}; none of them was made with this \
             calibration's settings",
            store.display()
        )),
        "{stderr}"
    );
    assert!(!stderr.contains("are reused"), "{stderr}");
    assert_eq!(
        calibration_json(&res)["evaluations_reused"].as_u64(),
        Some(0)
    );

    // Back to the first settings, one stored angle edited by hand: not reused, said so, and
    // computed again to its true value.
    tiny(root, 0.2);
    let (path, mut entry) = first_entries
        .into_iter()
        .find_map(|p| {
            let v: serde_json::Value =
                serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
            v["result"]["angle_deg"].is_f64().then_some((p, v))
        })
        .unwrap();
    let truth = entry["result"]["angle_deg"].as_f64().unwrap();
    entry["result"]["angle_deg"] = (truth - 3.0).into();
    std::fs::write(&path, serde_json::to_string_pretty(&entry).unwrap()).unwrap();
    let total = std::fs::read_dir(&store)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(json)
        .count();
    let (code, stdout, stderr) = calibrate(root, &arg, &[]);
    assert_eq!(code, 0, "{stdout}\n{stderr}");
    assert!(
        stderr.contains(&format!(
            "{} stored point evaluations in {}; {} of them were made with this calibration's \
             settings",
            total - 1,
            store.display(),
            entries - 1
        )),
        "{stderr}"
    );
    assert!(
        stderr.contains(&format!(
            "1 stored evaluations in {} did not match their checksum (edited or corrupted",
            store.display()
        )),
        "{stderr}"
    );
    let again = calibration_json(&res);
    assert_eq!(again["parameters"], first["parameters"]);
    assert_eq!(again["mae_deg"], first["mae_deg"]);
    assert_eq!(again["evaluations_computed"].as_u64(), Some(1));
    let fixed: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    assert_eq!(fixed["result"]["angle_deg"].as_f64(), Some(truth));
}
