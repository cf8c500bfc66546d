//! The lane types the contact law is written over, the kernels built from them, the choice
//! between them, and the engine's threads. All of the engine's `unsafe` lives in this module,
//! each block with its SAFETY proof:
//!
//! - `avx2`: the AVX2 intrinsics, which run only where the CPU has AVX2: a value of its lane
//!   type or its kernel token exists only inside `avx2::run`, which [`dispatch`] enters after
//!   checking the CPU;
//! - [`team`]: the thread team's handoff of a stage to its helpers (a pointer to the leader's
//!   stage, valid while a helper may look at it);
//! - [`shared`]: the writes of a stage's chunks into shared arrays, each into a part of its
//!   own, disjoint by construction ([`shared::Split`]), and the pair stage's slot order (a
//!   permutation by construction) and list placer.
//!
//! Everything outside this module (the stages, the neighbour lists) uses their safe APIs.
//!
//! The law (`contact::law`) is generic over [`Real`], as rapier writes its solver over
//! `SimdReal`: `f64` is one contact (the reference the verification suite runs), [`F64x4`]
//! is four contacts in portable arrays the compiler vectorises as it can, and the AVX2 type
//! (`avx2`, x86-64 only) is four contacts in one `__m256d` register. Every instantiation runs
//! the same operations in the same order (Rust never fuses a multiply and an add), and each
//! select of the lanes is the branch of the one contact, so all give the same bits (tested in
//! `portable` and `avx2`, and on whole runs by `tests/integration/determinism.rs`).
//!
//! Which kernel a world runs is a value, [`Kernel`], in `WorldSettings`; the default is the
//! best the CPU has, detected once.

use nalgebra::Vector3;

use super::neighbours::PairStatic;
use super::pair::{PairSlot, ParamSource};
use super::particles::Particles;
use shared::PairSlots;

#[cfg(target_arch = "x86_64")]
pub mod avx2;
pub mod portable;
pub mod shared;
pub mod team;

pub use super::lanes::{Real, V3};
pub use portable::{F64x4, LANES};

/// Which build of the force stages a world runs. Both give the same bits; the AVX2 one is
/// about twice as fast in the pair stage (`examples/law_micro.rs`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kernel {
    /// Portable lanes (`F64x4`), the compiler's vectorisation for the target.
    Portable,
    /// AVX2 registers (x86-64 with AVX2; elsewhere it runs as `Portable`).
    Avx2,
}

impl Kernel {
    /// The best kernel this CPU runs (detected once, by the standard library's cache).
    pub fn detect() -> Kernel {
        if avx2_detected() {
            Kernel::Avx2
        } else {
            Kernel::Portable
        }
    }

    /// The kernel that actually runs for this choice on this CPU (`Avx2` only with AVX2).
    pub fn effective(self) -> Kernel {
        match self {
            Kernel::Avx2 if avx2_detected() => Kernel::Avx2,
            _ => Kernel::Portable,
        }
    }

    /// In words, for reports.
    pub fn name(self) -> &'static str {
        match self.effective() {
            Kernel::Avx2 => "AVX2 intrinsics kernel",
            Kernel::Portable => "portable lane kernel",
        }
    }
}

impl Default for Kernel {
    fn default() -> Self {
        Kernel::detect()
    }
}

/// Whether the CPU has AVX2.
fn avx2_detected() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// The name of the kernel a default world runs on this CPU.
pub fn pair_law_name() -> &'static str {
    Kernel::detect().name()
}

/// What the force stages need of a kernel: the pair law over a chunk's candidates, the wall
/// law over a batch, and the sum of a particle's slots. Implemented by [`portable::Portable`]
/// and (x86-64) `avx2::Avx2`, whose values exist only where they may run.
pub trait Isa: Copy {
    /// The law over the candidate pairs `cands` (indices into `group.pairs`), `LANES` at a
    /// time (a short group's lanes repeat its last pair): writes each pair's two slots into
    /// `out` (pair k of the group is pair k of `out`) and its spring (zeros for a pair that
    /// turns out apart), and calls `placed(k, touching)` for each in order. Returns the
    /// deepest overlap of a touching pair, m (0 when none).
    fn pair_laws(
        self,
        group: &PairGroup,
        params: impl ParamSource,
        springs: &mut [Vector3<f64>],
        cands: &[u32],
        out: &mut PairSlots,
        placed: impl FnMut(usize, bool),
    ) -> f64;

