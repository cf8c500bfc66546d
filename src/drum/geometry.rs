//! Drum geometry (SPEC 2): shell, end walls, L-shaped lifters and cross-shaped internals, all
//! extruded along the drum axis z and turning with the drum.
//!
//! Angles follow the study: 0 at 9 o'clock seen from the front, increasing clockwise. Seen from
//! the front (from z < 0) with y up, +x points to the viewer's left, so 9 o'clock is +x and the
//! clockwise turn is a positive rotation about +z: the study angle equals the usual polar angle
//! atan2(y, x) of the world frame.

use nalgebra::{Vector2, Vector3};
use serde::{Deserialize, Serialize};

use crate::config::ConfigError;
use crate::dem::{Motion, Shape, Wall};

fn default_diameter() -> f64 {
    0.5
}
fn default_length() -> f64 {
    0.15
}
fn default_thickness() -> f64 {
    0.002
}
fn default_cross_phase() -> f64 {
    18.0
}
fn default_arms() -> usize {
    4
}

/// One L-shaped lifter: a radial leg from the shell inwards, then a tip leg perpendicular to it
/// pointing in the direction of rotation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LifterSpec {
    /// Mounting angle of the radial leg at t = 0, degrees (study convention).
    pub angle_deg: f64,
    /// Radial leg length from the shell inwards, m.
    pub radial_leg: f64,
    /// Tip leg length, m.
    pub tip_leg: f64,
}

/// One cross-shaped internal: `arms` arms of equal length from its centre.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CrossSpec {
    /// Centre x at t = 0, m.
    pub x: f64,
    /// Centre y at t = 0, m.
    pub y: f64,
    /// Arm length from the centre, m.
    pub arm_length: f64,
    /// Angle of the first arm, degrees (study convention).
    pub orientation_deg: f64,
    /// Number of arms, evenly spaced (4 for a cross).
    #[serde(default = "default_arms")]
    pub arms: usize,
}

/// The `[drum]` table of a scenario: a named configuration and/or explicit internals.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DrumSpec {
    /// `0L+0I`, `10L+0I`, `10L+1I`, `10L+4I` (or `nL+mI` with m in 0, 1, 4); explicit
    /// `lifters`/`crosses` replace what the name gives.
    #[serde(default)]
    pub configuration: Option<String>,
    /// Inner diameter, m.
    #[serde(default = "default_diameter")]
    pub diameter: f64,
    /// Length along the axis, m.
    #[serde(default = "default_length")]
    pub length: f64,
    /// Thickness of lifter and cross plates, m (not given by the study; 2 mm).
    #[serde(default = "default_thickness")]
    pub plate_thickness: f64,
    /// Angle of lifter 1 at t = 0, degrees.
    #[serde(default)]
    pub lifter_phase_deg: f64,
    /// Angular phase of the crosses relative to lifter 1, degrees (not given by the study:
    /// 18 = midway between two lifters when there are 10).
    #[serde(default = "default_cross_phase")]
    pub cross_phase_deg: f64,
    /// Explicit lifters (replace those of the configuration).
    #[serde(default)]
    pub lifters: Option<Vec<LifterSpec>>,
    /// Explicit crosses (replace those of the configuration).
    #[serde(default)]
    pub crosses: Option<Vec<CrossSpec>>,
}

impl Default for DrumSpec {
    fn default() -> Self {
        DrumSpec {
            configuration: Some("0L+0I".into()),
            diameter: default_diameter(),
            length: default_length(),
            plate_thickness: default_thickness(),
            lifter_phase_deg: 0.0,
            cross_phase_deg: default_cross_phase(),
            lifters: None,
            crosses: None,
        }
    }
}

/// A validated drum.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DrumGeometry {
    /// Configuration name, e.g. `10L+4I` (or `custom`).
    pub name: String,
    /// Inner radius, m.
    pub radius: f64,
    /// Length, m.
    pub length: f64,
    /// Plate thickness, m.
    pub plate_thickness: f64,
    /// Lifters.
    pub lifters: Vec<LifterSpec>,
    /// Crosses.
    pub crosses: Vec<CrossSpec>,
}

/// A plate polyline in the cross-section, m, with its thickness.
#[derive(Clone, Debug, PartialEq)]
pub struct PlateLine {
    /// Wall name.
    pub name: String,
    /// Vertices (x, y), m.
    pub points: Vec<Vector2<f64>>,
    /// Which internal it belongs to (plates of one cross may meet).
    pub group: usize,
}

/// Lifters and internals of a configuration name `nL+mI`, if it is of that form.
pub(crate) fn parse_configuration(name: &str) -> Option<(usize, usize)> {
    let (l, i) = name.split_once('+')?;
    let l = l.strip_suffix('L')?.parse().ok()?;
    let i = i.strip_suffix('I')?.parse().ok()?;
    Some((l, i))
}

