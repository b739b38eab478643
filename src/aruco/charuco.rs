//! ChArUco board detection with OpenCV's contract (`CharucoDetector.detectBoard`, 4.14): the
//! board's markers are detected, each ChArUco corner is predicted from the local homographies of
//! the two markers that touch it (the mean of both predictions, or the one available), refined
//! with cornerSubPix in a window that cannot reach a marker corner, kept when enough of its
//! markers were seen, and the whole result is dropped when a corner lies nearer to another
//! marker than to its own (OpenCV's `checkBoard`: a wrong board size or layout).
//!
//! The prediction and the checks run in `float` as in OpenCV, so on the same markers the same
//! corners are found (see `tests/opencv_charuco.rs`). [`CharucoDetector::accurate`] opts into
//! a mode that departs from OpenCV for accuracy (`charuco_accurate.rs`): every corner
//! predicted, a saddle-point fit, each corner verified.

use super::bits::perspective_transform;
use super::board::CharucoBoard;
use super::detector::Detector;
use super::error::DetectError;
use super::params::DetectorParameters;
use super::types::Marker;
use crate::camera::{undistort_points, CameraModel, UndistortMode};
use crate::imgproc::{corner_subpix, SubpixCriteria};
use image::GrayImage;
use nalgebra::{Matrix3, Point2, SMatrix, SVector, Vector2, Vector3};
use std::sync::Arc;

/// The ChArUco options of OpenCV's `CharucoParameters` (without a camera matrix: corners are
/// predicted from the markers' local homographies).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CharucoParameters {
    /// A corner is kept when at least this many (0, 1 or 2) of its two markers were found.
    /// OpenCV's default 2: one missing marker removes its four corners.
    pub min_markers: u32,
    /// OpenCV's `checkMarkers`: drop the whole result when any corner is nearer to the centre of
    /// a marker that does not touch it than to its own markers' corners (a wrong board size,
    /// layout or dictionary would otherwise give plausible but wrong corners).
    pub check_markers: bool,
}

impl Default for CharucoParameters {
    fn default() -> Self {
        Self {
            min_markers: 2,
            check_markers: true,
        }
    }
}

/// What [`CharucoDetector::detect_board`] found, in OpenCV's order and conventions.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct CharucoDetection {
    /// ChArUco corner ids, ascending.
    pub charuco_ids: Vec<u32>,
    /// The corners (pixels, pixel centres at integers), beside their ids.
    pub charuco_corners: Vec<Point2<f64>>,
    /// Every marker detected in the image (board markers and others), in detection order.
    pub markers: Vec<Marker>,
    /// True when corners were found but the board check dropped them all
    /// ([`CharucoParameters::check_markers`]): the board's size, layout (legacy or not) or
    /// dictionary most likely does not match the print.
    pub check_failed: bool,
}

/// Detects one ChArUco board.
#[derive(Debug)]
pub struct CharucoDetector {
    board: CharucoBoard,
    detector: Detector,
    params: CharucoParameters,
    camera: Option<CameraModel>,
    accurate: bool,
}

impl CharucoDetector {
    /// A detector for `board`, finding markers with `marker_params` (OpenCV's
    /// `DetectorParameters`; their `corner_refinement_*` fields also drive the ChArUco corner
    /// refinement, as in OpenCV).
    pub fn new(
        board: CharucoBoard,
        marker_params: DetectorParameters,
        params: CharucoParameters,
    ) -> Result<Self, DetectError> {
        if params.min_markers > 2 {
            return Err(DetectError::BadParameter {
                name: "minMarkers",
                value: params.min_markers.to_string(),
                expected: "0, 1 or 2 (a ChArUco corner touches two markers)",
            });
        }
        let detector = Detector::new(Arc::new(board.dictionary().clone()), marker_params)?;
        Ok(Self {
            board,
            detector,
            params,
            camera: None,
            accurate: false,
        })
    }

