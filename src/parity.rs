//! The detector's internal stages, public only for the OpenCV parity and bit-exact tests, the
//! benchmarks and the fixture tools: not part of overcam's supported API (hidden from the
//! documentation, and free to change with the implementation).
//!
//! - [`bits`]: reading a candidate's cells (perspective warp, Otsu, cell ratios) and decoding it,
//!   bit-exact with OpenCV 4.14's `_extractCellPixelRatio` and `identify`.
//! - [`refine`]: corner refinement (cornerSubPix window rule, contour line fits), with the
//!   emulation of the `f32` sums in the order of OpenCV's OpenBLAS kernel
//!   ([`refine::LineFit::OpenCvParity`], [`refine::opencv_blas_block`]).
//! - [`find_candidates`], [`find_candidates_with`], [`threshold_windows`],
//!   [`CandidateScratch`]: the candidate stage alone (thresholds, contours, polygons, grouping),
//!   which [`crate::aruco::Detector`] runs before decoding.

/// Reading a candidate's cells and decoding it (OpenCV 4.14's `_extractCellPixelRatio`).
pub mod bits {
    pub use crate::aruco::bits::*;
}

/// Corner refinement: cornerSubPix with OpenCV's window rule, contour line fits.
pub mod refine {
    pub use crate::aruco::refine::*;
}

pub use crate::aruco::candidates::{
    find_candidates, find_candidates_with, threshold_windows, CandidateScratch,
};
