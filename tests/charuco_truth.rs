//! ChArUco corners against rendered truth (issue 19, item 3), rendered in-process by
//! `overcam_sim::charuco_scene`: a 10×7 board of 40 mm squares and 30 mm DICT_4X4_50 markers
//! through two lenses, [`VIEWS`] views each (random poses from a fixed seed: the board's
//! centre up to 55° (wide) or 85° (fisheye) off the axis, tilted up to 55°, 0.3–0.7 m away,
//! so many views are cut by the image edge or the lens's field; every other view has a grey
//! occluder lying on the board), 3×3 supersampling, blur σ = 0.7 px, grey noise σ = 2:
//! - `wide`: 1280×800 pinhole, f = 520 px, the rational model k1 = 0.2667, k4 = 0.6 (a Padé
//!   fit of an equidistant lens, about 135° across the width), p1 = 0.001, p2 = −0.0005;
//! - `fisheye`: `FisheyeLens::Wide` (1280×960, 190° image circle, Kannala–Brandt).
//!
//! Compared on the same images: the OpenCV mode (`CharucoDetector` default, which reproduces
//! OpenCV's `detectBoard` without a camera: the same ids on every fixture of
//! `tests/opencv_charuco.rs`, the same corners within 0.02 px given the same markers), the
//! OpenCV mode predicting through the camera (`with_camera`), and the accurate mode
//! (`accurate`) with and without the camera. A corner counts as correct within
//! [`WRONG_PX`] of the truth; a corner further away, or one the truth says is hidden (under
//! the occluder, outside the image, beyond the field) is wrong.
//!
//! OpenCV itself (`detectBoard` with and without `cameraMatrix` + `distCoeffs`) is measured on
//! views of the same wide lens rendered by `tests/opencv/xc_charuco_wide.py` (area
//! `charuco_wide`); on the fisheye lens OpenCV has no camera path, and the real-OpenCV
//! fisheye comparison is `tests/opencv_charuco.rs`'s.

use nalgebra::{Point2, Rotation3, Unit, Vector3};
use overcam::aruco::{
    CharucoBoard, CharucoDetection, CharucoDetector, CharucoParameters, DetectorParameters,
    Dictionary,
};
use overcam::camera::{CameraModel, Distortion, ImageSize, Intrinsics};
use overcam::pose::Se3;
use overcam_sim::{charuco_scene, charuco_truth, CharucoOccluder, FisheyeLens, Renderer, SimRng};

/// Views per lens.
const VIEWS: usize = 12;

/// Height of the occluders, metres: corners closer than this to an occluder's footprint
/// count as hidden (its side faces cover them at an angle).
const OCCLUDER_HEIGHT_M: f64 = 0.002;

/// A detected corner further than this from the truth is wrong, pixels.
const WRONG_PX: f64 = 1.0;

fn board() -> CharucoBoard {
    let dict = Dictionary::predefined("DICT_4X4_50").unwrap().clone();
    CharucoBoard::new((10, 7), 0.04, 0.03, dict).unwrap()
}

fn wide_camera() -> CameraModel {
    CameraModel::new(
        Intrinsics::new(520.0, 520.0, 639.5, 399.5, 0.0).unwrap(),
        Distortion::from_coeffs(&[0.2667, 0.0, 0.001, -0.0005, 0.0, 0.6, 0.0, 0.0]).unwrap(),
    )
    .unwrap()
}

/// One rendered view with its truth.
struct View {
    image: image::GrayImage,
    /// Per corner id: its true pixel, and whether a detector may report it (`None`: hidden,
    /// reporting it is wrong).
    truth: Vec<Option<Point2<f64>>>,
}

