//! `drumcal measure repose|discharge PHOTO... [--manifest FILE] [...]`

use std::path::PathBuf;

use clap::{Args, Subcommand, ValueEnum};

use super::{CliError, values};
use drumcal::config::experiment::ExperimentManifest;
use drumcal::render::FrameMeta;
use drumcal::vision::discharge::{
    DischargeOptions, Frame, frames_at_rate, frames_seen, measure_discharge_sequence,
};
use drumcal::vision::repose::{
    ReposeOptions, measure_repose_batch, measure_repose_batch_with_overlays,
};
use drumcal::vision::{
    CircleSource, DrumCircle, FitWindow, LifterGeometry, PhotoError, PhotoProblem, Polarity,
    expand_photo_paths,
};

/// Bed polarity flag.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum Bed {
    /// The bed is lighter than the background.
    Light,
    /// The bed is darker.
    Dark,
    /// Decide per photo.
    Auto,
}

impl From<Bed> for Polarity {
    fn from(b: Bed) -> Self {
        match b {
            Bed::Light => Polarity::Light,
            Bed::Dark => Polarity::Dark,
            Bed::Auto => Polarity::Auto,
        }
    }
}

/// Options shared by both measurements.
#[derive(Debug, Args)]
pub struct PhotoArgs {
    /// Photos or folders of photos (a folder means all images in it).
    pub photos: Vec<PathBuf>,
    /// Experiment manifest (TOML); flags override it.
    #[arg(long)]
    pub manifest: Option<PathBuf>,
    /// Drum centre in pixels, X,Y (with --drum-radius; absent: detect the rim).
    #[arg(long, requires = "drum_radius", allow_hyphen_values = true,
          value_parser = values::point("give the drum centre in pixels as X,Y, e.g. 960,540"))]
    pub drum_center: Option<(f64, f64)>,
    /// Drum inner radius in pixels.
    #[arg(long, requires = "drum_center", allow_hyphen_values = true,
          value_parser = values::positive("give the drum's inner radius in pixels (> 0)"))]
    pub drum_radius: Option<f64>,
    /// Which is the bed.
    #[arg(long, value_enum)]
    pub bed: Option<Bed>,
    /// Print exactly one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
    /// Largest photo decoded, megapixels (default 100): a larger size in a photo's header is
    /// refused before decoding.
    #[arg(long, allow_negative_numbers = true)]
    pub max_megapixels: Option<f64>,
}

/// Arguments of `discharge` besides the photos.
#[derive(Debug, Args)]
pub struct DischargeArgs {
    /// Photos and shared options.
    #[command(flatten)]
    pub photo: PhotoArgs,
    /// Drum speed, rpm (overrides the manifest).
    #[arg(long, allow_hyphen_values = true,
          value_parser = values::positive("give the drum speed in rpm (> 0)"))]
    pub rpm: Option<f64>,
    /// Angle of lifter 1 at t = 0, degrees (overrides the manifest).
    #[arg(long, allow_hyphen_values = true,
          value_parser = values::within(-360.0, 360.0, "give an angle in degrees, -360 to 360"))]
    pub phase_deg: Option<f64>,
    /// Frame rate, Hz: frame i at i / rate (overrides the manifest).
    #[arg(long, allow_hyphen_values = true,
          value_parser = values::positive("give the frame rate in Hz (> 0)"))]
    pub frame_rate: Option<f64>,
    /// Drum configuration nL+mI, e.g. 10L+0I: n lifters evenly spaced with legs of 0.2 of
    /// the radius, as the study's drums (required without a manifest; overrides it).
    #[arg(long)]
    pub configuration: Option<String>,
    /// Inner drum diameter, m, with --configuration (default: the manifest's, else 0.5, the
    /// study's drum).
    #[arg(long, requires = "configuration", allow_hyphen_values = true,
          value_parser = values::positive("give the inner drum diameter in metres (> 0)"))]
    pub diameter: Option<f64>,
}

