//! Typed errors of the photo pipeline. Every error about a photo names the file.

use std::path::PathBuf;

use super::DrumCircle;

/// What is wrong with one photo (without the file name; see [`PhotoError`]).
#[derive(Debug, thiserror::Error)]
pub enum PhotoProblem {
    /// The file could not be opened or read.
    #[error("cannot read the file: {0}")]
    Unreadable(#[source] std::io::Error),
    /// The file holds no bytes at all (a copy or a save that did not finish).
    #[error("the file is empty (0 bytes); copy or save the photo again")]
    EmptyFile,
    /// The file content is not an image format we decode (png, jpeg, tiff).
    #[error("not a supported image (png, jpeg or tiff): {0}")]
    UnknownFormat(String),
    /// The format was recognised but decoding failed: truncated or corrupt data.
    #[error("truncated or corrupt {format} image data: {detail}")]
    Corrupt {
        /// The recognised format.
        format: String,
        /// The decoder's message.
        detail: String,
    },
    /// The image has (almost) no contrast at all.
    #[error(
        "uniform image: grey levels span only {spread} (1st to 99th percentile); \
         nothing can be measured"
    )]
    Uniform {
        /// Spread of grey levels, 0..255.
        spread: u8,
    },
    /// The drum circle does not lie inside the image.
    #[error(
        "drum circle (centre {:.1},{:.1}, radius {:.1} px) lies partly outside the \
         {width}x{height} image; check the drum centre and radius",
        circle.cx, circle.cy, circle.radius
    )]
    DrumOutsideImage {
        /// The circle that was given or detected.
        circle: DrumCircle,
        /// Image width, pixels.
        width: u32,
        /// Image height, pixels.
        height: u32,
    },
    /// The analysed disc holds more pixels than the Otsu threshold can count.
    #[error(
        "the analysed drum disc holds {pixels} pixels, more than the {max} the Otsu threshold \
         counts; analyse the drum at a reduced resolution (PhotoOptions::max_analysis_diameter_px, \
         default 800)"
    )]
    DiscTooLarge {
        /// Pixels in the analysed disc.
        pixels: usize,
        /// The most that can be counted.
        max: usize,
    },
    /// The drum rim could not be detected; give the drum centre and radius instead.
    #[error("drum rim not found ({0}); give the drum centre and radius explicitly")]
    RimNotFound(String),
    /// No bed was found in the drum.
    #[error("empty drum: {0}")]
    EmptyDrum(String),
    /// Too few free-surface points to fit a line.
    #[error("no usable free surface: {points} boundary points in the fit window (need {needed})")]
    NoSurface {
        /// Points found.
        points: usize,
        /// Points needed.
        needed: usize,
    },
    /// The measurement failed with the bed polarity given, and the image looks like the other
    /// one: the class the given polarity calls the empty drum lies lower in the drum.
    #[error(
        "{cause}; the bed was taken to be {given}, but the {looks} pixels lie lower in the drum: \
         the image looks like a {looks} bed; try --bed {looks} (bed = \"{looks}\" in a \
         manifest) or auto"
    )]
    WrongPolarity {
        /// The polarity given: "light" or "dark".
        given: &'static str,
        /// The polarity the image looks like.
        looks: &'static str,
        /// The failure with the given polarity.
        cause: Box<PhotoProblem>,
    },
    /// Writing an output image failed.
    #[error("cannot write the overlay {}: {source}", path.display())]
    OverlayWrite {
        /// The overlay file.
        path: PathBuf,
        /// The encoder or io error.
        #[source]
        source: image::ImageError,
    },
}

/// A problem with one named photo.
#[derive(Debug, thiserror::Error)]
#[error("photo {}: {problem}", file.display())]
pub struct PhotoError {
    /// The photo file (as given).
    pub file: PathBuf,
    /// What is wrong.
    pub problem: PhotoProblem,
}

impl PhotoError {
    /// Attach a file name to a problem.
    pub fn new(file: impl Into<PathBuf>, problem: PhotoProblem) -> Self {
        PhotoError {
            file: file.into(),
            problem,
        }
    }
}

/// An invalid measurement option: names the option, its value and what would fix it.
#[derive(Debug, Clone, thiserror::Error)]
#[error("option {field} = {value} is invalid: {hint}")]
pub struct OptionsError {
    /// The option's name.
    pub field: &'static str,
    /// Its value, formatted.
    pub value: String,
    /// What would fix it.
    pub hint: &'static str,
}

/// Check `cond` or return an [`OptionsError`].
pub(crate) fn require(
    cond: bool,
    field: &'static str,
    value: impl std::fmt::Display,
    hint: &'static str,
) -> Result<(), OptionsError> {
    if cond {
        Ok(())
    } else {
        Err(OptionsError {
            field,
            value: value.to_string(),
            hint,
        })
    }
}
