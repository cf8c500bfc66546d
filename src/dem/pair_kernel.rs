//! The particle–particle contact law over `LANES` touching pairs at once.
//!
//! The law of `contact::resolve` is one long chain of square roots and divisions (distance,
//! normal, sqrt(R* delta), the damping sqrt(m* k_n), the Coulomb and rolling normalisations);
//! one contact at a time the core waits on that chain. Here every quantity is an array of
//! `LANES` contacts and every operation runs lane by lane, so the compiler issues the lanes'
//! roots and divisions together (as SIMD where the target has it) and the chains overlap.
//!
//! The operations, their order and their operands are exactly those of `forces::pair_contact`
//! through `contact::resolve`; a branch there is a select of both computed sides here. The
//! results are therefore bit-identical to the one-contact law (tested below on random
//! contacts, and by `examples/engine_digest.rs` on the whole drum).

use nalgebra::Vector3;

use super::forces::PairSlot;
use super::material::{PairParams, PairTable};
use super::neighbours::PairStatic;
use super::particles::Particles;

/// Contacts per kernel call.
pub const LANES: usize = 4;

type L = [f64; LANES];

#[inline(always)]
fn lanes(f: impl FnMut(usize) -> f64) -> L {
    std::array::from_fn(f)
}

#[inline(always)]
fn zip(a: &L, b: &L, f: impl Fn(f64, f64) -> f64) -> L {
    lanes(|l| f(a[l], b[l]))
}

#[inline(always)]
fn mul(a: &L, b: &L) -> L {
    zip(a, b, |x, y| x * y)
}

#[inline(always)]
fn sqrt(a: &L) -> L {
    lanes(|l| a[l].sqrt())
}

/// `LANES` 3-vectors, component arrays.
#[derive(Clone, Copy)]
struct V {
    x: L,
    y: L,
    z: L,
}

impl V {
    #[inline(always)]
    fn load(f: impl Fn(usize) -> Vector3<f64>) -> V {
        let v: [Vector3<f64>; LANES] = std::array::from_fn(f);
        V {
            x: lanes(|l| v[l].x),
            y: lanes(|l| v[l].y),
            z: lanes(|l| v[l].z),
        }
    }

    #[inline(always)]
    fn get(&self, l: usize) -> Vector3<f64> {
        Vector3::new(self.x[l], self.y[l], self.z[l])
    }

    #[inline(always)]
    fn map(&self, f: impl Fn(f64, usize) -> f64) -> V {
        V {
            x: lanes(|l| f(self.x[l], l)),
            y: lanes(|l| f(self.y[l], l)),
            z: lanes(|l| f(self.z[l], l)),
        }
    }

    #[inline(always)]
    fn zip(&self, o: &V, f: impl Fn(f64, f64, usize) -> f64) -> V {
        V {
            x: lanes(|l| f(self.x[l], o.x[l], l)),
            y: lanes(|l| f(self.y[l], o.y[l], l)),
            z: lanes(|l| f(self.z[l], o.z[l], l)),
        }
    }

    #[inline(always)]
    fn add(&self, o: &V) -> V {
        self.zip(o, |a, b, _| a + b)
    }

    #[inline(always)]
    fn sub(&self, o: &V) -> V {
        self.zip(o, |a, b, _| a - b)
    }

    /// Component times a per-lane scalar (nalgebra's `v * s`).
    #[inline(always)]
    fn scale(&self, s: &L) -> V {
        self.map(|a, l| a * s[l])
    }

    /// nalgebra's 3-vector dot: (x x' + y y') + z z'.
    #[inline(always)]
    fn dot(&self, o: &V) -> L {
        lanes(|l| self.x[l] * o.x[l] + self.y[l] * o.y[l] + self.z[l] * o.z[l])
    }

    #[inline(always)]
    fn cross(&self, b: &V) -> V {
        V {
            x: lanes(|l| self.y[l] * b.z[l] - self.z[l] * b.y[l]),
            y: lanes(|l| self.z[l] * b.x[l] - self.x[l] * b.z[l]),
            z: lanes(|l| self.x[l] * b.y[l] - self.y[l] * b.x[l]),
        }
    }

    /// Per lane: `a` where `m`, else `b`.
    #[inline(always)]
    fn select(m: impl Fn(usize) -> bool, a: &V, b: &V) -> V {
        a.zip(b, |x, y, l| if m(l) { x } else { y })
    }
}

