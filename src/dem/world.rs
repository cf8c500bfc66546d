//! The world and its time step.

use std::time::Instant;

use nalgebra::Vector3;
use thiserror::Error;

use super::contact::hertz_energy;
use super::material::PairTable;
use super::neighbours::Neighbours;
use super::pair::PairSlot;
use super::particles::Particles;
use super::simd::Kernel;
use super::simd::team::{Team, WorkClock};
use super::stage::gather::{self, GatherInput, WallHistory};
use super::stage::{GATHER_CHUNK, integrate, pairs};
use super::walls::Wall;

/// Errors of building or stepping a world.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum SimError {
    /// The set-up is inconsistent (names the part and the value).
    #[error("invalid simulation set-up: {0}")]
    Setup(String),
    /// The integration became unstable.
    #[error(
        "simulation unstable at step {step} (t = {time:.6} s): particle {particle} {reason}; \
         reduce the time step (dt = {dt:.3e} s now), or lower the impact speeds or check the \
         stiffness"
    )]
    BlowUp {
        /// Step index at which it happened.
        step: u64,
        /// Simulated time, s.
        time: f64,
        /// Particle index.
        particle: usize,
        /// What was wrong.
        reason: String,
        /// The time step in use, s.
        dt: f64,
    },
}

/// Tunables of the engine that are not physics.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WorldSettings {
    /// Verlet skin, m; `None` picks 0.3 of the smallest radius.
    pub skin: Option<f64>,
    /// Overlap over radius that stops the run as unstable.
    pub max_overlap_ratio: f64,
    /// Renumber the particles in space order (`order::spatial_order`) when the world is made
    /// and at every step index that is a multiple of this; `None` keeps their order. The bed
    /// moves, and its order in memory decays with it: on the `plain` bench drum at 5 rpm the
    /// share of candidate pairs within one chunk of 64 particles fell from 63 % to 20 % in
    /// 6 s of rolling without renumbering. A world of fewer than `SORT_MIN_PARTICLES` is
    /// never renumbered (it fits in the caches and is not shared out between threads).
    pub sort_interval: Option<u64>,
    /// Which build of the force stages runs (`Kernel::detect()`, the best the CPU has, by
    /// default; every kernel gives the same bits).
    pub kernel: Kernel,
}

/// Fewest particles for which a world renumbers its particles in space order.
pub const SORT_MIN_PARTICLES: usize = TEAM_MIN_PARTICLES;

impl Default for WorldSettings {
    fn default() -> Self {
        WorldSettings {
            skin: None,
            max_overlap_ratio: 0.3,
            sort_interval: Some(1000),
            kernel: Kernel::detect(),
        }
    }
}

/// Energies of the system, J.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Energy {
    /// Sum of m v^2 / 2.
    pub translational: f64,
    /// Sum of I w^2 / 2.
    pub rotational: f64,
    /// Sum of -m g . x (zero at the origin).
    pub gravitational: f64,
    /// Elastic energy of the normal Hertz springs.
    pub elastic: f64,
}

impl Energy {
    /// Total mechanical energy, J.
    pub fn total(&self) -> f64 {
        self.translational + self.rotational + self.gravitational + self.elastic
    }
}

/// Wall-clock time spent in each stage of the step, s (for benchmarks and profiles).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StageTimes {
    /// Opening half kick and drift (of the first step of each `run`; the others are fused
    /// into the gather).
    pub kick_drift: f64,
    /// Neighbour-list rebuilds.
    pub neighbours: f64,
    /// Pair contacts.
    pub pairs: f64,
    /// Gather, wall contacts, closing half kick (and the fused opening kick and drift).
    pub gather_walls: f64,
    /// Time inside the parallel stages' chunks, summed over threads (0 unless
    /// [`World::time_work`] is on): on T threads the stages cannot take less than work / T.
    pub work: f64,
}