/// The measurements.
#[derive(Debug, Subcommand)]
pub enum MeasureCommand {
    /// Dynamic angle of repose of the bed in plain-drum photos.
    Repose {
        /// Photos and shared options.
        #[command(flatten)]
        photo: PhotoArgs,
        /// Write each photo with its detected boundary and fitted line into this folder.
        #[arg(long)]
        overlay: Option<PathBuf>,
        /// Fit the line over the columns |x - cx| <= W R only (W a fraction of the drum
        /// radius, e.g. 0.2: the central D/5 of drum testers); default: the whole chord
        /// (overrides the manifest's window).
        #[arg(long, allow_hyphen_values = true,
              value_parser = values::above_up_to(0.0, 1.0, "give the central window's half-width as a fraction of the drum radius, 0 < W <= 1 (e.g. 0.2), or leave it out for the whole chord"))]
        window: Option<f64>,
    },
    /// Final discharge angle of the lifters in a photo sequence.
    Discharge(DischargeArgs),
}

fn bad(e: impl Into<anyhow::Error>) -> CliError {
    CliError::BadInput(e.into())
}

fn manifest(a: &PhotoArgs) -> Result<Option<ExperimentManifest>, CliError> {
    a.manifest
        .as_deref()
        .map(ExperimentManifest::load)
        .transpose()
        .map_err(bad)
}

fn photos(a: &PhotoArgs, m: Option<&ExperimentManifest>) -> Result<Vec<PathBuf>, CliError> {
    let paths = if a.photos.is_empty() {
        match m {
            Some(m) => m.photo_paths().map_err(bad)?,
            None => {
                return Err(bad(anyhow::anyhow!(
                    "no photos: give photo files or folders, or --manifest"
                )));
            }
        }
    } else {
        expand_photo_paths(&a.photos).map_err(bad)?
    };
    if paths.is_empty() {
        let given: Vec<String> = a.photos.iter().map(|p| p.display().to_string()).collect();
        return Err(bad(anyhow::anyhow!(
            "no image files ({}) in {}",
            drumcal::vision::PHOTO_EXTENSIONS.join(", "),
            given.join(", ")
        )));
    }
    let from = match (a.photos.is_empty(), m) {
        (true, Some(m)) => format!(" (listed in the manifest {})", m.file.display()),
        _ => String::new(),
    };
    if let Some(p) = paths.iter().find(|p| !p.exists()) {
        return Err(bad(anyhow::anyhow!(
            "photo {} does not exist{from}; check the path",
            p.display()
        )));
    }
    if let Some(p) = paths.iter().find(|p| p.is_dir()) {
        return Err(bad(anyhow::anyhow!(
            "photo {} is a folder, not a photo{from}; name the photo files (or the folder \
             itself on the command line, for all the images in it)",
            p.display()
        )));
    }
    Ok(paths)
}

/// The drum circle that `drumcal simulate` writes beside each rendered frame
/// (`frame_*.json`), when every photo has one and they all agree.
fn sidecar_circle(paths: &[PathBuf]) -> Option<DrumCircle> {
    let read = |p: &PathBuf| {
        std::fs::read(p.with_extension("json"))
            .ok()
            .and_then(|b| serde_json::from_slice::<FrameMeta>(&b).ok())
            .map(|m| DrumCircle::of_frame(&m))
    };
    let first = read(paths.first()?)?;
    paths
        .iter()
        .all(|p| read(p) == Some(first))
        .then_some(first)
}

/// Without a circle from the flags or the manifest, the frames' own (see [`sidecar_circle`]).
/// Returns who gave the circle (for messages), `None` when it is to be detected.
fn circle_from_frames(
    drum: &mut Option<DrumCircle>,
    paths: &[PathBuf],
    a: &PhotoArgs,
    m: Option<&ExperimentManifest>,
) -> Option<String> {
    if circle(a).is_some() {
        return Some("--drum-center and --drum-radius".into());
    }
    if drum.is_some() {
        return Some(match m {
            Some(m) => format!(
                "centre_px and radius_px in the manifest {}",
                m.file.display()
            ),
            None => "the options".into(),
        });
    }
    let c = sidecar_circle(paths)?;
    eprintln!(
        "drum circle from the frames' .json files: centre {:.1},{:.1}, radius {:.1} px",
        c.cx, c.cy, c.radius
    );
    *drum = Some(c);
    Some("the frames' .json files".into())
}

