//! Chung & Ooi (2011) benchmark tests 1–8 at particle-impact level (guide 6).
//!
//! References are computed here from Hertz theory (`HertzImpact`) and from the rigid-body
//! impulse solution (`analytic::sliding_impact`); no reference number is typed in. The wall in
//! the sphere–plane tests is made of the sphere's material, and Hertz theory is evaluated with
//! the same pair modulus E*, so the reference is exact for the modelled pair. Test 2 also runs
//! as the benchmark has it, against a rigid plane (`co2_*_rigid`: the wall's Young's modulus is
//! infinite, so E* = E/(1-nu^2) and G* = G/(2-nu) of the sphere alone, R* = R, m* = m), its
//! reference E* worked out here from the sphere's E and nu, not taken from the engine.

use nalgebra::Vector3;

use super::Check;
use super::analytic::{RigidBody, contact_velocity, sliding_impact};
use super::impact::{ImpactRecord, Partner, SphereInit, collide, impact_world};
use crate::dem::timestep::HertzImpact;
use crate::dem::{Interaction, Material, PairParams, Rolling};

/// Time steps per Hertz contact duration in these tests.
const STEPS_PER_CONTACT: f64 = 2000.0;

/// Normalised incident angle 2 v_t / (mu (1 + e) v_n) at which tangential reversal is checked:
/// inside the partial-slip range, below gross sliding at 7.
const REVERSAL_PSI1: f64 = 4.0;

fn material(name: &str, youngs_modulus: f64, poisson_ratio: f64, density: f64) -> Material {
    Material {
        name: name.into(),
        density,
        youngs_modulus,
        poisson_ratio,
    }
}

pub fn interaction(restitution: f64, sliding_friction: f64) -> Interaction {
    Interaction {
        restitution,
        sliding_friction,
        rolling: Rolling::NONE,
        tangential_damping: 0.0,
    }
}

/// Materials of the benchmark (E in Pa, nu, rho in kg/m^3).
pub fn glass() -> Material {
    material("glass", 4.8e10, 0.20, 2800.0)
}
/// Limestone.
pub fn limestone() -> Material {
    material("limestone", 2.0e10, 0.25, 2500.0)
}
/// Aluminium alloy (tests 2, 6–8).
pub fn al_alloy() -> Material {
    material("al_alloy", 7.0e10, 0.30, 2699.0)
}
/// Magnesium alloy.
pub fn mg_alloy() -> Material {
    material("mg_alloy", 4.0e10, 0.35, 1800.0)
}
/// Aluminium oxide.
pub fn al_oxide() -> Material {
    material("al_oxide", 3.8e11, 0.23, 4000.0)
}
/// Cast iron.
pub fn cast_iron() -> Material {
    material("cast_iron", 1.0e11, 0.25, 7000.0)
}
/// Steel.
pub fn steel() -> Material {
    material("steel", 2.08e11, 0.30, 7850.0)
}
/// Polyethylene.
pub fn polyethylene() -> Material {
    material("polyethylene", 1.0e9, 0.40, 1400.0)
}
/// Nylon.
pub fn nylon() -> Material {
    material("nylon", 2.5e9, 0.40, 1000.0)
}
/// Copper.
pub fn copper() -> Material {
    material("copper", 1.2e11, 0.35, 8900.0)
}

fn mass(m: &Material, r: f64) -> f64 {
    m.density * 4.0 / 3.0 * std::f64::consts::PI * r.powi(3)
}

/// The material `m` made rigid (infinite Young's modulus; the same density and Poisson's
/// ratio), as the benchmark's plane.
pub fn rigid(m: &Material) -> Material {
    Material {
        name: format!("rigid {}", m.name),
        youngs_modulus: f64::INFINITY,
        ..m.clone()
    }
}

/// Head-on elastic or damped impact against a partner of the sphere's material; returns the
/// record and the Hertz reference.
fn normal_impact(
    m: &Material,
    inter: Interaction,
    radius: f64,
    speed: f64,
    partner: Partner,
) -> (ImpactRecord, HertzImpact) {
    let e_star = PairParams::new(m, m, &inter).e_star;
    normal_impact_on(m, m, e_star, inter, radius, speed, partner)
}

