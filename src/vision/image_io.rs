//! Reading photos as greyscale images, with errors that say what is wrong with the file.

use std::io::BufReader;
use std::path::{Path, PathBuf};

use image::{GrayImage, ImageReader};

use super::error::{PhotoError, PhotoProblem};

/// File extensions (lower case) taken as photos when a folder is given.
pub const PHOTO_EXTENSIONS: [&str; 5] = ["png", "jpg", "jpeg", "tif", "tiff"];

/// Read an image file and convert it to 8-bit greyscale (Rec. 601 luma as done by `image`).
///
/// The format is guessed from the content, not the extension. A file that cannot be opened is
/// [`PhotoProblem::Unreadable`], one of 0 bytes [`PhotoProblem::EmptyFile`], unknown content
/// [`PhotoProblem::UnknownFormat`], and a known format that fails to decode (e.g. a truncated
/// PNG) [`PhotoProblem::Corrupt`].
pub fn load_grey(path: &Path) -> Result<GrayImage, PhotoError> {
    let fail = |p| PhotoError::new(path, p);
    let bytes = std::fs::read(path).map_err(|e| fail(PhotoProblem::Unreadable(e)))?;
    if bytes.is_empty() {
        return Err(fail(PhotoProblem::EmptyFile));
    }
    if image::guess_format(&bytes).ok() == Some(image::ImageFormat::Jpeg) {
        // JPEG straight to luma: the decoder skips the chroma planes and the colour conversion.
        // Strict: a truncated or damaged file is an error, never a half-grey picture.
        let options = zune_core::options::DecoderOptions::default()
            .set_strict_mode(true)
            .jpeg_set_out_colorspace(zune_core::colorspace::ColorSpace::Luma);
        let mut decoder =
            zune_jpeg::JpegDecoder::new_with_options(std::io::Cursor::new(&bytes), options);
        let corrupt = |detail: String| PhotoProblem::Corrupt {
            format: "Jpeg".into(),
            detail,
        };
        let pixels = decoder.decode().map_err(|e| fail(corrupt(e.to_string())))?;
        let (w, h) = decoder
            .dimensions()
            .ok_or_else(|| fail(corrupt("no image dimensions".into())))?;
        return GrayImage::from_raw(w as u32, h as u32, pixels)
            .ok_or_else(|| fail(corrupt("decoded size does not match the header".into())));
    }
    load_rgb_or_grey(path).map(|img| img.into_luma8())
}

/// Read an image file as a `DynamicImage` (used by the overlay writer to keep colours).
pub(crate) fn load_rgb_or_grey(path: &Path) -> Result<image::DynamicImage, PhotoError> {
    let fail = |p| PhotoError::new(path, p);
    let file = std::fs::File::open(path).map_err(|e| fail(PhotoProblem::Unreadable(e)))?;
    if file.metadata().is_ok_and(|m| m.len() == 0) {
        return Err(fail(PhotoProblem::EmptyFile));
    }
    let reader = ImageReader::new(BufReader::new(file))
        .with_guessed_format()
        .map_err(|e| fail(PhotoProblem::Unreadable(e)))?;
    let Some(format) = reader.format() else {
        return Err(fail(PhotoProblem::UnknownFormat(
            "the file content matches no known image signature".into(),
        )));
    };
    reader.decode().map_err(|e| {
        fail(match e {
            image::ImageError::Unsupported(u) => PhotoProblem::UnknownFormat(u.to_string()),
            other => PhotoProblem::Corrupt {
                format: format!("{format:?}"),
                detail: other.to_string(),
            },
        })
    })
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
        for name in ["b.PNG", "a.jpg", "notes.txt"] {
            std::fs::write(dir.path().join(name), b"x").unwrap();
        }
        let got = expand_photo_paths(&[dir.path().to_path_buf()]).unwrap();
        let names: Vec<_> = got
            .iter()
            .map(|p| p.file_name().unwrap().to_str().unwrap())
            .collect();
        assert_eq!(names, ["a.jpg", "b.PNG"]);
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
        assert!(matches!(
            load_rgb_or_grey(&empty).unwrap_err().problem,
            PhotoProblem::EmptyFile
        ));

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
}
