//! Calibration (guide 4.3): fit sliding and rolling friction so that simulated angles of repose
//! and final discharge angles match the measured ones.
//!
//! The calibration file and its operating points (manifests measured by the photo pipeline, or
//! angles given directly), and the contact parameters, are [`crate::config::calibration`].
//!
//! - [`point`]: one operating point at one parameter vector — the cached settled bed (common
//!   random numbers), warm-up, rendered frames measured like the photos.
//! - [`objective`]: the problem, an argmin `CostFunction` that only computes (MAE in degrees,
//!   penalties).
//! - [`store`]: every point evaluation on disk under a hash of its inputs (resume, no rework),
//!   as a caching layer over the problem.
//! - [`search`]: the log and memo of evaluations, their observers ([`observe`]: the JSONL log,
//!   the progress), and the budget and convergence test as the solver's `terminate()`.
//! - [`space`]: the unit cube, log space for rolling friction, the Latin-hypercube design.
//! - [`confirm`]: the search's best candidates again on more beds; the best on average wins.
//! - [`status`]: where a calibration stands, from its log (`calibrate --status`).
//! - [`solve`]: design -> Nelder–Mead or particle swarm -> confirmation -> sensitivity ->
//!   [`report`] (and [`html`]: report.html, the same in pictures).

pub mod bayes;
pub mod confirm;
pub mod html;
pub mod objective;
pub mod observe;
pub mod point;
pub mod report;
pub mod search;
pub mod sequential;
pub mod solve;
pub mod space;
pub mod status;
pub mod store;
pub mod surrogate;
pub mod synthetic;
pub mod uncertainty;

pub use crate::config::calibration::Calibration;
pub use report::Outcome;
pub use solve::{CalibrateError, RunOptions, calibrate};
