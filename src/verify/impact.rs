//! A single-collision harness: two spheres, or a sphere and a plane, run through one contact.

use nalgebra::Vector3;

use crate::dem::{
    Interaction, Material, Motion, PairTable, Particles, Shape, Wall, World, WorldSettings,
};

/// Initial state of one sphere.
#[derive(Clone, Copy, Debug)]
pub struct SphereInit {
    /// Radius, m.
    pub radius: f64,
    /// Centre, m.
    pub position: Vector3<f64>,
    /// Velocity, m/s.
    pub velocity: Vector3<f64>,
    /// Angular velocity, rad/s.
    pub omega: Vector3<f64>,
}

/// What the partner of sphere 0 is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Partner {
    /// The plane y = 0 (sphere 0 above it), made of the second material.
    Plane,
    /// Sphere 1, made of the second material.
    Sphere,
}

/// Measured quantities of the collision.
#[derive(Clone, Debug)]
pub struct ImpactRecord {
    /// Largest overlap, m.
    pub max_overlap: f64,
    /// Largest force magnitude on sphere 0, N.
    pub max_force: f64,
    /// Time from first touch to separation (interpolated), s.
    pub duration: f64,
    /// The particles after separation.
    pub after: Particles,
}

/// Builds the world: sphere 0 of material `a`, the partner of material `b`, all pairs with the
/// same `interaction`, no gravity.
pub fn impact_world(
    a: &Material,
    b: &Material,
    interaction: Interaction,
    spheres: &[SphereInit],
    partner: Partner,
    dt: f64,
) -> World {
    let table = PairTable::new(
        vec![a.clone(), b.clone()],
        &[
            (0, 0, interaction),
            (0, 1, interaction),
            (1, 1, interaction),
        ],
    )
    .expect("verification materials are valid");
    let mut particles = Particles::default();
    for (k, s) in spheres.iter().enumerate() {
        let i = particles.push(&table, k.min(1), s.radius, s.position);
        particles.velocity[i] = s.velocity;
        particles.angular_velocity[i] = s.omega;
    }
    let walls = match partner {
        Partner::Plane => vec![Wall {
            name: "plane".into(),
            shape: Shape::Plane {
                point: Vector3::zeros(),
                normal: Vector3::y(),
            },
            material: 1,
            motion: Motion::FIXED,
        }],
        Partner::Sphere => Vec::new(),
    };
    World::new(
        particles,
        walls,
        table,
        Vector3::zeros(),
        dt,
        WorldSettings::default(),
    )
    .expect("verification set-up is valid")
}

/// Overlap of sphere 0 with its partner, m (negative when apart).
pub fn overlap(world: &World, partner: Partner) -> f64 {
    let p = &world.particles;
    match partner {
        Partner::Plane => p.radius[0] - p.position[0].y,
        Partner::Sphere => p.radius[0] + p.radius[1] - (p.position[0] - p.position[1]).norm(),
    }
}

/// Steps until the spheres have touched and separated again (at most `max_steps`).
pub fn collide(mut world: World, partner: Partner, max_steps: u64) -> ImpactRecord {
    let dt = world.dt;
    let mut prev = overlap(&world, partner);
    let (mut start, mut end) = (None, None);
    let (mut max_overlap, mut max_force) = (0.0_f64, 0.0_f64);
    for _ in 0..max_steps {
        world.step().expect("verification impacts are stable");
        let ov = overlap(&world, partner);
        let t = world.time;
        if ov > 0.0 {
            if start.is_none() {
                start = Some(t - dt * ov / (ov - prev));
            }
            max_overlap = max_overlap.max(ov);
            max_force = max_force.max(world.particles.force[0].norm());
        } else if start.is_some() {
            end = Some(t - dt * ov / (ov - prev));
            break;
        }
        prev = ov;
    }
    let duration = match (start, end) {
        (Some(s), Some(e)) => e - s,
        _ => f64::NAN,
    };
    ImpactRecord {
        max_overlap,
        max_force,
        duration,
        after: world.particles,
    }
}
