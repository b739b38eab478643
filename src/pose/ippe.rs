//! IPPE: Infinitesimal Plane-based Pose Estimation (Collins & Bartoli 2014), OpenCV's
//! `SOLVEPNP_IPPE_SQUARE` (one square marker) and `SOLVEPNP_IPPE` (N ≥ 4 coplanar points).
//!
//! # Algorithm
//! 1. The image points are undistorted to normalized coordinates (K⁻¹, distortion removed):
//!    [`UndistortMode::OpenCvParity`] is what `solvePnPGeneric` does (`undistortPoints` with
//!    five fixed-point iterations), [`UndistortMode::Accurate`] inverts the distortion to
//!    1e-9 px and is better at strong distortion.
//! 2. A homography H maps the object plane (canonical frame: centroid at the origin, plane
//!    z = 0) to the normalized image. For the square it is OpenCV's closed-form solution of
//!    the four-point system in parity mode and the better-conditioned quadrilateral map
//!    (built from corner differences) in accurate mode; for N points it is Harker & O'Leary's linear estimate on
//!    isotropically normalized data, as OpenCV uses.
//! 3. IPPE looks at H only at the plane origin: its value v (the image of the origin) and its
//!    2×2 Jacobian J there. Rotating the viewing ray of v onto the optical axis turns J into
//!    the top-left 2×2 block of a scaled rotation; its largest singular value is the scale,
//!    and the two ways of completing the block to a rotation (the sign of the third row) are
//!    the two mirror-ambiguous poses ("flip ambiguity").
//! 4. For each rotation the translation is the linear least-squares solution of the
//!    projection equations, and the canonical transform is undone.
//! 5. Both solutions are ordered and given a reprojection error in pixels exactly as
//!    `solvePnPGeneric` reports it: RMSE = ‖project(obj) − img‖₂ / √(2N), the projection
//!    using the full camera model (so the error is the root mean square over all 2N
//!    coordinates, not over points).
//!
//! # Arithmetic order
//! Steps 2-4 evaluate OpenCV's expressions in OpenCV's order (sums left to right, the same
//! association of products, reciprocals where OpenCV multiplies by one), because the rotation
//! vector near θ = π amplifies last-bit differences to 1e-8. The square variant is then
//! bit-identical to `solvePnPGeneric(SOLVEPNP_IPPE_SQUARE)` in parity mode (accurate mode
//! keeps the order but not OpenCV's square homography formula); the planar one
//! differs only through the SVD giving the homography's null vector (ours is not OpenCV's
//! Jacobi SVD), usually by < 1e-10 relative.
//!
//! # Ordering
//! OpenCV orders the two poses by a different error: the RMS over the 2N *normalized*
//! coordinates, with undistorted image points and no distortion, accumulated in `f32`; the
//! first computed pose comes first on a tie. In parity mode we order the same way, so
//! [`PosePair::best`] is OpenCV's solution 0 even when the pixel errors disagree. In accurate
//! mode the order is by the pixel error. [`PosePair::ambiguity`] is therefore defined from
//! the two pixel errors as larger over smaller.
//!
//! # Rotation vector
//! OpenCV converts the rotations with IPPE's own formula θ = acos((tr R − 1)/2),
//! r = θ/(2 sin θ)·(R₂₁ − R₁₂, R₀₂ − R₂₀, R₁₀ − R₀₁), zero below θ = FLT_EPSILON. It is
//! ill-conditioned near θ = π, which is where a marker facing the camera sits (its z axis
//! points at the camera: a half turn about an axis in the marker plane). Parity mode uses it
//! (with the cosine clamped into [−1, 1] and a switch to [`rodrigues_from_rotation`] within
//! [`ROT2VEC_MIN_SIN`] of θ = π, where the formula loses all precision); accurate mode uses
//! [`rodrigues_from_rotation`] everywhere.
//!
//! # Degenerate input
//! Every failure is a [`PoseError`]: fewer than 4 points, repeated or collinear points
//! ([`REPEATED_REL`], [`COLLINEAR_RATIO`]), non-coplanar object points, a square seen edge-on
//! ([`EDGE_ON_AREA_REL`]), both poses behind the camera, non-finite input. No NaN reaches an
//! output. A pose that puts an object point at or behind the camera is dropped (OpenCV
//! returns it).
//!
//! # Non-convex corners (accurate mode)
//! A square in front of the camera always projects to a convex quadrilateral, but corner
//! noise on a small, nearly edge-on marker can fold it (a crossed or concave quadrilateral).
//! Its homography then puts the plane through the camera and IPPE's poses are meaningless:
//! OpenCV returns them anyway (on 21 of 10 000 noisy truth poses, 76-179° off, most with a
//! corner behind the camera). Parity mode rejects such corners
//! ([`PoseError::DegenerateHomography`]). Accurate mode fits the pose instead: pixel
//! reprojection error minimised by [`refine_pose_lm`](super::refine_pose_lm) from
//! [`NON_CONVEX_STARTS`] nearly edge-on start poses along the corners' principal direction;
//! the lowest error is the best solution, the lowest one whose rotation differs from it by more
//! than [`MIRROR_MIN_RAD`] the second. The pair is marked [`PosePair::non_convex`] (trust it
//! less: the marker is nearly edge-on), and corners that no pose fits within
//! [`NON_CONVEX_FIT_PX`] are still rejected.

use super::marker::{check_side, marker_object_points};
use super::{rodrigues_from_rotation, rotation_from_rodrigues, PoseError, Se3};
use crate::camera::{undistort_points, CameraModel, Projector, UndistortMode};
use nalgebra::{DMatrix, Matrix2, Matrix3, Rotation3, Vector2, Vector3};

/// OpenCV's IPPE_SMALL: object points whose |z| all stay within it are taken as the plane
/// z = 0, and a 3-point normal shorter than it falls back to the SVD (object units).
pub const IPPE_SMALL: f64 = 1e-3;

/// Two points closer than this fraction of the point set's extent count as repeated.
pub const REPEATED_REL: f64 = 1e-9;

/// Points whose spread across their best line is below this fraction of the spread along it
/// count as collinear (standard deviations).
pub const COLLINEAR_RATIO: f64 = 1e-6;

/// A square's corner triangles must each have an area above this fraction of the squared
/// extent of the corners; a smaller one means the marker is seen edge-on.
pub const EDGE_ON_AREA_REL: f64 = 1e-9;

/// Non-convex corners (accurate mode): the best fitted pose must reproject them within this
/// RMSE (pixels, over the 2N coordinates); a worse fit is not corner noise on a convex
/// quadrilateral (a detector's corners are good to about 1 px) and is rejected.
pub const NON_CONVEX_FIT_PX: f64 = 2.0;

/// Non-convex corners: the number of start poses of the fit (two edge-on normals × four
/// in-plane rotations). On the 21 non-convex sets of the truth test, 4 starts already find the
/// minimum that 32 (two tilts, eight rotations, 50 iterations) find, at a tenth of the cost.
pub const NON_CONVEX_STARTS: usize = 8;

/// Non-convex corners: a fitted pose whose rotation differs from the best by more than this
/// (radians, 5°) is a different minimum, the mirror pose, reported as the second solution.
pub const MIRROR_MIN_RAD: f64 = 5.0 * std::f64::consts::PI / 180.0;

/// In parity mode, below this sin θ (θ near π) the rotation vector comes from
/// [`rodrigues_from_rotation`] instead of IPPE's formula, which divides by sin θ.
pub const ROT2VEC_MIN_SIN: f64 = 1e-7;

/// One pose: object → camera, `X_cam = R(rvec)·X_obj + tvec`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseSolution {
    /// Rotation vector (axis × angle, radians).
    pub rvec: Vector3<f64>,
    /// Translation (object units, metres for markers).
    pub tvec: Vector3<f64>,
    /// RMSE over the 2N pixel coordinates of the reprojected object points (pixels), as
    /// `solvePnPGeneric`'s `reprojectionError`.
    pub reprojection_error_px: f64,
}

impl PoseSolution {
    /// The pose as a rigid transform `T_cam_obj`.
    ///
    /// # Errors
    /// Never for a solution returned by this module (its vectors are finite).
    pub fn se3(&self) -> Result<Se3, PoseError> {
        Ok(Se3::from_rvec_tvec(&self.rvec, &self.tvec)?)
    }
}

