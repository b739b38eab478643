//! `overcam calibrate`: calibrates a camera from photos of a chessboard (or webcam frames),
//! or re-checks an existing calibration on new photos (`--check FILE`).
//!
//! Photos (files, or folders of .jpg/.jpeg/.png) are processed in parallel: grey
//! conversion, [`find_chessboard`], `cornerSubPix` (half-window 11, 30 iterations, 0.001 px,
//! as OpenCV's tutorial). A photo is rejected, with its reason, when it cannot be read, its
//! size differs from the majority size of the readable photos (the calibration is made at one
//! size), or the board is not found. A progress bar goes to stderr; the JSON summary to stdout:
//! `{"rms", "image_size", "camera_matrix", "dist_coeffs", "std_devs", "views_used",
//! "views_total", "per_view_rms": [{"image", "rms"}], "outliers", "rejected": [{"image",
//! "reason"}], "iterations", "file"}`. The calibration is written as OpenCV YAML by default
//! to `calib/<name>.yaml` (name: `--name`, else the folder of the first input, else
//! `camera<INDEX>`). Exit code 2 when no calibration could be made (the summary then has
//! `"error"`).
//!
//! `--check FILE IMAGE...`: the intrinsics of FILE are kept, each photo's pose is estimated,
//! and the JSON `{"calibration", "rms", "threshold_px", "drifted", "verdict", "per_view_rms",
//! "rejected"}` is printed (rule in [`overcam::calib::check_calibration`]); exit code 1 on
//! drift.
//!
//! `--camera INDEX --frames N` (cargo feature `camera`): frames are streamed and a frame is
//! kept when the board is found and its four outer corners have moved by at least
//! [`NEW_VIEW_FRACTION`] of the image diagonal (the largest of the four displacements) from
//! those of every view kept so far, so that the views differ in position, scale or tilt.
//! Capture stops after N kept views (or [`MAX_CAMERA_FRAMES`] frames).

use anyhow::{bail, Context};
use indicatif::{ProgressBar, ProgressStyle};
use nalgebra::Vector2;
use overcam::calib::{
    board_object_points, calibrate, check_calibration, find_chessboard, refine_corners, BoardSize,
    CalibrationOptions, CalibrationResult, ChessboardParams, SubpixCriteria, View,
};
use overcam::camera::{read_calibration, write_calibration, CalibFormat, Calibration, ImageSize};
use rayon::prelude::*;
use serde_json::{json, Value};
use std::collections::HashMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// A webcam frame is a new view when its board corners moved by this fraction of the image
/// diagonal from every kept view.
#[cfg_attr(not(feature = "camera"), allow(dead_code))]
pub const NEW_VIEW_FRACTION: f64 = 0.05;
/// Frames read from a webcam at most, kept or not.
#[cfg_attr(not(feature = "camera"), allow(dead_code))]
pub const MAX_CAMERA_FRAMES: usize = 10_000;
/// cornerSubPix half-window for calibration (OpenCV's tutorial: winSize (11, 11)).
const SUBPIX_HALF_WINDOW: usize = 11;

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
    #[arg(long, value_name = "COLSxROWS")]
    board: BoardSize,
    /// Side of one square, metres.
    #[arg(long, value_name = "METRES", required_unless_present = "check")]
    square: Option<f64>,
    /// Calibration file to write (default calib/<name>.yaml, or .json with --format json).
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
    /// 8-coefficient rational model (CALIB_RATIONAL_MODEL).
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
    /// Webcam index to capture from (feature `camera`).
    #[arg(long, value_name = "INDEX", conflicts_with_all = ["inputs", "check"], requires = "frames")]
    camera: Option<u32>,
    /// Views to keep from the webcam.
    #[arg(long, value_name = "N", requires = "camera")]
    frames: Option<usize>,
    /// Photos or folders of photos.
    #[arg(value_name = "IMAGE_OR_FOLDER", required_unless_present = "camera")]
    inputs: Vec<PathBuf>,
}

