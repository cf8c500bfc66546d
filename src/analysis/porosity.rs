//! Bulk porosity at particle level (guide 5.3/5.4; Hoomans et al. 1996, Link et
//! al. 2005).
//!
//! # Rules
//! * **Grid.** The bounding box of the drum, x, y in [-R, R] and z in [0, L], is
//!   divided into cubic cells of edge 2 x the nominal particle diameter (20 mm
//!   for 10 mm spheres). The grid starts at (-R, -R, 0) and has
//!   `ceil(2R / edge)` x `ceil(2R / edge)` x `ceil(L / edge)` cells, so the last
//!   cell along an axis may stick out of the box when the box size is not a
//!   multiple of the edge. Every cell counts with its full volume `edge^3`,
//!   including the parts outside the box or outside the cylinder (cells cut by
//!   the drum wall therefore read too porous; this is the method as published).
//! * **Cell porosity.** `eps = 1 - (1 / V_cell) * sum_i phi_i * V_p,i`, where
//!   `V_p,i = pi/6 d_i^3` and `phi_i` is the fraction of particle i's bounding
//!   cube (edge d_i, centred on the particle) inside the cell: the product of the
//!   three 1-D overlap fractions. A cube no larger than a cell touches at most
//!   8 cells, so one sample costs O(N + cells). Parts of a cube outside the grid
//!   are dropped.
//! * **Particle porosity.** `eps_i` is the porosity of the cell holding the
//!   particle centre. A centre outside the grid (an escaped particle) is given
//!   the nearest boundary cell.
//! * **eps_s(t)** is the mean of `eps_i` over all particles at one sample time.
//! * **Time average.** The mean of `eps_s` over the samples of the 2nd
//!   revolution, `t_0 + T <= t < t_0 + 2T` with `t_0 = times[0]`. The run must
//!   cover that revolution completely (see [`Samples::covers_revolution`]).
//! * **Temporal distribution (guide 5.4).** [0, 1] is split into 10 intervals
//!   `[k/10, (k+1)/10)`, the last one closed; values below 0 or above 1 are
//!   counted in the first or last interval. For each particle, the fraction of
//!   the samples of the same 2nd-revolution window it spends with `eps_i` in each
//!   interval (sample-count weighted); then the mean over particles. Every
//!   particle has the same number of window samples, so this equals the pooled
//!   count over particles and samples divided by `N * n_window`; the 10 values
//!   sum to 1.

use std::io::Write;
use std::path::Path;

use serde::{Deserialize, Serialize};

use super::error::{AnalysisError, Result};
use super::samples::{DrumInfo, Samples, ordinal};

/// Number of porosity intervals of the temporal distribution.
pub const DISTRIBUTION_BINS: usize = 10;

/// The revolution (1-based) averaged over: the 2nd, `[T, 2T)` from `times[0]`.
pub const AVERAGED_REVOLUTION: u32 = 2;

/// A cubic cell grid over the drum's bounding box holding the solid volume per
/// cell of one sample. Reused across samples: [`porosity_field`] clears it.
#[derive(Debug, Clone)]
pub struct PorosityGrid {
    origin: [f64; 3],
    edge: f64,
    dims: [usize; 3],
    solid: Vec<f64>,
}

impl PorosityGrid {
    /// Grid with the standard cell edge, 2 x `drum.nominal_diameter`.
    pub fn new(drum: &DrumInfo) -> Result<Self> {
        Self::with_edge(drum, 2.0 * drum.nominal_diameter)
    }

    /// Grid with a custom cell edge in m (origin (-R, -R, 0)).
    pub fn with_edge(drum: &DrumInfo, edge: f64) -> Result<Self> {
        drum.validate()?;
        if !(edge.is_finite() && edge > 0.0) {
            return Err(AnalysisError::InvalidParameter {
                name: "edge",
                reason: format!("cell edge is {edge} m, it must be finite and positive"),
            });
        }
        // Tolerance so that an exact multiple of the edge adds no sliver cell.
        let count = |len: f64| ((len / edge) * (1.0 - 1e-12)).ceil().max(1.0);
        let (nx, nz) = (count(2.0 * drum.radius), count(drum.length));
        if nx * nx * nz > 5e8 {
            return Err(AnalysisError::InvalidParameter {
                name: "edge",
                reason: format!("cell edge {edge} m gives {} cells", nx * nx * nz),
            });
        }
        let dims = [nx as usize, nx as usize, nz as usize];
        Ok(PorosityGrid {
            origin: [-drum.radius, -drum.radius, 0.0],
            edge,
            dims,
            solid: vec![0.0; dims[0] * dims[1] * dims[2]],
        })
    }