    /// Predicts the corners through `camera` (any lens model, the fisheye model included)
    /// instead of in pixels: each marker's corners are undistorted to the normalized image
    /// plane, where the view of a plane is exactly a homography, the corner is predicted
    /// there (the mean of its two markers' predictions) and distorted back to pixels. Without
    /// a camera the local homographies assume each marker's neighbourhood is projective, which
    /// a wide lens breaks; OpenCV's own camera path is pinhole-only (one board pose, projected
    /// with the standard model) and has no fisheye model. The refinement, the windows and the
    /// checks are unchanged. Measured on 16 rendered 190-degree views (`tests/opencv_charuco.rs`):
    /// the same corners as without the camera, as close to the truth, because cornerSubPix pulls
    /// both predictions to the same saddle; the prediction matters where a corner's window is
    /// small (its markers' corners are near) and the pixel prediction falls outside it. With
    /// [`CharucoDetector::accurate`] the camera gives the board pose every corner is predicted
    /// from instead.
    pub fn with_camera(mut self, camera: CameraModel) -> Self {
        self.camera = Some(camera);
        self
    }

    /// The accurate mode instead of OpenCV's (see `charuco_accurate.rs`): every inner corner
    /// of the board is predicted, those whose markers were not found included (occluded, cut
    /// by the image edge, too distorted to decode), with a camera from the board pose through
    /// the lens model, without one from the local grid of markers and accepted corners;
    /// cornerSubPix runs to convergence, and a corner is kept only when the image around it
    /// is a saddle of the board's orientation there. [`CharucoParameters::min_markers`] does
    /// not apply (that verification replaces it); the board check still does. Measured on
    /// rendered wide-angle and fisheye views (`tests/charuco_truth.rs`): more corners than
    /// OpenCV and closer to the truth.
    pub fn accurate(mut self) -> Self {
        self.accurate = true;
        self
    }

    /// Whether the accurate mode is on ([`CharucoDetector::accurate`]).
    pub fn is_accurate(&self) -> bool {
        self.accurate
    }

    /// The camera the corners are predicted through, if any.
    pub fn camera(&self) -> Option<&CameraModel> {
        self.camera.as_ref()
    }

    /// The board searched for.
    pub fn board(&self) -> &CharucoBoard {
        &self.board
    }

    /// The ChArUco options.
    pub fn params(&self) -> &CharucoParameters {
        &self.params
    }

    /// Detects the markers, then the board's corners (OpenCV's `detectBoard`). No marker, or a
    /// result that fails the check, gives no corners (the markers are still returned).
    pub fn detect_board(&mut self, gray: &GrayImage) -> Result<CharucoDetection, DetectError> {
        let markers = self.detector.detect(gray)?.markers;
        Ok(self.corners_from_markers(gray, markers))
    }

