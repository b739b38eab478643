//! The scene renderer against independent ground truth.
//!
//! The renderer maps pixels to rays through the *inverted* distortion; the truth corners come
//! from the *forward* model (`project_points`). These tests measure edges and cells in the
//! rendered images with their own simple estimators and compare them with the forward model,
//! so the two code paths check each other.
//!
//! Edge estimator: with a box-filtered image (the supersampled mean) of a straight black/white
//! edge, the sum of the white fractions of a row of pixels that spans the transition equals
//! the distance from the window's start to the edge at that row's centre, exactly (for a
//! near-vertical edge; columns for a near-horizontal one). A blur preserves that sum too.
//!
//! Tolerances (measured when written: worst corner 0.024 px at 55° tilt and 0.004 px up to
//! 35°, worst edge sample 0.027 px over 244 rows and columns, blur shift 0.0006 px):
//! - [`CORNER_TOL_PX`] = 0.05 px: corners from lines fitted to rendered edges, undistorted
//!   camera, 8×8 supersampling. The residual error is the point-sampling of the sub-sample
//!   grid (each sub-row counts whole sub-samples), averaged along the edge by the fit.
//! - [`EDGE_TOL_PX`] = 0.1 px: single-row edge positions near the corners of a marker seen
//!   through strong distortion, 8×8 supersampling: one row's quantisation is at most
//!   1/(2·8) px per sub-row, plus the curvature of the edge inside one row (negligible).
//! - [`BLUR_SHIFT_TOL_PX`] = 0.01 px: a symmetric blur must not move an edge (line fitted over
//!   rows); what remains is the 8-bit rounding of the blurred values.
//! - [`NOISE_SIGMA_REL_TOL`] = 3 %: the sample standard deviation of 100 000 noise values.
//! - [`BLOCK_GREY_TOL`] = 1 grey level: a pixel whose sub-samples all see one block face (or
//!   the background) has that face's grey, up to the f32 mean and rounding. Faces come from
//!   the forward model of the block's corners (a pinhole camera: straight edges), pixels
//!   within [`BLOCK_EDGE_MARGIN_PX`] = 1 px of a face edge are skipped.
//! - [`DETECT_CORNER_TOL_PX`] = 0.4 px: a marker on a block's top found by our ArUco
//!   detector with subpixel refinement under room lighting, blur, noise and strong
//!   distortion (measured worst 0.31 px; the same marker floating without the block has
//!   corners within 0.08 px of those: the detector's own error); without noise the pixels
//!   more than [`DRAWN_AREA_MARGIN_PX`] = 2 px inside the marker's drawn area are
//!   bit-identical with and without the block (the marker wins the tie on the top face).
//! - `render_over` against `render`: bit-identical images and equal truth.

use nalgebra::{Matrix2, Matrix3, Point2, Rotation3, Vector2, Vector3};
use overcam::aruco::{CornerRefine, Detector, DetectorParameters, Dictionary, MarkerBits};
use overcam::camera::{project_points, CameraModel, Distortion, ImageSize, Intrinsics};
use overcam::pose::Se3;
use overcam_sim::{
    Background, Block, Lighting, PlacedMarker, RenderedScene, Renderer, Scene, Texture, View,
    Visibility,
};

/// Corner error after line fits, undistorted camera (pixels).
const CORNER_TOL_PX: f64 = 0.05;
/// Single-row edge position error near corners under distortion (pixels).
const EDGE_TOL_PX: f64 = 0.1;
/// Edge shift caused by a Gaussian blur (pixels).
const BLUR_SHIFT_TOL_PX: f64 = 0.01;
/// Relative error of the measured noise standard deviation.
const NOISE_SIGMA_REL_TOL: f64 = 0.03;
/// Grey error of a pixel wholly on one block face or on the background: the f32 mean of
/// the sub-samples and 8-bit rounding.
const BLOCK_GREY_TOL: f64 = 1.0;
/// Pixels closer than this to a projected face edge are not checked (their sub-samples see
/// two surfaces; 2x2 supersampling reaches ±0.25 px, plus a pixel's half width).
const BLOCK_EDGE_MARGIN_PX: f64 = 1.0;
/// Corner error of markers detected on block tops (subpixel refinement, room lighting,
/// blur 0.6 px, noise 1.5 grey levels).
const DETECT_CORNER_TOL_PX: f64 = 0.4;
/// Pixels closer than this to the projected outline of a marker's drawn area are not compared
/// (they mix the quiet zone with what lies beyond; the outline's curve under distortion
/// between its corners stays well inside).
const DRAWN_AREA_MARGIN_PX: f64 = 2.0;

type TestResult = Result<(), Box<dyn std::error::Error>>;

fn pinhole(w: u32, h: u32, f: f64) -> Result<CameraModel, Box<dyn std::error::Error>> {
    let k = Intrinsics::new(
        f,
        f * 1.01,
        f64::from(w) * 0.5 - 3.3,
        f64::from(h) * 0.5 + 2.1,
        0.0,
    )?;
    Ok(CameraModel::new(k, Distortion::none())?)
}

fn distorted(w: u32, h: u32, f: f64) -> Result<CameraModel, Box<dyn std::error::Error>> {
    let k = Intrinsics::new(
        f,
        f,
        f64::from(w) * 0.5 + 4.0,
        f64::from(h) * 0.5 - 3.0,
        0.0,
    )?;
    let d = Distortion::from_coeffs(&[-0.35, 0.15, 0.002, -0.001, -0.03])?;
    Ok(CameraModel::new(k, d)?)
}

fn white_fraction(r: &RenderedScene, x: i64, y: i64) -> f64 {
    f64::from(r.image.get_pixel(x as u32, y as u32).0[0]) / 255.0
}

/// Edge x at row `y` from the white fractions of pixels `x0..=x1` (see the module doc).
fn edge_in_row(r: &RenderedScene, y: i64, x0: i64, x1: i64) -> f64 {
    let sum: f64 = (x0..=x1).map(|x| white_fraction(r, x, y)).sum();
    if white_fraction(r, x0, y) > white_fraction(r, x1, y) {
        x0 as f64 - 0.5 + sum
    } else {
        x1 as f64 + 0.5 - sum
    }
}

/// Edge y at column `x` from pixels `y0..=y1`.
fn edge_in_col(r: &RenderedScene, x: i64, y0: i64, y1: i64) -> f64 {
    let sum: f64 = (y0..=y1).map(|y| white_fraction(r, x, y)).sum();
    if white_fraction(r, x, y0) > white_fraction(r, x, y1) {
        y0 as f64 - 0.5 + sum
    } else {
        y1 as f64 + 0.5 - sum
    }
}

