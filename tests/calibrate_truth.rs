//! Calibration against ground truth: the views of `crates/overcam-tools/src/bin/render_chessboards.rs` (a known
//! 1920×1080 camera with strong distortion, k1 = −0.38), calibrated by overcam and by
//! `cv2.calibrateCameraExtended` (fixture `calibrate`, `tests/opencv/xc_calibrate.py`) on the
//! same corners:
//! - `synthetic_corners`: 100 views, true corners + Gaussian noise σ = 0.2 px (rounded to
//!   float32 as OpenCV takes them);
//! - `synthetic_images`: 20 rendered images (blur, grey noise, room lighting) through
//!   OpenCV's cornerSubPix (11×11, 30 iterations, 0.001), started from the true corners
//!   moved by up to 1.5 px.
//!
//! Tolerances:
//! - [`TRUTH_REL`]: fx, fy, cx, cy within 0.5 % of the truth (the task's bound);
//! - [`CLOSENESS_SLACK_REL`]: our error to the truth at most OpenCV's + 1e-7 relative (both
//!   reach the same minimum; the slack covers rounding of the last iterations);
//! - [`CLOSENESS_SLACK_PX`]: the same for the lens model's largest pixel error to the truth
//!   at the observed corners (1e-3 px);
//! - [`SUBPIX_SLACK_PX`]: overcam's whole pipeline (its own `corner_subpix` on the rendered
//!   images from OpenCV's start points, then `calibrate`) against OpenCV's (0.01 px).

use crate::common;

use nalgebra::Point2;
use nalgebra::Vector2;
use overcam::calib::{
    board_object_points, calibrate, corner_subpix, CalibrationOptions, SubpixCriteria, View,
};
use overcam::camera::{
    undistort_point, CameraModel, Distortion, ImageSize, Intrinsics, UndistortMode,
};
use serde_json::Value;
use std::path::PathBuf;

/// Relative bound on fx, fy, cx, cy against the truth.
const TRUTH_REL: f64 = 0.005;
/// Our own cornerSubPix's corners may differ from OpenCV's by float32 rounding: slack on the
/// lens error of the whole overcam pipeline against OpenCV's.
const SUBPIX_SLACK_PX: f64 = 0.01;
/// Relative slack when comparing our error with OpenCV's.
const CLOSENESS_SLACK_REL: f64 = 1e-7;
/// Pixel slack when comparing the lens models' errors.
const CLOSENESS_SLACK_PX: f64 = 1e-3;

fn renders_dir() -> Option<PathBuf> {
    let base = std::env::var_os("OVERCAM_RENDERS")
        .map(PathBuf::from)
        .unwrap_or_else(|| common::root().join("target/renders"));
    let dir = base.join("calib");
    if dir.join("truth.json").is_file() {
        return Some(dir);
    }
    assert!(
        !common::in_ci(),
        "CI=true and the calibration renders {} are missing (tests/run.sh renders them)",
        dir.display()
    );
    eprintln!("SKIPPED (not in CI): no renders in {}", dir.display());
    None
}

fn model_from(k: &Value, d: &Value) -> CameraModel {
    let g = |r: usize, c: usize| k[r][c].as_f64().unwrap();
    let d: Vec<f64> = d
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    CameraModel::new(
        Intrinsics::new(g(0, 0), g(1, 1), g(0, 2), g(1, 2), 0.0).unwrap(),
        Distortion::from_coeffs(&d).unwrap(),
    )
    .unwrap()
}

/// Largest pixel error of `model` against `truth` where the data is: each observed corner
/// is undistorted with the truth and projected with the model. (Over the whole image the
/// error is dominated by extrapolation beyond the board's reach: the strong distortion is
/// not even invertible near the image corners.)
fn lens_error_px(model: &CameraModel, truth: &CameraModel, views: &[View]) -> f64 {
    let mode = UndistortMode::Accurate {
        max_iterations: 100,
        tolerance_px: 1e-6,
    };
    let mut worst = 0.0f64;
    for p in views.iter().flat_map(|v| &v.image_points) {
        let u = undistort_point(truth, *p, mode).unwrap();
        assert!(u.converged, "truth not invertible at {p}");
        worst = worst.max((model.pixel_from_normalized(u.normalized) - p).norm());
    }
    worst
}

fn check_set(file: &str, truth: &CameraModel, size: ImageSize) -> Vec<String> {
    let Some(dir) = common::opencv_dir("calibrate") else {
        return Vec::new();
    };
    let fx = common::read_json(&dir.join(file));
    let b = &fx["board"];
    let object = board_object_points(
        b["cols"].as_u64().unwrap() as usize,
        b["rows"].as_u64().unwrap() as usize,
        b["square_m"].as_f64().unwrap(),
    );
    let views: Vec<View> = fx["views"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| View {
            object_points: object.clone(),
            image_points: common::points2(&v["corners"]),
        })
        .collect();
    let ours = calibrate(&views, size, &CalibrationOptions::default()).unwrap();
    let o = &fx["opencv"];
    let cv = model_from(&o["camera_matrix"], &o["dist_coeffs"]);
    let t = truth.intrinsics;
    let get = |k: &Intrinsics| [k.fx, k.fy, k.cx, k.cy];
    let (ov, cvv, tv) = (get(&ours.model.intrinsics), get(&cv.intrinsics), get(&t));
    let names = ["fx", "fy", "cx", "cy"];
    let mut failures = Vec::new();
    for i in 0..4 {
        let our_err = (ov[i] - tv[i]).abs() / tv[i];
        let cv_err = (cvv[i] - tv[i]).abs() / tv[i];
        println!(
            "{file} {}: truth {:.4}, ours {:.4} (rel err {our_err:.2e}), OpenCV {:.4} (rel err {cv_err:.2e})",
            names[i], tv[i], ov[i], cvv[i]
        );
        if our_err > TRUTH_REL {
            failures.push(format!(
                "{file} {}: rel error {our_err} > {TRUTH_REL}",
                names[i]
            ));
        }
        if our_err > cv_err + CLOSENESS_SLACK_REL {
            failures.push(format!(
                "{file} {}: our rel error {our_err} > OpenCV's {cv_err}",
                names[i]
            ));
        }
    }
    let (our_lens, cv_lens) = (
        lens_error_px(&ours.model, truth, &views),
        lens_error_px(&cv, truth, &views),
    );
    println!(
        "{file}: {} views, lens model error to truth {our_lens:.4} px (OpenCV {cv_lens:.4} px), \
         rms {:.5} (OpenCV {:.5}), D {:?} (OpenCV {:?})",
        views.len(),
        ours.rms,
        o["rms"].as_f64().unwrap(),
        ours.model.distortion.coeffs(),
        cv.distortion.coeffs()
    );
    if our_lens > cv_lens + CLOSENESS_SLACK_PX {
        failures.push(format!(
            "{file}: lens error {our_lens} px > OpenCV's {cv_lens} px"
        ));
    }
    failures
}

