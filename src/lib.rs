//! drumcal: fits DEM contact parameters of granular materials to photos of rotating drums, and
//! runs the drum studies that use them.
//!
//! Layers, bottom to top (a layer uses only the layers below it):
//! - `dem` (the engine: particles, contact law, walls, neighbour lists, the time step) and
//!   `output` (VTK writers) use no other module of the crate;
//! - `verify` (the analytic benchmarks) uses `dem`; `render` (front views of a drum) uses
//!   `output`; `vision` (the photo pipeline) uses `render` only for a rendered frame's circle,
//!   never the engine; `plot` is the shared plotting plumbing;
//! - `config` (the input files) and `drum` (geometry, filling, settled-bed cache, run loop)
//!   build on `dem`, `output`, `render` and `vision`;
//! - `analysis` (drum studies) uses `dem`, `drum` and `plot`; `calibrate` (the fit) uses
//!   `config`, `dem`, `drum`, `render`, `vision` and `plot`;
//! - `simulation` (a scenario run into its folder: bed, resume, writers, summary) uses `config`,
//!   `drum`, `analysis` and `render`; `study` (the parameter grid) uses `simulation`;
//! - the binary (src/main.rs and its `cli` module, outside this library) parses the commands,
//!   calls one function of the modules above and prints; it maps errors to exit codes.
//!
//! The user's guide is README.md; the method (equations and choices, with the section numbers
//! the code cites as "guide x.y") is docs/guide.md.

pub mod analysis;
pub mod calibrate;
pub mod config;
pub mod dem;
pub mod drum;
pub mod exec;
pub mod output;
pub mod plot;
pub mod render;
pub mod simulation;
pub mod study;
pub mod verify;
pub mod vision;
