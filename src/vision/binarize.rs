//! Stage 1: from a greyscale photo to a binary bed-class mask of the drum interior.
//!
//! Only pixels inside the analysed disc (the drum circle shrunk by the rim exclusion) take part;
//! everything else is cleared. The threshold is Otsu's on the histogram of those pixels (or
//! fixed), optionally after removing a planar illumination gradient. A large drum is analysed on
//! an area-averaged reduction of its crop ([`super::resample`]); every loop runs over row
//! slices of the crop.

use image::GrayImage;
use imageproc::contrast::otsu_level;
use imageproc::stats::histogram;
use nalgebra::{Matrix4, Vector4};

use super::error::PhotoProblem;
use super::resample::{analysis_factor, crop_reduced, disc_spans, from_photo, to_photo};
use super::{DrumCircle, Polarity};

/// Lowest Otsu separability (between-class over total variance) of the drum interior for it to
/// count as two-toned. A single Gaussian gives 2/pi = 0.64, a flat histogram 0.75; bed photos
/// are typically above 0.85.
pub const MIN_SEPARABILITY: f64 = 0.7;

/// How the grey-level threshold is chosen.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase", tag = "method", content = "level")]
pub enum ThresholdMethod {
    /// Otsu's threshold over the pixels of the analysed disc.
    Otsu,
    /// A fixed grey level 0..255 (pixels above it are "light"); applied after illumination
    /// correction, which keeps the level at the drum centre unchanged.
    Fixed(u8),
}

/// Illumination flattening before thresholding.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Illumination {
    /// Use the grey levels as they are.
    None,
    /// Fit `ln(v + 1) = a_class + b x + c y` over the analysed disc (one intercept per
    /// provisional Otsu class, a shared planar gradient) and divide the gradient out. This
    /// removes a multiplicative lighting gradient without confusing the bed with the light
    /// (unlike dividing by a large blur, which would also flatten the bed/empty contrast).
    Plane,
}

/// Binarization settings (a subset of the repose/discharge options).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BinarizeSettings {
    /// Fraction of the drum radius cut off at the rim (rim, its reflections, wall shadow).
    pub rim_exclusion: f64,
    /// Threshold choice.
    pub threshold: ThresholdMethod,
    /// Illumination flattening.
    pub illumination: Illumination,
    /// Which class is the bed.
    pub polarity: Polarity,
    /// Largest drum diameter analysed at full resolution, pixels (`None`: always full); see
    /// [`super::resample`].
    pub max_analysis_diameter_px: Option<u32>,
}

/// The binarized drum interior, cropped to the bounding box of the analysed disc and reduced
/// to the analysis resolution: "crop coordinates" are analysis pixels, `factor` photo pixels
/// wide, counted from (`x0`, `y0`) (see [`BinaryDrum::to_photo`]).
#[derive(Debug, Clone)]
pub struct BinaryDrum {
    /// Crop offset x in the full image, photo pixels.
    pub x0: u32,
    /// Crop offset y in the full image, photo pixels.
    pub y0: u32,
    /// Photo pixels per analysis pixel (1: full resolution).
    pub factor: u32,
    /// The drum circle as given, photo pixels.
    pub image_circle: DrumCircle,
    /// The drum circle in crop coordinates (analysis pixels).
    pub circle: DrumCircle,
    /// Radius of the analysed disc, analysis pixels.
    pub inner_radius: f64,
    /// Per crop row, the inclusive x range inside the analysed disc (`None` if the row misses it).
    pub spans: Vec<Option<(u32, u32)>>,
    /// 255 where the pixel is of the bed class, 0 elsewhere (and outside the disc).
    pub bed: GrayImage,
    /// The grey level used (after illumination correction).
    pub threshold: u8,
    /// Whether the bed was the light class.
    pub bed_is_light: bool,
    /// How far the drum circle reaches outside the photo, photo pixels (0: it lies inside; the
    /// part outside is not measured).
    pub overflow_px: f64,
}

