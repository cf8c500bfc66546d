//! Integration tests of the photo pipeline on generated images with known truth.

use std::path::{Path, PathBuf};

use drumcal::vision::synthetic::{
    BedSurface, DrumScene, Effects, LifterScene, bed_photo, lifter_frame,
};
use drumcal::vision::{
    DischargeOptions, DrumCircle, FitWindow, LifterGeometry, PhotoProblem, Polarity, ReposeOptions,
    RimOptions, RotationSense, detect_drum_circle, frames_at_rate, measure_discharge_images,
    measure_discharge_sequence, measure_repose_batch, measure_repose_batch_with_overlays,
    measure_repose_file, measure_repose_image,
};
use image::{DynamicImage, GrayImage, RgbImage};

fn grey(img: &RgbImage) -> GrayImage {
    DynamicImage::ImageRgb8(img.clone()).to_luma8()
}

fn hard() -> Effects {
    Effects {
        noise_sigma: 15.0,
        blur_sigma: 1.5,
        lighting_gradient: 0.6,
        lighting_direction_deg: 30.0,
        rim_reflections: 3,
    }
}

fn opts_for(scene: &DrumScene) -> ReposeOptions {
    let mut o = ReposeOptions::default();
    o.photo.drum = Some(scene.circle);
    o.photo.sense = scene.sense;
    o
}

#[test]
fn straight_surfaces_are_measured_within_half_a_degree() {
    let mut seed = 10;
    for bed_light in [true, false] {
        for angle in [15.0, 25.0, 35.0, 50.0] {
            for (effects, airborne) in [
                (
                    Effects {
                        noise_sigma: 6.0,
                        ..Default::default()
                    },
                    0,
                ),
                (hard(), 6),
            ] {
                seed += 1;
                let scene = DrumScene {
                    bed_light,
                    ..DrumScene::centred(600, 600)
                };
                let surface = BedSurface {
                    angle_deg: angle,
                    fill_fraction: 0.3,
                    airborne,
                    ..Default::default()
                };
                let (img, truth) = bed_photo(&scene, &surface, &effects, seed);
                let m = measure_repose_image(&grey(&img), &opts_for(&scene)).unwrap();
                let expected = truth.ls_angle_deg(0.08);
                assert!((expected - angle).abs() < 1e-6);
                assert!(
                    (m.angle_deg - angle).abs() < 0.5,
                    "light {bed_light} angle {angle} effects {effects:?}: measured {:.2}",
                    m.angle_deg
                );
                assert_eq!(m.bed_is_light, bed_light, "auto polarity");
                assert!(m.boundary.len() > 200 && m.residual_px < 8.0);
            }
        }
    }
}

#[test]
fn s_shaped_surfaces_match_the_least_squares_line_of_the_true_surface() {
    for (i, (angle, amplitude)) in [(15.0, 10.0), (25.0, -12.0), (35.0, 12.0), (50.0, 8.0)]
        .into_iter()
        .enumerate()
    {
        let scene = DrumScene::centred(600, 600);
        let surface = BedSurface {
            angle_deg: angle,
            fill_fraction: 0.35,
            s_amplitude_px: amplitude,
            airborne: 3,
            ..Default::default()
        };
        let (img, truth) = bed_photo(
            &scene,
            &surface,
            &Effects {
                noise_sigma: 8.0,
                blur_sigma: 1.0,
                ..Default::default()
            },
            100 + i as u64,
        );
        let m = measure_repose_image(&grey(&img), &opts_for(&scene)).unwrap();
        let expected = truth.ls_angle_deg(0.08);
        assert!(
            (expected - angle).abs() > 0.5,
            "the S-shape should move the LS angle"
        );
        assert!(
            (m.angle_deg - expected).abs() < 0.5,
            "angle {angle}: measured {:.2}, truth {expected:.2}",
            m.angle_deg
        );
    }
}

#[test]
fn counterclockwise_drum_reports_a_positive_angle_for_a_bed_rising_on_the_right() {
    let scene = DrumScene {
        sense: RotationSense::Counterclockwise,
        ..DrumScene::centred(600, 600)
    };
    let (img, _) = bed_photo(
        &scene,
        &BedSurface {
            angle_deg: 30.0,
            ..Default::default()
        },
        &hard(),
        5,
    );
    let m = measure_repose_image(&grey(&img), &opts_for(&scene)).unwrap();
    assert!((m.angle_deg - 30.0).abs() < 0.5, "{}", m.angle_deg);
    let mut cw = opts_for(&scene);
    cw.photo.sense = RotationSense::Clockwise;
    let m_cw = measure_repose_image(&grey(&img), &cw).unwrap();
    assert!((m_cw.angle_deg + 30.0).abs() < 0.5, "{}", m_cw.angle_deg);
}

