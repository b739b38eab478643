//! Projection of 3-D points to pixels: OpenCV's `projectPoints`, with its Jacobian.
//!
//! For an object point X (metres) and a pose (rvec, tvec) mapping object to camera,
//! P = R(rvec)·X + tvec, (x, y) = (P.x/P.z, P.y/P.z), the distortion model of
//! [`Distortion`](super::Distortion) (radial, rational, tangential, thin prism, tilt) gives
//! (x‴, y‴), and the pixel is u = fx·x‴ + skew·y‴ + cx, v = fy·y‴ + cy. The arithmetic follows
//! OpenCV's `projectPoints` operation by operation (including x = X·(1/Z) and the order of the
//! sums), so with skew = 0 the pixels are bit-identical to OpenCV's
//! (`tests/opencv_project.rs`). OpenCV ignores the camera matrix's skew entry; it is applied
//! here because [`Intrinsics`](super::Intrinsics) keeps it.
//!
//! For a fisheye camera ([`LensModel::Fisheye`](super::LensModel)) the same functions apply
//! `cv::fisheye`'s model instead ([`fisheye`](super::fisheye)): `cv2.fisheye.projectPoints`,
//! with points beyond 90° from the axis projected where the lens images them.
//!
//! # Where this differs from OpenCV
//! - A point with depth P.z ≤ 0 is an error (standard model only) ([`CameraError::PointBehindCamera`], naming the
//!   point): OpenCV divides anyway (and by 1 when P.z = 0), returning mirrored or meaningless
//!   pixels. A non-finite result is [`CameraError::ProjectionNotFinite`]; no NaN or ∞ is ever
//!   returned. A calibration's Levenberg–Marquardt should treat either as a rejected step.
//! - The rotation part of the Jacobian uses the accurate ∂R/∂r of
//!   [`geometry`](crate::geometry) (OpenCV's is off by up to 4e-9 near θ ≈ 1e-8).
//! - With no distortion coefficients OpenCV's Python binding still returns five (zero-)
//!   coefficient columns (15 in all); here the Jacobian has the model's 10 columns, and
//!   [`PointJacobian::distortion`] has the derivatives for every coefficient.
//!
//! # Jacobian layout
//! [`ProjectionJacobian`] has OpenCV's shape: 2 rows per point (u then v) and the columns
//! rvec (3), tvec (3), fx, fy, cx, cy, then one per distortion coefficient of the model (4, 5,
//! 8, 12 or 14; none for an empty vector). Every derivative is analytic, including the tilt
//! (τx, τy) ones, through the chain pixel ← tilt ← distortion ← normalisation ← camera point.
//! [`PointJacobian`] carries the same for one point and all 14 coefficients, without
//! allocating, for a solver that fills its own matrix. Derivatives with respect to skew are
//! not provided (OpenCV's calibration keeps skew at 0).

use super::fisheye::{pixel_jacobian, FisheyeProjection};
use super::model::{coeff, CameraModel, MAX_DISTORTION_COEFFS};
use super::CameraError;
use crate::geometry::{rodrigues_derivatives, rotation_from_rodrigues};
use nalgebra::{DMatrix, Matrix2, Matrix2x3, Matrix3, SMatrix, Vector2, Vector3};

/// First Jacobian column of ∂/∂rvec (3 columns, pixels per radian).
pub const JACOBIAN_RVEC: usize = 0;
/// First Jacobian column of ∂/∂tvec (3 columns, pixels per metre).
pub const JACOBIAN_TVEC: usize = 3;
/// First Jacobian column of ∂/∂(fx, fy) (2 columns, dimensionless).
pub const JACOBIAN_FOCAL: usize = 6;
/// First Jacobian column of ∂/∂(cx, cy) (2 columns, dimensionless).
pub const JACOBIAN_PRINCIPAL: usize = 8;
/// First Jacobian column of the distortion coefficients, in OpenCV's order.
pub const JACOBIAN_DISTORTION: usize = 10;

/// The derivatives of one projected pixel (row 0: u, row 1: v).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointJacobian {
    /// ∂(u, v)/∂rvec (pixels per radian).
    pub rvec: Matrix2x3<f64>,
    /// ∂(u, v)/∂tvec (pixels per metre).
    pub tvec: Matrix2x3<f64>,
    /// ∂(u, v)/∂(fx, fy): diagonal (x‴, y‴).
    pub focal: Matrix2<f64>,
    /// ∂(u, v)/∂(cx, cy): the identity.
    pub principal: Matrix2<f64>,
    /// ∂(u, v)/∂ each of OpenCV's 14 coefficients (k1 k2 p1 p2 k3 k4 k5 k6 s1 s2 s3 s4 τx τy),
    /// whether or not the model uses it (pixels per unit coefficient; τ in radians).
    pub distortion: SMatrix<f64, 2, MAX_DISTORTION_COEFFS>,
}