/// A line `n · p = c` fitted to the rendered edge between two approximate corners, using the
/// middle of the edge and a window of `half_window` pixels across it.
fn fit_edge(
    r: &RenderedScene,
    a: Point2<f64>,
    b: Point2<f64>,
    half_window: f64,
) -> (Vector2<f64>, f64) {
    let d = b - a;
    let vertical = d.y.abs() > d.x.abs();
    let mut pts = Vec::new();
    if vertical {
        let (lo, hi) = (a.y.min(b.y), a.y.max(b.y));
        let span = hi - lo;
        for y in ((lo + 0.2 * span).ceil() as i64)..=((hi - 0.2 * span).floor() as i64) {
            let x_line = a.x + d.x * (y as f64 - a.y) / d.y;
            let x0 = (x_line - half_window).round() as i64;
            let x1 = (x_line + half_window).round() as i64;
            pts.push((y as f64, edge_in_row(r, y, x0, x1)));
        }
    } else {
        let (lo, hi) = (a.x.min(b.x), a.x.max(b.x));
        let span = hi - lo;
        for x in ((lo + 0.2 * span).ceil() as i64)..=((hi - 0.2 * span).floor() as i64) {
            let y_line = a.y + d.y * (x as f64 - a.x) / d.x;
            let y0 = (y_line - half_window).round() as i64;
            let y1 = (y_line + half_window).round() as i64;
            pts.push((x as f64, edge_in_col(r, x, y0, y1)));
        }
    }
    // Least squares v = s·t + c0 over (t, v).
    let n = pts.len() as f64;
    let (mt, mv) = pts
        .iter()
        .fold((0.0, 0.0), |(st, sv), (t, v)| (st + t / n, sv + v / n));
    let (stt, stv) = pts.iter().fold((0.0, 0.0), |(a, b), (t, v)| {
        (a + (t - mt) * (t - mt), b + (t - mt) * (v - mv))
    });
    let s = stv / stt;
    let c0 = mv - s * mt;
    if vertical {
        // x = s·y + c0  →  x − s·y = c0
        (Vector2::new(1.0, -s), c0)
    } else {
        // y = s·x + c0  →  −s·x + y = c0
        (Vector2::new(-s, 1.0), c0)
    }
}

fn intersect(l1: (Vector2<f64>, f64), l2: (Vector2<f64>, f64)) -> Option<Point2<f64>> {
    let m = Matrix2::new(l1.0.x, l1.0.y, l2.0.x, l2.0.y);
    m.try_inverse().map(|inv| {
        let p = inv * Vector2::new(l1.1, l2.1);
        Point2::new(p.x, p.y)
    })
}

fn white_scene(markers: Vec<PlacedMarker>) -> Scene {
    Scene::new(Background::uniform(1.0), markers)
}

#[test]
fn same_seed_same_image_other_seed_other_noise() -> TestResult {
    let cam = distorted(320, 240, 260.0)?;
    let renderer = Renderer::new(cam, ImageSize::new(320, 240)?, 2)?;
    let dict = Dictionary::predefined("4x4_50")?;
    let pose = View::facing(1.0, Point2::new(150.0, 110.0))
        .tilted(30.0, 10.0)
        .pose(&cam)?;
    let mut scene = Scene::new(
        Background::fronto_parallel(
            Texture::ValueNoise {
                feature_m: 0.2,
                octaves: 4,
                mean: 0.5,
                amplitude: 0.3,
                seed: 8,
            },
            2.0,
        ),
        vec![PlacedMarker::new(dict, 3, 0.2, pose)?],
    );
    scene.noise_sigma = 3.0;
    scene.blur_sigma_px = 0.8;
    scene.seed = 1;
    let a = renderer.render(&scene)?;
    let b = renderer.render(&scene)?;
    assert!(a.image == b.image, "same seed gave different images");
    scene.seed = 2;
    let c = renderer.render(&scene)?;
    let differing = a
        .image
        .pixels()
        .zip(c.image.pixels())
        .filter(|(p, q)| p != q)
        .count();
    assert!(
        differing > 320 * 240 / 2,
        "only {differing} pixels differ between seeds 1 and 2"
    );
    // Without noise the seed is irrelevant.
    scene.noise_sigma = 0.0;
    let d = renderer.render(&scene)?;
    scene.seed = 1;
    let e = renderer.render(&scene)?;
    assert!(d.image == e.image, "noise-free images differ by seed");
    Ok(())
}

#[test]
fn corners_from_fitted_edges_match_truth_undistorted() -> TestResult {
    let (w, h) = (400, 320);
    let cam = pinhole(w, h, 420.0)?;
    let renderer = Renderer::new(cam, ImageSize::new(w, h)?, 8)?;
    let dict = Dictionary::predefined("4x4_50")?;
    let mut worst: f64 = 0.0;
    for (tilt, axis, roll) in [(0.0, 0.0, 8.0), (35.0, 20.0, -13.0), (55.0, 100.0, 31.0)] {
        let view = View::facing(1.0, Point2::new(205.0, 158.0))
            .tilted(tilt, axis)
            .rolled(roll);
        let marker = PlacedMarker::new(dict, 11, 0.5, view.pose(&cam)?)?;
        let r = renderer.render(&white_scene(vec![marker]))?;
        assert!(r.truth[0].visible(), "{:?}", r.truth[0]);
        let truth = r.truth[0].corners.ok_or("no corners")?;
        // A cell is about a sixth of the side; stay within 40 % of the narrowest cell.
        let min_side = (0..4)
            .map(|i| (truth[(i + 1) % 4] - truth[i]).norm())
            .fold(f64::INFINITY, f64::min);
        let half_window = 0.4 * min_side / 6.0;
        let lines: Vec<_> = (0..4)
            .map(|i| fit_edge(&r, truth[i], truth[(i + 1) % 4], half_window))
            .collect();
        for i in 0..4 {
            // Corner i is where edge i−1 (into it) meets edge i (out of it).
            let c = intersect(lines[(i + 3) % 4], lines[i]).ok_or("parallel edges")?;
            let err = (c - truth[i]).norm();
            worst = worst.max(err);
            assert!(
                err < CORNER_TOL_PX,
                "tilt {tilt}, roll {roll}, corner {i}: measured {c:?}, truth {:?}, error {err:.4} px",
                truth[i]
            );
        }
    }
    println!("worst corner error {worst:.4} px");
    Ok(())
}

/// The 3-D point on the marker edge from `p0` to `p1` (marker frame) whose projection has
/// image coordinate `target` along axis `axis` (0: x, 1: y), by bisection.
fn edge_point_at(
    cam: &CameraModel,
    pose: &Se3,
    p0: Vector3<f64>,
    p1: Vector3<f64>,
    axis: usize,
    target: f64,
) -> Result<Option<Point2<f64>>, Box<dyn std::error::Error>> {
    let (rvec, tvec) = pose.to_rvec_tvec();
    let at = |t: f64| -> Result<Vector2<f64>, Box<dyn std::error::Error>> {
        Ok(project_points(cam, &rvec, &tvec, &[p0 + (p1 - p0) * t])?[0])
    };
    let (mut lo, mut hi) = (0.0, 1.0);
    let (f_lo, f_hi) = (at(lo)?[axis] - target, at(hi)?[axis] - target);
    if f_lo * f_hi > 0.0 {
        return Ok(None);
    }
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if (at(mid)?[axis] - target) * f_lo > 0.0 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let p = at(0.5 * (lo + hi))?;
    Ok(Some(Point2::new(p.x, p.y)))
}