#[test]
fn central_window_fits_fewer_points_and_agrees_on_a_straight_surface() {
    let scene = DrumScene::centred(600, 600);
    let (img, _) = bed_photo(
        &scene,
        &BedSurface {
            angle_deg: 35.0,
            ..Default::default()
        },
        &Effects::default(),
        8,
    );
    let whole = measure_repose_image(&grey(&img), &opts_for(&scene)).unwrap();
    let central = measure_repose_image(
        &grey(&img),
        &ReposeOptions {
            window: FitWindow::Central(0.4),
            ..opts_for(&scene)
        },
    )
    .unwrap();
    assert!(central.boundary.len() < whole.boundary.len() * 2 / 3);
    assert!(
        (central.angle_deg - 35.0).abs() < 1.0,
        "{}",
        central.angle_deg
    );
}

#[test]
fn rim_is_detected_and_the_detected_circle_measures_the_same_angle() {
    for (seed, bed_light, effects) in [(21u64, true, Effects::default()), (22, false, hard())] {
        let mut scene = DrumScene {
            bed_light,
            ..DrumScene::centred(640, 560)
        };
        scene.circle = DrumCircle {
            cx: 330.0,
            cy: 270.0,
            radius: 240.0,
        };
        let (img, _) = bed_photo(
            &scene,
            &BedSurface {
                angle_deg: 32.0,
                ..Default::default()
            },
            &effects,
            seed,
        );
        let c = detect_drum_circle(&grey(&img), &RimOptions::default()).unwrap();
        let err = (c.cx - 330.0).hypot(c.cy - 270.0);
        // Within a pixel for centre and radius (0.4 % of the radius), also under noise, blur,
        // uneven light and reflections.
        assert!(
            err < 1.0 && (c.radius - 240.0).abs() < 1.0,
            "light {bed_light}: detected {c:?}"
        );
        let mut o = ReposeOptions::default();
        o.photo.polarity = Polarity::Auto;
        let m = measure_repose_image(&grey(&img), &o).unwrap();
        assert!((m.angle_deg - 32.0).abs() < 0.5, "{}", m.angle_deg);
    }
}

#[test]
fn rim_is_detected_in_frames_with_lifters() {
    let (scene, lifters, _) = lifter_setup();
    for (i, t) in [0.0, 0.4, 1.1].into_iter().enumerate() {
        let fx = Effects {
            noise_sigma: 6.0,
            blur_sigma: 0.7,
            ..Default::default()
        };
        let img = lifter_frame(&scene, &lifters, t, &fx, i as u64);
        let c = detect_drum_circle(&grey(&img), &RimOptions::default()).unwrap();
        let truth = scene.circle;
        assert!(
            (c.cx - truth.cx).hypot(c.cy - truth.cy) < 1.0 && (c.radius - truth.radius).abs() < 1.0,
            "t {t} s: detected {c:?}, drawn {truth:?}"
        );
    }
}

/// The embedded demo's photos (rendered by `drumcal simulate`, a faint rim, the bed lying over
/// part of it): the rim is found in every one, within half a pixel of the manifest's circle,
/// and the angles measured with it are those measured with the manifest's circle.
#[test]
fn rim_is_detected_in_every_demo_photo() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("experiments/demo");
    let mut points = 0;
    for entry in std::fs::read_dir(&root).unwrap() {
        let dir = entry.unwrap().path();
        let manifest =
            drumcal::config::experiment::ExperimentManifest::load(&dir.join("manifest.toml"))
                .unwrap();
        let given = manifest.drum_circle().unwrap();
        let mut photos: Vec<PathBuf> = std::fs::read_dir(dir.join("photos"))
            .unwrap()
            .map(|e| e.unwrap().path())
            .collect();
        photos.sort();
        assert!(photos.len() >= 8, "{}", dir.display());
        let (mut with_given, mut with_found) = (0.0, 0.0);
        for photo in &photos {
            let img = image::open(photo).unwrap().to_luma8();
            let c = detect_drum_circle(&img, &RimOptions::default()).unwrap();
            assert!(
                (c.cx - given.cx).hypot(c.cy - given.cy) < 0.5
                    && (c.radius - given.radius).abs() < 0.5,
                "{}: detected {c:?}, manifest {given:?}",
                photo.display()
            );
            let mut o = ReposeOptions::default();
            o.photo.drum = Some(given);
            with_given += measure_repose_image(&img, &o).unwrap().angle_deg;
            o.photo.drum = Some(c);
            with_found += measure_repose_image(&img, &o).unwrap().angle_deg;
        }
        let n = photos.len() as f64;
        assert!(
            (with_given - with_found).abs() / n < 0.1,
            "{}: mean angle {:.3} deg with the manifest's circle, {:.3} with the detected one",
            dir.display(),
            with_given / n,
            with_found / n
        );
        points += 1;
    }
    assert_eq!(points, 4);
}

fn write(img: &RgbImage, dir: &Path, name: &str) -> PathBuf {
    let p = dir.join(name);
    img.save(&p).unwrap();
    p
}

