//! Point undistortion: distorted pixels back to ideal normalized coordinates (OpenCV's
//! `undistortPoints`).
//!
//! Two modes:
//! - [`UndistortMode::OpenCvParity`] reproduces `cv2.undistortPoints(src, K, D, R, P)` with its
//!   default criteria (`MAX_ITER`, 5): the inverse tilt, then five fixed-point iterations
//!   x ← (x₀ − Δ(x))·icdist(x), with OpenCV's guard that returns the plain normalized point
//!   when icdist < 0. Arithmetic follows OpenCV's expression order (`1/fx` multiplied, Horner
//!   form of the radial ratio, OpenCV's analytic inverse tilt matrix rather than
//!   [`Distortion::tilt`](super::Distortion::tilt)'s numeric one, `P·R` summed left to right),
//!   and the cross-check finds every one of 40 128 points bit-identical to OpenCV 4.14. Like
//!   OpenCV it ignores the skew of K. Five iterations are not enough at strong distortion:
//!   against ground truth OpenCV (and so this mode) is off by up to 37 px at k1 = -0.4.
//! - [`UndistortMode::Accurate`] solves K·distort(x) = pixel with damped Newton steps on the
//!   analytic Jacobian of the distortion map, until the reprojection of the answer is within
//!   `tolerance_px` of the input pixel, then one more full step (kept if no worse), which
//!   takes a converged point to the limit of f64. It uses the full model, skew included.
//!
//! A fisheye camera ([`LensModel::Fisheye`](super::LensModel)) is inverted as
//! `cv::fisheye::undistortPoints`: parity mode is OpenCV's Newton iteration on θ with its
//! default criteria (10 steps, 1e-8), and a point where OpenCV returns its (−1e6, −1e6)
//! sentinel comes back with `converged = false`; accurate mode solves θ_d(θ) = ‖pw‖ to the
//! limit of f64 within the lens's field. A pixel 90° or more from the axis has no pinhole
//! coordinate (`converged = false`; [`fisheye::ray_from_pixel`] gives its ray).
//!
//! Every point comes back with its reprojection residual (pixels) and a `converged` flag; the
//! coordinates are never NaN. A point where the model cannot be inverted (outside the fold of
//! a strong barrel polynomial, on a pole of the rational model) is reported with
//! `converged = false` and the last finite estimate.

use super::fisheye;
use super::model::{coeff, CameraModel, MAX_DISTORTION_COEFFS};
use super::CameraError;
use crate::schedule::Execution;
use nalgebra::{Matrix3, Vector2};
use rayon::prelude::*;

/// OpenCV's `cv::undistortPoints` default iteration count (`TermCriteria(MAX_ITER, 5, 0.01)`).
pub const OPENCV_ITERATIONS: usize = 5;

/// Reprojection residual (pixels) below which a parity-mode point counts as converged. It is
/// the epsilon of OpenCV's default criteria, which OpenCV itself never tests (`MAX_ITER` only).
pub const PARITY_CONVERGED_PX: f64 = 0.01;

/// How to invert the distortion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum UndistortMode {
    /// Exactly `cv2.undistortPoints` with default criteria: five fixed-point iterations.
    /// `converged` is true when the residual is at most [`PARITY_CONVERGED_PX`].
    OpenCvParity,
    /// Newton iteration to a reprojection residual of at most `tolerance_px`, then one more
    /// step.
    Accurate {
        /// Upper bound on Newton steps (each one evaluation of the model and its Jacobian);
        /// at least 1.
        max_iterations: u32,
        /// Converged when the reprojected point is this close to the input pixel (pixels);
        /// finite and positive.
        tolerance_px: f64,
    },
}

impl UndistortMode {
    /// Accurate mode with settings that reach the inverse within 1e-9 px on any invertible
    /// point of a realistic camera (typically in 3 to 6 steps), then to the limit of f64 with
    /// one more.
    pub const fn accurate() -> Self {
        UndistortMode::Accurate {
            max_iterations: 30,
            tolerance_px: 1e-9,
        }
    }

