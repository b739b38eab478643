//! The start of a fisheye calibration: an equidistant lens (r_px = f·θ, k = 0) whose focal
//! length is found by a one-dimensional search, then each view's pose from its homography.
//!
//! `cv2.fisheye.calibrate` starts every lens at f = max(w, h)/2, which for a wide lens on a
//! large or square sensor is far too long; its first damped step then sends k wild and the
//! re-initialised poses degenerate (the `norm_u1 > 0` assert of `InitExtrinsics`,
//! `opencv-notes.md` §9.5). Here the focal length is measured from the boards instead. A
//! planar board seen through the right lens becomes a homography of the plane once its
//! pixels are turned into rays, so for each candidate f the pixels are unprojected with the
//! equidistant model, a homography is fitted per view (normalised DLT) and the board is
//! projected back through it and the same model; f minimises the total pixel residual. The
//! search is a log-spaced scan of [`SCAN_STEPS`] values, then a golden-section refinement
//! around the best. Real lenses are not exactly equidistant (k ≠ 0), which moves the
//! minimum a little; the global Levenberg–Marquardt takes it from there.

use super::calibrate::View;
use super::zhang::{extrinsics_from_homography, find_homography};
use crate::camera::{ImageSize, Intrinsics};
use nalgebra::{Matrix3, Vector2, Vector3};
use rayon::prelude::*;

/// Largest angle from the axis (radians, 85°) a start may put a board point at: the
/// pinhole homography needs tan θ, which explodes towards 90°. It bounds the shortest
/// focal length tried: f ≥ r_max / `THETA_CAP`.
pub const THETA_CAP: f64 = 85.0 * std::f64::consts::PI / 180.0;
/// Candidates of the log-spaced scan.
pub const SCAN_STEPS: usize = 48;
/// Golden-section steps after the scan (the bracket shrinks by 0.618 each).
const GOLDEN_STEPS: usize = 40;
/// The longest focal length tried, as a multiple of the image's larger side (a lens of
/// about 28° across; narrower lenses do not need the fisheye model).
const LONGEST_FOCAL_SIDES: f64 = 4.0;

/// A view's start pose (rvec radians, tvec metres; board → camera), or why it has none.
pub type StartPose = Result<(Vector3<f64>, Vector3<f64>), String>;

/// The equidistant start: one focal length (pixels), the principal point at the image
/// centre, and each view's pose or the reason it has none.
#[derive(Debug, Clone)]
pub struct FisheyeStart {
    /// fx = aspect · f, fy = f (pixels).
    pub f: f64,
    /// Principal point ((w − 1)/2, (h − 1)/2), pixels.
    pub c: Vector2<f64>,
    /// Per view: (rvec, tvec) board → camera, or why no pose could be found.
    pub poses: Vec<StartPose>,
}

/// Pinhole-normalised coordinates of `p` under the equidistant lens (f·aspect, f, c), or
/// `None` beyond [`THETA_CAP`].
fn unproject(p: &Vector2<f64>, f: f64, aspect: f64, c: &Vector2<f64>) -> Option<Vector2<f64>> {
    let d = Vector2::new((p.x - c.x) / (aspect * f), (p.y - c.y) / f);
    let theta = d.norm();
    if theta >= THETA_CAP {
        return None;
    }
    if theta < 1e-12 {
        return Some(d);
    }
    Some(d * (theta.tan() / theta))
}

/// The pixel of a pinhole-normalised point under the equidistant lens.
fn project(x: &Vector2<f64>, f: f64, aspect: f64, c: &Vector2<f64>) -> Vector2<f64> {
    let r = x.norm();
    let s = if r < 1e-12 { 1.0 } else { r.atan() / r };
    Vector2::new(c.x + aspect * f * s * x.x, c.y + f * s * x.y)
}