/// Head-on impact of a sphere of `m` on a partner of `wall`, with the Hertz reference of the
/// pair modulus `e_star`.
fn normal_impact_on(
    m: &Material,
    wall: &Material,
    e_star: f64,
    inter: Interaction,
    radius: f64,
    speed: f64,
    partner: Partner,
) -> (ImpactRecord, HertzImpact) {
    let gap = 1e-4 * radius;
    let (spheres, r_eff, m_eff, rel) = match partner {
        Partner::Plane => (
            vec![SphereInit {
                radius,
                position: Vector3::new(0.0, radius + gap, 0.0),
                velocity: Vector3::new(0.0, -speed, 0.0),
                omega: Vector3::zeros(),
            }],
            radius,
            mass(m, radius),
            speed,
        ),
        Partner::Sphere => (
            [-1.0, 1.0]
                .iter()
                .map(|&s: &f64| SphereInit {
                    radius,
                    position: Vector3::new(s * (radius + gap), 0.0, 0.0),
                    velocity: Vector3::new(-s * speed, 0.0, 0.0),
                    omega: Vector3::zeros(),
                })
                .collect(),
            0.5 * radius,
            0.5 * mass(m, radius),
            2.0 * speed,
        ),
    };
    let hertz = HertzImpact::new(e_star, r_eff, m_eff, rel);
    let dt = hertz.duration / STEPS_PER_CONTACT;
    let world = impact_world(m, wall, inter, &spheres, partner, dt);
    let steps = (4.0 * STEPS_PER_CONTACT) as u64 + (gap / rel / dt) as u64;
    (collide(world, partner, steps), hertz)
}

/// Tests 1 and 2: elastic normal impacts against Hertz theory (1 %). Test 2 twice: against a
/// plane of the sphere's material, and against a rigid plane (`_rigid`, the benchmark's).
pub fn elastic_normal() -> Vec<Check> {
    let mut out = Vec::new();
    let cases = [
        ("co1_glass", glass(), 0.01, 10.0, Partner::Sphere, false),
        (
            "co1_limestone",
            limestone(),
            0.01,
            10.0,
            Partner::Sphere,
            false,
        ),
        ("co2_al_alloy", al_alloy(), 0.1, 0.2, Partner::Plane, false),
        ("co2_mg_alloy", mg_alloy(), 0.1, 0.2, Partner::Plane, false),
        (
            "co2_al_alloy_rigid",
            al_alloy(),
            0.1,
            0.2,
            Partner::Plane,
            true,
        ),
        (
            "co2_mg_alloy_rigid",
            mg_alloy(),
            0.1,
            0.2,
            Partner::Plane,
            true,
        ),
    ];
    for (name, m, r, v, partner, rigid_wall) in cases {
        let inter = interaction(1.0, 0.0);
        let (rec, h) = if rigid_wall {
            // E* of a sphere on a rigid plane: 1/E* = (1 - nu^2)/E + 0.
            let e_star = m.youngs_modulus / (1.0 - m.poisson_ratio * m.poisson_ratio);
            normal_impact_on(&m, &rigid(&m), e_star, inter, r, v, partner)
        } else {
            normal_impact(&m, inter, r, v, partner)
        };
        out.push(Check::relative(
            name,
            "max overlap (m)",
            h.max_overlap,
            rec.max_overlap,
            0.01,
        ));
        out.push(Check::relative(
            name,
            "max force (N)",
            h.max_force,
            rec.max_force,
            0.01,
        ));
        out.push(Check::relative(
            name,
            "contact duration (s)",
            h.duration,
            rec.duration,
            0.01,
        ));
    }
    out
}

/// Test 3: damped normal impact on a plane; rebound over impact speed equals e (1 %).
pub fn damped_normal() -> Vec<Check> {
    let mut out = Vec::new();
    for m in [al_oxide(), cast_iron()] {
        for e in [0.2, 0.4, 0.6, 0.8, 1.0] {
            let (rec, _) = normal_impact(&m, interaction(e, 0.0), 0.0025, 3.9, Partner::Plane);
            let name = format!("co3_{}_e{e:.1}", m.name);
            out.push(Check::relative(
                &name,
                "restitution",
                e,
                rec.after.velocity[0].y / 3.9,
                0.01,
            ));
        }
    }
    out
}