/// A random pose: the board's centre `theta` off the axis at `distance` metres, its normal
/// tilted from the viewing ray, rolled about it.
fn random_pose(rng: &mut SimRng, max_theta_deg: f64) -> Se3 {
    let b = board();
    let (w, h) = b.squares();
    let s = b.square_length();
    let theta = (rng.uniform() * max_theta_deg).to_radians();
    let phi = rng.uniform() * std::f64::consts::TAU;
    let d = Vector3::new(
        theta.sin() * phi.cos(),
        theta.sin() * phi.sin(),
        theta.cos(),
    );
    let x0 = (Vector3::x() - d * d.x).normalize();
    let y0 = d.cross(&x0);
    let base = Rotation3::from_basis_unchecked(&[x0, y0, d]);
    let roll = Rotation3::from_axis_angle(&Vector3::z_axis(), (rng.uniform() - 0.5) * 1.2);
    let axis_angle = rng.uniform() * std::f64::consts::TAU;
    let axis = Unit::new_normalize(x0 * axis_angle.cos() + y0 * axis_angle.sin());
    let tilt = Rotation3::from_axis_angle(&axis, (rng.uniform() * 55.0).to_radians());
    let r = tilt * base * roll;
    let distance = 0.3 + 0.4 * rng.uniform();
    let centre = Vector3::new(f64::from(w) * s / 2.0, f64::from(h) * s / 2.0, 0.0);
    Se3::new(r, d * distance - r * centre).unwrap()
}

fn views(lens: &str) -> (CameraModel, Vec<View>) {
    let (renderer, max_theta, field) = match lens {
        "wide" => (
            Renderer::new(wide_camera(), ImageSize::new(1280, 800).unwrap(), 3).unwrap(),
            55.0,
            None,
        ),
        _ => (
            FisheyeLens::Wide.renderer(3).unwrap(),
            85.0,
            Some(FisheyeLens::Wide.field_of_view_deg().to_radians() / 2.0),
        ),
    };
    let camera = *renderer.camera();
    let size = renderer.size();
    let b = board();
    let s = b.square_length();
    let mut rng = SimRng::new(if lens == "wide" { 19 } else { 20 });
    let mut out = Vec::new();
    for k in 0..VIEWS {
        let pose = random_pose(&mut rng, max_theta);
        let occluder = (k % 2 == 1).then(|| CharucoOccluder {
            centre_m: (
                s * (1.5 + 7.0 * rng.uniform()),
                s * (1.5 + 4.0 * rng.uniform()),
            ),
            size_m: (s * (1.5 + rng.uniform()), s * (1.0 + rng.uniform())),
            yaw_rad: rng.uniform() * 3.0,
            height_m: OCCLUDER_HEIGHT_M,
            reflectance: 0.45,
        });
        let mut scene = charuco_scene(&b, &pose, occluder.as_ref()).unwrap();
        scene.blur_sigma_px = 0.7;
        scene.noise_sigma = 2.0;
        scene.seed = k as u64;
        let image = renderer.render(&scene).unwrap().image;
        let truth = charuco_truth(&camera, &b, &pose, occluder.as_ref()).unwrap();
        let (w, h) = (f64::from(size.width), f64::from(size.height));
        let seen = truth
            .corners
            .iter()
            .zip(&truth.occluded_depth_m)
            .zip(b.corners())
            .map(|((p, &depth), object)| {
                let p = (*p)?;
                let inside = p.x >= 0.0 && p.y >= 0.0 && p.x <= w - 1.0 && p.y <= h - 1.0;
                let ray = pose.apply(&object.coords);
                let in_field = field
                    .is_none_or(|f| ray.z.atan2(ray.xy().norm()) > std::f64::consts::FRAC_PI_2 - f);
                (inside && in_field && depth < -OCCLUDER_HEIGHT_M).then_some(p)
            })
            .collect();
        out.push(View { image, truth: seen });
    }
    (camera, out)
}

/// Correct corners' errors (pixels) and the count of wrong ones over all views.
#[derive(Default)]
struct Tally {
    errors: Vec<f64>,
    wrong: usize,
}