    fn validate(&self) -> Result<(), CameraError> {
        if let UndistortMode::Accurate {
            max_iterations,
            tolerance_px,
        } = *self
        {
            if max_iterations == 0 {
                return Err(CameraError::BadParameter {
                    name: "max_iterations",
                    value: 0.0,
                    requirement: "at least 1",
                });
            }
            if !(tolerance_px.is_finite() && tolerance_px > 0.0) {
                return Err(CameraError::BadParameter {
                    name: "tolerance_px",
                    value: tolerance_px,
                    requirement: "finite and positive (pixels)",
                });
            }
        }
        Ok(())
    }
}

/// Where undistorted points are expressed, as OpenCV's `R` and `P` arguments.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct OutputFrame {
    /// Rectification rotation R applied to the ideal normalized ray (OpenCV's `R`); `None` is
    /// the identity.
    pub rectification: Option<Matrix3<f64>>,
    /// New camera matrix (the first three columns of OpenCV's `P`, pixels); `None` keeps
    /// normalized coordinates.
    pub new_camera: Option<Matrix3<f64>>,
}

impl OutputFrame {
    /// Normalized coordinates (no R, no P).
    pub fn normalized() -> Self {
        Self::default()
    }

    /// Pixels of a new camera matrix `p` (OpenCV's `P`).
    pub fn pixels(p: Matrix3<f64>) -> Self {
        Self {
            rectification: None,
            new_camera: Some(p),
        }
    }

    /// The 3x3 map OpenCV applies after undistortion (`P·R`, `P`, `R`), or `None` when there is
    /// none. Products are summed left to right as OpenCV's 3x3 `gemm` does.
    fn matrix(&self) -> Option<Matrix3<f64>> {
        match (self.new_camera, self.rectification) {
            (None, None) => None,
            (p, r) => Some(matmul3(
                &p.unwrap_or_else(Matrix3::identity),
                &r.unwrap_or_else(Matrix3::identity),
            )),
        }
    }
}

/// One undistorted point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UndistortedPoint {
    /// The ideal normalized coordinates (X/Z, Y/Z) in the camera frame, before R and P.
    pub normalized: Vector2<f64>,
    /// The point in the requested [`OutputFrame`] (what OpenCV returns as `dst`): equal to
    /// `normalized` without R and P, pixels of P with P. When the frame maps the point to
    /// infinity it is left equal to `normalized` and `converged` is false.
    pub output: Vector2<f64>,
    /// Distance (pixels) between the input pixel and the forward model applied to
    /// `normalized` (`CameraModel::pixel_from_normalized`, skew included).
    pub residual_px: f64,
    /// True when the residual met the mode's tolerance, the model is locally invertible
    /// there (positive Jacobian determinant, accurate mode) and `output` is finite.
    pub converged: bool,
}

/// Undistorts pixels to normalized coordinates (OpenCV's `undistortPoints(src, K, D)`).
///
/// Errors: a non-finite input pixel ([`CameraError::NotFinite`]) or invalid accurate-mode
/// settings ([`CameraError::BadParameter`]).
pub fn undistort_points(
    model: &CameraModel,
    pixels: &[Vector2<f64>],
    mode: UndistortMode,
) -> Result<Vec<UndistortedPoint>, CameraError> {
    undistort_points_to(model, pixels, mode, &OutputFrame::normalized())
}

