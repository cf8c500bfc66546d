//! Normal part: Hertz elasticity with Tsuji-type viscous damping (guide 1.2).
//!
//! ```text
//! F_n   = k_n delta - eta_n v_n            (along n, towards particle i; clipped at >= 0)
//! k_n   = 4/3 E* sqrt(R* delta)            (secant stiffness: elastic part 4/3 E* sqrt(R*) delta^1.5)
//! eta_n = alpha_n(e) sqrt(m* k_n)
//! ```
//! Hertz, H. (1882); Tsuji, Tanaka & Ishida (1992), Powder Technol. 71:239. `alpha_n` is solved
//! from the restitution in `dem::damping`, so one head-on collision reproduces `e`.

use super::Coefficients;
use crate::dem::lanes::Real;
use crate::dem::material::PairParams;

/// What the normal part hands on to the tangential and rolling parts.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NormalOutput<R> {
    /// Total normal force magnitude after clipping, N (>= 0).
    pub force: R,
    /// Elastic part of the normal force, N.
    pub elastic: R,
    /// sqrt(R* delta), m: shared with the tangential stiffness.
    pub sqrt_r_delta: R,
}

/// Hertz normal force for overlap `overlap` (m, > 0) and normal relative velocity `v_n`
/// (m/s, negative while approaching), effective radius `r_eff` (m) and mass `m_eff` (kg).
#[inline(always)]
pub fn hertz_normal<R: Real>(
    k: &Coefficients<R>,
    r_eff: R,
    m_eff: R,
    overlap: R,
    v_n: R,
) -> NormalOutput<R> {
    let zero = R::splat(0.0);
    let sqrt_r_delta = (r_eff * overlap).sqrt();
    let k_n = R::splat(4.0 / 3.0) * k.e_star * sqrt_r_delta;
    let elastic = k_n * overlap;
    // No damping where alpha_n = 0 (its root is then not a number for a zero k_n).
    let damping = R::select(
        k.alpha_n.gt(zero),
        k.alpha_n * (m_eff * k_n).sqrt() * v_n,
        zero,
    );
    NormalOutput {
        force: (elastic - damping).max(zero),
        elastic,
        sqrt_r_delta,
    }
}

/// Elastic energy stored in a Hertz contact: 8/15 E* sqrt(R*) delta^(5/2), J.
pub fn hertz_energy(p: &PairParams, r_eff: f64, overlap: f64) -> f64 {
    (8.0 / 15.0) * p.e_star * r_eff.sqrt() * overlap.powf(2.5)
}
