//! The camera model: intrinsics, OpenCV's distortion vector, projection, undistortion and
//! calibration files.
//!
//! Every operation here has an OpenCV function of the same purpose and is cross-checked against
//! it in `tests/opencv_camera.rs`.

mod error;
mod map;
mod model;
mod remap;
mod undistorter;

pub use error::{CalibFileError, CameraError};
pub use map::{FixedPointMap, UndistortMap, INTER_BITS, INTER_TAB_SIZE, OUTSIDE_COORD};
pub use model::{CameraModel, Distortion, ImageSize, Intrinsics};
pub use remap::{Interpolation, RemapTable};
pub use undistorter::{UndistortOptions, Undistorter};
