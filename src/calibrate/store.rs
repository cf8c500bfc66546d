//! The evaluation store: one JSON file per simulated operating point, named by a hash of
//! everything the simulation depends on (drum, particles, speed, the full trial material,
//! simulation settings, the settled bed). Each entry is sealed with a checksum of its content
//! (an edited or corrupted one is computed again, never reused) and written through a [`Sink`]
//! atomically, so a kill (even `kill -9`) loses at most the points in flight, and a re-run or
//! `--resume` recomputes nothing already stored. The first write that fails stops the run
//! ([`Halt`]): nothing computed after it could be kept.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

use serde::{Deserialize, Serialize};

use super::objective::{Problem, Simulated, Simulator, Trial};
use super::point::{KeptFrame, PointResult};
use crate::config::calibration::{FittedParameter, OperatingPoint, SimulationSpec};
use crate::config::material::MaterialFile;
use crate::drum::fill::stable_hash;
use crate::output::safe::{self, Disk, Sink, Unseal, WriteError};
use crate::render::Camera;

/// Bumped when the simulation or measurement of a point changes meaning. Entries written
/// before checksums (same version, no `checksum`) count as tampered and are computed again
/// under the same key, replacing them.
const STORE_VERSION: u32 = 1;

/// One stored point evaluation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StoredPoint {
    /// The store key.
    pub key: String,
    /// Operating point label.
    pub point: String,
    /// Hash of the inputs of the key except the fitted parameters' values and the bed
    /// ([`Store::settings`]): which calibration settings the entry belongs to.
    #[serde(default)]
    pub settings: String,
    /// The fitted parameters of this evaluation.
    pub parameters: BTreeMap<String, f64>,
    /// Simulated angle, wall time, error.
    pub result: PointResult,
    /// The last measured frame of a repose point, kept beside the entry (absent in entries
    /// written before frames were kept, and for discharge points).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frame: Option<StoredFrame>,
}

/// Widest frame kept in the store, pixels: a larger one is scaled down (about 11 kB of PNG at
/// this size, against 21 kB at the demo's 400 px; the report shows it at 320 px).
pub const FRAME_PX: u32 = 256;

/// `f` scaled down to at most `max` pixels wide, its circle and line with it (pixel centres
/// at integer coordinates in both); `None` when it is not wider.
fn shrunk(f: &KeptFrame, max: u32) -> Option<KeptFrame> {
    let (w, h) = f.image.dimensions();
    if w <= max {
        return None;
    }
    let k = f64::from(max) / f64::from(w);
    let nh = ((f64::from(h) * k).round() as u32).max(1);
    let image = image::imageops::resize(&f.image, max, nh, image::imageops::Triangle);
    // Pixel centre x maps to (x + 0.5) k - 0.5 (vertically with the height's own factor).
    let ky = f64::from(nh) / f64::from(h);
    let map = |v: f64, k: f64| (v + 0.5) * k - 0.5;
    let c = f.circle;
    let l = f.line;
    // Two points of the line, mapped, give the line in the new pixels.
    let (x0, x1) = (0.0, f64::from(w));
    let (p0, p1) = (
        (map(x0, k), map(l.y_at(x0), ky)),
        (map(x1, k), map(l.y_at(x1), ky)),
    );
    let slope = (p1.1 - p0.1) / (p1.0 - p0.0);
    Some(KeptFrame {
        image,
        circle: crate::vision::DrumCircle {
            cx: map(c.cx, k),
            cy: map(c.cy, ky),
            radius: c.radius * k,
        },
        line: crate::vision::fit::ImageLine {
            slope,
            intercept: p0.1 - slope * p0.0,
        },
        angle_deg: f.angle_deg,
        time_s: f.time_s,
    })
}

/// Where an entry's kept frame lies and what was fitted to it ([`KeptFrame`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StoredFrame {
    /// The grey PNG, in the store's folder (`KEY.png`).
    pub file: String,
    /// FNV-1a 64 (hex) of the PNG's bytes: a file replaced or corrupted is not shown.
    pub png_hash: String,
    /// The drum circle in the frame (as stored, scaled down with it), pixels.
    pub circle: crate::vision::DrumCircle,
    /// The fitted line `y = intercept + slope x`, image pixels.
    pub slope: f64,
    /// See `slope`.
    pub intercept: f64,
    /// The frame's repose angle, degrees.
    pub angle_deg: f64,
    /// Simulated time of the frame, s.
    pub time_s: f64,
}

#[derive(Serialize)]
struct KeyInputs<'a> {
    version: u32,
    kind: &'a crate::config::calibration::Measurement,
    geometry: &'a crate::drum::geometry::DrumGeometry,
    particles: usize,
    rpm: u64,
    warmup: u64,
    measure: u64,
    frame_interval: u64,
    material: &'a MaterialFile,
    frame_size: u32,
    seed: u64,
    dt: Option<u64>,
    max_impact_speed: Option<u64>,
    discharge: &'a crate::config::calibration::DischargeMeasure,
    bed: &'a str,
    /// The fit window of the frames (absent for the whole chord: older keys stay valid).
    #[serde(skip_serializing_if = "Option::is_none")]
    window: Option<u64>,
    /// The camera of the frames (absent for the front view: older keys stay valid).
    #[serde(skip_serializing_if = "Camera::is_front")]
    view: Camera,
    /// `warm_start_s` when the point starts warm (absent when off: older keys stay valid).
    #[serde(skip_serializing_if = "Option::is_none")]
    warm_start: Option<u64>,
    /// `target_stderr_deg` of sequential measurement (absent when off).
    #[serde(skip_serializing_if = "Option::is_none")]
    target_stderr: Option<u64>,
    /// The holdup's look at the pockets when more often than the frames (absent at the
    /// frames: older keys stay valid).
    #[serde(skip_serializing_if = "Option::is_none")]
    holdup_every: Option<u64>,
}