/// One photo's outcome.
enum Found {
    Corners(ImageSize, Vec<Vector2<f64>>),
    Rejected(String),
}

/// Expands folders into their photos (sorted), keeps files as given.
fn collect_images(inputs: &[PathBuf]) -> anyhow::Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for input in inputs {
        if input.is_dir() {
            let mut files: Vec<PathBuf> = std::fs::read_dir(input)
                .with_context(|| format!("cannot list {}", input.display()))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| {
                    p.is_file()
                        && p.extension().and_then(|e| e.to_str()).is_some_and(|e| {
                            ["jpg", "jpeg", "png"]
                                .iter()
                                .any(|x| e.eq_ignore_ascii_case(x))
                        })
                })
                .collect();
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
fn detect(gray: &image::GrayImage, board: BoardSize) -> Result<Option<Vec<Vector2<f64>>>, String> {
    let found = find_chessboard(gray, board, &ChessboardParams::default())
        .map_err(|e| format!("chessboard detection failed: {e}"))?;
    let Some(mut corners) = found else {
        return Ok(None);
    };
    let criteria = SubpixCriteria {
        max_iterations: 30,
        epsilon: 0.001,
    };
    refine_corners(gray, &mut corners, SUBPIX_HALF_WINDOW, criteria)
        .map_err(|e| format!("corner refinement failed: {e}"))?;
    Ok(Some(
        corners.iter().map(|p| Vector2::new(p.x, p.y)).collect(),
    ))
}

fn process(path: &Path, board: BoardSize) -> Found {
    let gray = match super::common::open_gray(path) {
        Ok(g) => g,
        Err(e) => return Found::Rejected(format!("unreadable: {e:#}")),
    };
    let Ok(size) = ImageSize::new(gray.width(), gray.height()) else {
        return Found::Rejected("empty image".into());
    };
    match detect(&gray, board) {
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
/// rejected (path, reason) and the size.
#[allow(clippy::type_complexity)]
fn detect_all(
    images: &[PathBuf],
    board: BoardSize,
    size: Option<ImageSize>,
) -> (
    Vec<(PathBuf, Vec<Vector2<f64>>)>,
    Vec<(PathBuf, String)>,
    Option<ImageSize>,
) {
    let bar = progress(images.len(), "detecting the chessboard");
    let found: Vec<Found> = images
        .par_iter()
        .map(|p| {
            let f = process(p, board);
            bar.inc(1);
            f
        })
        .collect();
    bar.finish_and_clear();
    let size = size.or_else(|| {
        let mut counts: HashMap<ImageSize, usize> = HashMap::new();
        for f in &found {
            if let Found::Corners(s, _) = f {
                *counts.entry(*s).or_default() += 1;
            }
        }
        // Photos where the board was not found also vote: re-read their size cheaply.
        for (p, f) in images.iter().zip(&found) {
            if let Found::Rejected(_) = f {
                if let Ok((w, h)) = image::image_dimensions(p) {
                    if let Ok(s) = ImageSize::new(w, h) {
                        *counts.entry(s).or_default() += 1;
                    }
                }
            }
        }
        counts
            .into_iter()
            .max_by_key(|(s, n)| (*n, s.width, s.height))
            .map(|(s, _)| s)
    });
    let (mut used, mut rejected) = (Vec::new(), Vec::new());
    for (p, f) in images.iter().zip(found) {
        match f {
            Found::Corners(s, c) if Some(s) == size => used.push((p.clone(), c)),
            Found::Corners(s, _) => {
                let want = size.map_or_else(String::new, |z| z.to_string());
                rejected.push((p.clone(), format!("size {s} differs from {want}")));
            }
            Found::Rejected(r) => rejected.push((p.clone(), r)),
        }
    }
    (used, rejected, size)
}

fn rejected_json(rejected: &[(PathBuf, String)]) -> Vec<Value> {
    rejected
        .iter()
        .map(|(p, r)| json!({"image": p, "reason": r}))
        .collect()
}

fn print(value: &Value) -> anyhow::Result<()> {
    let mut out = std::io::stdout().lock();
    writeln!(out, "{}", serde_json::to_string_pretty(value)?)?;
    Ok(())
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
    let first = args.inputs.first();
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

fn summary(
    result: &CalibrationResult,
    used: &[(PathBuf, Vec<Vector2<f64>>)],
    rejected: &[(PathBuf, String)],
    total: usize,
    file: &Path,
) -> Value {
    let k = result.model.intrinsics;
    let names = ["k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6"];
    let mut std = serde_json::Map::new();
    std.insert("fx".into(), json!(result.std_devs.fx));
    std.insert("fy".into(), json!(result.std_devs.fy));
    std.insert("cx".into(), json!(result.std_devs.cx));
    std.insert("cy".into(), json!(result.std_devs.cy));
    for (n, v) in names.iter().zip(&result.std_devs.distortion) {
        std.insert((*n).into(), json!(v));
    }
    json!({
        "rms": result.rms,
        "image_size": [result.image_size.width, result.image_size.height],
        "camera_matrix": [[k.fx, 0.0, k.cx], [0.0, k.fy, k.cy], [0.0, 0.0, 1.0]],
        "dist_coeffs": result.model.distortion.coeffs(),
        "std_devs": std,
        "views_used": used.len(),
        "views_total": total,
        "per_view_rms": used.iter().zip(&result.per_view_rms)
            .map(|((p, _), r)| json!({"image": p, "rms": r})).collect::<Vec<_>>(),
        "outliers": result.outliers.iter().map(|&i| json!(used[i].0)).collect::<Vec<_>>(),
        "rejected": rejected_json(rejected),
        "iterations": result.iterations,
        "file": file,
    })
}

/// Runs `overcam calibrate`.
pub fn run(args: &Args) -> anyhow::Result<ExitCode> {
    if let Some(file) = &args.check {
        return run_check(args, file);
    }
    let square = args.square.unwrap_or(1.0);
    if !(square.is_finite() && square > 0.0) {
        bail!("--square {square} must be a positive number of metres");
    }
    let (used, rejected, size, total) = if let Some(index) = args.camera {
        let frames = args.frames.unwrap_or(0);
        if frames < 3 {
            bail!("--frames {frames}: a calibration needs at least 3 views");
        }
        let (used, size) = capture(index, frames, args.board)?;
        let n = used.len();
        (used, Vec::new(), Some(size), n)
    } else {
        let images = collect_images(&args.inputs)?;
        let (used, rejected, size) = detect_all(&images, args.board, None);
        (used, rejected, size, images.len())
    };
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
        rational: args.rational,
        fix_aspect_ratio: args.fix_aspect,
        aspect_ratio: 1.0,
        zero_tangent: args.zero_tangent,
        fix_principal_point: args.fix_principal_point,
        ..CalibrationOptions::default()
    };
    let views = views_from(&used, args.board, square);
    let spinner = ProgressBar::new_spinner();
    spinner.set_message(format!("calibrating on {} views", views.len()));
    let result = calibrate(&views, size, &options);
    spinner.finish_and_clear();
    let result = match result {
        Ok(r) => r,
        Err(e) => return fail(format!("calibration failed: {e}")),
    };
    let name = default_name(args);
    let format = match args.format {
        Format::Opencv => CalibFormat::OpenCvYaml,
        Format::Ros => CalibFormat::RosYaml,
        Format::Json => CalibFormat::Json,
    };
    let file = args.out.clone().unwrap_or_else(|| {
        let ext = if format == CalibFormat::Json {
            "json"
        } else {
            "yaml"
        };
        PathBuf::from("calib").join(format!("{name}.{ext}"))
    });
    if let Some(dir) = file.parent() {
        if !dir.as_os_str().is_empty() {
            std::fs::create_dir_all(dir)
                .with_context(|| format!("cannot create {}", dir.display()))?;
        }
    }
    let cal = Calibration {
        model: result.model,
        image_size: Some(size),
        rms_px: Some(result.rms),
        camera_name: Some(name),
    };
    write_calibration(&file, &cal, format)?;
    print(&summary(&result, &used, &rejected, total, &file))?;
    Ok(ExitCode::SUCCESS)
}

fn run_check(args: &Args, file: &Path) -> anyhow::Result<ExitCode> {
    let cal = read_calibration(file)?;
    let images = collect_images(&args.inputs)?;
    let (used, rejected, _) = detect_all(&images, args.board, cal.image_size);
    if used.is_empty() {
        print(&json!({
            "error": "the board was found in no photo",
            "calibration": file,
            "rejected": rejected_json(&rejected),
        }))?;
        bail!("the board was found in no photo");
    }
    let views = views_from(&used, args.board, args.square.unwrap_or(1.0));
    let check = check_calibration(&cal.model, &views, cal.rms_px)?;
    print(&json!({
        "calibration": file,
        "reference_rms": cal.rms_px,
        "rms": check.rms,
        "threshold_px": check.threshold_px,
        "drifted": check.drifted,
        "verdict": if check.drifted { "drift" } else { "ok" },
        "per_view_rms": used.iter().zip(&check.per_view_rms)
            .map(|((p, _), r)| json!({"image": p, "rms": r})).collect::<Vec<_>>(),
        "rejected": rejected_json(&rejected),
    }))?;
    Ok(if check.drifted {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    })
}

/// The largest displacement of the board's four outer corners between two detections.
#[cfg_attr(not(feature = "camera"), allow(dead_code))]
fn outer_corner_shift(a: &[Vector2<f64>], b: &[Vector2<f64>], board: BoardSize) -> f64 {
    let n = board.cols * board.rows;
    let idx = [0, board.cols - 1, n - board.cols, n - 1];
    idx.iter()
        .map(|&i| (a[i] - b[i]).norm())
        .fold(0.0, f64::max)
}

/// True when `corners` differ enough from every kept view (see the module doc).
#[cfg_attr(not(feature = "camera"), allow(dead_code))]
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

#[cfg(feature = "camera")]
#[allow(clippy::type_complexity)]
fn capture(
    index: u32,
    frames: usize,
    board: BoardSize,
) -> anyhow::Result<(Vec<(PathBuf, Vec<Vector2<f64>>)>, ImageSize)> {
    use nokhwa::pixel_format::LumaFormat;
    use nokhwa::utils::{CameraIndex, RequestedFormat, RequestedFormatType};
    let format = RequestedFormat::new::<LumaFormat>(RequestedFormatType::AbsoluteHighestResolution);
    let mut cam = nokhwa::Camera::new(CameraIndex::Index(index), format)
        .with_context(|| format!("cannot open camera {index}"))?;
    cam.open_stream()
        .context("cannot start the camera stream")?;
    let bar = progress(frames, "capturing views");
    let mut kept: Vec<(PathBuf, Vec<Vector2<f64>>)> = Vec::new();
    let mut size = None;
    for n in 0..MAX_CAMERA_FRAMES {
        if kept.len() >= frames {
            break;
        }
        let frame = cam.frame().context("cannot read a frame")?;
        let gray: image::GrayImage = frame
            .decode_image::<LumaFormat>()
            .context("cannot decode a frame")?;
        let s = ImageSize::new(gray.width(), gray.height())?;
        if size.is_some_and(|z| z != s) {
            continue;
        }
        size = Some(s);
        if let Ok(Some(c)) = detect(&gray, board) {
            if is_new_view(&kept, &c, board, s) {
                kept.push((PathBuf::from(format!("camera{index}:frame{n}")), c));
                bar.inc(1);
            }
        }
    }
    bar.finish_and_clear();
    let _ = cam.stop_stream();
    let size = size.context("the camera gave no frame")?;
    Ok((kept, size))
}

#[cfg(not(feature = "camera"))]
#[allow(clippy::type_complexity)]
fn capture(
    _index: u32,
    _frames: usize,
    _board: BoardSize,
) -> anyhow::Result<(Vec<(PathBuf, Vec<Vector2<f64>>)>, ImageSize)> {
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
