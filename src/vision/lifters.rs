//! Lifter geometry in the image and pocket occupancy.
//!
//! An L-lifter k is mounted on the shell at angular position theta_k(t) = phase + k 360/N +
//! 6 n t degrees (n in rpm, t in s; positive in the rotation sense). Its radial leg runs from
//! the shell inwards by `radial_leg_m`; its tip leg, `tip_leg_m` long, leaves the inner end of
//! the radial leg perpendicular to it, pointing in the direction of rotation. The pocket is the
//! region bounded by the radial leg, the tip leg and the shell: in the lifter frame, tangential
//! offset u from 0 (radial leg) to the tip-leg length (direction of rotation) and radial
//! coordinate v from R - radial_leg (tip leg) outwards to the shell.

use serde::{Deserialize, Serialize};

use super::binarize::BinaryDrum;
use super::{DrumCircle, RotationSense, point_at_angle};

/// Which angle of a lifter is reported.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AngleReference {
    /// The polar angle of the free end of the tip leg seen from the drum centre (the study's
    /// "lifter tip"); equals the mounting angle + atan(tip_leg / (R - radial_leg)).
    #[default]
    TipEnd,
    /// The angle at which the radial leg is mounted on the shell.
    Mounting,
}

/// Drum and lifter dimensions (metres), guide section 2.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LifterGeometry {
    /// Inner drum radius R, m.
    pub drum_radius_m: f64,
    /// Number of lifters N, evenly spaced.
    pub count: usize,
    /// Radial leg length, m.
    pub radial_leg_m: f64,
    /// Tip leg length, m.
    pub tip_leg_m: f64,
    /// Plate thickness, m.
    pub plate_thickness_m: f64,
}

impl Default for LifterGeometry {
    /// The study's 10L drum: R = 0.25 m, 10 lifters, 50 mm legs, 2 mm plates.
    fn default() -> Self {
        LifterGeometry {
            drum_radius_m: 0.25,
            count: 10,
            radial_leg_m: 0.05,
            tip_leg_m: 0.05,
            plate_thickness_m: 0.002,
        }
    }
}

/// One lifter placed in an image, pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlacedLifter {
    /// Mounting angle, radians (module convention).
    pub mounting_rad: f64,
    /// Point on the shell where the radial leg starts.
    pub mount: (f64, f64),
    /// Inner end of the radial leg (the corner of the L).
    pub corner: (f64, f64),
    /// Free end of the tip leg.
    pub tip: (f64, f64),
    /// Unit radial direction (outwards) in image coordinates.
    pub e_r: (f64, f64),
    /// Unit direction of rotation at the lifter in image coordinates.
    pub e_t: (f64, f64),
    /// Inner radius of the tip leg's line, pixels (R - radial leg).
    pub v_tip: f64,
    /// Tip leg length, pixels.
    pub tip_len: f64,
    /// Plate thickness, pixels.
    pub thickness: f64,
}

impl LifterGeometry {
    /// Mounting angle of lifter `k` (0-based; k = 0 is "lifter 1") at time `t_s`, degrees.
    pub fn mounting_angle_deg(&self, k: usize, t_s: f64, phase_deg: f64, speed_rpm: f64) -> f64 {
        phase_deg + k as f64 * 360.0 / self.count as f64 + 6.0 * speed_rpm * t_s
    }

    /// Angle between the mounting point and the tip end seen from the centre, degrees.
    pub fn tip_offset_deg(&self) -> f64 {
        self.tip_leg_m
            .atan2(self.drum_radius_m - self.radial_leg_m)
            .to_degrees()
    }

    /// The reported angle (degrees) for a mounting angle (degrees).
    pub fn reported_angle_deg(&self, mounting_deg: f64, reference: AngleReference) -> f64 {
        match reference {
            AngleReference::TipEnd => mounting_deg + self.tip_offset_deg(),
            AngleReference::Mounting => mounting_deg,
        }
    }

    /// Place a lifter with mounting angle `mounting_deg` in an image with drum `circle`; the
    /// pixel scale is `circle.radius / drum_radius_m`.
    pub fn place(
        &self,
        circle: &DrumCircle,
        sense: RotationSense,
        mounting_deg: f64,
    ) -> PlacedLifter {
        let scale = circle.radius / self.drum_radius_m;
        let th = mounting_deg.to_radians();
        let s = sense.mirror_sign();
        let e_r = (-s * th.cos(), -th.sin());
        let e_t = (s * th.sin(), -th.cos());
        let v_tip = circle.radius - self.radial_leg_m * scale;
        let tip_len = self.tip_leg_m * scale;
        let corner = point_at_angle(circle, sense, th, v_tip);
        PlacedLifter {
            mounting_rad: th,
            mount: point_at_angle(circle, sense, th, circle.radius),
            corner,
            tip: (corner.0 + tip_len * e_t.0, corner.1 + tip_len * e_t.1),
            e_r,
            e_t,
            v_tip,
            tip_len,
            thickness: self.plate_thickness_m * scale,
        }
    }
}

