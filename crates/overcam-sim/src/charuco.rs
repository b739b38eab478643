//! ChArUco boards in rendered scenes, with the true chessboard corners: the black squares are
//! a [`Texture::Chessboard`] on the board's plane and every marker a [`PlacedMarker`] lying in
//! its white square (no quiet zone: the square is the white around it), so the render goes
//! through the same exact ray casting as the markers' and chessboards' renders. An occluder
//! ([`CharucoOccluder`]) is a thin grey box lying on the board, hiding some markers and
//! corners.
//!
//! ```
//! use overcam::aruco::{CharucoBoard, Dictionary};
//! use overcam::camera::{CameraModel, Distortion, ImageSize, Intrinsics};
//! use overcam::pose::Se3;
//! use overcam_sim::{charuco_scene, charuco_truth, Renderer};
//! use nalgebra::{Rotation3, Vector3};
//!
//! let dict = Dictionary::predefined("DICT_4X4_50")?.clone();
//! let board = CharucoBoard::new((5, 4), 0.04, 0.03, dict)?;
//! let camera = CameraModel::new(Intrinsics::new(400.0, 400.0, 159.5, 119.5, 0.0)?, Distortion::none())?;
//! // The board's centre 0.5 m ahead, facing the camera (board z points away from it).
//! let pose = Se3::new(Rotation3::identity(), Vector3::new(-0.1, -0.08, 0.5))?;
//! let scene = charuco_scene(&board, &pose, None)?;
//! let image = Renderer::new(camera, ImageSize::new(320, 240)?, 1)?.render(&scene)?.image;
//! let truth = charuco_truth(&camera, &board, &pose, None)?;
//! assert_eq!(truth.corners.len(), 12);
//! assert_eq!(image.dimensions(), (320, 240));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use super::error::{positive, reflectance, SimError};
use super::render::{Background, Block, PlacedMarker, Scene};
use super::texture::Texture;
use nalgebra::{Matrix3, Point2, Rotation3, Vector3};
use overcam::aruco::CharucoBoard;
use overcam::camera::{project_points, CameraModel};
use overcam::pose::Se3;

/// A thin box lying on the board (board frame, metres): it hides what is under it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CharucoOccluder {
    /// Centre of its footprint on the board (board x, y), metres.
    pub centre_m: (f64, f64),
    /// Footprint length (along its own x) and width, metres.
    pub size_m: (f64, f64),
    /// Rotation of its x axis from the board's x axis, radians.
    pub yaw_rad: f64,
    /// Height above the board, metres (its sides are seen at an angle).
    pub height_m: f64,
    /// Reflectance of its top face.
    pub reflectance: f64,
}

impl CharucoOccluder {
    /// The occluder's pose on the board: block z (up through its top) is the board's −z
    /// (towards the camera).
    fn board_block_pose(&self) -> Result<Se3, SimError> {
        let flip = Rotation3::from_matrix_unchecked(Matrix3::from_diagonal(&Vector3::new(
            1.0, -1.0, -1.0,
        )));
        let yaw = Rotation3::from_axis_angle(&Vector3::z_axis(), self.yaw_rad);
        Ok(Se3::new(
            yaw * flip,
            Vector3::new(self.centre_m.0, self.centre_m.1, 0.0),
        )?)
    }

    /// How far inside the footprint a board point (x, y) lies, metres: positive inside,
    /// negative outside (the distance to the nearer pair of sides).
    pub fn depth_inside(&self, x: f64, y: f64) -> f64 {
        let (dx, dy) = (x - self.centre_m.0, y - self.centre_m.1);
        let (c, s) = (self.yaw_rad.cos(), self.yaw_rad.sin());
        let (u, v) = (c * dx + s * dy, -s * dx + c * dy);
        (0.5 * self.size_m.0 - u.abs()).min(0.5 * self.size_m.1 - v.abs())
    }
}

