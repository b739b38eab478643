//! The accurate ChArUco mode ([`super::CharucoDetector::accurate`]): every inner corner of the
//! board is predicted, those whose markers were not found included, each prediction is
//! refined to convergence and kept only when the image around it is a chessboard saddle of
//! the board's orientation there.
//!
//! Prediction. With a camera: one board pose from all detected board markers (IPPE + LM,
//! through the lens model, fisheye included; a marker whose corners disagree with the others'
//! pose by more than [`MARKER_OUTLIER_PX`] is dropped), every corner projected; then a second
//! pose from the corners accepted so far (far more accurate than marker outlines) predicts the
//! corners the first missed. Without a camera: from the local grid, a homography fitted to
//! the detected corners of the markers that touch the corner, then, growing outward, one
//! fitted to the accepted corners within two squares (no single marker's homography, which a
//! wide lens bends away from the corner).
//!
//! Refinement. cornerSubPix with OpenCV's criteria pulls the prediction in (in OpenCV's
//! window, which cannot reach the markers' corners, computed from the predicted geometry
//! rather than from detected markers, which may be missing), then a saddle-point fit
//! converges on the junction: the stationary point of a quadratic fitted to the smoothed
//! image within most of the gap to the markers, re-centred to 1e-3 px. cornerSubPix alone
//! stops at OpenCV's 0.1 px steps, and run to convergence its gradients in those small windows
//! pick up the markers' edges: on the renders of `tests/charuco_truth.rs` it gave 0.066 px
//! mean (wide lens) where the saddle fit gives 0.022 px.
//!
//! Verification. The refined corner must stay within half the gap to the markers of its
//! prediction, and samples along the four diagonals, inside the white margin of the two
//! marker squares and inside the two black squares, must split into light and dark as the
//! board's squares are: a corner under an occluder, beyond the lens's field, on the wrong
//! saddle (the neighbours have the opposite orientation) or on a marker's edge is rejected.

use super::board::CharucoBoard;
use super::board_pose::board_pose;
use super::types::Marker;
use crate::calib::zhang::find_homography;
use crate::camera::{CameraModel, Projector};
use crate::imgproc::{corner_subpix, SubpixCriteria};
use image::GrayImage;
use nalgebra::{Matrix3, Point2, Point3, Vector2, Vector3};

/// The cornerSubPix that brings the prediction near the junction: OpenCV's ChArUco criteria
/// (30 steps, 0.1 px). Run to convergence (1e-3 px) instead it wanders in the small windows
/// the markers leave and gives up more often (on the fisheye renders of
/// `tests/charuco_truth.rs`: 512 corners instead of 608).
const PULL_IN: SubpixCriteria = SubpixCriteria {
    max_iterations: 30,
    epsilon: 0.1,
};

/// The saddle fit's radius, as a fraction of the gap from the corner to its markers' corners
/// (pixels), and its bounds, pixels. Measured on the renders of `tests/charuco_truth.rs`:
/// 0.5, 0.6 and 0.8 give 0.027, 0.024 and 0.022 px mean on the wide views.
const SADDLE_RADIUS: f64 = 0.8;
const MIN_SADDLE_RADIUS_PX: f64 = 1.5;
const MAX_SADDLE_RADIUS_PX: f64 = 5.0;

/// The Gaussian smoothing before the saddle fit, pixels (0.5 and 1.2 measured worse or no
/// better: 0.027 and 0.023 px mean on the wide views).
const SADDLE_SMOOTHING_PX: f64 = 0.8;

/// The saddle fit stops when a step is under this, pixels.
const SADDLE_EPS_PX: f64 = 1e-3;

/// Saddle-fit iterations at most.
const SADDLE_ITERATIONS: usize = 20;

/// A marker whose corners lie further than this (pixels) from the board pose fitted to all
/// markers is left out of the pose (a wrong id, a badly fitted outline).
const MARKER_OUTLIER_PX: f64 = 4.0;

/// The gap from a corner to its markers' corners must be at least this (pixels): below, the
/// window and the verification samples would straddle the markers.
const MIN_GAP_PX: f64 = 2.0;

