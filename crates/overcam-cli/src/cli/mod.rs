//! Command-line front end: parses arguments (clap derive) and hands each subcommand its
//! validated arguments. Exit codes: 0 success, 1 some inputs failed (the others were still
//! processed), 2 the command could not run at all (bad arguments, unreadable calibration).

mod annotate;
mod board;
mod calibrate;
mod cameras;
mod charuco;
mod chessboard;
mod common;
mod demo;
mod detect;
mod localize;
mod marker;
mod undistort;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// Overhead-camera localization: calibrate, undistort, detect ArUco markers, track robots.
#[derive(Debug, Parser)]
#[command(name = "overcam", version, about, propagate_version = true)]
struct Cli {
    #[command(subcommand)]
    command: Command,
    /// Largest image decoded, in pixels (width x height); larger images are refused from
    /// their header [default: 64000000, 64 megapixels].
    #[arg(long, global = true, value_name = "PIXELS")]
    max_pixels: Option<u64>,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Calibrate a camera from chessboard photos (or a webcam), or re-check a calibration.
    Calibrate(calibrate::Args),
    /// Detect ArUco markers (and, with --calib, their pose): one JSON line per image.
    Detect(detect::Args),
    /// Find chessboard inner corners (OpenCV's order): one JSON line per image.
    Chessboard(chessboard::Args),
    /// Find ChArUco board corners (OpenCV's CharucoDetector contract): one JSON line per image.
    Charuco(charuco::Args),
    /// Undistort images with a calibration file.
    Undistort(undistort::Args),
    /// Track robots in the world frame (camera, images or the synthetic arena): one JSON line
    /// per frame, optionally served over TCP.
    Localize(localize::Args),
    /// Draw a marker to print: PNG identical to OpenCV's generateImageMarker, or SVG to scale.
    Marker(marker::Args),
    /// Draw a ChArUco board, a grid of markers or a chessboard to print: SVG or PDF to scale,
    /// or PNG identical to OpenCV's generateImage; or name the board in photos (guess).
    Board(board::Args),
    /// Run the experiment on the built-in course (odometry alone against camera-corrected,
    /// several seeds): prints the table, writes results.json and PNG plots.
    Demo(demo::Args),
    /// List the webcams nokhwa can open (needs a build with --features camera).
    Cameras(cameras::Args),
}

/// Parses the command line, runs the subcommand and turns its result into an exit code.
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    let limits = match common::image_limits(cli.max_pixels) {
        Ok(limits) => limits,
        Err(err) => {
            eprintln!("overcam: {err:#}");
            return ExitCode::from(2);
        }
    };
    let result = match &cli.command {
        Command::Calibrate(args) => calibrate::run(args, &limits),
        Command::Detect(args) => detect::run(args, &limits),
        Command::Chessboard(args) => chessboard::run(args, &limits),
        Command::Charuco(args) => charuco::run(args, &limits),
        Command::Undistort(args) => undistort::run(args, &limits),
        Command::Localize(args) => localize::run(args, &limits),
        Command::Marker(args) => marker::run(args),
        Command::Board(args) => board::run(args, &limits),
        Command::Demo(args) => demo::run(args),
        Command::Cameras(args) => cameras::run(args),
    };
    match result {
        Ok(code) => code,
        Err(err) if common::is_broken_pipe(&err) => ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("overcam: {}", common::error_text(&err));
            ExitCode::from(2)
        }
    }
}
