//! The two force stages of a step, each run in chunks on the threads of a [`Team`].
//!
//! 1. `pair_forces`: every candidate pair computed independently: contact geometry, then the
//!    contact law; the pair writes its force and torque on each of its two particles into the
//!    slot that particle reads (slots are stored in gather order).
//! 2. `gather_walls_kick`: per particle the sum of its own contiguous slots in pair order, its
//!    wall contacts and gravity, then the closing half kick of velocity Verlet and the blow-up
//!    guard.
//!
//! This gather form needs no atomics and no per-thread buffers, and every sum runs in the same
//! order at any thread count: results are bit-identical for any rayon pool size. Chunk c of
//! both stages covers the same particles (c's pairs (i, j) are those of its particles i), so a
//! thread that keeps its share of chunks keeps its particles' data in its own cache.

use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, Ordering};

use nalgebra::Vector3;

use super::contact::{ContactPoint, resolve};
use super::material::PairTable;
use super::neighbours::{Neighbours, PairStatic};
use super::pair_kernel::{LANES, ParamSource, candidate_pairs, param_source};
#[cfg(target_arch = "x86_64")]
use super::pair_kernel_avx2;
use super::particles::Particles;
use super::team::{MaxF64, Parts, Team};
use super::walls::{MAX_WALL_CONTACTS, Wall, WallHit};

/// Whether the AVX2 builds of the pair and gather stages may run (see [`allow_avx2`]).
static AVX2_ALLOWED: AtomicBool = AtomicBool::new(true);

/// Allows (the default) or forbids the AVX2 builds of the two force stages. Both builds give
/// the same bits; forbidding them is for tests and A/B timings of that claim.
pub fn allow_avx2(allowed: bool) {
    AVX2_ALLOWED.store(allowed, Ordering::Relaxed);
}

/// Which contact law the pair stage runs here: the AVX2 intrinsics kernel
/// (`pair_kernel_avx2`) or the compiler's lane kernel (`pair_kernel`). Both give the same bits;
/// the first is about twice as fast (`examples/law_micro.rs`).
pub fn pair_law_name() -> &'static str {
    #[cfg(target_arch = "x86_64")]
    if avx2() {
        return "AVX2 intrinsics kernel";
    }
    "lane kernel (no AVX2)"
}

/// The AVX2 builds run: allowed and the CPU has AVX2.
#[cfg(target_arch = "x86_64")]
#[inline]
fn avx2() -> bool {
    AVX2_ALLOWED.load(Ordering::Relaxed) && std::arch::is_x86_feature_detected!("avx2")
}

/// One side of one pair's result for one step, stored where its particle reads it.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[repr(C)]
pub struct PairSlot {
    /// Force on the particle, N.
    pub force: Vector3<f64>,
    /// Torque on the particle, N m.
    pub torque: Vector3<f64>,
}

/// Overlap of particles i and j, m, 0 when they do not touch: the very operations of the
/// pair stage (which reports the deepest to the blow-up guard).
pub fn pair_overlap(p: &Particles, i: usize, j: usize) -> f64 {
    let d = p.position[i] - p.position[j];
    let sum = p.radius[i] + p.radius[j];
    let d2 = d.norm_squared();
    if d2 < sum * sum { sum - d2.sqrt() } else { 0.0 }
}

/// Overlap of particles i and j over the smaller radius, 0 when they do not touch (the
/// blow-up guard's slow path, from the pair stage's overlap).
pub fn pair_overlap_ratio(p: &Particles, i: usize, j: usize) -> f64 {
    pair_overlap(p, i, j) / p.radius[i].min(p.radius[j])
}

/// Per particle, the largest overlap ratio of its pairs (the guard's slow path, run only
/// when the pair stage reported an overlap that may be past the limit).
fn pair_overlap_ratios(p: &Particles, nb: &Neighbours) -> Vec<f64> {
    let mut worst = vec![0.0_f64; p.len()];
    for &[i, j] in &nb.pairs {
        let r = pair_overlap_ratio(p, i as usize, j as usize);
        worst[i as usize] = worst[i as usize].max(r);
        worst[j as usize] = worst[j as usize].max(r);
    }
    worst
}

/// The gather-ordered slot array shared by the pair stage's chunks for writing.
struct SlotWriter(*mut PairSlot, usize);

// SAFETY: chunks write disjoint slots only (`Neighbours::slot_of` is a permutation), and
// nothing reads the array until the whole stage has finished.
unsafe impl Sync for SlotWriter {}

impl SlotWriter {
    #[inline(always)]
    fn write(&self, index: u32, slot: PairSlot) {
        let index = index as usize;
        assert!(index < self.1);
        // SAFETY: in bounds (checked), and each index is written by exactly one pair side.
        unsafe { self.0.add(index).write(slot) }
    }
}

/// Tangential histories of one particle's wall contacts, keyed by (wall, feature).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct WallHistory {
    len: u8,
    keys: [u32; MAX_WALL_CONTACTS],
    springs: [Vector3<f64>; MAX_WALL_CONTACTS],
}

impl WallHistory {
    /// Number of wall contacts at the last step.
    pub fn len(&self) -> usize {
        self.len as usize
    }

    /// True when the particle touched no wall at the last step.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The (key, spring) entries.
    pub fn entries(&self) -> impl Iterator<Item = (u32, Vector3<f64>)> + '_ {
        (0..self.len as usize).map(|k| (self.keys[k], self.springs[k]))
    }

    /// Adds an entry (ignored when full).
    pub fn push(&mut self, key: u32, spring: Vector3<f64>) {
        let k = self.len as usize;
        if k < MAX_WALL_CONTACTS {
            self.keys[k] = key;
            self.springs[k] = spring;
            self.len += 1;
        }
    }

    fn find(&self, key: u32) -> Vector3<f64> {
        for k in 0..self.len as usize {
            if self.keys[k] == key {
                return self.springs[k];
            }
        }
        Vector3::zeros()
    }
}

/// Why a step failed, for the particle with the smallest index that failed.
#[derive(Clone, Debug, PartialEq)]
pub struct Fault {
    /// Particle index.
    pub particle: usize,
    /// What went wrong, in words.
    pub reason: String,
}

fn first(a: Option<Fault>, b: Option<Fault>) -> Option<Fault> {
    match (a, b) {
        (Some(x), Some(y)) => Some(if x.particle <= y.particle { x } else { y }),
        (x, None) => x,
        (None, y) => y,
    }
}

