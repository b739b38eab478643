//! Planar camera calibration: OpenCV's `calibrateCameraExtended` with our own solver.
//!
//! 1. Start ([`zhang`](super::zhang)): homography per view, closed-form fx, fy with the
//!    principal point at the image centre, zero distortion, the pose of each view from its
//!    homography refined by a few iterations of `solvePnPRefineLM`'s LM (intrinsics fixed).
//! 2. Global Levenberg–Marquardt ([`lm`](super::lm), OpenCV's λ schedule and Marquardt
//!    scaling) over the intrinsics (fx fy cx cy k1 k2 p1 p2 k3 [k4 k5 k6]) and every view's
//!    (rvec, tvec), on the pixel residuals projected − observed, with the analytic Jacobian
//!    of [`Projector::project_with_jacobian`]. The normal equations are accumulated block by
//!    block, views in parallel: U (intrinsic × intrinsic, summed over views), V_i (6 × 6 per
//!    view), W_i (intrinsic × view i). The damped system is solved by the Schur complement
//!    S = U − Σ W_i V_i⁻¹ W_iᵀ (size ≤ 12), so the cost is linear in the number of views.
//!    OpenCV stops after 30 iterations; we iterate to convergence (at most
//!    `max_iterations`), so the RMS is never higher than OpenCV's from the same start.
//! 3. Outputs as OpenCV: RMS = sqrt(Σ‖e‖² / N points); per-view RMS sqrt(Σ_view ‖e‖² / n);
//!    standard deviations sqrt(diag(JᵀJ)⁻¹ · σ²) with σ² = Σ‖e‖² / (2N − free parameters),
//!    the intrinsic block of (JᵀJ)⁻¹ being S⁻¹ (exact, no full inverse needed); 0 for fixed
//!    parameters.
//!
//! The fisheye model ([`CalibrationOptions::lens`] = [`LensModel::Fisheye`], `cv::fisheye`'s
//! k1..k4 with the skew fixed at 0, OpenCV's recommended `RECOMPUTE_EXTRINSIC | FIX_SKEW`
//! baseline) replaces step 1 by an equidistant start whose focal length is measured from the
//! boards ([`fisheye_start`](super::fisheye_start)), then runs the same global LM on all
//! parameters, poses included, which is what `cv2.fisheye.calibrate` approximates by
//! re-initialising the poses after each intrinsic step.
//!
//! Views that cannot take part are set aside before the fit, each with its reason, and the
//! rest calibrate ([`CalibrationResult::rejected`]): no homography (collinear or repeated
//! points), a start pose that puts points behind the camera or outside the lens's field, or
//! a pose Jacobian with cond(J) > [`MAX_POSE_CONDITION`] (OpenCV's `CALIB_CHECK_COND` test,
//! which there aborts the whole calibration).
//!
//! Outlier rule: a view is listed in [`CalibrationResult::outliers`] when its RMS exceeds
//! [`OUTLIER_MEDIAN_FACTOR`] × the median per-view RMS and [`OUTLIER_FLOOR_PX`]. The views
//! are still used; the caller decides whether to drop them and calibrate again.
//!
//! [`check_calibration`] re-scores a model on new views: each pose is found by IPPE and
//! refined by LM with the intrinsics fixed; the verdict is "drift" when the overall RMS
//! exceeds max([`DRIFT_FLOOR_PX`], [`DRIFT_FACTOR`] × the calibration's own RMS).

use super::error::CalibError;
use super::fisheye_start::{fisheye_start, StartPose};
use super::lm::{minimize, LmReport, LmSettings, NormalEquations};
use super::zhang::{extrinsics_from_homography, find_homography, init_intrinsics};
use crate::camera::{
    CameraError, CameraModel, Distortion, ImageSize, Intrinsics, LensModel, PointJacobian,
    Projector, UndistortMode,
};
use crate::pose::{refine_pose_lm, solve_planar, RefineCriteria};
use nalgebra::{DMatrix, DVector, Matrix6, SMatrix, Vector2, Vector3, Vector6};
use rayon::prelude::*;

/// Largest number of intrinsic parameters: fx fy cx cy + 8 distortion coefficients.
const MAX_INTRINSICS: usize = 12;
/// Slots of the intrinsic block.
const FX: usize = 0;
const FY: usize = 1;
const CX: usize = 2;
const CY: usize = 3;
const DIST: usize = 4;

/// A view is an outlier when its RMS exceeds this multiple of the median per-view RMS...
pub const OUTLIER_MEDIAN_FACTOR: f64 = 3.0;
/// ...and this many pixels (so a set of uniformly tiny errors flags nothing).
pub const OUTLIER_FLOOR_PX: f64 = 0.5;
/// [`check_calibration`]'s verdict: drift when the RMS exceeds this multiple of the
/// calibration's RMS...
pub const DRIFT_FACTOR: f64 = 2.0;
/// ...and this many pixels (the reference RMS of a good calibration is often ≈ 0.2 px,
/// while new photos with fixed intrinsics score higher without any drift).
pub const DRIFT_FLOOR_PX: f64 = 1.0;
/// LM iterations refining each view's start pose (OpenCV: 20). The global LM refines the
/// poses again, so a few suffice; more only cost time.
const START_POSE_ITERATIONS: usize = 5;
/// Minimum views for a calibration.
pub const MIN_VIEWS: usize = 3;
/// Minimum points per view (a homography needs 4).
pub const MIN_POINTS: usize = 4;
/// Largest |z| of an object point, metres, for the board to count as planar (OpenCV: 1e-5).
pub const PLANAR_Z_M: f64 = 1e-5;
/// A view is rejected when the condition number of its pose Jacobian at the start exceeds
/// this (OpenCV's `CALIB_CHECK_COND` limit on cond(J)); such a view cannot fix its own pose.
pub const MAX_POSE_CONDITION: f64 = 1e6;

/// One view of a planar board: its points on the board (metres, z = 0) and where they were
/// seen (pixels, OpenCV's pixel-centre convention).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct View {
    /// Board points, metres, z = 0.
    pub object_points: Vec<Vector3<f64>>,
    /// Observed pixels, same order.
    pub image_points: Vec<Vector2<f64>>,
}

/// What to estimate (OpenCV's `CALIB_*` flags) and when to stop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CalibrationOptions {
    /// `CALIB_FIX_K3`: k3 = 0.
    pub fix_k3: bool,
    /// `CALIB_FIX_ASPECT_RATIO`: fx = `aspect_ratio` · fy throughout.
    pub fix_aspect_ratio: bool,
    /// The fixed fx / fy (used only with `fix_aspect_ratio`; positive).
    pub aspect_ratio: f64,
    /// `CALIB_ZERO_TANGENT_DIST`: p1 = p2 = 0.
    pub zero_tangent: bool,
    /// `CALIB_FIX_PRINCIPAL_POINT`: (cx, cy) stays at ((W−1)/2, (H−1)/2).
    pub fix_principal_point: bool,
    /// `CALIB_RATIONAL_MODEL`: 8 coefficients, k4 k5 k6 free.
    pub rational: bool,
    /// The lens model: [`LensModel::Standard`] (OpenCV's `calibrateCamera`) or
    /// [`LensModel::Fisheye`] (`cv::fisheye`'s k1..k4, skew fixed at 0). The fisheye model
    /// takes `fix_aspect_ratio` and `fix_principal_point`, not the standard model's
    /// coefficient options.
    pub lens: LensModel,
    /// Accepted LM iterations at most (OpenCV: 30; we stop earlier on convergence).
    pub max_iterations: usize,
}

impl Default for CalibrationOptions {
    /// OpenCV's flags = 0: fx, fy, cx, cy, k1, k2, p1, p2, k3 free.
    fn default() -> Self {
        Self {
            fix_k3: false,
            fix_aspect_ratio: false,
            aspect_ratio: 1.0,
            zero_tangent: false,
            fix_principal_point: false,
            rational: false,
            lens: LensModel::Standard,
            max_iterations: 200,
        }
    }
}