impl BinaryDrum {
    /// True if crop pixel (x, y) lies in the analysed disc.
    pub fn inside(&self, x: u32, y: u32) -> bool {
        self.spans
            .get(y as usize)
            .copied()
            .flatten()
            .is_some_and(|(a, b)| x >= a && x <= b)
    }

    /// Photo coordinates of the crop point (x, y) (analysis pixels).
    pub fn to_photo(&self, x: f64, y: f64) -> (f64, f64) {
        (
            to_photo(x, self.x0, self.factor),
            to_photo(y, self.y0, self.factor),
        )
    }
}

/// Fail with [`PhotoProblem::Uniform`] when the whole image has (almost) no contrast: the
/// 1st-to-99th percentile spread of grey levels is below 8 levels.
pub fn check_contrast(grey: &GrayImage) -> Result<(), PhotoProblem> {
    let mut hist = [0u64; 256];
    for &v in grey.as_raw().iter().step_by(3) {
        hist[v as usize] += 1;
    }
    let spread = percentile_spread(&hist);
    if spread < 8 {
        Err(PhotoProblem::Uniform { spread })
    } else {
        Ok(())
    }
}

fn percentile_spread(hist: &[u64; 256]) -> u8 {
    let total: u64 = hist.iter().sum();
    if total == 0 {
        return 0;
    }
    let level = |q: f64| {
        let target = (q * total as f64).ceil().max(1.0) as u64;
        let mut acc = 0;
        for (i, &h) in hist.iter().enumerate() {
            acc += h;
            if acc >= target {
                return i as u8;
            }
        }
        255
    };
    level(0.99) - level(0.01)
}

/// Most pixels in the analysed disc for [`otsu`]: `imageproc::contrast::otsu_level` sums
/// `level * count` in `u32`, which a single grey level of more pixels than this overflows.
pub const MAX_OTSU_PIXELS: usize = (u32::MAX / 255) as usize;

/// Otsu's threshold of the grey levels `values` and its separability (between-class over
/// total variance); pixels with value > threshold form the light class. The threshold is
/// `imageproc::contrast::otsu_level` of the values as a one-row image (the analysed disc is not
/// a rectangle), the first of equal maxima; fails with [`PhotoProblem::DiscTooLarge`] above
/// [`MAX_OTSU_PIXELS`] values.
pub fn otsu(values: Vec<u8>) -> Result<(u8, f64), PhotoProblem> {
    if values.len() > MAX_OTSU_PIXELS {
        return Err(PhotoProblem::DiscTooLarge {
            pixels: values.len(),
            max: MAX_OTSU_PIXELS,
        });
    }
    let row = GrayImage::from_raw(values.len() as u32, 1, values).expect("one row of values");
    let level = otsu_level(&row);
    let hist = histogram(&row).channels[0];
    Ok((level, separability(&hist, level)))
}

/// Between-class over total variance of `hist` split into <= `level` and > `level` (0 for a
/// single grey level).
fn separability(hist: &[u32; 256], level: u8) -> f64 {
    let (mut total, mut sum_all, mut w0, mut sum0) = (0.0, 0.0, 0.0, 0.0);
    for (i, &h) in hist.iter().enumerate() {
        let (h, v) = (f64::from(h), i as f64);
        total += h;
        sum_all += v * h;
        if i <= usize::from(level) {
            w0 += h;
            sum0 += v * h;
        }
    }
    let w1 = total - w0;
    if w0 == 0.0 || w1 == 0.0 {
        return 0.0;
    }
    let mean = sum_all / total;
    let var_total = hist
        .iter()
        .enumerate()
        .map(|(i, &h)| f64::from(h) * (i as f64 - mean).powi(2))
        .sum::<f64>()
        / total;
    let between = w0 * w1 * (sum0 / w0 - (sum_all - sum0) / w1).powi(2) / (total * total);
    between / var_total
}

