//! `overcam calibrate`: calibrates a camera from photos of a chessboard (or webcam frames),
//! or re-checks an existing calibration on new photos (`--check FILE`).
//!
//! Photos (files, or folders of .jpg/.jpeg/.png) are processed in parallel: grey
//! conversion, [`find_chessboard`], `cornerSubPix` (30 iterations, 0.001 px as OpenCV's
//! tutorial; each corner's half-window a quarter of the distance to its nearest corner,
//! 4..=11 px, [`refine_corners_adaptive`]: the tutorial's fixed 11 biases small squares). A photo is rejected, with its reason, when it cannot be read, its
//! size differs from the majority size of the readable photos (the calibration is made at one
//! size), or the board is not found. A progress bar goes to stderr; the JSON summary to stdout:
//! `{"model", "rms", "image_size", "camera_matrix", "dist_coeffs", "std_devs", "views_used",
//! "views_total", "per_view_rms": [{"image", "rms"}], "outliers", "rejected": [{"image",
//! "reason"}], "iterations", "file"}`; "model" is standard, rational or fisheye
//! (`--model`), and `dist_coeffs` holds 5, 8 or 4 numbers. With `--model auto` each model is
//! fitted and scored on views it was not fitted to ([`overcam::calib::select_model`], 5-fold);
//! the summary gains `"model_selection": {"chosen", "reason", "folds", "candidates":
//! [{"model", "rms", "holdout_rms", "failures"}]}` and the reason also goes to stderr. Views
//! the calibration sets aside (no homography, ill-conditioned pose) are listed in "rejected"
//! with a reason starting "calibration:". The calibration is written as OpenCV YAML by default
//! to `calib/<name>.yaml` (name: `--name`, else the folder of the first input, else
//! `camera<INDEX>`), atomically. When it cannot be written, the summary is printed anyway with
//! `"file": null` and `"write_error"`, then the command fails with that error (exit code 2). Exit code 2 when no calibration could be made (the summary then has
//! `"error"`); 1 when it was made but some photos could not be read (each is named on
//! stderr, as for the other commands: a failed input); 0 otherwise. A photo that was read but
//! shows no board, or is of another size, is only rejected.
//!
//! `--charuco COLSxROWS --square S --marker M --dictionary D` calibrates from a ChArUco board
//! instead ([`overcam::aruco::CharucoDetector`], OpenCV's `detectBoard`): a photo is a view
//! when at least `--min-corners` corners (default 6) are found and they are not all on one line
//! ([`overcam::calib::charuco_view`]), so partial views near the image edges count; every
//! `--model` applies, fisheye included.
//!
//! `--check FILE IMAGE...`: the intrinsics of FILE are kept, each photo's pose is estimated,
//! and the JSON `{"calibration", "rms", "threshold_px", "drifted", "verdict", "per_view_rms",
//! "rejected"}` is printed (rule in [`overcam::calib::check_calibration`]); exit code 1 on
//! drift or when some photos could not be read.
//!
//! `--camera INDEX --frames N` (cargo feature `camera`): frames are streamed and a frame is
//! kept when the board is found and its four outer corners have moved by at least
//! [`NEW_VIEW_FRACTION`] of the image diagonal (the largest of the four displacements) from
//! those of every view kept so far, so that the views differ in position, scale or tilt.
//! Capture stops after N kept views (or [`MAX_CAMERA_FRAMES`] frames). The first frame
//! fixes the size; a frame of another size is rejected with its reason. The loop
//! ([`capture_views`]) takes any [`FrameSource`]: nokhwa only supplies the frames. The hidden
//! option `--camera-frames DIR --frames N` is its test hook: the images of DIR, in natural
//! name order, go through the same loop, with or without the `camera` feature
//! (`tests/cli_calibrate.rs`).
//!
//! `--timings` prints the wall-clock milliseconds of each stage to stderr.

use super::common::Failures;
use anyhow::{bail, Context};
use indicatif::{ProgressBar, ProgressStyle};
use nalgebra::Vector2;
use overcam::aruco::{CharucoBoard, CharucoDetector, CharucoParameters, DetectorParameters};
use overcam::calib::{
    board_object_points, calibrate, charuco_view, check_calibration, find_chessboard,
    refine_corners_adaptive, select_model, BoardSize, CalibModel, CalibrationOptions,
    CalibrationResult, ChessboardParams, Selection, SubpixCriteria, View,
    DEFAULT_MIN_CHARUCO_CORNERS,
};
use overcam::camera::{read_calibration, write_calibration, CalibFormat, Calibration, ImageSize};
use overcam::image_io::ImageLimits;
use overcam::localize::{FrameSource, ImageFolder, SourceError};
use overcam::path_json::{self, with as with_path};
use rayon::prelude::*;
use serde_json::{json, Value};
use std::collections::HashMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

/// A webcam frame is a new view when its board corners moved by this fraction of the image
/// diagonal from every kept view.
pub const NEW_VIEW_FRACTION: f64 = 0.05;
/// Frames read from a webcam at most, kept or not.
pub const MAX_CAMERA_FRAMES: usize = 10_000;

/// Smallest and largest `--square`, metres: a 0.1 mm square is below what a camera resolves
/// on a printed board, a 10 m one beyond any room.
const MIN_SQUARE_M: f64 = 1e-4;
/// See [`MIN_SQUARE_M`].
const MAX_SQUARE_M: f64 = 10.0;
/// Most views `--frames` keeps: far more than a calibration gains from (tens suffice).
const MAX_VIEWS: u64 = 1000;

