//! Drum geometry (guide 2): shell, end walls, L-shaped lifters and cross-shaped internals, all
//! extruded along the drum axis z and turning with the drum.
//!
//! Angles follow the study: 0 at 9 o'clock seen from the front, increasing clockwise. Seen from
//! the front (from z < 0) with y up, +x points to the viewer's left, so 9 o'clock is +x and the
//! clockwise turn is a positive rotation about +z: the study angle equals the usual polar angle
//! atan2(y, x) of the world frame.

use nalgebra::{Vector2, Vector3};
use serde::{Deserialize, Serialize};

use crate::dem::{Motion, Shape, Wall};

/// Inner diameter of the study's drum, m.
pub const STUDY_DIAMETER: f64 = 0.5;
/// Length of the study's drum, m.
pub const STUDY_LENGTH: f64 = 0.15;
/// Plate thickness of lifters and crosses when none is given, m (the study does not give it).
pub const DEFAULT_PLATE_THICKNESS: f64 = 0.002;
/// Phase of the crosses after lifter 1 when none is given, degrees (not given by the study:
/// midway between two of ten lifters).
pub const DEFAULT_CROSS_PHASE: f64 = 18.0;
/// Leg length of a named configuration's lifters as a fraction of the radius (50 mm in the
/// 500 mm drum).
pub const LIFTER_LEG_OF_RADIUS: f64 = 0.2;

/// One L-shaped lifter: a radial leg from the shell inwards, then a tip leg perpendicular to it
/// pointing in the direction of rotation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Lifter {
    /// Mounting angle of the radial leg at t = 0, degrees (study convention).
    pub angle_deg: f64,
    /// Radial leg length from the shell inwards, m.
    pub radial_leg: f64,
    /// Tip leg length, m.
    pub tip_leg: f64,
}

/// One cross-shaped internal: `arms` arms of equal length from its centre.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Cross {
    /// Centre x at t = 0, m.
    pub x: f64,
    /// Centre y at t = 0, m.
    pub y: f64,
    /// Arm length from the centre, m.
    pub arm_length: f64,
    /// Angle of the first arm, degrees (study convention).
    pub orientation_deg: f64,
    /// Number of arms, evenly spaced (4 for a cross).
    pub arms: usize,
}

/// An impossible drum; the message names the `[drum]` key (as the input files spell it).
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum GeometryError {
    /// A size that must be positive (or >= 0) is not.
    #[error("[drum] {key} = {value} m must be {rule} and finite")]
    Size {
        /// The key, e.g. `diameter_m`.
        key: &'static str,
        /// The value.
        value: f64,
        /// `positive` or `>= 0`.
        rule: &'static str,
    },
    /// A configuration name that is not `nL+mI` with a known layout of internals.
    #[error("[drum] configuration = \"{name}\": {why}")]
    Configuration {
        /// The name given.
        name: String,
        /// What is wrong and the fix.
        why: String,
    },
    /// A lifter or cross that does not fit, or internals that overlap.
    #[error("[drum] {0}")]
    Internals(String),
}

/// Lifters and internals of a configuration name `nL+mI`, if it is of that form.
pub fn parse_configuration(name: &str) -> Option<(usize, usize)> {
    let (l, i) = name.split_once('+')?;
    let l = l.strip_suffix('L')?.parse().ok()?;
    let i = i.strip_suffix('I')?.parse().ok()?;
    Some((l, i))
}

/// `count` lifters evenly spaced from `phase_deg`, with legs `radial_leg` and `tip_leg` m.
pub fn even_lifters(count: usize, phase_deg: f64, radial_leg: f64, tip_leg: f64) -> Vec<Lifter> {
    (0..count)
        .map(|k| Lifter {
            angle_deg: phase_deg + 360.0 * k as f64 / count as f64,
            radial_leg,
            tip_leg,
        })
        .collect()
}

/// The crosses of the study's layouts of `count` internals (0, 1 or 4) in a drum of `radius`,
/// the first arm at `phase_deg`; `None` for another count.
pub fn study_crosses(count: usize, radius: f64, phase_deg: f64) -> Option<Vec<Cross>> {
    match count {
        0 => Some(vec![]),
        1 => Some(vec![Cross {
            x: 0.0,
            y: 0.0,
            arm_length: 0.6 * radius, // 150 mm
            orientation_deg: phase_deg,
            arms: 4,
        }]),
        4 => Some(
            (0..4)
                .map(|k| {
                    let a = phase_deg + 90.0 * k as f64;
                    let c = polar(a, 0.48 * radius); // 120 mm
                    Cross {
                        x: c.x,
                        y: c.y,
                        arm_length: 0.28 * radius, // 70 mm
                        orientation_deg: a,
                        arms: 4,
                    }
                })
                .collect(),
        ),
        _ => None,
    }
}