    /// Number of cells along x, y and z.
    pub fn dims(&self) -> [usize; 3] {
        self.dims
    }

    /// Cell edge, m.
    pub fn edge(&self) -> f64 {
        self.edge
    }

    /// Lower corner of cell (0, 0, 0), m.
    pub fn origin(&self) -> [f64; 3] {
        self.origin
    }

    /// Volume of one cell, m^3.
    pub fn cell_volume(&self) -> f64 {
        self.edge * self.edge * self.edge
    }

    /// Total number of cells.
    pub fn n_cells(&self) -> usize {
        self.solid.len()
    }

    /// Linear index of cell `(ix, iy, iz)` (x fastest).
    pub fn index(&self, ix: usize, iy: usize, iz: usize) -> usize {
        (iz * self.dims[1] + iy) * self.dims[0] + ix
    }

    /// Linear index of the cell holding point `p` (m); points outside the grid
    /// are given the nearest boundary cell.
    pub fn cell_of(&self, p: [f64; 3]) -> usize {
        let k = |a: usize| {
            let u = ((p[a] - self.origin[a]) / self.edge).floor();
            // `as` saturates negatives and NaN to 0.
            (u as usize).min(self.dims[a] - 1)
        };
        self.index(k(0), k(1), k(2))
    }

    /// Solid volume in a cell, m^3.
    pub fn solid_volume(&self, cell: usize) -> f64 {
        self.solid[cell]
    }

    /// Porosity of a cell, `1 - solid / V_cell`.
    pub fn porosity(&self, cell: usize) -> f64 {
        1.0 - self.solid[cell] / self.cell_volume()
    }

    /// Sets every cell's solid volume to 0.
    pub fn clear(&mut self) {
        self.solid.fill(0.0);
    }

    /// Adds one sphere of diameter `d` centred at `c`, distributing its volume
    /// over the cells by the overlap of its bounding cube. Allocation-free.
    pub fn deposit(&mut self, c: [f64; 3], d: f64) {
        let vp = std::f64::consts::FRAC_PI_6 * d * d * d;
        let half = 0.5 * d / self.edge;
        let ext = 2.0 * half;
        let mut lo = [0.0; 3];
        let mut k0 = [0usize; 3];
        let mut k1 = [0usize; 3];
        for a in 0..3 {
            let u = (c[a] - self.origin[a]) / self.edge;
            lo[a] = u - half;
            let (f0, f1) = ((u - half).floor(), (u + half).floor());
            if f1 < 0.0 || f0 >= self.dims[a] as f64 {
                return; // cube entirely outside the grid
            }
            k0[a] = f0.max(0.0) as usize;
            k1[a] = (f1 as usize).min(self.dims[a] - 1);
        }
        let frac = |a: usize, k: usize| {
            let kf = k as f64;
            ((lo[a] + ext).min(kf + 1.0) - lo[a].max(kf)).max(0.0) / ext
        };
        for iz in k0[2]..=k1[2] {
            let fz = frac(2, iz);
            for iy in k0[1]..=k1[1] {
                let fyz = fz * frac(1, iy);
                let row = (iz * self.dims[1] + iy) * self.dims[0];
                for ix in k0[0]..=k1[0] {
                    self.solid[row + ix] += fyz * frac(0, ix) * vp;
                }
            }
        }
    }
}

fn to_f64(p: [f32; 3]) -> [f64; 3] {
    [f64::from(p[0]), f64::from(p[1]), f64::from(p[2])]
}

fn check_lengths(positions: usize, radii: usize) -> Result<()> {
    if positions != radii {
        return Err(AnalysisError::InvalidParameter {
            name: "positions",
            reason: format!("{positions} positions for {radii} particle radii"),
        });
    }
    Ok(())
}