impl Default for PointJacobian {
    fn default() -> Self {
        Self {
            rvec: Matrix2x3::zeros(),
            tvec: Matrix2x3::zeros(),
            focal: Matrix2::zeros(),
            principal: Matrix2::identity(),
            distortion: SMatrix::zeros(),
        }
    }
}

/// The Jacobian of a set of projected points in OpenCV's layout: `2 × points` rows (u, v of
/// each point) and `10 + n` columns (see the module doc and the `JACOBIAN_*` constants), n being
/// the length of the model's distortion vector.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ProjectionJacobian {
    matrix: DMatrix<f64>,
}

impl ProjectionJacobian {
    /// The matrix (rows 2i, 2i + 1 belong to point i).
    pub fn matrix(&self) -> &DMatrix<f64> {
        &self.matrix
    }

    /// The matrix, consumed.
    pub fn into_matrix(self) -> DMatrix<f64> {
        self.matrix
    }

    /// Sets the shape, keeping the allocation when it already has it.
    fn reshape(&mut self, rows: usize, cols: usize) {
        if self.matrix.shape() != (rows, cols) {
            self.matrix = DMatrix::zeros(rows, cols);
        }
    }
}

/// The tilt map M (only when τ ≠ 0).
#[derive(Debug, Clone, Copy)]
struct Tilt {
    m: Matrix3<f64>,
}

/// ∂M/∂τx and ∂M/∂τy of OpenCV's tilt matrix M = P(R)·R, R = Ry(τy)·Rx(τx),
/// P(R) = [[R22, 0, −R02], [0, R22, −R12], [0, 0, 1]] (`computeTiltProjectionMatrix`).
fn tilt_derivatives(tau_x: f64, tau_y: f64) -> (Matrix3<f64>, Matrix3<f64>) {
    let (sx, cx) = tau_x.sin_cos();
    let (sy, cy) = tau_y.sin_cos();
    let rot_x = Matrix3::new(1.0, 0.0, 0.0, 0.0, cx, sx, 0.0, -sx, cx);
    let rot_y = Matrix3::new(cy, 0.0, -sy, 0.0, 1.0, 0.0, sy, 0.0, cy);
    let d_rot_x = Matrix3::new(0.0, 0.0, 0.0, 0.0, -sx, cx, 0.0, -cx, -sx);
    let d_rot_y = Matrix3::new(-sy, 0.0, -cy, 0.0, 0.0, 0.0, cy, 0.0, -sy);
    let rot = rot_y * rot_x;
    let proj = |r: &Matrix3<f64>, one: f64| {
        Matrix3::new(
            r[(2, 2)],
            0.0,
            -r[(0, 2)],
            0.0,
            r[(2, 2)],
            -r[(1, 2)],
            0.0,
            0.0,
            one,
        )
    };
    let p = proj(&rot, 1.0);
    let derivative = |d_rot: Matrix3<f64>| proj(&d_rot, 0.0) * rot + p * d_rot;
    (derivative(rot_y * d_rot_x), derivative(d_rot_y * rot_x))
}

/// A camera and a pose prepared for projecting many points: the rotation, its derivatives and
/// the tilt are computed once, and projecting a point allocates nothing.
#[derive(Debug, Clone)]
pub struct Projector {
    rotation: Matrix3<f64>,
    d_rotation: [Matrix3<f64>; 3],
    translation: Vector3<f64>,
    fx: f64,
    fy: f64,
    cx: f64,
    cy: f64,
    skew: f64,
    k: [f64; MAX_DISTORTION_COEFFS],
    n_dist: usize,
    /// `None` when τx = τy = 0 (OpenCV then applies the identity, which changes nothing).
    tilt: Option<Tilt>,
    /// ∂M/∂τx, ∂M/∂τy at the model's τ (the Jacobian needs them even at τ = 0), computed once
    /// per pose instead of once per point.
    d_tau: (Matrix3<f64>, Matrix3<f64>),
    /// The fisheye model instead of the standard one (`k` and `tilt` are then unused).
    fisheye: Option<FisheyeProjection>,
}

/// Everything the forward model computes for one point that the Jacobian reuses.
struct Forward {
    inv_z: f64,
    x: f64,
    y: f64,
    r2: f64,
    r4: f64,
    r6: f64,
    cdist: f64,
    icdist2: f64,
    xd0: f64,
    yd0: f64,
    /// M·(xd0, yd0, 1) (tilt only; (xd0, yd0, 1) otherwise).
    v: Vector3<f64>,
    inv_proj: f64,
    xd: f64,
    yd: f64,
    pixel: Vector2<f64>,
}

