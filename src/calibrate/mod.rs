//! Calibration (SPEC 4.3): fit sliding and rolling friction so that simulated angles of repose
//! and final discharge angles match the measured ones.
//!
//! - [`config`]: the calibration file and its operating points (manifests measured by the photo
//!   pipeline, or angles given directly).
//! - [`point`]: one operating point at one parameter vector — the cached settled bed (common
//!   random numbers), warm-up, rendered frames measured like the photos.
//! - [`store`]: every point evaluation on disk under a hash of its inputs (resume, no rework).
//! - [`objective`]: the argmin `CostFunction` (MAE in degrees, penalties, budget).
//! - [`space`]: the unit cube, log space for rolling friction, the Latin-hypercube design.
//! - [`confirm`]: the search's best candidates again on more beds; the best on average wins.
//! - [`solve`]: design -> Nelder–Mead or particle swarm -> confirmation -> sensitivity ->
//!   [`report`].

pub mod config;
pub mod confirm;
pub mod objective;
pub mod point;
pub mod report;
pub mod solve;
pub mod space;
pub mod store;
pub mod synthetic;

pub use config::Calibration;
pub use solve::{Outcome, RunOptions, calibrate};
