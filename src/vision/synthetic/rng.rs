//! Seeded random draws for deterministic synthetic images and the rim detector's RANSAC.
//!
//! The generator is [`rand_xoshiro::SplitMix64`] (Steele, Lea, Flood 2014), seeded with
//! `seed_from_u64`, whose state is the seed itself: the same 64-bit sequence as the
//! hand-written SplitMix64 this replaced, so every synthetic image and detected rim is
//! unchanged. [`Draws`] adds the few distributions the callers need on top of its `next_u64`.

pub use rand_xoshiro::SplitMix64;
pub use rand_xoshiro::rand_core::{RngCore, SeedableRng};

/// Uniform, range, integer and normal draws from any 64-bit generator.
pub trait Draws: RngCore {
    /// Uniform in [0, 1), from the top 53 bits of `next_u64`.
    fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform in [lo, hi).
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }

    /// Uniform integer in 0..n (n > 0).
    fn below(&mut self, n: usize) -> usize {
        (self.uniform() * n as f64) as usize % n.max(1)
    }

    /// Standard normal deviate (Box-Muller).
    fn normal(&mut self) -> f64 {
        let u1 = self.uniform().max(1e-300);
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

impl<R: RngCore> Draws for R {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seed_same_sequence_and_sane_moments() {
        let (mut a, mut b) = (SplitMix64::seed_from_u64(7), SplitMix64::seed_from_u64(7));
        assert!((0..10).all(|_| a.next_u64() == b.next_u64()));
        let mut r = SplitMix64::seed_from_u64(1);
        let n = 20_000;
        let xs: Vec<f64> = (0..n).map(|_| r.normal()).collect();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        assert!(
            mean.abs() < 0.03 && (var - 1.0).abs() < 0.05,
            "{mean} {var}"
        );
        assert!((0..1000).all(|_| r.below(5) < 5));
    }

    #[test]
    fn the_sequence_is_the_hand_written_splitmix64_one() {
        // The first outputs of the reference splitmix64.c from state 0 (the replaced
        // hand-written generator's `new(0)`): images made before the switch stay the same.
        let mut r = SplitMix64::seed_from_u64(0);
        assert_eq!(r.next_u64(), 0xE220_A839_7B1D_CDAF);
        assert_eq!(r.next_u64(), 0x6E78_9E6A_A1B9_65F4);
        assert_eq!(r.next_u64(), 0x06C4_5D18_8009_454F);
    }
}
