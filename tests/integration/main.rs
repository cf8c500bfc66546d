//! The integration test binary: one binary, one module per area.

mod analysis;
mod calibrate;
mod cli;
mod determinism;
mod drum;
mod verify_suite;
mod vision;