    /// The board's corners from markers found elsewhere (OpenCV's `detectBoard` with marker
    /// corners and ids given, or `interpolateCornersCharuco`).
    pub fn corners_from_markers(&self, gray: &GrayImage, markers: Vec<Marker>) -> CharucoDetection {
        let mut out = CharucoDetection {
            markers,
            ..CharucoDetection::default()
        };
        if out.markers.is_empty() {
            return out;
        }
        let markers32: Vec<[Point2<f32>; 4]> = out
            .markers
            .iter()
            .map(|m| m.corners.map(|c| Point2::new(c.x as f32, c.y as f32)))
            .collect();
        // The first detected marker with each board id (OpenCV searches the ids in order).
        let mut found: Vec<Option<usize>> = vec![None; self.board.ids().len()];
        for (k, m) in out.markers.iter().enumerate() {
            if let Some(index) = self.board.marker_index(m.id) {
                found[index].get_or_insert(k);
            }
        }
        if self.accurate {
            let corners = super::charuco_accurate::accurate_corners(
                &self.board,
                self.camera.as_ref(),
                gray,
                &out.markers,
                &found,
            );
            (out.charuco_ids, out.charuco_corners) = corners.into_iter().unzip();
            if self.params.check_markers && !self.board_is_consistent(&out, &markers32) {
                out.check_failed = !out.charuco_ids.is_empty();
                out.charuco_ids.clear();
                out.charuco_corners.clear();
            }
            return out;
        }
        let predictor = match &self.camera {
            None => Predictor::Pixels(
                out.markers
                    .iter()
                    .zip(&markers32)
                    .map(|(m, image)| {
                        let index = self.board.marker_index(m.id)?;
                        let object = self.board.marker_object_corners(index)?;
                        let object = object.map(|p| Point2::new(p.x as f32, p.y as f32));
                        let h = perspective_transform(&object, image);
                        (determinant(&h).abs() > 1e-6).then_some(h)
                    })
                    .collect(),
            ),
            Some(camera) => Predictor::Normalized(
                camera,
                out.markers
                    .iter()
                    .map(|m| {
                        let index = self.board.marker_index(m.id)?;
                        let object = self.board.marker_object_corners(index)?;
                        let object = object.map(|p| Point2::new(p.x, p.y));
                        let pixels: Vec<Vector2<f64>> =
                            m.corners.iter().map(|c| Vector2::new(c.x, c.y)).collect();
                        let flat =
                            undistort_points(camera, &pixels, UndistortMode::accurate()).ok()?;
                        if !flat.iter().all(|u| u.converged) {
                            return None;
                        }
                        let image = std::array::from_fn(|k| {
                            Point2::new(flat[k].normalized.x, flat[k].normalized.y)
                        });
                        homography_f64(&object, &image)
                    })
                    .collect(),
            ),
        };
        let (w, h) = (gray.width() as f32, gray.height() as f32);
        let default_window = self.detector.params().corner_refinement_win_size.max(1) as usize;
        let criteria = SubpixCriteria {
            max_iterations: self
                .detector
                .params()
                .corner_refinement_max_iterations
                .max(1) as u32,
            epsilon: self.detector.params().corner_refinement_min_accuracy,
        };
        for id in 0..self.board.corner_count() as u32 {
            let (Some(object), Some(near)) =
                (self.board.corner(id), self.board.nearest_markers(id))
            else {
                continue;
            };
            let markers: Vec<usize> = near.iter().filter_map(|&(index, _)| found[index]).collect();
            let Some(predicted) = predictor.predict(Point2::new(object.x, object.y), &markers)
            else {
                continue;
            };
            // OpenCV's Rect(2, 2, cols − 4, rows − 4).contains.
            let inside = predicted.x >= 2.0
                && predicted.x < w - 2.0
                && predicted.y >= 2.0
                && predicted.y < h - 2.0;
            if !inside {
                continue;
            }
            // The window may not reach the nearest touching marker corner (2 px to spare).
            let nearest = near
                .iter()
                .filter_map(|&(index, corner)| {
                    let c = markers32[found[index]?][corner];
                    let (dx, dy) = (c.x - predicted.x, c.y - predicted.y);
                    Some((f64::from(dx) * f64::from(dx) + f64::from(dy) * f64::from(dy)).sqrt())
                })
                .fold(None, |m: Option<f64>, d| Some(m.map_or(d, |m| m.min(d))));
            let half = nearest.map_or(default_window, |d| ((d - 2.0) as i64).clamp(1, 10) as usize);
            let mut refined = [predicted];
            if corner_subpix(gray, &mut refined, (half, half), Some((0, 0)), criteria).is_err() {
                continue;
            }
            let seen = near
                .iter()
                .filter(|&&(index, _)| found[index].is_some())
                .count() as u32;
            if seen < self.params.min_markers {
                continue;
            }
            out.charuco_ids.push(id);
            out.charuco_corners.push(Point2::new(
                f64::from(refined[0].x),
                f64::from(refined[0].y),
            ));
        }
        if self.params.check_markers && !self.board_is_consistent(&out, &markers32) {
            out.check_failed = !out.charuco_ids.is_empty();
            out.charuco_ids.clear();
            out.charuco_corners.clear();
        }
        out
    }

