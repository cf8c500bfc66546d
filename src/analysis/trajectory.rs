//! Trajectory plot of one randomly chosen particle (guide 5.1).
//!
//! The particle is drawn with a seeded `Xoshiro256PlusPlus`, so the same seed
//! and particle count always pick the same particle. Its path is projected on
//! the x-y cross-section (z is ignored) and drawn in front view (horizontal
//! axis = -x, mm) over the first `revolutions` revolutions from `times[0]`
//! (samples with `t <= t_0 + revolutions * T`), or over all samples if the run
//! is shorter (reported in [`TrajectoryPlot::truncated`]). Each segment between
//! consecutive samples is coloured by linear interpolation from dark blue
//! rgb(0, 0, 139) at the start to dark red rgb(139, 0, 0) at the end, using the
//! segment's mid time. Dots mark the position at fixed time intervals
//! (linearly interpolated between samples), so their spacing shows the speed.

use std::path::Path;

use plotters::prelude::*;
use rand_xoshiro::Xoshiro256PlusPlus;
use rand_xoshiro::rand_core::{RngCore, SeedableRng};
use serde::{Deserialize, Serialize};

use super::error::{AnalysisError, Result};
use super::plots::{FONT, circle_points, cross_section_chart, render_png};
use super::samples::{DrumInfo, Samples};

/// Colour at the start of the path, dark blue.
pub const START_COLOUR: (u8, u8, u8) = (0, 0, 139);
/// Colour at the end of the path, dark red.
pub const END_COLOUR: (u8, u8, u8) = (139, 0, 0);

/// Options of [`plot_trajectory`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TrajectoryOptions {
    /// Seed of the particle choice.
    pub seed: u64,
    /// Number of revolutions to draw (default 7).
    pub revolutions: f64,
    /// Time between speed dots in s; `None` = period / 20.
    pub dot_interval: Option<f64>,
    /// Image size in pixels (default 800 x 800).
    pub size: (u32, u32),
}

impl Default for TrajectoryOptions {
    fn default() -> Self {
        TrajectoryOptions {
            seed: 0,
            revolutions: 7.0,
            dot_interval: None,
            size: (800, 800),
        }
    }
}

/// What [`plot_trajectory`] drew.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrajectoryPlot {
    /// Index of the chosen particle.
    pub particle: usize,
    /// Number of samples drawn.
    pub n_samples: usize,
    /// Revolutions actually drawn, `(t_end - t_start) / T`.
    pub revolutions_drawn: f64,
    /// True when the run was shorter than the requested revolutions and all
    /// samples were drawn.
    pub truncated: bool,
    /// Number of speed dots drawn.
    pub n_dots: usize,
    /// Time between dots, s.
    pub dot_interval: f64,
}

/// The particle index chosen by `seed` among `n_particles` (uniform up to a
/// bias below 2^-40 for realistic counts).
pub fn choose_particle(seed: u64, n_particles: usize) -> usize {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    ((u128::from(rng.next_u64()) * n_particles as u128) >> 64) as usize
}

/// Colour of the path at fraction `f` in [0, 1] of its duration.
pub fn path_colour(f: f64) -> RGBColor {
    let f = f.clamp(0.0, 1.0);
    let mix = |a: u8, b: u8| (f64::from(a) + (f64::from(b) - f64::from(a)) * f).round() as u8;
    RGBColor(
        mix(START_COLOUR.0, END_COLOUR.0),
        mix(START_COLOUR.1, END_COLOUR.1),
        mix(START_COLOUR.2, END_COLOUR.2),
    )
}

