//! Binary morphology and flood fill on 0/255 masks stored row-major in a [`GrayImage`].
//!
//! Erosion and dilation with the L1 (diamond) structuring element of radius r are r passes of
//! the 4-neighbour (cross) element; each pass works on whole rows (AND/OR of the row, the rows
//! above and below and the row shifted by one pixel), which the compiler vectorizes. Pixels
//! outside the image are neutral (they neither erode nor dilate), as in `imageproc`.
//!
//! The results are exactly `imageproc::morphology::{open_mut, close_mut}` with `Norm::L1` and
//! the 8-connected regions of `imageproc::region_labelling::connected_components` (the tests
//! below check both on random masks). They stay hand-written for speed: the clean-up and bed
//! region of a 1920 x 1080 photo's 472 x 472 mask take 0.45 ms here against 9.2 ms with
//! imageproc, 2.2 against 62 ms at full resolution (944 x 944), medians of alternated runs of
//! `cargo run --release --example bench_vision -- --stages [--full-res]`.

use image::GrayImage;

/// One 4-neighbour pass from `src` into `dst` (both `w x h`, row-major): AND for erosion,
/// OR for dilation.
fn cross_pass<const ERODE: bool>(src: &[u8], dst: &mut [u8], w: usize) {
    let op = |a: u8, b: u8| if ERODE { a & b } else { a | b };
    let h = src.len() / w;
    for (y, out) in dst.chunks_exact_mut(w).enumerate() {
        let row = &src[y * w..(y + 1) * w];
        // Replicating the border row or column is neutral for both AND and OR.
        let up = &src[y.saturating_sub(1) * w..][..w];
        let down = &src[(y + 1).min(h - 1) * w..][..w];
        for (((o, &c), &u), &d) in out.iter_mut().zip(row).zip(up).zip(down) {
            *o = op(op(c, u), d);
        }
        if w > 1 {
            for ((o, &l), &r) in out[1..w - 1].iter_mut().zip(&row[..w - 2]).zip(&row[2..]) {
                *o = op(*o, op(l, r));
            }
            out[0] = op(out[0], row[1]);
            out[w - 1] = op(out[w - 1], row[w - 2]);
        }
    }
}

fn passes<const ERODE: bool>(mask: &mut GrayImage, radius: u8, scratch: &mut Vec<u8>) {
    let (w, h) = mask.dimensions();
    if w == 0 || h == 0 || radius == 0 {
        return;
    }
    let mut buf = std::mem::take(mask).into_raw();
    scratch.resize(buf.len(), 0);
    for _ in 0..radius {
        cross_pass::<ERODE>(&buf, scratch, w as usize);
        std::mem::swap(&mut buf, scratch);
    }
    *mask = GrayImage::from_raw(w, h, buf).expect("buffer matches the dimensions");
}

/// Morphological opening (erosion then dilation) with the L1 disc of `radius` px: removes
/// set regions narrower than about 2 radius + 1 px. `scratch` is a reusable buffer.
pub fn open(mask: &mut GrayImage, radius: u8, scratch: &mut Vec<u8>) {
    passes::<true>(mask, radius, scratch);
    passes::<false>(mask, radius, scratch);
}

/// Morphological closing (dilation then erosion) with the L1 disc of `radius` px: fills
/// gaps narrower than about 2 radius + 1 px. `scratch` is a reusable buffer.
pub fn close(mask: &mut GrayImage, radius: u8, scratch: &mut Vec<u8>) {
    passes::<false>(mask, radius, scratch);
    passes::<true>(mask, radius, scratch);
}