    /// The law over the batch's contacts (see [`WallLanes`]).
    fn wall_laws(self, batch: &mut WallLanes, dt: f64);

    /// `gravity` plus the forces of `slots`, and the sum of their torques, each component
    /// summed in slot order.
    fn sum_slots(self, gravity: Vector3<f64>, slots: &[PairSlot]) -> (Vector3<f64>, Vector3<f64>);
}

/// The pairs of one chunk as the pair law reads them.
pub struct PairGroup<'a> {
    /// The particles.
    pub p: &'a Particles,
    /// The chunk's pairs (i, j).
    pub pairs: &'a [[u32; 2]],
    /// Their effective radius, mass and inertia.
    pub statics: &'a [PairStatic],
    /// Time step, s.
    pub dt: f64,
}

/// A stage body run with the kernel a [`Kernel`] names (see [`dispatch`]).
pub trait Body {
    /// What the body returns.
    type Out;
    /// Runs with `isa`'s kernels.
    fn run<I: Isa>(self, isa: I) -> Self::Out;
}

/// Runs `body` with the kernel `kernel` names, compiled for AVX2 where that is the kernel and
/// the CPU has it (so that the kernel's intrinsics inline into the body).
#[inline]
pub fn dispatch<B: Body>(kernel: Kernel, body: B) -> B::Out {
    #[cfg(target_arch = "x86_64")]
    if kernel.effective() == Kernel::Avx2 {
        // SAFETY: the CPU has AVX2 (`effective` checked it).
        return unsafe { avx2::run(body) };
    }
    let _ = kernel;
    body.run(portable::Portable)
}

/// Room for this many wall contacts in one [`WallLanes`] batch (a multiple of `LANES`).
pub const WALL_BATCH: usize = 64;
const _: () = assert!(WALL_BATCH % LANES == 0);

/// Rows of [`WallLanes::q`]: one wall contact is one column.
pub mod wall_row {
    /// Unit normal from the wall towards the particle.
    pub const NORMAL: usize = 0;
    /// Relative velocity of the particle at the contact point, m/s.
    pub const V_REL: usize = 3;
    /// Relative angular velocity, rad/s.
    pub const W_REL: usize = 6;
    /// The spring of the last step in, this step's out, m.
    pub const SPRING: usize = 9;
    /// Overlap, m.
    pub const OVERLAP: usize = 12;
    /// The particle's radius (the contact's effective radius), m.
    pub const R_EFF: usize = 13;
    /// The particle's mass, kg.
    pub const M_EFF: usize = 14;
    /// The particle's 1/I, 1/(kg m^2).
    pub const INV_INERTIA: usize = 15;
    /// The pair's coefficients, in the order of `contact::Coefficients`.
    pub const E_STAR: usize = 16;
    /// Normal damping coefficient.
    pub const ALPHA_N: usize = 17;
    /// Coulomb sliding friction.
    pub const SLIDING_FRICTION: usize = 18;
    /// Rolling coefficient as given.
    pub const ROLLING_COEFFICIENT: usize = 19;
    /// -1 where the rolling coefficient is per radius, 0 in metres.
    pub const PER_RADIUS: usize = 20;
    /// Effective shear modulus, Pa.
    pub const G_STAR: usize = 21;
    /// Tangential damping ratio.
    pub const TANGENTIAL_DAMPING: usize = 22;
    /// Results: the force on the particle, N.
    pub const FORCE: usize = 23;
    /// Results: its torque, N m.
    pub const TORQUE: usize = 26;
    /// Results: the overlap over the radius (for the blow-up guard).
    pub const RATIO: usize = 29;
    /// Number of rows.
    pub const ROWS: usize = 30;
}

/// A batch of wall contacts, one column each in rows of `WALL_BATCH` (structure of arrays),
/// so that four contacts load into lanes with one load per quantity. [`Isa::wall_laws`] runs
/// the law over the first `len` columns, four at a time.
#[derive(Clone)]
pub struct WallLanes {
    /// Contacts in the batch.
    pub len: usize,
    /// Inputs and results (`wall_row`).
    pub q: [[f64; WALL_BATCH]; wall_row::ROWS],
    /// Each contact's history key (wall and feature).
    pub key: [u32; WALL_BATCH],
}

impl Default for WallLanes {
    fn default() -> Self {
        WallLanes {
            len: 0,
            q: [[0.0; WALL_BATCH]; wall_row::ROWS],
            key: [0; WALL_BATCH],
        }
    }
}

