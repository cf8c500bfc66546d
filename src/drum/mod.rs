//! Drums: geometry, filling and the settled-bed cache, direct measurements, and the run loop.

pub mod fill;
pub mod geometry;
pub mod material;
pub mod measure;
pub mod outputs;
pub mod plan;
pub mod run;
pub mod session;
pub mod steady;

use nalgebra::Vector3;

use crate::dem::timestep;
use crate::dem::{PairParams, SimError, World, WorldSettings};
use geometry::DrumGeometry;
use material::{DrumMaterial, WALL};

/// Gravity, m/s^2 (along -y).
pub const GRAVITY: f64 = 9.81;

/// The automatic time step for a drum (guide 1.6): min(0.2 T_R, t_c(v_max)/20) with the smallest
/// particle and `max_impact_speed` (default sqrt(2 g D), a fall across the drum).
pub fn auto_dt(
    geometry: &DrumGeometry,
    material: &DrumMaterial,
    max_impact_speed: Option<f64>,
) -> f64 {
    let (dmin, _) = material.diameter_range();
    let r = 0.5 * dmin;
    let m = material.particle.density * std::f64::consts::PI / 6.0 * dmin.powi(3);
    let bulk = material.particle.material();
    let pp = PairParams::new(&bulk, &bulk, &material.particle_particle);
    let v = max_impact_speed.unwrap_or((2.0 * GRAVITY * 2.0 * geometry.radius).sqrt());
    timestep::auto_dt(&[(&bulk, r, m, &pp)], 0.2, v)
}

/// Angular velocity in rad/s for a drum speed in rpm (clockwise seen from the front is +z).
pub fn angular_velocity(rpm: f64) -> f64 {
    rpm * 2.0 * std::f64::consts::PI / 60.0
}

/// A world of the drum turning at `rpm`, starting from the bed `bed`.
pub fn drum_world(
    geometry: &DrumGeometry,
    material: &DrumMaterial,
    bed: &fill::SettledBed,
    rpm: f64,
    dt: f64,
) -> Result<World, SimError> {
    drum_world_with(geometry, material, bed, rpm, dt, WorldSettings::default())
}

/// The same with the engine's tunables given (`WorldSettings`).
pub fn drum_world_with(
    geometry: &DrumGeometry,
    material: &DrumMaterial,
    bed: &fill::SettledBed,
    rpm: f64,
    dt: f64,
    settings: WorldSettings,
) -> Result<World, SimError> {
    World::new(
        bed.particles(material),
        geometry.walls(WALL, angular_velocity(rpm)),
        material.pair_table(),
        Vector3::new(0.0, -GRAVITY, 0.0),
        dt,
        settings,
    )
}
