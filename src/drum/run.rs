//! The run loop of a drum simulation: steps the world, calls the output writers at their
//! intervals, reports progress, and always leaves a summary behind (also when the run fails).

use std::time::Instant;

use serde::Serialize;

use super::geometry::DrumGeometry;
use super::measure::surface_angle;
use crate::dem::{Energy, SimError, StageTimes, World};

/// An output writer called at a fixed simulated-time interval.
pub trait Observer {
    /// Seconds of simulated time between calls (> 0).
    fn interval(&self) -> f64;
    /// Writes what it wants of the current state.
    fn observe(&mut self, world: &World, geometry: &DrumGeometry) -> std::io::Result<()>;
    /// Flushes at the end of the run (also after a failure).
    fn finish(&mut self) -> std::io::Result<()> {
        Ok(())
    }
    /// Puts everything written so far into its files (before a checkpoint, so that a run
    /// killed after it finds on disk all that the checkpoint counts).
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
    /// What the writer needs to continue after a restart (stored in the run checkpoint).
    fn state(&self) -> serde_json::Value {
        serde_json::Value::Null
    }
    /// Continues from `state`, the run having been checkpointed at simulated time `time`.
    fn resume(&mut self, _state: &serde_json::Value, _time: f64) -> std::io::Result<()> {
        Ok(())
    }
    /// Whether the writer has all it needs: the run ends after the outputs of this time
    /// (sequential measurement). Never, by default.
    fn done(&self) -> bool {
        false
    }
}

/// A resumable run: the world, the writers' next output times and their states.
#[derive(Clone, Debug, Serialize, serde::Deserialize)]
pub struct RunCheckpoint {
    /// Hash of the inputs of the run; a checkpoint of other inputs is refused.
    pub key: String,
    /// The world.
    pub world: crate::dem::Checkpoint,
    /// Next output time per writer, s.
    pub next: Vec<f64>,
    /// Writer states.
    pub observers: Vec<serde_json::Value>,
}

/// Where and how often a run checkpoints itself.
pub struct Checkpointing<'a> {
    /// The checkpoint file (sealed, written atomically: temporary file, then rename).
    pub path: &'a std::path::Path,
    /// Simulated seconds between checkpoints.
    pub interval: f64,
    /// Hash of the inputs.
    pub key: &'a str,
}

fn write_checkpoint(
    c: &Checkpointing,
    world: &World,
    next: &[f64],
    observers: &mut [&mut dyn Observer],
) -> std::io::Result<()> {
    for o in observers.iter_mut() {
        o.flush()?;
    }
    let cp = RunCheckpoint {
        key: c.key.to_string(),
        world: world.checkpoint(),
        next: next.to_vec(),
        observers: observers.iter().map(|o| o.state()).collect(),
    };
    // Sealed with a checksum of its content, so that an edited or corrupted checkpoint is
    // recognised on resume instead of taken for the run's state.
    let bytes = crate::output::safe::seal(&cp).map_err(std::io::Error::other)?;
    crate::output::safe::write_atomic(c.path, &bytes)?;
    Ok(())
}

/// What a run did.
#[derive(Clone, Debug, Serialize)]
pub struct RunReport {
    /// Number of particles.
    pub particles: usize,
    /// Time step, s.
    pub dt: f64,
    /// Steps taken.
    pub steps: u64,
    /// Simulated time, s.
    pub simulated_s: f64,
    /// Wall-clock time of the stepping, s.
    pub wall_s: f64,
    /// Particle-timesteps per second of wall time.
    pub particle_steps_per_s: f64,
    /// Neighbour-list builds.
    pub neighbour_builds: u64,
    /// Final energies, J.
    pub final_energy: EnergyReport,
    /// Wall time per stage, s.
    pub stage_times: StageReport,
    /// Error that stopped the run, if any.
    pub error: Option<String>,
}

/// Energies in the report, J.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct EnergyReport {
    /// Translational kinetic energy.
    pub kinetic_translational: f64,
    /// Rotational kinetic energy.
    pub kinetic_rotational: f64,
    /// Elastic energy in the contacts.
    pub elastic: f64,
}

impl From<Energy> for EnergyReport {
    fn from(e: Energy) -> Self {
        EnergyReport {
            kinetic_translational: e.translational,
            kinetic_rotational: e.rotational,
            elastic: e.elastic,
        }
    }
}

/// Stage times in the report, s.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct StageReport {
    /// Opening half kick and drift of the first step of each engine call (the others are
    /// fused into the gather stage).
    pub kick_drift: f64,
    /// Neighbour rebuilds.
    pub neighbours: f64,
    /// Pair contacts.
    pub pairs: f64,
    /// Gather, walls, closing kick and (fused) the next step's opening kick and drift.
    pub gather_walls: f64,
}

