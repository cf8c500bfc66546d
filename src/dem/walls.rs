//! Rigid walls with a prescribed rotation (guide 1.5).
//!
//! A wall is a shape given in its body frame plus a `Motion`: a rotation about an axis parallel
//! to z. Contacts are found in the body frame and turned back into the world frame. Shapes are
//! one enum (static dispatch in the hot loop); each contact carries a feature key so that its
//! tangential history survives from step to step. A triangle mesh fits the same interface
//! (features = triangles) and is the next shape to add.

use nalgebra::{Vector2, Vector3};
use thiserror::Error;

/// A wall's geometry is not usable; each names the wall, the value and what would fix it.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum WallError {
    /// A cylinder's radius is not positive.
    #[error("wall '{wall}': cylinder radius = {radius} m must be positive")]
    CylinderRadius {
        /// The wall's name.
        wall: String,
        /// The radius given, m.
        radius: f64,
    },
    /// A plane's normal is not a unit vector.
    #[error("wall '{wall}': plane normal has length {length}, must be a unit vector")]
    PlaneNormal {
        /// The wall's name.
        wall: String,
        /// The normal's length.
        length: f64,
    },
    /// A polyline has fewer than two points.
    #[error("wall '{wall}': a polyline needs at least two points, it has {points}")]
    PolylinePoints {
        /// The wall's name.
        wall: String,
        /// Points given.
        points: usize,
    },
    /// A polyline's thickness is negative or not a number.
    #[error("wall '{wall}': thickness = {thickness} m must be >= 0")]
    Thickness {
        /// The wall's name.
        wall: String,
        /// The thickness given, m.
        thickness: f64,
    },
    /// Two consecutive points of a polyline coincide.
    #[error(
        "wall '{wall}': polyline has a zero-length segment at point {index}: remove the repeated point"
    )]
    ZeroSegment {
        /// The wall's name.
        wall: String,
        /// Index of the repeated point.
        index: usize,
    },
}

/// Most wall contacts one particle may have at once.
pub const MAX_WALL_CONTACTS: usize = 8;

/// Geometry of a wall in its body frame.
#[derive(Clone, Debug, PartialEq)]
pub enum Shape {
    /// Inside of a cylinder with axis along z through `centre` (x, y); particles live inside.
    Cylinder {
        /// Axis position (x, y), m.
        centre: Vector2<f64>,
        /// Inner radius, m.
        radius: f64,
    },
    /// Infinite plane; particles live on the side `normal` points to.
    Plane {
        /// A point on the plane, m.
        point: Vector3<f64>,
        /// Unit normal towards the particles.
        normal: Vector3<f64>,
    },
    /// An open polyline in the (x, y) cross-section, extruded along z, made of plates of
    /// thickness `thickness`: contact by point-to-segment distance minus half the thickness
    /// (a 2D capsule per segment, plate ends included). One polyline is one wall, so an L-shaped
    /// lifter is one wall and a shared corner gives one contact, not two.
    Polyline {
        /// Vertices (x, y), m; at least two.
        points: Vec<Vector2<f64>>,
        /// Plate thickness, m.
        thickness: f64,
    },
}

/// Prescribed rigid motion: rotation about the axis parallel to z through `centre`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Motion {
    /// Rotation axis position (x, y), m.
    pub centre: Vector2<f64>,
    /// Angular velocity about +z, rad/s (a clockwise drum seen from the front is positive).
    pub angular_velocity: f64,
    angle: f64,
    // cos and sin of `angle`, kept with it so contacts do not evaluate them per particle.
    cos: f64,
    sin: f64,
}

impl Motion {
    /// A wall that does not move.
    pub const FIXED: Motion = Motion {
        centre: Vector2::new(0.0, 0.0),
        angular_velocity: 0.0,
        angle: 0.0,
        cos: 1.0,
        sin: 0.0,
    };

    /// Rotation about the z axis through the origin at `angular_velocity` rad/s.
    pub fn rotating(angular_velocity: f64) -> Motion {
        Motion {
            angular_velocity,
            ..Motion::FIXED
        }
    }

