//! `drumcal simulate [SCENARIO] [--out DIR] [overrides]`

use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use serde::Serialize;

use super::CliError;
use crate::analysis::record::{SampleHeader, SampleWriter, drum_info};
use crate::config::ConfigError;
use crate::config::scenario::{Scenario, ScenarioFile};
use crate::drum::outputs::{Frames, VtkSnapshots};
use crate::drum::run::{Checkpointing, Observer, RunCheckpoint, RunReport, TimeSeries, run};
use crate::drum::{drum_world, fill};
use crate::render::FrontView;

/// Common scenario fields that flags can set or override.
#[derive(Debug, Args, Clone, Default)]
pub struct ScenarioFlags {
    /// Drum configuration: 0L+0I, 10L+0I, 10L+1I or 10L+4I.
    #[arg(long)]
    pub drum: Option<String>,
    /// Material: dry, wet, or a material TOML file.
    #[arg(long)]
    pub material: Option<String>,
    /// Fill level (bulk volume / drum volume, e.g. 0.10).
    #[arg(long, conflicts_with = "particles")]
    pub fill: Option<f64>,
    /// Explicit particle count.
    #[arg(long)]
    pub particles: Option<usize>,
    /// Drum speed, rpm.
    #[arg(long)]
    pub rpm: Option<f64>,
    /// Run length in revolutions.
    #[arg(long, conflicts_with = "seconds")]
    pub revolutions: Option<f64>,
    /// Run length in seconds.
    #[arg(long)]
    pub seconds: Option<f64>,
    /// Filling seed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Time step, s (default automatic).
    #[arg(long)]
    pub dt: Option<f64>,
    /// Simulation Young's modulus of particles and walls, Pa (default: the material's).
    #[arg(long)]
    pub youngs_modulus: Option<f64>,
}

impl ScenarioFlags {
    /// Applies the flags on top of a scenario file.
    pub fn apply(&self, f: &mut ScenarioFile) {
        if let Some(d) = &self.drum {
            f.drum = crate::config::drum::DrumSpec::named(d).over(&f.drum);
        }
        if let Some(m) = &self.material {
            f.material.name = m.clone();
        }
        if let Some(x) = self.fill {
            f.operating.fill = Some(x);
            f.operating.particles = None;
        }
        if let Some(n) = self.particles {
            f.operating.particles = Some(n);
            f.operating.fill = None;
        }
        if let Some(r) = self.rpm {
            f.operating.rpm = Some(r);
        }
        if let Some(r) = self.revolutions {
            f.run.revolutions = Some(r);
            f.run.seconds = None;
        }
        if let Some(s) = self.seconds {
            f.run.seconds = Some(s);
            f.run.revolutions = None;
        }
        if let Some(s) = self.seed {
            f.run.seed = Some(s);
        }
        if let Some(dt) = self.dt {
            f.run.dt = Some(dt);
        }
        if let Some(e) = self.youngs_modulus {
            f.material.youngs_modulus = Some(e);
        }
    }
}

/// Arguments of `simulate`.
#[derive(Debug, Args)]
pub struct SimulateArgs {
    /// Scenario TOML file (optional when the flags give drum, fill and rpm).
    pub scenario: Option<PathBuf>,
    /// Output folder (default results/simulate-DRUM-RPMrpm, e.g. results/simulate-10L+1I-5rpm).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Folder of the settled-bed cache.
    #[arg(long, default_value = "results/cache")]
    pub cache: PathBuf,
    /// Continue an interrupted run from DIR/checkpoint.json (written every
    /// --checkpoint-interval simulated seconds).
    #[arg(long)]
    pub resume: bool,
    /// Simulated seconds between checkpoints.
    #[arg(long, default_value_t = 0.5)]
    pub checkpoint_interval: f64,
    /// Run `analyze` on the finished run (needs particle samples).
    #[arg(long)]
    pub analyze: bool,
    /// Wall seconds between progress lines when stderr is not a terminal (a log file, a
    /// batch job), where the progress bar is not drawn.
    #[arg(long, default_value_t = PROGRESS_INTERVAL_S)]
    pub progress_interval: f64,
    /// Scenario overrides.
    #[command(flatten)]
    pub flags: ScenarioFlags,
}

