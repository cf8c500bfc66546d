//! Neighbour search: a cell grid builds Verlet lists (pairs within the sum of radii plus a skin,
//! and candidate walls per particle), rebuilt only when the particles or the moving walls have
//! moved more than half the skin since the last build. Tangential spring history is carried
//! over a rebuild by a merge of the old and new sorted pair lists.
//!
//! Everything here runs in a fixed order (particles by index, pairs sorted by (i, j)), so the
//! lists, and with them the simulation, do not depend on the thread count.

use nalgebra::Vector3;

use super::particles::Particles;
use super::simd::shared::{Chunks, Each, SlotOrder};
use super::simd::team::Team;
use super::walls::Wall;

/// Constants of one candidate pair: they depend only on the two particles.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PairStatic {
    /// Effective radius R* = R_i R_j / (R_i + R_j), m.
    pub r_eff: f64,
    /// Effective mass m* = m_i m_j / (m_i + m_j), kg.
    pub m_eff: f64,
    /// 1/I_i + 1/I_j, 1/(kg m^2).
    pub inv_inertia_sum: f64,
}

impl PairStatic {
    /// The constants of the pair (i, j).
    pub fn new(particles: &Particles, i: usize, j: usize) -> Self {
        let (ri, rj) = (particles.radius[i], particles.radius[j]);
        let (mi, mj) = (particles.mass[i], particles.mass[j]);
        PairStatic {
            r_eff: ri * rj / (ri + rj),
            m_eff: mi * mj / (mi + mj),
            inv_inertia_sum: particles.inv_inertia[i] + particles.inv_inertia[j],
        }
    }
}

/// Verlet lists and the per-particle gather index.
#[derive(Clone, Debug, Default)]
pub struct Neighbours {
    /// Verlet skin, m.
    pub skin: f64,
    /// Candidate pairs (i, j) with i < j, sorted.
    pub pairs: Vec<[u32; 2]>,
    /// Tangential spring history per pair, m (zero while the pair does not touch).
    pub springs: Vec<Vector3<f64>>,
    /// Per-pair constants of the contact law, computed at the build.
    pub statics: Vec<PairStatic>,
    /// Particle p's pair contributions are slots `gather_start[p]..gather_start[p + 1]` of the
    /// gather-ordered slot array, in pair order.
    pub gather_start: Vec<u32>,
    /// For pair k, the slots its contributions to i and to j go to: a permutation of
    /// 0..2 * pairs (by construction), so every slot is written by exactly one pair.
    pub slot_of: SlotOrder,
    /// The pair stage's evaluation lists. The pairs of one chunk of the stage (a contiguous
    /// range `lo..hi` of `pairs`, see `stage::pairs::pair_forces`) are listed, by their index in
    /// the chunk, in `eval_order[lo..hi]`: first the `near_len[c]` pairs that touched at the
    /// last step (they go straight to the contact law, which tests the contact itself), then
    /// those that were apart (tested first, cheaply; their slots and springs already hold
    /// zeros, so an apart pair writes its zeros once, when it separates). After a build every
    /// pair is in the first list (`near_len` is empty, meaning all: the chunk then lists its
    /// pairs in order itself), so the first pass writes every slot.
    pub eval_order: Vec<u32>,
    /// The lists the next pass writes (swapped with `eval_order` after each pass).
    pub eval_next: Vec<u32>,
    /// Per chunk of the pair stage, the length of its first list; empty after a build.
    pub near_len: Vec<u32>,
    /// The pair stage's chunk c covers pairs `chunk_pairs[c]..chunk_pairs[c + 1]`: set by the
    /// stage with fresh lists, emptied by a build like `near_len`.
    pub(crate) chunk_pairs: Vec<usize>,
    /// The one material every particle has, if they share one (found at the build, like the
    /// pair constants: materials do not change between builds).
    pub single_material: Option<u16>,
    /// For particle p, `walls[wall_start[p]..wall_start[p + 1]]` are the walls it may touch.
    pub wall_start: Vec<u32>,
    /// See `wall_start`.
    pub walls: Vec<u16>,
    /// Number of list builds so far.
    pub builds: u64,
    /// The smallest particle radius, m (found at the build, like `single_material`), for the
    /// blow-up guard's bound on the overlap ratio.
    pub min_radius: f64,
    reference: Vec<Vector3<f64>>,
    wall_angles: Vec<f64>,
    // Scratch kept between builds so a rebuild allocates only when the system grows.
    cell_of: Vec<u32>,
    cell_start: Vec<u32>,
    order: Vec<u32>,
    fill: Vec<u32>,
    new_pairs: Vec<[u32; 2]>,
    new_springs: Vec<Vector3<f64>>,
    row: Vec<u32>,
    task_pairs: Vec<Vec<[u32; 2]>>,
    task_walls: Vec<(Vec<u16>, Vec<u32>)>,
}

