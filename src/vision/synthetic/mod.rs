//! Synthetic drum photos with known truth, for tests, benchmarks and demo data.
//!
//! A scene is the front view of a drum: the outside (the front plate), the rim (a ring just
//! outside the drum circle), the empty drum interior, and a bed of discs (the projections of
//! spheres) below a straight or S-shaped free surface (or, for averaged photos, a uniform bed
//! plateau with a grey ramp across the surface); lifter frames add L-lifters whose pockets
//! hold discs up to a known discharge angle. Effects: Gaussian noise, blur, a multiplicative
//! lighting gradient, bright reflections on the rim, airborne particles. Everything is seeded and
//! deterministic ([`SplitMix64`]).

mod bed;
mod lifters;
mod rng;

pub use bed::{
    BedSurface, InterfaceRamp, SurfaceTruth, averaged_bed_photo, bed_photo, fill_offset,
};
pub use lifters::{LifterScene, lifter_frame, pocket_fill_fraction};
use rng::SeedableRng;
pub use rng::{Draws, SplitMix64};

use image::{ImageBuffer, Luma, RgbImage};
use imageproc::filter::gaussian_blur_f32;

use super::{DrumCircle, RotationSense};

/// Geometry and colours of a synthetic scene.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DrumScene {
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// The drum's inner circle, pixels.
    pub circle: DrumCircle,
    /// Width of the rim ring drawn outside the drum circle, pixels.
    pub rim_width_px: f64,
    /// True: light particles on a dark drum interior; false: dark particles on a light one.
    pub bed_light: bool,
    /// Particle (disc) diameter, pixels.
    pub particle_diameter_px: f64,
    /// Rotation sense: which side the bed rises on.
    pub sense: RotationSense,
}

impl DrumScene {
    /// A centred drum filling 90 % of the smaller image side, particles 1/50 of the drum
    /// diameter (10 mm beech spheres in a 500 mm drum), light bed, clockwise.
    pub fn centred(width: u32, height: u32) -> Self {
        let radius = 0.45 * f64::from(width.min(height));
        DrumScene {
            width,
            height,
            circle: DrumCircle {
                cx: f64::from(width - 1) / 2.0,
                cy: f64::from(height - 1) / 2.0,
                radius,
            },
            rim_width_px: (0.02 * radius).max(3.0),
            bed_light: true,
            particle_diameter_px: 2.0 * radius / 50.0,
            sense: RotationSense::Clockwise,
        }
    }

    fn levels(&self) -> Levels {
        if self.bed_light {
            Levels {
                outside: 95.0,
                rim: 150.0,
                interior: 35.0,
                particle: 215.0,
                plate: 140.0,
            }
        } else {
            Levels {
                outside: 160.0,
                rim: 110.0,
                interior: 205.0,
                particle: 60.0,
                plate: 130.0,
            }
        }
    }
}

#[derive(Debug, Clone, Copy)]
struct Levels {
    outside: f32,
    rim: f32,
    interior: f32,
    particle: f32,
    plate: f32,
}

/// Image degradations applied after drawing.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Effects {
    /// Standard deviation of additive Gaussian noise, grey levels.
    pub noise_sigma: f64,
    /// Gaussian blur sigma, pixels (0 = none).
    pub blur_sigma: f64,
    /// Relative change of brightness across the drum diameter (0.6: from 0.7x to 1.3x).
    pub lighting_gradient: f64,
    /// Direction of increasing brightness, degrees from +x towards +y (image axes).
    pub lighting_direction_deg: f64,
    /// Number of bright reflection arcs on the rim.
    pub rim_reflections: usize,
}

/// A grey canvas in f32 levels 0..255.
struct Canvas {
    w: u32,
    h: u32,
    v: Vec<f32>,
}

impl Canvas {
    /// Outside, rim ring and empty interior of the scene.
    fn drum(scene: &DrumScene) -> Self {
        let l = scene.levels();
        let c = scene.circle;
        let r_out = c.radius + scene.rim_width_px;
        let mut v = Vec::with_capacity((scene.width * scene.height) as usize);
        for y in 0..scene.height {
            for x in 0..scene.width {
                let d = (f64::from(x) - c.cx).hypot(f64::from(y) - c.cy);
                v.push(if d < c.radius {
                    l.interior
                } else if d < r_out {
                    l.rim
                } else {
                    l.outside
                });
            }
        }
        Canvas {
            w: scene.width,
            h: scene.height,
            v,
        }
    }

