//! Filling a drum and settling the bed, with an on-disk cache of settled beds.
//!
//! Two procedures, chosen by the particle count (guide 2, "Filling"):
//! - lattice (every count that fits it): particles are placed without overlap on a cubic
//!   lattice (spacing 1.02 x the largest diameter) inside the drum, clear of the shell, the end
//!   walls and the internals, taking the lowest lattice sites first with a small seeded jitter;
//!   radii are drawn from the material's size histogram. The bed then settles under gravity in
//!   the resting drum until the mean kinetic energy per particle is below `SETTLED_SPEED`
//!   squared times half the mean mass (a mean speed of about 2 mm/s), checked every 0.02 s of
//!   simulated time.
//! - dense (more than the lattice holds, up to the bulk packing `BULK_PACKING`): rounds of
//!   random sequential insertion bottom-up into the space the bed leaves (`insert_round`), each
//!   round settled as above, until all particles are in.

use std::collections::HashMap;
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
/// Version of the dense filling (rounds of random insertion); part of the cache key of dense
/// beds only, so lattice beds keep their keys and bits.
pub const DENSE_VERSION: u32 = 1;
/// Solid fraction up to which the dense filling promises to place the particles, of the drum's
/// volume outside the internals less a layer `WALL_LAYER` thick at the shell and the end walls:
/// the random loose packing of frictional spheres, the least a settled bed reaches (0.55-0.64
/// by friction), so that the bed the rounds build always holds the count.
pub const BULK_PACKING: f64 = 0.55;
/// Thickness of the layer at the shell and the end walls left out of the volume that holds
/// `BULK_PACKING`, in mean particle diameters (spheres pack looser next to a wall).
pub const WALL_LAYER: f64 = 0.25;
/// Random positions tried for one particle in one slab of the dense filling before the slab
/// moves up.
const ATTEMPTS: usize = 100;
/// Mean particle speed below which a bed counts as settled, m/s.
pub const SETTLED_SPEED: f64 = 0.002;
/// Mean particle speed at which a round of the dense filling other than the last counts as
/// settled, m/s: the next round starts from rest anyway, and only needs the bed to be down.
pub const ROUND_SPEED: f64 = 0.01;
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

/// Most particles the cubic lattice holds in this drum (the lattice filling's limit).
pub fn lattice_capacity(geometry: &DrumGeometry, material: &DrumMaterial) -> usize {
    lattice_sites(geometry, material).len()
}

/// Most particles the filling places in this drum: what the lattice holds, or the count at the
/// bulk packing `BULK_PACKING` of the drum's volume outside the internals and the wall layer
/// (`WALL_LAYER`), whichever is more.
pub fn capacity(geometry: &DrumGeometry, material: &DrumMaterial) -> usize {
    let layer = WALL_LAYER * material.mean_diameter();
    let inner = std::f64::consts::PI
        * (geometry.radius - layer).max(0.0).powi(2)
        * (geometry.length - 2.0 * layer).max(0.0);
    let plates: f64 = geometry
        .plates(0.0)
        .iter()
        .flat_map(|p| p.points.windows(2).map(|s| (s[1] - s[0]).norm()))
        .sum::<f64>()
        * geometry.plate_thickness
        * geometry.length;
    let free = (inner - plates).max(0.0);
    let dense = (BULK_PACKING * free / material.mean_particle_volume()).floor() as usize;
    lattice_capacity(geometry, material).max(dense)
}

/// How a bed of `n` particles is filled.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Method {
    /// Lowest free sites of the cubic lattice, one settling.
    Lattice,
    /// Rounds of random insertion and settling.
    Dense,
}

