//! Cross-check of the undistortion maps and the 8-bit bilinear remap against OpenCV
//! (fixtures from `tests/opencv/xc_remap.py`, area `remap`).
//!
//! Cameras: the shared 1920x1080 webcam and 640x480 ChArUco calibrations, and random 320x240
//! cameras with 5, 8 and 14 coefficients (the last with a rectification rotation), each with
//! newK = K and with a zoomed, shifted newK.
//!
//! Tolerance contract:
//! - float maps (`initUndistortRectifyMap`, CV_32FC1): within [`MAP_TOL_PX`] at every sampled
//!   pixel;
//! - fixed-point maps (CV_16SC2 + CV_16UC1): identical except at most
//!   [`MAX_FIXED_MAP_MISMATCH`] of the sampled pixels;
//! - images (`cv2.undistort`, `cv2.remap` with fixed-point and with float maps): at least
//!   [`MIN_WITHIN_ONE`] of the pixels within one grey level, and at least [`MIN_IDENTICAL`]
//!   bit-identical (the kernels are reproduced exactly; the measured fractions are printed).
//!   `cv2.undistort` and `remap` with CV_16SC2 maps are compared with
//!   `Interpolation::FixedPoint`, `remap` with CV_32FC1 maps with
//!   `Interpolation::FixedPointFromFloatMap` (OpenCV 4.14 rounds the float maps to 1/32 pixel;
//!   its newer float kernel is not used for 8-bit images in this release).

use crate::common;

use image::{DynamicImage, GrayImage, RgbImage};
use nalgebra::Matrix3;
use overcam::camera::{
    CameraModel, Distortion, FixedPointMap, ImageSize, Interpolation, Intrinsics, UndistortMap,
    UndistortOptions, Undistorter,
};
use serde_json::Value;
use std::path::Path;

/// The brief's contract for the float maps: our f64 arithmetic vs OpenCV's (partly fused)
/// f64 arithmetic, both rounded to f32 (one f32 ulp at 2000 px is 1.2e-4 / 2).
const MAP_TOL_PX: f64 = 1e-4;
/// A 1/32-pixel rounding can flip where OpenCV's fused multiply-adds and our separate ones
/// differ in the last bit of a coordinate that is within ~1e-13 of a rounding midpoint.
const MAX_FIXED_MAP_MISMATCH: f64 = 1e-4;
/// The brief's contract: 99.9 % of the pixels within one grey level.
const MIN_WITHIN_ONE: f64 = 0.999;
/// Both kernels are reproduced exactly, so nearly every pixel must be identical; the margin
/// is for coordinates that round differently as above.
const MIN_IDENTICAL: f64 = 0.9999;

fn matrix(v: &Value) -> Matrix3<f64> {
    let rows: Vec<Vec<f64>> = serde_json::from_value(v.clone()).expect("3x3 matrix");
    Matrix3::from_fn(|r, c| rows[r][c])
}

fn read_raw<T: Copy>(path: &Path, conv: impl Fn(&[u8]) -> T, size: usize) -> Vec<T> {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    bytes.chunks_exact(size).map(conv).collect()
}

struct Case {
    name: String,
    size: ImageSize,
    model: CameraModel,
    new_k: Intrinsics,
    r: Option<Matrix3<f64>>,
    step: usize,
    json: Value,
}

fn cases(dir: &Path) -> Vec<Case> {
    let root = common::read_json(&dir.join("cases.json"));
    root["cases"]
        .as_array()
        .expect("cases")
        .iter()
        .map(|c| {
            let d: Vec<f64> = serde_json::from_value(c["dist_coeffs"].clone()).expect("D");
            let model = CameraModel::new(
                Intrinsics::from_matrix(&matrix(&c["camera_matrix"])).expect("K"),
                Distortion::from_coeffs(&d).expect("D"),
            )
            .expect("camera");
            Case {
                name: c["name"].as_str().expect("name").to_string(),
                size: ImageSize::new(
                    c["width"].as_u64().expect("width") as u32,
                    c["height"].as_u64().expect("height") as u32,
                )
                .expect("size"),
                model,
                new_k: Intrinsics::from_matrix(&matrix(&c["new_camera_matrix"])).expect("newK"),
                r: (!c["rectification"].is_null()).then(|| matrix(&c["rectification"])),
                step: c["map_step"].as_u64().expect("step") as usize,
                json: c.clone(),
            }
        })
        .collect()
}

/// Indices of the sampled pixels, in the order the fixture wrote them.
fn sampled(size: ImageSize, step: usize) -> Vec<usize> {
    let w = size.width as usize;
    (0..size.height as usize)
        .step_by(step)
        .flat_map(|y| (0..w).step_by(step).map(move |x| y * w + x))
        .collect()
}

