//! Rolling part: constant torque, Zhou et al. (1999), Physica A 269:536; Ai et al. (2011) type A.
//!
//! ```text
//! M_r = -mu_r |F_n| (w_i - w_j)/|w_i - w_j|        (zero when w_i = w_j)
//! ```
//! `mu_r` is a length (the study's form) or `coefficient * R*` (`RollingUnit::Radius`). A constant
//! torque would flip the relative rotation every step around rest and make a resting particle
//! chatter; the torque is therefore limited to the value that brings the relative rotation to rest
//! within this step: |M_r| <= |w_rel| / (dt (1/I_i + 1/I_j)).

use nalgebra::Vector3;

use super::normal::NormalOutput;
use crate::dem::material::PairParams;

/// Rolling torque on particle i (N m); particle j gets the opposite. `inv_inertia_sum` is
/// 1/I_i + 1/I_j in 1/(kg m^2) (1/I_i for a wall).
#[inline(always)]
pub fn constant_torque(
    p: &PairParams,
    normal: &NormalOutput,
    r_eff: f64,
    w_rel: &Vector3<f64>,
    inv_inertia_sum: f64,
    dt: f64,
) -> Vector3<f64> {
    let arm = p.rolling_arm(r_eff);
    let w = w_rel.norm();
    if arm == 0.0 || w == 0.0 {
        return Vector3::zeros();
    }
    // The torque's size over w: full / w, or stop / w = 1 / (dt * inv_inertia_sum) where the
    // stop torque w / (dt * inv_inertia_sum) is the smaller (full * a >= w; never where
    // inv_inertia_sum = 0: nothing stops an infinite inertia). One division either way.
    let full = arm * normal.force;
    let a = dt * inv_inertia_sum;
    let (size, over) = if full * a < w { (full, w) } else { (1.0, a) };
    -(size / over) * w_rel
}
