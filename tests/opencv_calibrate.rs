//! overcam's `calibrate` against `cv2.calibrateCameraExtended` on the corners OpenCV found
//! in every shared chessboard set (fixtures of `tests/opencv/xc_calibrate.py`), with flags 0,
//! CALIB_FIX_K3 and CALIB_RATIONAL_MODEL.
//!
//! Tolerances:
//! - [`INTRINSICS_REL`]: fx, fy, cx, cy within 0.5 % of OpenCV's (the task's bound; both
//!   minimise the same cost from the same start, OpenCV stopping after 30 iterations).
//! - [`MODEL_PX`]: the two camera models within 0.5 px of each other over a grid covering the
//!   image (a pixel is undistorted with one model and projected with the other, both ways;
//!   points where either inversion does not converge are skipped and counted).
//! - [`RMS_RATIO`]: our RMS at most 1.01 × OpenCV's (we iterate to convergence).
//! - [`STD_REL`]: standard deviations within 10 % of OpenCV's (same formula; the covariance
//!   is inverted at slightly different parameters).
//!
//! Fisheye sets (`"camera_model": "fisheye"` in their set.json) are calibrated here with the
//! standard model too, where the pinhole model cannot describe the lens: the two solvers land
//! on different, poor minima and the models fold inside the image. On those sets only the RMS
//! bound applies (ours no worse than OpenCV's), and where our closed-form start finds no
//! positive focal length (OpenCV takes |1/f²| and goes on) the refusal is printed; the
//! fisheye model is checked against
//! `cv2.fisheye` in `tests/opencv_fisheye_calibrate.rs`.
//!
//! The model and standard-deviation checks need both solvers at the same minimum. With the
//! 8-coefficient rational model OpenCV's 30 iterations sometimes stop far from it (e.g.
//! opencv-samples-left: RMS 13.9 px against our 0.40 px; barry-liang: 0.1506 against
//! 0.1484): when OpenCV's RMS exceeds ours by more than [`SAME_MINIMUM`], those two checks are
//! skipped (and printed); the intrinsics and RMS checks still apply.

use crate::common;

use nalgebra::Vector2;
use overcam::calib::{calibrate, CalibrationOptions, CalibrationResult};
use overcam::camera::{
    undistort_point, CameraModel, Distortion, ImageSize, Intrinsics, UndistortMode,
};
use serde_json::Value;
use std::time::Instant;

/// Relative bound on fx, fy, cx, cy.
const INTRINSICS_REL: f64 = 0.005;
/// Largest pixel difference between the two lens models over the image.
const MODEL_PX: f64 = 0.5;
/// Largest ratio of our RMS to OpenCV's.
const RMS_RATIO: f64 = 1.01;
/// Relative bound on the intrinsic standard deviations.
const STD_REL: f64 = 0.10;
/// OpenCV's RMS / ours above which the two did not reach the same minimum.
const SAME_MINIMUM: f64 = 1.01;
/// At most this share of the 2·GRID² inversions of the model comparison may fail to
/// converge, so that the comparison covers the image (measured: at most 1 of 1152).
const MAX_SKIPPED_SHARE: f64 = 0.05;
/// Grid over the image for the model comparison, per axis.
const GRID: usize = 24;

