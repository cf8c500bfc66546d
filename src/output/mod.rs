//! Files written by drumcal runs.
//!
//! - [`geometry`]: plain geometric input data shared with the renderer ([`geometry::Plate`]).
//! - [`safe`]: atomic writes, folder locks and checksummed records (results under faults).
//! - [`term`]: lines printed above the progress bar being drawn (from code that holds none).
//! - [`vtk`]: ParaView files: particle snapshots and wall geometry as XML PolyData (`.vtp`),
//!   and `.pvd` collections that turn a series of snapshots into one animated data set.

pub mod geometry;
pub mod safe;
pub mod term;
pub mod vtk;