impl From<StageTimes> for StageReport {
    fn from(s: StageTimes) -> Self {
        StageReport {
            kick_drift: s.kick_drift,
            neighbours: s.neighbours,
            pairs: s.pairs,
            gather_walls: s.gather_walls,
        }
    }
}

/// Most steps run in one call of the engine between two looks at outputs and progress.
const BATCH: u64 = 64;

/// Runs `world` for `duration` s of simulated time. Observers are called at t = start (or at
/// `next_outputs` when resuming) and then every `interval`; with `checkpointing` the run writes
/// a `RunCheckpoint` at its interval; `progress(simulated time done, steps done)` about every
/// 0.2 s of wall time. On a simulation error the observers are still finished and the report
/// carries the error. The run ends early, without another output, once an observer is
/// [`Observer::done`] after its output (the steps taken are those of a full run up to there).
pub fn run(
    world: &mut World,
    geometry: &DrumGeometry,
    duration: f64,
    observers: &mut [&mut dyn Observer],
    next_outputs: Option<Vec<f64>>,
    checkpointing: Option<&Checkpointing>,
    mut progress: impl FnMut(f64, u64),
) -> std::io::Result<RunReport> {
    let t0 = world.time;
    let steps_total = (duration / world.dt).round() as u64;
    let mut next: Vec<f64> = next_outputs.unwrap_or_else(|| observers.iter().map(|_| t0).collect());
    let mut next_checkpoint = t0 + checkpointing.map_or(f64::INFINITY, |c| c.interval);
    let start = Instant::now();
    let mut last_report = Instant::now();
    let times0 = world.stage_times();
    let builds0 = world.neighbour_builds();
    let mut error: Option<SimError> = None;
    let mut done = 0;
    let mut stopped = false;
    while done < steps_total {
        for (o, n) in observers.iter_mut().zip(next.iter_mut()) {
            if world.time + 0.5 * world.dt >= *n {
                o.observe(world, geometry)?;
                *n += o.interval();
            }
        }
        if observers.iter().any(|o| o.done()) {
            stopped = true;
            break;
        }
        // Steps up to the next output or checkpoint (at most BATCH), run in one call so that
        // the engine fuses the kicks between them; the same steps as one at a time.
        let (dt, limit) = (world.dt, (steps_total - done).min(BATCH));
        let (mut t, mut k) = (world.time, 0);
        while k < limit {
            t += dt;
            k += 1;
            if t + 0.5 * dt >= next_checkpoint || next.iter().any(|n| t + 0.5 * dt >= *n) {
                break;
            }
        }
        let before = world.step_index;
        let r = world.run(k);
        // A failed step is counted by the world but not here.
        done += world.step_index - before - u64::from(r.is_err());
        if let Err(e) = r {
            error = Some(e);
            break;
        }
        if let Some(c) = checkpointing
            && world.time + 0.5 * world.dt >= next_checkpoint
        {
            write_checkpoint(c, world, &next, observers)?;
            next_checkpoint += c.interval;
        }
        if last_report.elapsed().as_secs_f64() > 0.2 {
            progress(world.time - t0, done);
            last_report = Instant::now();
        }
    }
    if error.is_none() && !stopped {
        for o in observers.iter_mut() {
            o.observe(world, geometry)?;
        }
    }
    for o in observers.iter_mut() {
        o.finish()?;
    }
    progress(world.time - t0, done);
    let wall = start.elapsed().as_secs_f64();
    let t = world.stage_times();
    Ok(RunReport {
        particles: world.particles.len(),
        dt: world.dt,
        steps: done,
        simulated_s: world.time - t0,
        wall_s: wall,
        particle_steps_per_s: world.particles.len() as f64 * done as f64 / wall.max(1e-9),
        neighbour_builds: world.neighbour_builds() - builds0,
        final_energy: world.energy().into(),
        stage_times: StageTimes {
            kick_drift: t.kick_drift - times0.kick_drift,
            neighbours: t.neighbours - times0.neighbours,
            pairs: t.pairs - times0.pairs,
            gather_walls: t.gather_walls - times0.gather_walls,
            work: t.work - times0.work,
        }
        .into(),
        error: error.map(|e| e.to_string()),
    })
}

/// The time-series CSV: energies, contacts, drum revolutions and, in a plain drum, the direct
/// free-surface angle.
pub struct TimeSeries {
    interval: f64,
    writer: csv::Writer<std::fs::File>,
    angles: Vec<(f64, f64)>,
}

