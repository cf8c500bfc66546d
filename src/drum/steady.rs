//! Rolling steady states for warm starts (guide 4.3, "Warm start"): a settled bed turned at an
//! operating point's speed for its full warm-up with the starting material, cached next to the
//! beds under its own key. An evaluation then starts from it with the trial material and needs
//! only a short warm-up of its own.
//!
//! What is carried: positions, velocities and angular velocities of the particles, the walls'
//! angles and the simulated time. What is not: the tangential springs of the contacts (pairs
//! and walls) and the last forces. The springs are the material's own history (their stiffness
//! and Coulomb limit come from the trial material, so the starting material's springs would be
//! wrong for it); they start from zero as at any new contact, and rebuild within a contact's
//! sliding distance, far inside the short warm-up. The forces are evaluated afresh with the
//! trial material when the world is made.

use std::path::{Path, PathBuf};

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::fill::{FillError, SettledBed, stable_hash};
use super::geometry::DrumGeometry;
use super::material::{Bulk, DrumMaterial, WALL};
use super::{GRAVITY, angular_velocity, drum_world};
use crate::dem::{SimError, World, WorldSettings};

/// Version of the rolling-state procedure; part of its cache key.
pub const STEADY_VERSION: u32 = 1;

/// A rolling steady state as stored in the cache (particles in the bed's order).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RollingState {
    /// Hash of everything the state depends on ([`rolling_key`]).
    pub key: String,
    /// Simulated time of the state (the warm-up), s.
    pub time: f64,
    /// Rotation angle of each wall, rad.
    pub wall_angles: Vec<f64>,
    /// Positions, m.
    pub position: Vec<[f64; 3]>,
    /// Velocities, m/s.
    pub velocity: Vec<[f64; 3]>,
    /// Angular velocities, rad/s.
    pub angular_velocity: Vec<[f64; 3]>,
    /// Taken from the cache (not made now); not stored.
    #[serde(skip)]
    pub from_cache: bool,
    /// Why a cache file of this state was not used and it was made again; not stored.
    #[serde(skip)]
    pub note: Option<String>,
}

#[derive(Serialize)]
struct SteadyKey<'a> {
    version: u32,
    bed: &'a str,
    rpm: u64,
    particle: &'a Bulk,
    wall: &'a Bulk,
    pp: &'a crate::dem::Interaction,
    pw: &'a crate::dem::Interaction,
    warmup: u64,
    dt: u64,
}

/// Cache key of the rolling state of bed `bed_key` turned at `rpm` for `warmup_s` with
/// `material` and steps of `dt`.
pub fn rolling_key(
    bed_key: &str,
    rpm: f64,
    material: &DrumMaterial,
    warmup_s: f64,
    dt: f64,
) -> String {
    let key = SteadyKey {
        version: STEADY_VERSION,
        bed: bed_key,
        rpm: rpm.to_bits(),
        particle: &material.particle,
        wall: &material.wall,
        pp: &material.particle_particle,
        pw: &material.particle_wall,
        warmup: warmup_s.to_bits(),
        dt: dt.to_bits(),
    };
    let json = serde_json::to_vec(&key).expect("serialisable");
    format!("{:016x}", stable_hash(&json))
}

