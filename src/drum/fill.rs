//! Filling a drum and settling the bed, with an on-disk cache of settled beds.
//!
//! Particles are placed without overlap on a cubic lattice (spacing 1.02 x the largest
//! diameter) inside the drum, clear of the shell, the end walls and the internals, taking the
//! lowest lattice sites first with a small seeded jitter; radii are drawn from the material's
//! size histogram. The bed then settles under gravity in the resting drum until the mean
//! kinetic energy per particle is below `SETTLED_SPEED` squared times half the mean mass (a mean
//! speed of about 2 mm/s), checked every 0.02 s of simulated time.

use std::path::{Path, PathBuf};

use nalgebra::{Vector2, Vector3};
use rand_xoshiro::Xoshiro256PlusPlus;
use rand_xoshiro::rand_core::{RngCore, SeedableRng};
use serde::{Deserialize, Serialize};

use super::geometry::DrumGeometry;
use super::material::{Bulk, DrumMaterial, PARTICLE, WALL};
use crate::dem::{Particles, SimError, World, WorldSettings};

/// Version of the filling procedure; part of the cache key, bump it when filling changes
/// (3: the settling world renumbers its particles in space order, which changes the bits of the
/// settled bed).
pub const FILL_VERSION: u32 = 3;
/// Mean particle speed below which a bed counts as settled, m/s.
pub const SETTLED_SPEED: f64 = 0.002;
/// Longest settling time before giving up, s.
pub const MAX_SETTLE_TIME: f64 = 10.0;

fn uniform(rng: &mut Xoshiro256PlusPlus) -> f64 {
    (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64
}

/// Number of particles for fill level `fill` (bulk volume over drum volume) at packing fraction
/// `packing`: N = F V_drum phi / V_p,mean (guide 2).
pub fn particle_count(
    geometry: &DrumGeometry,
    material: &DrumMaterial,
    fill: f64,
    packing: f64,
) -> usize {
    (fill * geometry.volume() * packing / material.mean_particle_volume()).round() as usize
}

/// The free lattice sites of the filling, lowest first (ties in a fixed order: x, then z).
fn lattice_sites(geometry: &DrumGeometry, material: &DrumMaterial) -> Vec<Vector3<f64>> {
    let (_, dmax) = material.diameter_range();
    let spacing = 1.02 * dmax;
    let clear = 0.5 * dmax * 1.01;
    let r = geometry.radius;
    let m = (2.0 * r / spacing).ceil() as i64;
    let nz = ((geometry.length - 2.0 * clear) / spacing).floor() as i64 + 1;
    let mut sites = Vec::new();
    for iy in -m..=m {
        for ix in -m..=m {
            let q = Vector2::new(ix as f64 * spacing, iy as f64 * spacing);
            if q.norm() + clear > r || geometry.plate_clearance(q) < clear {
                continue;
            }
            for iz in 0..nz.max(0) {
                sites.push(Vector3::new(q.x, q.y, clear + iz as f64 * spacing));
            }
        }
    }
    sites.sort_by(|a, b| {
        (a.y, a.x, a.z)
            .partial_cmp(&(b.y, b.x, b.z))
            .expect("finite")
    });
    sites
}

/// Most particles the filling can place in this drum.
pub fn capacity(geometry: &DrumGeometry, material: &DrumMaterial) -> usize {
    lattice_sites(geometry, material).len()
}

/// Places `n` particles (radii from the histogram) on free lattice sites, lowest first.
pub fn place(
    geometry: &DrumGeometry,
    material: &DrumMaterial,
    n: usize,
    seed: u64,
) -> Result<Particles, FillError> {
    let table = material.pair_table();
    let dist = material.size_distribution();
    let (_, dmax) = material.diameter_range();
    let jitter = 0.5 * (1.02 * dmax - dmax);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let sites = lattice_sites(geometry, material);
    if sites.len() < n {
        return Err(FillError::DoesNotFit {
            particles: n,
            capacity: sites.len(),
        });
    }
    let mut p = Particles::default();
    for site in sites.into_iter().take(n) {
        let mut u = uniform(&mut rng);
        let mut d = dist.last().expect("validated").0;
        for &(di, fi) in &dist {
            if u < fi {
                d = di;
                break;
            }
            u -= fi;
        }
        let j = Vector3::new(uniform(&mut rng), uniform(&mut rng), uniform(&mut rng))
            .map(|v| (v - 0.5) * jitter);
        p.push(&table, PARTICLE, 0.5 * d, site + j);
    }
    Ok(p)
}

/// A settled bed as stored in the cache.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SettledBed {
    /// Hash of everything the bed depends on.
    pub key: String,
    /// Particle radii, m.
    pub radii: Vec<f64>,
    /// Positions, m.
    pub positions: Vec<[f64; 3]>,
    /// Simulated settling time, s.
    pub settle_time: f64,
    /// Why a cache file of this bed was not used and the bed was settled again (corrupted,
    /// edited, or a particle outside the drum); not stored.
    #[serde(skip)]
    pub note: Option<String>,
}

