//! The `[drum]` table: one description of a drum, read by scenarios, experiment manifests, the
//! calibration file's `drum = { ... }` override and (through scenarios) studies, with one
//! spelling of each key. Lengths in metres (`_m`), angles in degrees (`_deg`).
//!
//! ```toml
//! [drum]
//! configuration = "10L+1I"   # nL+mI, m internals 0, 1 or 4 (or "custom": only the lists below)
//! diameter_m = 0.5           # inner diameter
//! length_m = 0.15            # along the axis
//! plate_thickness_m = 0.002  # lifter and cross plates (default 0.002)
//! lifter_phase_deg = 0.0     # angle of lifter 1 at t = 0 (default 0)
//! cross_phase_deg = 18.0     # crosses after lifter 1 (default 18)
//! lifters = 10               # a count (must match the configuration) or a list:
//! # lifters = [{ angle_deg = 0.0, radial_leg_m = 0.05, tip_leg_m = 0.05 }, ...]
//! radial_leg_m = 0.05        # legs of counted lifters (default 0.2 x radius)
//! tip_leg_m = 0.05
//! # crosses = [{ x_m = 0.0, y_m = 0.0, arm_length_m = 0.15, orientation_deg = 18.0, arms = 4 }]
//! ```

use serde::de::{self, Deserializer, SeqAccess, Visitor};
use serde::{Deserialize, Serialize};

use crate::drum::geometry::{
    Cross, DEFAULT_CROSS_PHASE, DEFAULT_PLATE_THICKNESS, DrumGeometry, LIFTER_LEG_OF_RADIUS,
    Lifter, STUDY_DIAMETER, STUDY_LENGTH, even_lifters, parse_configuration, study_layout,
};

/// One explicit L-shaped lifter.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LifterSpec {
    /// Mounting angle of the radial leg at t = 0, degrees (0 at 9 o'clock, clockwise).
    pub angle_deg: f64,
    /// Radial leg length from the shell inwards, m.
    pub radial_leg_m: f64,
    /// Tip leg length (perpendicular, in the direction of rotation), m.
    pub tip_leg_m: f64,
}

/// One explicit cross-shaped internal.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CrossSpec {
    /// Centre x at t = 0, m.
    pub x_m: f64,
    /// Centre y at t = 0, m.
    pub y_m: f64,
    /// Arm length from the centre, m.
    pub arm_length_m: f64,
    /// Angle of the first arm, degrees.
    pub orientation_deg: f64,
    /// Number of arms, evenly spaced (default 4).
    #[serde(default = "default_arms")]
    pub arms: usize,
}

fn default_arms() -> usize {
    4
}

/// `lifters`: a count (evenly spaced from `lifter_phase_deg`) or an explicit list.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(untagged)]
pub enum Lifters {
    /// How many, evenly spaced.
    Count(usize),
    /// Each lifter.
    List(Vec<LifterSpec>),
}

impl<'de> Deserialize<'de> for Lifters {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = Lifters;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str(
                    "a lifter count (e.g. 10) or a list of { angle_deg, radial_leg_m, tip_leg_m }",
                )
            }
            fn visit_i64<E: de::Error>(self, v: i64) -> Result<Lifters, E> {
                usize::try_from(v)
                    .map(Lifters::Count)
                    .map_err(|_| E::custom(format!("lifters = {v}: give a count >= 0")))
            }
            fn visit_u64<E: de::Error>(self, v: u64) -> Result<Lifters, E> {
                Ok(Lifters::Count(v as usize))
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Lifters, A::Error> {
                let mut v = Vec::new();
                while let Some(l) = seq.next_element::<LifterSpec>()? {
                    v.push(l);
                }
                Ok(Lifters::List(v))
            }
        }
        d.deserialize_any(V)
    }
}

