//! The closed-form start of a planar calibration (Zhang 2000, as OpenCV's
//! `initIntrinsicParams2D` and `findExtrinsicCameraParams2`):
//!
//! 1. per view, the homography board (X, Y) → pixel by the normalized DLT (each point set
//!    shifted to its centroid and scaled by its mean absolute deviation per axis, the null
//!    vector of the 9×9 LᵀL), then refined by Levenberg–Marquardt on the pixel error
//!    (8 parameters, h₃₃ = 1, 10 iterations as `findHomography`);
//! 2. the principal point is put at the image centre ((W−1)/2, (H−1)/2), subtracted from
//!    each homography, and two constraints per view (columns h, v orthogonal; (h+v)/2 and
//!    (h−v)/2 orthogonal, each vector normalised) give a linear least-squares system in
//!    (1/fx², 1/fy²);
//! 3. per view, the pose from K⁻¹·H: r₁, r₂ the normalised first columns, r₃ = r₁ × r₂, the
//!    nearest rotation, t = the third column scaled by 2/(‖h₁‖ + ‖h₂‖).
//!
//! A board parallel to the image plane gives h·v ≈ 0 for any focal length: when every view
//! is like that, the system has no positive solution, or only an absurd focal length, which
//! is reported as [`CalibError::DegenerateViews`] (rule: fx and fy must come out finite, of
//! the sign the model needs, and below [`MAX_FOCAL_FACTOR`] × the image's larger side).

use super::error::CalibError;
use super::lm::{minimize, DenseNormal, DenseProblem, LmSettings};
use crate::camera::{ImageSize, Intrinsics};
use crate::pose::rodrigues_from_rotation;
use nalgebra::{DMatrix, DVector, Matrix2, Matrix3, SMatrix, Vector2, Vector3};

/// Largest plausible focal length, in multiples of the image's larger side (a field of view
/// of about 0.6°); beyond it the closed form is taken as undetermined.
pub const MAX_FOCAL_FACTOR: f64 = 100.0;

/// Smallest ratio of the point spread's eigenvalues (minor / major) for a homography: below
/// it the points are taken as collinear.
pub const COLLINEAR_RATIO: f64 = 1e-9;

/// Iterations of the homography refinement (OpenCV's `findHomography` with method 0).
const HOMOGRAPHY_LM_ITERATIONS: usize = 10;

/// Centroid and per-axis scale (1 / mean absolute deviation), OpenCV's normalisation.
fn normalization(points: &[Vector2<f64>]) -> Option<(Vector2<f64>, Vector2<f64>)> {
    let n = points.len() as f64;
    let c = points.iter().sum::<Vector2<f64>>() / n;
    let dev = points.iter().map(|p| (p - c).abs()).sum::<Vector2<f64>>() / n;
    if !(dev.x > 0.0 && dev.y > 0.0 && dev.x.is_finite() && dev.y.is_finite()) {
        return None;
    }
    Some((c, Vector2::new(1.0 / dev.x, 1.0 / dev.y)))
}

/// Minor / major eigenvalue of the points' scatter (0 for collinear points).
fn spread_ratio(points: &[Vector2<f64>]) -> f64 {
    let n = points.len() as f64;
    let c = points.iter().sum::<Vector2<f64>>() / n;
    let mut s = Matrix2::zeros();
    for p in points {
        let d = p - c;
        s += d * d.transpose();
    }
    let e = s.symmetric_eigenvalues();
    let (lo, hi) = (e.min(), e.max());
    if hi > 0.0 {
        lo / hi
    } else {
        0.0
    }
}

/// The homography refinement: residuals H·(X, Y, 1) projected minus the pixel.
struct HomographyFit<'a> {
    object: &'a [Vector2<f64>],
    image: &'a [Vector2<f64>],
}

