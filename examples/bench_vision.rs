//! Benchmark: 200 synthetic 1920x1080 drum photos measured as one batch, reading included.
//!
//! `cargo run --release --example bench_vision [-- --jpeg] [-- --full-res] [-- --detect]`
//! - `--jpeg`: the photos are JPEG (quality 90) instead of PNG;
//! - `--full-res`: analyse at full resolution (`max_analysis_diameter_px = None`) instead of
//!   the default analysis resolution;
//! - `--detect`: detect the rim in every photo instead of giving the drum circle.
//!
//! The photos are generated once (slow) into `target/bench_vision_photos/` and reused; only the
//! measurement of the batch is timed. The true surface angle of photo i is 30 + (i mod 7)
//! degrees, and the report gives the largest error of the measured angles.

use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::time::Instant;

use drumcal::vision::synthetic::{BedSurface, DrumScene, Effects, bed_photo};
use drumcal::vision::{ReposeOptions, measure_repose_batch};
use image::codecs::jpeg::JpegEncoder;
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
            let surface = BedSurface {
                angle_deg: true_angle(i),
                fill_fraction: 0.2,
                airborne: 4,
                ..Default::default()
            };
            let effects = Effects {
                noise_sigma: 6.0,
                blur_sigma: 0.8,
                lighting_gradient: 0.3,
                ..Default::default()
            };
            let (img, _) = bed_photo(scene, &surface, &effects, i);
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

fn main() {
    let has = |flag: &str| std::env::args().any(|a| a == flag);
    let (detect, jpeg, full_res) = (has("--detect"), has("--jpeg"), has("--full-res"));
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