/// Undistorts pixels into an [`OutputFrame`] (OpenCV's `undistortPoints(src, K, D, R, P)`).
pub fn undistort_points_to(
    model: &CameraModel,
    pixels: &[Vector2<f64>],
    mode: UndistortMode,
    frame: &OutputFrame,
) -> Result<Vec<UndistortedPoint>, CameraError> {
    mode.validate()?;
    for (i, &p) in pixels.iter().enumerate() {
        check_pixel(i, p)?;
    }
    for (name, m) in [
        ("rectification R", frame.rectification),
        ("new camera matrix P", frame.new_camera),
    ] {
        if let Some(bad) = m.and_then(|m| m.iter().copied().find(|v| !v.is_finite())) {
            return Err(CameraError::NotFinite {
                name: name.to_string(),
                value: bad,
            });
        }
    }
    let solver = Solver::new(model, mode, frame);
    let out = if Execution::current().parallel_points(pixels.len()) {
        pixels.par_iter().map(|&p| solver.point(p)).collect()
    } else {
        pixels.iter().map(|&p| solver.point(p)).collect()
    };
    Ok(out)
}

/// Undistorts one pixel to normalized coordinates; see [`undistort_points`].
pub fn undistort_point(
    model: &CameraModel,
    pixel: Vector2<f64>,
    mode: UndistortMode,
) -> Result<UndistortedPoint, CameraError> {
    mode.validate()?;
    check_pixel(0, pixel)?;
    Ok(Solver::new(model, mode, &OutputFrame::normalized()).point(pixel))
}

/// Rejects a non-finite input pixel, naming its index.
fn check_pixel(index: usize, p: Vector2<f64>) -> Result<(), CameraError> {
    if p.x.is_finite() && p.y.is_finite() {
        return Ok(());
    }
    Err(CameraError::NotFinite {
        name: format!("pixel {index}"),
        value: if p.x.is_finite() { p.y } else { p.x },
    })
}

/// Precomputed per-batch state.
struct Solver<'a> {
    model: &'a CameraModel,
    mode: UndistortMode,
    k: [f64; MAX_DISTORTION_COEFFS],
    have_coeffs: bool,
    /// OpenCV's analytic inverse tilt matrix (parity mode), `None` when τ = 0.
    inv_tilt_opencv: Option<Matrix3<f64>>,
    frame: Option<Matrix3<f64>>,
}

impl<'a> Solver<'a> {
    fn new(model: &'a CameraModel, mode: UndistortMode, frame: &OutputFrame) -> Self {
        let k = *model.distortion.all_coeffs();
        let (tx, ty) = (k[coeff::TAU_X], k[coeff::TAU_Y]);
        Self {
            model,
            mode,
            k,
            have_coeffs: !model.distortion.coeffs().is_empty(),
            inv_tilt_opencv: (tx != 0.0 || ty != 0.0).then(|| opencv_inverse_tilt(tx, ty)),
            frame: frame.matrix(),
        }
    }

    fn point(&self, pixel: Vector2<f64>) -> UndistortedPoint {
        let (normalized, ok) = match (self.model.distortion.fisheye_coeffs(), self.mode) {
            (Some(k), UndistortMode::OpenCvParity) => {
                let intr = &self.model.intrinsics;
                fisheye::undistort_opencv(
                    &k,
                    Vector2::new((pixel.x - intr.cx) / intr.fx, (pixel.y - intr.cy) / intr.fy),
                )
            }
            (Some(k), UndistortMode::Accurate { .. }) => fisheye::undistort_accurate(
                &k,
                self.model.distortion.fisheye_max_theta(),
                self.model.intrinsics.normalized_from_pixel(pixel),
            ),
            (None, _) => self.standard(pixel),
        };
        self.finish(pixel, normalized, ok)
    }

    /// The standard model's inversion of one pixel.
    fn standard(&self, pixel: Vector2<f64>) -> (Vector2<f64>, bool) {
        match self.mode {
            UndistortMode::OpenCvParity => self.parity(pixel),
            UndistortMode::Accurate {
                max_iterations,
                tolerance_px,
            } => self.accurate(pixel, max_iterations, tolerance_px),
        }
    }