/// Mean difference between the light and the dark samples, grey levels, below which a corner
/// is rejected (an occluder, the black beyond a fisheye's field).
const MIN_CONTRAST: f64 = 15.0;

/// The darkest light sample must exceed the lightest dark one by this fraction of the mean
/// difference.
const MIN_SEPARATION: f64 = 0.25;

/// The light samples (and the dark ones) may differ among themselves by at most this
/// fraction of the mean difference: a junction half under an occluder has a grey side.
const MAX_SPREAD: f64 = 0.5;

/// Fractions of the corner-to-marker gap (board units, along each diagonal) at which the
/// verification samples lie.
const SAMPLE_AT: [f64; 2] = [0.45, 0.8];

/// Corners accepted before the second, corner-based pose is fitted.
const MIN_POSE_CORNERS: usize = 6;

/// A map from the board plane (board x, y in metres) to pixels.
enum BoardMap<'a> {
    /// Through the camera at a pose.
    Pose(&'a Projector),
    /// A homography (board → pixels).
    Homography(Matrix3<f64>),
}

impl BoardMap<'_> {
    fn map(&self, p: Vector2<f64>) -> Option<Vector2<f64>> {
        let q = match self {
            BoardMap::Pose(projector) => projector.project(0, &Vector3::new(p.x, p.y, 0.0)).ok()?,
            BoardMap::Homography(h) => {
                let v = h * Vector3::new(p.x, p.y, 1.0);
                if v.z.abs() <= f64::EPSILON {
                    return None;
                }
                Vector2::new(v.x / v.z, v.y / v.z)
            }
        };
        (q.x.is_finite() && q.y.is_finite()).then_some(q)
    }
}

/// The accurate corners (ids ascending, pixels) from `markers` (indices by board marker in
/// `found`).
pub(super) fn accurate_corners(
    board: &CharucoBoard,
    camera: Option<&CameraModel>,
    gray: &GrayImage,
    markers: &[Marker],
    found: &[Option<usize>],
) -> Vec<(u32, Point2<f64>)> {
    let n = board.corner_count();
    let mut accepted: Vec<Option<Point2<f64>>> = vec![None; n];
    let camera_done = camera.is_some_and(|camera| {
        predict_through_camera(board, camera, gray, markers, found, &mut accepted)
    });
    if !camera_done {
        predict_from_grid(board, gray, markers, found, &mut accepted);
    }
    accepted
        .iter()
        .enumerate()
        .filter_map(|(id, p)| Some((id as u32, (*p)?)))
        .collect()
}

