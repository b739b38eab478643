//! `overcam detect`: ArUco markers in photos, one JSON line per image; with `--calib` and
//! `--marker-length`, each marker's IPPE pose (both solutions and their ambiguity).

use super::annotate;
use super::common::{check_outputs, open_gray, open_image, output_folder, write_image, Failures};
use anyhow::Context;
use image::DynamicImage;
use nalgebra::Vector2;
use overcam::aruco::{
    CornerRefine, Detection, Detector, DetectorParameters, Dictionary, DictionarySearch,
};
use overcam::camera::{read_calibration, CameraModel, UndistortMode};
use overcam::image_io::ImageLimits;
use overcam::path_json::with as with_path;
use overcam::pose::{solve_square, MarkerLengths, PosePair, PoseSolution};
use overcam::schedule::{run_in_order, Execution};
use serde_json::{json, Value};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

/// Corner refinement on the command line (OpenCV's names).
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum RefineArg {
    /// Integer contour corners (OpenCV's default).
    None,
    /// cornerSubPix with OpenCV's 4.9+ window rule (overcam's default).
    Subpix,
    /// Line fits to the contour.
    Contour,
}

/// How corners are undistorted before the pose is solved.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum UndistortArg {
    /// OpenCV's five fixed iterations (same answers as cv2.solvePnP).
    Parity,
    /// Iterate to convergence (1e-9 px): better at strong distortion.
    Accurate,
}

/// Arguments of `overcam detect`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Dictionary: OpenCV's name without DICT_, lower case (4x4_50, 6x6_250, aruco_original,
    /// apriltag_36h11), the path of a custom dictionary YAML, or `auto`: every predefined
    /// dictionary is tried on the images and the one that explains their markers is used
    /// (named on stderr and in each line; a dictionary file named `auto` is `./auto`)
    /// [default: 4x4_50, with a warning on stderr when another dictionary explains the photos
    /// better].
    #[arg(long, value_name = "NAME|FILE|auto")]
    dict: Option<std::ffi::OsString>,
    /// Also list the corners of each rejected candidate (`"rejected_corners"`, pixels,
    /// clockwise, as OpenCV's rejectedImgPoints), not only their count.
    #[arg(long)]
    rejected: bool,
    /// Corner refinement [default: subpix, or the --params file's method].
    #[arg(long, value_enum)]
    refine: Option<RefineArg>,
    /// OpenCV detector-parameters YAML (as cv2.aruco.DetectorParameters.writeDetectorParameters).
    #[arg(long, value_name = "FILE")]
    params: Option<PathBuf>,
    /// Also detect white-on-black (inverted) markers.
    #[arg(long)]
    inverted: bool,
    /// Return exactly OpenCV's detections: turns off overcam's one extra check, which rejects
    /// the four one-dimensional aruco_original codes (ids 0, 341, 682, 1023) below 3 px per
    /// cell, where clutter imitates them, and fits `--refine contour` lines in OpenCV's `f32`
    /// arithmetic (CPU-dependent, as its OpenBLAS is).
    #[arg(long)]
    opencv_parity: bool,
    /// Write an annotated PNG per image into this folder, named after the image
    /// (`x.jpg` → `x.png`; outlines, ids, corner 0; axes with a pose). A name ending in / is
    /// created; an annotation never replaces an input, and two images of one name are refused.
    #[arg(long, value_name = "DIR")]
    annotate: Option<PathBuf>,
    /// Worker threads, 1 to 256 (default: all cores).
    #[arg(long, value_name = "N", value_parser = super::common::threads_parser())]
    threads: Option<usize>,
    /// Calibration file (OpenCV YAML, ROS YAML or JSON): adds each marker's pose.
    #[arg(long, value_name = "FILE", requires = "marker_length")]
    calib: Option<PathBuf>,
    /// Marker side in metres (the black square, 0.0001 to 100), for all ids, or ID=METRES per
    /// id (repeat).
    #[arg(
        long = "marker-length",
        value_name = "METRES|ID=METRES",
        requires = "calib",
        allow_negative_numbers = true,
        value_parser = super::common::marker_length_spec
    )]
    marker_length: Vec<String>,
    /// Corner undistortion for the pose.
    #[arg(long, value_enum, default_value = "accurate")]
    undistort: UndistortArg,
    /// Images (PNG or JPEG).
    #[arg(required = true, value_name = "IMAGE")]
    images: Vec<PathBuf>,
}

