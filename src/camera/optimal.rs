//! The optimal new camera matrix for undistortion and its valid-pixel region (OpenCV's
//! `getOptimalNewCameraMatrix` and `getUndistortRectangles`, 4.x).
//!
//! OpenCV's method, reproduced step for step:
//! 1. Sample a 9x9 grid over the pixel centres `0..=W-1` × `0..=H-1` (step `(W-1)/8`), keep
//!    only its 32 border points (corners included), and undistort them with
//!    `undistortPoints`' default five iterations ([`UndistortMode::OpenCvParity`]). This is
//!    what OpenCV 4.14 does, checked bit for bit against it; the newest 4.x/5.x source also
//!    drops the 4 corners (28 points), and releases before about 4.6 used all 81 points.
//! 2. The *inner* rectangle spans from the largest left-column x to the smallest right-column
//!    x (and likewise for the top row / bottom row y); the *outer* one is their bounding box.
//! 3. Without centring: the matrices that map the inner and the outer rectangle onto
//!    `0..=W'-1` × `0..=H'-1` are blended, `(1-α)·inner + α·outer` entry by entry. The ROI is
//!    the inner rectangle recomputed in pixels of the new matrix, each of x, y, width, height
//!    rounded (`cvRound`, ties to even), intersected with the new image.
//! 4. With `center_principal_point`: the principal point goes to `((W'-1)/2, (H'-1)/2)` and
//!    K's focal lengths are scaled by `(1-α)·s_inner + α·s_outer`, where `s_inner` is the
//!    largest and `s_outer` the smallest ratio of half-size to the rectangle's extent on
//!    each side (rectangles in pixels of K). The ROI is the scaled inner rectangle with
//!    `ceil(x), ceil(y), floor(width), floor(height)`, intersected with the new image.
//!
//! α is not clamped: like OpenCV, a value outside [0, 1] extrapolates the blend (α < 0 zooms
//! further in than the all-valid view, α > 1 further out). A non-finite α is an error, and so
//! is a result with a non-finite or non-positive focal length, which OpenCV would return as is
//! when the distortion folds the image border. The skew of K is kept, as OpenCV keeps `K[0][1]`.

use super::undistort_points::{undistort_points_to, OutputFrame, UndistortMode};
use super::{CameraError, CameraModel, ImageSize, Intrinsics};
use nalgebra::{Matrix3, Vector2};
use serde::{Deserialize, Serialize};
use std::fmt;

/// An integer pixel rectangle, as OpenCV's `cv::Rect`: columns `x..x+width`, rows
/// `y..y+height`. The empty rectangle is all zeros, as OpenCV's `Rect()`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
pub struct PixelRect {
    /// Left column (pixels).
    pub x: i32,
    /// Top row (pixels).
    pub y: i32,
    /// Width (pixels).
    pub width: i32,
    /// Height (pixels).
    pub height: i32,
}

impl PixelRect {
    /// True when the rectangle covers no pixel (`width <= 0 || height <= 0`).
    pub fn is_empty(&self) -> bool {
        self.width <= 0 || self.height <= 0
    }

    /// Number of pixels covered (0 when empty).
    pub fn area(&self) -> u64 {
        if self.is_empty() {
            0
        } else {
            self.width as u64 * self.height as u64
        }
    }

    /// OpenCV's `a & b`: the common part, or the all-zero rectangle when either is empty or
    /// they do not overlap. Computed in 64 bits, so it cannot overflow.
    pub fn intersect(&self, other: &PixelRect) -> PixelRect {
        if self.is_empty() || other.is_empty() {
            return PixelRect::default();
        }
        let x1 = i64::from(self.x).max(i64::from(other.x));
        let y1 = i64::from(self.y).max(i64::from(other.y));
        let x2 = (i64::from(self.x) + i64::from(self.width))
            .min(i64::from(other.x) + i64::from(other.width));
        let y2 = (i64::from(self.y) + i64::from(self.height))
            .min(i64::from(other.y) + i64::from(other.height));
        if x2 <= x1 || y2 <= y1 {
            return PixelRect::default();
        }
        // Both sides lie within the i32 span of the inputs.
        PixelRect {
            x: x1 as i32,
            y: y1 as i32,
            width: (x2 - x1) as i32,
            height: (y2 - y1) as i32,
        }
    }

