//! drumcal: DEM calibration of granular materials from rotating-drum photos.
//!
//! Layers, top to bottom: `cli` -> `verify` -> `dem`. See README.md and ../shared/SPEC.md.

pub mod cli;
pub mod dem;
pub mod verify;
