//! Errors of the geometry layer.

use thiserror::Error;

/// A rotation or rigid transform that cannot be computed.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum GeometryError {
    /// An input value was NaN or infinite.
    #[error("{what} contains a value that is not finite")]
    NotFinite {
        /// Which input.
        what: &'static str,
    },
    /// A rotation-matrix entry lies outside OpenCV's accepted range (OpenCV's `Rodrigues`
    /// silently returns a zero vector for such a matrix).
    #[error("rotation matrix entry ({row}, {col}) = {value} is outside [-{limit}, {limit}]")]
    EntryOutOfRange {
        /// Row of the entry (0-based).
        row: usize,
        /// Column of the entry (0-based).
        col: usize,
        /// The value given.
        value: f64,
        /// The largest magnitude accepted.
        limit: f64,
    },
    /// The matrix has a non-positive determinant: it is a reflection or degenerate, so no
    /// rotation is near it (OpenCV's `Rodrigues` returns an arbitrary vector here).
    #[error("matrix determinant {determinant} is not positive: a reflection or degenerate matrix is not a rotation")]
    NotARotation {
        /// The determinant of the matrix given.
        determinant: f64,
    },
    /// The SVD that projects a matrix onto the rotations did not converge.
    #[error("the SVD of the rotation matrix did not converge in {iterations} iterations")]
    SvdNoConvergence {
        /// The iteration limit.
        iterations: usize,
    },
}
