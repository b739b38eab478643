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
    /// A map plane whose length is not the number of pixels of its size.
    #[error("map plane has {actual} values; its size needs {expected}")]
    MapLength {
        /// width x height of the map.
        expected: usize,
        /// The length given.
        actual: usize,
    },
    /// An image too large for a remap table, whose offsets are 32-bit and whose fixed-point
    /// coordinates are 16-bit (OpenCV's limit too: sides below 32767 pixels).
    #[error("image size {size} is too large to remap (each side must be below 32767 pixels)")]
    ImageTooLarge {
        /// The size given.
        size: ImageSize,
    },
    /// A matrix that must be inverted is singular.
    #[error("{what} is singular and cannot be inverted")]
    Singular {
        /// Which matrix.
        what: &'static str,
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
