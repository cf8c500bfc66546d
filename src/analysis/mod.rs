//! Analysis of drumcal DEM runs (guide section 5): bulk porosity
//! ([`porosity`]), central-zone residence time ([`zones`]), trajectory plots
//! ([`trajectory`]) and porosity / study-level plots ([`plots`]).
//!
//! Conventions: drum axis along z (front wall z = 0, back wall z = L), gravity
//! -y, drum centre at (0, 0). Cross-section plots are front views: the
//! horizontal coordinate is -x, so the bed rises on the left of the picture.

pub mod error;
pub mod plots;
pub mod porosity;
pub mod record;
pub mod run;
pub mod samples;
pub mod trajectory;
pub mod zones;

pub use error::{AnalysisError, Result};
pub use plots::{StudyPoint, plot_distribution, plot_eps_s, plot_eps_s_vs_time, study_plots};
pub use porosity::{
    PorosityGrid, PorosityReport, particle_porosity, porosity_field, porosity_report,
};
pub use samples::{DrumInfo, Samples};
pub use trajectory::{TrajectoryOptions, TrajectoryPlot, plot_trajectory};
pub use zones::{ResidenceReport, Zone, ZoneMap, ZoneRule, analyze_residence, residence_report};
