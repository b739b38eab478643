//! Cross-checks against OpenCV 4.14: every `opencv_*` module compares overcam with the fixtures
//! that `tests/opencv/crosscheck.py` wrote to `target/opencv/<area>/`, and `calib_files` reads and
//! writes calibration files as cv2.FileStorage does.
//!
//! One test binary per group (fewer link steps than one per file); each module is a file of
//! `tests/`. Filter by module: `cargo test -p overcam-tests --test crosscheck -- calib_files::`.

#[path = "common/mod.rs"]
mod common;

#[path = "board_guess.rs"]
mod board_guess;
#[path = "calib_files.rs"]
mod calib_files;
#[path = "opencv_calibrate.rs"]
mod opencv_calibrate;
#[path = "opencv_candidates.rs"]
mod opencv_candidates;
#[path = "opencv_charuco.rs"]
mod opencv_charuco;
#[path = "opencv_chessboard.rs"]
mod opencv_chessboard;
#[path = "opencv_decode.rs"]
mod opencv_decode;
#[path = "opencv_dictionary.rs"]
mod opencv_dictionary;
#[path = "opencv_fisheye.rs"]
mod opencv_fisheye;
#[path = "opencv_fisheye_calibrate.rs"]
mod opencv_fisheye_calibrate;
#[path = "opencv_fisheye_renders.rs"]
mod opencv_fisheye_renders;
#[path = "opencv_image_io.rs"]
mod opencv_image_io;
#[path = "opencv_ippe.rs"]
mod opencv_ippe;
#[path = "opencv_project.rs"]
mod opencv_project;
#[path = "opencv_remap.rs"]
mod opencv_remap;
#[path = "opencv_rotation.rs"]
mod opencv_rotation;
#[path = "opencv_undistort_points.rs"]
mod opencv_undistort_points;