/// Stage 1: every candidate pair's contact, independently; each pair writes its two sides
/// into the slots its particles read in stage 2. Returns the deepest overlap of a touching
/// pair, m (0 when none touches): when it is past the overlap limit times the smallest
/// radius, stage 2 works out each particle's overlap ratios (`pair_overlap_ratios`).
pub fn pair_forces(
    p: &Particles,
    table: &PairTable,
    nb: &mut Neighbours,
    slots: &mut Vec<PairSlot>,
    dt: f64,
    team: &Team,
) -> f64 {
    slots.resize(2 * nb.pairs.len(), PairSlot::default());
    let out = SlotWriter(slots.as_mut_ptr(), slots.len());
    let params = param_source(nb.single_material, table);
    let m = nb.pairs.len();
    let chunks = p.len().div_ceil(GATHER_CHUNK);
    if nb.near_len.len() != chunks {
        // Fresh lists: every pair of a chunk in its first list.
        nb.near_len.clear();
        nb.near_len.resize(chunks, u32::MAX);
    }
    let (pairs, statics, slot_of) = (&nb.pairs[..], &nb.statics[..m], &nb.slot_of[..m]);
    let springs = Parts::new(&mut nb.springs[..m]);
    let old_order = Parts::new(&mut nb.eval_order[..m]);
    let new_order = Parts::new(&mut nb.eval_next[..m]);
    let near_len = Parts::new(&mut nb.near_len[..chunks]);
    let deepest = MaxF64::new();
    // Chunk c: the pairs (i, j) of the particles i of gather chunk c, so that a thread of a
    // team computes the pairs of the particles it gathers (the pairs are sorted by i).
    let first_pair = |i: usize| pairs.partition_point(|&[a, _]| (a as usize) < i);
    team.for_each(chunks, &|c| {
        let (lo, hi) = (
            first_pair(c * GATHER_CHUNK),
            first_pair((c + 1) * GATHER_CHUNK),
        );
        let chunk = PairChunk {
            p,
            pairs: &pairs[lo..hi],
            statics: &statics[lo..hi],
            slot_of: &slot_of[lo..hi],
            dt,
            out: &out,
        };
        // SAFETY: chunk c alone takes items lo..hi of these arrays, and item c of `near_len`.
        let (springs, old, next, near) = unsafe {
            (
                springs.range(lo, hi - lo),
                old_order.range(lo, hi - lo),
                new_order.range(lo, hi - lo),
                &mut near_len.range(c, 1)[0],
            )
        };
        if *near == u32::MAX {
            // Fresh lists (after a build): every pair of the chunk in the first list.
            for (k, o) in old.iter_mut().enumerate() {
                *o = k as u32;
            }
        }
        let lists = Lists {
            old,
            near: (*near as usize).min(hi - lo),
            new: next,
        };
        let (d, n) = match params {
            Ok(uniform) => chunk.dispatch(uniform, springs, lists),
            Err(table) => chunk.dispatch(table, springs, lists),
        };
        *near = n as u32;
        deepest.put(d);
    });
    std::mem::swap(&mut nb.eval_order, &mut nb.eval_next);
    deepest.get()
}

/// Particles per chunk of the gather stage (and whose pairs make a chunk of the pair stage):
/// small enough that the threads of a team end together, large enough that taking a chunk
/// costs nothing.
pub const GATHER_CHUNK: usize = 64;

/// A local that puts the frame of a force kernel on a 64-byte boundary. The kernels keep
/// dozens of 32-byte AVX2 values on the stack; on a frame aligned to 16 bytes only, which the
/// callers' frames above decide, some of them straddle two cache lines at every load and
/// store. Measured on `bench --case plain`, one thread: the same kernel code ran 10 % slower
/// when an unrelated change elsewhere shifted the callers' frames (its pair stage 24 % slower
/// per step), and as fast as before with this alignment; on two threads each thread's
/// frame lies where its own call chain puts it.
#[repr(align(64))]
struct FrameAlign(#[allow(dead_code)] u8);

/// One chunk of the candidate pairs.
struct PairChunk<'a> {
    p: &'a Particles,
    pairs: &'a [[u32; 2]],
    statics: &'a [PairStatic],
    slot_of: &'a [[u32; 2]],
    dt: f64,
    out: &'a SlotWriter,
}

/// One chunk's evaluation lists (see `Neighbours::eval_order`): the last pass's, whose first
/// `near` pairs touched, and the one this pass writes.
struct Lists<'a> {
    old: &'a mut [u32],
    near: usize,
    new: &'a mut [u32],
}

/// Where a pass puts each pair of a chunk in its new lists: touching pairs from the front,
/// apart ones from the back.
struct Placer<'a> {
    new: &'a mut [u32],
    front: usize,
    back: usize,
}

impl Placer<'_> {
    /// Whether `n` more pairs can be put (callers check a run of puts at once).
    #[inline(always)]
    fn has_room(&self, n: usize) -> bool {
        self.back - self.front >= n
    }

    /// Puts `pair` without branching: it is written both at the front and at the back of
    /// the places still free (`front..back`), and only its own end moves past it.
    ///
    /// # Safety
    /// A place is free (`front < back`): the caller checked `has_room` for this put.
    #[inline(always)]
    unsafe fn put(&mut self, pair: u32, touching: bool) {
        debug_assert!(self.front < self.back, "a pair put twice");
        // SAFETY: front < back <= new.len() (the caller's promise; back starts at the
        // length and only falls).
        unsafe {
            *self.new.get_unchecked_mut(self.front) = pair;
            *self.new.get_unchecked_mut(self.back - 1) = pair;
        }
        self.front += touching as usize;
        self.back -= !touching as usize;
    }
}