    /// Residual, convergence and output frame of an inverted point.
    fn finish(&self, pixel: Vector2<f64>, normalized: Vector2<f64>, ok: bool) -> UndistortedPoint {
        let residual_px = self.residual_px(normalized, pixel);
        let mut converged = ok
            && match self.mode {
                UndistortMode::OpenCvParity => residual_px <= PARITY_CONVERGED_PX,
                UndistortMode::Accurate { tolerance_px, .. } => residual_px <= tolerance_px,
            };
        let output = match &self.frame {
            None => normalized,
            Some(rr) => {
                let (x, y) = (normalized.x, normalized.y);
                let xx = rr[(0, 0)] * x + rr[(0, 1)] * y + rr[(0, 2)];
                let yy = rr[(1, 0)] * x + rr[(1, 1)] * y + rr[(1, 2)];
                let ww = 1.0 / (rr[(2, 0)] * x + rr[(2, 1)] * y + rr[(2, 2)]);
                let o = Vector2::new(xx * ww, yy * ww);
                if o.x.is_finite() && o.y.is_finite() {
                    o
                } else {
                    converged = false;
                    normalized
                }
            }
        };
        UndistortedPoint {
            normalized,
            output,
            residual_px: if residual_px.is_finite() {
                residual_px
            } else {
                f64::MAX
            },
            converged,
        }
    }

    fn residual_px(&self, normalized: Vector2<f64>, pixel: Vector2<f64>) -> f64 {
        (self.model.pixel_from_normalized(normalized) - pixel).norm()
    }

    /// OpenCV's `undistortPointsInternal` loop for one point with `MAX_ITER` 5, in OpenCV's
    /// expression order. Returns the point and false when an iterate stopped being finite
    /// (OpenCV would return NaN or infinity) or the icdist < 0 guard fired.
    fn parity(&self, pixel: Vector2<f64>) -> (Vector2<f64>, bool) {
        let k = &self.k;
        let intr = &self.model.intrinsics;
        let (u, v) = (pixel.x, pixel.y);
        let ifx = 1.0 / intr.fx;
        let ify = 1.0 / intr.fy;
        let plain = Vector2::new((u - intr.cx) * ifx, (v - intr.cy) * ify);
        if !self.have_coeffs {
            return (plain, true);
        }
        let (x0, y0) = match &self.inv_tilt_opencv {
            None => (plain.x, plain.y),
            Some(m) => {
                let (px, py) = (plain.x, plain.y);
                let vx = m[(0, 0)] * px + m[(0, 1)] * py + m[(0, 2)];
                let vy = m[(1, 0)] * px + m[(1, 1)] * py + m[(1, 2)];
                let vz = m[(2, 0)] * px + m[(2, 1)] * py + m[(2, 2)];
                let inv_proj = if vz != 0.0 { 1.0 / vz } else { 1.0 };
                (inv_proj * vx, inv_proj * vy)
            }
        };
        if !(x0.is_finite() && y0.is_finite()) {
            return (plain, false);
        }
        let (mut x, mut y) = (x0, y0);
        for _ in 0..OPENCV_ITERATIONS {
            let r2 = x * x + y * y;
            let icdist = (1.0 + ((k[7] * r2 + k[6]) * r2 + k[5]) * r2)
                / (1.0 + ((k[4] * r2 + k[1]) * r2 + k[0]) * r2);
            if icdist < 0.0 {
                // OpenCV's regression_14583 guard: the plain normalized point, tilt not undone.
                return (plain, false);
            }
            let dx = 2.0 * k[2] * x * y + k[3] * (r2 + 2.0 * x * x) + k[8] * r2 + k[9] * r2 * r2;
            let dy = k[2] * (r2 + 2.0 * y * y) + 2.0 * k[3] * x * y + k[10] * r2 + k[11] * r2 * r2;
            let nx = (x0 - dx) * icdist;
            let ny = (y0 - dy) * icdist;
            if !(nx.is_finite() && ny.is_finite()) {
                return (Vector2::new(x, y), false);
            }
            x = nx;
            y = ny;
        }
        (Vector2::new(x, y), true)
    }

