//! The final discharge angle of lifters from a frame sequence (guide 4.2).
//!
//! Per frame: the same binarization and clean-up as the repose measurement, then for each
//! lifter (placed from frame time x speed + phase) the occupancy of its pocket: the bed-class
//! fraction of the pocket's pixels, plates excluded. Per lifter pass (a lifter's tip crossing
//! the search range once): the pocket must first hold at least `held_particles` particles'
//! worth, then the first frame where it holds less than `empty_particles` ends it; the angle is
//! interpolated linearly in occupancy between that frame and the one before.

use std::path::{Path, PathBuf};

use image::GrayImage;
use rayon::prelude::*;

use super::DrumCircle;
use super::error::{OptionsError, PhotoError, PhotoProblem, require};
use super::image_io::load_grey_limited;
use super::lifters::{AngleReference, LifterGeometry, pocket_occupancy};
use super::report::{DischargePass, DischargeReport, mean_and_std};
use super::repose::PhotoOptions;

/// Options of the discharge measurement.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DischargeOptions {
    /// Binarization settings (shared with the repose measurement).
    pub photo: PhotoOptions,
    /// Drum and lifter dimensions, metres.
    pub geometry: LifterGeometry,
    /// Drum speed, rpm, positive in the rotation sense.
    pub speed_rpm: f64,
    /// Mounting angle of lifter 1 at t = 0, degrees.
    pub phase_deg: f64,
    /// Which lifter angle is reported (default the tip end).
    pub reference: AngleReference,
    /// Particle diameter, m (default 0.01, the study's beech spheres): sets the occupancy
    /// thresholds as multiples of one particle's projected area.
    pub particle_diameter_m: f64,
    /// A pocket counts as empty below this many particles' projected area of bed-coloured
    /// pixels (default 0.3: the last particle, even partly hidden by a plate margin, is gone).
    pub empty_particles: f64,
    /// A pass starts only once the pocket holds at least this many particles' area (default
    /// 1.0); the gap to `empty_particles` is a hysteresis against noise.
    pub held_particles: f64,
    /// Pixels kept clear of each plate beyond its half thickness (default 1.5 px: antialiasing
    /// and blur of the plate edge).
    pub plate_margin_px: f64,
    /// Tip-angle range (degrees, lower < upper, at most 360 apart) searched for the discharge;
    /// default 0..180 (from 9 o'clock over the top to 3 o'clock).
    pub search_tip_deg: (f64, f64),
}

impl Default for DischargeOptions {
    fn default() -> Self {
        DischargeOptions {
            photo: PhotoOptions::default(),
            geometry: LifterGeometry::default(),
            speed_rpm: 5.0,
            phase_deg: 0.0,
            reference: AngleReference::TipEnd,
            particle_diameter_m: 0.01,
            empty_particles: 0.3,
            held_particles: 1.0,
            plate_margin_px: 1.5,
            search_tip_deg: (0.0, 180.0),
        }
    }
}

impl DischargeOptions {
    /// Check the values; errors name the option and say what would fix it.
    pub fn validate(&self) -> Result<(), OptionsError> {
        self.photo.validate()?;
        let g = &self.geometry;
        require(
            g.drum_radius_m > 0.0,
            "drum radius (m)",
            g.drum_radius_m,
            "give a positive drum radius in metres",
        )?;
        require(
            g.count > 0,
            "lifter count",
            g.count,
            "a discharge measurement needs at least one lifter",
        )?;
        require(
            g.radial_leg_m > 0.0 && g.radial_leg_m < g.drum_radius_m,
            "radial leg (m)",
            g.radial_leg_m,
            "use a positive length shorter than the drum radius",
        )?;
        require(
            g.tip_leg_m > 0.0,
            "tip leg (m)",
            g.tip_leg_m,
            "use a positive length",
        )?;
        require(
            g.plate_thickness_m >= 0.0,
            "plate thickness (m)",
            g.plate_thickness_m,
            "use a thickness >= 0",
        )?;
        require(
            self.speed_rpm > 0.0 && self.speed_rpm.is_finite(),
            "speed_rpm",
            self.speed_rpm,
            "give the drum speed as a positive rpm",
        )?;
        require(
            self.particle_diameter_m > 0.0,
            "particle diameter (m)",
            self.particle_diameter_m,
            "use a positive diameter",
        )?;
        require(
            self.empty_particles > 0.0 && self.held_particles > self.empty_particles,
            "empty/held particles",
            format!("{}/{}", self.empty_particles, self.held_particles),
            "use 0 < empty_particles < held_particles",
        )?;
        let (lo, hi) = self.search_tip_deg;
        require(
            lo < hi && hi - lo <= 360.0,
            "search_tip_deg",
            format!("{lo}..{hi}"),
            "use lower < upper, at most 360 apart",
        )
    }
}

