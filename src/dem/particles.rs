//! Spheres in struct-of-arrays storage (guide 1).

use nalgebra::Vector3;

use super::material::PairTable;

/// All particles of a world, one entry per particle in every array. A world renumbers its
/// particles now and then so that neighbours in space are neighbours in memory
/// (`WorldSettings::sort_interval`); `id` is what stays: the index at which each was pushed.
#[derive(Clone, Debug, Default)]
pub struct Particles {
    /// Centre position, m.
    pub position: Vec<Vector3<f64>>,
    /// Velocity, m/s.
    pub velocity: Vec<Vector3<f64>>,
    /// Angular velocity, rad/s.
    pub angular_velocity: Vec<Vector3<f64>>,
    /// Total force of the last step (contacts and gravity), N. Written by the last step of
    /// each `World::run` (the steps before it keep theirs in registers), so a run that fails
    /// part way leaves an earlier step's.
    pub force: Vec<Vector3<f64>>,
    /// Total torque of the last step, N m (written as `force` is).
    pub torque: Vec<Vector3<f64>>,
    /// Radius, m.
    pub radius: Vec<f64>,
    /// Mass m = rho 4/3 pi R^3, kg.
    pub mass: Vec<f64>,
    /// 1/m, 1/kg.
    pub inv_mass: Vec<f64>,
    /// 1/I with I = 2/5 m R^2, 1/(kg m^2); zero for a particle whose rotation is frozen.
    pub inv_inertia: Vec<f64>,
    /// Material index into the pair table.
    pub material: Vec<u16>,
    /// The particle's id: its index when it was pushed (a permutation of 0..len).
    pub id: Vec<u32>,
}

impl Particles {
    /// Number of particles.
    pub fn len(&self) -> usize {
        self.position.len()
    }

    /// True when there are no particles.
    pub fn is_empty(&self) -> bool {
        self.position.is_empty()
    }

    /// Adds a sphere of radius `radius` (m) made of material `material` at rest at `position`;
    /// returns its index.
    pub fn push(
        &mut self,
        table: &PairTable,
        material: usize,
        radius: f64,
        position: Vector3<f64>,
    ) -> usize {
        let density = table.materials()[material].density;
        let mass = density * 4.0 / 3.0 * std::f64::consts::PI * radius.powi(3);
        let inertia = 0.4 * mass * radius * radius;
        self.position.push(position);
        self.velocity.push(Vector3::zeros());
        self.angular_velocity.push(Vector3::zeros());
        self.force.push(Vector3::zeros());
        self.torque.push(Vector3::zeros());
        self.radius.push(radius);
        self.mass.push(mass);
        self.inv_mass.push(1.0 / mass);
        self.inv_inertia.push(1.0 / inertia);
        self.material.push(material as u16);
        self.id.push(self.id.len() as u32);
        self.position.len() - 1
    }

    /// Renumbers the particles: the new particle k is the old particle `order[k]` (`order` is
    /// a permutation of 0..len).
    pub fn permute(&mut self, order: &[u32]) {
        // Into the arrays' own memory, so that renumbering never reallocates them.
        fn apply<T: Copy>(a: &mut [T], order: &[u32]) {
            let moved: Vec<T> = order.iter().map(|&o| a[o as usize]).collect();
            a.copy_from_slice(&moved);
        }
        assert_eq!(order.len(), self.len(), "a permutation of every particle");
        apply(&mut self.position, order);
        apply(&mut self.velocity, order);
        apply(&mut self.angular_velocity, order);
        apply(&mut self.force, order);
        apply(&mut self.torque, order);
        apply(&mut self.radius, order);
        apply(&mut self.mass, order);
        apply(&mut self.inv_mass, order);
        apply(&mut self.inv_inertia, order);
        apply(&mut self.material, order);
        apply(&mut self.id, order);
    }

    /// Where each id is now: `index_of()[id]` is the particle's index.
    pub fn index_of(&self) -> Vec<u32> {
        super::order::inverse(&self.id)
    }

    /// The values of a per-particle array in id order (particle 0 as pushed first, ...): what
    /// outputs that follow particles over time write.
    pub fn in_id_order<T: Copy>(&self, a: &[T]) -> Vec<T> {
        assert_eq!(a.len(), self.len(), "one value per particle");
        let mut out = a.to_vec();
        for (k, &id) in self.id.iter().enumerate() {
            out[id as usize] = a[k];
        }
        out
    }

    /// Moment of inertia of particle `i`, kg m^2 (infinite when frozen).
    pub fn inertia(&self, i: usize) -> f64 {
        1.0 / self.inv_inertia[i]
    }

    /// Locks the rotation of particle `i` (infinite moment of inertia), e.g. for a sliding block.
    pub fn freeze_rotation(&mut self, i: usize) {
        self.inv_inertia[i] = 0.0;
        self.angular_velocity[i] = Vector3::zeros();
    }

    /// Largest radius, m (0 when empty).
    pub fn max_radius(&self) -> f64 {
        self.radius.iter().copied().fold(0.0, f64::max)
    }

    /// Smallest radius, m (infinite when empty).
    pub fn min_radius(&self) -> f64 {
        self.radius.iter().copied().fold(f64::INFINITY, f64::min)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_permutation_moves_every_array_and_ids_find_the_particles_again() {
        let table = crate::dem::simd::portable::tests::table(0.3, 0.0, 0.0);
        let mut p = Particles::default();
        for k in 0..5 {
            p.push(
                &table,
                0,
                0.01 + 0.001 * k as f64,
                Vector3::new(k as f64, 0.0, 0.0),
            );
            p.velocity[k] = Vector3::new(0.0, k as f64, 0.0);
        }
        let before = p.clone();
        p.permute(&[3, 0, 4, 1, 2]);
        assert_eq!(p.id, vec![3, 0, 4, 1, 2]);
        for k in 0..5 {
            let old = p.id[k] as usize;
            assert_eq!(p.position[k], before.position[old]);
            assert_eq!(p.velocity[k], before.velocity[old]);
            assert_eq!(p.radius[k], before.radius[old]);
            assert_eq!(p.mass[k], before.mass[old]);
            assert_eq!(p.index_of()[old], k as u32);
        }
        assert_eq!(p.in_id_order(&p.position), before.position);
        assert_eq!(p.in_id_order(&p.radius), before.radius);
    }
}
