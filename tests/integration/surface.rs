//! The angle a lab reports (issue 29): the central fit window on S-shaped surfaces, the cubic
//! surface shape, averaged (blurred) interfaces, the interface fluctuation and the polarity
//! message, on generated photos with known truth.

use drumcal::vision::synthetic::{
    BedSurface, DrumScene, Effects, InterfaceRamp, averaged_bed_photo, bed_photo,
};
use drumcal::vision::{
    FitWindow, PhotoProblem, Polarity, ReposeOptions, RotationSense, measure_repose_batch,
    measure_repose_image,
};
use image::{DynamicImage, GrayImage, RgbImage};

use crate::drumcal;

fn grey(img: &RgbImage) -> GrayImage {
    DynamicImage::ImageRgb8(img.clone()).to_luma8()
}

fn opts(scene: &DrumScene, window: FitWindow) -> ReposeOptions {
    let mut o = ReposeOptions {
        window,
        ..Default::default()
    };
    o.photo.drum = Some(scene.circle);
    o.photo.sense = scene.sense;
    o
}

/// A powder drum: particles 1/150 of the diameter (fine powder in an 84 mm drum shows as a
/// nearly smooth surface).
fn powder(width: u32, bed_light: bool, sense: RotationSense) -> DrumScene {
    let s = DrumScene {
        bed_light,
        sense,
        ..DrumScene::centred(width, width)
    };
    DrumScene {
        particle_diameter_px: 2.0 * s.circle.radius / 150.0,
        ..s
    }
}

#[test]
fn s_shaped_surfaces_central_window_and_cubic_tangent_match_the_drawn_truth() {
    let mut seed = 300;
    for (angle, cubic, fill, bed_light, sense) in [
        (40.0, 110.0, 0.35, true, RotationSense::Clockwise),
        (32.0, 80.0, 0.3, false, RotationSense::Clockwise),
        (45.0, 120.0, 0.4, true, RotationSense::Counterclockwise),
        (36.0, 90.0, 0.3, false, RotationSense::Counterclockwise),
    ] {
        seed += 1;
        let scene = powder(600, bed_light, sense);
        let surface = BedSurface {
            angle_deg: angle,
            fill_fraction: fill,
            s_cubic_px: cubic,
            airborne: 4,
            ..Default::default()
        };
        let fx = Effects {
            noise_sigma: 8.0,
            blur_sigma: 1.0,
            lighting_gradient: 0.3,
            lighting_direction_deg: 60.0,
            rim_reflections: 2,
        };
        let (img, truth) = bed_photo(&scene, &surface, &fx, seed);
        let g = grey(&img);
        let whole = measure_repose_image(&g, &opts(&scene, FitWindow::WholeChord)).unwrap();
        let central = measure_repose_image(&g, &opts(&scene, FitWindow::Central(0.2))).unwrap();
        let tangent = truth.central_tangent_deg();
        assert!((tangent - angle).abs() < 1e-9);
        // The S makes the whole-chord line flatter by degrees, as on a cascading bed.
        let ls = truth.ls_angle_deg(0.08);
        assert!(tangent - ls > 2.5, "{angle}: whole-chord truth {ls:.2}");
        assert!(
            (whole.angle_deg - ls).abs() < 0.5,
            "{angle}: whole {:.2} vs {ls:.2}",
            whole.angle_deg
        );
        let window_truth = truth.window_angle_deg(0.08, 0.2);
        for (what, got, want) in [
            ("central window", central.angle_deg, window_truth),
            (
                "cubic central tangent",
                central.shape.unwrap().central_tangent_deg,
                tangent,
            ),
        ] {
            assert!(
                (got - want).abs() < 0.5,
                "{angle} deg, cubic {cubic} px, light {bed_light}, {sense:?}: {what} {got:.2} \
                 vs truth {want:.2}"
            );
        }
        // The central window reads close to the central tangent (its line averages the S
        // over +-0.2 R), far closer than the whole chord.
        assert!(
            (central.angle_deg - tangent).abs() < 1.0,
            "{angle}: {:.2}",
            central.angle_deg
        );
        // The cubic describes the whole surface whatever the window; the steepest tangent of
        // this S is at the centre.
        let shape = central.shape.unwrap();
        assert_eq!(Some(shape), whole.shape);
        assert!(
            central.surface.len() == whole.surface.len()
                && central.boundary.len() < whole.boundary.len() / 2
        );
        assert!(
            shape.max_tangent_deg >= shape.central_tangent_deg
                && shape.max_tangent_deg - tangent < 1.0,
            "{shape:?}"
        );
    }
}