struct PoseSetup {
    model: CameraModel,
    lengths: MarkerLengths,
    mode: UndistortMode,
}

/// Runs `overcam detect`.
pub fn run(args: &Args, limits: &ImageLimits) -> anyhow::Result<ExitCode> {
    super::common::thread_pool(args.threads)?;
    let mut params = match &args.params {
        Some(path) => DetectorParameters::load(path)?,
        None => DetectorParameters {
            corner_refinement_method: CornerRefine::Subpix,
            ..DetectorParameters::default()
        },
    };
    if let Some(refine) = args.refine {
        params.corner_refinement_method = match refine {
            RefineArg::None => CornerRefine::None,
            RefineArg::Subpix => CornerRefine::Subpix,
            RefineArg::Contour => CornerRefine::Contour,
        };
    }
    if args.inverted {
        params.detect_inverted_marker = true;
    }
    if args.opencv_parity {
        params = params.opencv_parity();
    }
    let choice = match args.dict.as_deref() {
        Some(d) if d == "auto" => Choice::Auto,
        Some(d) => Choice::Given(super::common::load_dictionary(d)?),
        None => Choice::Default,
    };
    let search_params = params.clone();
    let dictionary = match choice {
        Choice::Given(d) => d,
        Choice::Auto => auto_dictionary(&search_params, limits, &args.images)?,
        Choice::Default => Dictionary::predefined(DEFAULT_DICTIONARY)?.clone(),
    };
    // One detector per worker; the first one checks the parameters.
    let detector = Detector::new(dictionary, params).with_context(|| match &args.params {
        Some(path) => format!("{}: bad detector parameters", path.display()),
        None => "bad detector parameters".to_string(),
    })?;
    let pose = match &args.calib {
        Some(path) => Some(PoseSetup {
            model: read_calibration(path)?.model,
            lengths: MarkerLengths::parse(&args.marker_length)?,
            mode: match args.undistort {
                UndistortArg::Parity => UndistortMode::OpenCvParity,
                UndistortArg::Accurate => UndistortMode::accurate(),
            },
        }),
        None => None,
    };
    if let Some(dir) = &args.annotate {
        output_folder(dir, "--annotate")?;
        let annotations: Vec<PathBuf> = args
            .images
            .iter()
            .map(|p| annotation_path(dir, p))
            .collect();
        let mut read: Vec<&Path> = args.images.iter().map(PathBuf::as_path).collect();
        read.extend(args.calib.as_deref());
        read.extend(args.params.as_deref());
        read.extend(args.dict.as_deref().filter(|d| *d != "auto").map(Path::new));
        let plan: Vec<(&Path, &Path)> = args
            .images
            .iter()
            .map(PathBuf::as_path)
            .zip(annotations.iter().map(PathBuf::as_path))
            .collect();
        check_outputs(&read, &plan)?;
    }

    let mut failures = Failures::default();
    let mut stdout = std::io::stdout().lock();
    let mut doubtful: Vec<&Path> = Vec::new();
    // Whole images on the threads when there are enough of them (schedule::Execution::files),
    // the lines printed in input order as they are ready.
    let plan = Execution::current().files(args.images.len());
    let (dictionary, params) = (detector.dictionary().clone(), detector.params().clone());
    let spare = std::sync::Mutex::new(Some(detector));
    run_in_order(
        plan,
        args.images.len(),
        || {
            spare
                .lock()
                .ok()
                .and_then(|mut d| d.take())
                .map_or_else(|| Detector::new(dictionary.clone(), params.clone()), Ok)
        },
        |detector, i, execution| match detector {
            Ok(detector) => detect_one(
                detector,
                execution,
                pose.as_ref(),
                args,
                limits,
                &args.images[i],
            ),
            Err(e) => Err(anyhow::anyhow!("bad detector parameters: {e}")),
        },
        |i, result| -> anyhow::Result<()> {
            let path = &args.images[i];
            if args.dict.is_none() {
                if let Ok(line) = &result {
                    if implausible(line, path) {
                        doubtful.push(path);
                    }
                }
            }
            let line = failures.json_line(path, result);
            writeln!(stdout, "{line}")?;
            Ok(())
        },
    )?;
    drop(stdout);
    if !doubtful.is_empty() {
        check_default(&search_params, limits, &doubtful);
    }
    Ok(failures.exit_code())
}

/// The dictionary `detect` uses when `--dict` is not given (OpenCV's tutorials' too).
const DEFAULT_DICTIONARY: &str = "4x4_50";

