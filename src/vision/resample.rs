//! The analysis resolution: a large drum is measured on an area-averaged copy of its crop.
//!
//! The repose angle is a fit over hundreds of boundary points and the pocket occupancies are
//! area fractions; neither needs the 2 million pixels of a 1920x1080 photo. When the drum
//! diameter exceeds a limit, the crop around the drum is reduced by the smallest integer factor
//! that brings the diameter to the limit or below, each analysis pixel being the mean of an
//! `f x f` block of photo pixels (area averaging: noise drops by a factor f, edges stay where
//! they were, no aliasing of the particle texture).
//!
//! Coordinates: analysis pixel (u, v) covers photo pixels `x0 + f u .. x0 + f u + f - 1` (and
//! likewise in y), so its centre is at `x = x0 + f u + (f - 1) / 2` in the photo; see
//! [`to_photo`].

use image::GrayImage;

/// Default largest drum diameter (pixels) analysed at full resolution: above it the photo is
/// reduced (see the module docs). At 800 px a 10 mm particle of the study's 500 mm drum is
/// still 16 px across. On noisy 1920x1080 photos with uneven light, straight surfaces at
/// 15-50 degrees, the angle at limits from 800 down to 200 px agreed with the full-resolution
/// angle within 0.12 degree, at 100 px within 0.22 degree (`examples/resolution_sweep.rs`).
pub const DEFAULT_MAX_ANALYSIS_DIAMETER_PX: u32 = 800;

/// Smallest accepted limit (pixels): below it a particle would shrink to about a pixel.
pub const MIN_ANALYSIS_DIAMETER_PX: u32 = 100;

/// The reduction factor for a drum of `radius_px`: 1 when `max_diameter_px` is `None` or the
/// diameter fits, else the smallest integer f with `2 radius / f <= max_diameter_px`.
pub fn analysis_factor(radius_px: f64, max_diameter_px: Option<u32>) -> u32 {
    match max_diameter_px {
        Some(max) if max > 0 && 2.0 * radius_px > f64::from(max) => {
            (2.0 * radius_px / f64::from(max)).ceil().max(1.0) as u32
        }
        _ => 1,
    }
}

/// Photo coordinate of analysis coordinate `u` for a crop starting at `origin` (photo pixels)
/// reduced by `factor`.
pub fn to_photo(u: f64, origin: u32, factor: u32) -> f64 {
    f64::from(origin) + f64::from(factor) * u + 0.5 * f64::from(factor - 1)
}

/// Analysis coordinate of photo coordinate `x`; the inverse of [`to_photo`].
pub fn from_photo(x: f64, origin: u32, factor: u32) -> f64 {
    (x - f64::from(origin) - 0.5 * f64::from(factor - 1)) / f64::from(factor)
}

/// The `w x h` analysis image of the photo region starting at (`x0`, `y0`): block means of
/// `factor x factor` photo pixels (rounded), or a plain crop for `factor = 1`. The region
/// `x0 .. x0 + factor w`, `y0 .. y0 + factor h` must lie inside `grey`.
pub fn crop_reduced(grey: &GrayImage, x0: u32, y0: u32, w: u32, h: u32, factor: u32) -> GrayImage {
    let stride = grey.width() as usize;
    let (x0, y0, w, h, f) = (
        x0 as usize,
        y0 as usize,
        w as usize,
        h as usize,
        factor as usize,
    );
    assert!(x0 + f * w <= stride && (y0 + f * h) * stride <= grey.as_raw().len());
    let src = grey.as_raw();
    let mut out = vec![0u8; w * h];
    if f == 1 {
        for (y, row) in out.chunks_exact_mut(w).enumerate() {
            let start = (y0 + y) * stride + x0;
            row.copy_from_slice(&src[start..start + w]);
        }
    } else {
        let mut sums = vec![0u32; w];
        let (n, half) = ((f * f) as u32, (f * f / 2) as u32);
        for (y, row) in out.chunks_exact_mut(w).enumerate() {
            sums.fill(0);
            for k in 0..f {
                let start = (y0 + f * y + k) * stride + x0;
                let line = &src[start..start + f * w];
                for (s, block) in sums.iter_mut().zip(line.chunks_exact(f)) {
                    *s += block.iter().map(|&v| u32::from(v)).sum::<u32>();
                }
            }
            for (o, &s) in row.iter_mut().zip(&sums) {
                *o = ((s + half) / n) as u8;
            }
        }
    }
    GrayImage::from_raw(w as u32, h as u32, out).expect("buffer matches the dimensions")
}

/// Row spans (inclusive x ranges, `None` for a row missing it) of a disc of radius `r` centred at (cx, cy) in a `w` x `h` crop.
pub(crate) fn disc_spans(cx: f64, cy: f64, r: f64, w: u32, h: u32) -> Vec<Option<(u32, u32)>> {
    (0..h)
        .map(|y| {
            let dy = f64::from(y) - cy;
            let half = (r * r - dy * dy).max(-1.0);
            if half < 0.0 {
                return None;
            }
            let half = half.sqrt();
            let a = (cx - half).ceil().max(0.0);
            let b = (cx + half).floor().min(f64::from(w) - 1.0);
            (a <= b).then_some((a as u32, b as u32))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn factor_is_the_smallest_integer_bringing_the_diameter_under_the_limit() {
        assert_eq!(analysis_factor(486.0, Some(800)), 2);
        assert_eq!(analysis_factor(400.0, Some(800)), 1);
        assert_eq!(analysis_factor(400.1, Some(800)), 2);
        assert_eq!(analysis_factor(1300.0, Some(800)), 4);
        assert_eq!(analysis_factor(5000.0, None), 1);
    }

    #[test]
    fn reduction_averages_blocks_and_maps_coordinates_back() {
        let img = GrayImage::from_fn(9, 7, |x, y| image::Luma([(10 * x + y) as u8]));
        let r = crop_reduced(&img, 1, 1, 4, 3, 2);
        assert_eq!(r.dimensions(), (4, 3));
        // Block of photo pixels x 3..=4, y 1..=2: (31 + 32 + 41 + 42) / 4 = 36.5 -> 37.
        assert_eq!(r.get_pixel(1, 0)[0], 37);
        let plain = crop_reduced(&img, 2, 3, 3, 2, 1);
        assert_eq!(plain.get_pixel(2, 1)[0], img.get_pixel(4, 4)[0]);
        // The centre of analysis pixel 1 is the middle of photo pixels 3 and 4.
        assert!((to_photo(1.0, 1, 2) - 3.5).abs() < 1e-12);
        for f in [1, 2, 3] {
            assert!((from_photo(to_photo(7.25, 5, f), 5, f) - 7.25).abs() < 1e-12);
        }
    }
}
