//! Input data: sampled particle positions and the drum description.
//!
//! Coordinates follow the drumcal conventions: drum axis along z with the front
//! wall at z = 0 and the back wall at z = L, gravity along -y, drum centre at
//! (x, y) = (0, 0). Seen from the front (from z < 0 looking towards +z) the drum
//! turns clockwise and +x points to the viewer's left, so every cross-section
//! plot in this crate draws the horizontal coordinate as -x.

use serde::{Deserialize, Serialize};

use super::error::{AnalysisError, Result};

/// Particle positions sampled over time.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Samples {
    /// Sample times in s, strictly increasing.
    pub times: Vec<f64>,
    /// Particle radii in m, one per particle.
    pub radii: Vec<f64>,
    /// Particle centres in m, flattened as `[sample][particle]`.
    pub positions: Vec<[f32; 3]>,
}

impl Samples {
    /// Builds a sample set and validates it (see [`Samples::validate`]).
    pub fn new(times: Vec<f64>, radii: Vec<f64>, positions: Vec<[f32; 3]>) -> Result<Self> {
        let s = Samples {
            times,
            radii,
            positions,
        };
        s.validate()?;
        Ok(s)
    }

    /// Checks that the data are usable: at least 2 samples with finite, strictly
    /// increasing times; at least one particle with a finite positive radius;
    /// `positions.len() == n_samples * n_particles`; all coordinates finite.
    pub fn validate(&self) -> Result<()> {
        let bad = |m: String| Err(AnalysisError::InvalidSamples(m));
        if self.times.len() < 2 {
            return bad(format!(
                "{} sample time(s) given, at least 2 are needed",
                self.times.len()
            ));
        }
        if let Some(i) = self.times.iter().position(|t| !t.is_finite()) {
            return bad(format!("sample time {i} is not finite"));
        }
        if let Some(i) = self.times.windows(2).position(|w| w[1] <= w[0]) {
            return bad(format!(
                "sample times are not strictly increasing: times[{}] = {} s, times[{}] = {} s",
                i,
                self.times[i],
                i + 1,
                self.times[i + 1]
            ));
        }
        if self.radii.is_empty() {
            return bad("no particles (radii is empty)".into());
        }
        if let Some(i) = self.radii.iter().position(|r| !(r.is_finite() && *r > 0.0)) {
            return bad(format!(
                "radius of particle {i} is {} m, it must be finite and positive",
                self.radii[i]
            ));
        }
        let expected = self.times.len() * self.radii.len();
        if self.positions.len() != expected {
            return bad(format!(
                "{} positions given, expected {} samples x {} particles = {}",
                self.positions.len(),
                self.times.len(),
                self.radii.len(),
                expected
            ));
        }
        if let Some(i) = self
            .positions
            .iter()
            .position(|p| !p.iter().all(|c| c.is_finite()))
        {
            return bad(format!(
                "position of particle {} in sample {} is not finite",
                i % self.radii.len(),
                i / self.radii.len()
            ));
        }
        Ok(())
    }

    /// Number of particles.
    pub fn n_particles(&self) -> usize {
        self.radii.len()
    }

    /// Number of samples.
    pub fn n_samples(&self) -> usize {
        self.times.len()
    }

    /// Centre of `particle` at `sample`, in m.
    ///
    /// # Panics
    /// If an index is out of range (like slice indexing).
    pub fn position(&self, sample: usize, particle: usize) -> [f32; 3] {
        assert!(particle < self.n_particles(), "particle index out of range");
        self.positions[sample * self.n_particles() + particle]
    }

    /// All particle centres of one sample.
    ///
    /// # Panics
    /// If `sample` is out of range.
    pub fn sample(&self, sample: usize) -> &[[f32; 3]] {
        let n = self.n_particles();
        &self.positions[sample * n..(sample + 1) * n]
    }

    /// Index range of the samples with `t0 <= t < t1`.
    pub fn window(&self, t0: f64, t1: f64) -> std::ops::Range<usize> {
        let a = self.times.partition_point(|&t| t < t0);
        let b = self.times.partition_point(|&t| t < t1).max(a);
        a..b
    }

    /// Index range of the samples in the `n`-th revolution (1-based), i.e. with
    /// `t_0 + (n-1) T <= t < t_0 + n T`, where `t_0 = times[0]` and `T = period`.
    pub fn revolution(&self, period: f64, n: u32) -> std::ops::Range<usize> {
        let t0 = self.times.first().copied().unwrap_or(0.0);
        let k = f64::from(n.max(1));
        self.window(t0 + (k - 1.0) * period, t0 + k * period)
    }

