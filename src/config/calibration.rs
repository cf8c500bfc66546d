//! Calibration files (`calibration/*.toml`): the starting material, the experiments, the
//! parameters to fit with their bounds, fixed values, the solver and the simulation settings.
//!
//! ```toml
//! name = "demo"                               # results go to OUT/NAME (default: file stem)
//! material = "materials/beech_dry.toml"       # dry | wet | path (relative to this file)
//!
//! [[experiment]]                              # one per operating point
//! manifest = "../experiments/demo/repose_10rpm/manifest.toml"   # photos measured by drumcal
//! drum = { length_m = 0.05 }                 # optional: changes these keys of the manifest's drum
//! fill = 0.15                                 # or particles = N; default from the manifest
//!
//! [[experiment]]                              # or the measured angle given directly
//! kind = "repose"                             # repose | discharge (default by the drum)
//! drum = { configuration = "0L+0I", diameter_m = 0.2, length_m = 0.05 }
//! fill = 0.10
//! rpm = 5.0
//! measured = { mean_deg = 24.1, std_deg = 0.9 }
//! plot = "dry F10%"                           # optional: the MAE-per-plot group
//! window = 0.2                                # optional: central fit window (repose), as
//!                                             # the manifest's [photos] window
//! view = "backlit"                            # optional: camera of the photos and of the
//!                                             # simulated frames (front | backlit), over
//!                                             # the manifest's [photos] view
//!
//! [parameters]                                # any of the four, with bounds
//! sliding_friction_pp = { min = 0.1, max = 0.8 }
//! rolling_friction_pp = { min = 1e-6, max = 5e-4 }   # rolling: log space by default
//!
//! [fixed]                                     # set before fitting
//! restitution_pp = 0.68
//!
//! [solver]
//! method = "nelder-mead"                      # or "particle-swarm", "bayesian"
//! evaluations = 60
//! batch = 2                                   # bayesian: points proposed at a time
//! min_gain_deg = 0.02                         # bayesian: stop below this expected gain
//! prior = "dry"                               # start from an earlier calibration's runs
//! x_tolerance = 0.01                          # stop when the search has closed in (0: off)
//! confirm_candidates = 3                      # best 3 again on more beds (default 0: off)
//! confirm_beds = 3                            # fill seeds seed + 1 ... seed + 3
//!
//! [simulation]
//! warmup_s = 1.0
//! measure_s = 2.0
//! ```

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::config::drum::{DrumSpec, DrumSpecError};
use crate::config::experiment::ExperimentManifest;
use crate::config::material::MaterialFile;
use crate::config::{ConfigError, read_toml, short};
use crate::drum::geometry::DrumGeometry;
use crate::render::Camera;

/// A contact parameter a calibration fits (`[parameters]`) or sets (`[fixed]`), by its key in
/// the calibration file.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
#[serde(into = "&'static str")]
pub enum Parameter {
    /// Particle-particle sliding friction coefficient.
    SlidingFrictionPp,
    /// Particle-wall sliding friction coefficient.
    SlidingFrictionPw,
    /// Particle-particle rolling friction coefficient.
    RollingFrictionPp,
    /// Particle-wall rolling friction coefficient.
    RollingFrictionPw,
    /// Particle-particle coefficient of restitution (`[fixed]` only).
    RestitutionPp,
    /// Particle-wall coefficient of restitution (`[fixed]` only).
    RestitutionPw,
}

impl Parameter {
    /// Every parameter, in the order the file format lists them.
    pub const ALL: [Parameter; 6] = [
        Parameter::SlidingFrictionPp,
        Parameter::SlidingFrictionPw,
        Parameter::RollingFrictionPp,
        Parameter::RollingFrictionPw,
        Parameter::RestitutionPp,
        Parameter::RestitutionPw,
    ];

    /// The four a calibration can fit (guide 4.3), in the order of the search space's
    /// coordinates.
    pub const FITTABLE: [Parameter; 4] = [
        Parameter::SlidingFrictionPp,
        Parameter::SlidingFrictionPw,
        Parameter::RollingFrictionPp,
        Parameter::RollingFrictionPw,
    ];

    /// Its key in the calibration file (and in the outputs).
    pub fn name(self) -> &'static str {
        match self {
            Parameter::SlidingFrictionPp => "sliding_friction_pp",
            Parameter::SlidingFrictionPw => "sliding_friction_pw",
            Parameter::RollingFrictionPp => "rolling_friction_pp",
            Parameter::RollingFrictionPw => "rolling_friction_pw",
            Parameter::RestitutionPp => "restitution_pp",
            Parameter::RestitutionPw => "restitution_pw",
        }
    }

    /// Whether a calibration can fit it (restitution can only be fixed).
    pub fn fittable(self) -> bool {
        Parameter::FITTABLE.contains(&self)
    }

    /// Rolling friction spans decades: searched in log space unless the file says otherwise.
    pub fn log_by_default(self) -> bool {
        matches!(
            self,
            Parameter::RollingFrictionPp | Parameter::RollingFrictionPw
        )
    }

    /// The field of `material` it names.
    fn field(self, material: &mut MaterialFile) -> &mut f64 {
        match self {
            Parameter::SlidingFrictionPp => &mut material.particle_particle.sliding_friction,
            Parameter::SlidingFrictionPw => &mut material.particle_wall.sliding_friction,
            Parameter::RollingFrictionPp => &mut material.particle_particle.rolling.coefficient,
            Parameter::RollingFrictionPw => &mut material.particle_wall.rolling.coefficient,
            Parameter::RestitutionPp => &mut material.particle_particle.restitution,
            Parameter::RestitutionPw => &mut material.particle_wall.restitution,
        }
    }

    /// Sets it on `material`.
    pub fn set(self, material: &mut MaterialFile, value: f64) {
        *self.field(material) = value;
    }

    /// Its value in `material`.
    pub fn get(self, material: &MaterialFile) -> f64 {
        match self {
            Parameter::SlidingFrictionPp => material.particle_particle.sliding_friction,
            Parameter::SlidingFrictionPw => material.particle_wall.sliding_friction,
            Parameter::RollingFrictionPp => material.particle_particle.rolling.coefficient,
            Parameter::RollingFrictionPw => material.particle_wall.rolling.coefficient,
            Parameter::RestitutionPp => material.particle_particle.restitution,
            Parameter::RestitutionPw => material.particle_wall.restitution,
        }
    }

    /// The names of `list`, comma separated (for error messages).
    pub fn names(list: &[Parameter]) -> String {
        list.iter().map(|p| p.name()).collect::<Vec<_>>().join(", ")
    }
}