/// One view at focal length f: the homography board → normalised point and the sum of
/// squared pixel residuals, or `None` when the view has no homography there.
fn fit_view(view: &View, f: f64, aspect: f64, c: &Vector2<f64>) -> Option<(Matrix3<f64>, f64)> {
    let mut obj = Vec::with_capacity(view.object_points.len());
    let mut norm = Vec::with_capacity(view.object_points.len());
    for (m, p) in view.object_points.iter().zip(&view.image_points) {
        let x = unproject(p, f, aspect, c)?;
        obj.push(m.xy());
        norm.push(x);
    }
    let h = find_homography(&obj, &norm, false)?;
    let mut sum = 0.0;
    for (m, p) in obj.iter().zip(&view.image_points) {
        let q = h * Vector3::new(m.x, m.y, 1.0);
        if q.z.is_nan() || q.z.abs() <= f64::MIN_POSITIVE {
            return None;
        }
        // A point the homography puts behind the camera projects through the mirrored
        // ray; its residual is then large, which is what such an f deserves.
        let x = Vector2::new(q.x / q.z, q.y / q.z);
        sum += (project(&x, f, aspect, c) - p).norm_squared();
    }
    sum.is_finite().then_some((h, sum))
}

/// Total residual at f; a view without a homography there costs as if each of its points
/// were `miss_px` off, so candidates stay comparable.
fn score(views: &[View], f: f64, aspect: f64, c: &Vector2<f64>, miss_px: f64) -> f64 {
    views
        .par_iter()
        .map(|v| {
            fit_view(v, f, aspect, c)
                .map_or(v.object_points.len() as f64 * miss_px * miss_px, |r| r.1)
        })
        .sum()
}

