//! The fisheye (Kannala-Brandt) model against `cv2.fisheye` 4.14
//! (`tests/opencv/xc_fisheye.py`, area `fisheye`): a T265-style 163° lens, the stereopi
//! author's calibration, a 200° lens, a lens that folds at 60°, and random mild lenses, half
//! with a skew alpha.
//!
//! Tolerances (the issue asks for 1e-6 relative / 0.01 px; tighter where the arithmetic is the
//! same, and the measured maxima are printed with `--nocapture`):
//! - [`PIXEL_TOL`] = 1e-9 px: `projectPoints` and `distortPoints`. The forward model is
//!   OpenCV's, operation by operation; only the rotation matrix (ours vs OpenCV's `Affine3d`
//!   Rodrigues) and, with alpha, the association of fx·(x′ + α y′) differ, by ulps.
//! - [`JACOBIAN_REL_TOL`] = 1e-12 of the row's largest entry: the 2N×15 Jacobian (ours is
//!   derived in θ = atan2(ρ, Z) form and the rotation part uses the accurate ∂R/∂r).
//! - [`PARITY_TOL`]: parity undistortion is OpenCV's Newton iteration step by step, so the
//!   output is within 1e-9 px (+ 1e-12 relative for the huge values near 90°); OpenCV's
//!   (−1e6, −1e6) sentinel must come back as `converged = false` with finite coordinates.
//! - [`ACCURATE_VS_OPENCV_PX`] = 0.01 px and 1e-6 relative: accurate mode against OpenCV
//!   wherever OpenCV converged inside the field (the issue's bound), and
//!   [`ACCURATE_TRUTH_PX`] = 1e-9 px against the ground truth.
//! - [`MAP_ULPS`] = 1 f32 ulp: `initUndistortRectifyMap` (CV_32FC1) entries; both compute in
//!   f64 (OpenCV accumulates the ray per column, we multiply) and round to f32 once.
//! - [`MATRIX_REL_TOL`] = 1e-12: `estimateNewCameraMatrixForUndistortRectify` entries.
//! - [`POSE_REL`] = 1e-9: `cv2.fisheye.solvePnP(SOLVEPNP_IPPE)` against
//!   `pose::solve_planar` with the fisheye model in parity mode (rvec and tvec, relative to
//!   their norms).
//!
//! Documented divergences checked here (expected values still OpenCV's): a point behind the
//! camera projects where OpenCV projects its mirror image (−X, −Y, −Z) only in OpenCV; beyond
//! the angle where θ_d stops rising our map holds `OUTSIDE_COORD` where OpenCV's folds; where
//! an edge midpoint returns OpenCV's sentinel, or an answer that OpenCV's own `distortPoints`
//! does not take back to it (θ_d clamped to π/2, a root past 90° returned mirrored: the side
//! midpoints of the T265), `estimate_new_camera_matrix` is an error (OpenCV averages them
//! into a meaningless matrix or returns NaN); rays behind the new camera are far outside in
//! our fixed-point map, where OpenCV's `CV_16SC2` map wraps ±inf to source pixel (0, 0).

use crate::common;

use nalgebra::{Matrix3, Vector2, Vector3};
use overcam::camera::fisheye::estimate_new_camera_matrix;
use overcam::camera::{
    project_points, project_points_with_jacobian, undistort_points, undistort_points_to,
    CameraError, CameraModel, Distortion, FixedPointMap, ImageSize, Intrinsics, OutputFrame,
    UndistortMap, UndistortMode, UndistortedPoint, OUTSIDE_COORD, PARITY_CONVERGED_PX,
};
use overcam::pose::solve_planar;
use serde_json::Value;
use std::path::Path;

/// Projection and distortPoints (pixels).
const PIXEL_TOL: f64 = 1e-9;
/// Jacobian entries relative to the largest entry of their row.
const JACOBIAN_REL_TOL: f64 = 1e-12;
/// Parity undistortion: absolute (pixels) plus relative part.
const PARITY_TOL: (f64, f64) = (1e-9, 1e-12);
/// Accurate mode against OpenCV where both converged: absolute (pixels) plus relative part.
const ACCURATE_VS_OPENCV_PX: (f64, f64) = (0.01, 1e-6);
/// Accurate mode against the ground truth (pixels, focal-scaled).
const ACCURATE_TRUTH_PX: f64 = 1e-9;
/// Map entries: this many f32 ulps of OpenCV's value.
const MAP_ULPS: f32 = 1.0;
/// New camera matrix entries, relative (to max(1, |entry|)).
const MATRIX_REL_TOL: f64 = 1e-12;
/// solvePnP rvec and tvec, relative to their norms.
const POSE_REL: f64 = 1e-9;