/// The `[drum]` table as written. Every key is optional here; what a file must give is decided
/// where it is read (a manifest needs `diameter_m` and `length_m`, a scenario defaults to the
/// study's 500 mm x 150 mm drum).
#[derive(Clone, Debug, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DrumSpec {
    /// `nL+mI` (m in 0, 1, 4) or `custom`; explicit `lifters`/`crosses` lists replace what the
    /// name gives (default `0L+0I` when neither is listed, else `custom`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub configuration: Option<String>,
    /// Inner diameter, m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub diameter_m: Option<f64>,
    /// Length along the axis, m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub length_m: Option<f64>,
    /// Thickness of lifter and cross plates, m (default 0.002).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub plate_thickness_m: Option<f64>,
    /// Angle of lifter 1 at t = 0, degrees (default 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lifter_phase_deg: Option<f64>,
    /// Angular phase of the crosses after lifter 1, degrees (default 18: midway between two of
    /// ten lifters).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cross_phase_deg: Option<f64>,
    /// A lifter count or explicit lifters.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lifters: Option<Lifters>,
    /// Radial leg of the configuration's (or counted) lifters, m (default 0.2 x radius).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub radial_leg_m: Option<f64>,
    /// Tip leg of the configuration's (or counted) lifters, m (default 0.2 x radius).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tip_leg_m: Option<f64>,
    /// Explicit crosses (replace those of the configuration).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub crosses: Option<Vec<CrossSpec>>,
    /// Old spelling of `diameter_m`: always an error that names the new key.
    #[doc(hidden)]
    #[serde(default, skip_serializing, deserialize_with = "renamed_diameter")]
    pub diameter: Option<()>,
    /// Old spelling of `length_m`.
    #[doc(hidden)]
    #[serde(default, skip_serializing, deserialize_with = "renamed_length")]
    pub length: Option<()>,
    /// Old spelling of `plate_thickness_m`.
    #[doc(hidden)]
    #[serde(
        default,
        skip_serializing,
        deserialize_with = "renamed_plate_thickness"
    )]
    pub plate_thickness: Option<()>,
}

fn renamed<E: de::Error>(old: &str, new: &str) -> E {
    E::custom(format!(
        "[drum] `{old}` is now spelled `{new}` (metres): rename the key to {new}"
    ))
}
fn renamed_diameter<'de, D: Deserializer<'de>>(_: D) -> Result<Option<()>, D::Error> {
    Err(renamed("diameter", "diameter_m"))
}
fn renamed_length<'de, D: Deserializer<'de>>(_: D) -> Result<Option<()>, D::Error> {
    Err(renamed("length", "length_m"))
}
fn renamed_plate_thickness<'de, D: Deserializer<'de>>(_: D) -> Result<Option<()>, D::Error> {
    Err(renamed("plate_thickness", "plate_thickness_m"))
}

/// A `[drum]` that cannot be built; the message names the key.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum DrumSpecError {
    /// A key the drum needs is not given.
    #[error("[drum] {key} is missing: give {what}")]
    Missing {
        /// The key.
        key: &'static str,
        /// What to give, with an example.
        what: &'static str,
    },
    /// Keys that contradict each other.
    #[error("[drum] {0}")]
    Conflict(String),
    /// The drum is impossible.
    #[error(transparent)]
    Geometry(#[from] crate::drum::geometry::GeometryError),
}

impl DrumSpec {
    /// A drum of configuration `name` and no other key.
    pub fn named(name: &str) -> Self {
        DrumSpec {
            configuration: Some(name.into()),
            ..Default::default()
        }
    }

    /// This table over `base`: each key given here wins. A `configuration` given here also
    /// drops `base`'s lifters and crosses (they described another configuration).
    pub fn over(&self, base: &DrumSpec) -> DrumSpec {
        let (lifters, crosses, legs) = if self.configuration.is_some() {
            (self.lifters.clone(), self.crosses.clone(), (None, None))
        } else {
            (
                self.lifters.clone().or(base.lifters.clone()),
                self.crosses.clone().or(base.crosses.clone()),
                (base.radial_leg_m, base.tip_leg_m),
            )
        };
        DrumSpec {
            configuration: self.configuration.clone().or(base.configuration.clone()),
            diameter_m: self.diameter_m.or(base.diameter_m),
            length_m: self.length_m.or(base.length_m),
            plate_thickness_m: self.plate_thickness_m.or(base.plate_thickness_m),
            lifter_phase_deg: self.lifter_phase_deg.or(base.lifter_phase_deg),
            cross_phase_deg: self.cross_phase_deg.or(base.cross_phase_deg),
            lifters,
            radial_leg_m: self.radial_leg_m.or(legs.0),
            tip_leg_m: self.tip_leg_m.or(legs.1),
            crosses,
            ..Default::default()
        }
    }

