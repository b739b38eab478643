//! The object points of a square marker in OpenCV's `SOLVEPNP_IPPE_SQUARE` frame.
//!
//! The marker frame has its origin at the marker centre, x to the right, y up and z out of the
//! marker towards the camera. The corners come in the order the detector returns them (top
//! left, top right, bottom right, bottom left), which is the order `SOLVEPNP_IPPE_SQUARE`
//! requires: (−s/2, s/2, 0), (s/2, s/2, 0), (s/2, −s/2, 0), (−s/2, −s/2, 0).

use super::PoseError;
use nalgebra::Vector3;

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
    fn non_positive_or_non_finite_side_is_rejected() {
        for s in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            assert!(matches!(
                marker_object_points(s),
                Err(PoseError::BadSideLength { .. })
            ));
        }
    }
}