/// Loads the scenario file (if any), applies the flags and validates.
pub fn scenario(path: Option<&Path>, flags: &ScenarioFlags) -> Result<Scenario, ConfigError> {
    let (mut file, name, dir) = match path {
        Some(p) => (
            ScenarioFile::load(p)?,
            p.display().to_string(),
            p.parent().map(Path::to_path_buf).unwrap_or_default(),
        ),
        None => (
            ScenarioFile::default(),
            "<command line>".to_string(),
            PathBuf::from("."),
        ),
    };
    flags.apply(&mut file);
    file.resolve(&name, &dir)
}

#[derive(Serialize)]
struct Summary<'a> {
    /// The inputs' hash (`--resume` of a complete run does nothing).
    run_key: &'a str,
    /// The run reached its end without error (a resumed run: its whole length).
    complete: bool,
    /// Where this invocation took the run up (`--resume`); `steps`, `simulated_s` and
    /// `wall_s` below are then this invocation's part.
    #[serde(skip_serializing_if = "Option::is_none")]
    resumed_from_s: Option<f64>,
    /// Steps of the whole run, from t = 0.
    total_steps: u64,
    /// Simulated seconds of the whole run.
    total_simulated_s: f64,
    /// Particle samples in `samples.bin` (`analyze` checks the file against it).
    #[serde(skip_serializing_if = "Option::is_none")]
    particle_samples: Option<u64>,
    drum: &'a str,
    material: &'a str,
    fill: Option<f64>,
    rpm: f64,
    seed: u64,
    settle_time_s: f64,
    /// Direct surface angle (plain drums) over the second half of the run.
    surface_angle_deg: Option<crate::drum::run::WindowStats>,
    #[serde(flatten)]
    report: &'a RunReport,
}

/// A spinner for settling, then a bar over the run's steps.
pub fn progress_bar(steps: u64) -> ProgressBar {
    let pb = ProgressBar::new(steps);
    pb.set_style(
        ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {wide_bar} {percent}% {msg} ETA {eta}",
        )
        .expect("valid template"),
    );
    pb
}

/// Progress as lines on stderr, at most one per `interval` of wall time, for when the bar is
/// hidden (stderr not a terminal): a log shows how far a long run is.
pub struct ProgressLog {
    interval: std::time::Duration,
    last: std::time::Instant,
}

impl ProgressLog {
    /// Lines every `interval_s` wall seconds (the first after one interval); none when `bar`
    /// is drawn.
    pub fn new(bar: &ProgressBar, interval_s: f64) -> Option<ProgressLog> {
        bar.is_hidden().then(|| ProgressLog {
            interval: std::time::Duration::from_secs_f64(interval_s),
            last: std::time::Instant::now(),
        })
    }

    /// Prints `line()` if an interval has passed since the last line.
    pub fn say(&mut self, line: impl FnOnce() -> String) {
        if self.last.elapsed() >= self.interval {
            self.last = std::time::Instant::now();
            eprintln!("{}", line());
        }
    }
}

/// Wall seconds between progress lines when stderr is not a terminal, unless
/// `--progress-interval` says otherwise.
pub const PROGRESS_INTERVAL_S: f64 = 30.0;

/// Fills (or loads the cached bed), reporting settling progress on a spinner, or as lines
/// every [`PROGRESS_INTERVAL_S`] when stderr is not a terminal.
pub fn settled(s: &Scenario, cache: &Path) -> Result<fill::SettledBed, CliError> {
    settled_logging(s, cache, PROGRESS_INTERVAL_S)
}

/// [`settled`], with lines every `log_interval_s` when stderr is not a terminal.
pub fn settled_logging(
    s: &Scenario,
    cache: &Path,
    log_interval_s: f64,
) -> Result<fill::SettledBed, CliError> {
    let pb = ProgressBar::new_spinner();
    let mut log = ProgressLog::new(&pb, log_interval_s);
    let bed = fill::settled_bed(
        &s.geometry,
        &s.material,
        s.particles,
        s.seed,
        s.dt,
        Some(cache),
        |t| {
            let msg = format!("settling {} particles: t = {t:.2} s", s.particles);
            if let Some(log) = log.as_mut() {
                log.say(|| msg.clone());
            }
            pb.set_message(msg);
            pb.tick();
        },
    )
    .map_err(|e| CliError::Failed(e.to_string()))?;
    pb.finish_and_clear();
    Ok(bed)
}

