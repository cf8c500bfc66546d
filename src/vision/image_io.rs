//! Reading photos as greyscale images, with errors that say what is wrong with the file.
//!
//! One decode path: every photo becomes one 8-bit grey image, the same whatever is done with it
//! afterwards (measured, drawn as an overlay). JPEG: its luma plane, decoded directly; every
//! other format: decoded by `image` and converted with its fixed Rec. 601 luma formula (palette
//! BMPs through their palette colours, 16-bit PNG/TIFF rounded to 8 bits, alpha ignored). The
//! image size in the header is checked against a pixel limit before any pixel is decoded.

use std::io::Cursor;
use std::path::{Path, PathBuf};

use image::{GrayImage, ImageFormat, ImageReader, Limits};

use super::error::{PhotoError, PhotoProblem};

/// File extensions (lower case) taken as photos when a folder is given (matched
/// case-insensitively).
pub const PHOTO_EXTENSIONS: [&str; 6] = ["png", "jpg", "jpeg", "bmp", "tif", "tiff"];

/// Default pixel limit of a photo, megapixels: far above any camera's frame (a 1920x1080 frame
/// is 2.1), far below what would exhaust the memory when several photos decode at once.
pub const DEFAULT_MAX_MEGAPIXELS: f64 = 100.0;

/// Read an image file as 8-bit greyscale under the default pixel limit
/// ([`DEFAULT_MAX_MEGAPIXELS`]); see [`load_grey_limited`].
pub fn load_grey(path: &Path) -> Result<GrayImage, PhotoError> {
    load_grey_limited(path, DEFAULT_MAX_MEGAPIXELS)
}

/// Read an image file (png, jpeg, bmp, tiff) as 8-bit greyscale (module docs: the one decode
/// path), refusing before decoding one whose header claims more than `max_megapixels`.
///
/// The format is guessed from the content, not the extension. A file that cannot be opened is
/// [`PhotoProblem::Unreadable`], one of 0 bytes [`PhotoProblem::EmptyFile`], unknown content
/// [`PhotoProblem::UnknownFormat`], one over the limit [`PhotoProblem::TooManyPixels`], and a
/// known format that fails to decode (e.g. a truncated PNG) [`PhotoProblem::Corrupt`].
pub fn load_grey_limited(path: &Path, max_megapixels: f64) -> Result<GrayImage, PhotoError> {
    let fail = |p| PhotoError::new(path, p);
    let bytes = std::fs::read(path).map_err(|e| fail(PhotoProblem::Unreadable(e)))?;
    if bytes.is_empty() {
        return Err(fail(PhotoProblem::EmptyFile));
    }
    let Ok(format) = image::guess_format(&bytes) else {
        return Err(fail(PhotoProblem::UnknownFormat(
            "the file content matches no known image signature".into(),
        )));
    };
    let corrupt = |detail: String| {
        fail(PhotoProblem::Corrupt {
            format: format!("{format:?}"),
            detail,
        })
    };
    let max_pixels = (max_megapixels * 1e6).max(1.0);
    let check = |w: u32, h: u32| {
        if f64::from(w) * f64::from(h) > max_pixels {
            Err(fail(PhotoProblem::TooManyPixels {
                width: w,
                height: h,
                max_megapixels,
            }))
        } else {
            Ok(())
        }
    };
    if format == ImageFormat::Jpeg {
        // JPEG straight to luma: the decoder skips the chroma planes and the colour conversion.
        // Strict: a truncated or damaged file is an error, never a half-grey picture.
        let options = zune_core::options::DecoderOptions::default()
            .set_strict_mode(true)
            // JPEG's own largest sides: the pixel limit is checked on the header below.
            .set_max_width(usize::from(u16::MAX))
            .set_max_height(usize::from(u16::MAX))
            .jpeg_set_out_colorspace(zune_core::colorspace::ColorSpace::Luma);
        let mut decoder = zune_jpeg::JpegDecoder::new_with_options(Cursor::new(&bytes), options);
        // The header first: its size is checked before any pixel is decoded.
        let header = decoder.decode_headers();
        if let Some((w, h)) = decoder.dimensions() {
            check(w as u32, h as u32)?;
        }
        header.map_err(|e| corrupt(e.to_string()))?;
        let pixels = decoder.decode().map_err(|e| corrupt(e.to_string()))?;
        let (w, h) = decoder
            .dimensions()
            .ok_or_else(|| corrupt("no image dimensions".into()))?;
        return GrayImage::from_raw(w as u32, h as u32, pixels)
            .ok_or_else(|| corrupt("decoded size does not match the header".into()));
    }
    let reader = || ImageReader::with_format(Cursor::new(&bytes), format);
    let decode_error = |e: image::ImageError| match e {
        image::ImageError::Unsupported(u) => fail(PhotoProblem::UnknownFormat(u.to_string())),
        other => corrupt(other.to_string()),
    };
    let (w, h) = reader().into_dimensions().map_err(decode_error)?;
    check(w, h)?;
    // The decoder is held to the size just checked: it cannot allocate for a larger image.
    let mut limits = Limits::default();
    limits.max_image_width = Some(w);
    limits.max_image_height = Some(h);
    // Room for the largest pixel type (RGBA, 32-bit float) at that size, and the decoder's own.
    limits.max_alloc = Some(u64::from(w) * u64::from(h) * 16 + (64 << 20));
    let mut reader = reader();
    reader.limits(limits);
    reader
        .decode()
        .map(|img| img.into_luma8())
        .map_err(decode_error)
}

