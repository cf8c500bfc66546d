//! Chung & Ooi test 5 curve: normalised recoil angle psi2 over normalised incident angle psi1
//! for steel and polyethylene (R = 10 um, v_n = 5 m/s, mu = 0.3, e = 1).
//!
//! `cargo run --release --example reversal_scan`

use drumcal::verify::analytic::{RigidBody, contact_velocity};
use drumcal::verify::chung_ooi::{interaction, oblique_on_plane, polyethylene, steel};
use nalgebra::Vector3;

fn main() {
    let (mu, e, r, vn) = (0.3, 1.0, 1e-5, 5.0);
    println!("material,psi1,psi2");
    for m in [steel(), polyethylene()] {
        for k in 0..40 {
            let psi1 = 0.05 + 0.25 * k as f64;
            let vt = psi1 * mu * (1.0 + e) * vn / 2.0;
            let (sim, _) = oblique_on_plane(
                &m,
                interaction(e, mu),
                r,
                Vector3::new(vt, -vn, 0.0),
                Vector3::zeros(),
            );
            let vc = contact_velocity(&sim, &RigidBody::wall(), &Vector3::y()).x;
            println!(
                "{},{psi1:.2},{:.3}",
                m.name,
                2.0 * vc / (mu * (1.0 + e) * vn)
            );
        }
    }
}
