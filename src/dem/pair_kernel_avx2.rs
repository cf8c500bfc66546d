//! The lane contact law of [`pair_kernel::candidate_pairs`] written in AVX2 intrinsics.
//!
//! Written for the compiler, the lane kernel keeps its `[f64; 4]` arrays in memory: callgrind
//! counted 685 instructions per group of four pairs and 58 more per pair to write the results,
//! two thirds of them loads, stores, inserts and extracts of single lanes. Here every quantity
//! is one `__m256d` register, the particles' vectors come in as two-lane loads unpacked into
//! components, and the slots and springs go out through the same transposes, one vector store
//! per slot half.
//!
//! The arithmetic is the lane kernel's, operation for operation and operand for operand (no
//! fused multiply-adds: the kernel's `a * b + c` is a multiply and then an add here too), and
//! each of its selects is a blend on the same comparison, so the results are bit-identical
//! (tested below against the lane kernel, and by the pair stage's AVX2-against-baseline test).
//!
//! [`pair_kernel::candidate_pairs`]: super::pair_kernel::candidate_pairs

use std::arch::x86_64::*;

use nalgebra::Vector3;

use super::forces::PairSlot;
use super::material::{PairParams, RollingUnit};
use super::neighbours::PairStatic;
use super::pair_kernel::{LANES, ParamSource, checked_group};
use super::particles::Particles;

const _: () = assert!(
    LANES == 4,
    "a register holds four of the lane kernel's lanes"
);
const _: () = assert!(std::mem::size_of::<Vector3<f64>>() == 24);
const _: () = assert!(std::mem::size_of::<PairSlot>() == 48);

/// Registers of four lanes per kernel call. Two (eight lanes, two groups' chains of roots
/// and divisions in one instruction stream) ran 12 % slower than one: the spills of twice the
/// live registers cost more than the overlap gained.
const H: usize = 1;

/// Lanes per kernel call.
pub const WIDE: usize = 4 * H;

/// `WIDE` lanes: lanes 4h..4h+3 in register h.
#[derive(Clone, Copy)]
struct D([__m256d; H]);

/// `D` from each register's `op`.
macro_rules! both {
    ($op:ident, $($a:expr),+) => {
        D(std::array::from_fn(|h| $op($($a.0[h]),+)))
    };
}

/// `WIDE` 3-vectors, one `D` per component.
#[derive(Clone, Copy)]
struct V {
    x: D,
    y: D,
    z: D,
}

#[target_feature(enable = "avx2")]
#[inline]
fn splat(a: f64) -> D {
    D([_mm256_set1_pd(a); H])
}

/// Lane `l` of the result is `f(l)`.
#[target_feature(enable = "avx2")]
#[inline]
fn lanes(f: impl Fn(usize) -> f64) -> D {
    D(std::array::from_fn(|h| {
        let o = 4 * h;
        _mm256_set_pd(f(o + 3), f(o + 2), f(o + 1), f(o))
    }))
}

#[target_feature(enable = "avx2")]
#[inline]
fn add(a: D, b: D) -> D {
    both!(_mm256_add_pd, a, b)
}

#[target_feature(enable = "avx2")]
#[inline]
fn sub(a: D, b: D) -> D {
    both!(_mm256_sub_pd, a, b)
}

#[target_feature(enable = "avx2")]
#[inline]
fn mul(a: D, b: D) -> D {
    both!(_mm256_mul_pd, a, b)
}

#[target_feature(enable = "avx2")]
#[inline]
fn div(a: D, b: D) -> D {
    both!(_mm256_div_pd, a, b)
}

#[target_feature(enable = "avx2")]
#[inline]
fn sqrt(a: D) -> D {
    both!(_mm256_sqrt_pd, a)
}

/// Bitwise and: `a` where `m` is all ones, +0 where all zeros (a select against zero).
#[target_feature(enable = "avx2")]
#[inline]
fn and(a: D, m: D) -> D {
    both!(_mm256_and_pd, a, m)
}

#[target_feature(enable = "avx2")]
#[inline]
fn neg(a: D) -> D {
    both!(_mm256_xor_pd, a, splat(-0.0))
}

/// Per lane `if m { a } else { b }` (`m` a comparison's all-ones or all-zeros lanes).
#[target_feature(enable = "avx2")]
#[inline]
fn select(m: D, a: D, b: D) -> D {
    both!(_mm256_blendv_pd, b, a, m)
}

#[target_feature(enable = "avx2")]
#[inline]
fn lt(a: D, b: D) -> D {
    D(std::array::from_fn(|h| {
        _mm256_cmp_pd::<_CMP_LT_OQ>(a.0[h], b.0[h])
    }))
}

