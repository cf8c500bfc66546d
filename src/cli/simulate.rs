//! `drumcal simulate [SCENARIO] [--out DIR] [overrides]`

use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use serde::Serialize;

use super::CliError;
use crate::analysis::record::{SampleHeader, SampleWriter, drum_info};
use crate::analysis::run::ANALYSIS_FILES;
use crate::config::ConfigError;
use crate::config::scenario::{Overrides, Scenario};
use crate::drum::outputs::{Frames, VtkSnapshots};
use crate::drum::run::{Checkpointing, Observer, RunCheckpoint, RunReport, TimeSeries, run};
use crate::drum::{drum_world, fill, session};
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
    #[arg(long, conflicts_with = "particles", allow_negative_numbers = true)]
    pub fill: Option<f64>,
    /// Explicit particle count.
    #[arg(long)]
    pub particles: Option<usize>,
    /// Drum speed, rpm.
    #[arg(long, allow_negative_numbers = true)]
    pub rpm: Option<f64>,
    /// Run length in revolutions.
    #[arg(long, conflicts_with = "seconds", allow_negative_numbers = true)]
    pub revolutions: Option<f64>,
    /// Run length in seconds.
    #[arg(long, allow_negative_numbers = true)]
    pub seconds: Option<f64>,
    /// Filling seed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Time step, s (default automatic).
    #[arg(long, allow_negative_numbers = true)]
    pub dt: Option<f64>,
    /// Simulation Young's modulus of particles and walls, Pa (default: the material's).
    #[arg(long, allow_negative_numbers = true)]
    pub youngs_modulus: Option<f64>,
}

impl ScenarioFlags {
    /// The flags as the library's scenario overrides.
    pub fn overrides(&self) -> Overrides {
        Overrides {
            drum: self.drum.clone(),
            material: self.material.clone(),
            fill: self.fill,
            particles: self.particles,
            rpm: self.rpm,
            revolutions: self.revolutions,
            seconds: self.seconds,
            seed: self.seed,
            dt: self.dt,
            youngs_modulus: self.youngs_modulus,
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
    #[arg(long, default_value_t = CHECKPOINT_INTERVAL_S, allow_negative_numbers = true)]
    pub checkpoint_interval: f64,
    /// Run `analyze` on the finished run (needs particle samples).
    #[arg(long)]
    pub analyze: bool,
    /// Wall seconds between progress lines when stderr is not a terminal (a log file, a
    /// batch job), where the progress bar is not drawn.
    #[arg(long, default_value_t = PROGRESS_INTERVAL_S, allow_negative_numbers = true)]
    pub progress_interval: f64,
    /// Scenario overrides.
    #[command(flatten)]
    pub flags: ScenarioFlags,
}

/// Loads the scenario file (if any), applies the flags and validates.
pub fn scenario(path: Option<&Path>, flags: &ScenarioFlags) -> Result<Scenario, ConfigError> {
    Scenario::load(path, &flags.overrides())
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

/// Simulated seconds between checkpoints unless `--checkpoint-interval` says otherwise.
pub const CHECKPOINT_INTERVAL_S: f64 = 0.5;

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
    let opts = crate::analysis::run::AnalyzeOptions::default();
    let (summary, files) =
        crate::analysis::run::analyze_run(out, &opts).map_err(|e| CliError::BadInput(e.into()))?;
    super::analyze::print_summary(&summary, &files);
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
    eprintln!("simulate: {}", s.plan());
    let bed = settled_logging(&s, &args.cache, args.progress_interval)?;
    let mut world = drum_world(&s.geometry, &s.material, &bed, s.rpm, s.dt)
        .map_err(|e| CliError::Failed(e.to_string()))?;
    let io = |e: std::io::Error| {
        CliError::Other(anyhow::Error::new(e).context(format!("writing into {}", out.display())))
    };
    // The run's identity: the bed and everything that changes the trajectory or the outputs.
    let bed_key = fill::bed_key(&s.geometry, &s.material, s.particles, s.seed, s.dt);
    let key = session::run_key(&bed_key, s.rpm, s.duration, s.dt, &s.output);
    let cp_path = out.join("checkpoint.json");
    if args.resume && session::completed(&out, &key) {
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
        let cp = session::checkpoint(&out, &key).map_err(|e| CliError::BadInput(e.into()))?;
        match &cp {
            Some(cp) => {
                world
                    .restore(&cp.world)
                    .map_err(|e| CliError::BadInput(e.into()))?;
                eprintln!(
                    "resuming at t = {:.3} s from {}",
                    world.time,
                    cp_path.display()
                );
            }
            None => eprintln!("no checkpoint in {}: starting afresh", out.display()),
        }
        cp
    } else {
        None
    };
    match resumed {
        // A fresh run: what an earlier run left in the folder would mix with this one's
        // outputs (and its checkpoint would be resumed later).
        None => session::clear_run_outputs(&out, &ANALYSIS_FILES).map_err(io)?,
        // An analysis of the part before the interruption is not this run's.
        Some(_) => session::clear_analysis(&out, &ANALYSIS_FILES).map_err(io)?,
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
