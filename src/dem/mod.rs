//! The DEM engine: soft spheres, Hertz–Mindlin contacts with constant-torque rolling resistance,
//! rotating rigid walls, velocity-Verlet stepping (SPEC 1).

pub mod contact;
pub mod damping;
pub mod forces;
pub mod material;
pub mod neighbours;
pub mod order;
pub mod pair_kernel;
#[cfg(target_arch = "x86_64")]
pub mod pair_kernel_avx2;
pub mod particles;
pub mod team;
pub mod timestep;
pub mod walls;
pub mod world;

pub use material::{Interaction, Material, PairParams, PairTable, Rolling, RollingUnit};
pub use particles::Particles;
pub use walls::{Motion, Shape, Wall};
pub use world::{Checkpoint, Energy, SimError, StageTimes, World, WorldSettings};
