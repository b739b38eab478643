//! `overcam undistort`: removes lens distortion from photos with a calibration file.
//!
//! Standard and fisheye calibrations alike: the output is a pinhole view. Its camera matrix
//! is the calibration's own (as `cv2.undistort`, and `cv2.fisheye.undistortImage` with
//! Knew = K), or for the standard model `--alpha` (getOptimalNewCameraMatrix), for the
//! fisheye model `--balance` / `--fov-scale` (estimateNewCameraMatrixForUndistortRectify).
//!
//! One JSON line per input on stdout (`{"image", "output", "width", "height", "roi"}` or
//! `{"image", "error"}`); a bad input is reported and the others are still processed.

use super::common::{
    check_outputs, names_folder, open_image, output_folder, output_parent, write_image_with,
    Failures,
};
use anyhow::{bail, Context};
use image::DynamicImage;
use overcam::camera::fisheye::estimate_new_camera_matrix;
use overcam::camera::{
    optimal_new_camera_matrix, read_calibration, Calibration, ImageSize, Intrinsics, PixelRect,
    UndistortMode, Undistorter,
};
use overcam::image_io::ImageLimits;
use overcam::path_json::with as with_path;
use overcam::schedule::{run_in_order, Execution};
use std::collections::HashMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::{Arc, Mutex};

/// Arguments of `overcam undistort`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Calibration file: OpenCV YAML, ROS camera_info YAML or overcam JSON (detected).
    #[arg(long, value_name = "FILE")]
    calib: PathBuf,
    /// Free scaling, 0 to 1, as getOptimalNewCameraMatrix: 0 keeps only valid pixels, 1 keeps
    /// every source pixel. Without it the output uses the calibration's own camera matrix, as
    /// cv2.undistort does.
    #[arg(
        long,
        value_name = "A",
        conflicts_with_all = ["balance", "fov_scale"],
        allow_negative_numbers = true,
        value_parser = super::common::number_in(0.0, 1.0, "0 keeps only valid pixels, 1 every source pixel")
    )]
    alpha: Option<f64>,
    /// Fisheye calibrations: the new focal length between filling the view (0) and keeping
    /// the four edge midpoints in view (1), as estimateNewCameraMatrixForUndistortRectify.
    #[arg(
        long,
        value_name = "B",
        allow_negative_numbers = true,
        value_parser = super::common::number_in(0.0, 1.0, "0 fills the view, 1 keeps the edge midpoints")
    )]
    balance: Option<f64>,
    /// Fisheye calibrations: divide the new focal length by this, 0.01 to 100 (> 1 shows more
    /// of the field). With --balance it is estimateNewCameraMatrixForUndistortRectify's
    /// fov_scale; alone it scales the calibration's own focal lengths, principal point kept,
    /// which works for lenses whose edges are 90 degrees or more off axis.
    #[arg(
        long,
        value_name = "S",
        allow_negative_numbers = true,
        value_parser = super::common::number_in(0.01, 100.0, "a factor on the field of view")
    )]
    fov_scale: Option<f64>,
    /// Images to undistort (PNG or JPEG; grey stays grey, colour stays colour).
    #[arg(required = true, value_name = "INPUT")]
    inputs: Vec<PathBuf>,
    /// Output file (one input) or folder (several inputs, an existing folder, or a name ending
    /// in / which is created). Outputs keep the input's file name; the extension chooses the
    /// format. An output never replaces an input, and two inputs of the same name are refused.
    #[arg(short, long, value_name = "OUT")]
    out: PathBuf,
    /// JPEG quality of .jpg outputs, 1 to 100 (OpenCV's IMWRITE_JPEG_QUALITY).
    #[arg(long, value_name = "Q", default_value_t = super::common::DEFAULT_JPEG_QUALITY,
          value_parser = clap::value_parser!(u8).range(1..=100))]
    jpeg_quality: u8,
    /// Worker threads, 1 to 256 (default: all cores).
    #[arg(long, value_name = "N", value_parser = super::common::threads_parser())]
    threads: Option<usize>,
}

/// The undistortion of each image size, built once (by the first image of that size; the
/// others of that size wait for it) and shared by every worker.
type Undistorters = Mutex<HashMap<ImageSize, Arc<(Undistorter, PixelRect)>>>;

