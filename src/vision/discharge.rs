//! The final discharge angle of lifters from a frame sequence (guide 4.2).
//!
//! Per frame: the same binarization and clean-up as the repose measurement, then for each
//! lifter (placed from frame time x speed + phase) the occupancy of its pocket: the bed-class
//! fraction of the pocket's pixels, plates excluded. Per lifter pass (a lifter's tip crossing
//! the search range once): the pocket must first hold at least `held_particles` particles'
//! worth, then the first frame where it holds less than `empty_particles` ends it; the angle is
//! interpolated linearly in occupancy between that frame and the one before.
//!
//! A pass counts only if, before it empties, the lifter was seen holding particles apart from
//! the bed: at least `held_particles` particles' worth of the pocket's bed-class pixels outside
//! the bed region (the largest region resting on the drum bottom, [`find_bed`]). A pocket
//! region that is merely submerged in the bed and leaves it empty is no discharge: that is
//! what a plain drum's photos, measured as if they had lifters, show.

use std::path::{Path, PathBuf};

use image::GrayImage;
use rayon::prelude::*;

use super::DrumCircle;
use super::bed::find_bed;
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
            self.phase_deg.is_finite(),
            "phase_deg",
            self.phase_deg,
            "give the angle of lifter 1 at t = 0 in degrees (a finite number)",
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
    /// Per lifter, the fraction (0..1) of the pocket's pixels that hold particles apart from
    /// the bed (bed-class pixels outside the region resting on the drum bottom).
    pub clear: Vec<f64>,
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
    // The bed-class pixels apart from the bed; without a bed resting on the bottom, all.
    let mut apart = cleaned.clone();
    if let Ok(bed) = find_bed(&drum, &cleaned) {
        for (p, b) in apart.iter_mut().zip(bed.iter()) {
            if *b != 0 {
                *p = 0;
            }
        }
    }
    let mut clear = Vec::with_capacity(g.count);
    let (occupancy, pocket_px) = (0..g.count)
        .map(|k| {
            let mounting = g.mounting_angle_deg(k, time_s, opts.phase_deg, opts.speed_rpm);
            let lifter = g.place(&drum.circle, opts.photo.sense, mounting);
            clear.push(pocket_occupancy(&drum, &apart, &lifter, margin_px).0);
            pocket_occupancy(&drum, &cleaned, &lifter, margin_px)
        })
        .unzip();
    let d_px = opts.particle_diameter_m * scale;
    Ok(FrameOccupancy {
        file: file.to_string(),
        time_s,
        occupancy,
        clear,
        pocket_px,
        particle_px: std::f64::consts::FRAC_PI_4 * d_px * d_px,
        circle: drum.image_circle,
    })
}

/// One frame of a lifter's traverse of the search range.
#[derive(Debug, Clone, Copy)]
struct Sample<'a> {
    /// Tip angle, degrees, unwrapped.
    tip: f64,
    /// Pocket occupancy, and the part of it apart from the bed (0..1).
    occupancy: f64,
    clear: f64,
    /// The empty and held levels as occupancies of this pocket.
    empty: f64,
    held: f64,
    file: &'a str,
}

/// Whether lifter `k` is in the search range in frame `f` with a pocket in view, and the
/// revolution and tip angle (degrees) if so.
fn in_view(f: &FrameOccupancy, k: usize, opts: &DischargeOptions) -> Option<(i64, f64)> {
    let g = &opts.geometry;
    let (lo, hi) = opts.search_tip_deg;
    let tip =
        g.mounting_angle_deg(k, f.time_s, opts.phase_deg, opts.speed_rpm) + g.tip_offset_deg();
    let rev = ((tip - lo) / 360.0).floor() as i64;
    let in_range = tip - lo - 360.0 * rev as f64 <= hi - lo;
    (in_range && f.pocket_px[k] > 0).then_some((rev, tip))
}