struct Fixture {
    data: Vec<f64>,
    cameras: Vec<Value>,
    sentinel: f64,
}

impl Fixture {
    fn load(dir: &Path) -> Self {
        let bytes = std::fs::read(dir.join("data.bin")).expect("data.bin");
        let data = bytes
            .chunks_exact(8)
            .map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes")))
            .collect();
        let json = common::read_json(&dir.join("cases.json"));
        let cameras = json["cameras"].as_array().expect("cameras").clone();
        let sentinel = json["sentinel"].as_f64().expect("sentinel");
        Self {
            data,
            cameras,
            sentinel,
        }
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

    fn points3(&self, v: &Value) -> Vec<Vector3<f64>> {
        self.arr(v)
            .chunks_exact(3)
            .map(Vector3::from_column_slice)
            .collect()
    }

    fn vec3(&self, v: &Value) -> Vector3<f64> {
        Vector3::from_column_slice(self.arr(v))
    }

    fn mat3(&self, v: &Value) -> Matrix3<f64> {
        Matrix3::from_row_slice(self.arr(v))
    }

    /// The camera with OpenCV's skew alpha as our K[0,1] = fx·alpha.
    fn model(&self, cam: &Value, alpha: f64) -> CameraModel {
        let k = self.mat3(&cam["k"]);
        assert_eq!(
            k[(0, 1)],
            0.0,
            "fixture K carries no skew (alpha is separate)"
        );
        let d = self.arr(&cam["d"]);
        let intr = Intrinsics::new(
            k[(0, 0)],
            k[(1, 1)],
            k[(0, 2)],
            k[(1, 2)],
            k[(0, 0)] * alpha,
        )
        .expect("intrinsics");
        let dist = Distortion::fisheye([d[0], d[1], d[2], d[3]]).expect("fisheye coefficients");
        CameraModel::new(intr, dist).expect("camera")
    }

    fn is_sentinel(&self, p: &Vector2<f64>) -> bool {
        p.x == self.sentinel && p.y == self.sentinel
    }
}

fn fixture() -> Option<Fixture> {
    common::opencv_dir("fisheye").map(|d| Fixture::load(&d))
}

fn name(cam: &Value) -> &str {
    cam["name"].as_str().expect("name")
}

fn size_of(v: &Value) -> ImageSize {
    ImageSize::new(
        v[0].as_u64().expect("w") as u32,
        v[1].as_u64().expect("h") as u32,
    )
    .expect("size")
}

/// |a − b| scaled to pixels by the focal lengths (a and b normalized).
fn norm_px(model: &CameraModel, a: Vector2<f64>, b: Vector2<f64>) -> f64 {
    let i = &model.intrinsics;
    ((a.x - b.x) * i.fx).hypot((a.y - b.y) * i.fy)
}

/// The size of a point in pixels (normalized points scaled by the focal length).
fn magnitude_px(model: &CameraModel, p: Vector2<f64>, in_px: bool) -> f64 {
    if in_px {
        p.norm()
    } else {
        let i = &model.intrinsics;
        (p.x * i.fx).hypot(p.y * i.fy)
    }
}

#[cfg_attr(
    overcam_missing = "opencv:fisheye",
    ignore = "needs target/opencv/fisheye: bash tests/run.sh"
)]
#[test]
fn project_points_and_jacobian_match_opencv() {
    let Some(fx) = fixture() else { return };
    let (mut worst_px, mut worst_jac, mut n_points) = (0.0f64, 0.0f64, 0usize);
    let mut worst_jac_at = String::new();
    for cam in &fx.cameras {
        for (p, pose) in cam["project"]
            .as_array()
            .expect("project")
            .iter()
            .enumerate()
        {
            let alpha = pose["alpha"].as_f64().expect("alpha");
            let model = fx.model(cam, alpha);
            let what = format!("{} pose {p} (alpha {alpha})", name(cam));
            let rvec = fx.vec3(&pose["rvec"]);
            let tvec = fx.vec3(&pose["tvec"]);
            let obj = fx.points3(&pose["obj"]);
            let img = fx.points(&pose["img"]);
            let jac_cols = pose["jac_cols"].as_u64().expect("jac_cols") as usize;
            assert_eq!(
                jac_cols, 15,
                "{what}: cv2.fisheye.projectPoints has 15 columns"
            );
            let theirs_jac = fx.arr(&pose["jac"]);
            let ours = project_points(&model, &rvec, &tvec, &obj)
                .unwrap_or_else(|e| panic!("{what}: {e}"));
            let (ours2, jac) = project_points_with_jacobian(&model, &rvec, &tvec, &obj)
                .unwrap_or_else(|e| panic!("{what}: {e}"));
            assert_eq!(ours, ours2, "{what}: with and without Jacobian");
            let jac = jac.into_matrix();
            assert_eq!(jac.shape(), (2 * obj.len(), 14), "{what}");
            for (i, (a, b)) in ours.iter().zip(&img).enumerate() {
                let d = (a - b).amax();
                assert!(
                    d <= PIXEL_TOL,
                    "{what} point {i}: ours {a:?} OpenCV {b:?} ({d:e} px)"
                );
                worst_px = worst_px.max(d);
                n_points += 1;
            }
            let fxv = model.intrinsics.fx;
            for row in 0..2 * obj.len() {
                let theirs = &theirs_jac[row * 15..(row + 1) * 15];
                let ours_row = |c: usize| jac[(row, c)];
                // y′ = ∂v/∂fy of the point (the v row's fy column).
                let y_prime = jac[(row | 1, 7)];
                let is_u = row % 2 == 0;
                // OpenCV's columns: fx fy cx cy k1..k4 r1..r3 t1..t3 alpha. Ours: r t fx fy
                // cx cy k1..k4, with skew s = fx·α held fixed, so OpenCV's ∂u/∂fx (α fixed)
                // is ours + α·y′ and ∂u/∂α = fx·y′.
                let mut mapped = [0.0; 15];
                mapped[0] = ours_row(6) + if is_u { alpha * y_prime } else { 0.0 };
                mapped[1] = ours_row(7);
                mapped[2] = ours_row(8);
                mapped[3] = ours_row(9);
                for c in 0..4 {
                    mapped[4 + c] = ours_row(10 + c);
                }
                for c in 0..3 {
                    mapped[8 + c] = ours_row(c);
                    mapped[11 + c] = ours_row(3 + c);
                }
                mapped[14] = if is_u { fxv * y_prime } else { 0.0 };
                let scale = theirs.iter().fold(0.0f64, |m, v| m.max(v.abs()));
                for (col, (a, b)) in mapped.iter().zip(theirs).enumerate() {
                    let d = (a - b).abs();
                    assert!(
                        d <= JACOBIAN_REL_TOL * scale,
                        "{what} row {row} col {col}: ours {a:e} OpenCV {b:e} (diff {d:e}, row \
                         scale {scale:e})"
                    );
                    if d / scale > worst_jac {
                        worst_jac = d / scale;
                        worst_jac_at = format!("{what} row {row} col {col}");
                    }
                }
            }
        }
    }
    assert!(n_points > 0, "no projection cases");
    println!(
        "fisheye.projectPoints: {n_points} points, max |ours − OpenCV| = {worst_px:e} px; \
         Jacobian max diff / row scale = {worst_jac:e} ({worst_jac_at})"
    );
}

