//! The camera model: intrinsics, OpenCV's distortion vector, projection, undistortion and
//! calibration files.
//!
//! Every operation here has an OpenCV function of the same purpose and is cross-checked against
//! it in `tests/opencv_camera.rs`.

mod error;
mod model;

pub use error::{CalibFileError, CameraError};
pub use model::{CameraModel, Distortion, ImageSize, Intrinsics};