impl DenseProblem for HomographyFit<'_> {
    fn params(&self) -> usize {
        8
    }
    fn residuals(&self) -> usize {
        2 * self.object.len()
    }
    fn evaluate(&self, h: &[f64], e: &mut DVector<f64>, jac: Option<&mut DMatrix<f64>>) -> bool {
        let mut jac = jac;
        for (i, (m, p)) in self.object.iter().zip(self.image).enumerate() {
            let w = h[6] * m.x + h[7] * m.y + 1.0;
            if w.abs() < f64::EPSILON {
                return false;
            }
            let iw = 1.0 / w;
            let u = (h[0] * m.x + h[1] * m.y + h[2]) * iw;
            let v = (h[3] * m.x + h[4] * m.y + h[5]) * iw;
            e[2 * i] = u - p.x;
            e[2 * i + 1] = v - p.y;
            if let Some(j) = jac.as_deref_mut() {
                let (r0, r1) = (2 * i, 2 * i + 1);
                for c in 0..8 {
                    j[(r0, c)] = 0.0;
                    j[(r1, c)] = 0.0;
                }
                j[(r0, 0)] = m.x * iw;
                j[(r0, 1)] = m.y * iw;
                j[(r0, 2)] = iw;
                j[(r1, 3)] = m.x * iw;
                j[(r1, 4)] = m.y * iw;
                j[(r1, 5)] = iw;
                j[(r0, 6)] = -m.x * u * iw;
                j[(r0, 7)] = -m.y * u * iw;
                j[(r1, 6)] = -m.x * v * iw;
                j[(r1, 7)] = -m.y * v * iw;
            }
        }
        e.iter().all(|x| x.is_finite())
    }
}

/// The homography mapping `object` (board X, Y) to `image` (pixels), h₃₃ = 1: normalized
/// DLT, then (when `refine`) Levenberg–Marquardt on the pixel error. `None` for fewer than
/// 4 points, collinear or repeated points, or a degenerate result.
pub fn find_homography(
    object: &[Vector2<f64>],
    image: &[Vector2<f64>],
    refine: bool,
) -> Option<Matrix3<f64>> {
    if object.len() < 4 || object.len() != image.len() {
        return None;
    }
    if spread_ratio(object) < COLLINEAR_RATIO || spread_ratio(image) < COLLINEAR_RATIO {
        return None;
    }
    let (cm, sm) = normalization(object)?;
    let (ci, si) = normalization(image)?;
    let mut ltl = SMatrix::<f64, 9, 9>::zeros();
    for (m, p) in object.iter().zip(image) {
        let (x, y) = ((m.x - cm.x) * sm.x, (m.y - cm.y) * sm.y);
        let (u, v) = ((p.x - ci.x) * si.x, (p.y - ci.y) * si.y);
        let r0 = SMatrix::<f64, 9, 1>::from_column_slice(&[
            x,
            y,
            1.0,
            0.0,
            0.0,
            0.0,
            -u * x,
            -u * y,
            -u,
        ]);
        let r1 = SMatrix::<f64, 9, 1>::from_column_slice(&[
            0.0,
            0.0,
            0.0,
            x,
            y,
            1.0,
            -v * x,
            -v * y,
            -v,
        ]);
        ltl += r0 * r0.transpose() + r1 * r1.transpose();
    }
    let eig = ltl.symmetric_eigen();
    let imin = eig.eigenvalues.imin();
    let h = eig.eigenvectors.column(imin);
    let hn = Matrix3::new(h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], h[8]);
    // H = T_image⁻¹ · Hn · T_object.
    let t_obj = Matrix3::new(
        sm.x,
        0.0,
        -cm.x * sm.x,
        0.0,
        sm.y,
        -cm.y * sm.y,
        0.0,
        0.0,
        1.0,
    );
    let t_img_inv = Matrix3::new(1.0 / si.x, 0.0, ci.x, 0.0, 1.0 / si.y, ci.y, 0.0, 0.0, 1.0);
    let mut hm = t_img_inv * hn * t_obj;
    let h33 = hm[(2, 2)];
    if h33.is_nan() || h33.abs() <= f64::MIN_POSITIVE {
        return None;
    }
    hm /= h33;
    if !hm.iter().all(|v| v.is_finite()) || hm.determinant().abs() < f64::MIN_POSITIVE {
        return None;
    }
    if refine {
        let mut p = [
            hm[(0, 0)],
            hm[(0, 1)],
            hm[(0, 2)],
            hm[(1, 0)],
            hm[(1, 1)],
            hm[(1, 2)],
            hm[(2, 0)],
            hm[(2, 1)],
        ];
        let mut problem = DenseNormal::new(HomographyFit { object, image });
        let settings = LmSettings {
            max_iterations: HOMOGRAPHY_LM_ITERATIONS,
            ..LmSettings::default()
        };
        if minimize(&mut problem, &mut p, &settings).is_some() {
            hm = Matrix3::new(p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], 1.0);
        }
    }
    Some(hm)
}