impl Projector {
    /// Prepares `model` with the pose (rvec radians, tvec metres, object → camera).
    ///
    /// # Errors
    /// [`CameraError::NotFinite`] for a non-finite rvec or tvec, and the intrinsics'
    /// validation errors.
    pub fn new(
        model: &CameraModel,
        rvec: &Vector3<f64>,
        tvec: &Vector3<f64>,
    ) -> Result<Self, CameraError> {
        model.intrinsics.validate()?;
        for (name, v) in [("rvec", rvec), ("tvec", tvec)] {
            if let Some(&value) = v.iter().find(|x| !x.is_finite()) {
                return Err(CameraError::NotFinite {
                    name: name.to_string(),
                    value,
                });
            }
        }
        let k = *model.distortion.all_coeffs();
        let tau = (k[coeff::TAU_X], k[coeff::TAU_Y]);
        let d_tau = tilt_derivatives(tau.0, tau.1);
        let tilt = model.distortion.tilt().map(|(m, _)| Tilt { m: *m });
        let rotation = rotation_from_rodrigues(rvec);
        if !rotation.iter().all(|v| v.is_finite()) {
            // Only an rvec whose norm overflows (> ~1e154) gets here.
            return Err(CameraError::NotFinite {
                name: "rvec".to_string(),
                value: rvec.norm(),
            });
        }
        let i = &model.intrinsics;
        Ok(Self {
            rotation,
            d_rotation: rodrigues_derivatives(rvec),
            translation: *tvec,
            fx: i.fx,
            fy: i.fy,
            cx: i.cx,
            cy: i.cy,
            skew: i.skew,
            k,
            n_dist: model.distortion.coeffs().len(),
            tilt,
            d_tau,
            fisheye: model
                .distortion
                .fisheye_coeffs()
                .map(|k| FisheyeProjection {
                    k,
                    max_theta: model.distortion.fisheye_max_theta(),
                }),
        })
    }

    /// The camera-frame point of an object point.
    #[inline]
    fn camera_point(&self, point: &Vector3<f64>) -> Vector3<f64> {
        let r = &self.rotation;
        let t = &self.translation;
        let (px, py, pz) = (point.x, point.y, point.z);
        Vector3::new(
            r[(0, 0)] * px + r[(0, 1)] * py + r[(0, 2)] * pz + t.x,
            r[(1, 0)] * px + r[(1, 1)] * py + r[(1, 2)] * pz + t.y,
            r[(2, 0)] * px + r[(2, 1)] * py + r[(2, 2)] * pz + t.z,
        )
    }

    /// The fisheye model's pixel of a camera-frame point.
    #[inline]
    fn fisheye_pixel(
        &self,
        fe: &FisheyeProjection,
        index: usize,
        cam: &Vector3<f64>,
    ) -> Result<(Vector2<f64>, Vector2<f64>), CameraError> {
        let d = fe.distort(index, cam)?;
        let pixel = Vector2::new(
            d.x * self.fx + self.skew * d.y + self.cx,
            d.y * self.fy + self.cy,
        );
        if !(pixel.x.is_finite() && pixel.y.is_finite()) {
            return Err(CameraError::ProjectionNotFinite { index });
        }
        Ok((d, pixel))
    }

    /// [`Projector::project_with_jacobian`] for the fisheye model: k1..k4 fill distortion
    /// columns 0-3 (the Jacobian has 14 columns, as `cv2.fisheye.projectPoints` has 15 with
    /// its alpha).
    fn fisheye_with_jacobian(
        &self,
        fe: &FisheyeProjection,
        index: usize,
        point: &Vector3<f64>,
        jac: &mut PointJacobian,
    ) -> Result<Vector2<f64>, CameraError> {
        let cam = self.camera_point(point);
        let (d, pixel) = self.fisheye_pixel(fe, index, &cam)?;
        let (d_point, d_k) = fe.jacobian(&cam);
        let a = pixel_jacobian(self.fx, self.fy, self.skew);
        let d_camera = a * d_point;
        jac.tvec = d_camera;
        for i in 0..3 {
            jac.rvec
                .set_column(i, &(d_camera * (self.d_rotation[i] * point)));
        }
        jac.focal = Matrix2::new(d.x, 0.0, 0.0, d.y);
        jac.principal = Matrix2::identity();
        jac.distortion = SMatrix::zeros();
        for (c, col) in d_k.iter().enumerate() {
            jac.distortion.set_column(c, &(a * col));
        }
        Ok(pixel)
    }

    /// The number of Jacobian columns in OpenCV's layout (10 + distortion length).
    pub fn jacobian_cols(&self) -> usize {
        JACOBIAN_DISTORTION + self.n_dist
    }

