//! overcam's fisheye calibration against `cv2.fisheye.calibrate` (fixtures of
//! `tests/opencv/xc_fisheye_calib.py`) on the corners OpenCV found in the shared fisheye sets,
//! and on a synthetic wide lens where OpenCV's start is known to fail.
//!
//! Checks:
//! - Where OpenCV's baseline (RECOMPUTE_EXTRINSIC | FIX_SKEW) converges: fx, fy, cx, cy
//!   within [`INTRINSICS_REL`] (0.5 %, issue 17's bound) of OpenCV's, and our RMS at most
//!   [`RMS_RATIO`] × OpenCV's (both minimise the same cost; we move the poses with the
//!   intrinsics instead of re-initialising them, so we may end lower, never higher).
//! - Where it fails (its `InitExtrinsics` assert): ours converges, and the fit predicts views
//!   it was not fitted to (calibrated on the even views, the odd ones re-scored with
//!   intrinsics fixed) within [`HELD_OUT_RATIO`] × its own RMS plus [`HELD_OUT_FLOOR_PX`].
//! - The synthetic wide lens, where the truth is known: intrinsics within [`TRUTH_REL`] and
//!   the lens within [`LENS_PX`] mean over the image area the boards cover.
//!
//! The seconds of both sides are printed (the ratio is in BENCHMARKS.md, not asserted).

use crate::common;

use nalgebra::{Vector2, Vector3};
use overcam::calib::{calibrate, check_calibration, CalibrationOptions, View};
use overcam::camera::fisheye::ray_from_pixel;
use overcam::camera::{project_points, CameraModel, Distortion, ImageSize, Intrinsics, LensModel};
use serde_json::Value;
use std::time::Instant;

/// Relative bound on fx, fy, cx, cy against OpenCV's where it converges.
const INTRINSICS_REL: f64 = 0.005;
/// Our RMS at most this multiple of OpenCV's.
const RMS_RATIO: f64 = 1.001;
/// Held-out RMS bound: this multiple of the training RMS...
const HELD_OUT_RATIO: f64 = 1.5;
/// ...plus this many pixels.
const HELD_OUT_FLOOR_PX: f64 = 0.1;
/// Intrinsics against the truth of the synthetic lens (0.03 px corner noise).
const TRUTH_REL: f64 = 0.002;
/// Mean lens error against the truth, pixels.
const LENS_PX: f64 = 0.1;

fn fisheye() -> CalibrationOptions {
    CalibrationOptions {
        lens: LensModel::Fisheye,
        ..CalibrationOptions::default()
    }
}

fn model_of(k: &Value, d: &Value) -> CameraModel {
    let g = |r: usize, c: usize| k[r][c].as_f64().unwrap();
    let d: Vec<f64> = d
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    CameraModel::new(
        Intrinsics::new(g(0, 0), g(1, 1), g(0, 2), g(1, 2), 0.0).unwrap(),
        Distortion::fisheye([d[0], d[1], d[2], d[3]]).unwrap(),
    )
    .unwrap()
}

/// A re-scoring error that says a corner lies beyond the field the model can describe.
fn beyond_field(message: &str) -> bool {
    message.contains("outside the fisheye model's field") || message.contains("model folds")
}

/// Calibrated on the even views, re-scored on the odd ones: (training RMS, held-out RMS,
/// held-out views left out). A held-out view with a corner beyond the field the fit can
/// describe (its θ_d stops rising past the training boards: extrapolation, which no
/// calibration vouches for) is left out and counted; any other failure panics.
fn held_out(views: &[View], size: ImageSize) -> (f64, f64, usize) {
    let (even, odd): (Vec<_>, Vec<_>) = views
        .iter()
        .cloned()
        .enumerate()
        .partition(|(i, _)| i % 2 == 0);
    let even: Vec<View> = even.into_iter().map(|(_, v)| v).collect();
    let fit = calibrate(&even, size, &fisheye()).unwrap();
    let (mut sum_sq, mut n, mut left_out) = (0.0, 0usize, 0);
    for (_, v) in &odd {
        match check_calibration(&fit.model, std::slice::from_ref(v), None) {
            Ok(c) => {
                sum_sq += c.rms * c.rms * v.object_points.len() as f64;
                n += v.object_points.len();
            }
            Err(e) if beyond_field(&e.to_string()) => left_out += 1,
            Err(e) => panic!("held-out view: {e}"),
        }
    }
    assert!(
        2 * left_out < odd.len(),
        "most held-out views are beyond the fitted field"
    );
    (fit.rms, (sum_sq / n as f64).sqrt(), left_out)
}

