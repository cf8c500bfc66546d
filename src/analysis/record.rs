//! Particle samples of a drum run on disk, for the analyses: `samples.json` (particle radii and
//! the drum) and `samples.bin` (append-only records: time as f64, then x, y, z as f32 per
//! particle, little-endian). Written by `simulate` at `[output] sample_interval`, read by
//! `analyze`. A resumed run truncates the file to the records its checkpoint knew of.

use std::fs::{File, OpenOptions};
use std::io::{BufWriter, Read, Write};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::error::AnalysisError;
use super::samples::{DrumInfo, Samples};
use crate::dem::World;
use crate::drum::geometry::DrumGeometry;
use crate::drum::run::Observer;

/// Header of a sample file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SampleHeader {
    /// Format version.
    pub version: u32,
    /// Drum configuration name.
    pub geometry: String,
    /// Drum speed, rpm.
    pub rpm: f64,
    /// The drum as the analyses need it.
    pub drum: DrumInfo,
    /// Particle radii, m.
    pub radii: Vec<f64>,
}

/// Bytes of one record for `n` particles.
pub fn record_bytes(n: usize) -> usize {
    8 + 12 * n
}

/// The drum description of the analyses for a geometry and speed: the outer annulus is the
/// lifters' radial leg (50 mm in the study; 50 mm also for the plain drum, so zones compare
/// across geometries), the period one revolution.
pub fn drum_info(geometry: &DrumGeometry, rpm: f64, nominal_diameter: f64) -> DrumInfo {
    DrumInfo {
        radius: geometry.radius,
        length: geometry.length,
        nominal_diameter,
        outer_annulus: geometry.lifters.first().map_or(0.05, |l| l.radial_leg),
        period: 60.0 / rpm,
    }
}

/// The sample writer (an observer of the run loop).
pub struct SampleWriter {
    path: PathBuf,
    interval: f64,
    writer: BufWriter<File>,
    count: u64,
    n: usize,
    buf: Vec<u8>,
}

impl SampleWriter {
    /// Creates `dir/samples.json` and an empty `dir/samples.bin`.
    pub fn create(dir: &Path, interval: f64, header: &SampleHeader) -> std::io::Result<Self> {
        crate::output::safe::write_atomic(
            &dir.join("samples.json"),
            &serde_json::to_vec(header).map_err(std::io::Error::other)?,
        )?;
        let path = dir.join("samples.bin");
        let f = File::create(&path)?;
        Ok(Self::writing(path, f, interval, header))
    }

    /// Samples written so far (after a resume: from the start of the run).
    pub fn count(&self) -> u64 {
        self.count
    }

    /// A writer appending to `f` (the file at `path`) with nothing counted yet.
    fn writing(path: PathBuf, f: File, interval: f64, header: &SampleHeader) -> Self {
        SampleWriter {
            path,
            interval,
            writer: BufWriter::new(f),
            count: 0,
            n: header.radii.len(),
            buf: Vec::with_capacity(record_bytes(header.radii.len())),
        }
    }

    /// Opens the samples of a run in `dir` to continue it: `dir/samples.json` must hold
    /// `header`; `Observer::resume` then keeps the records its checkpoint counts.
    pub fn reopen(dir: &Path, interval: f64, header: &SampleHeader) -> std::io::Result<Self> {
        let hp = dir.join("samples.json");
        let same = std::fs::read(&hp)
            .ok()
            .and_then(|b| serde_json::from_slice::<SampleHeader>(&b).ok())
            .is_some_and(|h| &h == header);
        if !same {
            return Err(std::io::Error::other(format!(
                "{}: missing or of another run; the samples cannot be continued (start \
                 afresh without --resume)",
                hp.display()
            )));
        }
        let path = dir.join("samples.bin");
        let f = OpenOptions::new().append(true).open(&path).map_err(|e| {
            std::io::Error::other(format!("{}: cannot reopen: {e}", path.display()))
        })?;
        Ok(Self::writing(path, f, interval, header))
    }
}

impl Observer for SampleWriter {
    fn interval(&self) -> f64 {
        self.interval
    }

