//! The dynamic angle of repose of one photo and of a batch (guide 4.1).
//!
//! Per photo: greyscale -> whole-image contrast check -> drum circle (given or detected) ->
//! [`binarize`] (reduction to the analysis resolution, illumination flattening, Otsu or fixed
//! threshold, polarity) -> [`clean`]
//! (opening + closing) -> [`find_bed`] (largest region on the drum bottom) ->
//! [`extract_surface`] (top of the bed per column, minus the wall margin) ->
//! [`fit_surface_line`] (least squares over the chosen window) -> angle.

use std::path::{Path, PathBuf};

use image::GrayImage;
use rayon::prelude::*;

use super::bed::{clean, extract_surface, find_bed};
use super::binarize::{BinarizeSettings, BinaryDrum, binarize, check_contrast};
pub use super::binarize::{Illumination, ThresholdMethod};
use super::error::{OptionsError, PhotoError, PhotoProblem, require};
pub use super::fit::FitWindow;
use super::fit::fit_surface_line;
use super::image_io::{DEFAULT_MAX_MEGAPIXELS, load_grey_limited};
use super::overlay::{overlay_paths, write_repose_overlay};
pub use super::report::ReposeMeasurement;
use super::report::{ImageAngle, ReposeReport, mean_and_std};
use super::resample::{DEFAULT_MAX_ANALYSIS_DIAMETER_PX, MIN_ANALYSIS_DIAMETER_PX};
use super::rim::{RimOptions, detect_drum_circle};
use super::rim_set::{SET_SAMPLE, SetCircle};
use super::surface::{fit_cubic, interface_fluctuation};
use super::{CircleSource, DrumCircle, Polarity, RotationSense};

/// Settings shared by the repose and discharge measurements: how a photo becomes a binary
/// bed mask.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PhotoOptions {
    /// Drum circle in pixels; `None` detects it from the rim in every photo.
    pub drum: Option<DrumCircle>,
    /// Which class is the bed (default auto: the class lying lower in the drum).
    pub polarity: Polarity,
    /// Rotation sense in the photo (default clockwise).
    pub sense: RotationSense,
    /// Threshold choice (default Otsu over the analysed disc).
    pub threshold: ThresholdMethod,
    /// Illumination flattening (default: planar gradient removal, harmless without one).
    pub illumination: Illumination,
    /// Fraction of the drum radius excluded at the rim before binarizing (default 0.03: the
    /// rim ring, its reflections and the wall's shadow; about 0.4 particle diameters at the
    /// study's 10 mm / 500 mm scale).
    pub rim_exclusion: f64,
    /// Radius of the morphological opening and closing, as a fraction of the drum radius
    /// (default 0.006, rounded to whole pixels, at least 1: 3 px on a 500 px radius, i.e.
    /// 0.15 particle diameters; removes noise specks and fills inter-particle gaps without
    /// moving a straight boundary).
    pub clean_radius_frac: f64,
    /// Rim detection settings (used when `drum` is `None`).
    pub rim: RimOptions,
    /// Largest drum diameter (pixels) analysed at full resolution (default
    /// `Some(`[`DEFAULT_MAX_ANALYSIS_DIAMETER_PX`]`)`; `None`: always full resolution). A
    /// larger drum is binarized, cleaned and measured on a copy of its crop reduced by the
    /// smallest integer factor that brings the diameter to this limit, by area averaging (see
    /// [`super::resample`]). `clean_radius_frac` then applies to the reduced radius; the
    /// boundary points, the fitted line and `residual_px` stay in photo pixels.
    pub max_analysis_diameter_px: Option<u32>,
    /// Largest photo decoded, megapixels (default [`DEFAULT_MAX_MEGAPIXELS`]): the size in a
    /// photo's header is checked before decoding.
    pub max_megapixels: f64,
}

impl Default for PhotoOptions {
    fn default() -> Self {
        PhotoOptions {
            drum: None,
            polarity: Polarity::Auto,
            sense: RotationSense::Clockwise,
            threshold: ThresholdMethod::Otsu,
            illumination: Illumination::Plane,
            rim_exclusion: 0.03,
            clean_radius_frac: 0.006,
            rim: RimOptions::default(),
            max_analysis_diameter_px: Some(DEFAULT_MAX_ANALYSIS_DIAMETER_PX),
            max_megapixels: DEFAULT_MAX_MEGAPIXELS,
        }
    }
}