impl PairChunk<'_> {
    /// `run` compiled for AVX2, its contact law the intrinsics kernel (`pair_kernel_avx2`)
    /// instead of the compiler's lane kernel. Both compute the same operations (Rust never
    /// fuses a multiply and an add), so the results are bit-identical to `run` on any CPU.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn run_avx2(
        &self,
        params: impl ParamSource,
        springs: &mut [Vector3<f64>],
        lists: Lists,
    ) -> (f64, usize) {
        let frame = FrameAlign(0);
        std::hint::black_box(&frame);
        self.run::<true>(params, springs, lists)
    }

    /// `run_avx2` where the CPU has AVX2, else `run`.
    fn dispatch(
        &self,
        params: impl ParamSource,
        springs: &mut [Vector3<f64>],
        lists: Lists,
    ) -> (f64, usize) {
        #[cfg(target_arch = "x86_64")]
        if avx2() {
            // SAFETY: the CPU has AVX2 (checked just above).
            return unsafe { self.run_avx2(params, springs, lists) };
        }
        self.run::<false>(params, springs, lists)
    }

    /// The contact law over the candidates `ks[..count]` (indices in the chunk): writes their
    /// slots and springs (zeros for a pair that turns out apart), puts each in the new lists
    /// and raises `deepest` to the touching ones' overlaps.
    #[inline(always)]
    fn law(
        &self,
        params: impl ParamSource,
        springs: &mut [Vector3<f64>],
        ks: &[usize; LANES],
        count: usize,
        place: &mut Placer,
        deepest: &mut f64,
    ) {
        let (out, slot_of) = (self.out, &self.slot_of[..self.pairs.len()]);
        candidate_pairs(
            self.p,
            params,
            self.pairs,
            self.statics,
            springs,
            ks,
            count,
            self.dt,
            |k, touching, a, b, overlap| {
                // An apart pair's slots are zero and its overlap negative.
                assert!(place.has_room(1), "a pair put twice");
                // SAFETY: room checked just above.
                unsafe { place.put(k as u32, touching) };
                *deepest = if overlap > *deepest {
                    overlap
                } else {
                    *deepest
                };
                out.write(slot_of[k][0], a);
                out.write(slot_of[k][1], b);
            },
        );
    }

    /// `law` over all of `cands`, `pair_kernel_avx2::WIDE` at a time, through the AVX2
    /// intrinsics kernel (the same bits as the lane kernel).
    ///
    /// # Safety
    /// The CPU has AVX2.
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    unsafe fn laws_avx2(
        &self,
        params: impl ParamSource,
        springs: &mut [Vector3<f64>],
        cands: &[u32],
        place: &mut Placer,
        deepest: &mut f64,
    ) {
        use pair_kernel_avx2::{WIDE, candidate_pairs as candidate_pairs_avx2};
        let out = self.out;
        // Each candidate is put once, one per call of `placed` (one per lane below a group's
        // count): room for all of them, checked once.
        assert!(place.has_room(cands.len()), "a pair put twice");
        let mut out = pair_kernel_avx2::Out {
            slots: out.0,
            len: out.1,
            slot_of: &self.slot_of[..self.pairs.len()],
            // SAFETY: room for every candidate (checked above), each put once.
            placed: |k, touching| unsafe { place.put(k as u32, touching) },
            // SAFETY: the CPU has AVX2 (the caller's promise).
            deepest: unsafe { std::arch::x86_64::_mm256_setzero_pd() },
        };
        for group in cands.chunks(WIDE) {
            let ks = std::array::from_fn(|l| group[l.min(group.len() - 1)] as usize);
            // SAFETY: the CPU has AVX2 (the caller's promise); the writer's pointer is valid
            // for its length, and a chunk writes only its own pairs' slots.
            unsafe {
                candidate_pairs_avx2(
                    self.p,
                    params,
                    self.pairs,
                    self.statics,
                    springs,
                    &ks,
                    group.len(),
                    self.dt,
                    &mut out,
                )
            };
        }
        // SAFETY: the CPU has AVX2 (the caller's promise).
        let d = unsafe { out.deepest() };
        *deepest = if d > *deepest { d } else { *deepest };
    }

    /// The pairs that touched at the last step go straight to the contact law, `LANES` at a
    /// time (`pair_kernel`, or `pair_kernel_avx2` when `AVX2`), which tests each contact
    /// itself: they mostly still touch, and the lanes' chains of roots and divisions overlap.
    /// The pairs that were apart are first sorted into touching and apart without branching,
    /// and only the touching ones go to the law. A pair that separates writes its zero slots
    /// and spring once; one that stays apart writes nothing (its slots already hold zeros).
    /// Each pair goes to the front (touching) or the back (apart) of the new lists. Which lane
    /// or list a pair is in never changes its values. Returns the deepest overlap, m (for
    /// the blow-up guard: no division per pair), and the number of touching pairs.
    #[inline(always)]
    fn run<const AVX2: bool>(
        &self,
        params: impl ParamSource,
        springs: &mut [Vector3<f64>],
        lists: Lists,
    ) -> (f64, usize) {
        let p = self.p;
        let m = self.pairs.len();
        let (pairs, springs) = (self.pairs, &mut springs[..m]);
        let Lists { old, near, new } = lists;
        assert!(old.len() == m && new.len() == m && near <= m);
        let n = p.len();
        let (position, radius) = (&p.position[..n], &p.radius[..n]);
        let mut deepest = 0.0_f64;
        let mut place = Placer {
            new,
            front: 0,
            back: m,
        };
        // The pairs apart at the last step, a block at a time: those that now touch join
        // the candidates for the law, in place (`old[..cands]`, never past what was read).
        let mut cands = near;
        let mut block = [0u32; PAIR_BLOCK];
        let mut touching = [0u16; PAIR_BLOCK];
        let mut apart = [0u16; PAIR_BLOCK];
        for start in (near..m).step_by(PAIR_BLOCK) {
            // A copy: the loop below writes into `old` (the lists hold indices in the chunk,
            // checked where they index).
            let len = (m - start).min(PAIR_BLOCK);
            block[..len].copy_from_slice(&old[start..start + len]);
            let (nt, na) = sort_block(
                &block[..len],
                pairs,
                position,
                radius,
                &mut touching,
                &mut apart,
            );
            assert!(place.has_room(na), "a pair put twice");
            for &b in &apart[..na] {
                // SAFETY: room for all `na` (checked just above).
                unsafe { place.put(block[b as usize], false) };
            }
            for &b in &touching[..nt] {
                old[cands] = block[b as usize];
                cands += 1;
            }
        }
        // The law over the pairs that touched at the last step and those that touch now
        // (a short group's last lanes repeat its last pair).
        let mut laws = true;
        #[cfg(target_arch = "x86_64")]
        if AVX2 {
            laws = false;
            // SAFETY: `AVX2` is set only by `run_avx2`, run where the CPU has AVX2.
            unsafe { self.laws_avx2(params, springs, &old[..cands], &mut place, &mut deepest) };
        }
        if laws {
            for group in old[..cands].chunks(LANES) {
                let ks: [usize; LANES] =
                    std::array::from_fn(|l| group[l.min(group.len() - 1)] as usize);
                self.law(params, springs, &ks, group.len(), &mut place, &mut deepest);
            }
        }
        debug_assert_eq!(place.front, place.back, "every pair placed once");
        (deepest, place.front)
    }
}

/// Sorts the candidate pairs `pairs[listed[..]]` (at most `PAIR_BLOCK`) into touching and
/// apart, without branching: their positions in `listed` go to `touching[..nt]` and
/// `apart[..na]`. Out of line, so that its few registers are not spilled around the contact
/// law's many.
#[inline(never)]
fn sort_block(
    listed: &[u32],
    pairs: &[[u32; 2]],
    position: &[Vector3<f64>],
    radius: &[f64],
    touching: &mut [u16; PAIR_BLOCK],
    apart: &mut [u16; PAIR_BLOCK],
) -> (usize, usize) {
    assert!(
        listed.len() <= PAIR_BLOCK,
        "a block is at most PAIR_BLOCK pairs"
    );
    let n = position.len();
    let radius = &radius[..n];
    let (mut nt, mut na) = (0usize, 0usize);
    for (b, &k) in listed.iter().enumerate() {
        let [i, j] = pairs[k as usize];
        let (i, j) = (i as usize, j as usize);
        assert!(i < n && j < n, "particle index out of range");
        let sum = radius[i] + radius[j];
        let t = (position[i] - position[j]).norm_squared() < sum * sum;
        // nt, na <= b < PAIR_BLOCK (a power of two): the masks only drop the bounds checks.
        touching[nt & (PAIR_BLOCK - 1)] = b as u16;
        apart[na & (PAIR_BLOCK - 1)] = b as u16;
        nt += t as usize;
        na += !t as usize;
    }
    (nt, na)
}

/// Candidate pairs sorted into touching and apart at a time (fits the stack, and the block's
/// particles stay in cache between the two passes).
const PAIR_BLOCK: usize = 256;
const _: () = assert!(PAIR_BLOCK.is_power_of_two());