#[test]
fn edges_near_corners_match_forward_projection_with_distortion() -> TestResult {
    let (w, h) = (400, 300);
    let cam = distorted(w, h, 300.0)?;
    let renderer = Renderer::new(cam, ImageSize::new(w, h)?, 8)?;
    assert_eq!(renderer.unmapped_samples(), 0);
    let dict = Dictionary::predefined("5x5_100")?;
    let mut worst: f64 = 0.0;
    let mut checked = 0;
    for (pixel, tilt, roll) in [((120.0, 100.0), 25.0, 12.0), ((270.0, 190.0), 45.0, -20.0)] {
        let view = View::facing(0.6, Point2::new(pixel.0, pixel.1))
            .tilted(tilt, 60.0)
            .rolled(roll);
        let pose = view.pose(&cam)?;
        let marker = PlacedMarker::new(dict, 42, 0.25, pose)?;
        let corners3 = marker.object_corners();
        let cells = marker.cells() as f64;
        let r = renderer.render(&white_scene(vec![marker.clone()]))?;
        let truth = r.truth[0];
        assert!(truth.visible(), "{truth:?}");
        // The truth is the forward model of the 3-D corners, bit for bit.
        let (rvec, tvec) = pose.to_rvec_tvec();
        let projected = project_points(&cam, &rvec, &tvec, &corners3)?;
        let corners = truth.corners.ok_or("no corners")?;
        for (c, p) in corners.iter().zip(&projected) {
            assert_eq!((c.x, c.y), (p.x, p.y));
        }
        for i in 0..4 {
            let (a3, b3) = (corners3[i], corners3[(i + 1) % 4]);
            let (a, b) = (corners[i], corners[(i + 1) % 4]);
            let d = b - a;
            let vertical = d.y.abs() > d.x.abs();
            let cell_px = d.norm() / cells;
            let half_window = 0.35 * cell_px;
            // Rows (or columns) between 0.5 and 1.5 cells from either corner.
            for (from, sign) in [(a, 1.0), (b, -1.0)] {
                let axis = if vertical { 1 } else { 0 };
                let dir = if vertical { d.y.signum() } else { d.x.signum() };
                let start = from[axis] + sign * dir * 0.5 * cell_px * (d[axis].abs() / d.norm());
                let end = from[axis] + sign * dir * 1.5 * cell_px * (d[axis].abs() / d.norm());
                let (lo, hi) = (start.min(end).ceil() as i64, start.max(end).floor() as i64);
                for line in lo..=hi {
                    let Some(t) = edge_point_at(&cam, &pose, a3, b3, axis, line as f64)? else {
                        continue;
                    };
                    let (measured, expected) = if vertical {
                        let x0 = (t.x - half_window).round() as i64;
                        let x1 = (t.x + half_window).round() as i64;
                        (edge_in_row(&r, line, x0, x1), t.x)
                    } else {
                        let y0 = (t.y - half_window).round() as i64;
                        let y1 = (t.y + half_window).round() as i64;
                        (edge_in_col(&r, line, y0, y1), t.y)
                    };
                    let err = (measured - expected).abs();
                    worst = worst.max(err);
                    checked += 1;
                    assert!(
                        err < EDGE_TOL_PX,
                        "edge {i} at {} {line}: rendered {measured:.4}, projected {expected:.4}, error {err:.4} px",
                        if vertical { "row" } else { "column" }
                    );
                }
            }
        }
    }
    assert!(checked > 50, "only {checked} edge samples");
    println!("{checked} edge samples, worst error {worst:.4} px");
    Ok(())
}

/// Reads the cells (border and quiet zone included) at their projected centres.
fn read_cells(
    r: &RenderedScene,
    cam: &CameraModel,
    m: &PlacedMarker,
) -> Result<Vec<Vec<Option<bool>>>, Box<dyn std::error::Error>> {
    let cells = m.cells() as i64;
    let c = m.side_m / cells as f64;
    let (rvec, tvec) = m.T_cam_marker.to_rvec_tvec();
    let mut rows = Vec::new();
    for row in -1..=cells {
        let mut line = Vec::new();
        for col in -1..=cells {
            let p = Vector3::new(
                -0.5 * m.side_m + (col as f64 + 0.5) * c,
                0.5 * m.side_m - (row as f64 + 0.5) * c,
                0.0,
            );
            let q = project_points(cam, &rvec, &tvec, &[p])?[0];
            let v = r.image.get_pixel(q.x.round() as u32, q.y.round() as u32).0[0];
            line.push(match v {
                0..=40 => Some(false),
                215..=255 => Some(true),
                _ => None,
            });
        }
        rows.push(line);
    }
    Ok(rows)
}

#[test]
fn cells_in_the_image_are_the_dictionary_bits() -> TestResult {
    let (w, h) = (480, 400);
    let cam = distorted(w, h, 380.0)?;
    let renderer = Renderer::new(cam, ImageSize::new(w, h)?, 3)?;
    for (name, id, border) in [
        ("4x4_50", 7, 1),
        ("6x6_250", 123, 1),
        ("apriltag_36h11", 5, 2),
        ("aruco_original", 1000, 1),
    ] {
        let dict = Dictionary::predefined(name)?;
        let pose = View::facing(0.5, Point2::new(240.0, 200.0)).pose(&cam)?;
        let mut m = PlacedMarker::new(dict, id, 0.2, pose)?;
        m.border_bits = border;
        let r = renderer.render(&Scene::new(Background::uniform(0.5), vec![m.clone()]))?;
        let read = read_cells(&r, &cam, &m)?;
        let cells = m.cells();
        let b = border as usize;
        let n = dict.marker_size();
        let mut data = vec![vec![false; n]; n];
        for (ri, line) in read.iter().enumerate() {
            for (ci, &v) in line.iter().enumerate() {
                let (row, col) = (ri as i64 - 1, ci as i64 - 1);
                let v = v.ok_or_else(|| format!("{name} id {id}: cell ({row}, {col}) is grey"))?;
                let in_square =
                    (0..cells as i64).contains(&row) && (0..cells as i64).contains(&col);
                let in_data = in_square
                    && (b as i64..(b + n) as i64).contains(&row)
                    && (b as i64..(b + n) as i64).contains(&col);
                if in_data {
                    data[row as usize - b][col as usize - b] = v;
                } else if in_square {
                    assert!(!v, "{name} id {id}: border cell ({row}, {col}) is white");
                } else {
                    assert!(v, "{name} id {id}: quiet-zone cell ({row}, {col}) is black");
                }
            }
        }
        let seen = MarkerBits::from_rows(&data)?;
        let expected = dict.bits(id)?;
        assert_eq!(
            seen, expected,
            "{name} id {id}:\nrendered\n{seen}\ndictionary\n{expected}"
        );
    }
    Ok(())
}

