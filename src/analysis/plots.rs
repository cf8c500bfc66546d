//! PNG plots of the porosity results and study-level plots (guide 5.3-5.5).
//!
//! All plots are drawn with plotters into an RGB buffer and saved as PNG with
//! `image`. Sizes are fixed and documented on each function so that callers and
//! tests know what to expect.
//!
//! # Study-plot rules
//! * Points are grouped with a tolerance of 1e-9 on moisture, fill and rpm;
//!   several points with the same (geometry, moisture, fill, rpm) are averaged.
//! * "Dry" means `moisture_percent == 0` (within 1e-9); anything else is wet.
//! * In the line plots colours identify geometries (sorted by name); in the
//!   distribution figure (one panel per geometry) they identify moisture levels.
//! * Multi-panel figures use a grid of [`panel_grid`] panels of [`PANEL_SIZE`].

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use serde::{Deserialize, Serialize};

use super::error::{AnalysisError, Result};
use super::porosity::{DISTRIBUTION_BINS, PorosityReport};
use crate::plot::ensure_font;

/// Drawing result inside a plot closure (plotters errors are boxed).
pub(crate) type DrawResult = std::result::Result<(), Box<dyn std::error::Error>>;
/// The root drawing area of a bitmap plot.
pub(crate) type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;
/// A 2-D chart with f64 axes on a bitmap.
pub(crate) type Chart2d<'a, 'b> =
    ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// Size of [`plot_eps_s`] images, pixels.
pub const EPS_S_SIZE: (u32, u32) = (900, 500);
/// Size of [`plot_distribution`] images, pixels.
pub const DISTRIBUTION_SIZE: (u32, u32) = (700, 500);
/// Size of one panel of a study figure, pixels.
pub const PANEL_SIZE: (u32, u32) = (560, 440);

/// Font family registered by [`ensure_font`].
pub(crate) const FONT: &str = "sans-serif";

/// Colours for curves and bar groups.
pub(crate) const PALETTE: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(23, 190, 207),
];

/// Draws into an RGB buffer of `size` with `draw` and saves it as PNG at `path`.
pub(crate) fn render_png(
    path: &Path,
    size: (u32, u32),
    draw: impl for<'a> FnOnce(&Area<'a>) -> DrawResult,
) -> Result<()> {
    ensure_font();
    let (w, h) = size;
    if w < 100 || h < 100 || w > 20_000 || h > 20_000 {
        return Err(AnalysisError::InvalidParameter {
            name: "size",
            reason: format!("image size {w} x {h} px must lie within 100..=20000 px"),
        });
    }
    let plot_err = |e: &dyn std::fmt::Display| AnalysisError::Plot {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    let mut buf = vec![255u8; w as usize * h as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut buf, size).into_drawing_area();
        root.fill(&WHITE).map_err(|e| plot_err(&e))?;
        draw(&root).map_err(|e| plot_err(&e))?;
        root.present().map_err(|e| plot_err(&e))?;
    }
    let img = image::RgbImage::from_raw(w, h, buf).ok_or_else(|| AnalysisError::Plot {
        path: path.to_path_buf(),
        message: "pixel buffer has the wrong size".into(),
    })?;
    // Encoded in memory, then written atomically (a kill leaves no half image).
    let mut bytes = Vec::new();
    img.write_to(
        &mut std::io::Cursor::new(&mut bytes),
        image::ImageFormat::Png,
    )
    .map_err(|source| AnalysisError::Image {
        path: path.to_path_buf(),
        source,
    })?;
    super::porosity::write_whole(path, &bytes)
}

