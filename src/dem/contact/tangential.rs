//! Tangential part: linear spring with history, Coulomb limit (SPEC 1.3).
//!
//! ```text
//! k_t  = 8 G* sqrt(R* delta)
//! xi  += v_t dt                    (after rotating xi into the current tangent plane)
//! F_t  = -k_t xi - eta_t v_t       (eta_t = gamma_t sqrt(m* k_t); gamma_t = 0 in the study)
//! |F_t| > mu |F_n|  =>  F_t = mu |F_n| F_t/|F_t|,  xi = -(F_t + eta_t v_t)/k_t
//! ```
//! Mindlin (1949) stiffness without the micro-slip correction, as in LIGGGHTS' `tangential
//! history` model. The spring starts at zero when a contact forms and is dropped when it ends.

use nalgebra::Vector3;

use super::normal::NormalOutput;
use crate::dem::material::PairParams;

/// Tangential force on particle i (N). `spring` is the contact's history `xi` (m), updated in
/// place; `n` the unit normal towards i; `v_t` the tangential relative velocity (m/s).
#[inline(always)]
pub fn spring_coulomb(
    p: &PairParams,
    normal: &NormalOutput,
    m_eff: f64,
    spring: &mut Vector3<f64>,
    n: &Vector3<f64>,
    v_t: &Vector3<f64>,
    dt: f64,
) -> Vector3<f64> {
    // Keep the spring in the tangent plane as the pair rolls, at unchanged length: remove the
    // normal part s_n and rescale by sqrt(|xi|^2 / |xi_t|^2) = sqrt(1 + c), c = s_n^2 / |xi_t|^2.
    // The normal turns little per step, so c is tiny and a series replaces the square root
    // (error below c^3 / 16 < 1e-16 for c < 1e-5; the exact root otherwise).
    let s_n = spring.dot(n);
    if s_n != 0.0 {
        let plen2 = spring.norm_squared() - s_n * s_n;
        *spring = if plen2 > 0.0 {
            let c = s_n * s_n / plen2;
            let scale = if c < 1e-5 {
                1.0 + c * (0.5 - 0.125 * c)
            } else {
                (1.0 + c).sqrt()
            };
            (*spring - *n * s_n) * scale
        } else {
            Vector3::zeros()
        };
    }
    *spring += v_t * dt;
    let k_t = 8.0 * p.g_star * normal.sqrt_r_delta;
    let eta_t = if p.tangential_damping > 0.0 {
        p.tangential_damping * (m_eff * k_t).sqrt()
    } else {
        0.0
    };
    let mut force = -k_t * *spring - eta_t * v_t;
    let limit = p.sliding_friction * normal.force;
    let f2 = force.norm_squared();
    if f2 > limit * limit {
        if f2 > 0.0 {
            force *= limit / f2.sqrt();
        }
        // The spring that gives the cut force: one division, then products.
        *spring = (force + eta_t * v_t) * (-1.0 / k_t);
    }
    force
}