/// The scene of `board` at `T_cam_board` (OpenCV's board frame: origin at the outer top-left
/// corner, x right, y down, z into the board), optionally with an occluder: black squares of
/// reflectance 0 and white of 1 as the markers' cells, white paper one square wide around
/// the squares, ideal lighting, no blur and no noise (set the scene's fields for those).
///
/// # Errors
/// [`SimError::BadParameter`] for a legacy board with an even number of rows (its square
/// (0, 0) is white, which [`Texture::Chessboard`] does not draw) or a bad occluder;
/// dictionary errors.
#[allow(non_snake_case)]
pub fn charuco_scene(
    board: &CharucoBoard,
    T_cam_board: &Se3,
    occluder: Option<&CharucoOccluder>,
) -> Result<Scene, SimError> {
    let (w, h) = board.squares();
    if !board.is_black(0, 0) {
        return Err(SimError::BadParameter {
            name: "ChArUco board rows (legacy layout)",
            value: f64::from(h),
            requirement: "odd for a legacy board (square (0, 0) must be black)",
        });
    }
    let s = board.square_length();
    // The texture's first inner corner is the board's (s, s).
    let T_board_plane = Se3::new(Rotation3::identity(), Vector3::new(s, s, 0.0))?;
    let flip =
        Rotation3::from_matrix_unchecked(Matrix3::from_diagonal(&Vector3::new(1.0, -1.0, -1.0)));
    let mut markers = Vec::with_capacity(board.ids().len());
    for (index, &id) in board.ids().iter().enumerate() {
        let Some((x, y)) = board.marker_square(index) else {
            continue;
        };
        // Marker frame: centre, x right, y up on the print, z out of it (towards the camera).
        let centre = Vector3::new((f64::from(x) + 0.5) * s, (f64::from(y) + 0.5) * s, 0.0);
        let T_board_marker = Se3::new(flip, centre)?;
        let mut marker = PlacedMarker::new(
            board.dictionary(),
            id as usize,
            board.marker_length(),
            T_cam_board.compose(&T_board_marker),
        )?;
        marker.margin_cells = 0;
        markers.push(marker);
    }
    let texture = Texture::Chessboard {
        cols: w - 1,
        rows: h - 1,
        square_m: s,
        margin_m: s,
        dark: 0.0,
        light: 1.0,
    };
    let mut scene = Scene::new(
        Background {
            texture,
            T_cam_plane: T_cam_board.compose(&T_board_plane),
            outside: 0.5,
        },
        markers,
    );
    if let Some(o) = occluder {
        positive("occluder length", o.size_m.0)?;
        positive("occluder width", o.size_m.1)?;
        positive("occluder height", o.height_m)?;
        reflectance("occluder reflectance", o.reflectance)?;
        scene.blocks.push(Block {
            T_cam_block: T_cam_board.compose(&o.board_block_pose()?),
            length_m: o.size_m.0,
            width_m: o.size_m.1,
            height_m: o.height_m,
            reflectance: o.reflectance,
            side_shade: 0.7,
        });
    }
    Ok(scene)
}

/// The true ChArUco corners of a view.
#[derive(Debug, Clone, PartialEq)]
pub struct CharucoTruth {
    /// Corner `id` projected through the camera (pixels, pixel centres at integers, the
    /// forward model [`project_points`]); `None` where it cannot be projected (behind a
    /// standard camera, beyond a fisheye model's field).
    pub corners: Vec<Option<Point2<f64>>>,
    /// How far inside the occluder's footprint each corner lies, metres (negative: outside;
    /// all negative without an occluder).
    pub occluded_depth_m: Vec<f64>,
}