/// A square chart of the drum cross-section in mm, `[-half, half]` on both
/// axes with equal scales. The horizontal axis is -x (front view).
pub(crate) fn cross_section_chart<'a, 'b>(
    area: &'a Area<'b>,
    half_span_mm: f64,
) -> std::result::Result<Chart2d<'a, 'b>, Box<dyn std::error::Error>> {
    let (w, h) = area.dim_in_pixel();
    let (label, m) = (55u32, 12u32);
    let pw = w.saturating_sub(label + 2 * m);
    let ph = h.saturating_sub(label + 2 * m);
    let side = pw.min(ph);
    let (ex, ey) = (pw - side, ph - side);
    let mut chart = ChartBuilder::on(area)
        .margin_left(m + ex / 2)
        .margin_right(m + ex - ex / 2)
        .margin_top(m + ey / 2)
        .margin_bottom(m + ey - ey / 2)
        .x_label_area_size(label)
        .y_label_area_size(label)
        .build_cartesian_2d(-half_span_mm..half_span_mm, -half_span_mm..half_span_mm)?;
    chart
        .configure_mesh()
        .light_line_style(WHITE.mix(0.0))
        .bold_line_style(BLACK.mix(0.12))
        .x_desc("-x [mm]  (front view, +x to the left)")
        .y_desc("y [mm]")
        .label_style((FONT, 14))
        .axis_desc_style((FONT, 15))
        .draw()?;
    Ok(chart)
}

/// Points of a circle of `radius` (chart units) centred at the origin.
pub(crate) fn circle_points(radius: f64) -> Vec<(f64, f64)> {
    (0..=360)
        .map(|k| {
            let a = (k as f64).to_radians();
            (radius * a.cos(), radius * a.sin())
        })
        .collect()
}

/// Padded axis range around `values` (at least `min_span` wide).
fn padded_range(values: impl Iterator<Item = f64>, min_span: f64) -> std::ops::Range<f64> {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return 0.0..1.0;
    }
    if hi - lo < min_span {
        let c = 0.5 * (lo + hi);
        lo = c - 0.5 * min_span;
        hi = c + 0.5 * min_span;
    }
    let pad = 0.06 * (hi - lo);
    (lo - pad)..(hi + pad)
}

/// Plots `eps_s` over `t / T` ([`EPS_S_SIZE`]), marking the 2nd-revolution
/// window and its mean.
pub fn plot_eps_s(report: &PorosityReport, path: &Path) -> Result<()> {
    if report.eps_s.is_empty() || report.eps_s.len() != report.times_normalized.len() {
        return Err(AnalysisError::NoData(format!(
            "{} eps_s values for {} times",
            report.eps_s.len(),
            report.times_normalized.len()
        )));
    }
    render_png(path, EPS_S_SIZE, |root| {
        let xr = padded_range(report.times_normalized.iter().copied(), 1e-6);
        let yr = padded_range(report.eps_s.iter().copied().chain([report.mean_rev2]), 0.05);
        let mut chart = ChartBuilder::on(root)
            .caption("Mean particle porosity", (FONT, 22))
            .margin(15)
            .x_label_area_size(45)
            .y_label_area_size(60)
            .build_cartesian_2d(xr, yr.clone())?;
        chart
            .configure_mesh()
            .x_desc("t / T")
            .y_desc("eps_s")
            .label_style((FONT, 14))
            .axis_desc_style((FONT, 16))
            .draw()?;
        let pts: Vec<(f64, f64)> = report
            .times_normalized
            .iter()
            .copied()
            .zip(report.eps_s.iter().copied())
            .collect();
        chart
            .draw_series(LineSeries::new(pts, PALETTE[0].stroke_width(2)))?
            .label("eps_s(t)")
            .legend(|(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], PALETTE[0].stroke_width(2))
            });
        for t in [1.0, 2.0] {
            chart.draw_series(DashedLineSeries::new(
                vec![(t, yr.start), (t, yr.end)],
                6,
                4,
                BLACK.mix(0.5).into(),
            ))?;
        }
        chart
            .draw_series(LineSeries::new(
                vec![(1.0, report.mean_rev2), (2.0, report.mean_rev2)],
                PALETTE[1].stroke_width(3),
            ))?
            .label(format!("mean over [T, 2T) = {:.4}", report.mean_rev2))
            .legend(|(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], PALETTE[1].stroke_width(3))
            });
        crate::plot::legend(&mut chart, SeriesLabelPosition::MiddleRight)?;
        Ok(())
    })
}