impl Tally {
    fn add(&mut self, view: &View, det: &CharucoDetection) {
        for (&id, p) in det.charuco_ids.iter().zip(&det.charuco_corners) {
            match view.truth[id as usize] {
                Some(t) if (p - t).norm() <= WRONG_PX => self.errors.push((p - t).norm()),
                _ => self.wrong += 1,
            }
        }
    }

    fn mean(&self) -> f64 {
        self.errors.iter().sum::<f64>() / self.errors.len().max(1) as f64
    }

    fn median(&self) -> f64 {
        let mut v = self.errors.clone();
        v.sort_by(f64::total_cmp);
        v.get(v.len() / 2).copied().unwrap_or(0.0)
    }

    fn worst(&self) -> f64 {
        self.errors.iter().copied().fold(0.0, f64::max)
    }

    fn line(&self, name: &str) -> String {
        format!(
            "{name}: {} correct, {} wrong, mean {:.4} px, median {:.4} px, worst {:.3} px",
            self.errors.len(),
            self.wrong,
            self.mean(),
            self.median(),
            self.worst()
        )
    }
}

/// The four tallies (OpenCV mode, OpenCV mode through the camera, accurate, accurate through
/// the camera) and the number of visible corners.
fn measure(lens: &str) -> ([Tally; 4], usize) {
    let (camera, views) = views(lens);
    let mut t: [Tally; 4] = Default::default();
    let visible: usize = views.iter().map(|v| v.truth.iter().flatten().count()).sum();
    for view in &views {
        let new = || {
            CharucoDetector::new(
                board(),
                DetectorParameters::default(),
                CharucoParameters::default(),
            )
            .unwrap()
        };
        let opencv = new().detect_board(&view.image).unwrap();
        let markers = opencv.markers.clone();
        t[0].add(view, &opencv);
        let det = new().with_camera(camera);
        t[1].add(
            view,
            &det.corners_from_markers(&view.image, markers.clone()),
        );
        let det = new().accurate();
        t[2].add(
            view,
            &det.corners_from_markers(&view.image, markers.clone()),
        );
        let det = new().accurate().with_camera(camera);
        t[3].add(view, &det.corners_from_markers(&view.image, markers));
    }
    eprintln!("{lens}: {} views, {visible} corners visible", views.len());
    for (tally, name) in t.iter().zip([
        "OpenCV mode",
        "OpenCV mode through the camera",
        "accurate, no camera",
        "accurate through the camera",
    ]) {
        eprintln!("  {}", tally.line(name));
    }
    (t, visible)
}

/// The accurate mode, with and without the camera: no wrong corner, at least OpenCV's
/// correct corners and [`MIN_FOUND`] of the visible ones, a mean error at most
/// [`MEAN_RATIO`] of OpenCV's.
fn check(lens: &str) {
    let (t, visible) = measure(lens);
    let opencv = &t[0];
    for (k, name) in [(2, "accurate"), (3, "accurate through the camera")] {
        let ours = &t[k];
        assert_eq!(ours.wrong, 0, "{lens}, {name}: wrong corners");
        assert!(
            ours.errors.len() >= opencv.errors.len(),
            "{lens}, {name}: {} correct corners against OpenCV's {}",
            ours.errors.len(),
            opencv.errors.len()
        );
        assert!(
            ours.errors.len() as f64 >= MIN_FOUND * visible as f64,
            "{lens}, {name}: {} of {visible} visible corners",
            ours.errors.len()
        );
        assert!(
            ours.mean() <= MEAN_RATIO * opencv.mean(),
            "{lens}, {name}: mean {} px against OpenCV's {} px",
            ours.mean(),
            opencv.mean()
        );
    }
}

/// Fraction of the visible corners the accurate mode must find.
const MIN_FOUND: f64 = 0.95;

/// The accurate mode's mean error may be at most this fraction of OpenCV's (measured 0.39 and
/// 0.32).
const MEAN_RATIO: f64 = 0.6;

