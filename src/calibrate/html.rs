//! `report.html`: one self-contained page of a calibration for people who would rather look
//! than read (guide 4.3): the fitted parameters with their intervals, verdicts and at-bound
//! flags; measured vs simulated angles per plot and a parity plot, both standard deviations as
//! error bars; the objective's history; the model's score map; photos beside frames of the
//! fitted simulation, each with its fitted line; the run's method and end. Plots are inline
//! SVG and images PNG `data:` URIs, so the page references nothing outside itself.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use image::RgbImage;
use plotters::prelude::*;

use super::objective::Evaluation;
use super::point::KeptFrame;
use super::report::{Outcome, ReportError, mae_by_plot, search_end_words};
use super::uncertainty::{ScoreMap, Uncertainty, Verdict, at_bound_warnings};
use crate::config::calibration::{Calibration, Measurement, OperatingPoint};
use crate::plot::PlotError;
use crate::vision::DrumCircle;
use crate::vision::fit::ImageLine;

/// At most this many repose points show a photo beside a simulated frame.
pub const MAX_PHOTO_POINTS: usize = 3;

/// Widest image embedded, pixels (larger photos and frames are scaled down).
const MAX_IMAGE_PX: u32 = 400;

type DrawResult<'a> = Result<(), Box<dyn std::error::Error + 'a>>;

/// Colours of the plot groups, in order (a colour-blind-safe set).
const GROUP_COLOURS: [RGBColor; 8] = [
    RGBColor(0, 114, 178),
    RGBColor(213, 94, 0),
    RGBColor(0, 158, 115),
    RGBColor(204, 121, 167),
    RGBColor(230, 159, 0),
    RGBColor(86, 180, 233),
    RGBColor(120, 120, 120),
    RGBColor(240, 228, 66),
];

/// The page of `o`, a calibration of `cal`. The photos shown are read and measured now (a
/// photo that cannot be read is a note on the page, not an error).
pub fn report(cal: &Calibration, o: &Outcome) -> Result<String, ReportError> {
    let mut h = String::new();
    let title = format!("Calibration {}", esc(&cal.name));
    let _ = write!(
        h,
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n\
         <meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n\
         <title>{title}</title>\n<style>{STYLE}</style>\n</head>\n<body>\n<header>\n\
         <h1>{title}</h1>\n<p class=\"lead\">{}</p>\n</header>\n",
        lead(cal, o)
    );
    flags(&mut h, cal, o);
    parameters(&mut h, cal, o);
    angles(&mut h, cal, &o.best)?;
    parity(&mut h, cal, &o.best)?;
    history(&mut h, o)?;
    uncertainty(&mut h, o)?;
    photos(&mut h, cal, o);
    run(&mut h, cal, o);
    h.push_str("</body>\n</html>\n");
    Ok(h)
}