/// Draws grouped bars over the 10 porosity intervals into `area`: one bar per
/// group (`(label, colour, distribution)`) in each interval.
fn draw_distribution_panel(
    area: &Area<'_>,
    title: &str,
    groups: &[(String, RGBColor, [f64; DISTRIBUTION_BINS])],
) -> DrawResult {
    let top = groups
        .iter()
        .flat_map(|g| g.2.iter().copied())
        .filter(|v| v.is_finite())
        .fold(0.0f64, f64::max);
    let top = if top > 0.0 {
        (top * 1.15).min(1.05)
    } else {
        1.0
    };
    let mut chart = ChartBuilder::on(area)
        .caption(title, (FONT, 20))
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(55)
        .build_cartesian_2d(0.0..1.0, 0.0..top)?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(11)
        .x_label_formatter(&|v| format!("{v:.1}"))
        .x_desc("porosity interval")
        .y_desc("fraction of the revolution")
        .label_style((FONT, 13))
        .axis_desc_style((FONT, 15))
        .draw()?;
    let n = groups.len().max(1) as f64;
    let width = 1.0 / DISTRIBUTION_BINS as f64;
    for (g, (label, colour, dist)) in groups.iter().enumerate() {
        let colour = *colour;
        let bars = dist.iter().enumerate().map(move |(k, f)| {
            let x0 = k as f64 * width + 0.1 * width + g as f64 * 0.8 * width / n;
            let x1 = x0 + 0.8 * width / n;
            Rectangle::new([(x0, 0.0), (x1, f.max(0.0))], colour.filled())
        });
        let s = chart.draw_series(bars)?;
        if groups.len() > 1 {
            s.label(label.as_str()).legend(move |(x, y)| {
                Rectangle::new([(x, y - 5), (x + 14, y + 5)], colour.filled())
            });
        }
    }
    if groups.len() > 1 {
        crate::plot::legend(&mut chart, SeriesLabelPosition::UpperRight)?;
    }
    Ok(())
}

/// Bar chart of a 10-interval porosity distribution ([`DISTRIBUTION_SIZE`]):
/// x is the porosity interval, y the fraction of the revolution.
pub fn plot_distribution(distribution: &[f64; DISTRIBUTION_BINS], path: &Path) -> Result<()> {
    let groups = vec![(String::new(), PALETTE[0], *distribution)];
    render_png(path, DISTRIBUTION_SIZE, |root| {
        draw_distribution_panel(root, "Temporal porosity distribution", &groups)
    })
}

/// One simulation of a parameter study, reduced to its results.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StudyPoint {
    /// Drum / lifter geometry name.
    pub geometry: String,
    /// Moisture content of the wood, % (0 = dry).
    pub moisture_percent: f64,
    /// Fill level, % of the drum volume.
    pub fill_percent: f64,
    /// Rotation speed, revolutions per minute.
    pub rpm: f64,
    /// Mean normalised central-zone residence time.
    pub tau_n: f64,
    /// Time-averaged porosity (2nd revolution).
    pub porosity_mean: f64,
    /// Temporal porosity distribution (10 intervals).
    pub distribution: [f64; DISTRIBUTION_BINS],
    /// The mean particle porosity over the run: `(t / T, eps_s)` at every sample (empty when
    /// the run's series is not at hand; such a point draws no curve in
    /// [`plot_eps_s_vs_time`]).
    #[serde(default)]
    pub eps_s: Vec<(f64, f64)>,
}

/// Rows and columns of the panel grid for `n` panels: `cols = ceil(sqrt n)`,
/// `rows = ceil(n / cols)`. A figure of `n` panels is
/// `(cols * PANEL_SIZE.0, rows * PANEL_SIZE.1)` pixels.
pub fn panel_grid(n: usize) -> (usize, usize) {
    let n = n.max(1);
    let cols = (n as f64).sqrt().ceil() as usize;
    (n.div_ceil(cols), cols)
}

/// Pixel size of a figure with `n` panels.
pub fn figure_size(n: usize) -> (u32, u32) {
    let (rows, cols) = panel_grid(n);
    (cols as u32 * PANEL_SIZE.0, rows as u32 * PANEL_SIZE.1)
}

const TOL: f64 = 1e-9;