/// Draws the cross-section trajectory of a seeded random particle to a PNG at
/// `path` and returns what was drawn (see the module documentation).
pub fn plot_trajectory(
    samples: &Samples,
    drum: &DrumInfo,
    options: &TrajectoryOptions,
    path: &Path,
) -> Result<TrajectoryPlot> {
    samples.validate()?;
    drum.validate()?;
    if !(options.revolutions.is_finite() && options.revolutions > 0.0) {
        return Err(AnalysisError::InvalidParameter {
            name: "revolutions",
            reason: format!("{} must be finite and positive", options.revolutions),
        });
    }
    let dot_interval = options.dot_interval.unwrap_or(drum.period / 20.0);
    if !(dot_interval.is_finite() && dot_interval > 0.0) {
        return Err(AnalysisError::InvalidParameter {
            name: "dot_interval",
            reason: format!("{dot_interval} s must be finite and positive"),
        });
    }
    let particle = choose_particle(options.seed, samples.n_particles());
    let times = &samples.times;
    let t0 = times[0];
    let t_limit = t0 + options.revolutions * drum.period;
    let end = times.partition_point(|&t| t <= t_limit * (1.0 + 1e-12) + 1e-12);
    let truncated = end == times.len() && times[end - 1] < t_limit * (1.0 - 1e-12);
    let t_end = times[end - 1];
    let duration = t_end - t0;
    let n_dots = (duration / dot_interval).floor() as usize + 1;
    if n_dots > 1_000_000 {
        return Err(AnalysisError::InvalidParameter {
            name: "dot_interval",
            reason: format!("{dot_interval} s gives {n_dots} dots"),
        });
    }
    // Path in chart units: (-x, y) in mm.
    let pts: Vec<(f64, f64)> = (0..end)
        .map(|s| {
            let p = samples.position(s, particle);
            (-1000.0 * f64::from(p[0]), 1000.0 * f64::from(p[1]))
        })
        .collect();
    let dots: Vec<(f64, f64)> = (0..n_dots)
        .map(|k| {
            if end < 2 {
                return pts[0];
            }
            let t = t0 + k as f64 * dot_interval;
            let i = times[..end]
                .partition_point(|&ts| ts <= t)
                .clamp(1, end - 1);
            let (ta, tb) = (times[i - 1], times[i]);
            let w = ((t - ta) / (tb - ta)).clamp(0.0, 1.0);
            let (a, b) = (pts[i - 1], pts[i]);
            (a.0 + w * (b.0 - a.0), a.1 + w * (b.1 - a.1))
        })
        .collect();
    let caption = format!(
        "Particle {particle}: {:.2} revolutions{}",
        duration / drum.period,
        if truncated { " (whole run)" } else { "" }
    );
    render_png(path, options.size, |root| {
        let area = root.titled(&caption, (FONT, 20))?;
        let r_mm = drum.radius * 1000.0;
        let mut chart = cross_section_chart(&area, r_mm * 1.05)?;
        chart.draw_series(LineSeries::new(circle_points(r_mm), BLACK.stroke_width(2)))?;
        chart.draw_series(pts.windows(2).enumerate().map(|(k, w)| {
            let tm = 0.5 * (times[k] + times[k + 1]);
            let f = if duration > 0.0 {
                (tm - t0) / duration
            } else {
                0.0
            };
            PathElement::new(vec![w[0], w[1]], path_colour(f).stroke_width(2))
        }))?;
        chart
            .draw_series(dots.iter().map(|&p| Circle::new(p, 3, BLACK.filled())))?
            .label(format!("position every {dot_interval:.3} s"))
            .legend(|(x, y)| Circle::new((x + 8, y), 3, BLACK.filled()));
        for (label, f) in [("start", 0.0), ("end", 1.0)] {
            let c = path_colour(f);
            chart
                .draw_series(std::iter::empty::<Circle<(f64, f64), u32>>())?
                .label(label)
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(3))
                });
        }
        crate::plot::legend(&mut chart, SeriesLabelPosition::UpperRight)?;
        Ok(())
    })?;
    Ok(TrajectoryPlot {
        particle,
        n_samples: end,
        revolutions_drawn: duration / drum.period,
        truncated,
        n_dots,
        dot_interval,
    })
}

/// Writes the path that [`plot_trajectory`] drew (`plot`) as CSV, one row per sample:
/// `time_s,t_over_T,x_m,y_m,z_m` of particle `plot.particle` (drum frame of the run: the axis
/// along z, y up).
pub fn write_trajectory_csv(
    samples: &Samples,
    drum: &DrumInfo,
    plot: &TrajectoryPlot,
    path: &Path,
) -> Result<()> {
    let io = |e: csv::Error| AnalysisError::Io {
        path: path.to_path_buf(),
        source: e.into(),
    };
    // Into memory, then written atomically.
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(["time_s", "t_over_T", "x_m", "y_m", "z_m"])
        .map_err(io)?;
    let t0 = samples.times[0];
    for (s, &t) in samples.times.iter().enumerate().take(plot.n_samples) {
        let x = samples.position(s, plot.particle);
        // Positions as the samples hold them (single precision, shortest exact form).
        let row = [
            t.to_string(),
            ((t - t0) / drum.period).to_string(),
            x[0].to_string(),
            x[1].to_string(),
            x[2].to_string(),
        ];
        w.write_record(&row).map_err(io)?;
    }
    let bytes = w.into_inner().map_err(|e| AnalysisError::Io {
        path: path.to_path_buf(),
        source: std::io::Error::other(e.to_string()),
    })?;
    super::porosity::write_whole(path, &bytes)
}

