//! The stages of a time step that run in chunks on the threads of a `Team`, in the order
//! `World::step` calls them: `integrate` (opening half kick and drift), `pairs` (every
//! candidate pair's contact into its two slots), `gather` (per particle: its slots, walls,
//! gravity, closing half kick and blow-up guard). Chunk c of the pair and gather stages covers
//! the same particles, so a thread that keeps its share of chunks keeps its particles' data in
//! its own cache; every sum runs in the same order at any thread count.

pub mod gather;
pub mod integrate;
pub mod pairs;

/// Particles per chunk of the gather stage (and whose pairs make a chunk of the pair stage):
/// small enough that the threads of a team end together, large enough that taking a chunk
/// costs nothing.
pub const GATHER_CHUNK: usize = 64;

/// `a[lo..lo + len]`: one chunk's share of a per-particle array.
#[inline(always)]
fn part<T>(a: &[T], lo: usize, len: usize) -> &[T] {
    &a[lo..lo + len]
}