    /// Whether the samples cover the `n`-th revolution completely: the last
    /// sample, extended by the last sampling interval, reaches `t_0 + n T`
    /// (with a relative tolerance of 1e-9 T), and the revolution holds at least
    /// one sample.
    pub fn covers_revolution(&self, period: f64, n: u32) -> bool {
        let len = self.times.len();
        if len < 2 || self.revolution(period, n).is_empty() {
            return false;
        }
        let last = self.times[len - 1];
        let dt = last - self.times[len - 2];
        last + dt >= self.times[0] + f64::from(n) * period - 1e-9 * period
    }

    /// Duration of the run in revolutions, `(t_last - t_0) / period`.
    pub fn revolutions(&self, period: f64) -> f64 {
        match (self.times.first(), self.times.last()) {
            (Some(a), Some(b)) => (b - a) / period,
            _ => 0.0,
        }
    }
}

/// Geometry and rotation of the drum.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DrumInfo {
    /// Inner drum radius R, m.
    pub radius: f64,
    /// Drum length L (front wall at z = 0, back wall at z = L), m.
    pub length: f64,
    /// Nominal particle diameter, m (sets the analysis cell size).
    pub nominal_diameter: f64,
    /// Radial width of the lifter annulus at the wall, m (0.05 in the spec).
    pub outer_annulus: f64,
    /// Duration of one revolution T, s.
    pub period: f64,
}

impl DrumInfo {
    /// Checks that all sizes and the period are finite and positive and that the
    /// annulus is narrower than the radius.
    pub fn validate(&self) -> Result<()> {
        let fields = [
            ("radius", self.radius),
            ("length", self.length),
            ("nominal_diameter", self.nominal_diameter),
            ("period", self.period),
        ];
        for (name, v) in fields {
            if !(v.is_finite() && v > 0.0) {
                return Err(AnalysisError::InvalidDrum(format!(
                    "{name} is {v}, it must be finite and positive"
                )));
            }
        }
        if !(self.outer_annulus.is_finite()
            && self.outer_annulus >= 0.0
            && self.outer_annulus < self.radius)
        {
            return Err(AnalysisError::InvalidDrum(format!(
                "outer_annulus is {} m, it must lie in [0, radius = {} m)",
                self.outer_annulus, self.radius
            )));
        }
        Ok(())
    }
}

/// English ordinal of a small number ("1st", "2nd", "3rd", "4th", ...).
pub(crate) fn ordinal(n: u32) -> &'static str {
    match n {
        1 => "1st",
        2 => "2nd",
        3 => "3rd",
        4 => "4th",
        5 => "5th",
        6 => "6th",
        7 => "7th",
        _ => "n-th",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn validation_catches_inconsistent_lengths() {
        let s = Samples {
            times: vec![0.0, 1.0],
            radii: vec![0.005; 2],
            positions: vec![[0.0; 3]; 3],
        };
        let e = s.validate().unwrap_err().to_string();
        assert!(e.contains("expected 2 samples x 2 particles"), "{e}");
    }

    #[test]
    fn validation_catches_one_sample_and_unordered_times() {
        assert!(Samples::new(vec![0.0], vec![0.005], vec![[0.0; 3]]).is_err());
        let e = Samples::new(vec![0.0, 0.0], vec![0.005], vec![[0.0; 3]; 2])
            .unwrap_err()
            .to_string();
        assert!(e.contains("strictly increasing"), "{e}");
    }

    #[test]
    fn accessors_and_window() {
        let s = Samples::new(
            vec![0.0, 0.5, 1.0, 1.5],
            vec![0.005, 0.004],
            (0..8).map(|i| [i as f32, 0.0, 0.0]).collect(),
        )
        .unwrap();
        assert_eq!(s.n_samples(), 4);
        assert_eq!(s.n_particles(), 2);
        assert_eq!(s.position(2, 1), [5.0, 0.0, 0.0]);
        assert_eq!(s.sample(3)[0], [6.0, 0.0, 0.0]);
        assert_eq!(s.window(0.5, 1.5), 1..3);
        assert_eq!(s.window(2.0, 3.0), 4..4);
        assert!((s.revolutions(0.5) - 3.0).abs() < 1e-12);
    }

    #[test]
    fn drum_validation() {
        let mut d = DrumInfo {
            radius: 0.25,
            length: 0.2,
            nominal_diameter: 0.01,
            outer_annulus: 0.05,
            period: 2.0,
        };
        assert!(d.validate().is_ok());
        d.outer_annulus = 0.3;
        assert!(d.validate().is_err());
        d.outer_annulus = 0.05;
        d.period = f64::NAN;
        assert!(d.validate().is_err());
    }
}