#[cfg_attr(
    overcam_missing = "opencv:fisheye",
    ignore = "needs target/opencv/fisheye: bash tests/run.sh"
)]
#[test]
fn points_behind_the_camera_are_mirrored_by_opencv_only() {
    let Some(fx) = fixture() else { return };
    let (mut n, mut worst) = (0usize, 0.0f64);
    for cam in &fx.cameras {
        let model = fx.model(cam, 0.0);
        let obj = fx.points3(&cam["behind"]["obj"]);
        let img = fx.points(&cam["behind"]["img"]);
        let zero = Vector3::zeros();
        for (i, (p, theirs)) in obj.iter().zip(&img).enumerate() {
            assert!(p.z < 0.0, "fixture: behind-camera point in front");
            // OpenCV's answer is our projection of the mirrored point (−X, −Y, −Z)...
            let mirrored = project_points(&model, &zero, &zero, &[-p]).expect("mirrored");
            let d = (mirrored[0] - theirs).amax();
            assert!(
                d <= PIXEL_TOL,
                "{} behind #{i}: OpenCV {theirs:?}, ours of the mirror {:?}",
                name(cam),
                mirrored[0]
            );
            worst = worst.max(d);
            // ...and ours of the point itself is either outside the lens's field or on the
            // far side of the principal point, beyond 90 degrees.
            match project_points(&model, &zero, &zero, &[*p]) {
                Err(CameraError::PointOutsideField { .. }) => {}
                Ok(ours) => {
                    let c = Vector2::new(model.intrinsics.cx, model.intrinsics.cy);
                    assert!(
                        (ours[0] - c).dot(&(theirs - c)) < 0.0
                            && (ours[0] - c).norm() > (theirs - c).norm(),
                        "{} behind #{i}: ours {:?} OpenCV {theirs:?}",
                        name(cam),
                        ours[0]
                    );
                }
                Err(e) => panic!("{} behind #{i}: {e}", name(cam)),
            }
            n += 1;
        }
    }
    assert!(n > 0, "no behind-the-camera cases");
    println!("behind the camera: {n} points, OpenCV = ours of the mirror within {worst:e} px");
}

