//! One operating point simulated at one parameter vector: start from the cached settled bed
//! (filled once with the starting material and a fixed seed: common random numbers), turn the
//! drum for the warm-up, then render front views and measure them with the photo pipeline.

use std::path::Path;
use std::time::Instant;

use image::GrayImage;
use serde::{Deserialize, Serialize};

use crate::config::calibration::{DischargeMeasure, Measurement, OperatingPoint, SimulationSpec};
use crate::config::experiment::bed_polarity;
use crate::config::material::MaterialFile;
use crate::dem::World;
use crate::drum::fill::{SettledBed, settled_bed};
use crate::drum::geometry::DrumGeometry;
use crate::drum::measure::lifter_holdup;
use crate::drum::outputs::{drum_angle, scene};
use crate::drum::run::{Observer, run};
use crate::drum::steady::{RollingState, rolling_state, warm_world};
use crate::drum::{auto_dt, drum_world};
use crate::render::{Camera, FrontView, render_frame};
use crate::vision::fit::ImageLine;
use crate::vision::{
    DischargeOptions, DrumCircle, LifterGeometry, ReposeOptions, mean_and_std,
    measure_discharge_images, measure_repose_image,
};

/// The simulated angle of one operating point at one parameter vector.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PointResult {
    /// Mean simulated angle, degrees (`None` when the run failed or nothing was measurable).
    pub angle_deg: Option<f64>,
    /// Standard deviation over the frames (repose) or passes (discharge), degrees.
    pub std_deg: Option<f64>,
    /// Standard error of the mean angle over the correlated frames or passes, degrees
    /// ([`super::sequential::stderr_of_mean`]; absent in entries stored before it).
    #[serde(default)]
    pub stderr_deg: Option<f64>,
    /// Frames (repose) or lifter passes (discharge) measured.
    pub samples: usize,
    /// Frames that the pipeline could not measure.
    pub failed_frames: usize,
    /// Wall time, s.
    pub wall_s: f64,
    /// Why there is no angle.
    pub error: Option<String>,
    /// The last measured frame of a repose point (kept in the store beside the entry, not in
    /// its JSON).
    #[serde(skip)]
    pub frame: Option<KeptFrame>,
}

impl PointResult {
    /// A point that gave no angle, and why.
    pub fn failed(error: String, wall_s: f64) -> PointResult {
        PointResult {
            angle_deg: None,
            std_deg: None,
            stderr_deg: None,
            samples: 0,
            failed_frames: 0,
            wall_s,
            error: Some(error),
            frame: None,
        }
    }
}

/// A rendered frame of a repose point with the line fitted to it: what report.html shows
/// beside the photos without simulating again.
#[derive(Clone, Debug, PartialEq)]
pub struct KeptFrame {
    /// The grey frame as measured.
    pub image: GrayImage,
    /// The drum circle it was measured in, pixels.
    pub circle: DrumCircle,
    /// The fitted surface line, image pixels.
    pub line: ImageLine,
    /// Its repose angle, degrees.
    pub angle_deg: f64,
    /// Simulated time of the frame, s.
    pub time_s: f64,
}

/// The time step of a point: `[simulation] dt` or the automatic one of its drum.
pub fn time_step(point: &OperatingPoint, base: &MaterialFile, sim: &SimulationSpec) -> f64 {
    sim.dt
        .unwrap_or_else(|| auto_dt(&point.geometry, base, sim.max_impact_speed))
}

/// Simulated seconds of a run of `point` that measured `samples` values and `failed`
/// unmeasurable frames: its warm-up (the warm start's lead, else the cold one) plus the frames
/// (repose: one frame interval each, up to `measure_s`, so sequential measurement's early stop
/// shows) or the whole measurement (discharge: its passes do not tell when it stopped). An
/// upper bound: an early stop came at most one frame interval sooner.
pub fn simulated_s(
    point: &OperatingPoint,
    sim: &SimulationSpec,
    samples: usize,
    failed: usize,
) -> f64 {
    let lead = warm_lead(point, sim).unwrap_or(point.warmup_s);
    let measured = match point.kind {
        Measurement::Repose => {
            ((samples + failed) as f64 * point.frame_interval_s).min(point.measure_s)
        }
        Measurement::Discharge => point.measure_s,
    };
    lead + measured
}

/// Particle-steps of `simulated` seconds of `point`: its particles times its time steps.
pub fn particle_steps(
    point: &OperatingPoint,
    base: &MaterialFile,
    sim: &SimulationSpec,
    simulated: f64,
) -> f64 {
    point.particles as f64 * (simulated / time_step(point, base, sim)).round()
}

/// Why a point's settled bed could not be made.
#[derive(Debug, thiserror::Error)]
#[error("{point}: filling failed: {error}")]
pub struct BedError {
    /// The operating point.
    pub point: String,
    /// What the filling said (in the message, so it is not also a `source`).
    pub error: crate::drum::fill::FillError,
}