const STYLE: &str = "
body { font-family: sans-serif; margin: 0 auto; max-width: 1180px; padding: 0 24px 48px;
  color: #222; line-height: 1.45; }
h1 { margin-bottom: 4px; }
h2 { border-bottom: 2px solid #ccc; padding-bottom: 4px; margin-top: 36px; }
.lead { font-size: 1.1em; color: #444; margin-top: 0; }
table { border-collapse: collapse; margin: 12px 0; }
th, td { border: 1px solid #ccc; padding: 4px 10px; text-align: left; }
th { background: #f2f2f2; }
td.num { text-align: right; font-variant-numeric: tabular-nums; white-space: nowrap; }
.flag { border: 3px solid #c62828; background: #fdecea; padding: 10px 16px; margin: 16px 0;
  border-radius: 6px; }
.flag h2 { border: none; margin: 0 0 6px; color: #c62828; font-size: 1.2em; }
.flag.failed { border-color: #6a1b9a; background: #f3e5f5; }
td.bound { background: #fdecea; color: #c62828; font-weight: bold; }
.verdict { display: inline-block; padding: 1px 8px; border-radius: 10px; color: #fff;
  font-weight: bold; }
.verdict.determined { background: #2e7d32; }
.verdict.weak { background: #ef6c00; }
.verdict.undetermined { background: #c62828; }
.note { color: #555; font-style: italic; }
.plots { display: flex; flex-wrap: wrap; gap: 12px; }
figure { margin: 8px 0; }
figcaption { font-size: 0.9em; color: #444; max-width: 520px; }
svg { max-width: 100%; height: auto; }
.pair { display: flex; flex-wrap: wrap; gap: 16px; align-items: flex-start;
  border-top: 1px solid #eee; padding-top: 8px; }
.pair h3 { width: 100%; margin: 4px 0; }
.pair img { border: 1px solid #999; width: 320px; max-width: 100%; height: auto; }
.pair .missing { width: 320px; min-height: 120px; border: 1px dashed #999; padding: 12px; }
dl { display: grid; grid-template-columns: max-content auto; gap: 4px 16px; }
dt { font-weight: bold; }
dd { margin: 0; }
";

/// `text` with the characters that mean something in HTML escaped.
pub fn esc(text: &str) -> String {
    let mut s = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => s.push_str("&amp;"),
            '<' => s.push_str("&lt;"),
            '>' => s.push_str("&gt;"),
            '"' => s.push_str("&quot;"),
            '\'' => s.push_str("&#39;"),
            c => s.push(c),
        }
    }
    s
}

/// `v` with 4 significant digits, in scientific notation when very small or large.
fn sig(v: f64) -> String {
    let a = v.abs();
    if v == 0.0 || !v.is_finite() {
        return format!("{v}");
    }
    if (1e-3..1e4).contains(&a) {
        let d = (3 - a.log10().floor() as i32).max(0) as usize;
        format!("{v:.d$}")
    } else {
        format!("{v:.3e}")
    }
}

/// `v` in full (the fitted values carry 6 significant digits), in scientific notation when
/// very small or large ("0.517108", "1.08e-6").
fn exact(v: f64) -> String {
    if v == 0.0 || (1e-3..1e4).contains(&v.abs()) {
        v.to_string()
    } else {
        format!("{v:e}")
    }
}

/// An axis label: [`sig`] without trailing zeros ("0.1", "3.162e-4").
fn tick(v: f64) -> String {
    let s = sig(v);
    match s.split_once('e') {
        None if s.contains('.') => s.trim_end_matches('0').trim_end_matches('.').to_string(),
        None => s,
        Some((m, e)) if m.contains('.') => {
            format!("{}e{e}", m.trim_end_matches('0').trim_end_matches('.'))
        }
        Some(_) => s,
    }
}

fn opt_deg(x: Option<f64>) -> String {
    x.map_or("-".into(), |v| format!("{v:.2}"))
}

fn mean_sd(mean: Option<f64>, sd: Option<f64>) -> String {
    match (mean, sd) {
        (Some(m), Some(s)) => format!("{m:.2} ± {s:.2}"),
        (Some(m), None) => format!("{m:.2}"),
        _ => "failed".into(),
    }
}

/// The line under the title: material, fitted values, MAE.
fn lead(cal: &Calibration, o: &Outcome) -> String {
    let fitted: Vec<String> = cal
        .parameters
        .iter()
        .filter_map(|p| {
            let v = o.best.parameters.get(p.name())?;
            Some(format!("{} = {}", esc(p.name()), sig(*v)))
        })
        .collect();
    let mae = if o.best.errors.is_empty() {
        format!(
            "mean absolute error {} deg over {} operating points",
            opt_deg(o.best.mae_deg),
            cal.points.len()
        )
    } else {
        "no material fitted (see below)".to_string()
    };
    format!("{}: {}; {mae}.", esc(&cal.material.name), fitted.join(", "))
}

/// The boxes that must not be missed: fits at a bound, failed points.
fn flags(h: &mut String, cal: &Calibration, o: &Outcome) {
    if !o.at_bound.is_empty() {
        h.push_str(
            "<div class=\"flag at-bound\" id=\"at-bound\">\n<h2>&#9888; Fit at a bound of its \
             range</h2>\n<ul>\n",
        );
        for w in at_bound_warnings(cal, &o.at_bound) {
            let _ = writeln!(h, "<li>{}</li>", esc(&w));
        }
        h.push_str(
            "</ul>\n<p>The best value may lie outside the range searched: widen the range of \
             these parameters in <code>[parameters]</code> and calibrate again (stored \
             evaluations are reused).</p>\n</div>\n",
        );
    }
    if !o.best.errors.is_empty() {
        h.push_str(
            "<div class=\"flag failed\" id=\"failed\">\n<h2>No material fitted</h2>\n<p>The best \
             evaluation failed at these operating points:</p>\n<ul>\n",
        );
        for e in &o.best.errors {
            let _ = writeln!(h, "<li>{}</li>", esc(e));
        }
        h.push_str("</ul>\n</div>\n");
    }
}

fn verdict_badge(v: Verdict) -> String {
    format!("<span class=\"verdict {0}\">{0}</span>", v.name())
}

/// The fitted parameters with their ranges, intervals, verdicts and bounds.
fn parameters(h: &mut String, cal: &Calibration, o: &Outcome) {
    h.push_str(
        "<section id=\"parameters\">\n<h2>Fitted parameters</h2>\n<table>\n<tr><th>parameter\
         </th><th>fitted</th><th>range searched</th><th>values consistent with the data</th>\
         <th>the same, the others held</th><th>verdict</th><th>sensitivity probe</th><th>at a bound</th></tr>\n",
    );
    let u = o.uncertainty.as_ref();
    for (j, p) in cal.parameters.iter().enumerate() {
        let name = p.name();
        // As fitted (6 significant digits), and the range as given.
        let value = o
            .best
            .parameters
            .get(name)
            .map_or("-".into(), |v| exact(*v));
        let range = format!(
            "{} to {}{}",
            tick(p.min),
            tick(p.max),
            if p.log { " (log)" } else { "" }
        );
        let interval = u
            .and_then(|u| u.intervals.get(name))
            .map_or("-".into(), |i| format!("{} to {}", sig(i.low), sig(i.high)));
        let held = u
            .and_then(|u| u.intervals_given_others.get(name))
            .map_or("-".into(), |i| format!("{} to {}", sig(i.low), sig(i.high)));
        let verdict = u
            .and_then(|u| u.identifiability.get(name))
            .map_or("-".into(), |v| verdict_badge(*v));
        let probe = o
            .sensitivity
            .as_ref()
            .and_then(|s| s.determined.get(j))
            .map_or("-".into(), |&d| {
                if d {
                    "moves an angle".to_string()
                } else {
                    "moves no angle beyond its noise".to_string()
                }
            });
        let bound = match o.at_bound.iter().find(|b| b.parameter == name) {
            Some(b) => format!(
                "<td class=\"bound\">at its {} ({}): widen the range</td>",
                esc(&b.bound),
                sig(b.limit)
            ),
            None => "<td>no</td>".into(),
        };
        let _ = writeln!(
            h,
            "<tr><td>{}</td><td class=\"num\">{value}</td><td>{range}</td><td>{interval}</td>\
             <td>{held}</td><td>{verdict}</td><td>{probe}</td>{bound}</tr>",
            esc(name)
        );
    }
    h.push_str("</table>\n");
    // What the probe found undetermined, and what would determine it (sensitivity.md).
    if let Some(s) = o.sensitivity.as_ref().filter(|s| !s.warnings.is_empty()) {
        h.push_str(
            "<div class=\"note\" id=\"sensitivity-warnings\"><p>The sensitivity probe \
             (sensitivity.md):</p><ul>\n",
        );
        for w in &s.warnings {
            let _ = writeln!(h, "<li>{}</li>", esc(w));
        }
        h.push_str("</ul></div>\n");
    }
    match u {
        Some(u) => {
            let _ = writeln!(
                h,
                "<p>Values consistent with the data: {}.</p>",
                esc(&u.definition),
            );
            correlation(h, cal, u);
        }
        None => {
            let searched = o.evaluations.iter().filter(|e| e.phase.in_search()).count();
            let _ = writeln!(
                h,
                "<p class=\"note\" id=\"no-model\">No model of the score was fitted: the {searched} \
                 evaluations of the search ({}) are too few for one, so there are no intervals, \
                 correlations or verdicts. {}</p>",
                esc(cal.solver.method.name()),
                if o.sensitivity.is_some() {
                    "The sensitivity probe (sensitivity.md) says which parameters move the angles."
                } else {
                    "Turn on <code>[solver] sensitivity</code> for a probe of which parameters \
                     move the angles."
                }
            );
        }
    }
    h.push_str("</section>\n");
}

/// The correlation matrix of the parameters over the region.
fn correlation(h: &mut String, cal: &Calibration, u: &Uncertainty) {
    if u.correlation.is_empty() {
        return;
    }
    let names: Vec<&str> = cal
        .parameters
        .iter()
        .map(|p| p.name())
        .filter(|n| u.correlation.contains_key(*n))
        .collect();
    h.push_str(
        "<h3>Correlation over the region</h3>\n<table class=\"correlation\">\n<tr><th></th>",
    );
    for n in &names {
        let _ = write!(h, "<th>{}</th>", esc(n));
    }
    h.push_str("</tr>\n");
    for a in &names {
        let _ = write!(h, "<tr><th>{}</th>", esc(a));
        for b in &names {
            let c = u.correlation.get(*a).and_then(|r| r.get(*b));
            let cell = match c {
                Some(c) => {
                    // Red for a positive trade-off, blue for a negative one, by strength.
                    let (r, g, bl) = if *c >= 0.0 {
                        (
                            255,
                            (255.0 * (1.0 - 0.6 * c)) as u8,
                            (255.0 * (1.0 - 0.6 * c)) as u8,
                        )
                    } else {
                        (
                            (255.0 * (1.0 + 0.6 * c)) as u8,
                            (255.0 * (1.0 + 0.6 * c)) as u8,
                            255,
                        )
                    };
                    format!(
                        "<td class=\"num\" style=\"background: rgb({r}, {g}, {bl})\">{c:.2}</td>"
                    )
                }
                None => "<td>-</td>".into(),
            };
            h.push_str(&cell);
        }
        h.push_str("</tr>\n");
    }
    h.push_str(
        "</table>\n<p class=\"note\">Near ±1: the two parameters trade off (one can make up \
         for the other); the data fix a combination of them, not each.</p>\n",
    );
}

/// Point indices by plot group, in the order of the groups' names.
fn groups(cal: &Calibration) -> BTreeMap<&str, Vec<usize>> {
    let mut g: BTreeMap<&str, Vec<usize>> = BTreeMap::new();
    for (i, p) in cal.points.iter().enumerate() {
        g.entry(p.plot.as_str()).or_default().push(i);
    }
    g
}

fn svg_error(label: &str) -> impl Fn(PlotError) -> ReportError + '_ {
    move |e| match e {
        PlotError::Draw { message, .. } => ReportError::Plot(PlotError::Draw {
            file: format!("report.html ({label})"),
            message,
        }),
        e => ReportError::Plot(e),
    }
}

/// Measured vs simulated angle over speed, a plot per group, and the table per point.
fn angles(h: &mut String, cal: &Calibration, best: &Evaluation) -> Result<(), ReportError> {
    h.push_str(
        "<section id=\"angles\">\n<h2>Measured and simulated angles</h2>\n<p>Per plot group, \
         over drum speed: the measured angle (black, ± its standard deviation over the photos) \
         and the simulated one of the best evaluation (red, ± its standard deviation over the \
         frames or passes), drawn side by side.</p>\n<div class=\"plots\">\n",
    );
    for (name, idx) in groups(cal) {
        let svg = angles_svg(cal, best, name, &idx).map_err(svg_error("angles"))?;
        // The plot's own caption names its group.
        let _ = writeln!(h, "<figure>{svg}</figure>");
    }
    h.push_str(
        "</div>\n<table>\n<tr><th>point</th><th>plot</th><th>rpm</th><th>measured (deg)</th>\
         <th>simulated (deg)</th><th>abs. error (deg)</th></tr>\n",
    );
    for (i, p) in cal.points.iter().enumerate() {
        let a = best.angles.get(i).copied().flatten();
        let sd = best.stds.get(i).copied().flatten();
        let _ = writeln!(
            h,
            "<tr><td>{}</td><td>{}</td><td class=\"num\">{}</td><td class=\"num\">{}</td>\
             <td class=\"num\">{}</td><td class=\"num\">{}</td></tr>",
            esc(&p.name),
            esc(&p.plot),
            p.rpm,
            mean_sd(Some(p.measured_mean_deg), p.measured_std_deg),
            mean_sd(a, sd),
            opt_deg(a.map(|a| (a - p.measured_mean_deg).abs()))
        );
    }
    h.push_str("</table>\n");
    let by_plot = mae_by_plot(cal, best);
    if by_plot.len() > 1 {
        h.push_str("<p>MAE per plot: ");
        let parts: Vec<String> = by_plot
            .iter()
            .map(|(k, v)| format!("{} {v:.2} deg", esc(k)))
            .collect();
        h.push_str(&parts.join("; "));
        h.push_str(".</p>\n");
    }
    h.push_str("</section>\n");
    Ok(())
}

fn angles_svg(
    cal: &Calibration,
    best: &Evaluation,
    name: &str,
    idx: &[usize],
) -> Result<String, PlotError> {
    let sim = |i: usize| {
        best.angles
            .get(i)
            .copied()
            .flatten()
            .map(|a| (a, best.stds.get(i).copied().flatten().unwrap_or(0.0)))
    };
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    let (mut rmin, mut rmax) = (f64::INFINITY, f64::NEG_INFINITY);
    for &i in idx {
        let p = &cal.points[i];
        let sd = p.measured_std_deg.unwrap_or(0.0);
        lo = lo.min(p.measured_mean_deg - sd);
        hi = hi.max(p.measured_mean_deg + sd);
        if let Some((a, s)) = sim(i) {
            lo = lo.min(a - s);
            hi = hi.max(a + s);
        }
        rmin = rmin.min(p.rpm);
        rmax = rmax.max(p.rpm);
    }
    let pad = ((hi - lo) * 0.15).max(1.0);
    let rpad = ((rmax - rmin) * 0.12).max(1.0);
    // Measured and simulated bars side by side at each speed.
    let dx = 0.25 * rpad;
    crate::plot::svg("angles", 460, 340, |root| -> DrawResult {
        let mut chart = ChartBuilder::on(&root)
            .caption(name, ("sans-serif", 17))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(50)
            .build_cartesian_2d((rmin - rpad)..(rmax + rpad), (lo - pad)..(hi + pad))?;
        chart
            .configure_mesh()
            .x_desc("drum speed (rpm)")
            .y_desc("angle (deg)")
            .label_style(("sans-serif", 13))
            .draw()?;
        chart
            .draw_series(idx.iter().map(|&i| {
                let p = &cal.points[i];
                let (m, s) = (p.measured_mean_deg, p.measured_std_deg.unwrap_or(0.0));
                ErrorBar::new_vertical(p.rpm - dx, m - s, m, m + s, BLACK.filled(), 8)
            }))?
            .label("measured ± std")
            .legend(|(x, y)| Circle::new((x + 10, y), 4, BLACK.filled()));
        let red = RGBColor(200, 30, 30);
        chart
            .draw_series(idx.iter().filter_map(|&i| {
                let (a, s) = sim(i)?;
                let x = cal.points[i].rpm + dx;
                Some(ErrorBar::new_vertical(x, a - s, a, a + s, red.filled(), 8))
            }))?
            .label("simulated ± std")
            .legend(move |(x, y)| Circle::new((x + 10, y), 4, red.filled()));
        crate::plot::legend(&mut chart, SeriesLabelPosition::UpperLeft)?;
        Ok(())
    })
}

/// Simulated against measured angle, one marker per point, with the 1:1 line.
fn parity(h: &mut String, cal: &Calibration, best: &Evaluation) -> Result<(), ReportError> {
    let svg = parity_svg(cal, best).map_err(svg_error("parity"))?;
    let failed = best.angles.iter().filter(|a| a.is_none()).count();
    let _ = writeln!(
        h,
        "<section id=\"parity\">\n<h2>Parity</h2>\n<figure>{svg}<figcaption>Simulated against \
         measured angle of each operating point (colour: its plot group), ± the standard \
         deviations of both; on the grey 1:1 line the simulation matches the measurement.{}\
         </figcaption></figure>\n</section>",
        if failed == 1 {
            " 1 point failed and is not drawn.".to_string()
        } else if failed > 1 {
            format!(" {failed} points failed and are not drawn.")
        } else {
            String::new()
        }
    );
    Ok(())
}

fn parity_svg(cal: &Calibration, best: &Evaluation) -> Result<String, PlotError> {
    let groups = groups(cal);
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for (i, p) in cal.points.iter().enumerate() {
        let sd = p.measured_std_deg.unwrap_or(0.0);
        lo = lo.min(p.measured_mean_deg - sd);
        hi = hi.max(p.measured_mean_deg + sd);
        if let Some(a) = best.angles.get(i).copied().flatten() {
            let s = best.stds.get(i).copied().flatten().unwrap_or(0.0);
            lo = lo.min(a - s);
            hi = hi.max(a + s);
        }
    }
    let pad = ((hi - lo) * 0.1).max(1.0);
    let (lo, hi) = (lo - pad, hi + pad);
    crate::plot::svg("parity", 520, 500, |root| -> DrawResult {
        let mut chart = ChartBuilder::on(&root)
            .margin(14)
            .x_label_area_size(42)
            .y_label_area_size(52)
            .build_cartesian_2d(lo..hi, lo..hi)?;
        chart
            .configure_mesh()
            .x_desc("measured angle (deg)")
            .y_desc("simulated angle (deg)")
            .label_style(("sans-serif", 13))
            .draw()?;
        chart
            .draw_series(LineSeries::new(
                vec![(lo, lo), (hi, hi)],
                RGBColor(150, 150, 150).stroke_width(2),
            ))?
            .label("1:1")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RGBColor(150, 150, 150)));
        for (g, (name, idx)) in groups.iter().enumerate() {
            let c = GROUP_COLOURS[g % GROUP_COLOURS.len()];
            let pts: Vec<(f64, f64, f64, f64)> = idx
                .iter()
                .filter_map(|&i| {
                    let p = &cal.points[i];
                    let a = best.angles.get(i).copied().flatten()?;
                    let s = best.stds.get(i).copied().flatten().unwrap_or(0.0);
                    Some((p.measured_mean_deg, p.measured_std_deg.unwrap_or(0.0), a, s))
                })
                .collect();
            chart.draw_series(
                pts.iter()
                    .map(|&(m, ms, a, _)| ErrorBar::new_horizontal(a, m - ms, m, m + ms, c, 6)),
            )?;
            chart.draw_series(
                pts.iter()
                    .map(|&(m, _, a, s)| ErrorBar::new_vertical(m, a - s, a, a + s, c, 6)),
            )?;
            chart
                .draw_series(
                    pts.iter()
                        .map(|&(m, _, a, _)| Circle::new((m, a), 5, c.filled())),
                )?
                .label(*name)
                .legend(move |(x, y)| Circle::new((x + 10, y), 5, c.filled()));
        }
        crate::plot::legend(&mut chart, SeriesLabelPosition::UpperLeft)?;
        Ok(())
    })
}

/// How an evaluation of `phase` is drawn in the history: colour and legend label.
fn phase_style(phase: super::objective::Phase) -> (RGBColor, String) {
    let name = format!("{phase:?}").to_lowercase();
    let colour = match name.as_str() {
        "design" => RGBColor(0, 114, 178),
        "solver" => RGBColor(30, 30, 30),
        "confirm" => RGBColor(0, 158, 115),
        "sensitivity" => RGBColor(230, 159, 0),
        _ => RGBColor(204, 121, 167),
    };
    let label = match name.as_str() {
        "design" => "initial design".to_string(),
        "solver" => "optimizer".to_string(),
        "confirm" => "confirmation (other beds)".to_string(),
        "sensitivity" => "sensitivity probe".to_string(),
        other => other.to_string(),
    };
    (colour, label)
}

/// The score of every evaluation by phase, the best so far, the reported best.
fn history(h: &mut String, o: &Outcome) -> Result<(), ReportError> {
    let svg = history_svg(o).map_err(svg_error("history"))?;
    let _ = writeln!(
        h,
        "<section id=\"history\">\n<h2>Objective history</h2>\n<figure>{svg}<figcaption>The \
         score (mean absolute error, deg, with penalties for failed points) of every evaluation \
         in order, coloured by what it was for (scores above the axis, penalized failures, are \
         drawn at its top); the red line is the best of the search so far, the red ring the \
         evaluation reported.</figcaption></figure>\n</section>"
    );
    Ok(())
}

fn history_svg(o: &Outcome) -> Result<String, PlotError> {
    let evals = &o.evaluations;
    let n = evals.iter().map(|e| e.index).max().unwrap_or(1).max(1) as f64;
    let top = evals.iter().map(|e| e.score_deg).fold(0.0, f64::max);
    // A penalized failure (90 deg) would flatten the rest: the axis stops a little above the
    // worst of the others, and higher scores sit at its top.
    let typical = evals
        .iter()
        .map(|e| e.score_deg)
        .filter(|&s| s < 45.0)
        .fold(0.0, f64::max);
    let ymax = if typical > 0.0 && top > 2.0 * typical {
        typical * 1.2 + 0.5
    } else {
        top * 1.1 + 0.5
    };
    let mut phases: Vec<String> = Vec::new();
    for e in evals {
        let (_, l) = phase_style(e.phase);
        if !phases.contains(&l) {
            phases.push(l);
        }
    }
    crate::plot::svg("history", 820, 420, |root| -> DrawResult {
        let mut chart = ChartBuilder::on(&root)
            .margin(14)
            .x_label_area_size(40)
            .y_label_area_size(55)
            .build_cartesian_2d(0.0..n + 1.0, 0.0..ymax)?;
        chart
            .configure_mesh()
            .x_desc("evaluation")
            // Whole evaluations only (a short run would repeat rounded labels).
            .x_labels((n as usize + 2).min(16))
            .x_label_formatter(&|x| {
                if (x - x.round()).abs() < 1e-6 {
                    format!("{x:.0}")
                } else {
                    String::new()
                }
            })
            .y_desc("score (deg)")
            .label_style(("sans-serif", 13))
            .draw()?;
        for label in &phases {
            let pts: Vec<(f64, f64, RGBColor)> = evals
                .iter()
                .filter(|e| &phase_style(e.phase).1 == label)
                .map(|e| {
                    let (c, _) = phase_style(e.phase);
                    (e.index as f64, e.score_deg.min(ymax), c)
                })
                .collect();
            let c = pts.first().map_or(BLACK, |p| p.2);
            chart
                .draw_series(
                    pts.iter()
                        .map(|&(x, y, c)| Circle::new((x, y), 4, c.filled())),
                )?
                .label(label.as_str())
                .legend(move |(x, y)| Circle::new((x + 10, y), 4, c.filled()));
        }
        // A step: the best so far changes only at an evaluation that beats it.
        let mut best = f64::INFINITY;
        let mut running: Vec<(f64, f64)> = Vec::new();
        for e in evals.iter().filter(|e| e.phase.in_search()) {
            let x = e.index as f64;
            if best.is_finite() {
                running.push((x, best.min(ymax)));
            }
            best = best.min(e.score_deg);
            running.push((x, best.min(ymax)));
        }
        let red = RGBColor(200, 30, 30);
        chart
            .draw_series(LineSeries::new(running, red.stroke_width(2)))?
            .label("best so far")
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], red.stroke_width(2)));
        let b = &o.best;
        chart.draw_series(std::iter::once(Circle::new(
            (b.index as f64, b.score_deg.min(ymax)),
            9,
            red.stroke_width(2),
        )))?;
        crate::plot::legend(&mut chart, SeriesLabelPosition::UpperRight)?;
        Ok(())
    })
}

/// The uncertainty picture: the model's score map with the region, or why there is none.
fn uncertainty(h: &mut String, o: &Outcome) -> Result<(), ReportError> {
    h.push_str("<section id=\"uncertainty\">\n<h2>How sure the fit is</h2>\n");
    match o
        .uncertainty
        .as_ref()
        .and_then(|u| u.map.as_ref().map(|m| (u, m)))
    {
        Some((u, map)) => match score_map_svg(map) {
            Some(svg) => {
                let svg = svg.map_err(svg_error("uncertainty"))?;
                let _ = writeln!(
                    h,
                    "<figure>{svg}<figcaption>The model's predicted score (deg) over {} and {}, \
                     the other parameters at their fitted values. White outline: the region \
                     consistent with the data ({}). Red cross: the fit; black rings: the \
                     evaluated points.</figcaption></figure>",
                    esc(&map.x),
                    esc(&map.y),
                    esc(&u.definition)
                );
            }
            None => {
                let _ = writeln!(
                    h,
                    "<p class=\"note\">The model's score map is malformed (grid of {} x {} values \
                     for {} x {} scores) and is not drawn.</p>",
                    map.x_values.len(),
                    map.y_values.len(),
                    map.score_deg.first().map_or(0, Vec::len),
                    map.score_deg.len()
                );
            }
        },
        None if o.uncertainty.is_some() => h.push_str(
            "<p class=\"note\">One parameter was fitted: there is no map over two; its \
             interval is in the table above.</p>\n",
        ),
        None => h.push_str(
            "<p class=\"note\">No model of the score, so no picture of the region consistent \
             with the data (see <a href=\"#no-model\">above</a>).</p>\n",
        ),
    }
    h.push_str("</section>\n");
    Ok(())
}

/// Cell edges of grid values `v` (already in plot coordinates): midpoints, the ends half a
/// step out.
fn edges(v: &[f64]) -> Vec<f64> {
    let n = v.len();
    let mut e = Vec::with_capacity(n + 1);
    e.push(v[0] - 0.5 * (v[1] - v[0]));
    for w in v.windows(2) {
        e.push(0.5 * (w[0] + w[1]));
    }
    e.push(v[n - 1] + 0.5 * (v[n - 1] - v[n - 2]));
    e
}

/// A colour for `t` in [0, 1]: dark blue (low score, good) to yellow (high).
fn scale_colour(t: f64) -> RGBColor {
    const STOPS: [(f64, f64, f64); 5] = [
        (68.0, 1.0, 84.0),
        (59.0, 82.0, 139.0),
        (33.0, 145.0, 140.0),
        (94.0, 201.0, 98.0),
        (253.0, 231.0, 37.0),
    ];
    let t = t.clamp(0.0, 1.0) * 4.0;
    let i = (t.floor() as usize).min(3);
    let f = t - i as f64;
    let (a, b) = (STOPS[i], STOPS[i + 1]);
    let mix = |x: f64, y: f64| (x + (y - x) * f).round() as u8;
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

/// The map as SVG, or `None` when its grid does not match its scores.
fn score_map_svg(m: &ScoreMap) -> Option<Result<String, PlotError>> {
    let (nx, ny) = (m.x_values.len(), m.y_values.len());
    let shaped = |g: &[Vec<f64>]| g.len() == ny && g.iter().all(|r| r.len() == nx);
    let within_shaped = m.within.len() == ny && m.within.iter().all(|r| r.len() == nx);
    if nx < 2 || ny < 2 || !shaped(&m.score_deg) || !within_shaped {
        return None;
    }
    let tx = move |v: f64| if m.log.0 { v.log10() } else { v };
    let ty = move |v: f64| if m.log.1 { v.log10() } else { v };
    let xs: Vec<f64> = m.x_values.iter().map(|&v| tx(v)).collect();
    let ys: Vec<f64> = m.y_values.iter().map(|&v| ty(v)).collect();
    if xs.iter().chain(&ys).any(|v| !v.is_finite()) {
        return None;
    }
    let (ex, ey) = (edges(&xs), edges(&ys));
    let flat = m
        .score_deg
        .iter()
        .flatten()
        .copied()
        .filter(|s| s.is_finite());
    let smin = flat.clone().fold(f64::INFINITY, f64::min);
    let smax = flat.fold(f64::NEG_INFINITY, f64::max);
    let span = (smax - smin).max(1e-9);
    let label_of = |log: bool| move |v: &f64| tick(if log { 10f64.powf(*v) } else { *v });
    let axis_name = |name: &str, log: bool| format!("{name}{}", if log { " (log)" } else { "" });
    Some(crate::plot::svg(
        "uncertainty",
        760,
        560,
        |root| -> DrawResult {
            let (main, bar) = root.split_horizontally(660);
            let mut chart = ChartBuilder::on(&main)
                .margin(14)
                .x_label_area_size(44)
                .y_label_area_size(70)
                .build_cartesian_2d(ex[0]..ex[nx], ey[0]..ey[ny])?;
            let fx = label_of(m.log.0);
            let fy = label_of(m.log.1);
            chart
                .configure_mesh()
                .disable_mesh()
                .x_desc(axis_name(&m.x, m.log.0))
                .y_desc(axis_name(&m.y, m.log.1))
                .x_label_formatter(&fx)
                .y_label_formatter(&fy)
                .label_style(("sans-serif", 13))
                .draw()?;
            let mut cells = Vec::with_capacity(nx * ny);
            for iy in 0..ny {
                for ix in 0..nx {
                    let s = m.score_deg[iy][ix];
                    let c = if s.is_finite() {
                        scale_colour((s - smin) / span)
                    } else {
                        RGBColor(200, 200, 200)
                    };
                    cells.push(Rectangle::new(
                        [(ex[ix], ey[iy]), (ex[ix + 1], ey[iy + 1])],
                        c.filled(),
                    ));
                }
            }
            chart.draw_series(cells)?;
            // The region's outline: every side of a cell in it that borders one outside.
            let inside = |ix: isize, iy: isize| {
                ix >= 0
                    && iy >= 0
                    && (ix as usize) < nx
                    && (iy as usize) < ny
                    && m.within[iy as usize][ix as usize]
            };
            let mut sides = Vec::new();
            for iy in 0..ny as isize {
                for ix in 0..nx as isize {
                    if !inside(ix, iy) {
                        continue;
                    }
                    let (x0, x1) = (ex[ix as usize], ex[ix as usize + 1]);
                    let (y0, y1) = (ey[iy as usize], ey[iy as usize + 1]);
                    if !inside(ix - 1, iy) {
                        sides.push(vec![(x0, y0), (x0, y1)]);
                    }
                    if !inside(ix + 1, iy) {
                        sides.push(vec![(x1, y0), (x1, y1)]);
                    }
                    if !inside(ix, iy - 1) {
                        sides.push(vec![(x0, y0), (x1, y0)]);
                    }
                    if !inside(ix, iy + 1) {
                        sides.push(vec![(x0, y1), (x1, y1)]);
                    }
                }
            }
            chart
                .draw_series(
                    sides
                        .into_iter()
                        .map(|s| PathElement::new(s, WHITE.stroke_width(3))),
                )?
                .label("consistent with the data")
                .legend(|(x, y)| {
                    Rectangle::new([(x, y - 5), (x + 18, y + 5)], WHITE.stroke_width(2))
                });
            let in_range =
                |(x, y): (f64, f64)| (ex[0]..=ex[nx]).contains(&x) && (ey[0]..=ey[ny]).contains(&y);
            chart
                .draw_series(
                    m.evaluated
                        .iter()
                        .map(|&(x, y)| (tx(x), ty(y)))
                        .filter(|&p| in_range(p))
                        .map(|p| Circle::new(p, 4, BLACK.stroke_width(2))),
                )?
                .label("evaluated")
                .legend(|(x, y)| Circle::new((x + 10, y), 4, BLACK.stroke_width(2)));
            let red = RGBColor(230, 20, 20);
            chart
                .draw_series(std::iter::once(Cross::new(
                    (tx(m.fitted.0), ty(m.fitted.1)),
                    8,
                    red.stroke_width(3),
                )))?
                .label("fit")
                .legend(move |(x, y)| Cross::new((x + 10, y), 5, red.stroke_width(3)));
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::UpperRight)
                .label_font(("sans-serif", 13))
                .background_style(RGBColor(235, 235, 235).mix(0.9))
                .border_style(BLACK)
                .draw()?;
            // The colour scale.
            let mut scale = ChartBuilder::on(&bar)
                .margin_top(14)
                .margin_bottom(58)
                .margin_right(8)
                .y_label_area_size(48)
                .caption("deg", ("sans-serif", 13))
                .build_cartesian_2d(0.0..1.0, smin..smin + span)?;
            scale
                .configure_mesh()
                .disable_mesh()
                .disable_x_axis()
                .y_label_formatter(&|v| format!("{v:.2}"))
                .label_style(("sans-serif", 12))
                .draw()?;
            let steps = 40;
            scale.draw_series((0..steps).map(|k| {
                let a = smin + span * k as f64 / steps as f64;
                let b = smin + span * (k + 1) as f64 / steps as f64;
                Rectangle::new(
                    [(0.0, a), (1.0, b)],
                    scale_colour((k as f64 + 0.5) / steps as f64).filled(),
                )
            }))?;
            Ok(())
        },
    ))
}

/// The repose points whose photo and frame are shown: those with photos first, in order.
fn photo_points(cal: &Calibration) -> Vec<usize> {
    let repose: Vec<usize> = (0..cal.points.len())
        .filter(|&i| cal.points[i].kind == Measurement::Repose)
        .collect();
    let mut chosen: Vec<usize> = repose
        .iter()
        .copied()
        .filter(|&i| !cal.points[i].photo_files.is_empty())
        .collect();
    chosen.extend(
        repose
            .iter()
            .copied()
            .filter(|&i| cal.points[i].photo_files.is_empty()),
    );
    chosen.truncate(MAX_PHOTO_POINTS);
    chosen
}

/// `img` scaled down to at most [`MAX_IMAGE_PX`] wide, and the factor applied.
fn fit_width(img: RgbImage) -> (RgbImage, f64) {
    let (w, h) = img.dimensions();
    if w <= MAX_IMAGE_PX {
        return (img, 1.0);
    }
    let f = f64::from(MAX_IMAGE_PX) / f64::from(w);
    let nh = ((f64::from(h) * f).round() as u32).max(1);
    let small = image::imageops::resize(&img, MAX_IMAGE_PX, nh, image::imageops::Triangle);
    (small, f)
}

/// Draws the drum circle and the fitted line (3 px, the overlays' colours) on `img`, both
/// given in the pixels of an image `scale` times larger.
fn draw_fit(img: &mut RgbImage, circle: DrumCircle, line: ImageLine, scale: f64) {
    use crate::vision::overlay::{CIRCLE_COLOUR, LINE_COLOUR};
    use imageproc::drawing::{draw_hollow_circle_mut, draw_line_segment_mut};
    let c = DrumCircle {
        cx: circle.cx * scale,
        cy: circle.cy * scale,
        radius: circle.radius * scale,
    };
    let l = ImageLine {
        slope: line.slope,
        intercept: line.intercept * scale,
    };
    let centre = (c.cx.round() as i32, c.cy.round() as i32);
    draw_hollow_circle_mut(img, centre, c.radius.round() as i32, CIRCLE_COLOUR);
    if let Some((a, b)) = l.chord(&c) {
        let n = (1.0 + l.slope * l.slope).sqrt();
        for off in [-1.0, 0.0, 1.0] {
            let (ox, oy) = (-l.slope / n * off, 1.0 / n * off);
            draw_line_segment_mut(
                img,
                ((a.0 + ox) as f32, (a.1 + oy) as f32),
                ((b.0 + ox) as f32, (b.1 + oy) as f32),
                LINE_COLOUR,
            );
        }
    }
}

/// `img` as a PNG `data:` URI.
pub fn png_data_uri(img: &RgbImage) -> String {
    let mut png = std::io::Cursor::new(Vec::new());
    // Encoding an RGB buffer in memory cannot fail.
    img.write_to(&mut png, image::ImageFormat::Png)
        .expect("PNG encoding in memory");
    format!("data:image/png;base64,{}", base64::encode(png.get_ref()))
}

/// `img` with its fitted line, scaled for the page, as an `<img>`.
fn img_with_fit(img: RgbImage, circle: DrumCircle, line: ImageLine, alt: &str) -> String {
    let (mut small, f) = fit_width(img);
    draw_fit(&mut small, circle, line, f);
    format!(
        "<img src=\"{}\" width=\"{}\" height=\"{}\" alt=\"{}\">",
        png_data_uri(&small),
        small.width(),
        small.height(),
        esc(alt)
    )
}

/// A point's first photo, read and measured now as its manifest's photos were: the `<img>`
/// with its line and the caption, or a note why there is none.
fn photo_of(p: &OperatingPoint) -> Result<(String, String), String> {
    let (Some(path), Some(opts)) = (p.photo_files.first(), p.photo_options) else {
        return Err(
            "No photo: this point's angle was given in the calibration file (or its manifest), \
             not measured from photos."
                .into(),
        );
    };
    let shown = path.file_name().map_or_else(
        || path.display().to_string(),
        |n| n.to_string_lossy().into(),
    );
    let grey = crate::vision::load_grey_limited(path, opts.photo.max_megapixels)
        .map_err(|e| format!("The photo {shown} could not be read: {e}."))?;
    let m = crate::vision::measure_repose_image(&grey, &opts)
        .map_err(|e| format!("The photo {shown} could not be measured: {e}."))?;
    let rgb = image::DynamicImage::ImageLuma8(grey).into_rgb8();
    let img = img_with_fit(rgb, m.circle, m.line, &format!("photo {shown}"));
    let caption = format!(
        "Photo {} (the first of {}), measured now: {:.2} deg. The point's measured mean: {}.",
        esc(&shown),
        p.photo_files.len(),
        m.angle_deg,
        mean_sd(Some(p.measured_mean_deg), p.measured_std_deg)
    );
    Ok((img, caption))
}

fn frame_of(f: &KeptFrame, best: &Evaluation, i: usize) -> (String, String) {
    let rgb = image::DynamicImage::ImageLuma8(f.image.clone()).into_rgb8();
    let img = img_with_fit(
        rgb,
        f.circle,
        f.line,
        &format!("simulated frame of evaluation {}", best.index),
    );
    let caption = format!(
        "Simulated frame at t = {:.2} s of evaluation {} (its last measured frame): {:.2} deg. \
         Mean over its frames: {}.",
        f.time_s,
        best.index,
        f.angle_deg,
        mean_sd(
            best.angles.get(i).copied().flatten(),
            best.stds.get(i).copied().flatten()
        )
    );
    (img, caption)
}

/// Photos beside frames of the fitted simulation, each with its line.
fn photos(h: &mut String, cal: &Calibration, o: &Outcome) {
    let chosen = photo_points(cal);
    h.push_str(
        "<section id=\"photos\">\n<h2>Photos and simulated frames</h2>\n<p>For up to \
         three repose points: a photo with the line the photo pipeline fits to its surface \
         (green; blue: the drum circle), beside a frame rendered from the best evaluation's \
         simulation of the point with the line fitted to it the same way.</p>\n",
    );
    if chosen.is_empty() {
        h.push_str("<p class=\"note\">No repose point: nothing to show.</p>\n");
    }
    for i in chosen {
        let p = &cal.points[i];
        let _ = writeln!(
            h,
            "<div class=\"pair\">\n<h3>{} ({} rpm)</h3>",
            esc(&p.name),
            p.rpm
        );
        let photo = photo_of(p);
        let alone = if photo.is_ok() {
            " The photo is shown alone."
        } else {
            ""
        };
        match photo {
            Ok((img, caption)) => {
                let _ = writeln!(
                    h,
                    "<figure class=\"photo\">{img}<figcaption>{caption}</figcaption></figure>"
                );
            }
            Err(note) => {
                let _ = writeln!(
                    h,
                    "<div class=\"missing\"><p class=\"note\">{}</p></div>",
                    esc(&note)
                );
            }
        }
        match o.frames.get(i).and_then(Option::as_ref) {
            Some(f) => {
                let (img, caption) = frame_of(f, &o.best, i);
                let _ = writeln!(
                    h,
                    "<figure class=\"frame\">{img}<figcaption>{caption}</figcaption></figure>"
                );
            }
            None => {
                let _ = writeln!(
                    h,
                    "<div class=\"missing no-frame\"><p class=\"note\">No stored frame of \
                     evaluation {} at this point: its store entry was written before frames \
                     were kept (an older store).{alone} A calibration that simulates the point \
                     again stores one.</p></div>",
                    o.best.index
                );
            }
        }
        h.push_str("</div>\n");
    }
    h.push_str("</section>\n");
}

/// Seconds for a person: "42 s", "12 min 5 s", "2 h 3 min".
fn duration(s: f64) -> String {
    let t = s.round() as u64;
    match t {
        0..60 => format!("{s:.1} s"),
        60..3600 => format!("{} min {} s", t / 60, t % 60),
        _ => format!("{} h {} min", t / 3600, (t % 3600) / 60),
    }
}

/// The method and the run: evaluations by phase, wall time, how the search ended.
fn run(h: &mut String, cal: &Calibration, o: &Outcome) {
    let mut by_phase: BTreeMap<String, usize> = BTreeMap::new();
    for e in &o.evaluations {
        *by_phase.entry(phase_style(e.phase).1).or_default() += 1;
    }
    let phases: Vec<String> = by_phase.iter().map(|(k, n)| format!("{n} {k}")).collect();
    let reused = o.evaluations.iter().filter(|e| e.reused).count();
    let searched = o.evaluations.iter().filter(|e| e.phase.in_search()).count();
    let _ = writeln!(
        h,
        "<section id=\"run\">\n<h2>The run</h2>\n<dl>\n\
         <dt>calibration</dt><dd>{} ({})</dd>\n\
         <dt>material</dt><dd>{}</dd>\n\
         <dt>method</dt><dd>{}</dd>\n\
         <dt>evaluations</dt><dd>{} ({}); {} computed, {} from the store; budget {}</dd>\n\
         <dt>wall time</dt><dd>{}</dd>\n\
         <dt>the search's end</dt><dd>after {searched} evaluations: {}</dd>\n\
         <dt>reported</dt><dd>evaluation {}{}</dd>\n\
         <dt>operating points</dt><dd>{}</dd>\n\
         </dl>\n</section>",
        esc(&cal.name),
        esc(&cal.file.display().to_string()),
        esc(&cal.material.name),
        esc(cal.solver.method.name()),
        o.evaluations.len(),
        phases.join(", "),
        o.evaluations.len() - reused,
        reused,
        cal.solver.evaluations,
        duration(o.wall_s),
        esc(&search_end_words(cal, &o.stopped)),
        o.best.index,
        match &o.confirmation {
            Some(c) => format!(
                ", chosen by the confirmation on {} beds (its angles averaged over them)",
                c.seeds.len()
            ),
            None => String::new(),
        },
        cal.points.len()
    );
}

/// Reads a PNG `data:` URI's image back (tests, and a check of a written page).
pub fn decode_data_uri(uri: &str) -> Option<image::DynamicImage> {
    let b64 = uri.strip_prefix("data:image/png;base64,")?;
    let bytes = base64::decode(b64).ok()?;
    image::load_from_memory_with_format(&bytes, image::ImageFormat::Png).ok()
}

/// Whether a page references nothing outside itself and its tags nest: every `<img>` a
/// `data:` URI, no `http:`, `https:` or `file:` reference, no external script or style sheet,
/// and every element opened is closed in order (void elements and `/>` excepted). The
/// problems, one line each (empty: none).
pub fn check_page(html: &str) -> Vec<String> {
    let mut problems = Vec::new();
    let lower = html.to_ascii_lowercase();
    for bad in [
        "http:", "https:", "file:", "<script", "<link", "@import", "url(",
    ] {
        if lower.contains(bad) {
            problems.push(format!("references {bad:?}"));
        }
    }
    const VOID: [&str; 8] = ["img", "meta", "br", "hr", "input", "link", "source", "wbr"];
    let mut stack: Vec<String> = Vec::new();
    let mut rest = html;
    while let Some(start) = rest.find('<') {
        rest = &rest[start..];
        if let Some(after) = rest.strip_prefix("<!--") {
            rest = after.find("-->").map_or("", |e| &after[e + 3..]);
            continue;
        }
        let Some(end) = rest.find('>') else {
            problems.push("a tag is not closed by '>'".into());
            break;
        };
        let tag = &rest[1..end];
        rest = &rest[end + 1..];
        if tag.starts_with('!') || tag.starts_with('?') {
            continue;
        }
        let closing = tag.starts_with('/');
        let name: String = tag
            .trim_start_matches('/')
            .chars()
            .take_while(|c| c.is_ascii_alphanumeric() || *c == '-' || *c == ':')
            .collect::<String>()
            .to_ascii_lowercase();
        if name.is_empty() {
            problems.push(format!(
                "a stray '<' before {:?}",
                &tag[..tag.len().min(20)]
            ));
            continue;
        }
        if name == "img" {
            let src = tag
                .split("src=\"")
                .nth(1)
                .and_then(|s| s.split('"').next())
                .unwrap_or("");
            if !src.starts_with("data:image/") {
                problems.push(format!(
                    "an <img> whose src is not a data: URI: {:?}",
                    &src[..src.len().min(40)]
                ));
            }
        }
        if closing {
            match stack.pop() {
                Some(open) if open == name => {}
                Some(open) => {
                    problems.push(format!("</{name}> closes <{open}>"));
                    break;
                }
                None => {
                    problems.push(format!("</{name}> closes nothing"));
                    break;
                }
            }
        } else if !tag.ends_with('/') && !VOID.contains(&name.as_str()) {
            stack.push(name);
        }
    }
    if !stack.is_empty() {
        problems.push(format!("not closed: {stack:?}"));
    }
    problems
}

/// The `data:` URIs of a page's `<img>` elements and of images inside its SVG.
pub fn data_uris(html: &str) -> Vec<&str> {
    html.match_indices("data:image/")
        .map(|(i, _)| {
            let tail = &html[i..];
            &tail[..tail.find(['"', '\'']).unwrap_or(tail.len())]
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    use crate::calibrate::objective::Phase;
    use crate::calibrate::report::SearchEnd;
    use crate::calibrate::uncertainty::{AtBound, Interval};
    use crate::vision::overlay::LINE_COLOUR;
    use crate::vision::synthetic::{BedSurface, DrumScene, Effects, bed_photo};

    /// Three points in two plot groups (one with a name full of HTML), two parameters.
    fn calibration() -> Calibration {
        let point = |name: &str, plot: &str, rpm: f64, mean: f64| {
            format!(
                "[[experiment]]\nname = {name:?}\nplot = {plot:?}\ndrum = {{ configuration = \
                 \"0L+0I\", diameter_m = 0.2, length_m = 0.05 }}\nfill = 0.15\nrpm = {rpm}\n\
                 measured = {{ mean_deg = {mean}, std_deg = 0.8 }}\n"
            )
        };
        let text = format!(
            "name = \"t\"\nmaterial = \"dry\"\n{}{}{}[parameters]\nsliding_friction_pp = {{ min \
             = 0.1, max = 0.8 }}\nrolling_friction_pp = {{ min = 1e-6, max = 3e-4 }}\n",
            point("slow", "A", 10.0, 30.0),
            point("fast", "A", 20.0, 33.0),
            point("q <b> & \"x\"", "B <i>", 10.0, 28.0)
        );
        let f: crate::config::calibration::CalibrationFile =
            crate::config::parse_toml(&text, "<test>").unwrap();
        f.resolve(Path::new("t.toml")).unwrap()
    }

    fn eval(index: usize, phase: Phase, score: f64) -> Evaluation {
        Evaluation {
            index,
            phase,
            unit: vec![0.4, 0.01],
            parameters: BTreeMap::from([
                ("sliding_friction_pp".into(), 0.38),
                ("rolling_friction_pp".into(), 1.08e-6),
            ]),
            angles: vec![Some(30.4), Some(32.1), None],
            stderrs: Vec::new(),
            stds: vec![Some(0.9), Some(1.1), None],
            samples: vec![10, 10, 0],
            score_deg: score,
            mae_deg: Some(score),
            reused: false,
            wall_s: 1.0,
            errors: vec![],
            bed_seed: None,
        }
    }

    /// A drum photo with a bed at `angle` degrees, and its circle and line.
    fn photo(angle: f64) -> (RgbImage, DrumCircle, ImageLine) {
        let scene = DrumScene::centred(240, 240);
        let surface = BedSurface {
            angle_deg: angle,
            ..Default::default()
        };
        let (img, truth) = bed_photo(&scene, &surface, &Effects::default(), 5);
        (img, truth.circle, truth.line)
    }

    fn map() -> ScoreMap {
        let xs: Vec<f64> = (0..6).map(|i| 0.1 + 0.14 * i as f64).collect();
        let ys: Vec<f64> = (0..5).map(|j| 1e-6 * 4f64.powi(j)).collect();
        let score: Vec<Vec<f64>> = ys
            .iter()
            .map(|y| {
                xs.iter()
                    .map(|x| (x - 0.38).powi(2) * 20.0 + y.log10().abs() * 0.1)
                    .collect()
            })
            .collect();
        let within = score
            .iter()
            .map(|r| r.iter().map(|s| *s < 0.8).collect())
            .collect();
        ScoreMap {
            x: "sliding_friction_pp".into(),
            y: "rolling_friction_pp".into(),
            x_values: xs,
            y_values: ys,
            log: (false, true),
            score_deg: score,
            within,
            fitted: (0.38, 1.08e-6),
            evaluated: vec![(0.2, 2e-6), (0.5, 5e-5), (0.38, 1.08e-6)],
        }
    }

    fn outcome(cal: &Calibration) -> Outcome {
        let best = eval(3, Phase::Solver, 0.4);
        let (img, circle, line) = photo(31.0);
        let frame = KeptFrame {
            image: image::DynamicImage::ImageRgb8(img).into_luma8(),
            circle,
            line,
            angle_deg: 31.0,
            time_s: 2.4,
        };
        let names = ["sliding_friction_pp", "rolling_friction_pp"];
        Outcome {
            name: cal.name.clone(),
            best: best.clone(),
            evaluations: vec![
                eval(1, Phase::Design, 2.0),
                eval(2, Phase::Design, 90.0),
                best,
                eval(4, Phase::Solver, 0.9),
                eval(5, Phase::Sensitivity, 0.7),
            ],
            sensitivity: None,
            confirmation: None,
            stopped: SearchEnd::Budget,
            wall_s: 125.0,
            files: Vec::new(),
            at_bound: vec![AtBound {
                parameter: "rolling_friction_pp".into(),
                bound: "min".into(),
                value: 1.08e-6,
                limit: 1e-6,
            }],
            uncertainty: Some(Uncertainty {
                intervals: BTreeMap::from([
                    (
                        names[0].into(),
                        Interval {
                            low: 0.3,
                            high: 0.45,
                        },
                    ),
                    (
                        names[1].into(),
                        Interval {
                            low: 1e-6,
                            high: 2e-4,
                        },
                    ),
                ]),
                correlation: names
                    .iter()
                    .map(|a| {
                        let row = names
                            .iter()
                            .map(|b| (b.to_string(), if a == b { 1.0 } else { -0.72 }))
                            .collect();
                        (a.to_string(), row)
                    })
                    .collect(),
                intervals_given_others: BTreeMap::from([
                    (
                        names[0].into(),
                        Interval {
                            low: 0.35,
                            high: 0.42,
                        },
                    ),
                    (
                        names[1].into(),
                        Interval {
                            low: 1e-6,
                            high: 1e-4,
                        },
                    ),
                ]),
                identifiability: BTreeMap::from([
                    (names[0].into(), Verdict::Determined),
                    (names[1].into(), Verdict::Undetermined),
                ]),
                misfit_margin: 4.605,
                best_misfit: 3.1,
                best_predicted_deg: 0.45,
                definition: "the parameters whose predicted score is within the noise of the \
                             best"
                    .into(),
                map: Some(map()),
            }),
            frames: vec![Some(frame), None, None],
        }
    }

    /// Gives `p` a photo of a bed at 28 degrees in `dir`, measured at report time as a
    /// manifest's photos would be.
    fn with_photo(p: &mut OperatingPoint, dir: &Path) {
        let (img, circle, _) = photo(28.0);
        let file = dir.join("photo_000.png");
        img.save(&file).unwrap();
        let mut opts = crate::vision::ReposeOptions::default();
        opts.photo.drum = Some(circle);
        p.photo_files = vec![file];
        p.photo_options = Some(opts);
    }

    /// Pixels of `img` in the fitted line's colour.
    fn line_pixels(img: &image::DynamicImage) -> usize {
        img.to_rgb8()
            .pixels()
            .filter(|p| **p == LINE_COLOUR)
            .count()
    }

    #[test]
    fn a_report_shows_every_section_embeds_its_images_and_flags_a_fit_at_a_bound() {
        let dir = tempfile::tempdir().unwrap();
        let mut cal = calibration();
        with_photo(&mut cal.points[0], dir.path());
        let mut o = outcome(&cal);
        o.sensitivity = Some(crate::calibrate::report::Sensitivity {
            rows: Vec::new(),
            noise_deg: Vec::new(),
            determined: vec![true, false],
            warnings: vec!["rolling_friction_pp: closest is B <i> (+0.50 deg)".into()],
        });
        let html = report(&cal, &o).unwrap();
        // DRUMCAL_REPORT_SAMPLE=PATH keeps the page, to look at it in a browser
        // (scripts/render_report.sh PATH OUT.png).
        if let Some(keep) = std::env::var_os("DRUMCAL_REPORT_SAMPLE") {
            std::fs::write(keep, &html).unwrap();
        }

        assert_eq!(check_page(&html), Vec::<String>::new());
        for id in [
            "parameters",
            "angles",
            "parity",
            "history",
            "uncertainty",
            "photos",
            "run",
            "at-bound",
        ] {
            assert!(html.contains(&format!("id=\"{id}\"")), "section {id}");
        }
        // Two angle plots (groups A and B), parity, history, the map: inline SVG.
        assert_eq!(html.matches("<svg ").count(), 5);
        // The at-bound flag names the parameter and says what to do; the table marks it.
        let flag = &html[html.find("id=\"at-bound\"").unwrap()..];
        let flag = &flag[..flag.find("</div>").unwrap()];
        assert!(
            flag.contains("rolling_friction_pp") && flag.contains("widen"),
            "{flag}"
        );
        assert!(html.contains("<td class=\"bound\">at its min (1.000e-6): widen the range"));
        // Verdicts and intervals of the uncertainty.
        assert!(html.contains("<span class=\"verdict undetermined\">undetermined</span>"));
        assert!(html.contains("0.3000 to 0.4500"));
        assert!(html.contains("<td class=\"num\">1.08e-6</td><td>1e-6 to 3e-4 (log)</td>"));
        assert!(html.contains("-0.72"));
        // The probe's warning, with what would determine the parameter, below the table.
        let warn = &html[html.find("id=\"sensitivity-warnings\"").expect("warnings")..];
        assert!(
            warn[..warn.find("</div>").unwrap()]
                .contains("<li>rolling_friction_pp: closest is B &lt;i&gt; (+0.50 deg)</li>"),
            "{warn}"
        );
        assert!(html.contains("<td>moves no angle beyond its noise</td>"));
        // Names are escaped, never markup.
        assert!(html.contains("q &lt;b&gt; &amp; &quot;x&quot;"));
        assert!(!html.contains("<b>") && !html.contains("B <i>"));
        // The photo and the frame, each a PNG that decodes, each with its fitted line drawn.
        let uris = data_uris(&html);
        assert_eq!(uris.len(), 2, "photo and frame of the first point");
        for u in &uris {
            let img = decode_data_uri(u).expect("a PNG data: URI");
            assert_eq!(img.width(), 240);
            assert!(line_pixels(&img) > 100, "{} line pixels", line_pixels(&img));
        }
        let photo_caption = &html[html.find("Photo photo_000.png").expect("photo shown")..];
        let measured: f64 = photo_caption
            .strip_prefix("Photo photo_000.png (the first of 1), measured now: ")
            .and_then(|t| t.split(' ').next())
            .and_then(|t| t.parse().ok())
            .unwrap_or_else(|| panic!("{}", &photo_caption[..100]));
        assert!(
            (measured - 28.0).abs() < 0.5,
            "the photo's bed at 28 deg: {measured}"
        );
        // The other repose points: no photo (angle given), no stored frame: notes.
        assert_eq!(html.matches("class=\"missing no-frame\"").count(), 2);
        assert_eq!(html.matches("No photo: this point").count(), 2);
        // The history tells phases apart; the run section has the method and the end.
        for phase in ["initial design", "optimizer", "sensitivity probe"] {
            assert!(html.contains(phase), "{phase}");
        }
        assert!(html.contains("nelder-mead") && html.contains("its budget was spent"));
        assert!(html.contains("2 min 5 s"));
    }

    #[test]
    fn without_a_model_a_fit_at_a_bound_or_a_stored_frame_the_report_says_so() {
        let dir = tempfile::tempdir().unwrap();
        let mut cal = calibration();
        with_photo(&mut cal.points[0], dir.path());
        let mut o = outcome(&cal);
        o.at_bound.clear();
        o.uncertainty = None;
        o.frames = vec![None; 3];
        let html = report(&cal, &o).unwrap();
        assert_eq!(check_page(&html), Vec::<String>::new());
        assert!(!html.contains("id=\"at-bound\"") && !html.contains("class=\"bound\""));
        assert!(html.contains("id=\"no-model\""));
        assert!(html.contains("No model of the score was fitted: the 4 evaluations"));
        assert!(html.contains("no picture of the region"));
        assert_eq!(html.matches("<svg ").count(), 4, "no map");
        // An evaluation without stored frames (an older store): the photo alone, with a note.
        assert_eq!(data_uris(&html).len(), 1);
        assert_eq!(html.matches("class=\"missing no-frame\"").count(), 3);
        assert_eq!(html.matches("The photo is shown alone.").count(), 1);
    }

    #[test]
    fn the_page_check_finds_external_references_bad_images_and_bad_nesting() {
        let ok = "<!DOCTYPE html><html><body><p>a<br>b</p><svg><circle r=\"1\"/></svg>\
                  <img src=\"data:image/png;base64,AAAA\"></body></html>";
        assert_eq!(check_page(ok), Vec::<String>::new());
        for (bad, why) in [
            (
                "<html><body><img src=\"a.png\"></body></html>",
                "not a data: URI",
            ),
            (
                "<html><body><p><div></p></div></body></html>",
                "closes <div>",
            ),
            ("<html><body><section></body></html>", "closes <section>"),
            ("<html><body></body>", "not closed"),
            (
                "<html><img src=\"data:image/png;base64,A\"><a href=\"https://x\">x</a></html>",
                "https:",
            ),
            ("<html><script src=\"x.js\"></script></html>", "<script"),
        ] {
            let p = check_page(bad);
            assert!(p.iter().any(|m| m.contains(why)), "{bad}: {p:?}");
        }
        assert!(decode_data_uri("data:image/png;base64,AAAA").is_none());
    }
}
