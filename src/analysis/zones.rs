//! Central-zone residence time (guide 5.2).
//!
//! # Zone rule
//! The **outer zone** is the lifter annulus, `R - outer_annulus < r < R` with
//! `r = sqrt(x^2 + y^2)`, plus the region of the dynamic bed at the bottom of
//! the drum. The **central zone** is everything else inside the drum
//! (`r <= R - outer_annulus` and not in the bed). Points with `r >= R` are
//! outside the drum and in neither zone.
//!
//! The bed region is derived from the samples themselves:
//! 1. The x-y cross-section `[-R, R]^2` is divided into square cells of edge
//!    `rule.cell_edge` (default 2 x the nominal diameter), starting at (-R, -R);
//!    `ceil(2R / edge)` cells per axis (the last may stick out of the box).
//! 2. For each cell the time-averaged solid fraction is
//!    `sum(V_p,i over samples and particles whose centre lies in the cell) /
//!    (n_samples * edge^2 * L)`, over the samples with `t >= start_time`. Binning
//!    is by particle centre (a sphere straddling a cell boundary counts wholly
//!    in its centre's cell); z is ignored, so this is the fraction averaged over
//!    the drum length. Centres outside `[-R, R]^2` are ignored.
//! 3. Cells with solid fraction `>= rule.threshold` (default 0.25) are dense.
//!    The seed is the lowest (smallest y) dense cell in the column holding
//!    x = 0; if that column has no dense cell, the nearest column that has one
//!    (searching +1, -1, +2, -2, ... columns away). The bed region is the seed's
//!    4-connected component of dense cells. Dense cells not connected to it
//!    (e.g. particles thrown into the free board in clusters) are not bed.
//!    If no cell is dense the bed region is empty (check
//!    [`ZoneMap::bed_cell_count`]); the outer zone is then just the annulus.
//!
//! # Residence time
//! `tau_N,i = (samples with particle i in the central zone) / (samples
//! evaluated)`, over the samples with `t >= start_time` (default `times[0]`).
//! The report gives the mean over particles, the population standard deviation
//! and their ratio; when `tau_N == 0` every particle has `tau_N,i = 0`, and the
//! ratio is reported as 0 (no spread) instead of NaN.

use std::collections::VecDeque;
use std::path::Path;

use plotters::coord::ReverseCoordTranslate;
use plotters::prelude::*;
use serde::{Deserialize, Serialize};

use super::error::{AnalysisError, Result};
use super::plots::{FONT, circle_points, cross_section_chart, render_png};
use super::samples::{DrumInfo, Samples};

/// Size of [`ZoneMap::write_png`] images, pixels.
pub const ZONES_SIZE: (u32, u32) = (800, 800);

/// Parameters of the bed-region rule (see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ZoneRule {
    /// Minimum time-averaged solid fraction of a bed cell (default 0.25).
    pub threshold: f64,
    /// Cell edge in m; `None` = 2 x the nominal particle diameter.
    pub cell_edge: Option<f64>,
}

impl Default for ZoneRule {
    fn default() -> Self {
        ZoneRule {
            threshold: 0.25,
            cell_edge: None,
        }
    }
}

/// Which zone a point of the cross-section is in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Zone {
    /// The central zone.
    Central,
    /// The lifter annulus at the wall (outer zone).
    Annulus,
    /// The dynamic bed at the bottom (outer zone).
    Bed,
    /// Outside the drum, `r >= R`.
    Outside,
}

/// The zone classification of the drum cross-section derived from samples.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ZoneMap {
    radius: f64,
    inner_radius: f64,
    edge: f64,
    n: usize,
    threshold: f64,
    solid_fraction: Vec<f64>,
    bed: Vec<bool>,
    n_samples: usize,
}