/// OpenCV's model from its answer.
pub fn opencv_model(o: &Value) -> CameraModel {
    let k = &o["camera_matrix"];
    let g = |r: usize, c: usize| k[r][c].as_f64().unwrap();
    let d: Vec<f64> = o["dist_coeffs"]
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

/// Largest pixel difference between two models over a grid on the image (both directions),
/// and the number of grid points skipped because an inversion did not converge.
pub fn model_difference(a: &CameraModel, b: &CameraModel, size: ImageSize) -> (f64, usize) {
    let mode = UndistortMode::Accurate {
        max_iterations: 100,
        tolerance_px: 1e-6,
    };
    let (mut worst, mut skipped) = (0.0f64, 0);
    for i in 0..GRID {
        for j in 0..GRID {
            let p = Vector2::new(
                (f64::from(size.width) - 1.0) * i as f64 / (GRID - 1) as f64,
                (f64::from(size.height) - 1.0) * j as f64 / (GRID - 1) as f64,
            );
            for (m1, m2) in [(a, b), (b, a)] {
                match undistort_point(m1, p, mode) {
                    Ok(u) if u.converged => {
                        let q = m2.pixel_from_normalized(u.normalized);
                        worst = worst.max((q - p).norm());
                    }
                    _ => skipped += 1,
                }
            }
        }
    }
    (worst, skipped)
}

fn options(flag: &str) -> CalibrationOptions {
    CalibrationOptions {
        fix_k3: flag == "fix_k3",
        rational: flag == "rational",
        ..CalibrationOptions::default()
    }
}

/// Compares one result with OpenCV's; returns failure lines.
fn compare(
    name: &str,
    ours: &CalibrationResult,
    o: &Value,
    size: ImageSize,
    secs: f64,
    fisheye_lens: bool,
) -> Vec<String> {
    let theirs = opencv_model(o);
    let (a, b) = (ours.model.intrinsics, theirs.intrinsics);
    let rel = |x: f64, y: f64| (x - y).abs() / y.abs();
    let rels = [
        rel(a.fx, b.fx),
        rel(a.fy, b.fy),
        rel(a.cx, b.cx),
        rel(a.cy, b.cy),
    ];
    let (model_px, skipped) = model_difference(&ours.model, &theirs, size);
    let cv_rms = o["rms"].as_f64().unwrap();
    let ratio = ours.rms / cv_rms;
    let cv_std: Vec<f64> = o["std_devs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    let our_std = [
        ours.std_devs.fx,
        ours.std_devs.fy,
        ours.std_devs.cx,
        ours.std_devs.cy,
    ];
    let std_rel = our_std
        .iter()
        .zip(&cv_std)
        .map(|(x, y)| if *y > 0.0 { rel(*x, *y) } else { 0.0 })
        .fold(0.0, f64::max);
    println!(
        "{name}: fx/fy/cx/cy rel diff {:.2e}/{:.2e}/{:.2e}/{:.2e}, model diff {model_px:.4} px \
         ({skipped} grid points skipped), rms {:.6} vs OpenCV {cv_rms:.6} (ratio {ratio:.6}), \
         std rel diff {std_rel:.3}, {} iterations, {:.1} ms (debug build) vs OpenCV {:.1} ms",
        rels[0],
        rels[1],
        rels[2],
        rels[3],
        ours.rms,
        ours.iterations,
        secs * 1e3,
        o["seconds"].as_f64().unwrap() * 1e3
    );
    println!(
        "  ours   K ({:.4}, {:.4}, {:.4}, {:.4}) D {:?}\n  OpenCV K ({:.4}, {:.4}, {:.4}, {:.4}) D {:?}",
        a.fx,
        a.fy,
        a.cx,
        a.cy,
        ours.model.distortion.coeffs(),
        b.fx,
        b.fy,
        b.cx,
        b.cy,
        theirs.distortion.coeffs()
    );
    let mut failures = Vec::new();
    if fisheye_lens {
        println!("  a fisheye lens under the pinhole model: only the RMS bound applies");
        if ratio > RMS_RATIO {
            failures.push(format!("{name}: rms {} vs OpenCV {cv_rms}", ours.rms));
        }
        return failures;
    }
    let inversions = 2 * GRID * GRID;
    if skipped as f64 > MAX_SKIPPED_SHARE * inversions as f64 {
        failures.push(format!(
            "{name}: {skipped} of {inversions} model-comparison inversions did not converge"
        ));
    }
    if rels.iter().any(|r| *r > INTRINSICS_REL) {
        failures.push(format!(
            "{name}: intrinsics differ by {rels:?} > {INTRINSICS_REL}"
        ));
    }
    let same_minimum = cv_rms <= SAME_MINIMUM * ours.rms;
    if !same_minimum {
        println!(
            "  OpenCV stopped at a worse point (rms {cv_rms} vs ours {}): model and std-dev \
             checks skipped",
            ours.rms
        );
    }
    if same_minimum && model_px > MODEL_PX {
        failures.push(format!(
            "{name}: models differ by {model_px} px > {MODEL_PX}"
        ));
    }
    if ratio > RMS_RATIO {
        failures.push(format!("{name}: rms {} vs OpenCV {cv_rms}", ours.rms));
    }
    if same_minimum && std_rel > STD_REL {
        failures.push(format!(
            "{name}: std devs {our_std:?} vs OpenCV {:?}",
            &cv_std[..4]
        ));
    }
    failures
}

#[cfg_attr(
    overcam_missing = "opencv:calibrate",
    ignore = "needs target/opencv/calibrate: bash tests/run.sh"
)]
#[test]
fn calibration_matches_opencv_on_every_shared_set() {
    let Some(dir) = common::opencv_dir("calibrate") else {
        return;
    };
    let sets = common::read_json(&dir.join("sets.json"));
    let mut failures = Vec::new();
    for set in sets.as_array().unwrap() {
        let set = set.as_str().unwrap();
        let fixture = common::read_json(&dir.join(format!("{set}.json")));
        let views = common::board_views(&fixture);
        let size = common::image_size(&fixture);
        for flag in ["default", "fix_k3", "rational"] {
            let start = Instant::now();
            // The set's set.json says so (the fixture copies its `camera_model`).
            let fisheye_lens = fixture["camera_model"] == "fisheye";
            let ours = match calibrate(&views, size, &options(flag)) {
                Ok(r) => r,
                // The pinhole start on a fisheye lens: the distortion bends the homographies
                // until no positive focal length fits. OpenCV takes |1/f²| there, which also
                // accepts fronto-parallel boards (a degenerate, wrong focal length), so we
                // refuse; the fisheye model calibrates these sets.
                Err(overcam::calib::CalibError::DegenerateViews { reason }) if fisheye_lens => {
                    println!("{set} [{flag}]: standard model refused on a fisheye lens: {reason}");
                    continue;
                }
                Err(e) => panic!("{set} [{flag}]: {e}"),
            };
            let secs = start.elapsed().as_secs_f64();
            failures.extend(compare(
                &format!("{set} [{flag}, {} views]", views.len()),
                &ours,
                &fixture["opencv"][flag],
                size,
                secs,
                fisheye_lens,
            ));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
