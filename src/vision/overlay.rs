//! Overlay images for checking fits by eye: the photo with the drum circle, the wall-margin
//! circle, the boundary points used and the fitted line drawn on it.

use std::path::{Path, PathBuf};

use image::{Rgb, RgbImage};
use imageproc::drawing::{draw_filled_rect_mut, draw_hollow_circle_mut, draw_line_segment_mut};
use imageproc::rect::Rect;

use super::error::PhotoProblem;
use super::report::ReposeMeasurement;

/// Drum circle colour (blue).
pub const CIRCLE_COLOUR: Rgb<u8> = Rgb([40, 120, 255]);
/// Wall-margin circle colour (cyan).
pub const MARGIN_COLOUR: Rgb<u8> = Rgb([0, 220, 220]);
/// Boundary point colour (red).
pub const POINT_COLOUR: Rgb<u8> = Rgb([255, 30, 30]);
/// Fitted line colour (green).
pub const LINE_COLOUR: Rgb<u8> = Rgb([40, 255, 40]);

fn stem(photo: &Path) -> String {
    photo
        .file_stem()
        .map_or_else(|| "photo".into(), |s| s.to_string_lossy().into_owned())
}

/// The overlay files of a batch of `photos`: `<dir>/<photo stem>_overlay.png`, except that
/// photos whose names would collide (`a/photo_000.jpg`, `b/photo_000.jpg`) are named after
/// their folder too (`a_photo_000_overlay.png`), and a name still taken gets a number (`_2`,
/// `_3`, ...).
pub fn overlay_paths(dir: &Path, photos: &[PathBuf]) -> Vec<PathBuf> {
    let with_folder = |p: &Path| {
        let folder = p
            .parent()
            .and_then(|f| f.file_name())
            .map_or_else(String::new, |f| format!("{}_", f.to_string_lossy()));
        format!("{folder}{}", stem(p))
    };
    let mut taken = std::collections::HashSet::new();
    photos
        .iter()
        .map(|p| {
            let shared = photos.iter().filter(|q| stem(q) == stem(p)).count() > 1;
            let wanted = if shared { with_folder(p) } else { stem(p) };
            let mut name = wanted.clone();
            let mut n = 2;
            while !taken.insert(name.clone()) {
                name = format!("{wanted}_{n}");
                n += 1;
            }
            dir.join(format!("{name}_overlay.png"))
        })
        .collect()
}

/// Draw the measurement on `img` (in place).
pub fn draw_repose_overlay(img: &mut RgbImage, m: &ReposeMeasurement, wall_margin: f64) {
    let c = m.circle;
    let centre = (c.cx.round() as i32, c.cy.round() as i32);
    draw_hollow_circle_mut(img, centre, c.radius.round() as i32, CIRCLE_COLOUR);
    draw_hollow_circle_mut(
        img,
        centre,
        (c.radius * (1.0 - wall_margin)).round() as i32,
        MARGIN_COLOUR,
    );
    for &(x, y) in &m.boundary {
        draw_filled_rect_mut(
            img,
            Rect::at(x.round() as i32 - 1, y.round() as i32 - 1).of_size(3, 3),
            POINT_COLOUR,
        );
    }
    if let Some((a, b)) = m.line.chord(&c) {
        let n = (1.0 + m.line.slope * m.line.slope).sqrt();
        for off in [-1.0, 0.0, 1.0] {
            // Offset perpendicular to the line for a 3 px wide stroke.
            let (ox, oy) = (-m.line.slope / n * off, 1.0 / n * off);
            draw_line_segment_mut(
                img,
                ((a.0 + ox) as f32, (a.1 + oy) as f32),
                ((b.0 + ox) as f32, (b.1 + oy) as f32),
                LINE_COLOUR,
            );
        }
    }
}

/// Draw the measurement on a copy of `photo` and save it as PNG at `out`.
pub fn write_repose_overlay(
    photo: &RgbImage,
    m: &ReposeMeasurement,
    wall_margin: f64,
    out: &Path,
) -> Result<(), PhotoProblem> {
    let mut img = photo.clone();
    draw_repose_overlay(&mut img, m, wall_margin);
    img.save_with_format(out, image::ImageFormat::Png)
        .map_err(|source| PhotoProblem::OverlayWrite {
            path: out.to_path_buf(),
            source,
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn overlays_of_photos_with_the_same_name_do_not_overwrite_each_other() {
        let photos: Vec<PathBuf> = ["a/photo_000.jpg", "b/photo_000.jpg", "a/photo_001.jpg"]
            .map(PathBuf::from)
            .to_vec();
        let o = overlay_paths(Path::new("ov"), &photos);
        assert_eq!(
            o,
            [
                "ov/a_photo_000_overlay.png",
                "ov/b_photo_000_overlay.png",
                "ov/photo_001_overlay.png"
            ]
            .map(PathBuf::from)
        );
        // The same photo twice, and a folder-qualified name that is another photo's own.
        let tricky: Vec<PathBuf> = ["a/p.png", "a/p.png", "b/p.png", "c/a_p.png", "a_p_2.png"]
            .map(PathBuf::from)
            .to_vec();
        let o = overlay_paths(Path::new("ov"), &tricky);
        let unique: std::collections::HashSet<_> = o.iter().collect();
        assert_eq!(unique.len(), o.len(), "{o:?}");
    }
}