#[cfg_attr(
    overcam_missing = "opencv:calibrate",
    ignore = "needs target/opencv/calibrate: bash tests/run.sh"
)]
#[test]
fn calibration_recovers_the_rendered_camera_at_least_as_well_as_opencv() {
    let Some(dir) = renders_dir() else {
        return;
    };
    let t = common::read_json(&dir.join("truth.json"));
    let truth = model_from(&t["camera_matrix"], &t["dist_coeffs"]);
    let s = &t["image_size"];
    let size =
        ImageSize::new(s[0].as_u64().unwrap() as u32, s[1].as_u64().unwrap() as u32).unwrap();
    let mut failures = check_set("synthetic_corners.json", &truth, size);
    failures.extend(check_set("synthetic_images.json", &truth, size));
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// overcam's own pipeline on the rendered images: `corner_subpix` from the same start points
/// as OpenCV's cornerSubPix, then `calibrate`.
#[cfg_attr(
    overcam_missing = "opencv:calibrate",
    ignore = "needs target/opencv/calibrate: bash tests/run.sh"
)]
#[test]
fn overcam_subpix_and_calibration_recover_the_rendered_camera() {
    let Some(dir) = renders_dir() else {
        return;
    };
    let Some(cv_dir) = common::opencv_dir("calibrate") else {
        return;
    };
    let t = common::read_json(&dir.join("truth.json"));
    let truth = model_from(&t["camera_matrix"], &t["dist_coeffs"]);
    let s = &t["image_size"];
    let size =
        ImageSize::new(s[0].as_u64().unwrap() as u32, s[1].as_u64().unwrap() as u32).unwrap();
    let fx = common::read_json(&cv_dir.join("synthetic_images.json"));
    let b = &fx["board"];
    let object = board_object_points(
        b["cols"].as_u64().unwrap() as usize,
        b["rows"].as_u64().unwrap() as usize,
        b["square_m"].as_f64().unwrap(),
    );
    let points = common::points2;
    let criteria = SubpixCriteria {
        max_iterations: 30,
        epsilon: 0.001,
    };
    let mut worst_vs_opencv = 0.0f64;
    let mut views = Vec::new();
    for v in fx["views"].as_array().unwrap() {
        let gray = image::open(dir.join(v["image"].as_str().unwrap()))
            .unwrap()
            .to_luma8();
        let mut corners: Vec<Point2<f32>> = points(&v["start"])
            .iter()
            .map(|p| Point2::new(p.x as f32, p.y as f32))
            .collect();
        corner_subpix(&gray, &mut corners, (11, 11), None, criteria).unwrap();
        let ours: Vec<Vector2<f64>> = corners
            .iter()
            .map(|p| Vector2::new(f64::from(p.x), f64::from(p.y)))
            .collect();
        for (a, c) in ours.iter().zip(points(&v["corners"])) {
            worst_vs_opencv = worst_vs_opencv.max((a - c).norm());
        }
        views.push(View {
            object_points: object.clone(),
            image_points: ours,
        });
    }
    let ours = calibrate(&views, size, &CalibrationOptions::default()).unwrap();
    let o = &fx["opencv"];
    let cv = model_from(&o["camera_matrix"], &o["dist_coeffs"]);
    let (our_lens, cv_lens) = (
        lens_error_px(&ours.model, &truth, &views),
        lens_error_px(&cv, &truth, &views),
    );
    let (a, k) = (ours.model.intrinsics, truth.intrinsics);
    let rels = [
        (a.fx - k.fx).abs() / k.fx,
        (a.fy - k.fy).abs() / k.fy,
        (a.cx - k.cx).abs() / k.cx,
        (a.cy - k.cy).abs() / k.cy,
    ];
    println!(
        "overcam subpix + calibrate on {} rendered images: corners within {worst_vs_opencv:.2e} px \
         of OpenCV's cornerSubPix; fx/fy/cx/cy rel err to truth {rels:?}; lens error {our_lens:.4} px \
         (OpenCV pipeline {cv_lens:.4} px); rms {:.5}",
        views.len(),
        ours.rms
    );
    assert!(rels.iter().all(|r| *r < TRUTH_REL), "{rels:?}");
    assert!(
        our_lens <= cv_lens + SUBPIX_SLACK_PX,
        "lens error {our_lens} px vs OpenCV's pipeline {cv_lens} px"
    );
}