/// Binarize the drum interior of `grey` into bed / not bed.
///
/// A circle reaching outside the image by up to [`super::MAX_OVERFLOW_FRAC`] of its radius (a
/// drum filling the frame) is clipped: only the part of the analysed disc inside the image is
/// measured ([`BinaryDrum::overflow_px`] says how far it reached out). Fails with
/// [`PhotoProblem::DrumOutsideImage`] (as a given circle) if it reaches farther and
/// with [`PhotoProblem::EmptyDrum`] if the interior is not two-toned (Otsu separability below
/// [`MIN_SEPARABILITY`]).
pub fn binarize(
    grey: &GrayImage,
    circle: &DrumCircle,
    settings: &BinarizeSettings,
) -> Result<BinaryDrum, PhotoProblem> {
    let (width, height) = grey.dimensions();
    if !circle.measurable_in(width, height) {
        return Err(PhotoProblem::DrumOutsideImage {
            circle: *circle,
            width,
            height,
            given: true,
        });
    }
    let overflow_px = circle.overflow_px(width, height).max(0.0);
    let r_in = circle.radius * (1.0 - settings.rim_exclusion);
    let f = analysis_factor(circle.radius, settings.max_analysis_diameter_px);
    let x0 = (circle.cx - r_in).floor().max(0.0) as u32;
    let y0 = (circle.cy - r_in).floor().max(0.0) as u32;
    let x1 = ((circle.cx + r_in).ceil() as u32).min(width - 1);
    let y1 = ((circle.cy + r_in).ceil() as u32).min(height - 1);
    // Whole blocks only: a partial block at the image border is dropped (it lies outside the
    // analysed disc but for at most a sliver of one analysis pixel).
    let w = (x1 - x0 + 1).div_ceil(f).min((width - x0) / f);
    let h = (y1 - y0 + 1).div_ceil(f).min((height - y0) / f);
    let img = crop_reduced(grey, x0, y0, w, h, f);
    let local = DrumCircle {
        cx: from_photo(circle.cx, x0, f),
        cy: from_photo(circle.cy, y0, f),
        radius: circle.radius / f64::from(f),
    };
    let r_in = r_in / f64::from(f);
    let spans = disc_spans(local.cx, local.cy, r_in, w, h);
    let wu = w as usize;
    let rows = || {
        img.as_raw()
            .chunks_exact(wu)
            .zip(&spans)
            .enumerate()
            .filter_map(|(y, (row, span))| {
                span.map(|(a, b)| (y, a as usize, &row[a as usize..=b as usize]))
            })
    };

    let disc: Vec<u8> = rows().flat_map(|(_, _, row)| row.iter().copied()).collect();
    let (raw_level, raw_separability) = otsu(disc)?;

    // Per-column and per-row gain factors of the illumination model (1 without flattening).
    let (mut fx, mut fy) = (vec![1.0f32; wu], vec![1.0f32; h as usize]);
    let (mut auto_level, mut separability) = (raw_level, raw_separability);
    let disc_len: usize = rows().map(|(_, _, row)| row.len()).sum();
    if settings.illumination == Illumination::Plane {
        // Alternate: classes from the current correction -> gradient fit -> new correction and
        // Otsu level. A few rounds converge even when the first split is poor.
        for _ in 0..4 {
            let (b, c) = fit_plane_gradient(&img, &spans, &local, &fx, &fy, auto_level);
            for (x, f) in fx.iter_mut().enumerate() {
                *f = (-(b * (x as f64 - local.cx) / local.radius)).exp() as f32;
            }
            for (y, f) in fy.iter_mut().enumerate() {
                *f = (-(c * (y as f64 - local.cy) / local.radius)).exp() as f32;
            }
            let mut corrected = Vec::with_capacity(disc_len);
            for (y, a, row) in rows() {
                let fyy = fy[y];
                // Gains are positive: adding 0.5 and truncating rounds; `as` saturates.
                corrected.extend(
                    row.iter()
                        .zip(&fx[a..])
                        .map(|(&v, &fxx)| (f32::from(v) * fxx * fyy + 0.5).min(255.0) as u8),
                );
            }
            (auto_level, separability) = otsu(corrected)?;
        }
    }
    if separability < MIN_SEPARABILITY {
        return Err(PhotoProblem::EmptyDrum(format!(
            "the drum interior is not two-toned (Otsu separability {separability:.2} < \
             {MIN_SEPARABILITY}); no bed to measure"
        )));
    }
    let level = match settings.threshold {
        ThresholdMethod::Fixed(t) => t,
        ThresholdMethod::Otsu => auto_level,
    };

    // The light class, and the mean row of each class (for the automatic polarity).
    let mut mask = vec![0u8; img.as_raw().len()];
    let (mut n_light, mut y_light, mut n_disc, mut y_disc) = (0u64, 0.0f64, 0u64, 0.0f64);
    for (y, a, row) in rows() {
        let out = &mut mask[y * wu + a..][..row.len()];
        let fyy = fy[y];
        let mut n = 0u64;
        for ((o, &v), &fxx) in out.iter_mut().zip(row).zip(&fx[a..]) {
            let light = f32::from(v) * fxx * fyy > f32::from(level);
            *o = if light { 255 } else { 0 };
            n += u64::from(light);
        }
        n_light += n;
        y_light += n as f64 * y as f64;
        n_disc += row.len() as u64;
        y_disc += row.len() as f64 * y as f64;
    }
    let (n_dark, y_dark) = (n_disc - n_light, y_disc - y_light);
    let bed_is_light = match settings.polarity {
        Polarity::Light => true,
        Polarity::Dark => false,
        Polarity::Auto => {
            n_dark == 0 || (n_light > 0 && y_light / n_light as f64 > y_dark / n_dark as f64)
        }
    };
    if !bed_is_light {
        for (y, a, row) in rows() {
            for o in &mut mask[y * wu + a..][..row.len()] {
                *o = !*o;
            }
        }
    }
    Ok(BinaryDrum {
        x0,
        y0,
        factor: f,
        image_circle: *circle,
        circle: local,
        inner_radius: r_in,
        spans,
        bed: GrayImage::from_raw(w, h, mask).expect("buffer matches the dimensions"),
        threshold: level,
        bed_is_light,
        overflow_px,
    })
}