#[target_feature(enable = "avx2")]
#[inline]
fn gt(a: D, b: D) -> D {
    D(std::array::from_fn(|h| {
        _mm256_cmp_pd::<_CMP_GT_OQ>(a.0[h], b.0[h])
    }))
}

/// `a != b` as Rust has it: true where either is NaN.
#[target_feature(enable = "avx2")]
#[inline]
fn ne(a: D, b: D) -> D {
    D(std::array::from_fn(|h| {
        _mm256_cmp_pd::<_CMP_NEQ_UQ>(a.0[h], b.0[h])
    }))
}

/// A comparison's lanes as bits (lane `l` is bit `l`).
#[target_feature(enable = "avx2")]
#[inline]
fn mask(m: D) -> u32 {
    (0..H).fold(0, |bits, h| {
        bits | (_mm256_movemask_pd(m.0[h]) as u32) << (4 * h)
    })
}

/// Per lane `a.max(b)` for a `b` that is never NaN: `b` where `a` is NaN (`maxpd` returns
/// its second operand when either is NaN).
#[target_feature(enable = "avx2")]
#[inline]
fn max_of_number(a: D, b: D) -> D {
    both!(_mm256_max_pd, a, b)
}

impl V {
    /// The vectors at `ptr[l]` (three consecutive `f64` each): x and y as two two-lane loads
    /// unpacked, z lane by lane.
    #[target_feature(enable = "avx2")]
    #[inline]
    fn load(v: [&Vector3<f64>; WIDE]) -> V {
        let pair = |a: &Vector3<f64>, b: &Vector3<f64>| {
            // SAFETY: a Vector3<f64> is three consecutive f64 (asserted size, nalgebra's
            // column-major array storage); the loads read its first two.
            unsafe {
                _mm256_insertf128_pd::<1>(
                    _mm256_castpd128_pd256(_mm_loadu_pd(a.as_ptr())),
                    _mm_loadu_pd(b.as_ptr()),
                )
            }
        };
        let q: [_; H] = std::array::from_fn(|h| {
            let o = 4 * h;
            (pair(v[o], v[o + 2]), pair(v[o + 1], v[o + 3]))
        });
        V {
            x: D(std::array::from_fn(|h| _mm256_unpacklo_pd(q[h].0, q[h].1))),
            y: D(std::array::from_fn(|h| _mm256_unpackhi_pd(q[h].0, q[h].1))),
            z: lanes(|l| v[l].z),
        }
    }

    #[target_feature(enable = "avx2")]
    #[inline]
    fn map(self, f: impl Fn(D) -> D) -> V {
        V {
            x: f(self.x),
            y: f(self.y),
            z: f(self.z),
        }
    }

    #[target_feature(enable = "avx2")]
    #[inline]
    fn zip(self, o: V, f: impl Fn(D, D) -> D) -> V {
        V {
            x: f(self.x, o.x),
            y: f(self.y, o.y),
            z: f(self.z, o.z),
        }
    }

    #[target_feature(enable = "avx2")]
    #[inline]
    fn add(self, o: V) -> V {
        self.zip(o, |a, b| add(a, b))
    }

    #[target_feature(enable = "avx2")]
    #[inline]
    fn sub(self, o: V) -> V {
        self.zip(o, |a, b| sub(a, b))
    }

    #[target_feature(enable = "avx2")]
    #[inline]
    fn scale(self, s: D) -> V {
        self.map(|a| mul(a, s))
    }

    /// (x x' + y y') + z z', as nalgebra's dot.
    #[target_feature(enable = "avx2")]
    #[inline]
    fn dot(self, o: V) -> D {
        add(add(mul(self.x, o.x), mul(self.y, o.y)), mul(self.z, o.z))
    }

    #[target_feature(enable = "avx2")]
    #[inline]
    fn cross(self, b: V) -> V {
        V {
            x: sub(mul(self.y, b.z), mul(self.z, b.y)),
            y: sub(mul(self.z, b.x), mul(self.x, b.z)),
            z: sub(mul(self.x, b.y), mul(self.y, b.x)),
        }
    }

    #[target_feature(enable = "avx2")]
    #[inline]
    fn select(m: D, a: V, b: V) -> V {
        a.zip(b, |x, y| select(m, x, y))
    }

    /// Zero in the lanes where `m` is false (a select against zero, as a mask).
    #[target_feature(enable = "avx2")]
    #[inline]
    fn keep(self, m: D) -> V {
        self.map(|a| and(a, m))
    }
}

/// `[x, y]` of each lane of one register: lanes 0 and 2 in `.0`, 1 and 3 in `.1`, as their
/// low and high halves.
#[target_feature(enable = "avx2")]
#[inline]
fn xy_pairs(x: __m256d, y: __m256d) -> (__m256d, __m256d) {
    (_mm256_unpacklo_pd(x, y), _mm256_unpackhi_pd(x, y))
}