    /// Damped Newton on distort(p) = t, where t is the target with the tilt undone. Returns
    /// the estimate and whether the solution is on an invertible branch (Jacobian
    /// determinant positive) with every iterate finite.
    fn accurate(
        &self,
        pixel: Vector2<f64>,
        max_iterations: u32,
        tol_px: f64,
    ) -> (Vector2<f64>, bool) {
        let intr = &self.model.intrinsics;
        let d = intr.normalized_from_pixel(pixel);
        let target = match self.model.distortion.tilt() {
            None => d,
            Some((_, inv)) => {
                let v = inv * nalgebra::Vector3::new(d.x, d.y, 1.0);
                if v.z == 0.0 {
                    return (d, false);
                }
                Vector2::new(v.x / v.z, v.y / v.z)
            }
        };
        if !self.have_coeffs || self.model.distortion.is_identity() {
            return (target, true);
        }
        let mut p = target;
        let Some(mut ev) = self.eval(p) else {
            return (d, false);
        };
        let mut res = self.eval_residual_px(&ev, pixel);
        if !res.is_finite() {
            return (p, false);
        }
        for _ in 0..max_iterations {
            if res <= tol_px {
                break;
            }
            let Some(step) = solve2(&ev.jacobian, target - ev.distorted) else {
                break;
            };
            let mut scale = 1.0;
            let mut accepted = false;
            for _ in 0..40 {
                let cand = p + step * scale;
                if let Some(cev) = self.eval(cand) {
                    let cres = self.eval_residual_px(&cev, pixel);
                    if cres.is_finite() && cres < res {
                        p = cand;
                        ev = cev;
                        res = cres;
                        accepted = true;
                        break;
                    }
                }
                scale *= 0.5;
            }
            if !accepted {
                break;
            }
        }
        if res <= tol_px {
            // Newton converges quadratically: one more full step from within the tolerance
            // lands at the limit of f64 (a 1e-9 px residual had left pose errors of 1e-8 rad
            // on foreshortened markers). Kept only if no worse.
            if let Some(step) = solve2(&ev.jacobian, target - ev.distorted) {
                if let Some(cev) = self.eval(p + step) {
                    if self.eval_residual_px(&cev, pixel) <= res {
                        p += step;
                        ev = cev;
                    }
                }
            }
        }
        let det =
            ev.jacobian[(0, 0)] * ev.jacobian[(1, 1)] - ev.jacobian[(0, 1)] * ev.jacobian[(1, 0)];
        (p, det > 0.0)
    }

    /// Reprojection residual (pixels) from an evaluation: tilt and K applied to its distorted
    /// point, so the model is not evaluated twice per Newton step.
    fn eval_residual_px(&self, ev: &Eval, pixel: Vector2<f64>) -> f64 {
        let d = match self.model.distortion.tilt() {
            None => ev.distorted,
            Some((m, _)) => {
                let v = m * nalgebra::Vector3::new(ev.distorted.x, ev.distorted.y, 1.0);
                let inv_z = if v.z != 0.0 { 1.0 / v.z } else { 1.0 };
                Vector2::new(v.x * inv_z, v.y * inv_z)
            }
        };
        (self.model.intrinsics.pixel_from_normalized(d) - pixel).norm()
    }

