//! `overcam charuco`: ChArUco boards in photos, one JSON line per image in OpenCV's order and
//! conventions (`CharucoDetector.detectBoard`): `{"image", "charuco_ids", "charuco_corners",
//! "marker_ids", "marker_corners"}`; images in parallel, printed in input order.

use super::board::BoardArgs;
use super::common::Failures;
use overcam::aruco::{CharucoDetector, CharucoParameters, DetectorParameters};
use overcam::image_io::ImageLimits;
use overcam::path_json::with as with_path;
use overcam::schedule::{run_in_order, Execution};
use serde_json::{json, Value};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Arguments of `overcam charuco`.
#[derive(Debug, clap::Args)]
#[command(after_help = "Example:\n  \
    overcam charuco --squares 12x9 --square 0.06 --marker 0.047 --dictionary DICT_5X5_100 photos/*.jpg\n  \
    overcam charuco --board board.json photos/*.jpg")]
pub struct Args {
    #[command(flatten)]
    board: BoardArgs,
    /// Keep a corner when at least this many of its two markers were found (OpenCV's
    /// minMarkers, 0 to 2).
    #[arg(long, default_value_t = 2, value_name = "N", value_parser = clap::value_parser!(u32).range(0..=2))]
    min_markers: u32,
    /// Keep corners that fail OpenCV's board check (a corner nearer to another marker than to
    /// its own: usually a wrong board size, layout or dictionary).
    #[arg(long)]
    no_check: bool,
    /// Corner refinement: `opencv` (OpenCV's detectBoard) or `accurate` (every corner
    /// predicted from the local grid, those of unfound markers too, fitted as a saddle point
    /// and verified: closer to the truth under distortion).
    #[arg(long, default_value = "opencv", value_name = "MODE", value_parser = ["opencv", "accurate"])]
    refine: String,
    /// Worker threads, 1 to 256 (default: all cores).
    #[arg(long, value_name = "N", value_parser = super::common::threads_parser())]
    threads: Option<usize>,
    /// Images (PNG or JPEG).
    #[arg(required = true, value_name = "IMAGE")]
    images: Vec<PathBuf>,
}

/// Runs `overcam charuco`.
pub fn run(args: &Args, limits: &ImageLimits) -> anyhow::Result<ExitCode> {
    let board = args.board.charuco()?;
    let params = CharucoParameters {
        min_markers: args.min_markers,
        check_markers: !args.no_check,
    };
    // Checked once here, so a bad option is one error and not one per image.
    let detector = CharucoDetector::new(board.clone(), DetectorParameters::default(), params)?;
    drop(detector);
    let accurate = args.refine == "accurate";
    super::common::thread_pool(args.threads)?;
    let mut failures = Failures::default();
    let mut stdout = std::io::stdout().lock();
    // Whole images on the threads, one detector per worker, lines in input order.
    run_in_order(
        Execution::current().files(args.images.len()),
        args.images.len(),
        || new_detector(&board, params, accurate),
        |det, i, _| match det {
            Ok(det) => detect_one(det, &args.images[i], limits),
            Err(e) => Err(anyhow::anyhow!("{e}")),
        },
        |i, result| -> anyhow::Result<()> {
            let line = failures.json_line(&args.images[i], result);
            writeln!(stdout, "{line}")?;
            Ok(())
        },
    )?;
    Ok(failures.exit_code())
}

/// A detector of `board`, in the accurate mode when asked (`--refine accurate`).
fn new_detector(
    board: &overcam::aruco::CharucoBoard,
    params: CharucoParameters,
    accurate: bool,
) -> Result<CharucoDetector, overcam::aruco::DetectError> {
    let det = CharucoDetector::new(board.clone(), DetectorParameters::default(), params)?;
    Ok(if accurate { det.accurate() } else { det })
}

fn detect_one(
    det: &mut CharucoDetector,
    path: &Path,
    limits: &ImageLimits,
) -> anyhow::Result<Value> {
    let gray = super::common::open_gray(path, limits)?;
    let found = det.detect_board(&gray)?;
    if found.markers.is_empty() {
        let ids = det.board().ids();
        let (lo, hi) = (ids.iter().min(), ids.iter().max());
        eprintln!(
            "overcam: {}: no marker of the board (ids {}..{} of {}) was found: if the board is \
             in view, its dictionary or first id does not match the print (`overcam board guess \
             --dictionary NAME IMAGE` names the board)",
            path.display(),
            lo.copied().unwrap_or(0),
            hi.copied().unwrap_or(0),
            det.board().dictionary().name()
        );
    }
    if found.check_failed {
        eprintln!(
            "overcam: {}: the ChArUco corners failed the board check (a corner nearer to another \
             marker than to its own) and were dropped: the board's size, layout (--legacy) or \
             dictionary may not match the print (--no-check keeps them)",
            path.display()
        );
    }
    Ok(with_path(
        json!({
            "charuco_ids": found.charuco_ids,
            "charuco_corners": found.charuco_corners.iter().map(|p| [p.x, p.y]).collect::<Vec<_>>(),
            "marker_ids": found.markers.iter().map(|m| m.id).collect::<Vec<_>>(),
            "marker_corners": found
                .markers
                .iter()
                .map(|m| m.corners.map(|p| [p.x, p.y]))
                .collect::<Vec<_>>(),
        }),
        "image",
        path,
    ))
}