/// Folds of the held-out comparison of `--model auto`.
const AUTO_FOLDS: usize = 5;

/// Lens model of `--model`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ModelArg {
    /// k1 k2 p1 p2 k3 (OpenCV's calibrateCamera).
    Standard,
    /// k1 k2 p1 p2 k3 k4 k5 k6 (CALIB_RATIONAL_MODEL).
    Rational,
    /// Kannala-Brandt k1..k4 (cv::fisheye), for wide and fisheye lenses.
    Fisheye,
    /// Fit all three and keep the one with the lowest held-out reprojection error.
    Auto,
}

/// Output format of the calibration file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Format {
    /// OpenCV FileStorage YAML.
    Opencv,
    /// ROS camera_info YAML.
    Ros,
    /// overcam JSON.
    Json,
}

/// Arguments of `overcam calibrate`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Inner corners of the chessboard, COLSxROWS (e.g. 9x6).
    #[arg(long, value_name = "COLSxROWS", required_unless_present = "charuco")]
    board: Option<BoardSize>,
    /// A ChArUco board instead of a chessboard: squares across x down, COLSxROWS (e.g. 7x5),
    /// with --square (the square side), --marker and --dictionary. Partial views count: every
    /// photo with at least --min-corners corners, not all on one line, is a view.
    #[arg(
        long,
        value_name = "COLSxROWS",
        value_parser = super::board::board_side,
        conflicts_with_all = ["board", "camera", "camera_frames", "check"],
        requires_all = ["marker", "dictionary", "square"]
    )]
    charuco: Option<(u32, u32)>,
    /// ChArUco: side of a marker (black border included), metres; smaller than --square.
    #[arg(long, value_name = "METRES", requires = "charuco", value_parser = super::common::number_in(MIN_SQUARE_M, MAX_SQUARE_M, "metres"))]
    marker: Option<f64>,
    /// ChArUco: the markers' dictionary, a predefined name (DICT_5X5_100) or a dictionary file.
    #[arg(long, value_name = "NAME|FILE", requires = "charuco")]
    dictionary: Option<String>,
    /// ChArUco: OpenCV's legacy layout (before 4.6, and calib.io's boards).
    #[arg(long, requires = "charuco")]
    legacy: bool,
    /// ChArUco: fewest corners of a view, 4 to 10000 (default 6, as OpenCV's DLT needs).
    #[arg(
        long,
        value_name = "N",
        default_value_t = DEFAULT_MIN_CHARUCO_CORNERS,
        value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(4..=10_000)
    )]
    min_corners: usize,
    /// Side of one square, metres, 0.0001 to 10 (required, except with --check, whose
    /// reprojection error does not depend on the scale).
    #[arg(
        long,
        value_name = "METRES",
        required_unless_present = "check",
        allow_negative_numbers = true,
        value_parser = super::common::number_in(MIN_SQUARE_M, MAX_SQUARE_M, "metres")
    )]
    square: Option<f64>,
    /// Calibration file to write (default calib/<name>.yaml, or .json with --format json); a
    /// folder (ending in /, created, or existing) gets the default name inside. Never written
    /// over a photo; when it cannot be written the summary is still printed, with "file": null
    /// and "write_error", and the exit code is 2.
    #[arg(long, value_name = "FILE", conflicts_with = "check")]
    out: Option<PathBuf>,
    /// Name of the default output file and the ROS camera_name.
    #[arg(long, value_name = "NAME")]
    name: Option<String>,
    /// Calibration file format.
    #[arg(long, value_enum, default_value = "opencv")]
    format: Format,
    /// Fix k3 = 0 (CALIB_FIX_K3; advisable for ordinary lenses).
    #[arg(long)]
    fix_k3: bool,
    /// Lens model: standard, rational, fisheye, or auto (fits each and keeps the one that
    /// best predicts views it was not fitted to, 5-fold).
    #[arg(long, value_enum, default_value = "standard")]
    model: ModelArg,
    /// Same as --model rational (CALIB_RATIONAL_MODEL).
    #[arg(long)]
    rational: bool,
    /// Keep fx = fy (CALIB_FIX_ASPECT_RATIO with ratio 1).
    #[arg(long)]
    fix_aspect: bool,
    /// p1 = p2 = 0 (CALIB_ZERO_TANGENT_DIST).
    #[arg(long)]
    zero_tangent: bool,
    /// Keep the principal point at the image centre (CALIB_FIX_PRINCIPAL_POINT).
    #[arg(long)]
    fix_principal_point: bool,
    /// Re-score this existing calibration on the photos instead of calibrating.
    #[arg(long, value_name = "FILE")]
    check: Option<PathBuf>,
    /// Webcam index to capture from, 0 to 255 (feature `camera`).
    #[arg(
        long,
        value_name = "INDEX",
        conflicts_with_all = ["inputs", "check"],
        requires = "frames",
        value_parser = clap::value_parser!(u32).range(0..=255)
    )]
    camera: Option<u32>,
    /// Views to keep from the webcam, 3 to 1000.
    #[arg(
        long,
        value_name = "N",
        value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(3..=MAX_VIEWS)
    )]
    frames: Option<usize>,
    /// Test hook, hidden from --help: the images of DIR (natural name order) stand in for the
    /// webcam's frames and go through the same capture loop as `--camera` (size check,
    /// detection, new-view selection, --frames), without the `camera` feature.
    #[arg(long, value_name = "DIR", hide = true, conflicts_with_all = ["inputs", "check", "camera"], requires = "frames")]
    camera_frames: Option<PathBuf>,
    /// Photos or folders of photos (required, except with --camera).
    #[arg(value_name = "IMAGE_OR_FOLDER", required_unless_present_any = ["camera", "camera_frames"])]
    inputs: Vec<PathBuf>,
    /// Print the seconds spent in each stage to stderr (decoding, detection, sub-pixel,
    /// calibration, writing; per-image stages summed over the threads).
    #[arg(long)]
    timings: bool,
}