/// The settled bed of a point (from the cache when present), filled with the starting material.
pub fn bed(
    point: &OperatingPoint,
    base: &MaterialFile,
    sim: &SimulationSpec,
    cache: Option<&Path>,
) -> Result<SettledBed, BedError> {
    settled_bed(
        &point.geometry,
        base,
        point.particles,
        sim.seed,
        time_step(point, base, sim),
        cache,
        |_| {},
    )
    .map_err(|error| BedError {
        point: point.name.clone(),
        error,
    })
}

/// The rolling steady state of a point for warm starts (from the cache when present): its
/// settled `bed` turned at its speed for its full `warmup_s` with the starting material.
pub fn rolling(
    point: &OperatingPoint,
    base: &MaterialFile,
    sim: &SimulationSpec,
    bed: &SettledBed,
    cache: Option<&Path>,
) -> Result<RollingState, BedError> {
    rolling_state(
        &point.geometry,
        base,
        bed,
        point.rpm,
        point.warmup_s,
        time_step(point, base, sim),
        cache,
    )
    .map_err(|error| BedError {
        point: point.name.clone(),
        error,
    })
}

/// The warm-up of `point` from its rolling state when it starts warm: `warm_start_s`, for a
/// discharge point at least half a revolution (a pocket filled before the switch empties
/// within it: with less, its pass measures the starting material); `None` (the bed at rest
/// and the full `warmup_s`) when warm start is off or would not be shorter.
pub fn warm_lead(point: &OperatingPoint, sim: &SimulationSpec) -> Option<f64> {
    let lead = match point.kind {
        Measurement::Repose => sim.warm_start_s,
        Measurement::Discharge => sim.warm_start_s.max(30.0 / point.rpm),
    };
    (sim.warm_start && lead < point.warmup_s).then_some(lead)
}

/// The view used for simulated frames (square, `size` pixels), by the photos' camera.
pub fn view(size: u32, camera: Camera) -> FrontView {
    FrontView::of_camera(camera, size, size)
}

/// Frames rendered in memory: repose angles measured on the fly, grey frames kept for the
/// discharge pipeline, pocket holdups for the direct discharge measurement.
struct Grabber<'a> {
    interval: f64,
    /// With a direct (holdup) discharge measurement looked at more often than the frames:
    /// the frames' interval and the time of the next one (frames written for the demo only).
    frames_every: Option<(f64, f64)>,
    window: crate::vision::FitWindow,
    start: f64,
    view: FrontView,
    kind: Measurement,
    discharge: DischargeMeasure,
    angles: Vec<f64>,
    failed: usize,
    frames: Vec<(String, f64, GrayImage)>,
    circle: Option<DrumCircle>,
    holdups: HoldupPasses,
    write_dir: Option<&'a Path>,
    count: usize,
    /// Sequential measurement's target standard error, degrees.
    target: Option<f64>,
    /// The last frame measured (repose), with its line.
    kept: Option<KeptFrame>,
}

impl Observer for Grabber<'_> {
    fn interval(&self) -> f64 {
        self.interval
    }

    fn observe(&mut self, world: &World, geometry: &DrumGeometry) -> std::io::Result<()> {
        if world.time + 0.5 * world.dt < self.start {
            return Ok(());
        }
        let direct =
            self.kind == Measurement::Discharge && self.discharge == DischargeMeasure::Holdup;
        if direct {
            let h = lifter_holdup(&world.particles.position, geometry, drum_angle(world));
            self.holdups
                .push(h.iter().map(|l| (l.tip_deg, l.particles)).collect());
            if self.write_dir.is_none() {
                return Ok(());
            }
            if let Some((every, next)) = &mut self.frames_every {
                if world.time + 0.5 * world.dt < *next {
                    return Ok(());
                }
                *next += *every;
            }
        }
        let (rgb, meta) = render_frame(
            &scene(world, geometry),
            &self.view,
            world.time,
            drum_angle(world),
        )
        .map_err(std::io::Error::other)?;
        if let Some(dir) = self.write_dir {
            let path = dir.join(format!("frame_{:05}.png", self.count));
            crate::render::write_frame(&path, &rgb, &meta).map_err(std::io::Error::other)?;
        }
        self.count += 1;
        let grey = image::DynamicImage::ImageRgb8(rgb).into_luma8();
        let circle = DrumCircle::of_frame(&meta);
        self.circle = Some(circle);
        match self.kind {
            Measurement::Repose => {
                let opts = frame_repose_options(self.window, circle, self.view.camera);
                match measure_repose_image(&grey, &opts) {
                    Ok(m) => {
                        self.angles.push(m.angle_deg);
                        self.kept = Some(KeptFrame {
                            image: grey,
                            circle: m.circle,
                            line: m.line,
                            angle_deg: m.angle_deg,
                            time_s: world.time,
                        });
                    }
                    Err(_) => self.failed += 1,
                }
            }
            Measurement::Discharge if !direct => {
                self.frames
                    .push((format!("t={:.4}s", world.time), world.time, grey));
            }
            Measurement::Discharge => {}
        }
        Ok(())
    }

    /// Sequential measurement: enough frames (repose) or holdup passes (discharge) with a
    /// small enough standard error; discharge from frames is measured only at the end.
    fn done(&self) -> bool {
        let values = match (self.kind, self.discharge) {
            (Measurement::Repose, _) => &self.angles,
            (Measurement::Discharge, DischargeMeasure::Holdup) => &self.holdups.angles,
            (Measurement::Discharge, DischargeMeasure::Frames) => return false,
        };
        super::sequential::may_stop(values, self.target)
    }
}