impl PhotoOptions {
    /// Check the values; errors name the option.
    pub fn validate(&self) -> Result<(), OptionsError> {
        if let Some(c) = self.drum {
            require(
                c.radius > 0.0 && c.radius.is_finite() && c.cx.is_finite() && c.cy.is_finite(),
                "drum radius",
                c.radius,
                "give a positive, finite drum radius and centre in pixels",
            )?;
        }
        require(
            (0.0..0.5).contains(&self.rim_exclusion),
            "rim_exclusion",
            self.rim_exclusion,
            "use a fraction of the radius in [0, 0.5)",
        )?;
        require(
            (0.0..=0.05).contains(&self.clean_radius_frac),
            "clean_radius_frac",
            self.clean_radius_frac,
            "use a fraction of the radius in [0, 0.05]",
        )?;
        if let Some(d) = self.max_analysis_diameter_px {
            require(
                d >= MIN_ANALYSIS_DIAMETER_PX,
                "max_analysis_diameter_px",
                d,
                "use at least 100 px, or none for the full resolution",
            )?;
        }
        require(
            self.max_megapixels.is_finite() && self.max_megapixels > 0.0,
            "max_megapixels",
            self.max_megapixels,
            "give the largest photo to decode in megapixels (> 0; default 100)",
        )?;
        require(
            self.rim.iterations > 0,
            "rim.iterations",
            self.rim.iterations,
            "use at least 1 RANSAC iteration",
        )
    }

    /// The binarization settings of these options.
    pub fn settings(&self) -> BinarizeSettings {
        BinarizeSettings {
            rim_exclusion: self.rim_exclusion,
            threshold: self.threshold,
            illumination: self.illumination,
            polarity: self.polarity,
            max_analysis_diameter_px: self.max_analysis_diameter_px,
        }
    }

    /// Morphology radius in pixels for a drum of `radius_px`.
    pub fn clean_radius_px(&self, radius_px: f64) -> u8 {
        if self.clean_radius_frac <= 0.0 {
            0
        } else {
            (self.clean_radius_frac * radius_px)
                .round()
                .clamp(1.0, 255.0) as u8
        }
    }

    /// Morphology radius in analysis pixels for a drum of `radius_px` (photo pixels) analysed
    /// at `factor` photo pixels per analysis pixel: [`Self::clean_radius_px`] divided by the
    /// factor and rounded up, so a reduced analysis never bridges narrower gaps than the full
    /// resolution would (rounding down lost connections inside the bed at half resolution).
    pub fn clean_radius_analysis_px(&self, radius_px: f64, factor: u32) -> u8 {
        let full = u32::from(self.clean_radius_px(radius_px));
        full.div_ceil(factor.max(1)) as u8
    }

    /// Contrast check, drum circle, binarization and clean-up of one greyscale photo (the mask
    /// at the analysis resolution of the returned [`BinaryDrum`]).
    pub fn binary_drum(&self, grey: &GrayImage) -> Result<(BinaryDrum, GrayImage), PhotoProblem> {
        check_contrast(grey)?;
        let (circle, given) = match self.drum {
            Some(c) => (c, true),
            None => (detect_drum_circle(grey, &self.rim)?, false),
        };
        let drum = binarize(grey, &circle, &self.settings()).map_err(|e| match e {
            PhotoProblem::DrumOutsideImage {
                circle,
                width,
                height,
                ..
            } => PhotoProblem::DrumOutsideImage {
                circle,
                width,
                height,
                given,
            },
            other => other,
        })?;
        let cleaned = clean(
            &drum,
            self.clean_radius_analysis_px(circle.radius, drum.factor),
        );
        Ok((drum, cleaned))
    }
}

/// Options of the repose measurement.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReposeOptions {
    /// Binarization settings.
    pub photo: PhotoOptions,
    /// Boundary points farther than `(1 - wall_margin) R` from the centre are dropped
    /// (default 0.08: 4 particle diameters at the study's scale, where the surface bends
    /// along the wall).
    pub wall_margin: f64,
    /// Fit window (default the whole chord minus the margins; `Central(W)`: the columns
    /// within W R of the drum centre).
    pub window: FitWindow,
    /// Fewest boundary points for a fit (default 20).
    pub min_points: usize,
}

impl Default for ReposeOptions {
    fn default() -> Self {
        ReposeOptions {
            photo: PhotoOptions::default(),
            wall_margin: 0.08,
            window: FitWindow::WholeChord,
            min_points: 20,
        }
    }
}