fn same(a: f64, b: f64) -> bool {
    (a - b).abs() <= TOL * a.abs().max(b.abs()).max(1.0)
}

fn distinct(values: impl Iterator<Item = f64>) -> Vec<f64> {
    let mut v: Vec<f64> = values.collect();
    v.sort_by(f64::total_cmp);
    v.dedup_by(|a, b| same(*a, *b));
    v
}

fn geometries(points: &[StudyPoint]) -> Vec<String> {
    points
        .iter()
        .map(|p| p.geometry.clone())
        .collect::<BTreeSet<_>>()
        .into_iter()
        .collect()
}

fn is_dry(moisture: f64) -> bool {
    same(moisture, 0.0)
}

fn moisture_label(m: f64) -> String {
    if is_dry(m) {
        "dry".into()
    } else {
        format!("wet {m} %")
    }
}

/// (rpm, mean value) pairs sorted by rpm, averaging duplicates.
fn curve_points<'p>(
    pts: impl Iterator<Item = &'p StudyPoint>,
    value: impl Fn(&StudyPoint) -> f64,
) -> Vec<(f64, f64)> {
    let mut raw: Vec<(f64, f64)> = pts.map(|p| (p.rpm, value(p))).collect();
    raw.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut out: Vec<(f64, f64, usize)> = Vec::new();
    for (x, y) in raw {
        match out.last_mut() {
            Some(last) if same(last.0, x) => {
                last.1 += y;
                last.2 += 1;
            }
            _ => out.push((x, y, 1)),
        }
    }
    out.into_iter().map(|(x, y, n)| (x, y / n as f64)).collect()
}

/// One curve of a line panel; `dash = None` draws a solid line.
struct Curve {
    label: String,
    colour: RGBColor,
    dash: Option<(u32, u32)>,
    points: Vec<(f64, f64)>,
}

const DASHES: [(u32, u32); 4] = [(10, 6), (4, 4), (14, 4), (2, 5)];

const RPM_DESC: &str = "rotation speed [rpm]";

/// The dash of moisture level `m` among the study's `wet` levels (solid when dry).
fn moisture_dash(wet: &[f64], m: f64) -> Option<(u32, u32)> {
    wet.iter()
        .position(|w| same(*w, m))
        .map(|k| DASHES[k % DASHES.len()])
}

/// The study's moisture levels and, of them, the wet ones.
fn moisture_levels(points: &[StudyPoint]) -> (Vec<f64>, Vec<f64>) {
    let all = distinct(points.iter().map(|p| p.moisture_percent));
    let wet = all.iter().copied().filter(|m| !is_dry(*m)).collect();
    (all, wet)
}

/// The axes of a line panel: descriptions and the y range (x is fitted to the curves).
struct Axes<'s> {
    x_desc: &'s str,
    y_desc: &'s str,
    y_range: std::ops::Range<f64>,
    /// Whether each curve's points are marked (the study's few speeds are; a time series of
    /// hundreds of samples is a line alone).
    markers: bool,
}

fn draw_line_panel(area: &Area<'_>, title: &str, axes: &Axes<'_>, curves: &[Curve]) -> DrawResult {
    let xr = padded_range(
        curves.iter().flat_map(|c| c.points.iter().map(|p| p.0)),
        1.0,
    );
    let y_range = axes.y_range.clone();
    let mut chart = ChartBuilder::on(area)
        .caption(title, (FONT, 20))
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(55)
        .build_cartesian_2d(xr, y_range)?;
    chart
        .configure_mesh()
        .x_desc(axes.x_desc)
        .y_desc(axes.y_desc)
        .label_style((FONT, 13))
        .axis_desc_style((FONT, 15))
        .draw()?;
    for c in curves {
        let style = c.colour.stroke_width(2);
        let series = match c.dash {
            None => chart.draw_series(LineSeries::new(c.points.clone(), style))?,
            Some((on, off)) => {
                chart.draw_series(DashedLineSeries::new(c.points.clone(), on, off, style))?
            }
        };
        let dash = c.dash;
        series
            .label(c.label.as_str())
            .legend(move |(x, y)| match dash {
                None => DashedPathElement::new(vec![(x, y), (x + 24, y)], 24, 0, style),
                Some((on, off)) => {
                    DashedPathElement::new(vec![(x, y), (x + 24, y)], on.min(8), off, style)
                }
            });
        if axes.markers {
            let colour = c.colour;
            chart.draw_series(c.points.iter().map(|&p| Circle::new(p, 3, colour.filled())))?;
        }
    }
    crate::plot::legend(&mut chart, SeriesLabelPosition::UpperRight)?;
    Ok(())
}