#[cfg(test)]
mod tests {
    use super::super::plots::tests::{assert_png, temp_dir};
    use super::*;

    fn drum() -> DrumInfo {
        DrumInfo {
            period: 2.0,
            ..super::super::porosity::tests::drum()
        }
    }

    /// Particles on circles, turning clockwise in the front view.
    fn circling(revs: f64, n: usize) -> Samples {
        let dt = 0.02;
        let n_s = (revs * 2.0 / dt).round() as usize + 1;
        let times: Vec<f64> = (0..n_s).map(|s| s as f64 * dt).collect();
        let mut positions = Vec::new();
        for &t in &times {
            for i in 0..n {
                let r = 0.05 + 0.15 * i as f64 / n as f64;
                let a = std::f64::consts::PI * t;
                positions.push([(r * a.cos()) as f32, (r * a.sin()) as f32, 0.1]);
            }
        }
        Samples::new(times, vec![0.005; n], positions).unwrap()
    }

    #[test]
    fn seeded_choice_is_reproducible_and_in_range() {
        assert_eq!(choose_particle(42, 5000), choose_particle(42, 5000));
        assert!((0..50).all(|s| choose_particle(s, 7) < 7));
        let distinct: std::collections::BTreeSet<_> =
            (0..50).map(|s| choose_particle(s, 1000)).collect();
        assert!(distinct.len() > 30);
    }

    #[test]
    fn colour_goes_from_dark_blue_to_dark_red() {
        assert_eq!(path_colour(0.0), RGBColor(0, 0, 139));
        assert_eq!(path_colour(1.0), RGBColor(139, 0, 0));
        assert_eq!(path_colour(0.5), RGBColor(70, 0, 70));
    }

    #[test]
    fn trajectory_over_seven_revolutions() {
        let s = circling(9.0, 20);
        let dir = temp_dir("trajectory");
        let p = dir.join("traj.png");
        let opts = TrajectoryOptions {
            seed: 11,
            ..Default::default()
        };
        let plot = plot_trajectory(&s, &drum(), &opts, &p).unwrap();
        assert_eq!(plot.particle, choose_particle(11, 20));
        assert!(!plot.truncated);
        assert!((plot.revolutions_drawn - 7.0).abs() < 1e-9);
        assert_eq!(plot.n_samples, 701);
        assert_eq!(plot.n_dots, 141);
        assert_png(&p, (800, 800));
        // The path drawn, as data: the chosen particle's samples over the 7 revolutions.
        let csv_path = dir.join("traj.csv");
        write_trajectory_csv(&s, &drum(), &plot, &csv_path).unwrap();
        let mut r = csv::Reader::from_path(&csv_path).unwrap();
        assert_eq!(
            r.headers().unwrap(),
            vec!["time_s", "t_over_T", "x_m", "y_m", "z_m"]
        );
        let rows: Vec<csv::StringRecord> = r.records().map(|x| x.unwrap()).collect();
        assert_eq!(rows.len(), 701);
        for k in [0, 350, 700] {
            let f = |c: usize| rows[k][c].parse::<f64>().unwrap();
            assert_eq!(f(0), s.times[k]);
            assert!((f(1) - s.times[k] / 2.0).abs() < 1e-12);
            let x: Vec<f32> = (2..5).map(|c| rows[k][c].parse().unwrap()).collect();
            assert_eq!(x, s.position(k, plot.particle));
        }
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn short_run_draws_all_samples_and_says_so() {
        let s = circling(2.5, 3);
        let dir = temp_dir("trajectory-short");
        let p = dir.join("traj.png");
        let plot = plot_trajectory(&s, &drum(), &TrajectoryOptions::default(), &p).unwrap();
        assert!(plot.truncated);
        assert_eq!(plot.n_samples, s.n_samples());
        assert!((plot.revolutions_drawn - 2.5).abs() < 1e-9);
        assert_png(&p, (800, 800));
        let bad = TrajectoryOptions {
            dot_interval: Some(0.0),
            ..Default::default()
        };
        assert!(plot_trajectory(&s, &drum(), &bad, &p).is_err());
        std::fs::remove_dir_all(&dir).ok();
    }
}