/// Milliseconds spent per stage, summed over the threads (`--timings`): wall time, so only
/// meaningful on a quiet machine (`benches/opencv_calibrate.py`'s conditions).
#[derive(Debug)]
struct Timings {
    epoch: Instant,
    enabled: bool,
    decode_ns: AtomicU64,
    detect_ns: AtomicU64,
    subpix_ns: AtomicU64,
}

impl Timings {
    fn new(enabled: bool) -> Self {
        Self {
            epoch: Instant::now(),
            enabled,
            decode_ns: AtomicU64::new(0),
            detect_ns: AtomicU64::new(0),
            subpix_ns: AtomicU64::new(0),
        }
    }

    /// Nanoseconds since the start (0 when timings are off).
    fn now(&self) -> u64 {
        if !self.enabled {
            return 0;
        }
        u64::try_from(self.epoch.elapsed().as_nanos()).unwrap_or(u64::MAX)
    }

    /// Adds the time since `since` to `slot`, returns now.
    fn add(&self, slot: &AtomicU64, since: u64) -> u64 {
        let now = self.now();
        slot.fetch_add(now.saturating_sub(since), Ordering::Relaxed);
        now
    }

    fn ms(slot: &AtomicU64) -> f64 {
        slot.load(Ordering::Relaxed) as f64 * 1e-6
    }
}

/// One photo's outcome.
enum Found {
    Corners(ImageSize, Vec<Vector2<f64>>),
    /// Read, but not usable (no board, too small for one).
    Rejected(String),
    /// Could not be read: a failed input (exit code 1), named on stderr.
    Unreadable(String),
}

/// Expands folders into their photos (sorted), keeps files as given. Every regular file with
/// a photo's extension is kept, and so is a dangling link or an unreadable file: they are then
/// rejected with the reason, not silently left out. Subfolders (not searched) and other
/// entries that are not files (a pipe would block the read) are left out, each named on
/// stderr.
fn collect_images(inputs: &[PathBuf]) -> anyhow::Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for input in inputs {
        if input.is_dir() {
            let mut files = Vec::new();
            for entry in std::fs::read_dir(input)
                .with_context(|| format!("cannot list {}", input.display()))?
            {
                let p = entry
                    .with_context(|| format!("cannot list {}", input.display()))?
                    .path();
                let photo = p.extension().and_then(|e| e.to_str()).is_some_and(|e| {
                    ["jpg", "jpeg", "png"]
                        .iter()
                        .any(|x| e.eq_ignore_ascii_case(x))
                });
                match std::fs::metadata(&p) {
                    Ok(m) if m.is_dir() => eprintln!(
                        "overcam: {}: skipped: a folder (calibrate does not look into subfolders)",
                        p.display()
                    ),
                    Ok(m) if !m.is_file() => {
                        if photo {
                            eprintln!(
                                "overcam: {}: skipped: not a regular file (a device, pipe or \
                                 socket)",
                                p.display()
                            );
                        }
                    }
                    // A file, or a dangling link: rejected later with the reason.
                    _ => {
                        if photo {
                            files.push(p);
                        }
                    }
                }
            }
            files.sort();
            out.extend(files);
        } else {
            out.push(input.clone());
        }
    }
    if out.is_empty() {
        bail!("no images found in the inputs");
    }
    Ok(out)
}

/// Board corners of a grey image, refined; `Ok(None)` when not found.
fn detect(
    gray: &image::GrayImage,
    board: BoardSize,
    timings: &Timings,
) -> Result<Option<Vec<Vector2<f64>>>, String> {
    let start = timings.now();
    let found = find_chessboard(gray, board, &ChessboardParams::default())
        .map_err(|e| format!("chessboard detection failed: {e}"))?;
    let start = timings.add(&timings.detect_ns, start);
    let Some(mut corners) = found else {
        return Ok(None);
    };
    let criteria = SubpixCriteria {
        max_iterations: 30,
        epsilon: 0.001,
    };
    refine_corners_adaptive(gray, &mut corners, board, criteria)
        .map_err(|e| format!("corner refinement failed: {e}"))?;
    timings.add(&timings.subpix_ns, start);
    Ok(Some(
        corners.iter().map(|p| Vector2::new(p.x, p.y)).collect(),
    ))
}

fn process(path: &Path, limits: &ImageLimits, board: BoardSize, timings: &Timings) -> Found {
    let start = timings.now();
    let gray = super::common::open_gray(path, limits);
    timings.add(&timings.decode_ns, start);
    let gray = match gray {
        Ok(g) => g,
        Err(e) => return Found::Unreadable(super::common::error_text(&e)),
    };
    let Ok(size) = ImageSize::new(gray.width(), gray.height()) else {
        return Found::Rejected("empty image".into());
    };
    match detect(&gray, board, timings) {
        Ok(Some(c)) => Found::Corners(size, c),
        Ok(None) => Found::Rejected(format!("board {board} not found")),
        Err(e) => Found::Rejected(e),
    }
}