/// What stage 2 needs besides the particles.
pub struct GatherInput<'a> {
    /// Pair parameters.
    pub table: &'a PairTable,
    /// Neighbour lists (gather index and wall candidates).
    pub nb: &'a Neighbours,
    /// Stage 1's pair slots.
    pub slots: &'a [PairSlot],
    /// Walls, at their current positions.
    pub walls: &'a [Wall],
    /// Gravity, m/s^2.
    pub gravity: Vector3<f64>,
    /// Time step, s.
    pub dt: f64,
    /// Half-step of the closing kick, s (0 to evaluate forces without moving).
    pub half_kick: f64,
    /// Overlap over radius above which the step fails.
    pub max_overlap_ratio: f64,
    /// The deepest pair overlap stage 1 found (its return value), m.
    pub pair_deepest: f64,
    /// Also apply the next step's opening half kick and drift (the arithmetic of
    /// [`kick_drift`], fused into this pass), leaving velocities at the half step. The
    /// particles' force and torque are then not written (48 bytes a particle less per step):
    /// they hold the last unfused step's.
    pub fuse_next: bool,
}

/// `gravity` plus the forces of `slots`, and the sum of their torques, each component summed in
/// slot order (as `f += s.force` would): six independent sums the compiler packs two or four
/// wide, where `Vector3` additions stay scalar.
#[inline(always)]
fn sum_slots(gravity: Vector3<f64>, slots: &[PairSlot]) -> (Vector3<f64>, Vector3<f64>) {
    let mut acc = [gravity.x, gravity.y, gravity.z, 0.0, 0.0, 0.0];
    for s in slots {
        let v = [
            s.force.x, s.force.y, s.force.z, s.torque.x, s.torque.y, s.torque.z,
        ];
        for c in 0..6 {
            acc[c] += v[c];
        }
    }
    (
        Vector3::new(acc[0], acc[1], acc[2]),
        Vector3::new(acc[3], acc[4], acc[5]),
    )
}

/// `sum_slots` in AVX2 registers: force and torque x of a slot in one four-lane add, torque y
/// and z in one two-lane add (the compiler's packing of `sum_slots` takes four adds). Each
/// component is summed in slot order from the same start, so the bits are `sum_slots`'s.
///
/// # Safety
/// The CPU has AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
fn sum_slots_avx2(gravity: Vector3<f64>, slots: &[PairSlot]) -> (Vector3<f64>, Vector3<f64>) {
    use std::arch::x86_64::*;
    let mut head = _mm256_set_pd(0.0, gravity.z, gravity.y, gravity.x);
    let mut tail = _mm_setzero_pd();
    for s in slots {
        let at = (s as *const PairSlot).cast::<f64>();
        // SAFETY: a PairSlot is six consecutive f64 (repr(C)): force, then torque.
        unsafe {
            head = _mm256_add_pd(head, _mm256_loadu_pd(at));
            tail = _mm_add_pd(tail, _mm_loadu_pd(at.add(4)));
        }
    }
    let mut h = [0.0; 4];
    let mut t = [0.0; 2];
    // SAFETY: stores into local arrays of the registers' sizes.
    unsafe {
        _mm256_storeu_pd(h.as_mut_ptr(), head);
        _mm_storeu_pd(t.as_mut_ptr(), tail);
    }
    (
        Vector3::new(h[0], h[1], h[2]),
        Vector3::new(h[3], t[0], t[1]),
    )
}

/// What the wall contacts of one particle need of it.
struct WallParticle {
    x: Vector3<f64>,
    r: f64,
    v: Vector3<f64>,
    w: Vector3<f64>,
    mass: f64,
    inv_inertia: f64,
    material: u16,
}

impl WallParticle {
    /// Its contact with `wall` at `hit`.
    #[inline(always)]
    fn contact(&self, wall: &Wall, hit: &WallHit) -> ContactPoint {
        let (r, v, w, n) = (self.r, self.v, self.w, hit.normal);
        ContactPoint {
            normal: n,
            overlap: hit.overlap,
            r_eff: r,
            m_eff: self.mass,
            inv_inertia_sum: self.inv_inertia,
            v_rel: v - (w * r).cross(&n) - wall.motion.velocity_at(&hit.point),
            w_rel: w - wall.motion.omega(),
        }
    }
}

/// The history key of a contact with wall `wi` at `hit`: the wall and its feature.
#[inline(always)]
fn wall_key(wi: u16, hit: &WallHit) -> u32 {
    ((wi as u32) << 16) | hit.feature
}

/// The contacts of particle `me` with its candidate walls `cands`, in order: adds each one's
/// force and torque to `f` and `t`, its overlap ratio to `worst`, and replaces the particle's
/// wall history `hist` (springs keyed by wall and feature). Returns whether it touched more
/// than `MAX_WALL_CONTACTS` features (those past the first `MAX_WALL_CONTACTS` count for the
/// overlap ratio only: the step fails). Out of line: most particles have no wall candidate, and
/// the gather loop keeps its registers for them.
#[inline(never)]
fn wall_contacts(
    inp: &GatherInput,
    cands: &[u16],
    me: &WallParticle,
    hist: &mut WallHistory,
    f: &mut Vector3<f64>,
    t: &mut Vector3<f64>,
    worst: &mut f64,
) -> bool {
    let (x, r) = (me.x, me.r);
    let mut keys = [0u32; MAX_WALL_CONTACTS];
    let mut springs = [Vector3::zeros(); MAX_WALL_CONTACTS];
    let mut count = 0usize;
    let mut overflow = false;
    let old = &*hist;
    for &wi in cands {
        let wall = &inp.walls[wi as usize];
        let params = inp.table.get(me.material as usize, wall.material);
        wall.contacts(&x, r, |hit| {
            *worst = worst.max(hit.overlap / r);
            if count == MAX_WALL_CONTACTS {
                overflow = true;
                return;
            }
            let key = wall_key(wi, &hit);
            let mut spring = old.find(key);
            let cp = me.contact(wall, &hit);
            let cf = resolve(params, &cp, &mut spring, inp.dt);
            *f += cf.force;
            *t += cf.rolling - hit.normal.cross(&cf.tangential) * r;
            keys[count] = key;
            springs[count] = spring;
            count += 1;
        });
    }
    // The whole arrays, in copies of fixed sizes the compiler inlines (copying `..count`, or
    // all 192 bytes of the springs at once, is a call of `memcpy`: 1.4 % of a plain step).
    // Entries past `count` are zeros.
    hist.len = count as u8;
    hist.keys = keys;
    const HALF: usize = MAX_WALL_CONTACTS / 2;
    hist.springs[..HALF].copy_from_slice(&springs[..HALF]);
    hist.springs[HALF..].copy_from_slice(&springs[HALF..]);
    overflow
}

/// What every gather chunk reads.
struct GatherShared<'a> {
    inp: &'a GatherInput<'a>,
    pair_ratios: Option<&'a [f64]>,
    reference: &'a [Vector3<f64>],
    radius: &'a [f64],
    mass: &'a [f64],
    inv_mass: &'a [f64],
    inv_inertia: &'a [f64],
    material: &'a [u16],
}

/// One gather chunk's share of the per-particle arrays it writes.
struct GatherShare<'s> {
    vel: &'s mut [Vector3<f64>],
    omg: &'s mut [Vector3<f64>],
    frc: &'s mut [Vector3<f64>],
    trq: &'s mut [Vector3<f64>],
    hist: &'s mut [WallHistory],
    position: &'s mut [Vector3<f64>],
}