    /// OpenCV's `checkBoard`: every corner must be nearer to its own markers' touching corners
    /// than to the centre of any other board marker, and its touching corner must be nearer to
    /// it than the midpoints of that marker's two edges through the corner.
    fn board_is_consistent(&self, det: &CharucoDetection, markers32: &[[Point2<f32>; 4]]) -> bool {
        let dist = |a: Point2<f32>, b: Point2<f32>| {
            let (dx, dy) = (a.x - b.x, a.y - b.y);
            (dx * dx + dy * dy).sqrt()
        };
        for (&id, corner) in det.charuco_ids.iter().zip(&det.charuco_corners) {
            let Some(near) = self.board.nearest_markers(id) else {
                continue;
            };
            let corner = Point2::new(corner.x as f32, corner.y as f32);
            let (mut own, mut other) = (0.0f32, f32::MAX);
            for (m, c) in det.markers.iter().zip(markers32) {
                let Some(index) = self.board.marker_index(m.id) else {
                    continue;
                };
                let touching = near.iter().find(|&&(k, _)| k == index);
                match touching {
                    Some(&(_, t)) => {
                        let nearest = c[t];
                        let d = dist(nearest, corner);
                        own = own.max(d);
                        let mid = |k: usize| {
                            Point2::new((c[k].x + nearest.x) * 0.5, (c[k].y + nearest.y) * 0.5)
                        };
                        let edge =
                            dist(mid((t + 1) % 4), corner).min(dist(mid((t + 3) % 4), corner));
                        if edge < d {
                            return false;
                        }
                    }
                    None => {
                        let centre = Point2::new(
                            (c[0].x + c[1].x + c[2].x + c[3].x) / 4.0,
                            (c[0].y + c[1].y + c[2].y + c[3].y) / 4.0,
                        );
                        other = other.min(dist(centre, corner));
                    }
                }
            }
            if own > 0.0 && other < f32::MAX && own > other {
                return false;
            }
        }
        true
    }
}

/// How the corners are predicted from the detected markers (indices into the detection).
enum Predictor<'a> {
    /// OpenCV's way: each marker's homography from the board to pixels, in `float`.
    Pixels(Vec<Option<[f64; 9]>>),
    /// Through the camera: each marker's homography from the board to the normalized plane.
    Normalized(&'a CameraModel, Vec<Option<Matrix3<f64>>>),
}

impl Predictor<'_> {
    /// The corner at board point `object` predicted from `markers` (the detected ones among
    /// its two), or `None` when none of them gives a prediction.
    fn predict(&self, object: Point2<f64>, markers: &[usize]) -> Option<Point2<f32>> {
        match self {
            Predictor::Pixels(h) => {
                let object = Point2::new(object.x as f32, object.y as f32);
                let p: Vec<Point2<f32>> = markers
                    .iter()
                    .filter_map(|&k| h[k].map(|h| transform(&h, object)))
                    .collect();
                match p.as_slice() {
                    [] => None,
                    [p] => Some(*p),
                    // OpenCV: (a + b) / 2. with a float sum and a double division.
                    [a, b, ..] => Some(Point2::new(
                        (f64::from(a.x + b.x) / 2.0) as f32,
                        (f64::from(a.y + b.y) / 2.0) as f32,
                    )),
                }
            }
            Predictor::Normalized(camera, h) => {
                let q: Vec<Vector2<f64>> = markers
                    .iter()
                    .filter_map(|&k| {
                        let p = h[k]? * Vector3::new(object.x, object.y, 1.0);
                        (p.z.abs() > f64::EPSILON).then(|| Vector2::new(p.x / p.z, p.y / p.z))
                    })
                    .collect();
                if q.is_empty() {
                    return None;
                }
                let mean = q.iter().sum::<Vector2<f64>>() / q.len() as f64;
                let pixel = camera
                    .intrinsics
                    .pixel_from_normalized(camera.distortion.distort(mean));
                (pixel.x.is_finite() && pixel.y.is_finite())
                    .then(|| Point2::new(pixel.x as f32, pixel.y as f32))
            }
        }
    }
}

