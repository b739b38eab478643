//! Calibration building blocks: OpenCV's `cornerSubPix`, shared by the ArUco detector's corner
//! refinement and the chessboard stage, and the chessboard inner-corner detector
//! ([`find_chessboard`], OpenCV's `findChessboardCorners` order and decisions).

pub mod chessboard;
pub mod subpix;

pub use chessboard::{
    find_chessboard, refine_corners, BoardSize, ChessboardError, ChessboardParams,
    CALIB_SUBPIX_CRITERIA, CALIB_SUBPIX_HALF_WINDOW,
};
pub use subpix::{corner_subpix, SubpixCriteria, SubpixError};
