//! Cross-check of point undistortion and the optimal new camera matrix against OpenCV
//! (`tests/opencv/xc_undistort_points.py`, area `undistort_points`): the shared calibrations
//! and 300 random cameras (4 to 14 coefficients, strong barrel, rational, tilt).
//!
//! Tolerances:
//! - [`PARITY_TOL_PX`] = 1e-6 px: parity mode against `cv2.undistortPoints` (the issue's
//!   requirement; the same arithmetic in the same order, so the real gap is ulps).
//! - [`MATRIX_REL_TOL`] = 1e-12: `getOptimalNewCameraMatrix` entries, relative; the blend of
//!   parity-undistorted border points is the same arithmetic, so only ulps may differ.
//! - ROI: exact integers.
//! - [`ACCURATE_TRUTH_TOL_PX`] = 1e-6 px: accurate mode against ground truth where the model
//!   is invertible (the task's requirement).

use crate::common;

use nalgebra::{Matrix3, Vector2};
use overcam::camera::{
    optimal_new_camera_matrix, undistort_points, undistort_points_to, CameraError, CameraModel,
    Distortion, ImageSize, Intrinsics, OutputFrame, PixelRect, UndistortMode,
};
use serde_json::Value;
use std::path::Path;

/// Parity mode vs OpenCV (pixels).
const PARITY_TOL_PX: f64 = 1e-6;
/// Optimal matrix entries vs OpenCV, relative.
const MATRIX_REL_TOL: f64 = 1e-12;
/// Accurate mode vs ground truth (pixels).
const ACCURATE_TRUTH_TOL_PX: f64 = 1e-6;

struct Fixture {
    data: Vec<f64>,
    cases: Vec<Value>,
}

impl Fixture {
    fn load(dir: &Path) -> Self {
        let bytes = std::fs::read(dir.join("data.bin")).expect("data.bin");
        let data = bytes
            .chunks_exact(8)
            .map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes")))
            .collect();
        let json = common::read_json(&dir.join("cases.json"));
        let cases = json["cases"].as_array().expect("cases").clone();
        Self { data, cases }
    }

    fn arr(&self, v: &Value) -> &[f64] {
        let off = v[0].as_u64().expect("offset") as usize;
        let n = v[1].as_u64().expect("count") as usize;
        &self.data[off..off + n]
    }

    fn points(&self, v: &Value) -> Vec<Vector2<f64>> {
        self.arr(v)
            .chunks_exact(2)
            .map(|c| Vector2::new(c[0], c[1]))
            .collect()
    }

    fn mat3(&self, v: &Value) -> Matrix3<f64> {
        Matrix3::from_row_slice(self.arr(v))
    }

    fn model(&self, case: &Value) -> CameraModel {
        let k = Intrinsics::from_matrix(&self.mat3(&case["k"])).expect("intrinsics");
        let d = Distortion::from_coeffs(self.arr(&case["d"])).expect("distortion");
        CameraModel::new(k, d).expect("camera")
    }
}

fn fixture() -> Option<Fixture> {
    common::opencv_dir("undistort_points").map(|d| Fixture::load(&d))
}

fn size_of(case: &Value) -> ImageSize {
    ImageSize::new(
        case["size"][0].as_u64().expect("w") as u32,
        case["size"][1].as_u64().expect("h") as u32,
    )
    .expect("size")
}

/// Distance in pixels between two normalized points, scaled by the focal lengths.
fn norm_px(model: &CameraModel, a: Vector2<f64>, b: Vector2<f64>) -> f64 {
    let i = &model.intrinsics;
    ((a.x - b.x) * i.fx).hypot((a.y - b.y) * i.fy)
}

/// Max, mean and 99th percentile of a list of errors.
fn stats(mut v: Vec<f64>) -> (f64, f64, f64) {
    if v.is_empty() {
        return (0.0, 0.0, 0.0);
    }
    v.sort_by(f64::total_cmp);
    let max = v[v.len() - 1];
    let mean = v.iter().sum::<f64>() / v.len() as f64;
    let p99 = v[(v.len() * 99 / 100).min(v.len() - 1)];
    (max, mean, p99)
}

/// Compares one output set with OpenCV's; returns (max error px, points compared, points
/// where OpenCV gave a non-finite value).
fn compare_parity(
    name: &str,
    what: &str,
    model: &CameraModel,
    ours: &[overcam::camera::UndistortedPoint],
    theirs: &[Vector2<f64>],
    in_pixels: bool,
) -> (f64, usize, usize) {
    let mut max = 0.0f64;
    let (mut n, mut nonfinite) = (0, 0);
    for (i, (o, t)) in ours.iter().zip(theirs).enumerate() {
        assert!(
            o.output.iter().all(|v| v.is_finite()),
            "{name} {what} #{i}: NaN"
        );
        if !(t.x.is_finite() && t.y.is_finite()) {
            assert!(
                !o.converged,
                "{name} {what} #{i}: OpenCV {t:?}, ours converged {o:?}"
            );
            nonfinite += 1;
            continue;
        }
        let e = if in_pixels {
            (o.output - t).norm()
        } else {
            norm_px(model, o.output, *t)
        };
        assert!(
            e <= PARITY_TOL_PX,
            "{name} {what} #{i}: ours {:?} OpenCV {:?} differ by {e:e} px",
            o.output,
            t
        );
        max = max.max(e);
        n += 1;
    }
    (max, n, nonfinite)
}