/// Standard deviations of the intrinsics (OpenCV's `stdDeviationsIntrinsics`), 0 for fixed
/// parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct StdDevs {
    /// σ(fx), pixels.
    pub fx: f64,
    /// σ(fy), pixels.
    pub fy: f64,
    /// σ(cx), pixels.
    pub cx: f64,
    /// σ(cy), pixels.
    pub cy: f64,
    /// σ of each distortion coefficient, in the model's order (k1 k2 p1 p2 k3 [k4 k5 k6];
    /// fisheye k1 k2 k3 k4).
    pub distortion: Vec<f64>,
}

/// A calibration.
#[derive(Debug, Clone, PartialEq)]
pub struct CalibrationResult {
    /// The camera (5 coefficients, 8 with the rational model, 4 for the fisheye model).
    pub model: CameraModel,
    /// Image size the model belongs to.
    pub image_size: ImageSize,
    /// sqrt(Σ‖e‖² / N points), pixels (OpenCV's return value).
    pub rms: f64,
    /// Indices (into the input) of the views the calibration used, in order; the per-view
    /// fields below follow this list.
    pub used_views: Vec<usize>,
    /// Views set aside before the fit, with the reason (no homography, an ill-conditioned
    /// pose, a board the start puts behind the camera).
    pub rejected: Vec<RejectedView>,
    /// Per used view sqrt(Σ‖e‖² / n), pixels (OpenCV's `perViewErrors`).
    pub per_view_rms: Vec<f64>,
    /// Standard deviations of the intrinsics.
    pub std_devs: StdDevs,
    /// Pose of each used view (rvec radians, tvec metres; board → camera).
    pub extrinsics: Vec<(Vector3<f64>, Vector3<f64>)>,
    /// Views whose RMS breaks the outlier rule (see the module doc), indices into the input.
    pub outliers: Vec<usize>,
    /// Accepted LM iterations.
    pub iterations: usize,
    /// True when LM stopped on a tolerance rather than the iteration limit.
    pub converged: bool,
}

/// A view the calibration could not use, and why.
#[derive(Debug, Clone, PartialEq)]
pub struct RejectedView {
    /// Index into the input.
    pub view: usize,
    /// What is wrong with it.
    pub reason: String,
}

/// Board corners of a chessboard with `cols × rows` inner corners and `square_m` squares,
/// row by row (OpenCV's order): corner (r, c) at (c·s, r·s, 0).
pub fn board_object_points(cols: usize, rows: usize, square_m: f64) -> Vec<Vector3<f64>> {
    (0..rows)
        .flat_map(|r| {
            (0..cols).map(move |c| Vector3::new(c as f64 * square_m, r as f64 * square_m, 0.0))
        })
        .collect()
}

fn check_views(views: &[View], min_views: usize) -> Result<usize, CalibError> {
    if views.len() < min_views {
        return Err(CalibError::TooFewViews {
            count: views.len(),
            required: min_views,
        });
    }
    let mut total = 0;
    for (i, v) in views.iter().enumerate() {
        if v.object_points.len() != v.image_points.len() {
            return Err(CalibError::PointCountMismatch {
                view: i,
                object: v.object_points.len(),
                image: v.image_points.len(),
            });
        }
        if v.object_points.len() < MIN_POINTS {
            return Err(CalibError::TooFewPoints {
                view: i,
                count: v.object_points.len(),
                required: MIN_POINTS,
            });
        }
        if !v
            .object_points
            .iter()
            .all(|p| p.iter().all(|x| x.is_finite()))
        {
            return Err(CalibError::NotFinite {
                view: i,
                what: "object point",
            });
        }
        if !v
            .image_points
            .iter()
            .all(|p| p.iter().all(|x| x.is_finite()))
        {
            return Err(CalibError::NotFinite {
                view: i,
                what: "image point",
            });
        }
        if let Some((index, p)) = v
            .object_points
            .iter()
            .enumerate()
            .find(|(_, p)| p.z.abs() > PLANAR_Z_M)
        {
            return Err(CalibError::NotPlanar {
                view: i,
                index,
                z: p.z,
            });
        }
        total += v.object_points.len();
    }
    Ok(total)
}

/// Which intrinsic slots are free, and how fx follows fy.
#[derive(Debug, Clone)]
struct Layout {
    /// Number of intrinsic slots (4 + distortion length).
    n_intr: usize,
    /// Distortion length (5 or 8).
    n_dist: usize,
    /// Free intrinsic slots.
    free: Vec<usize>,
    /// fx = ratio · fy when set.
    aspect: Option<f64>,
    /// The fisheye model (4 coefficients k1..k4).
    fisheye: bool,
}

impl Layout {
    fn new(options: &CalibrationOptions) -> Self {
        let fisheye = options.lens == LensModel::Fisheye;
        let n_dist = if fisheye {
            4
        } else if options.rational {
            8
        } else {
            5
        };
        let n_intr = DIST + n_dist;
        let mut fixed = [false; MAX_INTRINSICS];
        if options.fix_aspect_ratio {
            fixed[FX] = true;
        }
        if options.fix_principal_point {
            fixed[CX] = true;
            fixed[CY] = true;
        }
        if options.zero_tangent && !fisheye {
            fixed[DIST + 2] = true;
            fixed[DIST + 3] = true;
        }
        if options.fix_k3 && !fisheye {
            fixed[DIST + 4] = true;
        }
        let free = (0..n_intr).filter(|&i| !fixed[i]).collect();
        Self {
            n_intr,
            n_dist,
            free,
            aspect: options.fix_aspect_ratio.then_some(options.aspect_ratio),
            fisheye,
        }
    }

    /// The camera from the intrinsic slots of `params`.
    fn model(&self, params: &[f64]) -> Result<CameraModel, CameraError> {
        let fy = params[FY];
        let fx = self.aspect.map_or(params[FX], |a| a * fy);
        let k = Intrinsics::new(fx, fy, params[CX], params[CY], 0.0)?;
        let d = if self.fisheye {
            let c = &params[DIST..DIST + 4];
            Distortion::fisheye([c[0], c[1], c[2], c[3]])?
        } else {
            Distortion::from_coeffs(&params[DIST..DIST + self.n_dist])?
        };
        CameraModel::new(k, d)
    }
}

/// One view's share of the normal equations.
#[derive(Debug, Clone)]
struct ViewBlock {
    u: SMatrix<f64, MAX_INTRINSICS, MAX_INTRINSICS>,
    w: SMatrix<f64, MAX_INTRINSICS, 6>,
    v: Matrix6<f64>,
    g_intr: SMatrix<f64, MAX_INTRINSICS, 1>,
    g_pose: Vector6<f64>,
    cost: f64,
}

fn pose_of(params: &[f64], base: usize) -> (Vector3<f64>, Vector3<f64>) {
    (
        Vector3::new(params[base], params[base + 1], params[base + 2]),
        Vector3::new(params[base + 3], params[base + 4], params[base + 5]),
    )
}

/// Σ‖e‖² of one view.
fn view_cost(
    model: &CameraModel,
    view: &View,
    rvec: &Vector3<f64>,
    tvec: &Vector3<f64>,
) -> Option<f64> {
    let proj = Projector::new(model, rvec, tvec).ok()?;
    let mut sum = 0.0;
    for (i, (m, p)) in view
        .object_points
        .iter()
        .zip(&view.image_points)
        .enumerate()
    {
        sum += (proj.project(i, m).ok()? - p).norm_squared();
    }
    sum.is_finite().then_some(sum)
}

