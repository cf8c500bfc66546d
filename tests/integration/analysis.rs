//! simulate writes particle samples; analyze turns them into the guide 5 figures.

use super::{drumcal, simulate_in};

#[test]
fn simulate_then_analyze_gives_the_documented_json_and_files() {
    let dir = tempfile::tempdir().unwrap();
    // 120 particles in a small flighted drum at 40 rpm (1.5 s per revolution), 2.1 revolutions.
    let (out, code, stderr) = simulate_in(
        dir.path(),
        "[drum]\nconfiguration = \"4L+0I\"\ndiameter_m = 0.2\nlength_m = 0.04\nlifters = [\
         {angle_deg = 0.0, radial_leg_m = 0.025, tip_leg_m = 0.02}, {angle_deg = 90.0, radial_leg_m = \
         0.025, tip_leg_m = 0.02}, {angle_deg = 180.0, radial_leg_m = 0.025, tip_leg_m = 0.02}, \
         {angle_deg = 270.0, radial_leg_m = 0.025, tip_leg_m = 0.02}]\n[operating]\nparticles = 120\n\
         rpm = 40.0\n[run]\nrevolutions = 2.1\n[output]\nsnapshot_interval = 0.0\n\
         frame_interval = 0.0\ntimeseries_interval = 0.05\nframe_size = 400\n",
    );
    assert_eq!(code, 0, "{stderr}");
    let (code, stdout, stderr) = drumcal(&["analyze", out.to_str().unwrap(), "--json"]);
    assert_eq!(code, 0, "{stderr}");
    let v: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();
    let mut keys: Vec<&str> = v.as_object().unwrap().keys().map(|k| k.as_str()).collect();
    keys.sort();
    assert_eq!(
        keys,
        [
            "porosity_distribution",
            "porosity_mean",
            "sigma",
            "sigma_over_tau_n",
            "tau_n"
        ]
    );
    let tau = v["tau_n"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&tau), "{tau}");
    let eps = v["porosity_mean"].as_f64().unwrap();
    assert!(eps > 0.3 && eps < 1.0, "porosity {eps}");
    let dist: Vec<f64> = v["porosity_distribution"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    assert_eq!(dist.len(), 10);
    assert!((dist.iter().sum::<f64>() - 1.0).abs() < 1e-9);
    // At least 100 samples per revolution were recorded.
    let header: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("samples.json")).unwrap()).unwrap();
    let n = header["radii"].as_array().unwrap().len();
    let bytes = std::fs::metadata(out.join("samples.bin")).unwrap().len() as usize;
    let samples = bytes / (8 + 12 * n);
    assert!(samples >= 210, "{samples} samples over 2.1 revolutions");
    for f in [
        "trajectory.png",
        "trajectory.csv",
        "zones.png",
        "porosity_eps_s.png",
        "porosity_distribution.png",
        "porosity_eps_s.csv",
        "porosity_distribution.csv",
        "residence.csv",
    ] {
        assert!(out.join("analysis").join(f).exists(), "{f}");
    }
    // ... and exactly the files a fresh run clears.
    let mut written: Vec<String> = std::fs::read_dir(out.join("analysis"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    written.sort();
    let mut listed = drumcal::analysis::run::ANALYSIS_FILES
        .map(String::from)
        .to_vec();
    listed.sort();
    assert_eq!(written, listed);
    // A samples.bin cut at a record boundary does not pass for a shorter run.
    let bin = out.join("samples.bin");
    let len = std::fs::metadata(&bin).unwrap().len();
    let record = (len as usize / samples) as u64;
    std::fs::OpenOptions::new()
        .write(true)
        .open(&bin)
        .unwrap()
        .set_len(len - record)
        .unwrap();
    let (code, _, stderr) = drumcal(&["analyze", out.to_str().unwrap()]);
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains("truncated"), "{stderr}");
    // A folder without samples is bad input that says what to do.
    let (code, _, stderr) = drumcal(&["analyze", dir.path().to_str().unwrap()]);
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains("samples.json"), "{stderr}");
}