fn check_start(samples: &Samples, start_time: Option<f64>) -> Result<std::ops::Range<usize>> {
    let t0 = start_time.unwrap_or(samples.times[0]);
    if !t0.is_finite() {
        return Err(AnalysisError::InvalidParameter {
            name: "start_time",
            reason: format!("{t0} is not finite"),
        });
    }
    let w = samples.window(t0, f64::INFINITY);
    if w.is_empty() {
        return Err(AnalysisError::EmptyWindow(format!(
            "start_time {t0} s is after the last sample at {} s",
            samples.times[samples.n_samples() - 1]
        )));
    }
    Ok(w)
}

impl ZoneMap {
    /// Derives the zone map from the samples with `t >= start_time` (default
    /// `times[0]`) by the rule in the module documentation.
    pub fn from_samples(
        samples: &Samples,
        drum: &DrumInfo,
        rule: &ZoneRule,
        start_time: Option<f64>,
    ) -> Result<Self> {
        samples.validate()?;
        let mut map = Self::empty(drum, rule)?;
        let window = check_start(samples, start_time)?;
        let mut acc = vec![0.0; map.n * map.n];
        for s in window.clone() {
            for (p, r) in samples.sample(s).iter().zip(&samples.radii) {
                if let Some((ix, iy)) = map.cell_of(f64::from(p[0]), f64::from(p[1])) {
                    acc[iy * map.n + ix] += std::f64::consts::FRAC_PI_6 * 8.0 * r * r * r;
                }
            }
        }
        let norm = window.len() as f64 * map.edge * map.edge * drum.length;
        for a in &mut acc {
            *a /= norm;
        }
        map.n_samples = window.len();
        map.solid_fraction = acc;
        map.classify();
        Ok(map)
    }

    /// Builds the zone map from a given time-averaged solid-fraction field
    /// (`n x n` cells, row-major with x fastest, `n = ceil(2R / edge)`).
    pub fn from_solid_fraction(
        drum: &DrumInfo,
        rule: &ZoneRule,
        solid_fraction: Vec<f64>,
    ) -> Result<Self> {
        let mut map = Self::empty(drum, rule)?;
        if solid_fraction.len() != map.n * map.n {
            return Err(AnalysisError::InvalidParameter {
                name: "solid_fraction",
                reason: format!(
                    "{} values for {} x {} cells",
                    solid_fraction.len(),
                    map.n,
                    map.n
                ),
            });
        }
        map.solid_fraction = solid_fraction;
        map.classify();
        Ok(map)
    }

    fn empty(drum: &DrumInfo, rule: &ZoneRule) -> Result<Self> {
        drum.validate()?;
        let edge = rule.cell_edge.unwrap_or(2.0 * drum.nominal_diameter);
        if !(edge.is_finite() && edge > 0.0 && edge <= 2.0 * drum.radius) {
            return Err(AnalysisError::InvalidParameter {
                name: "cell_edge",
                reason: format!("{edge} m must be finite, positive and at most the drum diameter"),
            });
        }
        if !rule.threshold.is_finite() {
            return Err(AnalysisError::InvalidParameter {
                name: "threshold",
                reason: format!("{} is not finite", rule.threshold),
            });
        }
        let n = ((2.0 * drum.radius / edge) * (1.0 - 1e-12)).ceil().max(1.0) as usize;
        if n > 20_000 {
            return Err(AnalysisError::InvalidParameter {
                name: "cell_edge",
                reason: format!("{edge} m gives {n} x {n} cells"),
            });
        }
        Ok(ZoneMap {
            radius: drum.radius,
            inner_radius: drum.radius - drum.outer_annulus,
            edge,
            n,
            threshold: rule.threshold,
            solid_fraction: vec![0.0; n * n],
            bed: vec![false; n * n],
            n_samples: 0,
        })
    }

