//! docs/formats.md cannot drift: every ```toml block parses with the real loader of the format
//! its section describes, and every key the loaders accept is named in the document.

use std::path::Path;

use drumcal::config::calibration::CalibrationFile;
use drumcal::config::experiment::ExperimentManifest;
use drumcal::config::material::MaterialFile;
use drumcal::config::parse_toml;
use drumcal::config::scenario::ScenarioFile;
use drumcal::config::study::StudyFile;

fn doc() -> String {
    std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/formats.md"))
        .expect("docs/formats.md")
}

/// The ```toml blocks of the document with the `## ` section each stands in.
fn blocks(doc: &str) -> Vec<(String, String)> {
    let (mut out, mut section, mut block) = (Vec::new(), String::new(), None::<String>);
    for line in doc.lines() {
        match &mut block {
            Some(b) if line.trim_start().starts_with("```") => {
                out.push((section.clone(), std::mem::take(b)));
                block = None;
            }
            Some(b) => {
                b.push_str(line);
                b.push('\n');
            }
            None if line.starts_with("```toml") => block = Some(String::new()),
            None if line.starts_with("## ") => section = line[3..].trim().to_string(),
            None => {}
        }
    }
    out
}

/// Parses (and validates) `text` as the format of `section`.
fn load(section: &str, text: &str) -> Result<(), String> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let label = format!("docs/formats.md ({section})");
    match section {
        "The drum table" | "Scenario file" => parse_toml::<ScenarioFile>(text, &label)
            .and_then(|f| f.resolve(&label, root))
            .map(drop)
            .map_err(|e| e.to_string()),
        "Material file" => parse_toml::<MaterialFile>(text, &label)
            .and_then(|m| m.validate(&label))
            .map_err(|e| e.to_string()),
        "Experiment manifest" => {
            ExperimentManifest::parse(text, &root.join("experiments/doc/manifest.toml"))
                .map(drop)
                .map_err(|e| e.to_string())
        }
        // Resolved as if it lay in calibration/ (its manifest and material are the demo's).
        "Calibration file" => parse_toml::<CalibrationFile>(text, &label)
            .and_then(|f| f.resolve(&root.join("calibration/formats-example.toml")))
            .map(drop)
            .map_err(|e| e.to_string()),
        "Study file" => parse_toml::<StudyFile>(text, &label)
            .and_then(|f| f.validate(&label))
            .map_err(|e| e.to_string()),
        other => Err(format!(
            "a ```toml block in section {other:?}, which names no format"
        )),
    }
}

#[test]
fn every_example_parses_with_its_loader() {
    let doc = doc();
    let blocks = blocks(&doc);
    assert!(blocks.len() >= 8, "{} blocks", blocks.len());
    for section in [
        "The drum table",
        "Material file",
        "Scenario file",
        "Experiment manifest",
        "Calibration file",
        "Study file",
    ] {
        assert!(
            blocks.iter().any(|(s, _)| s == section),
            "no example for {section}"
        );
    }
    for (section, text) in &blocks {
        if let Err(e) = load(section, text) {
            panic!("docs/formats.md, {section}: the example does not load: {e}\n{text}");
        }
    }
}

/// The keys a table accepts, from the loader's own unknown-key error.
fn accepted(section: &str, probe: &str) -> Vec<String> {
    let e = load(section, probe).expect_err(probe);
    let list = e
        .split_once("expected")
        .unwrap_or_else(|| panic!("{section} {probe:?}: no key list in {e}"))
        .1;
    list.split('`')
        .skip(1)
        .step_by(2)
        .map(String::from)
        .collect()
}

#[test]
fn every_key_the_loaders_accept_is_documented() {
    let doc = doc();
    let probes: &[(&str, &str)] = &[
        ("Material file", "zzz = 1"),
        ("Material file", "[particle]\nzzz = 1"),
        ("Material file", "[particle_wall]\nzzz = 1"),
        ("Material file", "[particle_wall]\nrolling = { zzz = 1 }"),
        ("Scenario file", "zzz = 1"),
        ("Scenario file", "[drum]\nzzz = 1"),
        ("Scenario file", "[drum]\nlifters = [{ zzz = 1 }]"),
        ("Scenario file", "[drum]\ncrosses = [{ zzz = 1 }]"),
        ("Scenario file", "[material]\nzzz = 1"),
        ("Scenario file", "[operating]\nzzz = 1"),
        ("Scenario file", "[run]\nzzz = 1"),
        ("Scenario file", "[output]\nzzz = 1"),
        ("Experiment manifest", "zzz = 1"),
        ("Experiment manifest", "[photos]\nzzz = 1"),
        ("Experiment manifest", "[operating_point]\nzzz = 1"),
        ("Experiment manifest", "[measured]\nzzz = 1"),
        ("Calibration file", "zzz = 1"),
        ("Calibration file", "[[experiment]]\nzzz = 1"),
        ("Calibration file", "[[experiment]]\nmeasured = { zzz = 1 }"),
        ("Calibration file", "[parameters]\nx = { zzz = 1 }"),
        ("Calibration file", "[solver]\nzzz = 1"),
        ("Calibration file", "[simulation]\nzzz = 1"),
        ("Calibration file", "[executor]\nzzz = 1"),
        ("Study file", "zzz = 1"),
        ("Study file", "[executor]\nzzz = 1"),
    ];
    let mut missing = Vec::new();
    for (section, probe) in probes {
        let keys = accepted(section, probe);
        assert!(!keys.is_empty(), "{section} {probe:?}");
        for k in keys {
            let named = [format!("`{k}`"), format!("`[{k}]"), format!("`[[{k}]]`")];
            if !named.iter().any(|n| doc.contains(n.as_str())) && !doc.contains(&format!("] {k}`"))
            {
                missing.push(format!("{section}: {k} ({probe:?})"));
            }
        }
    }
    assert!(
        missing.is_empty(),
        "keys the loaders accept but docs/formats.md does not name: {missing:?}"
    );
}
