//! The DEM engine: soft spheres, Hertz–Mindlin contacts with constant-torque rolling resistance,
//! rotating rigid walls, velocity-Verlet stepping (guide 1).

pub mod contact;
pub mod damping;
pub mod lanes;
pub mod material;
pub mod neighbours;
pub mod order;
pub mod pair;
pub mod particles;
pub mod simd;
pub mod stage;
pub mod timestep;
pub mod walls;
pub mod world;

pub use material::{
    Interaction, Material, MaterialError, PairParams, PairTable, Rolling, RollingUnit,
};
pub use particles::Particles;
pub use simd::Kernel;
pub use walls::{Motion, Shape, Wall, WallError};
pub use world::{Checkpoint, Energy, SimError, StageTimes, World, WorldSettings};