/// One frame of a sequence: file and time stamp (s).
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// Photo file.
    pub file: PathBuf,
    /// Time since t = 0 of the phase, s.
    pub time_s: f64,
}

/// Frames taken at a constant rate: frame i at `t0_s + i / rate_hz`.
pub fn frames_at_rate(paths: &[PathBuf], rate_hz: f64, t0_s: f64) -> Vec<Frame> {
    paths
        .iter()
        .enumerate()
        .map(|(i, p)| Frame {
            file: p.clone(),
            time_s: t0_s + i as f64 / rate_hz,
        })
        .collect()
}

/// Per-frame pocket occupancies.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameOccupancy {
    /// Frame name (file).
    pub file: String,
    /// Frame time, s.
    pub time_s: f64,
    /// Pocket occupancy per lifter (0..1), index k = lifter k + 1.
    pub occupancy: Vec<f64>,
    /// Pocket area per lifter, pixels at the analysis resolution (see
    /// [`PhotoOptions::max_analysis_diameter_px`]).
    pub pocket_px: Vec<usize>,
    /// One particle's projected area, pixels at the analysis resolution.
    pub particle_px: f64,
    /// Drum circle used (given or detected), photo pixels.
    pub circle: DrumCircle,
}

/// Pocket occupancies of all lifters in one greyscale frame.
pub fn frame_occupancy(
    grey: &GrayImage,
    time_s: f64,
    file: &str,
    opts: &DischargeOptions,
) -> Result<FrameOccupancy, PhotoProblem> {
    let (drum, cleaned) = opts.photo.binary_drum(grey)?;
    let g = &opts.geometry;
    // Pixel sizes below are in analysis pixels (the plate margin is given in photo pixels).
    let scale = drum.circle.radius / g.drum_radius_m;
    let margin_px = opts.plate_margin_px / f64::from(drum.factor);
    let (occupancy, pocket_px) = (0..g.count)
        .map(|k| {
            let mounting = g.mounting_angle_deg(k, time_s, opts.phase_deg, opts.speed_rpm);
            let lifter = g.place(&drum.circle, opts.photo.sense, mounting);
            pocket_occupancy(&drum, &cleaned, &lifter, margin_px)
        })
        .unzip();
    let d_px = opts.particle_diameter_m * scale;
    Ok(FrameOccupancy {
        file: file.to_string(),
        time_s,
        occupancy,
        pocket_px,
        particle_px: std::f64::consts::FRAC_PI_4 * d_px * d_px,
        circle: drum.image_circle,
    })
}