impl<'a> KeyInputs<'a> {
    fn of(
        point: &'a OperatingPoint,
        material: &'a MaterialFile,
        sim: &'a SimulationSpec,
        bed: &'a str,
    ) -> Self {
        KeyInputs {
            version: STORE_VERSION,
            kind: &point.kind,
            geometry: &point.geometry,
            particles: point.particles,
            rpm: point.rpm.to_bits(),
            warmup: point.warmup_s.to_bits(),
            measure: point.measure_s.to_bits(),
            frame_interval: point.frame_interval_s.to_bits(),
            material,
            frame_size: sim.frame_size,
            seed: sim.seed,
            dt: sim.dt.map(f64::to_bits),
            max_impact_speed: sim.max_impact_speed.map(f64::to_bits),
            discharge: &sim.discharge,
            bed,
            window: point.window.map(f64::to_bits),
            view: point.view,
            warm_start: sim.warm_start.then_some(sim.warm_start_s.to_bits()),
            target_stderr: sim.target_stderr_deg.map(f64::to_bits),
            holdup_every: super::point::holdup_interval(point, sim).map(f64::to_bits),
        }
    }

    fn hash(&self) -> String {
        let json = serde_json::to_vec(self).expect("serialisable");
        format!("{:016x}", stable_hash(&json))
    }
}

/// The first failed write of a run, shared by the store and the log: once it is set no
/// evaluation starts, and the run stops with it.
#[derive(Clone, Debug, Default)]
pub struct Halt(Arc<Mutex<Option<WriteError>>>);

impl Halt {
    /// Records `e` unless an earlier failure is recorded.
    pub fn fail(&self, e: WriteError) {
        let mut slot = self.0.lock().unwrap_or_else(|p| p.into_inner());
        if slot.is_none() {
            *slot = Some(e);
        }
    }

    /// Whether a write failed.
    pub fn is_set(&self) -> bool {
        self.0.lock().unwrap_or_else(|p| p.into_inner()).is_some()
    }

    /// The failure, taken out.
    pub fn take(&self) -> Option<WriteError> {
        self.0.lock().unwrap_or_else(|p| p.into_inner()).take()
    }
}

/// Why the store could not be opened.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    /// Something that is not a folder stands where the store (or a folder above it) goes.
    #[error(
        "{} is a file, not a folder: move it away (the calibration stores its evaluations in \
         {})",
        file.display(),
        dir.display()
    )]
    NotAFolder {
        /// The file in the way.
        file: PathBuf,
        /// The store's folder.
        dir: PathBuf,
    },
    /// The folder could not be created.
    #[error("cannot create the store {}: {source}", dir.display())]
    Create {
        /// The store's folder.
        dir: PathBuf,
        /// The system's error.
        source: std::io::Error,
    },
}

/// The first of `path` and the folders above it that exists and is not a folder.
pub fn file_in_the_way(path: &Path) -> Option<PathBuf> {
    let mut ancestors: Vec<&Path> = path.ancestors().collect();
    ancestors.reverse();
    ancestors
        .into_iter()
        .filter(|a| !a.as_os_str().is_empty())
        .find(|a| a.exists() && !a.is_dir())
        .map(Path::to_path_buf)
}

/// What a store folder holds ([`Store::count_in`]).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StoreCount {
    /// Entries that can be reused (readable, under their own key, checksum matching).
    pub good: usize,
    /// `.json` files that are not entries (truncated, foreign).
    pub unreadable: usize,
    /// Entries whose content does not match their checksum (edited, corrupted, or written
    /// before checksums).
    pub tampered: usize,
    /// Good entries by their settings hash ([`StoredPoint::settings`]).
    pub by_settings: HashMap<String, usize>,
}

impl StoreCount {
    /// Good entries made with one of `settings` (a calibration's, [`Store::settings_of`]).
    pub fn matching(&self, settings: &[String]) -> usize {
        let distinct: std::collections::BTreeSet<&String> = settings.iter().collect();
        distinct
            .into_iter()
            .map(|s| self.by_settings.get(s).copied().unwrap_or(0))
            .sum()
    }
}

/// The folder of stored evaluations.
#[derive(Clone, Debug)]
pub struct Store {
    dir: PathBuf,
    sink: Arc<dyn Sink>,
    halt: Halt,
    /// Bytes of the last entry written (the estimate of what the rest of a run needs).
    entry_bytes: Arc<AtomicUsize>,
}

impl Store {
    /// Opens (creates) the store in `dir`, on the disk; removes the temporaries of runs that
    /// were killed while they wrote.
    pub fn open(dir: &Path) -> Result<Self, StoreError> {
        Self::open_on(dir, Arc::new(Disk))
    }

    /// Opens (creates) the store in `dir`, writing through `sink`.
    pub fn open_on(dir: &Path, sink: Arc<dyn Sink>) -> Result<Self, StoreError> {
        Self::open_with(dir, sink, true)
    }

    /// [`Store::open_on`]; with `sweep` false the temporaries are left alone: tasks on other
    /// hosts (whose pids mean nothing here) may be writing there.
    pub fn open_with(dir: &Path, sink: Arc<dyn Sink>, sweep: bool) -> Result<Self, StoreError> {
        let in_the_way = || {
            file_in_the_way(dir).map(|file| StoreError::NotAFolder {
                file,
                dir: dir.to_path_buf(),
            })
        };
        if let Some(e) = in_the_way() {
            return Err(e);
        }
        std::fs::create_dir_all(dir).map_err(|source| {
            in_the_way().unwrap_or(StoreError::Create {
                dir: dir.to_path_buf(),
                source,
            })
        })?;
        if sweep {
            safe::sweep_temporaries(dir);
        }
        Ok(Store {
            dir: dir.to_path_buf(),
            sink,
            halt: Halt::default(),
            entry_bytes: Arc::new(AtomicUsize::new(0)),
        })
    }