impl ReposeOptions {
    /// Check the values; errors name the option and say what would fix it.
    pub fn validate(&self) -> Result<(), OptionsError> {
        self.photo.validate()?;
        require(
            (self.photo.rim_exclusion..0.9).contains(&self.wall_margin),
            "wall_margin",
            self.wall_margin,
            "use a fraction of the radius at least rim_exclusion and below 0.9",
        )?;
        if let FitWindow::Central(w) = self.window {
            require(
                self.window.is_valid(),
                "window",
                w,
                "give the central window's half-width as a fraction of the drum radius, \
                 0 < W <= 1 (e.g. 0.2), or none for the whole chord",
            )?;
        }
        require(
            self.min_points >= 2,
            "min_points",
            self.min_points,
            "use at least 2 points",
        )
    }
}

/// Measure the repose angle of a greyscale image (a photo or a rendered simulation frame).
pub fn measure_repose_image(
    grey: &GrayImage,
    opts: &ReposeOptions,
) -> Result<ReposeMeasurement, PhotoProblem> {
    let (drum, cleaned) = opts.photo.binary_drum(grey)?;
    let circle = drum.image_circle;
    let measured = find_bed(&drum, &cleaned).and_then(|bed| {
        let points = extract_surface(&drum, &bed, opts.wall_margin);
        let fit = fit_surface_line(&points, &circle, opts.window, opts.min_points)?;
        Ok((points, fit))
    });
    let (points, fit) =
        measured.map_err(|cause| polarity_hint(&drum, opts.photo.polarity, cause))?;
    Ok(ReposeMeasurement {
        circle,
        angle_deg: fit.line.repose_angle_deg(opts.photo.sense),
        line: fit.line,
        boundary: fit.used,
        shape: fit_cubic(&points, &circle, opts.photo.sense),
        surface: points,
        residual_px: fit.residual_px,
        threshold: drum.threshold,
        bed_is_light: drum.bed_is_light,
        circle_source: if opts.photo.drum.is_some() {
            CircleSource::Given
        } else {
            CircleSource::DetectedInPhoto
        },
        overflow_px: drum.overflow_px,
    })
}

/// With a polarity given (not auto), a failure to find the bed or its surface is wrapped in
/// [`PhotoProblem::WrongPolarity`] when the class taken as the empty drum lies lower in the
/// drum on average than the bed class: what auto mode would call the bed.
fn polarity_hint(drum: &BinaryDrum, polarity: Polarity, cause: PhotoProblem) -> PhotoProblem {
    let (given, other) = match polarity {
        Polarity::Auto => return cause,
        Polarity::Light => ("light", "dark"),
        Polarity::Dark => ("dark", "light"),
    };
    if !matches!(
        cause,
        PhotoProblem::EmptyDrum(_) | PhotoProblem::NoSurface { .. }
    ) {
        return cause;
    }
    // Mean row of the bed-class and the other pixels of the analysed disc (before clean-up).
    let w = drum.bed.width() as usize;
    let (mut n_bed, mut y_bed, mut n_all, mut y_all) = (0u64, 0.0f64, 0u64, 0.0f64);
    for (y, span) in drum.spans.iter().enumerate() {
        let Some((a, b)) = *span else { continue };
        let row = &drum.bed.as_raw()[y * w + a as usize..=y * w + b as usize];
        let n = row.iter().filter(|&&v| v != 0).count() as u64;
        n_bed += n;
        y_bed += n as f64 * y as f64;
        n_all += row.len() as u64;
        y_all += row.len() as f64 * y as f64;
    }
    let n_rest = n_all - n_bed;
    let rest_lower =
        n_rest > 0 && (n_bed == 0 || (y_all - y_bed) / n_rest as f64 > y_bed / n_bed as f64);
    if rest_lower {
        PhotoProblem::WrongPolarity {
            given,
            looks: other,
            cause: Box::new(cause),
        }
    } else {
        cause
    }
}

/// Read a photo and measure it; errors name the file.
pub fn measure_repose_file(
    path: &Path,
    opts: &ReposeOptions,
) -> Result<ReposeMeasurement, PhotoError> {
    measure_one(path, opts, None, None)
}

/// One photo of a batch: decoded once to grey (the same with or without an overlay, which is
/// drawn on that grey image), measured with the set's circle where it matches the photo.
fn measure_one(
    path: &Path,
    opts: &ReposeOptions,
    set: Option<&SetCircle>,
    overlay: Option<&Path>,
) -> Result<ReposeMeasurement, PhotoError> {
    let grey = load_grey_limited(path, opts.photo.max_megapixels)?;
    let set = set
        .filter(|_| opts.photo.drum.is_none())
        .and_then(|s| s.circle_for(&grey));
    let mut o = *opts;
    if set.is_some() {
        o.photo.drum = set;
    }
    let mut m = measure_repose_image(&grey, &o).map_err(|p| PhotoError::new(path, p))?;
    if set.is_some() {
        m.circle_source = CircleSource::DetectedForSet;
    }
    if let Some(overlay) = overlay {
        let rgb = image::DynamicImage::ImageLuma8(grey).into_rgb8();
        write_repose_overlay(&rgb, &m, opts.wall_margin, overlay)
            .map_err(|p| PhotoError::new(path, p))?;
    }
    Ok(m)
}

