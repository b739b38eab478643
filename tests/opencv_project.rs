//! `cv2.projectPoints` (points and Jacobian) against `tests/opencv/xc_project.py` (area
//! `project`): the shared calibrations with random poses, 300 random cameras with 4 to 14
//! distortion coefficients (strong barrel, large cancelling rational terms, thin prism, tilt)
//! and a few pinhole ones.
//!
//! Tolerance contract:
//! - pixels: within [`PIXEL_TOL`] (1e-9 px, the project's requirement); the arithmetic is
//!   OpenCV's, operation by operation, so the measured difference is printed and expected to be
//!   0.
//! - Jacobian: every entry within [`JACOBIAN_REL_TOL`] × the largest entry of its row (the
//!   derivatives are summed in a different order from OpenCV's and the rotation part uses the
//!   accurate ∂R/∂r, see `tests/opencv_rotation.rs`; strong rational models cancel large
//!   terms, which makes small entries only accurate relative to their row).
//! - no distortion: OpenCV's Python binding treats "no coefficients" as five zeros and returns
//!   15 columns; ours has 10 (the model has no coefficients), and OpenCV's extra five columns
//!   are compared with our [`PointJacobian`]'s k1 k2 p1 p2 k3 derivatives.

use crate::common;

use nalgebra::{Vector2, Vector3};
use overcam::camera::{
    project_points, project_points_with_jacobian, CameraModel, Distortion, Intrinsics,
    PointJacobian, Projector, JACOBIAN_DISTORTION,
};

/// The requirement for projected pixels.
const PIXEL_TOL: f64 = 1e-9;
/// Rounding of sums of a few dozen terms relative to the row's largest entry (measured 1.1e-14).
const JACOBIAN_REL_TOL: f64 = 1e-12;

struct Case {
    name: String,
    model: CameraModel,
    rvec: Vector3<f64>,
    tvec: Vector3<f64>,
    object: Vec<Vector3<f64>>,
    image: Vec<Vector2<f64>>,
    /// Row-major, 2·points × jac_cols.
    jacobian: Vec<f64>,
    jac_cols: usize,
}

fn load_cases() -> Option<Vec<Case>> {
    let dir = common::opencv_dir("project")?;
    let cases = common::read_json(&dir.join("cases.json"));
    let bytes = std::fs::read(dir.join("data.f64")).expect("data.f64");
    let data: Vec<f64> = bytes
        .chunks_exact(8)
        .map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes")))
        .collect();
    let mut out = Vec::new();
    for case in cases.as_array().expect("cases.json is a list") {
        let field = |k: &str| case[k].as_u64().expect(k) as usize;
        let (n_dist, n, jac_cols) = (field("n_dist"), field("n_points"), field("jac_cols"));
        let mut at = field("offset");
        let mut take = |len: usize| {
            let s = &data[at..at + len];
            at += len;
            s
        };
        let k = take(4);
        let intrinsics = Intrinsics::new(k[0], k[1], k[2], k[3], 0.0).expect("intrinsics");
        let distortion = Distortion::from_coeffs(take(n_dist)).expect("distortion");
        let model = CameraModel::new(intrinsics, distortion).expect("model");
        let rvec = Vector3::from_column_slice(take(3));
        let tvec = Vector3::from_column_slice(take(3));
        let object = take(3 * n)
            .chunks(3)
            .map(Vector3::from_column_slice)
            .collect();
        let image = take(2 * n)
            .chunks(2)
            .map(Vector2::from_column_slice)
            .collect();
        let jacobian = take(2 * n * jac_cols).to_vec();
        out.push(Case {
            name: case["name"].as_str().expect("name").to_string(),
            model,
            rvec,
            tvec,
            object,
            image,
            jacobian,
            jac_cols,
        });
    }
    Some(out)
}

#[cfg_attr(
    overcam_missing = "opencv:project",
    ignore = "needs target/opencv/project: bash tests/run.sh"
)]
#[test]
fn pixels_match_opencv() {
    let Some(cases) = load_cases() else {
        return;
    };
    let mut worst = 0.0f64;
    let mut count = 0;
    for c in &cases {
        let ours = project_points(&c.model, &c.rvec, &c.tvec, &c.object)
            .unwrap_or_else(|e| panic!("{}: {e}", c.name));
        for (i, (a, b)) in ours.iter().zip(&c.image).enumerate() {
            let d = (a - b).amax();
            assert!(
                d <= PIXEL_TOL,
                "{} point {i}: ours ({}, {}) OpenCV ({}, {}), diff {d:e} px",
                c.name,
                a.x,
                a.y,
                b.x,
                b.y
            );
            worst = worst.max(d);
            count += 1;
        }
    }
    eprintln!(
        "projectPoints: {} cases, {count} points, max |ours − OpenCV| = {worst:e} px",
        cases.len()
    );
}

#[cfg_attr(
    overcam_missing = "opencv:project",
    ignore = "needs target/opencv/project: bash tests/run.sh"
)]
#[test]
fn jacobian_matches_opencv() {
    let Some(cases) = load_cases() else {
        return;
    };
    let mut worst = 0.0f64;
    let mut worst_name = String::new();
    for c in &cases {
        let (points, jac) = project_points_with_jacobian(&c.model, &c.rvec, &c.tvec, &c.object)
            .unwrap_or_else(|e| panic!("{}: {e}", c.name));
        let jac = jac.into_matrix();
        let n_dist = c.model.distortion.coeffs().len();
        let cols = JACOBIAN_DISTORTION + n_dist;
        assert_eq!(jac.shape(), (2 * c.object.len(), cols), "{}", c.name);
        assert_eq!(points.len(), c.object.len());
        let projector = Projector::new(&c.model, &c.rvec, &c.tvec).expect("projector");
        for row in 0..2 * c.object.len() {
            let theirs = &c.jacobian[row * c.jac_cols..(row + 1) * c.jac_cols];
            let scale = theirs.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            let tol = JACOBIAN_REL_TOL * scale;
            // Our columns, then (pinhole only) OpenCV's five extra zero-coefficient columns.
            let mut ours: Vec<f64> = (0..cols).map(|col| jac[(row, col)]).collect();
            if c.jac_cols > cols {
                assert_eq!(n_dist, 0, "{}: unexpected OpenCV column count", c.name);
                let mut pj = PointJacobian::default();
                projector
                    .project_with_jacobian(row / 2, &c.object[row / 2], &mut pj)
                    .expect("projects");
                ours.extend((0..c.jac_cols - cols).map(|k| pj.distortion[(row % 2, k)]));
            }
            assert_eq!(ours.len(), c.jac_cols, "{}", c.name);
            for (col, (a, b)) in ours.iter().zip(theirs).enumerate() {
                let d = (a - b).abs();
                assert!(
                    d <= tol,
                    "{} row {row} col {col}: ours {a:e} OpenCV {b:e} (diff {d:e}, row scale {scale:e})",
                    c.name
                );
                if scale > 0.0 && d / scale > worst {
                    worst = d / scale;
                    worst_name = format!("{} row {row} col {col}", c.name);
                }
            }
        }
    }
    eprintln!("projectPoints Jacobian: max |ours − OpenCV| / row scale = {worst:e} ({worst_name})");
}