    /// The store in `dir` (created if missing) without sweeping temporaries: for a task of a
    /// job array, beside other tasks (on other hosts, whose pids mean nothing here) writing.
    pub fn attach(dir: &Path) -> Result<Self, StoreError> {
        std::fs::create_dir_all(dir).map_err(|source| StoreError::Create {
            dir: dir.to_path_buf(),
            source,
        })?;
        Ok(Store {
            dir: dir.to_path_buf(),
            sink: Arc::new(Disk),
            halt: Halt::default(),
            entry_bytes: Arc::new(AtomicUsize::new(0)),
        })
    }

    /// The store's folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The run's first failed write (shared with the log, [`super::observe::JsonLines`]).
    pub fn halt(&self) -> &Halt {
        &self.halt
    }

    /// Bytes of the last entry written or tried (0 before the first).
    pub fn entry_bytes(&self) -> usize {
        self.entry_bytes.load(Ordering::Relaxed)
    }

    /// The key of `point` simulated with `trial` from the bed `bed_key`.
    pub fn key(
        point: &OperatingPoint,
        trial: &MaterialFile,
        sim: &SimulationSpec,
        bed_key: &str,
    ) -> String {
        KeyInputs::of(point, trial, sim, bed_key).hash()
    }

    /// The settings of `point` with `material` when `fitted` are fitted: its key's inputs
    /// without the fitted values (set to 0) and the bed, with the fitted parameters' names.
    /// Entries of one calibration share it whatever the search asks for; a changed drum,
    /// point, fixed material value or `[simulation]` value changes it.
    pub fn settings(
        point: &OperatingPoint,
        material: &MaterialFile,
        fitted: &[FittedParameter],
        sim: &SimulationSpec,
    ) -> String {
        #[derive(Serialize)]
        struct SettingsInputs<'a> {
            inputs: KeyInputs<'a>,
            fitted: Vec<&'static str>,
        }
        let mut m = material.clone();
        for p in fitted {
            p.parameter.set(&mut m, 0.0);
        }
        let s = SettingsInputs {
            inputs: KeyInputs::of(point, &m, sim, ""),
            fitted: fitted.iter().map(FittedParameter::name).collect(),
        };
        let json = serde_json::to_vec(&s).expect("serialisable");
        format!("{:016x}", stable_hash(&json))
    }

    /// The settings of every operating point of `cal` ([`Store::settings`]).
    pub fn settings_of(cal: &crate::calibrate::Calibration) -> Vec<String> {
        cal.points
            .iter()
            .map(|p| Self::settings(p, &cal.material, &cal.parameters, &cal.simulation))
            .collect()
    }

    /// The file of the entry under `key`.
    pub fn path(&self, key: &str) -> PathBuf {
        self.dir.join(format!("{key}.json"))
    }

    /// The stored evaluation under `key`, if any: unreadable, foreign, edited or corrupted
    /// files count as absent (their points are computed again).
    pub fn get(&self, key: &str) -> Option<StoredPoint> {
        let bytes = std::fs::read(self.path(key)).ok()?;
        let s: StoredPoint = safe::unseal(&bytes).ok()?;
        (s.key == key).then_some(s)
    }

    /// Stores an evaluation with the frame kept of its point: the frame first (a grey PNG
    /// `KEY.png` at most [`FRAME_PX`] wide, atomically), then the entry naming it. A frame
    /// that cannot be written is left out of the entry, which is still written; the frame's
    /// error is returned.
    pub fn put_with_frame(
        &self,
        s: &StoredPoint,
        frame: Option<&KeptFrame>,
    ) -> Result<(), WriteError> {
        let Some(f) = frame else {
            return self.put(s);
        };
        let small = shrunk(f, FRAME_PX);
        let f = small.as_ref().unwrap_or(f);
        let path = self.dir.join(format!("{}.png", s.key));
        let mut png = std::io::Cursor::new(Vec::new());
        let written = f
            .image
            .write_to(&mut png, image::ImageFormat::Png)
            .map_err(|e| WriteError {
                path: path.clone(),
                bytes: 0,
                source: std::io::Error::other(e),
            })
            .and_then(|()| self.sink.write(&path, png.get_ref()));
        let png = png.into_inner();
        let mut entry = s.clone();
        if written.is_ok() {
            entry.frame = Some(StoredFrame {
                file: format!("{}.png", s.key),
                png_hash: format!("{:016x}", stable_hash(&png)),
                circle: f.circle,
                slope: f.line.slope,
                intercept: f.line.intercept,
                angle_deg: f.angle_deg,
                time_s: f.time_s,
            });
        }
        let put = self.put(&entry);
        // What one point costs on disk: its entry and its frame.
        self.entry_bytes.fetch_add(png.len(), Ordering::Relaxed);
        written.and(put)
    }

    /// The frame kept with the entry `key`, if the entry names one and its PNG is there,
    /// unchanged and readable.
    pub fn frame(&self, key: &str) -> Option<KeptFrame> {
        let f = self.get(key)?.frame?;
        // Only a file of this folder (the name is the entry's own, never a path).
        if f.file.contains(['/', '\\']) {
            return None;
        }
        let bytes = std::fs::read(self.dir.join(&f.file)).ok()?;
        if format!("{:016x}", stable_hash(&bytes)) != f.png_hash {
            return None;
        }
        let image = image::load_from_memory_with_format(&bytes, image::ImageFormat::Png)
            .ok()?
            .into_luma8();
        Some(KeptFrame {
            image,
            circle: f.circle,
            line: crate::vision::fit::ImageLine {
                slope: f.slope,
                intercept: f.intercept,
            },
            angle_deg: f.angle_deg,
            time_s: f.time_s,
        })
    }

    /// Stores an evaluation atomically, sealed with its checksum.
    pub fn put(&self, s: &StoredPoint) -> Result<(), WriteError> {
        let path = self.path(&s.key);
        let bytes = safe::seal(s).map_err(|e| WriteError {
            path: path.clone(),
            bytes: 0,
            source: std::io::Error::other(e),
        })?;
        self.entry_bytes.store(bytes.len(), Ordering::Relaxed);
        self.sink.write(&path, &bytes)
    }

    /// Number of stored evaluations that can be reused.
    pub fn len(&self) -> usize {
        Self::count_in(&self.dir).good
    }

    /// Whether the store is empty.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// What `dir` (which may not exist) holds: the entries that can be reused (by settings),
    /// the `.json` files that are not entries (truncated, foreign), and the entries that do
    /// not match their checksum; the last two are computed again.
    pub fn count_in(dir: &Path) -> StoreCount {
        let mut count = StoreCount::default();
        for (key, read) in Self::read_all(dir) {
            match read {
                Ok(s) if s.key == key => {
                    count.good += 1;
                    *count.by_settings.entry(s.settings).or_default() += 1;
                }
                Ok(_) | Err(Unseal::Unreadable(_)) => count.unreadable += 1,
                Err(Unseal::Tampered) => count.tampered += 1,
            }
        }
        count
    }

    /// Every entry of the store that can be reused (readable, under its own key, checksum
    /// matching), in key order.
    pub fn entries(&self) -> Vec<StoredPoint> {
        let mut v: Vec<StoredPoint> = Self::read_all(&self.dir)
            .into_iter()
            .filter_map(|(key, read)| read.ok().filter(|s| s.key == key))
            .collect();
        v.sort_by(|a, b| a.key.cmp(&b.key));
        v
    }

    /// Every `.json` file of `dir` (which may not exist), by its key, read and unsealed.
    fn read_all(dir: &Path) -> Vec<(String, Result<StoredPoint, Unseal>)> {
        let Ok(entries) = std::fs::read_dir(dir) else {
            return Vec::new();
        };
        entries
            .filter_map(Result::ok)
            .map(|e| e.path())
            .filter(|path| path.extension().is_some_and(|x| x == "json"))
            .map(|path| {
                let key = path
                    .file_stem()
                    .and_then(|k| k.to_str())
                    .unwrap_or_default()
                    .to_string();
                let read = std::fs::read(&path)
                    .map_err(|e| Unseal::Unreadable(e.to_string()))
                    .and_then(|b| safe::unseal::<StoredPoint>(&b));
                (key, read)
            })
            .collect()
    }
}

