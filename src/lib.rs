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
//! - [`geometry`]: Rodrigues rotations (OpenCV's, both ways, with the Jacobian), Euler angles,
//!   rigid transforms; also re-exported from [`pose`].
//! - [`pose`]: IPPE for squares and planar targets, Levenberg–Marquardt refinement.
//! - [`aruco`]: marker dictionaries (every OpenCV predefined one, and custom YAML), Hamming
//!   identification, printable marker images, the marker detector ([`aruco::Detector`]).
//! - [`calib`]: OpenCV's cornerSubPix (shared with the detector), chessboard corners, Zhang's
//!   closed form, Levenberg–Marquardt calibration and its re-check on new photos.
//! - [`localize`]: robots in the world frame of floor markers, odometry ↔ world conversion,
//!   frame sources, the tracker thread and the TCP pose server.
//!
//! The scene renderer with exact ground truth, the synthetic arena and the experiment are the
//! separate crate `overcam-sim` (with its plots), the command line `overcam` is
//! `overcam-cli`: both are built on this library, which depends on neither (no plotting, font
//! or command-line crate is compiled for a library user).
//! - [`schedule`]: how the algorithms spread over threads ([`schedule::Execution`],
//!   [`schedule::Plan`]), chosen once per call and passed down.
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
pub mod geometry;
pub mod image_io;
pub mod imgproc;
pub mod localize;
pub mod output_file;
pub mod path_json;
pub mod pose;
pub mod schedule;
#[doc(hidden)]
pub mod simd;

mod bounded_read;
mod error;
#[cfg(test)]
mod test_seed;
#[cfg(test)]
mod test_strategies;

pub use camera::{CameraModel, Distortion, Intrinsics};
pub use error::Error;
