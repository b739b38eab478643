//! OpenCV's fisheye (Kannala-Brandt) lens model, `cv::fisheye`: projection with Jacobians,
//! inversion, and the new camera matrix for undistorted views.
//!
//! A camera-frame point P at angle θ from the optical axis is imaged at θ_d focal lengths from
//! the principal point, in the direction of (P.x, P.y):
//! θ_d = θ (1 + k1 θ² + k2 θ⁴ + k3 θ⁶ + k4 θ⁸), (x′, y′) = θ_d (P.x, P.y) / ‖(P.x, P.y)‖,
//! u = fx x′ + skew y′ + cx, v = fy y′ + cy. D is exactly OpenCV's `(k1, k2, k3, k4)`.
//!
//! # Where this differs from OpenCV
//! - OpenCV computes θ = atan(‖(P.x, P.y)‖ / P.z) with no test of the sign of P.z, so a point
//!   behind the camera projects mirrored and no lens beyond 180° can be modelled
//!   (opencv/opencv#19433). Here θ = atan2(‖(P.x, P.y)‖, P.z), so a point 100° from the axis
//!   projects where a real 200° lens images it. In front of the camera (P.z > 0) the pixel is
//!   computed with OpenCV's own operations (x = P.x / P.z, θ = atan r, θ_d summed as OpenCV
//!   sums it), so it equals `cv2.fisheye.projectPoints`.
//! - The polynomial θ_d(θ) of a fitted lens eventually turns back (k4 < 0 and so on). The model
//!   is used only up to the angle where it stops rising ([`max_theta`], at most π): a point
//!   beyond it is an error ([`CameraError::PointOutsideField`]), a pixel beyond it does not
//!   undistort (`converged = false`), and a map entry there is [`OUTSIDE_COORD`]. OpenCV
//!   returns mirrored or folded values there.
//! - The skew of K (the K[0,1] entry, pixels) is applied; OpenCV's fisheye functions ignore it
//!   (its calibration writes fx·α there). With skew 0 the results are the same.
//!
//! [`OUTSIDE_COORD`]: super::OUTSIDE_COORD

use super::model::CameraModel;
use super::undistort_points::{UndistortMode, PARITY_CONVERGED_PX};
use super::{CameraError, ImageSize, Intrinsics};
use nalgebra::{Matrix2, Matrix2x3, Matrix3, Vector2, Vector3};

/// The smallest field (radians from the axis, 20°) over which θ_d(θ) must rise for the
/// coefficients to describe a lens at all.
pub const MIN_FIELD_THETA: f64 = 20.0 * std::f64::consts::PI / 180.0;

/// Samples over (0, π] in the search for the angle where θ_d stops rising.
const MAX_THETA_SAMPLES: usize = 2048;

/// OpenCV's `cv::fisheye::undistortPoints` default criteria: at most 10 Newton steps, stop
/// when a step is below 1e-8 radians.
pub const OPENCV_FISHEYE_ITERATIONS: usize = 10;
/// The epsilon of those criteria (radians).
pub const OPENCV_FISHEYE_EPS: f64 = 1e-8;

/// θ_d(θ) in OpenCV's summation order (`projectPoints`).
#[inline]
pub fn theta_d(k: &[f64; 4], theta: f64) -> f64 {
    let t2 = theta * theta;
    let t3 = t2 * theta;
    let t4 = t2 * t2;
    let t5 = t4 * theta;
    let t6 = t3 * t3;
    let t7 = t6 * theta;
    let t8 = t4 * t4;
    let t9 = t8 * theta;
    theta + k[0] * t3 + k[1] * t5 + k[2] * t7 + k[3] * t9
}