/// The dynamic state of a world (see `World::checkpoint`).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Checkpoint {
    /// Simulated time, s.
    pub time: f64,
    /// Steps taken.
    pub step_index: u64,
    /// Time step, s.
    pub dt: f64,
    /// Radii, m (identify the particle set).
    pub radius: Vec<f64>,
    /// Positions, m.
    pub position: Vec<[f64; 3]>,
    /// Velocities, m/s.
    pub velocity: Vec<[f64; 3]>,
    /// Angular velocities, rad/s.
    pub angular_velocity: Vec<[f64; 3]>,
    /// Forces of the last step, N.
    pub force: Vec<[f64; 3]>,
    /// Torques of the last step, N m.
    pub torque: Vec<[f64; 3]>,
    /// Wall rotation angles, rad.
    pub wall_angles: Vec<f64>,
    /// Non-zero tangential springs of particle pairs (i, j, spring in m).
    pub springs: Vec<(u32, u32, [f64; 3])>,
    /// Tangential springs of wall contacts (particle, wall-feature key, spring in m).
    pub wall_springs: Vec<(u32, u32, [f64; 3])>,
    /// The id of each particle (the arrays above are in the world's order, which
    /// renumbering changes); empty in checkpoints from before renumbering (ids in order).
    #[serde(default)]
    pub id: Vec<u32>,
}

/// Fewest particles for which `World::run` shares its steps with the pool's other threads.
const TEAM_MIN_PARTICLES: usize = 256;

/// Particles, walls, pair parameters and the state of the contacts.
#[derive(Clone, Debug)]
pub struct World {
    /// The spheres.
    pub particles: Particles,
    /// The walls.
    pub walls: Vec<Wall>,
    /// Materials and pair parameters.
    pub table: PairTable,
    /// Gravity, m/s^2.
    pub gravity: Vector3<f64>,
    /// Time step, s.
    pub dt: f64,
    /// Simulated time, s.
    pub time: f64,
    /// Steps taken.
    pub step_index: u64,
    settings: WorldSettings,
    neighbours: Neighbours,
    slots: Vec<PairSlot>,
    wall_history: Vec<WallHistory>,
    times: StageTimes,
    /// Counts chunk times when on (`time_work`).
    work: Option<WorkClock>,
}

