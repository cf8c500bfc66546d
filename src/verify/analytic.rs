//! Closed-form references: the rigid-body impulse solution of an impact with Coulomb friction
//! (Chung & Ooi 2011, Maw et al. 1976 limit of gross sliding). Hertz theory is in
//! `dem::timestep::HertzImpact`.

use nalgebra::Vector3;

/// A rigid sphere (or a wall: infinite mass and inertia, zero radius contribution).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RigidBody {
    /// Mass, kg (`f64::INFINITY` for a wall).
    pub mass: f64,
    /// Moment of inertia, kg m^2 (`f64::INFINITY` for a wall).
    pub inertia: f64,
    /// Radius, m (distance from the centre to the contact point).
    pub radius: f64,
    /// Velocity, m/s.
    pub velocity: Vector3<f64>,
    /// Angular velocity, rad/s.
    pub omega: Vector3<f64>,
}

impl RigidBody {
    /// A solid sphere of density `density` (kg/m^3).
    pub fn sphere(density: f64, radius: f64, velocity: Vector3<f64>, omega: Vector3<f64>) -> Self {
        let mass = density * 4.0 / 3.0 * std::f64::consts::PI * radius.powi(3);
        RigidBody {
            mass,
            inertia: 0.4 * mass * radius * radius,
            radius,
            velocity,
            omega,
        }
    }

    /// A fixed wall.
    pub fn wall() -> Self {
        RigidBody {
            mass: f64::INFINITY,
            inertia: f64::INFINITY,
            radius: 0.0,
            velocity: Vector3::zeros(),
            omega: Vector3::zeros(),
        }
    }
}

/// Outcome of the impulse solution.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImpulseOutcome {
    /// Body a after the impact.
    pub a: RigidBody,
    /// Body b after the impact.
    pub b: RigidBody,
    /// True when the contact slides throughout (the outcome is then exact for the model).
    pub gross_sliding: bool,
}

/// Contact-point velocity of a relative to b, with `n` the unit normal from b to a.
pub fn contact_velocity(a: &RigidBody, b: &RigidBody, n: &Vector3<f64>) -> Vector3<f64> {
    a.velocity - b.velocity - (a.omega * a.radius + b.omega * b.radius).cross(n)
}

/// Impact of a on b with restitution `e` and sliding friction `mu`, assuming the contact slides
/// throughout (`gross_sliding` says whether that assumption holds): normal impulse
/// J_n = (1 + e) m* |v_n|, tangential impulse mu J_n against the initial slip.
pub fn sliding_impact(
    a: &RigidBody,
    b: &RigidBody,
    n: &Vector3<f64>,
    e: f64,
    mu: f64,
) -> ImpulseOutcome {
    let vc = contact_velocity(a, b, n);
    let vn = vc.dot(n);
    let vt = vc - n * vn;
    let inv_m = 1.0 / a.mass + 1.0 / b.mass;
    let jn = (1.0 + e) * (-vn) / inv_m;
    let slip = vt.norm();
    let t = if slip > 0.0 { vt / slip } else { vt };
    let jt = -t * (mu * jn);
    let impulse = n * jn + jt;
    let mut ra = *a;
    let mut rb = *b;
    ra.velocity += impulse / a.mass;
    rb.velocity -= impulse / b.mass;
    ra.omega += (-n * a.radius).cross(&jt) / a.inertia;
    rb.omega += (n * b.radius).cross(&(-jt)) / b.inertia;
    // Sliding holds while the friction impulse cannot stop the slip.
    let compliance = inv_m + a.radius.powi(2) / a.inertia + b.radius.powi(2) / b.inertia;
    ImpulseOutcome {
        a: ra,
        b: rb,
        gross_sliding: mu * jn * compliance < slip,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sphere_on_wall_sliding_spin_is_five_halves_mu() {
        let (e, mu, vn, r) = (0.5, 0.3, 2.0, 0.01);
        let a = RigidBody::sphere(1000.0, r, Vector3::new(10.0, -vn, 0.0), Vector3::zeros());
        let out = sliding_impact(&a, &RigidBody::wall(), &Vector3::y(), e, mu);
        assert!(out.gross_sliding);
        assert!((out.a.velocity.y - e * vn).abs() < 1e-12);
        assert!((out.a.velocity.x - (10.0 - mu * (1.0 + e) * vn)).abs() < 1e-12);
        // Spin 5/2 mu (1+e) vn / R, sense: rolling forward along +x is negative z.
        let w = 2.5 * mu * (1.0 + e) * vn / r;
        assert!((out.a.omega.z + w).abs() < 1e-9 * w);
    }

    #[test]
    fn sliding_threshold_is_seven_halves_mu() {
        let (e, mu) = (0.5, 0.3);
        let crit = 3.5 * mu * (1.0 + e);
        let hit = |vt: f64| {
            let a = RigidBody::sphere(1000.0, 0.01, Vector3::new(vt, -1.0, 0.0), Vector3::zeros());
            sliding_impact(&a, &RigidBody::wall(), &Vector3::y(), e, mu).gross_sliding
        };
        assert!(hit(crit * 1.01));
        assert!(!hit(crit * 0.99));
    }
}
