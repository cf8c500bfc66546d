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
    /// The file content is not an image format we decode (png, jpeg, bmp, tiff).
    #[error("not a supported image (png, jpeg, bmp or tiff): {0}")]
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
    /// The drum circle reaches farther outside the image than the clipping allows.
    #[error(
        "{} (centre {:.1},{:.1}, radius {:.1} px) reaches {:.1} px outside the {width}x{height} \
         image, more than the {:.1} px (3 % of the radius) that is clipped; {}",
        if *given { "the drum circle given" } else { "the drum circle detected from the rim" },
        circle.cx, circle.cy, circle.radius, circle.overflow_px(*width, *height),
        super::MAX_OVERFLOW_FRAC * circle.radius,
        if *given {
            "check --drum-center X,Y and --drum-radius R (or centre_px and radius_px in the \
             manifest, or the frames' .json files): the centre in pixels from the top-left \
             pixel, the inner radius in pixels"
        } else {
            "the detection is wrong: give the circle with --drum-center X,Y --drum-radius R \
             (or centre_px and radius_px in the manifest)"
        }
    )]
    DrumOutsideImage {
        /// The circle that was given or detected.
        circle: DrumCircle,
        /// Image width, pixels.
        width: u32,
        /// Image height, pixels.
        height: u32,
        /// True when the circle was given (flags, manifest, frame metadata), false when detected.
        given: bool,
    },
    /// The image header claims more pixels than the decoding limit (checked before decoding).
    #[error(
        "the header claims {width}x{height} pixels ({:.1} megapixels), more than the limit of \
         {max_megapixels} megapixels, so it is not decoded (a damaged or crafted file would take \
         gigabytes of memory); if the photo really is that large, raise the limit with \
         --max-megapixels",
        f64::from(*width) * f64::from(*height) / 1e6
    )]
    TooManyPixels {
        /// Width in the header, pixels.
        width: u32,
        /// Height in the header, pixels.
        height: u32,
        /// The limit, megapixels.
        max_megapixels: f64,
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

impl PhotoProblem {
    /// Whether the problem is the user's input to fix (exit code 2: the file, its pixel count,
    /// or a drum circle that was given) rather than a measurement that failed on a readable
    /// photo (exit 1). Problems not listed as measurement failures (a new decoding limit, say)
    /// count as bad input.
    pub fn is_bad_input(&self) -> bool {
        match self {
            PhotoProblem::Uniform { .. }
            | PhotoProblem::RimNotFound(_)
            | PhotoProblem::EmptyDrum(_)
            | PhotoProblem::NoSurface { .. }
            | PhotoProblem::WrongPolarity { .. }
            | PhotoProblem::DiscTooLarge { .. }
            | PhotoProblem::OverlayWrite { .. } => false,
            PhotoProblem::DrumOutsideImage { given, .. } => *given,
            _ => true,
        }
    }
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