impl std::fmt::Display for Parameter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl From<Parameter> for &'static str {
    fn from(p: Parameter) -> Self {
        p.name()
    }
}

/// A name that is not a contact parameter.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{name:?} is not a contact parameter; use one of {}", Parameter::names(&Parameter::ALL))]
pub struct UnknownParameter {
    /// The name given.
    pub name: String,
}

impl std::str::FromStr for Parameter {
    type Err = UnknownParameter;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Parameter::ALL
            .into_iter()
            .find(|p| p.name() == s)
            .ok_or_else(|| UnknownParameter { name: s.into() })
    }
}

/// `{ min, max, log }` of one fitted parameter.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoundSpec {
    /// Lower bound.
    pub min: f64,
    /// Upper bound.
    pub max: f64,
    /// Search in log space (default: true for rolling friction, false otherwise).
    #[serde(default)]
    pub log: Option<bool>,
}

/// `measured = { mean_deg, std_deg }`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MeasuredSpec {
    /// Mean angle, degrees.
    pub mean_deg: f64,
    /// Standard deviation over the photos, degrees.
    #[serde(default)]
    pub std_deg: Option<f64>,
}

/// Which angle an operating point measures.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Measurement {
    /// Dynamic angle of repose (guide 4.1), plain drums.
    Repose,
    /// Final discharge angle of the lifters (guide 4.2).
    Discharge,
}

/// One `[[experiment]]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct ExperimentSpec {
    /// Label of the point (default: built from kind, drum, fill and speed).
    #[serde(default)]
    pub name: Option<String>,
    /// Experiment manifest (relative to the calibration file): drum, operating point, photos.
    #[serde(default)]
    pub manifest: Option<PathBuf>,
    /// Repose or discharge (default: repose without lifters, discharge with).
    #[serde(default)]
    pub kind: Option<Measurement>,
    /// The simulated drum: the manifest's `[drum]` with the keys given here changed (without a
    /// manifest, the whole drum: diameter_m and length_m are required).
    #[serde(default)]
    pub drum: Option<DrumSpec>,
    /// Fill level as a fraction (default: the manifest's fill_percent / 100).
    #[serde(default)]
    pub fill: Option<f64>,
    /// Explicit particle count (instead of `fill`).
    #[serde(default)]
    pub particles: Option<usize>,
    /// Drum speed, rpm (default: the manifest's).
    #[serde(default)]
    pub rpm: Option<f64>,
    /// Moisture content, % (default: the manifest's, else the material's).
    #[serde(default)]
    pub moisture_percent: Option<f64>,
    /// The measured angle (default: the manifest's `[measured]`, else its photos measured by
    /// drumcal's pipeline).
    #[serde(default)]
    pub measured: Option<MeasuredSpec>,
    /// MAE-per-plot group (default: moisture and fill for repose, the geometry for discharge).
    #[serde(default)]
    pub plot: Option<String>,
    /// Overrides `[simulation] warmup_s` for this point.
    #[serde(default)]
    pub warmup_s: Option<f64>,
    /// Overrides `[simulation] measure_s` for this point.
    #[serde(default)]
    pub measure_s: Option<f64>,
    /// Overrides `[simulation] frame_interval_s` for this point.
    #[serde(default)]
    pub frame_interval_s: Option<f64>,
    /// Half-width of the central fit window (fraction of the drum radius) with which the
    /// lab angle was measured and the simulated frames are measured (default: the manifest's
    /// `[photos] window`, else the whole chord).
    #[serde(default)]
    pub window: Option<f64>,
    /// The camera of the lab photos, so the simulated frames are rendered the same way
    /// (default: the manifest's `[photos] view`, else front).
    #[serde(default)]
    pub view: Option<Camera>,
}

/// The optimizer.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// argmin's Nelder–Mead simplex, started from the best points of the initial design.
    #[default]
    NelderMead,
    /// argmin's particle swarm, its swarm seeded by the initial design.
    ParticleSwarm,
    /// A Gaussian-process model of every point's angle, with a noise term estimated from
    /// the data, proposing `batch` points of highest expected improvement at a time.
    Bayesian,
}

impl Method {
    /// Its name in the file.
    pub fn name(self) -> &'static str {
        match self {
            Method::NelderMead => "nelder-mead",
            Method::ParticleSwarm => "particle-swarm",
            Method::Bayesian => "bayesian",
        }
    }
}

