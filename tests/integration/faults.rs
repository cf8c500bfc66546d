//! The fault matrix (docs/guide.md, "Results under faults"): malformed inputs and hostile
//! values across every command. Each must end without a panic, with the exit code of its kind
//! (2 for bad input, 1 for a failed measurement), and with the culprit named on stderr.

use std::path::Path;
use std::time::{Duration, Instant};

use drumcal::vision::synthetic::{BedSurface, DrumScene, Effects, bed_photo};

/// One case: files to write into a fresh folder, the arguments (`{d}` is that folder), the
/// exit code, and words stderr must contain (case-insensitive).
struct Case {
    name: &'static str,
    files: &'static [(&'static str, &'static str)],
    args: &'static [&'static str],
    code: i32,
    names: &'static [&'static str],
}

const SCENARIO: &str = "[drum]\nconfiguration = \"0L+0I\"\n[material]\nname = \"dry\"\n\
                        [operating]\nfill = 0.10\nrpm = 5.0\n[run]\nseconds = 0.01\n";

const CASES: &[Case] = &[
    // simulate: files
    Case {
        name: "scenario missing",
        files: &[],
        args: &["simulate", "{d}/nope.toml"],
        code: 2,
        names: &["nope.toml"],
    },
    Case {
        name: "scenario not TOML",
        files: &[("s.toml", "[drum\nconfiguration = ")],
        args: &["simulate", "{d}/s.toml"],
        code: 2,
        names: &["s.toml"],
    },
    Case {
        name: "scenario unknown key",
        files: &[("s.toml", "[drum]\nconfiguraton = \"0L+0I\"\n")],
        args: &["simulate", "{d}/s.toml"],
        code: 2,
        names: &["configuraton"],
    },
    Case {
        name: "time step that blows up",
        files: &[(
            "s.toml",
            "[drum]\nconfiguration = \"0L+0I\"\n[material]\nname = \"dry\"\n[operating]\nfill = 0.10\nrpm = 5.0\n[run]\nseconds = 0.01\ndt = 1.0\n",
        )],
        args: &[
            "simulate",
            "{d}/s.toml",
            "--out",
            "{d}/run",
            "--cache",
            "{d}/cache",
        ],
        code: 2,
        names: &["dt"],
    },
    Case {
        name: "drum 5 mm long",
        files: &[(
            "s.toml",
            "[drum]\nconfiguration = \"0L+0I\"\nlength_m = 0.005\n[material]\nname = \"dry\"\n[operating]\nfill = 0.10\nrpm = 5.0\n[run]\nseconds = 0.01\n",
        )],
        args: &[
            "simulate",
            "{d}/s.toml",
            "--out",
            "{d}/run",
            "--cache",
            "{d}/cache",
        ],
        code: 2,
        names: &["length_m"],
    },
    Case {
        name: "simulate --out is a file",
        files: &[("s.toml", SCENARIO), ("taken", "x")],
        args: &[
            "simulate",
            "{d}/s.toml",
            "--out",
            "{d}/taken",
            "--cache",
            "{d}/cache",
        ],
        code: 2,
        names: &["taken"],
    },
    Case {
        name: "simulate --out held by another run",
        files: &[
            ("s.toml", SCENARIO),
            ("run/.drumcal.lock", "1\nsimulate other.toml\n"),
        ],
        args: &[
            "simulate",
            "{d}/s.toml",
            "--out",
            "{d}/run",
            "--cache",
            "{d}/cache",
        ],
        code: 2,
        names: &["pid 1"],
    },
    // simulate: flags
    Case {
        name: "--seconds -1",
        files: &[("s.toml", SCENARIO)],
        args: &[
            "simulate",
            "{d}/s.toml",
            "--seconds",
            "-1",
            "--out",
            "{d}/run",
            "--cache",
            "{d}/cache",
        ],
        code: 2,
        names: &["--seconds"],
    },
    Case {
        name: "--seconds NaN",
        files: &[("s.toml", SCENARIO)],
        args: &[
            "simulate",
            "{d}/s.toml",
            "--seconds",
            "NaN",
            "--out",
            "{d}/run",
            "--cache",
            "{d}/cache",
        ],
        code: 2,
        names: &["--seconds"],
    },
    Case {
        name: "--seconds 1e12",
        files: &[("s.toml", SCENARIO)],
        args: &[
            "simulate",
            "{d}/s.toml",
            "--seconds",
            "1e12",
            "--out",
            "{d}/run",
            "--cache",
            "{d}/cache",
        ],
        code: 2,
        names: &["--seconds"],
    },
    Case {
        name: "--revolutions inf",
        files: &[("s.toml", SCENARIO)],
        args: &[
            "simulate",
            "{d}/s.toml",
            "--revolutions",
            "inf",
            "--out",
            "{d}/run",
            "--cache",
            "{d}/cache",
        ],
        code: 2,
        names: &["--revolutions"],
    },
    Case {
        name: "--revolutions 1e12",
        files: &[("s.toml", SCENARIO)],
        args: &[
            "simulate",
            "{d}/s.toml",
            "--revolutions",
            "1e12",
            "--out",
            "{d}/run",
            "--cache",
            "{d}/cache",
        ],
        code: 2,
        names: &["--revolutions"],
    },
    Case {
        name: "--rpm NaN",
        files: &[("s.toml", SCENARIO)],
        args: &[
            "simulate",
            "{d}/s.toml",
            "--rpm",
            "NaN",
            "--out",
            "{d}/run",
            "--cache",
            "{d}/cache",
        ],
        code: 2,
        names: &["--rpm"],
    },
    Case {
        name: "--fill 1.5",
        files: &[("s.toml", SCENARIO)],
        args: &[
            "simulate",
            "{d}/s.toml",
            "--fill",
            "1.5",
            "--out",
            "{d}/run",
            "--cache",
            "{d}/cache",
        ],
        code: 2,
        names: &["fill"],
    },
    Case {
        name: "--dt -1e-5",
        files: &[("s.toml", SCENARIO)],
        args: &[
            "simulate",
            "{d}/s.toml",
            "--dt",
            "-1e-5",
            "--out",
            "{d}/run",
            "--cache",
            "{d}/cache",
        ],
        code: 2,
        names: &["dt"],
    },
    Case {
        name: "--youngs-modulus inf",
        files: &[("s.toml", SCENARIO)],
        args: &[
            "simulate",
            "{d}/s.toml",
            "--youngs-modulus",
            "inf",
            "--out",
            "{d}/run",
            "--cache",
            "{d}/cache",
        ],
        code: 2,
        names: &["youngs"],
    },
    Case {
        name: "--checkpoint-interval 0",
        files: &[("s.toml", SCENARIO)],
        args: &[
            "simulate",
            "{d}/s.toml",
            "--checkpoint-interval",
            "0",
            "--out",
            "{d}/run",
            "--cache",
            "{d}/cache",
        ],
        code: 2,
        names: &["--checkpoint-interval"],
    },
    Case {
        name: "--progress-interval -1",
        files: &[("s.toml", SCENARIO)],
        args: &[
            "simulate",
            "{d}/s.toml",
            "--progress-interval",
            "-1",
            "--out",
            "{d}/run",
            "--cache",
            "{d}/cache",
        ],
        code: 2,
        names: &["--progress-interval"],
    },
    Case {
        name: "--threads 0",
        files: &[],
        args: &["verify", "--threads", "0", "--only", "incline"],
        code: 2,
        names: &["--threads"],
    },
    Case {
        name: "simulate --cache is a file",
        files: &[("s.toml", SCENARIO), ("beds", "x")],
        args: &[
            "simulate",
            "{d}/s.toml",
            "--out",
            "{d}/run",
            "--cache",
            "{d}/beds",
        ],
        code: 2,
        names: &["--cache", "beds"],
    },
    // study
    Case {
        name: "study missing",
        files: &[],
        args: &["study", "{d}/nope.toml"],
        code: 2,
        names: &["nope.toml"],
    },
    Case {
        name: "study --out is a file",
        files: &[
            (
                "st.toml",
                "name = \"x\"\nmoisture = [\"dry\"]\nfill = [0.1]\nrpm = [5.0]\ngeometry = [\"0L+0I\"]\nrevolutions = 2.0\n",
            ),
            ("taken", "x"),
        ],
        args: &[
            "study",
            "{d}/st.toml",
            "--out",
            "{d}/taken",
            "--cache",
            "{d}/cache",
        ],
        code: 2,
        names: &["taken"],
    },
    Case {
        name: "study with an empty grid in the file",
        files: &[(
            "st.toml",
            "name = \"x\"\nmoisture = [\"dry\"]\nfill = []\nrpm = [5.0]\ngeometry = [\"0L+0I\"]\nrevolutions = 2.0\n",
        )],
        args: &[
            "study",
            "{d}/st.toml",
            "--out",
            "{d}/out",
            "--cache",
            "{d}/cache",
        ],
        code: 2,
        names: &["st.toml", "fill"],
    },
    Case {
        name: "study --cache is a file",
        files: &[
            (
                "st.toml",
                "name = \"x\"\nmoisture = [\"dry\"]\nfill = [0.1]\nrpm = [5.0]\ngeometry = [\"0L+0I\"]\nrevolutions = 2.0\n",
            ),
            ("beds", "x"),
        ],
        args: &[
            "study",
            "{d}/st.toml",
            "--out",
            "{d}/out",
            "--cache",
            "{d}/beds",
        ],
        code: 2,
        names: &["--cache", "beds"],
    },
    // analyze
    Case {
        name: "analyze a missing folder",
        files: &[],
        args: &["analyze", "{d}/nope"],
        code: 2,
        names: &["nope"],
    },
    Case {
        name: "analyze a folder without a run",
        files: &[("empty/readme", "x")],
        args: &["analyze", "{d}/empty"],
        code: 2,
        names: &["empty"],
    },
    Case {
        name: "analyze --threshold 2",
        files: &[("empty/readme", "x")],
        args: &["analyze", "{d}/empty", "--threshold", "2"],
        code: 2,
        names: &["--threshold"],
    },
    // calibrate
    Case {
        name: "calibration missing",
        files: &[],
        args: &["calibrate", "{d}/nope.toml"],
        code: 2,
        names: &["nope.toml"],
    },
    Case {
        name: "calibration not TOML",
        files: &[("c.toml", "name = \n")],
        args: &["calibrate", "{d}/c.toml", "--out", "{d}/out"],
        code: 2,
        names: &["c.toml"],
    },
    Case {
        name: "calibration's manifest missing",
        files: &[(
            "c.toml",
            "name = \"c\"\nmaterial = \"m.toml\"\n[[experiment]]\nmanifest = \"missing/manifest.toml\"\n[parameters]\nsliding_friction_pp = { min = 0.1, max = 0.8 }\n",
        )],
        args: &["calibrate", "{d}/c.toml", "--out", "{d}/out"],
        code: 2,
        names: &["m"],
    },
    // measure
    Case {
        name: "photo missing",
        files: &[],
        args: &[
            "measure",
            "repose",
            "{d}/nope.png",
            "--drum-center",
            "250,250",
            "--drum-radius",
            "200",
        ],
        code: 2,
        names: &["nope.png"],
    },
    Case {
        name: "photo folder without photos",
        files: &[("photos/notes.txt", "x")],
        args: &[
            "measure",
            "repose",
            "{d}/photos",
            "--drum-center",
            "250,250",
            "--drum-radius",
            "200",
        ],
        code: 2,
        names: &["photos"],
    },
    Case {
        name: "--drum-center NaN,200",
        files: &[],
        args: &[
            "measure",
            "repose",
            "{d}/p.png",
            "--drum-center",
            "NaN,200",
            "--drum-radius",
            "200",
        ],
        code: 2,
        names: &["--drum-center"],
    },
    Case {
        name: "--drum-center one number",
        files: &[],
        args: &[
            "measure",
            "repose",
            "{d}/p.png",
            "--drum-center",
            "200",
            "--drum-radius",
            "200",
        ],
        code: 2,
        names: &["--drum-center"],
    },
    Case {
        name: "--drum-radius -5",
        files: &[],
        args: &[
            "measure",
            "repose",
            "{d}/p.png",
            "--drum-center",
            "250,250",
            "--drum-radius",
            "-5",
        ],
        code: 2,
        names: &["--drum-radius"],
    },
    Case {
        name: "circle far outside the photo",
        files: &[],
        args: &[
            "measure",
            "repose",
            "{d}/p.png",
            "--drum-center",
            "5000,5000",
            "--drum-radius",
            "200",
        ],
        code: 2,
        names: &["5000"],
    },
    Case {
        name: "--phase-deg inf",
        files: &[],
        args: &[
            "measure",
            "discharge",
            "{d}/p.png",
            "--drum-center",
            "250,250",
            "--drum-radius",
            "220",
            "--configuration",
            "10L+0I",
            "--rpm",
            "5",
            "--frame-rate",
            "10",
            "--phase-deg",
            "inf",
        ],
        code: 2,
        names: &["--phase-deg"],
    },
    Case {
        name: "--frame-rate NaN",
        files: &[],
        args: &[
            "measure",
            "discharge",
            "{d}/p.png",
            "--drum-center",
            "250,250",
            "--drum-radius",
            "220",
            "--configuration",
            "10L+0I",
            "--rpm",
            "5",
            "--frame-rate",
            "NaN",
        ],
        code: 2,
        names: &["--frame-rate"],
    },
    Case {
        name: "--configuration garbage",
        files: &[],
        args: &[
            "measure",
            "discharge",
            "{d}/p.png",
            "--drum-center",
            "250,250",
            "--drum-radius",
            "220",
            "--rpm",
            "5",
            "--frame-rate",
            "10",
            "--configuration",
            "ten lifters",
        ],
        code: 2,
        names: &["ten lifters"],
    },
    Case {
        name: "manifest missing",
        files: &[],
        args: &["measure", "repose", "--manifest", "{d}/nope.toml"],
        code: 2,
        names: &["nope.toml"],
    },
    Case {
        name: "lifters never seen full on plain-drum photos",
        files: &[],
        args: &[
            "measure",
            "discharge",
            "{d}/frames",
            "--drum-center",
            "250,250",
            "--drum-radius",
            "220",
            "--configuration",
            "10L+0I",
            "--rpm",
            "5",
            "--frame-rate",
            "10",
            "--phase-deg",
            "0",
        ],
        code: 1,
        names: &["lifter"],
    },
    // bench
    Case {
        name: "bench --seconds -1",
        files: &[],
        args: &["bench", "--seconds", "-1", "--cache", "{d}/cache"],
        code: 2,
        names: &["--seconds"],
    },
    Case {
        name: "bench --dt NaN",
        files: &[],
        args: &["bench", "--dt", "NaN", "--cache", "{d}/cache"],
        code: 2,
        names: &["--dt"],
    },
];

