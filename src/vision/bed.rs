//! Stages 2-4: clean the binary mask, keep the bed, extract its free surface.

use image::{GrayImage, Luma};
use imageproc::distance_transform::Norm;
use imageproc::morphology::{close_mut, open_mut};
use imageproc::region_labelling::{Connectivity, connected_components};

use super::binarize::BinaryDrum;
use super::error::PhotoProblem;

/// Smallest bed area accepted, as a fraction of the analysed disc area (a 10 % fill covers
/// about 10 %; below 2 % there is no bed worth measuring).
pub const MIN_BED_FRACTION: f64 = 0.02;

/// Morphological clean-up of the bed-class mask: an opening (removes specks and noise up to
/// `radius_px`) then a closing (fills gaps between particles up to `radius_px`), both with the
/// L1 (diamond) structuring element; pixels outside the analysed disc stay cleared.
/// `radius_px = 0` returns the mask unchanged.
pub fn clean(drum: &BinaryDrum, radius_px: u8) -> GrayImage {
    let mut mask = drum.bed.clone();
    if radius_px > 0 {
        open_mut(&mut mask, Norm::L1, radius_px);
        close_mut(&mut mask, Norm::L1, radius_px);
        clear_outside(drum, &mut mask);
    }
    mask
}

fn clear_outside(drum: &BinaryDrum, mask: &mut GrayImage) {
    let w = mask.width();
    for (y, span) in drum.spans.iter().enumerate() {
        let (a, b) = span.unwrap_or((w, w));
        for x in 0..w {
            if x < a || x > b {
                mask.put_pixel(x, y as u32, Luma([0]));
            }
        }
    }
}

/// The bed: the largest 8-connected region of the cleaned mask that touches the bottom of the
/// analysed disc (a pixel within 3 px of the disc edge in its lower half). Airborne particles
/// and specks are dropped. Returns the bed as a 0/255 mask in crop coordinates.
///
/// Fails with [`PhotoProblem::EmptyDrum`] when no region touches the bottom or the bed covers
/// less than [`MIN_BED_FRACTION`] of the disc.
pub fn find_bed(drum: &BinaryDrum, cleaned: &GrayImage) -> Result<GrayImage, PhotoProblem> {
    let labels = connected_components(cleaned, Connectivity::Eight, Luma([0u8]));
    let mut area: Vec<u64> = Vec::new();
    let mut touches: Vec<bool> = Vec::new();
    let (cx, cy, r) = (drum.circle.cx, drum.circle.cy, drum.inner_radius);
    let band = (r - 3.0).max(0.0).powi(2);
    let mut disc_area = 0u64;
    for (y, span) in drum.spans.iter().enumerate() {
        let Some((a, b)) = *span else { continue };
        let dy = y as f64 - cy;
        for x in a..=b {
            disc_area += 1;
            let l = labels.get_pixel(x, y as u32)[0] as usize;
            if l == 0 {
                continue;
            }
            if l >= area.len() {
                area.resize(l + 1, 0);
                touches.resize(l + 1, false);
            }
            area[l] += 1;
            if dy > 0.0 && (f64::from(x) - cx).powi(2) + dy * dy >= band {
                touches[l] = true;
            }
        }
    }
    let best = (1..area.len())
        .filter(|&l| touches[l])
        .max_by_key(|&l| area[l])
        .ok_or_else(|| {
            PhotoProblem::EmptyDrum("no bed-coloured region rests on the drum bottom".into())
        })?;
    let fraction = area[best] as f64 / disc_area.max(1) as f64;
    if fraction < MIN_BED_FRACTION {
        return Err(PhotoProblem::EmptyDrum(format!(
            "the bed resting on the drum bottom covers only {:.1} % of the drum (need {:.0} %)",
            100.0 * fraction,
            100.0 * MIN_BED_FRACTION
        )));
    }
    let best = best as u32;
    let mut bed = GrayImage::new(cleaned.width(), cleaned.height());
    for (p, l) in bed.pixels_mut().zip(labels.pixels()) {
        if l[0] == best {
            p[0] = 255;
        }
    }
    Ok(bed)
}

