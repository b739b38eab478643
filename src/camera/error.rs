//! Errors of the camera stage.

use std::path::PathBuf;
use thiserror::Error;

/// A camera model that cannot be built or used.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum CameraError {
    /// A focal length was zero, negative or not finite.
    #[error("focal length {name} = {value} must be finite and positive (pixels)")]
    BadFocalLength {
        /// `fx` or `fy`.
        name: &'static str,
        /// The value given.
        value: f64,
    },
    /// An intrinsic or distortion value was NaN or infinite.
    #[error("{name} = {value} is not a finite number")]
    NotFinite {
        /// Which parameter.
        name: String,
        /// The value given.
        value: f64,
    },
    /// OpenCV's distortion vector has 0, 4, 5, 8, 12 or 14 coefficients.
    #[error("{count} distortion coefficients given; OpenCV's model takes 0, 4, 5, 8, 12 or 14 (k1 k2 p1 p2 [k3 [k4 k5 k6 [s1 s2 s3 s4 [tau_x tau_y]]]])")]
    BadDistortionCount {
        /// The number given.
        count: usize,
    },
    /// An image size with a zero side.
    #[error("image size {width}x{height} has a zero side")]
    EmptyImageSize {
        /// Width in pixels.
        width: u32,
        /// Height in pixels.
        height: u32,
    },
    /// Two images (or an image and a map) whose sizes must agree do not.
    #[error("size mismatch: expected {expected}, got {actual}")]
    SizeMismatch {
        /// The size required.
        expected: ImageSize,
        /// The size given.
        actual: ImageSize,
    },
    /// A numeric parameter outside its allowed range.
    #[error("{name} = {value} must be {requirement}")]
    BadParameter {
        /// Which parameter.
        name: &'static str,
        /// The value given.
        value: f64,
        /// What it must be.
        requirement: &'static str,
    },
    /// The distortion folds the image border so badly that no valid new camera matrix
    /// exists (OpenCV would return a non-positive or non-finite focal length).
    #[error("no valid new camera matrix: fx = {fx}, fy = {fy}, cx = {cx}, cy = {cy} (pixels); the distortion model is not invertible near the image border")]
    DegenerateNewCamera {
        /// Focal length x that came out (pixels).
        fx: f64,
        /// Focal length y (pixels).
        fy: f64,
        /// Principal point x (pixels).
        cx: f64,
        /// Principal point y (pixels).
        cy: f64,
    },
    /// A matrix that must be inverted is singular.
    #[error("{what} is singular and cannot be inverted")]
    Singular {
        /// Which matrix.
        what: &'static str,
    },
    /// An object point lies on or behind the camera's image plane (depth z ≤ 0 in the camera
    /// frame), where the pinhole projection divides by zero or mirrors the point (OpenCV's
    /// `projectPoints` divides anyway).
    #[error("object point {index} is at depth {depth} m in the camera frame; only points in front of the camera (depth > 0) can be projected")]
    PointBehindCamera {
        /// Index of the point in the input.
        index: usize,
        /// Its z coordinate in the camera frame (metres).
        depth: f64,
    },
    /// An object point projects to a non-finite pixel: a non-finite coordinate, a depth so
    /// small that the division overflows, or a rational-model denominator of zero.
    #[error("object point {index} projects to a non-finite pixel (non-finite coordinates, overflow at tiny depth, or a zero distortion denominator)")]
    ProjectionNotFinite {
        /// Index of the point in the input.
        index: usize,
    },
}

use super::ImageSize;

/// A calibration file that cannot be read or written.
#[derive(Debug, Error)]
pub enum CalibFileError {
    /// The file could not be opened, read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// The file is not valid YAML or JSON, or not a calibration in any known format.
    #[error("{path}: {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// What is wrong, naming the field where possible.
        message: String,
    },
    /// The values parse but do not make a valid camera.
    #[error("{path}: {source}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What is wrong with the camera.
        source: CameraError,
    },
}