/// One point evaluation to be made elsewhere and written into the store ([`Remote`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RemotePoint {
    /// Its store key (the task checks it computes the same).
    pub key: String,
    /// The operating point's index in the calibration.
    pub point: usize,
    /// The unit-cube point of the trial.
    pub unit: Vec<f64>,
    /// The fill seed of its bed.
    pub bed_seed: u64,
}

/// An executor that makes point evaluations outside this process (a Slurm cluster) and
/// writes them into the store.
pub trait Remote: Send + Sync {
    /// Makes `todo` and returns once each is in the store, has failed for good, or a result
    /// could not be written.
    fn fill(&self, todo: Vec<RemotePoint>) -> Filled;
}

/// What a [`Remote`] executor made of a batch of points.
#[derive(Debug, Default)]
pub struct Filled {
    /// The points it could not make, by key, with why: scored as failed runs.
    pub failures: HashMap<String, String>,
    /// A result that could not be written into the store: the run stops, as at a failed
    /// write of its own.
    pub write_failed: Option<WriteError>,
}

/// Stores `sim`, the evaluation of point `p` (under `key`, with the calibration's `settings`
/// of the point) at `parameters`, with its kept frame; the frame is taken out of `sim`.
pub fn store_simulated(
    store: &Store,
    key: String,
    p: &OperatingPoint,
    settings: String,
    parameters: &BTreeMap<String, f64>,
    sim: &mut Simulated,
) -> Result<(), WriteError> {
    let frame = sim.result.frame.take();
    let stored = StoredPoint {
        key,
        point: p.name.clone(),
        settings,
        parameters: parameters.clone(),
        result: sim.result.clone(),
        frame: None,
    };
    store.put_with_frame(&stored, frame.as_ref())
}

/// The store as a caching layer over the problem: a point found under its key is taken from
/// the store, any other is simulated by the problem and stored. Once a store write has failed
/// ([`Store::halt`]) no point is simulated any more: the run stops at the end of the
/// evaluation in flight.
pub struct Cached<'p, 'a> {
    problem: &'p Problem<'a>,
    store: Store,
    /// The settings of each operating point ([`Store::settings`]).
    settings: Vec<String>,
    /// An earlier calibration's store, read when `store` misses (`[solver] prior`).
    prior: Option<Store>,
    /// Makes the missing points elsewhere ([`Simulator::prepare`]); `None`: here.
    remote: Option<Arc<dyn Remote>>,
    /// Points the remote executor failed to make, by key, with why: scored as failed.
    failed: Mutex<HashMap<String, String>>,
    /// Points the remote executor made for this run, not yet read: computed, not reused.
    made: Mutex<std::collections::HashSet<String>>,
}

impl<'p, 'a> Cached<'p, 'a> {
    /// `problem` with the evaluations of `store`.
    pub fn new(problem: &'p Problem<'a>, store: Store) -> Self {
        Cached {
            settings: Store::settings_of(problem.cal),
            problem,
            store,
            prior: None,
            remote: None,
            failed: Mutex::new(HashMap::new()),
            made: Mutex::new(std::collections::HashSet::new()),
        }
    }

    /// Has the points missing from the store made by `remote` before they are measured.
    pub fn with_remote(mut self, remote: Option<Arc<dyn Remote>>) -> Self {
        self.remote = remote;
        self
    }

    /// Whether point `key` is stored here or in the prior.
    fn stored(&self, key: &str) -> bool {
        self.store.get(key).is_some() || self.prior.as_ref().is_some_and(|s| s.get(key).is_some())
    }

    /// Also takes the points found in `prior` (copied into the run's own store).
    pub fn with_prior(mut self, prior: Store) -> Self {
        self.prior = Some(prior);
        self
    }

    /// Whether every point of `trial` on bed set `set` is stored, here or in the prior.
    pub fn has_all(&self, trial: &Trial, set: usize) -> bool {
        (0..self.problem.cal.points.len()).all(|i| self.stored(&self.key(i, trial, set)))
    }