/// Without a given circle, says on stderr which circle the rim detection found in the photos
/// (the medians, and the spread over the photos), so that it can be checked and given.
fn report_detected(found: &[DrumCircle]) {
    if found.is_empty() {
        return;
    }
    let median_and_spread = |f: fn(&DrumCircle) -> f64| {
        let mut v: Vec<f64> = found.iter().map(f).collect();
        v.sort_by(f64::total_cmp);
        (v[v.len() / 2], v[v.len() - 1] - v[0])
    };
    let (x, dx) = median_and_spread(|c| c.cx);
    let (y, dy) = median_and_spread(|c| c.cy);
    let (r, dr) = median_and_spread(|c| c.radius);
    eprintln!(
        "drum circle detected from the rim in {} photos: centre {x:.2},{y:.2}, radius {r:.2} px \
         (medians; from the lowest to the highest {dx:.2}, {dy:.2} and {dr:.2} px); to give it: \
         --drum-center {x:.2},{y:.2} --drum-radius {r:.2}, or centre_px and radius_px in the \
         manifest",
        found.len()
    );
}

/// The `--max-megapixels` flag, checked.
fn max_megapixels(a: &PhotoArgs) -> Result<Option<f64>, CliError> {
    match a.max_megapixels {
        Some(m) if !(m.is_finite() && m > 0.0) => Err(bad(anyhow::anyhow!(
            "--max-megapixels {m}: give the largest photo to decode in megapixels (> 0; default \
             100)"
        ))),
        m => Ok(m),
    }
}

/// Says on stderr which photos' drum circles reach outside the image (clipped, measured on the
/// part inside).
fn report_overflow(found: &[(&PathBuf, DrumCircle, f64)]) {
    let over: Vec<_> = found.iter().filter(|f| f.2 > 0.0).collect();
    let Some(worst) = over.iter().map(|f| f.2).reduce(f64::max) else {
        return;
    };
    eprintln!(
        "note: the drum circle reaches up to {worst:.1} px outside the image in {} of {} photos \
         (e.g. {}); the drum is measured on the part inside the image (up to 3 % of the radius \
         may lie outside)",
        over.len(),
        found.len(),
        over[0].0.display()
    );
}

/// Without a given circle, says on stderr how the rim was found: once for the set and
/// confirmed on most photos, re-detected on the others (named).
fn report_set_circle(
    set: Option<&drumcal::vision::SetCircle>,
    found: &[(&PathBuf, CircleSource, DrumCircle)],
) {
    let Some(s) = set else {
        let circles: Vec<DrumCircle> = found.iter().map(|f| f.2).collect();
        report_detected(&circles);
        return;
    };
    let c = s.circle;
    let own: Vec<_> = found
        .iter()
        .filter(|f| f.1 == CircleSource::DetectedInPhoto)
        .collect();
    eprintln!(
        "drum circle detected from the rim in {} photos (the set's first, which agree) and \
         used for the set: centre {:.2},{:.2}, radius {:.2} px (medians); it matches {} of the {} \
         measured photos; to give it: --drum-center {:.2},{:.2} --drum-radius {:.2}, or \
         centre_px and radius_px in the manifest",
        s.agreeing,
        c.cx,
        c.cy,
        c.radius,
        found.len() - own.len(),
        found.len(),
        c.cx,
        c.cy,
        c.radius
    );
    for f in own {
        eprintln!(
            "note: {}: the set's circle does not match its rim (camera or drum moved?); its own \
             detected circle is used: centre {:.2},{:.2}, radius {:.2} px",
            f.0.display(),
            f.2.cx,
            f.2.cy,
            f.2.radius
        );
    }
}

fn circle(a: &PhotoArgs) -> Option<DrumCircle> {
    match (a.drum_center, a.drum_radius) {
        (Some((cx, cy)), Some(radius)) => Some(DrumCircle { cx, cy, radius }),
        _ => None,
    }
}

