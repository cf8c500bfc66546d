//! Stage "kick and drift": the opening half kick and drift of velocity Verlet (guide 1.6),
//! run on its own at the first step of each `World::run`; between two steps of one run the
//! gather stage does it fused with the closing kick.

use nalgebra::Vector3;

use super::{GATHER_CHUNK, part};
use crate::dem::particles::Particles;
use crate::dem::simd::shared::Chunks;
use crate::dem::simd::team::{MaxF64, Team};

/// Opening half kick and drift of velocity Verlet; returns the largest displacement (m) from
/// `reference` (the positions at the last neighbour build).
pub fn kick_drift(p: &mut Particles, reference: &[Vector3<f64>], dt: f64, team: &Team) -> f64 {
    let h = 0.5 * dt;
    let Particles {
        position,
        velocity,
        angular_velocity,
        force,
        torque,
        inv_mass,
        inv_inertia,
        ..
    } = p;
    let (force, torque, inv_mass, inv_inertia) = (&*force, &*torque, &*inv_mass, &*inv_inertia);
    let n = position.len();
    let ch = GATHER_CHUNK;
    let parts = (
        Chunks::new(&mut position[..n], ch),
        Chunks::new(&mut velocity[..n], ch),
        Chunks::new(&mut angular_velocity[..n], ch),
    );
    let worst = MaxF64::new();
    team.for_each_mut(n.div_ceil(ch), parts, |c, (pos, vel, omg)| {
        let lo = c * ch;
        let len = pos.len();
        let (vel, omg) = (&mut vel[..len], &mut omg[..len]);
        let (force, torque, inv_mass, inv_inertia, reference) = (
            part(force, lo, len),
            part(torque, lo, len),
            part(inv_mass, lo, len),
            part(inv_inertia, lo, len),
            part(reference, lo, len),
        );
        let mut w = 0.0_f64;
        for k in 0..len {
            vel[k] += force[k] * (inv_mass[k] * h);
            omg[k] += torque[k] * (inv_inertia[k] * h);
            pos[k] += vel[k] * dt;
            w = w.max((pos[k] - reference[k]).norm_squared());
        }
        worst.put(w);
    });
    worst.get().sqrt()
}