/// How a rendered frame's repose angle is measured: the photo defaults, the frame's own
/// circle, and the point's fit window (the manifest's: photos and frames alike); a backlit
/// frame's bed is its shadow.
fn frame_repose_options(
    window: crate::vision::FitWindow,
    circle: DrumCircle,
    camera: Camera,
) -> ReposeOptions {
    let mut o = ReposeOptions {
        window,
        ..Default::default()
    };
    o.photo.drum = Some(circle);
    o.photo.polarity = bed_polarity(o.photo.polarity, camera);
    o
}

/// The time between two looks at the pockets of a discharge point measured by its holdup,
/// when more often than its frames: `holdup_step_deg` of turn (`None`: at the frames).
pub fn holdup_interval(point: &OperatingPoint, sim: &SimulationSpec) -> Option<f64> {
    (point.kind == Measurement::Discharge
        && sim.discharge == DischargeMeasure::Holdup
        && sim.holdup_step_deg > 0.0)
        .then(|| sim.holdup_step_deg / (6.0 * point.rpm))
        .filter(|&h| h < point.frame_interval_s)
}

/// Final discharge angles from the pockets' holdups, sample by sample: each time a lifter's
/// count drops from at least one particle to zero while its tip is in `(0, 180)` degrees, the
/// tip angle halfway between the last held and the first empty sample. With `first_only` a
/// pass counts its first emptying only, as the photo pipeline does (a pocket refilled by the
/// cascade above it and emptied again is the same pass, until its tip leaves the range).
#[derive(Clone, Debug, Default)]
pub struct HoldupPasses {
    first_only: bool,
    /// The previous sample: (tip angle, particles in the pocket) per lifter.
    last: Option<Vec<(f64, usize)>>,
    /// Whether each lifter's pass has emptied already (with `first_only`).
    emptied: Vec<bool>,
    /// The discharge angles so far, degrees.
    pub angles: Vec<f64>,
}

impl HoldupPasses {
    /// No samples yet; `first_only`: see the type.
    pub fn new(first_only: bool) -> Self {
        HoldupPasses {
            first_only,
            ..Default::default()
        }
    }

    /// The next sample: (tip angle, particles in the pocket) per lifter.
    pub fn push(&mut self, lifters: Vec<(f64, usize)>) {
        self.emptied.resize(lifters.len(), false);
        if let Some(before) = &self.last {
            for (k, (la, lb)) in before.iter().zip(&lifters).enumerate() {
                let (ta, tb) = (la.0, lb.0);
                let again = self.first_only && self.emptied[k];
                if la.1 > 0 && lb.1 == 0 && ta > 0.0 && tb < 180.0 && tb > ta && !again {
                    self.angles.push(0.5 * (ta + tb));
                    self.emptied[k] = true;
                }
            }
        }
        for (k, l) in lifters.iter().enumerate() {
            if !(l.0 > 0.0 && l.0 < 180.0) {
                self.emptied[k] = false;
            }
        }
        self.last = Some(lifters);
    }
}

fn discharge_options(
    point: &OperatingPoint,
    base: &MaterialFile,
    circle: DrumCircle,
) -> DischargeOptions {
    let g = &point.geometry;
    let l = &g.lifters[0];
    let mut o = DischargeOptions {
        geometry: LifterGeometry {
            drum_radius_m: g.radius,
            count: g.lifters.len(),
            radial_leg_m: l.radial_leg,
            tip_leg_m: l.tip_leg,
            plate_thickness_m: g.plate_thickness,
        },
        speed_rpm: point.rpm,
        phase_deg: l.angle_deg,
        particle_diameter_m: base.mean_diameter(),
        ..Default::default()
    };
    o.photo.drum = Some(circle);
    o.photo.polarity = bed_polarity(o.photo.polarity, point.view);
    o
}