    fn classify(&mut self) {
        let n = self.n;
        let dense = |i: usize| self.solid_fraction[i] >= self.threshold;
        let centre_col = ((self.radius / self.edge).floor() as usize).min(n - 1);
        let mut seed = None;
        'search: for k in 0..2 * n {
            let offset = k.div_ceil(2);
            let col = if k % 2 == 1 {
                centre_col + offset
            } else {
                match centre_col.checked_sub(offset) {
                    Some(c) => c,
                    None => continue,
                }
            };
            if col >= n {
                continue;
            }
            for iy in 0..n {
                if dense(iy * n + col) {
                    seed = Some(iy * n + col);
                    break 'search;
                }
            }
        }
        let mut bed = vec![false; n * n];
        if let Some(seed) = seed {
            let mut queue = VecDeque::from([seed]);
            bed[seed] = true;
            while let Some(c) = queue.pop_front() {
                let (ix, iy) = (c % n, c / n);
                let neighbours = [
                    (ix > 0).then(|| c - 1),
                    (ix + 1 < n).then(|| c + 1),
                    (iy > 0).then(|| c - n),
                    (iy + 1 < n).then(|| c + n),
                ];
                for nb in neighbours.into_iter().flatten() {
                    if !bed[nb] && dense(nb) {
                        bed[nb] = true;
                        queue.push_back(nb);
                    }
                }
            }
        }
        self.bed = bed;
    }

    /// Number of cells per axis.
    pub fn cells_per_axis(&self) -> usize {
        self.n
    }

    /// Cell edge, m.
    pub fn cell_edge(&self) -> f64 {
        self.edge
    }

    /// Number of samples averaged (0 when built from a given field).
    pub fn n_samples(&self) -> usize {
        self.n_samples
    }

    /// Cell `(ix, iy)` holding point `(x, y)` (m), or `None` outside `[-R, R]^2`.
    pub fn cell_of(&self, x: f64, y: f64) -> Option<(usize, usize)> {
        let k = |v: f64| {
            let u = ((v + self.radius) / self.edge).floor();
            (u >= 0.0 && u < self.n as f64).then_some(u as usize)
        };
        Some((k(x)?, k(y)?))
    }

    /// Time-averaged solid fraction of cell `(ix, iy)`.
    ///
    /// # Panics
    /// If the cell is out of range.
    pub fn solid_fraction(&self, ix: usize, iy: usize) -> f64 {
        assert!(ix < self.n && iy < self.n, "cell index out of range");
        self.solid_fraction[iy * self.n + ix]
    }

    /// Whether cell `(ix, iy)` belongs to the bed region (false if out of range).
    pub fn is_bed_cell(&self, ix: usize, iy: usize) -> bool {
        ix < self.n && iy < self.n && self.bed[iy * self.n + ix]
    }

    /// Number of bed cells (0 if no cell reached the threshold).
    pub fn bed_cell_count(&self) -> usize {
        self.bed.iter().filter(|b| **b).count()
    }

    /// Zone of point `(x, y)`, m.
    pub fn zone(&self, x: f64, y: f64) -> Zone {
        let r = x.hypot(y);
        if r.is_nan() || r >= self.radius {
            Zone::Outside
        } else if r > self.inner_radius {
            Zone::Annulus
        } else if self
            .cell_of(x, y)
            .is_some_and(|(ix, iy)| self.is_bed_cell(ix, iy))
        {
            Zone::Bed
        } else {
            Zone::Central
        }
    }

    /// Whether point `(x, y)` (m) is in the central zone.
    pub fn is_central(&self, x: f64, y: f64) -> bool {
        self.zone(x, y) == Zone::Central
    }

    /// Draws the zones as a front view ([`ZONES_SIZE`]): annulus grey, bed cells
    /// brown, central zone light blue, with the drum and annulus circles.
    pub fn write_png(&self, path: &Path) -> Result<()> {
        let colour = |z: Zone| match z {
            Zone::Central => RGBColor(198, 225, 245),
            Zone::Annulus => RGBColor(170, 170, 170),
            Zone::Bed => RGBColor(196, 150, 95),
            Zone::Outside => WHITE,
        };
        render_png(path, ZONES_SIZE, |root| {
            let area = root.titled("Zones (front view)", (FONT, 22))?;
            let half = self.radius * 1000.0 * 1.05;
            let mut chart = cross_section_chart(&area, half)?;
            let (xr, yr) = chart.plotting_area().get_pixel_range();
            for py in yr {
                for px in xr.clone() {
                    if let Some((h, y)) = chart.as_coord_spec().reverse_translate((px, py)) {
                        // Horizontal = -x (front view); chart units are mm.
                        let z = self.zone(-h / 1000.0, y / 1000.0);
                        if z != Zone::Outside {
                            root.draw_pixel((px, py), &colour(z))?;
                        }
                    }
                }
            }
            let r_mm = self.radius * 1000.0;
            chart.draw_series(LineSeries::new(circle_points(r_mm), BLACK.stroke_width(2)))?;
            chart.draw_series(LineSeries::new(
                circle_points(self.inner_radius * 1000.0),
                BLACK.mix(0.5).stroke_width(1),
            ))?;
            for (label, z) in [
                ("central zone", Zone::Central),
                ("annulus", Zone::Annulus),
                ("bed", Zone::Bed),
            ] {
                let c = colour(z);
                chart
                    .draw_series(std::iter::empty::<Circle<(f64, f64), u32>>())?
                    .label(label)
                    .legend(move |(x, y)| {
                        Rectangle::new([(x, y - 6), (x + 16, y + 6)], c.filled())
                    });
            }
            crate::plot::legend(&mut chart, SeriesLabelPosition::UpperRight)?;
            Ok(())
        })
    }
}