#[cfg_attr(
    overcam_missing = "opencv:fisheye",
    ignore = "needs target/opencv/fisheye: bash tests/run.sh"
)]
#[test]
fn distort_points_match_opencv() {
    let Some(fx) = fixture() else { return };
    let (mut n, mut worst) = (0usize, 0.0f64);
    for cam in &fx.cameras {
        let alpha = cam["distort"]["alpha"].as_f64().expect("alpha");
        let model = fx.model(cam, alpha);
        let norm = fx.points(&cam["distort"]["norm"]);
        let theirs = fx.points(&cam["distort"]["distorted"]);
        for (i, (p, t)) in norm.iter().zip(&theirs).enumerate() {
            let ours = model.pixel_from_normalized(*p);
            let d = (ours - t).amax();
            assert!(
                d <= PIXEL_TOL,
                "{} distort #{i} (alpha {alpha}): ours {ours:?} OpenCV {t:?} ({d:e} px)",
                name(cam)
            );
            worst = worst.max(d);
            n += 1;
        }
    }
    assert!(n > 0, "no distortPoints cases");
    println!("fisheye.distortPoints: {n} points, max |ours − OpenCV| = {worst:e} px");
}

/// Compares parity output with OpenCV's; returns (max error px, compared, sentinels, exact).
fn compare_parity(
    fx: &Fixture,
    what: &str,
    model: &CameraModel,
    ours: &[UndistortedPoint],
    theirs: &[Vector2<f64>],
    in_px: bool,
) -> (f64, usize, usize, usize) {
    let (mut worst, mut n, mut sentinels, mut exact) = (0.0f64, 0, 0, 0);
    for (i, (o, t)) in ours.iter().zip(theirs).enumerate() {
        assert!(
            o.output
                .iter()
                .chain(o.normalized.iter())
                .all(|v| v.is_finite())
                && o.residual_px.is_finite(),
            "{what} #{i}: not finite {o:?}"
        );
        if fx.is_sentinel(t) {
            assert!(
                !o.converged,
                "{what} #{i}: OpenCV's sentinel, ours converged {o:?}"
            );
            sentinels += 1;
            continue;
        }
        let e = if in_px {
            (o.output - t).norm()
        } else {
            norm_px(model, o.output, *t)
        };
        let allowed = PARITY_TOL.0 + PARITY_TOL.1 * magnitude_px(model, *t, in_px);
        assert!(
            e <= allowed,
            "{what} #{i}: ours {:?} OpenCV {t:?} differ by {e:e} px (allowed {allowed:e})",
            o.output
        );
        worst = worst.max(e / allowed * PARITY_TOL.0);
        exact += usize::from(o.output == *t);
        n += 1;
    }
    (worst, n, sentinels, exact)
}

#[cfg_attr(
    overcam_missing = "opencv:fisheye",
    ignore = "needs target/opencv/fisheye: bash tests/run.sh"
)]
#[test]
fn parity_undistort_points_matches_opencv() {
    let Some(fx) = fixture() else { return };
    let mut worst = [0.0f64; 3];
    let (mut n, mut sentinels, mut exact, mut unconverged) = (0, 0, 0, 0);
    for cam in &fx.cameras {
        let model = fx.model(cam, 0.0);
        let u = &cam["undistort"];
        let pixels = fx.points(&u["pixels"]);
        let frames = [
            ("und", OutputFrame::normalized(), false),
            ("und_p", OutputFrame::pixels(fx.mat3(&u["p"])), true),
            (
                "und_rp",
                OutputFrame {
                    rectification: Some(fx.mat3(&u["r"])),
                    new_camera: Some(fx.mat3(&u["p_r"])),
                },
                true,
            ),
        ];
        for (slot, (key, frame, in_px)) in frames.iter().enumerate() {
            let ours =
                undistort_points_to(&model, &pixels, UndistortMode::OpenCvParity, frame).unwrap();
            let theirs = fx.points(&u[*key]);
            assert_eq!(ours.len(), theirs.len());
            let what = format!("{} {key}", name(cam));
            let (w, c, s, e) = compare_parity(&fx, &what, &model, &ours, &theirs, *in_px);
            worst[slot] = worst[slot].max(w);
            n += c;
            sentinels += s;
            exact += e;
            if slot == 0 {
                // Where OpenCV's answer is no solution (its own forward model misses the
                // pixel: θ_d clamped to π/2, or a root past 90° returned mirrored), ours is
                // flagged; where it is one, ours is converged.
                let reproj = fx.points(&u["und_reproj"]);
                for (i, (o, t)) in ours.iter().zip(&theirs).enumerate() {
                    if fx.is_sentinel(t) {
                        continue;
                    }
                    let miss = (reproj[i] - pixels[i]).norm();
                    if miss > 10.0 * PARITY_CONVERGED_PX {
                        assert!(
                            !o.converged,
                            "{} #{i}: OpenCV's answer {t:?} reprojects {miss:e} px away, ours                              converged {o:?}",
                            name(cam)
                        );
                        unconverged += 1;
                    } else if miss < 0.1 * PARITY_CONVERGED_PX {
                        assert!(
                            o.converged,
                            "{} #{i}: OpenCV's answer {t:?} reprojects {miss:e} px away, ours                              not converged {o:?}",
                            name(cam)
                        );
                    }
                }
            }
        }
    }
    assert!(sentinels > 0, "the fixture must exercise OpenCV's sentinel");
    assert!(
        n > 0 && unconverged > 0,
        "the fixture must exercise answers past 90 degrees"
    );
    println!(
        "parity vs cv2.fisheye.undistortPoints: {n} points compared ({exact} bit-exact), \
         {sentinels} OpenCV sentinels reported as not converged; without R/P {unconverged} \
         finite OpenCV answers that its own distortPoints does not take back to the pixel \
         (θ_d clamped to π/2, or a root past 90° returned mirrored) flagged not converged; \
         max error px (relative part scaled to 1e-9 px): no R/P {:e}, P {:e}, R and P {:e}",
        worst[0], worst[1], worst[2]
    );
}

