//! Hostile command-line values and photo inputs (issue 28): every bad input exits 2 naming the
//! flag, file or value; a measurement that saw nothing to measure exits 1 saying what it saw.

use super::drumcal;
use std::path::Path;

use drumcal::vision::synthetic::{BedSurface, DrumScene, Effects, bed_photo};

/// Commands and the number flags they take, with whatever else the command needs to parse.
const NUMBER_FLAGS: &[(&[&str], &[&str])] = &[
    (
        &["simulate", "--drum", "0L+0I"],
        &[
            "--fill",
            "--rpm",
            "--revolutions",
            "--seconds",
            "--dt",
            "--youngs-modulus",
            "--checkpoint-interval",
            "--progress-interval",
        ],
    ),
    (&["bench"], &["--seconds", "--dt"]),
    (&["analyze", "run"], &["--threshold"]),
    (&["study", "study.toml"], &["--fill", "--rpm"]),
    (
        &["measure", "repose", "p.png", "--drum-center", "10,10"],
        &["--drum-radius"],
    ),
    (
        &["measure", "repose", "p.png", "--drum-radius", "10"],
        &["--drum-center"],
    ),
    (&["measure", "repose", "p.png"], &["--window"]),
    (
        &["measure", "discharge", "p.png", "--configuration", "10L+0I"],
        &["--rpm", "--phase-deg", "--frame-rate", "--diameter"],
    ),
];

#[test]
fn every_number_flag_refuses_nan_and_infinities_naming_the_flag() {
    for (command, flags) in NUMBER_FLAGS {
        for flag in *flags {
            for value in ["NaN", "inf", "-inf"] {
                let point;
                let value = if *flag == "--drum-center" {
                    point = format!("{value},200");
                    point.as_str()
                } else {
                    value
                };
                let mut args = command.to_vec();
                args.extend([*flag, value]);
                let (code, _, stderr) = drumcal(&args);
                assert_eq!(code, 2, "{args:?}: {stderr}");
                assert!(
                    stderr.contains(&format!("{flag} {value}: "))
                        && stderr.contains("not a finite number")
                        && !stderr.contains("unexpected argument"),
                    "{args:?}: {stderr}"
                );
            }
        }
    }
}

#[test]
fn out_of_range_flags_are_refused_naming_the_flag_and_what_to_give() {
    for (args, says) in [
        (
            &["simulate", "--drum", "0L+0I", "--seconds", "-1"][..],
            "--seconds -1: give a positive duration (s)",
        ),
        (
            &["simulate", "--drum", "0L+0I", "--revolutions", "-2"],
            "--revolutions -2: give a positive number of revolutions",
        ),
        // Was accepted, and a progress interval this long panicked in the standard library.
        (
            &[
                "simulate",
                "--drum",
                "0L+0I",
                "--progress-interval",
                "1e300",
            ],
            "--progress-interval 1e300: give the wall seconds between progress lines",
        ),
        (
            &["bench", "--seconds", "1e12"],
            "--seconds 1e12: give the wall seconds to measure",
        ),
        (
            &["analyze", "run", "--threshold", "-0.5"],
            "--threshold -0.5: give a solid fraction in (0, 1)",
        ),
        (
            &["study", "s.toml", "--rpm", "-1"],
            "--rpm -1: give a speed of the study in rpm, >= 0",
        ),
        (
            &["measure", "discharge", "p.png", "--phase-deg", "-400"],
            "--phase-deg -400: give an angle in degrees, -360 to 360",
        ),
        (
            &["measure", "discharge", "p.png", "--frame-rate", "0"],
            "--frame-rate 0: give the frame rate in Hz (> 0)",
        ),
        (
            &["measure", "discharge", "p.png", "--rpm", "-5"],
            "--rpm -5: give the drum speed in rpm (> 0)",
        ),
        (
            &[
                "measure",
                "repose",
                "p.png",
                "--drum-center",
                "10,10",
                "--drum-radius",
                "-3",
            ],
            "--drum-radius -3: give the drum's inner radius in pixels (> 0)",
        ),
        (
            &["measure", "repose", "p.png", "--drum-radius", "9"],
            "the following required arguments were not provided",
        ),
    ] {
        let (code, _, stderr) = drumcal(args);
        assert_eq!(code, 2, "{args:?}: {stderr}");
        assert!(
            stderr.contains(says) && !stderr.contains("tip: to pass"),
            "{args:?}: {stderr}"
        );
    }
}