    /// A shaded, anti-aliased disc: brighter centre for light particles, `tone` scales it.
    fn disc(&mut self, cx: f64, cy: f64, r: f64, level: f32, tone: f32) {
        let x0 = (cx - r - 1.0).floor().max(0.0) as u32;
        let y0 = (cy - r - 1.0).floor().max(0.0) as u32;
        let x1 = ((cx + r + 1.0).ceil() as u32).min(self.w - 1);
        let y1 = ((cy + r + 1.0).ceil() as u32).min(self.h - 1);
        for y in y0..=y1 {
            for x in x0..=x1 {
                let d = (f64::from(x) - cx).hypot(f64::from(y) - cy);
                let cover = (r + 0.5 - d).clamp(0.0, 1.0) as f32;
                if cover > 0.0 {
                    let rho2 = (d / r).min(1.0).powi(2) as f32;
                    let value = level * tone * (0.8 + 0.2 * (1.0 - rho2));
                    let p = &mut self.v[(y * self.w + x) as usize];
                    *p = *p * (1.0 - cover) + value * cover;
                }
            }
        }
    }

    /// A thick line segment (a plate seen end-on), anti-aliased.
    fn segment(&mut self, a: (f64, f64), b: (f64, f64), thickness: f64, level: f32) {
        let half = thickness / 2.0;
        let x0 = (a.0.min(b.0) - half - 1.0).floor().max(0.0) as u32;
        let y0 = (a.1.min(b.1) - half - 1.0).floor().max(0.0) as u32;
        let x1 = ((a.0.max(b.0) + half + 1.0).ceil() as u32).min(self.w - 1);
        let y1 = ((a.1.max(b.1) + half + 1.0).ceil() as u32).min(self.h - 1);
        let (dx, dy) = (b.0 - a.0, b.1 - a.1);
        let len2 = (dx * dx + dy * dy).max(1e-12);
        for y in y0..=y1 {
            for x in x0..=x1 {
                let (px, py) = (f64::from(x) - a.0, f64::from(y) - a.1);
                let s = ((px * dx + py * dy) / len2).clamp(0.0, 1.0);
                let d = (px - s * dx).hypot(py - s * dy);
                let cover = (half + 0.5 - d).clamp(0.0, 1.0) as f32;
                if cover > 0.0 {
                    let p = &mut self.v[(y * self.w + x) as usize];
                    *p = *p * (1.0 - cover) + level * cover;
                }
            }
        }
    }

    /// Reflections, lighting, blur, noise; then the grey levels as a beech-tinted RGB photo.
    fn finish(mut self, scene: &DrumScene, fx: &Effects, rng: &mut SplitMix64) -> RgbImage {
        let c = scene.circle;
        for _ in 0..fx.rim_reflections {
            let start = rng.range(0.0, std::f64::consts::TAU);
            let span = rng.range(15f64.to_radians(), 40f64.to_radians());
            let (r_lo, r_hi) = (
                c.radius - 0.5 * scene.rim_width_px,
                c.radius + scene.rim_width_px,
            );
            for y in 0..self.h {
                for x in 0..self.w {
                    let (dx, dy) = (f64::from(x) - c.cx, f64::from(y) - c.cy);
                    let d = dx.hypot(dy);
                    if d < r_lo || d >= r_hi {
                        continue;
                    }
                    let rel = (dy.atan2(dx) - start).rem_euclid(std::f64::consts::TAU);
                    if rel < span {
                        let fade = (std::f64::consts::PI * rel / span).sin() as f32;
                        let p = &mut self.v[(y * self.w + x) as usize];
                        *p = *p * (1.0 - fade) + 250.0 * fade;
                    }
                }
            }
        }
        if fx.lighting_gradient != 0.0 {
            let (ux, uy) = {
                let a = fx.lighting_direction_deg.to_radians();
                (a.cos(), a.sin())
            };
            for y in 0..self.h {
                for x in 0..self.w {
                    let s = ((f64::from(x) - c.cx) * ux + (f64::from(y) - c.cy) * uy)
                        / (2.0 * c.radius);
                    self.v[(y * self.w + x) as usize] *=
                        (1.0 + fx.lighting_gradient * s).max(0.05) as f32;
                }
            }
        }
        let mut img: ImageBuffer<Luma<f32>, Vec<f32>> =
            ImageBuffer::from_raw(self.w, self.h, self.v).expect("canvas size");
        if fx.blur_sigma > 0.0 {
            img = gaussian_blur_f32(&img, fx.blur_sigma as f32);
        }
        RgbImage::from_fn(self.w, self.h, |x, y| {
            let noise = if fx.noise_sigma > 0.0 {
                fx.noise_sigma * rng.normal()
            } else {
                0.0
            };
            let v = (f64::from(img.get_pixel(x, y)[0]) + noise).clamp(0.0, 255.0);
            image::Rgb([
                v.round() as u8,
                (0.93 * v).round() as u8,
                (0.8 * v).round() as u8,
            ])
        })
    }
}

