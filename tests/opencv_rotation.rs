//! `cv::Rodrigues` in both directions against `tests/opencv/xc_rotation.py` (area `rotation`).
//!
//! Tolerance contract:
//! - vector → matrix: bit-identical to OpenCV ([`MATRIX_TOL`] = 0), and within
//!   [`REFERENCE_TOL`] of a 100-digit reference.
//! - Jacobian ∂R/∂r: within [`REFERENCE_TOL`] of the 100-digit reference at every angle. Against
//!   OpenCV within [`JACOBIAN_TOL`] plus OpenCV's own cancellation error, which is bounded
//!   by [`opencv_jacobian_error`] (it divides 1 − cos θ by θ; at θ ≈ 1e-8 that is ~1e-8 off).
//! - matrix → vector from an exact rotation: within [`TRUTH_TOL`] of the rvec that made it (at
//!   exactly π, or within [`HALF_TURN_BAND`] of it, either sign: r and −r are then the same
//!   rotation to rounding). Against OpenCV: OpenCV returns 0 below sin θ = 1e-5 (we do not:
//!   that is checked against the truth instead), near π its axis is off by up to ~sqrt of the
//!   distance to π (there R(ours) and R(OpenCV) are compared to the input, and ours must be
//!   closer), elsewhere |ours − OpenCV| ≤ [`TRUTH_TOL`] + [`ACOS_ULPS`]·ε/sin θ, OpenCV's acos
//!   conditioning.
//! - slightly non-orthogonal matrices: R(ours) within [`POLAR_TOL`] of numpy's polar factor.
//! - inputs OpenCV silently maps to zeros or garbage are errors here.

use crate::common;

use nalgebra::{Matrix3, Vector3};
use overcam::pose::{
    rodrigues_from_rotation, rotation_from_rodrigues, rotation_from_rodrigues_with_jacobian,
    GeometryError,
};
use std::path::Path;

/// The matrix uses OpenCV's operations in OpenCV's order, with the same libm.
const MATRIX_TOL: f64 = 0.0;
/// A double-precision result of an exact reference: a few ulps of entries of size ≤ 1.
const REFERENCE_TOL: f64 = 1e-15;
/// Two accurate double computations of the same Jacobian, differing only in rounding.
const JACOBIAN_TOL: f64 = 1e-14;
/// Recovering an rvec of norm ≤ π from a rounded matrix: a few ulps of π.
const TRUTH_TOL: f64 = 4e-15;
/// Within this of π the sign of the axis is not determined by the rounded matrix.
const HALF_TURN_BAND: f64 = 1e-13;
/// OpenCV's θ = acos(c) has an error of about this many ulps of c divided by sin θ.
const ACOS_ULPS: f64 = 4.0;
/// R(r) recomputed from a rounded rvec of norm ≈ π reproduces the matrix to a few ulps of π.
const REPRODUCE_TOL: f64 = 4e-15;
/// OpenCV's `Rodrigues` switches to its special branches below this sin θ.
const OPENCV_SMALL_SIN: f64 = 1e-5;
/// Our SVD projection and numpy's land on the same polar factor to rounding.
const POLAR_TOL: f64 = 1e-14;

fn load(dir: &Path, name: &str) -> (Vec<f64>, Vec<usize>) {
    let header = common::read_json(&dir.join("header.json"));
    let shape: Vec<usize> = header[name]
        .as_array()
        .unwrap_or_else(|| panic!("{name} missing from header.json"))
        .iter()
        .map(|v| v.as_u64().expect("shape entry") as usize)
        .collect();
    let bytes = std::fs::read(dir.join(format!("{name}.f64"))).expect("fixture array");
    let data: Vec<f64> = bytes
        .chunks_exact(8)
        .map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes")))
        .collect();
    assert_eq!(data.len(), shape.iter().product::<usize>(), "{name}");
    (data, shape)
}

fn vec3(d: &[f64], i: usize) -> Vector3<f64> {
    Vector3::new(d[3 * i], d[3 * i + 1], d[3 * i + 2])
}

fn mat3(d: &[f64], i: usize) -> Matrix3<f64> {
    Matrix3::from_row_slice(&d[9 * i..9 * i + 9])
}

/// Upper bound of OpenCV's Jacobian error at angle θ: 1 − cos θ has an absolute error of
/// ~ε/2, divided by θ, but never more than the term it replaces (~θ/2, when 1 − cos θ rounds
/// to 0). Entries of size 1 also carry their own few-ulp rounding.
fn opencv_jacobian_error(theta: f64) -> f64 {
    if theta < f64::EPSILON {
        return 0.0;
    }
    4.0 * (f64::EPSILON / theta).min(theta)
}