/// A bad photo, the options to read it with, and a check of the problem kind.
type BadCase = (PathBuf, ReposeOptions, fn(&PhotoProblem) -> bool);

#[test]
fn each_bad_photo_kind_gives_its_error_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let scene = DrumScene::centred(400, 400);
    let opts = opts_for(&scene);
    let (good, _) = bed_photo(&scene, &BedSurface::default(), &Effects::default(), 1);
    let good_path = write(&good, dir.path(), "good.png");
    let bytes = std::fs::read(&good_path).unwrap();
    let truncated = dir.path().join("truncated.png");
    std::fs::write(&truncated, &bytes[..bytes.len() / 3]).unwrap();
    let garbage = dir.path().join("garbage.jpg");
    std::fs::write(&garbage, b"definitely not a jpeg").unwrap();
    let (empty, _) = bed_photo(
        &scene,
        &BedSurface {
            fill_fraction: 0.0,
            ..Default::default()
        },
        &Effects {
            noise_sigma: 4.0,
            ..Default::default()
        },
        2,
    );
    let empty_path = write(&empty, dir.path(), "empty.png");
    let uniform_path = write(
        &RgbImage::from_pixel(400, 400, image::Rgb([120, 120, 120])),
        dir.path(),
        "uniform.png",
    );

    let cases: Vec<BadCase> = vec![
        (dir.path().join("missing.png"), opts, |p| {
            matches!(p, PhotoProblem::Unreadable(_))
        }),
        (truncated, opts, |p| {
            matches!(p, PhotoProblem::Corrupt { .. })
        }),
        (garbage, opts, |p| {
            matches!(p, PhotoProblem::UnknownFormat(_))
        }),
        (empty_path, opts, |p| {
            matches!(p, PhotoProblem::EmptyDrum(_))
        }),
        (uniform_path, opts, |p| {
            matches!(p, PhotoProblem::Uniform { .. })
        }),
        (
            good_path.clone(),
            {
                let mut o = opts;
                o.photo.drum = Some(DrumCircle {
                    cx: 100.0,
                    cy: 200.0,
                    radius: 180.0,
                });
                o
            },
            |p| matches!(p, PhotoProblem::DrumOutsideImage { .. }),
        ),
    ];
    for (path, o, is_kind) in cases {
        let err = measure_repose_file(&path, &o).unwrap_err();
        assert!(
            is_kind(&err.problem),
            "{}: unexpected {err}",
            path.display()
        );
        let name = path.file_name().unwrap().to_str().unwrap();
        assert!(
            err.to_string().contains(name),
            "error does not name {name}: {err}"
        );
    }
    assert!(measure_repose_file(&good_path, &opts).is_ok());
}

#[test]
fn batch_with_a_bad_photo_reports_the_others_and_names_the_bad_one() {
    let dir = tempfile::tempdir().unwrap();
    let scene = DrumScene::centred(400, 400);
    let mut paths = Vec::new();
    for (i, angle) in [28.0, 30.0, 32.0].into_iter().enumerate() {
        let (img, _) = bed_photo(
            &scene,
            &BedSurface {
                angle_deg: angle,
                ..Default::default()
            },
            &Effects::default(),
            i as u64,
        );
        paths.push(write(&img, dir.path(), &format!("p{i}.png")));
    }
    let bad = dir.path().join("p_bad.png");
    std::fs::write(&bad, b"\x89PNG\r\n\x1a\n broken").unwrap();
    paths.insert(1, bad.clone());
    let overlays = tempfile::tempdir().unwrap();
    let batch =
        measure_repose_batch_with_overlays(&paths, &opts_for(&scene), overlays.path()).unwrap();
    assert_eq!(batch.report.images.len(), 3);
    assert_eq!(batch.failures.len(), 1);
    assert_eq!(batch.failures[0].file, bad);
    assert!(batch.failures[0].to_string().contains("p_bad.png"));
    let mean = batch.report.mean_deg.unwrap();
    assert!((mean - 30.0).abs() < 0.5 && (batch.report.std_deg.unwrap() - 2.0).abs() < 0.5);
    let json: serde_json::Value = serde_json::from_str(&batch.to_json()).unwrap();
    assert_eq!(json["images"][1]["file"], paths[2].display().to_string());
    for i in 0..3 {
        let ov = overlays.path().join(format!("p{i}_overlay.png"));
        assert_eq!(image::image_dimensions(&ov).unwrap(), (400, 400));
    }
    let plain = measure_repose_batch(&paths, &opts_for(&scene)).unwrap();
    assert_eq!(plain.report, batch.report);
}

fn lifter_setup() -> (DrumScene, LifterScene, DischargeOptions) {
    let mut scene = DrumScene::centred(560, 560);
    scene.circle.radius = 250.0; // 1000 px/m
    scene.particle_diameter_px = 10.0;
    let lifters = LifterScene {
        geometry: LifterGeometry::default(),
        phase_deg: 7.0,
        speed_rpm: 10.0,
        discharge_tip_deg: 128.0,
        emptying_span_deg: 40.0,
        bed: BedSurface {
            angle_deg: 35.0,
            fill_fraction: 0.12,
            ..Default::default()
        },
    };
    let mut opts = DischargeOptions {
        geometry: lifters.geometry,
        speed_rpm: 10.0,
        phase_deg: 7.0,
        ..Default::default()
    };
    opts.photo.drum = Some(scene.circle);
    (scene, lifters, opts)
}

