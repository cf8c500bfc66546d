//! Normal damping coefficient from the coefficient of restitution (guide 1.2).
//!
//! The normal force is `F_n = k_n delta - alpha sqrt(m* k_n) v_n` with the secant Hertz stiffness
//! `k_n = 4/3 E* sqrt(R* delta)`, clipped at zero. Writing `K = 4/3 E* sqrt(R*)`, one head-on
//! collision obeys
//!
//! ```text
//! m* x'' = -K x^(3/2) - alpha sqrt(m* K) x^(1/4) x'      (force clipped at zero)
//! ```
//!
//! With `x = L X`, `t = T tau` and `K T^2 L^(1/2) / m* = 1` both coefficients become one, so in
//! dimensionless form `X'' = -X^(3/2) - alpha X^(1/4) X'`, `X(0) = 0`, `X'(0) = 1`, and the
//! restitution `e = -X'(end)` depends on `alpha` alone (this is why Tsuji-type damping gives a
//! restitution independent of impact velocity). We integrate that ODE with classical RK4 and invert
//! `e(alpha)` by bisection; results are memoised per restitution value.

use std::collections::HashMap;
use std::sync::{Mutex, OnceLock};

/// Dimensionless step of the RK4 integration (the dimensionless contact lasts about 3.2).
const STEP: f64 = 2.0e-4;

/// Restitution of one dimensionless collision with damping coefficient `alpha`.
pub fn restitution_for_alpha(alpha: f64) -> f64 {
    // State (X, V). The force is clipped at zero: once the dashpot would pull, the sphere
    // coasts out with constant velocity, so the rebound speed is the speed at the clip.
    let accel = |x: f64, v: f64| -> f64 {
        if x <= 0.0 {
            return 0.0;
        }
        let f = x * x.sqrt() + alpha * x.sqrt().sqrt() * v;
        -f.max(0.0)
    };
    let (mut x, mut v) = (0.0_f64, 1.0_f64);
    let h = STEP;
    for _ in 0..10_000_000 {
        let (k1x, k1v) = (v, accel(x, v));
        let (k2x, k2v) = (
            v + 0.5 * h * k1v,
            accel(x + 0.5 * h * k1x, v + 0.5 * h * k1v),
        );
        let (k3x, k3v) = (
            v + 0.5 * h * k2v,
            accel(x + 0.5 * h * k2x, v + 0.5 * h * k2v),
        );
        let (k4x, k4v) = (v + h * k3v, accel(x + h * k3x, v + h * k3v));
        let xn = x + h / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x);
        let vn = v + h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v);
        // Separation inside this step, or the force clipped on the way out: from then on
        // the velocity is constant (with v fixed and x falling, the force stays clipped).
        if vn < 0.0 && (xn <= 0.0 || accel(xn, vn) == 0.0) {
            return -vn;
        }
        x = xn;
        v = vn;
    }
    // A damping so large that the sphere never leaves: restitution zero.
    0.0
}

/// Damping coefficient `alpha_n` that gives restitution `e` (0 < e <= 1).
///
/// `e = 1` gives zero damping. Values below 1e-3 are not supported (the contact never ends in
/// practice). The result reproduces `e` within 1e-4 absolute on the dimensionless ODE.
pub fn alpha_for_restitution(e: f64) -> f64 {
    assert!(
        (1e-3..=1.0).contains(&e),
        "restitution {e} outside 0.001..=1"
    );
    if e >= 1.0 {
        return 0.0;
    }
    static CACHE: OnceLock<Mutex<HashMap<u64, f64>>> = OnceLock::new();
    let cache = CACHE.get_or_init(|| Mutex::new(HashMap::new()));
    if let Some(a) = cache
        .lock()
        .map(|c| c.get(&e.to_bits()).copied())
        .ok()
        .flatten()
    {
        return a;
    }
    // e(alpha) decreases monotonically; bracket then bisect.
    let (mut lo, mut hi) = (0.0_f64, 1.0_f64);
    while restitution_for_alpha(hi) > e {
        lo = hi;
        hi *= 2.0;
        assert!(hi < 1e6, "no damping found for restitution {e}");
    }
    for _ in 0..40 {
        let mid = 0.5 * (lo + hi);
        if restitution_for_alpha(mid) > e {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo < 1e-7 * hi {
            break;
        }
    }
    let alpha = 0.5 * (lo + hi);
    if let Ok(mut c) = cache.lock() {
        c.insert(e.to_bits(), alpha);
    }
    alpha
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn undamped_collision_is_elastic() {
        let e = restitution_for_alpha(0.0);
        assert!((e - 1.0).abs() < 1e-6, "e = {e}");
    }

    #[test]
    fn inversion_round_trips() {
        for &e in &[0.1, 0.3, 0.5, 0.68, 0.9, 0.95] {
            let a = alpha_for_restitution(e);
            let back = restitution_for_alpha(a);
            assert!((back - e).abs() < 1e-4 * e.max(0.1), "e {e}: back {back}");
        }
    }

    #[test]
    fn restitution_decreases_with_damping() {
        let mut last = 2.0;
        for k in 0..20 {
            let e = restitution_for_alpha(k as f64 * 0.1);
            assert!(e < last);
            last = e;
        }
    }
}