/// The 128-bit half of lane `l` (0-3) from `xy_pairs`.
#[target_feature(enable = "avx2")]
#[inline]
fn half(p: (__m256d, __m256d), l: usize) -> __m128d {
    let v = if l % 2 == 0 { p.0 } else { p.1 };
    if l < 2 {
        _mm256_castpd256_pd128(v)
    } else {
        _mm256_extractf128_pd::<1>(v)
    }
}

/// Lane `l` of `a` (l a constant after inlining).
#[target_feature(enable = "avx2")]
#[inline]
fn lane(a: D, l: usize) -> f64 {
    let a = a.0[l / 4];
    let h = if l % 4 < 2 {
        _mm256_castpd256_pd128(a)
    } else {
        _mm256_extractf128_pd::<1>(a)
    };
    if l % 2 == 0 {
        _mm_cvtsd_f64(h)
    } else {
        _mm_cvtsd_f64(_mm_unpackhi_pd(h, h))
    }
}

/// One side of `WIDE` pairs' slots, transposed to one 6-f64 record per lane.
struct Slots {
    /// `[fx, fy, fz, tx]` of each lane.
    head: [__m256d; WIDE],
    /// `[ty, tz]` of each lane, as `xy_pairs` of each register.
    tail: [(__m256d, __m256d); H],
}

impl Slots {
    #[target_feature(enable = "avx2")]
    #[inline]
    fn new(force: V, torque: V) -> Slots {
        let mut head = [_mm256_setzero_pd(); WIDE];
        for h in 0..H {
            let (t0, t1) = xy_pairs(force.x.0[h], force.y.0[h]);
            let (t2, t3) = xy_pairs(force.z.0[h], torque.x.0[h]);
            head[4 * h] = _mm256_permute2f128_pd::<0x20>(t0, t2);
            head[4 * h + 1] = _mm256_permute2f128_pd::<0x20>(t1, t3);
            head[4 * h + 2] = _mm256_permute2f128_pd::<0x31>(t0, t2);
            head[4 * h + 3] = _mm256_permute2f128_pd::<0x31>(t1, t3);
        }
        Slots {
            head,
            tail: std::array::from_fn(|h| xy_pairs(torque.y.0[h], torque.z.0[h])),
        }
    }

    /// Writes lane `l` to `*to`.
    ///
    /// # Safety
    /// `to` is valid for writing one `PairSlot`.
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn store(&self, l: usize, to: *mut PairSlot) {
        let to = to.cast::<f64>();
        // SAFETY: PairSlot is repr(C), six f64: force then torque (caller: valid).
        unsafe {
            _mm256_storeu_pd(to, self.head[l]);
            _mm_storeu_pd(to.add(4), half(self.tail[l / 4], l % 4));
        }
    }
}

/// Where the kernel writes: the slot array (`len` slots; only the given pairs' slots are
/// written), each pair's two slot indices, the callback told of each pair in lane order, and
/// the deepest overlap so far.
pub struct Out<'a, F: FnMut(usize, bool)> {
    /// The gather-ordered slot array.
    pub slots: *mut PairSlot,
    /// Its length.
    pub len: usize,
    /// Slot indices of each pair, sides i and j.
    pub slot_of: &'a [[u32; 2]],
    /// `placed(k, touching)`, for each lane below `count` in order.
    pub placed: F,
    /// Per lane, the deepest overlap of the groups so far, m (start from zeros; take
    /// [`Out::deepest`]). A lane past a group's count repeats one of the group's pairs, and an
    /// apart pair's overlap is negative, so this is the deepest overlap of a touching pair.
    pub deepest: __m256d,
}

impl<F: FnMut(usize, bool)> Out<'_, F> {
    /// The deepest overlap of all lanes, m (at least the lanes' start).
    ///
    /// # Safety
    /// The CPU has AVX2.
    #[target_feature(enable = "avx2")]
    #[inline]
    pub fn deepest(&self) -> f64 {
        let mut d = [0.0; 4];
        // SAFETY: a store into a local array of the register's size.
        unsafe { _mm256_storeu_pd(d.as_mut_ptr(), self.deepest) };
        d.into_iter().fold(f64::NEG_INFINITY, f64::max)
    }
}

