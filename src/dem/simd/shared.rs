//! Arrays that the chunks of a team's stage write at once, each chunk into a part of its own.
//!
//! A stage hands its output arrays to [`Team::for_each_mut`] as [`Split`]s, moved in, so that
//! nothing else reaches them while it runs; the team runs each chunk index once and gives chunk
//! `c` part `c` of each. Every `Split` makes the parts of distinct chunks disjoint by its
//! construction, so no stage needs `unsafe`:
//!
//! - [`Chunks`]: chunk c gets items `c * size..(c + 1) * size` (cut to the array's end);
//! - [`ChunksAt`]: chunk c gets items `bounds[c]..bounds[c + 1]`, the bounds checked
//!   non-decreasing and within the array when it is made;
//! - [`Each`]: chunk c gets item c;
//! - [`SlotsAt`]: chunk c writes the slots of pairs `bounds[c]..bounds[c + 1]`, at their places
//!   in a [`SlotOrder`], which is a permutation of the slots by its construction: distinct
//!   pairs never share a slot.
//!
//! The pair stage's evaluation lists are written through a [`Placer`], whose places stay within
//! its list by its own checks.
//!
//! [`Team::for_each_mut`]: super::team::Team::for_each_mut

use std::marker::PhantomData;

use crate::dem::pair::PairSlot;

mod sealed {
    /// Only the types of this module are `Split`.
    pub trait Sealed {}
}

/// Arrays cut into one part per chunk of a stage, the parts of distinct chunks disjoint.
pub trait Split: sealed::Sealed + Sync {
    /// What one chunk gets.
    type Part;
    /// Part `c`.
    ///
    /// # Safety
    /// Each part is taken at most once (as [`Team::for_each_mut`] takes them): two parts of
    /// the same `c` would alias.
    ///
    /// [`Team::for_each_mut`]: super::team::Team::for_each_mut
    unsafe fn part(&self, c: usize) -> Self::Part;
}

/// Checks that `bounds` cut an array of `len` items into consecutive ranges: non-decreasing,
/// the last within the array (what makes the parts of [`ChunksAt`] and [`SlotsAt`] disjoint
/// and in bounds).
fn check_bounds(bounds: &[usize], len: usize) {
    assert!(
        bounds.windows(2).all(|w| w[0] <= w[1]),
        "chunk bounds must not decrease"
    );
    assert!(
        bounds.last().is_none_or(|&b| b <= len),
        "chunk bounds past the array's end"
    );
}

/// An array cut into chunks of `size` items (the last one shorter): chunk c gets
/// `c * size..(c + 1) * size`, cut to the array's end (empty past it).
pub struct Chunks<'a, T> {
    at: *mut T,
    len: usize,
    size: usize,
    _items: PhantomData<&'a mut [T]>,
}

impl<'a, T> Chunks<'a, T> {
    /// `a` in chunks of `size` (> 0) items.
    pub fn new(a: &'a mut [T], size: usize) -> Chunks<'a, T> {
        assert!(size > 0, "chunks of at least one item");
        Chunks {
            at: a.as_mut_ptr(),
            len: a.len(),
            size,
            _items: PhantomData,
        }
    }
}

// SAFETY: the array is shared out only as disjoint `&mut [T]` parts, one per chunk, each used
// on the thread that runs its chunk: as sending `&mut [T]` to that thread, which `T: Send`
// allows.
unsafe impl<T: Send> Sync for Chunks<'_, T> {}
impl<T> sealed::Sealed for Chunks<'_, T> {}

impl<'a, T: Send> Split for Chunks<'a, T> {
    type Part = &'a mut [T];
    #[inline(always)]
    unsafe fn part(&self, c: usize) -> &'a mut [T] {
        let lo = c.saturating_mul(self.size).min(self.len);
        let hi = lo.saturating_add(self.size).min(self.len);
        // SAFETY: lo <= hi <= len, within the array borrowed for 'a. The ranges of distinct c
        // are disjoint (consecutive multiples of `size`), and part c is taken once (the
        // caller's promise), so no other reference reaches these items.
        unsafe { std::slice::from_raw_parts_mut(self.at.add(lo), hi - lo) }
    }
}

/// An array cut at given bounds: chunk c gets `bounds[c]..bounds[c + 1]`.
pub struct ChunksAt<'a, T> {
    at: *mut T,
    bounds: &'a [usize],
    _items: PhantomData<&'a mut [T]>,
}