#[cfg_attr(
    overcam_missing = "opencv:fisheye",
    ignore = "needs target/opencv/fisheye: bash tests/run.sh"
)]
#[test]
fn accurate_undistort_points_against_opencv_and_truth() {
    let Some(fx) = fixture() else { return };
    let (mut worst_cv, mut worst_truth, mut worst_cv_truth) = (0.0f64, 0.0f64, 0.0f64);
    let mut worst_cv_rel = 0.0f64;
    let (mut n_cv, mut n_truth, mut skipped, mut n_skew) = (0usize, 0usize, 0usize, 0usize);
    for cam in &fx.cameras {
        let model = fx.model(cam, 0.0);
        let u = &cam["undistort"];
        let max_theta = model.distortion.fisheye_max_theta();
        let k = model.distortion.fisheye_coeffs().expect("fisheye");
        let pixels = fx.points(&u["pixels"]);
        let theirs = fx.points(&u["und"]);
        let ours = undistort_points(&model, &pixels, UndistortMode::accurate()).unwrap();
        for (i, (o, t)) in ours.iter().zip(&theirs).enumerate() {
            assert!(
                o.normalized.iter().all(|v| v.is_finite()) && o.residual_px.is_finite(),
                "{} #{i}: {o:?}",
                name(cam)
            );
            // OpenCV's answer is a solution only where it converged to an angle inside the
            // field and below 90 degrees (else it is the sentinel, a mirror or a fold).
            let theta = t.norm().atan();
            let td = overcam::camera::fisheye::theta_d(&k, theta);
            let on_branch = !fx.is_sentinel(t)
                && theta < max_theta
                && (td - model.intrinsics.normalized_from_pixel(pixels[i]).norm()).abs() < 1e-9;
            if !on_branch {
                skipped += 1;
                continue;
            }
            assert!(o.converged, "{} #{i}: OpenCV {t:?}, ours {o:?}", name(cam));
            let e = norm_px(&model, o.normalized, *t);
            let allowed =
                ACCURATE_VS_OPENCV_PX.0 + ACCURATE_VS_OPENCV_PX.1 * magnitude_px(&model, *t, false);
            assert!(
                e <= allowed,
                "{} #{i}: accurate {:?} OpenCV {t:?} ({e:e} px)",
                name(cam),
                o.normalized
            );
            worst_cv = worst_cv.max(e);
            worst_cv_rel = worst_cv_rel.max(e / magnitude_px(&model, *t, false).max(1.0));
            n_cv += 1;
        }
        let truth = fx.points(&u["truth_norm"]);
        let px = fx.points(&u["truth_px"]);
        let cv = fx.points(&u["truth_und"]);
        let acc = undistort_points(&model, &px, UndistortMode::accurate()).unwrap();
        for i in 0..truth.len() {
            assert!(acc[i].converged, "{} truth #{i}: {:?}", name(cam), acc[i]);
            let e = norm_px(&model, acc[i].normalized, truth[i]);
            assert!(
                e <= ACCURATE_TRUTH_PX,
                "{} truth #{i}: accurate {:?} truth {:?} ({e:e} px)",
                name(cam),
                acc[i].normalized,
                truth[i]
            );
            worst_truth = worst_truth.max(e);
            worst_cv_truth = worst_cv_truth.max(norm_px(&model, cv[i], truth[i]));
            n_truth += 1;
        }
        // With skew: OpenCV's forward model with alpha, inverted by ours with K[0,1] = fx·α
        // (OpenCV's undistortPoints cannot: it ignores the skew).
        let alpha = u["alpha"].as_f64().expect("alpha");
        if alpha != 0.0 {
            let skewed = fx.model(cam, alpha);
            let px = fx.points(&u["truth_px_alpha"]);
            let acc = undistort_points(&skewed, &px, UndistortMode::accurate()).unwrap();
            for i in 0..truth.len() {
                let e = norm_px(&skewed, acc[i].normalized, truth[i]);
                assert!(
                    acc[i].converged && e <= ACCURATE_TRUTH_PX,
                    "{} alpha {alpha} truth #{i}: accurate {:?} truth {:?} ({e:e} px)",
                    name(cam),
                    acc[i],
                    truth[i]
                );
                worst_truth = worst_truth.max(e);
                n_skew += 1;
            }
        }
    }
    assert!(
        n_cv > 0 && n_truth > 0 && n_skew > 0,
        "no accurate-mode cases"
    );
    println!(
        "accurate mode: {n_cv} pixels vs OpenCV (max {worst_cv:e} px, relative \
         {worst_cv_rel:e}; {skipped} skipped where \
         OpenCV gave a sentinel, a mirror or a folded angle), {n_truth} ground-truth points \
         and {n_skew} more with skew (max {worst_truth:e} px; OpenCV's own max \
         {worst_cv_truth:e} px, where θ_d > π/2 below 90° is clamped)"
    );
}

