//! Levenberg–Marquardt refinement of a pose on the pixel reprojection error, the algorithm of
//! OpenCV 4.x `solvePnPRefineLM` (its `LMSolver`, a port of Balda's LMFnlsq).
//!
//! Parameters are (rvec, tvec); residuals are the projected pixels minus the observed ones
//! (full camera model, distortion included) and the Jacobian is the analytic one of
//! [`Projector::project_with_jacobian`]. Each iteration:
//! - solves (JᵀJ + λ·D)·d = Jᵀr with D the diagonal of JᵀJ *at the start point* (never
//!   updated), and tries x − d;
//! - compares the actual decrease of ‖r‖² with the one the linear model predicts (gain
//!   ratio ρ): ρ > 0.75 halves λ (and sets it to 0 below a cut-off λc, pure Gauss–Newton);
//!   ρ < 0.25 multiplies it by ν ∈ [2, 10] from the step's quadratic fit, restarting from
//!   λ = λc = 1/max diag((JᵀJ)⁻¹) when λ was 0;
//! - accepts the step only when ‖r‖² decreased;
//! - stops after `max_iterations` iterations (accepted or not), or when ‖d‖∞ < ε or
//!   ‖r‖∞ < ε (OpenCV's default criteria: 20 iterations, ε = FLT_EPSILON).
//!
//! OpenCV solves the damped system by eigen-decomposition; we use a Cholesky factorisation
//! (SVD when it fails), so the iterates agree to rounding, not bit for bit.

use super::ippe::{pixel_rmse, PosePair, PoseSolution};
use super::PoseError;
use crate::camera::{CameraModel, PointJacobian, Projector};
use nalgebra::{Matrix2x6, Matrix6, Vector2, Vector3, Vector6};

/// When to stop (OpenCV's `TermCriteria(COUNT + EPS, max_iterations, epsilon)`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RefineCriteria {
    /// Iteration limit (at least 1).
    pub max_iterations: usize,
    /// Stop when the step's or the residual's largest entry is below this (radians,
    /// metres and pixels mixed, as OpenCV); finite and ≥ 0.
    pub epsilon: f64,
}

impl Default for RefineCriteria {
    /// `solvePnPRefineLM`'s defaults: 20 iterations, ε = FLT_EPSILON.
    fn default() -> Self {
        Self {
            max_iterations: 20,
            epsilon: f32::EPSILON as f64,
        }
    }
}

impl RefineCriteria {
    fn validate(&self) -> Result<(), PoseError> {
        if self.max_iterations == 0 {
            return Err(PoseError::BadCriteria {
                name: "max_iterations",
                value: 0.0,
                requirement: "at least 1",
            });
        }
        if !(self.epsilon.is_finite() && self.epsilon >= 0.0) {
            return Err(PoseError::BadCriteria {
                name: "epsilon",
                value: self.epsilon,
                requirement: "finite and non-negative",
            });
        }
        Ok(())
    }
}

/// A refined pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RefinedPose {
    /// The pose after refinement, with its pixel RMSE over 2N coordinates.
    pub solution: PoseSolution,
    /// Iterations run (accepted or rejected steps).
    pub iterations: usize,
    /// Pixel RMSE of the start pose.
    pub initial_error_px: f64,
}

/// What one evaluation at x = (rvec, tvec) gives: ‖r‖², ‖r‖∞ and, with the Jacobian, the
/// normal equations JᵀJ and Jᵀr accumulated point by point (no 2N×6 matrix is formed).
#[derive(Debug, Clone, Copy)]
struct Eval {
    sum_sq: f64,
    max_abs: f64,
    jtj: Matrix6<f64>,
    jtr: Vector6<f64>,
}

/// Residuals are projected − observed pixels. `None` when a point falls behind the camera or
/// projects to a non-finite pixel.
fn evaluate(
    model: &CameraModel,
    object: &[Vector3<f64>],
    pixels: &[Vector2<f64>],
    x: &Vector6<f64>,
    with_jacobian: bool,
) -> Option<Eval> {
    let rvec = Vector3::new(x[0], x[1], x[2]);
    let tvec = Vector3::new(x[3], x[4], x[5]);
    let proj = Projector::new(model, &rvec, &tvec).ok()?;
    let mut e = Eval {
        sum_sq: 0.0,
        max_abs: 0.0,
        jtj: Matrix6::zeros(),
        jtr: Vector6::zeros(),
    };
    let mut pj = PointJacobian::default();
    for (i, (p, m)) in object.iter().zip(pixels).enumerate() {
        let q = if with_jacobian {
            proj.project_with_jacobian(i, p, &mut pj).ok()?
        } else {
            proj.project(i, p).ok()?
        };
        let r = q - m;
        e.sum_sq += r.x * r.x + r.y * r.y;
        e.max_abs = e.max_abs.max(r.x.abs()).max(r.y.abs());
        if with_jacobian {
            let j = Matrix2x6::from_fn(|row, c| {
                if c < 3 {
                    pj.rvec[(row, c)]
                } else {
                    pj.tvec[(row, c - 3)]
                }
            });
            e.jtj += j.transpose() * j;
            e.jtr += j.transpose() * r;
        }
    }
    (e.sum_sq.is_finite() && e.jtj.iter().all(|v| v.is_finite())).then_some(e)
}