#[test]
fn marker_partly_outside_is_not_visible_and_renders() -> TestResult {
    let cam = distorted(320, 240, 250.0)?;
    let renderer = Renderer::new(cam, ImageSize::new(320, 240)?, 2)?;
    let dict = Dictionary::predefined("4x4_50")?;
    let pose = View::facing(0.8, Point2::new(318.0, 120.0)).pose(&cam)?;
    let r = renderer.render(&white_scene(vec![PlacedMarker::new(dict, 0, 0.2, pose)?]))?;
    assert_eq!(r.truth[0].visibility, Visibility::PartlyOutside);
    assert!(!r.truth[0].visible());
    assert!(!r.truth[0].visible_with_margin(ImageSize::new(320, 240)?, 0.0));
    // Inside, but with a corner 2 px from the right edge: visible, not with a 3 px margin.
    let corners = r.truth[0].corners.ok_or("no corners")?;
    let right = corners.iter().map(|c| c.x).fold(f64::MIN, f64::max);
    let shift = right - 317.0;
    let inside = View::facing(0.8, Point2::new(318.0 - shift, 120.0)).pose(&cam)?;
    let t = renderer.truth(&white_scene(vec![PlacedMarker::new(dict, 0, 0.2, inside)?]))?;
    assert!(t[0].visible(), "{:?}", t[0]);
    assert!(
        t[0].visible_with_margin(ImageSize::new(320, 240)?, 1.0),
        "{:?}",
        t[0]
    );
    assert!(
        !t[0].visible_with_margin(ImageSize::new(320, 240)?, 3.0),
        "{:?}",
        t[0]
    );
    // Something black was drawn at the right edge.
    assert!((0..240).any(|y| r.image.get_pixel(319, y).0[0] < 10));
    Ok(())
}

#[test]
fn markers_behind_or_facing_away_are_not_drawn() -> TestResult {
    let cam = distorted(320, 240, 250.0)?;
    let renderer = Renderer::new(cam, ImageSize::new(320, 240)?, 2)?;
    let dict = Dictionary::predefined("4x4_50")?;
    let background = Background::fronto_parallel(
        Texture::Checker {
            cell_m: 0.1,
            dark: 0.2,
            light: 0.8,
        },
        2.0,
    );
    let empty = renderer.render(&Scene::new(background.clone(), vec![]))?;
    // Behind the camera: a facing marker mirrored to z = −1 m.
    let facing = View::facing(1.0, Point2::new(160.0, 120.0)).pose(&cam)?;
    let behind = Se3::new(*facing.rotation(), -facing.translation())?;
    // Facing away: turned half a turn about the marker's y axis.
    let turn = Se3::from_rvec_tvec(
        &Vector3::new(0.0, std::f64::consts::PI, 0.0),
        &Vector3::zeros(),
    )?;
    let away = facing * turn;
    // Straddling the camera plane: a marker tilted 80° with its centre at 2 cm depth.
    let straddle = Se3::from_rvec_tvec(
        &Vector3::new(std::f64::consts::PI * 0.95, 0.0, 0.0),
        &Vector3::new(0.0, 0.0, 0.02),
    )?;
    let scene = Scene::new(
        background,
        vec![
            PlacedMarker::new(dict, 1, 0.3, behind)?,
            PlacedMarker::new(dict, 2, 0.3, away)?,
        ],
    );
    let r = renderer.render(&scene)?;
    assert!(r.image == empty.image, "a hidden marker changed the image");
    assert_eq!(r.truth[0].visibility, Visibility::BehindCamera);
    assert_eq!(r.truth[0].corners, None);
    assert_eq!(r.truth[1].visibility, Visibility::BackFacing);
    let r = renderer.render(&white_scene(vec![PlacedMarker::new(
        dict, 3, 0.3, straddle,
    )?]))?;
    assert_eq!(r.truth[0].visibility, Visibility::BehindCamera);
    Ok(())
}

#[test]
fn a_nearer_marker_hides_a_farther_one() -> TestResult {
    let cam = pinhole(320, 240, 300.0)?;
    let renderer = Renderer::new(cam, ImageSize::new(320, 240)?, 2)?;
    let dict = Dictionary::predefined("4x4_50")?;
    let far = View::facing(1.2, Point2::new(150.0, 120.0)).pose(&cam)?;
    let near = View::facing(0.8, Point2::new(190.0, 130.0))
        .rolled(20.0)
        .pose(&cam)?;
    let apart = View::facing(1.0, Point2::new(40.0, 40.0)).pose(&cam)?;
    let scene = white_scene(vec![
        PlacedMarker::new(dict, 1, 0.15, far)?,
        PlacedMarker::new(dict, 2, 0.1, near)?,
        PlacedMarker::new(dict, 3, 0.05, apart)?,
    ]);
    let r = renderer.render(&scene)?;
    let vis: Vec<_> = r.truth.iter().map(|t| t.visibility).collect();
    assert_eq!(
        vis,
        [
            Visibility::Occluded,
            Visibility::Visible,
            Visibility::Visible
        ]
    );
    // The near marker's centre pixel shows the near marker, whatever the order in the scene.
    let mut swapped = scene.clone();
    swapped.markers.swap(0, 1);
    let s = renderer.render(&swapped)?;
    assert!(s.image == r.image, "draw order changed the image");
    Ok(())
}

#[test]
fn lighting_gain_is_the_documented_formula() -> TestResult {
    let (w, h) = (200u32, 100u32);
    let cam = pinhole(w, h, 200.0)?;
    let renderer = Renderer::new(cam, ImageSize::new(w, h)?, 1)?;
    let mut scene = white_scene(vec![]);
    scene.lighting = Lighting {
        black_level: 10.0,
        white_level: 200.0,
        gradient: Vector2::new(0.2, -0.1),
        vignetting: 0.3,
    };
    let r = renderer.render(&scene)?;
    let half_diag = 0.5 * f64::from(w).hypot(f64::from(h));
    for (x, y) in [(0u32, 0u32), (100, 50), (199, 99), (37, 80)] {
        let d = Vector2::new(f64::from(x) - 99.5, f64::from(y) - 49.5) / half_diag;
        let gain = (1.0 + 0.2 * d.x - 0.1 * d.y) * (1.0 - 0.3 * d.norm_squared());
        let expected = (200.0 * gain).round() as u8;
        let got = r.image.get_pixel(x, y).0[0];
        assert_eq!(got, expected, "pixel ({x}, {y})");
    }
    Ok(())
}