    /// The whole image.
    pub fn of_image(size: ImageSize) -> PixelRect {
        PixelRect {
            x: 0,
            y: 0,
            width: i32::try_from(size.width).unwrap_or(i32::MAX),
            height: i32::try_from(size.height).unwrap_or(i32::MAX),
        }
    }
}

impl fmt::Display for PixelRect {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}x{}+{}+{}", self.width, self.height, self.x, self.y)
    }
}

/// OpenCV's `getOptimalNewCameraMatrix(K, D, image_size, alpha, new_size, &roi,
/// center_principal_point)`: the camera matrix for undistorted images of `new_size` pixels
/// and the rectangle of pixels that are valid in them (every source pixel defined).
///
/// `alpha` = 0 keeps only valid pixels, 1 keeps every source pixel; values outside [0, 1]
/// extrapolate as in OpenCV (see the module doc). Errors: non-finite `alpha`
/// ([`CameraError::BadParameter`]); a degenerate result ([`CameraError::DegenerateNewCamera`]).
pub fn optimal_new_camera_matrix(
    model: &CameraModel,
    image_size: ImageSize,
    alpha: f64,
    new_size: ImageSize,
    center_principal_point: bool,
) -> Result<(Intrinsics, PixelRect), CameraError> {
    model.distortion.require_standard(
        "optimal_new_camera_matrix (for a fisheye camera use fisheye::estimate_new_camera_matrix)",
    )?;
    if !alpha.is_finite() {
        return Err(CameraError::BadParameter {
            name: "alpha",
            value: alpha,
            requirement: "finite (0 = only valid pixels, 1 = all source pixels)",
        });
    }
    let k = &model.intrinsics;
    let new_w = f64::from(new_size.width);
    let new_h = f64::from(new_size.height);
    let new_image = PixelRect::of_image(new_size);
    let (fx, fy, cx, cy, roi) = if center_principal_point {
        let (cx0, cy0) = (k.cx, k.cy);
        let cx = (new_w - 1.0) * 0.5;
        let cy = (new_h - 1.0) * 0.5;
        let (inner, outer) = undistort_rectangles(model, image_size, Some(k.matrix()))?;
        let s0 = cv_max(
            cv_max(
                cv_max(cx / (cx0 - inner.x), cy / (cy0 - inner.y)),
                cx / (inner.x + inner.width - cx0),
            ),
            cy / (inner.y + inner.height - cy0),
        );
        let s1 = cv_min(
            cv_min(
                cv_min(cx / (cx0 - outer.x), cy / (cy0 - outer.y)),
                cx / (outer.x + outer.width - cx0),
            ),
            cy / (outer.y + outer.height - cy0),
        );
        let s = s0 * (1.0 - alpha) + s1 * alpha;
        let scaled = RectF {
            x: (inner.x - cx0) * s + cx,
            y: (inner.y - cy0) * s + cy,
            width: inner.width * s,
            height: inner.height * s,
        };
        let r = PixelRect {
            x: cv_ceil(scaled.x),
            y: cv_ceil(scaled.y),
            width: cv_floor(scaled.width),
            height: cv_floor(scaled.height),
        };
        (k.fx * s, k.fy * s, cx, cy, r.intersect(&new_image))
    } else {
        let (inner, outer) = undistort_rectangles(model, image_size, None)?;
        let fx0 = (new_w - 1.0) / inner.width;
        let fy0 = (new_h - 1.0) / inner.height;
        let cx0 = -fx0 * inner.x;
        let cy0 = -fy0 * inner.y;
        let fx1 = (new_w - 1.0) / outer.width;
        let fy1 = (new_h - 1.0) / outer.height;
        let cx1 = -fx1 * outer.x;
        let cy1 = -fy1 * outer.y;
        let fx = fx0 * (1.0 - alpha) + fx1 * alpha;
        let fy = fy0 * (1.0 - alpha) + fy1 * alpha;
        let cx = cx0 * (1.0 - alpha) + cx1 * alpha;
        let cy = cy0 * (1.0 - alpha) + cy1 * alpha;
        let m = Matrix3::new(fx, k.skew, cx, 0.0, fy, cy, 0.0, 0.0, 1.0);
        let roi = if m.iter().all(|v| v.is_finite()) {
            let (inner, _) = undistort_rectangles(model, image_size, Some(m))?;
            PixelRect {
                x: cv_round(inner.x),
                y: cv_round(inner.y),
                width: cv_round(inner.width),
                height: cv_round(inner.height),
            }
            .intersect(&new_image)
        } else {
            PixelRect::default()
        };
        (fx, fy, cx, cy, roi)
    };
    let degenerate = CameraError::DegenerateNewCamera { fx, fy, cx, cy };
    let intrinsics = Intrinsics::new(fx, fy, cx, cy, k.skew).map_err(|_| degenerate)?;
    Ok((intrinsics, roi))
}