/// Solves the symmetric system a·d = v (Cholesky, SVD as fallback).
fn solve6(a: &Matrix6<f64>, v: &Vector6<f64>) -> Option<Vector6<f64>> {
    if let Some(ch) = a.cholesky() {
        let d = ch.solve(v);
        if d.iter().all(|x| x.is_finite()) {
            return Some(d);
        }
    }
    let d = a.svd(true, true).solve(v, f64::EPSILON).ok()?;
    d.iter().all(|x| x.is_finite()).then_some(d)
}

/// Refines a pose of `object_points` (≥ 3) seen at `image_px` (pixels, distorted as
/// observed) from the start (rvec, tvec), as `cv2.solvePnPRefineLM`.
///
/// # Errors
/// [`PoseError::PointCountMismatch`], [`PoseError::TooFewPoints`], [`PoseError::NotFinite`],
/// [`PoseError::BadCriteria`], [`PoseError::BehindCamera`] when the start pose puts a point
/// behind the camera, [`PoseError::Camera`] for an invalid model.
pub fn refine_pose_lm(
    model: &CameraModel,
    object_points: &[Vector3<f64>],
    image_px: &[Vector2<f64>],
    rvec: &Vector3<f64>,
    tvec: &Vector3<f64>,
    criteria: &RefineCriteria,
) -> Result<RefinedPose, PoseError> {
    criteria.validate()?;
    if object_points.len() != image_px.len() {
        return Err(PoseError::PointCountMismatch {
            object: object_points.len(),
            image: image_px.len(),
        });
    }
    if object_points.len() < 3 {
        return Err(PoseError::TooFewPoints {
            count: object_points.len(),
            required: 3,
        });
    }
    if !object_points
        .iter()
        .all(|p| p.iter().all(|v| v.is_finite()))
    {
        return Err(PoseError::NotFinite {
            what: "object points",
        });
    }
    if !image_px.iter().all(|p| p.iter().all(|v| v.is_finite())) {
        return Err(PoseError::NotFinite {
            what: "image points",
        });
    }
    if !rvec.iter().chain(tvec.iter()).all(|v| v.is_finite()) {
        return Err(PoseError::NotFinite { what: "start pose" });
    }
    model.intrinsics.validate()?;
    let initial_error_px = pixel_rmse(model, object_points, image_px, rvec, tvec)
        .map_err(|e| behind_error(e, object_points, rvec, tvec))?;

    let mut x = Vector6::new(rvec.x, rvec.y, rvec.z, tvec.x, tvec.y, tvec.z);
    let Some(mut cur) = evaluate(model, object_points, image_px, &x, true) else {
        return Err(PoseError::NumericalFailure {
            stage: "refinement start",
        });
    };
    let diag = cur.jtj.diagonal();
    let (r_lo, r_hi) = (0.25, 0.75);
    let (mut lambda, mut lc) = (1.0f64, 0.75f64);
    let mut iterations = 0;
    loop {
        let (a, v, s) = (cur.jtj, cur.jtr, cur.sum_sq);
        let mut ap = a;
        for i in 0..6 {
            ap[(i, i)] += lambda * diag[i];
        }
        let d = solve6(&ap, &v).unwrap_or_else(Vector6::zeros);
        let xd = x - d;
        let sd = evaluate(model, object_points, image_px, &xd, false)
            .map_or(f64::INFINITY, |e| e.sum_sq);
        // Predicted decrease d·(2v − A·d).
        let ds = d.dot(&(v * 2.0 - a * d));
        let rho = (s - sd) / if ds.abs() > f64::EPSILON { ds } else { 1.0 };
        if rho > r_hi {
            lambda *= 0.5;
            if lambda < lc {
                lambda = 0.0;
            }
        } else if rho.is_nan() || rho < r_lo {
            let t = d.dot(&v);
            let mut nu = (sd - s) / if t.abs() > f64::EPSILON { t } else { 1.0 } + 2.0;
            nu = if nu.is_nan() {
                10.0
            } else {
                nu.clamp(2.0, 10.0)
            };
            if lambda == 0.0 {
                let maxval = a
                    .try_inverse()
                    .map(|inv| (0..6).fold(f64::EPSILON, |m, i| m.max(inv[(i, i)].abs())))
                    .unwrap_or(f64::EPSILON);
                lambda = 1.0 / maxval;
                lc = lambda;
                nu *= 0.5;
            }
            lambda *= nu;
        }
        if sd < s {
            if let Some(e) = evaluate(model, object_points, image_px, &xd, true) {
                x = xd;
                cur = e;
            }
        }
        iterations += 1;
        let proceed = iterations < criteria.max_iterations
            && d.amax() >= criteria.epsilon
            && cur.max_abs >= criteria.epsilon;
        if !proceed {
            break;
        }
    }
    let rvec = Vector3::new(x[0], x[1], x[2]);
    let tvec = Vector3::new(x[3], x[4], x[5]);
    let reprojection_error_px = pixel_rmse(model, object_points, image_px, &rvec, &tvec)?;
    Ok(RefinedPose {
        solution: PoseSolution {
            rvec,
            tvec,
            reprojection_error_px,
        },
        iterations,
        initial_error_px,
    })
}

