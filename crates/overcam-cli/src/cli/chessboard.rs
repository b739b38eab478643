//! `overcam chessboard`: chessboard inner corners in photos, one JSON line per image
//! (`{"image", "found", "corners"}`), images in parallel, printed in input order.
//!
//! Corners are refined by default with the usual calibration `cornerSubPix` (half-window 11,
//! 30 iterations, 0.001 px); `--subpix HALF` changes the half-window, `--no-subpix` prints the
//! detector's own corners (already refined with a small window).

use super::common::Failures;
use overcam::calib::{
    find_chessboard, refine_corners, BoardSize, ChessboardParams, CALIB_SUBPIX_CRITERIA,
    CALIB_SUBPIX_HALF_WINDOW,
};
use overcam::image_io::ImageLimits;
use overcam::path_json::with as with_path;
use overcam::schedule::{run_in_order, Execution};
use serde_json::{json, Value};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Largest `--subpix` half-window, pixels: a 201x201 window already spans several squares of
/// any board that fits a camera frame.
const MAX_SUBPIX_HALF_WINDOW: u64 = 100;

/// Arguments of `overcam chessboard`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Inner corners per row x rows of inner corners (OpenCV's patternSize), e.g. 9x6.
    #[arg(long, value_name = "COLSxROWS")]
    board: BoardSize,
    /// Worker threads, 1 to 256 (default: all cores).
    #[arg(long, value_name = "N", value_parser = super::common::threads_parser())]
    threads: Option<usize>,
    /// Half-window of the calibration cornerSubPix, pixels, 1 to 100 (OpenCV tutorial: 11).
    #[arg(
        long,
        value_name = "HALF",
        default_value_t = CALIB_SUBPIX_HALF_WINDOW,
        value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..=MAX_SUBPIX_HALF_WINDOW)
    )]
    subpix: usize,
    /// Print the detector's corners without the calibration cornerSubPix.
    #[arg(long, conflicts_with = "subpix")]
    no_subpix: bool,
    /// Images (PNG or JPEG).
    #[arg(required = true, value_name = "IMAGE")]
    images: Vec<PathBuf>,
}

/// Runs `overcam chessboard`.
pub fn run(args: &Args, limits: &ImageLimits) -> anyhow::Result<ExitCode> {
    super::common::thread_pool(args.threads)?;
    let params = ChessboardParams::default();
    let mut failures = Failures::default();
    let mut stdout = std::io::stdout().lock();
    // Whole images on the threads, lines in input order as they are ready.
    run_in_order(
        Execution::current().files(args.images.len()),
        args.images.len(),
        || (),
        |_, i, _| find_one(&args.images[i], limits, args, &params),
        |i, result| -> anyhow::Result<()> {
            let line = failures.json_line(&args.images[i], result);
            writeln!(stdout, "{line}")?;
            Ok(())
        },
    )?;
    Ok(failures.exit_code())
}

fn find_one(
    path: &Path,
    limits: &ImageLimits,
    args: &Args,
    params: &ChessboardParams,
) -> anyhow::Result<Value> {
    let gray = super::common::open_gray(path, limits)?;
    let Some(mut corners) = find_chessboard(&gray, args.board, params)? else {
        return Ok(with_path(json!({ "found": false }), "image", path));
    };
    if !args.no_subpix {
        refine_corners(&gray, &mut corners, args.subpix, CALIB_SUBPIX_CRITERIA)?;
    }
    Ok(with_path(
        json!({
            "found": true,
            "corners": corners.iter().map(|p| [p.x, p.y]).collect::<Vec<_>>(),
        }),
        "image",
        path,
    ))
}
