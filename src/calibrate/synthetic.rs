//! Synthetic lab data: "photos" of an operating point rendered from a simulation with a chosen
//! material (the truth) and its own filling seed, written as JPEG with a manifest, so that a
//! calibration can be checked end to end against known parameters. The embedded demo data set
//! (experiments/demo) is made this way by `examples/make_demo_data.rs`.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use super::point::{self, BedError};
use crate::config::calibration::{Measurement, OperatingPoint, SimulationSpec};
use crate::config::material::MaterialFile;
use crate::render::FrameMeta;

/// Why synthetic photos could not be made.
#[derive(Debug, thiserror::Error)]
pub enum SyntheticError {
    /// Only repose points have photos made this way.
    #[error("{0}: synthetic photos are made for repose points only")]
    NotRepose(String),
    /// The truth's bed could not be filled.
    #[error(transparent)]
    Bed(#[from] BedError),
    /// The truth simulation failed or rendered nothing.
    #[error("{point}: the truth simulation failed: {message}")]
    Truth {
        /// The operating point.
        point: String,
        /// Why.
        message: String,
    },
    /// A frame, photo or the manifest could not be read or written.
    #[error("{}: {message}", path.display())]
    File {
        /// The file or folder.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
}

fn file_error<E: std::fmt::Display>(path: &Path) -> impl FnOnce(E) -> SyntheticError + '_ {
    move |e| SyntheticError::File {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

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
) -> Result<PathBuf, SyntheticError> {
    if point.kind != Measurement::Repose {
        return Err(SyntheticError::NotRepose(point.name.clone()));
    }
    let photos = dir.join("photos");
    let raw = dir.join("raw");
    std::fs::create_dir_all(&photos).map_err(file_error(&photos))?;
    let sim = SimulationSpec {
        seed,
        ..sim.clone()
    };
    let bed = point::bed(point, truth, &sim, None)?;
    let r = point::simulate(point, truth, truth, &bed, &sim, Some(&raw));
    if let Some(message) = r.error {
        return Err(SyntheticError::Truth {
            point: point.name.clone(),
            message,
        });
    }
    let mut frames: Vec<PathBuf> = std::fs::read_dir(&raw)
        .map_err(file_error(&raw))?
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "png"))
        .collect();
    frames.sort();
    let mut meta: Option<FrameMeta> = None;
    for (i, f) in frames.iter().enumerate() {
        let img = image::open(f).map_err(file_error(f))?.to_rgb8();
        let out = photos.join(format!("photo_{i:03}.jpg"));
        let file = std::fs::File::create(&out).map_err(file_error(&out))?;
        let mut enc = image::codecs::jpeg::JpegEncoder::new_with_quality(file, quality);
        enc.encode_image(&img).map_err(file_error(&out))?;
        if meta.is_none() {
            let json = f.with_extension("json");
            let text = std::fs::read_to_string(&json).map_err(file_error(&json))?;
            let m: FrameMeta = serde_json::from_str(&text).map_err(file_error(&json))?;
            meta = Some(m);
        }
    }
    std::fs::remove_dir_all(&raw).map_err(file_error(&raw))?;
    let m = meta.ok_or_else(|| SyntheticError::Truth {
        point: point.name.clone(),
        message: "no frames were rendered".into(),
    })?;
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
    std::fs::write(&manifest, s).map_err(file_error(&manifest))?;
    Ok(manifest)
}