/// The procedure that fills `n` particles: the lattice wherever it holds them (the beds that
/// fitted before the dense filling keep their bits), the dense filling above that.
pub fn method(geometry: &DrumGeometry, material: &DrumMaterial, n: usize) -> Method {
    if n <= lattice_capacity(geometry, material) {
        Method::Lattice
    } else {
        Method::Dense
    }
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
    /// `DENSE_VERSION` for a dense bed; absent for a lattice bed (so its key is as before).
    #[serde(skip_serializing_if = "Option::is_none")]
    dense: Option<u32>,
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
        dense: (method(geometry, material, n) == Method::Dense).then_some(DENSE_VERSION),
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
    let world = match method(geometry, material, n) {
        Method::Lattice => settle(
            place(geometry, material, n, seed)?,
            geometry,
            material,
            dt,
            (0.0, SETTLED_SPEED),
            &mut progress,
        )?,
        Method::Dense => {
            let most = capacity(geometry, material);
            if n > most {
                return Err(FillError::DoesNotFit {
                    particles: n,
                    capacity: most,
                });
            }
            fill_dense(geometry, material, n, seed, dt, &mut progress)?
        }
    };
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

/// Settles `particles` in the resting drum until their mean kinetic energy is that of a mean
/// speed `speed` (see the module documentation); `progress` gets `time0` plus the settling time
/// so far. The world's time is this settling's time.
fn settle(
    particles: Particles,
    geometry: &DrumGeometry,
    material: &DrumMaterial,
    dt: f64,
    (time0, speed): (f64, f64),
    progress: &mut impl FnMut(f64),
) -> Result<World, FillError> {
    let n = particles.len();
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
    let threshold = 0.5 * mean_mass * speed * speed;
    let check = (0.02 / dt).ceil() as u64;
    loop {
        world.run(check).map_err(FillError::Sim)?;
        progress(time0 + world.time);
        let e = world.energy();
        if (e.translational + e.rotational) / n.max(1) as f64 <= threshold {
            break;
        }
        if world.time > MAX_SETTLE_TIME {
            return Err(FillError::NotSettled { threshold });
        }
    }
    Ok(world)
}

/// Radii of `n` particles drawn from the size histogram.
fn draw_radii(material: &DrumMaterial, n: usize, rng: &mut Xoshiro256PlusPlus) -> Vec<f64> {
    let dist = material.size_distribution();
    (0..n)
        .map(|_| {
            let mut u = uniform(rng);
            let mut d = dist.last().expect("validated").0;
            for &(di, fi) in &dist {
                if u < fi {
                    d = di;
                    break;
                }
                u -= fi;
            }
            0.5 * d
        })
        .collect()
}

/// The dense filling: radii drawn in a seeded order, then rounds of `insert_round` (as many of
/// the remaining particles, in order, as find room without overlap) each followed by a settling
/// of the whole bed, until all are in; a round that finds no room is a compaction instead (the
/// bed settled without friction and rolling resistance). The returned world's time is the
/// total settling time.
fn fill_dense(
    geometry: &DrumGeometry,
    material: &DrumMaterial,
    n: usize,
    seed: u64,
    dt: f64,
    progress: &mut impl FnMut(f64),
) -> Result<World, FillError> {
    let table = material.pair_table();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let radii = draw_radii(material, n, &mut rng);
    let (_, dmax) = material.diameter_range();
    let mut bed: Vec<(Vector3<f64>, f64)> = Vec::new();
    let mut time = 0.0;
    let mut rounds = 0;
    // The same material without friction and rolling resistance, for compacting a bed that
    // left no room.
    let mut slippery = material.clone();
    for i in [&mut slippery.particle_particle, &mut slippery.particle_wall] {
        i.sliding_friction = 0.0;
        i.rolling = crate::dem::Rolling::NONE;
    }
    let mut compacted = false;
    loop {
        let added = insert_round(geometry, dmax, &bed, &radii[bed.len()..], &mut rng);
        rounds += 1;
        let settling = if added.is_empty() {
            // A powder with strong friction or rolling resistance settles looser than
            // BULK_PACKING: the bed settles once more without them, packing closer, and the
            // next round fills what that frees.
            if compacted || bed.is_empty() {
                return Err(FillError::Jammed {
                    particles: n,
                    placed: bed.len(),
                    rounds,
                });
            }
            compacted = true;
            &slippery
        } else {
            compacted = false;
            material
        };
        let mut p = Particles::default();
        for &(x, r) in bed.iter().chain(&added) {
            p.push(&table, PARTICLE, r, x);
        }
        let last = bed.len() + added.len() == n;
        let speed = if last { SETTLED_SPEED } else { ROUND_SPEED };
        let mut world = settle(p, geometry, settling, dt, (time, speed), progress)?;
        time += world.time;
        if last {
            world.time = time;
            return Ok(world);
        }
        let w = &world.particles;
        bed = w
            .position
            .iter()
            .copied()
            .zip(w.radius.iter().copied())
            .collect();
    }
}

/// One round of random sequential insertion: the particles of `radii`, in order, each at a
/// random position (seeded) in a horizontal slab two largest diameters high that starts at the
/// bottom of the drum, clear of the shell, the end walls, the internals, the `bed` and the
/// particles placed before it by a gap of 1 % of the largest diameter. A particle that finds no
/// room in `ATTEMPTS` tries moves the slab up a quarter diameter; the round ends when the slab
/// is above the drum for the particle at hand. Returns the positions and radii placed (the
/// first of `radii`).
fn insert_round(
    geometry: &DrumGeometry,
    dmax: f64,
    bed: &[(Vector3<f64>, f64)],
    radii: &[f64],
    rng: &mut Xoshiro256PlusPlus,
) -> Vec<(Vector3<f64>, f64)> {
    let gap = 0.01 * dmax;
    let big = geometry.radius;
    let length = geometry.length;
    let half_plate = 0.5 * geometry.plate_thickness;
    let segments: Vec<(Vector2<f64>, Vector2<f64>)> = geometry
        .plates(0.0)
        .iter()
        .flat_map(|p| {
            p.points
                .windows(2)
                .map(|s| (s[0], s[1]))
                .collect::<Vec<_>>()
        })
        .collect();
    // The same distance as `DrumGeometry::plate_clearance`, without rebuilding the plates.
    let clearance = |q: Vector2<f64>| {
        segments.iter().fold(f64::INFINITY, |best, &(a, b)| {
            let d = b - a;
            let t = ((q - a).dot(&d) / d.norm_squared()).clamp(0.0, 1.0);
            best.min((q - (a + d * t)).norm() - half_plate)
        })
    };
    // Cells of one largest contact distance: a particle's overlaps lie in its 27 cells.
    let cell = dmax + gap;
    let key = |x: &Vector3<f64>| {
        (
            ((x.x + big) / cell).floor() as i32,
            ((x.y + big) / cell).floor() as i32,
            (x.z / cell).floor() as i32,
        )
    };
    let mut all: Vec<(Vector3<f64>, f64)> = bed.to_vec();
    let mut grid: HashMap<(i32, i32, i32), Vec<u32>, CellHash> = HashMap::default();
    for (i, (x, _)) in all.iter().enumerate() {
        grid.entry(key(x)).or_default().push(i as u32);
    }
    let height = 2.0 * dmax;
    let mut y0 = -big;
    for &r in radii {
        let reach = r + gap;
        let mut placed = None;
        while placed.is_none() {
            let lo = y0.max(-big + reach);
            let hi = (y0 + height).min(big - reach);
            if lo > hi {
                break;
            }
            for _ in 0..ATTEMPTS {
                let y = lo + (hi - lo) * uniform(rng);
                let w = ((big - reach).powi(2) - y * y).max(0.0).sqrt();
                let x = Vector3::new(
                    (2.0 * uniform(rng) - 1.0) * w,
                    y,
                    reach + (length - 2.0 * reach) * uniform(rng),
                );
                if length < 2.0 * reach || clearance(x.xy()) < reach {
                    continue;
                }
                let (cx, cy, cz) = key(&x);
                let free = (-1..=1).all(|i| {
                    (-1..=1).all(|j| {
                        (-1..=1).all(|k| {
                            grid.get(&(cx + i, cy + j, cz + k)).is_none_or(|c| {
                                c.iter().all(|&o| {
                                    let (xo, ro) = all[o as usize];
                                    (x - xo).norm_squared() >= (r + ro + gap).powi(2)
                                })
                            })
                        })
                    })
                });
                if free {
                    placed = Some(x);
                    break;
                }
            }
            if placed.is_none() {
                y0 += 0.25 * dmax;
            }
        }
        let Some(x) = placed else { break };
        grid.entry(key(&x)).or_default().push(all.len() as u32);
        all.push((x, r));
    }
    all.split_off(bed.len())
}

/// A cheap hasher for grid cells (std's SipHash is several times slower here; only lookups
/// are made, so the order of the map never matters).
type CellHash = std::hash::BuildHasherDefault<CellHasher>;

#[derive(Default)]
struct CellHasher(u64);

impl std::hash::Hasher for CellHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.write_u64(b as u64);
        }
    }
    fn write_i32(&mut self, v: i32) {
        self.write_u64(v as u32 as u64);
    }
    fn write_u64(&mut self, v: u64) {
        self.0 = (self.0.rotate_left(21) ^ v).wrapping_mul(0x9e37_79b9_7f4a_7c15);
    }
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
    if lattice_capacity(geometry, material) == 0 {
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
    /// The dense filling found no room for the remaining particles, even after compacting
    /// the bed (it settled looser than `BULK_PACKING`).
    #[error(
        "filling the drum: only {placed} of {particles} particles found room after {rounds} \
         rounds of filling and settling, the last a compaction without friction (the bed packs \
         looser than the filling assumes): lower the fill level or the particle count"
    )]
    Jammed {
        /// Particles asked for.
        particles: usize,
        /// Particles in the settled bed when no more found room.
        placed: usize,
        /// Rounds run.
        rounds: usize,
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
    /// Turning the settled bed to its rolling state (warm start) failed.
    #[error("turning the settled bed to its rolling state (warm start): {0}")]
    Rolling(SimError),
}