/// Prints each failed photo; the error to end with, if any: bad input (exit 2) when a photo is
/// unusable as input, else a failed measurement (exit 1). `circle` says who gave the drum
/// circle (`None`: detected).
fn report_failures(
    failures: &[PhotoError],
    total: usize,
    circle: Option<&str>,
) -> Result<(), CliError> {
    for f in failures {
        eprintln!("error: {f}");
    }
    let bad_input: Vec<&PhotoError> = failures
        .iter()
        .filter(|f| f.problem.is_bad_input())
        .collect();
    let rest = if failures.len() == total {
        "nothing is reported"
    } else {
        "the others are reported"
    };
    if !bad_input.is_empty() {
        const SHOWN: usize = 5;
        let mut names: Vec<String> = bad_input
            .iter()
            .take(SHOWN)
            .map(|f| f.file.display().to_string())
            .collect();
        if bad_input.len() > SHOWN {
            names.push(format!("and {} more", bad_input.len() - SHOWN));
        }
        let outside = bad_input
            .iter()
            .any(|f| matches!(f.problem, PhotoProblem::DrumOutsideImage { .. }));
        let given = match (outside, circle) {
            (true, Some(by)) => {
                format!(" (the drum circle comes from {by}: it must fit inside every photo)")
            }
            _ => String::new(),
        };
        return Err(bad(anyhow::anyhow!(
            "{} of {total} photos cannot be used as given: {}{given}; fix or remove them \
             (each is named above with the reason; {rest})",
            bad_input.len(),
            names.join(", ")
        )));
    }
    if failures.is_empty() {
        Ok(())
    } else if failures.len() == total {
        Err(CliError::Failed(format!(
            "none of the {total} photos could be measured (each is named above with the \
             reason); nothing is reported"
        )))
    } else {
        Err(CliError::Failed(format!(
            "{} of {total} photos could not be measured (named above); the others are reported",
            failures.len()
        )))
    }
}