/// [`pair_kernel::candidate_pairs`](super::pair_kernel::candidate_pairs) in AVX2: the same
/// candidates, the same springs, slots and calls in the same lane order, the same bits.
/// Instead of handing each lane's slots to a callback it stores them at their indices in
/// `out.slots` itself, and tells `out.placed` of the lane. It is [`head`] and then
/// [`Head::finish`]. (Running the next group's head before this group's finish, so that the
/// two chains overlap, was tried: 14 % more instructions and 14 % slower, `bench/HISTORY.md`.)
///
/// # Safety
/// The CPU has AVX2; `out.slots` is valid for writing `out.len` slots, and no other thread
/// touches the slots of these pairs while it runs.
#[target_feature(enable = "avx2")]
#[inline]
#[allow(clippy::too_many_arguments)]
pub unsafe fn candidate_pairs<F: FnMut(usize, bool)>(
    p: &Particles,
    params: impl ParamSource,
    pairs: &[[u32; 2]],
    statics: &[PairStatic],
    springs: &mut [Vector3<f64>],
    ks: &[usize; WIDE],
    count: usize,
    dt: f64,
    out: &mut Out<'_, F>,
) {
    let h = head(p, params, pairs, statics, ks, count, dt);
    // SAFETY: the caller's promises.
    unsafe { h.finish(springs, dt, out) }
}

/// A group's law up to its tangential spring: all that does not read or write the springs
/// (distance, normal, Hertz stiffness, damping, rolling).
#[derive(Clone, Copy)]
pub struct Head {
    ks: [usize; WIDE],
    count: usize,
    n: V,
    v_t: V,
    ri: D,
    rj: D,
    touches: D,
    overlap: D,
    sqrt_r_delta: D,
    m_eff: D,
    g_star: D,
    tangential_damping: D,
    limit: D,
    normal_force: D,
    rolling: V,
}

/// The head of the group `ks[..count]` (see [`candidate_pairs`]; lanes past `count` repeat
/// one of the group's pairs).
///
/// # Safety
/// The CPU has AVX2.
#[target_feature(enable = "avx2")]
#[inline]
pub fn head(
    p: &Particles,
    params: impl ParamSource,
    pairs: &[[u32; 2]],
    statics: &[PairStatic],
    ks: &[usize; WIDE],
    count: usize,
    dt: f64,
) -> Head {
    assert!((1..=WIDE).contains(&count), "1 to {WIDE} pairs");
    let statics = &statics[..pairs.len()];
    let np = p.len();
    let (ks, ij) = checked_group(pairs, ks, np);
    let (position, velocity, angular_velocity, radius) = (
        &p.position[..np],
        &p.velocity[..np],
        &p.angular_velocity[..np],
        &p.radius[..np],
    );
    let (i, j) = (|l: usize| ij[l][0], |l: usize| ij[l][1]);
    let (ii, jj): ([usize; WIDE], [usize; WIDE]) = (ij.map(|x| x[0]), ij.map(|x| x[1]));
    let gather = |a: &[Vector3<f64>], at: [usize; WIDE]| V::load(at.map(|k| &a[k]));
    let d = gather(position, ii).sub(gather(position, jj));
    let ri = lanes(|l| radius[i(l)]);
    let rj = lanes(|l| radius[j(l)]);
    let d2 = d.dot(d);
    let dist = sqrt(d2);
    let n = d.scale(div(splat(1.0), dist));
    let wi = gather(angular_velocity, ii);
    let wj = gather(angular_velocity, jj);
    let surface = wi.scale(ri).add(wj.scale(rj));
    let v_rel = gather(velocity, ii)
        .sub(gather(velocity, jj))
        .sub(surface.cross(n));
    let w_rel = wi.sub(wj);
    let sum = add(ri, rj);
    let touches = lt(d2, mul(sum, sum));
    let overlap = sub(sum, dist);
    let st: [&PairStatic; WIDE] = std::array::from_fn(|l| &statics[ks[l]]);
    let r_eff = lanes(|l| st[l].r_eff);
    let m_eff = lanes(|l| st[l].m_eff);
    let inv_inertia_sum = lanes(|l| st[l].inv_inertia_sum);
    let pp: [&PairParams; WIDE] = std::array::from_fn(|l| params.get(p, i(l), j(l)));
    let param = |f: fn(&PairParams) -> f64| lanes(|l| f(pp[l]));
    let coefficients = Coefficients {
        e_star: param(|q| q.e_star),
        alpha_n: param(|q| q.alpha_n),
        sliding_friction: param(|q| q.sliding_friction),
        rolling_coefficient: param(|q| q.rolling_coefficient),
        per_radius: param(|q| match q.rolling_unit {
            RollingUnit::Radius => -1.0,
            RollingUnit::Metres => 0.0,
        }),
        g_star: param(|q| q.g_star),
        tangential_damping: param(|q| q.tangential_damping),
    };
    let contact = Contact {
        n,
        v_rel,
        w_rel,
        overlap,
        r_eff,
        m_eff,
        inv_inertia_sum,
    };
    let law = law_head(&contact, &coefficients, dt);
    Head {
        ks,
        count,
        n,
        v_t: law.v_t,
        ri,
        rj,
        touches,
        overlap,
        sqrt_r_delta: law.sqrt_r_delta,
        m_eff,
        g_star: coefficients.g_star,
        tangential_damping: coefficients.tangential_damping,
        limit: law.limit,
        normal_force: law.normal_force,
        rolling: law.rolling,
    }
}