/// `analyze` on the run in `out`, with its defaults.
fn analyze_run(out: &Path) -> Result<(), CliError> {
    super::analyze::run_command(super::analyze::AnalyzeArgs {
        run: out.to_path_buf(),
        json: false,
        seed: 1,
        threshold: crate::analysis::ZoneRule::default().threshold,
    })
}

/// `out/summary.json`, if readable.
fn summary_of(out: &Path) -> Option<serde_json::Value> {
    std::fs::read(out.join("summary.json"))
        .ok()
        .and_then(|b| serde_json::from_slice(&b).ok())
}

/// Whether `out/summary.json` is that of a finished run of the inputs `key`.
fn completed(out: &Path, key: &str) -> bool {
    summary_of(out)
        .is_some_and(|v| v["run_key"] == key && v["error"].is_null() && v["complete"] == true)
}

/// Whether the run in `out` reached its end without error (its `summary.json` says so; one
/// written before `complete` existed counts when it has no error).
pub fn finished(out: &Path) -> bool {
    summary_of(out).is_some_and(|v| v["error"].is_null() && v["complete"] != false)
}

/// Removes `out/analysis.json` and the files of `out/analysis/`: they describe another run,
/// or a shorter part of this one.
fn clear_analysis(out: &Path) -> std::io::Result<()> {
    remove_if_there(&out.join("analysis.json"))?;
    for f in crate::analysis::run::ANALYSIS_FILES {
        remove_if_there(&out.join("analysis").join(f))?;
    }
    // The folder too, when nothing else is in it (an error only says it is not empty).
    let _ = std::fs::remove_dir(out.join("analysis"));
    Ok(())
}

fn remove_if_there(p: &Path) -> std::io::Result<()> {
    match std::fs::remove_file(p) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(e),
        _ => Ok(()),
    }
}

/// Removes the files a run writes into `out` (only those: the folder may hold others).
fn clear_run_outputs(out: &Path) -> std::io::Result<()> {
    let files = [
        "checkpoint.json",
        "checkpoint.json.tmp",
        "summary.json",
        "timeseries.csv",
        "samples.json",
        "samples.bin",
    ];
    for f in files {
        remove_if_there(&out.join(f))?;
    }
    clear_analysis(out)?;
    // Numbered snapshots and frames, and their collections.
    let ours = |name: &str| {
        let numbered = |prefix: &str, ext: &[&str]| {
            name.strip_prefix(prefix).is_some_and(|rest| {
                rest.split_once('.').is_some_and(|(n, e)| {
                    !n.is_empty() && n.bytes().all(|b| b.is_ascii_digit()) && ext.contains(&e)
                })
            })
        };
        numbered("particles_", &["vtp"])
            || numbered("walls_", &["vtp"])
            || numbered("frame_", &["png", "json"])
            || name == "particles.pvd"
            || name == "walls.pvd"
    };
    for sub in ["vtk", "frames"] {
        let Ok(entries) = std::fs::read_dir(out.join(sub)) else {
            continue;
        };
        for e in entries.flatten() {
            if e.file_name().to_str().is_some_and(ours) {
                remove_if_there(&e.path())?;
            }
        }
    }
    Ok(())
}