fn polar(angle_deg: f64, r: f64) -> Vector2<f64> {
    let a = angle_deg.to_radians();
    Vector2::new(a.cos(), a.sin()) * r
}

/// Distance between segments a0-a1 and b0-b1 in 2D (0 when they cross).
fn segment_distance(a0: Vector2<f64>, a1: Vector2<f64>, b0: Vector2<f64>, b1: Vector2<f64>) -> f64 {
    let cross = |o: Vector2<f64>, p: Vector2<f64>, q: Vector2<f64>| {
        (p - o).x * (q - o).y - (p - o).y * (q - o).x
    };
    let (d1, d2) = (cross(a0, a1, b0), cross(a0, a1, b1));
    let (d3, d4) = (cross(b0, b1, a0), cross(b0, b1, a1));
    if d1 * d2 < 0.0 && d3 * d4 < 0.0 {
        return 0.0;
    }
    let point_seg = |p: Vector2<f64>, s0: Vector2<f64>, s1: Vector2<f64>| {
        let d = s1 - s0;
        let t = ((p - s0).dot(&d) / d.norm_squared()).clamp(0.0, 1.0);
        (p - (s0 + d * t)).norm()
    };
    point_seg(a0, b0, b1)
        .min(point_seg(a1, b0, b1))
        .min(point_seg(b0, a0, a1))
        .min(point_seg(b1, a0, a1))
}

impl DrumGeometry {
    /// Expands and validates a drum table; `file` names the scenario in errors.
    pub fn from_spec(spec: &DrumSpec, file: &str) -> Result<Self, ConfigError> {
        let err = |m: String| ConfigError::new(file, m);
        if !(spec.diameter.is_finite() && spec.diameter > 0.0) {
            return Err(err(format!(
                "[drum] diameter = {} m must be positive and finite",
                spec.diameter
            )));
        }
        if !(spec.length.is_finite() && spec.length > 0.0) {
            return Err(err(format!(
                "[drum] length = {} m must be positive and finite",
                spec.length
            )));
        }
        if !(spec.plate_thickness.is_finite() && spec.plate_thickness >= 0.0) {
            return Err(err(format!(
                "[drum] plate_thickness = {} m must be >= 0 and finite",
                spec.plate_thickness
            )));
        }
        let radius = spec.diameter / 2.0;
        let (mut lifters, mut crosses, mut name) = (Vec::new(), Vec::new(), "custom".to_string());
        if let Some(c) = &spec.configuration {
            let (nl, ni) = parse_configuration(c).ok_or_else(|| {
                err(format!(
                    "[drum] configuration = \"{c}\" is not of the form nL+mI: use 0L+0I, \
                     10L+0I, 10L+1I or 10L+4I"
                ))
            })?;
            name = c.clone();
            let leg = 0.2 * radius; // 50 mm in the 500 mm drum
            lifters = (0..nl)
                .map(|k| LifterSpec {
                    angle_deg: spec.lifter_phase_deg + 360.0 * k as f64 / nl as f64,
                    radial_leg: leg,
                    tip_leg: leg,
                })
                .collect();
            let phase = spec.lifter_phase_deg + spec.cross_phase_deg;
            crosses = match ni {
                0 => vec![],
                1 => vec![CrossSpec {
                    x: 0.0,
                    y: 0.0,
                    arm_length: 0.6 * radius, // 150 mm
                    orientation_deg: phase,
                    arms: 4,
                }],
                4 => (0..4)
                    .map(|k| {
                        let a = phase + 90.0 * k as f64;
                        let c = polar(a, 0.48 * radius); // 120 mm
                        CrossSpec {
                            x: c.x,
                            y: c.y,
                            arm_length: 0.28 * radius, // 70 mm
                            orientation_deg: a,
                            arms: 4,
                        }
                    })
                    .collect(),
                other => {
                    return Err(err(format!(
                        "[drum] configuration = \"{c}\": {other} internals is not a known \
                         layout (0, 1 or 4); list them under [[drum.crosses]]"
                    )));
                }
            };
        }
        if let Some(l) = &spec.lifters {
            lifters = l.clone();
            name = "custom".into();
        }
        if let Some(c) = &spec.crosses {
            crosses = c.clone();
            name = "custom".into();
        }
        let g = DrumGeometry {
            name,
            radius,
            length: spec.length,
            plate_thickness: spec.plate_thickness,
            lifters,
            crosses,
        };
        g.validate(file)?;
        Ok(g)
    }

