//! Benchmark: 200 synthetic 1920x1080 drum photos measured as one batch, reading included.
//!
//! `cargo run --release --example bench_vision [-- --jpeg] [-- --full-res] [-- --detect]`
//! - `--jpeg`: the photos are JPEG (quality 90) instead of PNG;
//! - `--full-res`: analyse at full resolution (`max_analysis_diameter_px = None`) instead of
//!   the default analysis resolution;
//! - `--detect`: detect the rim (once for the set, checked on every photo) instead of giving
//!   the drum circle;
//! - `--stages`: instead, time the hand-written opening + closing and bed region
//!   (`vision::bed::{clean, find_bed}`) against imageproc's (`morphology::{open_mut, close_mut}`
//!   with `Norm::L1`, `region_labelling::connected_components`) on the masks of 8 photos held in
//!   memory, alternating the two, and check that they agree pixel for pixel.
//!
//! The photos are generated once (slow) into `target/bench_vision_photos/` and reused; only the
//! measurement of the batch is timed. The true surface angle of photo i is 30 + (i mod 7)
//! degrees, and the report gives the largest error of the measured angles.

use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::time::Instant;

use drumcal::vision::bed::{clean, find_bed};
use drumcal::vision::binarize::{BinaryDrum, binarize};
use drumcal::vision::synthetic::{BedSurface, DrumScene, Effects, bed_photo};
use drumcal::vision::{PhotoOptions, ReposeOptions, measure_repose_batch};
use image::codecs::jpeg::JpegEncoder;
use image::{GrayImage, Luma};
use imageproc::distance_transform::Norm;
use imageproc::morphology::{close_mut, open_mut};
use imageproc::region_labelling::{Connectivity, connected_components};
use rayon::prelude::*;

const PHOTOS: u64 = 200;

fn true_angle(i: u64) -> f64 {
    30.0 + (i % 7) as f64
}

fn photo_paths(dir: &Path, ext: &str) -> Vec<PathBuf> {
    (0..PHOTOS)
        .map(|i| dir.join(format!("photo_{i:03}.{ext}")))
        .collect()
}

/// Generate the photos that are missing from `dir`.
fn ensure_photos(scene: &DrumScene, paths: &[PathBuf], jpeg: bool) {
    let t = Instant::now();
    let made: usize = paths
        .par_iter()
        .enumerate()
        .filter(|(_, p)| !p.exists())
        .map(|(i, p)| {
            let i = i as u64;
            let (img, _) = bed_photo(scene, &surface(i), &effects(), i);
            // Write under a temporary name so an interrupted run leaves no half file behind.
            let tmp = p.with_extension("part");
            if jpeg {
                let file = std::fs::File::create(&tmp).expect("create photo");
                JpegEncoder::new_with_quality(BufWriter::new(file), 90)
                    .encode_image(&img)
                    .expect("write jpeg");
            } else {
                img.save_with_format(&tmp, image::ImageFormat::Png)
                    .expect("write png");
            }
            std::fs::rename(&tmp, p).expect("rename photo");
            1
        })
        .sum();
    if made > 0 {
        println!(
            "generated {made} photos in {:.1} s",
            t.elapsed().as_secs_f64()
        );
    }
}

/// The bed as imageproc's 8-connected components would give it: the largest component with a
/// pixel in the bottom band of the disc (as `find_bed`, the first met in row order on a tie).
fn imageproc_bed(drum: &BinaryDrum, cleaned: &GrayImage) -> GrayImage {
    let labels = connected_components(cleaned, Connectivity::Eight, Luma([0u8]));
    let mut areas = vec![0u64; 1];
    for &l in labels.as_raw() {
        if l as usize >= areas.len() {
            areas.resize(l as usize + 1, 0);
        }
        areas[l as usize] += 1;
    }
    let w = cleaned.width() as usize;
    let (cx, cy, r) = (drum.circle.cx, drum.circle.cy, drum.inner_radius);
    let band = (r - 3.0).max(0.0).powi(2);
    let mut best: Option<(u32, u64)> = None;
    for (y, span) in drum.spans.iter().enumerate() {
        let Some((a, b)) = *span else { continue };
        let dy = y as f64 - cy;
        for x in (a as usize..=b as usize).filter(|_| dy > 0.0) {
            let l = labels.as_raw()[y * w + x];
            if l != 0 && (x as f64 - cx).powi(2) + dy * dy >= band {
                let area = areas[l as usize];
                if best.is_none_or(|(_, largest)| area > largest) {
                    best = Some((l, area));
                }
            }
        }
    }
    let label = best.expect("a bed").0;
    let mask = labels
        .iter()
        .map(|&l| if l == label { 255 } else { 0 })
        .collect();
    GrayImage::from_raw(cleaned.width(), cleaned.height(), mask).expect("same size")
}