/// Runs `overcam undistort`.
pub fn run(args: &Args, limits: &ImageLimits) -> anyhow::Result<ExitCode> {
    super::common::thread_pool(args.threads)?;
    let calib = read_calibration(&args.calib)?;
    let fisheye = calib.model.distortion.is_fisheye();
    if fisheye && args.alpha.is_some() {
        bail!(
            "--alpha is for the standard lens model and {} is a fisheye calibration: use \
             --balance (and --fov-scale)",
            args.calib.display()
        );
    }
    if !fisheye && (args.balance.is_some() || args.fov_scale.is_some()) {
        bail!(
            "--balance and --fov-scale are for fisheye calibrations and {} is a standard one: \
             use --alpha",
            args.calib.display()
        );
    }
    // A folder when named so (a trailing /), when it is one, or for several inputs.
    let out_is_dir = names_folder(&args.out) || args.out.is_dir() || args.inputs.len() > 1;
    if out_is_dir {
        output_folder(&args.out, "-o")?;
    } else {
        output_parent(&args.out, "-o")?;
    }
    // Every output is known before any work: none may replace an input or another output.
    let outputs: Vec<Option<PathBuf>> = args
        .inputs
        .iter()
        .map(|input| {
            if out_is_dir {
                input.file_name().map(|name| args.out.join(name))
            } else {
                Some(args.out.clone())
            }
        })
        .collect();
    let mut read: Vec<&Path> = args.inputs.iter().map(PathBuf::as_path).collect();
    read.push(&args.calib);
    let plan: Vec<(&Path, &Path)> = args
        .inputs
        .iter()
        .zip(&outputs)
        .filter_map(|(i, o)| Some((i.as_path(), o.as_deref()?)))
        .collect();
    check_outputs(&read, &plan)?;

    let undistorters = Undistorters::default();
    let mut failures = Failures::default();
    let mut stdout = std::io::stdout().lock();
    // Whole images on the threads when there are enough of them, lines in input order.
    run_in_order(
        Execution::current().files(args.inputs.len()),
        args.inputs.len(),
        || (),
        |_, i, _| {
            let output = outputs[i]
                .as_deref()
                .ok_or_else(|| anyhow::anyhow!("not a file name"))?;
            undistort_one(args, limits, &calib, &args.inputs[i], output, &undistorters)
        },
        |i, result| -> anyhow::Result<()> {
            let input = &args.inputs[i];
            let line = match (result, &outputs[i]) {
                (Ok((size, roi)), Some(output)) => {
                    let v = serde_json::json!({
                        "width": size.width,
                        "height": size.height,
                        "roi": [roi.x, roi.y, roi.width, roi.height],
                    });
                    with_path(with_path(v, "image", input), "output", output)
                }
                (Ok(_), None) => failures.json_line(input, Err(anyhow::anyhow!("not a file name"))),
                (Err(err), _) => failures.json_line(input, Err(err)),
            };
            writeln!(stdout, "{line}")?;
            Ok(())
        },
    )?;
    Ok(failures.exit_code())
}

fn undistort_one(
    args: &Args,
    limits: &ImageLimits,
    calib: &Calibration,
    input: &Path,
    output: &Path,
    undistorters: &Undistorters,
) -> anyhow::Result<(ImageSize, PixelRect)> {
    let img = open_image(input, limits)?;
    let size = ImageSize::new(img.width(), img.height())?;
    if let Some(expected) = calib.image_size {
        if expected != size {
            bail!(
                "image is {size} but the calibration {} is for {expected}",
                args.calib.display()
            );
        }
    }
    let cached = undistorters
        .lock()
        .map_err(|_| anyhow::anyhow!("an undistortion of another image failed"))?
        .get(&size)
        .cloned();
    let built = match cached {
        Some(built) => built,
        None => {
            // Built without holding the lock: the map's own parallel loops can run another
            // image's task on this thread (rayon steals work while it waits), and that task
            // would wait for the lock forever. Two workers may build one size twice, at the
            // start only; the first one stored is kept.
            let built = Arc::new(build_undistorter(args, calib, size)?);
            undistorters
                .lock()
                .map_err(|_| anyhow::anyhow!("an undistortion of another image failed"))?
                .entry(size)
                .or_insert(built)
                .clone()
        }
    };
    let (und, roi) = &*built;
    let result = match img {
        DynamicImage::ImageLuma8(grey) => DynamicImage::ImageLuma8(und.undistort_gray(&grey)?),
        other => DynamicImage::ImageRgb8(und.undistort_rgb(&other.to_rgb8())?),
    };
    write_image_with(&result, output, args.jpeg_quality)?;
    Ok((size, *roi))
}

/// The undistortion of `size` images and the valid-pixel rectangle, with the new camera matrix
/// the options ask for.
fn build_undistorter(
    args: &Args,
    calib: &Calibration,
    size: ImageSize,
) -> anyhow::Result<(Undistorter, PixelRect)> {
    let full = PixelRect {
        x: 0,
        y: 0,
        width: size.width as i32,
        height: size.height as i32,
    };
    let (new_k, roi): (Intrinsics, PixelRect) = match args.alpha {
        Some(alpha) => optimal_new_camera_matrix(&calib.model, size, alpha, size, false)?,
        None if args.balance.is_none() && args.fov_scale.is_some() => {
            let s = args.fov_scale.unwrap_or(1.0);
            let k = calib.model.intrinsics;
            let k = Intrinsics::new(k.fx / s, k.fy / s, k.cx, k.cy, k.skew / s)?;
            (k, full)
        }
        None if args.balance.is_some() => {
            let k = estimate_new_camera_matrix(
                &calib.model,
                size,
                None,
                args.balance.unwrap_or(0.0),
                None,
                args.fov_scale.unwrap_or(1.0),
                UndistortMode::Accurate {
                    max_iterations: 50,
                    tolerance_px: 1e-9,
                },
            )
            .with_context(|| {
                format!(
                    "no pinhole view for --balance/--fov-scale with {} (an edge \
                     midpoint 90 degrees or more off axis cannot be shown; leave \
                     them out to use the calibration's camera matrix)",
                    args.calib.display()
                )
            })?;
            (k, full)
        }
        None => (calib.model.intrinsics, full),
    };
    Ok((Undistorter::new(&calib.model, size, &new_k)?, roi))
}