/// The homography (h₂₂ = 1) mapping four points `src` to `dst`, in `f64`; `None` when they are
/// degenerate.
fn homography_f64(src: &[Point2<f64>; 4], dst: &[Point2<f64>; 4]) -> Option<Matrix3<f64>> {
    let mut a = SMatrix::<f64, 8, 8>::zeros();
    let mut b = SVector::<f64, 8>::zeros();
    for i in 0..4 {
        let (sx, sy, dx, dy) = (src[i].x, src[i].y, dst[i].x, dst[i].y);
        for (c, v) in [(0, sx), (1, sy), (2, 1.0), (6, -sx * dx), (7, -sy * dx)] {
            a[(i, c)] = v;
        }
        for (c, v) in [(3, sx), (4, sy), (5, 1.0), (6, -sx * dy), (7, -sy * dy)] {
            a[(i + 4, c)] = v;
        }
        b[i] = dx;
        b[i + 4] = dy;
    }
    let x = a.lu().solve(&b)?;
    let h = Matrix3::new(x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7], 1.0);
    (h.iter().all(|v| v.is_finite()) && h.determinant().abs() > 1e-12).then_some(h)
}

/// The determinant of a row-major 3x3 matrix.
fn determinant(h: &[f64; 9]) -> f64 {
    h[0] * (h[4] * h[8] - h[5] * h[7]) - h[1] * (h[3] * h[8] - h[5] * h[6])
        + h[2] * (h[3] * h[7] - h[4] * h[6])
}