/// The true corners of [`charuco_scene`]`(board, T_cam_board, occluder)` seen by `camera`.
///
/// # Errors
/// An invalid camera.
#[allow(non_snake_case)]
pub fn charuco_truth(
    camera: &CameraModel,
    board: &CharucoBoard,
    T_cam_board: &Se3,
    occluder: Option<&CharucoOccluder>,
) -> Result<CharucoTruth, SimError> {
    let (rvec, tvec) = T_cam_board.to_rvec_tvec();
    let object = board.corners();
    let mut corners = Vec::with_capacity(object.len());
    for p in &object {
        // One point at a time: a point the model cannot project is `None`, not an error.
        corners.push(
            project_points(camera, &rvec, &tvec, &[p.coords])
                .ok()
                .and_then(|v| v.first().copied())
                .filter(|q| q.x.is_finite() && q.y.is_finite())
                .map(Point2::from),
        );
    }
    let occluded_depth_m = object
        .iter()
        .map(|p| occluder.map_or(f64::NEG_INFINITY, |o| o.depth_inside(p.x, p.y)))
        .collect();
    Ok(CharucoTruth {
        corners,
        occluded_depth_m,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::Renderer;
    use overcam::aruco::{CharucoDetector, CharucoParameters, DetectorParameters, Dictionary};
    use overcam::camera::{Distortion, ImageSize, Intrinsics};

    /// A board seen straight on through a pinhole camera: OpenCV's detection (the library's
    /// OpenCV mode) finds every marker the occluder leaves with its id, and every corner within
    /// 0.5 px of the truth (cornerSubPix stops at 0.1 px steps in small windows: 0.32 px worst).
    #[test]
    fn a_rendered_board_is_detected_on_its_truth() -> Result<(), Box<dyn std::error::Error>> {
        let dict = Dictionary::predefined("DICT_4X4_50")?.clone();
        let board = CharucoBoard::new((6, 5), 0.04, 0.03, dict)?;
        let camera = CameraModel::new(
            Intrinsics::new(700.0, 700.0, 319.5, 239.5, 0.0)?,
            Distortion::none(),
        )?;
        let tilt = Rotation3::from_axis_angle(&Vector3::x_axis(), 0.3);
        let pose = Se3::new(tilt, Vector3::new(-0.12, -0.09, 0.55))?;
        let occluder = CharucoOccluder {
            centre_m: (0.06, 0.18),
            size_m: (0.045, 0.04),
            yaw_rad: 0.4,
            height_m: 0.002,
            reflectance: 0.4,
        };
        let renderer = Renderer::new(camera, ImageSize::new(640, 480)?, 3)?;
        let image = renderer
            .render(&charuco_scene(&board, &pose, Some(&occluder))?)?
            .image;
        let truth = charuco_truth(&camera, &board, &pose, Some(&occluder))?;
        let mut det = CharucoDetector::new(
            board,
            DetectorParameters::default(),
            CharucoParameters {
                min_markers: 1,
                ..CharucoParameters::default()
            },
        )?;
        let found = det.detect_board(&image)?;
        let mut ids: Vec<u32> = found.markers.iter().map(|m| m.id).collect();
        ids.sort_unstable();
        // Marker 12 (square (1, 4)) lies under the occluder.
        assert_eq!(ids, (0..15).filter(|&i| i != 12).collect::<Vec<u32>>());
        assert!(found.charuco_ids.len() >= 15, "{:?}", found.charuco_ids);
        let mut clear = 0;
        for (&id, c) in found.charuco_ids.iter().zip(&found.charuco_corners) {
            let t = truth.corners[id as usize].ok_or("projected")?;
            // Corner 15 touches the occluder's edge (OpenCV mode keeps it, 0.7 px off).
            if truth.occluded_depth_m[id as usize] < -0.005 {
                assert!((c - t).norm() < 0.5, "corner {id}: {c} vs truth {t}");
                clear += 1;
            }
        }
        assert!(clear >= 15, "{clear} corners clear of the occluder");
        Ok(())
    }

    #[test]
    fn a_legacy_board_with_even_rows_is_refused() -> Result<(), Box<dyn std::error::Error>> {
        let dict = Dictionary::predefined("DICT_4X4_50")?.clone();
        let board = CharucoBoard::new((5, 4), 0.04, 0.03, dict)?.legacy(true);
        let pose = Se3::new(Rotation3::identity(), Vector3::new(0.0, 0.0, 0.5))?;
        assert!(matches!(
            charuco_scene(&board, &pose, None),
            Err(SimError::BadParameter { .. })
        ));
        Ok(())
    }
}
