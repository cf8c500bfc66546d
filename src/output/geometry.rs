//! Plain geometric data shared by the writers and the renderer.

use serde::{Deserialize, Serialize};

/// A thin flat plate of the drum internals (a lifter leg, a cross arm, or a whole L-shaped
/// lifter), seen in the drum's cross-section and extruded along the whole drum length
/// (z from 0 to L).
///
/// `points` is a polyline in world (x, y), metres, at the current drum rotation: consecutive
/// points are joined by straight segments of width `thickness`. The shape matches the contact
/// model of guide 1.5: every segment is a 2-D capsule (point-to-segment distance <= thickness/2),
/// ends included.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Plate {
    /// Polyline vertices in world (x, y), metres. At least one point.
    pub points: Vec<[f64; 2]>,
    /// Plate thickness, metres (>= 0).
    pub thickness: f64,
}

impl Plate {
    /// The consecutive segments of the polyline as point pairs; a single point gives one
    /// degenerate segment (a round dot of diameter `thickness`).
    pub fn segments(&self) -> Vec<([f64; 2], [f64; 2])> {
        match self.points.as_slice() {
            [] => Vec::new(),
            [p] => vec![(*p, *p)],
            pts => pts.windows(2).map(|w| (w[0], w[1])).collect(),
        }
    }

    /// Why this plate is not drawable/writable, if it is not: no points, a non-finite
    /// coordinate, or a negative or non-finite thickness.
    pub fn problem(&self) -> Option<String> {
        if self.points.is_empty() {
            return Some("plate has no points".to_string());
        }
        if let Some(i) = self
            .points
            .iter()
            .position(|p| !p[0].is_finite() || !p[1].is_finite())
        {
            return Some(format!("point {i} is not finite: {:?}", self.points[i]));
        }
        if !(self.thickness.is_finite() && self.thickness >= 0.0) {
            return Some(format!(
                "thickness must be finite and >= 0 m, got {}",
                self.thickness
            ));
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn segments_of_an_l_shape_and_a_dot() {
        let l = Plate {
            points: vec![[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]],
            thickness: 0.002,
        };
        assert_eq!(
            l.segments(),
            vec![([0.0, 0.0], [1.0, 0.0]), ([1.0, 0.0], [1.0, 1.0])]
        );
        let dot = Plate {
            points: vec![[0.5, 0.5]],
            thickness: 0.002,
        };
        assert_eq!(dot.segments(), vec![([0.5, 0.5], [0.5, 0.5])]);
    }

    #[test]
    fn problems_are_named() {
        let empty = Plate {
            points: vec![],
            thickness: 0.002,
        };
        assert!(empty.problem().unwrap().contains("no points"));
        let neg = Plate {
            points: vec![[0.0, 0.0]],
            thickness: -1.0,
        };
        assert!(neg.problem().unwrap().contains("thickness"));
        let nan = Plate {
            points: vec![[0.0, 0.0], [f64::NAN, 0.0]],
            thickness: 0.002,
        };
        assert!(nan.problem().unwrap().contains("point 1"));
        let ok = Plate {
            points: vec![[0.0, 0.0], [0.1, 0.0]],
            thickness: 0.002,
        };
        assert_eq!(ok.problem(), None);
    }
}
