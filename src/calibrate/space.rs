//! The search space: fitted parameters mapped to the unit cube (log space for rolling friction),
//! and the space-filling initial design.

use rand_xoshiro::Xoshiro256PlusPlus;
use rand_xoshiro::rand_core::{RngCore, SeedableRng};

use crate::config::calibration::FittedParameter;
use crate::config::material::MaterialFile;

/// Unit-cube coordinates <-> parameter values.
#[derive(Clone, Debug)]
pub struct Space {
    /// The parameters, one per coordinate.
    pub parameters: Vec<FittedParameter>,
}

/// Rounds to 6 significant digits: parameter vectors closer than that are the same simulation
/// (and the same entry of the evaluation store).
pub fn round_sig(x: f64) -> f64 {
    if x == 0.0 || !x.is_finite() {
        return x;
    }
    let e = x.abs().log10().floor() as i32 - 5;
    let s = 10f64.powi(-e);
    (x * s).round() / s
}

impl Space {
    /// The parameters' names, one per coordinate.
    pub fn names(&self) -> Vec<String> {
        self.parameters
            .iter()
            .map(|p| p.parameter.name().to_string())
            .collect()
    }

    /// Number of coordinates.
    pub fn dim(&self) -> usize {
        self.parameters.len()
    }

    /// Parameter values of unit-cube point `u` (clamped into the cube), rounded to 6
    /// significant digits.
    pub fn values(&self, u: &[f64]) -> Vec<f64> {
        self.parameters
            .iter()
            .zip(u)
            .map(|(p, &x)| {
                let x = x.clamp(0.0, 1.0);
                let v = if p.log {
                    (p.min.ln() + x * (p.max.ln() - p.min.ln())).exp()
                } else {
                    p.min + x * (p.max - p.min)
                };
                round_sig(v.clamp(p.min, p.max))
            })
            .collect()
    }

    /// Unit-cube coordinates of parameter values.
    pub fn unit(&self, values: &[f64]) -> Vec<f64> {
        self.parameters
            .iter()
            .zip(values)
            .map(|(p, &v)| {
                if p.log {
                    (v.ln() - p.min.ln()) / (p.max.ln() - p.min.ln())
                } else {
                    (v - p.min) / (p.max - p.min)
                }
            })
            .collect()
    }

    /// Distance of `u` outside the unit cube (0 inside).
    pub fn outside(u: &[f64]) -> f64 {
        u.iter()
            .map(|&x| {
                let d = if x < 0.0 {
                    -x
                } else if x > 1.0 {
                    x - 1.0
                } else {
                    0.0
                };
                d * d
            })
            .sum::<f64>()
            .sqrt()
    }

    /// `base` with the parameter values set.
    pub fn material(&self, base: &MaterialFile, values: &[f64]) -> MaterialFile {
        let mut m = base.clone();
        for (p, &v) in self.parameters.iter().zip(values) {
            p.parameter.set(&mut m, v);
        }
        m
    }
}

/// A uniform draw in [0, 1): the top 53 bits of the next output as the mantissa, the
/// conversion rand's `StandardUniform` and the xoshiro authors use for `f64`.
fn uniform(rng: &mut impl RngCore) -> f64 {
    (rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// Shuffles `items` in place: Durstenfeld's Fisher–Yates, the index of each step drawn as the
/// next output modulo the remaining length (the design's seeded stream, kept so a seed gives
/// the same design as before).
fn fisher_yates<T>(rng: &mut impl RngCore, items: &mut [T]) {
    for i in (1..items.len()).rev() {
        let r = (rng.next_u64() % (i as u64 + 1)) as usize;
        items.swap(i, r);
    }
}

/// A maximin Latin hypercube of `k` points in `[0, 1]^dim`: the best (largest smallest
/// pairwise distance) of 64 random Latin hypercubes drawn from `seed`. Each coordinate has
/// exactly one point in each of its `k` strata.
pub fn latin_hypercube(k: usize, dim: usize, seed: u64) -> Vec<Vec<f64>> {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let mut best: Vec<Vec<f64>> = Vec::new();
    let mut best_d = -1.0;
    for _ in 0..64 {
        let mut pts = vec![vec![0.0; dim]; k];
        for j in 0..dim {
            let mut perm: Vec<usize> = (0..k).collect();
            fisher_yates(&mut rng, &mut perm);
            for (i, p) in pts.iter_mut().enumerate() {
                p[j] = (perm[i] as f64 + uniform(&mut rng)) / k as f64;
            }
        }
        let mut dmin = f64::INFINITY;
        for a in 0..k {
            for b in a + 1..k {
                let d: f64 = pts[a]
                    .iter()
                    .zip(&pts[b])
                    .map(|(x, y)| (x - y) * (x - y))
                    .sum();
                dmin = dmin.min(d);
            }
        }
        if dmin > best_d {
            best_d = dmin;
            best = pts;
        }
    }
    best
}

/// Uniform random vector in `[lo, hi]^dim` (swarm velocities).
pub fn random_vector(rng: &mut Xoshiro256PlusPlus, dim: usize, lo: f64, hi: f64) -> Vec<f64> {
    (0..dim).map(|_| lo + (hi - lo) * uniform(rng)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::calibration::Parameter;

    #[test]
    fn latin_hypercube_has_one_point_per_stratum() {
        let k = 7;
        let pts = latin_hypercube(k, 3, 42);
        assert_eq!(pts.len(), k);
        for j in 0..3 {
            let mut strata: Vec<usize> = pts.iter().map(|p| (p[j] * k as f64) as usize).collect();
            strata.sort();
            assert_eq!(strata, (0..k).collect::<Vec<_>>());
        }
        assert_eq!(pts, latin_hypercube(k, 3, 42), "seeded");
        assert_ne!(pts, latin_hypercube(k, 3, 43));
    }

    #[test]
    fn log_parameters_map_geometrically_and_round_trip() {
        let s = Space {
            parameters: vec![
                FittedParameter {
                    parameter: Parameter::SlidingFrictionPp,
                    min: 0.1,
                    max: 0.9,
                    log: false,
                },
                FittedParameter {
                    parameter: Parameter::RollingFrictionPp,
                    min: 1e-6,
                    max: 1e-4,
                    log: true,
                },
            ],
        };
        let v = s.values(&[0.5, 0.5]);
        assert!((v[0] - 0.5).abs() < 1e-12);
        assert!((v[1] - 1e-5).abs() < 1e-15, "{}", v[1]);
        let u = s.unit(&v);
        assert!((u[1] - 0.5).abs() < 1e-9);
        // Outside the cube the values clamp to the bounds.
        assert_eq!(s.values(&[-0.3, 1.4]), vec![0.1, 1e-4]);
        assert!((Space::outside(&[-0.3, 1.4]) - 0.5).abs() < 1e-12);
        assert_eq!(round_sig(0.123456789), 0.123457);
        assert_eq!(round_sig(2.345678912e-5), 2.34568e-5);
    }
}