fn progress(len: usize, what: &str) -> ProgressBar {
    let bar = ProgressBar::new(len as u64);
    if let Ok(style) = ProgressStyle::with_template("{msg} [{bar:30}] {pos}/{len} ({eta})") {
        bar.set_style(style.progress_chars("=> "));
    }
    bar.set_message(what.to_string());
    bar
}

/// Detects the board in every photo in parallel, then rejects photos not of `size` (or of
/// the majority size when `size` is `None`). Returns the accepted (path, corners), the
/// rejected (path, reason), the size, and the sizes of the readable photos not of that size
/// (board found or not, one entry per photo); unreadable photos are rejected and also
/// reported to `failures`.
#[allow(clippy::type_complexity)]
fn detect_all(
    images: &[PathBuf],
    limits: &ImageLimits,
    board: BoardSize,
    size: Option<ImageSize>,
    timings: &Timings,
    failures: &mut Failures,
) -> (
    Vec<(PathBuf, Vec<Vector2<f64>>)>,
    Vec<(PathBuf, String)>,
    Option<ImageSize>,
    Vec<ImageSize>,
) {
    let bar = progress(images.len(), "detecting the chessboard");
    let found: Vec<Found> = images
        .par_iter()
        .map(|p| {
            let f = process(p, limits, board, timings);
            bar.inc(1);
            f
        })
        .collect();
    bar.finish_and_clear();
    // Every photo's size; where the board was not found, re-read cheaply from the header.
    let sizes: Vec<Option<ImageSize>> = images
        .iter()
        .zip(&found)
        .map(|(p, f)| match f {
            Found::Corners(s, _) => Some(*s),
            Found::Rejected(_) | Found::Unreadable(_) => image::image_dimensions(p)
                .ok()
                .and_then(|(w, h)| ImageSize::new(w, h).ok()),
        })
        .collect();
    let size = size.or_else(|| {
        let mut counts: HashMap<ImageSize, usize> = HashMap::new();
        for s in sizes.iter().flatten() {
            *counts.entry(*s).or_default() += 1;
        }
        counts
            .into_iter()
            .max_by_key(|(s, n)| (*n, s.width, s.height))
            .map(|(s, _)| s)
    });
    let other_sizes: Vec<ImageSize> = sizes
        .iter()
        .zip(&found)
        .filter(|(_, f)| !matches!(f, Found::Unreadable(_)))
        .filter_map(|(s, _)| s.filter(|s| Some(*s) != size))
        .collect();
    let (mut used, mut rejected) = (Vec::new(), Vec::new());
    for (p, f) in images.iter().zip(found) {
        match f {
            Found::Corners(s, c) if Some(s) == size => used.push((p.clone(), c)),
            Found::Corners(s, _) => {
                let want = size.map_or_else(String::new, |z| z.to_string());
                rejected.push((p.clone(), format!("size {s} differs from {want}")));
            }
            Found::Rejected(r) => rejected.push((p.clone(), r)),
            Found::Unreadable(r) => {
                let reason = format!("unreadable: {r}");
                failures.report(p, &reason);
                rejected.push((p.clone(), reason));
            }
        }
    }
    (used, rejected, size, other_sizes)
}

fn rejected_json(rejected: &[(PathBuf, String)]) -> Vec<Value> {
    rejected
        .iter()
        .map(|(p, r)| with_path(json!({"reason": r}), "image", p))
        .collect()
}

fn print(value: &Value) -> anyhow::Result<()> {
    let mut out = std::io::stdout().lock();
    writeln!(out, "{}", serde_json::to_string_pretty(value)?)?;
    Ok(())
}

/// The ChArUco board of `--charuco`, `--square`, `--marker`, `--dictionary`, `--legacy`.
fn charuco_board(args: &Args, squares: (u32, u32), square: f64) -> anyhow::Result<CharucoBoard> {
    let (Some(marker), Some(dictionary)) = (args.marker, &args.dictionary) else {
        bail!("--charuco needs --marker and --dictionary");
    };
    let dict = super::common::load_dictionary(std::ffi::OsStr::new(dictionary))?;
    Ok(CharucoBoard::new(squares, square, marker, dict)?.legacy(args.legacy))
}