/// dθ_d/dθ = 1 + 3 k1 θ² + 5 k2 θ⁴ + 7 k3 θ⁶ + 9 k4 θ⁸.
#[inline]
pub fn theta_d_slope(k: &[f64; 4], theta: f64) -> f64 {
    let t2 = theta * theta;
    let t4 = t2 * t2;
    let t6 = t4 * t2;
    let t8 = t4 * t4;
    1.0 + 3.0 * k[0] * t2 + 5.0 * k[1] * t4 + 7.0 * k[2] * t6 + 9.0 * k[3] * t8
}

/// The angle from the axis (radians, in (0, π]) up to which θ_d(θ) rises: the first zero of
/// its slope, found on a grid of [`MAX_THETA_SAMPLES`] angles and then by bisection, or π when
/// the slope stays positive. The returned angle is on the rising side of the turn.
pub fn max_theta(k: &[f64; 4]) -> f64 {
    let pi = std::f64::consts::PI;
    let mut prev = 0.0;
    for i in 1..=MAX_THETA_SAMPLES {
        let theta = pi * i as f64 / MAX_THETA_SAMPLES as f64;
        let slope = theta_d_slope(k, theta);
        if slope.is_nan() || slope <= 0.0 {
            // The slope is positive at `prev` and not at `theta`: bisect between them.
            let (mut lo, mut hi) = (prev, theta);
            for _ in 0..64 {
                let mid = 0.5 * (lo + hi);
                if theta_d_slope(k, mid) > 0.0 {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            return lo;
        }
        prev = theta;
    }
    pi
}

/// `cv::fisheye::distortPoints` of a normalized point (x, y) = (X/Z, Y/Z), in OpenCV's
/// arithmetic; NaN when the point is beyond `max_theta`.
#[inline]
pub(crate) fn distort_normalized(k: &[f64; 4], max_theta: f64, p: Vector2<f64>) -> Vector2<f64> {
    let r2 = p.x * p.x + p.y * p.y;
    let r = r2.sqrt();
    let theta = r.atan();
    if theta > max_theta {
        return Vector2::new(f64::NAN, f64::NAN);
    }
    let td = theta_d(k, theta);
    let inv_r = if r > 1e-8 { 1.0 / r } else { 1.0 };
    let cdist = if r > 1e-8 { td * inv_r } else { 1.0 };
    Vector2::new(p.x * cdist, p.y * cdist)
}

/// The distorted normalized point (x′, y′) of a camera-frame point in any direction, or
/// `None` when it is beyond `max_theta` or on the axis behind the camera. In front of the
/// camera this is OpenCV's arithmetic (see the module doc).
#[inline]
fn distort_point(k: &[f64; 4], max_theta: f64, p: &Vector3<f64>) -> Option<Vector2<f64>> {
    if p.z > 0.0 {
        let v = distort_normalized(k, max_theta, Vector2::new(p.x / p.z, p.y / p.z));
        return (v.x.is_finite() && v.y.is_finite()).then_some(v);
    }
    let rho = p.x.hypot(p.y);
    let theta = rho.atan2(p.z);
    if theta > max_theta || rho.is_nan() || rho <= 0.0 {
        return None;
    }
    let s = theta_d(k, theta) / rho;
    Some(Vector2::new(p.x * s, p.y * s))
}

/// The distorted normalized point of a camera-frame point and its derivatives: with respect to
/// the point (2 × 3) and to k1..k4. Valid for every direction within `max_theta`.
fn distort_point_jacobian(k: &[f64; 4], p: &Vector3<f64>) -> (Matrix2x3<f64>, [Vector2<f64>; 4]) {
    let rho2 = p.x * p.x + p.y * p.y;
    let rho = rho2.sqrt();
    let n2 = rho2 + p.z * p.z;
    if rho.is_nan() || rho <= 1e-300 {
        // On the axis (in front): the limit of the general form, c = 1/Z, ∂c/∂X = ∂c/∂Y = 0.
        let iz = 1.0 / p.z;
        let d = Matrix2x3::new(iz, 0.0, 0.0, 0.0, iz, 0.0);
        return (d, [Vector2::zeros(); 4]);
    }
    let theta = rho.atan2(p.z);
    let td = theta_d(k, theta);
    let slope = theta_d_slope(k, theta);
    // (x′, y′) = c (X, Y) with c = θ_d / ρ.
    let c = td / rho;
    // ∂c/∂X_j = X_j / ρ² (θ_d′ Z / n² − c) for X, Y; ∂c/∂Z = −θ_d′ / n².
    let g = (slope * p.z / n2 - c) / rho2;
    let dcz = -slope / n2;
    let (x, y) = (p.x, p.y);
    let d = Matrix2x3::new(
        c + x * x * g,
        x * y * g,
        x * dcz,
        x * y * g,
        c + y * y * g,
        y * dcz,
    );
    let t2 = theta * theta;
    let mut pow = theta * t2; // θ³
    let mut dk = [Vector2::zeros(); 4];
    for col in &mut dk {
        *col = Vector2::new(x, y) * (pow / rho);
        pow *= t2;
    }
    (d, dk)
}

/// The fisheye half of [`Projector`](super::Projector): pixels and derivatives of one
/// camera-frame point.
#[derive(Debug, Clone, Copy)]
pub(crate) struct FisheyeProjection {
    pub k: [f64; 4],
    pub max_theta: f64,
}

impl FisheyeProjection {
    /// The distorted normalized point, or the error naming point `index`.
    #[inline]
    pub fn distort(&self, index: usize, p: &Vector3<f64>) -> Result<Vector2<f64>, CameraError> {
        if !p.iter().all(|v| v.is_finite()) {
            return Err(CameraError::ProjectionNotFinite { index });
        }
        distort_point(&self.k, self.max_theta, p).ok_or_else(|| {
            let theta = p.x.hypot(p.y).atan2(p.z);
            if theta > self.max_theta {
                CameraError::PointOutsideField {
                    index,
                    theta_deg: theta.to_degrees(),
                    max_deg: self.max_theta.to_degrees(),
                }
            } else {
                CameraError::ProjectionNotFinite { index }
            }
        })
    }

    /// ∂(x′, y′)/∂P and ∂(x′, y′)/∂k_i at P (which [`Self::distort`] accepted).
    #[inline]
    pub fn jacobian(&self, p: &Vector3<f64>) -> (Matrix2x3<f64>, [Vector2<f64>; 4]) {
        distort_point_jacobian(&self.k, p)
    }
}

/// θ with θ_d(θ) = `target` on [0, `max_theta`]: Newton's method kept inside a shrinking
/// bracket (bisection when a step leaves it), to the limit of f64. `None` beyond the field.
pub(crate) fn invert_theta_d(k: &[f64; 4], max_theta: f64, target: f64) -> Option<f64> {
    if target.is_nan() || target < 0.0 {
        return None;
    }
    if target == 0.0 {
        return Some(0.0);
    }
    let top = theta_d(k, max_theta);
    if target > top {
        return None;
    }
    let (mut lo, mut hi) = (0.0_f64, max_theta);
    let mut theta = target.min(max_theta);
    for _ in 0..200 {
        let f = theta_d(k, theta) - target;
        if f == 0.0 {
            return Some(theta);
        }
        if f < 0.0 {
            lo = theta;
        } else {
            hi = theta;
        }
        let slope = theta_d_slope(k, theta);
        let mut next = theta - f / slope;
        if !(next > lo && next < hi) {
            next = 0.5 * (lo + hi);
        }
        if next == theta || hi - lo <= f64::EPSILON * hi {
            return Some(next);
        }
        let step = (next - theta).abs();
        theta = next;
        if step <= 4.0 * f64::EPSILON * theta {
            // One more step takes a quadratically converging iterate to the limit of f64.
            let f = theta_d(k, theta) - target;
            let refined = theta - f / theta_d_slope(k, theta);
            return Some(if refined > lo && refined < hi {
                refined
            } else {
                theta
            });
        }
    }
    Some(theta)
}

/// `cv::fisheye::undistortPoints`' inversion with its default criteria, for a normalized
/// distorted point `pw` = ((u − cx)/fx, (v − cy)/fy): the undistorted normalized point and
/// whether OpenCV would return it (false where OpenCV returns its (−1e6, −1e6) sentinel).
pub(crate) fn undistort_opencv(k: &[f64; 4], pw: Vector2<f64>) -> (Vector2<f64>, bool) {
    let half_pi = std::f64::consts::FRAC_PI_2;
    let theta_d = (pw.x * pw.x + pw.y * pw.y).sqrt().clamp(-half_pi, half_pi);
    let mut theta = theta_d;
    let mut converged = false;
    let mut scale = 0.0;
    if theta_d.abs() > OPENCV_FISHEYE_EPS {
        for _ in 0..OPENCV_FISHEYE_ITERATIONS {
            let t2 = theta * theta;
            let t4 = t2 * t2;
            let t6 = t4 * t2;
            let t8 = t6 * t2;
            let (a, b, c, d) = (k[0] * t2, k[1] * t4, k[2] * t6, k[3] * t8);
            let fix = (theta * (1.0 + a + b + c + d) - theta_d)
                / (1.0 + 3.0 * a + 5.0 * b + 7.0 * c + 9.0 * d);
            theta -= fix;
            if fix.abs() < OPENCV_FISHEYE_EPS {
                converged = true;
                break;
            }
        }
        scale = theta.tan() / theta_d;
    } else {
        converged = true;
    }
    let flipped = (theta_d < 0.0 && theta > 0.0) || (theta_d > 0.0 && theta < 0.0);
    let out = Vector2::new(pw.x * scale, pw.y * scale);
    let ok = converged && !flipped && out.x.is_finite() && out.y.is_finite();
    (if ok { out } else { pw }, ok)
}

/// Accurate inversion of a normalized distorted point `pw` (skew already removed): the
/// undistorted normalized point (X/Z, Y/Z) and whether it exists (false beyond the field or
/// at 90° and more from the axis, where no pinhole coordinate exists; `pw` is then returned).
pub(crate) fn undistort_accurate(
    k: &[f64; 4],
    max_theta: f64,
    pw: Vector2<f64>,
) -> (Vector2<f64>, bool) {
    let theta_d = pw.norm();
    if theta_d == 0.0 {
        return (Vector2::zeros(), true);
    }
    match invert_theta_d(k, max_theta, theta_d) {
        Some(theta) if theta < std::f64::consts::FRAC_PI_2 => {
            let s = theta.tan() / theta_d;
            (pw * s, true)
        }
        _ => (pw, false),
    }
}

/// The unit ray (camera frame) that a fisheye camera images at `pixel`, valid at any angle
/// within the model's field, beyond 90° included (where [`undistort_points`] has no pinhole
/// coordinate to return).
///
/// Errors: the standard model ([`CameraError::FisheyeUnsupported`]), a non-finite pixel, or a
/// pixel beyond the lens's field ([`CameraError::BadParameter`]).
///
/// [`undistort_points`]: super::undistort_points
pub fn ray_from_pixel(
    model: &CameraModel,
    pixel: Vector2<f64>,
) -> Result<Vector3<f64>, CameraError> {
    let k = model
        .distortion
        .fisheye_coeffs()
        .ok_or(CameraError::FisheyeUnsupported {
            what: "fisheye::ray_from_pixel",
        })?;
    if !(pixel.x.is_finite() && pixel.y.is_finite()) {
        return Err(CameraError::NotFinite {
            name: "pixel".to_string(),
            value: if pixel.x.is_finite() {
                pixel.y
            } else {
                pixel.x
            },
        });
    }
    let pw = model.intrinsics.normalized_from_pixel(pixel);
    let theta_d = pw.norm();
    if theta_d == 0.0 {
        return Ok(Vector3::new(0.0, 0.0, 1.0));
    }
    let theta = invert_theta_d(&k, model.distortion.fisheye_max_theta(), theta_d).ok_or(
        CameraError::BadParameter {
            name: "pixel radius (normalized)",
            value: theta_d,
            requirement: "within the fisheye lens's field (theta_d below its largest value)",
        },
    )?;
    let (s, c) = theta.sin_cos();
    Ok(Vector3::new(s * pw.x / theta_d, s * pw.y / theta_d, c))
}

/// OpenCV's `cv::fisheye::estimateNewCameraMatrixForUndistortRectify(K, D, size, R, balance,
/// new_size, fov_scale)`: a pinhole camera for undistorted views of `image_size` images.
///
/// The four edge midpoints are undistorted (with `mode`; OpenCV's is
/// [`UndistortMode::OpenCvParity`]), and the focal length is chosen between keeping all four in
/// view (`balance` = 1) and filling the view (`balance` = 0), divided by `fov_scale` (> 1 zooms
/// out; ≤ 0 is ignored, as OpenCV does). `balance` is clamped to [0, 1].
///
/// Errors: the standard model, non-finite arguments, and a midpoint that does not undistort
/// (beyond 90° or beyond the lens's field). There OpenCV returns NaN (every midpoint is its
/// sentinel) or a meaningless matrix (a sentinel, a mirrored root past 90° or a clamped θ_d
/// averaged in); in parity mode a midpoint counts as undistorted when OpenCV's answer
/// reprojects to it within [`PARITY_CONVERGED_PX`], as `converged` in
/// [`undistort_points`](super::undistort_points).
pub fn estimate_new_camera_matrix(
    model: &CameraModel,
    image_size: ImageSize,
    rectification: Option<&Matrix3<f64>>,
    balance: f64,
    new_size: Option<ImageSize>,
    fov_scale: f64,
    mode: UndistortMode,
) -> Result<Intrinsics, CameraError> {
    let k = model
        .distortion
        .fisheye_coeffs()
        .ok_or(CameraError::FisheyeUnsupported {
            what: "estimate_new_camera_matrix",
        })?;
    for (name, v) in [("balance", balance), ("fov_scale", fov_scale)] {
        if !v.is_finite() {
            return Err(CameraError::BadParameter {
                name,
                value: v,
                requirement: "finite",
            });
        }
    }
    let r = rectification.copied().unwrap_or_else(Matrix3::identity);
    if let Some(&bad) = r.iter().find(|v| !v.is_finite()) {
        return Err(CameraError::NotFinite {
            name: "rectification R".to_string(),
            value: bad,
        });
    }
    let (w, h) = (image_size.width, image_size.height);
    let intr = &model.intrinsics;
    let max_theta = model.distortion.fisheye_max_theta();
    // Integer halves; the right and bottom midpoints sit at w and h (OpenCV's choice).
    let mids = [
        (f64::from(w / 2), 0.0),
        (f64::from(w), f64::from(h / 2)),
        (f64::from(w / 2), f64::from(h)),
        (0.0, f64::from(h / 2)),
    ];
    let mut pts = [Vector2::zeros(); 4];
    for (i, &(u, v)) in mids.iter().enumerate() {
        let (pu, ok) = match mode {
            UndistortMode::OpenCvParity => {
                let pw = Vector2::new((u - intr.cx) / intr.fx, (v - intr.cy) / intr.fy);
                let (pu, ok) = undistort_opencv(&k, pw);
                // OpenCV's answer is a solution only where the model takes it back to the
                // midpoint: not where θ_d was clamped to π/2 or the root lies past 90° (it
                // comes back mirrored, e.g. the side midpoints of a T265), which OpenCV
                // averages into a meaningless matrix.
                let back = distort_normalized(&k, max_theta, pu);
                let miss = ((back.x - pw.x) * intr.fx).hypot((back.y - pw.y) * intr.fy);
                (pu, ok && miss <= PARITY_CONVERGED_PX)
            }
            UndistortMode::Accurate { .. } => undistort_accurate(
                &k,
                max_theta,
                intr.normalized_from_pixel(Vector2::new(u, v)),
            ),
        };
        if !ok {
            return Err(CameraError::BadParameter {
                name: "image edge midpoint (pixels from the left or top)",
                value: if i % 2 == 0 { u } else { v },
                requirement: "undistortable: less than 90 degrees from the axis and within the lens's field (the view cannot be rectified to a pinhole camera otherwise)",
            });
        }
        let q = r * Vector3::new(pu.x, pu.y, 1.0);
        pts[i] = Vector2::new(q.x / q.z, q.y / q.z);
    }
    let aspect = intr.fx / intr.fy;
    for p in &mut pts {
        p.y *= aspect;
    }
    let centre = (pts[0] + pts[1] + pts[2] + pts[3]) / 4.0;
    let (mut min_x, mut max_x, mut min_y, mut max_y) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for p in &pts {
        min_x = min_x.min(p.x);
        max_x = max_x.max(p.x);
        min_y = min_y.min(p.y);
        max_y = max_y.max(p.y);
    }
    let half_w = f64::from(w) * 0.5;
    let half_h = aspect * f64::from(h) * 0.5;
    let fs = [
        half_w / (centre.x - min_x),
        half_w / (max_x - centre.x),
        half_h / (centre.y - min_y),
        half_h / (max_y - centre.y),
    ];
    let f_min = fs.iter().copied().fold(f64::INFINITY, f64::min);
    let f_max = fs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let balance = balance.clamp(0.0, 1.0);
    let mut f = balance * f_min + (1.0 - balance) * f_max;
    if fov_scale > 0.0 {
        f /= fov_scale;
    }
    let mut c = Vector2::new(half_w, half_h) - centre * f;
    let mut fx = f;
    let mut fy = f / aspect;
    c.y /= aspect;
    if let Some(ns) = new_size {
        let sx = f64::from(ns.width) / f64::from(w);
        let sy = f64::from(ns.height) / f64::from(h);
        fx *= sx;
        fy *= sy;
        c.x *= sx;
        c.y *= sy;
    }
    if !(fx.is_finite()
        && fy.is_finite()
        && fx > 0.0
        && fy > 0.0
        && c.x.is_finite()
        && c.y.is_finite())
    {
        return Err(CameraError::DegenerateNewCamera {
            fx,
            fy,
            cx: c.x,
            cy: c.y,
        });
    }
    Intrinsics::new(fx, fy, c.x, c.y, 0.0)
}

/// ∂pixel/∂(x′, y′) for intrinsics with skew.
#[inline]
pub(crate) fn pixel_jacobian(fx: f64, fy: f64, skew: f64) -> Matrix2<f64> {
    Matrix2::new(fx, skew, 0.0, fy)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::{Distortion, Projector};
    use proptest::prelude::*;

    const K: [f64; 4] = [-0.013, 0.021, -0.009, 0.0012];

    fn camera(k: [f64; 4]) -> Result<CameraModel, CameraError> {
        CameraModel::new(
            Intrinsics::new(285.0, 286.5, 424.3, 398.1, 0.0)?,
            Distortion::fisheye(k)?,
        )
    }

    #[test]
    fn zero_coefficients_are_equidistant() -> Result<(), CameraError> {
        let m = camera([0.0; 4])?;
        let proj = Projector::new(&m, &Vector3::zeros(), &Vector3::zeros())?;
        // 60° off axis along x: r = f θ.
        let theta = 60f64.to_radians();
        let p = proj.project(0, &Vector3::new(theta.sin(), 0.0, theta.cos()))?;
        assert!((p.x - (424.3 + 285.0 * theta)).abs() < 1e-9, "{p}");
        assert!((p.y - 398.1).abs() < 1e-12);
        Ok(())
    }

    #[test]
    fn beyond_ninety_degrees_projects_outwards_not_mirrored() -> Result<(), CameraError> {
        let m = camera([0.0; 4])?;
        let proj = Projector::new(&m, &Vector3::zeros(), &Vector3::zeros())?;
        let theta = 100f64.to_radians();
        let p = proj.project(0, &Vector3::new(theta.sin(), 0.0, theta.cos()))?;
        assert!((p.x - (424.3 + 285.0 * theta)).abs() < 1e-9, "{p}");
        let ray = ray_from_pixel(&m, p)?;
        assert!((ray - Vector3::new(theta.sin(), 0.0, theta.cos())).norm() < 1e-12);
        Ok(())
    }

    #[test]
    fn a_turning_polynomial_has_a_field_limit() -> Result<(), CameraError> {
        // k1 = -0.5: θ_d′ = 1 - 1.5 θ² is zero at θ = 0.8165 rad.
        let d = Distortion::fisheye([-0.5, 0.0, 0.0, 0.0])?;
        assert!((d.fisheye_max_theta() - (1.0f64 / 1.5).sqrt()).abs() < 1e-12);
        let m = CameraModel::new(Intrinsics::new(300.0, 300.0, 320.0, 240.0, 0.0)?, d)?;
        let proj = Projector::new(&m, &Vector3::zeros(), &Vector3::zeros())?;
        let err = proj
            .project(3, &Vector3::new(1.2f64.sin(), 0.0, 1.2f64.cos()))
            .unwrap_err();
        assert!(
            matches!(err, CameraError::PointOutsideField { index: 3, .. }),
            "{err}"
        );
        assert!(
            err.to_string()
                .contains("outside the fisheye model's field"),
            "{err}"
        );
        // A pixel beyond the largest θ_d does not undistort, and nothing is NaN.
        let far = Vector2::new(320.0 + 300.0 * 0.7, 240.0);
        assert!(ray_from_pixel(&m, far).is_err());
        let (pu, ok) = undistort_accurate(
            &[-0.5, 0.0, 0.0, 0.0],
            d.fisheye_max_theta(),
            Vector2::new(0.7, 0.0),
        );
        assert!(!ok && pu.x.is_finite());
        Ok(())
    }

    #[test]
    fn coefficients_that_turn_near_the_axis_are_rejected() {
        let err = Distortion::fisheye([-20.0, 0.0, 0.0, 0.0]).unwrap_err();
        assert!(
            matches!(err, CameraError::FisheyeNotMonotonic { .. }),
            "{err}"
        );
        let err = Distortion::fisheye([0.1, f64::NAN, 0.0, 0.0]).unwrap_err();
        assert!(err.to_string().contains("k2"), "{err}");
    }

    #[test]
    fn standard_model_is_not_a_fisheye() -> Result<(), CameraError> {
        let m = CameraModel::new(
            Intrinsics::new(300.0, 300.0, 320.0, 240.0, 0.0)?,
            Distortion::from_coeffs(&[0.1, 0.0, 0.0, 0.0])?,
        )?;
        assert!(matches!(
            ray_from_pixel(&m, Vector2::new(1.0, 2.0)),
            Err(CameraError::FisheyeUnsupported { .. })
        ));
        assert!(!Distortion::fisheye([0.0; 4])?.is_identity());
        Ok(())
    }

    #[test]
    fn new_camera_matrix_refuses_midpoints_past_ninety_degrees() -> Result<(), CameraError> {
        // A T265: the side midpoints of 848x800 are ~95° off axis. OpenCV's Newton returns
        // them mirrored and builds f = 154 with the principal point above the image.
        let m = CameraModel::new(
            Intrinsics::new(285.72, 286.83, 424.86, 399.51, 0.0)?,
            Distortion::fisheye([-0.00403, 0.03961, -0.03774, 0.00618])?,
        )?;
        let size = ImageSize::new(848, 800)?;
        for mode in [UndistortMode::OpenCvParity, UndistortMode::accurate()] {
            let got = estimate_new_camera_matrix(&m, size, None, 0.0, None, 1.0, mode);
            assert!(
                matches!(got, Err(CameraError::BadParameter { .. })),
                "{mode:?}: {got:?}"
            );
        }
        // Cropped to 640x480 around the centre, every midpoint is inside 90°.
        let m = CameraModel::new(
            Intrinsics::new(285.72, 286.83, 320.0, 240.0, 0.0)?,
            m.distortion,
        )?;
        let size = ImageSize::new(640, 480)?;
        let a = estimate_new_camera_matrix(
            &m,
            size,
            None,
            0.5,
            None,
            1.0,
            UndistortMode::OpenCvParity,
        )?;
        let b =
            estimate_new_camera_matrix(&m, size, None, 0.5, None, 1.0, UndistortMode::accurate())?;
        assert!((a.fx - b.fx).abs() < 1e-6 * b.fx, "{a:?} {b:?}");
        Ok(())
    }

    #[test]
    fn opencv_inversion_matches_accurate_on_a_mild_lens() {
        for r in [1e-9, 0.01, 0.3, 0.9, 1.3] {
            let pw = Vector2::new(r * 0.6, -r * 0.8);
            let (a, ok_a) = undistort_opencv(&K, pw);
            let (b, ok_b) = undistort_accurate(&K, max_theta(&K), pw);
            assert!(ok_a && ok_b, "{r}");
            assert!((a - b).norm() <= 1e-7 * (1.0 + b.norm()), "{r}: {a} {b}");
        }
    }

    proptest! {
        #![proptest_config(crate::test_seed::config(256))]

        #[test]
        fn jacobian_matches_central_differences(
            theta in 0.0f64..1.7, phi in -3.1f64..3.1, depth in 0.3f64..4.0,
            k1 in -0.05f64..0.05, k2 in -0.02f64..0.02,
        ) {
            let k = [k1, k2, 0.004, -0.001];
            let p = Vector3::new(theta.sin() * phi.cos(), theta.sin() * phi.sin(), theta.cos()) * depth;
            let (d, dk) = distort_point_jacobian(&k, &p);
            let mt = max_theta(&k);
            let h = 1e-6;
            for j in 0..3 {
                let mut a = p; a[j] += h;
                let mut b = p; b[j] -= h;
                let fd = (distort_point(&k, mt, &a).unwrap() - distort_point(&k, mt, &b).unwrap()) / (2.0 * h);
                prop_assert!((fd - d.column(j)).norm() < 1e-6, "P{}: {} vs {}", j, fd, d.column(j));
            }
            for (i, col) in dk.iter().enumerate() {
                let mut ka = k; ka[i] += h;
                let mut kb = k; kb[i] -= h;
                let fd = (distort_point(&ka, mt, &p).unwrap() - distort_point(&kb, mt, &p).unwrap()) / (2.0 * h);
                prop_assert!((fd - col).norm() < 1e-6, "k{}: {} vs {}", i + 1, fd, col);
            }
        }

        #[test]
        fn rays_round_trip_to_the_limit_of_f64(theta in 0.0f64..1.65, phi in -3.1f64..3.1) {
            let m = camera(K).unwrap();
            let ray = Vector3::new(theta.sin() * phi.cos(), theta.sin() * phi.sin(), theta.cos());
            let proj = Projector::new(&m, &Vector3::zeros(), &Vector3::zeros()).unwrap();
            let px = proj.project(0, &ray).unwrap();
            let back = ray_from_pixel(&m, px).unwrap();
            prop_assert!((back - ray).norm() < 1e-12, "{} vs {}", back, ray);
        }
    }
}
