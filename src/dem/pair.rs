//! What the pair law reads and writes, shared by the kernels (`simd`) and the stages
//! (`stage`): a pair side's slot and the writer of the slot array, where the pair parameters
//! come from, and the checked indices of a group of pairs.

use nalgebra::Vector3;

use super::material::{PairParams, PairTable};
use super::particles::Particles;

/// One side of one pair's result for one step, stored where its particle reads it.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[repr(C)]
pub struct PairSlot {
    /// Force on the particle, N.
    pub force: Vector3<f64>,
    /// Torque on the particle, N m.
    pub torque: Vector3<f64>,
}

/// The gather-ordered slot array shared by the pair stage's chunks for writing.
pub struct SlotWriter(*mut PairSlot, usize);

// SAFETY: chunks write disjoint slots only (`Neighbours::slot_of` is a permutation), and
// nothing reads the array until the whole stage has finished.
unsafe impl Sync for SlotWriter {}

impl SlotWriter {
    /// A writer of `slots`, which nothing else touches while it lives.
    pub fn new(slots: &mut [PairSlot]) -> SlotWriter {
        SlotWriter(slots.as_mut_ptr(), slots.len())
    }

    /// The slot `index`, checked in bounds, for one pair side to write.
    #[inline(always)]
    pub fn at(&self, index: u32) -> *mut PairSlot {
        let index = index as usize;
        assert!(index < self.1, "slot index out of range");
        // SAFETY: in bounds (checked).
        unsafe { self.0.add(index) }
    }

    /// Writes slot `index` (each index is written by exactly one pair side).
    #[inline(always)]
    pub fn write(&self, index: u32, slot: PairSlot) {
        // SAFETY: a valid slot (`at`), written by this pair side alone.
        unsafe { self.at(index).write(slot) }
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
/// instructions per particle-timestep).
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
