//! Generates the embedded SYNTHETIC lab data set in experiments/demo: for each operating point
//! of calibration/demo.toml, "photos" rendered from a simulation with the parameters below (the
//! truth, known only to this script) and a filling seed of its own, plus a manifest.
//!
//!     cargo run --release --example make_demo_data
//!
//! The calibration (`drumcal calibrate calibration/demo.toml`) never reads these values.

use std::path::Path;

use drumcal::calibrate::synthetic::render_photos;
use drumcal::config::calibration::{CalibrationFile, Parameter};

/// The truth: what the calibration should find.
const TRUTH: [(Parameter, f64); 2] = [
    (Parameter::SlidingFrictionPp, 0.41),
    (Parameter::RollingFrictionPp, 3.2e-5),
];
/// Filling seed of the "lab" beds (the calibration fills with its own seed).
const LAB_SEED: u64 = 1001;

fn main() -> anyhow::Result<()> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let points = [
        ("repose_f15_5rpm", 0.15, 5.0),
        ("repose_f15_10rpm", 0.15, 10.0),
        ("repose_f15_15rpm", 0.15, 15.0),
        ("repose_f25_10rpm", 0.25, 10.0),
    ];
    let mut text = String::from("material = \"materials/beech_dry.toml\"\n");
    for (_, fill, rpm) in points {
        text += &format!(
            "[[experiment]]\ndrum = {{ configuration = \"0L+0I\", diameter_m = 0.2, length_m = 0.05 }}\n\
             fill = {fill}\nrpm = {rpm}\nmeasured = {{ mean_deg = 0.0 }}\n"
        );
    }
    text += "[parameters]\nsliding_friction_pp = { min = 0.1, max = 0.8 }\n";
    text +=
        "[simulation]\nwarmup_s = 1.0\nmeasure_s = 1.5\nframe_interval_s = 0.1\nframe_size = 400\n";
    let file: CalibrationFile = drumcal::config::parse_toml(&text, "<make_demo_data>")?;
    let cal = file.resolve(&root.join("calibration/make_demo_data.toml"))?;
    let mut truth = cal.material.clone();
    for (k, v) in TRUTH {
        k.set(&mut truth, v);
    }
    for ((name, _, _), p) in points.iter().zip(&cal.points) {
        let dir = root.join("experiments/demo").join(name);
        if dir.exists() {
            std::fs::remove_dir_all(&dir)?;
        }
        let t0 = std::time::Instant::now();
        let m = render_photos(
            p,
            &truth,
            &cal.simulation,
            LAB_SEED,
            &dir,
            90,
            "drumcal demo",
        )?;
        println!(
            "{} ({} particles): {} in {:.1} s",
            p.name,
            p.particles,
            m.display(),
            t0.elapsed().as_secs_f64()
        );
    }
    Ok(())
}
