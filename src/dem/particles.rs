//! Spheres in struct-of-arrays storage (SPEC 1).

use nalgebra::Vector3;

use super::material::PairTable;

/// All particles of a world, one entry per particle in every array; the index is the id.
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
        self.position.len() - 1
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
