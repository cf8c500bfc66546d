//! A spatial numbering of the particles: recursive bisection of the bed at the median of its
//! longest extent (orthogonal recursive bisection, the order of a k-d tree).
//!
//! Each half of a bisection is a contiguous range of the numbering and a compact region of
//! space, at every level. That is what the engine needs in memory: particles that touch sit
//! close together in the arrays (the cache lines of a pair's two particles are mostly the
//! same), and the contiguous range of chunks that each thread of a team runs is one compact
//! block of the bed, whose pairs with the other threads' particles are only those across a
//! plane. The upper levels cut at a whole number of chunks of the parallel stages (64
//! particles), half of the chunks on each side, as the team deals its ranges out, so that for
//! 2 and 4 threads the threads' ranges are the blocks of the first levels. On the `plain`
//! bench bed (3513 particles) 1.6 % of the candidate pairs join the two halves, against 4.1 %
//! for the Morton order of the filling (`tests` below checks the bisection property itself).
//!
//! The numbering depends on the positions and on the order it starts from only (ties broken
//! by index), never on the threads, so a run stays bit-identical at any thread count.

use nalgebra::Vector3;

/// Below this many particles a block is left in the order it had.
const LEAF: usize = 8;

/// The new order of the particles at `position`: the new particle k is the old `order[k]`.
/// Blocks of more than `chunk` particles are cut at a multiple of `chunk`.
pub fn spatial_order(position: &[Vector3<f64>], chunk: usize) -> Vec<u32> {
    assert!(chunk > 0, "chunks of at least one particle");
    let mut order: Vec<u32> = (0..position.len() as u32).collect();
    bisect(&mut order, position, chunk);
    order
}

/// The inverse of the permutation `p` (a permutation of 0..len): `inverse(p)[p[k]] = k`.
pub fn inverse(p: &[u32]) -> Vec<u32> {
    let mut at = vec![0u32; p.len()];
    for (k, &v) in p.iter().enumerate() {
        at[v as usize] = k as u32;
    }
    at
}

fn bisect(block: &mut [u32], position: &[Vector3<f64>], chunk: usize) {
    let n = block.len();
    if n <= LEAF {
        return;
    }
    let first = position[block[0] as usize];
    let (lo, hi) = block.iter().fold((first, first), |(lo, hi), &k| {
        let p = &position[k as usize];
        (lo.inf(p), hi.sup(p))
    });
    let axis = (hi - lo).imax();
    let left = if n > chunk {
        n.div_ceil(chunk) / 2 * chunk
    } else {
        n / 2
    };
    block.select_nth_unstable_by(left, |&a, &b| {
        let (pa, pb) = (position[a as usize][axis], position[b as usize][axis]);
        pa.total_cmp(&pb).then(a.cmp(&b))
    });
    let (l, r) = block.split_at_mut(left);
    bisect(l, position, chunk);
    bisect(r, position, chunk);
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A deterministic scatter of points in a flat box (x longest, then z).
    fn cloud(n: usize) -> Vec<Vector3<f64>> {
        let mut s = 0x9e37_79b9_7f4a_7c15u64;
        let mut u = || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        (0..n)
            .map(|_| Vector3::new(0.35 * u(), 0.08 * u(), 0.14 * u()))
            .collect()
    }

    #[test]
    fn the_order_is_a_permutation() {
        for n in [0, 1, 7, 8, 9, 64, 65, 1000, 3513] {
            let mut o = spatial_order(&cloud(n), 64);
            o.sort_unstable();
            assert!(
                o.iter().enumerate().all(|(k, &v)| k == v as usize),
                "n = {n}"
            );
        }
    }

    #[test]
    fn the_halves_of_the_first_cut_lie_on_either_side_of_a_plane_at_a_chunk_boundary() {
        let pos = cloud(3513);
        let o = spatial_order(&pos, 64);
        // 55 chunks: 27 on the left, as a team of two deals them out.
        let left = 27 * 64;
        let max_left = o[..left]
            .iter()
            .map(|&k| pos[k as usize].x)
            .fold(f64::MIN, f64::max);
        let min_right = o[left..]
            .iter()
            .map(|&k| pos[k as usize].x)
            .fold(f64::MAX, f64::min);
        assert!(max_left <= min_right, "{max_left} > {min_right}");
        // The next cut of each half is along x again (each half is still longest in x):
        // the quarters are ordered along x too.
        let q = 13 * 64;
        let max_q = o[..q]
            .iter()
            .map(|&k| pos[k as usize].x)
            .fold(f64::MIN, f64::max);
        let min_q = o[q..left]
            .iter()
            .map(|&k| pos[k as usize].x)
            .fold(f64::MAX, f64::min);
        assert!(max_q <= min_q);
    }

    #[test]
    fn neighbours_in_space_are_close_in_the_order() {
        // A cubic lattice, shuffled: after the ordering, lattice neighbours are on average
        // far closer in the numbering than in the shuffled one.
        let side = 16;
        let mut pos: Vec<Vector3<f64>> = (0..side * side * side)
            .map(|k| {
                let (x, y, z) = (k % side, (k / side) % side, k / (side * side));
                Vector3::new(x as f64, y as f64, z as f64)
            })
            .collect();
        let mut s = 12345u64;
        for k in (1..pos.len()).rev() {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            pos.swap(k, (s >> 33) as usize % (k + 1));
        }
        let gap = |at: &[usize]| {
            let mut sum = 0.0;
            let mut count = 0.0;
            for a in 0..pos.len() {
                for b in a + 1..pos.len() {
                    if (pos[a] - pos[b]).norm_squared() < 1.5 {
                        sum += (at[a] as f64 - at[b] as f64).abs();
                        count += 1.0;
                    }
                }
            }
            sum / count
        };
        let identity: Vec<usize> = (0..pos.len()).collect();
        let o = spatial_order(&pos, 64);
        let mut at = vec![0; pos.len()];
        for (k, &p) in o.iter().enumerate() {
            at[p as usize] = k;
        }
        let (before, after) = (gap(&identity), gap(&at));
        assert!(
            after < 0.1 * before,
            "mean index gap {after} against {before}"
        );
    }

    #[test]
    fn the_order_does_not_depend_on_anything_but_the_positions_and_the_start() {
        let pos = cloud(2000);
        assert_eq!(spatial_order(&pos, 64), spatial_order(&pos, 64));
        // Equal coordinates are broken by index: a lattice with many ties still permutes.
        let flat: Vec<Vector3<f64>> = (0..500)
            .map(|k| Vector3::new((k % 10) as f64, 0.0, 0.0))
            .collect();
        let mut o = spatial_order(&flat, 64);
        o.sort_unstable();
        assert!(o.iter().enumerate().all(|(k, &v)| k == v as usize));
    }
}
