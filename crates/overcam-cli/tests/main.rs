//! The command line's tests, one binary (fewer link steps than one per file): each module is
//! a file of this folder and runs the real `overcam` binary. Filter by module:
//! `cargo test -p overcam-cli --test cli -- cli_detect::`.

#[path = "../../../tests/common/mod.rs"]
mod common;

#[path = "bad_input.rs"]
mod bad_input;
#[path = "cli.rs"]
mod cli;
#[path = "cli_board.rs"]
mod cli_board;
#[path = "cli_calibrate.rs"]
mod cli_calibrate;
#[path = "cli_cameras.rs"]
mod cli_cameras;
#[path = "cli_charuco.rs"]
mod cli_charuco;
#[path = "cli_chessboard.rs"]
mod cli_chessboard;
#[path = "cli_demo.rs"]
mod cli_demo;
#[path = "cli_detect.rs"]
mod cli_detect;
#[path = "cli_localize.rs"]
mod cli_localize;
#[path = "cli_marker.rs"]
mod cli_marker;
#[path = "cli_undistort.rs"]
mod cli_undistort;
#[path = "fisheye_localize.rs"]
mod fisheye_localize;
#[path = "opencv_detect.rs"]
mod opencv_detect;
#[path = "python_client.rs"]
mod python_client;
#[path = "readme_flags.rs"]
mod readme_flags;
