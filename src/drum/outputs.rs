//! Output writers of a drum run: VTK snapshots for ParaView and rendered front-view frames.

use std::io;
use std::path::{Path, PathBuf};

use super::geometry::DrumGeometry;
use super::run::Observer;
use crate::dem::World;
use crate::output::geometry::Plate;
use crate::output::vtk::{
    ParticleFrame, WallGeometry, write_collection_pvd, write_particles_vtp, write_walls_vtp,
};
use crate::render::{FrontView, Scene, Sphere, render_frame, write_frame};

fn io_err(e: impl std::fmt::Display) -> io::Error {
    io::Error::other(e.to_string())
}

/// Current rotation angle of the drum, rad.
pub fn drum_angle(world: &World) -> f64 {
    world.walls.first().map_or(0.0, |w| w.motion.angle())
}

/// The plates of the drum at its current angle.
pub fn plates(world: &World, geometry: &DrumGeometry) -> Vec<Plate> {
    geometry
        .plates(drum_angle(world))
        .into_iter()
        .map(|p| Plate {
            points: p.points.iter().map(|q| [q.x, q.y]).collect(),
            thickness: geometry.plate_thickness,
        })
        .collect()
}

/// The render scene of the current state.
pub fn scene(world: &World, geometry: &DrumGeometry) -> Scene {
    Scene {
        drum_radius: geometry.radius,
        drum_length: geometry.length,
        plates: plates(world, geometry),
        particles: world
            .particles
            .position
            .iter()
            .zip(&world.particles.radius)
            .map(|(p, &radius)| Sphere {
                x: p.x,
                y: p.y,
                z: p.z,
                radius,
            })
            .collect(),
    }
}

/// VTK snapshots: `particles_NNNNN.vtp` and `walls_NNNNN.vtp` plus `particles.pvd` and
/// `walls.pvd` collections that open as one animated data set in ParaView.
pub struct VtkSnapshots {
    dir: PathBuf,
    interval: f64,
    particles: Vec<(f64, String)>,
    walls: Vec<(f64, String)>,
}

impl VtkSnapshots {
    /// Writes into `dir` every `interval` s.
    pub fn new(dir: &Path, interval: f64) -> io::Result<Self> {
        std::fs::create_dir_all(dir)?;
        Ok(VtkSnapshots {
            dir: dir.to_path_buf(),
            interval,
            particles: Vec::new(),
            walls: Vec::new(),
        })
    }
}

impl Observer for VtkSnapshots {
    fn interval(&self) -> f64 {
        self.interval
    }

    fn observe(&mut self, world: &World, geometry: &DrumGeometry) -> io::Result<()> {
        let k = self.particles.len();
        let p = &world.particles;
        // In id order, so that point k is the same particle in every snapshot (the engine
        // renumbers its particles now and then).
        let v3 = |a: &[nalgebra::Vector3<f64>]| {
            p.in_id_order(a)
                .iter()
                .map(|v| [v.x, v.y, v.z])
                .collect::<Vec<_>>()
        };
        let frame = ParticleFrame {
            time_s: world.time,
            ids: (0..p.len() as u32).collect(),
            positions: v3(&p.position),
            radii: p.in_id_order(&p.radius),
            velocities: v3(&p.velocity),
            angular_velocities: v3(&p.angular_velocity),
            materials: p.in_id_order(&p.material),
        };
        let pname = format!("particles_{k:05}.vtp");
        write_particles_vtp(&self.dir.join(&pname), &frame).map_err(io_err)?;
        let wname = format!("walls_{k:05}.vtp");
        let walls = WallGeometry {
            drum_radius: geometry.radius,
            drum_length: geometry.length,
            plates: plates(world, geometry),
        };
        write_walls_vtp(&self.dir.join(&wname), &walls).map_err(io_err)?;
        self.particles.push((world.time, pname));
        self.walls.push((world.time, wname));
        // Collections are rewritten each time so an interrupted run still opens.
        write_collection_pvd(&self.dir.join("particles.pvd"), &self.particles).map_err(io_err)?;
        write_collection_pvd(&self.dir.join("walls.pvd"), &self.walls).map_err(io_err)
    }

    fn state(&self) -> serde_json::Value {
        serde_json::json!({ "particles": self.particles, "walls": self.walls })
    }

    fn resume(&mut self, state: &serde_json::Value, _time: f64) -> io::Result<()> {
        self.particles = serde_json::from_value(state["particles"].clone()).map_err(io_err)?;
        self.walls = serde_json::from_value(state["walls"].clone()).map_err(io_err)?;
        Ok(())
    }
}

/// Rendered front views `frame_NNNNN.png` with their `frame_NNNNN.json` (pixel scale, drum
/// centre and radius in pixels, time, drum angle).
pub struct Frames {
    dir: PathBuf,
    interval: f64,
    view: FrontView,
    count: usize,
}

impl Frames {
    /// Renders into `dir` every `interval` s with `view`.
    pub fn new(dir: &Path, interval: f64, view: FrontView) -> io::Result<Self> {
        std::fs::create_dir_all(dir)?;
        Ok(Frames {
            dir: dir.to_path_buf(),
            interval,
            view,
            count: 0,
        })
    }
}

impl Observer for Frames {
    fn interval(&self) -> f64 {
        self.interval
    }

    fn observe(&mut self, world: &World, geometry: &DrumGeometry) -> io::Result<()> {
        let (img, meta) = render_frame(
            &scene(world, geometry),
            &self.view,
            world.time,
            drum_angle(world),
        )
        .map_err(io_err)?;
        let path = self.dir.join(format!("frame_{:05}.png", self.count));
        write_frame(&path, &img, &meta).map_err(io_err)?;
        self.count += 1;
        Ok(())
    }

    fn state(&self) -> serde_json::Value {
        serde_json::json!({ "count": self.count })
    }

    fn resume(&mut self, state: &serde_json::Value, _time: f64) -> io::Result<()> {
        self.count = state["count"].as_u64().unwrap_or(0) as usize;
        Ok(())
    }
}