    /// One of the named configurations in the 500 mm x 150 mm drum.
    pub fn named(configuration: &str) -> Result<Self, ConfigError> {
        let spec = DrumSpec {
            configuration: Some(configuration.into()),
            ..DrumSpec::default()
        };
        Self::from_spec(&spec, "<command line>")
    }

    fn validate(&self, file: &str) -> Result<(), ConfigError> {
        let err = |m: String| ConfigError::new(file, m);
        let half = 0.5 * self.plate_thickness;
        for (k, l) in self.lifters.iter().enumerate() {
            if !(l.radial_leg > 0.0 && l.radial_leg < self.radius - half) {
                return Err(err(format!(
                    "[drum] lifter {}: radial_leg = {} m must lie between 0 and the drum radius \
                     {} m",
                    k + 1,
                    l.radial_leg,
                    self.radius
                )));
            }
            if l.tip_leg.is_nan() || l.tip_leg < 0.0 {
                return Err(err(format!(
                    "[drum] lifter {}: tip_leg = {} m must be >= 0",
                    k + 1,
                    l.tip_leg
                )));
            }
        }
        for (k, c) in self.crosses.iter().enumerate() {
            if c.arms == 0 || c.arm_length.is_nan() || c.arm_length <= 0.0 {
                return Err(err(format!(
                    "[drum] cross {}: needs arms >= 1 and arm_length > 0 (got {} arms of {} m)",
                    k + 1,
                    c.arms,
                    c.arm_length
                )));
            }
        }
        let plates = self.plates(0.0);
        for p in &plates {
            // A lifter's radial leg starts on the shell; every other point must be inside.
            let skip = usize::from(p.group < self.lifters.len());
            if let Some(q) = p.points[skip..]
                .iter()
                .find(|q| q.norm() + half > self.radius)
            {
                return Err(err(format!(
                    "[drum] {} reaches radius {:.4} m, outside the drum (radius {} m): shorten it",
                    p.name,
                    q.norm(),
                    self.radius
                )));
            }
        }
        // Internals must not overlap each other (arms of one cross may meet).
        for (a, pa) in plates.iter().enumerate() {
            for pb in &plates[a + 1..] {
                if pa.group == pb.group {
                    continue;
                }
                for sa in pa.points.windows(2) {
                    for sb in pb.points.windows(2) {
                        if segment_distance(sa[0], sa[1], sb[0], sb[1]) < self.plate_thickness {
                            return Err(err(format!(
                                "[drum] {} and {} overlap: change their angles, sizes or the \
                                 cross phase",
                                pa.name, pb.name
                            )));
                        }
                    }
                }
            }
        }
        Ok(())
    }

    /// Drum volume pi R^2 L, m^3.
    pub fn volume(&self) -> f64 {
        std::f64::consts::PI * self.radius * self.radius * self.length
    }

    /// The plates in the cross-section with the drum turned by `angle` rad (lifters first).
    pub fn plates(&self, angle: f64) -> Vec<PlateLine> {
        let turn = angle.to_degrees();
        let mut out = Vec::new();
        for (k, l) in self.lifters.iter().enumerate() {
            let a = l.angle_deg + turn;
            let base = polar(a, self.radius);
            let corner = polar(a, self.radius - l.radial_leg);
            let mut points = vec![base, corner];
            if l.tip_leg > 0.0 {
                // Tangential unit vector in the direction of rotation (+angle).
                let t = polar(a + 90.0, 1.0);
                points.push(corner + t * l.tip_leg);
            }
            out.push(PlateLine {
                name: format!("lifter_{}", k + 1),
                points,
                group: k,
            });
        }
        for (k, c) in self.crosses.iter().enumerate() {
            let centre = polar(turn, 1.0); // rotation of the centre below
            let (s, co) = (centre.y, centre.x);
            let cc = Vector2::new(co * c.x - s * c.y, s * c.x + co * c.y);
            let group = self.lifters.len() + k;
            let step = 360.0 / c.arms as f64;
            // Opposite arms form one straight plate through the centre.
            let through = c.arms % 2 == 0;
            let count = if through { c.arms / 2 } else { c.arms };
            for m in 0..count {
                let a = c.orientation_deg + turn + step * m as f64;
                let tip = cc + polar(a, c.arm_length);
                let start = if through {
                    cc - polar(a, c.arm_length)
                } else {
                    cc
                };
                out.push(PlateLine {
                    name: format!("cross_{}_arm_{}", k + 1, m + 1),
                    points: vec![start, tip],
                    group,
                });
            }
        }
        out
    }

