//! Rolling part: constant torque, Zhou et al. (1999), Physica A 269:536; Ai et al. (2011) type A
//! (guide 1.4).
//!
//! ```text
//! M_r = -mu_r |F_n| (w_i - w_j)/|w_i - w_j|        (zero when w_i = w_j)
//! ```
//! `mu_r` is a length (the study's form) or `coefficient * R*` (`RollingUnit::Radius`). A constant
//! torque would flip the relative rotation every step around rest and make a resting particle
//! chatter; the torque is therefore limited to the value that brings the relative rotation to rest
//! within this step: |M_r| <= |w_rel| / (dt (1/I_i + 1/I_j)).

use super::Coefficients;
use super::normal::NormalOutput;
use crate::dem::lanes::{Real, V3};

/// Rolling torque on particle i (N m); particle j gets the opposite. `inv_inertia_sum` is
/// 1/I_i + 1/I_j in 1/(kg m^2) (1/I_i for a wall).
#[inline(always)]
pub fn constant_torque<R: Real>(
    k: &Coefficients<R>,
    normal: &NormalOutput<R>,
    r_eff: R,
    w_rel: V3<R>,
    inv_inertia_sum: R,
    dt: f64,
) -> V3<R> {
    let zero = R::splat(0.0);
    // `PairParams::rolling_arm`: the coefficient, or it times R*.
    let coefficient = k.rolling_coefficient;
    let arm = R::select(k.per_radius.lt(zero), coefficient * r_eff, coefficient);
    let w = w_rel.dot(w_rel).sqrt();
    // The torque's size over w: full / w, or stop / w = 1 / (dt * inv_inertia_sum) where the
    // stop torque w / (dt * inv_inertia_sum) is the smaller (full * a >= w; never where
    // inv_inertia_sum = 0: nothing stops an infinite inertia). One division either way.
    let full = arm * normal.force;
    let a = R::splat(dt) * inv_inertia_sum;
    let below_stop = (full * a).lt(w);
    let coef = -(R::select(below_stop, full, R::splat(1.0)) / R::select(below_stop, w, a));
    // No torque without an arm or a relative rotation.
    let rolls = R::and(arm.ne(zero), w.ne(zero));
    w_rel.scale(coef).keep(rolls)
}