/// Result of the central-zone residence analysis.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ResidenceReport {
    /// Mean of `tau_N,i` over particles.
    pub tau_n: f64,
    /// Population standard deviation of `tau_N,i`.
    pub sigma: f64,
    /// `sigma / tau_n`; 0 when `tau_n == 0`.
    pub sigma_over_tau_n: f64,
    /// `tau_N,i` for every particle.
    pub per_particle: Vec<f64>,
    /// Number of samples evaluated.
    pub n_samples: usize,
    /// Time of the first evaluated sample, s.
    pub start_time: f64,
}

/// Computes `tau_N,i` for every particle over the samples with
/// `t >= start_time` (default `times[0]`) against `zones`.
pub fn residence_report(
    samples: &Samples,
    zones: &ZoneMap,
    start_time: Option<f64>,
) -> Result<ResidenceReport> {
    samples.validate()?;
    let window = check_start(samples, start_time)?;
    let n = samples.n_particles();
    let mut counts = vec![0u32; n];
    for s in window.clone() {
        for (c, p) in counts.iter_mut().zip(samples.sample(s)) {
            *c += u32::from(zones.is_central(f64::from(p[0]), f64::from(p[1])));
        }
    }
    let m = window.len() as f64;
    let per_particle: Vec<f64> = counts.iter().map(|&c| f64::from(c) / m).collect();
    let tau_n = per_particle.iter().sum::<f64>() / n as f64;
    let var = per_particle
        .iter()
        .map(|t| (t - tau_n) * (t - tau_n))
        .sum::<f64>()
        / n as f64;
    let sigma = var.sqrt();
    Ok(ResidenceReport {
        tau_n,
        sigma,
        sigma_over_tau_n: if tau_n > 0.0 { sigma / tau_n } else { 0.0 },
        per_particle,
        n_samples: window.len(),
        start_time: samples.times[window.start],
    })
}

/// Derives the zone map and the residence report from the same samples
/// (`t >= start_time`).
pub fn analyze_residence(
    samples: &Samples,
    drum: &DrumInfo,
    rule: &ZoneRule,
    start_time: Option<f64>,
) -> Result<(ZoneMap, ResidenceReport)> {
    let zones = ZoneMap::from_samples(samples, drum, rule, start_time)?;
    let report = residence_report(samples, &zones, start_time)?;
    Ok((zones, report))
}

#[cfg(test)]
mod tests {
    use super::super::plots::tests::{assert_png, temp_dir};
    use super::*;

    use super::super::porosity::tests::drum;