#[test]
fn discharge_angle_is_found_within_two_degrees_on_a_frame_sequence() {
    let (scene, lifters, opts) = lifter_setup();
    // 10 rpm = 60 deg/s; 30 frames/s = 2 deg per frame; one revolution.
    let frames: Vec<(String, f64, GrayImage)> = (0..180)
        .map(|i| {
            let t = f64::from(i) / 30.0;
            let fx = Effects {
                noise_sigma: 6.0,
                blur_sigma: 0.7,
                ..Default::default()
            };
            (
                format!("f{i:03}"),
                t,
                grey(&lifter_frame(&scene, &lifters, t, &fx, i as u64)),
            )
        })
        .collect();
    let batch = measure_discharge_images(&frames, &opts).unwrap();
    assert!(batch.failures.is_empty());
    let passes = &batch.report.passes;
    assert!(passes.len() >= 8, "{passes:?}");
    for p in passes {
        assert!((p.angle_deg - 128.0).abs() < 2.0, "{p:?}");
    }
    assert!((batch.report.mean_deg.unwrap() - 128.0).abs() < 1.5);
    let mut lifter_ids: Vec<_> = passes.iter().map(|p| p.lifter).collect();
    lifter_ids.sort_unstable();
    lifter_ids.dedup();
    assert_eq!(
        lifter_ids.len(),
        passes.len(),
        "one pass per lifter in one revolution"
    );
}

#[test]
fn discharge_from_files_skips_a_bad_frame_and_reports_mounting_angles() {
    let (scene, lifters, mut opts) = lifter_setup();
    let dir = tempfile::tempdir().unwrap();
    // 3 deg per frame over 60 degrees: lifters pass the discharge only partly, at least one does.
    let mut paths = Vec::new();
    for i in 0..40 {
        let t = f64::from(i) / 20.0;
        let img = lifter_frame(&scene, &lifters, t, &Effects::default(), i as u64);
        paths.push(write(&img, dir.path(), &format!("f{i:02}.png")));
    }
    std::fs::write(&paths[5], b"junk").unwrap();
    let frames = frames_at_rate(&paths, 20.0, 0.0);
    let batch = measure_discharge_sequence(&frames, &opts).unwrap();
    assert_eq!(batch.failures.len(), 1);
    assert!(batch.failures[0].to_string().contains("f05.png"));
    assert!(!batch.report.passes.is_empty());
    for p in &batch.report.passes {
        assert!((p.angle_deg - 128.0).abs() < 2.0, "{p:?}");
    }
    opts.reference = drumcal::vision::AngleReference::Mounting;
    let mounting = measure_discharge_sequence(&frames, &opts).unwrap();
    let offset = LifterGeometry::default().tip_offset_deg();
    for (a, b) in batch.report.passes.iter().zip(&mounting.report.passes) {
        assert!((a.angle_deg - b.angle_deg - offset).abs() < 1e-9);
    }
    // Without the circle the rim is detected once for the sequence (a fixed camera) and gives
    // the same passes within a degree.
    opts.reference = drumcal::vision::AngleReference::TipEnd;
    opts.photo.drum = None;
    let detected = measure_discharge_sequence(&frames, &opts).unwrap();
    assert_eq!(detected.failures.len(), 1);
    assert_eq!(detected.report.passes.len(), batch.report.passes.len());
    for (a, b) in batch.report.passes.iter().zip(&detected.report.passes) {
        assert!((a.angle_deg - b.angle_deg).abs() < 1.0, "{a:?} {b:?}");
    }
}