/// Measured (12 views, 621 corners visible): OpenCV mode 575 correct, 0 wrong, mean
/// 0.0557 px, median 0.0430 px, worst 0.530 px; through the camera 575, 0, 0.0554, 0.0438,
/// 0.505; accurate 616, 0, 0.0219, 0.0175, 0.259; accurate through the camera 617, 0,
/// 0.0218, 0.0173, 0.259. About 6 s in the test profile.
#[test]
fn accurate_corners_beat_opencv_on_wide_renders() {
    check("wide");
}

/// Measured (12 views, 615 corners visible): OpenCV mode 537 correct, 0 wrong, mean
/// 0.0811 px, median 0.0606 px, worst 0.926 px; through the camera 530, 3 wrong (1.1–1.7 px
/// off, at the rim), 0.0828, 0.0605, 0.950; accurate 608, 0, 0.0257, 0.0210, 0.206; accurate
/// through the camera 608, 0, 0.0256, 0.0210, 0.210.
#[test]
fn accurate_corners_beat_opencv_on_fisheye_renders() {
    check("fisheye");
}

/// The six detections of [`accurate_corners_beat_opencv_with_its_camera_on_wide_views`]:
/// OpenCV's two (from the fixture) and overcam's four, each on the image alone.
const WIDE_RUNS: [&str; 6] = [
    "OpenCV",
    "OpenCV with the camera",
    "overcam OpenCV mode",
    "overcam OpenCV mode through the camera",
    "overcam accurate, no camera",
    "overcam accurate through the camera",
];

/// A fixture's detection (`charuco_ids`, `charuco_corners`) as a [`CharucoDetection`].
fn fixture_detection(v: &serde_json::Value) -> CharucoDetection {
    CharucoDetection {
        charuco_ids: v["charuco_ids"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_u64().unwrap() as u32)
            .collect(),
        charuco_corners: crate::common::points(&v["charuco_corners"]),
        ..CharucoDetection::default()
    }
}

/// Corners of two detections of one view, matched by id: the distances (pixels) of the ids
/// both report, and the count of ids only one reports.
#[derive(Default)]
struct Agreement {
    distances: Vec<f64>,
    unmatched: usize,
}

impl Agreement {
    fn add(&mut self, ours: &CharucoDetection, theirs: &CharucoDetection) {
        let of = |d: &CharucoDetection| -> std::collections::BTreeMap<u32, Point2<f64>> {
            d.charuco_ids
                .iter()
                .copied()
                .zip(d.charuco_corners.iter().copied())
                .collect()
        };
        let (a, b) = (of(ours), of(theirs));
        for (id, p) in &a {
            match b.get(id) {
                Some(q) => self.distances.push((p - q).norm()),
                None => self.unmatched += 1,
            }
        }
        self.unmatched += b.keys().filter(|id| !a.contains_key(id)).count();
    }

    fn median(&self) -> f64 {
        let mut v = self.distances.clone();
        v.sort_by(f64::total_cmp);
        v.get(v.len() / 2).copied().unwrap_or(0.0)
    }

    fn worst(&self) -> f64 {
        self.distances.iter().copied().fold(0.0, f64::max)
    }
}