impl<'a, T> ChunksAt<'a, T> {
    /// `a` cut at `bounds` (non-decreasing, the last at most `a.len()`; checked): chunks
    /// `0..bounds.len() - 1`.
    pub fn new(a: &'a mut [T], bounds: &'a [usize]) -> ChunksAt<'a, T> {
        check_bounds(bounds, a.len());
        ChunksAt {
            at: a.as_mut_ptr(),
            bounds,
            _items: PhantomData,
        }
    }
}

// SAFETY: as for `Chunks`.
unsafe impl<T: Send> Sync for ChunksAt<'_, T> {}
impl<T> sealed::Sealed for ChunksAt<'_, T> {}

impl<'a, T: Send> Split for ChunksAt<'a, T> {
    type Part = &'a mut [T];
    #[inline(always)]
    unsafe fn part(&self, c: usize) -> &'a mut [T] {
        let (lo, hi) = (self.bounds[c], self.bounds[c + 1]);
        // SAFETY: lo <= hi <= len (the bounds were checked when made): within the array
        // borrowed for 'a. The ranges of distinct c are disjoint (non-decreasing bounds), and
        // part c is taken once (the caller's promise).
        unsafe { std::slice::from_raw_parts_mut(self.at.add(lo), hi - lo) }
    }
}

/// An array of one item per chunk: chunk c gets item c.
pub struct Each<'a, T> {
    at: *mut T,
    len: usize,
    _items: PhantomData<&'a mut [T]>,
}

impl<'a, T> Each<'a, T> {
    /// Item c of `a` for chunk c.
    pub fn new(a: &'a mut [T]) -> Each<'a, T> {
        Each {
            at: a.as_mut_ptr(),
            len: a.len(),
            _items: PhantomData,
        }
    }
}

// SAFETY: as for `Chunks`.
unsafe impl<T: Send> Sync for Each<'_, T> {}
impl<T> sealed::Sealed for Each<'_, T> {}

impl<'a, T: Send> Split for Each<'a, T> {
    type Part = &'a mut T;
    #[inline(always)]
    unsafe fn part(&self, c: usize) -> &'a mut T {
        assert!(c < self.len, "a chunk past the items");
        // SAFETY: in bounds (checked), item c is chunk c's alone, taken once (the caller's
        // promise).
        unsafe { &mut *self.at.add(c) }
    }
}

/// Several arrays, each cut its own way: chunk c gets part c of each.
macro_rules! split_tuple {
    ($($s:ident $k:tt),+) => {
        impl<$($s: Split),+> sealed::Sealed for ($($s,)+) {}
        impl<$($s: Split),+> Split for ($($s,)+) {
            type Part = ($($s::Part,)+);
            #[inline(always)]
            unsafe fn part(&self, c: usize) -> Self::Part {
                // SAFETY: part c of each, taken once as this one is (the caller's promise).
                unsafe { ($(self.$k.part(c),)+) }
            }
        }
    };
}
split_tuple!(A 0, B 1);
split_tuple!(A 0, B 1, C 2);
split_tuple!(A 0, B 1, C 2, D 3);
split_tuple!(A 0, B 1, C 2, D 3, E 4);
split_tuple!(A 0, B 1, C 2, D 3, E 4, F 5);

/// For each candidate pair, the two slots its sides write in the gather-ordered slot array,
/// sides i and j: a permutation of `0..2 * pairs`, so no two pair sides share a slot. Made
/// only by [`SlotOrder::gather`] (a permutation by construction) or [`SlotOrder::checked`].
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SlotOrder(Vec<[u32; 2]>);