#[test]
fn reduced_analysis_resolution_agrees_with_full_resolution_in_photo_pixels() {
    // D = 900 px: the default limit (800 px) analyses at half resolution, 300 px at a third.
    let default_limit = ReposeOptions::default().photo.max_analysis_diameter_px;
    let mut seed = 300;
    for bed_light in [true, false] {
        for angle in [20.0, 40.0] {
            seed += 1;
            let scene = DrumScene {
                bed_light,
                ..DrumScene::centred(1200, 1000)
            };
            let surface = BedSurface {
                angle_deg: angle,
                fill_fraction: 0.3,
                airborne: 4,
                ..Default::default()
            };
            let (img, _) = bed_photo(&scene, &surface, &hard(), seed);
            let g = grey(&img);
            let mut o = opts_for(&scene);
            o.photo.max_analysis_diameter_px = None;
            let full = measure_repose_image(&g, &o).unwrap();
            assert!((full.angle_deg - angle).abs() < 0.5, "{}", full.angle_deg);
            for (limit, factor) in [(default_limit, 2.0), (Some(300), 3.0)] {
                o.photo.max_analysis_diameter_px = limit;
                let m = measure_repose_image(&g, &o).unwrap();
                let what = format!("light {bed_light} angle {angle} limit {limit:?}");
                assert!(
                    (m.angle_deg - full.angle_deg).abs() < 0.2,
                    "{what}: {:.3} vs full {:.3}",
                    m.angle_deg,
                    full.angle_deg
                );
                // One boundary point per analysis column: the reduction did take place.
                let ratio = full.boundary.len() as f64 / (factor * m.boundary.len() as f64);
                assert!((0.9..1.1).contains(&ratio), "{what}: point ratio {ratio}");
                // Line, boundary and residual are in photo pixels: the line is placed to half
                // an analysis pixel, and the residual (the particle-scale roughness of the
                // surface) does not shrink with the factor.
                let cx = scene.circle.cx;
                let offset = m.line.y_at(cx) - full.line.y_at(cx);
                assert!(
                    offset.abs() < 0.5 * factor,
                    "{what}: line moved {offset:.2} px"
                );
                let rel = m.residual_px / full.residual_px;
                assert!((0.8..1.25).contains(&rel), "{what}: residual ratio {rel}");
                assert_eq!(m.circle, scene.circle);
            }
        }
    }
    let mut o = ReposeOptions::default();
    o.photo.max_analysis_diameter_px = Some(50);
    let err = o.validate().unwrap_err().to_string();
    assert!(err.contains("max_analysis_diameter_px"), "{err}");
}

#[test]
fn jpeg_photos_decode_straight_to_grey_and_truncated_ones_name_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let scene = DrumScene::centred(600, 600);
    let surface = BedSurface {
        angle_deg: 28.0,
        fill_fraction: 0.3,
        ..Default::default()
    };
    let (img, _) = bed_photo(&scene, &surface, &Effects::default(), 77);
    let path = dir.path().join("photo.jpg");
    img.save(&path).unwrap();
    let m = measure_repose_file(&path, &opts_for(&scene)).unwrap();
    assert!((m.angle_deg - 28.0).abs() < 0.5, "{}", m.angle_deg);
    // The fast JPEG path gives the same grey levels as the generic decoder within rounding.
    let fast = drumcal::vision::load_grey(&path).unwrap();
    let slow = image::open(&path).unwrap().to_luma8();
    let worst = fast
        .pixels()
        .zip(slow.pixels())
        .map(|(a, b)| (a.0[0] as i32 - b.0[0] as i32).abs())
        .max()
        .unwrap();
    assert!(worst <= 3, "grey levels differ by {worst}");
    let bytes = std::fs::read(&path).unwrap();
    let cut = dir.path().join("cut.jpg");
    std::fs::write(&cut, &bytes[..bytes.len() / 3]).unwrap();
    let err = measure_repose_file(&cut, &opts_for(&scene)).unwrap_err();
    assert!(err.to_string().contains("cut.jpg"), "{err}");
}

// ---- Real lab photos (issue 29): formats, one decode path, rims of drums filling the frame.

/// A 600x600 photo of a light bed at 30 degrees (truth: the drawn angle).
fn lab_photo(seed: u64) -> (DrumScene, RgbImage) {
    let scene = DrumScene::centred(600, 600);
    let (img, _) = bed_photo(
        &scene,
        &BedSurface {
            angle_deg: 30.0,
            fill_fraction: 0.35,
            ..Default::default()
        },
        &Effects {
            noise_sigma: 5.0,
            blur_sigma: 0.8,
            ..Default::default()
        },
        seed,
    );
    (scene, img)
}

/// `img` written as each format the pipeline reads: (file name, path).
fn write_every_format(img: &RgbImage, dir: &Path) -> Vec<PathBuf> {
    use image::codecs::bmp::BmpEncoder;
    use image::{ExtendedColorType, ImageBuffer, Luma, Rgb, Rgba};
    let mut out = Vec::new();
    let mut save = |name: &str, dynimg: DynamicImage| {
        let p = dir.join(name);
        dynimg.save(&p).unwrap();
        out.push(p);
    };
    let rgb = DynamicImage::ImageRgb8(img.clone());
    save("rgb24.bmp", rgb.clone());
    save("rgb8.png", rgb.clone());
    save("grey8.png", DynamicImage::ImageLuma8(rgb.to_luma8()));
    save("grey16.png", DynamicImage::ImageLuma16(rgb.to_luma16()));
    let rgb16: ImageBuffer<Rgb<u16>, Vec<u16>> = rgb.to_rgb16();
    save("rgb16.png", DynamicImage::ImageRgb16(rgb16));
    let rgba: ImageBuffer<Rgba<u8>, Vec<u8>> = rgb.to_rgba8();
    save("rgba8.png", DynamicImage::ImageRgba8(rgba));
    save("rgb8.tif", rgb.clone());
    save("colour.jpg", rgb.clone());
    // An 8-bit palette BMP: the synthetic photo's colours are (v, 0.93 v, 0.8 v), so the palette
    // of those 256 colours indexed by v holds it exactly.
    let palette: Vec<[u8; 3]> = (0..=255u8)
        .map(|v| {
            let v = f64::from(v);
            [v as u8, (0.93 * v).round() as u8, (0.8 * v).round() as u8]
        })
        .collect();
    let index: ImageBuffer<Luma<u8>, Vec<u8>> =
        ImageBuffer::from_fn(img.width(), img.height(), |x, y| {
            Luma([img.get_pixel(x, y)[0]])
        });
    let p = dir.join("palette8.BMP");
    let mut f = std::fs::File::create(&p).unwrap();
    BmpEncoder::new(&mut f)
        .encode_with_palette(
            index.as_raw(),
            img.width(),
            img.height(),
            ExtendedColorType::L8,
            Some(&palette),
        )
        .unwrap();
    out.push(p);
    out
}