/// Zhang's closed-form focal lengths with the principal point at the image centre
/// ((W−1)/2, (H−1)/2), OpenCV's `initIntrinsicParams2D`. With `aspect_ratio = Some(a)` the
/// result has fx = a·fy (fy = (fx + fy)/(a + 1) of the free solution).
///
/// # Errors
/// [`CalibError::DegenerateViews`] when the focal lengths are undetermined (see the module
/// doc), [`CalibError::TooFewViews`] for no homography.
pub fn init_intrinsics(
    homographies: &[Matrix3<f64>],
    size: ImageSize,
    aspect_ratio: Option<f64>,
) -> Result<Intrinsics, CalibError> {
    if homographies.is_empty() {
        return Err(CalibError::TooFewViews {
            count: 0,
            required: 1,
        });
    }
    let cx = (f64::from(size.width) - 1.0) / 2.0;
    let cy = (f64::from(size.height) - 1.0) / 2.0;
    let n = homographies.len();
    let mut a = DMatrix::zeros(2 * n, 2);
    let mut b = DVector::zeros(2 * n);
    for (i, hm) in homographies.iter().enumerate() {
        let mut hm = *hm;
        for c in 0..3 {
            let z = hm[(2, c)];
            hm[(0, c)] -= cx * z;
            hm[(1, c)] -= cy * z;
        }
        let h = hm.column(0).into_owned();
        let v = hm.column(1).into_owned();
        let unit = |w: Vector3<f64>| {
            let n = w.norm();
            if n > 0.0 {
                w / n
            } else {
                w
            }
        };
        let d1 = unit((h + v) * 0.5);
        let d2 = unit((h - v) * 0.5);
        let (h, v) = (unit(h), unit(v));
        a[(2 * i, 0)] = h.x * v.x;
        a[(2 * i, 1)] = h.y * v.y;
        b[2 * i] = -h.z * v.z;
        a[(2 * i + 1, 0)] = d1.x * d2.x;
        a[(2 * i + 1, 1)] = d1.y * d2.y;
        b[2 * i + 1] = -d1.z * d2.z;
    }
    let degenerate = |reason: String| CalibError::DegenerateViews { reason };
    let ata = a.tr_mul(&a);
    let atb = a.tr_mul(&b);
    let svd = ata.clone().svd(true, true);
    let smax = svd.singular_values.max();
    let f = svd
        .solve(&atb, smax * 1e-12)
        .map_err(|_| degenerate("the focal-length system cannot be solved".into()))?;
    let limit = MAX_FOCAL_FACTOR * f64::from(size.width.max(size.height));
    let (f0, f1) = (f[0], f[1]);
    if !(f0 > 0.0 && f1 > 0.0) {
        return Err(degenerate(format!(
            "no positive focal length fits the views (1/fx² = {f0:.3e}, 1/fy² = {f1:.3e}): \
             the boards are (nearly) parallel to the image plane (tilt the board in some views), \
             or the lens is too wide for the pinhole model (use the fisheye model)"
        )));
    }
    let (mut fx, mut fy) = ((1.0 / f0).sqrt(), (1.0 / f1).sqrt());
    if !(fx.is_finite() && fy.is_finite() && fx < limit && fy < limit) {
        return Err(degenerate(format!(
            "focal lengths ({fx:.3e}, {fy:.3e}) px exceed {limit:.0} px: the boards are \
             (nearly) parallel to the image plane; tilt the board in some views"
        )));
    }
    if let Some(ratio) = aspect_ratio {
        let tf = (fx + fy) / (ratio + 1.0);
        fx = ratio * tf;
        fy = tf;
    }
    Intrinsics::new(fx, fy, cx, cy, 0.0).map_err(|e| degenerate(e.to_string()))
}

