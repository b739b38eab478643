//! Calibration: OpenCV's `cornerSubPix` (shared with the ArUco detector's corner
//! refinement), the chessboard inner-corner detector ([`find_chessboard`], OpenCV's
//! `findChessboardCorners` order and decisions), Zhang's closed-form start, a
//! Levenberg–Marquardt driver, and the planar camera calibration (`calibrateCameraExtended`)
//! with a re-check of an existing calibration on new photos.

pub mod calibrate;
mod charuco;
pub mod chessboard;
mod error;
pub mod fisheye_start;
pub mod lm;
pub mod select;
// cornerSubPix lives in `imgproc` (the marker detector uses it too); re-exported here.
pub use crate::imgproc::subpix;
pub mod zhang;

pub use calibrate::{
    board_object_points, calibrate, check_calibration, CalibrationOptions, CalibrationResult,
    CheckResult, RejectedView, StdDevs, View, MAX_POSE_CONDITION,
};
pub use charuco::{charuco_view, CharucoViewError, DEFAULT_MIN_CHARUCO_CORNERS};
pub use chessboard::{
    adaptive_half_windows, find_chessboard, refine_corners, refine_corners_adaptive, BoardSize,
    ChessboardError, ChessboardParams, CALIB_SUBPIX_CRITERIA, CALIB_SUBPIX_HALF_WINDOW,
    MIN_SUBPIX_HALF_WINDOW,
};
pub use error::CalibError;
pub use select::{select_model, CalibModel, ModelScore, Selection};
pub use subpix::{corner_subpix, SubpixCriteria, SubpixError};