fn check_points(points: &[StudyPoint]) -> Result<()> {
    if points.is_empty() {
        return Err(AnalysisError::NoData(
            "the list of study points is empty".into(),
        ));
    }
    for (i, p) in points.iter().enumerate() {
        let vals = [
            p.moisture_percent,
            p.fill_percent,
            p.rpm,
            p.tau_n,
            p.porosity_mean,
        ];
        let series = p.eps_s.iter().flat_map(|&(t, e)| [t, e]);
        if !vals
            .iter()
            .chain(&p.distribution)
            .copied()
            .chain(series)
            .all(f64::is_finite)
        {
            return Err(AnalysisError::InvalidParameter {
                name: "points",
                reason: format!("study point {i} ({}) has a non-finite value", p.geometry),
            });
        }
    }
    Ok(())
}

fn draw_panels(path: &Path, n: usize, draw: impl Fn(usize, &Area<'_>) -> DrawResult) -> Result<()> {
    render_png(path, figure_size(n), |root| {
        for (i, area) in root.split_evenly(panel_grid(n)).iter().enumerate().take(n) {
            draw(i, area)?;
        }
        Ok(())
    })
}

/// tau_N over rpm, one panel per fill level, a curve per geometry and
/// moisture: solid = dry, dashed = wet (a different dash per wet level).
/// Size [`figure_size`]`(fill levels)`.
pub fn plot_tau_n_vs_rpm(points: &[StudyPoint], path: &Path) -> Result<()> {
    check_points(points)?;
    let fills = distinct(points.iter().map(|p| p.fill_percent));
    let geoms = geometries(points);
    let (moistures, wet) = moisture_levels(points);
    draw_panels(path, fills.len(), |i, area| {
        let fill = fills[i];
        let mut curves = Vec::new();
        for (g, geom) in geoms.iter().enumerate() {
            for &m in &moistures {
                let sel = points.iter().filter(|p| {
                    &p.geometry == geom && same(p.fill_percent, fill) && same(p.moisture_percent, m)
                });
                let pts = curve_points(sel, |p| p.tau_n);
                if pts.is_empty() {
                    continue;
                }
                let dash = moisture_dash(&wet, m);
                curves.push(Curve {
                    label: format!("{geom}, {}", moisture_label(m)),
                    colour: PALETTE[g % PALETTE.len()],
                    dash,
                    points: pts,
                });
            }
        }
        let axes = Axes {
            x_desc: RPM_DESC,
            y_desc: "tau_N",
            y_range: 0.0..1.05,
            markers: true,
        };
        draw_line_panel(area, &format!("fill level {fill} %"), &axes, &curves)
    })
}

/// Time-averaged porosity over rpm, one panel per moisture level, a curve per
/// geometry (and per fill level, dashed by fill index, when the study has more
/// than one). Size [`figure_size`]`(moisture levels)`.
pub fn plot_porosity_vs_rpm(points: &[StudyPoint], path: &Path) -> Result<()> {
    check_points(points)?;
    let moistures = distinct(points.iter().map(|p| p.moisture_percent));
    let fills = distinct(points.iter().map(|p| p.fill_percent));
    let geoms = geometries(points);
    let y_range = padded_range(points.iter().map(|p| p.porosity_mean), 0.05);
    draw_panels(path, moistures.len(), |i, area| {
        let m = moistures[i];
        let mut curves = Vec::new();
        for (g, geom) in geoms.iter().enumerate() {
            for (f, &fill) in fills.iter().enumerate() {
                let sel = points.iter().filter(|p| {
                    &p.geometry == geom && same(p.fill_percent, fill) && same(p.moisture_percent, m)
                });
                let pts = curve_points(sel, |p| p.porosity_mean);
                if pts.is_empty() {
                    continue;
                }
                let (label, dash) = if fills.len() > 1 {
                    let dash = (f > 0).then(|| DASHES[(f - 1) % DASHES.len()]);
                    (format!("{geom}, fill {fill} %"), dash)
                } else {
                    (geom.clone(), None)
                };
                curves.push(Curve {
                    label,
                    colour: PALETTE[g % PALETTE.len()],
                    dash,
                    points: pts,
                });
            }
        }
        let title = format!("moisture: {}", moisture_label(m));
        let axes = Axes {
            x_desc: RPM_DESC,
            y_desc: "time-averaged porosity",
            y_range: y_range.clone(),
            markers: true,
        };
        draw_line_panel(area, &title, &axes, &curves)
    })
}

/// The mean particle porosity eps_s over normalised time t / T, one panel per operating
/// point (fill level and speed, in that order), a curve per geometry and moisture: colour =
/// geometry, solid = dry, dashed = wet (as in [`plot_tau_n_vs_rpm`]). Of several points with
/// the same geometry, moisture, fill and speed, the first with a series draws the curve. Size
/// [`figure_size`]`(operating points)`.
pub fn plot_eps_s_vs_time(points: &[StudyPoint], path: &Path) -> Result<()> {
    check_points(points)?;
    let fills = distinct(points.iter().map(|p| p.fill_percent));
    let rpms = distinct(points.iter().map(|p| p.rpm));
    let panels: Vec<(f64, f64)> = fills
        .iter()
        .flat_map(|&f| rpms.iter().map(move |&r| (f, r)))
        .filter(|&(f, r)| {
            points
                .iter()
                .any(|p| same(p.fill_percent, f) && same(p.rpm, r))
        })
        .collect();
    let geoms = geometries(points);
    let (moistures, wet) = moisture_levels(points);
    let y_range = padded_range(
        points.iter().flat_map(|p| p.eps_s.iter().map(|e| e.1)),
        0.05,
    );
    draw_panels(path, panels.len(), |i, area| {
        let (fill, rpm) = panels[i];
        let mut curves = Vec::new();
        for (g, geom) in geoms.iter().enumerate() {
            for &m in &moistures {
                let first = points.iter().find(|p| {
                    &p.geometry == geom
                        && same(p.moisture_percent, m)
                        && same(p.fill_percent, fill)
                        && same(p.rpm, rpm)
                        && !p.eps_s.is_empty()
                });
                let Some(p) = first else { continue };
                curves.push(Curve {
                    label: format!("{geom}, {}", moisture_label(m)),
                    colour: PALETTE[g % PALETTE.len()],
                    dash: moisture_dash(&wet, m),
                    points: p.eps_s.clone(),
                });
            }
        }
        let axes = Axes {
            x_desc: "t / T",
            y_desc: "eps_s",
            y_range: y_range.clone(),
            markers: false,
        };
        draw_line_panel(area, &format!("fill {fill} %, {rpm} rpm"), &axes, &curves)
    })
}

/// Porosity distribution bars, one panel per geometry; in each panel one bar
/// group per moisture level, averaging the distributions of that geometry and
/// moisture over fill levels and rpm. Size [`figure_size`]`(geometries)`.
pub fn plot_distribution_by_geometry(points: &[StudyPoint], path: &Path) -> Result<()> {
    check_points(points)?;
    let geoms = geometries(points);
    let moistures = distinct(points.iter().map(|p| p.moisture_percent));
    draw_panels(path, geoms.len(), |i, area| {
        let geom = &geoms[i];
        let mut groups = Vec::new();
        for (k, &m) in moistures.iter().enumerate() {
            let sel: Vec<&StudyPoint> = points
                .iter()
                .filter(|p| &p.geometry == geom && same(p.moisture_percent, m))
                .collect();
            if sel.is_empty() {
                continue;
            }
            let mut d = [0.0; DISTRIBUTION_BINS];
            for p in &sel {
                for (a, b) in d.iter_mut().zip(&p.distribution) {
                    *a += b / sel.len() as f64;
                }
            }
            groups.push((moisture_label(m), PALETTE[k % PALETTE.len()], d));
        }
        draw_distribution_panel(area, &format!("geometry {geom}"), &groups)
    })
}

/// File names written by [`study_plots`], in order.
pub const STUDY_PLOT_FILES: [&str; 4] = [
    "tau_n_vs_rpm.png",
    "porosity_vs_rpm.png",
    "porosity_distribution_by_geometry.png",
    "eps_s_vs_time.png",
];

/// Writes the four study-level plots of guide 5.5 into `dir` (created if missing) and
/// returns their paths: [`plot_tau_n_vs_rpm`], [`plot_porosity_vs_rpm`],
/// [`plot_distribution_by_geometry`] and [`plot_eps_s_vs_time`], named as in
/// [`STUDY_PLOT_FILES`].
pub fn study_plots(points: &[StudyPoint], dir: &Path) -> Result<Vec<PathBuf>> {
    check_points(points)?;
    std::fs::create_dir_all(dir).map_err(|source| AnalysisError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    let paths: Vec<PathBuf> = STUDY_PLOT_FILES.iter().map(|f| dir.join(f)).collect();
    plot_tau_n_vs_rpm(points, &paths[0])?;
    plot_porosity_vs_rpm(points, &paths[1])?;
    plot_distribution_by_geometry(points, &paths[2])?;
    plot_eps_s_vs_time(points, &paths[3])?;
    Ok(paths)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A fresh temporary directory for one test.
    pub(crate) fn temp_dir(name: &str) -> PathBuf {
        let d =
            std::env::temp_dir().join(format!("drumcal-analysis-{name}-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    /// Asserts that `path` is a decodable PNG of `size`.
    pub(crate) fn assert_png(path: &Path, size: (u32, u32)) {
        let meta = std::fs::metadata(path).unwrap();
        assert!(meta.len() > 1000, "{} is nearly empty", path.display());
        let img = image::open(path).unwrap();
        assert_eq!((img.width(), img.height()), size, "{}", path.display());
        // Not a blank canvas.
        let rgb = img.to_rgb8();
        assert!(rgb.pixels().any(|p| p.0 != [255, 255, 255]));
    }

    fn study() -> Vec<StudyPoint> {
        let mut v = Vec::new();
        for geom in ["A", "B"] {
            for m in [0.0, 20.0] {
                for fill in [15.0, 25.0, 35.0] {
                    for rpm in [5.0, 10.0, 20.0] {
                        let mut distribution = [0.0; DISTRIBUTION_BINS];
                        distribution[4] = 0.5 + rpm / 100.0;
                        distribution[9] = 0.5 - rpm / 100.0;
                        v.push(StudyPoint {
                            geometry: geom.into(),
                            moisture_percent: m,
                            fill_percent: fill,
                            rpm,
                            tau_n: 0.3 + 0.01 * rpm + if m > 0.0 { 0.05 } else { 0.0 },
                            porosity_mean: 0.45 + 0.002 * rpm + 0.001 * fill,
                            distribution,
                            eps_s: (0..200)
                                .map(|k| {
                                    let t = k as f64 / 100.0;
                                    let g = if geom == "A" { 0.0 } else { 0.05 };
                                    (t, 0.5 + g + 0.001 * rpm + 0.02 * (6.0 * t).sin())
                                })
                                .collect(),
                        });
                    }
                }
            }
        }
        v
    }

    #[test]
    fn eps_s_and_distribution_plots_are_pngs() {
        let dir = temp_dir("porosity-plots");
        let report = PorosityReport {
            times: (0..50).map(|i| i as f64 * 0.1).collect(),
            times_normalized: (0..50).map(|i| i as f64 * 0.05).collect(),
            eps_s: (0..50)
                .map(|i| 0.6 + 0.05 * (i as f64 * 0.3).sin())
                .collect(),
            mean_rev2: 0.61,
            distribution: [0.0, 0.0, 0.0, 0.1, 0.3, 0.4, 0.1, 0.05, 0.05, 0.0],
            window_start: 20,
            window_end: 40,
            cell_edge: 0.02,
        };
        let a = dir.join("eps_s.png");
        plot_eps_s(&report, &a).unwrap();
        assert_png(&a, EPS_S_SIZE);
        let b = dir.join("dist.png");
        plot_distribution(&report.distribution, &b).unwrap();
        assert_png(&b, DISTRIBUTION_SIZE);
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn study_plots_write_three_pngs_of_the_expected_size() {
        let dir = temp_dir("study").join("sub");
        let points = study();
        let paths = study_plots(&points, &dir).unwrap();
        assert_eq!(paths.len(), 4);
        assert_png(&paths[0], figure_size(3)); // 3 fill levels
        assert_png(&paths[1], figure_size(2)); // 2 moisture levels
        assert_png(&paths[2], figure_size(2)); // 2 geometries
        assert_png(&paths[3], figure_size(9)); // 3 fill levels x 3 speeds
        assert_eq!(figure_size(3), (2 * PANEL_SIZE.0, 2 * PANEL_SIZE.1));
        std::fs::remove_dir_all(dir.parent().unwrap()).ok();
    }

    /// Pixels of `img` in panel (`row`, `col`) of the figure's grid with colour `c`.
    fn panel_pixels(img: &image::RgbImage, row: u32, col: u32, c: RGBColor) -> usize {
        let (w, h) = PANEL_SIZE;
        (col * w..(col + 1) * w)
            .flat_map(|x| (row * h..(row + 1) * h).map(move |y| (x, y)))
            .filter(|&(x, y)| img.get_pixel(x, y).0 == [c.0, c.1, c.2])
            .count()
    }

    #[test]
    fn the_eps_s_figure_draws_a_curve_per_geometry_only_where_its_series_is() {
        // Two geometries at one fill level and two speeds: geometry A's series at both, B's
        // at 5 rpm only.
        let mut points: Vec<StudyPoint> = study()
            .into_iter()
            .filter(|p| is_dry(p.moisture_percent) && same(p.fill_percent, 15.0) && p.rpm < 15.0)
            .collect();
        for p in &mut points {
            if p.geometry == "B" && p.rpm > 5.0 {
                p.eps_s.clear();
            }
        }
        let dir = temp_dir("eps-s-study");
        let path = dir.join("eps_s_vs_time.png");
        plot_eps_s_vs_time(&points, &path).unwrap();
        assert_png(&path, figure_size(2));
        let img = image::open(&path).unwrap().to_rgb8();
        // Panels in order (fill 15 %, 5 rpm), (fill 15 %, 10 rpm); colours by geometry.
        let (a, b) = (PALETTE[0], PALETTE[1]);
        assert!(panel_pixels(&img, 0, 0, a) > 200, "A at 5 rpm");
        assert!(panel_pixels(&img, 0, 0, b) > 200, "B at 5 rpm");
        assert!(panel_pixels(&img, 0, 1, a) > 200, "A at 10 rpm");
        assert_eq!(panel_pixels(&img, 0, 1, b), 0, "no series, no curve");
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn study_plots_reject_empty_and_non_finite_input() {
        let dir = temp_dir("study-bad");
        assert!(matches!(
            study_plots(&[], &dir),
            Err(AnalysisError::NoData(_))
        ));
        let mut p = study();
        p[3].tau_n = f64::NAN;
        assert!(study_plots(&p, &dir).is_err());
        let mut p = study();
        p[5].eps_s[7].1 = f64::INFINITY;
        assert!(study_plots(&p, &dir).is_err());
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn grouping_helpers() {
        assert_eq!(panel_grid(1), (1, 1));
        assert_eq!(panel_grid(2), (1, 2));
        assert_eq!(panel_grid(5), (2, 3));
        assert_eq!(
            distinct([2.0, 1.0, 2.0 + 1e-12, 1.0].into_iter()),
            vec![1.0, 2.0]
        );
        let pts = study();
        let c = curve_points(pts.iter().filter(|p| p.geometry == "A"), |p| p.tau_n);
        assert_eq!(c.len(), 3);
        assert!((c[0].1 - (0.35 + 0.40) / 2.0).abs() < 1e-12);
    }
}