impl GatherShared<'_> {
    /// `run` compiled for AVX2 (the slot sums four wide); the same operations, so the same
    /// bits as `run` on any CPU.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn run_avx2(&self, lo: usize, share: GatherShare) -> (Option<Fault>, f64) {
        let frame = FrameAlign(0);
        std::hint::black_box(&frame);
        WALL_LANES.with_borrow_mut(|batch| self.run(lo, share, Some(batch)))
    }

    /// `run_avx2` where the CPU has AVX2, else `run`.
    fn dispatch(&self, lo: usize, share: GatherShare) -> (Option<Fault>, f64) {
        #[cfg(target_arch = "x86_64")]
        if avx2() {
            // SAFETY: the CPU has AVX2 (checked just above).
            return unsafe { self.run_avx2(lo, share) };
        }
        self.run(lo, share, None)
    }

    /// The wall contacts of the chunk's particles from `k0` (chunk indices) into `batch`, as
    /// many particles as surely fit: their collisions are found, and each contact's point,
    /// coefficients and last spring are put in the batch, in the order `wall_contacts` takes
    /// them. Each particle with wall candidates gets in `walls[k - k0]` its number of
    /// contacts (at most `MAX_WALL_CONTACTS`; more set `overflow`, and count for `beyond`
    /// only). Returns the end of the particles collected.
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn collect_walls(
        &self,
        k0: usize,
        part: &GatherPart,
        hist: &[WallHistory],
        batch: &mut pair_kernel_avx2::WallLanes,
        walls: &mut [ParticleWalls; GATHER_CHUNK],
    ) -> usize {
        let inp = self.inp;
        batch.len = 0;
        let len = part.vel.len();
        for k in k0..len {
            let (w0, w1) = (part.wall_start[k] as usize, part.wall_start[k + 1] as usize);
            if w0 == w1 {
                continue;
            }
            if !batch.has_room(MAX_WALL_CONTACTS) {
                return k;
            }
            let mut count = 0usize;
            let mut beyond = None;
            let me = part.particle(k);
            let old = &hist[k];
            for &wi in &inp.nb.walls[w0..w1] {
                let wall = &inp.walls[wi as usize];
                let params = inp.table.get(me.material as usize, wall.material);
                wall.contacts(&me.x, me.r, |hit| {
                    if count == MAX_WALL_CONTACTS {
                        let ratio = hit.overlap / me.r;
                        beyond = Some(beyond.map_or(ratio, |b: f64| b.max(ratio)));
                        return;
                    }
                    let key = wall_key(wi, &hit);
                    batch.push(key, params, &me.contact(wall, &hit), &old.find(key));
                    count += 1;
                });
            }
            walls[k - k0] = ParticleWalls {
                count: count as u8,
                beyond,
            };
        }
        len
    }

    /// The chunk of particles from `lo`: the first fault and the largest squared
    /// displacement of the fused drift. With a `batch` (only where the CPU has AVX2) the wall
    /// contacts are resolved four at a time in lanes (`pair_kernel_avx2::wall_laws`), a
    /// batch of particles ahead of their gather, else one by one (`wall_contacts`); both give
    /// the same bits.
    #[inline(always)]
    fn run(
        &self,
        lo: usize,
        share: GatherShare,
        #[cfg(target_arch = "x86_64")] mut batch: Option<&mut pair_kernel_avx2::WallLanes>,
        #[cfg(not(target_arch = "x86_64"))] _batch: Option<()>,
    ) -> (Option<Fault>, f64) {
        let GatherShare {
            vel,
            omg,
            frc,
            trq,
            hist,
            position,
        } = share;
        let (inp, dt) = (self.inp, self.inp.dt);
        let (reference, radius, mass, inv_mass, inv_inertia, material) = (
            self.reference,
            self.radius,
            self.mass,
            self.inv_mass,
            self.inv_inertia,
            self.material,
        );
        let mut fault = None;
        let mut moved = 0.0_f64;
        // This chunk's particles in every per-particle array, cut once (no per-access
        // bounds checks in the loop).
        let len = vel.len();
        let position = &mut position[..len];
        let reference = if inp.fuse_next {
            part(reference, lo, len)
        } else {
            &[]
        };
        let (radius, mass, inv_mass, inv_inertia, material) = (
            part(radius, lo, len),
            part(mass, lo, len),
            part(inv_mass, lo, len),
            part(inv_inertia, lo, len),
            part(material, lo, len),
        );
        let gather_start = part(&inp.nb.gather_start, lo, len + 1);
        let wall_start = part(&inp.nb.wall_start, lo, len + 1);
        // With lanes: per particle of the batch its wall contacts (`ParticleWalls`), and the
        // batch's next contact.
        #[cfg(target_arch = "x86_64")]
        let mut walls = [ParticleWalls::default(); GATHER_CHUNK];
        #[cfg(target_arch = "x86_64")]
        let mut next = 0usize;
        let mut k0 = 0;
        while k0 < len {
            // The particles k0..k1 (all of them without lanes).
            #[allow(unused_mut)]
            let mut k1 = len;
            #[cfg(target_arch = "x86_64")]
            if let Some(batch) = batch.as_deref_mut() {
                let part = GatherPart {
                    position,
                    vel,
                    omg,
                    radius,
                    mass,
                    inv_inertia,
                    material,
                    wall_start,
                };
                k1 = self.collect_walls(k0, &part, hist, batch, &mut walls);
                // SAFETY: a batch is given only where the CPU has AVX2 (`run_avx2`).
                unsafe { pair_kernel_avx2::wall_laws(batch, dt) };
                next = 0;
            }
            for k in k0..k1 {
                let i = lo + k;
                let mut worst = self.pair_ratios.map_or(0.0, |w| w[i]);
                let g0 = gather_start[k] as usize;
                let g1 = gather_start[k + 1] as usize;
                let (gravity, slots) = (mass[k] * inp.gravity, &inp.slots[g0..g1]);
                #[allow(unused_mut)]
                let mut sums = None;
                #[cfg(target_arch = "x86_64")]
                if batch.is_some() {
                    // SAFETY: a batch is given only where the CPU has AVX2 (`run_avx2`).
                    sums = Some(unsafe { sum_slots_avx2(gravity, slots) });
                }
                let (mut f, mut t) = sums.unwrap_or_else(|| sum_slots(gravity, slots));
                // Wall contacts, with their histories keyed by (wall, feature). Most particles
                // have no wall within the skin: they skip this, and their history (232 bytes) is
                // neither read nor written. Such a history is empty: a contact of the last step
                // leaves its wall within the skin, so the wall is a candidate after any rebuild.
                let (x, r, v, w) = (position[k], radius[k], vel[k], omg[k]);
                let w0 = wall_start[k] as usize;
                let w1 = wall_start[k + 1] as usize;
                let mut overflow = false;
                debug_assert!(
                    w0 < w1 || hist[k].is_empty(),
                    "particle {i}: stale wall history"
                );
                #[allow(unused_mut, unused_assignments)]
                let mut lanes = false;
                #[cfg(target_arch = "x86_64")]
                if let Some(batch) = batch.as_deref() {
                    lanes = true;
                    if w0 < w1 {
                        let c = walls[k - k0];
                        overflow = c.add(batch, next, &mut hist[k], &mut f, &mut t, &mut worst);
                        next += c.count as usize;
                    }
                }
                if w0 < w1 && !lanes {
                    let me = WallParticle {
                        x,
                        r,
                        v,
                        w,
                        mass: mass[k],
                        inv_inertia: inv_inertia[k],
                        material: material[k],
                    };
                    overflow = wall_contacts(
                        inp,
                        &inp.nb.walls[w0..w1],
                        &me,
                        &mut hist[k],
                        &mut f,
                        &mut t,
                        &mut worst,
                    );
                }
                let dv = f * (inv_mass[k] * inp.half_kick);
                let dw = t * (inv_inertia[k] * inp.half_kick);
                let (vn, wn) = (v + dv, w + dw);
                if inp.fuse_next {
                    // The next step's opening half kick and drift, as `kick_drift` does them
                    // (its half kick is this one's: `half_kick` = dt / 2 when fused).
                    let vh = vn + dv;
                    vel[k] = vh;
                    omg[k] = wn + dw;
                    let xn = x + vh * dt;
                    // A blown-up particle keeps its last finite position (the step fails).
                    if (xn.x + xn.y + xn.z).is_finite() {
                        position[k] = xn;
                    }
                    // `f64::max` without its NaN handling (a NaN is dropped here as there).
                    let d2 = (xn - reference[k]).norm_squared();
                    moved = if d2 > moved { d2 } else { moved };
                } else {
                    vel[k] = vn;
                    omg[k] = wn;
                    // Only here: a fused step's next kick takes f and t from registers, and
                    // the last step of a run (never fused) leaves them for the next run's kick.
                    frc[k] = f;
                    trq[k] = t;
                }
                // A sum is finite only when every term is (summed as a tree: a short chain
                // at the end of each particle's work, which the next particle's waits behind).
                let s = (vn + wn) + x;
                let finite = ((s.x + s.y) + s.z).is_finite();
                if (!finite | (worst > inp.max_overlap_ratio) | overflow) && fault.is_none() {
                    fault = Some(Fault {
                        particle: i,
                        reason: fault_reason(finite, worst, inp.max_overlap_ratio, overflow),
                    });
                }
            }
            k0 = k1;
        }
        (fault, moved)
    }
}