/// One f32 ulp at |v|.
fn ulp(v: f32) -> f32 {
    let a = v.abs();
    f32::from_bits(a.to_bits() + 1) - a
}

#[cfg_attr(
    overcam_missing = "opencv:fisheye",
    ignore = "needs target/opencv/fisheye: bash tests/run.sh"
)]
#[test]
fn undistort_rectify_maps_match_opencv() {
    let Some(fx) = fixture() else { return };
    let (mut n, mut exact, mut inf, mut folded) = (0usize, 0usize, 0usize, 0usize);
    let (mut worst_ulps, mut worst_px) = (0.0f32, 0.0f32);
    let (mut fixed_exact, mut fixed_step, mut fixed_inf) = (0usize, 0usize, 0usize);
    for cam in &fx.cameras {
        let model = fx.model(cam, 0.0);
        let max_theta = model.distortion.fisheye_max_theta();
        for m in cam["maps"].as_array().expect("maps") {
            let what = format!("{} map {}", name(cam), m["name"].as_str().expect("name"));
            let size = size_of(&m["size"]);
            let r = fx.mat3(&m["r"]);
            let p = fx.mat3(&m["p"]);
            let new = Intrinsics::from_matrix(&p).expect("new camera matrix");
            let ours = UndistortMap::new(&model, size, &new, Some(&r))
                .unwrap_or_else(|e| panic!("{what}: {e}"));
            let cols: Vec<u32> = m["cols"]
                .as_array()
                .expect("cols")
                .iter()
                .map(|v| v.as_u64().expect("col") as u32)
                .collect();
            let rows: Vec<u32> = m["rows"]
                .as_array()
                .expect("rows")
                .iter()
                .map(|v| v.as_u64().expect("row") as u32)
                .collect();
            let mx = fx.arr(&m["map_x"]);
            let my = fx.arr(&m["map_y"]);
            let fixed = m.get("fixed_xy").map(|xy| {
                let ours = FixedPointMap::new(&model, size, &new, Some(&r))
                    .unwrap_or_else(|e| panic!("{what}: {e}"));
                (ours, fx.arr(xy), fx.arr(&m["fixed_frac"]))
            });
            let inv = (p * r).try_inverse().expect("P·R invertible");
            for (a, &i) in rows.iter().enumerate() {
                for (b, &j) in cols.iter().enumerate() {
                    let at = a * cols.len() + b;
                    let (tx, ty) = (mx[at] as f32, my[at] as f32);
                    let (ox, oy) = ours.get(j, i).expect("inside");
                    let outside = ox == OUTSIDE_COORD && oy == OUTSIDE_COORD;
                    if let Some((ours_fixed, xy, frac)) = &fixed {
                        let idx = i as usize * size.width as usize + j as usize;
                        let o = (ours_fixed.xy()[idx], ours_fixed.frac()[idx]);
                        let t = ([xy[2 * at] as i16, xy[2 * at + 1] as i16], frac[at] as u16);
                        if !(tx.is_finite() && ty.is_finite()) {
                            // OpenCV rounds ±inf to INT_MIN and casts (INT_MIN >> 5) to short:
                            // source pixel (0, 0), so its remap copies that pixel there.
                            assert_eq!(t, ([0, 0], 0), "{what} ({j}, {i}): OpenCV's fixed inf");
                            assert_eq!(o.0, [i16::MIN; 2], "{what} ({j}, {i}): ours {o:?}");
                            fixed_inf += 1;
                        } else if outside {
                            assert_eq!(o.0, [i16::MIN; 2], "{what} ({j}, {i}): ours {o:?}");
                        } else if o == t {
                            fixed_exact += 1;
                        } else {
                            // A coordinate within rounding of a 1/32 boundary: one step.
                            let step = |v: ([i16; 2], u16), c: usize| {
                                i32::from(v.0[c]) * 32 + i32::from((v.1 >> (5 * (1 - c))) & 31)
                            };
                            let d = (0..2).map(|c| (step(o, c) - step(t, c)).abs()).max();
                            assert_eq!(
                                d,
                                Some(1),
                                "{what} ({j}, {i}): fixed ours {o:?} OpenCV {t:?} (float \
                                 {tx}, {ty})"
                            );
                            fixed_step += 1;
                        }
                    }
                    assert!(ox.is_finite() && oy.is_finite(), "{what} ({j}, {i}): NaN");
                    if !(tx.is_finite() && ty.is_finite()) {
                        // OpenCV: ±inf for a ray behind the new camera.
                        assert!(
                            ox == OUTSIDE_COORD && oy == OUTSIDE_COORD,
                            "{what} ({j}, {i}): OpenCV ({tx}, {ty}), ours ({ox}, {oy})"
                        );
                        inf += 1;
                        continue;
                    }
                    let ray = inv * Vector3::new(f64::from(j), f64::from(i), 1.0);
                    let theta = (ray.x / ray.z).hypot(ray.y / ray.z).atan();
                    if outside {
                        // Ours stops at the lens's field; OpenCV folds back.
                        assert!(
                            theta > max_theta * (1.0 - 1e-12),
                            "{what} ({j}, {i}): ours outside at {:.3} deg, field {:.3} deg, \
                             OpenCV ({tx}, {ty})",
                            theta.to_degrees(),
                            max_theta.to_degrees()
                        );
                        folded += 1;
                        continue;
                    }
                    let (dx, dy) = ((ox - tx).abs(), (oy - ty).abs());
                    let ulps = (dx / ulp(tx)).max(dy / ulp(ty));
                    assert!(
                        ulps <= MAP_ULPS,
                        "{what} ({j}, {i}): ours ({ox}, {oy}) OpenCV ({tx}, {ty}), {ulps} ulps"
                    );
                    worst_ulps = worst_ulps.max(ulps);
                    worst_px = worst_px.max(dx.max(dy));
                    exact += usize::from(dx == 0.0 && dy == 0.0);
                    n += 1;
                }
            }
        }
    }
    println!(
        "fisheye.initUndistortRectifyMap: {n} sampled entries ({exact} bit-exact), max {worst_ulps} \
         f32 ulps ({worst_px:e} px); {inf} OpenCV ±inf (ray behind the new camera) = \
         OUTSIDE_COORD; {folded} beyond the lens's field = OUTSIDE_COORD where OpenCV folds. \
         CV_16SC2: {fixed_exact} entries identical, {fixed_step} one 1/32 step apart, \
         {fixed_inf} behind the camera where OpenCV's wraps to source pixel (0, 0) and ours is \
         outside"
    );
    assert!(
        n > 0 && inf > 0 && folded > 0 && fixed_exact > 0 && fixed_inf > 0,
        "the fixture must exercise finite, behind-the-camera and folded entries"
    );
    assert!(
        fixed_step * 1000 <= fixed_exact,
        "more than 0.1 % of the fixed-point entries differ by a step"
    );
}

