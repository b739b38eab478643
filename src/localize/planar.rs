//! The planar robot estimate: x, y and yaw of a marker lying parallel to the floor at a known
//! height, fitted to its four corners by Levenberg–Marquardt on the pixel reprojection error
//! (full camera model), and the covariances of (x, y, yaw).
//!
//! With `T_cam_world` fixed, the marker corner k (marker coordinates m_k) is at
//! `X_k = Rz(yaw)·m_k + (x, y, h)` in the world frame, and its pixel is `π(T_cam_world·X_k)`.
//! The Jacobian is analytic: `∂π/∂X = ∂π/∂P_cam · R_cam_world` (the projector's ∂/∂tvec is
//! ∂π/∂P_cam), `∂X/∂(x, y) = e_x, e_y`, `∂X/∂yaw = e_z × Rz(yaw)·m_k`.
//!
//! Covariance: `σ²·(JᵀJ)⁻¹`, with σ the corner noise (pixels, per coordinate) given in the
//! configuration or else estimated from the residuals, `σ² = ‖r‖²/(2N − 3)`. It covers the
//! robot's corner noise only: the world frame's error (common to every robot and, with a
//! fused world, to every frame) is not in it.

use super::Pose2;
use crate::camera::{CameraModel, PointJacobian, Projector};
use crate::pose::{rotation_from_rodrigues, Se3};
use nalgebra::{Matrix2x3, Matrix3, Matrix6, Rotation3, Vector2, Vector3, Vector6};

/// A planar fit.
#[derive(Debug, Clone, Copy)]
pub(crate) struct PlanarFit {
    /// x, y (metres) and the marker's yaw (radians).
    pub pose: Pose2,
    /// RMS over the 2N pixel coordinates.
    pub rms_px: f64,
    /// Sum of squared residuals, pixels².
    pub ssr: f64,
    /// Normal matrix JᵀJ at the solution (pixels² per metre² / radian²).
    pub jtj: Matrix3<f64>,
}

struct Eval {
    ssr: f64,
    jtj: Matrix3<f64>,
    jtr: Vector3<f64>,
}

fn evaluate(
    proj: &Projector,
    r_cw: &Matrix3<f64>,
    object: &[Vector3<f64>; 4],
    pixels: &[Vector2<f64>; 4],
    height_m: f64,
    p: &Vector3<f64>,
) -> Option<Eval> {
    let rz = Rotation3::from_axis_angle(&Vector3::z_axis(), p.z);
    let mut pj = PointJacobian::default();
    let mut e = Eval {
        ssr: 0.0,
        jtj: Matrix3::zeros(),
        jtr: Vector3::zeros(),
    };
    for (k, (m, obs)) in object.iter().zip(pixels).enumerate() {
        let q = rz * m;
        let x = q + Vector3::new(p.x, p.y, height_m);
        let pix = proj.project_with_jacobian(k, &x, &mut pj).ok()?;
        let r = pix - obs;
        let a: Matrix2x3<f64> = pj.tvec * r_cw;
        let j = Matrix2x3::from_columns(&[
            a.column(0).into_owned(),
            a.column(1).into_owned(),
            a * Vector3::new(-q.y, q.x, 0.0),
        ]);
        e.ssr += r.norm_squared();
        e.jtj += j.transpose() * j;
        e.jtr += j.transpose() * r;
    }
    (e.ssr.is_finite() && e.jtj.iter().all(|v| v.is_finite())).then_some(e)
}

/// Fits (x, y, yaw) from `start`; `None` when the projection fails (a point behind the
/// camera) or the normal equations are singular.
pub(crate) fn fit_planar(
    camera: &CameraModel,
    t_cam_world: &Se3,
    object: &[Vector3<f64>; 4],
    pixels: &[Vector2<f64>; 4],
    height_m: f64,
    start: Pose2,
) -> Option<PlanarFit> {
    let (rvec, tvec) = t_cam_world.to_rvec_tvec();
    let proj = Projector::new(camera, &rvec, &tvec).ok()?;
    let r_cw = *t_cam_world.rotation_matrix();
    let mut p = Vector3::new(start.x, start.y, start.yaw);
    let mut cur = evaluate(&proj, &r_cw, object, pixels, height_m, &p)?;
    let mut lambda = 1e-3;
    for _ in 0..30 {
        let mut a = cur.jtj;
        for i in 0..3 {
            a[(i, i)] *= 1.0 + lambda;
        }
        let d = a.cholesky()?.solve(&(-cur.jtr));
        let next = p + d;
        match evaluate(&proj, &r_cw, object, pixels, height_m, &next) {
            Some(e) if e.ssr <= cur.ssr => {
                p = next;
                cur = e;
                lambda = (lambda * 0.1).max(1e-9);
                if d.xy().norm() < 1e-9 && d.z.abs() < 1e-9 {
                    break;
                }
            }
            _ => {
                lambda *= 10.0;
                if lambda > 1e6 {
                    break;
                }
            }
        }
    }
    cur.jtj.try_inverse()?;
    Some(PlanarFit {
        pose: Pose2::new(p.x, p.y, super::odometry::wrap_angle(p.z)),
        rms_px: (cur.ssr / 8.0).sqrt(),
        ssr: cur.ssr,
        jtj: cur.jtj,
    })
}

/// Corner noise variance (pixels²): the given σ², or the residual estimate with `params`
/// fitted parameters.
pub(crate) fn noise_variance(sigma_px: Option<f64>, ssr: f64, params: usize) -> f64 {
    match sigma_px {
        Some(s) => s * s,
        None => ssr / (8usize.saturating_sub(params).max(1)) as f64,
    }
}