/// Least-squares fit of `ln(v + 1) = a_light [light] + a_dark [dark] + b dx + c dy` over
/// every 4th pixel in each direction of the disc (dx, dy in units of the drum radius), the
/// classes split at `level` after the current gain correction `fx[x] fy[y]`; returns the
/// gradient (b, c). Falls back to no gradient if the system is singular.
fn fit_plane_gradient(
    img: &GrayImage,
    spans: &[Option<(u32, u32)>],
    circle: &DrumCircle,
    fx: &[f32],
    fy: &[f32],
    level: u8,
) -> (f64, f64) {
    let w = img.width() as usize;
    let mut ata = Matrix4::<f64>::zeros();
    let mut atb = Vector4::<f64>::zeros();
    let level = f32::from(level);
    for (y, (row, span)) in img
        .as_raw()
        .chunks_exact(w)
        .zip(spans)
        .enumerate()
        .step_by(4)
    {
        let Some((a, b)) = *span else { continue };
        let dy = (y as f64 - circle.cy) / circle.radius;
        for x in (a as usize..=b as usize).step_by(4) {
            let v = row[x];
            let dx = (x as f64 - circle.cx) / circle.radius;
            let row = if f32::from(v) * fx[x] * fy[y] > level {
                Vector4::new(1.0, 0.0, dx, dy)
            } else {
                Vector4::new(0.0, 1.0, dx, dy)
            };
            ata += row * row.transpose();
            atb += row * (f64::from(v) + 1.0).ln();
        }
    }
    match ata.try_inverse() {
        Some(inv) => {
            let sol = inv * atb;
            (sol[2], sol[3])
        }
        None => (0.0, 0.0),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::Luma;

    fn two_tone(w: u32, h: u32, split_y: u32, top: u8, bottom: u8) -> GrayImage {
        GrayImage::from_fn(w, h, |_, y| Luma([if y < split_y { top } else { bottom }]))
    }

    #[test]
    fn otsu_splits_two_levels_between_them() {
        let mut values = vec![40u8; 500];
        values.extend([200u8; 300]);
        let (t, sep) = otsu(values).unwrap();
        assert!((40..200).contains(&t));
        assert!(sep > 0.99);
        // One grey level: no split, no separability.
        assert_eq!(otsu(vec![128u8; 50]).unwrap(), (0, 0.0));
        assert_eq!(otsu(Vec::new()).unwrap(), (0, 0.0));
    }

    /// The histogram Otsu the imageproc call replaced (first maximum of the between-class
    /// variance, classes <= t and > t), kept to check that the threshold and separability
    /// are the same.
    fn otsu_by_hand(values: &[u8]) -> (u8, f64) {
        let mut hist = [0u64; 256];
        for &v in values {
            hist[v as usize] += 1;
        }
        let total = values.len() as f64;
        let sum_all: f64 = values.iter().map(|&v| f64::from(v)).sum();
        let mean = sum_all / total;
        let var_total = values
            .iter()
            .map(|&v| (f64::from(v) - mean).powi(2))
            .sum::<f64>()
            / total;
        let (mut best_t, mut best_var) = (0u8, -1.0);
        let (mut w0, mut sum0) = (0.0, 0.0);
        for (t, &h) in hist.iter().enumerate().take(255) {
            w0 += h as f64;
            sum0 += t as f64 * h as f64;
            let w1 = total - w0;
            if w0 == 0.0 || w1 == 0.0 {
                continue;
            }
            let between = w0 * w1 * (sum0 / w0 - (sum_all - sum0) / w1).powi(2) / (total * total);
            if between > best_var {
                (best_t, best_var) = (t as u8, between);
            }
        }
        (best_t, best_var.max(0.0) / var_total)
    }

    #[test]
    fn otsu_matches_the_hand_written_histogram_otsu() {
        // Bimodal noisy levels of varied balance and spread, and a symmetric two-level case
        // where every threshold between the levels ties (the first is taken by both).
        let mut s = 7u64;
        let mut next = || {
            s = s.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1);
            (s >> 33) as u32
        };
        for case in 0..40u32 {
            let n = 2000 + 97 * case as usize;
            let (lo, hi) = (20 + case, 120 + 3 * case);
            let split = 0.1 + 0.02 * f64::from(case);
            let values: Vec<u8> = (0..n)
                .map(|i| {
                    let base = if (i as f64) < split * n as f64 {
                        hi
                    } else {
                        lo
                    };
                    (base + next() % (10 + case)).min(255) as u8
                })
                .collect();
            let (t, sep) = otsu(values.clone()).unwrap();
            let (t0, sep0) = otsu_by_hand(&values);
            assert_eq!(t, t0, "case {case}");
            assert!((sep - sep0).abs() < 1e-12, "case {case}: {sep} vs {sep0}");
        }
        let mut values = vec![50u8; 100];
        values.extend([150u8; 100]);
        assert_eq!(otsu(values.clone()).unwrap().0, otsu_by_hand(&values).0);
        assert_eq!(otsu(values).unwrap().0, 50);
    }

    /// Otsu, automatic polarity, no illumination correction, full resolution.
    fn otsu_auto() -> BinarizeSettings {
        BinarizeSettings {
            rim_exclusion: 0.03,
            threshold: ThresholdMethod::Otsu,
            illumination: Illumination::None,
            polarity: Polarity::Auto,
            max_analysis_diameter_px: None,
        }
    }

    #[test]
    fn auto_polarity_picks_the_lower_class_as_bed() {
        let circle = DrumCircle {
            cx: 50.0,
            cy: 50.0,
            radius: 45.0,
        };
        let settings = otsu_auto();
        for (top, bottom, light) in [(30u8, 220u8, true), (220, 30, false)] {
            let img = two_tone(101, 101, 60, top, bottom);
            let b = binarize(&img, &circle, &settings).unwrap();
            assert_eq!(b.bed_is_light, light);
            let (lx, ly) = (50 - b.x0, 80 - b.y0);
            assert_eq!(b.bed.get_pixel(lx, ly)[0], 255);
            assert_eq!(b.bed.get_pixel(lx, 30 - b.y0)[0], 0);
        }
    }

    #[test]
    fn plane_correction_recovers_a_split_hidden_by_a_strong_gradient() {
        // Bed (bottom) 120, empty 60, times a gain falling from 1.9 on the left to 0.3 on the
        // right: without correction, light and dark overlap in grey level.
        let img = GrayImage::from_fn(201, 201, |x, y| {
            let base = if y >= 120 { 120.0 } else { 60.0 };
            let gain = 1.9 - 1.6 * f64::from(x) / 200.0;
            Luma([(base * gain).round() as u8])
        });
        let circle = DrumCircle {
            cx: 100.0,
            cy: 100.0,
            radius: 98.0,
        };
        let mut settings = BinarizeSettings {
            rim_exclusion: 0.03,
            threshold: ThresholdMethod::Otsu,
            illumination: Illumination::Plane,
            polarity: Polarity::Light,
            max_analysis_diameter_px: None,
        };
        let b = binarize(&img, &circle, &settings).unwrap();
        let wrong = |b: &BinaryDrum| {
            let mut n = 0;
            for (y, span) in b.spans.iter().enumerate() {
                if let Some((a, e)) = *span {
                    for x in a..=e {
                        let truth = (y as u32 + b.y0) >= 120;
                        n += usize::from((b.bed.get_pixel(x, y as u32)[0] == 255) != truth);
                    }
                }
            }
            n
        };
        assert!(wrong(&b) < 30, "{} pixels misclassified", wrong(&b));
        settings.illumination = Illumination::None;
        // Without flattening the gradient defeats a global threshold: either the interior does
        // not look two-toned at all or many pixels are misclassified.
        match binarize(&img, &circle, &settings) {
            Err(PhotoProblem::EmptyDrum(_)) => {}
            Ok(plain) => assert!(wrong(&plain) > 1000),
            Err(e) => panic!("unexpected {e}"),
        }
    }

    #[test]
    fn single_tone_drum_is_empty_and_flat_image_is_uniform() {
        let img = GrayImage::from_pixel(80, 80, Luma([128]));
        assert!(matches!(
            check_contrast(&img),
            Err(PhotoProblem::Uniform { .. })
        ));
        let mut noisy = img.clone();
        let mut s = 1u32;
        for p in noisy.pixels_mut() {
            // Sum of three uniform draws: a unimodal, roughly Gaussian noise.
            let mut v = 100u8;
            for _ in 0..3 {
                s = s.wrapping_mul(1_103_515_245).wrapping_add(12_345);
                v += ((s >> 16) % 7) as u8;
            }
            p[0] = v;
        }
        let circle = DrumCircle {
            cx: 40.0,
            cy: 40.0,
            radius: 35.0,
        };
        let settings = otsu_auto();
        assert!(matches!(
            binarize(&noisy, &circle, &settings),
            Err(PhotoProblem::EmptyDrum(_))
        ));
        let off = DrumCircle { cx: 20.0, ..circle };
        assert!(matches!(
            binarize(&noisy, &off, &settings),
            Err(PhotoProblem::DrumOutsideImage { .. })
        ));
    }
}