#[test]
fn averaged_interfaces_are_measured_at_the_mid_level_of_the_ramp() {
    let mut seed = 400;
    for (ramp, bed_light, angle, cubic) in [
        (InterfaceRamp::Gaussian(10.0), true, 35.0, 0.0),
        (InterfaceRamp::Gaussian(20.0), false, 30.0, 90.0),
        (InterfaceRamp::Box(10.0), false, 42.0, 0.0),
        (InterfaceRamp::Box(30.0), true, 38.0, 100.0),
        (InterfaceRamp::Gaussian(15.0), true, 28.0, 60.0),
    ] {
        seed += 1;
        let scene = DrumScene {
            bed_light,
            ..DrumScene::centred(600, 600)
        };
        let surface = BedSurface {
            angle_deg: angle,
            fill_fraction: 0.3,
            s_cubic_px: cubic,
            ..Default::default()
        };
        let fx = Effects {
            noise_sigma: 5.0,
            lighting_gradient: 0.3,
            lighting_direction_deg: 120.0,
            ..Default::default()
        };
        let (img, truth) = averaged_bed_photo(&scene, &surface, ramp, &fx, seed);
        let g = grey(&img);
        let whole = measure_repose_image(&g, &opts(&scene, FitWindow::WholeChord)).unwrap();
        let central = measure_repose_image(&g, &opts(&scene, FitWindow::Central(0.2))).unwrap();
        let label = format!("{ramp:?}, light {bed_light}, {angle} deg, cubic {cubic}");
        // Mid-level: the boundary points lie on the drawn surface (the 50 % level of the ramp),
        // not towards either plateau. A boundary at 25 % or 75 % of a ramp lies 0.67 sigma
        // (Gaussian) or a quarter of the width (box) off it.
        let offset = whole
            .surface
            .iter()
            .map(|&(x, y)| y - truth.y_at(x))
            .sum::<f64>()
            / whole.surface.len() as f64;
        let width = match ramp {
            InterfaceRamp::Gaussian(s) => 2.0 * s,
            InterfaceRamp::Box(w) => w,
        };
        assert!(
            offset.abs() < 0.1 * width + 0.5,
            "{label}: boundary {offset:.2} px off the mid-level"
        );
        let ls = truth.ls_angle_deg(0.08);
        assert!(
            (whole.angle_deg - ls).abs() < 0.5,
            "{label}: whole {:.2} vs {ls:.2}",
            whole.angle_deg
        );
        let want = truth.window_angle_deg(0.08, 0.2);
        assert!(
            (central.angle_deg - want).abs() < 0.5,
            "{label}: central {:.2} vs {want:.2}",
            central.angle_deg
        );
    }
}

#[test]
fn a_blurred_particle_photo_keeps_its_angle() {
    // A single photo of powder blurred by a Gaussian of 12 px: the bed becomes a plateau and
    // its surface a ramp, as in an averaged image. (Particles 1/50 of D, 11 px, leave lumps
    // that move a +-0.2 R line by half a degree whatever the threshold.)
    for (seed, bed_light) in [(501, true), (502, false)] {
        let scene = powder(600, bed_light, RotationSense::Clockwise);
        let surface = BedSurface {
            angle_deg: 33.0,
            s_cubic_px: 80.0,
            ..Default::default()
        };
        let fx = Effects {
            blur_sigma: 12.0,
            noise_sigma: 4.0,
            ..Default::default()
        };
        let (img, truth) = bed_photo(&scene, &surface, &fx, seed);
        let m = measure_repose_image(&grey(&img), &opts(&scene, FitWindow::Central(0.2))).unwrap();
        let want = truth.window_angle_deg(0.08, 0.2);
        assert!(
            (m.angle_deg - want).abs() < 0.5,
            "light {bed_light}: {:.2} vs {want:.2}",
            m.angle_deg
        );
    }
}

