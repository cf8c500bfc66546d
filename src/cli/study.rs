//! `drumcal study STUDY.toml`: a grid of drum runs (guide 5.5; the file: `config::study`), each
//! simulated and analysed into its own folder, runs already complete skipped; then study-level
//! tables and plots.

use std::path::{Path, PathBuf};

use clap::Args;

use super::CliError;
use crate::analysis::run::AnalysisSummary;
use crate::analysis::study_plots;
use crate::analysis::{PorosityReport, StudyPoint};
use crate::config::material::MaterialFile;
use crate::config::short;
use crate::study::{Run, complete, scenario_text, summary_markdown, write_csv};

pub use crate::config::study::StudyFile;

/// Arguments of `study`.
#[derive(Debug, Args)]
pub struct StudyArgs {
    /// The study file (TOML).
    pub file: PathBuf,
    /// Results folder; the study writes OUT/NAME/.
    #[arg(long, default_value = "results")]
    pub out: PathBuf,
    /// Only these materials (repeatable).
    #[arg(long)]
    pub moisture: Vec<String>,
    /// Only these fill levels (repeatable).
    #[arg(long)]
    pub fill: Vec<f64>,
    /// Only these speeds (repeatable).
    #[arg(long)]
    pub rpm: Vec<f64>,
    /// Only these geometries (repeatable).
    #[arg(long)]
    pub geometry: Vec<String>,
    /// Settled-bed cache folder.
    #[arg(long, default_value = "results/cache")]
    pub cache: PathBuf,
}

fn keep<T: PartialEq>(only: &[T], v: &T) -> bool {
    only.is_empty() || only.contains(v)
}