impl FillError {
    /// Whether the inputs are the cause (too many particles for the drum).
    pub fn is_bad_input(&self) -> bool {
        matches!(self, FillError::DoesNotFit { .. })
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::config::material::MaterialFile;

    /// A fine powder of the drum tester's kind, scaled up: 2.1-3.0 mm spheres (the tester's
    /// spread of sizes), E 5e6 Pa, restitution 0.3.
    fn powder() -> DrumMaterial {
        let mut m = MaterialFile::builtin("dry").unwrap();
        m.name = "powder".into();
        m.particle.density = 1580.0;
        m.particle.youngs_modulus = 5e6;
        m.particle.poisson_ratio = 0.3;
        m.particle.size_classes_mm = (0..10).map(|k| 2.1 + 0.1 * k as f64).collect();
        m.particle.size_fractions = vec![
            0.0065, 0.0739, 0.2625, 0.2525, 0.1701, 0.1053, 0.0689, 0.0366, 0.0186, 0.0051,
        ];
        m.wall.youngs_modulus = 5e6;
        for i in [&mut m.particle_particle, &mut m.particle_wall] {
            i.restitution = 0.3;
            i.sliding_friction = 0.5;
        }
        m
    }

    fn small_drum() -> DrumGeometry {
        DrumGeometry::configuration("0L+0I", 0.06, 0.012, 0.0, 18.0).unwrap()
    }

    /// Largest overlap of two particles of `bed`, over the smaller radius.
    fn worst_overlap(bed: &SettledBed) -> f64 {
        let x: Vec<Vector3<f64>> = bed.positions.iter().map(|p| Vector3::from(*p)).collect();
        let mut worst: f64 = 0.0;
        for i in 0..x.len() {
            for j in i + 1..x.len() {
                let (ri, rj) = (bed.radii[i], bed.radii[j]);
                let overlap = ri + rj - (x[i] - x[j]).norm();
                worst = worst.max(overlap / ri.min(rj));
            }
        }
        worst
    }

    /// `f` on a pool of `threads` threads (tests of thread-count independence use it too).
    pub(crate) fn on_threads<T: Send>(threads: usize, f: impl FnOnce() -> T + Send) -> T {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(f)
    }

    #[test]
    fn a_dense_fill_at_the_bulk_maximum_settles_exact_inside_and_deterministic() {
        let g = small_drum();
        let m = powder();
        let dt = crate::drum::auto_dt(&g, &m, None);
        let n = capacity(&g, &m);
        // The lattice refuses this count.
        assert!(n > 2 * lattice_capacity(&g, &m), "{n}");
        assert!(place(&g, &m, n, 7).is_err());
        assert_eq!(method(&g, &m, n), Method::Dense);
        let fill = || settled_bed(&g, &m, n, 7, dt, None, |_| {}).unwrap();
        let a = on_threads(1, fill);
        let b = on_threads(2, fill);
        assert_eq!(a.radii.len(), n);
        assert_eq!(a.positions.len(), n);
        assert!(outside(&g, &a).is_none(), "{:?}", outside(&g, &a));
        // At rest under gravity (E 5e6 Pa, a bed 40 mm deep) the contacts, walls included,
        // overlap by under 3 % of the smaller radius (the engine stops at 30 %).
        let worst = worst_overlap(&a);
        assert!(worst < 0.03, "overlap {worst}");
        for (x, r) in a.positions.iter().zip(&a.radii) {
            let shell = Vector2::new(x[0], x[1]).norm() + r - g.radius;
            let ends = (r - x[2]).max(x[2] + r - g.length);
            assert!(shell.max(ends) < 0.03 * r, "{x:?} r {r}");
        }
        assert_eq!(a.positions, b.positions);
        assert_eq!(a.radii, b.radii);
        assert!(a.settle_time > 0.0);
    }

    #[test]
    fn a_dense_fill_of_a_powder_that_packs_loose_still_reaches_the_bulk_maximum() {
        // Strong friction and rolling resistance (1.0, 1.0 R*): poured, such a powder settles
        // looser than BULK_PACKING (as the drum tester's, 0.561 and 0.293 R*, does in its drum).
        let g = small_drum();
        let mut m = powder();
        for i in [&mut m.particle_particle, &mut m.particle_wall] {
            i.sliding_friction = 1.0;
            i.rolling = crate::dem::Rolling::study(1.0, crate::dem::RollingUnit::Radius);
        }
        let dt = crate::drum::auto_dt(&g, &m, None);
        let n = capacity(&g, &m);
        let bed = settled_bed(&g, &m, n, 5, dt, None, |_| {}).unwrap();
        assert_eq!(bed.radii.len(), n);
        assert!(outside(&g, &bed).is_none(), "{:?}", outside(&g, &bed));
        assert!(worst_overlap(&bed) < 0.03);
    }

    #[test]
    fn a_dense_fill_keeps_clear_of_lifters_and_crosses() {
        let g = DrumGeometry::configuration("10L+1I", 0.06, 0.012, 0.0, 18.0).unwrap();
        let m = powder();
        let dt = crate::drum::auto_dt(&g, &m, None);
        let n = 2 * lattice_capacity(&g, &m);
        assert!(n < capacity(&g, &m));
        let bed = settled_bed(&g, &m, n, 3, dt, None, |_| {}).unwrap();
        assert_eq!(bed.radii.len(), n);
        assert!(outside(&g, &bed).is_none(), "{:?}", outside(&g, &bed));
        for (x, r) in bed.positions.iter().zip(&bed.radii) {
            let c = g.plate_clearance(Vector2::new(x[0], x[1]));
            assert!(c > 0.99 * r, "{x:?} r {r}: {c}");
        }
        assert!(worst_overlap(&bed) < 0.03);
    }

    #[test]
    fn above_the_bulk_maximum_the_fill_is_refused_naming_count_and_maximum() {
        let g = small_drum();
        let m = powder();
        let most = capacity(&g, &m);
        let e = settled_bed(&g, &m, most + 1, 7, 1e-5, None, |_| panic!("filled")).unwrap_err();
        assert!(e.is_bad_input());
        let text = e.to_string();
        assert!(
            text.contains(&format!("{} particles", most + 1))
                && text.contains(&format!("at most {most}"))
                && text.contains("lower the fill level or the particle count"),
            "{text}"
        );
    }

    #[test]
    fn a_bed_that_fits_the_lattice_keeps_its_key_and_bits() {
        // The bed of `drum::cached_bed_is_reused_and_keyed_by_inputs` as the lattice filling
        // made it before the dense filling came (its key and a hash of its bits; the demo
        // calibration's cached beds were checked the same way, key and bits).
        let g = DrumGeometry::configuration("0L+0I", 0.12, 0.04, 0.0, 18.0).unwrap();
        let m = MaterialFile::builtin("dry").unwrap();
        let dt = crate::drum::auto_dt(&g, &m, None);
        assert_eq!(method(&g, &m, 60), Method::Lattice);
        let bed = settled_bed(&g, &m, 60, 3, dt, None, |_| {}).unwrap();
        let bits: Vec<u8> = bed
            .positions
            .iter()
            .flatten()
            .chain(&bed.radii)
            .chain([&bed.settle_time])
            .flat_map(|v| v.to_bits().to_le_bytes())
            .collect();
        assert_eq!(bed.key, "02bf3fd6ce8e66ee");
        assert_eq!(format!("{:016x}", stable_hash(&bits)), "af53cea0c9ddbec0");
    }
}