    /// The store key of point `i` at `trial` on bed set `set`.
    pub fn key(&self, i: usize, trial: &Trial, set: usize) -> String {
        let cal = self.problem.cal;
        let (_, bed_key) = self.problem.bed(set, i);
        Store::key(&cal.points[i], &trial.material, &cal.simulation, bed_key)
    }

    /// The frames kept of every point at unit-cube point `u` on the search's beds (`None`
    /// where the store has none: a discharge point, an entry from before frames were kept).
    pub fn frames_at(&self, u: &[f64]) -> Vec<Option<KeptFrame>> {
        let trial = self.problem.trial(u);
        (0..self.problem.cal.points.len())
            .map(|i| self.store.frame(&self.key(i, &trial, 0)))
            .collect()
    }
}

impl Simulator for Cached<'_, '_> {
    fn problem(&self) -> &Problem<'_> {
        self.problem
    }

    /// With a remote executor: every point of `requests` missing from the store (and the
    /// prior), once each, handed to it in one go; those it could not make are remembered as
    /// failed.
    fn prepare(&self, requests: &[(Vec<f64>, usize)]) {
        let Some(remote) = &self.remote else {
            return;
        };
        if self.store.halt.is_set() {
            return;
        }
        let mut todo: Vec<RemotePoint> = Vec::new();
        for (u, set) in requests {
            let trial = self.problem.trial(u);
            let seed = self
                .problem
                .bed_seed(*set)
                .unwrap_or(self.problem.cal.simulation.seed);
            for i in 0..self.problem.cal.points.len() {
                let key = self.key(i, &trial, *set);
                let known = todo.iter().any(|t| t.key == key)
                    || self.failed.lock().expect("failed lock").contains_key(&key);
                if known || self.stored(&key) {
                    continue;
                }
                todo.push(RemotePoint {
                    key,
                    point: i,
                    unit: trial.unit.clone(),
                    bed_seed: seed,
                });
            }
        }
        if todo.is_empty() {
            return;
        }
        let Filled {
            failures: failed,
            write_failed,
        } = remote.fill(todo.clone());
        if let Some(e) = write_failed {
            self.store.halt.fail(e);
        }
        let mut made = self.made.lock().expect("made lock");
        made.extend(
            todo.into_iter()
                .map(|t| t.key)
                .filter(|k| !failed.contains_key(k)),
        );
        self.failed.lock().expect("failed lock").extend(failed);
    }

    fn point(&self, i: usize, trial: &Trial, set: usize) -> Simulated {
        let cal = self.problem.cal;
        let p = &cal.points[i];
        let key = self.key(i, trial, set);
        if let Some(s) = self.store.get(&key) {
            // Made by the remote executor for this run: computed now, as it would be here.
            let made = self.made.lock().expect("made lock").remove(&key);
            return Simulated {
                result: s.result,
                reused: !made,
                note: None,
            };
        }
        if let Some(s) = self.prior.as_ref().and_then(|p| p.get(&key)) {
            // Kept in this run's store too, so its results folder stands on its own.
            if let Err(e) = self.store.put(&s) {
                self.store.halt.fail(e);
            }
            return Simulated {
                result: s.result,
                reused: true,
                note: None,
            };
        }
        if self.store.halt.is_set() {
            // The evaluation is dropped (`Record::evaluate`): simulating would be lost work.
            return Simulated {
                result: PointResult::failed(
                    "not simulated: the run stopped at a failed write".into(),
                    0.0,
                ),
                reused: false,
                note: None,
            };
        }
        if let Some(why) = self.failed.lock().expect("failed lock").get(&key) {
            // Not stored: a later run asks the executor again.
            return Simulated {
                result: PointResult::failed(why.clone(), 0.0),
                reused: false,
                note: None,
            };
        }
        let mut sim = self.problem.point(i, trial, set);
        let settings = self.settings[i].clone();
        if let Err(e) = store_simulated(&self.store, key, p, settings, &trial.parameters, &mut sim)
        {
            self.store.halt.fail(e);
        }
        sim
    }
}

impl argmin::core::CostFunction for Cached<'_, '_> {
    type Param = Vec<f64>;
    type Output = f64;