#[test]
fn blur_does_not_move_edges() -> TestResult {
    let (w, h) = (240, 200);
    let cam = pinhole(w, h, 300.0)?;
    let renderer = Renderer::new(cam, ImageSize::new(w, h)?, 4)?;
    let dict = Dictionary::predefined("4x4_50")?;
    let pose = View::facing(1.0, Point2::new(120.0, 100.0))
        .rolled(5.0)
        .pose(&cam)?;
    let mut scene = white_scene(vec![PlacedMarker::new(dict, 4, 0.4, pose)?]);
    let sharp = renderer.render(&scene)?;
    scene.blur_sigma_px = 1.5;
    let blurred = renderer.render(&scene)?;
    let corners = sharp.truth[0].corners.ok_or("no corners")?;
    // Left edge, rows in its middle; a window of ±8 px holds the blurred transition. Each
    // row's sum is quantised by the sub-sample grid and the blur averages neighbouring rows,
    // so compare lines fitted over the rows (as a detector's edge refinement would).
    let (a, b) = (corners[3], corners[0]);
    let fit = |img: &RenderedScene| {
        let pts: Vec<(f64, f64)> = (((b.y + 20.0) as i64)..((a.y - 20.0) as i64))
            .map(|y| {
                let x_line = a.x + (b.x - a.x) * (y as f64 - a.y) / (b.y - a.y);
                let (x0, x1) = ((x_line - 8.0) as i64, (x_line + 8.0) as i64);
                (y as f64, edge_in_row(img, y, x0, x1))
            })
            .collect();
        let n = pts.len() as f64;
        let (mt, mv) = pts
            .iter()
            .fold((0.0, 0.0), |(st, sv), (t, v)| (st + t / n, sv + v / n));
        let (stt, stv) = pts.iter().fold((0.0, 0.0), |(p, q), (t, v)| {
            (p + (t - mt) * (t - mt), q + (t - mt) * (v - mv))
        });
        (mv, stv / stt, mt)
    };
    let (x_sharp, slope_sharp, y_mid) = fit(&sharp);
    let (x_blur, slope_blur, _) = fit(&blurred);
    let shift = (x_sharp - x_blur).abs();
    let turn = (slope_sharp - slope_blur).abs() * 50.0;
    println!("blur shift {shift:.5} px at row {y_mid:.1}, end drift {turn:.5} px");
    assert!(
        shift < BLUR_SHIFT_TOL_PX,
        "blur moved the edge by {shift:.4} px"
    );
    assert!(
        turn < BLUR_SHIFT_TOL_PX,
        "blur turned the edge: {turn:.4} px over 50 rows"
    );
    // The blur really blurs: the edge transition is wider.
    let y = ((a.y + b.y) * 0.5) as i64;
    let x = ((a.x + b.x) * 0.5).round() as i64;
    let grey = |img: &RenderedScene| {
        (x - 4..=x + 4)
            .filter(|&x| (20..235).contains(&img.image.get_pixel(x as u32, y as u32).0[0]))
            .count()
    };
    assert!(
        grey(&blurred) > grey(&sharp) + 2,
        "sharp {} vs blurred {}",
        grey(&sharp),
        grey(&blurred)
    );
    Ok(())
}

#[test]
fn noise_has_the_requested_sigma() -> TestResult {
    let (w, h) = (400u32, 250u32);
    let cam = pinhole(w, h, 300.0)?;
    let renderer = Renderer::new(cam, ImageSize::new(w, h)?, 1)?;
    let mut scene = Scene::new(Background::uniform(0.5), vec![]);
    scene.noise_sigma = 6.0;
    scene.seed = 77;
    let r = renderer.render(&scene)?;
    let values: Vec<f64> = r.image.pixels().map(|p| f64::from(p.0[0])).collect();
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    let sd = (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n).sqrt();
    // Rounding adds 1/12 grey level² of variance.
    let expected = (36.0f64 + 1.0 / 12.0).sqrt();
    assert!((mean - 127.5).abs() < 0.1, "mean {mean}");
    assert!(
        (sd - expected).abs() / expected < NOISE_SIGMA_REL_TOL,
        "sd {sd}, expected {expected}"
    );
    Ok(())
}

#[test]
fn textured_backgrounds_render_without_markers() -> TestResult {
    let cam = distorted(256, 192, 200.0)?;
    let renderer = Renderer::new(cam, ImageSize::new(256, 192)?, 2)?;
    let textures = [
        Texture::Wood {
            ring_m: 0.03,
            warp: 1.0,
            dark: 0.3,
            light: 0.8,
            seed: 1,
        },
        Texture::Clutter {
            extent_m: 2.0,
            count: 300,
            max_size_m: 0.2,
            base: 0.8,
            seed: 2,
        },
        Texture::Checker {
            cell_m: 0.1,
            dark: 0.1,
            light: 0.9,
        },
    ];
    for t in textures {
        let mut scene = Scene::new(Background::fronto_parallel(t.clone(), 1.5), vec![]);
        scene.lighting = Lighting::room();
        let r = renderer.render(&scene)?;
        let (min, max) = r
            .image
            .pixels()
            .fold((255u8, 0u8), |(lo, hi), p| (lo.min(p.0[0]), hi.max(p.0[0])));
        assert!(max - min > 60, "{t:?}: flat image {min}..{max}");
        assert!(r.truth.is_empty());
    }
    Ok(())
}

#[test]
fn bad_scene_parameters_are_errors() -> TestResult {
    let cam = pinhole(64, 48, 50.0)?;
    assert!(Renderer::new(cam, ImageSize::new(64, 48)?, 0).is_err());
    assert!(Renderer::new(cam, ImageSize::new(64, 48)?, 17).is_err());
    let renderer = Renderer::new(cam, ImageSize::new(64, 48)?, 1)?;
    let mut scene = white_scene(vec![]);
    scene.blur_sigma_px = f64::NAN;
    let err = renderer.render(&scene).err().ok_or("NaN blur accepted")?;
    assert!(err.to_string().contains("blur_sigma_px"), "{err}");
    scene.blur_sigma_px = 1e6;
    assert!(renderer.render(&scene).is_err(), "a huge blur was accepted");
    let dict = Dictionary::predefined("4x4_50")?;
    let pose = View::facing(1.0, Point2::new(32.0, 24.0)).pose(&cam)?;
    let mut m = PlacedMarker::new(dict, 0, 0.1, pose)?;
    m.border_bits = 0;
    assert!(renderer.render(&white_scene(vec![m])).is_err());
    assert!(PlacedMarker::new(dict, 50, 0.1, pose).is_err());
    Ok(())
}

#[test]
fn corner_order_follows_the_marker_not_the_image() -> TestResult {
    let cam = pinhole(320, 240, 300.0)?;
    let renderer = Renderer::new(cam, ImageSize::new(320, 240)?, 1)?;
    let dict = Dictionary::predefined("4x4_50")?;
    let upright = View::facing(1.0, Point2::new(160.0, 120.0)).pose(&cam)?;
    let turned = View::facing(1.0, Point2::new(160.0, 120.0))
        .rolled(180.0)
        .pose(&cam)?;
    let truth = renderer.truth(&white_scene(vec![
        PlacedMarker::new(dict, 0, 0.2, upright)?,
        PlacedMarker::new(dict, 0, 0.2, turned)?,
    ]))?;
    let a = truth[0].corners.ok_or("no corners")?;
    let b = truth[1].corners.ok_or("no corners")?;
    // Upright: top-left is up (small y) and left (small x), clockwise in the image.
    assert!(a[0].x < a[1].x && a[0].y < a[3].y, "{a:?}");
    let cross = (a[1] - a[0]).perp(&(a[2] - a[1]));
    assert!(cross > 0.0, "not clockwise in the image (y down): {a:?}");
    // Turned half a turn: the marker's top-left is now at the image's bottom-right.
    for i in 0..4 {
        assert!((b[i] - a[(i + 2) % 4]).norm() < 1e-9, "{b:?} vs {a:?}");
    }
    Ok(())
}