impl WallLanes {
    /// Whether `n` more contacts fit.
    #[inline(always)]
    pub fn has_room(&self, n: usize) -> bool {
        self.len + n <= WALL_BATCH
    }

    /// Appends one contact: its history key, its `PairParams` and the `ContactPoint` fields
    /// with the spring of the last step.
    #[inline(always)]
    pub fn push(
        &mut self,
        key: u32,
        params: &super::material::PairParams,
        c: &super::contact::ContactPoint,
        spring: &Vector3<f64>,
    ) {
        use wall_row::*;
        let k = self.len;
        assert!(k < WALL_BATCH, "a full wall batch");
        self.key[k] = key;
        let q = &mut self.q;
        for a in 0..3 {
            q[NORMAL + a][k] = c.normal[a];
            q[V_REL + a][k] = c.v_rel[a];
            q[W_REL + a][k] = c.w_rel[a];
            q[SPRING + a][k] = spring[a];
        }
        q[OVERLAP][k] = c.overlap;
        q[R_EFF][k] = c.r_eff;
        q[M_EFF][k] = c.m_eff;
        q[INV_INERTIA][k] = c.inv_inertia_sum;
        let coefficients = super::contact::Coefficients::<f64>::of(params);
        q[E_STAR][k] = coefficients.e_star;
        q[ALPHA_N][k] = coefficients.alpha_n;
        q[SLIDING_FRICTION][k] = coefficients.sliding_friction;
        q[ROLLING_COEFFICIENT][k] = coefficients.rolling_coefficient;
        q[PER_RADIUS][k] = coefficients.per_radius;
        q[G_STAR][k] = coefficients.g_star;
        q[TANGENTIAL_DAMPING][k] = coefficients.tangential_damping;
        self.len += 1;
    }

    /// Column `k` of the rows `row..row + 3` as a vector.
    #[inline(always)]
    pub fn vector(&self, row: usize, k: usize) -> Vector3<f64> {
        Vector3::new(self.q[row][k], self.q[row + 1][k], self.q[row + 2][k])
    }

    /// The law over the batch with lanes `R`: each contact's force, torque, new spring and
    /// overlap ratio into its column. The lanes of a last, short group repeat its last contact.
    /// (No closures here: the AVX2 instantiation must inline into the function compiled for
    /// AVX2, and a closure's body is a function of its own, compiled without it.)
    #[inline(always)]
    pub(crate) fn laws<R: Real>(&mut self, dt: f64) {
        use super::contact::{Coefficients, Contact, law};
        use wall_row::*;
        let len = self.len;
        if len == 0 {
            return;
        }
        let w = R::LANES;
        // The short group's lanes: copies of its last contact (numbers, not stale columns).
        let end = len.next_multiple_of(w);
        for row in self.q[..FORCE].iter_mut() {
            let last = row[len - 1];
            row[len..end].fill(last);
        }
        let q = &mut self.q;
        for g in (0..len).step_by(w) {
            let c = Contact {
                n: column3(q, NORMAL, g),
                v_rel: column3(q, V_REL, g),
                w_rel: column3(q, W_REL, g),
                overlap: R::load(&q[OVERLAP][g..]),
                r_eff: R::load(&q[R_EFF][g..]),
                m_eff: R::load(&q[M_EFF][g..]),
                inv_inertia_sum: R::load(&q[INV_INERTIA][g..]),
            };
            let k = Coefficients {
                e_star: R::load(&q[E_STAR][g..]),
                alpha_n: R::load(&q[ALPHA_N][g..]),
                sliding_friction: R::load(&q[SLIDING_FRICTION][g..]),
                rolling_coefficient: R::load(&q[ROLLING_COEFFICIENT][g..]),
                per_radius: R::load(&q[PER_RADIUS][g..]),
                g_star: R::load(&q[G_STAR][g..]),
                tangential_damping: R::load(&q[TANGENTIAL_DAMPING][g..]),
            };
            let out = law(&c, &k, column3(q, SPRING, g), dt);
            let torque = out.rolling - c.n.cross(out.tangential).scale(c.r_eff);
            let ratio = c.overlap / c.r_eff;
            put3(q, SPRING, g, out.spring);
            put3(q, FORCE, g, out.force);
            put3(q, TORQUE, g, torque);
            ratio.store(&mut q[RATIO][g..]);
        }
    }
}