/// Why a particle fails the step (out of line: formatting a message is rare).
#[cold]
#[inline(never)]
fn fault_reason(finite: bool, worst: f64, max_overlap_ratio: f64, overflow: bool) -> String {
    if !finite {
        "has a non-finite position or velocity".to_string()
    } else if worst > max_overlap_ratio {
        format!(
            "overlaps a neighbour or wall by {:.1} % of its radius (limit {:.1} %)",
            100.0 * worst,
            100.0 * max_overlap_ratio
        )
    } else if overflow {
        format!("touches more than {MAX_WALL_CONTACTS} wall features at once")
    } else {
        unreachable!("a particle that fails the step has a reason")
    }
}

/// What `GatherShared::collect_walls` reads of a chunk's particles.
#[cfg(target_arch = "x86_64")]
struct GatherPart<'a> {
    position: &'a [Vector3<f64>],
    vel: &'a [Vector3<f64>],
    omg: &'a [Vector3<f64>],
    radius: &'a [f64],
    mass: &'a [f64],
    inv_inertia: &'a [f64],
    material: &'a [u16],
    wall_start: &'a [u32],
}

#[cfg(target_arch = "x86_64")]
impl GatherPart<'_> {
    /// Particle `k` of the chunk, as its wall contacts see it.
    #[inline(always)]
    fn particle(&self, k: usize) -> WallParticle {
        WallParticle {
            x: self.position[k],
            r: self.radius[k],
            v: self.vel[k],
            w: self.omg[k],
            mass: self.mass[k],
            inv_inertia: self.inv_inertia[k],
            material: self.material[k],
        }
    }
}

/// One particle's wall contacts in a batch: how many, and, when there were more than a
/// history keeps, the largest overlap ratio of those left out.
#[cfg(target_arch = "x86_64")]
#[derive(Clone, Copy, Default)]
struct ParticleWalls {
    count: u8,
    beyond: Option<f64>,
}

#[cfg(target_arch = "x86_64")]
impl ParticleWalls {
    /// As `wall_contacts` does for one particle, from the resolved batch whose columns from
    /// `first` are its contacts: adds their forces and torques to `f` and `t` and their
    /// overlap ratios to `worst`, and replaces its history `h`. Returns whether it had more
    /// contacts than a history keeps.
    #[inline(always)]
    fn add(
        &self,
        batch: &pair_kernel_avx2::WallLanes,
        first: usize,
        h: &mut WallHistory,
        f: &mut Vector3<f64>,
        t: &mut Vector3<f64>,
        worst: &mut f64,
    ) -> bool {
        use pair_kernel_avx2::wall_row::{FORCE, RATIO, SPRING, TORQUE};
        let count = self.count as usize;
        for e in 0..count {
            let c = first + e;
            *f += batch.vector(FORCE, c);
            *t += batch.vector(TORQUE, c);
            *worst = worst.max(batch.q[RATIO][c]);
            h.keys[e] = batch.key[c];
            h.springs[e] = batch.vector(SPRING, c);
        }
        // The contacts past the most a history keeps: the step fails.
        if let Some(b) = self.beyond {
            *worst = worst.max(b);
        }
        // Entries past the length stay zero.
        for e in count..h.len as usize {
            h.keys[e] = 0;
            h.springs[e] = Vector3::zeros();
        }
        h.len = count as u8;
        self.beyond.is_some()
    }
}

#[cfg(target_arch = "x86_64")]
thread_local! {
    /// Each thread's batch of wall contacts for the lanes (allocated once per thread).
    static WALL_LANES: std::cell::RefCell<Box<pair_kernel_avx2::WallLanes>> =
        std::cell::RefCell::new(Box::default());
}

/// `a[lo..lo + len]`: one chunk's share of a per-particle array.
#[inline(always)]
fn part<T>(a: &[T], lo: usize, len: usize) -> &[T] {
    &a[lo..lo + len]
}