/// ChArUco views of every photo, in parallel (one detector per worker), then the photos not
/// of the majority size are rejected as in [`detect_all`]. Returns the accepted (path, image
/// points), the rejected (path, reason), the size, and the views in the accepted order.
#[allow(clippy::type_complexity)]
fn detect_all_charuco(
    images: &[PathBuf],
    limits: &ImageLimits,
    board: &CharucoBoard,
    min_corners: usize,
    failures: &mut Failures,
) -> anyhow::Result<(
    Vec<(PathBuf, Vec<Vector2<f64>>)>,
    Vec<(PathBuf, String)>,
    Option<ImageSize>,
    Vec<View>,
)> {
    let params = CharucoParameters::default();
    // Checked once, so that a bad board is one error.
    CharucoDetector::new(board.clone(), DetectorParameters::default(), params)?;
    let bar = progress(images.len(), "detecting the ChArUco board");
    let found: Vec<Result<(ImageSize, View), (bool, String)>> = images
        .par_iter()
        .map_init(
            || CharucoDetector::new(board.clone(), DetectorParameters::default(), params).ok(),
            |det, path| {
                let out = (|| {
                    let det = det.as_mut().ok_or((false, "no detector".to_string()))?;
                    let gray = super::common::open_gray(path, limits)
                        .map_err(|e| (true, super::common::error_text(&e)))?;
                    let size = ImageSize::new(gray.width(), gray.height())
                        .map_err(|_| (false, "empty image".to_string()))?;
                    let detection = det
                        .detect_board(&gray)
                        .map_err(|e| (false, format!("ChArUco detection failed: {e}")))?;
                    let view = charuco_view(board, &detection, min_corners)
                        .map_err(|e| (false, e.to_string()))?;
                    Ok((size, view))
                })();
                bar.inc(1);
                out
            },
        )
        .collect();
    bar.finish_and_clear();
    let mut counts: HashMap<ImageSize, usize> = HashMap::new();
    for (s, _) in found.iter().flatten() {
        *counts.entry(*s).or_default() += 1;
    }
    let size = counts
        .into_iter()
        .max_by_key(|(s, n)| (*n, s.width, s.height))
        .map(|(s, _)| s);
    let (mut used, mut rejected, mut views) = (Vec::new(), Vec::new(), Vec::new());
    for (p, f) in images.iter().zip(found) {
        match f {
            Ok((s, v)) if Some(s) == size => {
                used.push((p.clone(), v.image_points.clone()));
                views.push(v);
            }
            Ok((s, _)) => {
                let want = size.map_or_else(String::new, |z| z.to_string());
                rejected.push((p.clone(), format!("size {s} differs from {want}")));
            }
            Err((true, r)) => {
                let reason = format!("unreadable: {r}");
                failures.report(p, &reason);
                rejected.push((p.clone(), reason));
            }
            Err((false, r)) => rejected.push((p.clone(), r)),
        }
    }
    Ok((used, rejected, size, views))
}

fn views_from(used: &[(PathBuf, Vec<Vector2<f64>>)], board: BoardSize, square: f64) -> Vec<View> {
    let object = board_object_points(board.cols, board.rows, square);
    used.iter()
        .map(|(_, c)| View {
            object_points: object.clone(),
            image_points: c.clone(),
        })
        .collect()
}

fn default_name(args: &Args) -> String {
    if let Some(n) = &args.name {
        return n.clone();
    }
    if let Some(i) = args.camera {
        return format!("camera{i}");
    }
    let first = args.camera_frames.as_ref().or(args.inputs.first());
    let folder = first.and_then(|p| {
        if p.is_dir() {
            p.file_name()
        } else {
            p.parent().and_then(|d| d.file_name())
        }
    });
    folder
        .and_then(|f| f.to_str())
        .map_or_else(|| "camera".to_string(), str::to_string)
}

/// The calibration file: `--out FILE`, the default name inside `--out DIR/` (a trailing / or
/// an existing folder), or `calib/<name>.yaml` (`.json` with `--format json`).
fn output_file(args: &Args, name: &str, format: CalibFormat) -> PathBuf {
    let ext = if format == CalibFormat::Json {
        "json"
    } else {
        "yaml"
    };
    let default = format!("{name}.{ext}");
    match &args.out {
        Some(out) if super::common::names_folder(out) || out.is_dir() => out.join(default),
        Some(out) => out.clone(),
        None => PathBuf::from("calib").join(default),
    }
}

/// Writes the calibration file, creating its folder.
fn save(file: &Path, cal: &Calibration, format: CalibFormat) -> anyhow::Result<()> {
    if let Some(dir) = file.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| {
            format!(
                "cannot write {}: cannot create its folder {}",
                file.display(),
                dir.display()
            )
        })?;
    }
    write_calibration(file, cal, format)?;
    Ok(())
}

fn summary(
    result: &CalibrationResult,
    selection: Option<&Selection>,
    used: &[(PathBuf, Vec<Vector2<f64>>)],
    rejected: &[(PathBuf, String)],
    total: usize,
    file: Option<&Path>,
) -> Value {
    let k = result.model.intrinsics;
    let fisheye = result.model.distortion.is_fisheye();
    let names: &[&str] = if fisheye {
        &["k1", "k2", "k3", "k4"]
    } else {
        &["k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6"]
    };
    let model = match (fisheye, result.model.distortion.coeffs().len()) {
        (true, _) => "fisheye",
        (false, 8) => "rational",
        _ => "standard",
    };
    let mut std = serde_json::Map::new();
    std.insert("fx".into(), json!(result.std_devs.fx));
    std.insert("fy".into(), json!(result.std_devs.fy));
    std.insert("cx".into(), json!(result.std_devs.cx));
    std.insert("cy".into(), json!(result.std_devs.cy));
    for (n, v) in names.iter().zip(&result.std_devs.distortion) {
        std.insert((*n).into(), json!(v));
    }
    // Views the calibration itself set aside join the photos rejected before it.
    let mut rejected = rejected_json(rejected);
    rejected.extend(result.rejected.iter().map(|r| {
        with_path(
            json!({"reason": format!("calibration: {}", r.reason)}),
            "image",
            &used[r.view].0,
        )
    }));
    let mut out = json!({
        "model": model,
        "rms": result.rms,
        "image_size": [result.image_size.width, result.image_size.height],
        "camera_matrix": [[k.fx, 0.0, k.cx], [0.0, k.fy, k.cy], [0.0, 0.0, 1.0]],
        "dist_coeffs": result.model.distortion.coeffs(),
        "std_devs": std,
        "views_used": result.used_views.len(),
        "views_total": total,
        "per_view_rms": result.used_views.iter().zip(&result.per_view_rms)
            .map(|(&i, r)| with_path(json!({"rms": r}), "image", &used[i].0)).collect::<Vec<_>>(),
        "outliers": result.outliers.iter().map(|&i| path_json::to_json(&used[i].0)).collect::<Vec<_>>(),
        "rejected": rejected,
        "iterations": result.iterations,
    });
    match file {
        Some(f) => path_json::insert(&mut out, "file", f),
        None => out["file"] = Value::Null,
    }
    if let Some(s) = selection {
        out["model_selection"] = json!({
            "chosen": s.chosen.name(),
            "reason": s.reason,
            "folds": s.folds,
            "candidates": s.scores.iter().map(|c| json!({
                "model": c.model.name(),
                "rms": c.rms,
                "holdout_rms": c.holdout_rms,
                "failures": c.failures,
            })).collect::<Vec<_>>(),
        });
    }
    out
}