/// Images of doubtful default reads searched with every dictionary, at most: the check costs
/// about 22 decodings of each, so a long run of photos is not slowed by it.
const MAX_CHECKED_IMAGES: usize = 3;

/// How `--dict` was given.
enum Choice {
    Given(Dictionary),
    Auto,
    Default,
}

/// `--dict auto`: the predefined dictionary that best explains the markers of all `images`
/// together (unreadable ones are left to the detection pass to report), said on stderr; the
/// default dictionary, so said, when none identifies a marker.
fn auto_dictionary(
    params: &DetectorParameters,
    limits: &ImageLimits,
    images: &[PathBuf],
) -> anyhow::Result<Dictionary> {
    let mut search = DictionarySearch::new(params.clone())?;
    for path in images {
        if let Ok(gray) = open_gray(path, limits) {
            // A 0-pixel image adds nothing; the detection pass reports it.
            let _ = search.add(&gray);
        }
    }
    let Some(best) = search.best() else {
        eprintln!(
            "detect: --dict auto: no predefined dictionary identifies a marker in {} image(s); \
             using {DEFAULT_DICTIONARY}",
            search.images()
        );
        return Ok(Dictionary::predefined(DEFAULT_DICTIONARY)?.clone());
    };
    let ranking = search.ranking();
    let runner_up = ranking
        .iter()
        .find(|t| family(t.name) != family(best.name))
        .map(|t| {
            format!(
                "; next best of another kind: {} ({} markers)",
                t.name, t.markers
            )
        })
        .unwrap_or_default();
    eprintln!(
        "detect: --dict auto chose {}: {} markers ({} read without correction, ids up to {}) in \
         {} of {} image(s){runner_up}",
        best.name,
        best.markers,
        best.exact,
        best.max_id.unwrap_or(0),
        best.images,
        search.images()
    );
    Ok(Dictionary::predefined(best.name)?.clone())
}

/// The kind of a predefined dictionary: `4x4` for `4x4_50` … `4x4_1000` (which share codes),
/// the name itself for the others.
fn family(name: &str) -> &str {
    match name.split_once('_') {
        Some((size, _)) if size.contains('x') => size,
        _ => name,
    }
}

/// A default-dictionary read that may come from another dictionary: no marker among
/// candidates, a marker read with corrected bits, or one id twice (each said on stderr).
fn implausible(line: &Value, path: &Path) -> bool {
    let markers = line["markers"].as_array().map_or(&[][..], Vec::as_slice);
    let rejected = line["rejected"].as_u64().unwrap_or(0);
    let mut ids: Vec<u64> = markers.iter().filter_map(|m| m["id"].as_u64()).collect();
    ids.sort_unstable();
    let mut twice: Vec<u64> = ids
        .windows(2)
        .filter(|w| w[0] == w[1])
        .map(|w| w[0])
        .collect();
    twice.dedup();
    if !twice.is_empty() {
        eprintln!(
            "detect: {}: id(s) {twice:?} found more than once with the default dictionary \
             {DEFAULT_DICTIONARY}",
            path.display()
        );
    }
    let corrected = markers.iter().any(|m| m["hamming"].as_u64() != Some(0));
    !twice.is_empty() || corrected || (markers.is_empty() && rejected > 0)
}

/// With no `--dict`: searches up to [`MAX_CHECKED_IMAGES`] of the `doubtful` images with every
/// dictionary and warns when one explains more markers than the default.
fn check_default(params: &DetectorParameters, limits: &ImageLimits, doubtful: &[&Path]) {
    let Ok(mut search) = DictionarySearch::new(params.clone()) else {
        return;
    };
    let checked: Vec<&Path> = doubtful.iter().copied().take(MAX_CHECKED_IMAGES).collect();
    for path in &checked {
        if let Ok(gray) = open_gray(path, limits) {
            let _ = search.add(&gray);
        }
    }
    let (Some(best), Some(default)) = (search.best(), search.tally(DEFAULT_DICTIONARY)) else {
        return;
    };
    if best.name == DEFAULT_DICTIONARY || best.exact <= default.exact {
        return;
    }
    let names: Vec<String> = checked.iter().map(|p| p.display().to_string()).collect();
    eprintln!(
        "detect: warning: no --dict was given, so {DEFAULT_DICTIONARY} was used, but in {} \
         {} identifies {} marker(s) where {DEFAULT_DICTIONARY} identifies {}: pass --dict {} \
         (or --dict auto)",
        names.join(", "),
        best.name,
        best.exact,
        default.exact,
        best.name
    );
}