/// Simulates `point` with material `trial` from `bed`, and measures it. Never panics on bad
/// physics: a blow-up or an unmeasurable run comes back as `error`. With `write_frames` the
/// rendered frames are also written there as PNG + JSON (the demo data generator). With
/// `[simulation] warm_start` the point's rolling state is made now, uncached
/// ([`simulate_from`] takes a cached one).
pub fn simulate(
    point: &OperatingPoint,
    base: &MaterialFile,
    trial: &MaterialFile,
    bed: &SettledBed,
    sim: &SimulationSpec,
    write_frames: Option<&Path>,
) -> PointResult {
    simulate_from(point, base, trial, bed, None, sim, write_frames)
}

/// [`simulate`] from `rolling`, the point's rolling state ([`rolling`]), when it starts warm
/// ([`warm_lead`]): the trial turns that lead from it before measuring (made now from `bed`
/// when `None`). Off, the run starts from `bed` at rest and turns
/// `warmup_s`. With `target_stderr_deg` it stops measuring once its mean is that certain.
pub fn simulate_from(
    point: &OperatingPoint,
    base: &MaterialFile,
    trial: &MaterialFile,
    bed: &SettledBed,
    rolling: Option<&RollingState>,
    sim: &SimulationSpec,
    write_frames: Option<&Path>,
) -> PointResult {
    let t0 = Instant::now();
    let dt = time_step(point, base, sim);
    let fail = |e: String, t0: Instant| PointResult::failed(e, t0.elapsed().as_secs_f64());
    // The start: the bed at rest and the full warm-up, or the rolling state and a short one.
    let made;
    let (world, start, lead) = if let Some(lead) = warm_lead(point, sim) {
        let state = match rolling {
            Some(s) => s,
            None => match self::rolling(point, base, sim, bed, None) {
                Ok(s) => {
                    made = s;
                    &made
                }
                Err(e) => return fail(e.to_string(), t0),
            },
        };
        let w = warm_world(&point.geometry, trial, bed, state, point.rpm, dt);
        (w, state.time + lead, lead)
    } else {
        let w = drum_world(&point.geometry, trial, bed, point.rpm, dt);
        (w, point.warmup_s, point.warmup_s)
    };
    let mut world = match world {
        Ok(w) => w,
        Err(e) => return fail(e.to_string(), t0),
    };
    let holdup_every = holdup_interval(point, sim);
    let mut grab = Grabber {
        interval: holdup_every.unwrap_or(point.frame_interval_s),
        frames_every: holdup_every.map(|_| (point.frame_interval_s, start)),
        window: point.fit_window(),
        start,
        view: view(sim.frame_size, point.view),
        kind: point.kind,
        discharge: sim.discharge,
        angles: Vec::new(),
        failed: 0,
        frames: Vec::new(),
        circle: None,
        // Looked at more often than the frames, a pass counts its first emptying only, as in
        // the photos (a refill from the cascade above would count again); at the frames every
        // emptying counts, as it always did (stored results keep their meaning).
        holdups: HoldupPasses::new(holdup_every.is_some()),
        write_dir: write_frames,
        count: 0,
        target: sim.target_stderr_deg,
        kept: None,
    };
    if let Some(d) = write_frames
        && let Err(e) = std::fs::create_dir_all(d)
    {
        return fail(format!("cannot create {}: {e}", d.display()), t0);
    }
    let report = {
        let mut obs: [&mut dyn Observer; 1] = [&mut grab];
        let first = vec![start];
        run(
            &mut world,
            &point.geometry,
            lead + point.measure_s,
            &mut obs,
            Some(first),
            None,
            |_, _| {},
        )
    };
    match report {
        Err(e) => return fail(format!("output: {e}"), t0),
        Ok(r) => {
            if let Some(e) = r.error {
                return fail(e, t0);
            }
        }
    }
    let frame = grab.kept.take();
    let (values, failed) = match point.kind {
        Measurement::Repose => (grab.angles, grab.failed),
        Measurement::Discharge => match sim.discharge {
            DischargeMeasure::Holdup => (std::mem::take(&mut grab.holdups.angles), 0),
            DischargeMeasure::Frames => {
                let Some(circle) = grab.circle else {
                    return fail("no frames were rendered".into(), t0);
                };
                match measure_discharge_images(
                    &grab.frames,
                    &discharge_options(point, base, circle),
                ) {
                    Ok(b) => (
                        b.report.passes.iter().map(|p| p.angle_deg).collect(),
                        b.failures.len(),
                    ),
                    Err(e) => return fail(e.to_string(), t0),
                }
            }
        },
    };
    let (mean, std) = mean_and_std(&values);
    PointResult {
        angle_deg: mean,
        std_deg: std,
        stderr_deg: super::sequential::stderr_of_mean(&values),
        samples: values.len(),
        failed_frames: failed,
        wall_s: t0.elapsed().as_secs_f64(),
        error: mean.is_none().then(|| match point.kind {
            Measurement::Repose => format!("none of the {failed} frames could be measured"),
            Measurement::Discharge => {
                "no lifter emptied during the measured time: lengthen measure_s".into()
            }
        }),
        frame,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_are_measured_with_the_points_window_and_their_own_circle() {
        let c = DrumCircle {
            cx: 199.5,
            cy: 199.5,
            radius: 188.0,
        };
        let w = crate::vision::FitWindow::Central(0.2);
        let o = frame_repose_options(w, c, Camera::Front);
        assert_eq!((o.window, o.photo.drum), (w, Some(c)));
        let whole = frame_repose_options(crate::vision::FitWindow::WholeChord, c, Camera::Front);
        assert_eq!(
            whole,
            ReposeOptions {
                photo: whole.photo,
                ..Default::default()
            }
        );
        // Front frames keep the photo default (auto); a backlit frame's bed is dark.
        assert_eq!(whole.photo.polarity, crate::vision::Polarity::Auto);
        let backlit = frame_repose_options(w, c, Camera::Backlit);
        assert_eq!(backlit.photo.polarity, crate::vision::Polarity::Dark);
        assert_eq!(view(64, Camera::Backlit).camera, Camera::Backlit);
        assert_eq!(view(64, Camera::Front), FrontView::with_size(64, 64));
    }

    #[test]
    fn a_backlit_point_renders_and_measures_backlit_frames() {
        let cal = |view: &str| {
            let text = format!(
                "material = \"dry\"\n[[experiment]]\ndrum = {{ configuration = \"0L+0I\", \
                 diameter_m = 0.12, length_m = 0.03 }}\nfill = 0.3\nrpm = 10.0\n\
                 measured = {{ mean_deg = 30 }}\nwarmup_s = 0.3\nmeasure_s = 0.2\n\
                 frame_interval_s = 0.1\n{view}\n[parameters]\n\
                 sliding_friction_pp = {{ min = 0.1, max = 0.8 }}\n[simulation]\n\
                 frame_size = 200\n"
            );
            let f: crate::config::calibration::CalibrationFile =
                crate::config::parse_toml(&text, "<test>").unwrap();
            f.resolve(Path::new("t.toml")).unwrap()
        };
        let dir = tempfile::tempdir().unwrap();
        let mut angles = Vec::new();
        for (view, top_bright) in [("view = \"backlit\"", true), ("", false)] {
            let c = cal(view);
            let (p, sim) = (&c.points[0], &c.simulation);
            let bed = bed(p, &c.material, sim, Some(dir.path())).unwrap();
            let frames = dir
                .path()
                .join(if top_bright { "backlit" } else { "front" });
            let r = simulate(p, &c.material, &c.material, &bed, sim, Some(&frames));
            assert!(r.error.is_none() && r.failed_frames == 0, "{view}: {r:?}");
            let img = image::open(frames.join("frame_00000.png"))
                .unwrap()
                .to_luma8();
            // Above the bed: the backlight, or the front view's dark drum.
            assert_eq!(img.get_pixel(100, 30)[0] > 200, top_bright, "{view}");
            // The last frame rendered is kept as measured, with the line fitted to it.
            let mut written: Vec<_> = std::fs::read_dir(&frames)
                .unwrap()
                .map(|e| e.unwrap().path())
                .filter(|p| p.extension().is_some_and(|x| x == "png"))
                .collect();
            written.sort();
            let last = image::open(written.last().unwrap()).unwrap().to_luma8();
            let kept = r
                .frame
                .as_ref()
                .expect("a repose point keeps its last frame");
            assert_eq!(kept.image, last, "{view}");
            assert!(
                (kept.time_s - 0.5).abs() < 0.05,
                "the last frame: {}",
                kept.time_s
            );
            let opts = frame_repose_options(p.fit_window(), kept.circle, p.view);
            let m = measure_repose_image(&kept.image, &opts).unwrap();
            assert_eq!((m.angle_deg, m.line), (kept.angle_deg, kept.line));
            angles.push(r.angle_deg.unwrap());
        }
        // One bed seen two ways: about the same slope.
        assert!((angles[0] - angles[1]).abs() < 8.0, "{angles:?}");
    }

    /// A small plain drum (0.12 m x `length` m, fill 0.3, 10 rpm), with `sim` added to
    /// `[simulation]` and frames every `interval` s for `measure` s.
    fn small(
        sim: &str,
        interval: f64,
        measure: f64,
        length: f64,
    ) -> crate::config::calibration::Calibration {
        let text = format!(
            "material = \"dry\"\n[[experiment]]\ndrum = {{ configuration = \"0L+0I\", \
             diameter_m = 0.12, length_m = {length} }}\nfill = 0.3\nrpm = 10.0\n\
             measured = {{ mean_deg = 30 }}\nwarmup_s = 0.3\nmeasure_s = {measure}\n\
             frame_interval_s = {interval}\n[parameters]\n\
             sliding_friction_pp = {{ min = 0.1, max = 0.8 }}\n[simulation]\n\
             frame_size = 200\n{sim}\n"
        );
        let f: crate::config::calibration::CalibrationFile =
            crate::config::parse_toml(&text, "<test>").unwrap();
        f.resolve(Path::new("t.toml")).unwrap()
    }

    use crate::drum::fill::tests::on_threads;

    /// What a point's result says, wall time aside, bit for bit.
    fn bits(r: &PointResult) -> (Option<u64>, Option<u64>, Option<u64>, usize, usize) {
        let b = |v: Option<f64>| v.map(f64::to_bits);
        let (a, s, e) = (b(r.angle_deg), b(r.std_deg), b(r.stderr_deg));
        (a, s, e, r.samples, r.failed_frames)
    }

    #[test]
    fn a_warm_start_makes_its_state_once_and_is_the_same_run_at_any_thread_count() {
        let c = small("warm_start = true\nwarm_start_s = 0.1", 0.1, 0.2, 0.07);
        let (p, sim) = (&c.points[0], &c.simulation);
        let dir = tempfile::tempdir().unwrap();
        let bed = bed(p, &c.material, sim, Some(dir.path())).unwrap();
        let made = rolling(p, &c.material, sim, &bed, Some(dir.path())).unwrap();
        assert!(!made.from_cache && made.note.is_none());
        let dt = time_step(p, &c.material, sim);
        assert!((made.time - p.warmup_s).abs() <= 0.5 * dt, "{}", made.time);
        let file = dir.path().join(format!("rolling-{}.json", made.key));
        assert!(file.is_file(), "{}", file.display());
        // The second time from the cache, the same state.
        let again = rolling(p, &c.material, sim, &bed, Some(dir.path())).unwrap();
        assert!(again.from_cache);
        assert_eq!(
            RollingState {
                from_cache: false,
                ..again.clone()
            },
            made
        );
        // The drum has turned and the bed moves.
        assert!(made.wall_angles[0] > 0.1 && made.velocity.iter().any(|v| v[0] != 0.0));
        let mut trial = c.material.clone();
        crate::config::calibration::Parameter::SlidingFrictionPp.set(&mut trial, 0.7);
        let run = |state: Option<&RollingState>| {
            simulate_from(p, &c.material, &trial, &bed, state, sim, None)
        };
        let one = on_threads(1, || run(Some(&again)));
        let two = on_threads(2, || run(Some(&again)));
        let uncached = run(None);
        assert!(one.error.is_none() && one.samples == 3, "{one:?}");
        assert!(
            p.particles >= 256,
            "{} particles: too few to share out",
            p.particles
        );
        assert_eq!(bits(&one), bits(&two));
        assert_eq!(bits(&one), bits(&uncached));
        assert_eq!(bits(&one), bits(&run(Some(&made))));
        // Not the cold start: another start state.
        let cold = SimulationSpec {
            warm_start: false,
            ..sim.clone()
        };
        assert_ne!(
            bits(&one),
            bits(&simulate(p, &c.material, &trial, &bed, &cold, None))
        );
    }

    #[test]
    fn sequential_measurement_stops_early_on_a_calm_bed_and_never_after_measure_s() {
        let off = small("", 0.04, 0.4, 0.03);
        let (p, sim) = (&off.points[0], &off.simulation);
        let dir = tempfile::tempdir().unwrap();
        let bed = bed(p, &off.material, sim, Some(dir.path())).unwrap();
        let with = |target: f64| SimulationSpec {
            target_stderr_deg: Some(target),
            ..sim.clone()
        };
        let full = simulate(p, &off.material, &off.material, &bed, sim, None);
        assert!(full.error.is_none() && full.samples == 11, "{full:?}");
        let se = full.stderr_deg.unwrap();
        assert!(se > 0.0, "{full:?}");
        // A target the bed reaches: it stops at the fewest samples, the same first frames.
        let early = simulate(
            p,
            &off.material,
            &off.material,
            &bed,
            &with(100.0 * se),
            None,
        );
        assert_eq!(
            early.samples,
            super::super::sequential::MIN_SAMPLES,
            "{early:?}"
        );
        assert!(early.stderr_deg.unwrap() < 100.0 * se);
        // One it never reaches: every frame up to measure_s, the run of no target.
        let never = simulate(p, &off.material, &off.material, &bed, &with(1e-9), None);
        assert_eq!(bits(&never), bits(&full));
    }

    #[test]
    fn a_discharge_point_warms_half_a_revolution_and_no_shorter_warm_up_starts_warm() {
        let c = small("warm_start = true\nwarm_start_s = 0.1", 0.1, 0.2, 0.03);
        let mut sim = c.simulation.clone();
        let mut p = c.points[0].clone();
        assert_eq!(p.warmup_s, 0.3);
        assert_eq!(warm_lead(&p, &sim), Some(0.1));
        // Discharge at 10 rpm: half a revolution is 3 s, longer than the warm-up.
        p.kind = Measurement::Discharge;
        assert_eq!(warm_lead(&p, &sim), None);
        p.warmup_s = 5.0;
        assert_eq!(warm_lead(&p, &sim), Some(3.0));
        // Off, or a warm lead as long as the warm-up: the bed at rest.
        let mut q = c.points[0].clone();
        sim.warm_start_s = 0.3;
        assert_eq!(warm_lead(&q, &sim), None);
        q.warmup_s = 0.31;
        assert_eq!(warm_lead(&q, &sim), Some(0.3));
        sim.warm_start = false;
        assert_eq!(warm_lead(&q, &sim), None);
    }

    #[test]
    fn the_simulated_time_of_a_run_follows_its_warm_up_and_frames() {
        let c = small("warm_start = true\nwarm_start_s = 0.1", 0.03, 0.2, 0.03);
        let mut p = c.points[0].clone();
        let sim = &c.simulation;
        // Every frame of 0.2 s at 0.03 s (7, from the start of the measurement): all of it,
        // after the warm start's 0.1 s.
        assert!((simulated_s(&p, sim, 7, 0) - 0.3).abs() < 1e-12);
        assert!((simulated_s(&p, sim, 5, 2) - 0.3).abs() < 1e-12);
        // Stopped after 3 frames: within one interval above the last frame's time.
        let early = simulated_s(&p, sim, 3, 0);
        assert!(
            (0.1 + 2.0 * 0.03..=0.1 + 3.0 * 0.03 + 1e-12).contains(&early),
            "{early}"
        );
        let cold = SimulationSpec {
            warm_start: false,
            ..sim.clone()
        };
        assert!((simulated_s(&p, &cold, 7, 0) - 0.5).abs() < 1e-12);
        p.kind = Measurement::Discharge;
        assert!((simulated_s(&p, &cold, 1, 0) - 0.5).abs() < 1e-12);
        let dt = time_step(&p, &c.material, &cold);
        let steps = particle_steps(&p, &c.material, &cold, 0.5);
        assert_eq!(steps, p.particles as f64 * (0.5 / dt).round());
    }

    #[test]
    fn a_point_result_stored_before_stderrs_still_loads() {
        let old = r#"{"angle_deg": 30.5, "std_deg": 1.0, "samples": 16, "failed_frames": 0,
            "wall_s": 2.0, "error": null}"#;
        let r: PointResult = serde_json::from_str(old).unwrap();
        assert_eq!(
            (r.angle_deg, r.stderr_deg, r.samples),
            (Some(30.5), None, 16)
        );
    }

    /// Records every lifter's (tip angle, pocket count) each `interval` from the first call.
    struct Pockets {
        interval: f64,
        samples: Vec<Vec<(f64, usize)>>,
    }

    impl Observer for Pockets {
        fn interval(&self) -> f64 {
            self.interval
        }
        fn observe(&mut self, world: &World, geometry: &DrumGeometry) -> std::io::Result<()> {
            let h = lifter_holdup(&world.particles.position, geometry, drum_angle(world));
            self.samples
                .push(h.iter().map(|l| (l.tip_deg, l.particles)).collect());
            Ok(())
        }
    }

    #[test]
    fn a_holdup_looked_at_every_tenth_of_a_degree_resolves_the_passes_the_frames_quantise() {
        let text = "material = \"dry\"\n[[experiment]]\nkind = \"discharge\"\n\
            drum = { configuration = \"4L+0I\", diameter_m = 0.2, length_m = 0.04, lifters = [\
            {angle_deg = 270.0, radial_leg_m = 0.03, tip_leg_m = 0.025}, \
            {angle_deg = 0.0, radial_leg_m = 0.03, tip_leg_m = 0.025}, \
            {angle_deg = 90.0, radial_leg_m = 0.03, tip_leg_m = 0.025}, \
            {angle_deg = 180.0, radial_leg_m = 0.03, tip_leg_m = 0.025}] }\n\
            fill = 0.2\nrpm = 20.0\nmeasured = { mean_deg = 120.0 }\nwarmup_s = 0.5\n\
            measure_s = 2.5\nframe_interval_s = 0.02\n[parameters]\n\
            sliding_friction_pw = { min = 0.2, max = 0.8 }\n[simulation]\n\
            discharge = \"holdup\"\n";
        let f: crate::config::calibration::CalibrationFile =
            crate::config::parse_toml(text, "<test>").unwrap();
        let c = f.resolve(Path::new("t.toml")).unwrap();
        let (p, m) = (&c.points[0], &c.material);
        // The default: every 0.1 degree of turn, 1/1200 s at 20 rpm (0.02 s frames: 2.4 deg).
        let fine = c.simulation.clone();
        assert_eq!(fine.holdup_step_deg, 0.1);
        let h = holdup_interval(p, &fine).unwrap();
        assert!((h - 1.0 / 1200.0).abs() < 1e-15, "{h}");
        let frames = SimulationSpec {
            holdup_step_deg: 0.0,
            ..fine.clone()
        };
        assert_eq!(holdup_interval(p, &frames), None);
        let bed = bed(p, m, &fine, None).unwrap();
        let r = simulate(p, m, m, &bed, &fine, None);
        // The same run, its pockets recorded at the same looks.
        let dt = time_step(p, m, &fine);
        let mut world = drum_world(&p.geometry, m, &bed, p.rpm, dt).unwrap();
        let mut rec = Pockets {
            interval: h,
            samples: Vec::new(),
        };
        let mut obs: [&mut dyn Observer; 1] = [&mut rec];
        run(
            &mut world,
            &p.geometry,
            p.warmup_s + p.measure_s,
            &mut obs,
            Some(vec![p.warmup_s]),
            None,
            |_, _| {},
        )
        .unwrap();
        let passes = |every: usize, first_only: bool| {
            let mut g = HoldupPasses::new(first_only);
            for s in rec.samples.iter().step_by(every) {
                g.push(s.clone());
            }
            g.angles
        };
        let fine_passes = passes(1, true);
        let n = fine_passes.len();
        assert!(n >= 2, "{fine_passes:?}");
        assert_eq!(r.samples, n, "the point's passes are those of its looks");
        let mean = fine_passes.iter().sum::<f64>() / n as f64;
        assert!((r.angle_deg.unwrap() - mean).abs() < 1e-9);
        // Every 24th look is a frame: each frame-sampled emptying lies within the frame that
        // brackets a fine one (half a frame, 1.2 deg, from its midpoint), and the fine ones
        // are not bound to the frames' midpoints.
        let coarse = passes(24, false);
        assert!(!coarse.is_empty());
        for a in &fine_passes {
            let near = coarse
                .iter()
                .map(|c| (c - a).abs())
                .fold(f64::INFINITY, f64::min);
            assert!(near <= 1.2 + 0.1, "{a} vs {coarse:?}");
        }
        let off = fine_passes
            .iter()
            .map(|a| {
                coarse
                    .iter()
                    .map(|c| (c - a).abs())
                    .fold(f64::INFINITY, f64::min)
            })
            .fold(0.0, f64::max);
        assert!(
            off > 0.1,
            "finer than the frames: {fine_passes:?} vs {coarse:?}"
        );
    }

    #[test]
    fn a_pass_counts_its_first_emptying_once_when_asked_and_every_one_otherwise() {
        // Lifter 1 empties at 120-121, is refilled by the cascade and empties again at 126,
        // leaves the range, and empties on its next pass at 130.
        let looks = [
            (119.0, 2),
            (121.0, 0),
            (123.0, 1),
            (125.0, 0),
            (182.0, 0),
            (10.0, 5),
            (129.0, 1),
            (131.0, 0),
        ];
        let run = |first_only| {
            let mut g = HoldupPasses::new(first_only);
            for &(t, n) in &looks {
                g.push(vec![(t, n)]);
            }
            g.angles
        };
        assert_eq!(run(true), vec![120.0, 130.0]);
        assert_eq!(run(false), vec![120.0, 124.0, 130.0]);
    }

    /// [`HoldupPasses`] counting every emptying, over samples `(time, lifters)`.
    fn discharge_from_holdups(holdups: &[(f64, Vec<(f64, usize)>)]) -> Vec<f64> {
        let mut p = HoldupPasses::new(false);
        for (_, h) in holdups {
            p.push(h.clone());
        }
        p.angles
    }

    #[test]
    fn holdup_discharge_takes_the_emptying_step_over_the_top() {
        let h = vec![
            (0.0, vec![(80.0, 3), (200.0, 0)]),
            (0.1, vec![(90.0, 1), (210.0, 0)]),
            (0.2, vec![(100.0, 0), (220.0, 0)]),
            (0.3, vec![(110.0, 0), (230.0, 0)]),
        ];
        assert_eq!(discharge_from_holdups(&h), vec![95.0]);
        // Emptying below the horizon (tip beyond 180 deg) is not a discharge.
        let h = vec![(0.0, vec![(175.0, 1)]), (0.1, vec![(185.0, 0)])];
        assert!(discharge_from_holdups(&h).is_empty());
    }
}