    /// Radial, tangential and thin-prism distortion (no tilt) of a normalized point and its
    /// Jacobian; `None` when not finite (a pole of the rational model).
    fn eval(&self, p: Vector2<f64>) -> Option<Eval> {
        let k = &self.k;
        let (x, y) = (p.x, p.y);
        let r2 = x * x + y * y;
        let r4 = r2 * r2;
        let r6 = r4 * r2;
        let num = 1.0 + k[coeff::K1] * r2 + k[coeff::K2] * r4 + k[coeff::K3] * r6;
        let den = 1.0 + k[coeff::K4] * r2 + k[coeff::K5] * r4 + k[coeff::K6] * r6;
        let dnum = k[coeff::K1] + 2.0 * k[coeff::K2] * r2 + 3.0 * k[coeff::K3] * r4;
        let dden = k[coeff::K4] + 2.0 * k[coeff::K5] * r2 + 3.0 * k[coeff::K6] * r4;
        let radial = num / den;
        // d(radial)/d(r²)
        let drad = (dnum * den - num * dden) / (den * den);
        let (p1, p2) = (k[coeff::P1], k[coeff::P2]);
        let (s1, s2, s3, s4) = (k[coeff::S1], k[coeff::S2], k[coeff::S3], k[coeff::S4]);
        let xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x) + s1 * r2 + s2 * r4;
        let yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y + s3 * r2 + s4 * r4;
        let j00 = radial
            + 2.0 * x * x * drad
            + 2.0 * p1 * y
            + 6.0 * p2 * x
            + 2.0 * s1 * x
            + 4.0 * s2 * r2 * x;
        let j01 =
            2.0 * x * y * drad + 2.0 * p1 * x + 2.0 * p2 * y + 2.0 * s1 * y + 4.0 * s2 * r2 * y;
        let j10 =
            2.0 * x * y * drad + 2.0 * p1 * x + 2.0 * p2 * y + 2.0 * s3 * x + 4.0 * s4 * r2 * x;
        let j11 = radial
            + 2.0 * y * y * drad
            + 6.0 * p1 * y
            + 2.0 * p2 * x
            + 2.0 * s3 * y
            + 4.0 * s4 * r2 * y;
        let all = [xd, yd, j00, j01, j10, j11];
        all.iter().all(|v| v.is_finite()).then(|| Eval {
            distorted: Vector2::new(xd, yd),
            jacobian: nalgebra::Matrix2::new(j00, j01, j10, j11),
        })
    }
}

/// The distortion map and its Jacobian at one point.
struct Eval {
    distorted: Vector2<f64>,
    jacobian: nalgebra::Matrix2<f64>,
}

/// Solves the 2x2 system `j · s = b`; `None` when singular or not finite.
fn solve2(j: &nalgebra::Matrix2<f64>, b: Vector2<f64>) -> Option<Vector2<f64>> {
    let det = j[(0, 0)] * j[(1, 1)] - j[(0, 1)] * j[(1, 0)];
    if det == 0.0 || !det.is_finite() {
        return None;
    }
    let s = Vector2::new(
        (j[(1, 1)] * b.x - j[(0, 1)] * b.y) / det,
        (j[(0, 0)] * b.y - j[(1, 0)] * b.x) / det,
    );
    (s.x.is_finite() && s.y.is_finite()).then_some(s)
}

/// 3x3 product with each entry summed left to right (`a₀b₀ + a₁b₁ + a₂b₂`), the order of
/// OpenCV's `Matx` and small-matrix `gemm`.
fn matmul3(a: &Matrix3<f64>, b: &Matrix3<f64>) -> Matrix3<f64> {
    Matrix3::from_fn(|i, j| a[(i, 0)] * b[(0, j)] + a[(i, 1)] * b[(1, j)] + a[(i, 2)] * b[(2, j)])
}