#[cfg_attr(
    overcam_missing = "opencv:undistort_points",
    ignore = "needs target/opencv/undistort_points: bash tests/run.sh"
)]
#[test]
fn parity_mode_matches_opencv_undistort_points() {
    let Some(fx) = fixture() else { return };
    let mut worst = [0.0f64; 3];
    let (mut total, mut nonfinite, mut bit_exact, mut guard) = (0usize, 0usize, 0usize, 0usize);
    for case in &fx.cases {
        let name = case["name"].as_str().expect("name");
        let model = fx.model(case);
        let pixels = fx.points(&case["pixels"]);
        let k = fx.mat3(&case["k"]);
        let frames = [
            ("und", OutputFrame::normalized(), false),
            ("und_pk", OutputFrame::pixels(k), true),
            (
                "und_pr",
                OutputFrame {
                    rectification: Some(fx.mat3(&case["r"])),
                    new_camera: Some(fx.mat3(&case["p"])),
                },
                true,
            ),
        ];
        for (slot, (key, frame, in_px)) in frames.iter().enumerate() {
            let ours =
                undistort_points_to(&model, &pixels, UndistortMode::OpenCvParity, frame).unwrap();
            let theirs = fx.points(&case[*key]);
            assert_eq!(ours.len(), theirs.len());
            let (m, n, nf) = compare_parity(name, key, &model, &ours, &theirs, *in_px);
            worst[slot] = worst[slot].max(m);
            total += n;
            nonfinite += nf;
            bit_exact += ours
                .iter()
                .zip(&theirs)
                .filter(|(o, t)| o.output == **t)
                .count();
            if slot == 0 {
                // The icdist < 0 guard returns K⁻¹·pixel exactly.
                guard += ours
                    .iter()
                    .zip(&pixels)
                    .filter(|(o, p)| {
                        !o.converged && o.normalized == model.intrinsics.normalized_from_pixel(**p)
                    })
                    .count();
            }
        }
    }
    println!(
        "parity vs cv2.undistortPoints over {} cameras: {total} points compared ({bit_exact} \
         bit-exact), {nonfinite} non-finite in OpenCV, {guard} hit the icdist<0 guard; max error \
         px: no P {:e}, P=K {:e}, R and P {:e}",
        fx.cases.len(),
        worst[0],
        worst[1],
        worst[2]
    );
}

#[cfg_attr(
    overcam_missing = "opencv:undistort_points",
    ignore = "needs target/opencv/undistort_points: bash tests/run.sh"
)]
#[test]
fn optimal_new_camera_matrix_matches_opencv() {
    let Some(fx) = fixture() else { return };
    let (mut worst_rel, mut n, mut degenerate, mut exact) = (0.0f64, 0usize, 0usize, 0usize);
    for case in &fx.cases {
        let name = case["name"].as_str().expect("name");
        let model = fx.model(case);
        let size = size_of(case);
        for opt in case["optimal"].as_array().expect("optimal") {
            let alpha = opt["alpha"].as_f64().expect("alpha");
            let center = opt["center"].as_bool().expect("center");
            let new = ImageSize::new(
                opt["new_size"][0].as_u64().expect("w") as u32,
                opt["new_size"][1].as_u64().expect("h") as u32,
            )
            .expect("new size");
            let m = fx.mat3(&opt["matrix"]);
            let r = &opt["roi"];
            let roi = PixelRect {
                x: r[0].as_i64().expect("x") as i32,
                y: r[1].as_i64().expect("y") as i32,
                width: r[2].as_i64().expect("w") as i32,
                height: r[3].as_i64().expect("h") as i32,
            };
            let got = optimal_new_camera_matrix(&model, size, alpha, new, center);
            let what = format!("{name} alpha {alpha} new {new} center {center}");
            let valid = m.iter().all(|v| v.is_finite()) && m[(0, 0)] > 0.0 && m[(1, 1)] > 0.0;
            if !valid {
                assert!(
                    matches!(got, Err(CameraError::DegenerateNewCamera { .. })),
                    "{what}: OpenCV gave {m} roi {roi:?}, ours {got:?}"
                );
                degenerate += 1;
                continue;
            }
            let (k, our_roi) = got.unwrap_or_else(|e| panic!("{what}: {e}; OpenCV gave {m}"));
            let ours = k.matrix();
            let mut case_exact = true;
            for (a, b) in ours.iter().zip(m.iter()) {
                let rel = (a - b).abs() / b.abs().max(1.0);
                case_exact &= a == b;
                assert!(
                    rel <= MATRIX_REL_TOL,
                    "{what}: ours {ours} OpenCV {m} (relative difference {rel:e})"
                );
                worst_rel = worst_rel.max(rel);
            }
            exact += usize::from(case_exact);
            assert_eq!(our_roi, roi, "{what}: ROI ours {our_roi:?} OpenCV {roi:?}");
            n += 1;
        }
    }
    println!(
        "getOptimalNewCameraMatrix: {n} calls match ({exact} bit-exact matrices, ROI exact), \
         max relative matrix difference {worst_rel:e}; {degenerate} degenerate in OpenCV \
         reported as DegenerateNewCamera"
    );
}