/// Computes the cell porosity field of one sample into `grid` (cleared first).
/// `positions` and `radii` are per particle (m). O(N + cells), allocation-free.
pub fn porosity_field(
    positions: &[[f32; 3]],
    radii: &[f64],
    grid: &mut PorosityGrid,
) -> Result<()> {
    check_lengths(positions.len(), radii.len())?;
    grid.clear();
    for (p, r) in positions.iter().zip(radii) {
        grid.deposit(to_f64(*p), 2.0 * r);
    }
    Ok(())
}

/// Writes each particle's porosity `eps_i` (that of the cell holding its centre,
/// from a field computed by [`porosity_field`]) into `out` and returns their
/// mean, `eps_s`.
pub fn particle_porosity(
    positions: &[[f32; 3]],
    grid: &PorosityGrid,
    out: &mut [f64],
) -> Result<f64> {
    check_lengths(positions.len(), out.len())?;
    let mut sum = 0.0;
    for (p, e) in positions.iter().zip(out.iter_mut()) {
        *e = grid.porosity(grid.cell_of(to_f64(*p)));
        sum += *e;
    }
    Ok(if out.is_empty() {
        f64::NAN
    } else {
        sum / out.len() as f64
    })
}

/// Index of the distribution interval holding porosity `eps`: `floor(10 eps)`,
/// with 1.0 in the last interval and out-of-range values clamped.
pub fn interval_of(eps: f64) -> usize {
    let k = (eps * DISTRIBUTION_BINS as f64).floor();
    if k >= 0.0 {
        (k as usize).min(DISTRIBUTION_BINS - 1)
    } else {
        0
    }
}

/// Result of the porosity analysis of one run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PorosityReport {
    /// Sample times, s.
    pub times: Vec<f64>,
    /// Sample times normalised by the period, `(t - t_0) / T`.
    pub times_normalized: Vec<f64>,
    /// Mean particle porosity `eps_s` at each sample.
    pub eps_s: Vec<f64>,
    /// Mean of `eps_s` over the 2nd revolution, `[T, 2T)` from `t_0`.
    pub mean_rev2: f64,
    /// Fraction of the 2nd revolution spent in each porosity interval
    /// `[k/10, (k+1)/10)`, averaged over particles; sums to 1.
    pub distribution: [f64; DISTRIBUTION_BINS],
    /// First sample index of the averaging window.
    pub window_start: usize,
    /// One past the last sample index of the averaging window.
    pub window_end: usize,
    /// Cell edge used, m.
    pub cell_edge: f64,
}

/// Runs the porosity analysis: `eps_s` at every sample, its mean over the 2nd
/// revolution and the temporal distribution (see the module rules).
///
/// Errors if the samples or drum are invalid or the run does not cover the 2nd
/// revolution.
pub fn porosity_report(samples: &Samples, drum: &DrumInfo) -> Result<PorosityReport> {
    samples.validate()?;
    drum.validate()?;
    let period = drum.period;
    if !samples.covers_revolution(period, AVERAGED_REVOLUTION) {
        return Err(AnalysisError::NotEnoughRevolutions {
            ordinal: ordinal(AVERAGED_REVOLUTION),
            lasted: samples.revolutions(period),
            what: "the porosity report",
            needed: AVERAGED_REVOLUTION,
        });
    }
    let window = samples.revolution(period, AVERAGED_REVOLUTION);
    let mut grid = PorosityGrid::new(drum)?;
    let n = samples.n_particles();
    let t0 = samples.times[0];
    let mut eps_s = Vec::with_capacity(samples.n_samples());
    let mut counts = [0u64; DISTRIBUTION_BINS];
    for s in 0..samples.n_samples() {
        let pos = samples.sample(s);
        porosity_field(pos, &samples.radii, &mut grid)?;
        let in_window = window.contains(&s);
        let mut sum = 0.0;
        for p in pos {
            let e = grid.porosity(grid.cell_of(to_f64(*p)));
            sum += e;
            if in_window {
                counts[interval_of(e)] += 1;
            }
        }
        eps_s.push(sum / n as f64);
    }
    let n_window = window.len();
    let mean_rev2 = eps_s[window.clone()].iter().sum::<f64>() / n_window as f64;
    let total = (n * n_window) as f64;
    let distribution = counts.map(|c| c as f64 / total);
    Ok(PorosityReport {
        times: samples.times.clone(),
        times_normalized: samples.times.iter().map(|t| (t - t0) / period).collect(),
        eps_s,
        mean_rev2,
        distribution,
        window_start: window.start,
        window_end: window.end,
        cell_edge: grid.edge(),
    })
}

