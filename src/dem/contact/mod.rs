//! The contact law: normal -> tangential -> rolling, composed in `resolve`.
//!
//! Each part lives in its own module with its equations. The normal part returns a typed
//! `NormalOutput` that the tangential and rolling parts take as an argument; no part writes
//! state another part reads, except the tangential spring history owned by the contact.

pub mod normal;
pub mod rolling;
pub mod tangential;

use nalgebra::Vector3;

use crate::dem::material::PairParams;
pub use normal::{NormalOutput, hertz_energy, hertz_normal};

/// Geometry and inertia of one contact between particle i and a partner j (particle or wall).
#[derive(Clone, Copy, Debug)]
pub struct ContactPoint {
    /// Unit normal pointing from j towards i.
    pub normal: Vector3<f64>,
    /// Overlap delta_n, m (> 0 in contact).
    pub overlap: f64,
    /// Effective radius R*, m.
    pub r_eff: f64,
    /// Effective mass m*, kg.
    pub m_eff: f64,
    /// 1/I_i + 1/I_j, 1/(kg m^2).
    pub inv_inertia_sum: f64,
    /// Relative velocity of i with respect to j at the contact point, m/s.
    pub v_rel: Vector3<f64>,
    /// Relative angular velocity w_i - w_j, rad/s.
    pub w_rel: Vector3<f64>,
}

/// Force and torques of one contact.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactForce {
    /// Force on i, N (j gets the opposite).
    pub force: Vector3<f64>,
    /// Tangential force on i, N (part of `force`; the torques follow from it).
    pub tangential: Vector3<f64>,
    /// Rolling torque on i, N m (j gets the opposite).
    pub rolling: Vector3<f64>,
    /// Normal force magnitude, N.
    pub normal_force: f64,
}

/// Evaluates the contact law for one contact, updating its tangential history `spring`.
#[inline(always)]
pub fn resolve(
    p: &PairParams,
    c: &ContactPoint,
    spring: &mut Vector3<f64>,
    dt: f64,
) -> ContactForce {
    let v_n = c.v_rel.dot(&c.normal);
    let v_t = c.v_rel - c.normal * v_n;
    let normal = hertz_normal(p, c.r_eff, c.m_eff, c.overlap, v_n);
    let tangential = tangential::spring_coulomb(p, &normal, c.m_eff, spring, &c.normal, &v_t, dt);
    let rolling = rolling::constant_torque(p, &normal, c.r_eff, &c.w_rel, c.inv_inertia_sum, dt);
    ContactForce {
        force: c.normal * normal.force + tangential,
        tangential,
        rolling,
        normal_force: normal.force,
    }
}