/// `--stages`: hand-written against imageproc, alternated, medians over 8 photos x 15 rounds.
fn stages(scene: &DrumScene, full_res: bool) {
    let mut opts = PhotoOptions {
        drum: Some(scene.circle),
        ..Default::default()
    };
    if full_res {
        opts.max_analysis_diameter_px = None;
    }
    let drums: Vec<BinaryDrum> = (0..8)
        .map(|i| {
            let (img, _) = bed_photo(scene, &surface(i), &effects(), i);
            let grey = image::DynamicImage::ImageRgb8(img).to_luma8();
            binarize(&grey, &scene.circle, &opts.settings()).expect("binarizes")
        })
        .collect();
    let r = opts.clean_radius_analysis_px(scene.circle.radius, drums[0].factor);
    let (mut own, mut theirs) = (Vec::new(), Vec::new());
    for round in 0..15 {
        for d in &drums {
            for own_first in [round % 2 == 0, round % 2 != 0] {
                let t = Instant::now();
                let bed = if own_first {
                    find_bed(d, &clean(d, r)).expect("a bed")
                } else {
                    let mut m = d.bed.clone();
                    open_mut(&mut m, Norm::L1, r);
                    close_mut(&mut m, Norm::L1, r);
                    let inside = |x: u32, y: u32| d.inside(x, y);
                    for (x, y, p) in m.enumerate_pixels_mut() {
                        if !inside(x, y) {
                            p[0] = 0;
                        }
                    }
                    imageproc_bed(d, &m)
                };
                let ms = 1e3 * t.elapsed().as_secs_f64();
                if own_first {
                    own.push((ms, bed))
                } else {
                    theirs.push((ms, bed))
                }
            }
        }
    }
    assert!(
        own.iter().zip(&theirs).all(|(a, b)| a.1 == b.1),
        "the hand-written and imageproc beds differ"
    );
    let median = |v: &[(f64, GrayImage)]| {
        let mut t: Vec<f64> = v.iter().map(|x| x.0).collect();
        t.sort_by(f64::total_cmp);
        (t[t.len() / 2], t[t.len() / 10], t[t.len() * 9 / 10])
    };
    let ((a, a10, a90), (b, b10, b90)) = (median(&own), median(&theirs));
    println!(
        "{}x{} masks, radius {r} px: clean + find_bed hand-written {a:.2} ms (10-90 % \
         {a10:.2}-{a90:.2}), imageproc {b:.2} ms ({b10:.2}-{b90:.2}); same beds",
        drums[0].bed.width(),
        drums[0].bed.height()
    );
}

fn surface(i: u64) -> BedSurface {
    BedSurface {
        angle_deg: true_angle(i),
        fill_fraction: 0.2,
        airborne: 4,
        ..Default::default()
    }
}

fn effects() -> Effects {
    Effects {
        noise_sigma: 6.0,
        blur_sigma: 0.8,
        lighting_gradient: 0.3,
        ..Default::default()
    }
}

fn main() {
    let has = |flag: &str| std::env::args().any(|a| a == flag);
    let (detect, jpeg, full_res) = (has("--detect"), has("--jpeg"), has("--full-res"));
    if has("--stages") {
        stages(&DrumScene::centred(1920, 1080), full_res);
        return;
    }
    let ext = if jpeg { "jpg" } else { "png" };
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("target/bench_vision_photos")
        .join(ext);
    std::fs::create_dir_all(&dir).expect("photo dir");
    let scene = DrumScene::centred(1920, 1080);
    let paths = photo_paths(&dir, ext);
    ensure_photos(&scene, &paths, jpeg);

    let mut opts = ReposeOptions::default();
    if !detect {
        opts.photo.drum = Some(scene.circle);
    }
    if full_res {
        opts.photo.max_analysis_diameter_px = None;
    }
    let t = Instant::now();
    let batch = measure_repose_batch(&paths, &opts).expect("valid options");
    let secs = t.elapsed().as_secs_f64();
    let max_err = batch
        .measurements
        .iter()
        .map(|(p, m)| {
            let i = paths.iter().position(|q| q == p).expect("known photo") as u64;
            (m.angle_deg - true_angle(i)).abs()
        })
        .fold(0.0, f64::max);
    let threads = rayon::current_num_threads();
    if detect {
        // The rim detected once for the set (first photos) and checked on the others.
        let own = batch
            .measurements
            .iter()
            .filter(|m| m.1.circle_source == drumcal::vision::CircleSource::DetectedInPhoto)
            .count();
        println!(
            "rim: set circle {:?}; detected afresh on {own} photos",
            batch.set_circle.map(|s| s.circle)
        );
    }
    println!(
        "{} {ext}: measured {} photos ({} failed) in {secs:.2} s on {threads} threads \
         ({:.1} ms/photo per thread); analysis diameter {}; rim {}; mean {:.2} deg, std {:.2} \
         deg, largest error {max_err:.2} deg",
        if secs < 4.0 {
            "MEETS <4 s"
        } else {
            "MISSES <4 s"
        },
        batch.report.images.len(),
        batch.failures.len(),
        1000.0 * secs * threads as f64 / paths.len() as f64,
        opts.photo
            .max_analysis_diameter_px
            .map_or("full".to_string(), |d| format!("<= {d} px")),
        if detect { "detected" } else { "given" },
        batch.report.mean_deg.unwrap_or(f64::NAN),
        batch.report.std_deg.unwrap_or(f64::NAN),
    );
}
