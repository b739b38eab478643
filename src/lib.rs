//! overcam: overhead-camera localization in pure Rust.
//!
//! A webcam above an arena sees ArUco markers on small robots and one marker on the floor that
//! defines the world frame. overcam calibrates the camera, undistorts, detects markers,
//! estimates their pose and expresses robots in the world frame, with no OpenCV and no C
//! vision library, cross-checked against `opencv-contrib-python` in its tests.
//!
//! # The API
//! - [`camera`]: [`CameraModel`] (intrinsics and OpenCV's distortion vector),
//!   [`camera::project_points`], [`camera::undistort_points`], undistortion of whole images
//!   ([`camera::Undistorter`]), calibration files ([`camera::read_calibration`],
//!   [`camera::write_calibration`]: OpenCV, ROS, Kalibr and overcam's JSON).
//! - [`aruco`]: marker dictionaries ([`aruco::Dictionary`]: every OpenCV predefined one, and
//!   OpenCV's dictionary YAML), printable marker images, the marker detector
//!   ([`aruco::Detector`]) and its [`aruco::DetectorParameters`] (OpenCV's YAML files too).
//! - [`pose`]: IPPE for squares and planar targets ([`pose::solve_square`],
//!   [`pose::solve_planar`]), Levenberg–Marquardt refinement; Rodrigues rotations, Euler
//!   angles and rigid transforms ([`pose::Se3`], from [`geometry`]).
//! - [`calib`]: chessboard corners ([`calib::find_chessboard`]), camera calibration
//!   ([`calib::calibrate`]) and its re-check on new photos, cornerSubPix.
//! - [`localize`]: robots in the world frame of floor markers ([`localize::Localizer`]),
//!   odometry ↔ world conversion, frame sources, the tracker thread ([`localize::Tracker`])
//!   and the TCP pose server.
//! - [`image_io`]: reading photos as grey images with decoder limits.
//! - [`schedule`]: how the algorithms spread over threads ([`schedule::Execution`],
//!   [`schedule::Plan`]), chosen once per call and passed down.
//! - [`Error`]: every error of the library converts into it, so `?` works across stages.
//!
//! [`imgproc`] holds the generic image operations the detectors are built on (OpenCV's grey
//! conversion, adaptive threshold, `findContours`, `approxPolyDP`, `cornerSubPix`).
//!
//! The scene renderer with exact ground truth, the synthetic arena and the experiment are the
//! separate crate `overcam-sim` (with its plots), the command line `overcam` is
//! `overcam-cli`: both are built on this library, which depends on neither (no plotting, font
//! or command-line crate is compiled for a library user).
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
#[doc(hidden)]
pub mod parity;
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