/// Disc centres of a dense, disordered packing covering the disc of radius `r` around
/// (cx, cy): hexagonal lattice patches (spacing `spacing`, about 6 spacings across) with random
/// orientations and offsets, Voronoi-assigned to random patch seeds, points closer than 0.85
/// spacing to an accepted one dropped, and the voids between patches filled by random
/// sequential addition (minimum distance 0.7 spacing: overlaps read as
/// spheres seen behind each other). A polycrystal has no long-range order, so a free surface
/// cut through it has no staircase aligned with one global lattice row.
fn hex_lattice(cx: f64, cy: f64, r: f64, spacing: f64, rng: &mut SplitMix64) -> Vec<(f64, f64)> {
    use std::f64::consts::PI;
    let patch = 6.0 * spacing;
    let n_seed = ((2.0 * r / patch).ceil() as i64).max(1);
    // Patch seeds: one per coarse cell, jittered; each with its own lattice.
    let mut seeds = Vec::new();
    for i in -n_seed..=n_seed {
        for j in -n_seed..=n_seed {
            let sx = cx + (i as f64 + rng.range(-0.4, 0.4)) * patch;
            let sy = cy + (j as f64 + rng.range(-0.4, 0.4)) * patch;
            seeds.push((
                sx,
                sy,
                rng.range(0.0, PI / 3.0),
                rng.range(0.0, spacing),
                rng.range(0.0, spacing),
            ));
        }
    }
    let cell = patch;
    let grid_n = (2 * n_seed + 1) as usize;
    let seed_at = |i: i64, j: i64| -> Option<usize> {
        let (a, b) = (i + n_seed, j + n_seed);
        (a >= 0 && b >= 0 && (a as usize) < grid_n && (b as usize) < grid_n)
            .then(|| a as usize * grid_n + b as usize)
    };
    let nearest_seed = |x: f64, y: f64| -> usize {
        let (gi, gj) = (
            ((x - cx) / cell).round() as i64,
            ((y - cy) / cell).round() as i64,
        );
        let mut best = (f64::INFINITY, 0);
        for di in -2..=2 {
            for dj in -2..=2 {
                if let Some(k) = seed_at(gi + di, gj + dj) {
                    let d = (seeds[k].0 - x).hypot(seeds[k].1 - y);
                    if d < best.0 {
                        best = (d, k);
                    }
                }
            }
        }
        best.1
    };
    // Accepted points in a hash grid of cell `spacing` for the overlap check.
    let g = spacing;
    let gw = (2.0 * r / g).ceil() as i64 + 3;
    let mut grid: Vec<Vec<(f64, f64)>> = vec![Vec::new(); (gw * gw) as usize];
    let key = |x: f64, y: f64| {
        (
            ((x - cx + r) / g).floor() as i64 + 1,
            ((y - cy + r) / g).floor() as i64 + 1,
        )
    };
    let jitter = 0.03 * spacing;
    let mut out = Vec::new();
    for (k, &(sx, sy, phi, ox, oy)) in seeds.iter().enumerate() {
        let a1 = (spacing * phi.cos(), spacing * phi.sin());
        let a2 = (
            spacing * (phi + PI / 3.0).cos(),
            spacing * (phi + PI / 3.0).sin(),
        );
        let m = (patch / spacing * 1.2).ceil() as i64 + 1;
        for i in -m..=m {
            for j in -m..=m {
                let (fi, fj) = (i as f64, j as f64);
                let x = sx + ox + fi * a1.0 + fj * a2.0 + rng.range(-jitter, jitter);
                let y = sy + oy + fi * a1.1 + fj * a2.1 + rng.range(-jitter, jitter);
                if (x - cx).hypot(y - cy) > r || nearest_seed(x, y) != k {
                    continue;
                }
                insert_if_free(&mut grid, gw, key(x, y), (x, y), 0.85 * spacing, &mut out);
            }
        }
    }
    // Fill the voids left at patch boundaries by random sequential addition.
    let tries = 20 * out.len().max(1);
    for _ in 0..tries {
        let (x, y) = (rng.range(cx - r, cx + r), rng.range(cy - r, cy + r));
        if (x - cx).hypot(y - cy) > r {
            continue;
        }
        insert_if_free(&mut grid, gw, key(x, y), (x, y), 0.7 * spacing, &mut out);
    }
    out
}

/// Adds `p` (grid cell `(kx, ky)`) to the hash grid and to `out` unless an accepted point lies
/// closer than `min_dist` in the 3x3 neighbouring cells, or the cell is off the grid.
fn insert_if_free(
    grid: &mut [Vec<(f64, f64)>],
    gw: i64,
    (kx, ky): (i64, i64),
    p: (f64, f64),
    min_dist: f64,
    out: &mut Vec<(f64, f64)>,
) {
    let inside = |a: i64, b: i64| a >= 0 && b >= 0 && a < gw && b < gw;
    if !inside(kx, ky) {
        return;
    }
    let clash = (-1..=1).any(|dx| {
        (-1..=1).any(|dy| {
            let (a, b) = (kx + dx, ky + dy);
            inside(a, b)
                && grid[(a * gw + b) as usize]
                    .iter()
                    .any(|q| (q.0 - p.0).hypot(q.1 - p.1) < min_dist)
        })
    });
    if !clash {
        grid[(kx * gw + ky) as usize].push(p);
        out.push(p);
    }
}