/// Scanline flood fill of the 8-connected region of pixels equal to `from` containing
/// (`x`, `y`), setting them to `to` (`to != from`). Returns the number of pixels filled (0 if
/// the seed is not `from`). `stack` is a reusable buffer.
pub fn flood_fill(
    mask: &mut GrayImage,
    (x, y): (usize, usize),
    from: u8,
    to: u8,
    stack: &mut Vec<(usize, usize)>,
) -> u64 {
    debug_assert_ne!(from, to);
    let (w, h) = (mask.width() as usize, mask.height() as usize);
    let buf: &mut [u8] = mask;
    let mut area = 0u64;
    stack.clear();
    stack.push((x, y));
    while let Some((x, y)) = stack.pop() {
        let row = &mut buf[y * w..(y + 1) * w];
        if row[x] != from {
            continue;
        }
        let mut l = x;
        while l > 0 && row[l - 1] == from {
            l -= 1;
        }
        let mut r = x;
        while r + 1 < w && row[r + 1] == from {
            r += 1;
        }
        row[l..=r].fill(to);
        area += (r - l + 1) as u64;
        // 8-connectivity: the rows above and below are searched one pixel beyond the run.
        let (lo, hi) = (l.saturating_sub(1), (r + 1).min(w - 1));
        for ny in [y.wrapping_sub(1), y + 1] {
            if ny >= h {
                continue;
            }
            let next = &buf[ny * w..(ny + 1) * w];
            let mut i = lo;
            while i <= hi {
                if next[i] == from {
                    stack.push((i, ny));
                    while i <= hi && next[i] == from {
                        i += 1;
                    }
                } else {
                    i += 1;
                }
            }
        }
    }
    area
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::Luma;

    fn count(m: &GrayImage) -> usize {
        m.pixels().filter(|p| p[0] == 255).count()
    }

    #[test]
    fn opening_removes_specks_and_closing_fills_gaps_like_the_l1_disc() {
        // A 20x20 square, a 3x3 speck and a 1-px wide slit through the square.
        let mut m = GrayImage::from_fn(40, 40, |x, y| {
            let square = (5..25).contains(&x) && (5..25).contains(&y) && x != 15;
            let speck = (30..33).contains(&x) && (30..33).contains(&y);
            Luma([if square || speck { 255 } else { 0 }])
        });
        let mut scratch = Vec::new();
        let mut closed = m.clone();
        close(&mut closed, 1, &mut scratch);
        assert_eq!(closed.get_pixel(15, 10)[0], 255, "slit filled");
        // Everything but the slit's two end pixels, which a diamond in the background still
        // reaches from outside the square; the speck is unchanged.
        assert_eq!(closed.get_pixel(15, 5)[0], 0);
        assert_eq!(count(&closed), 400 - 2 + 9);
        open(&mut m, 2, &mut scratch);
        assert_eq!(m.get_pixel(31, 31)[0], 0, "speck removed");
        // The square halves (10 and 9 px wide) survive a radius-2 opening, minus the corners
        // the diamond cannot reach (3 pixels per corner).
        assert_eq!(m.get_pixel(10, 10)[0], 255);
        assert_eq!(count(&m), 380 - 8 * 3);
    }

    #[test]
    fn flood_fill_follows_diagonals_and_stops_at_gaps() {
        let mut m = GrayImage::new(10, 10);
        for i in 0..6 {
            m.put_pixel(i, i, Luma([255])); // a diagonal line: 8-connected
        }
        m.put_pixel(8, 1, Luma([255])); // separate
        let mut stack = Vec::new();
        assert_eq!(flood_fill(&mut m, (0, 0), 255, 1, &mut stack), 6);
        assert_eq!(m.get_pixel(5, 5)[0], 1);
        assert_eq!(m.get_pixel(8, 1)[0], 255);
        assert_eq!(flood_fill(&mut m, (0, 0), 255, 1, &mut stack), 0);
    }

    use crate::vision::synthetic::{Draws, SplitMix64};
    use imageproc::distance_transform::Norm;
    use imageproc::region_labelling::{Connectivity, connected_components};
    use rand_xoshiro::rand_core::SeedableRng;

    /// Random 0/255 masks of blobs and single-pixel noise, from 1 x 1 to 60 x 45 pixels.
    fn random_masks() -> Vec<GrayImage> {
        let mut rng = SplitMix64::seed_from_u64(27);
        let mut masks = Vec::new();
        for (w, h) in [(1, 1), (1, 9), (9, 1), (2, 3), (17, 11), (60, 45), (45, 60)] {
            for density in [0.1, 0.5, 0.9] {
                let blobs: Vec<(f64, f64, f64)> = (0..4)
                    .map(|_| {
                        (
                            rng.range(0.0, f64::from(w)),
                            rng.range(0.0, f64::from(h)),
                            rng.range(1.0, 12.0),
                        )
                    })
                    .collect();
                masks.push(GrayImage::from_fn(w, h, |x, y| {
                    let (x, y) = (f64::from(x), f64::from(y));
                    let blob = blobs.iter().any(|&(bx, by, r)| (x - bx).hypot(y - by) < r);
                    let on = if rng.uniform() < 0.15 {
                        rng.uniform() < density
                    } else {
                        blob
                    };
                    Luma([if on { 255 } else { 0 }])
                }));
            }
        }
        masks
    }

    #[test]
    fn opening_and_closing_equal_imageproc_with_the_l1_norm() {
        let mut scratch = Vec::new();
        for (k, m) in random_masks().iter().enumerate() {
            // imageproc caps its distances at width + height: from that radius on, a mask with
            // no set pixel dilates to all set (here it stays clear), so only smaller radii.
            for r in (1..=4).filter(|&r| u32::from(r) < m.width() + m.height()) {
                let (mut a, mut b) = (m.clone(), m.clone());
                open(&mut a, r, &mut scratch);
                imageproc::morphology::open_mut(&mut b, Norm::L1, r);
                assert_eq!(a, b, "opening, mask {k}, radius {r}");
                let (mut a, mut b) = (m.clone(), m.clone());
                close(&mut a, r, &mut scratch);
                imageproc::morphology::close_mut(&mut b, Norm::L1, r);
                assert_eq!(a, b, "closing, mask {k}, radius {r}");
            }
        }
    }

    #[test]
    fn flood_fill_fills_exactly_imageprocs_eight_connected_component() {
        let mut stack = Vec::new();
        // imageproc 0.27's labelling panics on a 1 x 1 image with its pixel set (its union-find
        // holds one label fewer than it hands out): only larger masks.
        for (k, m) in random_masks()
            .iter()
            .enumerate()
            .filter(|(_, m)| m.len() > 1)
        {
            let labels = connected_components(m, Connectivity::Eight, Luma([0u8]));
            let (w, h) = m.dimensions();
            for (x, y) in [(0, 0), (w / 2, h / 2), (w - 1, h - 1), (w / 3, 2 * h / 3)] {
                let mut filled = m.clone();
                let area = flood_fill(&mut filled, (x as usize, y as usize), 255, 1, &mut stack);
                let label = labels.get_pixel(x, y)[0];
                let expected: Vec<bool> = labels
                    .pixels()
                    .map(|l| label != 0 && l[0] == label)
                    .collect();
                let got: Vec<bool> = filled.pixels().map(|p| p[0] == 1).collect();
                assert_eq!(got, expected, "mask {k}, seed ({x}, {y})");
                assert_eq!(area, expected.iter().filter(|&&e| e).count() as u64);
            }
        }
    }
}