/// Lifters and crosses of configuration `name` (`nL+mI`) in a drum of `radius` m.
pub fn study_layout(
    name: &str,
    radius: f64,
    lifter_phase_deg: f64,
    cross_phase_deg: f64,
) -> Result<(Vec<Lifter>, Vec<Cross>), GeometryError> {
    let bad = |why: String| GeometryError::Configuration {
        name: name.into(),
        why,
    };
    let (nl, ni) = parse_configuration(name)
        .ok_or_else(|| bad("not of the form nL+mI: use 0L+0I, 10L+0I, 10L+1I or 10L+4I".into()))?;
    let leg = LIFTER_LEG_OF_RADIUS * radius;
    let lifters = even_lifters(nl, lifter_phase_deg, leg, leg);
    let crosses =
        study_crosses(ni, radius, lifter_phase_deg + cross_phase_deg).ok_or_else(|| {
            bad(format!(
                "{ni} internals is not a known layout (0, 1 or 4); list them under [[drum.crosses]]"
            ))
        })?;
    Ok((lifters, crosses))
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
    pub lifters: Vec<Lifter>,
    /// Crosses.
    pub crosses: Vec<Cross>,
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
    // Rounding leaves collinear segments (opposite lifters at an oblique phase) with tiny
    // crossed signs: below this they count as collinear and the distances decide.
    let eps = 1e-9 * ((a1 - a0).norm() + (b1 - b0).norm()).powi(2);
    let crossed = |p: f64, q: f64| p.abs() > eps && q.abs() > eps && p * q < 0.0;
    if crossed(d1, d2) && crossed(d3, d4) {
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
    /// A validated drum of `radius` and `length` m with these internals.
    pub fn new(
        name: impl Into<String>,
        radius: f64,
        length: f64,
        plate_thickness: f64,
        lifters: Vec<Lifter>,
        crosses: Vec<Cross>,
    ) -> Result<Self, GeometryError> {
        let size = |key, value: f64, positive: bool| {
            let ok = value.is_finite() && if positive { value > 0.0 } else { value >= 0.0 };
            match ok {
                true => Ok(()),
                false => Err(GeometryError::Size {
                    key,
                    value,
                    rule: if positive { "positive" } else { ">= 0" },
                }),
            }
        };
        size("diameter_m", 2.0 * radius, true)?;
        size("length_m", length, true)?;
        size("plate_thickness_m", plate_thickness, false)?;
        let g = DrumGeometry {
            name: name.into(),
            radius,
            length,
            plate_thickness,
            lifters,
            crosses,
        };
        g.validate()?;
        Ok(g)
    }

    /// A named configuration `nL+mI` (internals 0, 1 or 4, as the study's drums) in a drum of
    /// `diameter` x `length` m: lifters with legs 0.2 of the radius from `lifter_phase_deg`,
    /// crosses at `cross_phase_deg` after lifter 1, plates of the default thickness.
    pub fn configuration(
        name: &str,
        diameter: f64,
        length: f64,
        lifter_phase_deg: f64,
        cross_phase_deg: f64,
    ) -> Result<Self, GeometryError> {
        let radius = 0.5 * diameter;
        let (lifters, crosses) = study_layout(name, radius, lifter_phase_deg, cross_phase_deg)?;
        Self::new(
            name,
            radius,
            length,
            DEFAULT_PLATE_THICKNESS,
            lifters,
            crosses,
        )
    }

    /// One of the named configurations in the study's 500 mm x 150 mm drum.
    pub fn named(configuration: &str) -> Result<Self, GeometryError> {
        Self::configuration(
            configuration,
            STUDY_DIAMETER,
            STUDY_LENGTH,
            0.0,
            DEFAULT_CROSS_PHASE,
        )
    }

    fn validate(&self) -> Result<(), GeometryError> {
        let err = GeometryError::Internals;
        let half = 0.5 * self.plate_thickness;
        for (k, l) in self.lifters.iter().enumerate() {
            if !(l.radial_leg > 0.0 && l.radial_leg < self.radius - half) {
                return Err(err(format!(
                    "lifter {}: radial_leg_m = {} must lie between 0 and the drum radius {} m",
                    k + 1,
                    l.radial_leg,
                    self.radius
                )));
            }
            if l.tip_leg.is_nan() || l.tip_leg < 0.0 {
                return Err(err(format!(
                    "lifter {}: tip_leg_m = {} must be >= 0",
                    k + 1,
                    l.tip_leg
                )));
            }
        }
        for (k, c) in self.crosses.iter().enumerate() {
            if c.arms == 0 || c.arm_length.is_nan() || c.arm_length <= 0.0 {
                return Err(err(format!(
                    "cross {}: needs arms >= 1 and arm_length_m > 0 (got {} arms of {} m)",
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
                    "{} reaches radius {:.4} m, outside the drum (radius {} m): shorten it",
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
                                "{} and {} overlap: change their angles, sizes or the cross \
                                 phase",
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
    fn impossible_geometry_is_an_error_naming_the_key() {
        let lifter = Lifter {
            angle_deg: 0.0,
            radial_leg: 0.3,
            tip_leg: 0.05,
        };
        let e = DrumGeometry::new("x", 0.25, 0.15, 0.002, vec![lifter], vec![])
            .unwrap_err()
            .to_string();
        assert!(e.contains("radial_leg_m = 0.3"), "{e}");
        let cross = |x, o| Cross {
            x,
            y: 0.0,
            arm_length: 0.1,
            orientation_deg: o,
            arms: 4,
        };
        let e = DrumGeometry::new(
            "x",
            0.25,
            0.15,
            0.002,
            vec![],
            vec![cross(0.0, 0.0), cross(0.05, 45.0)],
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("overlap"), "{e}");
        let e = DrumGeometry::configuration("0L+0I", -0.5, 0.15, 0.0, 18.0).unwrap_err();
        assert!(e.to_string().contains("diameter_m = -0.5"), "{e}");
        let e = DrumGeometry::configuration("0L+0I", 0.5, 0.0, 0.0, 18.0).unwrap_err();
        assert!(e.to_string().contains("length_m = 0"), "{e}");
    }

    #[test]
    fn opposite_lifters_at_an_oblique_phase_do_not_overlap() {
        for phase in [12.0, 33.3, 47.0] {
            let g = DrumGeometry::configuration("10L+0I", 0.5, 0.15, phase, 18.0);
            assert!(g.is_ok(), "phase {phase}: {g:?}");
        }
        let a = |x: f64, y: f64| Vector2::new(x, y);
        assert_eq!(
            segment_distance(a(-1.0, 0.0), a(1.0, 0.0), a(0.0, -1.0), a(0.0, 1.0)),
            0.0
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