    /// Lattice (spacing 10 mm) filling the segment y < -0.15 m of the drum.
    fn bed_particles(d: &DrumInfo) -> Vec<[f32; 3]> {
        let mut v = Vec::new();
        let s = 0.01;
        let k = (2.0 * d.radius / s) as usize;
        for i in 0..k {
            for j in 0..k {
                let (x, y) = (
                    -d.radius + (i as f64 + 0.5) * s,
                    -d.radius + (j as f64 + 0.5) * s,
                );
                if y < -0.15 && x.hypot(y) < d.radius - 0.005 {
                    for l in 0..(d.length / s) as usize {
                        v.push([x as f32, y as f32, ((l as f64 + 0.5) * s) as f32]);
                    }
                }
            }
        }
        v
    }

    /// 10 static samples: the bed, a dense cluster at (0, 0.1) not touching it,
    /// then the extra particles given per sample.
    fn synthetic(extra: &[Vec<[f32; 3]>]) -> Samples {
        let d = drum();
        let bed = bed_particles(&d);
        let mut cluster = Vec::new();
        for i in 0..2 {
            for j in 0..2 {
                for l in 0..20 {
                    cluster.push([
                        (-0.005 + 0.01 * i as f64) as f32,
                        (0.095 + 0.01 * j as f64) as f32,
                        (0.005 + 0.01 * l as f64) as f32,
                    ]);
                }
            }
        }
        let n_s = extra.len();
        let n = bed.len() + cluster.len() + extra[0].len();
        let mut positions = Vec::with_capacity(n * n_s);
        for e in extra {
            positions.extend_from_slice(&bed);
            positions.extend_from_slice(&cluster);
            positions.extend_from_slice(e);
        }
        Samples::new(
            (0..n_s).map(|s| s as f64 * 0.1).collect(),
            vec![0.005; n],
            positions,
        )
        .unwrap()
    }

    fn cell(map: &ZoneMap, x: f64, y: f64) -> (usize, usize) {
        map.cell_of(x, y).unwrap()
    }

    #[test]
    fn zone_rule_on_a_flat_bed() {
        let extra = vec![vec![[0.0f32, 0.0, 0.1]]; 10];
        let s = synthetic(&extra);
        let map = ZoneMap::from_samples(&s, &drum(), &ZoneRule::default(), None).unwrap();
        assert_eq!(map.cells_per_axis(), 25);
        // Well inside the segment: bed, with the lattice solid fraction pi/6.
        for (x, y) in [(0.0, -0.2), (0.1, -0.18), (-0.1, -0.18), (0.0, -0.16)] {
            let (ix, iy) = cell(&map, x, y);
            assert!(map.is_bed_cell(ix, iy), "({x}, {y})");
        }
        let (ix, iy) = cell(&map, 0.0, -0.2);
        assert!((map.solid_fraction(ix, iy) - std::f64::consts::FRAC_PI_6).abs() < 1e-9);
        assert_eq!(map.zone(0.0, -0.18), Zone::Bed);
        // Near the centre and above the bed: not bed.
        for (x, y) in [(0.0, 0.0), (0.0, -0.1), (0.1, -0.05)] {
            let (ix, iy) = cell(&map, x, y);
            assert!(!map.is_bed_cell(ix, iy), "({x}, {y})");
            assert!(map.is_central(x, y));
        }
        // The dense cluster at (0, 0.1) is not connected to the bed.
        let (ix, iy) = cell(&map, 0.0, 0.1);
        assert!(map.solid_fraction(ix, iy) >= 0.25);
        assert!(!map.is_bed_cell(ix, iy));
        assert!(map.is_central(0.0, 0.1));
        // The bed is connected to the bottom: it includes the lowest dense cell
        // of the x = 0 column and reaches no row above the segment.
        let col = cell(&map, 0.0, 0.0).0;
        let lowest = (0..25)
            .find(|&iy| map.solid_fraction(col, iy) >= 0.25)
            .unwrap();
        assert!(lowest <= 1 && map.is_bed_cell(col, lowest));
        for ix in 0..25 {
            for iy in 5..25 {
                assert!(!map.is_bed_cell(ix, iy));
            }
        }
        // Annulus and outside.
        assert_eq!(map.zone(0.0, 0.23), Zone::Annulus);
        assert_eq!(map.zone(0.0, 0.26), Zone::Outside);
        assert!(!map.is_central(0.22, 0.0));
        assert!(map.bed_cell_count() > 20);
    }

