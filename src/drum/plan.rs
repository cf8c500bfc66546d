//! What a command will simulate, said before the first step: drum size and configuration,
//! particle count, material, drum speed and simulated seconds per run (or per calibration
//! point).

use std::fmt;

use super::geometry::DrumGeometry;
use super::material::DrumMaterial;

/// One drum run as it will be simulated.
#[derive(Clone, Copy, Debug)]
pub struct Plan<'a> {
    /// The drum.
    pub geometry: &'a DrumGeometry,
    /// The material.
    pub material: &'a DrumMaterial,
    /// Particle count.
    pub particles: usize,
    /// Drum speed, rpm.
    pub rpm: f64,
    /// Simulated seconds of the run (warm-up and measurement for a calibration point).
    pub simulated_s: f64,
    /// Time step, s, when known.
    pub dt: Option<f64>,
}

impl fmt::Display for Plan<'_> {
    /// `drum 10L+1I (500 x 150 mm, 10 lifters, 1 cross), 3478 particles of beech_dry (9.9 mm),
    /// 5 rpm, 12 s simulated (dt 1.2e-5 s, 1000000 steps)`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let g = self.geometry;
        let (nl, nc) = (g.lifters.len(), g.crosses.len());
        let plural = |n: usize, one: &str, many: &str| match n {
            1 => format!("1 {one}"),
            n => format!("{n} {many}"),
        };
        write!(
            f,
            "drum {} ({:.0} x {:.0} mm, {}, {}), {} particles of {} ({:.1} mm), {} rpm, {} s \
             simulated",
            g.name,
            2e3 * g.radius,
            1e3 * g.length,
            plural(nl, "lifter", "lifters"),
            plural(nc, "cross", "crosses"),
            self.particles,
            self.material.name,
            1e3 * self.material.mean_diameter(),
            self.rpm,
            self.simulated_s,
        )?;
        if let Some(dt) = self.dt {
            write!(
                f,
                " (dt {dt:.2e} s, {} steps)",
                (self.simulated_s / dt).round() as u64
            )?;
        }
        Ok(())
    }
}