/// Lifter passes and their discharge angles from per-frame occupancies (any order).
pub fn assemble_passes(frames: &[FrameOccupancy], opts: &DischargeOptions) -> Vec<DischargePass> {
    let mut order: Vec<&FrameOccupancy> = frames.iter().collect();
    order.sort_by(|a, b| a.time_s.total_cmp(&b.time_s));
    let g = &opts.geometry;
    let (lo, hi) = opts.search_tip_deg;
    let mut passes = Vec::new();
    for k in 0..g.count {
        // (revolution, tip angle unwrapped, occupancy, empty level, held level, file)
        let mut run: Vec<(f64, f64, f64, f64, &str)> = Vec::new();
        let mut run_rev = None;
        let mut flush = |run: &mut Vec<(f64, f64, f64, f64, &str)>, rev: Option<i64>| {
            if let Some(rev) = rev
                && let Some(p) = pass_in_run(run, k, rev, g, opts)
            {
                passes.push(p);
            }
            run.clear();
        };
        for f in &order {
            let tip = g.mounting_angle_deg(k, f.time_s, opts.phase_deg, opts.speed_rpm)
                + g.tip_offset_deg();
            let rev = ((tip - lo) / 360.0).floor() as i64;
            let in_range = tip - lo - 360.0 * rev as f64 <= hi - lo;
            let area = f.pocket_px[k] as f64;
            if !in_range || area == 0.0 {
                flush(&mut run, run_rev);
                run_rev = None;
                continue;
            }
            if run_rev != Some(rev) {
                flush(&mut run, run_rev);
                run_rev = Some(rev);
            }
            let empty = opts.empty_particles * f.particle_px / area;
            let held = opts.held_particles * f.particle_px / area;
            run.push((tip, f.occupancy[k], empty, held, f.file.as_str()));
        }
        flush(&mut run, run_rev);
    }
    passes.sort_by(|a, b| {
        (a.revolution, a.angle_deg)
            .partial_cmp(&(b.revolution, b.angle_deg))
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    passes
}

fn pass_in_run(
    run: &[(f64, f64, f64, f64, &str)],
    k: usize,
    rev: i64,
    g: &LifterGeometry,
    opts: &DischargeOptions,
) -> Option<DischargePass> {
    let start = run.iter().position(|s| s.1 >= s.3)?;
    let j = start + run[start..].iter().position(|s| s.1 < s.2)?;
    let (before, after) = (run[j - 1], run[j]);
    // Interpolate the crossing of the empty level (taken as the mean of the two frames' levels).
    let level = 0.5 * (before.2 + after.2);
    let frac = ((before.1 - level) / (before.1 - after.1)).clamp(0.0, 1.0);
    let tip = before.0 + frac * (after.0 - before.0);
    let mounting = tip - g.tip_offset_deg();
    let angle = g.reported_angle_deg(mounting, opts.reference) - 360.0 * rev as f64;
    Some(DischargePass {
        lifter: k + 1,
        revolution: rev,
        angle_deg: angle,
        file_before: before.4.to_string(),
        file_after: after.4.to_string(),
    })
}

/// A measured frame sequence.
#[derive(Debug)]
pub struct DischargeBatch {
    /// Passes and their statistics (what `--json` prints).
    pub report: DischargeReport,
    /// Per-frame occupancies of the frames that worked.
    pub frames: Vec<FrameOccupancy>,
    /// Frames that failed, each naming its file.
    pub failures: Vec<PhotoError>,
}

impl DischargeBatch {
    /// The report as compact JSON.
    pub fn to_json(&self) -> String {
        serde_json::to_string(&self.report).expect("report serializes")
    }
}

fn finish(
    results: Vec<Result<FrameOccupancy, PhotoError>>,
    opts: &DischargeOptions,
) -> DischargeBatch {
    let (mut frames, mut failures) = (Vec::new(), Vec::new());
    for r in results {
        match r {
            Ok(o) => frames.push(o),
            Err(e) => failures.push(e),
        }
    }
    let passes = assemble_passes(&frames, opts);
    let angles: Vec<f64> = passes.iter().map(|p| p.angle_deg).collect();
    let (mean_deg, std_deg) = mean_and_std(&angles);
    DischargeBatch {
        report: DischargeReport {
            passes,
            mean_deg,
            std_deg,
        },
        frames,
        failures,
    }
}

/// Measure a sequence of frame files in parallel; frames that fail are listed and skipped.
pub fn measure_discharge_sequence(
    frames: &[Frame],
    opts: &DischargeOptions,
) -> Result<DischargeBatch, OptionsError> {
    opts.validate()?;
    let results: Vec<Result<FrameOccupancy, PhotoError>> = frames
        .par_iter()
        .map(|f| {
            let grey = load_grey_limited(&f.file, opts.photo.max_megapixels)?;
            frame_occupancy(&grey, f.time_s, &f.file.display().to_string(), opts)
                .map_err(|p| PhotoError::new(&f.file, p))
        })
        .collect();
    Ok(finish(results, opts))
}

/// Measure in-memory frames `(name, time_s, image)` (e.g. rendered simulation frames).
pub fn measure_discharge_images(
    frames: &[(String, f64, GrayImage)],
    opts: &DischargeOptions,
) -> Result<DischargeBatch, OptionsError> {
    opts.validate()?;
    let results: Vec<_> = frames
        .par_iter()
        .map(|(name, t, img)| {
            frame_occupancy(img, *t, name, opts).map_err(|p| PhotoError::new(Path::new(name), p))
        })
        .collect();
    Ok(finish(results, opts))
}