/// Runs `overcam calibrate`.
///
/// The whole command runs inside rayon's pool (one hand-over from the main thread), so that
/// the calibration's parallel steps (two per LM iteration) do not each wake a pool thread and
/// put the main thread to sleep; with one thread everything then runs on that thread.
pub fn run(args: &Args, limits: &ImageLimits) -> anyhow::Result<ExitCode> {
    rayon::scope(|_| run_in_pool(args, limits))
}

fn run_in_pool(args: &Args, limits: &ImageLimits) -> anyhow::Result<ExitCode> {
    let timings = Timings::new(args.timings);
    let begin = timings.now();
    if let Some(file) = &args.check {
        return run_check(args, limits, file, &timings);
    }
    // (Required without --check, and its range checked, by the parser.)
    let square = args.square.unwrap_or(1.0);
    let model = match (args.model, args.rational) {
        (ModelArg::Standard | ModelArg::Rational, true) => ModelArg::Rational,
        (m, false) => m,
        (_, true) => bail!("--rational conflicts with --model fisheye and --model auto"),
    };
    if matches!(model, ModelArg::Fisheye) && (args.fix_k3 || args.zero_tangent) {
        bail!("--fix-k3 and --zero-tangent belong to the standard model, not --model fisheye");
    }
    let capturing = args.camera.is_some() || args.camera_frames.is_some();
    // The output file is known before any work, so that it can be checked against the photos.
    let name = default_name(args);
    let format = match args.format {
        Format::Opencv => CalibFormat::OpenCvYaml,
        Format::Ros => CalibFormat::RosYaml,
        Format::Json => CalibFormat::Json,
    };
    let file = output_file(args, &name, format);
    if args.frames.is_some() && !capturing {
        bail!("--frames needs --camera");
    }
    let mut failures = Failures::default();
    let (used, rejected, size, total, views) = if let Some(squares) = args.charuco {
        let images = collect_images(&args.inputs)?;
        let read: Vec<&Path> = images.iter().map(PathBuf::as_path).collect();
        super::common::check_not_an_input(&file, &read)?;
        let board = charuco_board(args, squares, square)?;
        let c = detect_all_charuco(&images, limits, &board, args.min_corners, &mut failures)?;
        (c.0, c.1, c.2, images.len(), c.3)
    } else if capturing {
        let Some(board) = args.board else {
            bail!("--board is required");
        };
        let frames = args.frames.unwrap_or(0);
        if frames < 3 {
            bail!("--frames {frames}: a calibration needs at least 3 views");
        }
        let c = if let Some(dir) = &args.camera_frames {
            let mut source = ImageFolder::open(dir, None)?.with_limits(*limits);
            capture_views(
                &mut source,
                frames,
                board,
                "frames",
                &timings,
                &mut failures,
            )?
        } else {
            capture(
                args.camera.unwrap_or(0),
                frames,
                board,
                &timings,
                &mut failures,
            )?
        };
        let views = views_from(&c.kept, board, square);
        (c.kept, c.rejected, c.size, c.frames_read, views)
    } else {
        let Some(board) = args.board else {
            bail!("--board is required");
        };
        let images = collect_images(&args.inputs)?;
        let read: Vec<&Path> = images.iter().map(PathBuf::as_path).collect();
        super::common::check_not_an_input(&file, &read)?;
        let (used, rejected, size, _) =
            detect_all(&images, limits, board, None, &timings, &mut failures);
        let views = views_from(&used, board, square);
        (used, rejected, size, images.len(), views)
    };
    let detected = timings.now();
    let fail = |msg: String| -> anyhow::Result<ExitCode> {
        print(&json!({
            "error": msg,
            "views_used": used.len(),
            "views_total": total,
            "rejected": rejected_json(&rejected),
        }))?;
        eprintln!("overcam: {msg}");
        Ok(ExitCode::from(2))
    };
    let Some(size) = size else {
        return fail("no readable image".into());
    };
    let options = CalibrationOptions {
        fix_k3: args.fix_k3,
        rational: false,
        fix_aspect_ratio: args.fix_aspect,
        aspect_ratio: 1.0,
        zero_tangent: args.zero_tangent,
        fix_principal_point: args.fix_principal_point,
        ..CalibrationOptions::default()
    };
    let spinner = ProgressBar::new_spinner();
    spinner.set_message(format!("calibrating on {} views", views.len()));
    let fitted = match model {
        ModelArg::Auto => select_model(&views, size, &options, &CalibModel::ALL, AUTO_FOLDS)
            .map(|s| (s.result.clone(), Some(s))),
        ModelArg::Standard => {
            calibrate(&views, size, &CalibModel::Standard.options(&options)).map(|r| (r, None))
        }
        ModelArg::Rational => {
            calibrate(&views, size, &CalibModel::Rational.options(&options)).map(|r| (r, None))
        }
        ModelArg::Fisheye => {
            calibrate(&views, size, &CalibModel::Fisheye.options(&options)).map(|r| (r, None))
        }
    };
    spinner.finish_and_clear();
    let calibrated = timings.now();
    let (result, selection) = match fitted {
        Ok(r) => r,
        Err(e) => return fail(format!("calibration failed: {e}")),
    };
    if let Some(s) = &selection {
        eprintln!("overcam: model {}", s.reason);
    }
    let cal = Calibration {
        model: result.model,
        image_size: Some(size),
        rms_px: Some(result.rms),
        camera_name: Some(name),
    };
    // The result is printed whether or not the file can be written: a full disk or a bad
    // --out must not lose a calibration that took minutes (the summary says why the file is
    // missing, then the command fails with the write error).
    let written = save(&file, &cal, format);
    let mut out = summary(
        &result,
        selection.as_ref(),
        &used,
        &rejected,
        total,
        written.is_ok().then_some(file.as_path()),
    );
    if let Err(e) = &written {
        out["write_error"] = json!(super::common::error_text(e));
    }
    print(&out)?;
    written?;
    if args.timings {
        let ms = |a: u64, b: u64| b.saturating_sub(a) as f64 * 1e-6;
        let end = timings.now();
        eprintln!(
            "overcam: timings (ms, wall): decode {:.2}, find_chessboard {:.2}, subpix {:.2} \
             (summed over {} threads); detection stage {:.2}, calibration {:.2}, writing {:.2}, \
             run {:.2}",
            Timings::ms(&timings.decode_ns),
            Timings::ms(&timings.detect_ns),
            Timings::ms(&timings.subpix_ns),
            rayon::current_num_threads(),
            ms(begin, detected),
            ms(detected, calibrated),
            ms(calibrated, end),
            ms(begin, end),
        );
    }
    Ok(failures.exit_code())
}

