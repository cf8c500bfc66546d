//! One task of a job array: `drumcal task JOBFILE INDEX` reads the job file the driver wrote,
//! makes the INDEX-th of its tasks (a point evaluation into the store, or a study run into
//! its folder) exactly as the driver would, and writes its result atomically.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::calibrate::objective::Simulated;
use crate::calibrate::point;
use crate::calibrate::solve::keyed_bed;
use crate::calibrate::space::Space;
use crate::calibrate::store::{Store, store_simulated};
use crate::config::calibration::{Calibration, SimulationSpec};
use crate::config::study::StudyFile;
use crate::study::{Run, StudyEvent, simulate_and_analyze};

/// What one task makes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum TaskSpec {
    /// Point `point` of a calibration at unit-cube point `unit`, from the bed filled with
    /// `bed_seed`, into the store under `key`.
    Point {
        /// The calibration file (absolute).
        calibration: PathBuf,
        /// Its name (a file with another one is refused).
        name: String,
        /// The settled-bed cache (absolute).
        cache: PathBuf,
        /// The evaluation store (absolute).
        store: PathBuf,
        /// The operating point's index.
        point: usize,
        /// The unit-cube point.
        unit: Vec<f64>,
        /// The fill seed of the bed.
        bed_seed: u64,
        /// The store key the driver computed.
        key: String,
    },
    /// One run of a study, simulated and analysed into `dir`.
    StudyRun {
        /// The study file (absolute).
        study: PathBuf,
        /// The settled-bed cache (absolute).
        cache: PathBuf,
        /// The run's folder (absolute).
        dir: PathBuf,
        /// The run.
        run: Run,
    },
}

/// A job file: the tasks of one job array, by array index.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct JobFile {
    /// Task `i` is array index `i`.
    pub tasks: Vec<TaskSpec>,
}

/// Why a task made nothing.
#[derive(Debug, thiserror::Error)]
pub enum TaskError {
    /// The job file, the index or the files it names are wrong (exit 2).
    #[error("{0}")]
    BadInput(String),
    /// The simulation failed (exit 1).
    #[error("{0}")]
    Failed(String),
    /// Its result could not be written into the store (exit [`EXIT_WRITE`], or
    /// [`EXIT_DISK_FULL`] when the disk or quota is full): the driver stops as a local run
    /// stops at a failed write, rather than scoring the point as a failed run.
    #[error("{message}")]
    Write {
        /// What failed, naming the file.
        message: String,
        /// The disk or the quota is full.
        disk_full: bool,
    },
}

/// Exit code of a task whose result could not be written (sysexits' EX_IOERR).
pub const EXIT_WRITE: i32 = 74;
/// Exit code of a task whose result could not be written because the disk or quota is full.
pub const EXIT_DISK_FULL: i32 = 75;

/// `run` with its material file, when it names one, made absolute (the task may run in
/// another folder; the scenario a run is given names it absolute anyway).
pub fn absolute_material(mut run: Run) -> Run {
    let p = Path::new(&run.material);
    if p.is_relative() && p.exists() {
        run.material = super::absolute(p).display().to_string();
    }
    run
}

/// Makes task `index` of `job_file`; `say` gets the lines for the task's log.
pub fn run_task(
    job_file: &Path,
    index: usize,
    say: &mut dyn FnMut(String),
) -> Result<(), TaskError> {
    let bad = TaskError::BadInput;
    let text = std::fs::read_to_string(job_file).map_err(|e| {
        bad(format!(
            "{}: cannot read the job file: {e}",
            job_file.display()
        ))
    })?;
    let job: JobFile = serde_json::from_str(&text).map_err(|e| {
        bad(format!(
            "{}: not a drumcal job file: {e}",
            job_file.display()
        ))
    })?;
    let n = job.tasks.len();
    let spec = job.tasks.into_iter().nth(index).ok_or_else(|| {
        bad(format!(
            "{}: task index {index} out of range: the file has {n} tasks (0 to {})",
            job_file.display(),
            n.saturating_sub(1)
        ))
    })?;
    match spec {
        TaskSpec::Point {
            calibration,
            name,
            cache,
            store,
            point,
            unit,
            bed_seed,
            key,
        } => point_task(
            &calibration,
            &name,
            &cache,
            &store,
            point,
            &unit,
            bed_seed,
            &key,
            say,
        ),
        TaskSpec::StudyRun {
            study,
            cache,
            dir,
            run,
        } => {
            let file = StudyFile::load(&study).map_err(|e| bad(e.to_string()))?;
            say(format!("study run {} into {}", run.name, dir.display()));
            // The simulated time every tenth of the run, for `tail -f` of the task's log.
            let (mut duration, mut next) = (0.0, 0.0);
            simulate_and_analyze(&run, &dir, &file, &cache, &mut |e| match e {
                StudyEvent::Line(l) => say(l),
                StudyEvent::Analyzed { files, .. } => {
                    say(format!("analysed: {} files", files.len()))
                }
                StudyEvent::Simulation(crate::simulation::Event::Running {
                    duration: d,
                    from_s,
                    ..
                }) => {
                    duration = d;
                    next = from_s;
                }
                StudyEvent::Simulation(crate::simulation::Event::Step { t, .. })
                    if duration > 0.0 && t >= next =>
                {
                    say(format!("simulated {t:.1} of {duration:.1} s"));
                    next = t + duration / 10.0;
                }
                StudyEvent::Simulation(crate::simulation::Event::Resuming { t, .. }) => {
                    say(format!("continuing its checkpoint at {t:.1} s"))
                }
                StudyEvent::Simulation(crate::simulation::Event::Note(n)) => say(n.to_string()),
                StudyEvent::Simulation(_) => {}
            })
            .map_err(|e| TaskError::Failed(format!("run {}: {e}", run.name)))
        }
    }
}