#[cfg_attr(
    overcam_missing = "opencv:rotation",
    ignore = "needs target/opencv/rotation: bash tests/run.sh"
)]
#[test]
fn vector_to_matrix_is_bit_identical_to_opencv() {
    let Some(dir) = common::opencv_dir("rotation") else {
        return;
    };
    let (rvecs, shape) = load(&dir, "v2m_rvec");
    let (cv, _) = load(&dir, "v2m_r");
    let mut worst = 0.0f64;
    for i in 0..shape[0] {
        let rvec = vec3(&rvecs, i);
        let ours = rotation_from_rodrigues(&rvec);
        let theirs = mat3(&cv, i);
        let diff = (ours - theirs).amax();
        assert!(
            diff <= MATRIX_TOL,
            "rvec {rvec:?}: ours {ours} OpenCV {theirs} (max diff {diff:e})"
        );
        worst = worst.max(diff);
    }
    eprintln!(
        "vector→matrix: {} rvecs, max |ours − OpenCV| = {worst:e}",
        shape[0]
    );
}

#[cfg_attr(
    overcam_missing = "opencv:rotation",
    ignore = "needs target/opencv/rotation: bash tests/run.sh"
)]
#[test]
fn matrix_and_jacobian_match_the_exact_reference() {
    let Some(dir) = common::opencv_dir("rotation") else {
        return;
    };
    let (rvecs, _) = load(&dir, "v2m_rvec");
    let (index, shape) = load(&dir, "ref_index");
    let (ref_r, _) = load(&dir, "ref_r");
    let (ref_j, _) = load(&dir, "ref_jac");
    let (cv_j, _) = load(&dir, "v2m_jac");
    let (mut worst_r, mut worst_j, mut worst_cv_j) = (0.0f64, 0.0f64, 0.0f64);
    for (k, &i) in index.iter().enumerate().take(shape[0]) {
        let i = i as usize;
        let rvec = vec3(&rvecs, i);
        let (r, jac) = rotation_from_rodrigues_with_jacobian(&rvec);
        let want_r = mat3(&ref_r, k);
        let dr = (r - want_r).amax();
        assert!(
            dr <= REFERENCE_TOL,
            "rvec {rvec:?}: R {r} vs exact {want_r}"
        );
        worst_r = worst_r.max(dr);
        for e in 0..27 {
            let (row, col) = (e / 9, e % 9);
            let got = jac[(row, col)];
            let want = ref_j[27 * k + e];
            assert!(
                (got - want).abs() <= REFERENCE_TOL,
                "rvec {rvec:?} (θ = {:e}) J[{row}][{col}]: ours {got:e}, exact {want:e}",
                rvec.norm()
            );
            worst_j = worst_j.max((got - want).abs());
            worst_cv_j = worst_cv_j.max((cv_j[27 * i + e] - want).abs());
        }
    }
    eprintln!(
        "reference ({} rvecs): R max err {worst_r:e}; Jacobian max err ours {worst_j:e}, OpenCV {worst_cv_j:e}",
        shape[0]
    );
}

#[cfg_attr(
    overcam_missing = "opencv:rotation",
    ignore = "needs target/opencv/rotation: bash tests/run.sh"
)]
#[test]
fn jacobian_matches_opencv_within_its_error() {
    let Some(dir) = common::opencv_dir("rotation") else {
        return;
    };
    let (rvecs, shape) = load(&dir, "v2m_rvec");
    let (cv, _) = load(&dir, "v2m_jac");
    let mut worst_regular = 0.0f64;
    let mut worst_small = 0.0f64;
    for i in 0..shape[0] {
        let rvec = vec3(&rvecs, i);
        let theta = rvec.norm();
        let (_, jac) = rotation_from_rodrigues_with_jacobian(&rvec);
        let tol = JACOBIAN_TOL + opencv_jacobian_error(theta);
        for e in 0..27 {
            let (row, col) = (e / 9, e % 9);
            let (ours, theirs) = (jac[(row, col)], cv[27 * i + e]);
            let diff = (ours - theirs).abs();
            assert!(
                diff <= tol,
                "rvec {rvec:?} (θ = {theta:e}) J[{row}][{col}]: ours {ours:e}, OpenCV {theirs:e}, tol {tol:e}"
            );
            if theta > 1e-4 {
                worst_regular = worst_regular.max(diff);
            } else {
                worst_small = worst_small.max(diff);
            }
        }
    }
    eprintln!(
        "Jacobian vs OpenCV: max diff {worst_regular:e} for θ > 1e-4, {worst_small:e} below (OpenCV's cancellation)"
    );
}