#[cfg_attr(
    overcam_missing = "opencv:fisheye",
    ignore = "needs target/opencv/fisheye: bash tests/run.sh"
)]
#[test]
fn estimate_new_camera_matrix_matches_opencv() {
    let Some(fx) = fixture() else { return };
    let (mut n, mut exact, mut refused, mut worst) = (0usize, 0usize, 0usize, 0.0f64);
    let mut no_solution = 0usize;
    for cam in &fx.cameras {
        let model = fx.model(cam, 0.0);
        let size = size_of(&cam["size"]);
        let r = fx.mat3(&cam["undistort"]["r"]);
        for e in cam["estimate"].as_array().expect("estimate") {
            let balance = e["balance"].as_f64().expect("balance");
            let fov = e["fov_scale"].as_f64().expect("fov_scale");
            let rect = match e["r"].as_str().expect("r") {
                "none" => None,
                "r" => Some(r),
                other => panic!("fixture: R {other}"),
            };
            let new = (!e["new_size"].is_null()).then(|| size_of(&e["new_size"]));
            let what = format!(
                "{} balance {balance} fov_scale {fov} R {} new_size {new:?}",
                name(cam),
                e["r"]
            );
            let theirs = fx.mat3(&e["matrix"]);
            let mids = fx.points(&e["midpoints"]);
            let got = estimate_new_camera_matrix(
                &model,
                size,
                rect.as_ref(),
                balance,
                new,
                fov,
                UndistortMode::OpenCvParity,
            );
            if mids.iter().any(|m| fx.is_sentinel(m)) {
                assert!(
                    got.is_err(),
                    "{what}: an edge midpoint is OpenCV's sentinel (OpenCV gave {theirs}), \
                     ours {got:?}"
                );
                refused += 1;
                continue;
            }
            // How far OpenCV's own forward model puts its undistorted midpoints from the
            // midpoints: beyond 0.01 px its answer is no solution (θ_d clamped to π/2, or a
            // root past 90° returned mirrored) and the matrix built on it is meaningless.
            let miss = fx
                .points(&e["midpoints_reproj"])
                .iter()
                .zip(fx.points(&e["midpoints_px"]))
                .map(|(a, b)| (a - b).norm())
                .fold(0.0f64, f64::max);
            if miss > 10.0 * PARITY_CONVERGED_PX {
                assert!(
                    matches!(got, Err(CameraError::BadParameter { .. })),
                    "{what}: OpenCV's undistorted midpoints reproject {miss:e} px away (it gave \
                     {theirs}), ours {got:?}"
                );
                no_solution += 1;
                continue;
            }
            assert!(
                miss < 0.1 * PARITY_CONVERGED_PX,
                "{what}: fixture midpoint {miss:e} px from OpenCV's reprojection, too close to \
                 the threshold to judge"
            );
            let ours = got.unwrap_or_else(|e| panic!("{what}: {e}; OpenCV {theirs}"));
            let ours = ours.matrix();
            for (a, b) in ours.iter().zip(theirs.iter()) {
                let rel = (a - b).abs() / b.abs().max(1.0);
                assert!(
                    rel <= MATRIX_REL_TOL,
                    "{what}: ours {ours} OpenCV {theirs} ({rel:e})"
                );
                worst = worst.max(rel);
            }
            exact += usize::from(ours == theirs);
            n += 1;
        }
    }
    assert!(
        n > 0 && refused > 0,
        "the fixture must exercise a sentinel midpoint"
    );
    assert!(
        no_solution > 0,
        "the fixture must exercise a midpoint past 90 degrees"
    );
    println!(
        "fisheye.estimateNewCameraMatrixForUndistortRectify: {n} calls match ({exact} \
         bit-exact), max relative difference {worst:e}; errors here: {refused} with a sentinel \
         midpoint, {no_solution} with a midpoint that OpenCV's answer does not reproject to"
    );
}