/// One group's contacts as the law takes them (`contact::ContactPoint` in lanes).
struct Contact {
    n: V,
    v_rel: V,
    w_rel: V,
    overlap: D,
    r_eff: D,
    m_eff: D,
    inv_inertia_sum: D,
}

/// One group's coefficients (`PairParams` in lanes; `per_radius` is -1 where the rolling
/// coefficient is per radius, 0 where it is in metres).
struct Coefficients {
    e_star: D,
    alpha_n: D,
    sliding_friction: D,
    rolling_coefficient: D,
    per_radius: D,
    g_star: D,
    tangential_damping: D,
}

/// What the law's first part hands to its spring part.
struct LawHead {
    v_t: V,
    sqrt_r_delta: D,
    limit: D,
    normal_force: D,
    rolling: V,
}

/// The law up to its tangential spring, for pairs and walls alike: `contact::resolve`'s
/// split of the relative velocity, `normal::hertz_normal` and `rolling::constant_torque`,
/// operation for operation.
#[target_feature(enable = "avx2")]
#[inline]
fn law_head(c: &Contact, k: &Coefficients, dt: f64) -> LawHead {
    let n = c.n;
    // contact::resolve
    let v_n = c.v_rel.dot(n);
    let v_t = c.v_rel.sub(n.scale(v_n));

    // normal::hertz_normal
    let zero = splat(0.0);
    let sqrt_r_delta = sqrt(mul(c.r_eff, c.overlap));
    let k_n = mul(mul(splat(4.0 / 3.0), k.e_star), sqrt_r_delta);
    let elastic = mul(k_n, c.overlap);
    let alpha = k.alpha_n;
    let damping = select(
        gt(alpha, zero),
        mul(mul(alpha, sqrt(mul(c.m_eff, k_n))), v_n),
        zero,
    );
    let normal_force = max_of_number(sub(elastic, damping), zero);
    let limit = mul(k.sliding_friction, normal_force);

    // rolling::constant_torque (rolling_arm: the coefficient, or it times r_eff)
    let coefficient = k.rolling_coefficient;
    let arm = select(
        lt(k.per_radius, zero),
        mul(coefficient, c.r_eff),
        coefficient,
    );
    let w_rel = c.w_rel;
    let w = sqrt(w_rel.dot(w_rel));
    let full = mul(arm, normal_force);
    let a = mul(splat(dt), c.inv_inertia_sum);
    let below_stop = lt(mul(full, a), w);
    let coef = neg(div(
        select(below_stop, full, splat(1.0)),
        select(below_stop, w, a),
    ));
    let rolls = and(ne(arm, zero), ne(w, zero));
    let rolling = w_rel.scale(coef).keep(rolls);
    LawHead {
        v_t,
        sqrt_r_delta,
        limit,
        normal_force,
        rolling,
    }
}

/// The law's results past its head, each zero in the lanes whose pair is apart.
struct Tail {
    spring: V,
    force: V,
    torque_i: V,
    torque_j: V,
}