    fn observe(&mut self, world: &World, _geometry: &DrumGeometry) -> std::io::Result<()> {
        self.buf.clear();
        self.buf.extend_from_slice(&world.time.to_le_bytes());
        // In id order: record k follows one particle through the run (the engine renumbers
        // its particles now and then).
        let particles = &world.particles;
        for p in particles.in_id_order(&particles.position) {
            for c in [p.x, p.y, p.z] {
                self.buf.extend_from_slice(&(c as f32).to_le_bytes());
            }
        }
        self.writer.write_all(&self.buf)?;
        self.count += 1;
        Ok(())
    }

    fn finish(&mut self) -> std::io::Result<()> {
        self.writer.flush()
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.writer.flush()
    }

    fn state(&self) -> serde_json::Value {
        serde_json::json!({ "count": self.count })
    }

    fn resume(&mut self, state: &serde_json::Value, _time: f64) -> std::io::Result<()> {
        self.writer.flush()?;
        self.count = state["count"].as_u64().unwrap_or(0);
        let f = OpenOptions::new().write(true).open(&self.path)?;
        // The records the checkpoint counts are on disk (flushed before it was written);
        // those after it are dropped, to be written again.
        let keep = self.count * record_bytes(self.n) as u64;
        let have = f.metadata()?.len();
        if have < keep {
            return Err(std::io::Error::other(format!(
                "{}: {have} bytes, fewer than the {keep} of the {} samples the checkpoint \
                 counts; start afresh without --resume",
                self.path.display(),
                self.count
            )));
        }
        f.set_len(keep)?;
        let mut f = OpenOptions::new().append(true).open(&self.path)?;
        f.flush()?;
        self.writer = BufWriter::new(f);
        Ok(())
    }
}

/// Reads the samples of a run folder; errors name the file and what is wrong.
pub fn read_samples(dir: &Path) -> Result<(SampleHeader, Samples), AnalysisError> {
    let hp = dir.join("samples.json");
    let text = std::fs::read_to_string(&hp).map_err(|e| {
        read_error(
            &hp,
            format!(
                "{e}; run `drumcal simulate` with [output] sample_interval > 0 into this folder \
                 first"
            ),
        )
    })?;
    let header: SampleHeader = serde_json::from_str(&text)
        .map_err(|e| read_error(&hp, format!("not a sample header: {e}")))?;
    let bp = dir.join("samples.bin");
    let mut bytes = Vec::new();
    File::open(&bp)
        .and_then(|mut f| f.read_to_end(&mut bytes))
        .map_err(|e| read_error(&bp, e.to_string()))?;
    let n = header.radii.len();
    let rb = record_bytes(n);
    let records = bytes.len() / rb;
    // The run's own count, where its summary gives one: a file cut at a record boundary
    // would otherwise pass for a shorter run.
    let counted = std::fs::read(dir.join("summary.json"))
        .ok()
        .and_then(|b| serde_json::from_slice::<serde_json::Value>(&b).ok())
        .and_then(|v| v["particle_samples"].as_u64());
    if let Some(c) = counted
        && c != records as u64
    {
        return Err(read_error(
            &bp,
            format!(
                "{records} samples, but the run's summary.json counts {c}: the file is \
                 truncated or of another run; simulate the run again"
            ),
        ));
    }
    if bytes.len() % rb != 0 {
        return Err(read_error(
            &bp,
            format!(
                "{} bytes, not a whole number of samples of {rb} bytes ({n} particles): the \
                 file is truncated or of another run; simulate the run again",
                bytes.len()
            ),
        ));
    }
    if records < 2 {
        return Err(read_error(
            &bp,
            format!(
                "{records} samples; the analyses need a run with many (at least 100 per \
                 revolution)"
            ),
        ));
    }
    let mut times = Vec::with_capacity(records);
    let mut positions = Vec::with_capacity(records * n);
    for r in bytes.chunks_exact(rb) {
        times.push(f64::from_le_bytes(r[..8].try_into().expect("8 bytes")));
        for p in r[8..].chunks_exact(12) {
            let f = |i: usize| f32::from_le_bytes(p[i..i + 4].try_into().expect("4 bytes"));
            positions.push([f(0), f(4), f(8)]);
        }
    }
    let samples = Samples::new(times, header.radii.clone(), positions)
        .map_err(|e| read_error(&bp, e.to_string()))?;
    Ok((header, samples))
}

fn read_error(path: &Path, message: String) -> AnalysisError {
    AnalysisError::Read {
        path: path.to_path_buf(),
        message,
    }
}