/// Stage 2: sums, wall contacts, gravity and the closing half kick, per particle; with
/// `fuse_next` also the next step's opening half kick and drift. Returns the first fault and
/// (when fused) the largest displacement from the neighbour build's positions, m.
pub fn gather_walls_kick(
    p: &mut Particles,
    history: &mut [WallHistory],
    inp: &GatherInput,
    team: &Team,
) -> (Option<Fault>, f64) {
    // Pair overlaps per particle only when some pair is past the limit: the slots do not
    // carry them, so the common step reads 48 bytes per slot instead of 56.
    let pair_ratios = (inp.pair_deepest > inp.max_overlap_ratio * inp.nb.min_radius)
        .then(|| pair_overlap_ratios(p, inp.nb));
    let Particles {
        position,
        velocity,
        angular_velocity,
        force,
        torque,
        radius,
        mass,
        inv_mass,
        inv_inertia,
        material,
        id: _,
    } = p;
    let (radius, mass, inv_mass, inv_inertia, material) =
        (&*radius, &*mass, &*inv_mass, &*inv_inertia, &*material);
    let reference = inp.nb.reference();
    let dt = inp.dt;
    assert!(
        !inp.fuse_next || inp.half_kick == 0.5 * dt,
        "a fused step kicks by half a step"
    );
    let ch = GATHER_CHUNK;
    let shared = GatherShared {
        inp,
        pair_ratios: pair_ratios.as_deref(),
        reference,
        radius,
        mass,
        inv_mass,
        inv_inertia,
        material,
    };
    let n = velocity.len();
    let (vel, omg, frc, trq, hist, pos) = (
        Parts::new(&mut velocity[..n]),
        Parts::new(&mut angular_velocity[..n]),
        Parts::new(&mut force[..n]),
        Parts::new(&mut torque[..n]),
        Parts::new(&mut history[..n]),
        Parts::new(&mut position[..n]),
    );
    let fault = Mutex::new(None);
    let moved = MaxF64::new();
    team.for_each(n.div_ceil(ch), &|c| {
        let lo = c * ch;
        // SAFETY: chunk c alone takes particles lo..lo + ch of these arrays.
        let share = unsafe {
            GatherShare {
                vel: vel.range(lo, ch),
                omg: omg.range(lo, ch),
                frc: frc.range(lo, ch),
                trq: trq.range(lo, ch),
                hist: hist.range(lo, ch),
                position: pos.range(lo, ch),
            }
        };
        let (f, m) = shared.dispatch(lo, share);
        moved.put(m);
        if f.is_some() {
            let mut first_fault = fault.lock().unwrap_or_else(|e| e.into_inner());
            *first_fault = first(first_fault.take(), f);
        }
    });
    let fault = fault.into_inner().unwrap_or_else(|e| e.into_inner());
    (fault, moved.get().sqrt())
}