/// Mean and population standard deviation of a statistic over a time window.
#[derive(Clone, Copy, Debug, Serialize, PartialEq)]
pub struct WindowStats {
    /// Mean.
    pub mean: f64,
    /// Population standard deviation.
    pub std: f64,
    /// Number of samples.
    pub samples: usize,
    /// Start of the window, s.
    pub from_s: f64,
}

impl TimeSeries {
    /// Creates `path` and writes the header.
    pub fn create(path: &std::path::Path, interval: f64) -> std::io::Result<Self> {
        let mut writer = csv::Writer::from_path(path)?;
        writer.write_record([
            "time_s",
            "revolutions",
            "kinetic_translational_J",
            "kinetic_rotational_J",
            "pair_contacts",
            "wall_contacts",
            "max_speed_m_s",
            "surface_angle_deg",
        ])?;
        Ok(TimeSeries {
            interval,
            writer,
            angles: Vec::new(),
        })
    }

    /// The direct surface angle (plain drums) averaged over samples at t >= `from_s`.
    pub fn surface_angle_stats(&self, from_s: f64) -> Option<WindowStats> {
        let v: Vec<f64> = self
            .angles
            .iter()
            .filter(|(t, _)| *t >= from_s)
            .map(|x| x.1)
            .collect();
        if v.is_empty() {
            return None;
        }
        let n = v.len() as f64;
        let mean = v.iter().sum::<f64>() / n;
        let std = (v.iter().map(|a| (a - mean).powi(2)).sum::<f64>() / n).sqrt();
        Some(WindowStats {
            mean,
            std,
            samples: v.len(),
            from_s,
        })
    }
}

impl Observer for TimeSeries {
    fn interval(&self) -> f64 {
        self.interval
    }

    fn observe(&mut self, world: &World, geometry: &DrumGeometry) -> std::io::Result<()> {
        let e = world.energy();
        let (pc, wc) = world.contact_count();
        let turned = world.walls.first().map_or(0.0, |w| w.motion.angle());
        let vmax = world
            .particles
            .velocity
            .iter()
            .map(|v| v.norm())
            .fold(0.0, f64::max);
        let angle = if geometry.lifters.is_empty() && geometry.crosses.is_empty() {
            surface_angle(
                &world.particles.position,
                &world.particles.radius,
                geometry.radius,
                0.15,
            )
            .map_or(String::new(), |f| {
                self.angles.push((world.time, f.angle_deg));
                format!("{:.3}", f.angle_deg)
            })
        } else {
            String::new()
        };
        self.writer.write_record([
            format!("{:.6}", world.time),
            format!("{:.6}", turned / (2.0 * std::f64::consts::PI)),
            format!("{:.6e}", e.translational),
            format!("{:.6e}", e.rotational),
            pc.to_string(),
            wc.to_string(),
            format!("{vmax:.4}"),
            angle,
        ])?;
        // Flushed per row: an interrupted run keeps every row written so far.
        self.writer.flush()
    }

    fn finish(&mut self) -> std::io::Result<()> {
        self.writer.flush()
    }

    fn state(&self) -> serde_json::Value {
        serde_json::json!({ "angles": self.angles })
    }

    fn resume(&mut self, state: &serde_json::Value, _time: f64) -> std::io::Result<()> {
        self.angles = serde_json::from_value(state["angles"].clone()).unwrap_or_default();
        Ok(())
    }
}

impl TimeSeries {
    /// Reopens `path` to continue a run checkpointed at `time` with steps of `dt`: rows from
    /// `time` on (written before the interruption, and computed again now) are dropped. The
    /// rows before it are at least a step earlier, while a row's time is printed to 1e-6 s,
    /// which may round it past `time`; so the cut is half a step before `time`.
    pub fn reopen(
        path: &std::path::Path,
        interval: f64,
        time: f64,
        dt: f64,
    ) -> std::io::Result<Self> {
        let text = std::fs::read_to_string(path)?;
        let mut kept = String::new();
        for (k, line) in text.lines().enumerate() {
            let t: Option<f64> = line.split(',').next().and_then(|v| v.parse().ok());
            if k == 0 || t.is_some_and(|t| t < time - 0.5 * dt) {
                kept.push_str(line);
                kept.push('\n');
            }
        }
        crate::output::safe::write_atomic(path, kept.as_bytes())?;
        let file = std::fs::OpenOptions::new().append(true).open(path)?;
        Ok(TimeSeries {
            interval,
            writer: csv::WriterBuilder::new().from_writer(file),
            angles: Vec::new(),
        })
    }
}