#[test]
fn every_photo_format_is_read_and_measured_and_folders_take_them_all() {
    let dir = tempfile::tempdir().unwrap();
    let (scene, img) = lab_photo(41);
    let paths = write_every_format(&img, dir.path());
    // The palette BMP really is 8-bit indexed (bits per pixel at offset 28).
    let bmp = std::fs::read(dir.path().join("palette8.BMP")).unwrap();
    assert_eq!(u16::from_le_bytes([bmp[28], bmp[29]]), 8);
    let mut found = drumcal::vision::expand_photo_paths(&[dir.path().to_path_buf()]).unwrap();
    found.sort();
    let mut want = paths.clone();
    want.sort();
    assert_eq!(
        found, want,
        "a folder takes every format, any case of extension"
    );
    let batch = measure_repose_batch(&paths, &opts_for(&scene)).unwrap();
    assert!(batch.failures.is_empty(), "{:?}", batch.failures);
    let angle = |name: &str| {
        batch
            .report
            .images
            .iter()
            .find(|i| i.file.ends_with(name))
            .unwrap()
            .angle_deg
    };
    for i in &batch.report.images {
        assert!(
            (i.angle_deg - 30.0).abs() < 0.5,
            "{}: {}",
            i.file,
            i.angle_deg
        );
    }
    // Lossless formats of the same colours give the same grey image, hence the same angle.
    for name in [
        "rgb24.bmp",
        "grey8.png",
        "rgba8.png",
        "rgb8.tif",
        "palette8.BMP",
    ] {
        assert_eq!(angle(name), angle("rgb8.png"), "{name}");
    }
    for name in ["grey16.png", "rgb16.png"] {
        assert!((angle(name) - angle("rgb8.png")).abs() < 0.05, "{name}");
    }
}

#[test]
fn the_overlay_does_not_change_the_measurement_of_a_jpeg_or_a_palette_bmp() {
    let dir = tempfile::tempdir().unwrap();
    let mut paths = Vec::new();
    for seed in [51, 52] {
        let (_, img) = lab_photo(seed);
        let sub = dir.path().join(format!("s{seed}"));
        std::fs::create_dir(&sub).unwrap();
        let all = write_every_format(&img, &sub);
        paths.extend(
            all.into_iter()
                .filter(|p| p.ends_with("colour.jpg") || p.ends_with("palette8.BMP")),
        );
    }
    // The rim detected (no circle given), as on a lab's photos.
    let opts = ReposeOptions::default();
    let plain = measure_repose_batch(&paths, &opts).unwrap();
    let overlays = tempfile::tempdir().unwrap();
    let drawn = measure_repose_batch_with_overlays(&paths, &opts, overlays.path()).unwrap();
    assert!(plain.failures.is_empty(), "{:?}", plain.failures);
    assert_eq!(
        plain.report, drawn.report,
        "bit-identical with and without overlays"
    );
    for ((_, a), (_, b)) in plain.measurements.iter().zip(&drawn.measurements) {
        assert_eq!(a.circle, b.circle);
        assert_eq!(a.boundary, b.boundary);
    }
    assert_eq!(
        std::fs::read_dir(overlays.path()).unwrap().count(),
        paths.len()
    );
}

/// `img` with an outline ring drawn from radius `r` to `r + thickness` round `c` in `colour`
/// (what a drum tester's software draws over the drum).
fn with_ring(img: &RgbImage, c: DrumCircle, thickness: f64, colour: [u8; 3]) -> RgbImage {
    let mut out = img.clone();
    for (x, y, p) in out.enumerate_pixels_mut() {
        let d = (f64::from(x) - c.cx).hypot(f64::from(y) - c.cy);
        if d >= c.radius && d < c.radius + thickness {
            *p = image::Rgb(colour);
        }
    }
    out
}

