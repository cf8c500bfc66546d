//! Frame metadata and writing a rendered frame (PNG + JSON sidecar) to disk.

use std::path::{Path, PathBuf};

use image::RgbImage;
use serde::{Deserialize, Serialize};

use super::view::{FrontView, Projection};

/// What the image pipeline needs to know about a rendered frame, written beside the PNG as
/// `<name>.json`.
///
/// Pixel coordinates are continuous: pixel (c, r) covers [c, c+1) x [r, r+1), so a pixel
/// centre is at (c + 0.5, r + 0.5); `centre_px` = [column, row] of the drum axis. World +x
/// points to the image's left and +y up (camera in front of the drum, guide 2).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FrameMeta {
    /// Pixels per metre.
    pub pixel_scale: f64,
    /// Drum centre [column, row], continuous pixel coordinates.
    pub centre_px: [f64; 2],
    /// Inner shell radius, pixels (the rim is drawn outside it).
    pub drum_radius_px: f64,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Simulated time of the frame, seconds.
    pub time_s: f64,
    /// Drum rotation angle about +z, radians (positive = clockwise in the front view).
    pub rotation_angle_rad: f64,
}

impl FrameMeta {
    /// The metadata of a frame rendered with `view` and `projection` (from
    /// [`FrontView::projection`]) of a drum of inner radius `drum_radius` (m).
    pub fn new(
        view: &FrontView,
        projection: &Projection,
        drum_radius: f64,
        time_s: f64,
        rotation_angle_rad: f64,
    ) -> Self {
        FrameMeta {
            pixel_scale: projection.pixel_scale,
            centre_px: projection.centre_px,
            drum_radius_px: drum_radius * projection.pixel_scale,
            width: view.width_px,
            height: view.height_px,
            time_s,
            rotation_angle_rad,
        }
    }

    /// The projection this metadata describes.
    pub fn projection(&self) -> Projection {
        Projection {
            pixel_scale: self.pixel_scale,
            centre_px: self.centre_px,
        }
    }
}

/// Failure to write or read a frame; every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum FrameIoError {
    /// The metadata describes another image size than the image has.
    #[error(
        "frame {path}: image is {image_w}x{image_h} px but its metadata says {meta_w}x{meta_h}"
    )]
    SizeMismatch {
        path: PathBuf,
        image_w: u32,
        image_h: u32,
        meta_w: u32,
        meta_h: u32,
    },
    /// The PNG could not be encoded or written.
    #[error("cannot write PNG {path}: {source}")]
    Png {
        path: PathBuf,
        source: image::ImageError,
    },
    /// The JSON sidecar could not be written or read.
    #[error("cannot {action} frame metadata {path}: {source}")]
    Io {
        action: &'static str,
        path: PathBuf,
        source: std::io::Error,
    },
    /// The JSON sidecar could not be encoded or parsed.
    #[error("invalid frame metadata {path}: {source}")]
    Json {
        path: PathBuf,
        source: serde_json::Error,
    },
}

/// The path of the JSON sidecar of a frame image: same name, extension `.json`.
pub fn meta_path(image_path: &Path) -> PathBuf {
    image_path.with_extension("json")
}

/// Writes `image` as PNG to `png_path` (the extension is not checked; the format is always
/// PNG) and `meta` as pretty JSON to [`meta_path`]`(png_path)`.
pub fn write_frame(
    png_path: &Path,
    image: &RgbImage,
    meta: &FrameMeta,
) -> Result<(), FrameIoError> {
    if image.dimensions() != (meta.width, meta.height) {
        return Err(FrameIoError::SizeMismatch {
            path: png_path.to_path_buf(),
            image_w: image.width(),
            image_h: image.height(),
            meta_w: meta.width,
            meta_h: meta.height,
        });
    }
    // Encoded in memory, then each file written atomically (a kill leaves no half frame).
    let mut png = Vec::new();
    image
        .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .map_err(|source| FrameIoError::Png {
            path: png_path.to_path_buf(),
            source,
        })?;
    crate::output::safe::write_atomic(png_path, &png).map_err(|e| FrameIoError::Io {
        action: "write",
        path: png_path.to_path_buf(),
        source: e.source,
    })?;
    let json_path = meta_path(png_path);
    let text = serde_json::to_string_pretty(meta).map_err(|source| FrameIoError::Json {
        path: json_path.clone(),
        source,
    })?;
    crate::output::safe::write_atomic(&json_path, (text + "\n").as_bytes()).map_err(|e| {
        FrameIoError::Io {
            action: "write",
            path: json_path,
            source: e.source,
        }
    })
}

/// Reads a JSON sidecar written by [`write_frame`].
pub fn read_frame_meta(json_path: &Path) -> Result<FrameMeta, FrameIoError> {
    let text = std::fs::read_to_string(json_path).map_err(|source| FrameIoError::Io {
        action: "read",
        path: json_path.to_path_buf(),
        source,
    })?;
    serde_json::from_str(&text).map_err(|source| FrameIoError::Json {
        path: json_path.to_path_buf(),
        source,
    })
}