impl SlotOrder {
    /// The gather order of `pairs` among `n` particles: particle p's sides get the slots
    /// `start[p]..start[p + 1]`, in pair order; fills `start` (n + 1 entries).
    /// (`next` is scratch.)
    pub fn gather(
        &mut self,
        pairs: &[[u32; 2]],
        n: usize,
        start: &mut Vec<u32>,
        next: &mut Vec<u32>,
    ) {
        assert!(
            2 * pairs.len() <= u32::MAX as usize,
            "too many pairs for u32 slots"
        );
        start.clear();
        start.resize(n + 1, 0);
        for &[i, j] in pairs {
            start[i as usize + 1] += 1;
            start[j as usize + 1] += 1;
        }
        for p in 0..n {
            start[p + 1] += start[p];
        }
        // Particle p's next free slot: it starts at start[p] and passes each of p's sides
        // once, so it ends at start[p + 1]: each slot of p's range goes to one side, and the
        // ranges of the particles tile 0..2 * pairs.
        next.clear();
        next.extend_from_slice(&start[..n]);
        self.0.clear();
        self.0.extend(pairs.iter().map(|&[i, j]| {
            let a = next[i as usize];
            next[i as usize] += 1;
            let b = next[j as usize];
            next[j as usize] += 1;
            [a, b]
        }));
        debug_assert!(is_permutation(&self.0), "the gather order is a permutation");
    }

    /// `sides` (per pair, the slots of sides i and j) if they are a permutation of
    /// `0..2 * sides.len()`, else `None`.
    pub fn checked(sides: Vec<[u32; 2]>) -> Option<SlotOrder> {
        is_permutation(&sides).then_some(SlotOrder(sides))
    }

    /// Slots in the array it orders (two per pair).
    pub fn slots(&self) -> usize {
        2 * self.0.len()
    }
}

impl std::ops::Deref for SlotOrder {
    type Target = [[u32; 2]];
    fn deref(&self) -> &[[u32; 2]] {
        &self.0
    }
}

/// Whether the sides hold every slot of `0..2 * sides.len()` once.
fn is_permutation(sides: &[[u32; 2]]) -> bool {
    let mut seen = vec![false; 2 * sides.len()];
    sides.iter().flatten().all(|&s| {
        let fresh = seen.get(s as usize) == Some(&false);
        if fresh {
            seen[s as usize] = true;
        }
        fresh
    })
}

/// The slots of a run of pairs, for writing: pair k's two sides at its places in a
/// [`SlotOrder`].
pub struct PairSlots<'a> {
    at: *mut PairSlot,
    order: &'a [[u32; 2]],
    _slots: PhantomData<&'a mut [PairSlot]>,
}

impl<'a> PairSlots<'a> {
    /// The slots of all pairs of `order` in `slots` (at least `order.slots()` of them).
    pub fn new(slots: &'a mut [PairSlot], order: &'a SlotOrder) -> PairSlots<'a> {
        assert!(slots.len() >= order.slots(), "fewer slots than pair sides");
        PairSlots {
            at: slots.as_mut_ptr(),
            order,
            _slots: PhantomData,
        }
    }

    /// Pairs in the run.
    #[inline(always)]
    pub fn len(&self) -> usize {
        self.order.len()
    }

    /// Whether the run has no pairs.
    #[inline(always)]
    pub fn is_empty(&self) -> bool {
        self.order.is_empty()
    }

    /// The slots of sides i and j of pair `k` of the run.
    #[inline(always)]
    pub fn sides(&mut self, k: usize) -> [&mut PairSlot; 2] {
        let [a, b] = self.order[k];
        // SAFETY: a and b are slots of the array (a `SlotOrder` holds slots below its
        // `slots()`, and the array has that many: checked when made), distinct, and pair k's
        // alone (a permutation): no other pair of this run or of another chunk's run writes
        // them; `&mut self` keeps these two the only references made from the run.
        unsafe { [&mut *self.at.add(a as usize), &mut *self.at.add(b as usize)] }
    }

    /// Writes pair `k`'s sides i and j.
    #[inline(always)]
    pub fn write(&mut self, k: usize, i: PairSlot, j: PairSlot) {
        let [a, b] = self.sides(k);
        *a = i;
        *b = j;
    }
}

/// A slot array written by the chunks of the pair stage: chunk c writes the slots of pairs
/// `bounds[c]..bounds[c + 1]`.
pub struct SlotsAt<'a> {
    at: *mut PairSlot,
    order: &'a SlotOrder,
    bounds: &'a [usize],
    _slots: PhantomData<&'a mut [PairSlot]>,
}

