//! Calibration views from ChArUco detections. Every corner carries its id, so a partial view
//! (the board cut by the frame's edge, or partly hidden) still gives board points beside image
//! points, and those edge views are what constrain a wide lens's distortion. As in OpenCV's
//! `calibrateCameraCharuco`, a view is used when it has enough corners and they are not all on
//! one line; every lens model and option of [`calibrate`](super::calibrate()) then applies,
//! the fisheye model included (OpenCV has no ChArUco path through `cv::fisheye`).

use super::calibrate::View;
use crate::aruco::{CharucoBoard, CharucoDetection};
use nalgebra::{Vector2, Vector3};
use thiserror::Error;

/// Fewest ChArUco corners of a calibration view by default: 6, OpenCV's DLT needs as many for
/// a view that is not planar-initialised, and fewer corners hardly constrain a pose.
pub const DEFAULT_MIN_CHARUCO_CORNERS: usize = 6;

/// Why a detection gives no calibration view.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum CharucoViewError {
    /// Too few corners were found.
    #[error("{found} ChArUco corners, fewer than the {needed} a view needs")]
    TooFewCorners {
        /// Corners found.
        found: usize,
        /// Corners needed.
        needed: usize,
    },
    /// The corners lie on one line, which fixes no pose.
    #[error("the {found} ChArUco corners lie on one line")]
    Collinear {
        /// Corners found.
        found: usize,
    },
    /// The detection has not one corner per id.
    #[error("{corners} ChArUco corners but {ids} ids")]
    LengthMismatch {
        /// Corners given.
        corners: usize,
        /// Ids given.
        ids: usize,
    },
    /// A corner id is not on this board (the detection came from another board).
    #[error("ChArUco corner id {id} is not on the board")]
    UnknownCorner {
        /// The id.
        id: u32,
    },
}

/// The calibration view of one detection: the board point of every corner found beside its
/// image point (metres when the board's lengths are metres).
pub fn charuco_view(
    board: &CharucoBoard,
    detection: &CharucoDetection,
    min_corners: usize,
) -> Result<View, CharucoViewError> {
    let found = detection.charuco_ids.len();
    if detection.charuco_corners.len() != found {
        return Err(CharucoViewError::LengthMismatch {
            corners: detection.charuco_corners.len(),
            ids: found,
        });
    }
    if found < min_corners.max(4) {
        return Err(CharucoViewError::TooFewCorners {
            found,
            needed: min_corners.max(4),
        });
    }
    if board.corners_collinear(&detection.charuco_ids) {
        return Err(CharucoViewError::Collinear { found });
    }
    let object_points = detection
        .charuco_ids
        .iter()
        .map(|&id| {
            board
                .corner(id)
                .map(|p| Vector3::new(p.x, p.y, p.z))
                .ok_or(CharucoViewError::UnknownCorner { id })
        })
        .collect::<Result<Vec<_>, _>>()?;
    let image_points = detection
        .charuco_corners
        .iter()
        .map(|p| Vector2::new(p.x, p.y))
        .collect();
    Ok(View {
        object_points,
        image_points,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::aruco::Dictionary;
    use nalgebra::Point2;

    fn board() -> CharucoBoard {
        let dict = Dictionary::predefined("DICT_4X4_50").unwrap().clone();
        CharucoBoard::new((6, 5), 0.04, 0.03, dict).unwrap()
    }

    fn detection(ids: &[u32]) -> CharucoDetection {
        CharucoDetection {
            charuco_ids: ids.to_vec(),
            charuco_corners: ids
                .iter()
                .map(|&i| Point2::new(f64::from(i), 1.0))
                .collect(),
            markers: Vec::new(),
            check_failed: false,
        }
    }

    #[test]
    fn partial_views_count_and_lines_do_not() {
        let b = board();
        let v = charuco_view(&b, &detection(&[0, 1, 2, 5, 6, 7]), 6).unwrap();
        assert_eq!(v.object_points.len(), 6);
        // Corner 6 is (2, 2) squares in: 0.08 m, 0.08 m.
        assert!((v.object_points[4] - Vector3::new(0.08, 0.08, 0.0)).norm() < 1e-12);
        assert_eq!(
            charuco_view(&b, &detection(&[0, 1, 2, 5]), 6),
            Err(CharucoViewError::TooFewCorners {
                found: 4,
                needed: 6
            })
        );
        let mut short = detection(&[0, 1, 2, 5, 6, 7]);
        short.charuco_corners.pop();
        assert!(matches!(
            charuco_view(&b, &short, 6),
            Err(CharucoViewError::LengthMismatch { .. })
        ));
        assert_eq!(
            charuco_view(&b, &detection(&[0, 1, 2, 3, 4, 0]), 6),
            Err(CharucoViewError::Collinear { found: 6 })
        );
    }
}