/// Lifter passes and their discharge angles from per-frame occupancies (any order).
pub fn assemble_passes(frames: &[FrameOccupancy], opts: &DischargeOptions) -> Vec<DischargePass> {
    let mut order: Vec<&FrameOccupancy> = frames.iter().collect();
    order.sort_by(|a, b| a.time_s.total_cmp(&b.time_s));
    let g = &opts.geometry;
    let mut passes = Vec::new();
    for k in 0..g.count {
        let mut run: Vec<Sample> = Vec::new();
        let mut run_rev = None;
        let mut flush = |run: &mut Vec<Sample>, rev: Option<i64>| {
            if let Some(rev) = rev
                && let Some(p) = pass_in_run(run, k, rev, g, opts)
            {
                passes.push(p);
            }
            run.clear();
        };
        for f in &order {
            let Some((rev, tip)) = in_view(f, k, opts) else {
                flush(&mut run, run_rev);
                run_rev = None;
                continue;
            };
            if run_rev != Some(rev) {
                flush(&mut run, run_rev);
                run_rev = Some(rev);
            }
            let area = f.pocket_px[k] as f64;
            run.push(Sample {
                tip,
                occupancy: f.occupancy[k],
                clear: f.clear[k],
                empty: opts.empty_particles * f.particle_px / area,
                held: opts.held_particles * f.particle_px / area,
                file: f.file.as_str(),
            });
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

/// The first pass in one traverse: held, then empty, with the lifter seen holding particles
/// apart from the bed in some frame from the first held one to the one before the empty one.
fn pass_in_run(
    run: &[Sample],
    k: usize,
    rev: i64,
    g: &LifterGeometry,
    opts: &DischargeOptions,
) -> Option<DischargePass> {
    let mut from = 0;
    let j = loop {
        let start = from + run[from..].iter().position(|s| s.occupancy >= s.held)?;
        let j = start + run[start..].iter().position(|s| s.occupancy < s.empty)?;
        if run[start..j].iter().any(|s| s.clear >= s.held) {
            break j;
        }
        // Filled only by the bed, then empty: not a discharge; look on.
        from = j;
    };
    let (before, after) = (run[j - 1], run[j]);
    // Interpolate the crossing of the empty level (taken as the mean of the two frames' levels).
    let level = 0.5 * (before.empty + after.empty);
    let frac = ((before.occupancy - level) / (before.occupancy - after.occupancy)).clamp(0.0, 1.0);
    let tip = before.tip + frac * (after.tip - before.tip);
    let mounting = tip - g.tip_offset_deg();
    let angle = g.reported_angle_deg(mounting, opts.reference) - 360.0 * rev as f64;
    Some(DischargePass {
        lifter: k + 1,
        revolution: rev,
        angle_deg: angle,
        file_before: before.file.to_string(),
        file_after: after.file.to_string(),
    })
}

/// What one frame showed of the lifters in the search range (lifters numbered from 1).
#[derive(Debug, Clone, PartialEq)]
pub struct FrameSeen {
    /// Frame name (file).
    pub file: String,
    /// Lifters in the search range with their pocket in view.
    pub in_view: Vec<usize>,
    /// Of those, the ones whose pocket held particles (at least `held_particles`' worth).
    pub held: Vec<usize>,
    /// Of those, the ones seen holding particles apart from the bed.
    pub held_apart: Vec<usize>,
}

impl FrameSeen {
    /// In words: which lifters were seen in view, holding particles, apart from the bed.
    pub fn describe(&self) -> String {
        let list = |v: &[usize]| {
            v.iter()
                .map(usize::to_string)
                .collect::<Vec<_>>()
                .join(", ")
        };
        if self.in_view.is_empty() {
            format!("{}: no lifter in the search range", self.file)
        } else if self.held.is_empty() {
            format!(
                "{}: lifters {} in the search range, every pocket empty",
                self.file,
                list(&self.in_view)
            )
        } else if self.held_apart.is_empty() {
            format!(
                "{}: lifters {} in the search range; the pocket of {} is filled by the bed \
                 only, none is seen carrying particles out of it",
                self.file,
                list(&self.in_view),
                list(&self.held)
            )
        } else {
            format!(
                "{}: lifters {} in the search range; {} seen holding particles",
                self.file,
                list(&self.in_view),
                list(&self.held_apart)
            )
        }
    }
}

/// What each frame showed of the lifters (see [`FrameSeen`]), in time order.
pub fn frames_seen(frames: &[FrameOccupancy], opts: &DischargeOptions) -> Vec<FrameSeen> {
    let mut order: Vec<&FrameOccupancy> = frames.iter().collect();
    order.sort_by(|a, b| a.time_s.total_cmp(&b.time_s));
    order
        .into_iter()
        .map(|f| {
            let mut seen = FrameSeen {
                file: f.file.clone(),
                in_view: Vec::new(),
                held: Vec::new(),
                held_apart: Vec::new(),
            };
            for k in 0..opts.geometry.count {
                if in_view(f, k, opts).is_none() {
                    continue;
                }
                seen.in_view.push(k + 1);
                let held = opts.held_particles * f.particle_px / f.pocket_px[k] as f64;
                if f.occupancy[k] >= held {
                    seen.held.push(k + 1);
                }
                if f.clear[k] >= held {
                    seen.held_apart.push(k + 1);
                }
            }
            seen
        })
        .collect()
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
    // A fixed camera: without a given circle, the rim is detected once for the sequence and
    // checked on each frame (detected afresh only where the check fails), as for repose sets.
    let paths: Vec<PathBuf> = frames.iter().map(|f| f.file.clone()).collect();
    let set = super::repose::set_circle(&paths, &opts.photo);
    let results: Vec<Result<FrameOccupancy, PhotoError>> = frames
        .par_iter()
        .map(|f| {
            let grey = load_grey_limited(&f.file, opts.photo.max_megapixels)?;
            let mut o = *opts;
            if let Some(c) = set.as_ref().and_then(|s| s.circle_for(&grey)) {
                o.photo.drum = Some(c);
            }
            frame_occupancy(&grey, f.time_s, &f.file.display().to_string(), &o)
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

#[cfg(test)]
mod tests {
    use super::*;

    /// One lifter's pocket through 0.1 s frames at 10 rpm (6 deg per frame): full until the
    /// frame at 0.4 s, empty from 0.5 s; `clear` of the full ones as given.
    fn traverse(clear: f64) -> (Vec<FrameOccupancy>, DischargeOptions) {
        let opts = DischargeOptions {
            geometry: LifterGeometry {
                count: 1,
                ..LifterGeometry::default()
            },
            speed_rpm: 10.0,
            ..DischargeOptions::default()
        };
        let circle = DrumCircle {
            cx: 300.0,
            cy: 300.0,
            radius: 250.0,
        };
        let frames = (0..10)
            .map(|i| {
                let full = i <= 4;
                FrameOccupancy {
                    file: format!("f{i}"),
                    time_s: f64::from(i) * 0.1,
                    occupancy: vec![if full { 0.8 } else { 0.0 }],
                    clear: vec![if full { clear } else { 0.0 }],
                    pocket_px: vec![1000],
                    particle_px: 10.0,
                    circle,
                }
            })
            .collect();
        (frames, opts)
    }

    #[test]
    fn a_phase_that_is_not_a_finite_angle_is_refused() {
        // Before: a manifest's `lifter1_phase_deg = nan` put every lifter out of view.
        for p in [f64::NAN, f64::INFINITY] {
            let opts = DischargeOptions {
                phase_deg: p,
                ..DischargeOptions::default()
            };
            let e = opts.validate().unwrap_err();
            assert_eq!(e.field, "phase_deg", "{e}");
        }
        assert!(DischargeOptions::default().validate().is_ok());
    }

    #[test]
    fn a_pocket_filled_only_by_the_bed_is_no_discharge() {
        // Held only while in the bed, as a plain drum measured as if it had lifters.
        let (frames, opts) = traverse(0.0);
        assert!(assemble_passes(&frames, &opts).is_empty());
        let seen = frames_seen(&frames, &opts);
        assert_eq!(seen[0].held, [1]);
        assert!(seen[0].held_apart.is_empty());
        assert!(
            seen[0].describe().contains("filled by the bed only"),
            "{seen:?}"
        );
        assert!(
            seen[9].describe().contains("every pocket empty"),
            "{seen:?}"
        );
    }

    #[test]
    fn a_pocket_seen_holding_particles_apart_from_the_bed_discharges() {
        let (frames, opts) = traverse(0.8);
        let passes = assemble_passes(&frames, &opts);
        assert_eq!(passes.len(), 1, "{passes:?}");
        let offset = opts.geometry.tip_offset_deg();
        // Between the last full frame (24 deg mounting) and the first empty one (30 deg).
        let p = &passes[0];
        assert!(
            p.angle_deg > 24.0 + offset && p.angle_deg < 30.0 + offset,
            "{p:?}"
        );
        assert_eq!(
            (p.file_before.as_str(), p.file_after.as_str()),
            ("f4", "f5")
        );
        assert!(
            frames_seen(&frames, &opts)[0]
                .describe()
                .contains("1 seen holding")
        );
    }
}