/// Covariance of the world (x, y, yaw) of a full 6-DoF marker pose: σ²·(JᵀJ)⁻¹ over (rvec,
/// tvec) of `T_cam_robot`, carried to (x, y, yaw) by a central-difference Jacobian of
/// `T_world_cam · T_cam_robot`.
pub(crate) fn full3d_covariance(
    camera: &CameraModel,
    t_world_cam: &Se3,
    t_cam_robot: &Se3,
    object: &[Vector3<f64>; 4],
    variance: f64,
) -> Option<Matrix3<f64>> {
    let (rvec, tvec) = t_cam_robot.to_rvec_tvec();
    let proj = Projector::new(camera, &rvec, &tvec).ok()?;
    let mut pj = PointJacobian::default();
    let mut jtj = Matrix6::zeros();
    for (k, m) in object.iter().enumerate() {
        proj.project_with_jacobian(k, m, &mut pj).ok()?;
        let j = nalgebra::Matrix2x6::from_fn(|r, c| {
            if c < 3 {
                pj.rvec[(r, c)]
            } else {
                pj.tvec[(r, c - 3)]
            }
        });
        jtj += j.transpose() * j;
    }
    let cov6 = jtj.try_inverse()? * variance;
    let x0 = Vector6::new(rvec.x, rvec.y, rvec.z, tvec.x, tvec.y, tvec.z);
    let world = |x: &Vector6<f64>| -> Vector3<f64> {
        let r = Rotation3::from_matrix_unchecked(rotation_from_rodrigues(&Vector3::new(
            x[0], x[1], x[2],
        )));
        let r_w = t_world_cam.rotation() * r;
        let p = t_world_cam.rotation() * Vector3::new(x[3], x[4], x[5]) + t_world_cam.translation();
        let xa = r_w * Vector3::x();
        Vector3::new(p.x, p.y, xa.y.atan2(xa.x))
    };
    let mut g = nalgebra::Matrix3x6::zeros();
    for i in 0..6 {
        let h = if i < 3 {
            1e-7
        } else {
            1e-7 * x0.fixed_rows::<3>(3).norm().max(1e-3)
        };
        let (mut a, mut b) = (x0, x0);
        a[i] += h;
        b[i] -= h;
        let mut d = world(&a) - world(&b);
        d.z = super::odometry::wrap_angle(d.z);
        g.set_column(i, &(d / (2.0 * h)));
    }
    let cov = g * cov6 * g.transpose();
    cov.iter().all(|v| v.is_finite()).then_some(cov)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::{project_points, Distortion, Intrinsics};
    use crate::pose::marker_object_points;

    fn setup() -> (CameraModel, Se3) {
        let camera = CameraModel::new(
            Intrinsics::new(1400.0, 1400.0, 959.5, 539.5, 0.0).unwrap(),
            Distortion::from_coeffs(&[-0.12, 0.08, 0.0, 0.0, 0.0]).unwrap(),
        )
        .unwrap();
        let down = Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI - 0.1);
        let t_world_cam = Se3::new(down, Vector3::new(0.2, 0.1, 1.5)).unwrap();
        (camera, t_world_cam.inverse())
    }

    #[test]
    fn planar_fit_recovers_an_exact_pose_from_a_rough_start() {
        let (camera, t_cam_world) = setup();
        let object = marker_object_points(0.05).unwrap();
        let truth = Pose2::new(0.31, -0.12, 2.5);
        let t_world_robot = Se3::new(
            Rotation3::from_axis_angle(&Vector3::z_axis(), truth.yaw),
            Vector3::new(truth.x, truth.y, 0.06),
        )
        .unwrap();
        let (rv, tv) = t_cam_world.compose(&t_world_robot).to_rvec_tvec();
        let px = project_points(&camera, &rv, &tv, &object).unwrap();
        let px: [Vector2<f64>; 4] = [px[0], px[1], px[2], px[3]];
        let start = Pose2::new(0.3, -0.1, 2.4);
        let fit = fit_planar(&camera, &t_cam_world, &object, &px, 0.06, start).unwrap();
        assert!((fit.pose.x - truth.x).abs() < 1e-9, "{:?}", fit.pose);
        assert!((fit.pose.y - truth.y).abs() < 1e-9, "{:?}", fit.pose);
        assert!((fit.pose.yaw - truth.yaw).abs() < 1e-9, "{:?}", fit.pose);
        assert!(fit.rms_px < 1e-6);
    }

    #[test]
    fn full3d_covariance_is_larger_than_planar() {
        let (camera, t_cam_world) = setup();
        let object = marker_object_points(0.05).unwrap();
        let t_world_robot = Se3::new(Rotation3::identity(), Vector3::new(0.3, 0.0, 0.06)).unwrap();
        let t_cam_robot = t_cam_world.compose(&t_world_robot);
        let (rv, tv) = t_cam_robot.to_rvec_tvec();
        let px = project_points(&camera, &rv, &tv, &object).unwrap();
        let px: [Vector2<f64>; 4] = [px[0], px[1], px[2], px[3]];
        let fit = fit_planar(
            &camera,
            &t_cam_world,
            &object,
            &px,
            0.06,
            Pose2::new(0.3, 0.0, 0.0),
        )
        .unwrap();
        let planar = fit.jtj.try_inverse().unwrap() * 0.01;
        let full = full3d_covariance(&camera, &t_cam_world.inverse(), &t_cam_robot, &object, 0.01)
            .unwrap();
        for i in 0..3 {
            assert!(full[(i, i)] >= planar[(i, i)] * 0.999, "{full} vs {planar}");
        }
    }
}