/// OpenCV's analytic inverse of the tilt matrix (`computeTiltProjectionMatrix`'s `invMatTilt`):
/// Rᵀ · [[1/R₂₂, 0, R₀₂/R₂₂], [0, 1/R₂₂, R₁₂/R₂₂], [0, 0, 1]] with R = R_y(τy)·R_x(τx).
fn opencv_inverse_tilt(tau_x: f64, tau_y: f64) -> Matrix3<f64> {
    let (s_x, c_x) = (tau_x.sin(), tau_x.cos());
    let (s_y, c_y) = (tau_y.sin(), tau_y.cos());
    let rot_x = Matrix3::new(1.0, 0.0, 0.0, 0.0, c_x, s_x, 0.0, -s_x, c_x);
    let rot_y = Matrix3::new(c_y, 0.0, -s_y, 0.0, 1.0, 0.0, s_y, 0.0, c_y);
    let r = matmul3(&rot_y, &rot_x);
    let inv = 1.0 / r[(2, 2)];
    let inv_proj_z = Matrix3::new(
        inv,
        0.0,
        inv * r[(0, 2)],
        0.0,
        inv,
        inv * r[(1, 2)],
        0.0,
        0.0,
        1.0,
    );
    matmul3(&r.transpose(), &inv_proj_z)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::{Distortion, Intrinsics};
    use proptest::prelude::*;

    fn camera(coeffs: &[f64]) -> CameraModel {
        CameraModel::new(
            Intrinsics::new(800.0, 790.0, 320.0, 240.0, 0.0).unwrap(),
            Distortion::from_coeffs(coeffs).unwrap(),
        )
        .unwrap()
    }

    fn truth_error_px(model: &CameraModel, got: Vector2<f64>, truth: Vector2<f64>) -> f64 {
        let i = &model.intrinsics;
        let d = got - truth;
        (d.x * i.fx).hypot(d.y * i.fy)
    }

    #[test]
    fn no_distortion_is_the_inverse_camera_matrix() {
        let m = camera(&[]);
        let px = Vector2::new(100.0, 50.0);
        for mode in [UndistortMode::OpenCvParity, UndistortMode::accurate()] {
            let u = undistort_point(&m, px, mode).unwrap();
            assert!((u.normalized - m.intrinsics.normalized_from_pixel(px)).norm() < 1e-15);
            assert!(u.converged && u.residual_px < 1e-12);
        }
    }

    #[test]
    fn accurate_beats_parity_at_strong_barrel() {
        let m = camera(&[-0.4, 0.15, 0.001, -0.0005, -0.02]);
        let truth = Vector2::new(-0.5, 0.38);
        let px = m.pixel_from_normalized(truth);
        let par = undistort_point(&m, px, UndistortMode::OpenCvParity).unwrap();
        let acc = undistort_point(&m, px, UndistortMode::accurate()).unwrap();
        let e_par = truth_error_px(&m, par.normalized, truth);
        let e_acc = truth_error_px(&m, acc.normalized, truth);
        assert!(acc.converged, "{acc:?}");
        assert!(e_acc < 1e-6, "accurate error {e_acc} px");
        assert!(
            e_par > 10.0 * e_acc,
            "parity {e_par} px vs accurate {e_acc} px"
        );
    }

    #[test]
    fn beyond_the_fold_is_reported_not_nan() {
        // r_d = r (1 - 0.4 r²) peaks at 0.61: a distorted radius of 0.9 has no inverse.
        let m = camera(&[-0.4, 0.0, 0.0, 0.0]);
        let px = m.intrinsics.pixel_from_normalized(Vector2::new(0.9, 0.0));
        for mode in [UndistortMode::OpenCvParity, UndistortMode::accurate()] {
            let u = undistort_point(&m, px, mode).unwrap();
            assert!(!u.converged, "{mode:?}: {u:?}");
            assert!(u.normalized.iter().all(|v| v.is_finite()));
            assert!(u.residual_px.is_finite());
        }
    }

    #[test]
    fn rational_pole_gives_finite_output() {
        // Denominator 1 + k4 r² vanishes at r² = 0.5.
        let m = camera(&[0.0, 0.0, 0.0, 0.0, 0.0, -2.0, 0.0, 0.0]);
        let px = m
            .intrinsics
            .pixel_from_normalized(Vector2::new(std::f64::consts::FRAC_1_SQRT_2, 0.0));
        for mode in [UndistortMode::OpenCvParity, UndistortMode::accurate()] {
            let u = undistort_point(&m, px, mode).unwrap();
            assert!(
                u.normalized.iter().all(|v| v.is_finite()),
                "{mode:?}: {u:?}"
            );
            assert!(u.output.iter().all(|v| v.is_finite()));
        }
    }

    #[test]
    fn nan_pixel_is_an_error() {
        let m = camera(&[0.1, 0.0, 0.0, 0.0]);
        let err = undistort_points(
            &m,
            &[Vector2::new(1.0, f64::NAN)],
            UndistortMode::OpenCvParity,
        );
        assert!(matches!(err, Err(CameraError::NotFinite { .. })));
    }

    #[test]
    fn bad_accurate_settings_are_rejected() {
        let m = camera(&[0.1, 0.0, 0.0, 0.0]);
        for mode in [
            UndistortMode::Accurate {
                max_iterations: 0,
                tolerance_px: 1e-6,
            },
            UndistortMode::Accurate {
                max_iterations: 5,
                tolerance_px: 0.0,
            },
            UndistortMode::Accurate {
                max_iterations: 5,
                tolerance_px: f64::NAN,
            },
        ] {
            assert!(
                undistort_points(&m, &[Vector2::new(1.0, 1.0)], mode).is_err(),
                "{mode:?}"
            );
        }
    }

    #[test]
    fn pixels_of_p_equal_k_of_normalized() {
        let m = camera(&[-0.2, 0.05, 0.001, 0.002, 0.0]);
        let p = Matrix3::new(600.0, 0.0, 300.0, 0.0, 610.0, 250.0, 0.0, 0.0, 1.0);
        let px = [Vector2::new(10.0, 20.0), Vector2::new(600.0, 400.0)];
        let out = undistort_points_to(&m, &px, UndistortMode::accurate(), &OutputFrame::pixels(p))
            .unwrap();
        for u in out {
            let expect = Vector2::new(
                600.0 * u.normalized.x + 300.0,
                610.0 * u.normalized.y + 250.0,
            );
            assert!((u.output - expect).norm() < 1e-9);
        }
    }

    #[test]
    fn opencv_inverse_tilt_inverts_the_tilt() {
        let t = crate::camera::model::tilt_matrix(0.01, -0.02);
        let i = opencv_inverse_tilt(0.01, -0.02);
        assert!((t * i - Matrix3::identity()).abs().max() < 1e-14);
    }

    #[test]
    fn accurate_with_tilt_and_skew_inverts_the_model() {
        let m = CameraModel::new(
            Intrinsics::new(900.0, 880.0, 310.0, 250.0, 2.0).unwrap(),
            Distortion::from_coeffs(&[
                -0.3, 0.1, 0.001, -0.002, -0.01, 0.01, 0.002, 0.001, 0.001, -0.0005, 0.0008,
                0.0002, 0.01, -0.015,
            ])
            .unwrap(),
        )
        .unwrap();
        let truth = Vector2::new(0.33, -0.27);
        let u = undistort_point(
            &m,
            m.pixel_from_normalized(truth),
            UndistortMode::accurate(),
        )
        .unwrap();
        assert!(u.converged, "{u:?}");
        assert!(truth_error_px(&m, u.normalized, truth) < 1e-6);
    }

    proptest! {
        #![proptest_config(crate::test_seed::config(256))]

        #[test]
        fn accurate_round_trip_moderate_distortion(
            k1 in -0.3f64..0.3, k2 in -0.1f64..0.1, p1 in -0.002f64..0.002,
            p2 in -0.002f64..0.002, k3 in -0.02f64..0.02,
            x in -0.45f64..0.45, y in -0.35f64..0.35,
        ) {
            let m = camera(&[k1, k2, p1, p2, k3]);
            let truth = Vector2::new(x, y);
            let u = undistort_point(&m, m.pixel_from_normalized(truth), UndistortMode::accurate())
                .unwrap();
            prop_assert!(u.converged, "{:?}", u);
            let e = truth_error_px(&m, u.normalized, truth);
            prop_assert!(e < 1e-6, "error {} px", e);
        }
    }
}