/// A projection failure at the start pose, named as a point behind the camera when it is.
fn behind_error(
    e: PoseError,
    object: &[Vector3<f64>],
    rvec: &Vector3<f64>,
    tvec: &Vector3<f64>,
) -> PoseError {
    let r = super::rotation_from_rodrigues(rvec);
    object
        .iter()
        .enumerate()
        .find_map(|(index, p)| {
            let z = (r * p + tvec).z;
            (z.is_nan() || z <= 0.0).then_some(PoseError::BehindCamera { index, depth_m: z })
        })
        .unwrap_or(e)
}

/// Refines both poses of an IPPE pair and orders them again by pixel error (the lower
/// first).
///
/// # Errors
/// As [`refine_pose_lm`].
pub fn refine_pair(
    model: &CameraModel,
    object_points: &[Vector3<f64>],
    image_px: &[Vector2<f64>],
    pair: &PosePair,
    criteria: &RefineCriteria,
) -> Result<PosePair, PoseError> {
    let refine = |s: &PoseSolution| {
        refine_pose_lm(model, object_points, image_px, &s.rvec, &s.tvec, criteria)
            .map(|r| r.solution)
    };
    let best = refine(&pair.best)?;
    let second = pair.second.as_ref().map(refine).transpose()?;
    let non_convex = pair.non_convex;
    Ok(match second {
        Some(s) if s.reprojection_error_px < best.reprojection_error_px => PosePair {
            best: s,
            second: Some(best),
            non_convex,
        },
        _ => PosePair {
            best,
            second,
            non_convex,
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::{project_points, Distortion, Intrinsics};
    use crate::pose::marker_object_points;

    fn model() -> CameraModel {
        CameraModel::new(
            Intrinsics::new(800.0, 810.0, 320.0, 240.0, 0.0).unwrap(),
            Distortion::from_coeffs(&[-0.1, 0.02, 0.0, 0.0, 0.0]).unwrap(),
        )
        .unwrap()
    }

    #[test]
    fn refinement_converges_to_the_true_pose_from_a_perturbed_start() {
        let m = model();
        let obj = marker_object_points(0.1).unwrap();
        let rvec = Vector3::new(2.9, 0.2, -0.1);
        let tvec = Vector3::new(0.05, 0.02, 0.8);
        let px = project_points(&m, &rvec, &tvec, &obj).unwrap();
        let start_r = rvec + Vector3::new(0.01, -0.02, 0.01);
        let start_t = tvec + Vector3::new(0.003, -0.002, 0.01);
        let out = refine_pose_lm(
            &m,
            &obj,
            &px,
            &start_r,
            &start_t,
            &RefineCriteria::default(),
        )
        .unwrap();
        assert!(out.solution.reprojection_error_px < 1e-8, "{out:?}");
        assert!((out.solution.tvec - tvec).norm() < 1e-9);
        assert!(out.initial_error_px > 1.0);
    }

    #[test]
    fn bad_criteria_and_behind_start_are_errors() {
        let m = model();
        let obj = marker_object_points(0.1).unwrap();
        let px = vec![Vector2::new(1.0, 1.0); 4];
        let z = Vector3::zeros();
        let bad = RefineCriteria {
            max_iterations: 0,
            epsilon: 0.0,
        };
        assert!(matches!(
            refine_pose_lm(&m, &obj, &px, &z, &Vector3::new(0.0, 0.0, 1.0), &bad),
            Err(PoseError::BadCriteria { .. })
        ));
        assert!(matches!(
            refine_pose_lm(
                &m,
                &obj,
                &px,
                &z,
                &Vector3::new(0.0, 0.0, -1.0),
                &RefineCriteria::default()
            ),
            Err(PoseError::BehindCamera { .. })
        ));
    }
}