/// Opening half kick and drift of velocity Verlet; returns the largest displacement (m) from
/// `reference` (the positions at the last neighbour build).
pub fn kick_drift(p: &mut Particles, reference: &[Vector3<f64>], dt: f64, team: &Team) -> f64 {
    let h = 0.5 * dt;
    let Particles {
        position,
        velocity,
        angular_velocity,
        force,
        torque,
        inv_mass,
        inv_inertia,
        ..
    } = p;
    let (force, torque, inv_mass, inv_inertia) = (&*force, &*torque, &*inv_mass, &*inv_inertia);
    let n = position.len();
    let (pos, vel, omg) = (
        Parts::new(&mut position[..n]),
        Parts::new(&mut velocity[..n]),
        Parts::new(&mut angular_velocity[..n]),
    );
    let worst = MaxF64::new();
    let ch = GATHER_CHUNK;
    team.for_each(n.div_ceil(ch), &|c| {
        let lo = c * ch;
        // SAFETY: chunk c alone takes particles lo..lo + ch of these arrays.
        let (pos, vel, omg) = unsafe { (pos.range(lo, ch), vel.range(lo, ch), omg.range(lo, ch)) };
        let len = pos.len();
        let (vel, omg) = (&mut vel[..len], &mut omg[..len]);
        let (force, torque, inv_mass, inv_inertia, reference) = (
            part(force, lo, len),
            part(torque, lo, len),
            part(inv_mass, lo, len),
            part(inv_inertia, lo, len),
            part(reference, lo, len),
        );
        let mut w = 0.0_f64;
        for k in 0..len {
            vel[k] += force[k] * (inv_mass[k] * h);
            omg[k] += torque[k] * (inv_inertia[k] * h);
            pos[k] += vel[k] * dt;
            w = w.max((pos[k] - reference[k]).norm_squared());
        }
        worst.put(w);
    });
    worst.get().sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dem::pair_kernel::Uniform;
    use crate::dem::pair_kernel::tests::{centred, uniform};
    use rand_xoshiro::Xoshiro256PlusPlus;
    use rand_xoshiro::rand_core::SeedableRng;

    /// A jittered cubic packing, closer than touching, moving and spinning.
    fn packed() -> (Particles, PairTable) {
        let table = crate::dem::pair_kernel::tests::table(0.3, 3e-5, 0.0);
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(99);
        let mut p = Particles::default();
        for k in 0..512 {
            let (x, y, z) = ((k % 8) as f64, ((k / 8) % 8) as f64, (k / 64) as f64);
            let c = Vector3::new(x, y, z) * 0.0098 + centred(&mut rng) * 0.0008;
            let id = p.push(&table, 0, 0.005 + 0.0002 * (uniform(&mut rng) - 0.5), c);
            p.velocity[id] = centred(&mut rng) * 0.2;
            p.angular_velocity[id] = centred(&mut rng) * 20.0;
        }
        (p, table)
    }

    /// Runs `PairChunk` over all pairs in the given build, from fresh lists; returns slots
    /// and springs as bits, and the number of touching pairs.
    fn pair_stage(
        p: &Particles,
        table: &PairTable,
        nb: &Neighbours,
        build: impl Into<Build>,
    ) -> (Vec<u64>, usize) {
        let mut slots = vec![PairSlot::default(); 2 * nb.pairs.len()];
        let mut springs = nb.springs.clone();
        let mut eval = Eval::fresh(nb.pairs.len());
        pass(p, table, nb, build, &mut slots, &mut springs, &mut eval)
    }

    /// The evaluation lists of all pairs as one chunk.
    struct Eval {
        order: Vec<u32>,
        next: Vec<u32>,
        near: usize,
    }

    impl Eval {
        /// As after a build: every pair in the first list.
        fn fresh(m: usize) -> Eval {
            Eval {
                order: (0..m as u32).collect(),
                next: vec![0; m],
                near: m,
            }
        }
    }

    /// The packed bed, its lists, and springs of earlier steps (so that the spring rotation
    /// and the Coulomb limit both act).
    fn packed_lists() -> (Particles, PairTable, Neighbours) {
        let (p, table) = packed();
        let mut nb = Neighbours::new(0.0015);
        nb.build(&p, &[]);
        for (k, s) in nb.springs.iter_mut().enumerate() {
            *s = Vector3::new(1.0, -2.0, 0.5) * (1e-6 * (k % 7) as f64);
        }
        (p, table, nb)
    }

    /// How `pass` runs the chunk: instruction set, and where the parameters come from.
    #[derive(Clone, Copy)]
    struct Build {
        avx2: bool,
        uniform: bool,
    }

    impl From<bool> for Build {
        fn from(avx2: bool) -> Build {
            Build {
                avx2,
                uniform: false,
            }
        }
    }

    /// One pass of `PairChunk` over all pairs on the given state. Checks that the new lists
    /// hold every pair once, the touching ones first.
    fn pass(
        p: &Particles,
        table: &PairTable,
        nb: &Neighbours,
        build: impl Into<Build>,
        slots: &mut [PairSlot],
        springs: &mut [Vector3<f64>],
        eval: &mut Eval,
    ) -> (Vec<u64>, usize) {
        let out = SlotWriter(slots.as_mut_ptr(), slots.len());
        let chunk = PairChunk {
            p,
            pairs: &nb.pairs,
            statics: &nb.statics,
            slot_of: &nb.slot_of,
            dt: 2e-5,
            out: &out,
        };
        let build = build.into();
        let uniform = Uniform(table.get(0, 0));
        let lists = Lists {
            old: &mut eval.order,
            near: eval.near,
            new: &mut eval.next,
        };
        let (worst, touching) = match (build.avx2, build.uniform) {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: only called when the CPU has AVX2.
            (true, false) => unsafe { chunk.run_avx2(table, springs, lists) },
            #[cfg(target_arch = "x86_64")]
            // SAFETY: as above.
            (true, true) => unsafe { chunk.run_avx2(uniform, springs, lists) },
            (_, false) => chunk.run::<false>(table, springs, lists),
            (_, true) => chunk.run::<false>(uniform, springs, lists),
        };
        std::mem::swap(&mut eval.order, &mut eval.next);
        eval.near = touching;
        let mut sorted = eval.order.clone();
        sorted.sort_unstable();
        assert!(sorted.iter().copied().eq(0..nb.pairs.len() as u32));
        for (at, &k) in eval.order.iter().enumerate() {
            let [i, j] = nb.pairs[k as usize];
            let touches = pair_overlap_ratio(p, i as usize, j as usize) > 0.0;
            assert_eq!(touches, at < touching, "pair {k} in the wrong list");
        }
        let bits = slots
            .iter()
            .flat_map(|s| s.force.iter().chain(s.torque.iter()).copied())
            .chain(springs.iter().flat_map(|s| s.iter().copied()))
            .chain([worst])
            .map(f64::to_bits)
            .collect();
        (bits, touching)
    }

    #[test]
    fn the_avx2_and_the_baseline_pair_stage_agree_bit_for_bit() {
        let (p, table, nb) = packed_lists();
        let (base, touching) = pair_stage(&p, &table, &nb, false);
        assert!(
            touching > 100 && touching < nb.pairs.len(),
            "{touching} of {} pairs touch: the packing must mix both",
            nb.pairs.len()
        );
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            assert_eq!(base, pair_stage(&p, &table, &nb, true).0);
        }
        assert_eq!(base, pair_stage(&p, &table, &nb, false).0, "deterministic");
        // One material: the uniform source must give the table's bits, in both builds.
        assert!(param_source(nb.single_material, &table).is_ok());
        for avx2 in [false, true] {
            #[cfg(target_arch = "x86_64")]
            if avx2 && !std::arch::is_x86_feature_detected!("avx2") {
                continue;
            }
            let build = Build {
                avx2,
                uniform: true,
            };
            let got = pair_stage(&p, &table, &nb, build).0;
            assert_eq!(base, got, "uniform parameters, avx2 = {avx2}");
        }
    }

    #[test]
    fn pairs_that_separate_stay_apart_or_touch_again_carry_their_lists_without_rewriting() {
        let (p, table, nb) = packed_lists();
        let mut expanded = p.clone();
        for x in &mut expanded.position {
            *x *= 1.015;
        }
        // Step 1 from the build, step 2 on an expanded packing (some pairs separate, some stay
        // apart, some stay in contact), step 3 on the first packing again (the separated pairs
        // touch again), once with the lists carried over and once with the lists set as a
        // fresh build sets them before every step, which rewrites every slot and spring.
        let steps = |reset: bool| {
            let mut slots = vec![PairSlot::default(); 2 * nb.pairs.len()];
            let mut springs = nb.springs.clone();
            let mut eval = Eval::fresh(nb.pairs.len());
            let mut out = Vec::new();
            for q in [&p, &expanded, &p] {
                if reset {
                    eval = Eval::fresh(nb.pairs.len());
                }
                out.push(pass(
                    q,
                    &table,
                    &nb,
                    false,
                    &mut slots,
                    &mut springs,
                    &mut eval,
                ));
            }
            out
        };
        let carried = steps(false);
        let (before, after) = (carried[0].1, carried[1].1);
        assert!(
            after > 50 && after + 50 < before,
            "{before} then {after} touching pairs: the test needs both kinds of change"
        );
        assert_eq!(carried[2].1, before, "the same pairs touch again");
        assert_eq!(carried, steps(true));
    }

    #[test]
    fn a_pair_past_the_overlap_limit_fails_the_step_naming_its_smaller_particle_and_overlap() {
        use crate::dem::world::{World, WorldSettings};
        let table = crate::dem::pair_kernel::tests::table(0.3, 0.0, 0.0);
        let mut p = Particles::default();
        let r = 0.005;
        // 0-1 touch a little (5 %), 2 stands alone, 3-4 overlap by 40 % of the radius.
        for x in [0.0, 1.95 * r, 10.0 * r, 20.0 * r, 21.6 * r] {
            p.push(&table, 0, r, Vector3::new(x, 0.0, 0.0));
        }
        let world = World::new(
            p,
            Vec::new(),
            table,
            Vector3::zeros(),
            1e-6,
            WorldSettings::default(),
        );
        expect_blow_up(world, 3, "by 40.0 %", "a 40 % overlap must fail the step");
    }

    /// `world` failed its first step with a blow-up of `particle` whose reason contains
    /// `needle`; `otherwise` is the message when it did not fail.
    fn expect_blow_up(
        world: Result<crate::dem::world::World, crate::dem::world::SimError>,
        particle: usize,
        needle: &str,
        otherwise: &str,
    ) {
        use crate::dem::world::SimError;
        match world {
            Err(SimError::BlowUp {
                particle: got,
                reason,
                ..
            }) => {
                assert_eq!(got, particle, "{reason}");
                assert!(reason.contains(needle), "{reason}");
            }
            Err(e) => panic!("unexpected error {e}"),
            Ok(_) => panic!("{otherwise}"),
        }
    }

    /// The pair stage reports only the deepest overlap in metres; the guard compares it with
    /// the limit times the smallest radius, and only then works out the ratios. So a deep
    /// overlap of two large particles beside a small one is looked at but passes, and the
    /// same depth between a large and a small particle fails (at 40 % of the small radius).
    #[test]
    fn the_overlap_guard_judges_each_pair_by_its_smaller_radius_in_a_mixed_bed() {
        use crate::dem::world::{World, WorldSettings};
        let run = |small_partner: bool| {
            let table = crate::dem::pair_kernel::tests::table(0.3, 0.0, 0.0);
            let mut p = Particles::default();
            let (big, small, depth) = (0.01, 0.002, 0.0008);
            // A large pair overlapping by 8 % of its radius, 40 % of the small radius.
            p.push(&table, 0, big, Vector3::new(0.0, 0.0, 0.0));
            let partner = if small_partner { small } else { big };
            p.push(
                &table,
                0,
                partner,
                Vector3::new(big + partner - depth, 0.0, 0.0),
            );
            // The small particle, alone (or the partner's twin, far away).
            p.push(&table, 0, small, Vector3::new(0.1, 0.0, 0.0));
            World::new(
                p,
                Vec::new(),
                table,
                Vector3::zeros(),
                1e-7,
                WorldSettings::default(),
            )
        };
        assert!(run(false).is_ok(), "8 % of the radius is within the limit");
        // Named by the pair's first particle.
        expect_blow_up(
            run(true),
            0,
            "by 40.0 %",
            "40 % of the small radius must fail the step",
        );
    }
}
