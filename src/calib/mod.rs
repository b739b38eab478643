//! Calibration building blocks. For now: OpenCV's `cornerSubPix`, shared by the ArUco
//! detector's corner refinement and the chessboard stage.

pub mod subpix;

pub use subpix::{corner_subpix, SubpixCriteria, SubpixError};
