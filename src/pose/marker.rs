//! The object points of a square marker in OpenCV's `SOLVEPNP_IPPE_SQUARE` frame.
//!
//! The marker frame has its origin at the marker centre, x to the right, y up and z out of the
//! marker towards the camera. The corners come in the order the detector returns them (top
//! left, top right, bottom right, bottom left), which is the order `SOLVEPNP_IPPE_SQUARE`
//! requires: (−s/2, s/2, 0), (s/2, s/2, 0), (s/2, −s/2, 0), (−s/2, −s/2, 0).

use super::PoseError;
use nalgebra::Vector3;
use std::collections::BTreeMap;

/// Marker side lengths (metres, the black square): one for every id, or per id. Built from
/// command-line specs such as `0.05` (every id) and `3=0.095` (id 3), as `detect` and
/// `localize` take them.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MarkerLengths {
    /// The side of every id not listed in `per_id`, metres.
    pub all: Option<f64>,
    /// Sides of single ids, metres.
    pub per_id: BTreeMap<u32, f64>,
}

impl MarkerLengths {
    /// One side for every id, metres.
    ///
    /// # Errors
    /// [`PoseError::BadSideLength`] unless `side_m` is finite and positive.
    pub fn uniform(side_m: f64) -> Result<Self, PoseError> {
        check_side(side_m)?;
        Ok(Self {
            all: Some(side_m),
            per_id: BTreeMap::new(),
        })
    }

    /// Parses specs `METRES` or `ID=METRES`; a later spec for the same id wins.
    ///
    /// # Errors
    /// [`PoseError::BadMarkerLengthSpec`] naming the spec and the problem.
    pub fn parse<S: AsRef<str>>(specs: &[S]) -> Result<Self, PoseError> {
        let mut lengths = Self::default();
        for spec in specs {
            let spec = spec.as_ref();
            let bad = |problem: String| PoseError::BadMarkerLengthSpec {
                spec: spec.to_string(),
                problem,
            };
            let (id, value) = match spec.split_once('=') {
                Some((id, v)) => (
                    Some(
                        id.trim()
                            .parse::<u32>()
                            .map_err(|_| bad(format!("'{id}' is not a marker id")))?,
                    ),
                    v,
                ),
                None => (None, spec),
            };
            let metres: f64 = value
                .trim()
                .parse()
                .map_err(|_| bad(format!("'{value}' is not a number")))?;
            if !(metres.is_finite() && metres > 0.0) {
                return Err(bad("the side must be a positive length in metres".into()));
            }
            match id {
                Some(id) => {
                    lengths.per_id.insert(id, metres);
                }
                None => lengths.all = Some(metres),
            }
        }
        Ok(lengths)
    }

    /// The side of marker `id`, metres, if known.
    pub fn get(&self, id: u32) -> Option<f64> {
        self.per_id.get(&id).copied().or(self.all)
    }
}

/// Checks a marker side length (metres): finite and positive.
pub(crate) fn check_side(side_m: f64) -> Result<(), PoseError> {
    if side_m.is_finite() && side_m > 0.0 {
        Ok(())
    } else {
        Err(PoseError::BadSideLength { side_m })
    }
}

/// The four corners (metres) of a square marker of side `side_m` in the marker frame, in the
/// detector's order TL, TR, BR, BL (see the module doc).
///
/// ```
/// let c = overcam::pose::marker_object_points(0.1)?;
/// assert_eq!(c[0], nalgebra::Vector3::new(-0.05, 0.05, 0.0));
/// # Ok::<(), overcam::pose::PoseError>(())
/// ```
///
/// # Errors
/// [`PoseError::BadSideLength`] unless `side_m` is finite and positive.
pub fn marker_object_points(side_m: f64) -> Result<[Vector3<f64>; 4], PoseError> {
    check_side(side_m)?;
    let h = side_m / 2.0;
    Ok([
        Vector3::new(-h, h, 0.0),
        Vector3::new(h, h, 0.0),
        Vector3::new(h, -h, 0.0),
        Vector3::new(-h, -h, 0.0),
    ])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn corners_follow_detector_order_with_y_up() {
        let c = marker_object_points(2.0).unwrap();
        assert_eq!(c[0], Vector3::new(-1.0, 1.0, 0.0));
        assert_eq!(c[1], Vector3::new(1.0, 1.0, 0.0));
        assert_eq!(c[2], Vector3::new(1.0, -1.0, 0.0));
        assert_eq!(c[3], Vector3::new(-1.0, -1.0, 0.0));
    }

    #[test]
    fn marker_lengths_parse_uniform_and_per_id() {
        let l = MarkerLengths::parse(&["0.05", "3=0.095", " 4 = 0.02 "]).unwrap();
        assert_eq!(l.get(0), Some(0.05));
        assert_eq!(l.get(3), Some(0.095));
        assert_eq!(l.get(4), Some(0.02));
        let only = MarkerLengths::parse(&["7=0.1"]).unwrap();
        assert_eq!(only.get(1), None);
        for bad in ["x", "1=", "a=0.1", "-0.1", "0", "nan", "inf"] {
            let err = MarkerLengths::parse(&[bad]).unwrap_err();
            assert!(err.to_string().contains(bad), "{bad}: {err}");
        }
    }

    #[test]
    fn non_positive_or_non_finite_side_is_rejected() {
        for s in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            assert!(matches!(
                marker_object_points(s),
                Err(PoseError::BadSideLength { .. })
            ));
        }
    }
}