#[allow(clippy::too_many_arguments)]
fn point_task(
    calibration: &Path,
    name: &str,
    cache: &Path,
    store: &Path,
    i: usize,
    unit: &[f64],
    bed_seed: u64,
    key: &str,
    say: &mut dyn FnMut(String),
) -> Result<(), TaskError> {
    let bad = TaskError::BadInput;
    let cal = Calibration::load(calibration).map_err(|e| bad(e.to_string()))?;
    if cal.name != name {
        return Err(bad(format!(
            "{}: its calibration is now named {:?}, the job's {name:?}: the file changed since \
             the job was submitted",
            calibration.display(),
            cal.name
        )));
    }
    let p = cal.points.get(i).ok_or_else(|| {
        bad(format!(
            "{}: no operating point {} (it has {}): the file changed since the job was submitted",
            calibration.display(),
            i + 1,
            cal.points.len()
        ))
    })?;
    // The bed set's filling (the driver settled it into the shared cache).
    let sim = SimulationSpec {
        seed: bed_seed,
        ..cal.simulation.clone()
    };
    let (bed, bed_key) =
        keyed_bed(&cal, p, &sim, cache).map_err(|e| TaskError::Failed(e.to_string()))?;
    let rolling = match point::warm_lead(p, &sim) {
        Some(_) if sim.warm_start => Some(
            point::rolling(p, &cal.material, &sim, &bed, Some(cache))
                .map_err(|e| TaskError::Failed(e.to_string()))?,
        ),
        _ => None,
    };
    let space = Space {
        parameters: cal.parameters.clone(),
    };
    let values = space.values(unit);
    let material = space.material(&cal.material, &values);
    let parameters: BTreeMap<String, f64> = space
        .parameters
        .iter()
        .map(|p| p.name().to_string())
        .zip(values.iter().copied())
        .collect();
    let computed = Store::key(p, &material, &cal.simulation, &bed_key);
    if computed != key {
        return Err(bad(format!(
            "{}: point {} computes store key {computed}, the job's {key}: the calibration, its \
             material or the bed cache {} changed since the job was submitted",
            calibration.display(),
            p.name,
            cache.display()
        )));
    }
    let store = Store::attach(store).map_err(|e| TaskError::Failed(e.to_string()))?;
    if store.get(key).is_some() {
        say(format!(
            "point {} at {parameters:?}: already stored ({key})",
            p.name
        ));
        return Ok(());
    }
    say(format!("point {} at {parameters:?} -> {key}", p.name));
    let result = point::simulate_from(
        p,
        &cal.material,
        &material,
        &bed,
        rolling.as_ref(),
        &cal.simulation,
        None,
    );
    let mut sim = Simulated {
        result,
        reused: false,
        note: None,
    };
    let settings = Store::settings(p, &cal.material, &cal.parameters, &cal.simulation);
    store_simulated(&store, key.to_string(), p, settings, &parameters, &mut sim).map_err(|e| {
        TaskError::Write {
            message: e.to_string(),
            disk_full: e.is_disk_full(),
        }
    })?;
    match (&sim.result.angle_deg, &sim.result.error) {
        (_, Some(e)) => say(format!(
            "stored a failed point (scored with the penalty): {e}"
        )),
        (Some(a), None) => say(format!(
            "stored: angle {a:.3} deg in {:.1} s",
            sim.result.wall_s
        )),
        (None, None) => say("stored".into()),
    }
    Ok(())
}