/// A rectangle with real coordinates (OpenCV's `Rect_<double>`).
#[derive(Debug, Clone, Copy, PartialEq)]
struct RectF {
    x: f64,
    y: f64,
    width: f64,
    height: f64,
}

/// OpenCV's `getUndistortRectangles` with R = I: the inner (all valid) and outer (all source
/// pixels) rectangles of the undistorted image border, in normalized coordinates or, with
/// `new_camera`, in its pixels.
fn undistort_rectangles(
    model: &CameraModel,
    image_size: ImageSize,
    new_camera: Option<Matrix3<f64>>,
) -> Result<(RectF, RectF), CameraError> {
    const N: u32 = 9;
    let step_x = f64::from(image_size.width - 1) / f64::from(N - 1);
    let step_y = f64::from(image_size.height - 1) / f64::from(N - 1);
    let mut grid = Vec::with_capacity(4 * (N as usize - 1));
    let mut pts = Vec::with_capacity(grid.capacity());
    for y in 0..N {
        for x in 0..N {
            if x == 0 || x == N - 1 || y == 0 || y == N - 1 {
                grid.push((x, y));
                pts.push(Vector2::new(f64::from(x) * step_x, f64::from(y) * step_y));
            }
        }
    }
    let frame = OutputFrame {
        rectification: None,
        new_camera,
    };
    let und = undistort_points_to(model, &pts, UndistortMode::OpenCvParity, &frame)?;
    let max_f = f64::from(f32::MAX);
    let (mut ix0, mut ix1, mut iy0, mut iy1) = (-max_f, max_f, -max_f, max_f);
    let (mut ox0, mut ox1, mut oy0, mut oy1) = (max_f, -max_f, max_f, -max_f);
    for (&(x, y), u) in grid.iter().zip(&und) {
        let p = u.output;
        ox0 = cv_min(ox0, p.x);
        ox1 = cv_max(ox1, p.x);
        oy0 = cv_min(oy0, p.y);
        oy1 = cv_max(oy1, p.y);
        if x == 0 {
            ix0 = cv_max(ix0, p.x);
        }
        if x == N - 1 {
            ix1 = cv_min(ix1, p.x);
        }
        if y == 0 {
            iy0 = cv_max(iy0, p.y);
        }
        if y == N - 1 {
            iy1 = cv_min(iy1, p.y);
        }
    }
    Ok((
        RectF {
            x: ix0,
            y: iy0,
            width: ix1 - ix0,
            height: iy1 - iy0,
        },
        RectF {
            x: ox0,
            y: oy0,
            width: ox1 - ox0,
            height: oy1 - oy0,
        },
    ))
}

/// OpenCV's `MAX(a, b)` / `std::max`: `a < b ? b : a`.
fn cv_max(a: f64, b: f64) -> f64 {
    if a < b {
        b
    } else {
        a
    }
}

/// OpenCV's `MIN(a, b)` / `std::min`: `b < a ? b : a`.
fn cv_min(a: f64, b: f64) -> f64 {
    if b < a {
        b
    } else {
        a
    }
}

/// An integer from a rounded value, or `i32::MIN` (what x86's conversion gives OpenCV) when
/// it is not finite or out of range.
fn to_i32(v: f64) -> i32 {
    if v.is_finite() && v >= f64::from(i32::MIN) && v <= f64::from(i32::MAX) {
        v as i32
    } else {
        i32::MIN
    }
}

