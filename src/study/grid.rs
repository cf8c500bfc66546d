//! The grid's runs: the scenario each one is given, whether its folder holds it finished and
//! analysed, and the study-level tables.

use std::fmt::Write as _;
use std::path::Path;

use crate::analysis::StudyPoint;
use crate::analysis::run::AnalysisSummary;
use crate::config::short;
use crate::config::study::StudyFile;

/// One run of the grid.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Run {
    /// Run folder name.
    pub name: String,
    /// Material name or file.
    pub material: String,
    /// Moisture, %.
    pub moisture_percent: f64,
    /// Fill level (fraction).
    pub fill: f64,
    /// Drum speed, rpm.
    pub rpm: f64,
    /// Drum configuration.
    pub geometry: String,
}

/// The scenario file of run `r`.
pub fn scenario_text(r: &Run, file: &StudyFile) -> String {
    let material = if Path::new(&r.material).exists() {
        std::fs::canonicalize(&r.material).map_or(r.material.clone(), |p| p.display().to_string())
    } else {
        r.material.clone()
    };
    // A material file's contents are part of the run (a run of an edited file is not the
    // same run): a comment with their hash.
    let contents = std::fs::read(&material).map_or_else(
        |_| String::new(),
        |b| {
            format!(
                "# material file contents: {:016x}\n",
                crate::drum::fill::stable_hash(&b)
            )
        },
    );
    format!(
        "{contents}[drum]\nconfiguration = \"{}\"\n\n[material]\nname = {:?}\n\n[operating]\nfill = {}\n\
         rpm = {}\n\n[run]\nrevolutions = {}\nseed = {}\n\n[output]\nsnapshot_interval = 0.0\n\
         frame_interval = 0.0\ntimeseries_interval = 0.05\nframe_size = 800\n",
        r.geometry, material, r.fill, r.rpm, file.revolutions, file.seed
    )
}

/// Whether run `r` in `rd` is analysed, from the scenario this study gives it now.
pub fn complete(rd: &Path, r: &Run, file: &StudyFile) -> bool {
    rd.join("analysis.json").exists()
        && crate::drum::session::finished(rd)
        && std::fs::read_to_string(rd.join("scenario.toml"))
            .is_ok_and(|t| t == scenario_text(r, file))
}

/// The study's `summary.md` table.
pub fn summary_markdown(name: &str, points: &[(&Run, StudyPoint, AnalysisSummary)]) -> String {
    let mut s = format!(
        "# Study {name}\n\n| geometry | material | fill (%) | rpm | tau_N | sigma | sigma/tau_N | \
         porosity (2nd rev.) |\n|---|---|---|---|---|---|---|---|\n"
    );
    for (r, p, a) in points {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {:.3} | {:.3} | {:.3} | {:.3} |",
            r.geometry,
            r.material,
            short(p.fill_percent),
            r.rpm,
            a.tau_n,
            a.sigma,
            a.sigma_over_tau_n,
            a.porosity_mean
        );
    }
    s
}

/// The study's `summary.csv`.
pub fn write_csv(
    path: &Path,
    points: &[(&Run, StudyPoint, AnalysisSummary)],
) -> Result<(), csv::Error> {
    // Into memory, then written atomically: a kill cannot leave half a table.
    let mut w = csv::Writer::from_writer(Vec::new());
    let mut head: Vec<String> = [
        "geometry",
        "material",
        "moisture_percent",
        "fill_percent",
        "rpm",
        "tau_n",
        "sigma",
        "sigma_over_tau_n",
        "porosity_mean",
    ]
    .map(String::from)
    .to_vec();
    head.extend(
        (0..10).map(|i| format!("dist_{:.1}_{:.1}", i as f64 / 10.0, (i + 1) as f64 / 10.0)),
    );
    w.write_record(&head)?;
    for (r, p, a) in points {
        let mut row = vec![
            r.geometry.clone(),
            r.material.clone(),
            p.moisture_percent.to_string(),
            p.fill_percent.to_string(),
            r.rpm.to_string(),
            a.tau_n.to_string(),
            a.sigma.to_string(),
            a.sigma_over_tau_n.to_string(),
            a.porosity_mean.to_string(),
        ];
        row.extend(a.porosity_distribution.iter().map(|v| v.to_string()));
        w.write_record(&row)?;
    }
    let bytes = w
        .into_inner()
        .map_err(|e| csv::Error::from(std::io::Error::other(e.to_string())))?;
    crate::output::safe::write_atomic(path, &bytes).map_err(std::io::Error::from)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn run_folders_keep_what_tells_grid_points_apart() {
        assert_eq!(short(0.1 * 100.0), "10");
        assert_eq!(short(1.04), "1.04");
        assert_eq!(short(12.5), "12.5");
        assert_eq!(short(5.0), "5");
        assert_ne!(short(0.12 * 100.0), short(0.125 * 100.0));
    }
}