impl Neighbours {
    /// Empty lists with the given skin (m); call `build` before use.
    pub fn new(skin: f64) -> Self {
        Neighbours {
            skin,
            ..Default::default()
        }
    }

    /// Positions at the last build, m (the displacement reference).
    pub fn reference(&self) -> &[Vector3<f64>] {
        &self.reference
    }

    /// True when the lists must be rebuilt: a particle moved `max_disp` (m) since the last build,
    /// and the walls turned by their current angles since then.
    pub fn needs_rebuild(&self, max_disp: f64, walls: &[Wall]) -> bool {
        let wall_disp = walls
            .iter()
            .zip(&self.wall_angles)
            .map(|(w, a0)| {
                let turned = (w.motion.angle() - a0).abs();
                if turned == 0.0 {
                    0.0
                } else {
                    w.moving_radius() * turned
                }
            })
            .fold(0.0, f64::max);
        max_disp + wall_disp > 0.5 * self.skin
    }

    /// Rebuilds all lists from the current positions and wall angles, on the threads of the
    /// current rayon pool.
    pub fn build(&mut self, particles: &Particles, walls: &[Wall]) {
        Team::with(|team| self.build_on(team, particles, walls));
    }

    /// [`Neighbours::build`] on the threads of `team`.
    pub fn build_on(&mut self, team: &Team, particles: &Particles, walls: &[Wall]) {
        self.build_pairs(team, particles);
        self.build_walls(team, particles, walls);
        self.single_material = super::pair::single_material(particles);
        self.min_radius = particles.min_radius();
        self.reference.clear();
        self.reference.extend_from_slice(&particles.position);
        self.wall_angles.clear();
        self.wall_angles
            .extend(walls.iter().map(|w| w.motion.angle()));
        self.builds += 1;
    }

    /// Follows a renumbering of the particles (`at[old] = new`): the pairs and their springs
    /// are carried to the new numbers (a pair whose two ends change order keeps its spring
    /// with the sign flipped, as the spring of j on i is minus that of i on j). The lists must
    /// be built again before the next force evaluation (`build_on`), which carries the
    /// springs over from these.
    pub fn renumber(&mut self, at: &[u32]) {
        let mut moved: Vec<([u32; 2], Vector3<f64>)> = self
            .pairs
            .iter()
            .zip(&self.springs)
            .map(|(&[i, j], &s)| {
                let (a, b) = (at[i as usize], at[j as usize]);
                if a < b { ([a, b], s) } else { ([b, a], -s) }
            })
            .collect();
        moved.sort_unstable_by_key(|&(pair, _)| pair);
        self.pairs.clear();
        self.springs.clear();
        for (pair, s) in moved {
            self.pairs.push(pair);
            self.springs.push(s);
        }
    }