/// Runs the command.
pub fn run_command(args: SimulateArgs) -> Result<(), CliError> {
    let s = scenario(args.scenario.as_deref(), &args.flags)
        .map_err(|e| CliError::BadInput(e.into()))?;
    if !(args.checkpoint_interval.is_finite() && args.checkpoint_interval > 0.0) {
        return Err(CliError::BadInput(anyhow::anyhow!(
            "--checkpoint-interval {} s must be positive",
            args.checkpoint_interval
        )));
    }
    if !(args.progress_interval.is_finite() && args.progress_interval >= 0.0) {
        return Err(CliError::BadInput(anyhow::anyhow!(
            "--progress-interval {} s must be a number of seconds, 0 or more",
            args.progress_interval
        )));
    }
    if args.analyze && s.output.sample_interval.unwrap_or(s.rpm) <= 0.0 {
        return Err(CliError::BadInput(anyhow::anyhow!(
            "--analyze needs the particle samples, and this run takes none ({}): set \
             [output] sample_interval > 0 (s), or leave it out in a turning drum",
            match s.output.sample_interval {
                Some(v) => format!("[output] sample_interval = {v}"),
                None => format!("rpm = {}", s.rpm),
            }
        )));
    }
    let revolutions = s.duration * s.rpm / 60.0;
    if args.analyze && revolutions < 2.0 - 1e-9 {
        return Err(CliError::BadInput(anyhow::anyhow!(
            "--analyze needs at least 2 drum revolutions (the porosity is averaged over the \
             2nd), and this run is {revolutions:.3} revolutions: lengthen it (e.g. \
             --revolutions 2)"
        )));
    }
    let out = args.out.clone().unwrap_or_else(|| {
        PathBuf::from(format!("results/simulate-{}-{}rpm", s.geometry.name, s.rpm))
    });
    std::fs::create_dir_all(&out)
        .with_context(|| format!("cannot create the output folder {}", out.display()))
        .map_err(CliError::Other)?;
    let bed = settled_logging(&s, &args.cache, args.progress_interval)?;
    let mut world = drum_world(&s.geometry, &s.material, &bed, s.rpm, s.dt)
        .map_err(|e| CliError::Failed(e.to_string()))?;
    let io = |e: std::io::Error| {
        CliError::Other(anyhow::Error::new(e).context(format!("writing into {}", out.display())))
    };
    // The run's identity: the bed and everything that changes the trajectory or the outputs.
    let key = format!(
        "{:016x}",
        fill::stable_hash(
            format!(
                "{}|{}|{}|{}|{:?}",
                fill::bed_key(&s.geometry, &s.material, s.particles, s.seed, s.dt),
                s.rpm.to_bits(),
                s.duration.to_bits(),
                s.dt.to_bits(),
                s.output
            )
            .as_bytes()
        )
    );
    let cp_path = out.join("checkpoint.json");
    if args.resume && completed(&out, &key) {
        eprintln!(
            "the run in {} is complete (its summary.json has these inputs and no error): \
             nothing to resume",
            out.display()
        );
        if args.analyze && !out.join("analysis.json").exists() {
            return analyze_run(&out);
        }
        return Ok(());
    }
    let resumed: Option<RunCheckpoint> = if args.resume {
        match std::fs::read_to_string(&cp_path) {
            Ok(text) => {
                let cp: RunCheckpoint = serde_json::from_str(&text).map_err(|e| {
                    CliError::BadInput(anyhow::anyhow!(
                        "{}: not a readable checkpoint ({e}); remove it to start afresh",
                        cp_path.display()
                    ))
                })?;
                if cp.key != key {
                    return Err(CliError::BadInput(anyhow::anyhow!(
                        "{} belongs to a run with other inputs; use another --out or start \
                         afresh without --resume",
                        cp_path.display()
                    )));
                }
                world
                    .restore(&cp.world)
                    .map_err(|e| CliError::BadInput(e.into()))?;
                eprintln!(
                    "resuming at t = {:.3} s from {}",
                    world.time,
                    cp_path.display()
                );
                Some(cp)
            }
            Err(_) => {
                eprintln!("no checkpoint in {}: starting afresh", out.display());
                None
            }
        }
    } else {
        None
    };
    match resumed {
        // A fresh run: what an earlier run left in the folder would mix with this one's
        // outputs (and its checkpoint would be resumed later).
        None => clear_run_outputs(&out).map_err(io)?,
        // An analysis of the part before the interruption is not this run's.
        Some(_) => clear_analysis(&out).map_err(io)?,
    }
    let series_interval = s.output.timeseries_interval.max(s.dt);
    let mut series = match &resumed {
        Some(cp) => TimeSeries::reopen(
            &out.join("timeseries.csv"),
            series_interval,
            cp.world.time,
            s.dt,
        ),
        None => TimeSeries::create(&out.join("timeseries.csv"), series_interval),
    }
    .map_err(io)?;
    let mut vtk = if s.output.snapshot_interval > 0.0 {
        Some(VtkSnapshots::new(&out.join("vtk"), s.output.snapshot_interval).map_err(io)?)
    } else {
        None
    };
    let mut frames = if s.output.frame_interval > 0.0 {
        let view = FrontView::with_size(s.output.frame_size, s.output.frame_size);
        Some(Frames::new(&out.join("frames"), s.output.frame_interval, view).map_err(io)?)
    } else {
        None
    };
    let sample_interval =
        s.output
            .sample_interval
            .unwrap_or(if s.rpm > 0.0 { 0.6 / s.rpm } else { 0.0 });
    let mut samples = if sample_interval > 0.0 {
        let d = s.material.mean_diameter();
        let header = SampleHeader {
            version: 1,
            geometry: s.geometry.name.clone(),
            rpm: s.rpm,
            drum: drum_info(&s.geometry, s.rpm.max(1e-9), d),
            radii: world.particles.in_id_order(&world.particles.radius),
        };
        let interval = sample_interval.max(s.dt);
        Some(
            match &resumed {
                Some(_) => SampleWriter::reopen(&out, interval, &header),
                None => SampleWriter::create(&out, interval, &header),
            }
            .map_err(io)?,
        )
    } else {
        None
    };
    let mut observers: Vec<&mut dyn Observer> = vec![&mut series];
    if let Some(w) = samples.as_mut() {
        observers.push(w);
    }
    if let Some(v) = vtk.as_mut() {
        observers.push(v);
    }
    if let Some(f) = frames.as_mut() {
        observers.push(f);
    }
    if let Some(cp) = &resumed {
        for (o, state) in observers.iter_mut().zip(&cp.observers) {
            o.resume(state, cp.world.time).map_err(io)?;
        }
    }
    let remaining = s.duration - world.time;
    let steps = (remaining / s.dt).round() as u64;
    let pb = progress_bar(steps);
    let mut log = ProgressLog::new(&pb, args.progress_interval);
    let checkpointing = Checkpointing {
        path: &cp_path,
        interval: args.checkpoint_interval,
        key: &key,
    };
    let report = run(
        &mut world,
        &s.geometry,
        remaining,
        &mut observers,
        resumed.as_ref().map(|cp| cp.next.clone()),
        Some(&checkpointing),
        |t, done| {
            pb.set_position(done);
            let rate = done as f64 / pb.elapsed().as_secs_f64().max(1e-9);
            let at = format!(
                "t = {:.2}/{:.2} s, {rate:.0} steps/s",
                t + s.duration - remaining,
                s.duration
            );
            if let Some(log) = log.as_mut() {
                log.say(|| {
                    format!(
                        "simulate: {at}, {:.0} % of the steps, ETA {}",
                        100.0 * done as f64 / steps.max(1) as f64,
                        indicatif::HumanDuration(pb.eta())
                    )
                });
            }
            pb.set_message(at);
        },
    )
    .map_err(io)?;
    pb.finish_and_clear();
    drop(observers);
    let summary = Summary {
        run_key: &key,
        complete: report.error.is_none(),
        resumed_from_s: resumed.as_ref().map(|cp| cp.world.time),
        total_steps: world.step_index,
        total_simulated_s: world.time,
        particle_samples: samples.as_ref().map(SampleWriter::count),
        surface_angle_deg: series.surface_angle_stats(0.5 * s.duration),
        drum: &s.geometry.name,
        material: &s.material.name,
        fill: s.fill,
        rpm: s.rpm,
        seed: s.seed,
        settle_time_s: bed.settle_time,
        report: &report,
    };
    let json = serde_json::to_string_pretty(&summary).expect("serialisable");
    std::fs::write(out.join("summary.json"), &json).map_err(io)?;
    eprintln!(
        "{} particles, dt {:.3e} s, {} steps in {:.1} s: {:.3e} particle-steps/s; wrote {}",
        report.particles,
        report.dt,
        report.steps,
        report.wall_s,
        report.particle_steps_per_s,
        out.display()
    );
    if args.analyze && report.error.is_none() {
        analyze_run(&out)?;
    }
    match report.error {
        None => Ok(()),
        Some(e) => Err(CliError::Failed(format!(
            "{e} (outputs up to the failure are in {})",
            out.display()
        ))),
    }
}