/// Without a given circle, the set's circle from its first photos ([`SetCircle::detect`]);
/// photos that do not decode are left to the batch to report.
pub(crate) fn set_circle(paths: &[PathBuf], opts: &PhotoOptions) -> Option<SetCircle> {
    if opts.drum.is_some() {
        return None;
    }
    let sample: Vec<GrayImage> = paths
        .par_iter()
        .take(SET_SAMPLE)
        .filter_map(|p| load_grey_limited(p, opts.max_megapixels).ok())
        .collect();
    SetCircle::detect(&sample, &opts.rim)
}

/// A measured batch: the report (what `--json` prints), the full measurements and the photos
/// that failed.
#[derive(Debug)]
pub struct ReposeBatch {
    /// Per-photo angles of the photos that worked, and their mean and standard deviation.
    pub report: ReposeReport,
    /// Full measurements of the photos that worked, in input order.
    pub measurements: Vec<(PathBuf, ReposeMeasurement)>,
    /// Photos that failed, in input order, each naming its file.
    pub failures: Vec<PhotoError>,
    /// Without a given circle, the circle detected once for the set (`None`: given, or each
    /// photo's rim detected on its own).
    pub set_circle: Option<SetCircle>,
}

impl ReposeBatch {
    /// The report as compact JSON.
    pub fn to_json(&self) -> String {
        serde_json::to_string(&self.report).expect("report serializes")
    }
}

/// Measure many photos in parallel (rayon, one photo per task). Photos that fail are listed in
/// `failures` and left out of the statistics; the others are still reported.
pub fn measure_repose_batch(
    paths: &[PathBuf],
    opts: &ReposeOptions,
) -> Result<ReposeBatch, OptionsError> {
    batch(paths, opts, None)
}

/// As [`measure_repose_batch`], also writing an overlay PNG per measured photo into `dir`
/// (named by [`overlay_paths`]).
pub fn measure_repose_batch_with_overlays(
    paths: &[PathBuf],
    opts: &ReposeOptions,
    dir: &Path,
) -> Result<ReposeBatch, OptionsError> {
    batch(paths, opts, Some(dir))
}

fn batch(
    paths: &[PathBuf],
    opts: &ReposeOptions,
    overlay_dir: Option<&Path>,
) -> Result<ReposeBatch, OptionsError> {
    opts.validate()?;
    let overlays = overlay_dir.map(|d| overlay_paths(d, paths));
    let set = set_circle(paths, &opts.photo);
    let results: Vec<_> = paths
        .par_iter()
        .enumerate()
        .map(|(k, p)| {
            let overlay = overlays.as_ref().map(|o| o[k].as_path());
            measure_one(p, opts, set.as_ref(), overlay)
        })
        .collect();
    let mut measurements = Vec::new();
    let mut failures = Vec::new();
    for (path, r) in paths.iter().zip(results) {
        match r {
            Ok(m) => measurements.push((path.clone(), m)),
            Err(e) => failures.push(e),
        }
    }
    let images: Vec<ImageAngle> = measurements
        .iter()
        .map(|(p, m)| ImageAngle {
            file: p.display().to_string(),
            angle_deg: m.angle_deg,
            points: m.boundary.len(),
            residual_px: m.residual_px,
            central_tangent_deg: m.shape.map(|s| s.central_tangent_deg),
            max_tangent_deg: m.shape.map(|s| s.max_tangent_deg),
        })
        .collect();
    let angles: Vec<f64> = images.iter().map(|i| i.angle_deg).collect();
    let (mean_deg, std_deg) = mean_and_std(&angles);
    let profiles: Vec<_> = measurements
        .iter()
        .map(|(_, m)| (m.circle, m.surface.as_slice()))
        .collect();
    Ok(ReposeBatch {
        report: ReposeReport {
            window: opts.window.half_width(),
            images,
            mean_deg,
            std_deg,
            fluctuation_r: interface_fluctuation(&profiles),
        },
        measurements,
        failures,
        set_circle: set,
    })
}