/// Expand photo arguments: a file stays as it is, a folder becomes its image files
/// (the extensions in `PHOTO_EXTENSIONS`, case-insensitive), sorted by name.
pub fn expand_photo_paths(args: &[PathBuf]) -> Result<Vec<PathBuf>, PhotoError> {
    let mut out = Vec::new();
    for arg in args {
        if arg.is_dir() {
            let entries = std::fs::read_dir(arg)
                .map_err(|e| PhotoError::new(arg, PhotoProblem::Unreadable(e)))?;
            let mut found: Vec<PathBuf> = entries
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.is_file() && has_photo_extension(p))
                .collect();
            found.sort();
            out.extend(found);
        } else {
            out.push(arg.clone());
        }
    }
    Ok(out)
}

fn has_photo_extension(p: &Path) -> bool {
    p.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| PHOTO_EXTENSIONS.contains(&e.to_ascii_lowercase().as_str()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn folder_expands_to_sorted_image_files_only() {
        let dir = tempfile::tempdir().unwrap();
        for name in ["b.PNG", "a.jpg", "c.Bmp", "notes.txt"] {
            std::fs::write(dir.path().join(name), b"x").unwrap();
        }
        let got = expand_photo_paths(&[dir.path().to_path_buf()]).unwrap();
        let names: Vec<_> = got
            .iter()
            .map(|p| p.file_name().unwrap().to_str().unwrap())
            .collect();
        assert_eq!(names, ["a.jpg", "b.PNG", "c.Bmp"]);
    }

    #[test]
    fn missing_truncated_and_garbage_files_give_distinct_problems() {
        let dir = tempfile::tempdir().unwrap();
        let missing = dir.path().join("missing.png");
        assert!(matches!(
            load_grey(&missing).unwrap_err().problem,
            PhotoProblem::Unreadable(_)
        ));

        let empty = dir.path().join("empty.png");
        std::fs::write(&empty, b"").unwrap();
        let err = load_grey(&empty).unwrap_err();
        assert!(matches!(err.problem, PhotoProblem::EmptyFile), "{err}");
        assert!(err.to_string().contains("empty.png") && err.to_string().contains("0 bytes"));

        let garbage = dir.path().join("garbage.png");
        std::fs::write(&garbage, b"this is not an image at all").unwrap();
        assert!(matches!(
            load_grey(&garbage).unwrap_err().problem,
            PhotoProblem::UnknownFormat(_)
        ));

        let img = GrayImage::from_fn(64, 64, |x, y| image::Luma([((x * 7 + y * 3) % 256) as u8]));
        let full = dir.path().join("full.png");
        img.save(&full).unwrap();
        let bytes = std::fs::read(&full).unwrap();
        let cut = dir.path().join("cut.png");
        std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
        let err = load_grey(&cut).unwrap_err();
        assert!(matches!(err.problem, PhotoProblem::Corrupt { .. }), "{err}");
        assert!(err.to_string().contains("cut.png"));
        assert_eq!(load_grey(&full).unwrap(), img);
    }

    #[test]
    fn a_jpeg_header_claiming_16000_squared_is_refused_before_decoding() {
        let dir = tempfile::tempdir().unwrap();
        let mut bytes = Vec::new();
        let img = image::RgbImage::from_pixel(16, 16, image::Rgb([200, 10, 10]));
        image::codecs::jpeg::JpegEncoder::new(&mut bytes)
            .encode_image(&img)
            .unwrap();
        // The baseline frame header: FF C0, length, precision, then height and width.
        let sof = bytes.windows(2).position(|w| w == [0xFF, 0xC0]).unwrap();
        bytes[sof + 5..sof + 7].copy_from_slice(&16000u16.to_be_bytes());
        bytes[sof + 7..sof + 9].copy_from_slice(&16000u16.to_be_bytes());
        let p = dir.path().join("bomb.jpg");
        std::fs::write(&p, &bytes).unwrap();
        assert!(bytes.len() < 2000);
        let t = std::time::Instant::now();
        let err = load_grey(&p).unwrap_err();
        assert!(t.elapsed().as_secs_f64() < 1.0);
        match err.problem {
            PhotoProblem::TooManyPixels {
                width: 16000,
                height: 16000,
                max_megapixels,
            } => assert_eq!(max_megapixels, DEFAULT_MAX_MEGAPIXELS),
            ref other => panic!("{other}"),
        }
        let msg = err.to_string();
        assert!(
            msg.contains("bomb.jpg") && msg.contains("--max-megapixels"),
            "{msg}"
        );
        // A real photo above a lowered limit is refused, and read under the default.
        let ok = dir.path().join("ok.png");
        image::GrayImage::from_pixel(200, 100, image::Luma([7]))
            .save(&ok)
            .unwrap();
        assert!(matches!(
            load_grey_limited(&ok, 0.01).unwrap_err().problem,
            PhotoProblem::TooManyPixels { .. }
        ));
        assert_eq!(
            load_grey_limited(&ok, 0.02).unwrap().dimensions(),
            (200, 100)
        );
    }
}