/// Free-surface boundary points of the bed, in full-image pixel coordinates.
///
/// Each column of the analysed disc is scanned downwards from the disc edge; the first bed
/// pixel is a boundary point, placed at the top edge of that pixel (y - 0.5). Points farther
/// than `(1 - wall_margin) * R` from the drum centre (R = drum radius) are dropped: there the
/// surface bends along the wall or the column meets the bed along the shell.
pub fn extract_surface(drum: &BinaryDrum, bed: &GrayImage, wall_margin: f64) -> Vec<(f64, f64)> {
    let (cx, cy) = (drum.circle.cx, drum.circle.cy);
    let r_keep = drum.circle.radius * (1.0 - wall_margin);
    let (w, h) = bed.dimensions();
    let first_row = drum.spans.iter().position(Option::is_some).unwrap_or(0);
    let mut points = Vec::new();
    for x in 0..w {
        let dx = f64::from(x) - cx;
        if dx.abs() >= r_keep {
            continue;
        }
        let y_start = (first_row..h as usize).find(|&y| drum.inside(x, y as u32));
        let Some(y_start) = y_start else { continue };
        let hit = (y_start..h as usize)
            .take_while(|&y| drum.inside(x, y as u32))
            .find(|&y| bed.get_pixel(x, y as u32)[0] != 0);
        if let Some(y) = hit {
            let yy = y as f64 - 0.5;
            if dx * dx + (yy - cy).powi(2) < r_keep * r_keep {
                points.push((dx + cx + f64::from(drum.x0), yy + f64::from(drum.y0)));
            }
        }
    }
    points
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vision::binarize::{BinarizeSettings, Illumination, ThresholdMethod, binarize};
    use crate::vision::{DrumCircle, Polarity};

    fn settings() -> BinarizeSettings {
        BinarizeSettings {
            rim_exclusion: 0.03,
            threshold: ThresholdMethod::Otsu,
            illumination: Illumination::None,
            polarity: Polarity::Light,
        }
    }

    /// Drum of radius 90 at (100, 100): light bed below y = 130, a light airborne blob at the
    /// top and a single-pixel speck.
    fn scene() -> GrayImage {
        GrayImage::from_fn(201, 201, |x, y| {
            let blob = (x as i32 - 100).pow(2) + (y as i32 - 40).pow(2) < 64;
            let speck = x == 60 && y == 100;
            Luma([if y >= 130 || blob || speck { 210 } else { 40 }])
        })
    }

    #[test]
    fn bed_keeps_the_bottom_region_and_drops_airborne_blobs_and_specks() {
        let circle = DrumCircle {
            cx: 100.0,
            cy: 100.0,
            radius: 90.0,
        };
        let drum = binarize(&scene(), &circle, &settings()).unwrap();
        let cleaned = clean(&drum, 1);
        assert_eq!(
            cleaned.get_pixel(60 - drum.x0, 100 - drum.y0)[0],
            0,
            "speck survives opening"
        );
        let bed = find_bed(&drum, &cleaned).unwrap();
        assert_eq!(
            bed.get_pixel(100 - drum.x0, 40 - drum.y0)[0],
            0,
            "airborne blob kept"
        );
        assert_eq!(bed.get_pixel(100 - drum.x0, 150 - drum.y0)[0], 255);
        let pts = extract_surface(&drum, &bed, 0.08);
        assert!(pts.len() > 100);
        assert!(
            pts.iter().all(|&(_, y)| (y - 129.5).abs() < 1e-9),
            "{pts:?}"
        );
        let r_keep = 90.0 * 0.92;
        assert!(
            pts.iter()
                .all(|&(x, y)| (x - 100.0).powi(2) + (y - 100.0).powi(2) < r_keep * r_keep)
        );
    }

    #[test]
    fn bed_not_touching_the_bottom_is_an_empty_drum() {
        let img = GrayImage::from_fn(201, 201, |x, y| {
            Luma(
                [if (x as i32 - 100).pow(2) + (y as i32 - 100).pow(2) < 900 {
                    210
                } else {
                    40
                }],
            )
        });
        let circle = DrumCircle {
            cx: 100.0,
            cy: 100.0,
            radius: 90.0,
        };
        let drum = binarize(&img, &circle, &settings()).unwrap();
        let err = find_bed(&drum, &clean(&drum, 1)).unwrap_err();
        assert!(matches!(err, PhotoProblem::EmptyDrum(_)));
    }
}