    /// OpenCV's forward model, operation by operation.
    #[inline]
    fn forward(&self, index: usize, point: &Vector3<f64>) -> Result<Forward, CameraError> {
        let r = &self.rotation;
        let t = &self.translation;
        let (px, py, pz) = (point.x, point.y, point.z);
        let cam_x = r[(0, 0)] * px + r[(0, 1)] * py + r[(0, 2)] * pz + t.x;
        let cam_y = r[(1, 0)] * px + r[(1, 1)] * py + r[(1, 2)] * pz + t.y;
        let cam_z = r[(2, 0)] * px + r[(2, 1)] * py + r[(2, 2)] * pz + t.z;
        if !cam_z.is_finite() || !point.iter().all(|v| v.is_finite()) {
            return Err(CameraError::ProjectionNotFinite { index });
        }
        if cam_z <= 0.0 {
            return Err(CameraError::PointBehindCamera {
                index,
                depth: cam_z,
            });
        }
        let k = &self.k;
        let inv_z = 1.0 / cam_z;
        let x = cam_x * inv_z;
        let y = cam_y * inv_z;
        let r2 = x * x + y * y;
        let r4 = r2 * r2;
        let r6 = r4 * r2;
        let a1 = 2.0 * x * y;
        let a2 = r2 + 2.0 * x * x;
        let a3 = r2 + 2.0 * y * y;
        let cdist = 1.0 + k[coeff::K1] * r2 + k[coeff::K2] * r4 + k[coeff::K3] * r6;
        let icdist2 = 1.0 / (1.0 + k[coeff::K4] * r2 + k[coeff::K5] * r4 + k[coeff::K6] * r6);
        let xd0 = x * cdist * icdist2
            + k[coeff::P1] * a1
            + k[coeff::P2] * a2
            + k[coeff::S1] * r2
            + k[coeff::S2] * r4;
        let yd0 = y * cdist * icdist2
            + k[coeff::P1] * a3
            + k[coeff::P2] * a1
            + k[coeff::S3] * r2
            + k[coeff::S4] * r4;
        let (v, inv_proj, xd, yd) = match &self.tilt {
            None => (Vector3::new(xd0, yd0, 1.0), 1.0, xd0, yd0),
            Some(tilt) => {
                let m = &tilt.m;
                let v = Vector3::new(
                    m[(0, 0)] * xd0 + m[(0, 1)] * yd0 + m[(0, 2)],
                    m[(1, 0)] * xd0 + m[(1, 1)] * yd0 + m[(1, 2)],
                    m[(2, 0)] * xd0 + m[(2, 1)] * yd0 + m[(2, 2)],
                );
                let inv_proj = if v.z != 0.0 { 1.0 / v.z } else { 1.0 };
                (v, inv_proj, inv_proj * v.x, inv_proj * v.y)
            }
        };
        let pixel = Vector2::new(
            xd * self.fx + self.skew * yd + self.cx,
            yd * self.fy + self.cy,
        );
        if !(pixel.x.is_finite() && pixel.y.is_finite()) {
            return Err(CameraError::ProjectionNotFinite { index });
        }
        Ok(Forward {
            inv_z,
            x,
            y,
            r2,
            r4,
            r6,
            cdist,
            icdist2,
            xd0,
            yd0,
            v,
            inv_proj,
            xd,
            yd,
            pixel,
        })
    }

    /// Projects one object point (metres) to a pixel. `index` only names the point in an
    /// error.
    ///
    /// # Errors
    /// [`CameraError::PointBehindCamera`] for depth ≤ 0, [`CameraError::ProjectionNotFinite`]
    /// for a non-finite result.
    #[inline]
    pub fn project(&self, index: usize, point: &Vector3<f64>) -> Result<Vector2<f64>, CameraError> {
        if let Some(fe) = &self.fisheye {
            if !point.iter().all(|v| v.is_finite()) {
                return Err(CameraError::ProjectionNotFinite { index });
            }
            return Ok(self.fisheye_pixel(fe, index, &self.camera_point(point))?.1);
        }
        Ok(self.forward(index, point)?.pixel)
    }