/// Where a contact's pair parameters come from.
pub trait ParamSource: Copy {
    /// Parameters of the pair of particles (i, j).
    fn get(&self, p: &Particles, i: usize, j: usize) -> &PairParams;
}

/// Looked up per pair from the particles' materials.
impl ParamSource for &PairTable {
    #[inline(always)]
    fn get(&self, p: &Particles, i: usize, j: usize) -> &PairParams {
        PairTable::get(self, p.material[i] as usize, p.material[j] as usize)
    }
}

/// The same for every pair: all particles are of one material (the usual drum). The kernel
/// then loads each coefficient once for all lanes instead of once per lane.
#[derive(Clone, Copy)]
pub struct Uniform<'a>(pub &'a PairParams);

impl ParamSource for Uniform<'_> {
    #[inline(always)]
    fn get(&self, _: &Particles, _: usize, _: usize) -> &PairParams {
        self.0
    }
}

/// The one material all particles share, if they do.
pub fn single_material(p: &Particles) -> Option<u16> {
    match p.material.split_first() {
        Some((&m, rest)) if rest.iter().all(|&x| x == m) => Some(m),
        _ => None,
    }
}

/// The source for particles whose shared material is `single` (`single_material`): `Uniform`
/// when there is one, else the table.
pub fn param_source(single: Option<u16>, table: &PairTable) -> Result<Uniform<'_>, &PairTable> {
    match single {
        Some(m) => Ok(Uniform(table.get(m as usize, m as usize))),
        None => Err(table),
    }
}

/// The group of pairs `ks` (indices into `pairs`) and their particles `(i, j)`, each index
/// checked once here against `pairs.len()` and `np` particles, so that the kernels' accesses
/// to arrays cut to those lengths need no further bounds checks (callgrind: 1260 -> 1170
/// instructions per particle-timestep with the same in `forces::PairChunk::run`).
#[inline(always)]
pub(crate) fn checked_group<const N: usize>(
    pairs: &[[u32; 2]],
    ks: &[usize; N],
    np: usize,
) -> ([usize; N], [[usize; 2]; N]) {
    let m = pairs.len();
    let ks: [usize; N] = std::array::from_fn(|l| {
        assert!(ks[l] < m, "pair index out of range");
        ks[l]
    });
    let ij = std::array::from_fn(|l| {
        let [i, j] = pairs[ks[l]];
        let (i, j) = (i as usize, j as usize);
        assert!(i < np && j < np, "particle index out of range");
        [i, j]
    });
    (ks, ij)
}