/// The two IPPE poses of a plane, best first.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PosePair {
    /// The pose OpenCV returns as solution 0 (parity mode) or the lower pixel error
    /// (accurate mode).
    pub best: PoseSolution,
    /// The mirror pose; `None` when it puts an object point behind the camera.
    pub second: Option<PoseSolution>,
    /// True when the corners were not a convex quadrilateral (noise on a nearly edge-on
    /// marker) and accurate mode fitted the poses by minimising the pixel reprojection
    /// error instead of IPPE (see the module doc): a valid but less reliable pose.
    pub non_convex: bool,
}

impl PosePair {
    /// How clearly the best pose wins: the larger pixel error over the smaller, ≥ 1. Near 1
    /// the two mirror poses explain the corners equally well (a small or fronto-parallel
    /// marker: the pose may be the flipped one); large means unambiguous. Infinite when
    /// there is no second pose or the better error is exactly 0 and the other is not; 1 when
    /// both are 0.
    pub fn ambiguity(&self) -> f64 {
        let Some(second) = self.second else {
            return f64::INFINITY;
        };
        let (a, b) = (
            self.best.reprojection_error_px,
            second.reprojection_error_px,
        );
        let (lo, hi) = if a <= b { (a, b) } else { (b, a) };
        if hi == 0.0 {
            1.0
        } else if lo == 0.0 {
            f64::INFINITY
        } else {
            hi / lo
        }
    }

    /// The solutions, best first.
    pub fn solutions(&self) -> impl Iterator<Item = &PoseSolution> {
        std::iter::once(&self.best).chain(self.second.iter())
    }
}

/// A candidate pose before ordering.
#[derive(Debug, Clone, Copy)]
struct Candidate {
    rotation: Matrix3<f64>,
    translation: Vector3<f64>,
}

/// Pose of a square marker of side `side_m` (metres) from its four corners (pixels, in the
/// detector's order TL, TR, BR, BL; see [`marker_object_points`]), as
/// `cv2.solvePnPGeneric(marker_object_points(side), corners, K, D, flags=SOLVEPNP_IPPE_SQUARE)`.
///
/// ```
/// use nalgebra::{Vector2, Vector3};
/// use overcam::camera::{project_points, CameraModel, Distortion, Intrinsics, UndistortMode};
/// use overcam::pose::{marker_object_points, solve_square};
///
/// let model = CameraModel::new(Intrinsics::new(800.0, 800.0, 320.0, 240.0, 0.0)?, Distortion::none())?;
/// let (rvec, tvec) = (Vector3::new(2.9, 0.2, 0.1), Vector3::new(0.1, -0.05, 1.2));
/// let corners = project_points(&model, &rvec, &tvec, &marker_object_points(0.1)?)?;
/// let pair = solve_square(&model, 0.1, &corners, UndistortMode::OpenCvParity)?;
/// assert!((pair.best.tvec - tvec).norm() < 1e-12);
/// assert!(pair.ambiguity() > 1.0);
/// # Ok::<(), overcam::Error>(())
/// ```
///
/// # Errors
/// [`PoseError::BadSideLength`], [`PoseError::TooFewPoints`] (or `PointCountMismatch` for
/// more than 4), [`PoseError::NotFinite`], [`PoseError::RepeatedPoints`],
/// [`PoseError::Collinear`], [`PoseError::DegenerateHomography`] (edge-on; in parity mode
/// also corners that are not convex, which accurate mode fits: see the module doc),
/// [`PoseError::BehindCamera`], [`PoseError::UndistortFailed`] (accurate mode),
/// [`PoseError::Camera`].
pub fn solve_square(
    model: &CameraModel,
    side_m: f64,
    corners_px: &[Vector2<f64>],
    mode: UndistortMode,
) -> Result<PosePair, PoseError> {
    check_side(side_m)?;
    let object = marker_object_points(side_m)?;
    if corners_px.len() < 4 {
        return Err(PoseError::TooFewPoints {
            count: corners_px.len(),
            required: 4,
        });
    }
    if corners_px.len() != 4 {
        return Err(PoseError::PointCountMismatch {
            object: 4,
            image: corners_px.len(),
        });
    }
    check_finite_2d(corners_px, "image points")?;
    let normalized = undistort(model, corners_px, mode)?;
    check_spread(&normalized, "image")?;
    let img: [Vector2<f64>; 4] = [normalized[0], normalized[1], normalized[2], normalized[3]];
    if !check_square_quad(&img)? {
        return if matches!(mode, UndistortMode::OpenCvParity) {
            Err(PoseError::DegenerateHomography { reason: NOT_CONVEX })
        } else {
            fit_non_convex(model, &object, corners_px, &img)
        };
    }
    let half = side_m / 2.0;
    let h = if matches!(mode, UndistortMode::OpenCvParity) {
        square_homography_cv(&img, half)?
    } else {
        square_homography_quad(&img, half)?
    };
    let obj2d: Vec<Vector2<f64>> = object.iter().map(|p| p.xy()).collect();
    let candidates = canonical_poses(&h, &obj2d, &normalized)?;
    finish(model, &object, corners_px, &normalized, candidates, mode)
}