/// Rows `row..row + 3` of a batch from column `g`, as lanes.
#[inline(always)]
fn column3<R: Real>(q: &[[f64; WALL_BATCH]; wall_row::ROWS], row: usize, g: usize) -> V3<R> {
    V3 {
        x: R::load(&q[row][g..]),
        y: R::load(&q[row + 1][g..]),
        z: R::load(&q[row + 2][g..]),
    }
}

/// Writes `v` to rows `row..row + 3` of a batch from column `g`.
#[inline(always)]
fn put3<R: Real>(q: &mut [[f64; WALL_BATCH]; wall_row::ROWS], row: usize, g: usize, v: V3<R>) {
    v.x.store(&mut q[row][g..]);
    v.y.store(&mut q[row + 1][g..]);
    v.z.store(&mut q[row + 2][g..]);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dem::material::{PairParams, PairTable, RollingUnit};
    use crate::dem::pair::{Uniform, pair_overlap};
    use crate::dem::simd::portable::tests::{centred, one_contact, table, uniform};
    use crate::dem::simd::shared::SlotOrder;
    use rand_xoshiro::Xoshiro256PlusPlus;
    use rand_xoshiro::rand_core::{RngCore, SeedableRng};

    /// What a kernel's pair laws wrote, as bits.
    #[derive(Debug, PartialEq)]
    struct Written {
        springs: Vec<[u64; 3]>,
        slots: Vec<[[u64; 3]; 2]>,
        calls: Vec<(usize, bool)>,
        deepest: u64,
    }

    /// `Isa::pair_laws` as a stage body.
    struct Laws<'a, P> {
        group: PairGroup<'a>,
        params: P,
        springs: &'a mut [Vector3<f64>],
        cands: &'a [u32],
        out: PairSlots<'a>,
        calls: &'a mut Vec<(usize, bool)>,
    }

    impl<P: ParamSource> Body for Laws<'_, P> {
        type Out = f64;
        fn run<I: Isa>(self, isa: I) -> f64 {
            let (calls, mut out) = (self.calls, self.out);
            let placed = |k, t| calls.push((k, t));
            isa.pair_laws(
                &self.group,
                self.params,
                self.springs,
                self.cands,
                &mut out,
                placed,
            )
        }
    }

    /// The pair laws of `kernel` over `cands`, from `springs`, slots written at `slot_of`.
    #[allow(clippy::too_many_arguments)]
    fn laws(
        kernel: Kernel,
        p: &Particles,
        tab: &PairTable,
        uniform_params: bool,
        pairs: &[[u32; 2]],
        statics: &[PairStatic],
        slot_of: &SlotOrder,
        springs: &[Vector3<f64>],
        cands: &[u32],
    ) -> Written {
        let mut springs = springs.to_vec();
        let mut slots = vec![PairSlot::default(); 2 * pairs.len()];
        let out = PairSlots::new(&mut slots, slot_of);
        let mut calls = Vec::new();
        let group = PairGroup {
            p,
            pairs,
            statics,
            dt: 2e-5,
        };
        let deepest = if uniform_params {
            let params = Uniform(*tab.get(0, 0));
            let body = Laws {
                group,
                params,
                springs: &mut springs,
                cands,
                out,
                calls: &mut calls,
            };
            dispatch(kernel, body)
        } else {
            let body = Laws {
                group,
                params: tab,
                springs: &mut springs,
                cands,
                out,
                calls: &mut calls,
            };
            dispatch(kernel, body)
        };
        Written {
            springs: springs
                .iter()
                .map(|s| [s.x, s.y, s.z].map(f64::to_bits))
                .collect(),
            slots: slots
                .iter()
                .map(|s| [s.force, s.torque].map(|v| [v.x, v.y, v.z].map(f64::to_bits)))
                .collect(),
            calls,
            deepest: deepest.to_bits(),
        }
    }

    /// `Isa::wall_laws` as a stage body.
    struct Walls<'a>(&'a mut WallLanes, f64);

    impl Body for Walls<'_> {
        type Out = ();
        fn run<I: Isa>(self, isa: I) {
            isa.wall_laws(self.0, self.1)
        }
    }

    /// Random touching and apart pairs with random springs through both kernels' pair laws
    /// (AVX2 only where the CPU has it) and the one-contact law: the same springs, slots,
    /// calls and deepest overlap, bit for bit.
    #[test]
    fn the_kernels_give_the_one_contact_laws_bits() {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(11);
        let tables = [
            table(0.4, 5e-5, 0.0),
            table(0.05, 0.0, 0.0),
            table(0.6, 2e-4, 0.3),
            table(1e3, 5e-5, 0.0),
        ];
        let (mut groups, mut touching, mut apart) = (0, 0, 0);
        for (case, tab) in tables.iter().enumerate() {
            for round in 0..50 {
                let mut p = Particles::default();
                let np = 12;
                for _ in 0..np {
                    let x = centred(&mut rng) * 0.012;
                    let r = 0.004 + 0.001 * uniform(&mut rng);
                    p.push(tab, 0, r, x);
                }
                for i in 0..np {
                    p.velocity[i] = centred(&mut rng);
                    if i % 3 != 0 {
                        p.angular_velocity[i] = centred(&mut rng) * 40.0;
                    }
                }
                let mut pairs = Vec::new();
                for i in 0..np as u32 {
                    for j in i + 1..np as u32 {
                        pairs.push([i, j]);
                    }
                }
                let statics: Vec<PairStatic> = pairs
                    .iter()
                    .map(|&[i, j]| PairStatic::new(&p, i as usize, j as usize))
                    .collect();
                let springs: Vec<Vector3<f64>> = (0..pairs.len())
                    .map(|k| match k % 5 {
                        0 => Vector3::zeros(),
                        1 => centred(&mut rng) * 1e-3,
                        _ => centred(&mut rng) * 1e-5,
                    })
                    .collect();
                let slot_of = (0..pairs.len() as u32)
                    .map(|k| [2 * k + 1, 2 * k])
                    .collect();
                let slot_of = SlotOrder::checked(slot_of).expect("a permutation");
                // A random run of distinct candidates (1 to 3 groups, the last one short or full).
                let count = 1 + round % (3 * LANES);
                let mut cands: Vec<u32> = Vec::new();
                while cands.len() < count {
                    let k = (rng.next_u64() as usize % pairs.len()) as u32;
                    if !cands.contains(&k) {
                        cands.push(k);
                    }
                }
                let what = format!("case {case} round {round}");
                let want = laws(
                    Kernel::Portable,
                    &p,
                    tab,
                    false,
                    &pairs,
                    &statics,
                    &slot_of,
                    &springs,
                    &cands,
                );
                let avx2 = std::arch::is_x86_feature_detected!("avx2");
                for uniform_params in [false, true] {
                    let got = laws(
                        Kernel::Avx2,
                        &p,
                        tab,
                        uniform_params,
                        &pairs,
                        &statics,
                        &slot_of,
                        &springs,
                        &cands,
                    );
                    if avx2 {
                        assert_eq!(got, want, "{what} uniform {uniform_params}");
                    }
                    let portable = laws(
                        Kernel::Portable,
                        &p,
                        tab,
                        uniform_params,
                        &pairs,
                        &statics,
                        &slot_of,
                        &springs,
                        &cands,
                    );
                    assert_eq!(portable, want, "{what} uniform {uniform_params}: portable");
                }
                // Each candidate against the one-contact law.
                for &(k, touches) in &want.calls {
                    let [i, j] = pairs[k].map(|x| x as usize);
                    let mut s = springs[k];
                    let (a, b, overlap) = one_contact(&p, tab, i, j, &statics[k], &mut s, 2e-5);
                    assert_eq!(touches, overlap > 0.0, "{what}: pair {k} touches");
                    let (slot_a, slot_b) = (slot_of[k][0] as usize, slot_of[k][1] as usize);
                    let bits = |x: &PairSlot| {
                        [x.force, x.torque].map(|v| [v.x, v.y, v.z].map(f64::to_bits))
                    };
                    if touches {
                        assert_eq!(
                            want.springs[k],
                            [s.x, s.y, s.z].map(f64::to_bits),
                            "{what}: spring {k}"
                        );
                        assert_eq!(want.slots[slot_a], bits(&a), "{what}: slot i of {k}");
                        assert_eq!(want.slots[slot_b], bits(&b), "{what}: slot j of {k}");
                    } else {
                        let zero = bits(&PairSlot::default());
                        assert_eq!(want.slots[slot_a], zero);
                        assert_eq!(want.springs[k], [0; 3]);
                    }
                }
                let deepest = cands
                    .iter()
                    .map(|&k| {
                        let [i, j] = pairs[k as usize];
                        pair_overlap(&p, i as usize, j as usize)
                    })
                    .fold(0.0, f64::max);
                assert_eq!(want.deepest, deepest.to_bits(), "{what}: deepest overlap");
                groups += 1;
                apart += want.calls.iter().filter(|w| !w.1).count();
                touching += want.calls.iter().filter(|w| w.1).count();
            }
        }
        assert!(groups > 100, "{groups} groups compared");
        assert!(
            apart > 50 && touching > 50,
            "{apart} apart, {touching} touching lanes"
        );
    }

    /// Random wall contacts (sticking and sliding, with and without rolling, springs along
    /// and off the tangent plane, a particle without inertia, batches of every length mod 4)
    /// through both kernels' `wall_laws` (AVX2 only where the CPU has it) and through the
    /// one-contact law: the same force, torque, spring and
    /// overlap ratio, bit for bit.
    #[test]
    fn the_wall_lanes_give_the_scalar_laws_bits() {
        use crate::dem::contact::{ContactPoint, resolve};
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(5);
        let tables = [
            table(0.4, 5e-5, 0.0),
            table(0.05, 0.0, 0.0),
            table(0.6, 2e-4, 0.3),
            table(1e3, 5e-5, 0.0),
        ];
        let mut params: Vec<PairParams> = tables.iter().map(|t| *t.get(0, 0)).collect();
        let mut per_radius = *table(0.5, 0.02, 0.0).get(0, 0);
        per_radius.rolling_unit = RollingUnit::Radius;
        params.push(per_radius);
        let dt = 2.3e-5;
        let (mut contacts, mut slid) = (0, 0);
        let mut batch = WallLanes::default();
        for round in 0..400 {
            let len = 1 + round % WALL_BATCH;
            batch.len = 0;
            let mut expected = Vec::new();
            for k in 0..len {
                let params = &params[(round + k) % params.len()];
                let normal = centred(&mut rng).normalize();
                let c = ContactPoint {
                    normal,
                    overlap: 1e-5 + 2e-4 * uniform(&mut rng),
                    r_eff: 0.004 + 0.001 * uniform(&mut rng),
                    m_eff: 2e-4 + 1e-4 * uniform(&mut rng),
                    inv_inertia_sum: if k % 7 == 3 {
                        0.0
                    } else {
                        1e8 * (1.0 + uniform(&mut rng))
                    },
                    v_rel: centred(&mut rng) * if k % 3 == 0 { 1e-3 } else { 1.0 },
                    w_rel: if k % 5 == 1 {
                        Vector3::zeros()
                    } else {
                        centred(&mut rng) * 40.0
                    },
                };
                let spring = match k % 4 {
                    0 => Vector3::zeros(),
                    1 => centred(&mut rng) * 1e-3,
                    _ => centred(&mut rng) * 1e-5,
                };
                batch.push(k as u32, params, &c, &spring);
                let mut s = spring;
                let f = resolve(params, &c, &mut s, dt);
                let torque = f.rolling - c.normal.cross(&f.tangential) * c.r_eff;
                slid += (f.tangential.norm() >= params.sliding_friction * f.normal_force * 0.999999)
                    as usize;
                expected.push((f.force, torque, s, c.overlap / c.r_eff));
            }
            let kernel = [Kernel::Portable, Kernel::Avx2][round % 2];
            let mut batch = batch.clone();
            dispatch(kernel, Walls(&mut batch, dt));
            for (k, (force, torque, spring, ratio)) in expected.into_iter().enumerate() {
                let bits = |v: Vector3<f64>| v.map(f64::to_bits);
                assert_eq!(
                    bits(batch.vector(wall_row::FORCE, k)),
                    bits(force),
                    "force {k}"
                );
                assert_eq!(
                    bits(batch.vector(wall_row::TORQUE, k)),
                    bits(torque),
                    "torque {k}"
                );
                assert_eq!(
                    bits(batch.vector(wall_row::SPRING, k)),
                    bits(spring),
                    "spring {k}"
                );
                assert_eq!(batch.q[wall_row::RATIO][k].to_bits(), ratio.to_bits());
                assert_eq!(batch.key[k], k as u32);
                contacts += 1;
            }
        }
        assert!(
            slid > 1000 && contacts - slid > 1000,
            "{slid} of {contacts} slid"
        );
    }
}