#[cfg_attr(
    overcam_missing = "opencv:rotation",
    ignore = "needs target/opencv/rotation: bash tests/run.sh"
)]
#[test]
fn matrix_to_vector_is_accurate_and_matches_opencv_where_it_is() {
    let Some(dir) = common::opencv_dir("rotation") else {
        return;
    };
    let (mats, shape) = load(&dir, "m2v_matrix");
    let (cv, _) = load(&dir, "m2v_cv");
    let (truth, _) = load(&dir, "m2v_truth");
    let (polar, _) = load(&dir, "m2v_polar");
    let pi = std::f64::consts::PI;
    let (mut worst_truth, mut worst_cv, mut worst_polar) = (0.0f64, 0.0f64, 0.0f64);
    let (mut zero_count, mut near_pi_count) = (0usize, 0usize);
    let (mut worst_near_pi_ours, mut worst_near_pi_cv) = (0.0f64, 0.0f64);
    for i in 0..shape[0] {
        let m = mat3(&mats, i);
        let ours = rodrigues_from_rotation(&m)
            .unwrap_or_else(|e| panic!("matrix {i} {m}: {e} (OpenCV gave {:?})", vec3(&cv, i)));
        let theirs = vec3(&cv, i);
        let t = vec3(&truth, i);
        if t.x.is_nan() {
            // Non-orthogonal input: compare the rotations with numpy's polar factor.
            let p = mat3(&polar, i);
            let d = (rotation_from_rodrigues(&ours) - p).amax();
            assert!(
                d <= POLAR_TOL,
                "matrix {i} {m}: R(ours) {ours:?} vs polar {p}: {d:e}"
            );
            worst_polar = worst_polar.max(d);
            let dcv = (ours - theirs).norm();
            let s = (ours.norm()).sin().abs().max(1e-300);
            assert!(
                dcv <= 1e-12 + ACOS_ULPS * f64::EPSILON / s,
                "matrix {i}: ours {ours:?} OpenCV {theirs:?}"
            );
            continue;
        }
        let theta = t.norm();
        let err = if (theta - pi).abs() < HALF_TURN_BAND {
            (ours - t).norm().min((ours + t).norm())
        } else {
            (ours - t).norm()
        };
        assert!(
            err <= TRUTH_TOL,
            "matrix {i}: ours {ours:?} vs truth {t:?} (θ = {theta})"
        );
        worst_truth = worst_truth.max(err);
        // OpenCV's branch is decided by s and c computed from the matrix itself.
        let s = 0.5
            * Vector3::new(
                m[(2, 1)] - m[(1, 2)],
                m[(0, 2)] - m[(2, 0)],
                m[(1, 0)] - m[(0, 1)],
            )
            .norm();
        let c = (m.trace() - 1.0) * 0.5;
        // OpenCV's SVD moves s by rounding, so a case on its 1e-5 threshold may go either way.
        let s = if (s - OPENCV_SMALL_SIN).abs() < 1e-9 * OPENCV_SMALL_SIN {
            0.0
        } else {
            s
        };
        if s < OPENCV_SMALL_SIN && c > 0.0 {
            // OpenCV's near-identity branch: exactly zero, however large the rotation was.
            assert_eq!(theirs, Vector3::zeros(), "matrix {i}");
            zero_count += 1;
        } else if s < OPENCV_SMALL_SIN {
            // OpenCV's near-π branch: compare how well each reproduces the input.
            let ours_err = (rotation_from_rodrigues(&ours) - m).amax();
            let cv_err = (rotation_from_rodrigues(&theirs) - m).amax();
            assert!(
                ours_err <= cv_err + REPRODUCE_TOL,
                "matrix {i}: ours {ours:?} reproduces it to {ours_err:e}, OpenCV {theirs:?} to {cv_err:e}"
            );
            worst_near_pi_ours = worst_near_pi_ours.max(ours_err);
            worst_near_pi_cv = worst_near_pi_cv.max(cv_err);
            near_pi_count += 1;
        } else {
            let d = (ours - theirs).norm();
            let tol = TRUTH_TOL + ACOS_ULPS * f64::EPSILON / s;
            assert!(
                d <= tol,
                "matrix {i}: ours {ours:?} OpenCV {theirs:?} diff {d:e} tol {tol:e}"
            );
            worst_cv = worst_cv.max(d);
        }
    }
    eprintln!(
        "matrix→vector ({} matrices): max |ours − truth| {worst_truth:e}; regular max |ours − OpenCV| {worst_cv:e}; \
         {zero_count} near-identity where OpenCV returns 0; {near_pi_count} near π: max |R(r) − M| ours {worst_near_pi_ours:e}, \
         OpenCV {worst_near_pi_cv:e}; non-orthogonal: max |R(ours) − polar| {worst_polar:e}",
        shape[0]
    );
}

#[cfg_attr(
    overcam_missing = "opencv:rotation",
    ignore = "needs target/opencv/rotation: bash tests/run.sh"
)]
#[test]
fn inputs_opencv_maps_to_garbage_are_errors() {
    let Some(dir) = common::opencv_dir("rotation") else {
        return;
    };
    let special = common::read_json(&dir.join("special.json"));
    for (name, want) in [
        ("entry_beyond_100", "EntryOutOfRange"),
        ("nan", "NotFinite"),
        ("reflection", "NotARotation"),
        ("zero", "NotARotation"),
    ] {
        let case = &special[name];
        let values: Vec<f64> = case["matrix"]
            .as_array()
            .expect("matrix")
            .iter()
            .map(|v| v.as_f64().unwrap_or(f64::NAN))
            .collect();
        let m = Matrix3::from_row_slice(&values);
        let got = rodrigues_from_rotation(&m);
        let variant = match &got {
            Err(GeometryError::EntryOutOfRange { .. }) => "EntryOutOfRange",
            Err(GeometryError::NotFinite { .. }) => "NotFinite",
            Err(GeometryError::NotARotation { .. }) => "NotARotation",
            _ => "other",
        };
        assert_eq!(
            variant, want,
            "{name}: ours {got:?}, OpenCV returned {}",
            case["opencv"]
        );
    }
}