fn view_block(
    layout: &Layout,
    model: &CameraModel,
    view: &View,
    rvec: &Vector3<f64>,
    tvec: &Vector3<f64>,
) -> Option<ViewBlock> {
    let proj = Projector::new(model, rvec, tvec).ok()?;
    let mut b = ViewBlock {
        u: SMatrix::zeros(),
        w: SMatrix::zeros(),
        v: Matrix6::zeros(),
        g_intr: SMatrix::zeros(),
        g_pose: Vector6::zeros(),
        cost: 0.0,
    };
    let mut pj = PointJacobian::default();
    let n_dist = layout.n_dist;
    let ni = layout.n_intr;
    let nt = ni + 6;
    // Upper triangle of [intrinsics | pose]ᵀ[intrinsics | pose] and the gradient, summed
    // over the view's points with plain loops (the blocks are split out at the end).
    let mut h = [[0.0f64; MAX_INTRINSICS + 6]; MAX_INTRINSICS + 6];
    let mut g = [0.0f64; MAX_INTRINSICS + 6];
    for (i, (m, p)) in view
        .object_points
        .iter()
        .zip(&view.image_points)
        .enumerate()
    {
        let e = proj.project_with_jacobian(i, m, &mut pj).ok()? - p;
        b.cost += e.norm_squared();
        let mut j = [[0.0f64; MAX_INTRINSICS + 6]; 2];
        j[0][FX] = pj.focal[(0, 0)];
        j[1][FY] = pj.focal[(1, 1)];
        j[0][CX] = 1.0;
        j[1][CY] = 1.0;
        for c in 0..n_dist {
            j[0][DIST + c] = pj.distortion[(0, c)];
            j[1][DIST + c] = pj.distortion[(1, c)];
        }
        if let Some(a) = layout.aspect {
            // fx = a·fy: ∂/∂fy gains a·∂/∂fx.
            for row in &mut j {
                row[FY] += a * row[FX];
                row[FX] = 0.0;
            }
        }
        for (r, row) in j.iter_mut().enumerate() {
            for c in 0..3 {
                row[ni + c] = pj.rvec[(r, c)];
                row[ni + 3 + c] = pj.tvec[(r, c)];
            }
        }
        // 5 coefficients: 15 slots; 8: 18 (the whole arrays; unused slots stay zero).
        if nt == 4 + 5 + 6 {
            accumulate::<{ 4 + 5 + 6 }>(&mut h, &mut g, &j, &e);
        } else {
            accumulate::<{ MAX_INTRINSICS + 6 }>(&mut h, &mut g, &j, &e);
        }
    }
    for (a, h_row) in h.iter().enumerate().take(nt) {
        for (c, &v) in h_row.iter().enumerate().take(nt).skip(a) {
            match (a < ni, c < ni) {
                (true, true) => {
                    b.u[(a, c)] = v;
                    b.u[(c, a)] = v;
                }
                (true, false) => b.w[(a, c - ni)] = v,
                _ => {
                    b.v[(a - ni, c - ni)] = v;
                    b.v[(c - ni, a - ni)] = v;
                }
            }
        }
        if a < ni {
            b.g_intr[a] = g[a];
        } else {
            b.g_pose[a - ni] = g[a];
        }
    }
    b.cost.is_finite().then_some(b)
}

/// Adds one point's JᵀJ (upper triangle) and Jᵀe to `h` and `g` over the first `NT` slots.
/// `NT` is a constant so that the loops need no bounds checks and unroll.
#[inline(always)]
fn accumulate<const NT: usize>(
    h: &mut [[f64; MAX_INTRINSICS + 6]; MAX_INTRINSICS + 6],
    g: &mut [f64; MAX_INTRINSICS + 6],
    j: &[[f64; MAX_INTRINSICS + 6]; 2],
    e: &Vector2<f64>,
) {
    let (j0, j1) = (&j[0], &j[1]);
    for a in 0..NT {
        let (x0, x1) = (j0[a], j1[a]);
        if x0 == 0.0 && x1 == 0.0 {
            continue;
        }
        let row = &mut h[a];
        for c in a..NT {
            row[c] += x0 * j0[c] + x1 * j1[c];
        }
        g[a] += x0 * e.x + x1 * e.y;
    }
}

/// The calibration's normal equations in blocks.
struct Problem<'a> {
    views: &'a [View],
    layout: Layout,
    blocks: Vec<ViewBlock>,
    u: SMatrix<f64, MAX_INTRINSICS, MAX_INTRINSICS>,
    g: SMatrix<f64, MAX_INTRINSICS, 1>,
}

impl Problem<'_> {
    fn n_params(&self) -> usize {
        self.layout.n_intr + 6 * self.views.len()
    }

    /// S = U_d − Σ W_i V_i,d⁻¹ W_iᵀ on the free intrinsics, the reduced right-hand side, and
    /// each V_i,d's Cholesky factor. `lambda` = 0 gives the undamped complement.
    #[allow(clippy::type_complexity)]
    fn schur(
        &self,
        lambda: f64,
    ) -> Option<(
        DMatrix<f64>,
        DVector<f64>,
        Vec<nalgebra::Cholesky<f64, nalgebra::U6>>,
    )> {
        let free = &self.layout.free;
        let mut s_full = self.u;
        for i in 0..MAX_INTRINSICS {
            s_full[(i, i)] *= 1.0 + lambda;
        }
        let mut rhs_full = self.g;
        let mut factors = Vec::with_capacity(self.blocks.len());
        for b in &self.blocks {
            let mut v = b.v;
            for i in 0..6 {
                v[(i, i)] *= 1.0 + lambda;
            }
            let ch = v.cholesky()?;
            let vinv_wt = ch.solve(&b.w.transpose());
            s_full -= b.w * vinv_wt;
            rhs_full -= b.w * ch.solve(&b.g_pose);
            factors.push(ch);
        }
        // Fixed slots' rows and columns are dropped (their entries never mix into the free
        // ones).
        let nf = free.len();
        let s = DMatrix::from_fn(nf, nf, |r, c| s_full[(free[r], free[c])]);
        let rhs = DVector::from_fn(nf, |r, _| rhs_full[free[r]]);
        Some((s, rhs, factors))
    }
}

impl NormalEquations for Problem<'_> {
    fn len(&self) -> usize {
        self.n_params()
    }

    fn cost(&mut self, params: &[f64]) -> Option<f64> {
        let model = self.layout.model(params).ok()?;
        let base = self.layout.n_intr;
        self.views
            .par_iter()
            .enumerate()
            .map(|(i, v)| {
                let (r, t) = pose_of(params, base + 6 * i);
                view_cost(&model, v, &r, &t)
            })
            .collect::<Option<Vec<f64>>>()
            .map(|c| c.iter().sum())
    }

    fn linearize(&mut self, params: &[f64]) -> Option<f64> {
        let model = self.layout.model(params).ok()?;
        let base = self.layout.n_intr;
        let layout = &self.layout;
        self.blocks = self
            .views
            .par_iter()
            .enumerate()
            .map(|(i, v)| {
                let (r, t) = pose_of(params, base + 6 * i);
                view_block(layout, &model, v, &r, &t)
            })
            .collect::<Option<Vec<_>>>()?;
        self.u = SMatrix::zeros();
        self.g = SMatrix::zeros();
        let mut cost = 0.0;
        for b in &self.blocks {
            self.u += b.u;
            self.g += b.g_intr;
            cost += b.cost;
        }
        Some(cost)
    }

    fn solve_damped(&mut self, lambda: f64, delta: &mut [f64]) -> bool {
        let Some((s, rhs, factors)) = self.schur(lambda) else {
            return false;
        };
        let Some(d_intr) = super::lm::solve_spd(s, &rhs) else {
            return false;
        };
        delta.iter_mut().for_each(|d| *d = 0.0);
        let free = &self.layout.free;
        let mut full = SMatrix::<f64, MAX_INTRINSICS, 1>::zeros();
        for (k, &slot) in free.iter().enumerate() {
            full[slot] = d_intr[k];
            delta[slot] = d_intr[k];
        }
        let base = self.layout.n_intr;
        for (i, (b, ch)) in self.blocks.iter().zip(&factors).enumerate() {
            let d = ch.solve(&(b.g_pose - b.w.transpose() * full));
            delta[base + 6 * i..base + 6 * i + 6].copy_from_slice(d.as_slice());
        }
        true
    }
}