/// The law's spring part (`tangential::spring_coulomb`) and the contact's force and torques
/// (`forces::pair_contact`) of the group `$head`, from the spring of the last step `$spring`:
/// a `Tail`. A macro, so that the pair and the wall kernels each have the code inline (as a
/// function called from both, the compiler left it out of line, and the pair stage ran 17 %
/// slower).
macro_rules! tail {
    ($head:expr, $spring:expr, $dt:expr) => {{
        let spring: V = $spring;
        let dt: f64 = $dt;
        let Head {
            n,
            v_t,
            ri,
            rj,
            touches,
            sqrt_r_delta,
            m_eff,
            g_star,
            tangential_damping: g,
            limit,
            normal_force,
            rolling,
            ..
        } = $head;
        let zero = splat(0.0);

        // tangential::spring_coulomb
        let s_n = spring.dot(n);
        let plen2 = sub(spring.dot(spring), mul(s_n, s_n));
        let c = div(mul(s_n, s_n), plen2);
        let one = splat(1.0);
        let series = add(one, mul(c, sub(splat(0.5), mul(splat(0.125), c))));
        let small = lt(c, splat(1e-5));
        // The root only when some lane uses it: one whose rotation is not small and is kept
        // (plen2 > 0). The normal turns little in a step, so most groups need none;
        // elsewhere a lane's scale multiplies a rotation that is zeroed: the same bits.
        let scale = if mask(gt(plen2, zero)) & !mask(small) & ((1 << WIDE) - 1) != 0 {
            select(small, series, sqrt(add(one, c)))
        } else {
            series
        };
        let rotated = spring.sub(n.scale(s_n)).scale(scale);
        let rotated = rotated.keep(gt(plen2, zero));
        let spring = V::select(ne(s_n, zero), rotated, spring);
        let spring = spring.add(v_t.scale(splat(dt)));
        let k_t = mul(mul(splat(8.0), g_star), sqrt_r_delta);
        let eta_t = if mask(gt(g, zero)) != 0 {
            select(gt(g, zero), mul(g, sqrt(mul(m_eff, k_t))), zero)
        } else {
            zero
        };
        let elastic_t = spring.scale(neg(k_t));
        let force = elastic_t.sub(v_t.scale(eta_t));
        let f2 = force.dot(force);
        let slide = gt(f2, mul(limit, limit));
        // The Coulomb cut in every group, without a branch: in a cascading bed some lane of
        // most groups slides, and a branch on it mispredicts (`bench --case plain`, paired:
        // 6 % faster without it; the selects give the same bits either way).
        let cut = div(limit, sqrt(f2));
        let limited = V::select(gt(f2, zero), force.scale(cut), force);
        let inv_k = div(splat(-1.0), k_t);
        let slipped = limited.add(v_t.scale(eta_t)).map(|x| mul(x, inv_k));
        let tangential = V::select(slide, limited, force);
        let spring = V::select(slide, slipped, spring);

        // forces::pair_contact
        let force = n.scale(normal_force).add(tangential);
        let lever = n.cross(tangential);
        let torque_i = rolling.sub(lever.scale(ri));
        let torque_j = rolling.map(|x| neg(x)).sub(lever.scale(rj));
        // An apart lane's values are not numbers: zeros instead (the lane kernel's selects).
        Tail {
            spring: spring.keep(touches),
            force: force.keep(touches),
            torque_i: torque_i.keep(touches),
            torque_j: torque_j.keep(touches),
        }
    }};
}

impl Head {
    /// The rest of the group's law: the tangential spring and the Coulomb cut, then its
    /// springs, slots and calls.
    ///
    /// # Safety
    /// As [`candidate_pairs`].
    #[target_feature(enable = "avx2")]
    #[inline]
    pub unsafe fn finish<F: FnMut(usize, bool)>(
        self,
        springs: &mut [Vector3<f64>],
        dt: f64,
        out: &mut Out<'_, F>,
    ) {
        let (ks, count, touches, overlap) = (self.ks, self.count, self.touches, self.overlap);
        let m = out.slot_of.len();
        let (springs, slot_of) = (&mut springs[..m], out.slot_of);
        for &k in &ks {
            assert!(k < m, "pair index out of range");
        }
        let spring = V::load(std::array::from_fn(|l| &springs[ks[l]]));
        let Tail {
            spring,
            force,
            torque_i,
            torque_j,
        } = tail!(self, spring, dt);
        let side_i = Slots::new(force, torque_i);
        let side_j = Slots::new(force.map(|x| neg(x)), torque_j);
        let spring_xy: [_; H] = std::array::from_fn(|h| xy_pairs(spring.x.0[h], spring.y.0[h]));
        let touching = mask(touches);
        for l in 0..WIDE {
            if l >= count {
                break;
            }
            let k = ks[l];
            let to = &mut springs[k];
            // SAFETY: `to` is one Vector3<f64>, three consecutive f64.
            unsafe {
                let at = to.as_mut_ptr();
                _mm_storeu_pd(at, half(spring_xy[l / 4], l % 4));
                *at.add(2) = lane(spring.z, l);
            }
            let [a, b] = slot_of[k].map(|s| s as usize);
            assert!(a < out.len && b < out.len, "slot index out of range");
            // SAFETY: in bounds (checked); the caller owns these pairs' slots.
            unsafe {
                side_i.store(l, out.slots.add(a));
                side_j.store(l, out.slots.add(b));
            }
            (out.placed)(k, touching & (1 << l) != 0);
        }
        // `maxpd` returns its second operand where either is NaN: a NaN overlap is dropped.
        out.deepest = _mm256_max_pd(overlap.0[0], out.deepest);
    }
}