#[cfg_attr(
    overcam_missing = "opencv:fisheye_calib",
    ignore = "needs target/opencv/fisheye_calib: bash tests/run.sh"
)]
#[test]
fn fisheye_calibration_matches_or_beats_opencv_on_the_shared_sets() {
    let Some(dir) = common::opencv_dir("fisheye_calib") else {
        return;
    };
    let sets = common::read_json(&dir.join("sets.json"));
    let mut failures = Vec::new();
    let mut opencv_failed = 0;
    for set in sets.as_array().unwrap() {
        let set = set.as_str().unwrap();
        let fixture = common::read_json(&dir.join(format!("{set}.json")));
        let views = common::board_views(&fixture);
        let size = common::image_size(&fixture);
        let start = Instant::now();
        let ours = match calibrate(&views, size, &fisheye()) {
            Ok(r) => r,
            Err(e) => {
                failures.push(format!("{set}: overcam failed: {e}"));
                continue;
            }
        };
        let secs = start.elapsed().as_secs_f64();
        let o = &fixture["opencv"]["baseline"];
        let k = ours.model.intrinsics;
        eprintln!(
            "{set}: {} views, overcam rms {:.4} px (fx {:.3} fy {:.3}) in {:.1} ms, {} rejected; \
             OpenCV baseline: {}",
            views.len(),
            ours.rms,
            k.fx,
            k.fy,
            secs * 1e3,
            ours.rejected.len(),
            if o["ok"].as_bool().unwrap() {
                format!(
                    "rms {:.4} px in {:.1} ms",
                    o["rms"].as_f64().unwrap(),
                    o["seconds"].as_f64().unwrap() * 1e3
                )
            } else {
                format!("failed: {}", o["error"].as_str().unwrap_or("?"))
            }
        );
        if o["ok"].as_bool().unwrap() {
            let theirs = model_of(&o["camera_matrix"], &o["dist_coeffs"]).intrinsics;
            for (name, a, b) in [
                ("fx", k.fx, theirs.fx),
                ("fy", k.fy, theirs.fy),
                ("cx", k.cx, theirs.cx),
                ("cy", k.cy, theirs.cy),
            ] {
                if (a - b).abs() > INTRINSICS_REL * b.abs() {
                    failures.push(format!("{set}: {name} {a} vs OpenCV {b}"));
                }
            }
            let their_rms = o["rms"].as_f64().unwrap();
            if ours.rms > RMS_RATIO * their_rms {
                failures.push(format!("{set}: rms {} vs OpenCV {their_rms}", ours.rms));
            }
        } else {
            opencv_failed += 1;
            if !ours.converged {
                failures.push(format!("{set}: did not converge where OpenCV fails"));
            }
            let (train, test, left_out) = held_out(&views, size);
            eprintln!(
                "{set}: even views rms {train:.4} px, odd views held out {test:.4} px \
                 ({left_out} beyond the fitted field left out)"
            );
            if test > HELD_OUT_RATIO * train + HELD_OUT_FLOOR_PX {
                failures.push(format!("{set}: held-out rms {test} vs training {train}"));
            }
        }
    }
    eprintln!(
        "OpenCV's baseline failed on {opencv_failed} of {} sets",
        sets.as_array().unwrap().len()
    );
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[cfg_attr(
    overcam_missing = "opencv:fisheye_calib",
    ignore = "needs target/opencv/fisheye_calib: bash tests/run.sh"
)]
#[test]
fn the_wide_lens_opencv_cannot_start_is_recovered() {
    let Some(dir) = common::opencv_dir("fisheye_calib") else {
        return;
    };
    let fixture = common::read_json(&dir.join("synthetic_wide.json"));
    // The premise: OpenCV's baseline fails here (if a future OpenCV succeeds, the test
    // should compare against it instead, so it says so).
    assert!(
        !fixture["opencv"]["baseline"]["ok"].as_bool().unwrap(),
        "OpenCV now calibrates the synthetic wide lens: compare against it"
    );
    let truth = model_of(
        &fixture["truth"]["camera_matrix"],
        &fixture["truth"]["dist_coeffs"],
    );
    let views = common::board_views(&fixture);
    let size = common::image_size(&fixture);
    let ours = calibrate(&views, size, &fisheye()).unwrap();
    assert!(ours.converged && ours.rejected.is_empty());
    let (a, b) = (ours.model.intrinsics, truth.intrinsics);
    for (name, x, y) in [
        ("fx", a.fx, b.fx),
        ("fy", a.fy, b.fy),
        ("cx", a.cx, b.cx),
        ("cy", a.cy, b.cy),
    ] {
        assert!((x - y).abs() < TRUTH_REL * y, "{name}: {x} vs truth {y}");
    }
    // Mean pixel distance between where the two lenses put the same ray, over the disc the
    // corners cover.
    let c = Vector2::new(b.cx, b.cy);
    let seen = views
        .iter()
        .flat_map(|v| &v.image_points)
        .map(|p| (p - c).norm())
        .fold(0.0, f64::max);
    let (mut sum, mut n) = (0.0, 0);
    for y in (0..size.height).step_by(16) {
        for x in (0..size.width).step_by(16) {
            let p = Vector2::new(f64::from(x), f64::from(y));
            if (p - c).norm() > seen {
                continue;
            }
            let ray = ray_from_pixel(&truth, p).unwrap();
            let q = project_points(&ours.model, &Vector3::zeros(), &Vector3::zeros(), &[ray])
                .unwrap()[0];
            sum += (q - p).norm();
            n += 1;
        }
    }
    let mean = sum / f64::from(n);
    assert!(mean < LENS_PX, "lens error {mean} px over {n} pixels");
}
