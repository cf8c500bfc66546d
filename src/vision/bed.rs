//! Stages 2-4: clean the binary mask, keep the bed, extract its free surface.
//!
//! All three work at the analysis resolution of the [`BinaryDrum`] (see
//! [`super::resample`]); the surface points come back in photo pixels.

use image::GrayImage;

use super::binarize::BinaryDrum;
use super::error::PhotoProblem;
use super::morphology::{close, flood_fill, open};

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
        let mut scratch = Vec::new();
        open(&mut mask, radius_px, &mut scratch);
        close(&mut mask, radius_px, &mut scratch);
        clear_outside(drum, &mut mask);
    }
    mask
}

fn clear_outside(drum: &BinaryDrum, mask: &mut GrayImage) {
    let w = mask.width() as usize;
    let buf: &mut [u8] = mask;
    for (row, span) in buf.chunks_exact_mut(w).zip(&drum.spans) {
        match *span {
            Some((a, b)) => {
                row[..a as usize].fill(0);
                row[b as usize + 1..].fill(0);
            }
            None => row.fill(0),
        }
    }
}

/// Marks of the flood fill in the working copy of the mask.
const UNSEEN: u8 = 255;
const SEEN: u8 = 1;
const BED: u8 = 2;

/// The bed: the largest 8-connected region of the cleaned mask that touches the bottom of the
/// analysed disc (a pixel within 3 px of the disc edge in its lower half). Airborne particles
/// and specks are dropped. Returns the bed as a 0/255 mask in crop coordinates.
///
/// Each bed-class pixel of the bottom band not yet reached seeds a scanline flood fill that
/// measures its region; the largest region is then filled again to mark it. Only regions
/// resting on the bottom are ever visited.
///
/// Fails with [`PhotoProblem::EmptyDrum`] when no region touches the bottom or the bed covers
/// less than [`MIN_BED_FRACTION`] of the disc.
pub fn find_bed(drum: &BinaryDrum, cleaned: &GrayImage) -> Result<GrayImage, PhotoProblem> {
    let mut work = cleaned.clone();
    let w = work.width() as usize;
    let (cx, cy, r) = (drum.circle.cx, drum.circle.cy, drum.inner_radius);
    let band = (r - 3.0).max(0.0).powi(2);
    let mut stack = Vec::new();
    let mut best: Option<((usize, usize), u64)> = None;
    let mut disc_area = 0u64;
    for (y, span) in drum.spans.iter().enumerate() {
        let Some((a, b)) = *span else { continue };
        disc_area += u64::from(b - a + 1);
        let dy = y as f64 - cy;
        if dy <= 0.0 {
            continue;
        }
        for x in a as usize..=b as usize {
            if work.as_raw()[y * w + x] == UNSEEN && (x as f64 - cx).powi(2) + dy * dy >= band {
                let area = flood_fill(&mut work, (x, y), UNSEEN, SEEN, &mut stack);
                if best.is_none_or(|(_, largest)| area > largest) {
                    best = Some(((x, y), area));
                }
            }
        }
    }
    let (seed, area) = best.ok_or_else(|| {
        PhotoProblem::EmptyDrum("no bed-coloured region rests on the drum bottom".into())
    })?;
    let fraction = area as f64 / disc_area.max(1) as f64;
    if fraction < MIN_BED_FRACTION {
        return Err(PhotoProblem::EmptyDrum(format!(
            "the bed resting on the drum bottom covers only {:.1} % of the drum (need {:.0} %)",
            100.0 * fraction,
            100.0 * MIN_BED_FRACTION
        )));
    }
    flood_fill(&mut work, seed, SEEN, BED, &mut stack);
    for p in work.iter_mut() {
        *p = if *p == BED { 255 } else { 0 };
    }
    Ok(work)
}

/// Free-surface boundary points of the bed, in photo pixel coordinates.
///
/// Each column of the analysed disc is scanned downwards from the disc edge; the first bed
/// pixel is a boundary point, placed at the top edge of that pixel (y - 0.5). Points farther
/// than `(1 - wall_margin) * R` from the drum centre (R = drum radius) are dropped: there the
/// surface bends along the wall or the column meets the bed along the shell. At a reduced
/// analysis resolution there is one point per analysis column.
pub fn extract_surface(drum: &BinaryDrum, bed: &GrayImage, wall_margin: f64) -> Vec<(f64, f64)> {
    let (cx, cy) = (drum.circle.cx, drum.circle.cy);
    let r_keep = drum.circle.radius * (1.0 - wall_margin);
    let w = bed.width() as usize;
    let buf = bed.as_raw();
    let mut points = Vec::new();
    for x in 0..w {
        let dx = x as f64 - cx;
        if dx.abs() >= r_keep {
            continue;
        }
        // The disc is convex: the rows containing column x form one run.
        let inside =
            |y: usize| drum.spans[y].is_some_and(|(a, b)| (a as usize..=b as usize).contains(&x));
        let Some(y_start) = (0..drum.spans.len()).find(|&y| inside(y)) else {
            continue;
        };
        let hit = (y_start..drum.spans.len())
            .take_while(|&y| inside(y))
            .find(|&y| buf[y * w + x] != 0);
        if let Some(y) = hit {
            let yy = y as f64 - 0.5;
            if dx * dx + (yy - cy).powi(2) < r_keep * r_keep {
                points.push(drum.to_photo(x as f64, yy));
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
    use image::Luma;

    fn settings() -> BinarizeSettings {
        BinarizeSettings {
            rim_exclusion: 0.03,
            threshold: ThresholdMethod::Otsu,
            illumination: Illumination::None,
            polarity: Polarity::Light,
            max_analysis_diameter_px: None,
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

    #[test]
    fn the_bed_follows_diagonals_and_the_largest_bottom_region_wins() {
        let circle = DrumCircle {
            cx: 100.0,
            cy: 100.0,
            radius: 90.0,
        };
        let drum = binarize(&scene(), &circle, &settings()).unwrap();
        let (x0, y0) = (drum.x0, drum.y0);
        // The bed below y = 130 cut by a 1-px gap at x = 101 into a left part (x <= 100) and
        // a smaller right part (x >= 102); a pixel above the gap touches both diagonally.
        let mask = |bridge: bool| {
            GrayImage::from_fn(drum.bed.width(), drum.bed.height(), |x, y| {
                let (px, py) = (x + x0, y + y0);
                let bed = py >= 130 && px != 101;
                let on = (bed || (bridge && px == 101 && py == 129)) && drum.inside(x, y);
                Luma([if on { 255 } else { 0 }])
            })
        };
        let joined = find_bed(&drum, &mask(true)).unwrap();
        let at = |m: &GrayImage, x: u32, y: u32| m.get_pixel(x - x0, y - y0)[0];
        assert_eq!(at(&joined, 60, 160), 255);
        assert_eq!(
            at(&joined, 101, 129),
            255,
            "the bridge joins both parts diagonally"
        );
        assert_eq!(at(&joined, 150, 160), 255);
        let split = find_bed(&drum, &mask(false)).unwrap();
        assert_eq!(at(&split, 60, 160), 255, "the larger left part is the bed");
        assert_eq!(at(&split, 150, 160), 0, "the smaller right part is dropped");
    }
}
