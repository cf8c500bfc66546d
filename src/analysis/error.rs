//! The error type shared by all analysis functions.

use std::path::PathBuf;

/// Everything that can go wrong in the analysis, naming what is wrong.
#[derive(Debug, thiserror::Error)]
pub enum AnalysisError {
    /// The sample data are inconsistent (lengths, ordering, non-finite values).
    #[error("invalid samples: {0}")]
    InvalidSamples(String),
    /// The drum description is unusable (non-positive or non-finite sizes).
    #[error("invalid drum description: {0}")]
    InvalidDrum(String),
    /// A parameter of an analysis function is out of range.
    #[error("invalid parameter `{name}`: {reason}")]
    InvalidParameter {
        /// Name of the parameter.
        name: &'static str,
        /// Why it was rejected.
        reason: String,
    },
    /// The run is too short for the requested analysis window.
    #[error(
        "no complete {ordinal} revolution in the samples: the run lasted {lasted:.2} revolutions, {what} needs at least {needed}"
    )]
    NotEnoughRevolutions {
        /// The revolution that is missing, e.g. "2nd".
        ordinal: &'static str,
        /// How many revolutions the samples span, (t_last - t_0) / T.
        lasted: f64,
        /// The analysis that needs it, e.g. "the porosity report".
        what: &'static str,
        /// How many revolutions are needed.
        needed: u32,
    },
    /// An analysis window holds no samples.
    #[error("no samples in the analysis window: {0}")]
    EmptyWindow(String),
    /// Study-level plots were asked for without data.
    #[error("no study data: {0}")]
    NoData(String),
    /// Writing a file failed.
    #[error("cannot write {path}: {source}")]
    Io {
        /// The file being written.
        path: PathBuf,
        /// The underlying I/O error.
        source: std::io::Error,
    },
    /// Reading a file an earlier analysis wrote failed.
    #[error("cannot read {path}: {message}")]
    Read {
        /// The file being read.
        path: PathBuf,
        /// What is wrong with it.
        message: String,
    },
    /// Drawing a plot failed.
    #[error("cannot draw plot {path}: {message}")]
    Plot {
        /// The plot file being produced.
        path: PathBuf,
        /// What plotters reported.
        message: String,
    },
    /// Encoding or saving a PNG failed.
    #[error("cannot save image {path}: {source}")]
    Image {
        /// The image file being written.
        path: PathBuf,
        /// The underlying image error.
        source: image::ImageError,
    },
}

/// Result alias for the analysis functions.
pub type Result<T> = std::result::Result<T, AnalysisError>;