/// One image: decoded straight to grey (a JPEG's luma, as OpenCV's `IMREAD_GRAYSCALE`), so
/// the detections do not depend on `--annotate`, which decodes the colour image again to draw
/// on it.
fn detect_one(
    detector: &mut Detector,
    execution: &Execution,
    pose: Option<&PoseSetup>,
    args: &Args,
    limits: &ImageLimits,
    path: &Path,
) -> anyhow::Result<Value> {
    let grey = open_gray(path, limits)?;
    let (width, height) = (grey.width(), grey.height());
    let start = Instant::now();
    let detection = detector.detect_with(&grey, execution)?;
    let detect_ms = start.elapsed().as_secs_f64() * 1e3;

    let poses: Vec<Option<Result<PosePair, String>>> = detection
        .markers
        .iter()
        .map(|m| {
            let setup = pose?;
            let Some(side) = setup.lengths.get(m.id) else {
                return Some(Err(format!("no --marker-length for id {}", m.id)));
            };
            let corners: Vec<Vector2<f64>> =
                m.corners.iter().map(|p| Vector2::new(p.x, p.y)).collect();
            Some(solve_square(&setup.model, side, &corners, setup.mode).map_err(|e| e.to_string()))
        })
        .collect();

    if let Some(dir) = &args.annotate {
        let out = annotation_path(dir, path);
        let side_and_model = |i: usize| -> Option<(&CameraModel, f64, &PoseSolution)> {
            let setup = pose?;
            let pair = poses[i].as_ref()?.as_ref().ok()?;
            Some((
                &setup.model,
                setup.lengths.get(detection.markers[i].id)?,
                &pair.best,
            ))
        };
        let img = open_image(path, limits)?;
        let drawn = annotate::draw_detection(&img, &detection, &side_and_model);
        write_image(&DynamicImage::ImageRgb8(drawn), &out)?;
    }

    let mut line = with_path(
        json!({
            "width": width,
            "height": height,
            "detect_ms": (detect_ms * 1000.0).round() / 1000.0,
            "markers": markers_json(&detection, &poses),
            "rejected": detection.rejected.len(),
            "dictionary": detector.dictionary().name(),
        }),
        "image",
        path,
    );
    if args.rejected {
        line["rejected_corners"] = json!(detection
            .rejected
            .iter()
            .map(|c| c.iter().map(|p| [p.x, p.y]).collect::<Vec<_>>())
            .collect::<Vec<_>>());
    }
    Ok(line)
}

/// The annotation of `image` in `dir`: its stem (its own bytes, so that a name that is not
/// UTF-8 is kept as it is) with `.png`.
fn annotation_path(dir: &Path, image: &Path) -> PathBuf {
    let mut name = image.file_stem().unwrap_or("image".as_ref()).to_os_string();
    name.push(".png");
    dir.join(name)
}

fn solution_json(s: &PoseSolution) -> Value {
    json!({
        "rvec": [s.rvec.x, s.rvec.y, s.rvec.z],
        "tvec": [s.tvec.x, s.tvec.y, s.tvec.z],
        "reprojection_error": s.reprojection_error_px,
    })
}

fn markers_json(detection: &Detection, poses: &[Option<Result<PosePair, String>>]) -> Vec<Value> {
    detection
        .markers
        .iter()
        .zip(poses)
        .map(|(m, pose)| {
            let mut v = json!({
                "id": m.id,
                "corners": m.corners.iter().map(|p| [p.x, p.y]).collect::<Vec<_>>(),
                "hamming": m.hamming,
            });
            if m.inverted {
                v["inverted"] = json!(true);
            }
            match pose {
                Some(Ok(pair)) => {
                    let mut p = solution_json(&pair.best);
                    p["alternative"] = pair.second.as_ref().map_or(Value::Null, solution_json);
                    let ambiguity = pair.ambiguity();
                    p["ambiguity"] = if ambiguity.is_finite() {
                        json!(ambiguity)
                    } else {
                        Value::Null
                    };
                    if pair.non_convex {
                        // Fitted from a crossed (noisy, nearly edge-on) quadrilateral: valid
                        // but less reliable, so say so.
                        p["non_convex"] = json!(true);
                    }
                    v["pose"] = p;
                }
                Some(Err(e)) => v["pose_error"] = json!(e),
                None => {}
            }
            v
        })
        .collect()
}