/// A plain-drum photo of a bed at 30 degrees (500x500, drum at 250,250 radius ~220) as `p.png`.
fn photo(dir: &Path) {
    let scene = DrumScene::centred(500, 500);
    let surface = BedSurface {
        angle_deg: 30.0,
        fill_fraction: 0.3,
        ..Default::default()
    };
    let (img, _) = bed_photo(&scene, &surface, &Effects::default(), 7);
    img.save(dir.join("p.png")).unwrap();
}

/// Runs drumcal, killed after `limit` (a bad input accepted would start a long run): (exit
/// code, -1 when killed; stderr).
fn run_for_at_most(args: &[&str], limit: Duration) -> (i32, String) {
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_drumcal"))
        .args(args)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("runs");
    let mut err = child.stderr.take().unwrap();
    let reader = std::thread::spawn(move || {
        let mut s = String::new();
        std::io::Read::read_to_string(&mut err, &mut s).ok();
        s
    });
    let start = Instant::now();
    let code = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status.code().unwrap_or(-1);
        }
        if start.elapsed() > limit {
            child.kill().ok();
            child.wait().ok();
            break -1;
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    (code, reader.join().unwrap())
}

/// Twelve photos of a plain drum turning at 5 rpm, 10 frames a second (no lifter to see).
fn frames(dir: &Path) {
    std::fs::create_dir_all(dir).unwrap();
    let scene = DrumScene::centred(500, 500);
    for k in 0..12 {
        let surface = BedSurface {
            angle_deg: 30.0 + (k % 3) as f64,
            fill_fraction: 0.3,
            ..Default::default()
        };
        let (img, _) = bed_photo(&scene, &surface, &Effects::default(), 100 + k);
        img.save(dir.join(format!("f{k:02}.png"))).unwrap();
    }
}