/// Writes `bytes` to `path` atomically (a kill leaves the old file or the new one).
pub(crate) fn write_whole(path: &Path, bytes: &[u8]) -> Result<()> {
    crate::output::safe::write_atomic(path, bytes).map_err(|e| AnalysisError::Io {
        path: path.to_path_buf(),
        source: e.into(),
    })
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> AnalysisError + '_ {
    move |source| AnalysisError::Io {
        path: path.to_path_buf(),
        source,
    }
}

impl PorosityReport {
    /// Writes `eps_s` over time as CSV with columns `time_s,t_over_T,eps_s`.
    pub fn write_eps_s_csv(&self, path: &Path) -> Result<()> {
        let mut w = Vec::new();
        let mut body = || -> std::io::Result<()> {
            writeln!(w, "time_s,t_over_T,eps_s")?;
            for ((t, tn), e) in self
                .times
                .iter()
                .zip(&self.times_normalized)
                .zip(&self.eps_s)
            {
                writeln!(w, "{t},{tn},{e}")?;
            }
            Ok(())
        };
        body().map_err(io_err(path))?;
        write_whole(path, &w)
    }

    /// Reads back the `(t_over_T, eps_s)` columns of a file [`PorosityReport::write_eps_s_csv`]
    /// wrote.
    pub fn read_eps_s_csv(path: &Path) -> Result<Vec<(f64, f64)>> {
        #[derive(Deserialize)]
        struct Row {
            #[serde(rename = "t_over_T")]
            t: f64,
            eps_s: f64,
        }
        let read_err = |e: csv::Error| AnalysisError::Read {
            path: path.to_path_buf(),
            message: e.to_string(),
        };
        let mut r = csv::Reader::from_path(path).map_err(read_err)?;
        r.deserialize::<Row>()
            .map(|row| row.map(|x| (x.t, x.eps_s)).map_err(read_err))
            .collect()
    }

