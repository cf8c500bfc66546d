//! Automatic time step (guide 1.6): a fraction of the Rayleigh time, checked against the Hertz
//! contact duration at the largest expected impact speed.

use super::material::{Material, PairParams};

/// Rayleigh time T_R = pi R sqrt(rho / G) / (0.1631 nu + 0.8766), s, for a sphere of radius
/// `radius` (m).
pub fn rayleigh_time(m: &Material, radius: f64) -> f64 {
    std::f64::consts::PI * radius * (m.density / m.shear_modulus()).sqrt()
        / (0.1631 * m.poisson_ratio + 0.8766)
}

/// Integral of (1 - x^(5/2))^(-1/2) over [0, 1] (= 1.4716...), by Simpson's rule after the
/// substitution x = 1 - s^2 that removes the end-point singularity.
pub fn hertz_duration_integral() -> f64 {
    let f = |s: f64| {
        let x = 1.0 - s * s;
        let den = 1.0 - x.powf(2.5);
        if s == 0.0 {
            2.0 / 2.5_f64.sqrt()
        } else {
            2.0 * s / den.sqrt()
        }
    };
    let n = 2000;
    let h = 1.0 / n as f64;
    let mut sum = f(0.0) + f(1.0);
    for k in 1..n {
        sum += f(k as f64 * h) * if k % 2 == 1 { 4.0 } else { 2.0 };
    }
    sum * h / 3.0
}

/// Hertz theory of an elastic head-on impact at relative speed `speed` (m/s).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HertzImpact {
    /// Maximum overlap delta_max = (15 m* v^2 / (16 E* sqrt(R*)))^(2/5), m.
    pub max_overlap: f64,
    /// Maximum force 4/3 E* sqrt(R*) delta_max^(3/2), N.
    pub max_force: f64,
    /// Contact duration 2 (delta_max / v) * integral, s.
    pub duration: f64,
}

impl HertzImpact {
    /// Closed-form values for effective modulus `e_star` (Pa), radius `r_eff` (m), mass
    /// `m_eff` (kg).
    pub fn new(e_star: f64, r_eff: f64, m_eff: f64, speed: f64) -> Self {
        let k = 4.0 / 3.0 * e_star * r_eff.sqrt();
        let max_overlap = (15.0 * m_eff * speed * speed / (16.0 * e_star * r_eff.sqrt())).powf(0.4);
        HertzImpact {
            max_overlap,
            max_force: k * max_overlap.powf(1.5),
            duration: 2.0 * max_overlap / speed * hertz_duration_integral(),
        }
    }
}

/// The automatic step: min(fraction * T_R(R_min), t_c(v_max) / 20), s.
///
/// `particle` lists each particle material with its smallest radius (m) and smallest mass (kg)
/// and the pair parameters with itself; `max_speed` is the largest expected impact speed (m/s).
pub fn auto_dt(
    particle: &[(&Material, f64, f64, &PairParams)],
    rayleigh_fraction: f64,
    max_speed: f64,
) -> f64 {
    particle
        .iter()
        .map(|&(m, r, mass, pp)| {
            let tr = rayleigh_fraction * rayleigh_time(m, r);
            let tc = HertzImpact::new(pp.e_star, 0.5 * r, 0.5 * mass, max_speed).duration / 20.0;
            tr.min(tc)
        })
        .fold(f64::INFINITY, f64::min)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn duration_integral_matches_the_beta_function() {
        // (2/5) B(2/5, 1/2) = 0.4 Gamma(0.4) Gamma(0.5) / Gamma(0.9)
        let exact = 0.4 * 2.218_159_543_757_688 * 1.772_453_850_905_516 / 1.068_628_702_119_319;
        assert!((hertz_duration_integral() - exact).abs() < 1e-6);
    }

    #[test]
    fn beech_at_simulation_stiffness() {
        let m = Material {
            name: "beech".into(),
            density: 727.0,
            youngs_modulus: 1e7,
            poisson_ratio: 0.35,
        };
        let tr = rayleigh_time(&m, 0.00475);
        assert!(tr > 2.0e-4 && tr < 2.5e-4, "T_R = {tr}");
    }
}