/// The rolling state of `bed` (from `cache_dir` when present there): the drum turned at `rpm`
/// for `warmup_s` with `material` (the starting material).
pub fn rolling_state(
    geometry: &DrumGeometry,
    material: &DrumMaterial,
    bed: &SettledBed,
    rpm: f64,
    warmup_s: f64,
    dt: f64,
    cache_dir: Option<&Path>,
) -> Result<RollingState, FillError> {
    let key = rolling_key(&bed.key, rpm, material, warmup_s, dt);
    let path: Option<PathBuf> = cache_dir.map(|d| d.join(format!("rolling-{key}.json")));
    let n = bed.radii.len();
    let walls = geometry.walls(WALL, 0.0).len();
    let mut note = None;
    if let Some(p) = &path
        && let Ok(bytes) = std::fs::read(p)
    {
        let why = match crate::output::safe::unseal::<RollingState>(&bytes) {
            Ok(s) if s.key == key && s.fits(n, walls) => {
                return Ok(RollingState {
                    from_cache: true,
                    ..s
                });
            }
            Ok(_) => "it holds another state".to_string(),
            Err(e) => e.to_string(),
        };
        note = Some(format!(
            "the cached rolling state {} was not used ({why}): making it again",
            p.display()
        ));
    }
    let mut world = drum_world(geometry, material, bed, rpm, dt).map_err(FillError::Rolling)?;
    world
        .run((warmup_s / dt).round() as u64)
        .map_err(FillError::Rolling)?;
    let state = RollingState::of(&world, key);
    if let Some(p) = &path {
        // As the bed cache: an optimisation, sealed and written atomically; a failed write
        // costs only making it again.
        if let Some(dir) = p.parent() {
            let _ = std::fs::create_dir_all(dir);
            crate::output::safe::sweep_temporaries(dir);
        }
        if let Ok(bytes) = crate::output::safe::seal(&state) {
            let _ = crate::output::safe::write_atomic(p, &bytes);
        }
    }
    Ok(RollingState { note, ..state })
}

impl RollingState {
    /// The state of `world` (particles put back in their bed order by id).
    fn of(world: &World, key: String) -> RollingState {
        let p = &world.particles;
        let n = p.len();
        let mut at = vec![0usize; n];
        for (k, &id) in p.id.iter().enumerate() {
            at[id as usize] = k;
        }
        let v3 = |v: &[Vector3<f64>]| at.iter().map(|&k| [v[k].x, v[k].y, v[k].z]).collect();
        RollingState {
            key,
            time: world.time,
            wall_angles: world.walls.iter().map(|w| w.motion.angle()).collect(),
            position: v3(&p.position),
            velocity: v3(&p.velocity),
            angular_velocity: v3(&p.angular_velocity),
            from_cache: false,
            note: None,
        }
    }

    /// Whether the state has `n` particles and `walls` walls, every value finite.
    fn fits(&self, n: usize, walls: usize) -> bool {
        let finite = |v: &[[f64; 3]]| v.len() == n && v.iter().flatten().all(|x| x.is_finite());
        self.wall_angles.len() == walls
            && self.time.is_finite()
            && finite(&self.position)
            && finite(&self.velocity)
            && finite(&self.angular_velocity)
    }
}

/// A world of the drum turning at `rpm` with `material` (the trial material), starting from
/// `state` of `bed`: its motion, wall angles and time; no spring history (module
/// documentation).
pub fn warm_world(
    geometry: &DrumGeometry,
    material: &DrumMaterial,
    bed: &SettledBed,
    state: &RollingState,
    rpm: f64,
    dt: f64,
) -> Result<World, SimError> {
    let mut particles = bed.particles(material);
    let mut walls = geometry.walls(WALL, angular_velocity(rpm));
    if !state.fits(particles.len(), walls.len()) {
        return Err(SimError::Setup(format!(
            "the rolling state {} is not one of this bed and drum",
            state.key
        )));
    }
    let v3 =
        |v: &[[f64; 3]]| -> Vec<Vector3<f64>> { v.iter().map(|x| Vector3::from(*x)).collect() };
    particles.position = v3(&state.position);
    particles.velocity = v3(&state.velocity);
    particles.angular_velocity = v3(&state.angular_velocity);
    for (w, &a) in walls.iter_mut().zip(&state.wall_angles) {
        w.motion.set_angle(a);
    }
    let mut world = World::new(
        particles,
        walls,
        material.pair_table(),
        Vector3::new(0.0, -GRAVITY, 0.0),
        dt,
        WorldSettings::default(),
    )?;
    world.time = state.time;
    Ok(world)
}