/// Room for this many wall contacts in one [`WallLanes`] batch (a multiple of `WIDE`).
pub const WALL_BATCH: usize = 64;
const _: () = assert!(WALL_BATCH % WIDE == 0);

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
    /// The pair's coefficients, in the order of `Coefficients`.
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
/// so that four contacts load into lanes with one load per quantity. [`wall_laws`] runs the
/// law over the first `len` columns, four at a time, with the very operations of the scalar
/// law (`contact::resolve`, as the pair kernel), so each contact's results are bit-identical
/// to it.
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
        params: &PairParams,
        c: &crate::dem::contact::ContactPoint,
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
        q[E_STAR][k] = params.e_star;
        q[ALPHA_N][k] = params.alpha_n;
        q[SLIDING_FRICTION][k] = params.sliding_friction;
        q[ROLLING_COEFFICIENT][k] = params.rolling_coefficient;
        q[PER_RADIUS][k] = match params.rolling_unit {
            RollingUnit::Radius => -1.0,
            RollingUnit::Metres => 0.0,
        };
        q[G_STAR][k] = params.g_star;
        q[TANGENTIAL_DAMPING][k] = params.tangential_damping;
        self.len += 1;
    }

    /// Column `k` of the rows `row..row + 3` as a vector.
    #[inline(always)]
    pub fn vector(&self, row: usize, k: usize) -> Vector3<f64> {
        Vector3::new(self.q[row][k], self.q[row + 1][k], self.q[row + 2][k])
    }
}

