//! A study's grid run: every grid point checked before anything is simulated, the selected
//! runs simulated and analysed into their folders (those already complete skipped), then the
//! study-level tables and plots from every finished run of the grid.

use std::path::{Path, PathBuf};

use super::grid::{Run, complete, scenario_text, summary_markdown, write_csv};
use crate::analysis::run::{AnalysisSummary, AnalyzeOptions, analyze_run};
use crate::analysis::{PorosityReport, StudyPoint, study_plots};
use crate::config::material::MaterialFile;
use crate::config::scenario::{Scenario, ScenarioFile};
use crate::config::short;
use crate::config::study::StudyFile;
use crate::simulation::{self, CHECKPOINT_INTERVAL_S, Outcome, SimulateOptions, simulate};

/// Which part of the grid to run now, and where.
#[derive(Clone, Debug, Default)]
pub struct StudyOptions {
    /// Results folder; the study writes OUT/NAME/.
    pub out: PathBuf,
    /// Settled-bed cache folder.
    pub cache: PathBuf,
    /// Only these materials (as the study file names them; empty: all).
    pub moisture: Vec<String>,
    /// Only these fill levels (empty: all).
    pub fill: Vec<f64>,
    /// Only these speeds, rpm (empty: all).
    pub rpm: Vec<f64>,
    /// Only these drum configurations (empty: all).
    pub geometry: Vec<String>,
}

/// What a study reports while it works.
pub enum StudyEvent<'a> {
    /// A line for the user (the plan, which run starts, what was skipped or failed).
    Line(String),
    /// Progress of the run being simulated.
    Simulation(simulation::Event<'a>),
    /// A run was analysed.
    Analyzed {
        /// The analysis.
        summary: &'a AnalysisSummary,
        /// The files it wrote.
        files: &'a [PathBuf],
    },
}

/// Errors of a study.
#[derive(Debug, thiserror::Error)]
pub enum StudyError {
    /// The study file, a value in it or the selection is impossible (the message names them).
    #[error("{0}")]
    BadInput(String),
    /// Writing into the study folder failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A finished run's analysis is unreadable, or the plots failed.
    #[error("{0}")]
    Failed(String),
    /// Runs failed (each named with its error); the tables of the others are written.
    #[error("{} {} failed: {}", .0.len(), if .0.len() == 1 { "run" } else { "runs" }, .0.join("; "))]
    RunsFailed(Vec<String>),
}

impl StudyError {
    /// Whether the error is the user's input.
    pub fn is_bad_input(&self) -> bool {
        matches!(self, StudyError::BadInput(_))
    }
}

