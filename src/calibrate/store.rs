//! The evaluation store: one JSON file per simulated operating point, named by a hash of
//! everything the simulation depends on (drum, particles, speed, the full trial material,
//! simulation settings, the settled bed). Files are written to a temporary name and renamed,
//! so a kill (even `kill -9`) loses at most the points in flight, and a re-run or `--resume`
//! recomputes nothing already stored.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::objective::{Problem, Simulated, Simulator, Trial};
use super::point::PointResult;
use crate::config::calibration::{OperatingPoint, SimulationSpec};
use crate::config::material::MaterialFile;
use crate::drum::fill::stable_hash;

/// Bumped when the simulation or measurement of a point changes meaning.
const STORE_VERSION: u32 = 1;

/// One stored point evaluation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StoredPoint {
    /// The store key.
    pub key: String,
    /// Operating point label.
    pub point: String,
    /// The fitted parameters of this evaluation.
    pub parameters: BTreeMap<String, f64>,
    /// Simulated angle, wall time, error.
    pub result: PointResult,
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
}

/// The folder of stored evaluations.
#[derive(Clone, Debug)]
pub struct Store {
    dir: PathBuf,
}

impl Store {
    /// Opens (creates) the store in `dir`.
    pub fn open(dir: &Path) -> std::io::Result<Self> {
        std::fs::create_dir_all(dir)?;
        Ok(Store {
            dir: dir.to_path_buf(),
        })
    }

    /// The key of `point` simulated with `trial` from the bed `bed_key`.
    pub fn key(
        point: &OperatingPoint,
        trial: &MaterialFile,
        sim: &SimulationSpec,
        bed_key: &str,
    ) -> String {
        let k = KeyInputs {
            version: STORE_VERSION,
            kind: &point.kind,
            geometry: &point.geometry,
            particles: point.particles,
            rpm: point.rpm.to_bits(),
            warmup: point.warmup_s.to_bits(),
            measure: point.measure_s.to_bits(),
            frame_interval: point.frame_interval_s.to_bits(),
            material: trial,
            frame_size: sim.frame_size,
            seed: sim.seed,
            dt: sim.dt.map(f64::to_bits),
            max_impact_speed: sim.max_impact_speed.map(f64::to_bits),
            discharge: &sim.discharge,
            bed: bed_key,
            window: point.window.map(f64::to_bits),
        };
        let json = serde_json::to_vec(&k).expect("serialisable");
        format!("{:016x}", stable_hash(&json))
    }

    fn path(&self, key: &str) -> PathBuf {
        self.dir.join(format!("{key}.json"))
    }

    /// The stored evaluation under `key`, if any (unreadable or foreign files count as absent).
    pub fn get(&self, key: &str) -> Option<StoredPoint> {
        let text = std::fs::read_to_string(self.path(key)).ok()?;
        let s: StoredPoint = serde_json::from_str(&text).ok()?;
        (s.key == key).then_some(s)
    }

    /// Stores an evaluation atomically.
    pub fn put(&self, s: &StoredPoint) -> std::io::Result<()> {
        let path = self.path(&s.key);
        let tmp = path.with_extension(format!("json.tmp{}", std::process::id()));
        std::fs::write(
            &tmp,
            serde_json::to_vec_pretty(s).map_err(std::io::Error::other)?,
        )?;
        std::fs::rename(&tmp, &path)
    }

    /// Number of stored evaluations (readable ones under their own key).
    pub fn len(&self) -> usize {
        Self::count_in(&self.dir).0
    }

    /// Whether the store is empty.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The evaluations stored in `dir` (which may not exist): how many are readable, and how
    /// many `.json` files are not (truncated, foreign: they are computed again).
    pub fn count_in(dir: &Path) -> (usize, usize) {
        let Ok(entries) = std::fs::read_dir(dir) else {
            return (0, 0);
        };
        let (mut good, mut bad) = (0, 0);
        for e in entries.filter_map(Result::ok) {
            let path = e.path();
            if path.extension().is_none_or(|x| x != "json") {
                continue;
            }
            let key = path
                .file_stem()
                .and_then(|k| k.to_str())
                .unwrap_or_default();
            let ok = std::fs::read_to_string(&path)
                .ok()
                .and_then(|t| serde_json::from_str::<StoredPoint>(&t).ok())
                .is_some_and(|s| s.key == key);
            if ok {
                good += 1;
            } else {
                bad += 1;
            }
        }
        (good, bad)
    }
}

/// The store as a caching layer over the problem: a point found under its key is taken from
/// the store, any other is simulated by the problem and stored.
pub struct Cached<'p, 'a> {
    problem: &'p Problem<'a>,
    store: Store,
}

impl<'p, 'a> Cached<'p, 'a> {
    /// `problem` with the evaluations of `store`.
    pub fn new(problem: &'p Problem<'a>, store: Store) -> Self {
        Cached { problem, store }
    }
}

impl Simulator for Cached<'_, '_> {
    fn problem(&self) -> &Problem<'_> {
        self.problem
    }

    fn point(&self, i: usize, trial: &Trial, set: usize) -> Simulated {
        let cal = self.problem.cal;
        let p = &cal.points[i];
        let (_, bed_key) = self.problem.bed(set, i);
        let key = Store::key(p, &trial.material, &cal.simulation, bed_key);
        if let Some(s) = self.store.get(&key) {
            return Simulated {
                result: s.result,
                reused: true,
                note: None,
            };
        }
        let mut sim = self.problem.point(i, trial, set);
        let stored = StoredPoint {
            key,
            point: p.name.clone(),
            parameters: trial.parameters.clone(),
            result: sim.result.clone(),
        };
        if let Err(e) = self.store.put(&stored) {
            sim.note = Some(format!("warning: could not store an evaluation: {e}"));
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
        let m = a.material.clone();
        assert_ne!(
            Store::key(&a.points[0], &m, &a.simulation, "bed"),
            Store::key(&a.points[0], &m, &a.simulation, "other bed"),
            "the settled bed"
        );
    }

    #[test]
    fn round_trip_and_foreign_files_ignored() {
        let dir = tempfile::tempdir().unwrap();
        let store = Store::open(dir.path()).unwrap();
        assert!(store.is_empty());
        let s = StoredPoint {
            key: "00ff".into(),
            point: "p".into(),
            parameters: BTreeMap::from([("sliding_friction_pp".into(), 0.1 + 0.2)]),
            result: PointResult {
                angle_deg: Some(21.123456789012345),
                std_deg: None,
                samples: 3,
                failed_frames: 0,
                wall_s: 1.0,
                error: None,
            },
        };
        store.put(&s).unwrap();
        assert_eq!(store.get("00ff"), Some(s.clone()), "bit-exact round trip");
        assert_eq!(store.len(), 1);
        // A file under another key's name is not taken for it.
        std::fs::copy(dir.path().join("00ff.json"), dir.path().join("abcd.json")).unwrap();
        assert_eq!(store.get("abcd"), None);
        std::fs::write(dir.path().join("beef.json"), "{ truncated").unwrap();
        assert_eq!(store.get("beef"), None);
    }
}
