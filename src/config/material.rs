//! Material files: particle and wall bulk properties, the size histogram, and the
//! particle–particle and particle–wall contact coefficients (guide 3).

use std::path::Path;

use super::{ConfigError, parse_toml, read_toml};

/// The dry beech material shipped with drumcal.
pub const BEECH_DRY: &str = include_str!("../../calibration/materials/beech_dry.toml");
/// The wet beech material shipped with drumcal.
pub const BEECH_WET: &str = include_str!("../../calibration/materials/beech_wet.toml");

/// The material file's fields are the drum's material: particle and wall bulk properties
/// (`[particle]`, `[wall]`) and the two interactions. This module reads and validates them.
pub use crate::drum::material::{Bulk as BulkSpec, DrumMaterial as MaterialFile, PARTICLE, WALL};

impl MaterialFile {
    /// A shipped material: `dry`/`beech_dry` or `wet`/`beech_wet`.
    pub fn builtin(name: &str) -> Result<Self, ConfigError> {
        let text = match name {
            "dry" | "beech_dry" => BEECH_DRY,
            "wet" | "beech_wet" => BEECH_WET,
            other => {
                return Err(ConfigError::new(
                    "<command line>",
                    format!(
                        "material = \"{other}\" is not a shipped material: use dry, wet, or \
                         the path of a material TOML file"
                    ),
                ));
            }
        };
        let file = format!("<builtin {name}>");
        let m: MaterialFile = parse_toml(text, &file)?;
        m.validate(&file)?;
        Ok(m)
    }

    /// Reads and validates a material file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let m: MaterialFile = read_toml(path)?;
        m.validate(&path.display().to_string())?;
        Ok(m)
    }

    /// A shipped name or a file path.
    pub fn resolve(name_or_path: &str) -> Result<Self, ConfigError> {
        let p = Path::new(name_or_path);
        if name_or_path.ends_with(".toml") || p.exists() {
            Self::load(p)
        } else {
            Self::builtin(name_or_path)
        }
    }

    /// Checks every value; errors name the field.
    pub fn validate(&self, file: &str) -> Result<(), ConfigError> {
        let err = |m: String| ConfigError::new(file, m);
        self.particle
            .material()
            .validate()
            .map_err(|m| err(format!("[particle] {m}")))?;
        self.wall
            .material()
            .validate()
            .map_err(|m| err(format!("[wall] {m}")))?;
        self.particle_particle
            .validate("particle_particle")
            .map_err(|e| err(e.to_string()))?;
        self.particle_wall
            .validate("particle_wall")
            .map_err(|e| err(e.to_string()))?;
        let p = &self.particle;
        if p.size_classes_mm.is_empty() {
            return Err(err(
                "[particle] size_classes_mm is empty: give the diameter classes in mm".into(),
            ));
        }
        if p.size_classes_mm.len() != p.size_fractions.len() {
            return Err(err(format!(
                "[particle] size_classes_mm has {} entries but size_fractions has {}: give one \
                 fraction per class",
                p.size_classes_mm.len(),
                p.size_fractions.len()
            )));
        }
        if let Some(d) = p
            .size_classes_mm
            .iter()
            .find(|d| !(d.is_finite() && **d > 0.0))
        {
            return Err(err(format!(
                "[particle] size_classes_mm contains {d}: diameters must be positive (mm)"
            )));
        }
        if let Some(f) = p
            .size_fractions
            .iter()
            .find(|f| !(f.is_finite() && **f >= 0.0))
        {
            return Err(err(format!(
                "[particle] size_fractions contains {f}: fractions must be >= 0"
            )));
        }
        if p.size_fractions.iter().sum::<f64>() <= 0.0 {
            return Err(err("[particle] size_fractions sum to zero".into()));
        }
        Ok(())
    }

    /// The material as TOML text (e.g. a calibrated material to use in later runs).
    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).expect("serialisable")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shipped_materials_load() {
        let dry = MaterialFile::builtin("dry").unwrap();
        let wet = MaterialFile::builtin("wet").unwrap();
        assert_eq!(dry.particle.density, 727.0);
        assert_eq!(wet.particle_particle.sliding_friction, 0.62);
        let (dmin, dmax) = dry.diameter_range();
        assert!((dmin - 9.5e-3).abs() < 1e-12 && (dmax - 10.1e-3).abs() < 1e-12);
        // Peak at 9.9 mm with 65 %.
        let peak = dry
            .size_distribution()
            .into_iter()
            .fold((0.0, 0.0), |a, b| if b.1 > a.1 { b } else { a });
        assert!((peak.0 - 9.9e-3).abs() < 1e-12 && (peak.1 - 0.65).abs() < 1e-9);
    }

    #[test]
    fn round_trip_through_toml() {
        let dry = MaterialFile::builtin("dry").unwrap();
        let back: MaterialFile = parse_toml(&dry.to_toml(), "x").unwrap();
        assert_eq!(back, dry);
    }

    #[test]
    fn errors_name_the_field() {
        let bad = BEECH_DRY.replace("density = 727.0", "density = -727.0");
        let m: MaterialFile = parse_toml(&bad, "f.toml").unwrap();
        let e = m.validate("f.toml").unwrap_err().to_string();
        assert!(e.contains("f.toml") && e.contains("density = -727"), "{e}");
        let unknown = BEECH_DRY.replace("poisson_ratio = 0.35", "poisson_ratio = 0.35\ncolour = 1");
        let e = parse_toml::<MaterialFile>(&unknown, "f.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("colour"), "{e}");
        assert!(
            MaterialFile::builtin("granite")
                .unwrap_err()
                .to_string()
                .contains("granite")
        );
    }
}