/// Runs the contact law for the candidate pairs `ks[..count]` (indices into `pairs`, `statics`
/// and `springs`; `count <= LANES`, the lanes past it repeat lane 0 and are dropped). A pair
/// touches when its centres are closer than the sum of its radii (the test of
/// `forces::sort_block`, on the same operands). A touching pair's spring is updated and its
/// two slots and its overlap (m) go to `write(k, true, slot_i, slot_j, overlap)`; an apart
/// pair's spring is set to zero and it calls `write(k, false, zero slot, zero slot, negative
/// overlap)`.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub fn candidate_pairs(
    p: &Particles,
    params: impl ParamSource,
    pairs: &[[u32; 2]],
    statics: &[PairStatic],
    springs: &mut [Vector3<f64>],
    ks: &[usize; LANES],
    count: usize,
    dt: f64,
    mut write: impl FnMut(usize, bool, PairSlot, PairSlot, f64),
) {
    debug_assert!((1..=LANES).contains(&count));
    // Every index is checked once (`checked_group`), against arrays cut to one common length.
    let m = pairs.len();
    let (statics, springs) = (&statics[..m], &mut springs[..m]);
    let np = p.len();
    let (ks, ij) = checked_group(pairs, ks, np);
    let (position, velocity, angular_velocity, radius) = (
        &p.position[..np],
        &p.velocity[..np],
        &p.angular_velocity[..np],
        &p.radius[..np],
    );
    let (i, j) = (|l: usize| ij[l][0], |l: usize| ij[l][1]);
    let d = V::load(|l| position[i(l)]).sub(&V::load(|l| position[j(l)]));
    let ri = lanes(|l| radius[i(l)]);
    let rj = lanes(|l| radius[j(l)]);
    let d2 = d.dot(&d);
    let dist = sqrt(&d2);
    let n = d.scale(&lanes(|l| 1.0 / dist[l]));
    let wi = V::load(|l| angular_velocity[i(l)]);
    let wj = V::load(|l| angular_velocity[j(l)]);
    let surface = wi.scale(&ri).add(&wj.scale(&rj));
    let v_rel = V::load(|l| velocity[i(l)])
        .sub(&V::load(|l| velocity[j(l)]))
        .sub(&surface.cross(&n));
    let w_rel = wi.sub(&wj);
    let sum = zip(&ri, &rj, |a, b| a + b);
    let touches: [bool; LANES] = std::array::from_fn(|l| d2[l] < sum[l] * sum[l]);
    let overlap = zip(&sum, &dist, |s, d| s - d);
    let st: [&PairStatic; LANES] = std::array::from_fn(|l| &statics[ks[l]]);
    let r_eff = lanes(|l| st[l].r_eff);
    let m_eff = lanes(|l| st[l].m_eff);
    let inv_inertia_sum = lanes(|l| st[l].inv_inertia_sum);
    let pp: [_; LANES] = std::array::from_fn(|l| params.get(p, i(l), j(l)));

    // contact::resolve
    let v_n = v_rel.dot(&n);
    let v_t = v_rel.sub(&n.scale(&v_n));

    // normal::hertz_normal
    let sqrt_r_delta = sqrt(&mul(&r_eff, &overlap));
    let k_n = lanes(|l| (4.0 / 3.0) * pp[l].e_star * sqrt_r_delta[l]);
    let elastic = mul(&k_n, &overlap);
    let damping = lanes(|l| {
        let a = pp[l].alpha_n;
        let on = a * (m_eff[l] * k_n[l]).sqrt() * v_n[l];
        if a > 0.0 { on } else { 0.0 }
    });
    let normal_force = zip(&elastic, &damping, |e, d| (e - d).max(0.0));

    // tangential::spring_coulomb
    let spring = V::load(|l| springs[ks[l]]);
    let s_n = spring.dot(&n);
    let plen2 = zip(&spring.dot(&spring), &s_n, |s2, sn| s2 - sn * sn);
    let scale = lanes(|l| {
        let c = s_n[l] * s_n[l] / plen2[l];
        let series = 1.0 + c * (0.5 - 0.125 * c);
        let root = (1.0 + c).sqrt();
        if c < 1e-5 { series } else { root }
    });
    let rotated = spring.sub(&n.scale(&s_n)).scale(&scale);
    let rotated = rotated.map(|x, l| if plen2[l] > 0.0 { x } else { 0.0 });
    let spring = V::select(|l| s_n[l] != 0.0, &rotated, &spring);
    let spring = spring.add(&v_t.scale(&[dt; LANES]));
    let k_t = lanes(|l| 8.0 * pp[l].g_star * sqrt_r_delta[l]);
    // Without tangential damping (the usual case) every lane's eta_t is 0 and its root is
    // not needed: a branch, not a select, skips it (the same values either way).
    let eta_t = if pp.iter().any(|q| q.tangential_damping > 0.0) {
        lanes(|l| {
            let g = pp[l].tangential_damping;
            let on = g * (m_eff[l] * k_t[l]).sqrt();
            if g > 0.0 { on } else { 0.0 }
        })
    } else {
        [0.0; LANES]
    };
    let elastic_t = spring.scale(&lanes(|l| -k_t[l]));
    let force = elastic_t.sub(&v_t.scale(&eta_t));
    let limit = lanes(|l| pp[l].sliding_friction * normal_force[l]);
    let f2 = force.dot(&force);
    let slide = |l: usize| f2[l] > limit[l] * limit[l];
    // The Coulomb cut (a root and two divisions) only when some lane slides; otherwise both
    // selects below would take the elastic side in every lane anyway.
    let (tangential, spring) = if (0..LANES).any(slide) {
        let cut = lanes(|l| limit[l] / f2[l].sqrt());
        let limited = force.map(|x, l| if f2[l] > 0.0 { x * cut[l] } else { x });
        let inv_k = lanes(|l| -1.0 / k_t[l]);
        let slipped = limited.add(&v_t.scale(&eta_t)).map(|x, l| x * inv_k[l]);
        (
            V::select(slide, &limited, &force),
            V::select(slide, &slipped, &spring),
        )
    } else {
        (force, spring)
    };

    // rolling::constant_torque
    let arm = lanes(|l| pp[l].rolling_arm(r_eff[l]));
    let w = sqrt(&w_rel.dot(&w_rel));
    let coef = lanes(|l| {
        let full = arm[l] * normal_force[l];
        let a = dt * inv_inertia_sum[l];
        let (size, over) = if full * a < w[l] {
            (full, w[l])
        } else {
            (1.0, a)
        };
        -(size / over)
    });
    let rolls = |l: usize| arm[l] != 0.0 && w[l] != 0.0;
    let rolling = w_rel.map(|x, l| if rolls(l) { x * coef[l] } else { 0.0 });

    // forces::pair_contact
    let force = n.scale(&normal_force).add(&tangential);
    let lever = n.cross(&tangential);
    let torque_i = rolling.sub(&lever.scale(&ri));
    let torque_j = rolling.map(|x, _| -x).sub(&lever.scale(&rj));
    // An apart lane's values are not numbers: zeros instead, by selects (not branches).
    let zero = V {
        x: [0.0; LANES],
        y: [0.0; LANES],
        z: [0.0; LANES],
    };
    let on = |l: usize| touches[l];
    let (spring, force) = (V::select(on, &spring, &zero), V::select(on, &force, &zero));
    let torque_i = V::select(on, &torque_i, &zero);
    let torque_j = V::select(on, &torque_j, &zero);
    for l in 0..count {
        springs[ks[l]] = spring.get(l);
        let f = force.get(l);
        write(
            ks[l],
            touches[l],
            PairSlot {
                force: f,
                torque: torque_i.get(l),
            },
            PairSlot {
                force: -f,
                torque: torque_j.get(l),
            },
            overlap[l],
        );
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::dem::contact::{ContactPoint, resolve};
    use crate::dem::forces::pair_overlap;
    use crate::dem::material::{Interaction, Material, Rolling, RollingUnit};
    use rand_xoshiro::Xoshiro256PlusPlus;
    use rand_xoshiro::rand_core::{RngCore, SeedableRng};

    /// Uniform in [0, 1).
    pub(crate) fn uniform(rng: &mut Xoshiro256PlusPlus) -> f64 {
        (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform in [-0.5, 0.5)^3.
    pub(crate) fn centred(rng: &mut Xoshiro256PlusPlus) -> Vector3<f64> {
        Vector3::new(uniform(rng), uniform(rng), uniform(rng)) - Vector3::repeat(0.5)
    }

    /// The one-contact law, as the engine ran it before the lane kernel.
    fn one_contact(
        p: &Particles,
        table: &PairTable,
        i: usize,
        j: usize,
        st: &PairStatic,
        spring: &mut Vector3<f64>,
        dt: f64,
    ) -> (PairSlot, PairSlot, f64) {
        let d = p.position[i] - p.position[j];
        let (ri, rj) = (p.radius[i], p.radius[j]);
        let dist = d.norm_squared().sqrt();
        let n = d * (1.0 / dist);
        let (wi, wj) = (p.angular_velocity[i], p.angular_velocity[j]);
        let c = ContactPoint {
            normal: n,
            overlap: ri + rj - dist,
            r_eff: st.r_eff,
            m_eff: st.m_eff,
            inv_inertia_sum: st.inv_inertia_sum,
            v_rel: p.velocity[i] - p.velocity[j] - (wi * ri + wj * rj).cross(&n),
            w_rel: wi - wj,
        };
        let params = table.get(p.material[i] as usize, p.material[j] as usize);
        let f = resolve(params, &c, spring, dt);
        let lever = n.cross(&f.tangential);
        (
            PairSlot {
                force: f.force,
                torque: f.rolling - lever * ri,
            },
            PairSlot {
                force: -f.force,
                torque: -f.rolling - lever * rj,
            },
            pair_overlap(p, i, j),
        )
    }

    fn bits(s: &PairSlot) -> Vec<u64> {
        s.force
            .iter()
            .chain(s.torque.iter())
            .map(|x| x.to_bits())
            .collect()
    }

    /// One material (700 kg/m^3, 1e7 Pa) with the given pair coefficients (rolling in m).
    pub(crate) fn table(mu: f64, rolling: f64, damping: f64) -> PairTable {
        let m = Material {
            name: "m".into(),
            density: 700.0,
            youngs_modulus: 1e7,
            poisson_ratio: 0.3,
        };
        let i = Interaction {
            restitution: 0.5,
            sliding_friction: mu,
            rolling: Rolling {
                coefficient: rolling,
                unit: RollingUnit::Metres,
            },
            tangential_damping: damping,
        };
        PairTable::new(vec![m], &[(0, 0, i)]).expect("valid table")
    }

    #[test]
    fn lanes_reproduce_the_one_contact_law_bit_for_bit() {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(7);
        // Sticking and sliding springs, rolling on and off, damping on and off, a spring
        // exactly in the tangent plane and a zero spring; the last table's friction is so
        // high that no lane slides (the kernel then skips the Coulomb cut).
        for (case, tab) in [
            table(0.4, 5e-5, 0.0),
            table(0.05, 0.0, 0.0),
            table(0.6, 2e-4, 0.3),
            table(1e3, 5e-5, 0.0),
        ]
        .iter()
        .enumerate()
        {
            let mut p = Particles::default();
            for _ in 0..2 * LANES {
                let x = centred(&mut rng) * 0.004;
                let r = 0.004 + 0.001 * uniform(&mut rng);
                p.push(tab, 0, r, x);
            }
            for i in 0..p.len() {
                p.velocity[i] = centred(&mut rng);
                if i % 3 != 0 {
                    p.angular_velocity[i] = centred(&mut rng) * 40.0;
                }
            }
            let pairs: Vec<[u32; 2]> = (0..LANES as u32).map(|l| [2 * l, 2 * l + 1]).collect();
            let statics: Vec<PairStatic> = pairs
                .iter()
                .map(|&[i, j]| PairStatic::new(&p, i as usize, j as usize))
                .collect();
            let springs: Vec<Vector3<f64>> = (0..LANES)
                .map(|l| match l {
                    0 => Vector3::zeros(),
                    1 => {
                        // In the tangent plane already: no rotation.
                        let n = (p.position[2] - p.position[3]).normalize();
                        let s = centred(&mut rng);
                        (s - n * s.dot(&n)) * 1e-4
                    }
                    _ => centred(&mut rng) * 1e-4,
                })
                .collect();
            // Also with one lane's pair pulled apart: that lane reports it, with zeros.
            for (count, apart) in (1..=LANES).map(|c| (c, None)).chain([(LANES, Some(1))]) {
                let mut p = p.clone();
                if let Some(l) = apart {
                    p.position[2 * l + 1].x += 0.05;
                }
                let mut lane_springs = springs.clone();
                let mut got = vec![None; LANES];
                let ks: [usize; LANES] = std::array::from_fn(|l| if l < count { l } else { 0 });
                candidate_pairs(
                    &p,
                    tab,
                    &pairs,
                    &statics,
                    &mut lane_springs,
                    &ks,
                    count,
                    2e-5,
                    |k, touching, a, b, overlap| got[k] = Some((touching, a, b, overlap)),
                );
                for l in 0..LANES {
                    let mut s = springs[l];
                    let (a, b, overlap) =
                        one_contact(&p, tab, 2 * l, 2 * l + 1, &statics[l], &mut s, 2e-5);
                    if apart == Some(l) {
                        let (touching, ga, gb, got_overlap) = got[l].expect("written");
                        assert!(!touching && got_overlap < 0.0, "case {case} lane {l} apart");
                        assert_eq!((ga, gb), (PairSlot::default(), PairSlot::default()));
                        assert_eq!(
                            lane_springs[l],
                            Vector3::zeros(),
                            "an apart spring is reset"
                        );
                    } else if l < count {
                        let (touching, ga, gb, got_overlap) = got[l].expect("written");
                        assert!(touching && overlap > 0.0, "case {case} lane {l} touches");
                        assert_eq!(got_overlap.to_bits(), overlap.to_bits(), "overlap");
                        assert_eq!(bits(&ga), bits(&a), "case {case} lane {l} side i");
                        assert_eq!(bits(&gb), bits(&b), "case {case} lane {l} side j");
                        assert_eq!(lane_springs[l].map(f64::to_bits), s.map(f64::to_bits));
                    } else {
                        assert!(got[l].is_none());
                        assert_eq!(lane_springs[l], springs[l], "padding lanes write nothing");
                    }
                }
            }
        }
    }
}