    /// Projects one point and writes its derivatives into `jac` (every field is overwritten).
    ///
    /// # Errors
    /// As [`Projector::project`]; `jac` is then left unchanged.
    pub fn project_with_jacobian(
        &self,
        index: usize,
        point: &Vector3<f64>,
        jac: &mut PointJacobian,
    ) -> Result<Vector2<f64>, CameraError> {
        if let Some(fe) = &self.fisheye {
            if !point.iter().all(|v| v.is_finite()) {
                return Err(CameraError::ProjectionNotFinite { index });
            }
            return self.fisheye_with_jacobian(fe, index, point, jac);
        }
        let f = self.forward(index, point)?;
        let k = &self.k;
        let (x, y, r2) = (f.x, f.y, f.r2);

        // ∂pixel/∂(x‴, y‴).
        let d_pixel = Matrix2::new(self.fx, self.skew, 0.0, self.fy);
        // ∂(x‴, y‴)/∂(x″, y″): the projective tilt map.
        let d_tilt = match &self.tilt {
            None => Matrix2::identity(),
            Some(tilt) => {
                let m = &tilt.m;
                Matrix2::from_fn(|row, col| {
                    (m[(row, col)] * f.v.z - m[(2, col)] * f.v[row]) * f.inv_proj * f.inv_proj
                })
            }
        };
        let a = d_pixel * d_tilt;

        // ∂(x″, y″)/∂(x, y).
        let radial = f.cdist * f.icdist2;
        let d_num = k[coeff::K1] + 2.0 * k[coeff::K2] * r2 + 3.0 * k[coeff::K3] * f.r4;
        let d_den = k[coeff::K4] + 2.0 * k[coeff::K5] * r2 + 3.0 * k[coeff::K6] * f.r4;
        let d_radial = (d_num - radial * d_den) * f.icdist2;
        let (p1, p2) = (k[coeff::P1], k[coeff::P2]);
        let prism_x = k[coeff::S1] + 2.0 * k[coeff::S2] * r2;
        let prism_y = k[coeff::S3] + 2.0 * k[coeff::S4] * r2;
        let cross = 2.0 * x * y * d_radial + 2.0 * p1 * x + 2.0 * p2 * y;
        let d_dist = Matrix2::new(
            radial + 2.0 * x * x * d_radial + 2.0 * p1 * y + 6.0 * p2 * x + 2.0 * x * prism_x,
            cross + 2.0 * y * prism_x,
            cross + 2.0 * x * prism_y,
            radial + 2.0 * y * y * d_radial + 6.0 * p1 * y + 2.0 * p2 * x + 2.0 * y * prism_y,
        );
        // ∂(x, y)/∂P (camera point).
        let iz = f.inv_z;
        let d_norm = Matrix2x3::new(iz, 0.0, -x * iz, 0.0, iz, -y * iz);
        let d_camera = a * d_dist * d_norm;

        jac.tvec = d_camera;
        for i in 0..3 {
            jac.rvec
                .set_column(i, &(d_camera * (self.d_rotation[i] * point)));
        }
        jac.focal = Matrix2::new(f.xd, 0.0, 0.0, f.yd);
        jac.principal = Matrix2::identity();

        // ∂(x″, y″)/∂ coefficient, mapped through `a`.
        let xr = x * f.icdist2;
        let yr = y * f.icdist2;
        let den_x = -x * f.cdist * f.icdist2 * f.icdist2;
        let den_y = -y * f.cdist * f.icdist2 * f.icdist2;
        let a1 = 2.0 * x * y;
        let a2 = r2 + 2.0 * x * x;
        let a3 = r2 + 2.0 * y * y;
        let columns: [(usize, f64, f64); 12] = [
            (coeff::K1, xr * r2, yr * r2),
            (coeff::K2, xr * f.r4, yr * f.r4),
            (coeff::P1, a1, a3),
            (coeff::P2, a2, a1),
            (coeff::K3, xr * f.r6, yr * f.r6),
            (coeff::K4, den_x * r2, den_y * r2),
            (coeff::K5, den_x * f.r4, den_y * f.r4),
            (coeff::K6, den_x * f.r6, den_y * f.r6),
            (coeff::S1, r2, 0.0),
            (coeff::S2, f.r4, 0.0),
            (coeff::S3, 0.0, r2),
            (coeff::S4, 0.0, f.r4),
        ];
        for (c, dx, dy) in columns {
            jac.distortion.set_column(c, &(a * Vector2::new(dx, dy)));
        }
        // τx, τy: ∂M/∂τ changes v = M·(x″, y″, 1) and so (x‴, y‴) = (v.x, v.y)/v.z.
        let (m_tau_x, m_tau_y) = self.d_tau;
        let base = Vector3::new(f.xd0, f.yd0, 1.0);
        for (c, dm) in [(coeff::TAU_X, m_tau_x), (coeff::TAU_Y, m_tau_y)] {
            let dv = dm * base;
            let ip2 = f.inv_proj * f.inv_proj;
            let d_xd = Vector2::new(
                (dv.x * f.v.z - dv.z * f.v.x) * ip2,
                (dv.y * f.v.z - dv.z * f.v.y) * ip2,
            );
            jac.distortion.set_column(c, &(d_pixel * d_xd));
        }
        Ok(f.pixel)
    }
}