/// What a settled bed depends on; hashed into the cache key.
#[derive(Serialize)]
struct BedKey<'a> {
    version: u32,
    geometry: &'a DrumGeometry,
    particle: &'a Bulk,
    wall: &'a Bulk,
    pp: &'a crate::dem::Interaction,
    pw: &'a crate::dem::Interaction,
    n: usize,
    seed: u64,
    dt: u64,
}

/// FNV-1a 64-bit hash, stable across platforms and releases (std's hasher is not).
pub fn stable_hash(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

/// Cache key of the settled bed for these inputs.
pub fn bed_key(
    geometry: &DrumGeometry,
    material: &DrumMaterial,
    n: usize,
    seed: u64,
    dt: f64,
) -> String {
    let key = BedKey {
        version: FILL_VERSION,
        geometry,
        particle: &material.particle,
        wall: &material.wall,
        pp: &material.particle_particle,
        pw: &material.particle_wall,
        n,
        seed,
        dt: dt.to_bits(),
    };
    let json = serde_json::to_vec(&key).expect("serialisable");
    format!("{:016x}", stable_hash(&json))
}

/// Fills and settles, or loads the settled bed from `cache_dir` when present. `progress` is
/// called with the simulated settling time so far.
pub fn settled_bed(
    geometry: &DrumGeometry,
    material: &DrumMaterial,
    n: usize,
    seed: u64,
    dt: f64,
    cache_dir: Option<&Path>,
    mut progress: impl FnMut(f64),
) -> Result<SettledBed, FillError> {
    let key = bed_key(geometry, material, n, seed, dt);
    let path: Option<PathBuf> = cache_dir.map(|d| d.join(format!("bed-{key}.json")));
    // A cache file that is not this bed, sealed and inside the drum is settled again (with a
    // note naming it): a bad cached bed would otherwise fail the run with another culprit.
    let mut note = None;
    if let Some(p) = &path
        && let Ok(bytes) = std::fs::read(p)
    {
        let why = match crate::output::safe::unseal::<SettledBed>(&bytes) {
            Ok(bed) if bed.key == key && bed.radii.len() == n && bed.positions.len() == n => {
                match outside(geometry, &bed) {
                    None => return Ok(bed),
                    Some(why) => why,
                }
            }
            Ok(_) => "it holds another bed".to_string(),
            Err(e) => e.to_string(),
        };
        note = Some(format!(
            "the cached settled bed {} was not used ({why}): settling it again",
            p.display()
        ));
    }
    let particles = place(geometry, material, n, seed)?;
    let walls = geometry.walls(WALL, 0.0);
    let gravity = Vector3::new(0.0, -9.81, 0.0);
    let mut world = World::new(
        particles,
        walls,
        material.pair_table(),
        gravity,
        dt,
        WorldSettings::default(),
    )
    .map_err(FillError::Sim)?;
    let mean_mass = world.particles.mass.iter().sum::<f64>() / n.max(1) as f64;
    let threshold = 0.5 * mean_mass * SETTLED_SPEED * SETTLED_SPEED;
    let check = (0.02 / dt).ceil() as u64;
    loop {
        world.run(check).map_err(FillError::Sim)?;
        progress(world.time);
        let e = world.energy();
        if (e.translational + e.rotational) / n.max(1) as f64 <= threshold {
            break;
        }
        if world.time > MAX_SETTLE_TIME {
            return Err(FillError::NotSettled { threshold });
        }
    }
    // Number the particles along a space-filling (Morton) curve of the settled bed, so that
    // neighbours in space are neighbours in memory.
    let p = &world.particles;
    let cell = 2.0 * dmax_of(&p.radius);
    let mut order: Vec<usize> = (0..p.len()).collect();
    order.sort_by_key(|&i| {
        let q = (p.position[i] + Vector3::repeat(geometry.radius + geometry.length)) / cell;
        (morton(q.x as u32, q.y as u32, q.z as u32), i)
    });
    let bed = SettledBed {
        key,
        radii: order.iter().map(|&i| p.radius[i]).collect(),
        positions: order
            .iter()
            .map(|&i| p.position[i])
            .map(|q| [q.x, q.y, q.z])
            .collect(),
        settle_time: world.time,
        note: None,
    };
    if let Some(p) = &path {
        // The cache is an optimisation: a failed write costs only a later re-settle. Sealed
        // (a checksum of its content) and written atomically, so that a kill or an edit
        // cannot leave a bed that is taken for this one.
        if let Some(dir) = p.parent() {
            let _ = std::fs::create_dir_all(dir);
            crate::output::safe::sweep_temporaries(dir);
        }
        if let Ok(bytes) = crate::output::safe::seal(&bed) {
            let _ = crate::output::safe::write_atomic(p, &bytes);
        }
    }
    Ok(SettledBed { note, ..bed })
}

/// Why `bed` cannot be a settled bed of this drum: a value that is not finite, or a particle
/// overlapping the shell, an end wall or a plate by more than the engine allows (30 % of its
/// radius; a settled bed overlaps by far less).
pub fn outside(geometry: &DrumGeometry, bed: &SettledBed) -> Option<String> {
    const LIMIT: f64 = 0.3;
    for (i, (x, &r)) in bed.positions.iter().zip(&bed.radii).enumerate() {
        if !(x.iter().all(|c| c.is_finite()) && r.is_finite() && r > 0.0) {
            return Some(format!("particle {i} has a value that is not a number"));
        }
        let q = Vector2::new(x[0], x[1]);
        let inside = q.norm() + r <= geometry.radius + LIMIT * r
            && x[2] - r >= -LIMIT * r
            && x[2] + r <= geometry.length + LIMIT * r
            && geometry.plate_clearance(q) >= (1.0 - LIMIT) * r;
        if !inside {
            return Some(format!(
                "particle {i} at ({:.4}, {:.4}, {:.4}) m is outside the drum",
                x[0], x[1], x[2]
            ));
        }
    }
    None
}

/// What makes the drum too small for a single particle of `material`, naming the
/// `[drum]` field and the smallest value that holds a layer of particles.
pub fn too_small(geometry: &DrumGeometry, material: &DrumMaterial) -> Option<String> {
    let (_, dmax) = material.diameter_range();
    // One lattice layer needs the length of two clearances of half the largest diameter.
    let min_length = 2.0 * 0.5 * dmax * 1.01;
    let up = |v: f64| (v * 1e4).ceil() / 1e4;
    if geometry.length < min_length {
        return Some(format!(
            "[drum] length_m = {} m is shorter than one particle layer (the largest particles \
             of {} are {:.1} mm): give length_m = {} or more",
            geometry.length,
            material.name,
            dmax * 1e3,
            up(min_length)
        ));
    }
    if capacity(geometry, material) == 0 {
        return Some(format!(
            "[drum] diameter_m = {} m leaves no room for one particle of {} ({:.1} mm) between \
             the shell and the internals: give a larger diameter_m",
            2.0 * geometry.radius,
            material.name,
            dmax * 1e3
        ));
    }
    None
}

fn dmax_of(radii: &[f64]) -> f64 {
    radii.iter().copied().fold(0.0, f64::max)
}

/// Interleaves the low 10 bits of x, y and z (Morton / Z-order code).
fn morton(x: u32, y: u32, z: u32) -> u32 {
    fn spread(v: u32) -> u32 {
        let mut v = v & 0x3ff;
        v = (v | (v << 16)) & 0x0300_00ff;
        v = (v | (v << 8)) & 0x0300_f00f;
        v = (v | (v << 4)) & 0x030c_30c3;
        (v | (v << 2)) & 0x0924_9249
    }
    spread(x) | (spread(y) << 1) | (spread(z) << 2)
}

impl SettledBed {
    /// The bed as particles of `material`, at rest.
    pub fn particles(&self, material: &DrumMaterial) -> Particles {
        let table = material.pair_table();
        let mut p = Particles::default();
        for (r, x) in self.radii.iter().zip(&self.positions) {
            p.push(&table, PARTICLE, *r, Vector3::new(x[0], x[1], x[2]));
        }
        p
    }
}

/// Errors of filling.
#[derive(Debug, thiserror::Error)]
pub enum FillError {
    /// More particles than the filling lattice has free sites.
    #[error(
        "filling the drum: {particles} particles do not fit in the drum: at most {capacity} can \
         be placed (lower the fill level or the particle count)"
    )]
    DoesNotFit {
        /// Particles asked for.
        particles: usize,
        /// Free lattice sites.
        capacity: usize,
    },
    /// The bed still moves after [`MAX_SETTLE_TIME`].
    #[error(
        "filling the drum: the bed did not settle within {MAX_SETTLE_TIME} s (mean kinetic \
         energy still above {threshold:.2e} J per particle): check the material and the time step"
    )]
    NotSettled {
        /// The kinetic energy per particle that counts as settled, J.
        threshold: f64,
    },
    /// The settling simulation failed.
    #[error("settling the bed: {0}")]
    Sim(SimError),
}

impl FillError {
    /// Whether the inputs are the cause (too many particles for the drum).
    pub fn is_bad_input(&self) -> bool {
        matches!(self, FillError::DoesNotFit { .. })
    }
}