    /// Writes the temporal distribution as CSV with columns
    /// `interval_lo,interval_hi,fraction`.
    pub fn write_distribution_csv(&self, path: &Path) -> Result<()> {
        let mut w = Vec::new();
        let mut body = || -> std::io::Result<()> {
            writeln!(w, "interval_lo,interval_hi,fraction")?;
            for (k, f) in self.distribution.iter().enumerate() {
                let lo = k as f64 / DISTRIBUTION_BINS as f64;
                let hi = (k + 1) as f64 / DISTRIBUTION_BINS as f64;
                writeln!(w, "{lo},{hi},{f}")?;
            }
            Ok(())
        };
        body().map_err(io_err(path))?;
        write_whole(path, &w)
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use rand_xoshiro::Xoshiro256PlusPlus;
    use rand_xoshiro::rand_core::{RngCore, SeedableRng};
    use std::f64::consts::FRAC_PI_6;

    pub(crate) fn drum() -> DrumInfo {
        DrumInfo {
            radius: 0.25,
            length: 0.2,
            nominal_diameter: 0.01,
            outer_annulus: 0.05,
            period: 1.0,
        }
    }

    fn unit(rng: &mut Xoshiro256PlusPlus) -> f64 {
        (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    #[test]
    fn grid_dimensions_cover_the_box() {
        let g = PorosityGrid::new(&drum()).unwrap();
        assert_eq!(g.dims(), [25, 25, 10]);
        let mut d = drum();
        d.length = 0.21;
        assert_eq!(PorosityGrid::new(&d).unwrap().dims(), [25, 25, 11]);
    }

    #[test]
    fn eighth_of_a_particle_in_a_cell() {
        let mut g = PorosityGrid::new(&drum()).unwrap();
        // Cell corner shared by cells (4..=5, 4..=5, 4..=5).
        let p = [[-0.15f32, -0.15, 0.08]];
        porosity_field(&p, &[0.005], &mut g).unwrap();
        let exact = 1.0 - (FRAC_PI_6 * 1e-6 / 8.0) / 8e-6;
        for (ix, iy, iz) in [(4, 4, 4), (5, 5, 3), (4, 5, 3), (5, 4, 4)] {
            let e = g.porosity(g.index(ix, iy, iz));
            assert!((e - exact).abs() < 1e-5, "{e} vs {exact}");
            assert_eq!((e * 1000.0).round() / 1000.0, 0.992);
        }
        let mut out = [0.0];
        let eps_s = particle_porosity(&p, &g, &mut out).unwrap();
        assert!((eps_s - exact).abs() < 1e-5);
    }

    fn lattice_in_cell(
        g: &PorosityGrid,
        cell: [usize; 3],
        per_edge: usize,
    ) -> (Vec<[f32; 3]>, Vec<f64>) {
        let d = g.edge() / per_edge as f64;
        let o = g.origin();
        let mut pos = Vec::new();
        for i in 0..per_edge {
            for j in 0..per_edge {
                for k in 0..per_edge {
                    let c = |a: usize, m: usize| {
                        o[a] + cell[a] as f64 * g.edge() + (m as f64 + 0.5) * d
                    };
                    pos.push([c(0, i) as f32, c(1, j) as f32, c(2, k) as f32]);
                }
            }
        }
        let n = pos.len();
        (pos, vec![d / 2.0; n])
    }

    #[test]
    fn simple_cubic_lattice_gives_one_minus_pi_over_6() {
        let mut g = PorosityGrid::new(&drum()).unwrap();
        for per_edge in [2, 4, 5] {
            let (pos, radii) = lattice_in_cell(&g, [7, 12, 3], per_edge);
            porosity_field(&pos, &radii, &mut g).unwrap();
            let e = g.porosity(g.index(7, 12, 3));
            assert!((e - (1.0 - FRAC_PI_6)).abs() < 1e-5, "{per_edge}: {e}");
            assert!((g.porosity(g.index(8, 12, 3)) - 1.0).abs() < 1e-5);
            let mut out = vec![0.0; pos.len()];
            let eps_s = particle_porosity(&pos, &g, &mut out).unwrap();
            assert!((eps_s - (1.0 - FRAC_PI_6)).abs() < 1e-5);
        }
    }

    #[test]
    fn deposit_conserves_volume_inside_the_box() {
        let d = drum();
        let mut g = PorosityGrid::new(&d).unwrap();
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(7);
        let mut pos = Vec::new();
        let mut radii = Vec::new();
        for _ in 0..500 {
            let r = 0.004 + 0.002 * unit(&mut rng);
            let c = |rng: &mut Xoshiro256PlusPlus, lo: f64, hi: f64| {
                lo + r + (hi - lo - 2.0 * r) * unit(rng)
            };
            pos.push([
                c(&mut rng, -0.25, 0.25) as f32,
                c(&mut rng, -0.25, 0.25) as f32,
                c(&mut rng, 0.0, 0.2) as f32,
            ]);
            radii.push(r);
        }
        porosity_field(&pos, &radii, &mut g).unwrap();
        let total: f64 = (0..g.n_cells()).map(|c| g.solid_volume(c)).sum();
        let expected: f64 = radii.iter().map(|r| FRAC_PI_6 * 8.0 * r * r * r).sum();
        assert!(
            (total - expected).abs() < 1e-9 * expected.max(1.0) + 1e-12,
            "{total} {expected}"
        );
    }

    #[test]
    fn interval_edges() {
        assert_eq!(interval_of(0.0), 0);
        assert_eq!(interval_of(0.0999), 0);
        assert_eq!(interval_of(0.1), 1);
        assert_eq!(interval_of(0.4764), 4);
        assert_eq!(interval_of(1.0), 9);
        assert_eq!(interval_of(-0.2), 0);
        assert_eq!(interval_of(1.3), 9);
    }

    fn samples_over(
        revs: f64,
        dt: f64,
        frame: impl Fn(usize, f64) -> Vec<[f32; 3]>,
        radii: Vec<f64>,
    ) -> Samples {
        let n_s = (revs / dt).round() as usize + 1;
        let times: Vec<f64> = (0..n_s).map(|s| s as f64 * dt).collect();
        let positions = times
            .iter()
            .enumerate()
            .flat_map(|(s, &t)| frame(s, t))
            .collect();
        Samples::new(times, radii, positions).unwrap()
    }

    #[test]
    fn static_arrangement_puts_all_weight_in_one_interval() {
        let d = drum();
        let g = PorosityGrid::new(&d).unwrap();
        let (pos, radii) = lattice_in_cell(&g, [10, 2, 4], 2);
        let s = samples_over(3.0, 0.05, |_, _| pos.clone(), radii);
        let rep = porosity_report(&s, &d).unwrap();
        assert_eq!(rep.distribution[4], 1.0);
        assert!((rep.distribution.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        assert!((rep.mean_rev2 - (1.0 - FRAC_PI_6)).abs() < 1e-5);
        assert_eq!((rep.window_start, rep.window_end), (20, 40));
        assert!((rep.times_normalized[40] - 2.0).abs() < 1e-12);
    }

    #[test]
    fn moving_particles_distribution_sums_to_one() {
        let d = drum();
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(3);
        let n = 300;
        let base: Vec<[f64; 2]> = (0..n).map(|_| [unit(&mut rng), unit(&mut rng)]).collect();
        let s = samples_over(
            2.5,
            0.02,
            |_, t| {
                base.iter()
                    .map(|b| {
                        let a = std::f64::consts::TAU * (b[0] + t);
                        let r = 0.2 * b[1].sqrt();
                        [
                            (r * a.cos()) as f32,
                            (r * a.sin() - 0.05) as f32,
                            (0.1 * b[1] + 0.05) as f32,
                        ]
                    })
                    .collect()
            },
            vec![0.005; n],
        );
        let rep = porosity_report(&s, &d).unwrap();
        assert!((rep.distribution.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        assert!(rep.distribution.iter().filter(|f| **f > 0.0).count() > 1);
        assert_eq!(rep.eps_s.len(), s.n_samples());
        assert!(rep.eps_s.iter().all(|e| (0.0..=1.0).contains(e)));
    }

    #[test]
    fn short_run_is_an_error_naming_the_revolution() {
        let d = drum();
        let s = samples_over(1.3, 0.1, |_, _| vec![[0.0, 0.0, 0.1]], vec![0.005]);
        let e = porosity_report(&s, &d).unwrap_err().to_string();
        assert!(
            e.contains("2nd revolution") && e.contains("1.30 revolutions"),
            "{e}"
        );
        // Exactly two revolutions sampled up to 2T - dt is accepted.
        let s = samples_over(1.95, 0.05, |_, _| vec![[0.0, 0.0, 0.1]], vec![0.005]);
        assert!(porosity_report(&s, &d).is_ok());
    }

    #[test]
    fn csv_files_have_headers_and_rows() {
        let d = drum();
        let s = samples_over(2.0, 0.1, |_, _| vec![[0.0, 0.0, 0.1]], vec![0.005]);
        let rep = porosity_report(&s, &d).unwrap();
        let dir = std::env::temp_dir().join(format!("drumcal-porosity-csv-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let a = dir.join("eps.csv");
        let b = dir.join("dist.csv");
        rep.write_eps_s_csv(&a).unwrap();
        rep.write_distribution_csv(&b).unwrap();
        let ta = std::fs::read_to_string(&a).unwrap();
        let tb = std::fs::read_to_string(&b).unwrap();
        assert!(ta.starts_with("time_s,t_over_T,eps_s\n"));
        assert_eq!(ta.lines().count(), 1 + s.n_samples());
        assert!(tb.starts_with("interval_lo,interval_hi,fraction\n"));
        assert_eq!(tb.lines().count(), 11);
        assert!(rep.write_eps_s_csv(&dir.join("missing/x.csv")).is_err());
        std::fs::remove_dir_all(&dir).ok();
    }

    /// Release-mode timing: `cargo test --release -- --ignored porosity_speed --nocapture`.
    #[test]
    #[ignore]
    fn porosity_speed() {
        let d = drum();
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(1);
        let (n, n_s) = (7000, 700);
        let mut pos = Vec::with_capacity(n * n_s);
        for _ in 0..n * n_s {
            pos.push([
                (0.4 * unit(&mut rng) - 0.2) as f32,
                (0.4 * unit(&mut rng) - 0.2) as f32,
                (0.2 * unit(&mut rng)) as f32,
            ]);
        }
        let s = Samples::new(
            (0..n_s).map(|i| i as f64 * 0.01).collect(),
            vec![0.005; n],
            pos,
        )
        .unwrap();
        let t = std::time::Instant::now();
        let rep = porosity_report(&s, &d).unwrap();
        println!(
            "porosity_report {n} x {n_s}: {:?}, mean {}",
            t.elapsed(),
            rep.mean_rev2
        );
    }
}