/// With a camera: the board pose from the markers, then from the accepted corners. False when
/// no pose could be fitted (the caller falls back on the local grid).
fn predict_through_camera(
    board: &CharucoBoard,
    camera: &CameraModel,
    gray: &GrayImage,
    markers: &[Marker],
    found: &[Option<usize>],
    accepted: &mut [Option<Point2<f64>>],
) -> bool {
    let mut used: Vec<(usize, usize)> = found
        .iter()
        .enumerate()
        .filter_map(|(index, k)| Some((index, (*k)?)))
        .collect();
    let mut pose = None;
    while !used.is_empty() {
        let (mut object, mut image) = (Vec::new(), Vec::new());
        for &(index, k) in &used {
            let Some(corners) = board.marker_object_corners(index) else {
                continue;
            };
            object.extend(corners);
            image.extend(markers[k].corners);
        }
        let Ok(p) = board_pose(camera, &object, &image) else {
            break;
        };
        let Ok(projector) = Projector::new(camera, &p.rvec, &p.tvec) else {
            break;
        };
        // The marker that disagrees most with the pose, if beyond the outlier bound.
        let worst = used
            .iter()
            .enumerate()
            .map(|(u, &(index, k))| {
                let err = board.marker_object_corners(index).map_or(0.0, |obj| {
                    obj.iter()
                        .zip(&markers[k].corners)
                        .map(|(o, c)| {
                            projector
                                .project(0, &o.coords)
                                .map_or(f64::INFINITY, |q| (q - c.coords).norm())
                        })
                        .fold(0.0, f64::max)
                });
                (u, err)
            })
            .max_by(|a, b| a.1.total_cmp(&b.1));
        pose = Some(projector);
        match worst {
            Some((u, err)) if err > MARKER_OUTLIER_PX && used.len() > 1 => {
                used.remove(u);
            }
            _ => break,
        }
    }
    let Some(projector) = pose else {
        return false;
    };
    let map = BoardMap::Pose(&projector);
    for id in 0..accepted.len() as u32 {
        accepted[id as usize] = refine_predicted(board, gray, id, &map);
    }
    // A second pose from the accepted corners for the corners the first one missed.
    let ids: Vec<u32> = (0..accepted.len() as u32)
        .filter(|&id| accepted[id as usize].is_some())
        .collect();
    if ids.len() >= MIN_POSE_CORNERS && ids.len() < accepted.len() && !board.corners_collinear(&ids)
    {
        let object: Vec<Point3<f64>> = ids.iter().filter_map(|&id| board.corner(id)).collect();
        let image: Vec<Point2<f64>> = ids.iter().filter_map(|&id| accepted[id as usize]).collect();
        if let Some(projector) = board_pose(camera, &object, &image)
            .ok()
            .and_then(|p| Projector::new(camera, &p.rvec, &p.tvec).ok())
        {
            let map = BoardMap::Pose(&projector);
            for id in 0..accepted.len() as u32 {
                if accepted[id as usize].is_none() {
                    accepted[id as usize] = refine_predicted(board, gray, id, &map);
                }
            }
        }
    }
    true
}

/// Without a camera: local homographies, first from each corner's markers, then growing from
/// the accepted corners.
fn predict_from_grid(
    board: &CharucoBoard,
    gray: &GrayImage,
    markers: &[Marker],
    found: &[Option<usize>],
    accepted: &mut [Option<Point2<f64>>],
) {
    for id in 0..accepted.len() as u32 {
        let Some(near) = board.nearest_markers(id) else {
            continue;
        };
        let (mut object, mut image) = (Vec::new(), Vec::new());
        for &(index, _) in &near {
            let (Some(k), Some(obj)) = (found[index], board.marker_object_corners(index)) else {
                continue;
            };
            object.extend(obj.iter().map(|p| Vector2::new(p.x, p.y)));
            image.extend(markers[k].corners.iter().map(|p| p.coords));
        }
        if let Some(h) = find_homography(&object, &image, false) {
            accepted[id as usize] = refine_predicted(board, gray, id, &BoardMap::Homography(h));
        }
    }
    let (cols, rows) = {
        let (w, h) = board.squares();
        ((w - 1) as i64, (h - 1) as i64)
    };
    // The accepted corners around each one when it was last tried: a corner is tried again
    // only when it has more.
    let mut tried = vec![0usize; accepted.len()];
    loop {
        let mut grew = false;
        for id in 0..accepted.len() {
            if accepted[id].is_some() {
                continue;
            }
            let (i, j) = (id as i64 % cols, id as i64 / cols);
            let (mut object, mut image) = (Vec::new(), Vec::new());
            for dj in -2..=2 {
                for di in -2..=2 {
                    let (ni, nj) = (i + di, j + dj);
                    if ni < 0 || nj < 0 || ni >= cols || nj >= rows {
                        continue;
                    }
                    let nid = (nj * cols + ni) as u32;
                    let (Some(p), Some(obj)) = (accepted[nid as usize], board.corner(nid)) else {
                        continue;
                    };
                    object.push(Vector2::new(obj.x, obj.y));
                    image.push(p.coords);
                }
            }
            if object.len() < 4 || object.len() <= tried[id] {
                continue;
            }
            tried[id] = object.len();
            if let Some(h) = find_homography(&object, &image, false) {
                let p = refine_predicted(board, gray, id as u32, &BoardMap::Homography(h));
                if p.is_some() {
                    accepted[id] = p;
                    grew = true;
                }
            }
        }
        if !grew {
            break;
        }
    }
}