#[test]
fn threads_far_beyond_the_cores_are_capped_with_a_warning() {
    let (code, stdout, stderr) = drumcal(&["--threads", "100000", "verify", "--only", "incline"]);
    assert_eq!(code, 0, "{stderr}");
    assert!(stdout.contains("incline_slide"), "{stdout}");
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    assert!(
        stderr.contains("warning: --threads 100000 is more than 4 per core")
            && stderr.contains(&format!("using {} threads", 4 * cores)),
        "{stderr}"
    );
    // Within the cap: no warning.
    let (code, _, stderr) = drumcal(&["--threads", "2", "verify", "--only", "incline"]);
    assert_eq!(code, 0);
    assert!(!stderr.contains("warning"), "{stderr}");
}

/// Plain-drum photos (no lifters) of a bed reaching the 9 o'clock wall, in `dir`; the circle
/// as the flags' values.
fn plain_photos(dir: &Path, n: u64) -> (String, String) {
    let scene = DrumScene::centred(300, 300);
    let surface = BedSurface {
        angle_deg: 35.0,
        fill_fraction: 0.3,
        ..Default::default()
    };
    for k in 0..n {
        let (img, _) = bed_photo(&scene, &surface, &Effects::default(), 100 + k);
        img.save(dir.join(format!("p{k:02}.png"))).unwrap();
    }
    (
        format!("{},{}", scene.circle.cx, scene.circle.cy),
        scene.circle.radius.to_string(),
    )
}

#[test]
fn discharge_on_plain_drum_photos_is_a_failure_naming_what_each_photo_showed() {
    let dir = tempfile::tempdir().unwrap();
    let (c, r) = plain_photos(dir.path(), 12);
    let folder = dir.path().to_str().unwrap();
    let args = [
        "measure",
        "discharge",
        folder,
        "--configuration",
        "10L+0I",
        "--rpm",
        "10",
        "--frame-rate",
        "10",
        "--drum-center",
        &c,
        "--drum-radius",
        &r,
    ];
    // Before: pockets leaving the bed at the wall were taken for two discharges at 31 deg,
    // exit 0.
    let (code, stdout, stderr) = drumcal(&args);
    assert_eq!(code, 1, "{stdout}{stderr}");
    assert!(stdout.trim().is_empty(), "no table, no mean: {stdout}");
    assert!(
        stderr.contains("no lifter was seen discharging in the 12 frames")
            && stderr.contains("a plain drum has none")
            && stderr.contains("p08.png: lifters 1, 2, 3, 4, 10 in the search range")
            && stderr.contains("filled by the bed only"),
        "{stderr}"
    );
    // One unreadable frame among them: still no discharge, and the bad frame is named as bad
    // input (exit 2).
    std::fs::write(dir.path().join("p12.png"), b"").unwrap();
    let (code, _, stderr) = drumcal(&args);
    assert_eq!(code, 2, "{stderr}");
    assert!(
        stderr.contains("p12.png") && stderr.contains("the file is empty"),
        "{stderr}"
    );
}

#[test]
fn a_given_circle_outside_the_photos_is_bad_input_naming_it_and_the_image_size() {
    let dir = tempfile::tempdir().unwrap();
    plain_photos(dir.path(), 2);
    let folder = dir.path().to_str().unwrap();
    let (code, stdout, stderr) = drumcal(&[
        "measure",
        "repose",
        folder,
        "--drum-center",
        "250,150",
        "--drum-radius",
        "135",
    ]);
    assert_eq!(code, 2, "{stdout}{stderr}");
    assert!(
        stderr.contains("centre 250.0,150.0, radius 135.0 px")
            && stderr.contains("300x300 image")
            && stderr.contains("p00.png")
            && stderr.contains("from --drum-center and --drum-radius"),
        "{stderr}"
    );
}