/// Runs a measurement.
pub fn run(cmd: MeasureCommand) -> Result<(), CliError> {
    match cmd {
        MeasureCommand::Repose {
            photo,
            overlay,
            window,
        } => {
            let m = manifest(&photo)?;
            let paths = photos(&photo, m.as_ref())?;
            let mut opts = m
                .as_ref()
                .map_or_else(ReposeOptions::default, |m| m.repose_options());
            if let Some(c) = circle(&photo) {
                opts.photo.drum = Some(c);
            }
            if let Some(b) = photo.bed {
                opts.photo.polarity = b.into();
            }
            if let Some(w) = window {
                opts.window = FitWindow::Central(w);
                if !opts.window.is_valid() {
                    return Err(bad(anyhow::anyhow!(
                        "--window {w}: give the central window's half-width as a fraction of \
                         the drum radius, 0 < W <= 1 (e.g. 0.2), or leave it out for the whole \
                         chord"
                    )));
                }
            }
            if let Some(mp) = max_megapixels(&photo)? {
                opts.photo.max_megapixels = mp;
            }
            let given = circle_from_frames(&mut opts.photo.drum, &paths, &photo, m.as_ref());
            let batch = match &overlay {
                Some(dir) => {
                    std::fs::create_dir_all(dir).map_err(|e| {
                        bad(anyhow::anyhow!(
                            "--overlay {}: cannot create the folder ({e}); give a writable \
                             folder",
                            dir.display()
                        ))
                    })?;
                    measure_repose_batch_with_overlays(&paths, &opts, dir)
                }
                None => measure_repose_batch(&paths, &opts),
            }
            .map_err(bad)?;
            if opts.photo.drum.is_none() {
                let found: Vec<_> = batch
                    .measurements
                    .iter()
                    .map(|(p, m)| (p, m.circle_source, m.circle))
                    .collect();
                report_set_circle(batch.set_circle.as_ref(), &found);
            }
            let overflow: Vec<_> = batch
                .measurements
                .iter()
                .map(|(p, m)| (p, m.circle, m.overflow_px))
                .collect();
            report_overflow(&overflow);
            if photo.json {
                println!("{}", batch.to_json());
            } else if !batch.report.images.is_empty() {
                // The file column as wide as the longest name (at least 40).
                let w = batch
                    .report
                    .images
                    .iter()
                    .map(|i| i.file.chars().count())
                    .fold(40, usize::max);
                let f = |x: Option<f64>| x.map_or("-".into(), |v| format!("{v:.2}"));
                match batch.report.window {
                    None => println!("fit window: the whole chord"),
                    Some(w) => println!("fit window: the columns |x - cx| <= {w} R"),
                }
                println!(
                    "{:<w$} {:>10} {:>7} {:>12} {:>14} {:>12}",
                    "file", "angle_deg", "points", "residual_px", "tangent_c_deg", "tangent_max"
                );
                for i in &batch.report.images {
                    println!(
                        "{:<w$} {:>10.2} {:>7} {:>12.2} {:>14} {:>12}",
                        i.file,
                        i.angle_deg,
                        i.points,
                        i.residual_px,
                        f(i.central_tangent_deg),
                        f(i.max_tangent_deg)
                    );
                }
                println!(
                    "mean {} deg, std {} deg",
                    f(batch.report.mean_deg),
                    f(batch.report.std_deg)
                );
                if let Some(fl) = batch.report.fluctuation_r {
                    println!("interface fluctuation {fl:.4} R");
                }
            }
            report_failures(&batch.failures, paths.len(), given.as_deref())
        }
        MeasureCommand::Discharge(a) => {
            let m = manifest(&a.photo)?;
            let paths = photos(&a.photo, m.as_ref())?;
            let mut opts = match (&m, &a.configuration) {
                (Some(m), None) => m.discharge_options().map_err(bad)?,
                (m, Some(c)) => {
                    // The flags' drum; the rest from the manifest, if there is one.
                    let mut o = DischargeOptions::default();
                    if let Some(m) = m {
                        o.photo = m.repose_options().photo;
                        o.speed_rpm = m.operating_point.speed_rpm;
                        o.phase_deg = m.drum_spec().lifter_phase_deg.unwrap_or_default();
                    }
                    let diameter = a.diameter.or(m.as_ref().and_then(|m| m.drum.diameter_m));
                    o.geometry = lifter_geometry(c, diameter.unwrap_or(0.5))?;
                    o
                }
                (None, None) => {
                    return Err(bad(anyhow::anyhow!(
                        "the drum is unknown: give --configuration (e.g. 10L+0I, with \
                         --diameter in m, default 0.5) or a --manifest with its [drum]"
                    )));
                }
            };
            if let Some(c) = circle(&a.photo) {
                opts.photo.drum = Some(c);
            }
            if let Some(b) = a.photo.bed {
                opts.photo.polarity = b.into();
            }
            if let Some(mp) = max_megapixels(&a.photo)? {
                opts.photo.max_megapixels = mp;
            }
            let given = circle_from_frames(&mut opts.photo.drum, &paths, &a.photo, m.as_ref());
            if let Some(r) = a.rpm {
                if !(r.is_finite() && r > 0.0) {
                    return Err(bad(anyhow::anyhow!(
                        "--rpm {r}: give the drum speed in rpm (> 0)"
                    )));
                }
                opts.speed_rpm = r;
            }
            if let Some(p) = a.phase_deg {
                opts.phase_deg = p;
            }
            let frames: Vec<Frame> = match (a.frame_rate, &m) {
                (Some(hz), _) => {
                    if !(hz.is_finite() && hz > 0.0) {
                        return Err(bad(anyhow::anyhow!("--frame-rate {hz} must be positive")));
                    }
                    frames_at_rate(&paths, hz, 0.0)
                }
                (None, Some(m)) if a.photo.photos.is_empty() => m.frames().map_err(bad)?,
                _ => {
                    return Err(bad(anyhow::anyhow!(
                        "frame times unknown: give --frame-rate HZ or a manifest with frame \
                         times or frame_rate_hz"
                    )));
                }
            };
            let g = &opts.geometry;
            eprintln!(
                "drum: radius {:.4} m, {} lifters (legs {:.4} and {:.4} m, plates {:.4} m), {} \
                 rpm, lifter 1 at {} deg at t = 0",
                g.drum_radius_m,
                g.count,
                g.radial_leg_m,
                g.tip_leg_m,
                g.plate_thickness_m,
                opts.speed_rpm,
                opts.phase_deg
            );
            let batch = measure_discharge_sequence(&frames, &opts).map_err(bad)?;
            if opts.photo.drum.is_none() {
                let found: Vec<DrumCircle> = batch.frames.iter().map(|f| f.circle).collect();
                report_detected(&found);
            }
            if a.photo.json {
                println!("{}", batch.to_json());
            } else if !batch.report.passes.is_empty() {
                println!("{:>6} {:>10} {:>10}", "lifter", "revolution", "angle_deg");
                for p in &batch.report.passes {
                    println!("{:>6} {:>10} {:>10.2}", p.lifter, p.revolution, p.angle_deg);
                }
                let f = |x: Option<f64>| x.map_or("-".into(), |v| format!("{v:.2}"));
                println!(
                    "mean {} deg, std {} deg",
                    f(batch.report.mean_deg),
                    f(batch.report.std_deg)
                );
            }
            if batch.report.passes.is_empty() {
                // What each measured frame showed, so that the cause can be seen.
                let seen = frames_seen(&batch.frames, &opts);
                const SHOWN: usize = 20;
                for s in seen.iter().take(SHOWN) {
                    eprintln!("  {}", s.describe());
                }
                if seen.len() > SHOWN {
                    eprintln!("  ... and {} more frames", seen.len() - SHOWN);
                }
                let failed = report_failures(&batch.failures, frames.len(), given.as_deref());
                if let Err(e @ CliError::BadInput(_)) = failed {
                    return Err(e);
                }
                let carried = seen.iter().any(|s| !s.held_apart.is_empty());
                return Err(CliError::Failed(format!(
                    "no lifter was seen discharging in the {} frames ({} measured, listed \
                     above): a pass needs a lifter seen holding particles apart from the bed, \
                     then empty, while its tip is in the search range; {}",
                    frames.len(),
                    batch.frames.len(),
                    if carried {
                        "lifters were seen holding particles but none emptied in view: check \
                         --rpm, --phase-deg and the frame times, and that the frames span the \
                         discharge"
                    } else {
                        "no lifter was seen carrying particles out of the bed: check that the \
                         photos show a drum with lifters (a plain drum has none), the drum \
                         (geometry above), --rpm, --phase-deg and the frame times"
                    }
                )));
            }
            report_failures(&batch.failures, frames.len(), given.as_deref())
        }
    }
}

/// The lifters of configuration `c` (`nL+mI`, legs 0.2 of the radius as the study's drums)
/// in a drum of `diameter` m.
fn lifter_geometry(c: &str, diameter: f64) -> Result<LifterGeometry, CliError> {
    if !(diameter.is_finite() && diameter > 0.0) {
        return Err(bad(anyhow::anyhow!(
            "--diameter {diameter}: give the inner drum diameter in metres (> 0)"
        )));
    }
    let g = drumcal::drum::geometry::DrumGeometry::configuration(
        c,
        diameter,
        drumcal::drum::geometry::STUDY_LENGTH,
        0.0,
        drumcal::drum::geometry::DEFAULT_CROSS_PHASE,
    )
    .map_err(|e| bad(anyhow::anyhow!("--configuration: {e}")))?;
    let Some(l) = g.lifters.first() else {
        return Err(bad(anyhow::anyhow!(
            "--configuration {c}: a discharge measurement needs a drum with lifters"
        )));
    };
    Ok(LifterGeometry {
        drum_radius_m: g.radius,
        count: g.lifters.len(),
        radial_leg_m: l.radial_leg,
        tip_leg_m: l.tip_leg,
        plate_thickness_m: g.plate_thickness,
    })
}