    fn build_pairs(&mut self, team: &Team, particles: &Particles) {
        let pos = &particles.position;
        let rad = &particles.radius;
        let n = pos.len();
        self.new_pairs.clear();
        if n > 0 {
            let (lo, hi) = bounds(pos);
            let mut cell = 2.0 * particles.max_radius() + self.skin;
            let mut dims = grid_dims(&lo, &hi, cell);
            // Never more cells than a few per particle (a stray particle must not allocate a
            // huge grid): coarsen until that holds.
            let limit = 8 * n + 1024;
            while dims.iter().product::<usize>() > limit {
                cell *= 1.5;
                dims = grid_dims(&lo, &hi, cell);
            }
            let [nx, ny, nz] = dims;
            let ncell = nx * ny * nz;
            let coord = |p: &Vector3<f64>| -> [usize; 3] {
                [
                    (((p.x - lo.x) / cell) as usize).min(nx - 1),
                    (((p.y - lo.y) / cell) as usize).min(ny - 1),
                    (((p.z - lo.z) / cell) as usize).min(nz - 1),
                ]
            };
            // Counting sort of particle indices by cell.
            self.cell_of.clear();
            self.cell_of.extend(pos.iter().map(|p| {
                let [x, y, z] = coord(p);
                (x + nx * (y + ny * z)) as u32
            }));
            self.cell_start.clear();
            self.cell_start.resize(ncell + 1, 0);
            for &c in &self.cell_of {
                self.cell_start[c as usize + 1] += 1;
            }
            for c in 0..ncell {
                self.cell_start[c + 1] += self.cell_start[c];
            }
            self.order.clear();
            self.order.resize(n, 0);
            self.fill.clear();
            self.fill.extend_from_slice(&self.cell_start);
            let fill = &mut self.fill;
            for (i, &c) in self.cell_of.iter().enumerate() {
                self.order[fill[c as usize] as usize] = i as u32;
                fill[c as usize] += 1;
            }
            // Rows of particles in parallel, a fixed block of particles per task; the blocks'
            // lists are joined in particle order, so the list does not depend on the threads.
            let tasks = n.div_ceil(BUILD_BLOCK);
            if self.task_pairs.len() < tasks {
                self.task_pairs.resize_with(tasks, Vec::new);
            }
            let (cell_start, order, skin) = (&self.cell_start, &self.order, self.skin);
            let task_pairs = Each::new(&mut self.task_pairs[..tasks]);
            team.for_each_mut(tasks, task_pairs, |t, out| {
                out.clear();
                for i in t * BUILD_BLOCK..((t + 1) * BUILD_BLOCK).min(n) {
                    let [cx, cy, cz] = coord(&pos[i]);
                    let row = out.len();
                    for z in cz.saturating_sub(1)..=(cz + 1).min(nz - 1) {
                        for y in cy.saturating_sub(1)..=(cy + 1).min(ny - 1) {
                            let base = nx * (y + ny * z);
                            let c0 = base + cx.saturating_sub(1);
                            let c1 = base + (cx + 1).min(nx - 1);
                            let (a, b) = (cell_start[c0] as usize, cell_start[c1 + 1] as usize);
                            for &j in &order[a..b] {
                                let ju = j as usize;
                                if ju > i {
                                    let reach = rad[i] + rad[ju] + skin;
                                    if (pos[i] - pos[ju]).norm_squared() < reach * reach {
                                        out.push([i as u32, j]);
                                    }
                                }
                            }
                        }
                    }
                    out[row..].sort_unstable();
                }
            });
            for block in &self.task_pairs[..tasks] {
                self.new_pairs.extend_from_slice(block);
            }
        }
        // Carry spring history over: both lists are sorted, so a merge finds the survivors.
        self.new_springs.clear();
        let mut k = 0;
        for pair in &self.new_pairs {
            while k < self.pairs.len() && self.pairs[k] < *pair {
                k += 1;
            }
            let carried = if k < self.pairs.len() && self.pairs[k] == *pair {
                self.springs[k]
            } else {
                Vector3::zeros()
            };
            self.new_springs.push(carried);
        }
        std::mem::swap(&mut self.pairs, &mut self.new_pairs);
        std::mem::swap(&mut self.springs, &mut self.new_springs);
        let m = self.pairs.len();
        self.eval_order.clear();
        self.eval_order.resize(m, 0);
        self.eval_next.clear();
        self.eval_next.resize(m, 0);
        self.near_len.clear();
        self.chunk_pairs.clear();
        self.statics.clear();
        self.statics.resize(m, PairStatic::default());
        let (pairs, statics) = (&self.pairs, Chunks::new(&mut self.statics, STATICS_BLOCK));
        team.for_each_mut(m.div_ceil(STATICS_BLOCK), statics, |c, out| {
            let lo = c * STATICS_BLOCK;
            for (s, &[i, j]) in out.iter_mut().zip(&pairs[lo..]) {
                *s = PairStatic::new(particles, i as usize, j as usize);
            }
        });
        // Gather index: each particle's pairs in pair order.
        self.slot_of
            .gather(&self.pairs, n, &mut self.gather_start, &mut self.row);
    }

    fn build_walls(&mut self, team: &Team, particles: &Particles, walls: &[Wall]) {
        // Per block of particles in parallel: each particle's candidate walls and their count;
        // joined in particle order.
        let n = particles.len();
        let tasks = n.div_ceil(BUILD_BLOCK);
        if self.task_walls.len() < tasks {
            self.task_walls.resize_with(tasks, Default::default);
        }
        let skin = self.skin;
        let task_walls = Each::new(&mut self.task_walls[..tasks]);
        team.for_each_mut(tasks, task_walls, |t, (list, counts)| {
            list.clear();
            counts.clear();
            for i in t * BUILD_BLOCK..((t + 1) * BUILD_BLOCK).min(n) {
                let (p, r) = (&particles.position[i], particles.radius[i]);
                let before = list.len();
                for (w, wall) in walls.iter().enumerate() {
                    if wall.gap(p, r) < skin {
                        list.push(w as u16);
                    }
                }
                counts.push((list.len() - before) as u32);
            }
        });
        self.wall_start.clear();
        self.walls.clear();
        self.wall_start.push(0);
        for (list, counts) in &self.task_walls[..tasks] {
            self.walls.extend_from_slice(list);
            for &c in counts {
                let last = *self.wall_start.last().expect("starts with 0");
                self.wall_start.push(last + c);
            }
        }
    }
}