/// A lab-like photo of `scene` with a 30-degree bed: light or dark bed, JPEG-compressed at
/// `jpeg_quality` (0: none), with a lighting gradient.
fn rim_case(scene: &DrumScene, gradient: f64, seed: u64) -> RgbImage {
    bed_photo(
        scene,
        &BedSurface {
            angle_deg: 30.0,
            fill_fraction: 0.35,
            ..Default::default()
        },
        &Effects {
            noise_sigma: 6.0,
            blur_sigma: 1.0,
            lighting_gradient: gradient,
            lighting_direction_deg: 20.0,
            rim_reflections: 0,
        },
        seed,
    )
    .0
}

fn jpeg_round_trip(img: &RgbImage, quality: u8) -> GrayImage {
    let mut bytes = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut bytes, quality)
        .encode_image(img)
        .unwrap();
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("q.jpg");
    std::fs::write(&p, &bytes).unwrap();
    drumcal::vision::load_grey(&p).unwrap()
}

#[test]
fn rims_of_drums_filling_the_frame_with_rings_and_artefacts_are_found_and_measured() {
    // (what, bed light, overflow px beyond the frame, ring, gradient, jpeg quality)
    type Case = (&'static str, bool, f64, Option<[u8; 3]>, f64, u8);
    let cases: [Case; 10] = [
        ("drum 1.5 px larger than the frame", true, 1.5, None, 0.0, 0),
        ("drum 2 px larger, dark powder", false, 2.0, None, 0.0, 0),
        (
            "red ring, light bed",
            true,
            -8.0,
            Some([220, 30, 30]),
            0.0,
            0,
        ),
        (
            "red ring, dark bed",
            false,
            -8.0,
            Some([220, 30, 30]),
            0.0,
            0,
        ),
        ("grey ring", true, -8.0, Some([128, 128, 128]), 0.0, 0),
        (
            "grey ring, dark bed, jpeg 70",
            false,
            -8.0,
            Some([128, 128, 128]),
            0.0,
            70,
        ),
        ("uneven light, jpeg 60", true, -10.0, None, 0.5, 60),
        (
            "frame-filling, uneven light, jpeg 80",
            false,
            1.0,
            None,
            0.4,
            80,
        ),
        (
            "2 px red ring, frame-filling, light bed",
            true,
            1.5,
            Some([220, 30, 30]),
            0.0,
            0,
        ),
        (
            "2 px grey ring, frame-filling, dark bed, jpeg 80",
            false,
            1.5,
            Some([128, 128, 128]),
            0.0,
            80,
        ),
    ];
    for (k, (what, bed_light, overflow, ring, gradient, quality)) in cases.into_iter().enumerate() {
        let (w, h) = (640u32, 600u32);
        let mut scene = DrumScene {
            bed_light,
            ..DrumScene::centred(w, h)
        };
        // The circle reaches `overflow` px past the top and bottom of the frame.
        scene.circle.radius = f64::from(h - 1) / 2.0 + overflow;
        let truth = scene.circle;
        let mut img = rim_case(&scene, gradient, 60 + k as u64);
        if let Some(colour) = ring {
            let thickness = if what.starts_with("2 px") { 2.0 } else { 4.0 };
            img = with_ring(&img, truth, thickness, colour);
        }
        let g = if quality > 0 {
            jpeg_round_trip(&img, quality)
        } else {
            grey(&img)
        };
        let c = detect_drum_circle(&g, &RimOptions::default())
            .unwrap_or_else(|e| panic!("{what}: {e}"));
        // Under a drawn ring the photo's blurred rim spills a pixel inwards (the ring is drawn
        // after the blur, as software draws it on a photo): the inner edge is a ramp ending at
        // the ring, and is placed within 1.25 px; its outer edge lies 2-4 px out.
        let reach = if ring.is_some() { 1.25 } else { 1.0 };
        assert!(
            (c.cx - truth.cx).hypot(c.cy - truth.cy) < 1.0
                && (c.radius - truth.radius).abs() < reach,
            "{what}: detected {c:?}, drawn {truth:?}"
        );
        let m = measure_repose_image(&g, &ReposeOptions::default())
            .unwrap_or_else(|e| panic!("{what}: {e}"));
        let mut given = ReposeOptions::default();
        given.photo.drum = Some(truth);
        let with_truth = measure_repose_image(&g, &given).unwrap();
        // The detected circle measures the angle that the drawn circle does, and both the drawn
        // angle (the bed's particle-scale roughness under noise and JPEG: 0.75 degree).
        assert!(
            (m.angle_deg - with_truth.angle_deg).abs() < 0.15 && (m.angle_deg - 30.0).abs() < 0.75,
            "{what}: {} with the detected circle, {} with the drawn one",
            m.angle_deg,
            with_truth.angle_deg
        );
        if ring.is_none() {
            assert_eq!(
                m.overflow_px > 0.0,
                overflow > 0.5,
                "{what}: {}",
                m.overflow_px
            );
        }
        assert_eq!(with_truth.overflow_px > 0.0, overflow > 0.5, "{what}");
    }
}

#[test]
fn the_rim_is_detected_once_per_set_and_again_only_where_the_drum_moved() {
    let dir = tempfile::tempdir().unwrap();
    let mut paths = Vec::new();
    let base = DrumScene::centred(640, 560);
    for i in 0..6u64 {
        let mut scene = base;
        if i == 4 {
            // The camera moved for this photo.
            scene.circle.cx += 12.0;
            scene.circle.cy -= 6.0;
        }
        let img = rim_case(&scene, 0.0, 80 + i);
        paths.push(write(&img, dir.path(), &format!("p{i}.png")));
    }
    let batch = measure_repose_batch(&paths, &ReposeOptions::default()).unwrap();
    assert!(batch.failures.is_empty(), "{:?}", batch.failures);
    let set = batch.set_circle.expect("a set circle");
    assert!(
        (set.circle.cx - base.circle.cx).hypot(set.circle.cy - base.circle.cy) < 1.0,
        "{set:?}"
    );
    for (k, (p, m)) in batch.measurements.iter().enumerate() {
        let want = if k == 4 {
            drumcal::vision::CircleSource::DetectedInPhoto
        } else {
            drumcal::vision::CircleSource::DetectedForSet
        };
        assert_eq!(m.circle_source, want, "{}", p.display());
        // The angle is the one measured with the drawn circle given (the set's circle is
        // within a fraction of a pixel of it).
        let mut given = ReposeOptions::default();
        given.photo.drum = Some(m.circle);
        if k != 4 {
            given.photo.drum = Some(base.circle);
        }
        let truth = measure_repose_file(p, &given).unwrap();
        assert!(
            (m.angle_deg - truth.angle_deg).abs() < 0.05,
            "{}: {} vs {}",
            p.display(),
            m.angle_deg,
            truth.angle_deg
        );
        assert!(
            (m.angle_deg - 30.0).abs() < 0.75,
            "{}: {}",
            p.display(),
            m.angle_deg
        );
    }
    let moved = batch.measurements[4].1.circle;
    assert!((moved.cx - base.circle.cx - 12.0).abs() < 1.0, "{moved:?}");
}

#[test]
fn a_circle_given_far_outside_the_photo_is_bad_input_naming_it_and_the_image_size() {
    let dir = tempfile::tempdir().unwrap();
    let (_, img) = lab_photo(7);
    let p = write(&img, dir.path(), "lab.png");
    let (code, _, stderr) = crate::drumcal(&[
        "measure",
        "repose",
        p.to_str().unwrap(),
        "--drum-center",
        "300,300",
        "--drum-radius",
        "340",
    ]);
    assert_eq!(code, 2, "{stderr}");
    for part in [
        "lab.png",
        "300.0,300.0",
        "radius 340.0",
        "600x600",
        "--drum-center",
        "given",
    ] {
        assert!(stderr.contains(part), "no {part:?} in {stderr}");
    }
    // Slightly past the frame (2 px, under 3 % of the radius): clipped, measured, said so.
    let (code, stdout, stderr) = crate::drumcal(&[
        "measure",
        "repose",
        p.to_str().unwrap(),
        "--drum-center",
        "299.5,299.5",
        "--drum-radius",
        "302",
    ]);
    assert_eq!(code, 0, "{stderr}");
    assert!(
        stdout.contains("lab.png") && stderr.contains("outside the image"),
        "{stderr}"
    );
}

#[test]
fn a_photo_whose_header_claims_a_huge_size_is_refused_before_decoding() {
    let dir = tempfile::tempdir().unwrap();
    // A real 16x16 BMP whose header then claims 16000x16000 (offsets 18 and 22).
    let p = dir.path().join("huge.bmp");
    RgbImage::from_pixel(16, 16, image::Rgb([9, 9, 9]))
        .save(&p)
        .unwrap();
    let mut bytes = std::fs::read(&p).unwrap();
    bytes[18..22].copy_from_slice(&16000i32.to_le_bytes());
    bytes[22..26].copy_from_slice(&16000i32.to_le_bytes());
    std::fs::write(&p, &bytes).unwrap();
    let t = std::time::Instant::now();
    let (code, _, stderr) = crate::drumcal(&[
        "measure",
        "repose",
        p.to_str().unwrap(),
        "--drum-center",
        "8,8",
        "--drum-radius",
        "7",
    ]);
    assert!(t.elapsed().as_secs_f64() < 5.0, "{:?}", t.elapsed());
    assert_eq!(code, 2, "{stderr}");
    for part in [
        "huge.bmp",
        "16000x16000",
        "256.0 megapixels",
        "--max-megapixels",
    ] {
        assert!(stderr.contains(part), "no {part:?} in {stderr}");
    }
    let (code, _, stderr) = crate::drumcal(&[
        "measure",
        "repose",
        p.to_str().unwrap(),
        "--max-megapixels",
        "0",
    ]);
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains("--max-megapixels 0"), "{stderr}");
}
