//! Marker corners from sub-pixel edge lines, for pose accuracy.
//!
//! The detector's `cornerSubPix` corners are biased inward at a marker's convex outer corners:
//! on the rendered arena (blur σ 0.5 px) every corner of a 47 px marker sits 0.15-0.3 px
//! inside the true square, and unevenly, which tilts the world marker's pose by ~0.7°: a
//! bias that no averaging over frames removes. Edges are not biased that way: a symmetric blur
//! leaves a straight black-to-white edge where the intensity crosses the mean of its two
//! levels. So each side of the black square is re-measured:
//! 1. along the middle of the side ([`EDGE_SPAN`] of its length, away from the corners),
//!    about one profile per pixel is sampled across the edge (bilinear, ¼ px steps,
//!    half a cell inside and outside);
//! 2. the edge point is where the profile crosses the mean of its inner (black border) and
//!    outer (white quiet zone) levels, linearly interpolated; a profile without enough
//!    contrast ([`MIN_CONTRAST`]) or without a single crossing is skipped;
//! 3. the edge points are undistorted to normalized camera coordinates, where the side is a
//!    straight line, and a total-least-squares line is fitted;
//! 4. adjacent lines are intersected and the corners mapped back to pixels through the
//!    camera model.
//!
//! When anything is degenerate (too few edge points, near-parallel lines, a corner moving more
//! than [`MAX_SHIFT_PX`]) the detector's corners are kept, so the refinement never makes a
//! marker unusable.

use crate::camera::{undistort_point, CameraModel, UndistortMode};
use image::GrayImage;
use nalgebra::{Matrix2, Point2, Vector2};

/// Fraction of each side (centred) where edge profiles are taken: the corners' own blur and the
/// neighbouring side stay out of the profiles.
pub const EDGE_SPAN: f64 = 0.7;
/// A profile whose outer and inner levels differ by less than this (grey levels) is skipped.
pub const MIN_CONTRAST: f64 = 20.0;
/// A refined corner further than this from the detector's (pixels) means a failed fit; the
/// detector's corners are kept.
pub const MAX_SHIFT_PX: f64 = 2.0;
/// Fewer edge points on a side than this and the side is not refined.
const MIN_POINTS: usize = 5;

/// Bilinear grey level at a pixel position (pixel centres at integers); `None` outside.
fn sample(img: &GrayImage, p: Vector2<f64>) -> Option<f64> {
    let (w, h) = (img.width() as f64, img.height() as f64);
    if !(p.x >= 0.0 && p.y >= 0.0 && p.x < w - 1.0 && p.y < h - 1.0) {
        return None;
    }
    let (x0, y0) = (p.x.floor(), p.y.floor());
    let (fx, fy) = (p.x - x0, p.y - y0);
    let (x0, y0) = (x0 as u32, y0 as u32);
    let g = |x: u32, y: u32| f64::from(img.get_pixel(x, y).0[0]);
    let top = g(x0, y0) * (1.0 - fx) + g(x0 + 1, y0) * fx;
    let bottom = g(x0, y0 + 1) * (1.0 - fx) + g(x0 + 1, y0 + 1) * fx;
    Some(top * (1.0 - fy) + bottom * fy)
}

/// Offset (pixels, along `normal`) of the mid-level crossing of the profile through `p`.
fn edge_offset(img: &GrayImage, p: Vector2<f64>, normal: Vector2<f64>, reach: f64) -> Option<f64> {
    const STEP: f64 = 0.25;
    let n = (reach / STEP).ceil() as i32;
    let mut profile = Vec::with_capacity(2 * n as usize + 1);
    for i in -n..=n {
        let s = f64::from(i) * STEP;
        profile.push((s, sample(img, p + normal * s)?));
    }
    let k = (profile.len() / 4).max(1);
    let inner = profile[..k].iter().map(|v| v.1).sum::<f64>() / k as f64;
    let outer = profile[profile.len() - k..]
        .iter()
        .map(|v| v.1)
        .sum::<f64>()
        / k as f64;
    if outer - inner < MIN_CONTRAST {
        return None;
    }
    let mid = 0.5 * (inner + outer);
    let mut found = None;
    for w in profile.windows(2) {
        let ((s0, v0), (s1, v1)) = (w[0], w[1]);
        if (v0 - mid) * (v1 - mid) <= 0.0 && v0 != v1 {
            if found.is_some() {
                return None; // several crossings: noise or a neighbouring structure
            }
            found = Some(s0 + (mid - v0) / (v1 - v0) * (s1 - s0));
        }
    }
    found
}

/// A line `n·x = c` (unit `n`) fitted by total least squares.
fn fit_line(points: &[Vector2<f64>]) -> Option<(Vector2<f64>, f64)> {
    if points.len() < MIN_POINTS {
        return None;
    }
    let mean = points.iter().sum::<Vector2<f64>>() / points.len() as f64;
    let mut cov = Matrix2::zeros();
    for p in points {
        let d = p - mean;
        cov += d * d.transpose();
    }
    let eig = cov.symmetric_eigen();
    let i = if eig.eigenvalues[0] <= eig.eigenvalues[1] {
        0
    } else {
        1
    };
    let n: Vector2<f64> = eig.eigenvectors.column(i).into();
    n.iter().all(|v| v.is_finite()).then(|| (n, n.dot(&mean)))
}