/// The law over the batch's contacts, `WIDE` at a time: writes each one's force, torque, new
/// spring and overlap ratio into its column (`wall_row::FORCE`, `TORQUE`, `SPRING`, `RATIO`). The lanes of a last,
/// short group repeat its last contact.
///
/// # Safety
/// The CPU has AVX2.
#[target_feature(enable = "avx2")]
pub fn wall_laws(b: &mut WallLanes, dt: f64) {
    use wall_row::*;
    let len = b.len;
    if len == 0 {
        return;
    }
    // The short group's lanes: copies of its last contact (numbers, not stale columns).
    let end = len.next_multiple_of(WIDE);
    for row in b.q[..FORCE].iter_mut() {
        let last = row[len - 1];
        row[len..end].fill(last);
    }
    let q = &mut b.q;
    for g in (0..len).step_by(WIDE) {
        // SAFETY: g + WIDE <= end <= WALL_BATCH: four f64 of the row from g.
        let load =
            |row: &[f64; WALL_BATCH]| D([unsafe { _mm256_loadu_pd(row[g..g + WIDE].as_ptr()) }]);
        let vector = |r: usize| V {
            x: load(&q[r]),
            y: load(&q[r + 1]),
            z: load(&q[r + 2]),
        };
        let contact = Contact {
            n: vector(NORMAL),
            v_rel: vector(V_REL),
            w_rel: vector(W_REL),
            overlap: load(&q[OVERLAP]),
            r_eff: load(&q[R_EFF]),
            m_eff: load(&q[M_EFF]),
            inv_inertia_sum: load(&q[INV_INERTIA]),
        };
        let coefficients = Coefficients {
            e_star: load(&q[E_STAR]),
            alpha_n: load(&q[ALPHA_N]),
            sliding_friction: load(&q[SLIDING_FRICTION]),
            rolling_coefficient: load(&q[ROLLING_COEFFICIENT]),
            per_radius: load(&q[PER_RADIUS]),
            g_star: load(&q[G_STAR]),
            tangential_damping: load(&q[TANGENTIAL_DAMPING]),
        };
        let law = law_head(&contact, &coefficients, dt);
        // Every lane touches: all ones.
        let all = D([_mm256_castsi256_pd(_mm256_set1_epi64x(-1))]);
        let head = Head {
            ks: [0; WIDE],
            count: WIDE,
            n: contact.n,
            v_t: law.v_t,
            ri: contact.r_eff,
            rj: contact.r_eff,
            touches: all,
            overlap: splat(0.0),
            sqrt_r_delta: law.sqrt_r_delta,
            m_eff: contact.m_eff,
            g_star: coefficients.g_star,
            tangential_damping: coefficients.tangential_damping,
            limit: law.limit,
            normal_force: law.normal_force,
            rolling: law.rolling,
        };
        let tail = tail!(head, vector(SPRING), dt);
        let mut store = |r: usize, v: V| {
            for (a, d) in [v.x, v.y, v.z].into_iter().enumerate() {
                // SAFETY: as the loads.
                unsafe { _mm256_storeu_pd(q[r + a][g..g + WIDE].as_mut_ptr(), d.0[0]) };
            }
        };
        store(SPRING, tail.spring);
        store(FORCE, tail.force);
        store(TORQUE, tail.torque_i);
        let ratio = div(contact.overlap, contact.r_eff);
        // SAFETY: as the loads.
        unsafe { _mm256_storeu_pd(q[RATIO][g..g + WIDE].as_mut_ptr(), ratio.0[0]) };
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dem::pair_kernel::tests::{centred, table, uniform};
    use crate::dem::pair_kernel::{Uniform, candidate_pairs as lane_kernel};
    use rand_xoshiro::Xoshiro256PlusPlus;
    use rand_xoshiro::rand_core::{RngCore, SeedableRng};

    type Written = Vec<(usize, bool, u64)>;

    /// Random touching and apart pairs with random springs through both kernels: the same
    /// springs, slots and calls, bit for bit.
    #[test]
    fn the_avx2_kernel_gives_the_lane_kernels_bits() {
        if !std::arch::is_x86_feature_detected!("avx2") {
            eprintln!("no AVX2 on this CPU: nothing to compare");
            return;
        }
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
                let slot_of: Vec<[u32; 2]> = (0..pairs.len() as u32)
                    .map(|k| [2 * k + 1, 2 * k])
                    .collect();
                let count = 1 + round % LANES;
                let mut ks = [0usize; LANES];
                for l in 0..LANES {
                    ks[l] = if l < count {
                        (rng.next_u64() as usize) % pairs.len()
                    } else {
                        ks[count - 1]
                    };
                }
                if (1..count).any(|l| ks[..l].contains(&ks[l])) {
                    continue;
                }
                // The lane kernel, with the slots written where the pair stage writes them.
                let mut want_springs = springs.clone();
                let mut want_slots = vec![PairSlot::default(); 2 * pairs.len()];
                let mut want: Written = Vec::new();
                lane_kernel(
                    &p,
                    tab,
                    &pairs,
                    &statics,
                    &mut want_springs,
                    &ks,
                    count,
                    2e-5,
                    |k, t, a, b, overlap| {
                        want_slots[slot_of[k][0] as usize] = a;
                        want_slots[slot_of[k][1] as usize] = b;
                        want.push((k, t, overlap.to_bits()));
                    },
                );
                for uniform_params in [false, true] {
                    let mut got_springs = springs.clone();
                    let mut got_slots = vec![PairSlot::default(); 2 * pairs.len()];
                    let mut got: Vec<(usize, bool)> = Vec::new();
                    let mut out = Out {
                        slots: got_slots.as_mut_ptr(),
                        len: got_slots.len(),
                        slot_of: &slot_of,
                        placed: |k, t| got.push((k, t)),
                        // SAFETY: AVX2 checked above.
                        deepest: unsafe { _mm256_setzero_pd() },
                    };
                    // SAFETY: AVX2 checked above; `slots` is got_slots, alive and unshared.
                    unsafe {
                        if uniform_params {
                            let q = Uniform(tab.get(0, 0));
                            candidate_pairs(
                                &p,
                                q,
                                &pairs,
                                &statics,
                                &mut got_springs,
                                &ks,
                                count,
                                2e-5,
                                &mut out,
                            );
                        } else {
                            candidate_pairs(
                                &p,
                                tab,
                                &pairs,
                                &statics,
                                &mut got_springs,
                                &ks,
                                count,
                                2e-5,
                                &mut out,
                            );
                        }
                    }
                    // SAFETY: AVX2 checked above.
                    let got_deepest = unsafe { out.deepest() };
                    let what = format!("case {case} round {round} uniform {uniform_params}");
                    let want_deepest = want.iter().map(|w| f64::from_bits(w.2)).fold(0.0, f64::max);
                    assert_eq!(got_deepest, want_deepest, "{what}: deepest overlap");
                    let calls: Vec<(usize, bool)> = want.iter().map(|w| (w.0, w.1)).collect();
                    assert_eq!(got, calls, "{what}: calls");
                    for k in 0..pairs.len() {
                        assert_eq!(
                            got_springs[k].map(f64::to_bits),
                            want_springs[k].map(f64::to_bits),
                            "{what}: spring {k}"
                        );
                    }
                    for (s, (g, w)) in got_slots.iter().zip(&want_slots).enumerate() {
                        let bits = |x: &PairSlot| [x.force, x.torque].map(|v| v.map(f64::to_bits));
                        assert_eq!(bits(g), bits(w), "{what}: slot {s}");
                    }
                }
                groups += 1;
                apart += want.iter().filter(|w| !w.1).count();
                touching += want.iter().filter(|w| w.1).count();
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
    /// through `wall_laws` and through the scalar law: the same force, torque, spring and
    /// overlap ratio, bit for bit.
    #[test]
    fn the_wall_lanes_give_the_scalar_laws_bits() {
        use crate::dem::contact::{ContactPoint, resolve};
        if !std::arch::is_x86_feature_detected!("avx2") {
            eprintln!("no AVX2 on this CPU: nothing to compare");
            return;
        }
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
            // SAFETY: the CPU has AVX2 (checked above).
            unsafe { wall_laws(&mut batch, dt) };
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