/// OpenCV itself on the wide lens, with and without the camera (`xc_charuco_wide.py`: the same
/// camera and board, rendered in Python by warping `generateImage`, an occluder painted on
/// every other view), against the rendered truth and against overcam's four detections of
/// the same PNGs (OpenCV mode and accurate mode, each with and without the camera, every one
/// finding its own markers). Against the truth: the accurate mode, with and without the
/// camera, must report no wrong corner, at least as many correct ones as either OpenCV run and
/// [`MIN_FOUND`] of the visible ones, a mean error at most [`MEAN_RATIO`] of either OpenCV
/// run's, and a median and worst error at most theirs. Against OpenCV: without the camera the
/// OpenCV mode must report OpenCV's corners ([`WIDE_PARITY_PX`]); through the camera, which is
/// not OpenCV's camera path, the same ids ([`WIDE_CAMERA_UNMATCHED`]) and most corners on the
/// same spot ([`WIDE_CAMERA_MEDIAN_PX`]).
///
/// Measured (12 views, 606 corners visible; correct, wrong, mean, median, worst error):
/// - OpenCV: 541, 1 (1.33 px off), 0.1074 px, 0.0810 px, 0.818 px;
/// - OpenCV with the camera: 542, 0, 0.0978, 0.0702, 0.496;
/// - overcam OpenCV mode: 541, 1, 0.1074, 0.0810, 0.818 (OpenCV's corners);
/// - overcam OpenCV mode through the camera: 541, 1, 0.1074, 0.0788, 0.833;
/// - overcam accurate, no camera: 597, 0, 0.0398, 0.0266, 0.219;
/// - overcam accurate through the camera: 599, 0, 0.0393, 0.0263, 0.219.
///
/// Every detector's errors here are about twice those on the in-process renders above (another
/// renderer: `generateImage` at 40 px a square, bilinear warps, 2×2 supersampling); the
/// comparison is between detectors on the same images.
#[cfg_attr(
    overcam_missing = "opencv:charuco_wide",
    ignore = "needs target/opencv/charuco_wide: bash tests/run.sh"
)]
#[test]
fn accurate_corners_beat_opencv_with_its_camera_on_wide_views() {
    let Some(dir) = crate::common::opencv_dir("charuco_wide") else {
        return;
    };
    let cases = crate::common::read_json(&dir.join("wide.json"));
    let cases = cases.as_array().unwrap();
    assert_eq!(cases.len(), 12, "views in wide.json");
    let mut t: [Tally; 6] = Default::default();
    let mut parity: [Agreement; 2] = Default::default();
    let mut visible = 0;
    for case in cases {
        let image =
            overcam::image_io::open_gray(&dir.join(case["image"].as_str().unwrap())).unwrap();
        let truth = crate::common::points(&case["truth"]);
        let seen: Vec<bool> = case["visible"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_bool().unwrap())
            .collect();
        assert_eq!(truth.len(), board().corners().len(), "{}", case["image"]);
        assert_eq!(seen.len(), truth.len(), "{}", case["image"]);
        visible += seen.iter().filter(|&&v| v).count();
        let view = View {
            image,
            truth: truth
                .iter()
                .zip(&seen)
                .map(|(p, &v)| v.then_some(*p))
                .collect(),
        };
        let k = &case["camera"]["camera_matrix"];
        let f = |r: usize, c: usize| k[r][c].as_f64().unwrap();
        let d: Vec<f64> = case["camera"]["dist_coeffs"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect();
        let camera = CameraModel::new(
            Intrinsics::new(f(0, 0), f(1, 1), f(0, 2), f(1, 2), 0.0).unwrap(),
            Distortion::from_coeffs(&d).unwrap(),
        )
        .unwrap();
        let new = || {
            CharucoDetector::new(
                board(),
                DetectorParameters::default(),
                CharucoParameters::default(),
            )
            .unwrap()
        };
        let detections = [
            fixture_detection(&case["without_camera"]),
            fixture_detection(&case["with_camera"]),
            new().detect_board(&view.image).unwrap(),
            new().with_camera(camera).detect_board(&view.image).unwrap(),
            new().accurate().detect_board(&view.image).unwrap(),
            new()
                .accurate()
                .with_camera(camera)
                .detect_board(&view.image)
                .unwrap(),
        ];
        for (tally, det) in t.iter_mut().zip(&detections) {
            tally.add(&view, det);
        }
        parity[0].add(&detections[2], &detections[0]);
        parity[1].add(&detections[3], &detections[1]);
    }
    eprintln!(
        "wide views (OpenCV's renders): {} views, {visible} corners visible",
        cases.len()
    );
    for (tally, name) in t.iter().zip(WIDE_RUNS) {
        eprintln!("  {}", tally.line(name));
    }
    for (a, name) in parity.iter().zip(["without", "with"]) {
        eprintln!(
            "  OpenCV mode against OpenCV, {name} the camera: {} corners matched, {} unmatched, \
             median {:.4} px, worst {:.3} px",
            a.distances.len(),
            a.unmatched,
            a.median(),
            a.worst()
        );
    }
    // Without the camera the OpenCV mode is OpenCV's algorithm: its corners.
    let [plain, through] = &parity;
    assert_eq!(plain.unmatched, 0, "OpenCV mode: ids not OpenCV's");
    assert!(
        plain.worst() <= WIDE_PARITY_PX,
        "OpenCV mode: a corner {} px from OpenCV's",
        plain.worst()
    );
    // Through the camera it is not OpenCV's camera path (local homographies on the
    // normalized plane, not one board pose): the same ids, most corners on the same saddle.
    assert!(
        through.unmatched <= WIDE_CAMERA_UNMATCHED,
        "OpenCV mode through the camera: {} ids not OpenCV's",
        through.unmatched
    );
    assert!(
        through.median() <= WIDE_CAMERA_MEDIAN_PX,
        "OpenCV mode through the camera: median {} px from OpenCV's corners",
        through.median()
    );
    for k in [4, 5] {
        let ours = &t[k];
        assert_eq!(ours.wrong, 0, "{}: wrong corners", WIDE_RUNS[k]);
        for (opencv, name) in t[..2].iter().zip(WIDE_RUNS) {
            assert!(
                ours.errors.len() >= opencv.errors.len(),
                "{}: {} correct corners against {name}'s {}",
                WIDE_RUNS[k],
                ours.errors.len(),
                opencv.errors.len()
            );
            assert!(
                ours.mean() <= MEAN_RATIO * opencv.mean(),
                "{}: mean {} px against {name}'s {} px",
                WIDE_RUNS[k],
                ours.mean(),
                opencv.mean()
            );
            assert!(
                ours.median() <= opencv.median() && ours.worst() <= opencv.worst(),
                "{}: median {} px, worst {} px against {name}'s {} px, {} px",
                WIDE_RUNS[k],
                ours.median(),
                ours.worst(),
                opencv.median(),
                opencv.worst()
            );
        }
        assert!(
            ours.errors.len() as f64 >= MIN_FOUND * visible as f64,
            "{}: {} of {visible} visible corners",
            WIDE_RUNS[k],
            ours.errors.len()
        );
    }
}

/// The OpenCV mode's corners against OpenCV's without the camera, pixels (measured: the same
/// 542 ids, none more than 0.0005 px apart).
const WIDE_PARITY_PX: f64 = 0.02;

/// Ids the OpenCV mode through the camera may report that OpenCV with the camera does not, or
/// miss, over the 12 views (measured: none).
const WIDE_CAMERA_UNMATCHED: usize = 5;

/// Median distance of the OpenCV mode's corners through the camera from OpenCV's with the
/// camera, pixels (measured 0.0176 px; worst 1.32 px, a corner both cornerSubPix runs of ours
/// and OpenCV's without the camera pull to a wrong spot, which OpenCV's pose prediction avoids).
const WIDE_CAMERA_MEDIAN_PX: f64 = 0.03;

/// Issue 19's calibration bar: within this fraction of the true focal lengths (and of
/// OpenCV's).
const CALIB_FOCAL_TOL: f64 = 0.005;

/// Calibration from ChArUco views through the strongly distorted wide lens
/// (`xc_charuco_wide.py`'s 12 renders, occluders on every other one): the rational model from
/// overcam's accurate corners (no camera given) against OpenCV's `calibrateCameraCharucoExtended`
/// from its own corners (`wide_calibration.json`), both measured against the true camera
/// matrix. overcam's focal lengths must be within 0.5 % of the truth and of OpenCV's, and no
/// further from the truth than OpenCV's. Measured (f = 520 px): overcam fx 520.373, fy 520.365
/// (rms 0.054 px); OpenCV 520.420, 520.461 (rms 0.149 px); principal point 0.04 px from the
/// truth against OpenCV's 0.41 px.
#[cfg_attr(
    overcam_missing = "opencv:charuco_wide",
    ignore = "needs target/opencv/charuco_wide: bash tests/run.sh"
)]
#[test]
fn calibration_from_wide_views_is_closer_to_the_truth_than_opencv() {
    use overcam::calib::{
        calibrate, charuco_view, CalibrationOptions, DEFAULT_MIN_CHARUCO_CORNERS,
    };
    let Some(dir) = crate::common::opencv_dir("charuco_wide") else {
        return;
    };
    let cases = crate::common::read_json(&dir.join("wide.json"));
    let opencv = crate::common::read_json(&dir.join("wide_calibration.json"));
    let k = |m: &serde_json::Value, r: usize, c: usize| m[r][c].as_f64().unwrap();
    let truth = &opencv["true_camera_matrix"];
    let ocv = &opencv["camera_matrix"];
    let board = board();
    let mut det = CharucoDetector::new(
        board.clone(),
        DetectorParameters::default(),
        CharucoParameters::default(),
    )
    .unwrap()
    .accurate();
    let views: Vec<_> = cases
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|case| {
            let image =
                overcam::image_io::open_gray(&dir.join(case["image"].as_str().unwrap())).unwrap();
            let found = det.detect_board(&image).unwrap();
            charuco_view(&board, &found, DEFAULT_MIN_CHARUCO_CORNERS).ok()
        })
        .collect();
    assert!(
        views.len() as u64 >= opencv["views"].as_u64().unwrap(),
        "overcam kept {} views, OpenCV {}",
        views.len(),
        opencv["views"]
    );
    let options = CalibrationOptions {
        rational: true,
        ..CalibrationOptions::default()
    };
    let ours = calibrate(&views, ImageSize::new(1280, 800).unwrap(), &options).unwrap();
    let i = &ours.model.intrinsics;
    let rel = |a: f64, b: f64| (a / b - 1.0).abs();
    let (ofx, ofy) = (k(ocv, 0, 0), k(ocv, 1, 1));
    let (tfx, tfy) = (k(truth, 0, 0), k(truth, 1, 1));
    eprintln!(
        "wide ChArUco calibration (rational), {} views / OpenCV {}: fx {:.3} / OpenCV {ofx:.3} / \
         truth {tfx}, fy {:.3} / {ofy:.3} / {tfy}, cx {:.2} / {:.2} / {}, cy {:.2} / {:.2} / {}, \
         rms {:.4} / {:.4} px",
        views.len(),
        opencv["views"],
        i.fx,
        i.fy,
        i.cx,
        k(ocv, 0, 2),
        k(truth, 0, 2),
        i.cy,
        k(ocv, 1, 2),
        k(truth, 1, 2),
        ours.rms,
        opencv["rms"].as_f64().unwrap()
    );
    for (name, ours, cv, true_f) in [("fx", i.fx, ofx, tfx), ("fy", i.fy, ofy, tfy)] {
        assert!(
            rel(ours, true_f) <= CALIB_FOCAL_TOL,
            "{name} {ours} vs truth {true_f}"
        );
        assert!(
            rel(ours, cv) <= CALIB_FOCAL_TOL,
            "{name} {ours} vs OpenCV {cv}"
        );
        assert!(
            (ours - true_f).abs() <= (cv - true_f).abs(),
            "{name}: {ours} further from the truth {true_f} than OpenCV's {cv}"
        );
    }
}