/// Runs the command.
pub fn run_command(args: StudyArgs) -> Result<(), CliError> {
    let bad = |e: anyhow::Error| CliError::BadInput(e);
    let file = StudyFile::load(&args.file).map_err(|e| bad(e.into()))?;
    let fname = args.file.display().to_string();
    let name = file.name.clone().unwrap_or_else(|| {
        args.file
            .file_stem()
            .map_or("study".into(), |s| s.to_string_lossy().into_owned())
    });
    let dir = args.out.join(&name);
    // A material file is found relative to the study file (or, as before, to the current
    // folder); a name is a built-in material.
    let study_dir = args.file.parent().unwrap_or(Path::new("."));
    let located = |m: &String| {
        let p = Path::new(m);
        let beside = study_dir.join(p);
        if p.is_relative() && m.ends_with(".toml") && (beside.exists() || !p.exists()) {
            beside.display().to_string()
        } else {
            m.clone()
        }
    };
    // The whole grid (its finished runs make the study's tables and plots), and which of
    // it the flags select to run now.
    let mut grid = Vec::new();
    for given in &file.moisture {
        let m = located(given);
        let mat = MaterialFile::resolve(&m).map_err(|e| {
            // A file that failed names itself; a name that is not a shipped material is this
            // file's value.
            let why = if e.file.starts_with('<') {
                e.message
            } else {
                e.to_string()
            };
            bad(anyhow::anyhow!("{fname}: moisture {given:?}: {why}"))
        })?;
        for &f in &file.fill {
            for &r in &file.rpm {
                for g in &file.geometry {
                    let selected = keep(&args.moisture, given)
                        && keep(&args.fill, &f)
                        && keep(&args.rpm, &r)
                        && keep(&args.geometry, g);
                    let run = Run {
                        name: format!("{g}_{}_F{}_{}rpm", mat.name, short(f * 100.0), short(r)),
                        material: m.clone(),
                        moisture_percent: mat.moisture_percent,
                        fill: f,
                        rpm: r,
                        geometry: g.clone(),
                    };
                    grid.push((run, selected));
                }
            }
        }
    }
    let all: Vec<&Run> = grid.iter().map(|(r, _)| r).collect();
    let runs: Vec<&Run> = grid.iter().filter(|(_, s)| *s).map(|(r, _)| r).collect();
    if runs.is_empty() {
        return Err(bad(anyhow::anyhow!(
            "{fname}: the selection leaves no run; check --moisture/--fill/--rpm/--geometry"
        )));
    }
    // Every grid point gets its own folder, and every run's scenario is valid, before
    // anything is simulated (a bad value would otherwise show only when its turn came).
    let mut plans = Vec::new();
    for (k, r) in all.iter().enumerate() {
        if let Some(q) = all[..k].iter().find(|q| q.name == r.name) {
            return Err(bad(anyhow::anyhow!(
                "{fname}: two grid points share the run folder {}: (moisture {:?}, fill {}, \
                 rpm {}) and (moisture {:?}, fill {}, rpm {}); give values that differ in \
                 their first four decimals of percent or rpm, and materials with different \
                 names",
                r.name,
                q.material,
                q.fill,
                q.rpm,
                r.material,
                r.fill,
                r.rpm
            )));
        }
        let text = scenario_text(r, &file);
        let label = "its scenario";
        let scenario =
            crate::config::parse_toml::<crate::config::scenario::ScenarioFile>(&text, label)
                .and_then(|f| f.resolve(label, Path::new(".")))
                .map_err(|e| {
                    bad(anyhow::anyhow!(
                        "{fname}: the run (moisture {:?}, fill {}, rpm {}, geometry {:?}) is \
                     impossible: {e}",
                        r.material,
                        r.fill,
                        r.rpm,
                        r.geometry
                    ))
                })?;
        plans.push(scenario);
    }
    // What will be simulated, before the first run starts.
    let todo: Vec<usize> = (0..all.len())
        .filter(|&k| grid[k].1 && !complete(&dir.join(&all[k].name), all[k], &file))
        .collect();
    eprintln!(
        "study {name}: {} runs in the grid, {} selected, {} to simulate{}",
        all.len(),
        runs.len(),
        todo.len(),
        if todo.is_empty() { "" } else { ":" }
    );
    for &k in &todo {
        eprintln!("  {}: {}", all[k].name, plans[k].plan());
    }
    std::fs::create_dir_all(&dir).map_err(|e| CliError::Other(e.into()))?;
    let t0 = std::time::Instant::now();
    let mut points = Vec::new();
    let mut failed = Vec::new();
    let mut simulated = 0usize;
    for (k, r) in runs.iter().enumerate() {
        let rd = dir.join(&r.name);
        let done = rd.join("analysis.json");
        if !complete(&rd, r, &file) {
            if done.exists() {
                let why = if crate::drum::session::finished(&rd) {
                    "its scenario.toml differs from this study's (changed inputs): simulating \
                     it again"
                } else {
                    "its simulation did not finish: continuing it"
                };
                eprintln!("run {}: {why}", r.name);
            }
            let elapsed = t0.elapsed().as_secs_f64();
            let todo = runs[k..]
                .iter()
                .filter(|q| !complete(&dir.join(&q.name), q, &file))
                .count();
            let eta = if simulated > 0 {
                format!(
                    ", ETA {:.0} min",
                    elapsed / simulated as f64 * todo as f64 / 60.0
                )
            } else {
                String::new()
            };
            eprintln!(
                "run {}/{}: {} ({elapsed:.0} s so far{eta})",
                k + 1,
                runs.len(),
                r.name,
            );
            simulated += 1;
            if let Err(e) = simulate_and_analyze(r, &rd, &file, &args.cache) {
                eprintln!("run {}: failed: {e}", r.name);
                failed.push(format!("{}: {e}", r.name));
                continue;
            }
        } else {
            eprintln!("run {}/{}: {} complete, skipped", k + 1, runs.len(), r.name);
        }
    }
    // The study's tables and plots: every finished run of the grid, selected now or not.
    for &r in &all {
        let rd = dir.join(&r.name);
        if !complete(&rd, r, &file) {
            continue;
        }
        let done = rd.join("analysis.json");
        let s: AnalysisSummary = std::fs::read_to_string(&done)
            .ok()
            .and_then(|t| serde_json::from_str(&t).ok())
            .ok_or_else(|| CliError::Failed(format!("{}: unreadable", done.display())))?;
        // A run whose series cannot be read draws no curve in the eps_s figure; the rest of
        // the report is still written, and the study fails at the end, naming it.
        let eps_s = PorosityReport::read_eps_s_csv(&rd.join("analysis/porosity_eps_s.csv"))
            .unwrap_or_else(|e| {
                let why = format!("{e}; run `drumcal analyze {}` again", rd.display());
                eprintln!("run {}: {why}", r.name);
                failed.push(format!("{}: {why}", r.name));
                Vec::new()
            });
        let mut dist = [0.0; 10];
        for (d, v) in dist.iter_mut().zip(&s.porosity_distribution) {
            *d = *v;
        }
        points.push((
            r,
            StudyPoint {
                geometry: r.geometry.clone(),
                moisture_percent: r.moisture_percent,
                fill_percent: r.fill * 100.0,
                rpm: r.rpm,
                tau_n: s.tau_n,
                porosity_mean: s.porosity_mean,
                distribution: dist,
                eps_s,
            },
            s,
        ));
    }
    if !points.is_empty() {
        let sp: Vec<StudyPoint> = points.iter().map(|p| p.1.clone()).collect();
        let files = study_plots(&sp, &dir).map_err(|e| CliError::Other(e.into()))?;
        let md = summary_markdown(&name, &points);
        std::fs::write(dir.join("summary.md"), md).map_err(|e| CliError::Other(e.into()))?;
        write_csv(&dir.join("summary.csv"), &points).map_err(|e| CliError::Other(e.into()))?;
        eprintln!(
            "study {name}: {} finished runs of {} in the grid ({} run now) in {:.0} s; wrote \
             {}/summary.md, summary.csv and {} plots",
            points.len(),
            all.len(),
            runs.len(),
            t0.elapsed().as_secs_f64(),
            dir.display(),
            files.len()
        );
    }
    if failed.is_empty() {
        Ok(())
    } else {
        let n = failed.len();
        let runs = if n == 1 { "run" } else { "runs" };
        Err(CliError::Failed(format!(
            "{n} {runs} failed: {}",
            failed.join("; ")
        )))
    }
}

fn simulate_and_analyze(
    r: &Run,
    rd: &Path,
    file: &StudyFile,
    cache: &Path,
) -> Result<(), CliError> {
    std::fs::create_dir_all(rd).map_err(|e| CliError::Other(e.into()))?;
    let scenario = rd.join("scenario.toml");
    let text = scenario_text(r, file);
    // Whether the folder holds this scenario already (then its checkpoint may continue).
    let same = std::fs::read_to_string(&scenario).is_ok_and(|t| t == text);
    std::fs::write(&scenario, text).map_err(|e| CliError::Other(e.into()))?;
    // A checkpoint is resumed only for the same scenario (simulate refuses another's).
    super::simulate::run_command(super::simulate::SimulateArgs {
        scenario: Some(scenario),
        out: Some(rd.to_path_buf()),
        cache: cache.to_path_buf(),
        resume: same && rd.join("checkpoint.json").exists(),
        checkpoint_interval: super::simulate::CHECKPOINT_INTERVAL_S,
        analyze: true,
        progress_interval: super::simulate::PROGRESS_INTERVAL_S,
        flags: super::simulate::ScenarioFlags::default(),
    })
}