/// `cvRound`: nearest, ties to even.
fn cv_round(v: f64) -> i32 {
    to_i32(v.round_ties_even())
}

/// `cvFloor`.
fn cv_floor(v: f64) -> i32 {
    to_i32(v.floor())
}

/// `cvCeil`.
fn cv_ceil(v: f64) -> i32 {
    to_i32(v.ceil())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::Distortion;

    fn model(coeffs: &[f64]) -> CameraModel {
        CameraModel::new(
            Intrinsics::new(600.0, 600.0, 319.5, 239.5, 0.0).unwrap(),
            Distortion::from_coeffs(coeffs).unwrap(),
        )
        .unwrap()
    }

    fn size() -> ImageSize {
        ImageSize::new(640, 480).unwrap()
    }

    #[test]
    fn no_distortion_keeps_the_camera_and_full_roi() {
        let m = model(&[]);
        for alpha in [0.0, 0.5, 1.0] {
            let (k, roi) = optimal_new_camera_matrix(&m, size(), alpha, size(), false).unwrap();
            assert!(
                (k.fx - 600.0).abs() < 1e-9 && (k.cx - 319.5).abs() < 1e-9,
                "{k:?}"
            );
            assert_eq!(
                roi,
                PixelRect {
                    x: 0,
                    y: 0,
                    width: 639,
                    height: 479
                }
            );
        }
    }

    #[test]
    fn barrel_alpha_zero_zooms_in_and_one_zooms_out() {
        let m = model(&[-0.3, 0.08, 0.0, 0.0]);
        let (k0, roi0) = optimal_new_camera_matrix(&m, size(), 0.0, size(), false).unwrap();
        let (k1, roi1) = optimal_new_camera_matrix(&m, size(), 1.0, size(), false).unwrap();
        assert!(k0.fx > k1.fx, "{k0:?} {k1:?}");
        assert!(roi0.area() > roi1.area(), "{roi0} {roi1}");
    }

    #[test]
    fn alpha_extrapolates_linearly() {
        let m = model(&[-0.3, 0.08, 0.0, 0.0]);
        let f = |a| {
            optimal_new_camera_matrix(&m, size(), a, size(), false)
                .unwrap()
                .0
                .fx
        };
        let (f0, f1, f2) = (f(0.0), f(1.0), f(2.0));
        assert!((f2 - (2.0 * f1 - f0)).abs() < 1e-9);
    }

    #[test]
    fn nan_alpha_is_an_error() {
        let m = model(&[-0.1, 0.0, 0.0, 0.0]);
        let err = optimal_new_camera_matrix(&m, size(), f64::NAN, size(), false);
        assert!(matches!(
            err,
            Err(CameraError::BadParameter { name: "alpha", .. })
        ));
    }

    #[test]
    fn centred_principal_point_is_the_new_image_centre() {
        let m = model(&[-0.2, 0.05, 0.001, 0.0]);
        let new = ImageSize::new(800, 600).unwrap();
        let (k, _) = optimal_new_camera_matrix(&m, size(), 0.5, new, true).unwrap();
        assert_eq!((k.cx, k.cy), (399.5, 299.5));
    }

    #[test]
    fn rect_intersection_is_opencvs() {
        let a = PixelRect {
            x: -5,
            y: 2,
            width: 20,
            height: 10,
        };
        let b = PixelRect {
            x: 0,
            y: 0,
            width: 10,
            height: 10,
        };
        assert_eq!(
            a.intersect(&b),
            PixelRect {
                x: 0,
                y: 2,
                width: 10,
                height: 8
            }
        );
        let far = PixelRect {
            x: 50,
            y: 50,
            width: 1,
            height: 1,
        };
        assert_eq!(a.intersect(&far), PixelRect::default());
        let touching = PixelRect {
            x: 10,
            y: 0,
            width: 5,
            height: 5,
        };
        assert_eq!(b.intersect(&touching), PixelRect::default());
    }

    #[test]
    fn rounding_is_ties_to_even() {
        assert_eq!((cv_round(2.5), cv_round(3.5), cv_round(-2.5)), (2, 4, -2));
        assert_eq!((cv_floor(-0.5), cv_ceil(-0.5)), (-1, 0));
        assert_eq!(cv_round(f64::NAN), i32::MIN);
    }
}