/// Calibrates a camera from views of a planar board (see the module doc).
///
/// ```
/// use nalgebra::Vector3;
/// use overcam::calib::{board_object_points, calibrate, CalibrationOptions, View};
/// use overcam::camera::{project_points, CameraModel, Distortion, ImageSize, Intrinsics};
///
/// let truth = CameraModel::new(
///     Intrinsics::new(800.0, 790.0, 322.0, 241.0, 0.0)?,
///     Distortion::from_coeffs(&[-0.2, 0.05, 0.001, -0.0005, 0.0])?,
/// )?;
/// let board = board_object_points(9, 6, 0.025);
/// let views: Vec<View> = [(0.3, 0.1), (-0.2, 0.35), (0.1, -0.4), (-0.35, -0.2)]
///     .iter()
///     .map(|&(a, b)| {
///         let rvec = Vector3::new(a, b, 0.1);
///         let tvec = Vector3::new(-0.1, -0.06, 0.5);
///         let image_points = project_points(&truth, &rvec, &tvec, &board).unwrap();
///         View { object_points: board.clone(), image_points }
///     })
///     .collect();
/// let result = calibrate(&views, ImageSize::new(640, 480)?, &CalibrationOptions::default())?;
/// assert!((result.model.intrinsics.fx - 800.0).abs() < 1e-3);
/// assert!(result.rms < 1e-6);
/// # Ok::<(), overcam::Error>(())
/// ```
///
/// # Errors
/// [`CalibError::TooFewViews`] (< 3), [`CalibError::TooFewPoints`] (< 4 in a view),
/// [`CalibError::PointCountMismatch`], [`CalibError::NotFinite`], [`CalibError::NotPlanar`],
/// [`CalibError::DegenerateHomography`], [`CalibError::DegenerateViews`] (e.g. every board
/// parallel to the image plane), [`CalibError::TooManyParameters`],
/// [`CalibError::BadOption`], [`CalibError::Evaluation`].
pub fn calibrate(
    views: &[View],
    image_size: ImageSize,
    options: &CalibrationOptions,
) -> Result<CalibrationResult, CalibError> {
    if options.fix_aspect_ratio && !(options.aspect_ratio.is_finite() && options.aspect_ratio > 0.0)
    {
        return Err(CalibError::BadOption {
            name: "aspect_ratio",
            value: options.aspect_ratio,
            requirement: "finite and positive",
        });
    }
    if options.max_iterations == 0 {
        return Err(CalibError::BadOption {
            name: "max_iterations",
            value: 0.0,
            requirement: "at least 1",
        });
    }
    let fisheye = options.lens == LensModel::Fisheye;
    if fisheye && (options.rational || options.fix_k3 || options.zero_tangent) {
        return Err(CalibError::IncompatibleOptions {
            reason: "the fisheye model has k1..k4 only: no rational model, fix_k3 or \
                     zero_tangent",
        });
    }
    check_views(views, MIN_VIEWS)?;
    let layout = Layout::new(options);

    // 1. Start: intrinsics and a pose per view; views without one are set aside.
    let (k0, start_poses) = if fisheye {
        let s = fisheye_start(views, image_size, layout.aspect);
        let fx = layout.aspect.map_or(s.f, |a| a * s.f);
        let k0 = Intrinsics::new(fx, s.f, s.c.x, s.c.y, 0.0).map_err(|e| {
            CalibError::DegenerateViews {
                reason: format!("the fisheye start has no focal length: {e}"),
            }
        })?;
        (k0, s.poses)
    } else {
        let homographies: Vec<Option<_>> = views
            .par_iter()
            .map(|v| {
                let obj: Vec<Vector2<f64>> = v.object_points.iter().map(|p| p.xy()).collect();
                find_homography(&obj, &v.image_points, true)
            })
            .collect();
        let good: Vec<_> = homographies.iter().flatten().copied().collect();
        if good.len() < MIN_VIEWS {
            let first = homographies.iter().position(Option::is_none).unwrap_or(0);
            return Err(CalibError::DegenerateHomography { view: first });
        }
        let k0 = init_intrinsics(&good, image_size, layout.aspect)?;
        let poses = homographies
            .iter()
            .map(|h| {
                let h =
                    h.ok_or_else(|| "no homography (points collinear or repeated)".to_string())?;
                extrinsics_from_homography(&k0, &h)
                    .ok_or_else(|| "degenerate homography".to_string())
            })
            .collect();
        (k0, poses)
    };
    let eval_err = |view: usize, e: &dyn std::fmt::Display| CalibError::Evaluation {
        view,
        reason: e.to_string(),
    };
    let start_distortion = if fisheye {
        Distortion::fisheye([0.0; 4])
    } else {
        Distortion::from_coeffs(&[0.0; 5])
    }
    .map_err(|e| eval_err(0, &e))?;
    let start_model = CameraModel::new(k0, start_distortion).map_err(|e| eval_err(0, &e))?;
    let checked: Vec<StartPose> = views
        .par_iter()
        .zip(start_poses)
        .map(|(v, pose)| {
            let (r, t) = pose?;
            let (r, t) = refine_pose_lm(
                &start_model,
                &v.object_points,
                &v.image_points,
                &r,
                &t,
                &RefineCriteria {
                    max_iterations: START_POSE_ITERATIONS,
                    ..RefineCriteria::default()
                },
            )
            .map_or((r, t), |p| (p.solution.rvec, p.solution.tvec));
            pose_condition(&start_model, v, &r, &t)?;
            Ok((r, t))
        })
        .collect();
    let mut used_views = Vec::new();
    let mut rejected = Vec::new();
    let mut poses = Vec::new();
    for (i, c) in checked.into_iter().enumerate() {
        match c {
            Ok(p) => {
                used_views.push(i);
                poses.push(p);
            }
            Err(reason) => rejected.push(RejectedView { view: i, reason }),
        }
    }
    if used_views.len() < MIN_VIEWS {
        return Err(CalibError::TooFewUsableViews {
            usable: used_views.len(),
            required: MIN_VIEWS,
            rejected: rejected
                .iter()
                .map(|r| format!("view {}: {}", r.view, r.reason))
                .collect::<Vec<_>>()
                .join("; "),
        });
    }
    let used: Vec<View> = used_views.iter().map(|&i| views[i].clone()).collect();
    let views = &used[..];
    let total: usize = views.iter().map(|v| v.object_points.len()).sum();
    let n_free = layout.free.len() + 6 * views.len();
    if n_free >= 2 * total {
        return Err(CalibError::TooManyParameters {
            free: n_free,
            observations: 2 * total,
        });
    }

    let mut params = vec![0.0; layout.n_intr + 6 * views.len()];
    params[FX] = k0.fx;
    params[FY] = k0.fy;
    params[CX] = k0.cx;
    params[CY] = k0.cy;
    for (i, (r, t)) in poses.iter().enumerate() {
        let b = layout.n_intr + 6 * i;
        params[b..b + 3].copy_from_slice(r.as_slice());
        params[b + 3..b + 6].copy_from_slice(t.as_slice());
    }

    // 2. Global LM.
    let mut problem = Problem {
        views,
        layout: layout.clone(),
        blocks: Vec::new(),
        u: SMatrix::zeros(),
        g: SMatrix::zeros(),
    };
    let settings = LmSettings {
        max_iterations: options.max_iterations,
        ..LmSettings::default()
    };
    let report: LmReport =
        minimize(&mut problem, &mut params, &settings).ok_or_else(|| CalibError::Evaluation {
            view: 0,
            reason:
                "a board point is behind the camera or projects to a non-finite pixel at the start"
                    .into(),
        })?;
    if let Some(a) = layout.aspect {
        params[FX] = a * params[FY];
    }

    // 3. Outputs at the final parameters (`minimize` leaves the last linearisation there).
    let model = layout.model(&params).map_err(|e| eval_err(0, &e))?;
    let mut per_view_rms = Vec::with_capacity(views.len());
    let mut extrinsics = Vec::with_capacity(views.len());
    let mut sum_sq = 0.0;
    for (i, v) in views.iter().enumerate() {
        let (r, t) = pose_of(&params, layout.n_intr + 6 * i);
        let c = view_cost(&model, v, &r, &t)
            .ok_or_else(|| eval_err(i, &"non-finite final projection"))?;
        sum_sq += c;
        per_view_rms.push((c / v.object_points.len() as f64).sqrt());
        extrinsics.push((r, t));
    }
    let rms = (sum_sq / total as f64).sqrt();
    let std_devs = std_devs(&problem, sum_sq, total, n_free);
    let outliers = outliers(&per_view_rms)
        .into_iter()
        .map(|i| used_views[i])
        .collect();
    Ok(CalibrationResult {
        model,
        image_size,
        rms,
        used_views,
        rejected,
        per_view_rms,
        std_devs,
        extrinsics,
        outliers,
        iterations: report.iterations,
        converged: report.converged,
    })
}