/// `[solver]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SolverSpec {
    /// Optimizer (default Nelder–Mead).
    #[serde(default)]
    pub method: Method,
    /// Budget of objective evaluations, initial design included (default 60).
    #[serde(default = "default_evaluations")]
    pub evaluations: usize,
    /// Size of the Latin-hypercube initial design (default: 2 x parameters + 1; for the swarm
    /// the swarm size).
    #[serde(default)]
    pub initial_points: Option<usize>,
    /// Seed of the initial design and the swarm.
    #[serde(default = "default_seed")]
    pub seed: u64,
    /// Weight each point's absolute error by 1 / measured std (normalised, so the score stays
    /// in degrees).
    #[serde(default)]
    pub weight_by_std: bool,
    /// Score of an evaluation that blew up or could not be measured, degrees.
    #[serde(default = "default_penalty")]
    pub penalty_deg: f64,
    /// Nelder–Mead stops when the standard deviation of the simplex costs falls below this, deg.
    #[serde(default = "default_tolerance")]
    pub tolerance_deg: f64,
    /// The search also stops when its last evaluations (n + 1 for Nelder–Mead in n
    /// parameters, the swarm's size for the particle swarm) all lie within this of its best
    /// point in every unit-cube coordinate: a fraction of each parameter's search range (in
    /// log space for log parameters). Finer than that the objective is the noise of one
    /// simulated bed, not the parameters. 0 turns the test off (default 0.01).
    #[serde(default = "default_x_tolerance")]
    pub x_tolerance: f64,
    /// Compute the sensitivity note (2 extra evaluations per parameter around the optimum).
    #[serde(default = "default_true")]
    pub sensitivity: bool,
    /// Step of the sensitivity differences, as a fraction of each parameter's search range
    /// (in log space for log parameters).
    #[serde(default = "default_sens_step")]
    pub sensitivity_step: f64,
    /// After the search, evaluate this many of its best distinct points again on
    /// `confirm_beds` more settled beds (filled with seeds `[simulation] seed + 1, + 2, ...`)
    /// and report the one whose angles, averaged over all the beds, score best (0: off, the
    /// search's best is reported). Outside the budget, like the sensitivity probes.
    #[serde(default)]
    pub confirm_candidates: usize,
    /// More beds for the confirmation (default 2).
    #[serde(default = "default_confirm_beds")]
    pub confirm_beds: usize,
    /// Points the bayesian method proposes at a time (default: the parallel slots, the
    /// cores divided by the points one evaluation simulates at once, at least 1).
    #[serde(default)]
    pub batch: Option<usize>,
    /// The bayesian method stops when the improvement of the score its model expects of its
    /// best proposal falls below this, degrees (default 0.02).
    #[serde(default = "default_min_gain")]
    pub min_gain_deg: f64,
    /// An earlier calibration's results folder (relative to the `--out` folder, e.g. the
    /// name of the previous moisture level, or a path): its evaluations of the same
    /// simulations start this search (guide 4.3, batches).
    #[serde(default)]
    pub prior: Option<String>,
}

impl SolverSpec {
    /// The size of the initial design for `n` parameters: `initial_points`, else 2n + 1,
    /// within n + 1 and the budget.
    pub fn design_size(&self, n: usize) -> usize {
        self.initial_points
            .unwrap_or(2 * n + 1)
            .clamp(n + 1, self.evaluations)
    }
}

fn default_evaluations() -> usize {
    60
}
fn default_seed() -> u64 {
    1
}
fn default_penalty() -> f64 {
    90.0
}
fn default_tolerance() -> f64 {
    0.02
}
fn default_x_tolerance() -> f64 {
    0.01
}
fn default_true() -> bool {
    true
}
fn default_sens_step() -> f64 {
    0.1
}
fn default_confirm_beds() -> usize {
    2
}
fn default_min_gain() -> f64 {
    0.02
}

impl Default for SolverSpec {
    fn default() -> Self {
        SolverSpec {
            method: Method::default(),
            evaluations: default_evaluations(),
            initial_points: None,
            seed: default_seed(),
            weight_by_std: false,
            penalty_deg: default_penalty(),
            tolerance_deg: default_tolerance(),
            x_tolerance: default_x_tolerance(),
            sensitivity: true,
            sensitivity_step: default_sens_step(),
            confirm_candidates: 0,
            confirm_beds: default_confirm_beds(),
            batch: None,
            min_gain_deg: default_min_gain(),
            prior: None,
        }
    }
}

/// How the final discharge angle is taken from a simulation.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum DischargeMeasure {
    /// Render the front view and run the photo pipeline (measured like the lab photos).
    #[default]
    Frames,
    /// The tip angle at which the count of particles in a lifter pocket drops to zero.
    Holdup,
}

/// `[simulation]`: how each operating point is simulated.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimulationSpec {
    /// Simulated time before measuring, s (the bed reaches its steady motion).
    #[serde(default = "default_warmup")]
    pub warmup_s: f64,
    /// Simulated time measured, s.
    #[serde(default = "default_measure")]
    pub measure_s: f64,
    /// Time between rendered frames, s.
    #[serde(default = "default_frame_interval")]
    pub frame_interval_s: f64,
    /// Rendered frame size, pixels (square).
    #[serde(default = "default_frame_size")]
    pub frame_size: u32,
    /// Seed of the filling (common random numbers: the same for every evaluation).
    #[serde(default = "default_seed")]
    pub seed: u64,
    /// Time step, s (default: automatic, guide 1.6).
    #[serde(default)]
    pub dt: Option<f64>,
    /// Largest impact speed for the automatic time step, m/s (default sqrt(2 g D)).
    #[serde(default)]
    pub max_impact_speed: Option<f64>,
    /// Packing fraction that turns a fill level into a particle count.
    #[serde(default = "default_packing")]
    pub packing_fraction: f64,
    /// Worker threads (default: all cores).
    #[serde(default)]
    pub threads: Option<usize>,
    /// Discharge angle from rendered frames (default) or from the pocket holdup.
    #[serde(default)]
    pub discharge: DischargeMeasure,
    /// Start each evaluation from the point's cached rolling steady state (made once with the
    /// starting material over the point's full warm-up) instead of the bed at rest.
    #[serde(default)]
    pub warm_start: bool,
    /// With `warm_start`: simulated time the trial material turns before measuring, s.
    #[serde(default = "default_warm_start_s")]
    pub warm_start_s: f64,
    /// Sequential measurement: a point stops measuring once the standard error of its mean
    /// angle is below this, degrees (default: off, it measures for `measure_s`).
    #[serde(default)]
    pub target_stderr_deg: Option<f64>,
    /// With `discharge = "holdup"`: the drum's turn between two looks at the pockets, degrees
    /// (0: at the frames, every `frame_interval_s`).
    #[serde(default = "default_holdup_step")]
    pub holdup_step_deg: f64,
}