/// Particles per task of a list build.
const BUILD_BLOCK: usize = 256;

/// Pairs per task of the pair constants.
const STATICS_BLOCK: usize = 1024;

fn bounds(pos: &[Vector3<f64>]) -> (Vector3<f64>, Vector3<f64>) {
    let mut lo = Vector3::repeat(f64::INFINITY);
    let mut hi = Vector3::repeat(f64::NEG_INFINITY);
    for p in pos {
        lo = lo.inf(p);
        hi = hi.sup(p);
    }
    (lo, hi)
}

fn grid_dims(lo: &Vector3<f64>, hi: &Vector3<f64>, cell: f64) -> [usize; 3] {
    let d = |a: f64, b: f64| (((b - a) / cell).floor() as usize).saturating_add(1);
    [d(lo.x, hi.x), d(lo.y, hi.y), d(lo.z, hi.z)]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dem::material::PairTable;

    /// One material, sliding friction 0.3, no rolling resistance (the lists do not depend on
    /// the coefficients).
    fn table() -> PairTable {
        crate::dem::simd::portable::tests::table(0.3, 0.0, 0.0)
    }

    #[test]
    fn grid_finds_exactly_the_brute_force_pairs_and_walls_at_any_thread_count() {
        let t = table();
        let mut p = Particles::default();
        let mut s: u64 = 12345;
        let mut rnd = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        // More particles than one build block, so the blocks' lists are joined.
        for _ in 0..3 * BUILD_BLOCK - 100 {
            let x = Vector3::new(rnd() * 0.1, rnd() * 0.1, rnd() * 0.05);
            p.push(&t, 0, 0.002 + 0.002 * rnd(), x);
        }
        let plane = |name: &str, point: Vector3<f64>, normal: Vector3<f64>| Wall {
            name: name.into(),
            shape: crate::dem::walls::Shape::Plane { point, normal },
            material: 0,
            motion: crate::dem::walls::Motion::FIXED,
        };
        let walls = [
            plane("floor", Vector3::zeros(), Vector3::z()),
            plane("side", Vector3::new(0.1, 0.0, 0.0), -Vector3::x()),
        ];
        let on = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| {
                let mut nb = Neighbours::new(0.001);
                nb.build(&p, &walls);
                nb
            })
        };
        let nb = on(1);
        let two = on(2);
        assert_eq!(two.pairs, nb.pairs);
        assert_eq!(two.slot_of, nb.slot_of);
        assert_eq!((&two.wall_start, &two.walls), (&nb.wall_start, &nb.walls));
        // Wall candidates: exactly the walls within the skin, per particle in wall order.
        let mut start = vec![0u32];
        let mut list = Vec::new();
        for i in 0..p.len() {
            for (w, wall) in walls.iter().enumerate() {
                if wall.gap(&p.position[i], p.radius[i]) < 0.001 {
                    list.push(w as u16);
                }
            }
            start.push(list.len() as u32);
        }
        assert!(list.len() > 20, "{} wall candidates", list.len());
        assert_eq!((&nb.wall_start, &nb.walls), (&start, &list));
        let mut brute = Vec::new();
        for i in 0..p.len() {
            for j in i + 1..p.len() {
                let reach = p.radius[i] + p.radius[j] + 0.001;
                if (p.position[i] - p.position[j]).norm_squared() < reach * reach {
                    brute.push([i as u32, j as u32]);
                }
            }
        }
        assert!(!brute.is_empty());
        assert_eq!(nb.pairs, brute);
        // Every slot is written by exactly one pair side.
        let mut seen = vec![false; 2 * brute.len()];
        for s in nb.slot_of.iter().flatten() {
            assert!(!seen[*s as usize]);
            seen[*s as usize] = true;
        }
        assert!(seen.iter().all(|&x| x));
    }

    #[test]
    fn history_survives_a_rebuild() {
        let t = table();
        let mut p = Particles::default();
        for k in 0..3 {
            p.push(&t, 0, 0.01, Vector3::new(0.019 * k as f64, 0.0, 0.0));
        }
        let mut nb = Neighbours::new(0.002);
        nb.build(&p, &[]);
        assert_eq!(nb.pairs, vec![[0, 1], [1, 2]]);
        nb.springs[1] = Vector3::new(0.0, 1e-5, 0.0);
        // Move particle 0 away: pair (0,1) disappears, (1,2) keeps its spring.
        p.position[0].x = -0.1;
        nb.build(&p, &[]);
        assert_eq!(nb.pairs, vec![[1, 2]]);
        assert_eq!(nb.springs[0], Vector3::new(0.0, 1e-5, 0.0));
    }
}