/// The undistortion of a re-check's start pose: OpenCV's for the standard model; for the
/// fisheye model the accurate inversion, since OpenCV's gives up towards 90°.
fn start_mode(model: &CameraModel) -> UndistortMode {
    if model.distortion.is_fisheye() {
        UndistortMode::Accurate {
            max_iterations: 50,
            tolerance_px: 1e-9,
        }
    } else {
        UndistortMode::OpenCvParity
    }
}

/// Fisheye views whose board reaches 90° from the axis have no IPPE start on all points (the
/// pinhole-normalised points run to infinity there): start from the corners within
/// [`CENTRAL_SUBSET_DEG`] instead; LM then fits every point.
fn central_subset_pose(model: &CameraModel, view: &View) -> Option<crate::pose::PosePair> {
    use crate::camera::fisheye::ray_from_pixel;
    model.distortion.fisheye_coeffs()?;
    let limit = CENTRAL_SUBSET_DEG.to_radians().cos();
    let (obj, img): (Vec<_>, Vec<_>) = view
        .object_points
        .iter()
        .zip(&view.image_points)
        .filter(|(_, p)| ray_from_pixel(model, **p).is_ok_and(|r| r.z > limit))
        .map(|(o, p)| (*o, *p))
        .unzip();
    if obj.len() < MIN_POINTS {
        return None;
    }
    solve_planar(model, &obj, &img, start_mode(model)).ok()
}

/// Angle from the axis (degrees) within which a fisheye view's corners start its pose when
/// the whole board does not.
pub const CENTRAL_SUBSET_DEG: f64 = 85.0;

/// Rejects a view whose pose cannot be pinned down at the start: a point the start puts
/// behind the camera or outside the lens's field, or a pose Jacobian with
/// cond(J) > [`MAX_POSE_CONDITION`] (cond(J) = sqrt(cond(JᵀJ))).
fn pose_condition(
    model: &CameraModel,
    view: &View,
    rvec: &Vector3<f64>,
    tvec: &Vector3<f64>,
) -> Result<(), String> {
    let proj = Projector::new(model, rvec, tvec).map_err(|e| format!("start pose: {e}"))?;
    let mut pj = PointJacobian::default();
    let mut jtj = Matrix6::<f64>::zeros();
    for (i, m) in view.object_points.iter().enumerate() {
        proj.project_with_jacobian(i, m, &mut pj)
            .map_err(|e| format!("at the start pose: {e}"))?;
        let mut j = nalgebra::Matrix2x6::<f64>::zeros();
        j.fixed_view_mut::<2, 3>(0, 0).copy_from(&pj.rvec);
        j.fixed_view_mut::<2, 3>(0, 3).copy_from(&pj.tvec);
        jtj += j.transpose() * j;
    }
    let eig = jtj.symmetric_eigen().eigenvalues;
    let (lo, hi) = (eig.min(), eig.max());
    let cond = if lo > 0.0 {
        (hi / lo).sqrt()
    } else {
        f64::INFINITY
    };
    if cond.is_nan() || cond > MAX_POSE_CONDITION {
        return Err(format!(
            "ill-conditioned pose: cond(J) = {cond:.3e} > {MAX_POSE_CONDITION:.0e} (points \
             nearly collinear, or the board edge-on)"
        ));
    }
    Ok(())
}

/// OpenCV's standard deviations from the undamped Schur complement's inverse.
fn std_devs(problem: &Problem, sum_sq: f64, total: usize, n_free: usize) -> StdDevs {
    let layout = &problem.layout;
    let mut sd = [0.0; MAX_INTRINSICS];
    let sigma2 = sum_sq / (2 * total - n_free) as f64;
    if let Some((s, _, _)) = problem.schur(0.0) {
        let svd = s.svd(true, true);
        let smax = svd.singular_values.max();
        if let Ok(inv) = svd.pseudo_inverse(smax * 1e-15) {
            for (k, &slot) in layout.free.iter().enumerate() {
                let v = (inv[(k, k)] * sigma2).sqrt();
                sd[slot] = if v.is_finite() { v } else { 0.0 };
            }
        }
    }
    StdDevs {
        fx: sd[FX],
        fy: sd[FY],
        cx: sd[CX],
        cy: sd[CY],
        distortion: sd[DIST..DIST + layout.n_dist].to_vec(),
    }
}

