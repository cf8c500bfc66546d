//! Synthetic lab data: "photos" of an operating point rendered from a simulation with a chosen
//! material (the truth) and its own filling seed, written as JPEG with a manifest, so that a
//! calibration can be checked end to end against known parameters. The embedded demo data set
//! (experiments/demo) is made this way by `examples/make_demo_data.rs`.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use super::config::{Measurement, OperatingPoint, SimulationSpec};
use super::point;
use crate::config::material::MaterialFile;
use crate::render::FrameMeta;

/// Renders the photos of `point` simulated with `truth` (bed filled with `truth` and `seed`)
/// into `dir/photos/` as JPEG (`quality` 1-100: compression artefacts like a camera's) and
/// writes `dir/manifest.toml`. Returns the manifest path.
pub fn render_photos(
    point: &OperatingPoint,
    truth: &MaterialFile,
    sim: &SimulationSpec,
    seed: u64,
    dir: &Path,
    quality: u8,
    label: &str,
) -> anyhow::Result<PathBuf> {
    anyhow::ensure!(
        point.kind == Measurement::Repose,
        "synthetic photos are made for repose points only"
    );
    let photos = dir.join("photos");
    let raw = dir.join("raw");
    std::fs::create_dir_all(&photos)?;
    let sim = SimulationSpec {
        seed,
        ..sim.clone()
    };
    let bed = point::bed(point, truth, &sim, None).map_err(anyhow::Error::msg)?;
    let r = point::simulate(point, truth, truth, &bed, &sim, Some(&raw));
    if let Some(e) = r.error {
        anyhow::bail!("{}: the truth simulation failed: {e}", point.name);
    }
    let mut frames: Vec<PathBuf> = std::fs::read_dir(&raw)?
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "png"))
        .collect();
    frames.sort();
    let mut meta: Option<FrameMeta> = None;
    for (i, f) in frames.iter().enumerate() {
        let img = image::open(f)?.to_rgb8();
        let out = photos.join(format!("photo_{i:03}.jpg"));
        let file = std::fs::File::create(&out)?;
        let mut enc = image::codecs::jpeg::JpegEncoder::new_with_quality(file, quality);
        enc.encode_image(&img)?;
        if meta.is_none() {
            let m: FrameMeta =
                serde_json::from_str(&std::fs::read_to_string(f.with_extension("json"))?)?;
            meta = Some(m);
        }
    }
    std::fs::remove_dir_all(&raw)?;
    let m = meta.ok_or_else(|| anyhow::anyhow!("{}: no frames were rendered", point.name))?;
    let circle = crate::vision::DrumCircle::of_frame(&m);
    let mut s = String::new();
    let _ = writeln!(
        s,
        "# SYNTHETIC lab data: {label}. Photos rendered by drumcal from a simulation whose\n\
         # parameters are known only to the script that generated them.\n"
    );
    let g = &point.geometry;
    let _ = write!(
        s,
        "[drum]\nconfiguration = \"{}\"\ndiameter_m = {}\nlength_m = {}\n",
        g.name,
        2.0 * g.radius,
        g.length
    );
    if let Some(l) = g.lifters.first() {
        let _ = write!(
            s,
            "lifters = {}\nradial_leg_m = {}\ntip_leg_m = {}\nplate_thickness_m = {}\n",
            g.lifters.len(),
            l.radial_leg,
            l.tip_leg,
            g.plate_thickness
        );
    }
    s.push('\n');
    let _ = writeln!(
        s,
        "[photos]\nfolder = \"photos\"\ncentre_px = [{:.3}, {:.3}]\nradius_px = {:.3}\nbed = \
         \"light\"\nframe_rate_hz = {}\n",
        circle.cx,
        circle.cy,
        circle.radius,
        1.0 / point.frame_interval_s
    );
    let _ = writeln!(
        s,
        "[operating_point]\nmaterial = \"beech (synthetic)\"\nmoisture_percent = {}\n\
         fill_percent = {}\nspeed_rpm = {}",
        point.moisture_percent,
        point.fill_percent.unwrap_or(0.0),
        point.rpm
    );
    let manifest = dir.join("manifest.toml");
    std::fs::write(&manifest, s)?;
    Ok(manifest)
}