impl World {
    /// Builds a world and evaluates the initial forces. Fails when a material pair that can
    /// meet has no coefficients, a wall is malformed, or dt is not positive.
    pub fn new(
        particles: Particles,
        walls: Vec<Wall>,
        table: PairTable,
        gravity: Vector3<f64>,
        dt: f64,
        settings: WorldSettings,
    ) -> Result<World, SimError> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(SimError::Setup(format!(
                "time step dt = {dt} s must be positive"
            )));
        }
        let nmat = table.materials().len();
        let mut used: Vec<usize> = particles.material.iter().map(|&m| m as usize).collect();
        used.sort_unstable();
        used.dedup();
        for w in &walls {
            w.validate().map_err(|e| SimError::Setup(e.to_string()))?;
            if w.material >= nmat {
                return Err(SimError::Setup(format!(
                    "wall '{}' has material index {} but there are {nmat} materials",
                    w.name, w.material
                )));
            }
        }
        for &a in &used {
            if a >= nmat {
                return Err(SimError::Setup(format!(
                    "a particle has material index {a} but there are {nmat} materials"
                )));
            }
            for &b in used.iter().chain(walls.iter().map(|w| &w.material)) {
                table
                    .check_pair(a, b)
                    .map_err(|e| SimError::Setup(e.to_string()))?;
            }
        }
        if walls.len() > u16::MAX as usize {
            return Err(SimError::Setup(format!(
                "{} walls, at most {} supported",
                walls.len(),
                u16::MAX
            )));
        }
        let skin = settings
            .skin
            .unwrap_or_else(|| 0.3 * particles.min_radius());
        let skin_ok = skin.is_finite() && skin > 0.0;
        if !particles.is_empty() && !skin_ok {
            return Err(SimError::Setup(format!(
                "Verlet skin = {skin} m must be positive"
            )));
        }
        let n = particles.len();
        let mut world = World {
            particles,
            walls,
            table,
            gravity,
            dt,
            time: 0.0,
            step_index: 0,
            settings,
            neighbours: Neighbours::new(skin),
            slots: Vec::new(),
            wall_history: vec![WallHistory::default(); n],
            times: StageTimes::default(),
            work: None,
        };
        if world.sorts() {
            world.renumber();
        }
        world.neighbours.build(&world.particles, &world.walls);
        // Forces at t = 0 for the first half kick (no velocity change, no history).
        world.forces(0.0, 0.0, false, &Team::solo())?;
        Ok(world)
    }

    /// Advances one step of velocity Verlet.
    pub fn step(&mut self) -> Result<(), SimError> {
        self.run(1)
    }

    /// Runs `steps` steps of velocity Verlet, stopping at the first error. A step is these
    /// stages (`dem::stage` for the parallel ones), each one named call:
    ///
    /// 1. kick and drift (`integrate::kick_drift`): opening half kick with the last forces,
    ///    then drift (for the first step of a call; the others have it fused into the gather);
    /// 2. walls: prescribed wall motion to the end of the step;
    /// 3. order and neighbours (`update_neighbours`): renumbering in space order every
    ///    `sort_interval` steps, Verlet lists rebuilt past half the skin;
    /// 4. pairs (`pairs::pair_forces`): each candidate pair's law into its two slots;
    /// 5. gather (`gather::gather_walls_kick`): per particle its slots, walls and gravity, the
    ///    closing half kick and the blow-up guard.
    ///
    /// Between two steps of one call the closing half kick of the one and the opening half kick and drift of the
    /// next share one pass over the particles (the same arithmetic as separate steps, so the
    /// results are bit-identical to `steps` calls of [`World::step`]); the state is
    /// synchronised (positions and velocities at one time) when it returns without error.
    pub fn run(&mut self, steps: u64) -> Result<(), SimError> {
        if steps == 0 {
            return Ok(());
        }
        // The pool's threads stay together over the steps of this call (see `team`); a world
        // of a few chunks of particles (a verification case, say) has nothing to share.
        let small = self.particles.len() < TEAM_MIN_PARTICLES;
        let work = self.work.take();
        let mut steps_on = |team: &Team| {
            let t0 = Instant::now();
            // Half kick with the last forces, then drift; tells how far particles moved.
            let reference = self.neighbours.reference();
            let mut moved = integrate::kick_drift(&mut self.particles, reference, self.dt, team);
            self.times.kick_drift += t0.elapsed().as_secs_f64();
            for s in 0..steps {
                moved = self.finish_step(moved, s + 1 < steps, team)?;
            }
            Ok(())
        };
        let out = if small {
            steps_on(&Team::solo_timed(work.as_ref()))
        } else {
            Team::with_timed(work.as_ref(), steps_on)
        };
        if let Some(w) = work {
            self.times.work = w.seconds();
            self.work = Some(w);
        }
        out
    }

    /// Whether this world renumbers its particles (`WorldSettings::sort_interval`).
    fn sorts(&self) -> bool {
        self.settings.sort_interval.is_some() && self.particles.len() >= SORT_MIN_PARTICLES
    }

    /// Renumbers the particles in space order, with everything kept per particle or per
    /// pair; the neighbour lists must be built next.
    fn renumber(&mut self) {
        let order = super::order::spatial_order(&self.particles.position, GATHER_CHUNK);
        self.apply_order(&order);
    }

    /// Renumbers the particles so that the new particle k is the old `order[k]`.
    fn apply_order(&mut self, order: &[u32]) {
        self.particles.permute(order);
        let history: Vec<WallHistory> = order
            .iter()
            .map(|&o| self.wall_history[o as usize])
            .collect();
        self.wall_history.copy_from_slice(&history);
        self.neighbours.renumber(&super::order::inverse(order));
    }

    /// Per thread of the team (the calling thread first) since [`World::time_work`] was turned
    /// on: seconds inside chunks and chunks run (empty when it is off).
    pub fn work_by_thread(&self) -> Vec<(f64, u64)> {
        self.work
            .as_ref()
            .map_or_else(Vec::new, WorkClock::by_member)
    }

    /// Counts from now on the time spent inside the chunks of the parallel stages, summed over
    /// the threads (`StageTimes::work`; two clock reads per chunk of 64 particles), or stops.
    pub fn time_work(&mut self, on: bool) {
        self.work = on.then(WorkClock::default);
        self.times.work = 0.0;
    }

    /// The rest of a step after the drift by up to `moved` since the last neighbour build:
    /// the stages below, in order (with `fuse_next`, the gather also does the next step's
    /// opening kick and drift, and returns its `moved`).
    fn finish_step(&mut self, moved: f64, fuse_next: bool, team: &Team) -> Result<f64, SimError> {
        let dt = self.dt;
        // Walls: prescribed motion to the end of the step.
        for w in &mut self.walls {
            w.motion.advance(dt);
        }
        // Order and neighbours: renumbering now and then, Verlet lists past half the skin.
        self.update_neighbours(moved, team);
        self.time += dt;
        self.step_index += 1;
        // Pairs, then gather: contact forces at the new positions, the closing half kick.
        self.forces(dt, 0.5 * dt, fuse_next, team)
    }

    /// Now and then the particles are renumbered in space order (at step indices fixed in
    /// advance, so that a resumed run does it where the uninterrupted one did; not at step 0,
    /// as the world was renumbered when it was made); the lists are then built again.
    /// Otherwise Verlet lists: rebuilt only past half the skin, springs carried over.
    fn update_neighbours(&mut self, moved: f64, team: &Team) {
        let t0 = Instant::now();
        let sort_now = self.sorts()
            && self
                .settings
                .sort_interval
                .is_some_and(|k| k > 0 && self.step_index > 0 && self.step_index % k == 0);
        if sort_now {
            self.renumber();
        }
        if sort_now || self.neighbours.needs_rebuild(moved, &self.walls) {
            self.neighbours.build_on(team, &self.particles, &self.walls);
            self.times.neighbours += t0.elapsed().as_secs_f64();
        }
    }

    /// The force stages at the current positions, then the closing half kick of `half_kick`
    /// (0: forces only); with `fuse_next` also the next step's opening kick and drift.
    fn forces(
        &mut self,
        dt: f64,
        half_kick: f64,
        fuse_next: bool,
        team: &Team,
    ) -> Result<f64, SimError> {
        let t0 = Instant::now();
        // Pairs: geometry + law, one independent slot per pair side.
        let pair_deepest = pairs::pair_forces(
            &self.particles,
            &self.table,
            &mut self.neighbours,
            &mut self.slots,
            dt,
            self.settings.kernel,
            team,
        );
        let t1 = Instant::now();
        self.times.pairs += (t1 - t0).as_secs_f64();
        // Per particle: gather pairs, walls, gravity; closing half kick; guard.
        let input = GatherInput {
            table: &self.table,
            nb: &self.neighbours,
            slots: &self.slots,
            walls: &self.walls,
            gravity: self.gravity,
            dt,
            half_kick,
            max_overlap_ratio: self.settings.max_overlap_ratio,
            pair_deepest,
            fuse_next,
            kernel: self.settings.kernel,
        };
        let (fault, moved) =
            gather::gather_walls_kick(&mut self.particles, &mut self.wall_history, &input, team);
        self.times.gather_walls += t1.elapsed().as_secs_f64();
        match fault {
            None => Ok(moved),
            Some(f) => Err(SimError::BlowUp {
                step: self.step_index,
                time: self.time,
                particle: f.particle,
                reason: f.reason,
                dt: self.dt,
            }),
        }
    }

    /// Time spent per stage so far, s.
    pub fn stage_times(&self) -> StageTimes {
        self.times
    }

    /// Number of candidate pairs in the Verlet list.
    pub fn candidate_pairs(&self) -> usize {
        self.neighbours.pairs.len()
    }

    /// Number of neighbour-list builds so far.
    pub fn neighbour_builds(&self) -> u64 {
        self.neighbours.builds
    }

    /// Number of touching particle pairs and particle–wall contacts.
    pub fn contact_count(&self) -> (usize, usize) {
        let p = &self.particles;
        let pairs = self
            .neighbours
            .pairs
            .iter()
            .filter(|&&[i, j]| {
                let (i, j) = (i as usize, j as usize);
                let reach = p.radius[i] + p.radius[j];
                (p.position[i] - p.position[j]).norm_squared() < reach * reach
            })
            .count();
        let walls = self.wall_history.iter().map(|h| h.len()).sum();
        (pairs, walls)
    }

    /// The complete dynamic state, enough to continue bit-identically with `restore`.
    pub fn checkpoint(&self) -> Checkpoint {
        let v3 = |v: &[Vector3<f64>]| v.iter().map(|x| [x.x, x.y, x.z]).collect();
        let p = &self.particles;
        let nb = &self.neighbours;
        Checkpoint {
            time: self.time,
            step_index: self.step_index,
            dt: self.dt,
            radius: p.radius.clone(),
            position: v3(&p.position),
            velocity: v3(&p.velocity),
            angular_velocity: v3(&p.angular_velocity),
            force: v3(&p.force),
            torque: v3(&p.torque),
            wall_angles: self.walls.iter().map(|w| w.motion.angle()).collect(),
            springs: nb
                .pairs
                .iter()
                .zip(&nb.springs)
                .filter(|(_, s)| s.norm_squared() > 0.0)
                .map(|(&[i, j], s)| (i, j, [s.x, s.y, s.z]))
                .collect(),
            wall_springs: self
                .wall_history
                .iter()
                .enumerate()
                .flat_map(|(i, h)| {
                    h.entries()
                        .map(move |(k, s)| (i as u32, k, [s.x, s.y, s.z]))
                })
                .collect(),
            id: p.id.clone(),
        }
    }

    /// Continues from a checkpoint of a world with the same particles, walls and materials.
    /// The neighbour lists are rebuilt; that changes no force, so the run continues exactly as
    /// it would have without the interruption.
    pub fn restore(&mut self, c: &Checkpoint) -> Result<(), SimError> {
        let n = self.particles.len();
        // The checkpoint's numbering first (ids in order when it has none).
        let ids: Vec<u32> = if c.id.is_empty() {
            (0..n as u32).collect()
        } else {
            c.id.clone()
        };
        let mut seen = vec![false; n];
        let ids_ok = ids.len() == n
            && ids
                .iter()
                .all(|&id| (id as usize) < n && !std::mem::replace(&mut seen[id as usize], true));
        if !ids_ok {
            return Err(SimError::Setup(
                "the checkpoint's particle ids are not those of this set-up: start afresh \
                 without --resume"
                    .into(),
            ));
        }
        let index_of = self.particles.index_of();
        let order: Vec<u32> = ids.iter().map(|&id| index_of[id as usize]).collect();
        self.apply_order(&order);
        let same = c.radius.len() == n
            && c.radius
                .iter()
                .zip(&self.particles.radius)
                .all(|(a, b)| a == b)
            && c.wall_angles.len() == self.walls.len()
            && [
                &c.position,
                &c.velocity,
                &c.angular_velocity,
                &c.force,
                &c.torque,
            ]
            .iter()
            .all(|v| v.len() == n)
            && c.dt == self.dt;
        if !same {
            return Err(SimError::Setup(
                "the checkpoint belongs to another set-up (particles, walls or dt differ): \
                 start afresh without --resume"
                    .into(),
            ));
        }
        let v3 =
            |v: &[[f64; 3]]| -> Vec<Vector3<f64>> { v.iter().map(|x| Vector3::from(*x)).collect() };
        let p = &mut self.particles;
        p.position = v3(&c.position);
        p.velocity = v3(&c.velocity);
        p.angular_velocity = v3(&c.angular_velocity);
        p.force = v3(&c.force);
        p.torque = v3(&c.torque);
        for (w, a) in self.walls.iter_mut().zip(&c.wall_angles) {
            w.motion.set_angle(*a);
        }
        self.time = c.time;
        self.step_index = c.step_index;
        // The springs are the checkpoint's alone.
        self.neighbours.springs.fill(Vector3::zeros());
        self.neighbours.build(&self.particles, &self.walls);
        for &(i, j, s) in &c.springs {
            match self.neighbours.pairs.binary_search(&[i, j]) {
                Ok(k) => self.neighbours.springs[k] = Vector3::from(s),
                Err(_) => {
                    return Err(SimError::Setup(format!(
                        "checkpoint spring of pair ({i}, {j}) has no contact: the checkpoint is \
                         damaged"
                    )));
                }
            }
        }
        self.wall_history = vec![WallHistory::default(); n];
        for &(i, key, s) in &c.wall_springs {
            if let Some(h) = self.wall_history.get_mut(i as usize) {
                h.push(key, Vector3::from(s));
            }
        }
        Ok(())
    }

    /// Mechanical energy, J (elastic energy from the current overlaps).
    pub fn energy(&self) -> Energy {
        let p = &self.particles;
        let mut e = Energy::default();
        for i in 0..p.len() {
            e.translational += 0.5 * p.mass[i] * p.velocity[i].norm_squared();
            if p.inv_inertia[i] > 0.0 {
                e.rotational += 0.5 * p.angular_velocity[i].norm_squared() / p.inv_inertia[i];
            }
            e.gravitational -= p.mass[i] * self.gravity.dot(&p.position[i]);
            for wall in &self.walls {
                let params = self.table.get(p.material[i] as usize, wall.material);
                wall.contacts(&p.position[i], p.radius[i], |h| {
                    e.elastic += hertz_energy(params, p.radius[i], h.overlap);
                });
            }
        }
        for &[i, j] in &self.neighbours.pairs {
            let (i, j) = (i as usize, j as usize);
            let overlap = p.radius[i] + p.radius[j] - (p.position[i] - p.position[j]).norm();
            if overlap > 0.0 {
                let params = self
                    .table
                    .get(p.material[i] as usize, p.material[j] as usize);
                let r_eff = p.radius[i] * p.radius[j] / (p.radius[i] + p.radius[j]);
                e.elastic += hertz_energy(params, r_eff, overlap);
            }
        }
        e
    }
}