fn median(values: &[f64]) -> f64 {
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n == 0 {
        0.0
    } else if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

fn outliers(per_view_rms: &[f64]) -> Vec<usize> {
    let limit = (OUTLIER_MEDIAN_FACTOR * median(per_view_rms)).max(OUTLIER_FLOOR_PX);
    per_view_rms
        .iter()
        .enumerate()
        .filter(|(_, &r)| r > limit)
        .map(|(i, _)| i)
        .collect()
}

/// A calibration re-scored on new views.
#[derive(Debug, Clone, PartialEq)]
pub struct CheckResult {
    /// sqrt(Σ‖e‖² / N points) over all views, pixels.
    pub rms: f64,
    /// Per view sqrt(Σ‖e‖² / n), pixels.
    pub per_view_rms: Vec<f64>,
    /// Pose of each view (board → camera).
    pub extrinsics: Vec<(Vector3<f64>, Vector3<f64>)>,
    /// The RMS above which the calibration is said to have drifted, pixels.
    pub threshold_px: f64,
    /// True when `rms > threshold_px`.
    pub drifted: bool,
}

/// Re-scores `model` on new views: each view's pose is estimated (IPPE, then LM with the
/// intrinsics fixed) and its reprojection RMS reported. `reference_rms` is the
/// calibration's own RMS when known; the drift threshold is
/// max([`DRIFT_FLOOR_PX`], [`DRIFT_FACTOR`] × reference).
///
/// # Errors
/// As [`calibrate`]'s input checks (at least 1 view), [`CalibError::Evaluation`] when a
/// view's pose cannot be found.
pub fn check_calibration(
    model: &CameraModel,
    views: &[View],
    reference_rms: Option<f64>,
) -> Result<CheckResult, CalibError> {
    let total = check_views(views, 1)?;
    let results = views
        .par_iter()
        .enumerate()
        .map(|(i, v)| {
            let pair =
                match solve_planar(model, &v.object_points, &v.image_points, start_mode(model)) {
                    Ok(p) => p,
                    Err(e) => {
                        central_subset_pose(model, v).ok_or_else(|| CalibError::Evaluation {
                            view: i,
                            reason: e.to_string(),
                        })?
                    }
                };
            let criteria = RefineCriteria {
                max_iterations: 50,
                ..RefineCriteria::default()
            };
            let (r, t) = match refine_pose_lm(
                model,
                &v.object_points,
                &v.image_points,
                &pair.best.rvec,
                &pair.best.tvec,
                &criteria,
            ) {
                Ok(p) => (p.solution.rvec, p.solution.tvec),
                Err(_) => (pair.best.rvec, pair.best.tvec),
            };
            let c = view_cost(model, v, &r, &t).ok_or_else(|| CalibError::Evaluation {
                view: i,
                reason: "non-finite projection".into(),
            })?;
            Ok((c, r, t))
        })
        .collect::<Result<Vec<_>, CalibError>>()?;
    let sum: f64 = results.iter().map(|r| r.0).sum();
    let rms = (sum / total as f64).sqrt();
    let threshold_px = reference_rms
        .filter(|r| r.is_finite() && *r >= 0.0)
        .map_or(DRIFT_FLOOR_PX, |r| (DRIFT_FACTOR * r).max(DRIFT_FLOOR_PX));
    Ok(CheckResult {
        rms,
        per_view_rms: results
            .iter()
            .zip(views)
            .map(|(r, v)| (r.0 / v.object_points.len() as f64).sqrt())
            .collect(),
        extrinsics: results.iter().map(|r| (r.1, r.2)).collect(),
        threshold_px,
        drifted: rms > threshold_px,
    })
}

/// Where [`spread_views`] puts a 9x6 board (4 cm squares): depth (metres), rotation vector
/// components up to ± these (radians), and lateral offsets as multiples of the depth.
#[cfg(test)]
pub(crate) struct Spread {
    pub depth_m: (f64, f64),
    pub rotation_rad: [f64; 3],
    pub x_per_depth: (f64, f64),
    pub y_per_depth: (f64, f64),
}

/// `n` views of a 9x6 board drawn from `seed` within `spread`, each kept only when every
/// corner is at least 2 px inside the image, with Gaussian noise of `noise_px` per
/// coordinate (test data shared by the calibration and model-selection tests).
#[cfg(test)]
pub(crate) fn spread_views(
    model: &CameraModel,
    size: ImageSize,
    n: usize,
    noise_px: f64,
    seed: u64,
    spread: &Spread,
) -> Vec<View> {
    use crate::camera::project_points;
    let board = board_object_points(9, 6, 0.04);
    let mut rng = crate::test_seed::TestRng::new(seed);
    let mut out = Vec::new();
    let [rx, ry, rz] = spread.rotation_rad;
    while out.len() < n {
        let z = rng.range(spread.depth_m.0, spread.depth_m.1);
        let rvec = Vector3::new(rng.range(-rx, rx), rng.range(-ry, ry), rng.range(-rz, rz));
        let tvec = Vector3::new(
            rng.range(spread.x_per_depth.0, spread.x_per_depth.1) * z,
            rng.range(spread.y_per_depth.0, spread.y_per_depth.1) * z,
            z,
        );
        let Ok(pts) = project_points(model, &rvec, &tvec, &board) else {
            continue;
        };
        let inside = pts.iter().all(|p| {
            p.x >= 2.0
                && p.y >= 2.0
                && p.x <= f64::from(size.width) - 3.0
                && p.y <= f64::from(size.height) - 3.0
        });
        if inside {
            out.push(View {
                object_points: board.clone(),
                image_points: pts
                    .into_iter()
                    .map(|p| p + Vector2::new(rng.gaussian(), rng.gaussian()) * noise_px)
                    .collect(),
            });
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::project_points;
    use crate::test_seed::TestRng;

    fn truth() -> CameraModel {
        CameraModel::new(
            Intrinsics::new(1400.0, 1390.0, 965.0, 530.0, 0.0).unwrap(),
            Distortion::from_coeffs(&[-0.32, 0.14, 0.0012, -0.0008, -0.03]).unwrap(),
        )
        .unwrap()
    }

    fn views(model: &CameraModel, n: usize, noise_px: f64, seed: u64) -> Vec<View> {
        let board = board_object_points(9, 6, 0.03);
        let mut rng = TestRng::new(seed);
        (0..n)
            .map(|_| {
                let rvec = Vector3::new(
                    rng.range(-0.5, 0.5),
                    rng.range(-0.5, 0.5),
                    rng.range(-0.3, 0.3),
                );
                let tvec = Vector3::new(
                    rng.range(-0.25, 0.05),
                    rng.range(-0.15, 0.0),
                    rng.range(0.45, 0.8),
                );
                let image_points = project_points(model, &rvec, &tvec, &board)
                    .unwrap()
                    .into_iter()
                    .map(|p| p + Vector2::new(rng.gaussian(), rng.gaussian()) * noise_px)
                    .collect();
                View {
                    object_points: board.clone(),
                    image_points,
                }
            })
            .collect()
    }

    fn size() -> ImageSize {
        ImageSize::new(1920, 1080).unwrap()
    }

    /// The Schur-complement step equals the dense solve of the full damped normal equations
    /// built from `project_points_with_jacobian` (OpenCV's column layout).
    #[test]
    fn schur_step_equals_the_dense_solve() {
        use crate::camera::{project_points_with_jacobian, JACOBIAN_DISTORTION};
        let t = truth();
        let vs = views(&t, 4, 0.3, 9);
        let options = CalibrationOptions {
            fix_k3: true,
            ..CalibrationOptions::default()
        };
        let layout = Layout::new(&options);
        let mut params = vec![0.0; layout.n_intr + 24];
        let k = t.intrinsics;
        params[..4].copy_from_slice(&[k.fx * 1.01, k.fy * 0.99, k.cx + 3.0, k.cy - 2.0]);
        params[DIST] = -0.2;
        let mut rng = TestRng::new(10);
        let board = board_object_points(9, 6, 0.03);
        for (i, v) in vs.iter().enumerate() {
            let pair =
                solve_planar(&t, &board, &v.image_points, UndistortMode::OpenCvParity).unwrap();
            let b = layout.n_intr + 6 * i;
            params[b..b + 3].copy_from_slice(pair.best.rvec.as_slice());
            params[b + 3..b + 6].copy_from_slice(pair.best.tvec.as_slice());
            params[b + 5] += rng.range(-0.01, 0.01);
        }
        let mut problem = Problem {
            views: &vs,
            layout: layout.clone(),
            blocks: Vec::new(),
            u: SMatrix::zeros(),
            g: SMatrix::zeros(),
        };
        let cost = problem.linearize(&params).unwrap();
        let lambda = 0.01;
        let mut delta = vec![0.0; problem.len()];
        assert!(problem.solve_damped(lambda, &mut delta));
        // Dense: free intrinsics (fx fy cx cy k1 k2 p1 p2) then 6 per view.
        let nf = layout.free.len();
        let n = nf + 24;
        let mut jtj = DMatrix::<f64>::zeros(n, n);
        let mut jte = DVector::<f64>::zeros(n);
        let model = layout.model(&params).unwrap();
        let mut dense_cost = 0.0;
        for (i, v) in vs.iter().enumerate() {
            let (r, tv) = pose_of(&params, layout.n_intr + 6 * i);
            let (px, jac) =
                project_points_with_jacobian(&model, &r, &tv, &v.object_points).unwrap();
            let jac = jac.into_matrix();
            for (p, (q, obs)) in px.iter().zip(&v.image_points).enumerate() {
                let e = q - obs;
                dense_cost += e.norm_squared();
                for row in 0..2 {
                    let mut j = DVector::<f64>::zeros(n);
                    for (c, &slot) in layout.free.iter().enumerate() {
                        j[c] = if slot < DIST {
                            jac[(2 * p + row, 6 + slot)]
                        } else {
                            jac[(2 * p + row, JACOBIAN_DISTORTION + slot - DIST)]
                        };
                    }
                    for c in 0..6 {
                        j[nf + 6 * i + c] = jac[(2 * p + row, c)];
                    }
                    jtj += &j * j.transpose();
                    jte += &j * e[row];
                }
            }
        }
        assert!(
            (cost - dense_cost).abs() < 1e-9 * cost,
            "{cost} {dense_cost}"
        );
        let dense = super::super::lm::solve_marquardt(&jtj, &jte, lambda).unwrap();
        for (c, &slot) in layout.free.iter().enumerate() {
            let rel = (delta[slot] - dense[c]).abs() / dense[c].abs().max(1e-9);
            assert!(rel < 1e-6, "slot {slot}: {} vs {}", delta[slot], dense[c]);
        }
        assert_eq!(delta[DIST + 4], 0.0);
        for i in 0..24 {
            let (a, b) = (delta[layout.n_intr + i], dense[nf + i]);
            assert!(
                (a - b).abs() < 1e-6 * b.abs().max(1e-6),
                "pose {i}: {a} vs {b}"
            );
        }
        // The intrinsic block of the inverse is the inverse of the Schur complement.
        let (s, _, _) = problem.schur(0.0).unwrap();
        let inv_s = s.try_inverse().unwrap();
        let inv = jtj.try_inverse().unwrap();
        for c in 0..nf {
            let rel = (inv_s[(c, c)] - inv[(c, c)]).abs() / inv[(c, c)];
            assert!(rel < 1e-6, "{c}: {} vs {}", inv_s[(c, c)], inv[(c, c)]);
        }
    }

    #[test]
    fn noiseless_views_give_the_truth() {
        let t = truth();
        let r = calibrate(
            &views(&t, 12, 0.0, 1),
            size(),
            &CalibrationOptions::default(),
        )
        .unwrap();
        let (a, b) = (r.model.intrinsics, t.intrinsics);
        assert!(
            (a.fx - b.fx).abs() < 1e-6 && (a.cy - b.cy).abs() < 1e-6,
            "{a:?}"
        );
        for (x, y) in r
            .model
            .distortion
            .coeffs()
            .iter()
            .zip(t.distortion.coeffs())
        {
            assert!((x - y).abs() < 1e-8, "{x} {y}");
        }
        assert!(r.rms < 1e-7 && r.outliers.is_empty(), "{}", r.rms);
    }

    #[test]
    fn options_fix_what_they_name() {
        let t = truth();
        let vs = views(&t, 15, 0.2, 2);
        let o = CalibrationOptions {
            fix_k3: true,
            zero_tangent: true,
            fix_principal_point: true,
            fix_aspect_ratio: true,
            aspect_ratio: 1.0,
            ..CalibrationOptions::default()
        };
        let r = calibrate(&vs, size(), &o).unwrap();
        let k = r.model.intrinsics;
        assert_eq!((k.cx, k.cy), (959.5, 539.5));
        assert_eq!(k.fx, k.fy);
        let d = r.model.distortion.coeffs();
        assert_eq!((d[2], d[3], d[4]), (0.0, 0.0, 0.0));
        assert_eq!(r.std_devs.cx, 0.0);
        assert!(r.std_devs.fy > 0.0 && r.std_devs.distortion[0] > 0.0);
        let rational = CalibrationOptions {
            rational: true,
            ..CalibrationOptions::default()
        };
        let r = calibrate(&vs, size(), &rational).unwrap();
        assert_eq!(r.model.distortion.coeffs().len(), 8);
        assert!(r.rms < 0.3, "{}", r.rms);
    }

    #[test]
    fn noisy_views_are_close_and_std_devs_cover_the_error() {
        let t = truth();
        let r = calibrate(
            &views(&t, 30, 0.2, 3),
            size(),
            &CalibrationOptions::default(),
        )
        .unwrap();
        let (a, b) = (r.model.intrinsics, t.intrinsics);
        assert!(
            (a.fx - b.fx).abs() < 5.0 * r.std_devs.fx + 0.5,
            "{} ± {}",
            a.fx,
            r.std_devs.fx
        );
        assert!(
            (a.cx - b.cx).abs() < 5.0 * r.std_devs.cx + 0.5,
            "{} ± {}",
            a.cx,
            r.std_devs.cx
        );
        assert!((r.rms - 0.2 * 2f64.sqrt()).abs() < 0.05, "{}", r.rms);
        assert_eq!(r.per_view_rms.len(), 30);
    }

    #[test]
    fn a_disturbed_view_is_an_outlier() {
        let t = truth();
        let mut vs = views(&t, 12, 0.1, 4);
        for p in vs[5].image_points.iter_mut().step_by(3) {
            p.x += 6.0;
        }
        let r = calibrate(&vs, size(), &CalibrationOptions::default()).unwrap();
        assert_eq!(r.outliers, vec![5], "{:?}", r.per_view_rms);
    }

    #[test]
    fn bad_input_is_a_clear_error() {
        let t = truth();
        let vs = views(&t, 5, 0.0, 5);
        let err = calibrate(&vs[..2], size(), &CalibrationOptions::default()).unwrap_err();
        assert_eq!(
            err,
            CalibError::TooFewViews {
                count: 2,
                required: 3
            }
        );
        let mut bad = vs.clone();
        bad[1].image_points[7].x = f64::NAN;
        let err = calibrate(&bad, size(), &CalibrationOptions::default()).unwrap_err();
        assert_eq!(
            err,
            CalibError::NotFinite {
                view: 1,
                what: "image point"
            }
        );
        let mut bad = vs.clone();
        bad[2].image_points.truncate(3);
        bad[2].object_points.truncate(3);
        assert!(matches!(
            calibrate(&bad, size(), &CalibrationOptions::default()),
            Err(CalibError::TooFewPoints {
                view: 2,
                count: 3,
                ..
            })
        ));
        let mut bad = vs.clone();
        bad[0].image_points.pop();
        assert!(matches!(
            calibrate(&bad, size(), &CalibrationOptions::default()),
            Err(CalibError::PointCountMismatch { view: 0, .. })
        ));
        let mut bad = vs.clone();
        bad[3].object_points[0].z = 0.01;
        assert!(matches!(
            calibrate(&bad, size(), &CalibrationOptions::default()),
            Err(CalibError::NotPlanar { view: 3, .. })
        ));
    }

    #[test]
    fn boards_parallel_to_the_image_plane_are_rejected() {
        let t = truth();
        let board = board_object_points(9, 6, 0.03);
        let vs: Vec<View> = [0.0, 0.8, 2.0, -1.1]
            .iter()
            .map(|&roll| View {
                object_points: board.clone(),
                image_points: project_points(
                    &t,
                    &Vector3::new(0.0, 0.0, roll),
                    &Vector3::new(-0.1, -0.05, 0.6),
                    &board,
                )
                .unwrap(),
            })
            .collect();
        let err = calibrate(&vs, size(), &CalibrationOptions::default()).unwrap_err();
        assert!(matches!(err, CalibError::DegenerateViews { .. }), "{err}");
    }

    #[test]
    fn check_finds_no_drift_on_its_own_camera_and_drift_on_another() {
        let t = truth();
        let vs = views(&t, 6, 0.2, 6);
        let ok = check_calibration(&t, &vs, Some(0.25)).unwrap();
        assert!(!ok.drifted && ok.rms < 0.4, "{}", ok.rms);
        let mut other = t;
        other.intrinsics.fx *= 1.03;
        other.intrinsics.cx += 15.0;
        let bad = check_calibration(&other, &vs, Some(0.25)).unwrap();
        assert!(bad.drifted && bad.rms > ok.rms, "{}", bad.rms);
        assert_eq!(bad.threshold_px, DRIFT_FLOOR_PX);
    }

    /// Views of a board spread over a fisheye's field: lateral offsets up to the image
    /// edges, tilts up to ±0.7 rad; a view is kept only when every corner is inside the
    /// image.
    pub(super) fn fisheye_views(
        model: &CameraModel,
        size: ImageSize,
        n: usize,
        noise_px: f64,
        seed: u64,
    ) -> Vec<View> {
        let spread = Spread {
            depth_m: (0.22, 0.45),
            rotation_rad: [0.7, 0.7, 0.5],
            x_per_depth: (-1.6, 1.3),
            y_per_depth: (-1.5, 1.3),
        };
        spread_views(model, size, n, noise_px, seed, &spread)
    }

    /// Mean pixel distance between where the truth and the estimate put the same rays, over
    /// a grid covering the image (the "recovered lens" measure of issue 17), up to the
    /// largest distance from the principal point at which a board corner was seen: beyond
    /// it, on a lens whose field outgrows the boards, the error is extrapolation, which no
    /// calibration can vouch for.
    fn lens_error_px(
        truth: &CameraModel,
        est: &CameraModel,
        size: ImageSize,
        views: &[View],
    ) -> f64 {
        use crate::camera::fisheye::ray_from_pixel;
        let c = Vector2::new(truth.intrinsics.cx, truth.intrinsics.cy);
        let seen = views
            .iter()
            .flat_map(|v| &v.image_points)
            .map(|p| (p - c).norm())
            .fold(0.0, f64::max);
        let mut sum = 0.0;
        let mut n = 0;
        for y in (0..size.height).step_by(20) {
            for x in (0..size.width).step_by(20) {
                let p = Vector2::new(f64::from(x), f64::from(y));
                if (p - c).norm() > seen {
                    continue;
                }
                let Ok(ray) = ray_from_pixel(truth, p) else {
                    continue;
                };
                let q =
                    project_points(est, &Vector3::zeros(), &Vector3::zeros(), &[ray]).unwrap()[0];
                sum += (q - p).norm();
                n += 1;
            }
        }
        sum / n as f64
    }

    fn fisheye_options() -> CalibrationOptions {
        CalibrationOptions {
            lens: LensModel::Fisheye,
            ..CalibrationOptions::default()
        }
    }

    fn t265() -> CameraModel {
        CameraModel::new(
            Intrinsics::new(286.2, 286.9, 421.3, 402.8, 0.0).unwrap(),
            Distortion::fisheye([-0.0045, 0.038, -0.036, 0.0061]).unwrap(),
        )
        .unwrap()
    }

    /// A T265-class lens (about 165 degrees across), 30 views with 0.03 px corner noise (what
    /// cornerSubPix gives on a sharp rendered board): the lens is recovered to well under
    /// 0.1 px mean over the part of the image the boards cover.
    #[test]
    fn fisheye_lens_is_recovered_from_views() {
        let size = ImageSize::new(848, 800).unwrap();
        let truth = t265();
        let vs = fisheye_views(&truth, size, 30, 0.03, 21);
        let r = calibrate(&vs, size, &fisheye_options()).unwrap();
        assert!(r.model.distortion.is_fisheye());
        assert!(r.rejected.is_empty(), "{:?}", r.rejected);
        let e = lens_error_px(&truth, &r.model, size, &vs);
        assert!(e < 0.1, "lens error {e} px");
    }

    /// With 0.2 px noise the estimate is within 3 of its own standard deviations of the
    /// truth (so the reported σ are honest), and the RMS is the noise's.
    #[test]
    fn fisheye_noise_is_covered_by_the_std_devs() {
        let size = ImageSize::new(848, 800).unwrap();
        let truth = t265();
        let vs = fisheye_views(&truth, size, 20, 0.2, 21);
        let r = calibrate(&vs, size, &fisheye_options()).unwrap();
        // sqrt(Σ‖e‖²/N) of 0.2 px per coordinate is 0.2·√2 ≈ 0.283 px.
        assert!(r.rms < 0.3 && r.rms > 0.25, "rms {}", r.rms);
        let (k, t, sd) = (r.model.intrinsics, truth.intrinsics, &r.std_devs);
        for (name, est, true_v, s) in [
            ("fx", k.fx, t.fx, sd.fx),
            ("fy", k.fy, t.fy, sd.fy),
            ("cx", k.cx, t.cx, sd.cx),
            ("cy", k.cy, t.cy, sd.cy),
        ] {
            assert!(
                s > 0.0 && (est - true_v).abs() < 3.0 * s,
                "{name}: {est} vs {true_v}, σ {s}"
            );
        }
        let kt = truth.distortion.fisheye_coeffs().unwrap();
        let ke = r.model.distortion.fisheye_coeffs().unwrap();
        assert_eq!(sd.distortion.len(), 4);
        for i in 0..4 {
            let s = sd.distortion[i];
            assert!(
                s > 0.0 && (ke[i] - kt[i]).abs() < 3.0 * s,
                "k{}: {} vs {}, σ {s}",
                i + 1,
                ke[i],
                kt[i]
            );
        }
    }

    /// OpenCV's failure case (opencv-notes §9.5): a wide lens on a 1280² sensor, true
    /// f = 330, where `cv2.fisheye.calibrate`'s start f = 640 leads to the `norm_u1` assert.
    /// The equidistant start converges.
    #[test]
    fn wide_lens_on_a_square_sensor_converges() {
        let size = ImageSize::new(1280, 1280).unwrap();
        let truth = CameraModel::new(
            Intrinsics::new(330.0, 330.0, 639.5, 639.5, 0.0).unwrap(),
            Distortion::fisheye([0.02, -0.01, 0.004, -0.001]).unwrap(),
        )
        .unwrap();
        let vs = fisheye_views(&truth, size, 20, 0.03, 5);
        let r = calibrate(&vs, size, &fisheye_options()).unwrap();
        assert!(r.converged);
        assert!(
            (r.model.intrinsics.fx / 330.0 - 1.0).abs() < 0.002,
            "{:?}",
            r.model.intrinsics
        );
        let e = lens_error_px(&truth, &r.model, size, &vs);
        assert!(e < 0.1, "lens error {e} px, {:?}", r.model);
    }

    /// A view whose corners are collinear is set aside with its reason; the rest calibrate.
    #[test]
    fn a_degenerate_fisheye_view_is_rejected_not_fatal() {
        let size = ImageSize::new(848, 800).unwrap();
        let truth = CameraModel::new(
            Intrinsics::new(286.0, 286.0, 424.0, 400.0, 0.0).unwrap(),
            Distortion::fisheye([0.0, 0.03, -0.03, 0.005]).unwrap(),
        )
        .unwrap();
        let mut vs = fisheye_views(&truth, size, 8, 0.1, 8);
        let line: Vec<Vector3<f64>> = (0..9)
            .map(|i| Vector3::new(0.04 * f64::from(i), 0.0, 0.0))
            .collect();
        let pts = project_points(
            &truth,
            &Vector3::zeros(),
            &Vector3::new(-0.1, 0.0, 0.4),
            &line,
        )
        .unwrap();
        vs.insert(
            3,
            View {
                object_points: line,
                image_points: pts,
            },
        );
        let r = calibrate(&vs, size, &fisheye_options()).unwrap();
        assert_eq!(r.rejected.len(), 1);
        assert_eq!(r.rejected[0].view, 3);
        assert!(
            r.rejected[0].reason.contains("homography"),
            "{}",
            r.rejected[0].reason
        );
        assert_eq!(r.used_views, vec![0, 1, 2, 4, 5, 6, 7, 8]);
        assert_eq!(r.per_view_rms.len(), 8);
        assert!((r.model.intrinsics.fx / 286.0 - 1.0).abs() < 0.005);
    }

    #[test]
    fn fisheye_rejects_standard_coefficient_options() {
        let size = ImageSize::new(848, 800).unwrap();
        let truth = CameraModel::new(
            Intrinsics::new(286.0, 286.0, 424.0, 400.0, 0.0).unwrap(),
            Distortion::fisheye([0.0; 4]).unwrap(),
        )
        .unwrap();
        let vs = fisheye_views(&truth, size, 4, 0.0, 2);
        let options = CalibrationOptions {
            rational: true,
            ..fisheye_options()
        };
        let err = calibrate(&vs, size, &options).unwrap_err();
        assert!(
            matches!(err, CalibError::IncompatibleOptions { .. }),
            "{err}"
        );
    }
}