    /// The same motion, turned to `angle` rad.
    pub fn at_angle(mut self, angle: f64) -> Motion {
        self.set_angle(angle);
        self
    }

    /// Current rotation angle, rad.
    pub fn angle(&self) -> f64 {
        self.angle
    }

    /// Sets the rotation angle, rad.
    pub fn set_angle(&mut self, angle: f64) {
        self.angle = angle;
        (self.sin, self.cos) = angle.sin_cos();
    }

    /// Advances the prescribed motion by `dt` s.
    pub fn advance(&mut self, dt: f64) {
        if self.angular_velocity != 0.0 {
            self.set_angle(self.angle + self.angular_velocity * dt);
        }
    }

    #[inline(always)]
    fn body_point(&self, p: &Vector3<f64>) -> Vector3<f64> {
        let (s, c) = (self.sin, self.cos);
        let (x, y) = (p.x - self.centre.x, p.y - self.centre.y);
        Vector3::new(c * x + s * y, -s * x + c * y, p.z)
    }

    #[inline(always)]
    fn rotate_to_world(&self, v: &Vector3<f64>) -> Vector3<f64> {
        let (s, c) = (self.sin, self.cos);
        Vector3::new(c * v.x - s * v.y, s * v.x + c * v.y, v.z)
    }

    /// Velocity of the wall material at world point `q`, m/s.
    #[inline(always)]
    pub fn velocity_at(&self, q: &Vector3<f64>) -> Vector3<f64> {
        let w = self.angular_velocity;
        Vector3::new(-w * (q.y - self.centre.y), w * (q.x - self.centre.x), 0.0)
    }

    /// Angular velocity vector, rad/s.
    #[inline(always)]
    pub fn omega(&self) -> Vector3<f64> {
        Vector3::new(0.0, 0.0, self.angular_velocity)
    }
}

/// One wall: shape, material index and motion.
#[derive(Clone, Debug, PartialEq)]
pub struct Wall {
    /// Name for errors and output, e.g. `shell`, `lifter_3`.
    pub name: String,
    /// Shape in the body frame.
    pub shape: Shape,
    /// Material index into the pair table.
    pub material: usize,
    /// Prescribed motion.
    pub motion: Motion,
}

/// A contact between a sphere and a wall feature, in world coordinates.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WallHit {
    /// Feature within the wall (0 for shells and planes, the segment for polylines).
    pub feature: u32,
    /// Unit normal from the wall towards the particle.
    pub normal: Vector3<f64>,
    /// Overlap, m (> 0).
    pub overlap: f64,
    /// Contact point on the wall surface, m.
    pub point: Vector3<f64>,
}

/// Closest point on segment a-b to p (2D): (raw parameter t, clamped point).
#[inline(always)]
fn project(a: &Vector2<f64>, b: &Vector2<f64>, p: &Vector2<f64>) -> (f64, Vector2<f64>) {
    let ab = b - a;
    let t = (p - a).dot(&ab) / ab.norm_squared();
    (t, a + ab * t.clamp(0.0, 1.0))
}

