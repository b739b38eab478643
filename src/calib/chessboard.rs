// TEMPORARY: replaced by hc's detector at merge
//! Chessboard corner detection (placeholder with the final API: it finds nothing; the real
//! detector, OpenCV's `findChessboardCorners`, comes from another branch).

use super::subpix::{corner_subpix, SubpixCriteria, SubpixError};
use image::GrayImage;
use nalgebra::Point2;
use std::fmt;
use std::str::FromStr;
use thiserror::Error;

/// Inner corners of a chessboard: `cols` per row, `rows` rows (OpenCV's `patternSize`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BoardSize {
    /// Inner corners per row.
    pub cols: usize,
    /// Rows of inner corners.
    pub rows: usize,
}

impl FromStr for BoardSize {
    type Err = ChessboardError;

    /// Parses `"9x6"` (cols × rows, both ≥ 2).
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let bad = || ChessboardError::BadBoardSize {
            text: s.to_string(),
        };
        let (c, r) = s.split_once(['x', 'X']).ok_or_else(bad)?;
        let cols: usize = c.trim().parse().map_err(|_| bad())?;
        let rows: usize = r.trim().parse().map_err(|_| bad())?;
        if cols < 2 || rows < 2 {
            return Err(bad());
        }
        Ok(Self { cols, rows })
    }
}

impl fmt::Display for BoardSize {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}x{}", self.cols, self.rows)
    }
}

/// Detector settings.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ChessboardParams {}

/// Why detection cannot run.
#[derive(Debug, Error)]
pub enum ChessboardError {
    /// A board size that is not `COLSxROWS` with both at least 2.
    #[error("bad board size {text:?}: expected COLSxROWS of inner corners, e.g. 9x6")]
    BadBoardSize {
        /// The text given.
        text: String,
    },
    /// Corner refinement failed.
    #[error(transparent)]
    Subpix(#[from] SubpixError),
}

/// Finds the inner corners, row by row (OpenCV's order); `None` when the board is not seen.
/// The placeholder never finds one.
pub fn find_chessboard(
    _gray: &GrayImage,
    _board: BoardSize,
    _params: &ChessboardParams,
) -> Result<Option<Vec<Point2<f64>>>, ChessboardError> {
    Ok(None)
}

/// `cornerSubPix` with a square half-window, in place.
pub fn refine_corners(
    gray: &GrayImage,
    corners: &mut [Point2<f64>],
    half_window: usize,
    criteria: SubpixCriteria,
) -> Result<(), ChessboardError> {
    let mut c32: Vec<Point2<f32>> = corners
        .iter()
        .map(|p| Point2::new(p.x as f32, p.y as f32))
        .collect();
    corner_subpix(gray, &mut c32, (half_window, half_window), None, criteria)?;
    for (c, p) in corners.iter_mut().zip(&c32) {
        *c = Point2::new(f64::from(p.x), f64::from(p.y));
    }
    Ok(())
}