fn default_warmup() -> f64 {
    1.0
}
fn default_measure() -> f64 {
    2.0
}
fn default_frame_interval() -> f64 {
    0.1
}
fn default_frame_size() -> u32 {
    400
}
fn default_packing() -> f64 {
    0.6
}
/// The longest relaxation of the repose angle after the switch measured on the budget check's
/// points (`examples/warm_start.rs`, docs/performance.md): 0.5 s.
fn default_warm_start_s() -> f64 {
    0.5
}
/// The pockets' look for the holdup discharge angle: every 0.1 degree of turn, well below its
/// spread between passes (about 1 degree in the study's drums).
fn default_holdup_step() -> f64 {
    0.1
}

impl Default for SimulationSpec {
    fn default() -> Self {
        SimulationSpec {
            warmup_s: default_warmup(),
            measure_s: default_measure(),
            frame_interval_s: default_frame_interval(),
            frame_size: default_frame_size(),
            seed: default_seed(),
            dt: None,
            max_impact_speed: None,
            packing_fraction: default_packing(),
            threads: None,
            discharge: DischargeMeasure::default(),
            warm_start: false,
            warm_start_s: default_warm_start_s(),
            target_stderr_deg: None,
            holdup_step_deg: default_holdup_step(),
        }
    }
}

/// The calibration file as written.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CalibrationFile {
    /// Name of the results folder (default: the file stem).
    #[serde(default)]
    pub name: Option<String>,
    /// Starting material: `dry`, `wet` or a material TOML (relative to this file).
    pub material: String,
    /// The operating points.
    #[serde(default)]
    pub experiment: Vec<ExperimentSpec>,
    /// Fitted parameters and their bounds.
    #[serde(default)]
    pub parameters: BTreeMap<String, BoundSpec>,
    /// Values set before fitting.
    #[serde(default)]
    pub fixed: BTreeMap<String, f64>,
    /// Optimizer settings.
    #[serde(default)]
    pub solver: SolverSpec,
    /// Simulation settings.
    #[serde(default)]
    pub simulation: SimulationSpec,
    /// Where the simulations run (`local` or `slurm`).
    #[serde(default)]
    pub executor: crate::config::executor::ExecutorSpec,
}

/// One fitted parameter, validated: its search range.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FittedParameter {
    /// One of [`Parameter::FITTABLE`].
    pub parameter: Parameter,
    /// Lower bound.
    pub min: f64,
    /// Upper bound.
    pub max: f64,
    /// Searched in log space.
    pub log: bool,
}

impl FittedParameter {
    /// Its key in the file and the outputs.
    pub fn name(&self) -> &'static str {
        self.parameter.name()
    }
}

/// One operating point, validated: what to simulate and what was measured.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct OperatingPoint {
    /// Unique label.
    pub name: String,
    /// Repose or discharge.
    pub kind: Measurement,
    /// The simulated drum.
    pub geometry: DrumGeometry,
    /// Particle count.
    pub particles: usize,
    /// Fill level, %, when given as a fill.
    pub fill_percent: Option<f64>,
    /// Drum speed, rpm.
    pub rpm: f64,
    /// Moisture, %.
    pub moisture_percent: f64,
    /// Measured mean angle, degrees.
    pub measured_mean_deg: f64,
    /// Measured standard deviation, degrees.
    pub measured_std_deg: Option<f64>,
    /// Photos measured for this point (0 when the angle was given).
    pub photos: usize,
    /// MAE-per-plot group.
    pub plot: String,
    /// Warm-up, s.
    pub warmup_s: f64,
    /// Measured simulated time, s.
    pub measure_s: f64,
    /// Frame interval, s.
    pub frame_interval_s: f64,
    /// Half-width of the central fit window of the photos and the simulated frames, fraction
    /// of the drum radius (`None`: the whole chord).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub window: Option<f64>,
    /// The camera of the photos and of the simulated frames.
    #[serde(skip_serializing_if = "Camera::is_front")]
    pub view: Camera,
    /// The manifest's photos of a repose point (empty without a manifest or for discharge),
    /// shown in report.html beside the simulated frames.
    #[serde(skip)]
    pub photo_files: Vec<PathBuf>,
    /// How those photos are measured (the manifest's settings with the point's window and
    /// view), to draw their fitted line in report.html.
    #[serde(skip)]
    pub photo_options: Option<crate::vision::ReposeOptions>,
}

impl OperatingPoint {
    /// The fit window of this point's photos and simulated frames.
    pub fn fit_window(&self) -> crate::vision::FitWindow {
        crate::vision::FitWindow::from_half_width(self.window)
    }
}

/// A calibration ready to run.
#[derive(Clone, Debug)]
pub struct Calibration {
    /// The file it was read from.
    pub file: PathBuf,
    /// Results folder name.
    pub name: String,
    /// The starting material with `[fixed]` applied.
    pub material: MaterialFile,
    /// Fitted parameters, in the order of [`Parameter::FITTABLE`].
    pub parameters: Vec<FittedParameter>,
    /// The operating points.
    pub points: Vec<OperatingPoint>,
    /// Solver settings.
    pub solver: SolverSpec,
    /// Simulation settings.
    pub simulation: SimulationSpec,
    /// Where the simulations run.
    pub executor: crate::config::executor::ExecutorSpec,
}

impl Calibration {
    /// Reads and validates a calibration file; measures the photos of its manifests.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let file: CalibrationFile = read_toml(path)?;
        file.resolve(path)
    }
}

fn finite_positive(x: f64) -> bool {
    x.is_finite() && x > 0.0
}