/// The damping law reproduces e over 0.1..0.95 (0.5 %), on beech at simulation stiffness.
pub fn restitution_range() -> Vec<Check> {
    let beech = material("beech_sim", 1e7, 0.35, 727.0);
    [0.1, 0.3, 0.5, 0.7, 0.95]
        .iter()
        .map(|&e| {
            let (rec, _) = normal_impact(&beech, interaction(e, 0.0), 0.005, 1.0, Partner::Sphere);
            let sim = rec.after.velocity[1].x - rec.after.velocity[0].x;
            Check::relative(
                &format!("damping_e{e:.2}"),
                "restitution (pair)",
                e,
                sim / 2.0,
                0.005,
            )
        })
        .collect()
}

/// One oblique sphere–plane impact; returns the simulated and the rigid sliding outcome.
pub fn oblique_on_plane(
    m: &Material,
    inter: Interaction,
    radius: f64,
    velocity: Vector3<f64>,
    omega: Vector3<f64>,
) -> (RigidBody, RigidBody) {
    oblique_on_wall(m, m, inter, radius, velocity, omega)
}

/// As `oblique_on_plane`, with the plane made of material `w`.
pub fn oblique_on_wall(
    m: &Material,
    w: &Material,
    inter: Interaction,
    radius: f64,
    velocity: Vector3<f64>,
    omega: Vector3<f64>,
) -> (RigidBody, RigidBody) {
    let pair = PairParams::new(m, w, &inter);
    let h = HertzImpact::new(pair.e_star, radius, mass(m, radius), -velocity.y);
    let dt = h.duration / STEPS_PER_CONTACT;
    let gap = 1e-4 * radius;
    let s = SphereInit {
        radius,
        position: Vector3::new(0.0, radius + gap, 0.0),
        velocity,
        omega,
    };
    let steps = (4.0 * STEPS_PER_CONTACT) as u64 + (gap / -velocity.y / dt) as u64;
    let rec = collide(
        impact_world(m, w, inter, &[s], Partner::Plane, dt),
        Partner::Plane,
        steps,
    );
    let a = RigidBody::sphere(m.density, radius, velocity, omega);
    let rigid = sliding_impact(
        &a,
        &RigidBody::wall(),
        &Vector3::y(),
        inter.restitution,
        inter.sliding_friction,
    );
    let mut sim = a;
    sim.velocity = rec.after.velocity[0];
    sim.omega = rec.after.angular_velocity[0];
    (sim, rigid.a)
}

