//! Photo measurements of rotating drums: the dynamic angle of repose and the final discharge
//! angle of lifters (guide section 4).
//!
//! Lab photos and rendered simulation frames go through the same pipeline of small pure
//! functions; this module knows nothing of the DEM engine.
//!
//! Repose: [`load_grey`] -> [`binarize::binarize`] -> [`bed::clean`] -> [`bed::find_bed`] ->
//! [`bed::extract_surface`] -> [`fit::fit_surface_line`].
//! Discharge: [`load_grey`] -> [`binarize::binarize`] -> [`bed::clean`] ->
//! [`lifters::pocket_occupancy`] per lifter -> [`discharge::assemble_passes`].
//!
//! # Conventions
//! - Image coordinates: x to the right, y down, in pixels; pixel (i, j) has its centre at
//!   (i, j).
//! - The photo is the front view of the drum as the camera sees it. With
//!   [`RotationSense::Clockwise`] (the default) the drum turns clockwise in the photo and the bed
//!   rises on the left.
//! - Repose angle: the inclination of the fitted free-surface line to the image horizontal, in
//!   degrees, positive for a surface rising towards the side where the drum carries the bed up
//!   (the left for clockwise rotation, the right for counterclockwise).
//! - Angular position theta of a point in the drum (lifters): for clockwise rotation theta = 0
//!   at 9 o'clock (-x), increasing clockwise, so x = cx - r cos(theta), y = cy - r sin(theta)
//!   and theta = 90 deg is 12 o'clock. For counterclockwise rotation everything is mirrored:
//!   theta = 0 at 3 o'clock, increasing counterclockwise (x = cx + r cos(theta)).

pub mod bed;
pub mod binarize;
pub mod discharge;
mod error;
pub mod fit;
mod image_io;
pub mod lifters;
pub mod morphology;
pub mod overlay;
pub mod report;
pub mod repose;
pub mod resample;
pub mod rim;
pub mod rim_set;
pub mod surface;
pub mod synthetic;

pub use discharge::{
    DischargeBatch, DischargeOptions, Frame, frames_at_rate, measure_discharge_images,
    measure_discharge_sequence,
};
pub use error::{OptionsError, PhotoError, PhotoProblem};
pub use image_io::{DEFAULT_MAX_MEGAPIXELS, PHOTO_EXTENSIONS, load_grey_limited};
pub use image_io::{expand_photo_paths, load_grey};
pub use lifters::{AngleReference, LifterGeometry};
pub use report::{DischargePass, DischargeReport, ImageAngle, ReposeReport, mean_and_std};
pub use repose::{
    FitWindow, Illumination, PhotoOptions, ReposeBatch, ReposeMeasurement, ReposeOptions,
    ThresholdMethod, measure_repose_batch, measure_repose_batch_with_overlays, measure_repose_file,
    measure_repose_image,
};
pub use rim::{RimOptions, detect_drum_circle};
pub use rim_set::{SetCircle, rim_support};

use serde::{Deserialize, Serialize};

/// The drum's inner circle in the image: centre and radius in pixels.
///
/// The radius is the inner radius of the drum shell (where particles touch it), i.e. the inner
/// edge of the rim as seen in the photo.
///
/// Pixel coordinates: the middle of the pixel in column i and row j is at (i, j), as in OpenCV
/// and scikit-image (and in the manifests' `centre_px`). The frames that `drumcal simulate`
/// renders describe their circle in continuous coordinates, where that pixel spans [i, i + 1);
/// [`DrumCircle::of_frame`] converts them.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DrumCircle {
    /// Centre x, pixels (x to the right).
    pub cx: f64,
    /// Centre y, pixels (y down).
    pub cy: f64,
    /// Inner radius, pixels.
    pub radius: f64,
}

impl DrumCircle {
    /// The circle of a rendered frame, from its metadata's continuous coordinates.
    pub fn of_frame(meta: &crate::render::FrameMeta) -> DrumCircle {
        DrumCircle {
            cx: meta.centre_px[0] - 0.5,
            cy: meta.centre_px[1] - 0.5,
            radius: meta.drum_radius_px,
        }
    }

    /// How far the circle reaches outside a `width` x `height` image, pixels (0 when it lies
    /// inside, with half a pixel of slack; infinite for a non-positive or non-finite circle).
    pub fn overflow_px(&self, width: u32, height: u32) -> f64 {
        if !(self.radius > 0.0
            && self.radius.is_finite()
            && self.cx.is_finite()
            && self.cy.is_finite())
        {
            return f64::INFINITY;
        }
        let slack = 0.5;
        let over = [
            self.radius - self.cx,
            self.radius - self.cy,
            self.cx + self.radius - (f64::from(width) - 1.0),
            self.cy + self.radius - (f64::from(height) - 1.0),
        ];
        over.into_iter().fold(0.0, f64::max) - slack
    }

