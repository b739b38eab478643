//! The camera model: intrinsics, OpenCV's distortion vector, projection, undistortion and
//! calibration files.
//!
//! Every operation here has an OpenCV function of the same purpose and is cross-checked against
//! it in `tests/opencv_*.rs`.

mod error;
mod files;
pub mod fisheye;
mod map;
mod model;
mod optimal;
mod project;
mod remap;
mod undistort_points;
mod undistorter;

pub use error::{CalibFileError, CameraError};
// The flat-YAML reader of the calibration files, shared with the detector's dictionary and
// parameter files.
pub(crate) use files::node::{flat_fields, Node as YamlNode};
pub use files::{
    detect_format, format_calibration, format_limitation, parse_calibration, read_calibration,
    write_calibration, CalibFormat, Calibration, JSON_SCHEMA_VERSION, MAX_CALIBRATION_FILE_BYTES,
};
pub use map::{FixedPointMap, UndistortMap, INTER_BITS, INTER_TAB_SIZE, OUTSIDE_COORD};
pub use model::{CameraModel, Distortion, ImageSize, Intrinsics, LensModel};
pub use optimal::{optimal_new_camera_matrix, PixelRect};
pub use project::{
    project_points, project_points_into, project_points_with_jacobian,
    project_points_with_jacobian_into, PointJacobian, ProjectionJacobian, Projector,
    JACOBIAN_DISTORTION, JACOBIAN_FOCAL, JACOBIAN_PRINCIPAL, JACOBIAN_RVEC, JACOBIAN_TVEC,
};
pub use remap::{Interpolation, RemapTable};
pub use undistort_points::{
    undistort_point, undistort_points, undistort_points_to, OutputFrame, UndistortMode,
    UndistortedPoint, OPENCV_ITERATIONS, PARITY_CONVERGED_PX,
};
pub use undistorter::{UndistortOptions, Undistorter};