    /// The problem's cost, each point from the store when it is there.
    fn cost(&self, u: &Self::Param) -> Result<f64, argmin::core::Error> {
        Ok(super::objective::cost_of(self, u))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn calibration(measured: f64) -> crate::calibrate::Calibration {
        let text = format!(
            "material = \"dry\"\n[[experiment]]\ndrum = {{ configuration = \"0L+0I\", diameter_m = \
             0.2, length_m = 0.05 }}\nfill = 0.15\nrpm = 10.0\nmeasured = {{ mean_deg = {measured} \
             }}\n[parameters]\nsliding_friction_pp = {{ min = 0.1, max = 0.8 }}\n"
        );
        let f: crate::config::calibration::CalibrationFile =
            crate::config::parse_toml(&text, "<test>").unwrap();
        f.resolve(Path::new("t.toml")).unwrap()
    }

    #[test]
    fn key_depends_on_what_the_simulation_depends_on_only() {
        let a = calibration(30.0);
        let b = calibration(35.0);
        let key = |c: &crate::calibrate::Calibration, mu: f64| {
            let mut m = c.material.clone();
            crate::config::calibration::Parameter::SlidingFrictionPp.set(&mut m, mu);
            Store::key(&c.points[0], &m, &c.simulation, "bed")
        };
        assert_eq!(key(&a, 0.4), key(&a, 0.4));
        assert_ne!(key(&a, 0.4), key(&a, 0.400001), "the parameters");
        assert_eq!(key(&a, 0.4), key(&b, 0.4), "not the measured angle");
        let mut c = calibration(30.0);
        c.simulation.threads = Some(7);
        assert_eq!(key(&a, 0.4), key(&c, 0.4), "not the thread count");
        c.simulation.frame_size += 1;
        assert_ne!(key(&a, 0.4), key(&c, 0.4), "the rendering");
        let mut w = calibration(30.0);
        w.points[0].window = Some(0.2);
        assert_ne!(key(&a, 0.4), key(&w, 0.4), "the fit window");
        let mut v = calibration(30.0);
        v.points[0].view = Camera::Backlit;
        assert_ne!(key(&a, 0.4), key(&v, 0.4), "the view");
        // A front-view point's key is made of what it was before views (no `view` input), so
        // stored front-view evaluations stay valid.
        let inputs = |c: &crate::calibrate::Calibration| {
            serde_json::to_string(&KeyInputs::of(
                &c.points[0],
                &c.material,
                &c.simulation,
                "b",
            ))
            .unwrap()
        };
        assert!(!inputs(&a).contains("\"view\""), "{}", inputs(&a));
        assert!(
            inputs(&v).contains("\"view\":\"backlit\""),
            "{}",
            inputs(&v)
        );
        let settings = |c: &crate::calibrate::Calibration| {
            Store::settings(&c.points[0], &c.material, &c.parameters, &c.simulation)
        };
        assert_ne!(settings(&a), settings(&v), "the view's settings");
        // Warm start and sequential measurement are inputs only when on: today's keys stay.
        let mut ws = calibration(30.0);
        ws.simulation.warm_start_s = 0.5;
        assert_eq!(
            key(&a, 0.4),
            key(&ws, 0.4),
            "warm_start_s while warm start is off"
        );
        ws.simulation.warm_start = true;
        assert_ne!(key(&a, 0.4), key(&ws, 0.4), "warm start");
        let mut ws2 = ws.clone();
        ws2.simulation.warm_start_s = 0.3;
        assert_ne!(key(&ws, 0.4), key(&ws2, 0.4), "warm_start_s");
        let mut se = calibration(30.0);
        se.simulation.target_stderr_deg = Some(0.2);
        assert_ne!(key(&a, 0.4), key(&se, 0.4), "the target standard error");
        assert_ne!(settings(&a), settings(&se), "the target's settings");
        for off in ["warm_start", "target_stderr"] {
            assert!(!inputs(&a).contains(off), "{}", inputs(&a));
        }
        let m = a.material.clone();
        assert_ne!(
            Store::key(&a.points[0], &m, &a.simulation, "bed"),
            Store::key(&a.points[0], &m, &a.simulation, "other bed"),
            "the settled bed"
        );
        // The holdup's step is an input only of a discharge point measured by its holdup more
        // often than at its frames: a holdup at the frames keeps the key it had before steps.
        let mut d = calibration(30.0);
        d.points[0].kind = crate::config::calibration::Measurement::Discharge;
        d.simulation.discharge = crate::config::calibration::DischargeMeasure::Holdup;
        d.simulation.holdup_step_deg = 0.0;
        assert!(!inputs(&d).contains("holdup_every"), "{}", inputs(&d));
        let at_frames = key(&d, 0.4);
        d.simulation.holdup_step_deg = 0.1;
        assert!(inputs(&d).contains("holdup_every"), "{}", inputs(&d));
        assert_ne!(key(&d, 0.4), at_frames, "the holdup's step");
        d.simulation.holdup_step_deg = 90.0; // coarser than the frames: at the frames
        assert_eq!(key(&d, 0.4), at_frames);
        let mut r = calibration(30.0);
        r.simulation.holdup_step_deg = 0.0;
        assert_eq!(key(&a, 0.4), key(&r, 0.4), "a repose point: no holdup");
    }

    #[test]
    fn round_trip_and_foreign_files_ignored() {
        let dir = tempfile::tempdir().unwrap();
        let store = Store::open(dir.path()).unwrap();
        assert!(store.is_empty());
        let s = StoredPoint {
            key: "00ff".into(),
            point: "p".into(),
            settings: "s".into(),
            parameters: BTreeMap::from([("sliding_friction_pp".into(), 0.1 + 0.2)]),
            result: PointResult {
                angle_deg: Some(21.123456789012345),
                std_deg: None,
                stderr_deg: None,
                samples: 3,
                failed_frames: 0,
                wall_s: 1.0,
                error: None,
                frame: None,
            },
            frame: None,
        };
        store.put(&s).unwrap();
        assert_eq!(store.get("00ff"), Some(s.clone()), "bit-exact round trip");
        assert_eq!(store.len(), 1);
        // A file under another key's name is not taken for it.
        std::fs::copy(dir.path().join("00ff.json"), dir.path().join("abcd.json")).unwrap();
        assert_eq!(store.get("abcd"), None);
        std::fs::write(dir.path().join("beef.json"), "{ truncated").unwrap();
        assert_eq!(store.get("beef"), None);
        let c = Store::count_in(dir.path());
        assert_eq!((c.good, c.unreadable, c.tampered), (1, 2, 0));
        assert_eq!(
            c.matching(&["s".into(), "s".into()]),
            1,
            "once per settings"
        );
        assert_eq!(c.matching(&["other".into()]), 0);
    }

    fn entry(key: &str, angle: f64) -> StoredPoint {
        StoredPoint {
            key: key.into(),
            point: "p".into(),
            settings: "s".into(),
            parameters: BTreeMap::from([("sliding_friction_pp".into(), 0.4)]),
            result: PointResult {
                angle_deg: Some(angle),
                std_deg: Some(0.5),
                stderr_deg: None,
                samples: 10,
                failed_frames: 0,
                wall_s: 2.0,
                error: None,
                frame: None,
            },
            frame: None,
        }
    }

    fn frame() -> KeptFrame {
        KeptFrame {
            image: image::GrayImage::from_fn(40, 30, |x, y| image::Luma([(5 * x + y) as u8])),
            circle: crate::vision::DrumCircle {
                cx: 19.5,
                cy: 14.5,
                radius: 14.0,
            },
            line: crate::vision::fit::ImageLine {
                slope: 0.5,
                intercept: 3.0,
            },
            angle_deg: 26.5,
            time_s: 1.2,
        }
    }

    #[test]
    fn a_kept_frame_is_stored_beside_its_entry_and_shown_only_while_intact() {
        let dir = tempfile::tempdir().unwrap();
        let store = Store::open(dir.path()).unwrap();
        store
            .put_with_frame(&entry("aaaa", 30.0), Some(&frame()))
            .unwrap();
        assert_eq!(store.frame("aaaa"), Some(frame()));
        let s = store.get("aaaa").unwrap();
        assert_eq!(s.frame.as_ref().map(|f| f.file.as_str()), Some("aaaa.png"));
        assert_eq!(
            s.result,
            entry("aaaa", 30.0).result,
            "the entry is the same"
        );
        assert_eq!(
            store.entry_bytes(),
            std::fs::metadata(dir.path().join("aaaa.json"))
                .unwrap()
                .len() as usize
                + std::fs::metadata(dir.path().join("aaaa.png"))
                    .unwrap()
                    .len() as usize,
            "what a point costs on disk: entry and frame"
        );
        // Without a frame the entry's JSON has no `frame` key: what it was before frames.
        store.put(&entry("bbbb", 31.0)).unwrap();
        assert_eq!(store.frame("bbbb"), None);
        let text = std::fs::read_to_string(dir.path().join("bbbb.json")).unwrap();
        assert!(!text.contains("\"frame\""), "{text}");
        // A record of a store from before frames were kept (sealed, no `frame` anywhere)
        // loads, and has none.
        let old = serde_json::json!({
            "key": "cccc", "point": "p", "settings": "s",
            "parameters": { "sliding_friction_pp": 0.4 },
            "result": { "angle_deg": 30.5, "std_deg": 0.5, "samples": 10,
                        "failed_frames": 0, "wall_s": 2.0, "error": null }
        });
        std::fs::write(dir.path().join("cccc.json"), safe::seal(&old).unwrap()).unwrap();
        assert_eq!(store.get("cccc").unwrap().result.angle_deg, Some(30.5));
        assert_eq!(store.frame("cccc"), None);
        assert_eq!(
            Store::count_in(dir.path()).good,
            3,
            "frames are not entries"
        );
        // A frame replaced by another image, or gone, is not shown; the entry still is.
        let other = image::GrayImage::from_pixel(40, 30, image::Luma([7]));
        other.save(dir.path().join("aaaa.png")).unwrap();
        assert_eq!(store.frame("aaaa"), None);
        std::fs::remove_file(dir.path().join("aaaa.png")).unwrap();
        assert_eq!(store.frame("aaaa"), None);
        assert!(store.get("aaaa").is_some());
    }

    #[test]
    fn a_wide_frame_is_kept_small_with_its_circle_and_line_scaled() {
        let dir = tempfile::tempdir().unwrap();
        let store = Store::open(dir.path()).unwrap();
        // A 512 px frame whose line passes through pixel centres (0, 100) and (511, 355.5).
        let mut wide = frame();
        wide.image = image::GrayImage::from_pixel(512, 512, image::Luma([90]));
        wide.circle = crate::vision::DrumCircle {
            cx: 255.5,
            cy: 255.5,
            radius: 240.0,
        };
        wide.line = crate::vision::fit::ImageLine {
            slope: 0.5,
            intercept: 100.0,
        };
        store
            .put_with_frame(&entry("aaaa", 30.0), Some(&wide))
            .unwrap();
        let kept = store.frame("aaaa").unwrap();
        assert_eq!(kept.image.dimensions(), (FRAME_PX, FRAME_PX));
        // Half size: centres (i, j) -> ((i + 0.5) / 2 - 0.5, ...).
        assert_eq!(
            (kept.circle.cx, kept.circle.cy, kept.circle.radius),
            (127.5, 127.5, 120.0)
        );
        assert!((kept.line.slope - 0.5).abs() < 1e-12);
        assert!(
            (kept.line.y_at(-0.25) - 49.75).abs() < 1e-9,
            "{:?}",
            kept.line
        );
        assert_eq!((kept.angle_deg, kept.time_s), (wide.angle_deg, wide.time_s));
        // A frame no wider is kept as it is.
        store
            .put_with_frame(&entry("bbbb", 30.0), Some(&frame()))
            .unwrap();
        assert_eq!(store.frame("bbbb"), Some(frame()));
    }

    #[test]
    fn a_frame_that_cannot_be_written_leaves_its_entry_stored_without_it() {
        let dir = tempfile::tempdir().unwrap();
        let store = Store::open(dir.path()).unwrap();
        // The frame's temporary cannot be made: its write fails, the entry's does not.
        let tmp = safe::temporary_of(&dir.path().join("aaaa.png"));
        std::fs::create_dir(&tmp).unwrap();
        let e = store
            .put_with_frame(&entry("aaaa", 30.0), Some(&frame()))
            .unwrap_err();
        assert!(e.to_string().contains("aaaa.png"), "{e}");
        let s = store.get("aaaa").expect("the entry is kept");
        assert_eq!((s.result, s.frame), (entry("aaaa", 30.0).result, None));
        assert_eq!(store.frame("aaaa"), None);
    }

    #[test]
    fn an_edited_or_unsealed_entry_is_not_reused_and_is_counted() {
        let dir = tempfile::tempdir().unwrap();
        let store = Store::open(dir.path()).unwrap();
        store.put(&entry("aaaa", 30.37)).unwrap();
        store.put(&entry("bbbb", 31.0)).unwrap();
        assert!(store.get("aaaa").is_some());
        // The edit: a stored angle changed by hand.
        let p = dir.path().join("aaaa.json");
        let text = std::fs::read_to_string(&p).unwrap();
        assert!(text.contains("\"checksum\""), "{text}");
        std::fs::write(&p, text.replace("30.37", "30.34")).unwrap();
        assert_eq!(store.get("aaaa"), None, "an edited entry is computed again");
        // An entry written before checksums (plain JSON) is not taken either.
        std::fs::write(
            dir.path().join("cccc.json"),
            serde_json::to_vec_pretty(&entry("cccc", 29.0)).unwrap(),
        )
        .unwrap();
        assert_eq!(store.get("cccc"), None);
        let c = Store::count_in(dir.path());
        assert_eq!((c.good, c.unreadable, c.tampered), (1, 0, 2));
        // Computed again, it replaces the edited file under the same key.
        store.put(&entry("aaaa", 30.37)).unwrap();
        assert_eq!(store.get("aaaa"), Some(entry("aaaa", 30.37)));
    }

    #[test]
    fn a_failed_write_leaves_the_stored_entries_and_no_temporary() {
        let dir = tempfile::tempdir().unwrap();
        let one = safe::seal(&entry("aaaa", 30.0)).unwrap().len();
        let store =
            Store::open_on(dir.path(), Arc::new(safe::FillingDisk::new(one + one / 2))).unwrap();
        store.put(&entry("aaaa", 30.0)).unwrap();
        let e = store.put(&entry("bbbb", 31.0)).unwrap_err();
        assert!(e.is_disk_full(), "{e}");
        assert!(
            e.to_string().contains(&dir.path().display().to_string()),
            "{e}"
        );
        assert_eq!(store.entry_bytes(), e.bytes);
        assert_eq!(store.get("aaaa"), Some(entry("aaaa", 30.0)));
        let names: Vec<String> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        assert_eq!(names, ["aaaa.json"]);
    }

    #[test]
    fn opening_sweeps_dead_temporaries_and_names_a_file_in_the_way() {
        let dir = tempfile::tempdir().unwrap();
        let store_dir = dir.path().join("evaluations");
        std::fs::create_dir(&store_dir).unwrap();
        // A kill -9 while writing left this (pid beyond any pid_max: a dead process).
        let ours = safe::temporary_of(&store_dir.join("aaaa.json"));
        assert!(
            ours.file_name()
                .unwrap()
                .to_string_lossy()
                .starts_with(".aaaa.json.tmp")
        );
        let dead = store_dir.join(".aaaa.json.tmp4294967");
        std::fs::write(&dead, "").unwrap();
        Store::open(&store_dir).unwrap();
        assert!(!dead.exists());
        // `evaluations` a file: named, with what to do (not "File exists (os error 17)").
        let file = dir.path().join("other");
        std::fs::write(&file, "x").unwrap();
        let e = Store::open(&file).unwrap_err().to_string();
        assert!(
            e.contains(&file.display().to_string()) && e.contains("is a file, not a folder"),
            "{e}"
        );
        let e = Store::open(&file.join("evaluations"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("is a file, not a folder: move it away"), "{e}");
    }

    #[test]
    fn settings_ignore_the_fitted_values_but_not_the_simulation() {
        let a = calibration(30.0);
        let settings = |c: &crate::calibrate::Calibration, mu: f64| {
            let mut m = c.material.clone();
            crate::config::calibration::Parameter::SlidingFrictionPp.set(&mut m, mu);
            Store::settings(&c.points[0], &m, &c.parameters, &c.simulation)
        };
        assert_eq!(settings(&a, 0.2), settings(&a, 0.7));
        assert_eq!(settings(&a, 0.2), Store::settings_of(&a)[0]);
        let mut b = calibration(30.0);
        b.points[0].measure_s += 0.5;
        assert_ne!(settings(&a, 0.2), settings(&b, 0.2), "measure_s");
        let mut c = calibration(30.0);
        c.parameters.clear();
        assert_ne!(settings(&a, 0.2), settings(&c, 0.2), "what is fitted");
    }

    /// Fails every point it is given, counting them.
    struct Refusing(AtomicUsize);

    impl Remote for Refusing {
        fn fill(&self, todo: Vec<RemotePoint>) -> Filled {
            self.0.fetch_add(todo.len(), Ordering::Relaxed);
            Filled {
                failures: todo
                    .into_iter()
                    .map(|t| (t.key, "no result after 3 submissions to Slurm".into()))
                    .collect(),
                write_failed: None,
            }
        }
    }

    #[test]
    fn points_the_remote_executor_could_not_make_are_scored_as_failed_and_not_stored() {
        let cal = calibration(30.0);
        let bed = crate::drum::fill::SettledBed {
            key: "b".into(),
            radii: Vec::new(),
            positions: Vec::new(),
            settle_time: 0.0,
            note: None,
        };
        let problem = Problem::new(&cal, vec![(bed, "b".into())]);
        let dir = tempfile::tempdir().unwrap();
        let store = Store::open(dir.path()).unwrap();
        let remote = Arc::new(Refusing(AtomicUsize::new(0)));
        let cached = Cached::new(&problem, store.clone()).with_remote(Some(remote.clone()));
        let m = cached.measure(&[0.5], 0);
        assert_eq!(remote.0.load(Ordering::Relaxed), 1);
        let e = m.points[0].result.error.as_deref().unwrap();
        assert!(e.contains("no result after 3 submissions"), "{e}");
        assert_eq!(m.score_deg, cal.solver.penalty_deg, "the penalty");
        assert!(store.is_empty());
        // Asked once per run: the same point again is the same failure, not a new task.
        let again = cached.measure(&[0.5], 0);
        assert_eq!(remote.0.load(Ordering::Relaxed), 1);
        assert!(again.points[0].result.error.is_some());
    }

    #[test]
    fn a_store_opened_beside_remote_tasks_leaves_their_temporaries() {
        let dir = tempfile::tempdir().unwrap();
        // A write in progress by a task on another host: its pid is no process here.
        let tmp = dir.path().join(".abc.json.tmp4294967");
        std::fs::write(&tmp, b"{").unwrap();
        Store::open_with(dir.path(), Arc::new(Disk), false).unwrap();
        assert!(tmp.exists());
        Store::attach(dir.path()).unwrap();
        assert!(tmp.exists());
        // Without tasks elsewhere it is a dead run's, and swept.
        Store::open(dir.path()).unwrap();
        assert!(!tmp.exists());
    }
}