impl<'a> SlotsAt<'a> {
    /// The slots of `order`'s pairs in `slots` (at least `order.slots()`), cut at `bounds`
    /// (non-decreasing, the last at most the number of pairs; checked).
    pub fn new(
        slots: &'a mut [PairSlot],
        order: &'a SlotOrder,
        bounds: &'a [usize],
    ) -> SlotsAt<'a> {
        assert!(slots.len() >= order.slots(), "fewer slots than pair sides");
        check_bounds(bounds, order.len());
        SlotsAt {
            at: slots.as_mut_ptr(),
            order,
            bounds,
            _slots: PhantomData,
        }
    }
}

// SAFETY: chunks get the slots of disjoint runs of pairs, which a permutation maps to
// disjoint slots; as sending those slots' `&mut` to each chunk's thread (`PairSlot: Send`).
unsafe impl Sync for SlotsAt<'_> {}
impl sealed::Sealed for SlotsAt<'_> {}

impl<'a> Split for SlotsAt<'a> {
    type Part = PairSlots<'a>;
    #[inline(always)]
    unsafe fn part(&self, c: usize) -> PairSlots<'a> {
        PairSlots {
            at: self.at,
            order: &self.order[self.bounds[c]..self.bounds[c + 1]],
            _slots: PhantomData,
        }
    }
}

/// Where a pass of the pair stage puts each pair of a chunk in its new lists: touching pairs
/// from the front, apart ones from the back. Its places stay within the list: `front <= back
/// <= new.len()` always (back starts at the length and only falls, front only rises to it).
pub struct Placer<'a> {
    new: &'a mut [u32],
    front: usize,
    back: usize,
}