impl CalibrationFile {
    /// Validates against `path` (relative paths are relative to its folder).
    pub fn resolve(&self, path: &Path) -> Result<Calibration, ConfigError> {
        let fname = path.display().to_string();
        let err = |m: String| ConfigError::new(&fname, m);
        self.executor.validate(&fname)?;
        let dir = path.parent().unwrap_or(Path::new("."));
        let name = match &self.name {
            Some(n) => n.clone(),
            None => path
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| "calibration".into()),
        };
        if name.is_empty() || name.contains(['/', '\\']) {
            return Err(err(format!(
                "name = {name:?} must be a plain folder name (no slashes)"
            )));
        }
        let rel = dir.join(&self.material);
        let mut material = if rel.exists() {
            MaterialFile::load(&rel)?
        } else {
            MaterialFile::resolve(&self.material).map_err(|e| {
                err(format!(
                    "material = {:?}: {} (give dry, wet or a material TOML relative to this file)",
                    self.material, e.message
                ))
            })?
        };
        for (k, &v) in &self.fixed {
            let p: Parameter = k
                .parse()
                .map_err(|e: UnknownParameter| err(format!("[fixed] {e}")))?;
            p.set(&mut material, v);
        }
        material
            .validate(&fname)
            .map_err(|e| err(format!("after [fixed]: {}", e.message)))?;
        if self.parameters.is_empty() {
            return Err(err(format!(
                "[parameters] is empty: fit at least one of {}",
                Parameter::names(&Parameter::FITTABLE)
            )));
        }
        for k in self.parameters.keys() {
            let fittable = k.parse::<Parameter>().is_ok_and(Parameter::fittable);
            if !fittable {
                return Err(err(format!(
                    "[parameters] {k} cannot be fitted; use one of {}",
                    Parameter::names(&Parameter::FITTABLE)
                )));
            }
        }
        let mut parameters = Vec::new();
        for p in Parameter::FITTABLE {
            let name = p.name();
            let Some(b) = self.parameters.get(name) else {
                continue;
            };
            if self.fixed.contains_key(name) {
                return Err(err(format!(
                    "{name} is both fitted ([parameters]) and fixed ([fixed]); keep one"
                )));
            }
            let log = b.log.unwrap_or(p.log_by_default());
            if !(b.min.is_finite() && b.max.is_finite() && b.min >= 0.0 && b.min < b.max) {
                return Err(err(format!(
                    "[parameters] {name}: min = {}, max = {} must satisfy 0 <= min < max",
                    b.min, b.max
                )));
            }
            if log && b.min <= 0.0 {
                return Err(err(format!(
                    "[parameters] {name}: min = {} must be positive for a log-space search \
                     (or set log = false)",
                    b.min
                )));
            }
            parameters.push(FittedParameter {
                parameter: p,
                min: b.min,
                max: b.max,
                log,
            });
        }
        let s = &self.solver;
        if s.evaluations < parameters.len() + 2 {
            return Err(err(format!(
                "[solver] evaluations = {} is too small for {} parameters; give at least {}",
                s.evaluations,
                parameters.len(),
                parameters.len() + 2
            )));
        }
        if let Some(k) = s.initial_points
            && !(parameters.len() < k && k <= s.evaluations)
        {
            return Err(err(format!(
                "[solver] initial_points = {k}: give from {} (parameters + 1, a simplex) to the \
                 budget of {} evaluations, or leave it out for 2n + 1",
                parameters.len() + 1,
                s.evaluations
            )));
        }
        if !(finite_positive(s.penalty_deg)
            && finite_positive(s.tolerance_deg)
            && finite_positive(s.sensitivity_step)
            && s.sensitivity_step <= 0.5)
        {
            return Err(err(
                "[solver] penalty_deg and tolerance_deg must be positive, sensitivity_step in \
                 (0, 0.5]"
                    .into(),
            ));
        }
        if !(s.x_tolerance.is_finite() && (0.0..0.5).contains(&s.x_tolerance)) {
            return Err(err(format!(
                "[solver] x_tolerance = {} must lie in [0, 0.5): a fraction of each \
                 parameter's search range (0 turns the test off)",
                s.x_tolerance
            )));
        }
        if s.confirm_candidates > s.evaluations || (s.confirm_candidates > 0 && s.confirm_beds == 0)
        {
            return Err(err(format!(
                "[solver] confirm_candidates = {} and confirm_beds = {}: give at most the budget \
                 ({}) of candidates and at least 1 bed, or confirm_candidates = 0 to skip the \
                 confirmation",
                s.confirm_candidates, s.confirm_beds, s.evaluations
            )));
        }
        if s.batch == Some(0) || s.batch.is_some_and(|b| b > s.evaluations) {
            return Err(err(format!(
                "[solver] batch = {}: give from 1 to the budget ({}) of points proposed at a \
                 time, or leave it out for the parallel slots of this machine",
                s.batch.unwrap_or(0),
                s.evaluations
            )));
        }
        if !(s.min_gain_deg.is_finite() && s.min_gain_deg >= 0.0) {
            return Err(err(format!(
                "[solver] min_gain_deg = {}: give a non-negative number of degrees (0: run \
                 the whole budget)",
                s.min_gain_deg
            )));
        }
        let sim = &self.simulation;
        if !(finite_positive(sim.measure_s)
            && sim.warmup_s.is_finite()
            && sim.warmup_s >= 0.0
            && finite_positive(sim.frame_interval_s)
            && sim.frame_size >= 64
            && sim.packing_fraction > 0.0
            && sim.packing_fraction < 0.75)
        {
            return Err(err(format!(
                "[simulation]: warmup_s = {} (>= 0), measure_s = {} (> 0), frame_interval_s = {} \
                 (> 0), frame_size = {} (>= 64), packing_fraction = {} (0..0.75)",
                sim.warmup_s,
                sim.measure_s,
                sim.frame_interval_s,
                sim.frame_size,
                sim.packing_fraction
            )));
        }
        if let Some(dt) = sim.dt
            && !finite_positive(dt)
        {
            return Err(err(format!("[simulation] dt = {dt} must be positive")));
        }
        if let Some(v) = sim.max_impact_speed
            && !finite_positive(v)
        {
            return Err(err(format!(
                "[simulation] max_impact_speed = {v} m/s must be positive and finite"
            )));
        }
        if !(sim.warm_start_s.is_finite() && sim.warm_start_s >= 0.0) {
            return Err(err(format!(
                "[simulation] warm_start_s = {} s must be a finite time >= 0",
                sim.warm_start_s
            )));
        }
        if !(sim.holdup_step_deg.is_finite() && (0.0..=10.0).contains(&sim.holdup_step_deg)) {
            return Err(err(format!(
                "[simulation] holdup_step_deg = {} must be an angle from 0 (at the frames) to 10 \
                 degrees",
                sim.holdup_step_deg
            )));
        }
        if let Some(v) = sim.target_stderr_deg
            && !finite_positive(v)
        {
            return Err(err(format!(
                "[simulation] target_stderr_deg = {v} must be a positive angle in degrees \
                 (leave it out to measure every point for its measure_s)"
            )));
        }
        if self.experiment.is_empty() {
            return Err(err(
                "no [[experiment]]: give at least one operating point".into()
            ));
        }
        let mut points = Vec::new();
        for (i, e) in self.experiment.iter().enumerate() {
            let p = resolve_point(e, i, dir, &fname, &material, sim)?;
            if points.iter().any(|q: &OperatingPoint| q.name == p.name) {
                return Err(err(format!(
                    "experiment {}: name {:?} is used twice; give each point its own name",
                    i + 1,
                    p.name
                )));
            }
            if self.solver.weight_by_std && p.measured_std_deg.is_none() {
                return Err(err(format!(
                    "experiment {} ({}): [solver] weight_by_std = true weights each point by \
                     1/std, and this one has none: give measured std_deg (or a manifest with \
                     photos or angle_std_deg)",
                    i + 1,
                    p.name
                )));
            }
            points.push(p);
        }
        Ok(Calibration {
            file: path.to_path_buf(),
            name,
            material,
            parameters,
            points,
            solver: self.solver.clone(),
            simulation: self.simulation.clone(),
            executor: self.executor.clone(),
        })
    }
}