    /// The same with the study's 500 mm x 150 mm drum size where none is given (scenarios).
    pub fn or_study_size(&self) -> DrumSpec {
        DrumSpec {
            diameter_m: self.diameter_m.or(Some(STUDY_DIAMETER)),
            length_m: self.length_m.or(Some(STUDY_LENGTH)),
            ..self.clone()
        }
    }

    /// Expands and validates the drum. `diameter_m` and `length_m` must be given.
    pub fn geometry(&self) -> Result<DrumGeometry, DrumSpecError> {
        let diameter = self.diameter_m.ok_or(DrumSpecError::Missing {
            key: "diameter_m",
            what: "the inner drum diameter in metres, e.g. diameter_m = 0.5",
        })?;
        let length = self.length_m.ok_or(DrumSpecError::Missing {
            key: "length_m",
            what: "the drum's inner length along its axis in metres, e.g. length_m = 0.15",
        })?;
        let radius = 0.5 * diameter;
        let phase = self.lifter_phase_deg.unwrap_or(0.0);
        let cross_phase = self.cross_phase_deg.unwrap_or(DEFAULT_CROSS_PHASE);
        let leg = LIFTER_LEG_OF_RADIUS * radius;
        let legs = (
            self.radial_leg_m.unwrap_or(leg),
            self.tip_leg_m.unwrap_or(leg),
        );
        // No configuration and no internals listed: the plain drum.
        let plain = self.lifters.is_none() && self.crosses.is_none();
        let named = match self.configuration.as_deref() {
            None if plain => Some("0L+0I"),
            c => c.filter(|c| *c != "custom"),
        };
        let (mut lifters, mut crosses, mut name) = match named {
            Some(c) => {
                let (mut l, x) = study_layout(c, radius, phase, cross_phase)?;
                for q in &mut l {
                    (q.radial_leg, q.tip_leg) = legs;
                }
                (l, x, c.to_string())
            }
            None => (vec![], vec![], "custom".to_string()),
        };
        match &self.lifters {
            Some(Lifters::Count(n)) => match named.and_then(parse_configuration) {
                Some((nl, _)) if nl != *n => {
                    return Err(DrumSpecError::Conflict(format!(
                        "lifters = {n} with configuration = {:?}: give as many lifters as the \
                         configuration names (or leave lifters out)",
                        named.unwrap_or_default()
                    )));
                }
                Some(_) => {}
                None => lifters = even_lifters(*n, phase, legs.0, legs.1),
            },
            Some(Lifters::List(list)) => {
                if self.radial_leg_m.is_some() || self.tip_leg_m.is_some() {
                    return Err(DrumSpecError::Conflict(
                        "radial_leg_m/tip_leg_m are the legs of counted lifters; an explicit \
                         lifters list gives each lifter its own legs: leave them out"
                            .into(),
                    ));
                }
                lifters = list
                    .iter()
                    .map(|l| Lifter {
                        angle_deg: l.angle_deg,
                        radial_leg: l.radial_leg_m,
                        tip_leg: l.tip_leg_m,
                    })
                    .collect();
                name = "custom".into();
            }
            None => {}
        }
        if let Some(list) = &self.crosses {
            crosses = list
                .iter()
                .map(|c| Cross {
                    x: c.x_m,
                    y: c.y_m,
                    arm_length: c.arm_length_m,
                    orientation_deg: c.orientation_deg,
                    arms: c.arms,
                })
                .collect();
            name = "custom".into();
        }
        let thickness = self.plate_thickness_m.unwrap_or(DEFAULT_PLATE_THICKNESS);
        Ok(DrumGeometry::new(
            name, radius, length, thickness, lifters, crosses,
        )?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::parse_toml;

    #[derive(Deserialize)]
    #[serde(deny_unknown_fields)]
    struct File {
        drum: DrumSpec,
    }

    fn drum(text: &str) -> Result<DrumGeometry, String> {
        let f: File = parse_toml(text, "d.toml").map_err(|e| e.to_string())?;
        f.drum.geometry().map_err(|e| e.to_string())
    }

    #[test]
    fn named_and_counted_and_listed_lifters() {
        let g = drum("[drum]\nconfiguration = \"10L+1I\"\ndiameter_m = 0.5\nlength_m = 0.15\n")
            .unwrap();
        assert_eq!(g, DrumGeometry::named("10L+1I").unwrap());
        let g = drum(
            "[drum]\nconfiguration = \"10L+0I\"\ndiameter_m = 0.5\nlength_m = 0.1\nlifters = 10\n\
             radial_leg_m = 0.04\ntip_leg_m = 0.03\n",
        )
        .unwrap();
        assert_eq!((g.lifters.len(), g.lifters[3].radial_leg), (10, 0.04));
        assert_eq!(g.lifters[3].tip_leg, 0.03);
        let g = drum(
            "[drum]\ndiameter_m = 0.2\nlength_m = 0.04\nlifters = [{ angle_deg = 90.0, \
             radial_leg_m = 0.03, tip_leg_m = 0.02 }]\n",
        )
        .unwrap();
        assert_eq!((g.name.as_str(), g.lifters.len()), ("custom", 1));
        let g = drum(
            "[drum]\ndiameter_m = 0.5\nlength_m = 0.1\n[[drum.crosses]]\nx_m = 0.0\ny_m = 0.0\n\
             arm_length_m = 0.1\norientation_deg = 0.0\n",
        )
        .unwrap();
        assert_eq!((g.crosses.len(), g.crosses[0].arms), (1, 4));
    }

    #[test]
    fn old_spellings_missing_keys_and_conflicts_are_named() {
        let e = drum("[drum]\nconfiguration = \"0L+0I\"\ndiameter = 0.2\nlength_m = 0.05\n")
            .unwrap_err();
        assert!(e.contains("d.toml") && e.contains("diameter_m"), "{e}");
        let e = drum("[drum]\ndiameter_m = 0.2\nlength = 0.05\n").unwrap_err();
        assert!(e.contains("length_m"), "{e}");
        let e = drum("[drum]\ndiameter_m = 0.2\n").unwrap_err();
        assert!(e.contains("length_m is missing"), "{e}");
        let e = drum("[drum]\ndiameter_m = 0.2\nlength_m = 0.1\ncolour = 1\n").unwrap_err();
        assert!(e.contains("colour"), "{e}");
        let e = drum(
            "[drum]\nconfiguration = \"10L+0I\"\ndiameter_m = 0.5\nlength_m = 0.1\nlifters = 4\n",
        )
        .unwrap_err();
        assert!(e.contains("lifters = 4"), "{e}");
        let e = drum(
            "[drum]\ndiameter_m = 0.2\nlength_m = 0.04\nlifters = [{ angle_deg = 90.0, \
             radial_leg = 0.03, tip_leg_m = 0.02 }]\n",
        )
        .unwrap_err();
        assert!(e.contains("radial_leg_m"), "{e}");
        let e = drum("[drum]\nconfiguration = \"12L+2I\"\ndiameter_m = 0.5\nlength_m = 0.1\n")
            .unwrap_err();
        assert!(e.contains("12L+2I") && e.contains("(0, 1 or 4)"), "{e}");
    }

    #[test]
    fn an_override_changes_only_what_it_gives() {
        let base = DrumSpec {
            configuration: Some("10L+0I".into()),
            diameter_m: Some(0.3),
            length_m: Some(0.05),
            lifters: Some(Lifters::Count(10)),
            ..Default::default()
        };
        let o = DrumSpec {
            length_m: Some(0.1),
            ..Default::default()
        };
        let m = o.over(&base);
        assert_eq!((m.diameter_m, m.length_m), (Some(0.3), Some(0.1)));
        assert_eq!(m.lifters, Some(Lifters::Count(10)));
        let m = DrumSpec::named("0L+0I").over(&base);
        assert_eq!((&m.lifters, m.diameter_m), (&None, Some(0.3)));
        assert_eq!(m.geometry().unwrap().lifters.len(), 0);
    }
}
