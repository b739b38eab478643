//! overcam: overhead-camera localization in pure Rust.
//!
//! A webcam above an arena sees ArUco markers on small robots and one marker on the floor that
//! defines the world frame. overcam calibrates the camera, undistorts, detects markers,
//! estimates their pose and expresses robots in the world frame, with no OpenCV and no C
//! vision library, cross-checked against `opencv-contrib-python` in its tests.
//!
//! # Entry points
//! - [`camera`]: [`CameraModel`] (intrinsics and OpenCV's distortion vector), point projection,
//!   point undistortion, undistortion maps and [`camera::Undistorter`], calibration files.
//! - [`pose`]: Rodrigues rotations, Euler angles, rigid transforms.
//! - [`aruco`]: marker dictionaries (every OpenCV predefined one, and custom YAML), Hamming
//!   identification, printable marker images, the marker detector ([`aruco::Detector`]).
//! - [`calib`]: OpenCV's cornerSubPix (shared with the detector), chessboard corners, Zhang's
//!   closed form, Levenberg–Marquardt calibration and its re-check on new photos.
//! - [`localize`]: robots in the world frame of floor markers, odometry ↔ world conversion,
//!   frame sources, the tracker thread and the TCP pose server.
//! - [`schedule`]: how the algorithms spread over threads ([`schedule::Execution`],
//!   [`schedule::Plan`]), chosen once per call and passed down.
//! - [`sim`]: the scene renderer with exact ground truth, and the synthetic arena.
//!
//! # Conventions
//! - Pixels: x to the right, y down; integer coordinates are pixel **centres** (OpenCV's
//!   convention), so the image spans `[-0.5, W - 0.5]` horizontally.
//! - Camera frame: OpenCV's optical frame, x right, y down, z forward (metres).
//! - Poses: `rvec`/`tvec` as OpenCV returns them, mapping object to camera:
//!   `X_cam = R(rvec) · X_obj + tvec`. Frame pairs are named `T_to_from` (`T_cam_marker`).
//! - Marker corners: clockwise from the marker's top-left, as OpenCV returns them.
//! - World frame: right-handed, z up, yaw counter-clockwise positive (radians).
//! - Geometry is `f64` throughout.
#![deny(missing_docs)]

pub mod aruco;
pub mod calib;
pub mod camera;
#[doc(hidden)]
pub mod fuzzing;
pub mod image_io;
pub mod localize;
pub mod output_file;
pub mod path_json;
pub mod pose;
pub mod schedule;
pub mod sim;

mod bounded_read;
mod error;
#[cfg(test)]
mod test_seed;

pub use camera::{CameraModel, Distortion, Intrinsics};
pub use error::Error;