fn keep<T: PartialEq>(only: &[T], v: &T) -> bool {
    only.is_empty() || only.contains(v)
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> StudyError + '_ {
    move |source| StudyError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// An executor that simulates and analyses runs outside this process (a Slurm cluster).
pub trait RemoteRuns {
    /// Simulates and analyses each `(run, its folder)` and returns once each is complete or
    /// has failed for good: the failures, by run name, with why.
    fn run(&self, runs: Vec<(Run, PathBuf)>) -> std::collections::HashMap<String, String>;
}

/// Runs the study in `path` (read as `file`) with `opts`: checks the whole grid, simulates
/// and analyses the selected runs not yet complete, writes the study's tables and plots.
pub fn run_study(
    path: &Path,
    file: &StudyFile,
    opts: &StudyOptions,
    progress: &mut dyn FnMut(StudyEvent),
) -> Result<(), StudyError> {
    run_study_with(path, file, opts, None, progress)
}

/// [`run_study`], the runs to simulate handed to `remote` (a Slurm cluster) when given, all
/// at once, before the study's own pass finds them complete.
pub fn run_study_with(
    path: &Path,
    file: &StudyFile,
    opts: &StudyOptions,
    remote: Option<&dyn RemoteRuns>,
    progress: &mut dyn FnMut(StudyEvent),
) -> Result<(), StudyError> {
    let fname = path.display().to_string();
    let bad = StudyError::BadInput;
    let name = file.name.clone().unwrap_or_else(|| {
        path.file_stem()
            .map_or("study".into(), |s| s.to_string_lossy().into_owned())
    });
    let dir = opts.out.join(&name);
    // A file where a folder must be: named, instead of the system's "Not a directory".
    for d in [&opts.out, &dir] {
        if d.exists() && !d.is_dir() {
            return Err(bad(format!(
                "--out {}: {} is a file, not a folder; give --out a folder",
                opts.out.display(),
                d.display()
            )));
        }
    }
    // An empty list in the file leaves no grid at all (not the flags' selection).
    for (key, empty, example) in [
        ("moisture", file.moisture.is_empty(), "moisture = [\"dry\"]"),
        ("fill", file.fill.is_empty(), "fill = [0.10]"),
        ("rpm", file.rpm.is_empty(), "rpm = [5.0]"),
        (
            "geometry",
            file.geometry.is_empty(),
            "geometry = [\"0L+0I\"]",
        ),
    ] {
        if empty {
            return Err(bad(format!(
                "{fname}: {key} = [] leaves the grid empty; give at least one value (e.g. \
                 {example}) or leave {key} out for the default"
            )));
        }
    }
    // A material file is found relative to the study file (or, as before, to the current
    // folder); a name is a built-in material.
    let study_dir = path.parent().unwrap_or(Path::new("."));
    let located = |m: &String| {
        let p = Path::new(m);
        let beside = study_dir.join(p);
        if p.is_relative() && m.ends_with(".toml") && (beside.exists() || !p.exists()) {
            beside.display().to_string()
        } else {
            m.clone()
        }
    };
    // The whole grid (its finished runs make the study's tables and plots), and which of
    // it the options select to run now.
    let mut grid = Vec::new();
    for given in &file.moisture {
        let m = located(given);
        let mat = MaterialFile::resolve(&m).map_err(|e| {
            // A file that failed names itself; a name that is not a shipped material is this
            // file's value.
            let why = if e.file.starts_with('<') {
                e.message
            } else {
                e.to_string()
            };
            bad(format!("{fname}: moisture {given:?}: {why}"))
        })?;
        for &f in &file.fill {
            for &r in &file.rpm {
                for g in &file.geometry {
                    let selected = keep(&opts.moisture, given)
                        && keep(&opts.fill, &f)
                        && keep(&opts.rpm, &r)
                        && keep(&opts.geometry, g);
                    let run = Run {
                        name: format!("{g}_{}_F{}_{}rpm", mat.name, short(f * 100.0), short(r)),
                        material: m.clone(),
                        moisture_percent: mat.moisture_percent,
                        fill: f,
                        rpm: r,
                        geometry: g.clone(),
                    };
                    grid.push((run, selected));
                }
            }
        }
    }
    let all: Vec<&Run> = grid.iter().map(|(r, _)| r).collect();
    let runs: Vec<&Run> = grid.iter().filter(|(_, s)| *s).map(|(r, _)| r).collect();
    if runs.is_empty() {
        return Err(bad(format!(
            "{fname}: the selection leaves no run; check --moisture/--fill/--rpm/--geometry"
        )));
    }
    // Every grid point gets its own folder, and every run's scenario is valid, before
    // anything is simulated (a bad value would otherwise show only when its turn came).
    let mut plans = Vec::new();
    for (k, r) in all.iter().enumerate() {
        if let Some(q) = all[..k].iter().find(|q| q.name == r.name) {
            return Err(bad(format!(
                "{fname}: two grid points share the run folder {}: (moisture {:?}, fill {}, \
                 rpm {}) and (moisture {:?}, fill {}, rpm {}); give values that differ in \
                 their first four decimals of percent or rpm, and materials with different \
                 names",
                r.name, q.material, q.fill, q.rpm, r.material, r.fill, r.rpm
            )));
        }
        let plan = scenario_of(r, file).map_err(|e| {
            bad(format!(
                "{fname}: the run (moisture {:?}, fill {}, rpm {}, geometry {:?}) is \
                 impossible: {e}",
                r.material, r.fill, r.rpm, r.geometry
            ))
        })?;
        let (steps, _) = simulation::cost(&plan);
        if !(steps.is_finite() && steps <= simulation::MAX_STEPS) {
            return Err(bad(format!(
                "{fname}: revolutions = {}: the run {} would take {steps:.2e} steps, more \
                 than the {:.0e} a run may take; give fewer revolutions",
                file.revolutions,
                r.name,
                simulation::MAX_STEPS
            )));
        }
        plans.push(plan);
    }
    // What will be simulated, before the first run starts.
    let todo: Vec<usize> = (0..all.len())
        .filter(|&k| grid[k].1 && !complete(&dir.join(&all[k].name), all[k], file))
        .collect();
    progress(StudyEvent::Line(format!(
        "study {name}: {} runs in the grid, {} selected, {} to simulate{}",
        all.len(),
        runs.len(),
        todo.len(),
        if todo.is_empty() { "" } else { ":" }
    )));
    for &k in &todo {
        progress(StudyEvent::Line(format!(
            "  {}: {}",
            all[k].name,
            plans[k].plan()
        )));
    }
    let wall: f64 = todo.iter().map(|&k| simulation::cost(&plans[k]).1).sum();
    if wall > 86_400.0 {
        progress(StudyEvent::Line(format!(
            "warning: the runs to simulate are expected to take about {} of wall time (at \
             {:.0e} particle-steps/s, one core's rate); going on",
            simulation::human_duration(wall),
            simulation::COST_RATE
        )));
    }
    std::fs::create_dir_all(&dir).map_err(|e| {
        bad(format!(
            "cannot create the study folder {}: {e}; give --out a folder you can write",
            dir.display()
        ))
    })?;
    // One study per folder for the whole study; its runs' folders are inside it.
    let _lock = crate::output::safe::FolderLock::acquire(&dir, &format!("study {fname}"))
        .map_err(|e| bad(e.to_string()))?;
    crate::output::safe::sweep_temporaries(&dir);
    let t0 = std::time::Instant::now();
    let mut failed = Vec::new();
    let mut simulated = 0usize;
    // Runs the remote executor could not make: failed, not simulated here.
    let remote_failed = match remote {
        Some(x) if !todo.is_empty() => x.run(
            todo.iter()
                .map(|&k| (all[k].clone(), dir.join(&all[k].name)))
                .collect(),
        ),
        _ => Default::default(),
    };
    for (k, r) in runs.iter().enumerate() {
        let rd = dir.join(&r.name);
        if let Some(why) = remote_failed.get(&r.name) {
            progress(StudyEvent::Line(format!("run {}: failed: {why}", r.name)));
            failed.push(format!("{}: {why}", r.name));
            continue;
        }
        if complete(&rd, r, file) {
            progress(StudyEvent::Line(format!(
                "run {}/{}: {} complete, skipped",
                k + 1,
                runs.len(),
                r.name
            )));
            continue;
        }
        if rd.join("analysis.json").exists() {
            let why = if crate::drum::session::finished(&rd) {
                "its scenario.toml differs from this study's (changed inputs): simulating it \
                 again"
            } else {
                "its simulation did not finish: continuing it"
            };
            progress(StudyEvent::Line(format!("run {}: {why}", r.name)));
        }
        let elapsed = t0.elapsed().as_secs_f64();
        let left = runs[k..]
            .iter()
            .filter(|q| !complete(&dir.join(&q.name), q, file))
            .count();
        let eta = if simulated > 0 {
            format!(
                ", ETA {:.0} min",
                elapsed / simulated as f64 * left as f64 / 60.0
            )
        } else {
            String::new()
        };
        progress(StudyEvent::Line(format!(
            "run {}/{}: {} ({elapsed:.0} s so far{eta})",
            k + 1,
            runs.len(),
            r.name,
        )));
        simulated += 1;
        if let Err(e) = simulate_and_analyze(r, &rd, file, &opts.cache, progress) {
            progress(StudyEvent::Line(format!("run {}: failed: {e}", r.name)));
            failed.push(format!("{}: {e}", r.name));
        }
    }
    // The study's tables and plots: every finished run of the grid, selected now or not.
    let mut points = Vec::new();
    for &r in &all {
        let rd = dir.join(&r.name);
        if !complete(&rd, r, file) {
            continue;
        }
        let done = rd.join("analysis.json");
        let s: AnalysisSummary = std::fs::read_to_string(&done)
            .ok()
            .and_then(|t| serde_json::from_str(&t).ok())
            .ok_or_else(|| StudyError::Failed(format!("{}: unreadable", done.display())))?;
        // A run whose series cannot be read draws no curve in the eps_s figure; the rest of
        // the report is still written, and the study fails at the end, naming it.
        let eps_s = PorosityReport::read_eps_s_csv(&rd.join("analysis/porosity_eps_s.csv"))
            .unwrap_or_else(|e| {
                let why = format!("{e}; run `drumcal analyze {}` again", rd.display());
                progress(StudyEvent::Line(format!("run {}: {why}", r.name)));
                failed.push(format!("{}: {why}", r.name));
                Vec::new()
            });
        let mut dist = [0.0; 10];
        for (d, v) in dist.iter_mut().zip(&s.porosity_distribution) {
            *d = *v;
        }
        points.push((
            r,
            StudyPoint {
                geometry: r.geometry.clone(),
                moisture_percent: r.moisture_percent,
                fill_percent: r.fill * 100.0,
                rpm: r.rpm,
                tau_n: s.tau_n,
                porosity_mean: s.porosity_mean,
                distribution: dist,
                eps_s,
            },
            s,
        ));
    }
    if !points.is_empty() {
        let sp: Vec<StudyPoint> = points.iter().map(|p| p.1.clone()).collect();
        let files = study_plots(&sp, &dir).map_err(|e| StudyError::Failed(e.to_string()))?;
        let md = summary_markdown(&name, &points);
        let summary = dir.join("summary.md");
        crate::output::safe::write_atomic(&summary, md.as_bytes())
            .map_err(|e| io(&summary)(e.into()))?;
        let csv = dir.join("summary.csv");
        write_csv(&csv, &points)
            .map_err(|e| StudyError::Failed(format!("{}: {e}", csv.display())))?;
        progress(StudyEvent::Line(format!(
            "study {name}: {} finished runs of {} in the grid ({} run now) in {:.0} s; wrote \
             {}/summary.md, summary.csv and {} plots",
            points.len(),
            all.len(),
            runs.len(),
            t0.elapsed().as_secs_f64(),
            dir.display(),
            files.len()
        )));
    }
    if failed.is_empty() {
        Ok(())
    } else {
        Err(StudyError::RunsFailed(failed))
    }
}

/// Run `r`'s scenario, as its `scenario.toml` will say.
fn scenario_of(r: &Run, file: &StudyFile) -> Result<Scenario, crate::config::ConfigError> {
    let text = scenario_text(r, file);
    let label = "its scenario";
    crate::config::parse_toml::<ScenarioFile>(&text, label)
        .and_then(|f| f.resolve(label, Path::new(".")))
}

/// Simulates run `r` into `rd` (continuing its checkpoint when the folder holds the same
/// scenario) and analyses it: one run of a study, as a task of a job array runs it.
pub fn simulate_and_analyze(
    r: &Run,
    rd: &Path,
    file: &StudyFile,
    cache: &Path,
    progress: &mut dyn FnMut(StudyEvent),
) -> Result<(), String> {
    std::fs::create_dir_all(rd).map_err(|e| format!("{}: {e}", rd.display()))?;
    let scenario = rd.join("scenario.toml");
    let text = scenario_text(r, file);
    // Whether the folder holds this scenario already (then its checkpoint may continue).
    let same = std::fs::read_to_string(&scenario).is_ok_and(|t| t == text);
    crate::output::safe::write_atomic(&scenario, text.as_bytes()).map_err(|e| e.to_string())?;
    let s = Scenario::load(Some(&scenario), &Default::default()).map_err(|e| e.to_string())?;
    progress(StudyEvent::Line(format!("simulate: {}", s.plan())));
    // A checkpoint is resumed only for the same scenario (simulate refuses another's).
    let opts = SimulateOptions {
        out: rd.to_path_buf(),
        cache: cache.to_path_buf(),
        resume: same && rd.join("checkpoint.json").exists(),
        checkpoint_interval: CHECKPOINT_INTERVAL_S,
    };
    let outcome = simulate(&s, &opts, &mut |e| progress(StudyEvent::Simulation(e)))
        .map_err(|e| e.to_string())?;
    match &outcome {
        Outcome::AlreadyComplete => progress(StudyEvent::Line(format!(
            "the run in {} is complete (its summary.json has these inputs and no error): \
             nothing to resume",
            rd.display()
        ))),
        Outcome::Ran(report) => progress(StudyEvent::Line(simulation::report_line(report, rd))),
    }
    if let Outcome::Ran(report) = &outcome {
        if let Some(e) = &report.error {
            return Err(format!(
                "{e} (outputs up to the failure are in {})",
                rd.display()
            ));
        }
    }
    if matches!(outcome, Outcome::Ran(_)) || !rd.join("analysis.json").exists() {
        let (summary, files) =
            analyze_run(rd, &AnalyzeOptions::default()).map_err(|e| e.to_string())?;
        progress(StudyEvent::Analyzed {
            summary: &summary,
            files: &files,
        });
    }
    Ok(())
}
