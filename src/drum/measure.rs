//! Direct geometric measurements on particle positions: the free-surface angle of a rolling bed
//! and the packing fraction of a region (the cross-checks of the image pipeline, guide 4.1).

use nalgebra::Vector3;

/// A straight-line fit of the free surface.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurfaceFit {
    /// Inclination in degrees, positive for a surface rising towards +x (the viewer's left in
    /// the front view, where a clockwise drum carries the bed up).
    pub angle_deg: f64,
    /// Number of surface points fitted.
    pub points: usize,
    /// Root-mean-square residual, m.
    pub residual: f64,
}

/// Least-squares line y = a x + b; returns (a, b, rms residual).
pub fn fit_line(xs: &[f64], ys: &[f64]) -> Option<(f64, f64, f64)> {
    let n = xs.len();
    if n < 3 {
        return None;
    }
    let nf = n as f64;
    let (mx, my) = (xs.iter().sum::<f64>() / nf, ys.iter().sum::<f64>() / nf);
    let sxx: f64 = xs.iter().map(|x| (x - mx).powi(2)).sum();
    if sxx == 0.0 {
        return None;
    }
    let sxy: f64 = xs.iter().zip(ys).map(|(x, y)| (x - mx) * (y - my)).sum();
    let a = sxy / sxx;
    let b = my - a * mx;
    let rms = (xs
        .iter()
        .zip(ys)
        .map(|(x, y)| (y - a * x - b).powi(2))
        .sum::<f64>()
        / nf)
        .sqrt();
    Some((a, b, rms))
}

/// Free-surface angle of the bed in a plain drum of radius `drum_radius` from the particle
/// centres (`positions`, `radii`).
///
/// Rule (documented choice): the cross-section is cut into vertical columns one mean diameter
/// wide; in each column the surface point is the top (centre y + radius) of the highest
/// particle that has at least two neighbours within 1.1 mean diameters in the (x, y) plane
/// (this drops airborne particles); columns whose centre lies within `margin` x radius of the
/// wall are excluded (default 0.15: the surface bends there); a least-squares line is fitted.
pub fn surface_angle(
    positions: &[Vector3<f64>],
    radii: &[f64],
    drum_radius: f64,
    margin: f64,
) -> Option<SurfaceFit> {
    surface_angle_within(positions, radii, drum_radius, margin, f64::INFINITY)
}

/// `surface_angle` of the particles whose gap to the front wall z = 0 is at most `depth` m:
/// the layer a camera sees through the front wall (compare with rendered frames).
pub fn surface_angle_within(
    positions: &[Vector3<f64>],
    radii: &[f64],
    drum_radius: f64,
    margin: f64,
    depth: f64,
) -> Option<SurfaceFit> {
    let n = positions.len();
    if n == 0 {
        return None;
    }
    let d = 2.0 * radii.iter().sum::<f64>() / n as f64;
    let reach = (1.1 * d).powi(2);
    // Neighbour counts in the cross-section via a coarse grid.
    let cell = 1.1 * d;
    let key = |p: &Vector3<f64>| {
        (
            ((p.x + drum_radius) / cell).floor() as i64,
            ((p.y + drum_radius) / cell).floor() as i64,
        )
    };
    let mut grid: std::collections::HashMap<(i64, i64), Vec<usize>> = Default::default();
    for (i, p) in positions.iter().enumerate() {
        grid.entry(key(p)).or_default().push(i);
    }
    let supported = |i: usize| {
        let (cx, cy) = key(&positions[i]);
        let mut count = 0;
        for dx in -1..=1 {
            for dy in -1..=1 {
                if let Some(v) = grid.get(&(cx + dx, cy + dy)) {
                    for &j in v {
                        if j != i && (positions[i].xy() - positions[j].xy()).norm_squared() < reach
                        {
                            count += 1;
                        }
                    }
                }
            }
        }
        count >= 2
    };
    let limit = drum_radius * (1.0 - margin);
    let ncol = (2.0 * limit / d).floor() as usize;
    let mut top = vec![f64::NEG_INFINITY; ncol];
    for (i, p) in positions.iter().enumerate() {
        if p.x.abs() >= limit || p.z - radii[i] > depth {
            continue;
        }
        let c = (((p.x + limit) / d) as usize).min(ncol.saturating_sub(1));
        let y = p.y + radii[i];
        if y > top[c] && supported(i) {
            top[c] = y;
        }
    }
    let (mut xs, mut ys) = (Vec::new(), Vec::new());
    for (c, &y) in top.iter().enumerate() {
        if y.is_finite() {
            xs.push(-limit + (c as f64 + 0.5) * d);
            ys.push(y);
        }
    }
    let (a, _, rms) = fit_line(&xs, &ys)?;
    Some(SurfaceFit {
        angle_deg: a.atan().to_degrees(),
        points: xs.len(),
        residual: rms,
    })
}

