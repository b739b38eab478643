//! The pose of a whole board (OpenCV's `estimatePoseCharucoBoard` and `estimatePoseBoard`):
//! every point found on the board at once, so the pose stays defined while some markers are
//! hidden (a robot driving over a floor board) and is far better conditioned than one
//! marker's. Levenberg–Marquardt on all points minimises the reprojection error from three
//! starts (both planar IPPE solutions and the homography's pose), and the lowest is kept: the
//! minimum OpenCV's `SOLVEPNP_ITERATIVE` reaches, or a lower one. Board frame as [`super::board`]'s (x right,
//! y down, z into the board); rvec/tvec as OpenCV returns them (board → camera, metres).

use super::board::{CharucoBoard, GridBoard};
use super::charuco::CharucoDetection;
use super::types::Marker;
use crate::calib::zhang::{extrinsics_from_homography, find_homography};
use crate::camera::{undistort_points, CameraModel, Intrinsics, UndistortMode};
use crate::pose::{refine_pose_lm, solve_planar, PoseError, PoseSolution, RefineCriteria};
use nalgebra::{Point2, Point3, Vector2, Vector3};

/// Fewest ChArUco corners a board pose uses: OpenCV's `estimatePoseCharucoBoard` also needs 4.
pub const MIN_BOARD_POSE_POINTS: usize = 4;

/// LM iterations per start: the board's many points make each cheap, and OpenCV's 20 stop
/// short of the minimum on close-up views (measured: `cal4` of `pycamset-mono-charuco`).
const BOARD_LM_ITERATIONS: usize = 100;

/// LM refinement on all points from three starts, the lowest pixel error kept: both planar
/// IPPE solutions and the pose of the plane's homography in the undistorted image (the start
/// of OpenCV's `SOLVEPNP_ITERATIVE`). On close-up views through a narrow lens the planar pose
/// has several local minima, and the better IPPE solution does not always lead to the lowest
/// one (`tests/opencv_charuco.rs`, `board_pose_equals_opencv`).
pub(super) fn board_pose(
    camera: &CameraModel,
    object: &[Point3<f64>],
    image: &[Point2<f64>],
) -> Result<PoseSolution, PoseError> {
    if object.len() < MIN_BOARD_POSE_POINTS {
        return Err(PoseError::TooFewPoints {
            count: object.len(),
            required: MIN_BOARD_POSE_POINTS,
        });
    }
    let object: Vec<Vector3<f64>> = object.iter().map(|p| p.coords).collect();
    let image: Vec<Vector2<f64>> = image.iter().map(|p| p.coords).collect();
    let pair = solve_planar(camera, &object, &image, UndistortMode::accurate())?;
    let mut starts = vec![(pair.best.rvec, pair.best.tvec)];
    starts.extend(pair.second.map(|s| (s.rvec, s.tvec)));
    starts.extend(homography_start(camera, &object, &image));
    let criteria = RefineCriteria {
        max_iterations: BOARD_LM_ITERATIONS,
        ..RefineCriteria::default()
    };
    let mut best: Option<PoseSolution> = None;
    let mut first_error = None;
    for (rvec, tvec) in starts {
        match refine_pose_lm(camera, &object, &image, &rvec, &tvec, &criteria) {
            Ok(r) => {
                let better = best
                    .as_ref()
                    .is_none_or(|b| r.solution.reprojection_error_px < b.reprojection_error_px);
                if better {
                    best = Some(r.solution);
                }
            }
            Err(e) => {
                first_error.get_or_insert(e);
            }
        }
    }
    match (best, first_error) {
        (Some(b), _) => Ok(b),
        (None, Some(e)) => Err(e),
        (None, None) => Err(PoseError::NotFinite {
            what: "board pose (no start converged)",
        }),
    }
}

/// The pose from the homography between the board plane and the undistorted (normalized)
/// image points; `None` when the points do not undistort or the homography is degenerate.
fn homography_start(
    camera: &CameraModel,
    object: &[Vector3<f64>],
    image: &[Vector2<f64>],
) -> Option<(Vector3<f64>, Vector3<f64>)> {
    let flat = undistort_points(camera, image, UndistortMode::accurate()).ok()?;
    if !flat.iter().all(|u| u.converged) {
        return None;
    }
    let plane: Vec<Vector2<f64>> = object.iter().map(|p| p.xy()).collect();
    let normalized: Vec<Vector2<f64>> = flat.iter().map(|u| u.normalized).collect();
    let h = find_homography(&plane, &normalized, true)?;
    let unit = Intrinsics::new(1.0, 1.0, 0.0, 0.0, 0.0).ok()?;
    extrinsics_from_homography(&unit, &h)
}

