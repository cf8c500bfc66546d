//! Tangential part: linear spring with history, Coulomb limit (guide 1.3).
//!
//! ```text
//! k_t  = 8 G* sqrt(R* delta)
//! xi  += v_t dt                    (after rotating xi into the current tangent plane)
//! F_t  = -k_t xi - eta_t v_t       (eta_t = gamma_t sqrt(m* k_t); gamma_t = 0 in the study)
//! |F_t| > mu |F_n|  =>  F_t = mu |F_n| F_t/|F_t|,  xi = -(F_t + eta_t v_t)/k_t
//! ```
//! Mindlin (1949) stiffness without the micro-slip correction, as in LIGGGHTS' `tangential
//! history` model. The spring starts at zero when a contact forms and is dropped when it ends.

use super::Coefficients;
use super::normal::NormalOutput;
use crate::dem::lanes::{Real, V3};

/// Tangential force on particle i (N) and the updated spring. `spring` is the contact's
/// history `xi` (m); `n` the unit normal towards i; `v_t` the tangential relative velocity
/// (m/s).
#[inline(always)]
pub fn spring_coulomb<R: Real>(
    k: &Coefficients<R>,
    normal: &NormalOutput<R>,
    m_eff: R,
    spring: V3<R>,
    n: V3<R>,
    v_t: V3<R>,
    dt: f64,
) -> (V3<R>, V3<R>) {
    let zero = R::splat(0.0);
    let one = R::splat(1.0);
    // Keep the spring in the tangent plane as the pair rolls, at unchanged length: remove the
    // normal part s_n and rescale by sqrt(|xi|^2 / |xi_t|^2) = sqrt(1 + c), c = s_n^2 / |xi_t|^2.
    // The normal turns little per step, so c is tiny and a series replaces the square root
    // (error below c^3 / 16 < 1e-16 for c < 1e-5; the exact root otherwise). A spring without
    // tangential part (plen2 = 0) becomes zero; one without normal part stays as it is.
    let s_n = spring.dot(n);
    let plen2 = spring.dot(spring) - s_n * s_n;
    let c = s_n * s_n / plen2;
    let series = one + c * (R::splat(0.5) - R::splat(0.125) * c);
    let small = c.lt(R::splat(1e-5));
    let kept = plen2.gt(zero);
    // The root only when some lane uses it: the normal turns little in a step, so most
    // groups need none (the same bits either way).
    let scale = if R::any(R::and_not(kept, small)) {
        R::select(small, series, (one + c).sqrt())
    } else {
        series
    };
    let rotated = (spring - n.scale(s_n)).scale(scale).keep(kept);
    let spring = V3::select(s_n.ne(zero), rotated, spring);
    let spring = spring + v_t.scale(R::splat(dt));
    let k_t = R::splat(8.0) * k.g_star * normal.sqrt_r_delta;
    // Without tangential damping (the usual case) its root is not needed.
    let g = k.tangential_damping;
    let damped = g.gt(zero);
    let eta_t = if R::any(damped) {
        R::select(damped, g * (m_eff * k_t).sqrt(), zero)
    } else {
        zero
    };
    let force = spring.scale(-k_t) - v_t.scale(eta_t);
    let limit = k.sliding_friction * normal.force;
    let f2 = force.dot(force);
    let slide = f2.gt(limit * limit);
    // The Coulomb cut in every group, without a branch: in a cascading bed some lane of most
    // groups slides, and a branch on it mispredicts (`bench --case plain`, paired: 6 % faster
    // without it; the selects give the same bits either way). The spring that gives the cut
    // force: one division, then products.
    let cut = limit / f2.sqrt();
    let limited = V3::select(f2.gt(zero), force.scale(cut), force);
    let inv_k = R::splat(-1.0) / k_t;
    let slipped = (limited + v_t.scale(eta_t)).scale(inv_k);
    (
        V3::select(slide, limited, force),
        V3::select(slide, slipped, spring),
    )
}