/// Solid fraction of the axis-aligned box [lo, hi] counting each particle by the fraction of
/// its bounding cube (edge = its diameter) inside the box (Hoomans et al. 1996).
pub fn packing_fraction(
    positions: &[Vector3<f64>],
    radii: &[f64],
    lo: Vector3<f64>,
    hi: Vector3<f64>,
) -> f64 {
    let vol = (hi - lo).product();
    let mut solid = 0.0;
    for (p, &r) in positions.iter().zip(radii) {
        let mut frac = 1.0;
        for k in 0..3 {
            let overlap = ((p[k] + r).min(hi[k]) - (p[k] - r).max(lo[k])).max(0.0);
            frac *= overlap / (2.0 * r);
        }
        solid += frac * 4.0 / 3.0 * std::f64::consts::PI * r.powi(3);
    }
    solid / vol
}

/// Particles held by one lifter (guide 4.2: in simulations the final discharge angle is the
/// tip angle at which this count drops to zero).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LifterHoldup {
    /// Lifter index (0 = lifter 1).
    pub lifter: usize,
    /// Mounting angle of the radial leg, degrees in [0, 360) (9 o'clock = 0, clockwise).
    pub mounting_deg: f64,
    /// Polar angle of the free end of the tip leg, degrees in [0, 360): the angle the image
    /// pipeline reports by default.
    pub tip_deg: f64,
    /// Particles whose centre lies in the pocket: radially along the radial leg, tangentially
    /// between the radial leg and the tip leg (in the direction of rotation).
    pub particles: usize,
}

/// The holdup of every lifter with the drum turned by `drum_angle` rad.
pub fn lifter_holdup(
    positions: &[Vector3<f64>],
    geometry: &super::geometry::DrumGeometry,
    drum_angle: f64,
) -> Vec<LifterHoldup> {
    geometry
        .lifters
        .iter()
        .enumerate()
        .map(|(k, l)| {
            let phi = l.angle_deg.to_radians() + drum_angle;
            let (s, c) = phi.sin_cos();
            let inner = geometry.radius - l.radial_leg;
            let particles = positions
                .iter()
                .filter(|p| {
                    let radial = c * p.x + s * p.y;
                    let tangential = -s * p.x + c * p.y;
                    radial > inner
                        && radial < geometry.radius
                        && tangential > 0.0
                        && tangential < l.tip_leg
                })
                .count();
            LifterHoldup {
                lifter: k,
                mounting_deg: phi.to_degrees().rem_euclid(360.0),
                tip_deg: (phi + (l.tip_leg / inner).atan())
                    .to_degrees()
                    .rem_euclid(360.0),
                particles,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    #[test]
    fn lifter_pocket_counts_only_particles_inside() {
        let g = super::super::geometry::DrumGeometry::named("10L+0I").unwrap();
        // Lifter 1 at 9 o'clock (+x): pocket x in (0.20, 0.25), y in (0, 0.05).
        let pos = [
            Vector3::new(0.225, 0.02, 0.07),  // inside
            Vector3::new(0.225, -0.02, 0.07), // below the radial leg: outside
            Vector3::new(0.19, 0.02, 0.07),   // inside the tip leg radius: outside
        ];
        let h = lifter_holdup(&pos, &g, 0.0);
        assert_eq!(h[0].particles, 1);
        assert!((h[0].tip_deg - (0.05f64 / 0.20).atan().to_degrees()).abs() < 1e-9);
        // A quarter turn later lifter 1 is at 12 o'clock and the same points are outside.
        let h = lifter_holdup(&pos, &g, std::f64::consts::FRAC_PI_2);
        assert_eq!(h[0].particles, 0);
        assert!((h[0].mounting_deg - 90.0).abs() < 1e-9);
    }

    use super::*;

    #[test]
    fn tilted_lattice_surface_angle() {
        // A bed of touching discs below a line at 30 degrees rising towards +x.
        let (r, big) = (0.005, 0.25);
        let slope = 30f64.to_radians().tan();
        let mut pos = Vec::new();
        let mut k = 0;
        let mut x = -0.2;
        while x < 0.2 {
            let mut y = -0.2;
            while y < slope * x - r {
                pos.push(Vector3::new(x, y, 0.075 + 0.001 * (k % 3) as f64));
                y += 2.0 * r;
                k += 1;
            }
            x += 2.0 * r;
        }
        let radii = vec![r; pos.len()];
        let fit = surface_angle(&pos, &radii, big, 0.15).unwrap();
        assert!((fit.angle_deg - 30.0).abs() < 1.5, "{fit:?}");
        // An airborne particle high above does not change the fit.
        let mut p2 = pos.clone();
        p2.push(Vector3::new(0.0, 0.15, 0.075));
        let mut r2 = radii.clone();
        r2.push(r);
        let fit2 = surface_angle(&p2, &r2, big, 0.15).unwrap();
        assert_eq!(fit.angle_deg, fit2.angle_deg);
    }

    #[test]
    fn packing_of_a_cubic_lattice() {
        // Simple cubic packing of touching spheres: pi/6 with bounding cubes counted exactly.
        let r = 0.005;
        let mut pos = Vec::new();
        for i in 0..10 {
            for j in 0..10 {
                for k in 0..10 {
                    pos.push(Vector3::new(i as f64, j as f64, k as f64) * (2.0 * r));
                }
            }
        }
        let radii = vec![r; pos.len()];
        let phi = packing_fraction(&pos, &radii, Vector3::repeat(0.02), Vector3::repeat(0.06));
        assert!((phi - std::f64::consts::PI / 6.0).abs() < 1e-9, "{phi}");
    }
}