#[cfg_attr(
    overcam_missing = "opencv:remap",
    ignore = "needs target/opencv/remap: bash tests/run.sh"
)]
#[test]
fn maps_match_opencv() {
    let Some(dir) = common::opencv_dir("remap") else {
        return;
    };
    for case in cases(&dir) {
        let maps = &case.json["maps"];
        let file = |k: &str| dir.join(maps[k].as_str().expect("map file"));
        let f32le = |b: &[u8]| f32::from_le_bytes([b[0], b[1], b[2], b[3]]);
        let ox = read_raw(&file("x"), f32le, 4);
        let oy = read_raw(&file("y"), f32le, 4);
        let oxy = read_raw(&file("xy"), |b| i16::from_le_bytes([b[0], b[1]]), 2);
        let ofrac = read_raw(&file("frac"), |b| u16::from_le_bytes([b[0], b[1]]), 2);
        let idx = sampled(case.size, case.step);
        assert_eq!(idx.len(), ox.len(), "{}: sample count", case.name);

        let ours =
            UndistortMap::new(&case.model, case.size, &case.new_k, case.r.as_ref()).expect("map");
        let mut worst = (0.0f64, 0usize);
        for (s, &i) in idx.iter().enumerate() {
            let e = ((ours.map_x()[i] - ox[s]) as f64)
                .abs()
                .max(((ours.map_y()[i] - oy[s]) as f64).abs());
            if e > worst.0 {
                worst = (e, i);
            }
        }
        let w = case.size.width as usize;
        let (xw, yw) = (worst.1 % w, worst.1 / w);
        println!(
            "{}: float map max |ours - OpenCV| = {:.3e} px at ({xw}, {yw})",
            case.name, worst.0
        );
        assert!(
            worst.0 <= MAP_TOL_PX,
            "{}: float map differs by {:.3e} px at ({xw}, {yw}): ours ({}, {}), OpenCV sample",
            case.name,
            worst.0,
            ours.map_x()[worst.1],
            ours.map_y()[worst.1]
        );

        let fixed = FixedPointMap::new(&case.model, case.size, &case.new_k, case.r.as_ref())
            .expect("fixed map");
        let mut mismatches = Vec::new();
        for (s, &i) in idx.iter().enumerate() {
            let theirs = ([oxy[2 * s], oxy[2 * s + 1]], ofrac[s]);
            let mine = (fixed.xy()[i], fixed.frac()[i]);
            if mine != theirs {
                mismatches.push((i % w, i / w, mine, theirs));
            }
        }
        let frac = mismatches.len() as f64 / idx.len() as f64;
        println!(
            "{}: fixed-point map: {} of {} sampled pixels differ",
            case.name,
            mismatches.len(),
            idx.len()
        );
        assert!(
            frac <= MAX_FIXED_MAP_MISMATCH,
            "{}: {} fixed-point entries differ; first (x, y, ours, OpenCV): {:?}",
            case.name,
            mismatches.len(),
            &mismatches[..mismatches.len().min(5)]
        );
    }
}

/// Identical fraction, within-one fraction, max difference and where.
fn compare(ours: &[u8], theirs: &[u8]) -> (f64, f64, u8, usize) {
    assert_eq!(ours.len(), theirs.len());
    let mut same = 0usize;
    let mut within = 0usize;
    let mut max = (0u8, 0usize);
    for (i, (&a, &b)) in ours.iter().zip(theirs).enumerate() {
        let d = a.abs_diff(b);
        same += (d == 0) as usize;
        within += (d <= 1) as usize;
        if d > max.0 {
            max = (d, i);
        }
    }
    let n = ours.len() as f64;
    (same as f64 / n, within as f64 / n, max.0, max.1)
}

fn load(path: &Path) -> DynamicImage {
    image::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

#[cfg_attr(
    overcam_missing = "opencv:remap",
    ignore = "needs target/opencv/remap: bash tests/run.sh"
)]
#[test]
fn images_match_opencv_undistort_and_remap() {
    let Some(dir) = common::opencv_dir("remap") else {
        return;
    };
    let mut checked = 0;
    for case in cases(&dir) {
        for img in case.json["images"].as_array().expect("images") {
            let input = load(&dir.join(img["input"].as_str().expect("input")));
            let channels = img["channels"].as_u64().expect("channels");
            for (key, interpolation) in [
                ("undistort", Interpolation::FixedPoint),
                ("remap_fixed", Interpolation::FixedPoint),
                ("remap_float", Interpolation::FixedPointFromFloatMap),
            ] {
                let Some(file) = img[key].as_str() else {
                    continue;
                };
                let opts = UndistortOptions {
                    rectification: case.r,
                    interpolation,
                };
                let und = Undistorter::with_options(&case.model, case.size, &case.new_k, &opts)
                    .expect("undistorter");
                let expected = load(&dir.join(file));
                let (ours, theirs): (Vec<u8>, Vec<u8>) = if channels == 1 {
                    let src: GrayImage = input.to_luma8();
                    (
                        und.undistort_gray(&src).expect("remap").into_raw(),
                        expected.to_luma8().into_raw(),
                    )
                } else {
                    let src: RgbImage = input.to_rgb8();
                    (
                        und.undistort_rgb(&src).expect("remap").into_raw(),
                        expected.to_rgb8().into_raw(),
                    )
                };
                let (same, within, max, at) = compare(&ours, &theirs);
                let px = at / channels as usize;
                let (x, y) = (px % case.size.width as usize, px / case.size.width as usize);
                println!(
                    "{} {file}: identical {:.5} %, within 1: {:.5} %, max diff {max} at ({x}, {y}) \
                     (ours {}, OpenCV {})",
                    case.name,
                    same * 100.0,
                    within * 100.0,
                    ours[at],
                    theirs[at]
                );
                assert!(
                    within >= MIN_WITHIN_ONE && same >= MIN_IDENTICAL,
                    "{} {file}: identical {same}, within one {within}; worst at ({x}, {y}): ours {}, \
                     OpenCV {}",
                    case.name,
                    ours[at],
                    theirs[at]
                );
                checked += 1;
            }
        }
    }
    assert!(checked >= 20, "only {checked} image comparisons found");
}