fn resolve_point(
    e: &ExperimentSpec,
    i: usize,
    dir: &Path,
    fname: &str,
    material: &MaterialFile,
    sim: &SimulationSpec,
) -> Result<OperatingPoint, ConfigError> {
    let at = format!("experiment {}", i + 1);
    let err = |m: String| ConfigError::new(fname, format!("{at}: {m}"));
    let manifest = match &e.manifest {
        Some(m) => Some(
            ExperimentManifest::load(&dir.join(m)).map_err(|x| err(format!("manifest: {x}")))?,
        ),
        None => None,
    };
    let spec = match (&e.drum, &manifest) {
        (Some(d), Some(m)) => d.over(&m.drum_spec()),
        (Some(d), None) => d.clone(),
        (None, Some(m)) => m.drum_spec(),
        (None, None) => {
            return Err(err(
                "no drum: give a manifest or `drum = { configuration = \"0L+0I\", diameter_m \
                 = 0.2, length_m = 0.05 }`"
                    .into(),
            ));
        }
    };
    // A missing size is never defaulted: the drum sets the particle count.
    let geometry = spec.geometry().map_err(|x| match (x, &manifest) {
        (DrumSpecError::Missing { key, what }, Some(m)) => err(format!(
            "the drum has no {key}: give {what}, in the [drum] of the manifest {} or in this \
             experiment's drum = {{ ... }}",
            m.file.display()
        )),
        (x, _) => err(x.to_string()),
    })?;
    let kind = e.kind.unwrap_or(if geometry.lifters.is_empty() {
        Measurement::Repose
    } else {
        Measurement::Discharge
    });
    if kind == Measurement::Discharge && geometry.lifters.is_empty() {
        return Err(err(format!(
            "kind = \"discharge\" needs a drum with lifters; {} has none",
            geometry.name
        )));
    }
    let op = manifest.as_ref().map(|m| &m.operating_point);
    let rpm = e
        .rpm
        .or(op.map(|o| o.speed_rpm))
        .ok_or_else(|| err("no rpm: give rpm or a manifest".into()))?;
    if !finite_positive(rpm) {
        return Err(err(format!("rpm = {rpm} must be positive")));
    }
    let fill = e.fill.or(op.map(|o| o.fill_percent / 100.0));
    let particles = match (e.particles, fill) {
        (Some(n), _) => n,
        (None, Some(f)) if f > 0.0 && f < 0.6 => {
            crate::drum::fill::particle_count(&geometry, material, f, sim.packing_fraction)
        }
        (None, Some(f)) => {
            return Err(err(format!(
                "fill = {f} must be a fraction in (0, 0.6), e.g. 0.15 for 15 %"
            )));
        }
        (None, None) => {
            return Err(err(
                "no fill: give fill (a fraction), particles or a manifest".into(),
            ));
        }
    };
    let cap = crate::drum::fill::capacity(&geometry, material);
    if particles == 0 || particles > cap {
        return Err(err(format!(
            "{particles} particles: the drum {} holds at most {cap} in the filling; lower the \
             fill level",
            geometry.name
        )));
    }
    let moisture = e
        .moisture_percent
        .or(op.map(|o| o.moisture_percent))
        .unwrap_or(material.moisture_percent);
    let window = point_window(e.window, manifest.as_ref(), kind).map_err(err)?;
    // The experiment's view says what the photos are where the manifest does not (or errs).
    let view = e
        .view
        .or(manifest.as_ref().map(|m| m.photos.view))
        .unwrap_or_default();
    let (mean, std, photos) = match (&e.measured, &manifest) {
        (Some(m), _) => (m.mean_deg, m.std_deg, 0),
        (None, Some(m)) => match &m.measured {
            Some(x) => (x.angle_mean_deg, x.angle_std_deg, 0),
            None => measure_manifest(m, kind, window, view).map_err(err)?,
        },
        (None, None) => {
            return Err(err(
                "no measured angle: give measured = { mean_deg = .., std_deg = .. } or a \
                 manifest with photos"
                    .into(),
            ));
        }
    };
    // The photos a report shows: a manifest's whose files can be listed, measured as above.
    let (photo_files, photo_options) = match (&manifest, kind) {
        (Some(m), Measurement::Repose) => (
            m.photo_paths().unwrap_or_default(),
            Some(crate::vision::ReposeOptions {
                window: crate::vision::FitWindow::from_half_width(window),
                ..m.repose_options_seen(view)
            }),
        ),
        _ => (Vec::new(), None),
    };
    let (lo, hi) = match kind {
        Measurement::Repose => (0.0, 90.0),
        Measurement::Discharge => (-360.0, 360.0),
    };
    if !(mean.is_finite() && (lo..=hi).contains(&mean)) {
        return Err(err(format!(
            "measured mean_deg = {mean}: a {} angle lies in [{lo}, {hi}] degrees",
            match kind {
                Measurement::Repose => "repose",
                Measurement::Discharge => "discharge",
            }
        )));
    }
    if let Some(sd) = std
        && !(sd.is_finite() && sd >= 0.0)
    {
        return Err(err(format!(
            "measured std_deg = {sd}: a standard deviation is finite and >= 0"
        )));
    }
    if !(moisture.is_finite() && (0.0..100.0).contains(&moisture)) {
        return Err(err(format!(
            "moisture_percent = {moisture}: give the moisture content in percent, in [0, 100)"
        )));
    }
    let fill_percent = if e.particles.is_some() {
        None
    } else {
        fill.map(|f| f * 100.0)
    };
    let name = e.name.clone().unwrap_or_else(|| {
        let f = fill_percent.map_or(format!("N{particles}"), |f| format!("F{}%", short(f)));
        format!("{kind:?} {} {f} {rpm}rpm", geometry.name).to_lowercase()
    });
    let plot = e.plot.clone().unwrap_or_else(|| match kind {
        Measurement::Repose => {
            let f = fill_percent.map_or(format!("N{particles}"), |f| format!("F{}%", short(f)));
            format!("repose w{}% {f}", short(moisture))
        }
        Measurement::Discharge => format!("discharge {}", geometry.name),
    });
    let warmup_s = e.warmup_s.unwrap_or(sim.warmup_s);
    let measure_s = e.measure_s.unwrap_or(sim.measure_s);
    let frame_interval_s = e.frame_interval_s.unwrap_or(sim.frame_interval_s);
    if !(warmup_s >= 0.0 && finite_positive(measure_s) && finite_positive(frame_interval_s)) {
        return Err(err(format!(
            "warmup_s = {warmup_s}, measure_s = {measure_s}, frame_interval_s = \
             {frame_interval_s}: use warmup >= 0 and positive others"
        )));
    }
    Ok(OperatingPoint {
        name,
        kind,
        geometry,
        particles,
        fill_percent,
        rpm,
        moisture_percent: moisture,
        measured_mean_deg: mean,
        measured_std_deg: std,
        photos,
        plot,
        warmup_s,
        measure_s,
        frame_interval_s,
        window,
        view,
        photo_files,
        photo_options,
    })
}