#[cfg_attr(
    overcam_missing = "opencv:fisheye",
    ignore = "needs target/opencv/fisheye: bash tests/run.sh"
)]
#[test]
fn fisheye_solve_pnp_ippe_matches_opencv() {
    let Some(fx) = fixture() else { return };
    let (mut n, mut worst_r, mut worst_t) = (0usize, 0.0f64, 0.0f64);
    for cam in &fx.cameras {
        let model = fx.model(cam, 0.0);
        for (i, c) in cam["pnp"].as_array().expect("pnp").iter().enumerate() {
            let what = format!("{} pnp {i}", name(cam));
            let obj = fx.points3(&c["obj"]);
            let img = fx.points(&c["img"]);
            let rvec = fx.vec3(&c["rvec"]);
            let tvec = fx.vec3(&c["tvec"]);
            let pair = solve_planar(&model, &obj, &img, UndistortMode::OpenCvParity)
                .unwrap_or_else(|e| panic!("{what}: {e}"));
            let dr = (pair.best.rvec - rvec).norm() / rvec.norm();
            let dt = (pair.best.tvec - tvec).norm() / tvec.norm();
            assert!(
                dr <= POSE_REL && dt <= POSE_REL,
                "{what}: ours {:?} {:?}, OpenCV {rvec:?} {tvec:?} ({dr:e}, {dt:e})",
                pair.best.rvec,
                pair.best.tvec
            );
            worst_r = worst_r.max(dr);
            worst_t = worst_t.max(dt);
            n += 1;
        }
    }
    assert!(n > 0, "no solvePnP cases");
    println!(
        "fisheye.solvePnP(IPPE) vs solve_planar (parity): {n} poses, max relative rvec \
         {worst_r:e}, tvec {worst_t:e}"
    );
}