/// The marker's corners (pixels, detector order) re-measured from its four edges, or the
/// input corners when the refinement fails (see the module doc).
pub fn refine_corners_by_edges(
    img: &GrayImage,
    camera: &CameraModel,
    corners: &[Point2<f64>; 4],
    cells_per_side: usize,
) -> [Point2<f64>; 4] {
    refine(img, camera, corners, cells_per_side).unwrap_or(*corners)
}

fn refine(
    img: &GrayImage,
    camera: &CameraModel,
    corners: &[Point2<f64>; 4],
    cells_per_side: usize,
) -> Option<[Point2<f64>; 4]> {
    let c: [Vector2<f64>; 4] = corners.map(|p| p.coords);
    let centre = c.iter().sum::<Vector2<f64>>() / 4.0;
    let mode = UndistortMode::accurate();
    let mut lines = [(Vector2::zeros(), 0.0); 4];
    for k in 0..4 {
        let (a, b) = (c[k], c[(k + 1) % 4]);
        let d = b - a;
        let len = d.norm();
        if len.is_nan() || len <= 4.0 {
            return None;
        }
        let mut normal = Vector2::new(d.y, -d.x) / len;
        if normal.dot(&(0.5 * (a + b) - centre)) < 0.0 {
            normal = -normal;
        }
        // Half a cell inside (black border) and outside (quiet zone), 1.5 px at least.
        let reach = (len / cells_per_side.max(1) as f64 * 0.5).clamp(1.5, 6.0);
        let count = (len * EDGE_SPAN).round().max(2.0) as usize;
        let mut points = Vec::with_capacity(count);
        for i in 0..count {
            let t = 0.5 - EDGE_SPAN / 2.0 + EDGE_SPAN * (i as f64 + 0.5) / count as f64;
            let p = a + d * t;
            if let Some(s) = edge_offset(img, p, normal, reach) {
                let e = undistort_point(camera, p + normal * s, mode).ok()?;
                if e.converged {
                    points.push(e.normalized);
                }
            }
        }
        lines[k] = fit_line(&points)?;
    }
    let mut out = *corners;
    for k in 0..4 {
        // Corner k joins side k−1 (from corner k−1) and side k (to corner k+1).
        let (n1, c1) = lines[(k + 3) % 4];
        let (n2, c2) = lines[k];
        let m = Matrix2::new(n1.x, n1.y, n2.x, n2.y);
        let det = m.determinant();
        if det.abs() < 1e-6 {
            return None;
        }
        let x = m.try_inverse()? * Vector2::new(c1, c2);
        let px = camera.pixel_from_normalized(x);
        if !px.iter().all(|v| v.is_finite()) || (px - c[k]).norm() > MAX_SHIFT_PX {
            return None;
        }
        out[k] = Point2::from(px);
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::{Distortion, Intrinsics};

    /// A black square on white, antialiased by 8x8 supersampling and blurred (σ 0.7 px, a
    /// camera's optics), corners known exactly.
    fn square_image(corners: [Vector2<f64>; 4]) -> GrayImage {
        let inside = |p: Vector2<f64>| {
            (0..4).all(|k| {
                let (a, b) = (corners[k], corners[(k + 1) % 4]);
                let d = b - a;
                (d.x * (p.y - a.y) - d.y * (p.x - a.x)) >= 0.0
            })
        };
        let sharp = GrayImage::from_fn(120, 100, |x, y| {
            let mut dark = 0;
            for i in 0..8 {
                for j in 0..8 {
                    let p = Vector2::new(
                        f64::from(x) - 0.5 + (f64::from(i) + 0.5) / 8.0,
                        f64::from(y) - 0.5 + (f64::from(j) + 0.5) / 8.0,
                    );
                    dark += u32::from(inside(p));
                }
            }
            image::Luma([(230.0 - 200.0 * f64::from(dark) / 64.0).round() as u8])
        });
        imageproc::filter::gaussian_blur_f32(&sharp, 0.7)
    }

    #[test]
    fn edges_recover_the_exact_corners_of_a_blurred_square() {
        let camera = CameraModel::new(
            Intrinsics::new(500.0, 500.0, 60.0, 50.0, 0.0).unwrap(),
            Distortion::none(),
        )
        .unwrap();
        // Clockwise in the image (y down): TL, TR, BR, BL.
        let truth = [
            Vector2::new(30.3, 20.7),
            Vector2::new(85.1, 25.2),
            Vector2::new(80.6, 78.9),
            Vector2::new(27.4, 74.1),
        ];
        let img = square_image(truth);
        let start = truth.map(|p| Point2::from(p + Vector2::new(0.4, -0.3)));
        let got = refine_corners_by_edges(&img, &camera, &start, 6);
        for k in 0..4 {
            let e = (got[k].coords - truth[k]).norm();
            // Measured 0.04 px worst (bilinear sampling of an 8-bit edge).
            assert!(e < 0.05, "corner {k}: {} vs {} ({e} px)", got[k], truth[k]);
        }
    }

    #[test]
    fn a_blank_image_keeps_the_detector_corners() {
        let camera = CameraModel::new(
            Intrinsics::new(500.0, 500.0, 60.0, 50.0, 0.0).unwrap(),
            Distortion::none(),
        )
        .unwrap();
        let img = GrayImage::from_pixel(120, 100, image::Luma([128]));
        let start = [(30.0, 20.0), (80.0, 20.0), (80.0, 70.0), (30.0, 70.0)]
            .map(|(x, y)| Point2::new(x, y));
        assert_eq!(refine_corners_by_edges(&img, &camera, &start, 6), start);
    }
}
