//! Generic image operations that the marker detector and the chessboard detector share, each
//! reproducing OpenCV's: grey conversion (`cvtColor(BGR2GRAY)`), the mean adaptive threshold
//! (`adaptiveThreshold(MEAN_C, BINARY_INV)`, banded by the caller's plan), border following
//! (`findContours`), polygon fitting (`approxPolyDP`, `isContourConvex`) and `cornerSubPix`.
//!
//! The bottom layer with `geometry`: it names no other module of the crate.

pub mod contours;
pub mod gray;
pub mod polygon;
pub mod subpix;
pub mod threshold;

pub use contours::{find_contours, for_each_contour, ContourScratch};
pub use gray::{gray_from_rgb, gray_level};
pub use polygon::{
    approx_poly_dp_closed, approx_poly_dp_closed_into, is_contour_convex, ApproxScratch,
};
pub use subpix::{corner_subpix, SubpixCriteria, SubpixError};
pub use threshold::{
    adaptive_threshold_mean_inv, adaptive_threshold_mean_inv_with, effective_window,
    ThresholdScratch, MAX_THRESHOLD_WINDOW,
};

/// A contour pixel (integer pixel coordinates, pixel centres).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct Pixel {
    /// Column.
    pub x: i32,
    /// Row.
    pub y: i32,
}