#[test]
fn smooth_background_is_sampled_at_pixel_centres() -> TestResult {
    // With a pinhole camera the mean sub-sample ray of a pixel is its centre ray, so a texture
    // smooth at the pixel's scale renders the same at 1x1 and 4x4 supersampling.
    let cam = pinhole(200, 150, 200.0)?;
    let size = ImageSize::new(200, 150)?;
    let background = Background::fronto_parallel(
        Texture::ValueNoise {
            feature_m: 0.5,
            octaves: 3,
            mean: 0.5,
            amplitude: 0.4,
            seed: 4,
        },
        1.0,
    );
    let scene = Scene::new(background, vec![]);
    let one = Renderer::new(cam, size, 1)?.render(&scene)?;
    let four = Renderer::new(cam, size, 4)?.render(&scene)?;
    let worst = one
        .image
        .pixels()
        .zip(four.image.pixels())
        .map(|(p, q)| (i32::from(p.0[0]) - i32::from(q.0[0])).abs())
        .max()
        .unwrap_or(0);
    // One grey level: the mean of 16 rays rounds differently from the centre ray.
    assert!(worst <= 1, "1x1 and 4x4 differ by {worst} grey levels");
    Ok(())
}

// ---------------------------------------------------------------------------------------
// Blocks (solid boxes) and the cached renderer.

/// A pose whose z axis points back at the camera (a block standing on a floor seen from
/// above, its top towards the camera), origin at camera coordinates `t`, turned by `yaw`
/// radians about that axis.
fn down_pose(t: Vector3<f64>, yaw: f64) -> Result<Se3, Box<dyn std::error::Error>> {
    let down =
        Rotation3::from_matrix_unchecked(Matrix3::from_diagonal(&Vector3::new(1.0, -1.0, -1.0)));
    let turn = Rotation3::from_axis_angle(&Vector3::z_axis(), yaw);
    Ok(Se3::new(down * turn, t)?)
}

fn block(pose: Se3, size: [f64; 3], reflectance: f64, side_shade: f64) -> Block {
    Block {
        T_cam_block: pose,
        length_m: size[0],
        width_m: size[1],
        height_m: size[2],
        reflectance,
        side_shade,
    }
}

/// The projected faces of a block as image polygons (top first, then the four sides),
/// through the forward model.
fn block_faces(
    cam: &CameraModel,
    b: &Block,
) -> Result<Vec<[Point2<f64>; 4]>, Box<dyn std::error::Error>> {
    let (hl, hw, h) = (0.5 * b.length_m, 0.5 * b.width_m, b.height_m);
    let c = |x: f64, y: f64, z: f64| Vector3::new(x * hl, y * hw, z * h);
    let faces = [
        [
            c(-1., -1., 1.),
            c(1., -1., 1.),
            c(1., 1., 1.),
            c(-1., 1., 1.),
        ],
        [
            c(-1., -1., 0.),
            c(1., -1., 0.),
            c(1., -1., 1.),
            c(-1., -1., 1.),
        ],
        [c(1., -1., 0.), c(1., 1., 0.), c(1., 1., 1.), c(1., -1., 1.)],
        [c(1., 1., 0.), c(-1., 1., 0.), c(-1., 1., 1.), c(1., 1., 1.)],
        [
            c(-1., 1., 0.),
            c(-1., -1., 0.),
            c(-1., -1., 1.),
            c(-1., 1., 1.),
        ],
    ];
    let (rvec, tvec) = b.T_cam_block.to_rvec_tvec();
    faces
        .iter()
        .map(|f| {
            let p = project_points(cam, &rvec, &tvec, f)?;
            Ok([0, 1, 2, 3].map(|i| Point2::new(p[i].x, p[i].y)))
        })
        .collect()
}

/// Smallest signed distance from `p` to the edge lines of the convex polygon `q` (positive
/// inside, whatever the polygon's orientation).
fn inset(q: &[Point2<f64>; 4], p: Point2<f64>) -> f64 {
    let area: f64 = (0..4)
        .map(|i| q[i].coords.perp(&q[(i + 1) % 4].coords))
        .sum();
    let sign = area.signum();
    (0..4)
        .map(|i| {
            let (a, b) = (q[i], q[(i + 1) % 4]);
            let d = b - a;
            sign * d.perp(&(p - a)) / d.norm()
        })
        .fold(f64::INFINITY, f64::min)
}

/// Grey of a reflectance under the default (ideal) lighting.
fn grey(reflectance: f64) -> f64 {
    255.0 * reflectance
}

/// Counts of (top, side, background) pixels checked; panics on the first wrong one.
fn check_block_pixels(
    r: &RenderedScene,
    faces: &[[Point2<f64>; 4]],
    top: f64,
    side: f64,
    background: f64,
) -> (usize, usize, usize) {
    let (mut n_top, mut n_side, mut n_bg) = (0, 0, 0);
    for (x, y, px) in r.image.enumerate_pixels() {
        let p = Point2::new(f64::from(x), f64::from(y));
        let d: Vec<f64> = faces.iter().map(|f| inset(f, p)).collect();
        let got = f64::from(px.0[0]);
        // Away from every face edge: a pixel's sub-samples all see one surface.
        if d.iter().any(|v| v.abs() < BLOCK_EDGE_MARGIN_PX) {
            continue;
        }
        let (expected, what) = if d[0] > 0.0 {
            n_top += 1;
            (top, "top")
        } else if d[1..].iter().any(|&v| v > 0.0) {
            n_side += 1;
            (side, "side")
        } else {
            n_bg += 1;
            (background, "background")
        };
        assert!(
            (got - expected).abs() <= BLOCK_GREY_TOL,
            "pixel ({x}, {y}) should show the {what}: rendered {got}, expected {expected:.2}"
        );
    }
    (n_top, n_side, n_bg)
}

#[test]
fn block_seen_from_above_shows_its_top_inside_and_the_background_outside() -> TestResult {
    let cam = pinhole(320, 240, 300.0)?;
    let renderer = Renderer::new(cam, ImageSize::new(320, 240)?, 2)?;
    // The camera is above the block's footprint: no side face faces it.
    let b = block(
        down_pose(Vector3::new(0.02, -0.01, 1.2), 0.0)?,
        [0.4, 0.3, 0.2],
        0.6,
        0.5,
    );
    let mut scene = Scene::new(
        Background::fronto_parallel(Texture::uniform(0.2), 2.0),
        vec![],
    );
    scene.blocks.push(b.clone());
    let r = renderer.render(&scene)?;
    let faces = block_faces(&cam, &b)?;
    let (top, side, bg) = check_block_pixels(&r, &faces, grey(0.6), grey(0.3), grey(0.2));
    assert!(top > 8_000 && bg > 30_000, "top {top}, background {bg}");
    assert_eq!(side, 0, "a side face was expected to be hidden");
    Ok(())
}