#[cfg_attr(
    overcam_missing = "opencv:undistort_points",
    ignore = "needs target/opencv/undistort_points: bash tests/run.sh"
)]
#[test]
fn accurate_mode_beats_opencv_against_ground_truth() {
    let Some(fx) = fixture() else { return };
    let (mut e_cv, mut e_par, mut e_acc) = (Vec::new(), Vec::new(), Vec::new());
    let mut iters_unconverged = 0;
    for case in &fx.cases {
        let name = case["name"].as_str().expect("name");
        let model = fx.model(case);
        let truth = fx.points(&case["truth_norm"]);
        let px = fx.points(&case["truth_px"]);
        let cv = fx.points(&case["truth_und"]);
        let par = undistort_points(&model, &px, UndistortMode::OpenCvParity).unwrap();
        let acc = undistort_points(&model, &px, UndistortMode::accurate()).unwrap();
        for i in 0..truth.len() {
            let ec = if cv[i].x.is_finite() && cv[i].y.is_finite() {
                norm_px(&model, cv[i], truth[i])
            } else {
                f64::INFINITY
            };
            let ep = norm_px(&model, par[i].normalized, truth[i]);
            let ea = norm_px(&model, acc[i].normalized, truth[i]);
            assert!(
                acc[i].converged && ea <= ACCURATE_TRUTH_TOL_PX,
                "{name} #{i}: truth {:?} pixel {:?}: accurate {:?} error {ea:e} px (OpenCV {ec:e} \
                 px, parity {ep:e} px)",
                truth[i],
                px[i],
                acc[i]
            );
            iters_unconverged += usize::from(!par[i].converged);
            e_cv.push(ec);
            e_par.push(ep);
            e_acc.push(ea);
        }
    }
    let (cv_max, cv_mean, cv_p99) = stats(e_cv.clone());
    let (par_max, par_mean, par_p99) = stats(e_par);
    let (acc_max, acc_mean, acc_p99) = stats(e_acc);
    println!(
        "ground truth, {} points (pixels, focal-scaled):\n\
         {:>10} {:>12} {:>12} {:>12}\n\
         {:>10} {cv_max:>12.3e} {cv_p99:>12.3e} {cv_mean:>12.3e}\n\
         {:>10} {par_max:>12.3e} {par_p99:>12.3e} {par_mean:>12.3e}\n\
         {:>10} {acc_max:>12.3e} {acc_p99:>12.3e} {acc_mean:>12.3e}\n\
         parity points above {} px residual: {iters_unconverged}",
        e_cv.len(),
        "",
        "max",
        "p99",
        "mean",
        "OpenCV",
        "parity",
        "accurate",
        overcam::camera::PARITY_CONVERGED_PX
    );
    assert!(
        acc_max <= cv_max,
        "accurate {acc_max:e} px vs OpenCV {cv_max:e} px"
    );
}

#[cfg_attr(
    overcam_missing = "opencv:undistort_points",
    ignore = "needs target/opencv/undistort_points: bash tests/run.sh"
)]
#[test]
fn accurate_residuals_on_random_pixels() {
    let Some(fx) = fixture() else { return };
    let (mut converged, mut total, mut folded) = (0usize, 0usize, 0usize);
    let mut worst_converged = 0.0f64;
    for case in &fx.cases {
        let model = fx.model(case);
        let pixels = fx.points(&case["pixels"]);
        for u in undistort_points(&model, &pixels, UndistortMode::accurate()).unwrap() {
            assert!(u.normalized.iter().all(|v| v.is_finite()) && u.residual_px.is_finite());
            total += 1;
            if u.converged {
                converged += 1;
                worst_converged = worst_converged.max(u.residual_px);
            } else if u.residual_px <= 1e-9 {
                folded += 1;
            }
        }
    }
    println!(
        "accurate mode on random image pixels (corners included): {converged}/{total} converged, \
         max residual of converged {worst_converged:e} px; of the rest, {folded} reproject \
         exactly but on the folded branch (Jacobian determinant <= 0); the others lie beyond the \
         fold of the radial polynomial, with no preimage on the branch through the centre"
    );
}