#[test]
fn unusable_photo_files_are_bad_input_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let (c, r) = plain_photos(dir.path(), 2);
    let circle = ["--drum-center", c.as_str(), "--drum-radius", r.as_str()];
    let repose = |photos: &[&str]| {
        let mut args = vec!["measure", "repose"];
        args.extend(photos);
        args.extend(circle);
        drumcal(&args)
    };
    // An empty file and a text file named as photos, beside a good one: the good one is
    // reported, the bad ones named, exit 2.
    let empty = dir.path().join("empty.png");
    std::fs::write(&empty, b"").unwrap();
    let text = dir.path().join("notes.jpg");
    std::fs::write(&text, b"not a photo").unwrap();
    let good = dir.path().join("p00.png");
    let (code, stdout, stderr) = repose(&[
        good.to_str().unwrap(),
        empty.to_str().unwrap(),
        text.to_str().unwrap(),
    ]);
    assert_eq!(code, 2, "{stderr}");
    assert!(
        stdout.contains("p00.png"),
        "the good photo is reported: {stdout}"
    );
    assert!(
        stderr.contains("empty.png: the file is empty")
            && stderr.contains("notes.jpg")
            && stderr.contains("2 of 3 photos cannot be used as given"),
        "{stderr}"
    );
    // A folder without photos.
    let none = tempfile::tempdir().unwrap();
    std::fs::write(none.path().join("readme.txt"), b"x").unwrap();
    let (code, _, stderr) = repose(&[none.path().to_str().unwrap()]);
    assert_eq!(code, 2, "{stderr}");
    assert!(
        stderr.contains("no image files") && stderr.contains(none.path().to_str().unwrap()),
        "{stderr}"
    );
    // A manifest that lists a folder as a photo.
    let sub = dir.path().join("shots.png");
    std::fs::create_dir(&sub).unwrap();
    let m = dir.path().join("m.toml");
    std::fs::write(
        &m,
        format!(
            "[drum]\nconfiguration = \"0L+0I\"\ndiameter_m = 0.2\nlength_m = 0.05\n\
             [photos]\nfiles = [\"shots.png\"]\ncentre_px = [{c}]\nradius_px = {r}\n\
             [operating_point]\nmaterial = \"beech\"\nmoisture_percent = 0\n\
             fill_percent = 15\nspeed_rpm = 5\n"
        ),
    )
    .unwrap();
    let (code, _, stderr) = drumcal(&["measure", "repose", "--manifest", m.to_str().unwrap()]);
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains("shots.png"), "{stderr}");
}

#[test]
fn a_photo_that_reads_but_cannot_be_measured_is_a_failure_not_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    let (c, r) = plain_photos(dir.path(), 1);
    let blank = dir.path().join("blank.png");
    image::GrayImage::from_pixel(300, 300, image::Luma([90]))
        .save(&blank)
        .unwrap();
    let (code, stdout, stderr) = drumcal(&[
        "measure",
        "repose",
        dir.path().to_str().unwrap(),
        "--drum-center",
        &c,
        "--drum-radius",
        &r,
    ]);
    assert_eq!(code, 1, "{stderr}");
    assert!(stdout.contains("p00.png"), "{stdout}");
    assert!(
        stderr.contains("blank.png") && stderr.contains("uniform image"),
        "{stderr}"
    );
}

#[test]
fn bench_with_a_file_for_its_cache_folder_is_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("cache");
    std::fs::write(&file, b"x").unwrap();
    // Before: it benchmarked, and the settled bed was silently not kept.
    let (code, _, stderr) = drumcal(&[
        "bench",
        "--seconds",
        "0.01",
        "--cache",
        file.to_str().unwrap(),
    ]);
    assert_eq!(code, 2, "{stderr}");
    assert!(
        stderr.contains(&format!("--cache {}: a file, not a folder", file.display())),
        "{stderr}"
    );
}