/// Corner `id` predicted by `map`, refined and verified; `None` when it is not a saddle of
/// the board's orientation there.
fn refine_predicted(
    board: &CharucoBoard,
    gray: &GrayImage,
    id: u32,
    map: &BoardMap<'_>,
) -> Option<Point2<f64>> {
    let object = board.corner(id)?;
    let corner = Vector2::new(object.x, object.y);
    let predicted = map.map(corner)?;
    let gap = 0.5 * (board.square_length() - board.marker_length());
    let diagonals = [(-1.0, -1.0), (1.0, -1.0), (-1.0, 1.0), (1.0, 1.0)];
    // Pixel offsets from the corner to the points at the given gap fractions on each
    // diagonal (the markers' corners at fraction 1).
    let offset = |(sx, sy): (f64, f64), t: f64| -> Option<Vector2<f64>> {
        Some(map.map(corner + Vector2::new(sx, sy) * (gap * t))? - predicted)
    };
    let mut near = f64::INFINITY;
    for &d in &diagonals {
        near = near.min(offset(d, 1.0)?.norm());
    }
    if near < MIN_GAP_PX {
        return None;
    }
    // OpenCV's window rule: the window may not reach the markers' corners (2 px to spare).
    let half = ((near - 2.0) as usize).clamp(1, 10);
    let (w, h) = (f64::from(gray.width()), f64::from(gray.height()));
    let margin = half as f64 + 2.0;
    if !(predicted.x >= margin
        && predicted.y >= margin
        && predicted.x <= w - 1.0 - margin
        && predicted.y <= h - 1.0 - margin)
    {
        return None;
    }
    // cornerSubPix with OpenCV's criteria pulls the prediction in (it may leave it where it
    // is), then the saddle fit converges on the junction.
    let mut refined = [Point2::new(predicted.x as f32, predicted.y as f32)];
    corner_subpix(gray, &mut refined, (half, half), None, PULL_IN).ok()?;
    let pulled = Vector2::new(f64::from(refined[0].x), f64::from(refined[0].y));
    let r = saddle_point(
        gray,
        pulled,
        (SADDLE_RADIUS * near).clamp(MIN_SADDLE_RADIUS_PX, MAX_SADDLE_RADIUS_PX),
    )?;
    if (r - predicted).norm() > 0.5 * near {
        return None;
    }
    let (ci, cj) = {
        let (cols, _) = board.squares();
        (id % (cols - 1), id / (cols - 1))
    };
    let (mut dark, mut light) = (Vec::new(), Vec::new());
    for &(sx, sy) in &diagonals {
        let square = (ci + u32::from(sx > 0.0), cj + u32::from(sy > 0.0));
        for t in SAMPLE_AT {
            let v = bilinear(gray, r + offset((sx, sy), t)?)?;
            if board.is_black(square.0, square.1) {
                dark.push(v);
            } else {
                light.push(v);
            }
        }
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    let contrast = mean(&light) - mean(&dark);
    let lo = light.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = dark.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let spread = |v: &[f64]| {
        v.iter().copied().fold(f64::NEG_INFINITY, f64::max)
            - v.iter().copied().fold(f64::INFINITY, f64::min)
    };
    let ok = contrast >= MIN_CONTRAST
        && lo - hi >= MIN_SEPARATION * contrast
        && spread(&light).max(spread(&dark)) <= MAX_SPREAD * contrast;
    ok.then(|| Point2::from(r))
}

/// The grey level at `p` (pixels, centres at integers), bilinear; `None` outside the image.
fn bilinear(gray: &GrayImage, p: Vector2<f64>) -> Option<f64> {
    let (w, h) = (gray.width() as f64, gray.height() as f64);
    if !(p.x >= 0.0 && p.y >= 0.0 && p.x <= w - 1.0 && p.y <= h - 1.0) {
        return None;
    }
    let (x0, y0) = (p.x.floor(), p.y.floor());
    let (ax, ay) = (p.x - x0, p.y - y0);
    let (x0, y0) = (x0 as u32, y0 as u32);
    let (x1, y1) = (
        (x0 + 1).min(gray.width() - 1),
        (y0 + 1).min(gray.height() - 1),
    );
    let g = |x: u32, y: u32| f64::from(gray.get_pixel(x, y).0[0]);
    let top = g(x0, y0) * (1.0 - ax) + g(x1, y0) * ax;
    let bottom = g(x0, y1) * (1.0 - ax) + g(x1, y1) * ax;
    Some(top * (1.0 - ay) + bottom * ay)
}

/// The saddle point of the image near `start` (pixels): the stationary point of a quadratic
/// fitted (Gaussian weights) to the image smoothed by [`SADDLE_SMOOTHING_PX`], over the
/// pixels within `radius` px of the estimate, re-centred until it moves under 1e-3 px. For a
/// point-symmetric junction the fit centred on it has no linear term, so the fixed point is
/// the junction itself; a small radius keeps the markers' edges out. `None` when the fit is
/// not a saddle or leaves the radius.
fn saddle_point(gray: &GrayImage, start: Vector2<f64>, radius: f64) -> Option<Vector2<f64>> {
    let sigma = SADDLE_SMOOTHING_PX;
    let taps = (3.0 * sigma).ceil() as i64;
    let kernel: Vec<f64> = (-taps..=taps)
        .map(|k| (-(k * k) as f64 / (2.0 * sigma * sigma)).exp())
        .collect();
    let ksum: f64 = kernel.iter().sum();
    let reach = radius.ceil() as i64;
    let half = reach + taps;
    let side = (2 * half + 1) as usize;
    let mut p = start;
    let weight_sigma2 = (0.5 * radius).powi(2).max(0.25);
    for _ in 0..SADDLE_ITERATIONS {
        let mut patch = vec![0.0; side * side];
        for j in 0..side {
            for i in 0..side {
                let q = p + Vector2::new(i as f64 - half as f64, j as f64 - half as f64);
                patch[j * side + i] = bilinear(gray, q)?;
            }
        }
        // Separable smoothing, valid part only.
        let inner = side - 2 * taps as usize;
        let mut rows = vec![0.0; side * inner];
        for j in 0..side {
            for i in 0..inner {
                rows[j * inner + i] = (0..kernel.len())
                    .map(|k| kernel[k] * patch[j * side + i + k])
                    .sum::<f64>()
                    / ksum;
            }
        }
        let mut normal = nalgebra::Matrix6::<f64>::zeros();
        let mut rhs = nalgebra::Vector6::<f64>::zeros();
        for j in 0..inner {
            for i in 0..inner {
                let (x, y) = (i as f64 - reach as f64, j as f64 - reach as f64);
                let d2 = x * x + y * y;
                if d2 > radius * radius {
                    continue;
                }
                let v = (0..kernel.len())
                    .map(|k| kernel[k] * rows[(j + k) * inner + i])
                    .sum::<f64>()
                    / ksum;
                let w = (-d2 / (2.0 * weight_sigma2)).exp();
                let basis = nalgebra::Vector6::new(1.0, x, y, x * x, x * y, y * y);
                normal += basis * basis.transpose() * w;
                rhs += basis * (v * w);
            }
        }
        let c = normal.lu().solve(&rhs)?;
        let (a, b, e) = (2.0 * c[3], c[4], 2.0 * c[5]);
        let det = a * e - b * b;
        // A saddle has a negative Hessian determinant (NaN is not one).
        if det.is_nan() || det >= 0.0 {
            return None;
        }
        let step = Vector2::new(-(e * c[1] - b * c[2]) / det, -(a * c[2] - b * c[1]) / det);
        if step.norm().is_nan() || step.norm() > radius {
            return None;
        }
        p += step;
        if (p - start).norm() > radius {
            return None;
        }
        if step.norm() < SADDLE_EPS_PX {
            return Some(p);
        }
    }
    Some(p)
}