/// OpenCV's `perspectiveTransform` of one `float` point by a `double` homography.
fn transform(h: &[f64; 9], p: Point2<f32>) -> Point2<f32> {
    let (x, y) = (f64::from(p.x), f64::from(p.y));
    let w = x * h[6] + y * h[7] + h[8];
    if w.abs() <= f64::from(f32::EPSILON) {
        return Point2::new(0.0, 0.0);
    }
    let w = 1.0 / w;
    Point2::new(
        ((x * h[0] + y * h[1] + h[2]) * w) as f32,
        ((x * h[3] + y * h[4] + h[5]) * w) as f32,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::aruco::Dictionary;

    /// A board drawn by [`CharucoBoard::image`], seen straight on: every inner corner is found,
    /// on the drawn square corners.
    #[test]
    fn finds_every_corner_of_a_drawn_board() {
        let dict = Dictionary::predefined("DICT_4X4_50").unwrap().clone();
        let board = CharucoBoard::new((6, 5), 0.04, 0.03, dict).unwrap();
        // 60 px squares, 40 px margin: square corners at 40 + 60k.
        let img = board.image(6 * 60 + 80, 5 * 60 + 80, 40, 1).unwrap();
        let mut det = CharucoDetector::new(
            board,
            DetectorParameters::default(),
            CharucoParameters::default(),
        )
        .unwrap();
        let found = det.detect_board(&img).unwrap();
        assert_eq!(found.markers.len(), 15);
        assert_eq!(found.charuco_ids, (0..20).collect::<Vec<u32>>());
        assert_drawn_corners(&found, 0.2);
    }

    /// Each found corner within `tol_px` of its drawn position on a 6-squares-wide board drawn
    /// at 60 px a square with a 40 px margin: the edge between pixels 99 and 100 is at 99.5
    /// with pixel centres at integers.
    fn assert_drawn_corners(found: &CharucoDetection, tol_px: f64) {
        for (&id, c) in found.charuco_ids.iter().zip(&found.charuco_corners) {
            let (i, j) = (id % 5 + 1, id / 5 + 1);
            let (x, y) = (
                40.0 + 60.0 * f64::from(i) - 0.5,
                40.0 + 60.0 * f64::from(j) - 0.5,
            );
            assert!(
                (c.x - x).abs() < tol_px && (c.y - y).abs() < tol_px,
                "{id}: {c} vs ({x}, {y})"
            );
        }
    }

    /// The wrong layout (legacy for a current print) fails the check and gives no corner.
    #[test]
    fn a_wrong_layout_gives_no_corners() {
        let dict = Dictionary::predefined("DICT_4X4_50").unwrap().clone();
        let board = CharucoBoard::new((6, 4), 0.04, 0.03, dict).unwrap();
        let img = board.image(6 * 60 + 80, 4 * 60 + 80, 40, 1).unwrap();
        let wrong = board.clone().legacy(true);
        let mut det = CharucoDetector::new(
            wrong,
            DetectorParameters::default(),
            CharucoParameters::default(),
        )
        .unwrap();
        let found = det.detect_board(&img).unwrap();
        assert!(!found.markers.is_empty());
        assert!(found.charuco_ids.is_empty(), "{:?}", found.charuco_ids);
        assert!(found.check_failed);
    }

    /// The accurate mode on a drawn board with one marker painted over (its inside only, its
    /// square's corners stay): OpenCV's mode drops the four corners of the missing marker, the
    /// accurate mode finds all 20 from the local grid, within 0.05 px of the drawn corners.
    #[test]
    fn accurate_mode_finds_the_corners_of_a_hidden_marker() {
        let dict = Dictionary::predefined("DICT_4X4_50").unwrap().clone();
        let board = CharucoBoard::new((6, 5), 0.04, 0.03, dict).unwrap();
        let mut img = board.image(6 * 60 + 80, 5 * 60 + 80, 40, 1).unwrap();
        // Marker 4 sits in square (2, 1): pixels 160..220 x 100..160; paint its middle grey.
        for y in 112..148 {
            for x in 172..208 {
                img.put_pixel(x, y, image::Luma([128]));
            }
        }
        let new = || {
            CharucoDetector::new(
                board.clone(),
                DetectorParameters::default(),
                CharucoParameters::default(),
            )
            .unwrap()
        };
        let opencv = new().detect_board(&img).unwrap();
        assert_eq!(opencv.markers.len(), 14);
        assert_eq!(opencv.charuco_ids.len(), 16, "{:?}", opencv.charuco_ids);
        let found = new().accurate().detect_board(&img).unwrap();
        assert_eq!(found.charuco_ids, (0..20).collect::<Vec<u32>>());
        assert_drawn_corners(&found, 0.05);
    }

    /// The accurate mode checks each corner's orientation: the wrong layout (legacy for a
    /// current print: the markers one square off) gives no corner.
    #[test]
    fn accurate_mode_rejects_a_wrong_layout() {
        let dict = Dictionary::predefined("DICT_4X4_50").unwrap().clone();
        let board = CharucoBoard::new((6, 4), 0.04, 0.03, dict).unwrap();
        let img = board.image(6 * 60 + 80, 4 * 60 + 80, 40, 1).unwrap();
        let params = CharucoParameters {
            check_markers: false,
            ..CharucoParameters::default()
        };
        let wrong = board.clone().legacy(true);
        let mut det = CharucoDetector::new(wrong, DetectorParameters::default(), params)
            .unwrap()
            .accurate();
        let found = det.detect_board(&img).unwrap();
        assert!(!found.markers.is_empty());
        assert!(found.charuco_ids.is_empty(), "{:?}", found.charuco_ids);
    }

    #[test]
    fn min_markers_above_two_is_refused() {
        let dict = Dictionary::predefined("DICT_4X4_50").unwrap().clone();
        let board = CharucoBoard::new((3, 3), 1.0, 0.5, dict).unwrap();
        let params = CharucoParameters {
            min_markers: 3,
            ..CharucoParameters::default()
        };
        assert!(CharucoDetector::new(board, DetectorParameters::default(), params).is_err());
    }
}