/// Projects object points (metres) to pixels with the pose rvec/tvec (object → camera):
/// OpenCV's `projectPoints` without Jacobian. See the module doc for the conventions.
///
/// ```
/// use nalgebra::Vector3;
/// use overcam::camera::{project_points, CameraModel, Distortion, Intrinsics};
///
/// let k = Intrinsics::new(800.0, 800.0, 320.0, 240.0, 0.0)?;
/// let model = CameraModel::new(k, Distortion::from_coeffs(&[-0.2, 0.05, 0.0, 0.0])?)?;
/// let (rvec, tvec) = (Vector3::zeros(), Vector3::new(0.0, 0.0, 2.0));
/// let pixels = project_points(&model, &rvec, &tvec, &[Vector3::zeros()])?;
/// assert_eq!((pixels[0].x, pixels[0].y), (320.0, 240.0));
/// # Ok::<(), overcam::Error>(())
/// ```
///
/// # Errors
/// As [`Projector::new`] and [`Projector::project`] (naming the first failing point).
pub fn project_points(
    model: &CameraModel,
    rvec: &Vector3<f64>,
    tvec: &Vector3<f64>,
    object_points: &[Vector3<f64>],
) -> Result<Vec<Vector2<f64>>, CameraError> {
    let mut out = Vec::with_capacity(object_points.len());
    project_points_into(model, rvec, tvec, object_points, &mut out)?;
    Ok(out)
}

/// [`project_points`] into a reused buffer: `out` is cleared and filled, so repeated calls
/// allocate nothing once it has grown. On error `out` holds the points before the failing one.
pub fn project_points_into(
    model: &CameraModel,
    rvec: &Vector3<f64>,
    tvec: &Vector3<f64>,
    object_points: &[Vector3<f64>],
    out: &mut Vec<Vector2<f64>>,
) -> Result<(), CameraError> {
    out.clear();
    let projector = Projector::new(model, rvec, tvec)?;
    for (index, p) in object_points.iter().enumerate() {
        out.push(projector.project(index, p)?);
    }
    Ok(())
}

/// Projects points and returns OpenCV's Jacobian too (`projectPoints(..., jacobian)`), in
/// [`ProjectionJacobian`]'s layout.
///
/// # Errors
/// As [`project_points`].
pub fn project_points_with_jacobian(
    model: &CameraModel,
    rvec: &Vector3<f64>,
    tvec: &Vector3<f64>,
    object_points: &[Vector3<f64>],
) -> Result<(Vec<Vector2<f64>>, ProjectionJacobian), CameraError> {
    let mut points = Vec::with_capacity(object_points.len());
    let mut jacobian = ProjectionJacobian::default();
    project_points_with_jacobian_into(
        model,
        rvec,
        tvec,
        object_points,
        &mut points,
        &mut jacobian,
    )?;
    Ok((points, jacobian))
}