#[test]
fn block_seen_obliquely_shows_shaded_sides() -> TestResult {
    let cam = pinhole(320, 240, 300.0)?;
    let renderer = Renderer::new(cam, ImageSize::new(320, 240)?, 2)?;
    let b = block(
        down_pose(Vector3::new(0.3, 0.2, 1.3), 0.4)?,
        [0.2, 0.15, 0.3],
        0.8,
        0.5,
    );
    let mut scene = Scene::new(
        Background::fronto_parallel(Texture::uniform(0.1), 1.3),
        vec![],
    );
    scene.blocks.push(b.clone());
    let r = renderer.render(&scene)?;
    let faces = block_faces(&cam, &b)?;
    let (top, side, bg) = check_block_pixels(&r, &faces, grey(0.8), grey(0.4), grey(0.1));
    assert!(
        top > 500 && side > 300 && bg > 30_000,
        "top {top}, side {side}, bg {bg}"
    );
    Ok(())
}

#[test]
fn marker_on_a_block_top_is_detected_at_its_true_corners() -> TestResult {
    let (w, h) = (640, 480);
    let cam = distorted(w, h, 600.0)?;
    let renderer = Renderer::new(cam, ImageSize::new(w, h)?, 2)?;
    let dict = Dictionary::predefined("4x4_50")?;
    let floor = Background::fronto_parallel(
        Texture::ValueNoise {
            feature_m: 0.2,
            octaves: 3,
            mean: 0.5,
            amplitude: 0.2,
            seed: 5,
        },
        1.0,
    );
    let mut worst: f64 = 0.0;
    for (t, yaw, roll) in [
        (Vector3::new(0.03, 0.02, 1.0), 0.3, 0.4),
        (Vector3::new(-0.25, 0.15, 1.0), -0.7, 1.9),
    ] {
        let b = block(down_pose(t, yaw)?, [0.25, 0.18, 0.12], 0.3, 0.6);
        let on_top = Se3::new(
            Rotation3::from_axis_angle(&Vector3::z_axis(), roll),
            Vector3::new(0.02, -0.01, b.height_m),
        )?;
        let marker = PlacedMarker::new(dict, 17, 0.1, b.T_cam_block.compose(&on_top))?;
        let mut scene = Scene::new(floor.clone(), vec![marker]);
        // Noise-free, the pixels of the marker's drawn area (its quiet zone included) are
        // the same with and without the block under it: the marker wins the tie.
        let mut plain = scene.clone();
        plain.lighting = Lighting::default();
        let floating = renderer.render(&plain)?;
        plain.blocks.push(b.clone());
        let on_block = renderer.render(&plain)?;
        let m = &plain.markers[0];
        let outer = 0.5 * m.side_m + m.side_m / m.cells() as f64;
        let (rvec, tvec) = m.T_cam_marker.to_rvec_tvec();
        let q = project_points(
            &cam,
            &rvec,
            &tvec,
            &[(-1., 1.), (1., 1.), (1., -1.), (-1., -1.)]
                .map(|(x, y)| Vector3::new(x * outer, y * outer, 0.0)),
        )?;
        let quad = [0, 1, 2, 3].map(|i| Point2::new(q[i].x, q[i].y));
        let mut inside = 0;
        for (x, y, p) in floating.image.enumerate_pixels() {
            if inset(&quad, Point2::new(f64::from(x), f64::from(y))) > DRAWN_AREA_MARGIN_PX {
                inside += 1;
                let b = on_block.image.get_pixel(x, y).0[0];
                assert_eq!(
                    p.0[0], b,
                    "pixel ({x}, {y}) of the marker changed on the block"
                );
            }
        }
        assert!(inside > 5000, "only {inside} pixels compared");
        scene.blocks.push(b);
        scene.lighting = Lighting::room();
        scene.blur_sigma_px = 0.6;
        scene.noise_sigma = 1.5;
        scene.seed = 3;
        let r = renderer.render(&scene)?;
        assert_eq!(
            r.truth[0].visibility,
            Visibility::Visible,
            "{:?}",
            r.truth[0]
        );
        let truth = r.truth[0].corners.ok_or("no corners")?;
        let params = DetectorParameters {
            corner_refinement_method: CornerRefine::Subpix,
            ..DetectorParameters::default()
        };
        let mut detector = Detector::new(dict.clone(), params)?;
        let found = detector.detect(&r.image)?;
        let ids: Vec<u32> = found.markers.iter().map(|m| m.id).collect();
        assert_eq!(ids, [17], "block at {t:?}: detected {ids:?}");
        for (i, (c, p)) in found.markers[0].corners.iter().zip(&truth).enumerate() {
            let err = (c - p).norm();
            worst = worst.max(err);
            assert!(
                err < DETECT_CORNER_TOL_PX,
                "block at {t:?}, corner {i}: detected {c:?}, truth {p:?}, error {err:.3} px"
            );
        }
    }
    println!("worst detected corner error on block tops {worst:.3} px");
    Ok(())
}

#[test]
fn a_block_in_front_of_a_marker_occludes_it() -> TestResult {
    let cam = pinhole(320, 240, 300.0)?;
    let renderer = Renderer::new(cam, ImageSize::new(320, 240)?, 2)?;
    let dict = Dictionary::predefined("4x4_50")?;
    let behind = View::facing(1.2, Point2::new(150.0, 120.0)).pose(&cam)?;
    let apart = View::facing(1.2, Point2::new(40.0, 40.0)).pose(&cam)?;
    let markers = vec![
        PlacedMarker::new(dict, 1, 0.15, behind)?,
        PlacedMarker::new(dict, 2, 0.05, apart)?,
    ];
    let mut scene = Scene::new(Background::uniform(1.0), markers);
    // A post whose top (0.8 m) covers the right part of marker 1.
    scene.blocks.push(block(
        down_pose(Vector3::new(0.03, 0.0, 1.0), 0.0)?,
        [0.06, 0.06, 0.2],
        0.5,
        0.5,
    ));
    let r = renderer.render(&scene)?;
    let vis: Vec<_> = r.truth.iter().map(|t| t.visibility).collect();
    assert_eq!(vis, [Visibility::Occluded, Visibility::Visible]);
    // Moved aside, it hides nothing.
    scene.blocks[0].T_cam_block = down_pose(Vector3::new(0.3, 0.2, 1.0), 0.0)?;
    let r = renderer.render(&scene)?;
    let vis: Vec<_> = r.truth.iter().map(|t| t.visibility).collect();
    assert_eq!(vis, [Visibility::Visible, Visibility::Visible]);
    Ok(())
}