impl Wall {
    /// Checks the geometry; the error names the wall and the value.
    pub fn validate(&self) -> Result<(), WallError> {
        let wall = self.name.clone();
        match &self.shape {
            Shape::Cylinder { radius, .. }
                if radius.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) =>
            {
                Err(WallError::CylinderRadius {
                    wall,
                    radius: *radius,
                })
            }
            Shape::Plane { normal, .. }
                if normal.norm().is_nan() || (normal.norm() - 1.0).abs() > 1e-9 =>
            {
                Err(WallError::PlaneNormal {
                    wall,
                    length: normal.norm(),
                })
            }
            Shape::Polyline { points, thickness } => {
                if points.len() < 2 {
                    return Err(WallError::PolylinePoints {
                        wall,
                        points: points.len(),
                    });
                }
                if !thickness.is_finite() || *thickness < 0.0 {
                    return Err(WallError::Thickness {
                        wall,
                        thickness: *thickness,
                    });
                }
                if let Some(k) = points.windows(2).position(|w| (w[1] - w[0]).norm() == 0.0) {
                    return Err(WallError::ZeroSegment { wall, index: k + 1 });
                }
                Ok(())
            }
            _ => Ok(()),
        }
    }

    /// Distance from the particle surface to the wall surface, m (negative when overlapping);
    /// used to list candidate walls.
    pub fn gap(&self, p: &Vector3<f64>, radius: f64) -> f64 {
        let b = self.motion.body_point(p);
        match &self.shape {
            Shape::Cylinder { centre, radius: rc } => {
                rc - (Vector2::new(b.x, b.y) - centre).norm() - radius
            }
            Shape::Plane { point, normal } => (b - point).dot(normal) - radius,
            Shape::Polyline { points, thickness } => {
                let q = Vector2::new(b.x, b.y);
                points
                    .windows(2)
                    .map(|s| (q - project(&s[0], &s[1], &q).1).norm())
                    .fold(f64::INFINITY, f64::min)
                    - 0.5 * thickness
                    - radius
            }
        }
    }

    /// Largest distance of the shape from the rotation axis, m (bounds how far the wall moves
    /// per radian); zero for shapes the rotation maps onto themselves.
    pub fn moving_radius(&self) -> f64 {
        match &self.shape {
            Shape::Cylinder { centre, .. } => (centre - self.motion.centre).norm(),
            Shape::Plane { normal, .. } => {
                if normal.x == 0.0 && normal.y == 0.0 {
                    0.0
                } else {
                    f64::INFINITY
                }
            }
            Shape::Polyline { points, thickness } => {
                points
                    .iter()
                    .map(|q| (q - self.motion.centre).norm())
                    .fold(0.0, f64::max)
                    + 0.5 * thickness
            }
        }
    }

    /// Contacts of a sphere (centre `p`, radius `radius`) with this wall; calls `hit` for each.
    #[inline(always)]
    pub fn contacts(&self, p: &Vector3<f64>, radius: f64, mut hit: impl FnMut(WallHit)) {
        let b = self.motion.body_point(p);
        match &self.shape {
            Shape::Cylinder { centre, radius: rc } => {
                let d = Vector2::new(b.x - centre.x, b.y - centre.y);
                let r = d.norm();
                let overlap = radius + r - rc;
                if overlap > 0.0 && r > 0.0 {
                    let nb = Vector3::new(-d.x / r, -d.y / r, 0.0);
                    let pb = Vector3::new(centre.x + d.x / r * rc, centre.y + d.y / r * rc, b.z);
                    hit(self.world_hit(0, &nb, overlap, &pb));
                }
            }
            Shape::Plane { point, normal } => {
                let overlap = radius - (b - point).dot(normal);
                if overlap > 0.0 {
                    let pb = b - normal * (radius - overlap);
                    hit(self.world_hit(0, normal, overlap, &pb));
                }
            }
            Shape::Polyline { points, thickness } => {
                let q = Vector2::new(b.x, b.y);
                let half = 0.5 * thickness;
                let last = points.len() - 2;
                for k in 0..=last {
                    let (t, c) = project(&points[k], &points[k + 1], &q);
                    // A shared vertex belongs to the earlier segment, and only when the later
                    // segment also ends there; otherwise the neighbour's face covers it.
                    if t <= 0.0 && k > 0 {
                        continue;
                    }
                    if t >= 1.0 && k < last && project(&points[k + 1], &points[k + 2], &q).0 > 0.0 {
                        continue;
                    }
                    let d = q - c;
                    let dist = d.norm();
                    let overlap = radius + half - dist;
                    if overlap > 0.0 && dist > 0.0 {
                        let nb = Vector3::new(d.x / dist, d.y / dist, 0.0);
                        let pb = Vector3::new(c.x + nb.x * half, c.y + nb.y * half, b.z);
                        hit(self.world_hit(k as u32, &nb, overlap, &pb));
                    }
                }
            }
        }
    }

    #[inline(always)]
    fn world_hit(
        &self,
        feature: u32,
        normal_body: &Vector3<f64>,
        overlap: f64,
        point_body: &Vector3<f64>,
    ) -> WallHit {
        let m = &self.motion;
        let pw = m.rotate_to_world(point_body);
        WallHit {
            feature,
            normal: m.rotate_to_world(normal_body),
            overlap,
            point: Vector3::new(pw.x + m.centre.x, pw.y + m.centre.y, pw.z),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn collect(w: &Wall, p: Vector3<f64>, r: f64) -> Vec<WallHit> {
        let mut v = Vec::new();
        w.contacts(&p, r, |h| v.push(h));
        v
    }

    fn l_lifter() -> Wall {
        Wall {
            name: "L".into(),
            shape: Shape::Polyline {
                points: vec![
                    Vector2::new(0.0, 0.0),
                    Vector2::new(1.0, 0.0),
                    Vector2::new(1.0, 1.0),
                ],
                thickness: 0.0,
            },
            material: 0,
            motion: Motion::FIXED,
        }
    }

    #[test]
    fn convex_corner_gives_one_contact() {
        // Outside the corner at (1, 0): both segments end there.
        let h = collect(&l_lifter(), Vector3::new(1.1, -0.1, 0.0), 0.2);
        assert_eq!(h.len(), 1);
        let d = (0.02_f64).sqrt();
        assert!((h[0].overlap - (0.2 - d)).abs() < 1e-12);
    }

    #[test]
    fn concave_corner_touches_both_legs() {
        let h = collect(&l_lifter(), Vector3::new(0.9, 0.1, 0.0), 0.15);
        assert_eq!(h.len(), 2);
        for x in &h {
            assert!((x.overlap - 0.05).abs() < 1e-12);
        }
    }

    #[test]
    fn face_near_corner_is_not_double_counted() {
        // Below the first leg near its end: only the first leg's face, not the corner vertex.
        let h = collect(&l_lifter(), Vector3::new(0.95, -0.1, 0.0), 0.2);
        assert_eq!(h.len(), 1);
        assert_eq!(h[0].feature, 0);
        assert!((h[0].normal - Vector3::new(0.0, -1.0, 0.0)).norm() < 1e-12);
    }

    #[test]
    fn rotating_cylinder_contact_and_velocity() {
        let w = Wall {
            name: "shell".into(),
            shape: Shape::Cylinder {
                centre: Vector2::zeros(),
                radius: 1.0,
            },
            material: 0,
            motion: Motion::rotating(2.0).at_angle(0.7),
        };
        let h = collect(&w, Vector3::new(0.0, -0.95, 0.3), 0.1);
        assert_eq!(h.len(), 1);
        assert!((h[0].overlap - 0.05).abs() < 1e-12);
        assert!((h[0].normal - Vector3::new(0.0, 1.0, 0.0)).norm() < 1e-12);
        assert!((h[0].point - Vector3::new(0.0, -1.0, 0.3)).norm() < 1e-12);
        // Counter-clockwise in the xy plane at the bottom means moving +x.
        let v = w.motion.velocity_at(&h[0].point);
        assert!((v - Vector3::new(2.0, 0.0, 0.0)).norm() < 1e-12);
    }

    #[test]
    fn rotated_polyline_is_found_in_world() {
        let mut w = l_lifter();
        w.motion = Motion::FIXED.at_angle(std::f64::consts::FRAC_PI_2);
        // The first leg (0,0)-(1,0) now lies along +y.
        let h = collect(&w, Vector3::new(0.1, 0.5, 0.0), 0.15);
        assert_eq!(h.len(), 1);
        assert!((h[0].normal - Vector3::new(1.0, 0.0, 0.0)).norm() < 1e-12);
        assert!((w.gap(&Vector3::new(0.1, 0.5, 0.0), 0.15) + 0.05).abs() < 1e-12);
    }
}
