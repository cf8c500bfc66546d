//! drumcal: DEM calibration of granular materials from rotating-drum photos.
//!
//! Layers, top to bottom: `cli` -> `verify` -> `dem`. See README.md and ../shared/SPEC.md.

pub mod analysis;
pub mod calibrate;
pub mod cli;
pub mod config;
pub mod dem;
pub mod drum;
pub mod output;
pub mod plot;
pub mod render;
pub mod study;
pub mod verify;
pub mod vision;