/// Pose of N ≥ 4 coplanar object points (any plane) from their pixels, as
/// `cv2.solvePnPGeneric(obj, img, K, D, flags=SOLVEPNP_IPPE)`.
///
/// # Errors
/// As [`solve_square`], plus [`PoseError::PointCountMismatch`] and [`PoseError::NotPlanar`].
pub fn solve_planar(
    model: &CameraModel,
    object_points: &[Vector3<f64>],
    image_px: &[Vector2<f64>],
    mode: UndistortMode,
) -> Result<PosePair, PoseError> {
    if object_points.len() != image_px.len() {
        return Err(PoseError::PointCountMismatch {
            object: object_points.len(),
            image: image_px.len(),
        });
    }
    if object_points.len() < 4 {
        return Err(PoseError::TooFewPoints {
            count: object_points.len(),
            required: 4,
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
    check_finite_2d(image_px, "image points")?;
    let normalized = undistort(model, image_px, mode)?;
    check_spread(&normalized, "image")?;
    let (canonical, r_canon, t_canon) = canonicalize(object_points)?;
    check_spread(&canonical, "object")?;
    let h = homography_ho(&canonical, &normalized)?;
    let poses = canonical_poses(&h, &canonical, &normalized)?;
    // Undo the canonical transform: M = M_pose · M_canon.
    let candidates = poses.map(|c| {
        let rotation = c.rotation * r_canon;
        let translation = Vector3::from_fn(|i, _| {
            c.rotation[(i, 0)] * t_canon[0]
                + c.rotation[(i, 1)] * t_canon[1]
                + c.rotation[(i, 2)] * t_canon[2]
                + c.translation[i]
        });
        Candidate {
            rotation,
            translation,
        }
    });
    finish(
        model,
        object_points,
        image_px,
        &normalized,
        candidates,
        mode,
    )
}

fn check_finite_2d(points: &[Vector2<f64>], what: &'static str) -> Result<(), PoseError> {
    if points.iter().all(|p| p.x.is_finite() && p.y.is_finite()) {
        Ok(())
    } else {
        Err(PoseError::NotFinite { what })
    }
}

/// Pixels to ideal normalized coordinates.
fn undistort(
    model: &CameraModel,
    pixels: &[Vector2<f64>],
    mode: UndistortMode,
) -> Result<Vec<Vector2<f64>>, PoseError> {
    let und = undistort_points(model, pixels, mode)?;
    let accurate = matches!(mode, UndistortMode::Accurate { .. });
    und.iter()
        .enumerate()
        .map(|(index, u)| {
            if accurate && !u.converged {
                return Err(PoseError::UndistortFailed {
                    index,
                    residual_px: u.residual_px,
                });
            }
            Ok(u.normalized)
        })
        .collect()
}

/// Rejects repeated and collinear point sets (2-D).
fn check_spread(points: &[Vector2<f64>], what: &'static str) -> Result<(), PoseError> {
    let n = points.len() as f64;
    let mean = points.iter().sum::<Vector2<f64>>() / n;
    let mut scatter = Matrix2::zeros();
    let mut extent: f64 = 0.0;
    for p in points {
        let d = p - mean;
        scatter += d * d.transpose();
        extent = extent.max(d.norm());
    }
    let tol = REPEATED_REL * extent;
    for i in 0..points.len() {
        for j in i + 1..points.len() {
            if (points[i] - points[j]).norm() <= tol {
                return Err(PoseError::RepeatedPoints {
                    what,
                    first: i,
                    second: j,
                });
            }
        }
    }
    // Eigenvalues of the symmetric 2×2 scatter.
    let (a, b, c) = (scatter[(0, 0)], scatter[(0, 1)], scatter[(1, 1)]);
    let mid = 0.5 * (a + c);
    let rad = (0.25 * (a - c) * (a - c) + b * b).sqrt();
    let big = mid + rad;
    let small = (mid - rad).max(0.0);
    let ratio = if big > 0.0 { (small / big).sqrt() } else { 0.0 };
    if ratio.is_nan() || ratio < COLLINEAR_RATIO {
        return Err(PoseError::Collinear {
            what,
            ratio: if ratio.is_nan() { 0.0 } else { ratio },
            limit: COLLINEAR_RATIO,
        });
    }
    Ok(())
}

/// Twice the signed area of triangle (a, b, c).
fn cross2(a: &Vector2<f64>, b: &Vector2<f64>, c: &Vector2<f64>) -> f64 {
    (b.x - a.x) * (c.y - a.y) - (b.y - a.y) * (c.x - a.x)
}

const NOT_CONVEX: &str = "corners do not form a convex quadrilateral";

/// The four corners of a square seen from the front of the camera form a convex
/// quadrilateral: every corner triangle has the same orientation and a non-vanishing area.
/// Errors when a triangle vanishes (edge-on); `Ok(false)` when the orientations differ
/// (crossed or concave: see the module doc).
fn check_square_quad(p: &[Vector2<f64>; 4]) -> Result<bool, PoseError> {
    let mut extent2: f64 = 0.0;
    for i in 0..4 {
        for j in i + 1..4 {
            extent2 = extent2.max((p[i] - p[j]).norm_squared());
        }
    }
    let areas = [
        cross2(&p[0], &p[1], &p[2]),
        cross2(&p[1], &p[2], &p[3]),
        cross2(&p[2], &p[3], &p[0]),
        cross2(&p[3], &p[0], &p[1]),
    ];
    let tol = EDGE_ON_AREA_REL * extent2;
    if areas.iter().any(|a| a.abs() <= tol) {
        return Err(PoseError::DegenerateHomography {
            reason: "three corners on one line (marker seen edge-on)",
        });
    }
    let positive = areas[0] > 0.0;
    Ok(areas.iter().all(|&a| (a > 0.0) == positive))
}

/// Accurate mode's pose for non-convex corners (module doc): Levenberg–Marquardt on the pixel
/// error from [`NON_CONVEX_STARTS`] nearly edge-on poses. `img` are the corners undistorted
/// to normalized coordinates. The marker plane of each start contains the viewing ray of the
/// corners' centroid and the 3-D direction whose image is their principal direction, tilted
/// 20° towards the camera either way, spun in steps of 90°, at the depth where the side spans
/// the corners' extent. Each fit runs `solvePnPRefineLM`'s default criteria.
fn fit_non_convex(
    model: &CameraModel,
    object: &[Vector3<f64>; 4],
    corners_px: &[Vector2<f64>],
    img: &[Vector2<f64>; 4],
) -> Result<PosePair, PoseError> {
    let side = (object[1] - object[0]).norm();
    let centroid = img.iter().sum::<Vector2<f64>>() / 4.0;
    let mut scatter = Matrix2::zeros();
    let mut extent: f64 = 0.0;
    for p in img {
        let d = p - centroid;
        scatter += d * d.transpose();
        for q in img {
            extent = extent.max((p - q).norm());
        }
    }
    let eig = scatter.symmetric_eigen();
    let e = eig.eigenvectors.column(eig.eigenvalues.imax()).into_owned();
    let ray = Vector3::new(centroid.x, centroid.y, 1.0);
    let dn = ray.normalize();
    let e3 = Vector3::new(e.x, e.y, 0.0);
    // In the plane perpendicular to the ray; |e3 − (e3·dn)dn| ≥ dn.z > 0.
    let u = (e3 - dn * e3.dot(&dn)).normalize();
    let edge_on = dn.cross(&u);
    let tvec = ray * (side / extent);
    let criteria = super::RefineCriteria::default();
    let (st, ct) = 20f64.to_radians().sin_cos();
    let mut fits: Vec<PoseSolution> = Vec::with_capacity(NON_CONVEX_STARTS);
    for sign in [1.0, -1.0] {
        let z = (edge_on * (sign * ct) - dn * st).normalize();
        let w = z.cross(&u);
        for k in 0..NON_CONVEX_STARTS / 2 {
            let (sp, cp) = (k as f64 * std::f64::consts::FRAC_PI_2).sin_cos();
            let x = u * cp + w * sp;
            let r = Matrix3::from_columns(&[x, z.cross(&x), z]);
            let Ok(rvec) = rodrigues_from_rotation(&r) else {
                continue;
            };
            if let Ok(f) = super::refine_pose_lm(model, object, corners_px, &rvec, &tvec, &criteria)
            {
                let s = f.solution;
                if s.rvec.iter().chain(s.tvec.iter()).all(|v| v.is_finite())
                    && s.reprojection_error_px.is_finite()
                {
                    fits.push(s);
                }
            }
        }
    }
    fits.sort_by(|a, b| a.reprojection_error_px.total_cmp(&b.reprojection_error_px));
    let Some(&best) = fits.first() else {
        return Err(PoseError::DegenerateHomography { reason: NOT_CONVEX });
    };
    if best.reprojection_error_px > NON_CONVEX_FIT_PX {
        return Err(PoseError::DegenerateHomography {
            reason: "corners do not form a convex quadrilateral and no pose fits them",
        });
    }
    let rb = rotation_from_rodrigues(&best.rvec);
    let second = fits.iter().copied().find(|s| {
        let d = rotation_from_rodrigues(&s.rvec) - rb;
        // ‖Ra − Rb‖_F = 2√2·sin(θ/2).
        2.0 * (d.norm() / (2.0 * 2f64.sqrt())).min(1.0).asin() > MIRROR_MIN_RAD
    });
    Ok(PosePair {
        best,
        second,
        non_convex: true,
    })
}

/// Parity mode's homography (H₂₂ = 1) from the canonical square (−h, h), (h, h), (h, −h),
/// (−h, −h) to four normalized points.
///
/// The closed-form solution of the four-point DLT that OpenCV's `homographyFromSquarePoints`
/// evaluates, expanded into cubic polynomials of the negated corner coordinates and summed in
/// the same order (each sum left to right, each triple product as (a·b)·c), so that the
/// rounding is the same as OpenCV's. H is the cofactor solution divided by −h·D, with D the
/// signed-area polynomial below. The plain quadrilateral-map form (Heckbert) gives the same
/// matrix up to rounding, and where the IPPE rotation is ill-conditioned (a marker seen almost
/// face-on) that rounding shows in the rotation vector at 1e-9 relative.
fn square_homography_cv(p: &[Vector2<f64>; 4], half: f64) -> Result<Matrix3<f64>, PoseError> {
    let (x0, y0, x1, y1) = (-p[0].x, -p[0].y, -p[1].x, -p[1].y);
    let (x2, y2, x3, y3) = (-p[2].x, -p[2].y, -p[3].x, -p[3].y);
    let area = x0 * y1 - x1 * y0 - x0 * y3 + x1 * y2 - x2 * y1 + x3 * y0 + x2 * y3 - x3 * y2;
    let det = half * area;
    let inv = -1.0 / det;
    let inv_h = inv * half;
    let h00 = inv
        * (x0 * x2 * y1 - x1 * x2 * y0 - x0 * x3 * y1 + x1 * x3 * y0 - x0 * x2 * y3
            + x0 * x3 * y2
            + x1 * x2 * y3
            - x1 * x3 * y2);
    let h01 = inv
        * (x0 * x1 * y2 - x0 * x2 * y1 - x0 * x1 * y3 + x1 * x3 * y0 + x0 * x2 * y3
            - x2 * x3 * y0
            - x1 * x3 * y2
            + x2 * x3 * y1);
    let h02 = inv_h
        * (x0 * x1 * y2 - x1 * x2 * y0 - x0 * x1 * y3 + x0 * x3 * y1 - x0 * x3 * y2
            + x2 * x3 * y0
            + x1 * x2 * y3
            - x2 * x3 * y1);
    let h10 = inv
        * (x0 * y1 * y2 - x1 * y0 * y2 - x0 * y1 * y3 + x1 * y0 * y3 - x2 * y0 * y3
            + x3 * y0 * y2
            + x2 * y1 * y3
            - x3 * y1 * y2);
    let h11 = inv
        * (x1 * y0 * y2 - x2 * y0 * y1 - x0 * y1 * y3 + x3 * y0 * y1 + x0 * y2 * y3
            - x3 * y0 * y2
            - x1 * y2 * y3
            + x2 * y1 * y3);
    let h12 = inv_h
        * (x0 * y1 * y2 - x2 * y0 * y1 - x1 * y0 * y3 + x3 * y0 * y1 - x0 * y2 * y3
            + x2 * y0 * y3
            + x1 * y2 * y3
            - x3 * y1 * y2);
    let h20 =
        -inv * (x0 * y2 - x2 * y0 - x0 * y3 - x1 * y2 + x2 * y1 + x3 * y0 + x1 * y3 - x3 * y1);
    let h21 = inv * (x0 * y1 - x1 * y0 - x0 * y2 + x2 * y0 + x1 * y3 - x3 * y1 - x2 * y3 + x3 * y2);
    let h = Matrix3::new(h00, h01, h02, h10, h11, h12, h20, h21, 1.0);
    if !det.is_finite() || det == 0.0 || !h.iter().all(|v| v.is_finite()) {
        return Err(PoseError::DegenerateHomography {
            reason: "square homography is singular",
        });
    }
    Ok(h)
}

/// Accurate mode's square homography (H₂₂ = 1), the same map as [`square_homography_cv`]:
/// the projective map of the unit square (0,0), (1,0), (1,1), (0,1) onto the
/// quadrilateral (Heckbert 1989), composed with the affine map taking the canonical square
/// to the unit square: s = (X + h)/(2h), t = (h − Y)/(2h). Built from corner differences,
/// it is better conditioned than OpenCV's expanded cubic polynomials, whose cancellation on a
/// small far marker costs up to 3e-9 rad of rotation on noise-free corners (1e-9 with this).
fn square_homography_quad(p: &[Vector2<f64>; 4], half: f64) -> Result<Matrix3<f64>, PoseError> {
    let (x0, y0, x1, y1) = (p[0].x, p[0].y, p[1].x, p[1].y);
    let (x2, y2, x3, y3) = (p[2].x, p[2].y, p[3].x, p[3].y);
    let sx = x0 - x1 + x2 - x3;
    let sy = y0 - y1 + y2 - y3;
    let (dx1, dy1) = (x1 - x2, y1 - y2);
    let (dx2, dy2) = (x3 - x2, y3 - y2);
    let den = dx1 * dy2 - dx2 * dy1;
    let g = (sx * dy2 - dx2 * sy) / den;
    let hh = (dx1 * sy - sx * dy1) / den;
    let unit = Matrix3::new(
        x1 - x0 + g * x1,
        x3 - x0 + hh * x3,
        x0,
        y1 - y0 + g * y1,
        y3 - y0 + hh * y3,
        y0,
        g,
        hh,
        1.0,
    );
    let inv2h = 1.0 / (2.0 * half);
    let to_unit = Matrix3::new(inv2h, 0.0, 0.5, 0.0, -inv2h, 0.5, 0.0, 0.0, 1.0);
    let h = unit * to_unit;
    let h22 = h[(2, 2)];
    if h22.is_nan() || h22.abs() <= f64::EPSILON || !h.iter().all(|v| v.is_finite()) {
        return Err(PoseError::DegenerateHomography {
            reason: "square homography is singular",
        });
    }
    Ok(h / h22)
}

/// The minimal rotation taking the direction of `a` onto +z (Rodrigues about a × z);
/// a half turn about x when `a` points along −z.
fn rotate_to_z(a: &Vector3<f64>) -> Matrix3<f64> {
    let n = (a.x * a.x + a.y * a.y + a.z * a.z).sqrt();
    let (ax, ay, c) = (a.x / n, a.y / n, a.z / n);
    if (1.0 + c).abs() < f32::EPSILON as f64 {
        return Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0);
    }
    // R = I + [k]× + [k]×²/(1 + c), k = a × z = (ay, −ax, 0).
    let d = 1.0 / (1.0 + c);
    Matrix3::new(
        1.0 - ax * ax * d,
        -ax * ay * d,
        -ax,
        -ax * ay * d,
        1.0 - ay * ay * d,
        -ay,
        ax,
        ay,
        1.0 - (ax * ax + ay * ay) * d,
    )
}

/// Steps 3 and 4 of the module doc: the two rotations from H at the origin, and the
/// least-squares translation of each. `obj` are the canonical 2-D object points.
fn canonical_poses(
    h: &Matrix3<f64>,
    obj: &[Vector2<f64>],
    img: &[Vector2<f64>],
) -> Result<[Candidate; 2], PoseError> {
    // H at the origin: value v = (H02, H12) (H22 = 1) and Jacobian J.
    let (p, q) = (h[(0, 2)], h[(1, 2)]);
    let j = Matrix2::new(
        h[(0, 0)] - h[(2, 0)] * p,
        h[(0, 1)] - h[(2, 1)] * p,
        h[(1, 0)] - h[(2, 0)] * q,
        h[(1, 1)] - h[(2, 1)] * q,
    );
    // Rv takes the optical axis onto the viewing ray of v.
    let rv = rotate_to_z(&Vector3::new(p, q, 1.0)).transpose();
    let b = Matrix2::new(
        rv[(0, 0)] - p * rv[(2, 0)],
        rv[(0, 1)] - p * rv[(2, 1)],
        rv[(1, 0)] - q * rv[(2, 0)],
        rv[(1, 1)] - q * rv[(2, 1)],
    );
    // B⁻¹·J as OpenCV evaluates it: the reciprocal determinant times the cofactors.
    let dt_inv = 1.0 / (b[(0, 0)] * b[(1, 1)] - b[(0, 1)] * b[(1, 0)]);
    let bi = Matrix2::new(
        dt_inv * b[(1, 1)],
        -dt_inv * b[(0, 1)],
        -dt_inv * b[(1, 0)],
        dt_inv * b[(0, 0)],
    );
    let a = Matrix2::new(
        bi[(0, 0)] * j[(0, 0)] + bi[(0, 1)] * j[(1, 0)],
        bi[(0, 0)] * j[(0, 1)] + bi[(0, 1)] * j[(1, 1)],
        bi[(1, 0)] * j[(0, 0)] + bi[(1, 1)] * j[(1, 0)],
        bi[(1, 0)] * j[(0, 1)] + bi[(1, 1)] * j[(1, 1)],
    );
    // Largest singular value of A from the eigenvalues of A·Aᵀ.
    let s00 = a[(0, 0)] * a[(0, 0)] + a[(0, 1)] * a[(0, 1)];
    let s01 = a[(0, 0)] * a[(1, 0)] + a[(0, 1)] * a[(1, 1)];
    let s11 = a[(1, 0)] * a[(1, 0)] + a[(1, 1)] * a[(1, 1)];
    let gamma2 = 0.5 * (s00 + s11 + ((s00 - s11) * (s00 - s11) + 4.0 * s01 * s01).sqrt());
    let gamma = gamma2.sqrt();
    if !gamma.is_finite() || gamma < f32::EPSILON as f64 {
        return Err(PoseError::DegenerateHomography {
            reason: "homography Jacobian at the plane origin vanishes",
        });
    }
    let rt = a.map(|v| v / gamma);
    // Complete the 2×2 block to orthonormal columns; the sign of (b0, b1) is the flip.
    // Summed as OpenCV does (−x² − y² + 1, not 1 − x² − y²): a face-on marker makes these
    // tiny differences of O(1) numbers, so their rounding decides the last bits of R.
    let b0 = (-(rt[(0, 0)] * rt[(0, 0)]) - rt[(1, 0)] * rt[(1, 0)] + 1.0)
        .max(0.0)
        .sqrt();
    let mut b1 = (-(rt[(0, 1)] * rt[(0, 1)]) - rt[(1, 1)] * rt[(1, 1)] + 1.0)
        .max(0.0)
        .sqrt();
    if -(rt[(0, 0)] * rt[(0, 1)]) - rt[(1, 0)] * rt[(1, 1)] < 0.0 {
        b1 = -b1;
    }
    let complete = |sign: f64| {
        let c0 = Vector3::new(rt[(0, 0)], rt[(1, 0)], sign * b0);
        let c1 = Vector3::new(rt[(0, 1)], rt[(1, 1)], sign * b1);
        let c2 = c0.cross(&c1);
        // Rv·[c0 c1 c2], each entry summed over k = 0, 1, 2 in order.
        Matrix3::from_fn(|i, jj| {
            let c = [c0, c1, c2][jj];
            rv[(i, 0)] * c[0] + rv[(i, 1)] * c[1] + rv[(i, 2)] * c[2]
        })
    };
    let ra = complete(1.0);
    let rb = complete(-1.0);
    let mut out = [ra, rb].map(|rotation| Candidate {
        rotation,
        translation: Vector3::zeros(),
    });
    for c in &mut out {
        c.translation = translation_for(&c.rotation, obj, img)?;
        if !c
            .rotation
            .iter()
            .chain(c.translation.iter())
            .all(|v| v.is_finite())
        {
            return Err(PoseError::NumericalFailure {
                stage: "IPPE rotation and translation",
            });
        }
    }
    Ok(out)
}

/// Least-squares t for a known rotation: each point gives t_x − u·t_z = u·r_z − r_x and
/// t_y − v·t_z = v·r_z − r_y with r = R·(X, Y, 0); the 3×3 normal equations are solved by
/// cofactors.
fn translation_for(
    r: &Matrix3<f64>,
    obj: &[Vector2<f64>],
    img: &[Vector2<f64>],
) -> Result<Vector3<f64>, PoseError> {
    let n = obj.len() as f64;
    let (mut su, mut sv, mut suv2) = (0.0, 0.0, 0.0);
    let (mut b0, mut b1, mut b2) = (0.0, 0.0, 0.0);
    // Accumulated as OpenCV's computeTranslation does (with −u, −v and each increment added
    // term by term), so that the sums round the same way.
    for (o, m) in obj.iter().zip(img) {
        let rx = r[(0, 0)] * o.x + r[(0, 1)] * o.y;
        let ry = r[(1, 0)] * o.x + r[(1, 1)] * o.y;
        let rz = r[(2, 0)] * o.x + r[(2, 1)] * o.y;
        let (nu, nv) = (-m.x, -m.y);
        su += m.x;
        sv += m.y;
        suv2 = suv2 + nu * nu + nv * nv;
        let bx = -nu * rz - rx;
        let by = -nv * rz - ry;
        b0 += bx;
        b1 += by;
        b2 = b2 + nu * bx + nv * by;
    }
    // Normal matrix [[n, 0, −Σu], [0, n, −Σv], [−Σu, −Σv, Σ(u² + v²)]].
    let det = n * n * suv2 - n * sv * sv - n * su * su;
    if !det.is_finite() || det == 0.0 {
        return Err(PoseError::DegenerateHomography {
            reason: "translation normal equations are singular",
        });
    }
    let inv = 1.0 / det;
    let t0 = inv * ((n * suv2 - sv * sv) * b0 + (su * sv) * b1 + (n * su) * b2);
    let t1 = inv * ((sv * su) * b0 + (n * suv2 - su * su) * b1 + (n * sv) * b2);
    let t2 = inv * ((n * su) * b0 + (n * sv) * b1 + (n * n) * b2);
    Ok(Vector3::new(t0, t1, t2))
}

/// Moves the object points to the canonical frame (centroid at the origin, plane z = 0):
/// returns their 2-D coordinates and the transform (R, t) with X_canon = R·X + t.
#[allow(clippy::type_complexity)]
fn canonicalize(
    obj: &[Vector3<f64>],
) -> Result<(Vec<Vector2<f64>>, Matrix3<f64>, Vector3<f64>), PoseError> {
    let n = obj.len() as f64;
    let mut centroid = Vector3::zeros();
    let mut on_z_plane = true;
    for p in obj {
        centroid += p;
        if p.z.abs() > IPPE_SMALL {
            on_z_plane = false;
        }
    }
    centroid /= n;
    let centred: Vec<Vector3<f64>> = obj.iter().map(|p| p - centroid).collect();
    if on_z_plane {
        let pts = centred.iter().map(|p| p.xy()).collect();
        return Ok((pts, Matrix3::identity(), -centroid));
    }
    let extent = centred.iter().map(|p| p.norm()).fold(0.0, f64::max);
    let limit = IPPE_SMALL.max(IPPE_SMALL * extent);
    let aligned = |r: &Matrix3<f64>| -> (Vec<Vector3<f64>>, f64) {
        let pts: Vec<Vector3<f64>> = centred.iter().map(|p| r * p).collect();
        let off = pts.iter().map(|p| p.z.abs()).fold(0.0, f64::max);
        (pts, off)
    };
    // OpenCV's choice: the normal of the first three points, or the scatter's SVD.
    let (a, b, c) = (obj[0], obj[1], obj[2]);
    let normal = (a - b).cross(&(a - c));
    let mut best: Option<(Vec<Vector3<f64>>, Matrix3<f64>, f64)> = None;
    let nrm = (normal.x * normal.x + normal.y * normal.y + normal.z * normal.z).sqrt();
    if nrm > IPPE_SMALL {
        // OpenCV normalizes the normal before rotate_to_z normalizes it again.
        let r = rotate_to_z(&(normal / nrm));
        let (pts, off) = aligned(&r);
        best = Some((pts, r, off));
    }
    if best.as_ref().is_none_or(|b| b.2 > limit) {
        let mut scatter = Matrix3::zeros();
        for p in &centred {
            scatter += p * p.transpose();
        }
        let eig = scatter.symmetric_eigen();
        let k = eig.eigenvalues.imin();
        let r = rotate_to_z(&eig.eigenvectors.column(k).into_owned());
        let (pts, off) = aligned(&r);
        if best.as_ref().is_none_or(|b| off < b.2) {
            best = Some((pts, r, off));
        }
    }
    let Some((pts, r, off)) = best else {
        return Err(PoseError::NumericalFailure {
            stage: "object plane",
        });
    };
    if off.is_nan() || off > limit {
        return Err(PoseError::NotPlanar {
            distance: if off.is_nan() { f64::INFINITY } else { off },
            limit,
        });
    }
    let t = -(r * centroid);
    Ok((pts.iter().map(|p| p.xy()).collect(), r, t))
}

/// Centroid to the origin, mean squared radius to 2: the normalized points and the
/// normalization (scale β, centroid).
fn normalize_isotropic(points: &[Vector2<f64>]) -> (Vec<Vector2<f64>>, f64, Vector2<f64>) {
    let n = points.len() as f64;
    let mean = points.iter().sum::<Vector2<f64>>() / n;
    let kappa = points.iter().fold(0.0, |k, p| {
        let d = p - mean;
        k + d.x * d.x + d.y * d.y
    });
    let beta = (2.0 * n / kappa).sqrt();
    (
        points.iter().map(|p| (p - mean) * beta).collect(),
        beta,
        mean,
    )
}

/// Harker & O'Leary's homography from `src` to `dst` (both normalized isotropically): the
/// third row comes from the null vector of a reduced 2N×3 system, the first two rows from
/// back-substitution; H₂₂ = 1.
fn homography_ho(src: &[Vector2<f64>], dst: &[Vector2<f64>]) -> Result<Matrix3<f64>, PoseError> {
    let n = src.len();
    let (a, beta_a, mean_a) = normalize_isotropic(src);
    let (b, beta_b, mean_b) = normalize_isotropic(dst);
    // Every product below is summed over its inner index in increasing order, as OpenCV's
    // gemm does for these small matrices, so that the rounding matches.
    // Products −b·a per point and their means.
    let c: Vec<[f64; 4]> = a
        .iter()
        .zip(&b)
        .map(|(p, q)| [-q.x * p.x, -q.x * p.y, -q.y * p.x, -q.y * p.y])
        .collect();
    let mut mc = [0.0; 4];
    for ci in &c {
        for k in 0..4 {
            mc[k] += ci[k];
        }
    }
    for m in &mut mc {
        *m /= n as f64;
    }
    // Mx, My (N×3) row by row.
    let mx: Vec<[f64; 3]> = (0..n)
        .map(|i| [c[i][0] - mc[0], c[i][1] - mc[1], -b[i].x])
        .collect();
    let my: Vec<[f64; 3]> = (0..n)
        .map(|i| [c[i][2] - mc[2], c[i][3] - mc[3], -b[i].y])
        .collect();
    // Pseudo-inverse of the 2×N source matrix A: (A·Aᵀ)⁻¹·A.
    let (mut s00, mut s01, mut s10, mut s11) = (0.0, 0.0, 0.0, 0.0);
    for p in &a {
        s00 += p.x * p.x;
        s01 += p.x * p.y;
        s10 += p.y * p.x;
        s11 += p.y * p.y;
    }
    let det = s00 * s11 - s01 * s10;
    let inv = [[s11 / det, -s01 / det], [-s10 / det, s00 / det]];
    let pp: Vec<[f64; 2]> = a
        .iter()
        .map(|p| {
            [
                inv[0][0] * p.x + inv[0][1] * p.y,
                inv[1][0] * p.x + inv[1][1] * p.y,
            ]
        })
        .collect();
    // Bx = Pp·Mx, By = Pp·My (2×3).
    let project = |m: &[[f64; 3]]| -> [[f64; 3]; 2] {
        let mut out = [[0.0; 3]; 2];
        for (r, row) in out.iter_mut().enumerate() {
            for (k, v) in row.iter_mut().enumerate() {
                *v = (0..n).fold(0.0, |s, i| s + pp[i][r] * m[i][k]);
            }
        }
        out
    };
    let bx = project(&mx);
    let by = project(&my);
    // D = [Mx − Aᵀ·Bx; My − Aᵀ·By] (2N×3).
    let mut d = DMatrix::zeros(2 * n, 3);
    for i in 0..n {
        for k in 0..3 {
            d[(i, k)] = mx[i][k] - (a[i].x * bx[0][k] + a[i].y * bx[1][k]);
            d[(i + n, k)] = my[i][k] - (a[i].x * by[0][k] + a[i].y * by[1][k]);
        }
    }
    if !d.iter().all(|v| v.is_finite()) {
        return Err(PoseError::DegenerateHomography {
            reason: "homography system is not finite",
        });
    }
    let svd = d.svd(false, true);
    let Some(vt) = svd.v_t else {
        return Err(PoseError::NumericalFailure {
            stage: "homography SVD",
        });
    };
    let k = svd.singular_values.imin();
    let h789 = [vt[(k, 0)], vt[(k, 1)], vt[(k, 2)]];
    let back =
        |m: &[[f64; 3]; 2], r: usize| -(m[r][0] * h789[0] + m[r][1] * h789[1] + m[r][2] * h789[2]);
    let h3 = -(mc[0] * h789[0] + mc[1] * h789[1]);
    let h6 = -(mc[2] * h789[0] + mc[3] * h789[1]);
    let hn = Matrix3::new(
        back(&bx, 0),
        back(&bx, 1),
        h3,
        back(&by, 0),
        back(&by, 1),
        h6,
        h789[0],
        h789[1],
        h789[2],
    );
    // De-normalize: H = T_b⁻¹ · Hn · T_a.
    let tb = Matrix3::new(
        1.0 / beta_b,
        0.0,
        mean_b.x,
        0.0,
        1.0 / beta_b,
        mean_b.y,
        0.0,
        0.0,
        1.0,
    );
    let ta = Matrix3::new(
        beta_a,
        0.0,
        -beta_a * mean_a.x,
        0.0,
        beta_a,
        -beta_a * mean_a.y,
        0.0,
        0.0,
        1.0,
    );
    let h = mul3(&mul3(&tb, &hn), &ta);
    let h22 = h[(2, 2)];
    if h22.is_nan() || h22.abs() <= f64::EPSILON * h.abs().max() || !h.iter().all(|v| v.is_finite())
    {
        return Err(PoseError::DegenerateHomography {
            reason: "plane homography maps the origin to infinity",
        });
    }
    let h22_inv = 1.0 / h22;
    Ok(h.map(|v| v * h22_inv))
}

/// 3×3 product with each entry summed over k = 0, 1, 2 in order (OpenCV's `Matx` product).
fn mul3(a: &Matrix3<f64>, b: &Matrix3<f64>) -> Matrix3<f64> {
    Matrix3::from_fn(|i, j| a[(i, 0)] * b[(0, j)] + a[(i, 1)] * b[(1, j)] + a[(i, 2)] * b[(2, j)])
}

/// IPPE's rotation-to-vector formula (see the module doc), made safe near 0 and π.
fn rot2vec(r: &Matrix3<f64>) -> Result<Vector3<f64>, PoseError> {
    let trace = r[(0, 0)] + r[(1, 1)] + r[(2, 2)];
    let theta = ((trace - 1.0) / 2.0).clamp(-1.0, 1.0).acos();
    if theta < f32::EPSILON as f64 {
        return Ok(Vector3::zeros());
    }
    let s = theta.sin();
    if s < ROT2VEC_MIN_SIN {
        return Ok(rodrigues_from_rotation(r)?);
    }
    let d = 1.0 / (2.0 * s) * theta;
    Ok(Vector3::new(
        d * (r[(2, 1)] - r[(1, 2)]),
        d * (r[(0, 2)] - r[(2, 0)]),
        d * (r[(1, 0)] - r[(0, 1)]),
    ))
}

/// OpenCV's sorting error: RMS over the 2N normalized coordinates, in `f32`.
fn normalized_error_f32(
    object: &[Vector3<f64>],
    normalized: &[Vector2<f64>],
    rvec: &Vector3<f64>,
    tvec: &Vector3<f64>,
) -> f32 {
    let r = rotation_from_rodrigues(rvec);
    let mut err: f32 = 0.0;
    for (p, m) in object.iter().zip(normalized) {
        let x = r * p + tvec;
        let iz = if x.z != 0.0 { 1.0 / x.z } else { 1.0 };
        let dx = (x.x * iz - m.x) as f32;
        let dy = (x.y * iz - m.y) as f32;
        err += dx * dx + dy * dy;
    }
    (err / (2.0f32 * object.len() as f32)).sqrt()
}

/// Pixel RMSE over 2N coordinates (`solvePnPGeneric`'s `reprojectionError`).
pub(crate) fn pixel_rmse(
    model: &CameraModel,
    object: &[Vector3<f64>],
    pixels: &[Vector2<f64>],
    rvec: &Vector3<f64>,
    tvec: &Vector3<f64>,
) -> Result<f64, PoseError> {
    let proj = Projector::new(model, rvec, tvec)?;
    let mut sum = 0.0;
    for (i, (p, m)) in object.iter().zip(pixels).enumerate() {
        let d = proj.project(i, p)? - m;
        sum += d.x * d.x + d.y * d.y;
    }
    Ok(sum.sqrt() / ((2 * object.len()) as f64).sqrt())
}

/// The first object point at or behind the camera under (R, t), if any.
fn behind(object: &[Vector3<f64>], c: &Candidate) -> Option<(usize, f64)> {
    object.iter().enumerate().find_map(|(i, p)| {
        let z = (c.rotation * p + c.translation).z;
        (z.is_nan() || z <= 0.0).then_some((i, z))
    })
}

/// Rotation vectors, errors, validity and order (step 5).
fn finish(
    model: &CameraModel,
    object: &[Vector3<f64>],
    pixels: &[Vector2<f64>],
    normalized: &[Vector2<f64>],
    candidates: [Candidate; 2],
    mode: UndistortMode,
) -> Result<PosePair, PoseError> {
    let parity = matches!(mode, UndistortMode::OpenCvParity);
    let mut scored = Vec::with_capacity(2);
    let mut first_behind = None;
    for c in &candidates {
        if let Some(b) = behind(object, c) {
            first_behind.get_or_insert(b);
            continue;
        }
        let rvec = if parity {
            rot2vec(&c.rotation)?
        } else {
            rodrigues_from_rotation(&c.rotation)?
        };
        let tvec = c.translation;
        let err_px = pixel_rmse(model, object, pixels, &rvec, &tvec)?;
        let key = if parity {
            normalized_error_f32(object, normalized, &rvec, &tvec) as f64
        } else {
            err_px
        };
        if !(rvec.iter().chain(tvec.iter()).all(|v| v.is_finite()) && err_px.is_finite()) {
            return Err(PoseError::NumericalFailure {
                stage: "pose solution",
            });
        }
        scored.push((
            key,
            PoseSolution {
                rvec,
                tvec,
                reprojection_error_px: err_px,
            },
        ));
    }
    // OpenCV: the first candidate wins ties (`a` first iff err_a <= err_b).
    if scored.len() == 2 && scored[1].0 < scored[0].0 {
        scored.swap(0, 1);
    }
    let mut it = scored.into_iter().map(|s| s.1);
    match it.next() {
        Some(best) => Ok(PosePair {
            best,
            second: it.next(),
            non_convex: false,
        }),
        None => {
            let (index, depth_m) = first_behind.unwrap_or((0, 0.0));
            Err(PoseError::BehindCamera { index, depth_m })
        }
    }
}

/// The rotation of a solution as a matrix (for tests and callers comparing poses).
pub fn rotation_of(solution: &PoseSolution) -> Rotation3<f64> {
    Rotation3::from_matrix_unchecked(rotation_from_rodrigues(&solution.rvec))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::{project_points, Distortion, Intrinsics};

    fn camera(dist: &[f64]) -> CameraModel {
        CameraModel::new(
            Intrinsics::new(900.0, 905.0, 640.0, 360.0, 0.0).unwrap(),
            Distortion::from_coeffs(dist).unwrap(),
        )
        .unwrap()
    }

    fn rot_angle(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
        let ra = rotation_from_rodrigues(a);
        let rb = rotation_from_rodrigues(b);
        // ‖Ra − Rb‖_F = 2√2·sin(θ/2), accurate at small angles (acos is not).
        2.0 * ((ra - rb).norm() / (2.0 * 2f64.sqrt())).min(1.0).asin()
    }

    #[test]
    fn square_recovers_exact_pose_in_both_modes() {
        let model = camera(&[-0.2, 0.05, 0.001, -0.0005, 0.0]);
        let rvec = Vector3::new(2.8, 0.3, -0.2);
        let tvec = Vector3::new(0.1, -0.05, 0.9);
        let obj = marker_object_points(0.08).unwrap();
        let px = project_points(&model, &rvec, &tvec, &obj).unwrap();
        let pair = solve_square(&model, 0.08, &px, UndistortMode::accurate()).unwrap();
        assert!(
            (pair.best.tvec - tvec).norm() < 1e-10 * tvec.norm(),
            "{pair:?} {tvec}"
        );
        assert!(rot_angle(&pair.best.rvec, &rvec) < 1e-9);
        assert!(pair.best.reprojection_error_px < 1e-6);
        assert!(pair.ambiguity() > 1.0);
        let parity = solve_square(&model, 0.08, &px, UndistortMode::OpenCvParity).unwrap();
        assert!((parity.best.tvec - tvec).norm() < 1e-3);
    }

    #[test]
    fn points_behind_the_camera_are_a_named_error() {
        // A floor plane crossing the camera's z = 0 plane: the far points are in front, the
        // near ones behind. Their pinhole pixels (x/z, y/z with z < 0 flips them) fit one
        // homography, but every pose from it puts some of the points behind the camera.
        let model = camera(&[]);
        let rot = Rotation3::from_euler_angles(1.2, 0.1, 0.2);
        let t = Vector3::new(0.1, -0.2, 0.3);
        let obj: Vec<Vector3<f64>> = [
            (-1.0, -1.0),
            (1.0, -1.0),
            (1.0, 1.0),
            (-1.0, 1.0),
            (0.3, -0.4),
            (-0.5, 0.6),
        ]
        .iter()
        .map(|&(x, y)| Vector3::new(x, y, 0.0))
        .collect();
        let cam: Vec<Vector3<f64>> = obj.iter().map(|p| rot * p + t).collect();
        assert!(cam.iter().any(|p| p.z < 0.0) && cam.iter().any(|p| p.z > 0.0));
        let pinhole =
            |p: Vector3<f64>| Vector2::new(900.0 * p.x / p.z + 640.0, 905.0 * p.y / p.z + 360.0);
        let px: Vec<Vector2<f64>> = cam.iter().map(|&p| pinhole(p)).collect();
        // A 2 m square marker across the same plane (OpenCV's corner order: x right, y up).
        let side = 2.0;
        let square: Vec<Vector2<f64>> = [(-1.0, 1.0), (1.0, 1.0), (1.0, -1.0), (-1.0, -1.0)]
            .iter()
            .map(|&(x, y)| pinhole(rot * Vector3::new(x, y, 0.0) + t))
            .collect();
        for mode in [UndistortMode::OpenCvParity, UndistortMode::accurate()] {
            let r = solve_planar(&model, &obj, &px, mode);
            assert!(
                matches!(r, Err(PoseError::BehindCamera { .. })),
                "{mode:?}: {r:?}"
            );
            // Two corners behind flip across the image: a non-convex quadrilateral there.
            let r = solve_square(&model, side, &square, mode);
            assert!(
                matches!(
                    r,
                    Err(PoseError::BehindCamera { .. } | PoseError::DegenerateHomography { .. })
                ),
                "square, {mode:?}: {r:?}"
            );
        }
    }

    #[test]
    fn planar_handles_an_off_origin_tilted_plane() {
        let model = camera(&[]);
        let rvec = Vector3::new(0.4, -2.5, 0.3);
        let tvec = Vector3::new(-0.2, 0.1, 2.0);
        // Points on a tilted plane away from the object origin.
        let plane = Rotation3::from_euler_angles(0.3, -0.2, 0.5);
        let obj: Vec<Vector3<f64>> = [
            (0.0, 0.0),
            (0.3, 0.05),
            (0.25, 0.4),
            (-0.1, 0.3),
            (0.1, 0.2),
        ]
        .iter()
        .map(|&(x, y)| plane * Vector3::new(x, y, 0.0) + Vector3::new(0.1, 0.2, 0.3))
        .collect();
        let px = project_points(&model, &rvec, &tvec, &obj).unwrap();
        let pair = solve_planar(&model, &obj, &px, UndistortMode::OpenCvParity).unwrap();
        assert!((pair.best.tvec - tvec).norm() < 1e-10, "{:?}", pair.best);
        assert!(rot_angle(&pair.best.rvec, &rvec) < 1e-9);
    }

    #[test]
    fn degenerate_inputs_are_named_errors() {
        let model = camera(&[]);
        let good = [
            Vector2::new(600.0, 300.0),
            Vector2::new(700.0, 300.0),
            Vector2::new(700.0, 400.0),
            Vector2::new(600.0, 400.0),
        ];
        let m = UndistortMode::OpenCvParity;
        assert!(matches!(
            solve_square(&model, 0.0, &good, m),
            Err(PoseError::BadSideLength { .. })
        ));
        assert!(matches!(
            solve_square(&model, 0.1, &good[..3], m),
            Err(PoseError::TooFewPoints { .. })
        ));
        let mut nan = good;
        nan[2].x = f64::NAN;
        assert!(matches!(
            solve_square(&model, 0.1, &nan, m),
            Err(PoseError::NotFinite { .. })
        ));
        let mut rep = good;
        rep[1] = rep[0];
        assert!(matches!(
            solve_square(&model, 0.1, &rep, m),
            Err(PoseError::RepeatedPoints { .. })
        ));
        let line: Vec<_> = (0..4)
            .map(|i| Vector2::new(600.0 + 10.0 * i as f64, 300.0))
            .collect();
        assert!(matches!(
            solve_square(&model, 0.1, &line, m),
            Err(PoseError::Collinear { .. })
        ));
        let mut edge = good;
        edge[2] = Vector2::new(800.0, 300.0); // three corners on a line
        assert!(matches!(
            solve_square(&model, 0.1, &edge, m),
            Err(PoseError::DegenerateHomography { .. })
        ));
        let crossed = [good[0], good[2], good[1], good[3]];
        for mode in [m, UndistortMode::accurate()] {
            assert!(matches!(
                solve_square(&model, 0.1, &crossed, mode),
                Err(PoseError::DegenerateHomography { .. })
            ));
            assert!(matches!(
                solve_square(&model, 0.1, &edge, mode),
                Err(PoseError::DegenerateHomography { .. })
            ));
            assert!(matches!(
                solve_square(&model, 0.1, &line, mode),
                Err(PoseError::Collinear { .. })
            ));
        }
        let obj3: Vec<Vector3<f64>> = (0..5)
            .map(|i| Vector3::new(i as f64, (i * i) as f64, (i * i * i) as f64 * 0.1))
            .collect();
        let px5: Vec<_> = (0..5)
            .map(|i| Vector2::new(500.0 + 7.0 * i as f64, 300.0 + (i * i) as f64))
            .collect();
        assert!(matches!(
            solve_planar(&model, &obj3, &px5, m),
            Err(PoseError::NotPlanar { .. })
        ));
        assert!(matches!(
            solve_planar(&model, &obj3[..4], &px5, m),
            Err(PoseError::PointCountMismatch { .. })
        ));
    }

    #[test]
    fn a_foreshortened_marker_is_recovered_to_the_limit_of_f64() {
        // The case CI's random search found (stop 15): 78° from face-on, 17 px across one
        // way. Undistortion that stopped at its 1e-9 px tolerance left one corner 7e-10 px
        // off, and IPPE turned that into a 7.6e-9 rad rotation error.
        let model = camera(&[-0.2, 0.05, 0.0, 0.0, 0.0]);
        let rvec = Vector3::new(3.227564878003477, -0.6951696798121875, -2.107727124646422);
        let tvec = Vector3::new(
            -0.27514129013552224,
            0.021939122663205562,
            0.877651103944062,
        );
        let obj = marker_object_points(0.1).unwrap();
        let px = project_points(&model, &rvec, &tvec, &obj).unwrap();
        let pair = solve_square(&model, 0.1, &px, UndistortMode::accurate()).unwrap();
        assert!((pair.best.tvec - tvec).norm() < 1e-12 * tvec.norm());
        assert!(rot_angle(&pair.best.rvec, &rvec) < 1e-11);
    }

    proptest::proptest! {
        #![proptest_config(crate::test_seed::config(256))]

        #[test]
        fn arbitrary_corners_give_finite_poses_or_errors(
            c in proptest::collection::vec(-1e4f64..1e4, 8),
            side in -1.0f64..2.0,
        ) {
            let model = camera(&[-0.3, 0.1, 0.001, 0.0, -0.02]);
            let px: Vec<Vector2<f64>> = c.chunks(2).map(|p| Vector2::new(p[0], p[1])).collect();
            for mode in [UndistortMode::OpenCvParity, UndistortMode::accurate()] {
                if let Ok(pair) = solve_square(&model, side, &px, mode) {
                    for s in pair.solutions() {
                        proptest::prop_assert!(s.rvec.iter().chain(s.tvec.iter()).all(|v| v.is_finite()));
                        proptest::prop_assert!(s.reprojection_error_px.is_finite());
                    }
                    proptest::prop_assert!(!pair.ambiguity().is_nan());
                }
            }
        }

        #[test]
        fn random_visible_markers_are_recovered(
            tilt in 0.0f64..1.37, azimuth in -3.2f64..3.2, spin in -3.2f64..3.2,
            tx in -0.3f64..0.3, ty in -0.2f64..0.2, tz in 0.4f64..3.0,
        ) {
            // Facing the camera (a half turn about x), spun in its plane, then tilted up to
            // 78.5° about an axis in the image plane: every draw shows the marker's front.
            let axis = nalgebra::Unit::new_normalize(Vector3::new(azimuth.cos(), azimuth.sin(), 0.0));
            let r = nalgebra::Rotation3::from_axis_angle(&axis, tilt)
                * nalgebra::Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
                * nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), spin);
            let rvec = rodrigues_from_rotation(r.matrix()).unwrap();
            let model = camera(&[-0.2, 0.05, 0.0, 0.0, 0.0]);
            let tvec = Vector3::new(tx, ty, tz);
            let obj = marker_object_points(0.1).unwrap();
            let px = project_points(&model, &rvec, &tvec, &obj).unwrap();
            let pair = solve_square(&model, 0.1, &px, UndistortMode::accurate()).unwrap();
            proptest::prop_assert!((pair.best.tvec - tvec).norm() < 1e-9 * tvec.norm());
            proptest::prop_assert!(rot_angle(&pair.best.rvec, &rvec) < 1e-9);
        }
    }

    #[test]
    fn noisy_non_convex_corners_of_an_edge_on_marker_are_fitted_in_accurate_mode() {
        // One of xc_ippe.py's truth poses (OpenCV's IPPE answer is 57° off; its RefineLM
        // from there 0.52°, 7.6 mm): a 7 cm marker 1.5 m away, nearly edge-on, whose noisy
        // corners (σ 0.71 px) form a crossed quadrilateral after undistortion.
        let model = CameraModel::new(
            Intrinsics::new(1400.0, 1395.0, 962.0, 541.0, 0.0).unwrap(),
            Distortion::from_coeffs(&[-0.30, 0.11, 0.0008, -0.0005, -0.02]).unwrap(),
        )
        .unwrap();
        let side = 0.07128;
        let corners = [
            Vector2::new(1632.287128030022, 124.646592853806),
            Vector2::new(1640.0647195284216, 150.8355987280132),
            Vector2::new(1654.6066666420495, 200.82739615133644),
            Vector2::new(1647.6185656972943, 177.48334948379562),
        ];
        let truth_t = Vector3::new(0.809767961666663, -0.44929106870730384, 1.4921868328433145);
        assert!(matches!(
            solve_square(&model, side, &corners, UndistortMode::OpenCvParity),
            Err(PoseError::DegenerateHomography { .. })
        ));
        let pair = solve_square(&model, side, &corners, UndistortMode::accurate()).unwrap();
        assert!(pair.non_convex);
        assert!(pair.best.reprojection_error_px <= NON_CONVEX_FIT_PX);
        let second = pair.second.unwrap();
        assert!(second.reprojection_error_px >= pair.best.reprojection_error_px);
        // Independent check: both fits reproject the corners better than 1 px RMSE, and the
        // best is within 2 cm of the true position (corner noise on a 12 px wide marker).
        assert!(second.reprojection_error_px < 1.0, "{pair:?}");
        assert!((pair.best.tvec - truth_t).norm() < 0.02, "{pair:?}");
        // Refinement keeps the mark.
        let obj = marker_object_points(side).unwrap();
        let r =
            crate::pose::refine_pair(&model, &obj, &corners, &pair, &Default::default()).unwrap();
        assert!(r.non_convex);
    }

    #[test]
    fn ambiguity_is_at_least_one_and_never_nan() {
        let s = |e| PoseSolution {
            rvec: Vector3::zeros(),
            tvec: Vector3::zeros(),
            reprojection_error_px: e,
        };
        let pair = |a, b| PosePair {
            best: s(a),
            second: Some(s(b)),
            non_convex: false,
        };
        assert_eq!(pair(0.0, 0.0).ambiguity(), 1.0);
        assert_eq!(pair(0.0, 1.0).ambiguity(), f64::INFINITY);
        assert_eq!(pair(2.0, 1.0).ambiguity(), 2.0);
        assert_eq!(pair(1.0, 3.0).ambiguity(), 3.0);
    }
}