    #[test]
    fn tau_is_one_at_the_centre_and_zero_in_the_bed() {
        let d = drum();
        // Extra particles: fixed at the centre, fixed in the bed, in the
        // annulus, and one switching from centre to bed halfway.
        let extra: Vec<Vec<[f32; 3]>> = (0..10)
            .map(|s| {
                let switcher = if s < 5 {
                    [0.0, 0.0, 0.1]
                } else {
                    [0.0, -0.2, 0.1]
                };
                vec![
                    [0.0, 0.0, (d.length / 2.0) as f32],
                    [0.05, -0.2, 0.1],
                    [0.0, 0.23, 0.1],
                    switcher,
                ]
            })
            .collect();
        let s = synthetic(&extra);
        let n = s.n_particles();
        let (map, rep) = analyze_residence(&s, &d, &ZoneRule::default(), None).unwrap();
        assert!(map.bed_cell_count() > 0);
        assert_eq!(rep.per_particle[n - 4], 1.0);
        assert_eq!(rep.per_particle[n - 3], 0.0);
        assert_eq!(rep.per_particle[n - 2], 0.0);
        assert_eq!(rep.per_particle[n - 1], 0.5);
        assert_eq!(rep.per_particle[0], 0.0); // a bed particle
        assert_eq!(rep.n_samples, 10);
        let mean = rep.per_particle.iter().sum::<f64>() / n as f64;
        assert!((rep.tau_n - mean).abs() < 1e-12);
        assert!((rep.sigma_over_tau_n - rep.sigma / rep.tau_n).abs() < 1e-12);
        // Starting at the 6th sample the switcher is always in the bed.
        let late = residence_report(&s, &map, Some(0.5)).unwrap();
        assert_eq!(late.n_samples, 5);
        assert_eq!(late.per_particle[n - 1], 0.0);
        assert!(residence_report(&s, &map, Some(5.0)).is_err());
    }

    #[test]
    fn all_outer_gives_zero_ratio_not_nan() {
        let d = drum();
        let s = Samples::new(vec![0.0, 1.0], vec![0.005], vec![[0.0, 0.24, 0.1]; 2]).unwrap();
        let (_, rep) = analyze_residence(&s, &d, &ZoneRule::default(), None).unwrap();
        assert_eq!(rep.tau_n, 0.0);
        assert_eq!(rep.sigma_over_tau_n, 0.0);
    }

    #[test]
    fn seed_falls_back_to_the_nearest_dense_column() {
        let d = drum();
        let mut field = vec![0.0; 25 * 25];
        // Dense blob in columns 14..16, rows 0..2; another in column 0, row 20.
        for ix in 14..16 {
            for iy in 0..2 {
                field[iy * 25 + ix] = 0.5;
            }
        }
        field[20 * 25] = 0.5;
        let map = ZoneMap::from_solid_fraction(&d, &ZoneRule::default(), field).unwrap();
        assert_eq!(map.bed_cell_count(), 4);
        assert!(map.is_bed_cell(14, 0) && !map.is_bed_cell(0, 20));
        let empty = ZoneMap::from_solid_fraction(&d, &ZoneRule::default(), vec![0.0; 625]).unwrap();
        assert_eq!(empty.bed_cell_count(), 0);
        assert!(ZoneMap::from_solid_fraction(&d, &ZoneRule::default(), vec![0.0; 3]).is_err());
    }

    #[test]
    fn zone_png_has_the_expected_size() {
        let extra = vec![vec![[0.0f32, 0.0, 0.1]]; 2];
        let s = synthetic(&extra);
        let map = ZoneMap::from_samples(&s, &drum(), &ZoneRule::default(), None).unwrap();
        let dir = temp_dir("zones");
        let p = dir.join("zones.png");
        map.write_png(&p).unwrap();
        assert_png(&p, ZONES_SIZE);
        std::fs::remove_dir_all(&dir).ok();
    }
}