#[test]
fn every_malformed_input_is_named_with_its_exit_code() {
    let mut failures = Vec::new();
    for case in CASES {
        let dir = tempfile::tempdir().unwrap();
        photo(dir.path());
        if case.args.contains(&"{d}/frames") {
            frames(&dir.path().join("frames"));
        }
        for (name, text) in case.files {
            let p = dir.path().join(name);
            std::fs::create_dir_all(p.parent().unwrap()).unwrap();
            std::fs::write(p, text).unwrap();
        }
        let d = dir.path().to_str().unwrap();
        let args: Vec<String> = case.args.iter().map(|a| a.replace("{d}", d)).collect();
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let (code, stderr) = run_for_at_most(&args, Duration::from_secs(60));
        let lower = stderr.to_lowercase();
        let missing: Vec<_> = case
            .names
            .iter()
            .filter(|w| !lower.contains(&w.to_lowercase()))
            .collect();
        if code != case.code || !missing.is_empty() || stderr.contains("panicked") {
            failures.push(format!(
                "{}: exit {code} (want {}), missing {missing:?}\n{stderr}",
                case.name, case.code
            ));
        }
    }
    assert!(
        failures.is_empty(),
        "{} of {} cases:\n{}",
        failures.len(),
        CASES.len(),
        failures.join("\n")
    );
}
