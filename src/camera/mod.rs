//! The camera model: intrinsics, OpenCV's distortion vector, projection, undistortion and
//! calibration files.
//!
//! Every operation here has an OpenCV function of the same purpose and is cross-checked against
//! it in `tests/opencv_camera.rs`.

mod error;
mod files;
mod model;

pub use error::{CalibFileError, CameraError};
pub use files::{
    detect_format, format_calibration, parse_calibration, read_calibration, write_calibration,
    CalibFormat, Calibration, JSON_SCHEMA_VERSION, MAX_CALIBRATION_FILE_BYTES,
};
pub use model::{CameraModel, Distortion, ImageSize, Intrinsics};
