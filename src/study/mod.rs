//! The parameter study (guide 5.5) as a library: the grid's runs, the scenario each one is
//! given, whether its folder holds it finished and analysed, and the study-level tables. The
//! study file is `config::study`; [`run_study`] runs the grid.

mod grid;
mod run;

pub use grid::{Run, complete, scenario_text, summary_markdown, write_csv};
pub use run::{
    RemoteRuns, StudyError, StudyEvent, StudyOptions, run_study, run_study_with,
    simulate_and_analyze,
};