fn run_check(
    args: &Args,
    limits: &ImageLimits,
    file: &Path,
    timings: &Timings,
) -> anyhow::Result<ExitCode> {
    let Some(board) = args.board else {
        bail!("--check needs --board (a chessboard)");
    };
    let cal = read_calibration(file)?;
    let images = collect_images(&args.inputs)?;
    let mut failures = Failures::default();
    let (used, rejected, _, other_sizes) = detect_all(
        &images,
        limits,
        board,
        cal.image_size,
        timings,
        &mut failures,
    );
    if used.is_empty() {
        let error = match cal.image_size {
            // Photos of another size are rejected before the board is looked at: say that,
            // not "no board".
            Some(want) if !other_sizes.is_empty() => no_photo_of_size(file, want, &other_sizes),
            _ => "the board was found in no photo".to_string(),
        };
        print(&with_path(
            json!({
                "error": error,
                "rejected": rejected_json(&rejected),
            }),
            "calibration",
            file,
        ))?;
        bail!("{error}");
    }
    let views = views_from(&used, board, args.square.unwrap_or(1.0));
    let check = check_calibration(&cal.model, &views, cal.rms_px)?;
    print(&with_path(
        json!({
            "reference_rms": cal.rms_px,
            "rms": check.rms,
            "threshold_px": check.threshold_px,
            "drifted": check.drifted,
            "verdict": if check.drifted { "drift" } else { "ok" },
            "per_view_rms": used.iter().zip(&check.per_view_rms)
                .map(|((p, _), r)| with_path(json!({"rms": r}), "image", p)).collect::<Vec<_>>(),
            "rejected": rejected_json(&rejected),
        }),
        "calibration",
        file,
    ))?;
    // Drift and unreadable photos are both exit code 1.
    Ok(if check.drifted {
        ExitCode::from(1)
    } else {
        failures.exit_code()
    })
}

/// Why `--check` had no photo to use when some are not of the calibration's size `want`:
/// "... is for 640x480, and 2 photo(s) are 400x300".
fn no_photo_of_size(file: &Path, want: ImageSize, other_sizes: &[ImageSize]) -> String {
    let mut counts: Vec<(ImageSize, usize)> = Vec::new();
    for s in other_sizes {
        match counts.iter_mut().find(|(z, _)| z == s) {
            Some((_, n)) => *n += 1,
            None => counts.push((*s, 1)),
        }
    }
    let sizes: Vec<String> = counts
        .iter()
        .map(|(s, n)| format!("{n} photo(s) are {s}"))
        .collect();
    format!(
        "no photo could be checked: the calibration {} is for {want} images, and {} (photos \
         of another size cannot be checked against it)",
        file.display(),
        sizes.join(", ")
    )
}

/// The largest displacement of the board's four outer corners between two detections.
fn outer_corner_shift(a: &[Vector2<f64>], b: &[Vector2<f64>], board: BoardSize) -> f64 {
    let n = board.cols * board.rows;
    let idx = [0, board.cols - 1, n - board.cols, n - 1];
    idx.iter()
        .map(|&i| (a[i] - b[i]).norm())
        .fold(0.0, f64::max)
}