/// The fit window of a point: the experiment's `window`, else its manifest's; both given must
/// agree (the photos and the simulated frames are measured with one window), and a discharge
/// point has none.
fn point_window(
    given: Option<f64>,
    manifest: Option<&ExperimentManifest>,
    kind: Measurement,
) -> Result<Option<f64>, String> {
    let from_manifest = manifest.and_then(|m| m.photos.window);
    if let Some(w) = given
        && !crate::vision::FitWindow::Central(w).is_valid()
    {
        return Err(format!(
            "window = {w} is invalid: give the central fit window's half-width as a fraction \
             of the drum radius, 0 < window <= 1 (e.g. 0.2), or leave it out for the whole chord"
        ));
    }
    if let (Some(w), Some(mw), Some(m)) = (given, from_manifest, manifest)
        && w != mw
    {
        return Err(format!(
            "window = {w} but the manifest {} has [photos] window = {mw}: the photos and the \
             simulated frames are measured with one window; give it once",
            m.file.display()
        ));
    }
    let window = given.or(from_manifest);
    if kind == Measurement::Discharge && window.is_some() {
        return Err(
            "window applies to repose points (the fit window of the surface line); remove it \
             from this discharge point"
                .into(),
        );
    }
    Ok(window)
}

/// Measures the photos of a manifest with the point's fit `window`, as photos taken with
/// `view`: (mean, std, photos used).
fn measure_manifest(
    m: &ExperimentManifest,
    kind: Measurement,
    window: Option<f64>,
    view: Camera,
) -> Result<(f64, Option<f64>, usize), String> {
    match kind {
        Measurement::Repose => {
            let paths = m.photo_paths().map_err(|e| e.to_string())?;
            let opts = crate::vision::ReposeOptions {
                window: crate::vision::FitWindow::from_half_width(window),
                ..m.repose_options_seen(view)
            };
            let batch = crate::vision::measure_repose_batch(&paths, &opts)
                .map_err(|e| format!("manifest {}: {e}", m.file.display()))?;
            if let Some(f) = batch.failures.first() {
                return Err(format!(
                    "{} of {} photos could not be measured, first: {f} (fix or remove them)",
                    batch.failures.len(),
                    paths.len()
                ));
            }
            let angles: Vec<f64> = batch.report.images.iter().map(|a| a.angle_deg).collect();
            let (mean, std) = crate::vision::mean_and_std(&angles);
            let mean = mean.ok_or_else(|| format!("manifest {}: no photos", m.file.display()))?;
            Ok((mean, std, angles.len()))
        }
        Measurement::Discharge => {
            let opts = m.discharge_options_seen(view).map_err(|e| e.to_string())?;
            let frames = m.frames().map_err(|e| e.to_string())?;
            let batch = crate::vision::measure_discharge_sequence(&frames, &opts)
                .map_err(|e| format!("manifest {}: {e}", m.file.display()))?;
            if let Some(f) = batch.failures.first() {
                return Err(format!(
                    "{} of {} photos could not be measured, first: {f} (fix or remove them)",
                    batch.failures.len(),
                    frames.len()
                ));
            }
            let mean = batch.report.mean_deg.ok_or_else(|| {
                format!(
                    "manifest {}: no lifter emptied in the {} photos; the sequence must show \
                     lifters passing over the top",
                    m.file.display(),
                    frames.len()
                )
            })?;
            Ok((mean, batch.report.std_deg, batch.report.passes.len()))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parameters_parse_by_their_file_names_and_set_their_own_field() {
        for p in Parameter::ALL {
            assert_eq!(p.name().parse::<Parameter>(), Ok(p));
            let mut m = MaterialFile::resolve("dry").unwrap();
            p.set(&mut m, 0.123);
            assert_eq!(p.get(&m), 0.123, "{p}");
            // No other parameter moved.
            let base = MaterialFile::resolve("dry").unwrap();
            for q in Parameter::ALL.into_iter().filter(|&q| q != p) {
                assert_eq!(q.get(&m), q.get(&base), "{p} moved {q}");
            }
        }
        let e = "rolling".parse::<Parameter>().unwrap_err();
        assert!(
            e.to_string()
                .contains("\"rolling\" is not a contact parameter"),
            "{e}"
        );
        assert!(e.to_string().contains("restitution_pw"), "{e}");
        assert_eq!(
            Parameter::FITTABLE
                .iter()
                .filter(|p| p.log_by_default())
                .count(),
            2
        );
        assert!(!Parameter::RestitutionPp.fittable());
    }

    #[test]
    fn a_point_is_seen_with_the_experiments_view_else_its_manifests_else_front() {
        let dir = tempfile::tempdir().unwrap();
        let manifest = |name: &str, view: &str| {
            std::fs::write(
                dir.path().join(name),
                format!(
                    "[drum]\nconfiguration = \"0L+0I\"\ndiameter_m = 0.2\nlength_m = 0.05\n\
                     [photos]\nfiles = [\"a.png\"]\n{view}\n[operating_point]\n\
                     material = \"beech\"\nmoisture_percent = 0.0\nfill_percent = 15.0\n\
                     speed_rpm = 5.0\n[measured]\nangle_mean_deg = 30.0\n"
                ),
            )
            .unwrap();
        };
        manifest("backlit.toml", "view = \"backlit\"");
        manifest("plain.toml", "");
        let path = dir.path().join("c.toml");
        let view_of = |experiment: &str| {
            let text = format!(
                "material = \"dry\"\n[[experiment]]\n{experiment}\n[parameters]\n\
                 sliding_friction_pp = {{ min = 0.1, max = 0.8 }}\n"
            );
            let f: CalibrationFile = crate::config::parse_toml(&text, "c.toml")?;
            f.resolve(&path).map(|c| c.points[0].view)
        };
        let given = "drum = { configuration = \"0L+0I\", diameter_m = 0.2, length_m = 0.05 }\n\
                     fill = 0.15\nrpm = 5.0\nmeasured = { mean_deg = 30.0 }";
        for (experiment, want) in [
            ("manifest = \"plain.toml\"".to_string(), Camera::Front),
            ("manifest = \"backlit.toml\"".to_string(), Camera::Backlit),
            (
                "manifest = \"backlit.toml\"\nview = \"front\"".to_string(),
                Camera::Front,
            ),
            (
                "manifest = \"plain.toml\"\nview = \"backlit\"".to_string(),
                Camera::Backlit,
            ),
            (given.to_string(), Camera::Front),
            (format!("{given}\nview = \"backlit\""), Camera::Backlit),
        ] {
            assert_eq!(view_of(&experiment), Ok(want), "{experiment}");
        }
        let e = view_of(&format!("{given}\nview = \"side\"")).unwrap_err();
        let e = e.to_string();
        for part in ["c.toml", "view", "side", "front", "backlit"] {
            assert!(e.contains(part), "{part} missing: {e}");
        }
    }

    #[test]
    fn a_point_has_one_fit_window_from_the_experiment_or_its_manifest() {
        let manifest = |window: &str| {
            let text = format!(
                "[drum]\nconfiguration = \"0L+0I\"\ndiameter_m = 0.2\nlength_m = 0.05\n\
                 [photos]\nfiles = [\"a.png\"]\n{window}\n[operating_point]\n\
                 material = \"beech\"\nmoisture_percent = 0.0\nfill_percent = 15.0\n\
                 speed_rpm = 5.0\n"
            );
            ExperimentManifest::parse(&text, Path::new("/x/m.toml")).unwrap()
        };
        let (with, without) = (manifest("window = 0.2"), manifest(""));
        let r = Measurement::Repose;
        assert_eq!(point_window(None, None, r), Ok(None));
        assert_eq!(point_window(None, Some(&without), r), Ok(None));
        assert_eq!(point_window(None, Some(&with), r), Ok(Some(0.2)));
        assert_eq!(point_window(Some(0.3), Some(&without), r), Ok(Some(0.3)));
        assert_eq!(point_window(Some(0.2), Some(&with), r), Ok(Some(0.2)));
        let e = point_window(Some(0.3), Some(&with), r).unwrap_err();
        assert!(e.contains("window = 0.3") && e.contains("/x/m.toml"), "{e}");
        for bad in [0.0, 1.2, f64::NAN] {
            let e = point_window(Some(bad), None, r).unwrap_err();
            assert!(
                e.contains("window =") && e.contains("0 < window <= 1"),
                "{e}"
            );
        }
        let e = point_window(Some(0.2), None, Measurement::Discharge).unwrap_err();
        assert!(e.contains("repose"), "{e}");
    }
}