#[test]
fn fluctuation_of_a_photo_set_is_its_known_jitter_in_units_of_r() {
    let dir = tempfile::tempdir().unwrap();
    let scene = DrumScene::centred(500, 500);
    let shifts = [-5.3, -1.7, 0.4, 2.9, 6.1, -2.2, 1.1];
    let mut paths = Vec::new();
    for (k, &shift_px) in shifts.iter().enumerate() {
        let surface = BedSurface {
            angle_deg: 34.0,
            s_cubic_px: 70.0,
            shift_px,
            ..Default::default()
        };
        let fx = Effects {
            noise_sigma: 4.0,
            ..Default::default()
        };
        let (img, _) = averaged_bed_photo(
            &scene,
            &surface,
            InterfaceRamp::Gaussian(6.0),
            &fx,
            600 + k as u64,
        );
        let p = dir.path().join(format!("avg{k}.png"));
        img.save(&p).unwrap();
        paths.push(p);
    }
    let n = shifts.len() as f64;
    let mean = shifts.iter().sum::<f64>() / n;
    let std = (shifts.iter().map(|s| (s - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
    let want = std / scene.circle.radius;
    let batch = measure_repose_batch(&paths, &opts(&scene, FitWindow::Central(0.2))).unwrap();
    assert!(batch.failures.is_empty());
    let got = batch.report.fluctuation_r.unwrap();
    assert!(
        (got - want).abs() < 0.05 * want,
        "fluctuation {got:.5} R, jitter {want:.5} R"
    );
    assert_eq!(batch.report.window, Some(0.2));
    // One photo: no fluctuation.
    let one = measure_repose_batch(&paths[..1], &opts(&scene, FitWindow::WholeChord)).unwrap();
    assert_eq!((one.report.fluctuation_r, one.report.window), (None, None));
}

#[test]
fn a_wrong_polarity_says_which_the_image_looks_like() {
    for (seed, bed_light) in [(701u64, false), (702, true)] {
        let scene = DrumScene {
            bed_light,
            ..DrumScene::centred(500, 500)
        };
        let (img, _) = bed_photo(&scene, &BedSurface::default(), &Effects::default(), seed);
        let g = grey(&img);
        let mut o = opts(&scene, FitWindow::WholeChord);
        let (wrong, right, flag) = if bed_light {
            (Polarity::Dark, Polarity::Light, "--bed light")
        } else {
            (Polarity::Light, Polarity::Dark, "--bed dark")
        };
        o.photo.polarity = wrong;
        let e = measure_repose_image(&g, &o).unwrap_err();
        assert!(
            matches!(&e, PhotoProblem::WrongPolarity { looks, .. }
                if *looks == if bed_light { "light" } else { "dark" }),
            "{e:?}"
        );
        let text = e.to_string();
        assert!(text.contains(flag) && text.contains("looks like"), "{text}");
        o.photo.polarity = right;
        let m = measure_repose_image(&g, &o).unwrap();
        assert!((m.angle_deg - 30.0).abs() < 0.5);
    }
}

#[test]
fn cli_window_flag_manifest_key_and_polarity_message() {
    let dir = tempfile::tempdir().unwrap();
    let scene = powder(500, false, RotationSense::Clockwise);
    let surface = BedSurface {
        angle_deg: 38.0,
        fill_fraction: 0.35,
        s_cubic_px: 90.0,
        ..Default::default()
    };
    let mut truth = None;
    for k in 0..2 {
        let (img, t) = bed_photo(&scene, &surface, &Effects::default(), 800 + k);
        img.save(dir.path().join(format!("p{k}.png"))).unwrap();
        truth = Some(t);
    }
    let truth = truth.unwrap();
    let folder = dir.path().to_str().unwrap().to_string();
    let c = format!("{},{}", scene.circle.cx, scene.circle.cy);
    let r = scene.circle.radius.to_string();
    let base = [
        "measure",
        "repose",
        &folder,
        "--drum-center",
        &c,
        "--drum-radius",
        &r,
    ];
    let run = |extra: &[&str]| {
        let args: Vec<&str> = base.iter().copied().chain(extra.iter().copied()).collect();
        drumcal(&args)
    };
    let (code, stdout, stderr) = run(&["--window", "0.2", "--json"]);
    assert_eq!(code, 0, "{stderr}");
    let v: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();
    assert_eq!(v["window"], 0.2);
    let mean = v["mean_deg"].as_f64().unwrap();
    assert!(
        (mean - truth.window_angle_deg(0.08, 0.2)).abs() < 0.5,
        "{mean}"
    );
    let tangent = v["images"][0]["central_tangent_deg"].as_f64().unwrap();
    assert!((tangent - 38.0).abs() < 0.5, "{tangent}");
    assert!(v["fluctuation_r"].as_f64().is_some(), "{stdout}");
    // Without the flag: the whole chord, flatter, and said so in the table.
    let (code, stdout, _) = run(&[]);
    assert_eq!(code, 0);
    assert!(stdout.contains("fit window: the whole chord"), "{stdout}");
    let (_, stdout, _) = run(&["--window", "0.2"]);
    assert!(
        stdout.contains("fit window: the columns |x - cx| <= 0.2 R"),
        "{stdout}"
    );
    for bad in ["0", "1.5", "-0.2", "nan"] {
        let (code, _, stderr) = run(&["--window", bad]);
        assert_eq!(code, 2, "--window {bad}: {stderr}");
        assert!(
            stderr.contains("--window") && stderr.contains("0 < W <= 1"),
            "{stderr}"
        );
    }
    // The manifest's window, and a bad one named by its key.
    let manifest = |window: &str| {
        format!(
            "[drum]\nconfiguration = \"0L+0I\"\ndiameter_m = 0.2\nlength_m = 0.05\n\n[photos]\n\
             folder = \".\"\ncentre_px = [{}, {}]\nradius_px = {r}\n{window}\n\n\
             [operating_point]\nmaterial = \"beech\"\nmoisture_percent = 0.0\n\
             fill_percent = 35.0\nspeed_rpm = 5.0\n",
            scene.circle.cx, scene.circle.cy
        )
    };
    let mf = dir.path().join("manifest.toml");
    std::fs::write(&mf, manifest("window = 0.2")).unwrap();
    let mfs = mf.to_str().unwrap();
    let (code, stdout, stderr) = drumcal(&["measure", "repose", "--manifest", mfs, "--json"]);
    assert_eq!(code, 0, "{stderr}");
    let m: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();
    assert_eq!(
        (m["window"].clone(), m["mean_deg"].clone()),
        (v["window"].clone(), v["mean_deg"].clone())
    );
    std::fs::write(&mf, manifest("window = 1.5")).unwrap();
    let (code, _, stderr) = drumcal(&["measure", "repose", "--manifest", mfs]);
    assert_eq!(code, 2, "{stderr}");
    assert!(
        stderr.contains("photos.window") && stderr.contains("1.5"),
        "{stderr}"
    );
    // A dark bed measured as light: exit 1, the message suggests --bed dark.
    let (code, _, stderr) = run(&["--bed", "light"]);
    assert_eq!(code, 1, "{stderr}");
    assert!(
        stderr.contains("looks like a dark bed") && stderr.contains("--bed dark"),
        "{stderr}"
    );
}