    /// The walls (shell, front z = 0, back z = L, plates), made of `material`, turning at
    /// `angular_velocity` rad/s (positive = clockwise seen from the front).
    pub fn walls(&self, material: usize, angular_velocity: f64) -> Vec<Wall> {
        let motion = Motion::rotating(angular_velocity);
        let mut walls = vec![
            Wall {
                name: "shell".into(),
                shape: Shape::Cylinder {
                    centre: Vector2::zeros(),
                    radius: self.radius,
                },
                material,
                motion,
            },
            Wall {
                name: "front".into(),
                shape: Shape::Plane {
                    point: Vector3::zeros(),
                    normal: Vector3::z(),
                },
                material,
                motion,
            },
            Wall {
                name: "back".into(),
                shape: Shape::Plane {
                    point: Vector3::new(0.0, 0.0, self.length),
                    normal: -Vector3::z(),
                },
                material,
                motion,
            },
        ];
        for p in self.plates(0.0) {
            walls.push(Wall {
                name: p.name,
                shape: Shape::Polyline {
                    points: p.points,
                    thickness: self.plate_thickness,
                },
                material,
                motion,
            });
        }
        walls
    }

    /// Distance from a point in the cross-section to the nearest plate surface, m (infinite
    /// without plates).
    pub fn plate_clearance(&self, q: Vector2<f64>) -> f64 {
        let mut best = f64::INFINITY;
        for p in self.plates(0.0) {
            for s in p.points.windows(2) {
                let d = s[1] - s[0];
                let t = ((q - s[0]).dot(&d) / d.norm_squared()).clamp(0.0, 1.0);
                best = best.min((q - (s[0] + d * t)).norm() - 0.5 * self.plate_thickness);
            }
        }
        best
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn named_configurations() {
        assert!(DrumGeometry::named("0L+0I").unwrap().lifters.is_empty());
        let g = DrumGeometry::named("10L+4I").unwrap();
        assert_eq!(g.lifters.len(), 10);
        assert_eq!(g.crosses.len(), 4);
        // 3 walls + 10 lifters + 4 crosses x 2 through-plates.
        assert_eq!(g.walls(1, 0.5).len(), 3 + 10 + 8);
        let c = DrumGeometry::named("10L+1I").unwrap();
        assert!((c.crosses[0].arm_length - 0.15).abs() < 1e-12);
        assert!(
            DrumGeometry::named("10L+3I")
                .unwrap_err()
                .to_string()
                .contains("10L+3I")
        );
        assert!(
            DrumGeometry::named("ten")
                .unwrap_err()
                .to_string()
                .contains("nL+mI")
        );
    }

    #[test]
    fn lifter_points_in_direction_of_rotation() {
        let g = DrumGeometry::named("10L+0I").unwrap();
        let p = &g.plates(0.0)[0];
        // Lifter 1 at 9 o'clock (+x): radial leg inwards, tip leg upwards (+y).
        assert!((p.points[0] - Vector2::new(0.25, 0.0)).norm() < 1e-12);
        assert!((p.points[1] - Vector2::new(0.20, 0.0)).norm() < 1e-12);
        assert!((p.points[2] - Vector2::new(0.20, 0.05)).norm() < 1e-12);
    }

    #[test]
    fn impossible_geometry_is_an_error_naming_the_field() {
        let spec = DrumSpec {
            lifters: Some(vec![LifterSpec {
                angle_deg: 0.0,
                radial_leg: 0.3,
                tip_leg: 0.05,
            }]),
            ..DrumSpec::default()
        };
        let e = DrumGeometry::from_spec(&spec, "s.toml")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("s.toml") && e.contains("radial_leg = 0.3"),
            "{e}"
        );
        let spec = DrumSpec {
            crosses: Some(vec![
                CrossSpec {
                    x: 0.0,
                    y: 0.0,
                    arm_length: 0.1,
                    orientation_deg: 0.0,
                    arms: 4,
                },
                CrossSpec {
                    x: 0.05,
                    y: 0.0,
                    arm_length: 0.1,
                    orientation_deg: 45.0,
                    arms: 4,
                },
            ]),
            ..DrumSpec::default()
        };
        let e = DrumGeometry::from_spec(&spec, "s.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("overlap"), "{e}");
        let spec = DrumSpec {
            diameter: -0.5,
            ..DrumSpec::default()
        };
        assert!(
            DrumGeometry::from_spec(&spec, "s.toml")
                .unwrap_err()
                .to_string()
                .contains("diameter = -0.5")
        );
    }

    #[test]
    fn plates_rotate_with_the_drum() {
        let g = DrumGeometry::named("10L+1I").unwrap();
        let a = g.plates(0.0);
        let b = g.plates(std::f64::consts::FRAC_PI_2);
        let p = a[0].points[1];
        let q = b[0].points[1];
        assert!((q - Vector2::new(-p.y, p.x)).norm() < 1e-12);
    }
}
