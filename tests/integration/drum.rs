//! Drum physics checks: the settled bed's packing fraction, containment, and the rolling
//! free surface of the plain drum at 5 rpm.

use drumcal::config::material::MaterialFile;
use drumcal::drum::geometry::DrumGeometry;
use drumcal::drum::measure::{packing_fraction, surface_angle, surface_angle_within};
use drumcal::drum::outputs::scene;
use drumcal::drum::{auto_dt, drum_world, fill};
use drumcal::render::{FrontView, render_frame};
use drumcal::vision::{DrumCircle, ReposeOptions, measure_repose_image};
use nalgebra::Vector3;

fn inside(g: &DrumGeometry, p: &Vector3<f64>, r: f64) -> bool {
    // A particle may overlap the wall slightly, never cross it.
    p.xy().norm() + r < g.radius + 0.3 * r && p.z > 0.7 * r && p.z < g.length - 0.7 * r
}

#[test]
fn plain_drum_settles_packs_and_rolls() {
    let g = DrumGeometry::named("0L+0I").unwrap();
    let m = MaterialFile::builtin("dry").unwrap();
    let n = fill::particle_count(&g, &m, 0.10, 0.6);
    let dt = auto_dt(&g, &m, None);
    let bed = fill::settled_bed(&g, &m, n, 1, dt, None, |_| {}).unwrap();
    assert!(bed.settle_time > 0.0 && bed.settle_time < fill::MAX_SETTLE_TIME);
    let pos: Vec<Vector3<f64>> = bed
        .positions
        .iter()
        .map(|x| Vector3::new(x[0], x[1], x[2]))
        .collect();
    // Packing fraction in a probe box inside the bed, away from walls and surface.
    let lo = Vector3::new(-0.04, -0.225, 0.02);
    let hi = Vector3::new(0.04, -0.195, g.length - 0.02);
    let phi = packing_fraction(&pos, &bed.radii, lo, hi);
    assert!((0.55..=0.64).contains(&phi), "packing fraction {phi}");
    // Turn at 5 rpm for 1.5 s (45 degrees of drum rotation): the bed is lifted on the +x side
    // (the viewer's left) and rolls with a free surface between 15 and 40 degrees.
    let mut w = drum_world(&g, &m, &bed, 5.0, dt).unwrap();
    let steps = (1.5 / dt) as u64;
    for _ in 0..steps / 500 {
        w.run(500).unwrap();
        for (p, r) in w.particles.position.iter().zip(&w.particles.radius) {
            assert!(inside(&g, p, *r), "particle left the drum at {p:?}");
        }
    }
    let fit = surface_angle(&w.particles.position, &w.particles.radius, g.radius, 0.15).unwrap();
    assert!(
        fit.angle_deg > 15.0 && fit.angle_deg < 40.0,
        "surface angle {fit:?}"
    );
    // The rendered front view, measured by the photo pipeline, agrees within 1 degree with
    // the direct fit of the layer the camera sees (particles within 1.5 diameters of the front
    // wall, the renderer's default depth) over the same chord (wall margin 0.08 R plus the
    // 0.03 R rim exclusion of the pipeline).
    let d = 2.0 * w.particles.radius.iter().sum::<f64>() / w.particles.len() as f64;
    let front = surface_angle_within(
        &w.particles.position,
        &w.particles.radius,
        g.radius,
        0.11,
        1.5 * d,
    )
    .unwrap();
    let view = FrontView::with_size(800, 800);
    let (img, meta) = render_frame(&scene(&w, &g), &view, w.time, 0.0).unwrap();
    let grey = image::DynamicImage::ImageRgb8(img).to_luma8();
    let mut opts = ReposeOptions::default();
    opts.photo.drum = Some(DrumCircle {
        cx: meta.centre_px[0],
        cy: meta.centre_px[1],
        radius: meta.drum_radius_px,
    });
    let m = measure_repose_image(&grey, &opts).unwrap();
    eprintln!(
        "surface angle: image {:.2} deg, front layer {:.2} deg, whole bed {:.2} deg",
        m.angle_deg, front.angle_deg, fit.angle_deg
    );
    assert!(
        (m.angle_deg - front.angle_deg).abs() < 1.0,
        "image {:.2} deg vs front-layer geometric {:.2} deg",
        m.angle_deg,
        front.angle_deg
    );
}

#[test]
fn cached_bed_is_reused_and_keyed_by_inputs() {
    let g = DrumGeometry::from_spec(
        &drumcal::drum::geometry::DrumSpec {
            diameter: 0.12,
            length: 0.04,
            ..Default::default()
        },
        "test",
    )
    .unwrap();
    let m = MaterialFile::builtin("dry").unwrap();
    let dt = auto_dt(&g, &m, None);
    let dir = tempfile::tempdir().unwrap();
    let a = fill::settled_bed(&g, &m, 60, 3, dt, Some(dir.path()), |_| {}).unwrap();
    let files = std::fs::read_dir(dir.path()).unwrap().count();
    assert_eq!(files, 1);
    // Second call: loaded, identical, no settling run (the callback is never called).
    let mut called = false;
    let b = fill::settled_bed(&g, &m, 60, 3, dt, Some(dir.path()), |_| called = true).unwrap();
    assert!(!called);
    assert_eq!(a, b);
    // Another seed is another key.
    assert_ne!(
        fill::bed_key(&g, &m, 60, 3, dt),
        fill::bed_key(&g, &m, 60, 4, dt)
    );
    // Too many particles is an error that says how many fit.
    let e = fill::place(&g, &m, 100_000, 1).unwrap_err();
    assert!(e.contains("at most"), "{e}");
}