impl PlacedLifter {
    /// Lifter-frame coordinates (u along the direction of rotation from the radial leg, v
    /// along the outward radial direction from the centre) of image point (x, y).
    pub fn frame_coords(&self, circle: &DrumCircle, x: f64, y: f64) -> (f64, f64) {
        let (dx, dy) = (x - circle.cx, y - circle.cy);
        (
            dx * self.e_t.0 + dy * self.e_t.1,
            dx * self.e_r.0 + dy * self.e_r.1,
        )
    }

    /// Whether image point (x, y) lies in the pocket, keeping `margin_px` beyond the plates'
    /// half thickness clear of the radial and tip legs.
    pub fn in_pocket(&self, circle: &DrumCircle, x: f64, y: f64, margin_px: f64) -> bool {
        let (u, v) = self.frame_coords(circle, x, y);
        let clear = 0.5 * self.thickness + margin_px;
        u >= clear
            && u <= self.tip_len
            && v >= self.v_tip + clear
            && (x - circle.cx).hypot(y - circle.cy) <= circle.radius
    }
}

/// Fraction (0..1) of the pocket's pixels inside the analysed disc of `drum` that are set in
/// `mask` (the cleaned bed-class mask in crop coordinates), and the number of pocket pixels
/// (analysis pixels; `lifter` and `margin_px` are in crop coordinates too).
/// Plates are excluded by `margin_px` (see [`PlacedLifter::in_pocket`]); the shell side is cut
/// by the rim exclusion of the binarization.
pub fn pocket_occupancy(
    drum: &BinaryDrum,
    mask: &image::GrayImage,
    lifter: &PlacedLifter,
    margin_px: f64,
) -> (f64, usize) {
    let c = drum.circle;
    let corners = [
        (lifter.v_tip, 0.0),
        (lifter.v_tip, lifter.tip_len),
        (c.radius, 0.0),
        (c.radius, lifter.tip_len),
    ]
    .map(|(v, u)| {
        (
            c.cx + v * lifter.e_r.0 + u * lifter.e_t.0,
            c.cy + v * lifter.e_r.1 + u * lifter.e_t.1,
        )
    });
    let (w, h) = mask.dimensions();
    let xs = corners.iter().map(|p| p.0);
    let ys = corners.iter().map(|p| p.1);
    let x0 = xs.clone().fold(f64::INFINITY, f64::min).floor().max(0.0) as u32;
    let x1 = (xs.fold(f64::NEG_INFINITY, f64::max).ceil().max(0.0) as u32).min(w.saturating_sub(1));
    let y0 = ys.clone().fold(f64::INFINITY, f64::min).floor().max(0.0) as u32;
    let y1 = (ys.fold(f64::NEG_INFINITY, f64::max).ceil().max(0.0) as u32).min(h.saturating_sub(1));
    let (mut total, mut set) = (0usize, 0usize);
    let stride = w as usize;
    for y in y0..=y1 {
        let Some((a, b)) = drum.spans.get(y as usize).copied().flatten() else {
            continue;
        };
        let row = &mask.as_raw()[y as usize * stride..][..stride];
        for x in x0.max(a)..=x1.min(b) {
            if lifter.in_pocket(&c, f64::from(x), f64::from(y), margin_px) {
                total += 1;
                set += usize::from(row[x as usize] != 0);
            }
        }
    }
    (
        if total == 0 {
            0.0
        } else {
            set as f64 / total as f64
        },
        total,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lifter_at_9_oclock_has_its_tip_leg_pointing_up_and_tip_angle_offset() {
        let g = LifterGeometry::default();
        let c = DrumCircle {
            cx: 300.0,
            cy: 300.0,
            radius: 250.0,
        }; // 1000 px/m
        let l = g.place(&c, RotationSense::Clockwise, 0.0);
        assert!((l.mount.0 - 50.0).abs() < 1e-9 && (l.mount.1 - 300.0).abs() < 1e-9);
        assert!((l.corner.0 - 100.0).abs() < 1e-9);
        assert!((l.tip.0 - 100.0).abs() < 1e-9 && (l.tip.1 - 250.0).abs() < 1e-9);
        let tip_polar =
            crate::vision::angle_of_point(&c, RotationSense::Clockwise, l.tip.0, l.tip.1);
        assert!((tip_polar.to_degrees() - g.tip_offset_deg()).abs() < 1e-9);
        assert!((g.tip_offset_deg() - (50f64 / 200.0).atan().to_degrees()).abs() < 1e-12);
        // The pocket is above the radial leg, between it and the tip leg.
        assert!(l.in_pocket(&c, 75.0, 275.0, 1.0));
        assert!(!l.in_pocket(&c, 75.0, 325.0, 1.0));
        assert!(!l.in_pocket(&c, 120.0, 275.0, 1.0));
        assert!((g.mounting_angle_deg(3, 2.0, 10.0, 5.0) - (10.0 + 108.0 + 60.0)).abs() < 1e-12);
    }
}