/// True when `corners` differ enough from every kept view (see the module doc).
fn is_new_view(
    kept: &[(PathBuf, Vec<Vector2<f64>>)],
    corners: &[Vector2<f64>],
    board: BoardSize,
    size: ImageSize,
) -> bool {
    let diag = f64::from(size.width).hypot(f64::from(size.height));
    kept.iter()
        .all(|(_, c)| outer_corner_shift(c, corners, board) >= NEW_VIEW_FRACTION * diag)
}

/// What a capture kept.
#[derive(Debug, Default)]
struct Captured {
    /// The kept views (frame name, refined corners), in capture order.
    kept: Vec<(PathBuf, Vec<Vector2<f64>>)>,
    /// Frames that could not be used for another reason than "no board" or "not a new
    /// view": unreadable, or not of the first frame's size.
    rejected: Vec<(PathBuf, String)>,
    /// The first frame's size, which every kept view has.
    size: Option<ImageSize>,
    /// Frames read, kept or not.
    frames_read: usize,
}

/// Consecutive device errors (a corrupt frame, a camera that drops out) tolerated before the
/// capture gives up.
const MAX_DEVICE_ERRORS: usize = 5;

/// The webcam capture loop (see the module doc) over any frame source: the first frame fixes
/// the size and frames of another size are rejected; a frame is kept when the board is found
/// and [`is_new_view`]; the loop stops after `frames` kept views, at the end of the source,
/// or after [`MAX_CAMERA_FRAMES`] frames. A frame without a path is named
/// `<label>:frame<index>`.
fn capture_views(
    source: &mut dyn FrameSource,
    frames: usize,
    board: BoardSize,
    label: &str,
    timings: &Timings,
    failures: &mut Failures,
) -> anyhow::Result<Captured> {
    let bar = progress(frames, "capturing views");
    let mut c = Captured::default();
    let mut device_errors = 0;
    while c.kept.len() < frames && c.frames_read < MAX_CAMERA_FRAMES {
        let frame = match source.next_frame() {
            Ok(Some(f)) => f,
            Ok(None) => break,
            Err(SourceError::Skipped { path, reason }) => {
                c.frames_read += 1;
                let reason = format!("unreadable: {reason}");
                failures.report(&path, &reason);
                c.rejected.push((path, reason));
                continue;
            }
            Err(e) if e.is_retryable() && device_errors < MAX_DEVICE_ERRORS => {
                device_errors += 1;
                continue;
            }
            Err(e) => return Err(e).context("cannot read a frame"),
        };
        device_errors = 0;
        c.frames_read += 1;
        let name = frame
            .path
            .clone()
            .unwrap_or_else(|| PathBuf::from(format!("{label}:frame{}", frame.index)));
        let Ok(s) = ImageSize::new(frame.image.width(), frame.image.height()) else {
            c.rejected.push((name, "empty image".into()));
            continue;
        };
        if let Some(z) = c.size.filter(|z| *z != s) {
            c.rejected.push((
                name,
                format!("size {s} differs from {z} (the first frame's)"),
            ));
            continue;
        }
        c.size = Some(s);
        if let Ok(Some(corners)) = detect(&frame.image, board, timings) {
            if is_new_view(&c.kept, &corners, board, s) {
                c.kept.push((name, corners));
                bar.inc(1);
            }
        }
    }
    bar.finish_and_clear();
    Ok(c)
}

/// Captures from webcam `index` (nokhwa through [`overcam::localize::Webcam`], MJPEG decoded
/// by overcam) with [`capture_views`].
#[cfg(feature = "camera")]
fn capture(
    index: u32,
    frames: usize,
    board: BoardSize,
    timings: &Timings,
    failures: &mut Failures,
) -> anyhow::Result<Captured> {
    use overcam::localize::source::{Webcam, WebcamConfig};
    let mut cam = Webcam::new(WebcamConfig {
        index,
        resolution: None,
        fps: None,
        format: None,
    });
    cam.connect()
        .with_context(|| format!("cannot open camera {index}"))?;
    let captured = capture_views(
        &mut cam,
        frames,
        board,
        &format!("camera{index}"),
        timings,
        failures,
    )?;
    if captured.size.is_none() {
        bail!("the camera gave no frame");
    }
    Ok(captured)
}

#[cfg(not(feature = "camera"))]
fn capture(
    _index: u32,
    _frames: usize,
    _board: BoardSize,
    _timings: &Timings,
    _failures: &mut Failures,
) -> anyhow::Result<Captured> {
    bail!(
        "--camera needs overcam built with the `camera` feature \
         (cargo build --features camera; needs libclang-dev)"
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn corners(board: BoardSize, dx: f64) -> Vec<Vector2<f64>> {
        (0..board.rows)
            .flat_map(|r| {
                (0..board.cols).map(move |c| {
                    Vector2::new(100.0 + 20.0 * c as f64 + dx, 80.0 + 20.0 * r as f64)
                })
            })
            .collect()
    }

    #[test]
    fn a_webcam_view_is_new_only_when_the_board_moved_enough() {
        let board = BoardSize { cols: 9, rows: 6 };
        let size = ImageSize::new(640, 480).unwrap();
        let kept = vec![(PathBuf::from("a"), corners(board, 0.0))];
        // Diagonal 800 px: 5 % is 40 px.
        assert!(!is_new_view(&kept, &corners(board, 39.0), board, size));
        assert!(is_new_view(&kept, &corners(board, 41.0), board, size));
        assert!(is_new_view(&[], &corners(board, 0.0), board, size));
    }
}
