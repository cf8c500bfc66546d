//! The material of a drum run: particle and wall bulk properties, the size histogram and the
//! particle-particle and particle-wall coefficients (guide 3). The material file
//! (`config::material`) reads and validates exactly these fields.

use serde::{Deserialize, Serialize};

use crate::dem::{Interaction, Material, PairTable};

/// Bulk properties of the particles or the wall.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Bulk {
    /// Name in output and errors.
    pub name: String,
    /// Density, kg/m^3.
    pub density: f64,
    /// Young's modulus used by the simulation, Pa.
    pub youngs_modulus: f64,
    /// Measured Young's modulus, Pa (reference only; not used by the simulation).
    #[serde(default)]
    pub youngs_modulus_real: Option<f64>,
    /// Poisson's ratio.
    pub poisson_ratio: f64,
    /// Diameter classes, mm (particles only).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub size_classes_mm: Vec<f64>,
    /// Number fraction of each class (particles only); normalised to sum 1.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub size_fractions: Vec<f64>,
}

impl Bulk {
    /// The engine's bulk material (simulation modulus).
    pub fn material(&self) -> Material {
        Material {
            name: self.name.clone(),
            density: self.density,
            youngs_modulus: self.youngs_modulus,
            poisson_ratio: self.poisson_ratio,
        }
    }
}

/// A drum's material: what the filling, the time step and the world are built from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DrumMaterial {
    /// Name, e.g. `beech_dry`.
    pub name: String,
    /// Moisture content, percent.
    #[serde(default)]
    pub moisture_percent: f64,
    /// Particle bulk properties and size histogram.
    pub particle: Bulk,
    /// Wall bulk properties.
    pub wall: Bulk,
    /// Particle–particle coefficients.
    pub particle_particle: Interaction,
    /// Particle–wall coefficients.
    pub particle_wall: Interaction,
}

/// Index of the particle material in the pair table built by [`DrumMaterial::pair_table`].
pub const PARTICLE: usize = 0;
/// Index of the wall material.
pub const WALL: usize = 1;

impl DrumMaterial {
    /// The pair table: particle material at `PARTICLE`, wall at `WALL`.
    pub fn pair_table(&self) -> PairTable {
        PairTable::new(
            vec![self.particle.material(), self.wall.material()],
            &[
                (PARTICLE, PARTICLE, self.particle_particle),
                (PARTICLE, WALL, self.particle_wall),
            ],
        )
        .expect("validated material")
    }

    /// Size classes as (diameter m, number fraction normalised to 1).
    pub fn size_distribution(&self) -> Vec<(f64, f64)> {
        let total: f64 = self.particle.size_fractions.iter().sum();
        self.particle
            .size_classes_mm
            .iter()
            .zip(&self.particle.size_fractions)
            .map(|(d, f)| (d * 1e-3, f / total))
            .collect()
    }

    /// Number-weighted mean particle volume, m^3.
    pub fn mean_particle_volume(&self) -> f64 {
        self.size_distribution()
            .iter()
            .map(|(d, f)| f * std::f64::consts::PI / 6.0 * d.powi(3))
            .sum()
    }

    /// Diameter of the mean particle volume, m (the nominal diameter of the analyses).
    pub fn mean_diameter(&self) -> f64 {
        (6.0 * self.mean_particle_volume() / std::f64::consts::PI).cbrt()
    }

    /// Largest and smallest diameter, m.
    pub fn diameter_range(&self) -> (f64, f64) {
        let d = self.size_distribution();
        let min = d.iter().map(|x| x.0).fold(f64::INFINITY, f64::min);
        let max = d.iter().map(|x| x.0).fold(0.0, f64::max);
        (min, max)
    }
}