impl CharucoBoard {
    /// The board's pose from a detection (at least [`MIN_BOARD_POSE_POINTS`] corners, not all
    /// on one line, as [`CharucoBoard::corners_collinear`] checks; OpenCV would fail inside
    /// its DLT on collinear corners).
    ///
    /// # Errors
    /// [`PoseError::TooFewPoints`], [`PoseError::Collinear`] for collinear corners, and the
    /// errors of the solver (an invalid camera, points behind it).
    pub fn pose(
        &self,
        detection: &CharucoDetection,
        camera: &CameraModel,
    ) -> Result<PoseSolution, PoseError> {
        if detection.charuco_ids.len() >= MIN_BOARD_POSE_POINTS
            && self.corners_collinear(&detection.charuco_ids)
        {
            return Err(PoseError::Collinear {
                what: "object",
                ratio: 0.0,
                limit: 1e-6,
            });
        }
        let (object, image) = self
            .match_image_points(&detection.charuco_ids, &detection.charuco_corners)
            .map_err(|_| PoseError::NotFinite {
                what: "ChArUco corner ids (not on this board)",
            })?;
        board_pose(camera, &object, &image)
    }
}

impl GridBoard {
    /// The board's pose from the markers found (those of other boards are ignored): the four
    /// corners of every board marker at once (OpenCV's `estimatePoseBoard`).
    ///
    /// # Errors
    /// [`PoseError::TooFewPoints`] when no board marker was found, and the solver's errors.
    pub fn pose(
        &self,
        markers: &[Marker],
        camera: &CameraModel,
    ) -> Result<PoseSolution, PoseError> {
        let found: Vec<(u32, [Point2<f64>; 4])> =
            markers.iter().map(|m| (m.id, m.corners)).collect();
        let (object, image) = self.match_image_points(&found);
        board_pose(camera, &object, &image)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::aruco::Dictionary;
    use crate::camera::{Distortion, Intrinsics};
    use crate::geometry::Se3;

    fn camera() -> CameraModel {
        CameraModel::new(
            Intrinsics::new(800.0, 800.0, 639.5, 479.5, 0.0).unwrap(),
            Distortion::none(),
        )
        .unwrap()
    }

    /// Corners projected from a known pose give that pose back.
    #[test]
    fn a_projected_board_gives_its_pose_back() {
        let dict = Dictionary::predefined("DICT_4X4_50").unwrap().clone();
        let board = CharucoBoard::new((6, 5), 0.04, 0.03, dict.clone()).unwrap();
        let rvec = Vector3::new(0.3, -0.2, 0.1);
        let tvec = Vector3::new(-0.1, -0.05, 0.6);
        let pose = Se3::from_rvec_tvec(&rvec, &tvec).unwrap();
        let cam = camera();
        let project = |p: Point3<f64>| {
            let c = pose.apply(&p.coords);
            let n = Vector2::new(c.x / c.z, c.y / c.z);
            Point2::from(cam.intrinsics.pixel_from_normalized(n))
        };
        // A partial view: the corners of the left half only.
        let ids: Vec<u32> = (0..20).filter(|id| id % 5 < 3).collect();
        let detection = CharucoDetection {
            charuco_corners: ids
                .iter()
                .map(|&id| project(board.corner(id).unwrap()))
                .collect(),
            charuco_ids: ids,
            markers: Vec::new(),
            check_failed: false,
        };
        let got = board.pose(&detection, &cam).unwrap();
        assert!((got.rvec - rvec).norm() < 1e-9, "{}", got.rvec);
        assert!((got.tvec - tvec).norm() < 1e-9, "{}", got.tvec);
        // Collinear corners fix no pose.
        let line = CharucoDetection {
            charuco_ids: vec![0, 1, 2, 3],
            charuco_corners: (0..4)
                .map(|id| project(board.corner(id).unwrap()))
                .collect(),
            markers: Vec::new(),
            check_failed: false,
        };
        assert!(matches!(
            board.pose(&line, &cam),
            Err(PoseError::Collinear { .. })
        ));

        let grid = GridBoard::new((3, 2), 0.05, 0.01, dict).unwrap();
        let markers: Vec<Marker> = (0..6)
            .filter(|&k| k != 4) // one marker hidden
            .map(|k| Marker {
                id: grid.ids()[k],
                corners: grid.marker_object_corners(k).unwrap().map(project),
                hamming: 0,
                inverted: false,
            })
            .collect();
        let got = grid.pose(&markers, &cam).unwrap();
        assert!((got.tvec - tvec).norm() < 1e-9, "{}", got.tvec);
        assert!(matches!(
            grid.pose(&[], &cam),
            Err(PoseError::TooFewPoints { .. })
        ));
    }
}