    /// Whether the circle may be measured in a `width` x `height` image: it overflows the image
    /// by at most [`MAX_OVERFLOW_FRAC`] of its radius (a drum filling the frame; the part
    /// outside is clipped).
    pub fn measurable_in(&self, width: u32, height: u32) -> bool {
        self.overflow_px(width, height) <= MAX_OVERFLOW_FRAC * self.radius
    }

    /// True when the whole circle lies inside a `width` x `height` image (half a pixel of slack).
    pub fn fits_in(&self, width: u32, height: u32) -> bool {
        let slack = 0.5;
        self.radius > 0.0
            && self.cx - self.radius >= -slack
            && self.cy - self.radius >= -slack
            && self.cx + self.radius <= f64::from(width) - 1.0 + slack
            && self.cy + self.radius <= f64::from(height) - 1.0 + slack
    }
}

/// The most a drum circle may reach outside the photo, as a fraction of its radius: a drum
/// filling the frame is measured on the part inside the image (the default rim exclusion, 3 %,
/// keeps the analysed disc inside it). Beyond this the circle is taken as wrong.
pub const MAX_OVERFLOW_FRAC: f64 = 0.03;

/// Where the drum circle of a measured photo came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CircleSource {
    /// Given: flags, manifest or the rendered frames' metadata.
    Given,
    /// Detected once for the photo set (on its first photos) and confirmed on this photo.
    DetectedForSet,
    /// Detected on this photo alone (no set circle, or it did not match this photo).
    DetectedInPhoto,
}

/// Which grey-level class of the binarized drum interior is the bed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Polarity {
    /// The bed is lighter than the empty drum.
    Light,
    /// The bed is darker than the empty drum.
    Dark,
    /// Decide per image: the class whose pixels lie lower in the drum on average is the bed.
    #[default]
    Auto,
}

/// Rotation sense of the drum as seen in the photo.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RotationSense {
    /// Clockwise in the photo: the bed rises on the left (the study's set-up).
    #[default]
    Clockwise,
    /// Counterclockwise in the photo: the bed rises on the right; all angles are mirrored.
    Counterclockwise,
}

impl RotationSense {
    /// +1 for clockwise, -1 for counterclockwise: the sign that maps the image x axis to the
    /// clockwise convention (`x_cw = sign * (x - cx)`).
    pub fn mirror_sign(self) -> f64 {
        match self {
            RotationSense::Clockwise => 1.0,
            RotationSense::Counterclockwise => -1.0,
        }
    }
}

/// Image point (x right, y down, pixels) at angular position `theta_rad` and distance `r_px`
/// from the drum centre, in the convention of the module docs.
pub fn point_at_angle(
    circle: &DrumCircle,
    sense: RotationSense,
    theta_rad: f64,
    r_px: f64,
) -> (f64, f64) {
    (
        circle.cx - sense.mirror_sign() * r_px * theta_rad.cos(),
        circle.cy - r_px * theta_rad.sin(),
    )
}

/// Angular position (radians, in `(-pi, pi]`) of the image point (x, y) seen from the drum
/// centre; the inverse of [`point_at_angle`].
pub fn angle_of_point(circle: &DrumCircle, sense: RotationSense, x: f64, y: f64) -> f64 {
    let dx = -(x - circle.cx) * sense.mirror_sign();
    let dy = -(y - circle.cy);
    dy.atan2(dx)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn angle_convention_round_trips_and_puts_90_deg_at_the_top() {
        let c = DrumCircle {
            cx: 100.0,
            cy: 80.0,
            radius: 50.0,
        };
        let (x, y) = point_at_angle(&c, RotationSense::Clockwise, 90f64.to_radians(), 50.0);
        assert!((x - 100.0).abs() < 1e-9 && (y - 30.0).abs() < 1e-9);
        let (x, y) = point_at_angle(&c, RotationSense::Clockwise, 0.0, 50.0);
        assert!((x - 50.0).abs() < 1e-9 && (y - 80.0).abs() < 1e-9);
        let (x, _) = point_at_angle(&c, RotationSense::Counterclockwise, 0.0, 50.0);
        assert!((x - 150.0).abs() < 1e-9);
        for sense in [RotationSense::Clockwise, RotationSense::Counterclockwise] {
            for deg in [-170.0f64, -30.0, 0.0, 45.0, 135.0] {
                let (x, y) = point_at_angle(&c, sense, deg.to_radians(), 20.0);
                let back = angle_of_point(&c, sense, x, y).to_degrees();
                assert!((back - deg).abs() < 1e-9, "{sense:?} {deg} -> {back}");
            }
        }
    }

    #[test]
    fn circle_fit_check_rejects_circles_crossing_the_border() {
        let c = DrumCircle {
            cx: 50.0,
            cy: 50.0,
            radius: 49.0,
        };
        assert!(c.fits_in(100, 100));
        assert!(!DrumCircle { cx: 30.0, ..c }.fits_in(100, 100));
        assert!(!DrumCircle { cy: 70.0, ..c }.fits_in(100, 100));
        assert!(!DrumCircle { radius: -1.0, ..c }.fits_in(100, 100));
    }
}