impl<'a> Placer<'a> {
    /// Places for every item of `new`.
    pub fn new(new: &'a mut [u32]) -> Placer<'a> {
        let back = new.len();
        Placer {
            new,
            front: 0,
            back,
        }
    }

    /// Touching pairs put so far (the length of the new first list).
    pub fn touching(&self) -> usize {
        self.front
    }

    /// Places left.
    pub fn room(&self) -> usize {
        self.back - self.front
    }

    /// Puts `pair` without branching on `touching`: it is written both at the front and at
    /// the back of the free places, and only its own end moves past it. One check of room per
    /// pair, which never fails (a pair put twice would fail it): a loop over a group's pairs
    /// instead would mispredict its exit once per group (callgrind: 0.7 million more on the
    /// `plain` digest run, 400 steps), and an unrolled one costs 40 more instructions per
    /// group.
    #[inline(always)]
    pub fn put(&mut self, pair: u32, touching: bool) {
        assert!(self.front < self.back, "a pair put twice");
        // SAFETY: front < back <= new.len() (just checked; back starts at the length and
        // only falls).
        unsafe {
            *self.new.get_unchecked_mut(self.front) = pair;
            *self.new.get_unchecked_mut(self.back - 1) = pair;
        }
        self.front += touching as usize;
        self.back -= !touching as usize;
    }

    /// Puts the pairs `block[b]` for each `b` of `apart`, in order, at the back (they are
    /// apart). Room for all of them is checked once.
    #[inline(always)]
    pub fn put_apart(&mut self, block: &[u32], apart: &[u16]) {
        assert!(apart.len() <= self.room(), "a pair put twice");
        for &b in apart {
            let pair = block[b as usize];
            self.back -= 1;
            // SAFETY: front <= back < new.len(): room for all of `apart` was checked, and each
            // put takes one place.
            unsafe { *self.new.get_unchecked_mut(self.back) = pair };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dem::simd::team::Team;

    fn pool(threads: usize) -> rayon::ThreadPool {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("pool")
    }

    /// Every item of every array is reached by its own chunk, once, on 1 to 3 threads.
    #[test]
    fn each_chunk_writes_its_own_parts_of_every_array() {
        for threads in [1, 2, 3] {
            let (n, size) = (103usize, 8);
            let chunks = n.div_ceil(size);
            let bounds: Vec<usize> = (0..=chunks).map(|c| (c * c).min(n)).collect();
            let (mut a, mut b, mut e) = (vec![0usize; n], vec![0usize; n], vec![0usize; chunks]);
            pool(threads).install(|| {
                Team::with(|team| {
                    let parts = (
                        Chunks::new(&mut a, size),
                        ChunksAt::new(&mut b, &bounds),
                        Each::new(&mut e),
                    );
                    team.for_each_mut(chunks, parts, |c, (a, b, e)| {
                        a.iter_mut().for_each(|x| *x += c + 1);
                        b.iter_mut().for_each(|x| *x += c + 1);
                        *e += c + 1;
                    });
                })
            });
            for k in 0..n {
                assert_eq!(a[k], k / size + 1, "{threads} threads: Chunks item {k}");
                let c = bounds.windows(2).position(|w| w[0] <= k && k < w[1]);
                assert_eq!(b[k], c.expect("covered") + 1, "ChunksAt item {k}");
            }
            assert!(e.iter().enumerate().all(|(c, &x)| x == c + 1), "{e:?}");
        }
    }

    #[test]
    #[should_panic(expected = "chunk bounds must not decrease")]
    fn decreasing_bounds_are_refused() {
        let mut a = [0u8; 10];
        let _ = ChunksAt::new(&mut a, &[0, 6, 4, 10]);
    }

    #[test]
    #[should_panic(expected = "chunk bounds past the array's end")]
    fn bounds_past_the_end_are_refused() {
        let mut a = [0u8; 10];
        let _ = ChunksAt::new(&mut a, &[0, 6, 11]);
    }

    #[test]
    fn a_slot_order_is_a_permutation_or_refused() {
        assert!(SlotOrder::checked(vec![[1, 0], [3, 2]]).is_some());
        assert!(
            SlotOrder::checked(vec![[1, 0], [1, 2]]).is_none(),
            "a slot twice"
        );
        assert!(
            SlotOrder::checked(vec![[1, 0], [3, 4]]).is_none(),
            "past the slots"
        );
        // The gather order: particle p's sides in slots start[p]..start[p + 1], in pair order.
        let pairs = [[0, 1], [0, 3], [1, 2], [2, 3], [1, 1]];
        let (mut order, mut start, mut next) = (SlotOrder::default(), Vec::new(), Vec::new());
        order.gather(&pairs, 4, &mut start, &mut next);
        assert_eq!(start, [0, 2, 6, 8, 10]);
        assert_eq!(&order[..], [[0, 2], [1, 8], [3, 6], [7, 9], [4, 5]]);
        assert!(SlotOrder::checked(order.to_vec()).is_some());
    }

    /// Chunks write the slots of their own pairs, wherever the order puts them.
    #[test]
    fn each_chunk_writes_the_slots_of_its_pairs() {
        let order = SlotOrder::checked((0..40).map(|k| [79 - 2 * k, 2 * k]).collect()).unwrap();
        let bounds = [0, 7, 7, 25, 40];
        let mut slots = vec![PairSlot::default(); 80];
        pool(2).install(|| {
            Team::with(|team| {
                let parts = SlotsAt::new(&mut slots, &order, &bounds);
                team.for_each_mut(4, parts, |c, mut out| {
                    for k in 0..out.len() {
                        let pair = (bounds[c] + k) as f64;
                        let side = |s: f64| PairSlot {
                            force: nalgebra::Vector3::new(pair, s, c as f64),
                            torque: nalgebra::Vector3::zeros(),
                        };
                        out.write(k, side(0.0), side(1.0));
                    }
                });
            })
        });
        for (k, &[a, b]) in order.iter().enumerate() {
            assert_eq!(slots[a as usize].force.x, k as f64);
            assert_eq!(slots[a as usize].force.y, 0.0);
            assert_eq!(slots[b as usize].force.x, k as f64);
            assert_eq!(slots[b as usize].force.y, 1.0);
        }
    }

    #[test]
    fn the_placer_fills_the_list_from_both_ends() {
        let mut new = [u32::MAX; 9];
        let mut place = Placer::new(&mut new);
        place.put_apart(&[10, 11, 12, 13], &[3, 1]);
        for (pair, touching) in [(20, true), (21, false), (22, true), (23, false)] {
            place.put(pair, touching);
        }
        for (pair, touching) in [(30, false), (31, true), (32, true)] {
            place.put(pair, touching);
        }
        assert_eq!(place.room(), 0);
        assert_eq!(place.touching(), 4);
        assert_eq!(new, [20, 22, 31, 32, 30, 23, 21, 11, 13]);
    }

    #[test]
    #[should_panic(expected = "a pair put twice")]
    fn the_placer_refuses_more_pairs_than_places() {
        let mut new = [0u32; 3];
        let mut place = Placer::new(&mut new);
        place.put_apart(&[1, 2], &[0, 1]);
        place.put(3, true);
        place.put(4, false);
    }
}