/// The equidistant start for `views` at `image_size`; `aspect` is fx / fy when fixed
/// (1 otherwise). Views are assumed checked (finite, planar, ≥ 4 points each).
pub fn fisheye_start(views: &[View], image_size: ImageSize, aspect: Option<f64>) -> FisheyeStart {
    let aspect = aspect.unwrap_or(1.0);
    let (w, h) = (f64::from(image_size.width), f64::from(image_size.height));
    let c = Vector2::new((w - 1.0) / 2.0, (h - 1.0) / 2.0);
    let r_max = views
        .iter()
        .flat_map(|v| &v.image_points)
        .map(|p| Vector2::new((p.x - c.x) / aspect, p.y - c.y).norm())
        .fold(1.0, f64::max);
    let lo = r_max / THETA_CAP * (1.0 + 1e-9);
    let hi = (LONGEST_FOCAL_SIDES * w.max(h)).max(4.0 * lo);
    let miss_px = r_max;
    let ratio = (hi / lo).powf(1.0 / (SCAN_STEPS - 1) as f64);
    let grid: Vec<f64> = (0..SCAN_STEPS).map(|i| lo * ratio.powi(i as i32)).collect();
    let scores: Vec<f64> = grid
        .iter()
        .map(|&f| score(views, f, aspect, &c, miss_px))
        .collect();
    let best = scores
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(b.1))
        .map_or(0, |(i, _)| i);
    // Golden section on log f over the neighbours of the best candidate.
    let (mut a, mut b) = (
        grid[best.saturating_sub(1)].ln(),
        grid[(best + 1).min(SCAN_STEPS - 1)].ln(),
    );
    let g = (5f64.sqrt() - 1.0) / 2.0;
    let at = |x: f64| score(views, x.exp(), aspect, &c, miss_px);
    let (mut x1, mut x2) = (b - g * (b - a), a + g * (b - a));
    let (mut s1, mut s2) = (at(x1), at(x2));
    for _ in 0..GOLDEN_STEPS {
        if s1 <= s2 {
            b = x2;
            x2 = x1;
            s2 = s1;
            x1 = b - g * (b - a);
            s1 = at(x1);
        } else {
            a = x1;
            x1 = x2;
            s1 = s2;
            x2 = a + g * (b - a);
            s2 = at(x2);
        }
    }
    let mut f = ((a + b) / 2.0).exp();
    if at(f.ln()) > scores[best] {
        f = grid[best];
    }
    let identity = Intrinsics {
        fx: 1.0,
        fy: 1.0,
        cx: 0.0,
        cy: 0.0,
        skew: 0.0,
    };
    let poses = views
        .par_iter()
        .map(|v| {
            let (h, _) = fit_view(v, f, aspect, &c).ok_or_else(|| {
                "no homography of the board at the start (points collinear, repeated, or \
                 beyond 85 degrees from the axis)"
                    .to_string()
            })?;
            extrinsics_from_homography(&identity, &h)
                .ok_or_else(|| "degenerate homography at the start".to_string())
        })
        .collect();
    FisheyeStart { f, c, poses }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calib::board_object_points;
    use crate::camera::{project_points, CameraModel, Distortion};

    fn views(model: &CameraModel) -> Vec<View> {
        let board = board_object_points(9, 6, 0.04);
        [
            (0.3, 0.1, -0.2, -0.1, 0.4),
            (-0.4, 0.3, 0.0, -0.15, 0.35),
            (0.1, -0.5, -0.35, 0.0, 0.3),
            (0.6, 0.2, 0.1, -0.2, 0.45),
        ]
        .iter()
        .map(|&(a, b, x, y, z)| View {
            object_points: board.clone(),
            image_points: project_points(
                model,
                &Vector3::new(a, b, 0.05),
                &Vector3::new(x, y, z),
                &board,
            )
            .unwrap(),
        })
        .collect()
    }

    /// An exactly equidistant lens is found to the focal length's last digits, far from
    /// OpenCV's max(w, h)/2 start.
    #[test]
    fn equidistant_lens_focal_is_recovered() {
        let size = ImageSize::new(1280, 1280).unwrap();
        let truth = CameraModel::new(
            Intrinsics::new(330.0, 330.0, 639.5, 639.5, 0.0).unwrap(),
            Distortion::fisheye([0.0; 4]).unwrap(),
        )
        .unwrap();
        let start = fisheye_start(&views(&truth), size, None);
        assert!((start.f - 330.0).abs() < 1e-4, "f = {}", start.f);
        assert!(start.poses.iter().all(Result::is_ok));
    }

    /// A real-looking lens (k ≠ 0) gives a start within a few per cent.
    #[test]
    fn distorted_lens_start_is_close() {
        let size = ImageSize::new(848, 800).unwrap();
        let truth = CameraModel::new(
            Intrinsics::new(286.0, 286.5, 420.0, 405.0, 0.0).unwrap(),
            Distortion::fisheye([-0.004, 0.038, -0.036, 0.006]).unwrap(),
        )
        .unwrap();
        let start = fisheye_start(&views(&truth), size, None);
        assert!((start.f / 286.0 - 1.0).abs() < 0.05, "f = {}", start.f);
    }

    /// A view whose points lie on one line has no homography: it is reported, not fatal.
    #[test]
    fn collinear_view_is_reported() {
        let size = ImageSize::new(640, 480).unwrap();
        let truth = CameraModel::new(
            Intrinsics::new(250.0, 250.0, 319.5, 239.5, 0.0).unwrap(),
            Distortion::fisheye([0.0; 4]).unwrap(),
        )
        .unwrap();
        let mut vs = views(&truth);
        let line: Vec<Vector3<f64>> = (0..8)
            .map(|i| Vector3::new(0.03 * i as f64, 0.0, 0.0))
            .collect();
        vs.push(View {
            image_points: project_points(
                &truth,
                &Vector3::zeros(),
                &Vector3::new(0.0, 0.0, 0.5),
                &line,
            )
            .unwrap(),
            object_points: line,
        });
        let start = fisheye_start(&vs, size, None);
        assert!(start.poses[..4].iter().all(Result::is_ok));
        assert!(start.poses[4].as_ref().unwrap_err().contains("homography"));
    }
}