/// [`project_points_with_jacobian`] into reused buffers (`points` is cleared and filled, the
/// Jacobian keeps its allocation when its shape does not change).
pub fn project_points_with_jacobian_into(
    model: &CameraModel,
    rvec: &Vector3<f64>,
    tvec: &Vector3<f64>,
    object_points: &[Vector3<f64>],
    points: &mut Vec<Vector2<f64>>,
    jacobian: &mut ProjectionJacobian,
) -> Result<(), CameraError> {
    points.clear();
    let projector = Projector::new(model, rvec, tvec)?;
    let n_dist = projector.n_dist;
    jacobian.reshape(2 * object_points.len(), projector.jacobian_cols());
    let m = &mut jacobian.matrix;
    let mut pj = PointJacobian::default();
    for (index, p) in object_points.iter().enumerate() {
        points.push(projector.project_with_jacobian(index, p, &mut pj)?);
        for row in 0..2 {
            let r = 2 * index + row;
            for c in 0..3 {
                m[(r, JACOBIAN_RVEC + c)] = pj.rvec[(row, c)];
                m[(r, JACOBIAN_TVEC + c)] = pj.tvec[(row, c)];
            }
            for c in 0..2 {
                m[(r, JACOBIAN_FOCAL + c)] = pj.focal[(row, c)];
                m[(r, JACOBIAN_PRINCIPAL + c)] = pj.principal[(row, c)];
            }
            for c in 0..n_dist {
                m[(r, JACOBIAN_DISTORTION + c)] = pj.distortion[(row, c)];
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::{Distortion, Intrinsics};

    fn model(coeffs: &[f64]) -> Result<CameraModel, CameraError> {
        CameraModel::new(
            Intrinsics::new(812.5, 798.0, 331.0, 247.5, 0.0)?,
            Distortion::from_coeffs(coeffs)?,
        )
    }

    const FULL: [f64; 14] = [
        -0.28, 0.11, 1.2e-3, -8e-4, -0.03, 0.05, -0.02, 0.01, 2e-3, -1e-3, 1.5e-3, 5e-4, 0.02,
        -0.015,
    ];

    fn points() -> Vec<Vector3<f64>> {
        vec![
            Vector3::new(0.1, -0.05, 0.0),
            Vector3::new(-0.2, 0.15, 0.05),
            Vector3::new(0.0, 0.0, 0.0),
            Vector3::new(0.25, 0.2, -0.1),
        ]
    }

    #[test]
    fn pinhole_point_on_axis_hits_principal_point() -> Result<(), CameraError> {
        let m = model(&[])?;
        let p = project_points(
            &m,
            &Vector3::zeros(),
            &Vector3::new(0.0, 0.0, 2.0),
            &[Vector3::zeros()],
        )?;
        assert_eq!(p[0], Vector2::new(331.0, 247.5));
        Ok(())
    }

    #[test]
    fn matches_model_forward_distortion() -> Result<(), CameraError> {
        let m = model(&FULL)?;
        let rvec = Vector3::new(0.1, -0.2, 0.05);
        let tvec = Vector3::new(0.02, -0.01, 1.3);
        let r = rotation_from_rodrigues(&rvec);
        for (i, p) in points().iter().enumerate() {
            let c = r * p + tvec;
            let want = m.pixel_from_normalized(Vector2::new(c.x / c.z, c.y / c.z));
            let got = project_points(&m, &rvec, &tvec, &[*p])?[0];
            assert!((got - want).norm() < 1e-9, "{i}: {got} vs {want}");
        }
        Ok(())
    }

    #[test]
    fn point_behind_camera_is_named() -> Result<(), CameraError> {
        let m = model(&FULL[..5])?;
        let pts = [Vector3::new(0.0, 0.0, 1.0), Vector3::new(0.0, 0.0, -3.0)];
        let err = project_points(&m, &Vector3::zeros(), &Vector3::zeros(), &pts).unwrap_err();
        assert_eq!(
            err,
            CameraError::PointBehindCamera {
                index: 1,
                depth: -3.0
            }
        );
        let zero = project_points(
            &m,
            &Vector3::zeros(),
            &Vector3::zeros(),
            &[Vector3::zeros()],
        );
        assert!(matches!(
            zero,
            Err(CameraError::PointBehindCamera { index: 0, .. })
        ));
        let nan = project_points(
            &m,
            &Vector3::zeros(),
            &Vector3::zeros(),
            &[Vector3::new(f64::NAN, 0.0, 1.0)],
        );
        assert_eq!(nan, Err(CameraError::ProjectionNotFinite { index: 0 }));
        Ok(())
    }

    #[test]
    fn non_finite_pose_is_rejected() -> Result<(), CameraError> {
        let m = model(&[])?;
        let r = project_points(
            &m,
            &Vector3::new(f64::NAN, 0.0, 0.0),
            &Vector3::zeros(),
            &points(),
        );
        assert!(matches!(r, Err(CameraError::NotFinite { .. })));
        Ok(())
    }

    /// Every Jacobian column against central differences of the projection itself.
    fn check_against_central_differences(
        coeffs: &[f64],
        skew: f64,
        rvec: Vector3<f64>,
    ) -> Result<(), CameraError> {
        let intr = Intrinsics::new(812.5, 798.0, 331.0, 247.5, skew)?;
        let m = CameraModel::new(intr, Distortion::from_coeffs(coeffs)?)?;
        let tvec = Vector3::new(0.03, -0.02, 1.1);
        let pts = points();
        let (_, jac) = project_points_with_jacobian(&m, &rvec, &tvec, &pts)?;
        let jac = jac.into_matrix();
        let n = coeffs.len();
        assert_eq!(jac.shape(), (2 * pts.len(), 10 + n));
        // Parameter vector: rvec, tvec, fx, fy, cx, cy, distortion.
        let eval = |params: &[f64]| -> Result<Vec<Vector2<f64>>, CameraError> {
            let r = Vector3::new(params[0], params[1], params[2]);
            let t = Vector3::new(params[3], params[4], params[5]);
            let intr = Intrinsics::new(params[6], params[7], params[8], params[9], skew)?;
            let model = CameraModel::new(intr, Distortion::from_coeffs(&params[10..])?)?;
            project_points(&model, &r, &t, &pts)
        };
        let mut base: Vec<f64> = rvec.iter().chain(tvec.iter()).copied().collect();
        base.extend([812.5, 798.0, 331.0, 247.5]);
        base.extend_from_slice(coeffs);
        for col in 0..base.len() {
            let h = 1e-6 * base[col].abs().max(1.0);
            let mut plus = base.clone();
            plus[col] += h;
            let mut minus = base.clone();
            minus[col] -= h;
            let (pp, pm) = (eval(&plus)?, eval(&minus)?);
            for i in 0..pts.len() {
                for row in 0..2 {
                    let fd = (pp[i][row] - pm[i][row]) / (2.0 * h);
                    let got = jac[(2 * i + row, col)];
                    let tol = 1e-6 * (1.0 + fd.abs().max(got.abs()));
                    assert!(
                        (got - fd).abs() < tol,
                        "n={n} col {col} point {i} row {row}: analytic {got} vs central {fd}"
                    );
                }
            }
        }
        Ok(())
    }

    #[test]
    fn jacobian_matches_central_differences_for_every_model_length() -> Result<(), CameraError> {
        let rvec = Vector3::new(0.1, -0.2, 0.05);
        for n in [0, 4, 5, 8, 12, 14] {
            check_against_central_differences(&FULL[..n], 0.0, rvec)?;
        }
        Ok(())
    }

    #[test]
    fn jacobian_matches_central_differences_with_skew_and_zero_rotation() -> Result<(), CameraError>
    {
        check_against_central_differences(&FULL, 1.7, Vector3::zeros())?;
        check_against_central_differences(&FULL, 0.0, Vector3::new(2.9, 0.3, -0.4))
    }

    proptest::proptest! {
        #![proptest_config(crate::test_seed::config(64))]
        #[test]
        fn point_jacobian_matches_central_differences(
            r in proptest::array::uniform3(-2.0..2.0f64),
            p in proptest::array::uniform3(-0.3..0.3f64),
            k in proptest::array::uniform14(-0.05..0.05f64),
        ) {
            let intr = Intrinsics::new(900.0, 880.0, 640.0, 360.0, 0.0)
                .map_err(|e| proptest::test_runner::TestCaseError::fail(e.to_string()))?;
            let eval = |k: &[f64; 14], rvec: &Vector3<f64>| -> Option<Vector2<f64>> {
                let model = CameraModel::new(intr, Distortion::from_coeffs(k).ok()?).ok()?;
                let tvec = Vector3::new(0.0, 0.0, 1.0);
                Projector::new(&model, rvec, &tvec).ok()?.project(0, &Vector3::from(p)).ok()
            };
            let rvec = Vector3::from(r);
            let model = CameraModel::new(intr, Distortion::from_coeffs(&k)
                .map_err(|e| proptest::test_runner::TestCaseError::fail(e.to_string()))?)
                .map_err(|e| proptest::test_runner::TestCaseError::fail(e.to_string()))?;
            let mut jac = PointJacobian::default();
            let proj = Projector::new(&model, &rvec, &Vector3::new(0.0, 0.0, 1.0))
                .map_err(|e| proptest::test_runner::TestCaseError::fail(e.to_string()))?;
            proptest::prop_assume!(proj.project_with_jacobian(0, &Vector3::from(p), &mut jac).is_ok());
            let h = 1e-6;
            for c in 0..14 {
                let (mut plus, mut minus) = (k, k);
                plus[c] += h;
                minus[c] -= h;
                if let (Some(a), Some(b)) = (eval(&plus, &rvec), eval(&minus, &rvec)) {
                    let fd = (a - b) / (2.0 * h);
                    let got = jac.distortion.column(c).into_owned();
                    proptest::prop_assert!((got - fd).amax() < 1e-5 * (1.0 + fd.amax()), "coefficient {}: {} vs {}", c, got, fd);
                }
            }
            for i in 0..3 {
                let (mut plus, mut minus) = (rvec, rvec);
                plus[i] += h;
                minus[i] -= h;
                if let (Some(a), Some(b)) = (eval(&k, &plus), eval(&k, &minus)) {
                    let fd = (a - b) / (2.0 * h);
                    let got = jac.rvec.column(i).into_owned();
                    proptest::prop_assert!((got - fd).amax() < 1e-5 * (1.0 + fd.amax()), "rvec {}: {} vs {}", i, got, fd);
                }
            }
        }
    }

    #[test]
    fn point_jacobian_has_tilt_derivatives_at_zero_tilt() -> Result<(), CameraError> {
        // A 12-coefficient model has τ = 0, yet ∂/∂τ exists (OpenCV's default dM/dτ).
        let m = model(&FULL[..12])?;
        let mut with_tilt = FULL;
        with_tilt[12] = 0.0;
        with_tilt[13] = 0.0;
        let m14 = model(&with_tilt)?;
        let rvec = Vector3::new(0.1, -0.2, 0.05);
        let tvec = Vector3::new(0.03, -0.02, 1.1);
        let p = Vector3::new(0.1, -0.05, 0.0);
        let mut a = PointJacobian::default();
        let mut b = PointJacobian::default();
        Projector::new(&m, &rvec, &tvec)?.project_with_jacobian(0, &p, &mut a)?;
        Projector::new(&m14, &rvec, &tvec)?.project_with_jacobian(0, &p, &mut b)?;
        assert_eq!(a.distortion, b.distortion);
        assert!(a.distortion.column(coeff::TAU_X).norm() > 1.0);
        Ok(())
    }
}