/// A static scene (floor, a marker, a wall) and moving markers and blocks, some at the
/// image border, one marker on a moving block, one block covering the static marker.
fn moving_scene(cam: &CameraModel) -> Result<(Scene, Scene), Box<dyn std::error::Error>> {
    let dict = Dictionary::predefined("4x4_50")?;
    let floor = Background::fronto_parallel(
        Texture::ValueNoise {
            feature_m: 0.1,
            octaves: 4,
            mean: 0.5,
            amplitude: 0.3,
            seed: 2,
        },
        1.5,
    );
    let fixed = PlacedMarker::new(
        dict,
        0,
        0.12,
        View::facing(1.4, Point2::new(200.0, 80.0)).pose(cam)?,
    )?;
    let mut static_scene = Scene::new(floor, vec![fixed]);
    static_scene.blocks.push(block(
        down_pose(Vector3::new(-0.3, 0.3, 1.5), 0.2)?,
        [0.8, 0.05, 0.1],
        0.7,
        0.6,
    ));
    static_scene.lighting = Lighting::room();
    static_scene.blur_sigma_px = 0.8;
    static_scene.noise_sigma = 2.0;
    static_scene.seed = 9;
    let mut scene = static_scene.clone();
    let robot = block(
        down_pose(Vector3::new(0.1, 0.05, 1.5), 1.0)?,
        [0.12, 0.1, 0.08],
        0.25,
        0.5,
    );
    let on_top = Se3::new(
        Rotation3::from_axis_angle(&Vector3::z_axis(), 0.3),
        Vector3::new(0.0, 0.0, robot.height_m),
    )?;
    scene.markers.push(PlacedMarker::new(
        dict,
        5,
        0.06,
        robot.T_cam_block.compose(&on_top),
    )?);
    scene.markers.push(PlacedMarker::new(
        dict,
        6,
        0.1,
        View::facing(1.3, Point2::new(2.0, 230.0)).pose(cam)?,
    )?);
    scene.blocks.push(robot);
    // Over the right image border, and one hiding part of the static marker.
    scene.blocks.push(block(
        down_pose(Vector3::new(0.75, -0.1, 1.5), -0.3)?,
        [0.3, 0.2, 0.15],
        0.9,
        0.4,
    ));
    scene.blocks.push(block(
        down_pose(Vector3::new(0.17, -0.22, 1.5), 0.0)?,
        [0.04, 0.04, 0.3],
        0.4,
        0.7,
    ));
    Ok((static_scene, scene))
}

#[test]
fn render_over_with_moving_blocks_equals_a_full_render() -> TestResult {
    let cam = distorted(320, 240, 260.0)?;
    let renderer = Renderer::new(cam, ImageSize::new(320, 240)?, 2)?;
    let (static_scene, scene) = moving_scene(&cam)?;
    let cache = renderer.cache(&static_scene)?;
    let full = renderer.render(&scene)?;
    assert!(
        full.truth[0].visibility == Visibility::Occluded,
        "the post should hide part of marker 0: {:?}",
        full.truth[0]
    );
    assert_eq!(full.truth[1].visibility, Visibility::Visible);
    assert_eq!(full.truth[2].visibility, Visibility::PartlyOutside);
    let check = |scene: &Scene, cache: &overcam_sim::RadianceCache, what: &str| -> TestResult {
        let over = renderer.render_over(cache, scene)?;
        let full = renderer.render(scene)?;
        let differing = over
            .image
            .pixels()
            .zip(full.image.pixels())
            .filter(|(p, q)| p != q)
            .count();
        assert_eq!(differing, 0, "{what}: {differing} pixels differ");
        assert_eq!(over.truth, full.truth, "{what}");
        Ok(())
    };
    check(&scene, &cache, "noise and blur on")?;
    let mut quiet = scene.clone();
    quiet.noise_sigma = 0.0;
    check(&quiet, &cache, "noise off")?;
    quiet.blur_sigma_px = 0.0;
    check(&quiet, &cache, "other blur (full path)")?;
    let mut sharp = static_scene.clone();
    sharp.blur_sigma_px = 0.0;
    let sharp_cache = renderer.cache(&sharp)?;
    check(&quiet, &sharp_cache, "no blur, cached lit image")?;
    let mut lit = scene.clone();
    lit.lighting = Lighting::default();
    check(&lit, &cache, "other lighting (full path)")?;
    // Nothing moving: the cached lit image alone.
    check(&static_scene, &cache, "static scene")?;
    // The static blocks must come first.
    let mut wrong = scene.clone();
    wrong.blocks.remove(0);
    assert!(renderer.render_over(&cache, &wrong).is_err());
    Ok(())
}

#[test]
fn blocks_behind_or_across_the_camera_plane_render_safely() -> TestResult {
    let cam = distorted(320, 240, 250.0)?;
    let renderer = Renderer::new(cam, ImageSize::new(320, 240)?, 2)?;
    let background = Background::fronto_parallel(
        Texture::Checker {
            cell_m: 0.1,
            dark: 0.2,
            light: 0.8,
        },
        2.0,
    );
    let empty = Scene::new(background, vec![]);
    let plain = renderer.render(&empty)?;
    let mut scene = empty.clone();
    scene.blocks.push(block(
        down_pose(Vector3::new(0.0, 0.0, -0.5), 0.0)?,
        [0.3, 0.3, 0.2],
        0.5,
        0.5,
    ));
    let r = renderer.render(&scene)?;
    assert!(
        r.image == plain.image,
        "a block behind the camera was drawn"
    );
    // Across the camera plane, beside the camera: its inner face is seen at the right.
    scene.blocks[0] = block(
        Se3::new(Rotation3::identity(), Vector3::new(0.3, 0.0, -0.1))?,
        [0.4, 2.0, 0.3],
        0.5,
        0.5,
    );
    let r = renderer.render(&scene)?;
    assert!(r.image != plain.image, "the crossing block is not drawn");
    let over = renderer.render_over(&renderer.cache(&empty)?, &scene)?;
    assert!(
        over.image == r.image,
        "render_over differs across the camera plane"
    );
    // The camera inside a block does not see it.
    scene.blocks[0].T_cam_block = Se3::new(Rotation3::identity(), Vector3::new(0.0, 0.0, -0.1))?;
    let r = renderer.render(&scene)?;
    assert!(
        r.image == plain.image,
        "a block around the camera was drawn"
    );
    Ok(())
}

#[test]
fn bad_block_parameters_are_errors() -> TestResult {
    let cam = pinhole(64, 48, 50.0)?;
    let renderer = Renderer::new(cam, ImageSize::new(64, 48)?, 1)?;
    let good = block(
        down_pose(Vector3::new(0.0, 0.0, 1.0), 0.0)?,
        [0.1, 0.1, 0.1],
        0.5,
        0.5,
    );
    let mut scene = white_scene(vec![]);
    scene.blocks.push(good.clone());
    renderer.render(&scene)?;
    type Spoil = fn(&mut Block);
    let cases: [(&str, Spoil); 6] = [
        ("length_m", |b| b.length_m = 0.0),
        ("width_m", |b| b.width_m = -0.1),
        ("height_m", |b| b.height_m = f64::NAN),
        ("reflectance", |b| b.reflectance = 1.5),
        ("side_shade", |b| b.side_shade = -0.1),
        ("side_shade", |b| b.side_shade = f64::INFINITY),
    ];
    for (name, spoil) in cases {
        let mut b = good.clone();
        spoil(&mut b);
        scene.blocks[0] = b;
        let err = renderer
            .render(&scene)
            .err()
            .ok_or(format!("{name} accepted"))?;
        assert!(err.to_string().contains(name), "{name}: {err}");
        assert!(renderer.cache(&scene).is_err(), "{name}: cache accepted it");
    }
    Ok(())
}