/// The pose (rvec, tvec: board → camera) of a view from its homography and the intrinsics,
/// lens distortion ignored. `None` when the homography is degenerate.
pub fn extrinsics_from_homography(
    k: &Intrinsics,
    h: &Matrix3<f64>,
) -> Option<(Vector3<f64>, Vector3<f64>)> {
    let kinv = Matrix3::new(
        1.0 / k.fx,
        0.0,
        -k.cx / k.fx,
        0.0,
        1.0 / k.fy,
        -k.cy / k.fy,
        0.0,
        0.0,
        1.0,
    );
    let mut hn = kinv * h;
    let (n1, n2) = (hn.column(0).norm(), hn.column(1).norm());
    if !(n1 > f64::EPSILON && n2 > f64::EPSILON) {
        return None;
    }
    let scale = 2.0 / (n1 + n2);
    // The board is in front of the camera: its origin has positive depth.
    if hn[(2, 2)] < 0.0 {
        hn = -hn;
    }
    let r1 = hn.column(0) / n1;
    let r2 = hn.column(1) / n2;
    let r3 = r1.cross(&r2);
    let r = Matrix3::from_columns(&[r1, r2, r3]);
    let svd = r.svd(true, true);
    let (u, vt) = (svd.u?, svd.v_t?);
    let mut rot = u * vt;
    if rot.determinant() < 0.0 {
        let mut u = u;
        u.column_mut(2).neg_mut();
        rot = u * vt;
    }
    let t = hn.column(2) * scale;
    let rvec = rodrigues_from_rotation(&rot).ok()?;
    (rvec.iter().chain(t.iter()).all(|v| v.is_finite())).then_some((rvec, t.into_owned()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::{project_points, CameraModel, Distortion};

    fn board() -> Vec<Vector3<f64>> {
        (0..6)
            .flat_map(|r| (0..9).map(move |c| Vector3::new(c as f64 * 0.03, r as f64 * 0.03, 0.0)))
            .collect()
    }

    fn k() -> Intrinsics {
        Intrinsics::new(900.0, 880.0, 639.5, 359.5, 0.0).unwrap()
    }

    fn view(rvec: Vector3<f64>, tvec: Vector3<f64>) -> (Vec<Vector2<f64>>, Vec<Vector2<f64>>) {
        let model = CameraModel::new(k(), Distortion::none()).unwrap();
        let obj = board();
        let img = project_points(&model, &rvec, &tvec, &obj).unwrap();
        (obj.iter().map(|p| p.xy()).collect(), img)
    }

    #[test]
    fn homography_maps_the_board_exactly() {
        let (obj, img) = view(Vector3::new(0.3, -0.2, 0.1), Vector3::new(-0.1, -0.05, 0.6));
        let h = find_homography(&obj, &img, true).unwrap();
        for (m, p) in obj.iter().zip(&img) {
            let q = h * Vector3::new(m.x, m.y, 1.0);
            assert!((q.xy() / q.z - p).norm() < 1e-9);
        }
    }

    #[test]
    fn collinear_points_have_no_homography() {
        let obj: Vec<_> = (0..6).map(|i| Vector2::new(i as f64, 0.0)).collect();
        let img: Vec<_> = (0..6)
            .map(|i| Vector2::new(i as f64, 2.0 * i as f64))
            .collect();
        assert!(find_homography(&obj, &img, true).is_none());
    }

    #[test]
    fn closed_form_recovers_the_focal_lengths_with_centred_principal_point() {
        let poses = [
            (Vector3::new(0.4, 0.1, 0.0), Vector3::new(-0.12, -0.08, 0.6)),
            (
                Vector3::new(-0.2, 0.45, 0.2),
                Vector3::new(-0.1, -0.07, 0.7),
            ),
            (
                Vector3::new(0.3, -0.3, -0.1),
                Vector3::new(-0.15, -0.05, 0.65),
            ),
        ];
        let hs: Vec<_> = poses
            .iter()
            .map(|(r, t)| {
                let (o, i) = view(*r, *t);
                find_homography(&o, &i, true).unwrap()
            })
            .collect();
        let size = ImageSize::new(1280, 720).unwrap();
        let got = init_intrinsics(&hs, size, None).unwrap();
        assert!(
            (got.fx - 900.0).abs() < 1e-6 && (got.fy - 880.0).abs() < 1e-6,
            "{got:?}"
        );
        for ((r, t), h) in poses.iter().zip(&hs) {
            let (rv, tv) = extrinsics_from_homography(&got, h).unwrap();
            assert!(
                (rv - r).norm() < 1e-9 && (tv - t).norm() < 1e-9,
                "{rv} {tv}"
            );
        }
    }

    #[test]
    fn boards_parallel_to_the_image_are_degenerate() {
        let hs: Vec<_> = [0.0, 0.7, 1.9]
            .iter()
            .map(|&roll| {
                let (o, i) = view(Vector3::new(0.0, 0.0, roll), Vector3::new(-0.1, -0.05, 0.6));
                find_homography(&o, &i, true).unwrap()
            })
            .collect();
        let size = ImageSize::new(1280, 720).unwrap();
        let err = init_intrinsics(&hs, size, None).unwrap_err();
        assert!(matches!(err, CalibError::DegenerateViews { .. }), "{err}");
        assert!(err.to_string().contains("parallel"), "{err}");
    }
}