/// Test 4: oblique impact of an Al-oxide sphere on Al alloy at 3.9 m/s: the stick/slide
/// transition (within 1 degree of tan theta = 3.5 mu (1 + e)) and the sliding rebound spin and
/// tangential velocity (2 %). Incident angles are measured from the normal.
pub fn oblique_constant_speed() -> Vec<Check> {
    let (sphere, plane) = (al_oxide(), material("al_alloy", 7.0e10, 0.33, 2700.0));
    let (mu, e, r, speed) = (0.092, 0.98, 0.0025, 3.9);
    let inter = interaction(e, mu);
    // The wall is Al alloy: build the pair from both materials.
    let velocity = |theta: f64| Vector3::new(speed * theta.sin(), -speed * theta.cos(), 0.0);
    let run =
        |theta: f64| oblique_on_wall(&sphere, &plane, inter, r, velocity(theta), Vector3::zeros());
    // The transition is where the sphere leaves with zero contact-point slip: above it the
    // contact point still slides forward (rigid theory: sliding throughout), below it the slip
    // has been stopped or reversed. With the elastic tangential spring the friction impulse
    // already saturates a few degrees lower (micro-slip, Maw et al. 1976), but the rebound is
    // then the rigid sliding one, so the zero-slip angle is the rigid-body boundary. Scan down
    // from grazing incidence to the first sign change, then bisect.
    let slip_after = |theta: f64| {
        let (after, _) = run(theta);
        after.velocity.x + after.omega.z * r
    };
    let mut hi = 85f64.to_radians();
    let step = 2f64.to_radians();
    let mut lo = hi - step;
    while lo > 5f64.to_radians() && slip_after(lo) > 0.0 {
        hi = lo;
        lo -= step;
    }
    for _ in 0..12 {
        let mid = 0.5 * (lo + hi);
        if slip_after(mid) > 0.0 {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    let theory = (3.5 * mu * (1.0 + e)).atan().to_degrees();
    let found = (0.5 * (lo + hi)).to_degrees();
    let mut out = vec![Check::absolute(
        "co4_transition",
        "stick/slide transition angle (deg)",
        theory,
        found,
        1.0,
    )];
    let (after, rigid) = run(60f64.to_radians());
    out.push(Check::relative(
        "co4_sliding",
        "rebound spin at 60 deg (rad/s)",
        rigid.omega.z,
        after.omega.z,
        0.02,
    ));
    out.push(Check::relative(
        "co4_sliding",
        "rebound tangential velocity at 60 deg (m/s)",
        rigid.velocity.x,
        after.velocity.x,
        0.02,
    ));
    out
}

/// Normalised angle 2 v_c / (mu (1 + e) v_n) of a contact-point tangential velocity `vc`.
fn normalised(vc: f64, mu: f64, e: f64, vn: f64) -> f64 {
    2.0 * vc / (mu * (1.0 + e) * vn)
}

/// Test 5: constant normal velocity 5 m/s, varying tangential velocity, R = 10 um, e = 1,
/// mu = 0.3: gross sliding at psi1 = 10 matches the impulse solution (2 %); in the partial-slip
/// range (psi1 = 4, below gross sliding at psi1 = 7) the normalised recoil angle is negative
/// (tangential reversal). With the study's total-form spring the tangential vibration completes
/// almost a full period within one contact, so for psi1 below about 1.7 the recoil angle is
/// positive again (psi2 = 0.96 psi1 for steel); Maw et al.'s incremental theory differs there.
pub fn oblique_varying_tangential() -> Vec<Check> {
    let (mu, e, r, vn) = (0.3, 1.0, 1e-5, 5.0);
    let mut out = Vec::new();
    for m in [steel(), polyethylene()] {
        let name = format!("co5_{}", m.name);
        let vt = |psi1: f64| psi1 * mu * (1.0 + e) * vn / 2.0;
        let (sim, rigid) = oblique_on_plane(
            &m,
            interaction(e, mu),
            r,
            Vector3::new(vt(10.0), -vn, 0.0),
            Vector3::zeros(),
        );
        out.push(Check::relative(
            &name,
            "sliding rebound tangential velocity (m/s)",
            rigid.velocity.x,
            sim.velocity.x,
            0.02,
        ));
        out.push(Check::relative(
            &name,
            "sliding rebound spin (rad/s)",
            rigid.omega.z,
            sim.omega.z,
            0.02,
        ));
        let (sim, _) = oblique_on_plane(
            &m,
            interaction(e, mu),
            r,
            Vector3::new(vt(REVERSAL_PSI1), -vn, 0.0),
            Vector3::zeros(),
        );
        let psi2 = normalised(
            contact_velocity(&sim, &RigidBody::wall(), &Vector3::y()).x,
            mu,
            e,
            vn,
        );
        out.push(Check::negative(
            &name,
            "recoil angle psi2 at psi1 = 4 (< 0: reversal)",
            psi2,
        ));
    }
    out
}

/// Test 6: sphere with initial spin 21 rad/s on a plane, v_n = 0.2 m/s, R = 0.1 m, mu = 0.4,
/// e = 0.5: sliding rebound velocity and spin match the impulse solution (2 %).
pub fn spinning_on_plane() -> Vec<Check> {
    let (mu, e, r, vn, w) = (0.4, 0.5, 0.1, 0.2, 21.0);
    let mut out = Vec::new();
    for m in [al_alloy(), nylon()] {
        let name = format!("co6_{}", m.name);
        let (sim, rigid) = oblique_on_plane(
            &m,
            interaction(e, mu),
            r,
            Vector3::new(0.0, -vn, 0.0),
            Vector3::new(0.0, 0.0, w),
        );
        out.push(Check::relative(
            &name,
            "sliding rebound tangential velocity (m/s)",
            rigid.velocity.x,
            sim.velocity.x,
            0.02,
        ));
        out.push(Check::relative(
            &name,
            "sliding rebound spin (rad/s)",
            rigid.omega.z,
            sim.omega.z,
            0.02,
        ));
    }
    out
}

/// Two-sphere oblique impact: sphere 0 (radius `r0`) hits sphere 1 (radius `r1`) from above.
pub fn two_spheres(
    m: &Material,
    inter: Interaction,
    init: [SphereInit; 2],
) -> ([RigidBody; 2], [RigidBody; 2]) {
    let pair = PairParams::new(m, m, &inter);
    let (r0, r1) = (init[0].radius, init[1].radius);
    let n = (init[0].position - init[1].position).normalize();
    let vn = -(init[0].velocity - init[1].velocity).dot(&n);
    let m_eff = mass(m, r0) * mass(m, r1) / (mass(m, r0) + mass(m, r1));
    let h = HertzImpact::new(pair.e_star, r0 * r1 / (r0 + r1), m_eff, vn);
    let dt = h.duration / STEPS_PER_CONTACT;
    let gap = (init[0].position - init[1].position).norm() - r0 - r1;
    let steps = (4.0 * STEPS_PER_CONTACT) as u64 + (gap / vn / dt) as u64;
    let rec = collide(
        impact_world(m, m, inter, &init, Partner::Sphere, dt),
        Partner::Sphere,
        steps,
    );
    let body = |s: &SphereInit| RigidBody::sphere(m.density, s.radius, s.velocity, s.omega);
    let rigid = sliding_impact(
        &body(&init[0]),
        &body(&init[1]),
        &n,
        inter.restitution,
        inter.sliding_friction,
    );
    let mut sim = [body(&init[0]), body(&init[1])];
    for (k, s) in sim.iter_mut().enumerate() {
        s.velocity = rec.after.velocity[k];
        s.omega = rec.after.angular_velocity[k];
    }
    (sim, [rigid.a, rigid.b])
}

/// Test 7: two identical spheres (R = 0.1 m), head-on at +-0.2 m/s, both spinning at
/// 22 rad/s: final tangential velocity and spin of the gross-sliding impulse solution (2 %).
pub fn spinning_pair() -> Vec<Check> {
    let (mu, e, r, v, w) = (0.4, 0.5, 0.1, 0.2, 22.0);
    let mut out = Vec::new();
    for m in [al_alloy(), copper()] {
        let name = format!("co7_{}", m.name);
        let gap = 1e-4 * r;
        let init = [-1.0, 1.0].map(|s: f64| SphereInit {
            radius: r,
            position: Vector3::new(s * (r + gap), 0.0, 0.0),
            velocity: Vector3::new(-s * v, 0.0, 0.0),
            omega: Vector3::new(0.0, 0.0, w),
        });
        let (sim, rigid) = two_spheres(&m, interaction(e, mu), init);
        out.push(Check::relative(
            &name,
            "sliding rebound tangential velocity (m/s)",
            rigid[0].velocity.y,
            sim[0].velocity.y,
            0.02,
        ));
        out.push(Check::relative(
            &name,
            "sliding rebound spin (rad/s)",
            rigid[0].omega.z,
            sim[0].omega.z,
            0.02,
        ));
    }
    out
}

/// Test 8: sphere of radius R hits a resting sphere of radius 5 R obliquely (v_n = 0.2 m/s):
/// gross sliding at psi1 = 10 matches the impulse solution (2 %), reversal at psi1 = 4.
pub fn unequal_spheres() -> Vec<Check> {
    let (mu, e, r, vn) = (0.4, 0.5, 0.02, 0.2);
    let mut out = Vec::new();
    for m in [al_alloy(), nylon()] {
        let name = format!("co8_{}", m.name);
        let gap = 1e-4 * r;
        let init = |psi1: f64| {
            let vt = psi1 * mu * (1.0 + e) * vn / 2.0;
            [
                SphereInit {
                    radius: r,
                    position: Vector3::new(0.0, 6.0 * r + gap, 0.0),
                    velocity: Vector3::new(vt, -vn, 0.0),
                    omega: Vector3::zeros(),
                },
                SphereInit {
                    radius: 5.0 * r,
                    position: Vector3::zeros(),
                    velocity: Vector3::zeros(),
                    omega: Vector3::zeros(),
                },
            ]
        };
        let (sim, rigid) = two_spheres(&m, interaction(e, mu), init(10.0));
        out.push(Check::relative(
            &name,
            "sliding rebound tangential velocity (m/s)",
            rigid[0].velocity.x,
            sim[0].velocity.x,
            0.02,
        ));
        out.push(Check::relative(
            &name,
            "sliding rebound spin (rad/s)",
            rigid[0].omega.z,
            sim[0].omega.z,
            0.02,
        ));
        let (sim, _) = two_spheres(&m, interaction(e, mu), init(REVERSAL_PSI1));
        let vc = contact_velocity(&sim[0], &sim[1], &Vector3::y()).x;
        out.push(Check::negative(
            &name,
            "recoil angle psi2 at psi1 = 4 (< 0: reversal)",
            normalised(vc, mu, e, vn),
        ));
    }
    out
}
