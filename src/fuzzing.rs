//! The bodies of the cargo-fuzz targets in `fuzz/`, as plain functions of the input bytes.
//!
//! Each `fuzz/fuzz_targets/<name>.rs` is one line calling the function of the same name here,
//! so the inputs a fuzzing run keeps (`fuzz/regressions/<name>/`) replay on the stable
//! toolchain: `tests/fuzz_regressions.rs` runs every one of them through [`TARGETS`] as part of
//! `cargo test`. A function panics exactly when it has found a bug: the library panicked, or
//! an output broke one of the invariants asserted here (an accepted file that does not
//! validate, a non-finite corner, a reply that is not one JSON line). Every error the library
//! returns is a correct answer to bad bytes.
//!
//! Not part of the supported API: names and checks change with the fuzz targets.

use crate::aruco::{marker_image, CornerRefine, Detector, DetectorParameters, Dictionary};
use crate::calib::{find_chessboard, refine_corners, BoardSize, ChessboardParams, SubpixCriteria};
use crate::camera::{
    detect_format, format_calibration, parse_calibration, CalibFormat, UndistortMode,
};
use crate::localize::server::{handle_request, DEFAULT_MAX_LINE_BYTES};
use crate::localize::tracker::{RobotState, State, Status};
use crate::localize::{Pose2, WorldMap, WorldPose};
use crate::pose::solve_square;
use image::GrayImage;
use nalgebra::{Point2, Vector2};
use std::path::Path;
use std::time::{Duration, Instant};

/// Images with more pixels than this are decoded but not searched (4 Mpx): detection time
/// grows with the area and a large image reaches no code a small one does not, so the
/// fuzzer's time goes to more inputs instead.
pub const MAX_SEARCH_PIXELS: u64 = 4 << 20;

/// The body of one fuzz target: bytes in, a panic on a bug.
pub type Target = fn(&[u8]);

/// Every target: its name (the folder under `fuzz/regressions/` and the fuzz binary) and its
/// function.
pub const TARGETS: &[(&str, Target)] = &[
    ("image_detect", image_detect),
    ("chessboard", chessboard),
    ("calib_files", calib_files),
    ("dictionary", dictionary),
    ("detector_params", detector_params),
    ("floor_map", floor_map),
    ("server_request", server_request),
];

/// The function of the target called `name`, if there is one.
pub fn target(name: &str) -> Option<Target> {
    TARGETS.iter().find(|(n, _)| *n == name).map(|&(_, f)| f)
}

/// Decodes image bytes as the commands do ([`crate::image_io::decode_gray`]: the format
/// guessed from the content, the decoder limits, JPEG as its luma channel) into grey; `None`
/// for every decode error and for images above [`MAX_SEARCH_PIXELS`].
pub fn decode_gray(data: &[u8]) -> Option<GrayImage> {
    let img = crate::image_io::decode_gray(data).ok()?;
    if u64::from(img.width()) * u64::from(img.height()) > MAX_SEARCH_PIXELS {
        return None;
    }
    Some(img)
}

/// Image bytes → decode → ArUco detection with a 4x4, a 6x6 and an AprilTag dictionary,
/// corner refinement none, subpix and contour. Every marker must have an id of its dictionary
/// and finite corners, every rejected candidate finite corners.
pub fn image_detect(data: &[u8]) {
    let Some(gray) = decode_gray(data) else {
        return;
    };
    let configs = [
        ("4x4_50", CornerRefine::None),
        ("6x6_250", CornerRefine::Subpix),
        ("apriltag_36h11", CornerRefine::Contour),
    ];
    for (name, refine) in configs {
        let Ok(dict) = Dictionary::predefined(name) else {
            continue;
        };
        let params = DetectorParameters {
            corner_refinement_method: refine,
            ..DetectorParameters::default()
        };
        let Ok(mut detector) = Detector::new(dict.clone(), params) else {
            continue;
        };
        let Ok(found) = detector.detect(&gray) else {
            continue;
        };
        for m in &found.markers {
            assert!(
                (m.id as usize) < dict.len(),
                "{name}: marker id {} outside the dictionary",
                m.id
            );
            assert!(finite(&m.corners), "{name}: marker corners {:?}", m.corners);
        }
        for r in &found.rejected {
            assert!(finite(r), "{name}: rejected corners {r:?}");
        }
    }
}

/// Image bytes → decode → chessboard search for a 4x3, a 7x6 and a 9x6 board, then the
/// calibration refinement of every board found. A board must have all its corners, finite
/// and inside the image; refined corners must stay finite.
pub fn chessboard(data: &[u8]) {
    let Some(gray) = decode_gray(data) else {
        return;
    };
    let (w, h) = (f64::from(gray.width()), f64::from(gray.height()));
    let params = ChessboardParams::default();
    for (cols, rows) in [(4, 3), (7, 6), (9, 6)] {
        let board = BoardSize { cols, rows };
        let Ok(Some(mut corners)) = find_chessboard(&gray, board, &params) else {
            continue;
        };
        assert_eq!(corners.len(), cols * rows, "{cols}x{rows}: corner count");
        for p in &corners {
            assert!(
                p.x.is_finite() && p.y.is_finite(),
                "{cols}x{rows}: corner {p:?}"
            );
            assert!(
                p.x >= -0.5 && p.y >= -0.5 && p.x <= w - 0.5 && p.y <= h - 0.5,
                "{cols}x{rows}: corner {p:?} outside the {w}x{h} image"
            );
        }
        let criteria = SubpixCriteria {
            max_iterations: 30,
            epsilon: 0.001,
        };
        if refine_corners(&gray, &mut corners, 5, criteria).is_ok() {
            for p in &corners {
                assert!(
                    p.x.is_finite() && p.y.is_finite(),
                    "{cols}x{rows}: refined corner {p:?}"
                );
            }
        }
    }
}

/// Text → every calibration reader: the format detection, then the reader it picks (OpenCV
/// YAML, OpenCV XML, ROS YAML, JSON), and the OpenCV YAML reader once more on the text behind
/// an OpenCV `%YAML:1.0` header (any YAML then reaches that reader). An accepted calibration
/// must validate, be of the detected format, and read back the same from the JSON and
/// OpenCV YAML writers; a marker pose with it (both undistortion modes) must be finite or a
/// one-line error of reasonable length (a 1e308 residual once printed as 309 digits).
pub fn calib_files(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let path = Path::new("fuzz.yaml");
    let detected = detect_format(text, path);
    check_calibration(text, path, detected.as_ref().ok().copied());
    if !text.trim_start().starts_with("%YAML") {
        let forced = format!("%YAML:1.0\n---\n{text}");
        check_calibration(&forced, path, Some(CalibFormat::OpenCvYaml));
    }
}

/// One calibration text through [`parse_calibration`] with the checks of [`calib_files`].
fn check_calibration(text: &str, path: &Path, detected: Option<CalibFormat>) {
    let Ok((cal, format)) = parse_calibration(text, path) else {
        return;
    };
    assert!(
        cal.validate().is_ok(),
        "accepted an invalid calibration: {cal:?}"
    );
    assert_eq!(Some(format), detected, "parse and detect_format disagree");
    for writer in [CalibFormat::Json, CalibFormat::OpenCvYaml] {
        let written = format_calibration(&cal, writer);
        match parse_calibration(&written, path) {
            Ok((back, _)) => assert_eq!(
                back.model, cal.model,
                "{writer} round trip changed the model:\n{written}"
            ),
            Err(e) => panic!("{writer} writer output does not read back: {e}\n{written}"),
        }
    }
    let (cx, cy) = (cal.model.intrinsics.cx, cal.model.intrinsics.cy);
    let corners = [(-20.0, -20.0), (20.0, -20.0), (20.0, 20.0), (-20.0, 20.0)]
        .map(|(dx, dy)| Vector2::new(cx + dx, cy + dy));
    for mode in [UndistortMode::OpenCvParity, UndistortMode::accurate()] {
        match solve_square(&cal.model, 0.05, &corners, mode) {
            Ok(pair) => {
                for s in pair.solutions() {
                    assert!(
                        s.rvec.iter().chain(s.tvec.iter()).all(|v| v.is_finite())
                            && s.reprojection_error_px.is_finite(),
                        "{mode:?}: non-finite pose {s:?}"
                    );
                }
            }
            Err(e) => {
                let message = e.to_string();
                assert!(
                    message.len() <= MAX_POSE_ERROR_CHARS && !message.contains('\n'),
                    "{mode:?}: pose error message of {} bytes: {message}",
                    message.len()
                );
            }
        }
    }
}

/// Longest acceptable pose error message, bytes (the longest fixed text is about 150).
const MAX_POSE_ERROR_CHARS: usize = 400;

/// Text → the custom dictionary reader. An accepted dictionary must draw its first and last
/// marker, and a detector built on it must run on the first marker's image.
pub fn dictionary(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(dict) = Dictionary::from_opencv_yaml(text, Path::new("fuzz.yml")) else {
        return;
    };
    assert!(!dict.is_empty(), "accepted a dictionary with no markers");
    let mut first = None;
    for id in [0, dict.len() - 1] {
        match marker_image(&dict, id, 64, 1) {
            Ok(img) => first = first.or(Some(img)),
            Err(e) => panic!("accepted dictionary cannot draw marker {id}: {e}"),
        }
    }
    if let (Some(img), Ok(mut detector)) =
        (first, Detector::new(dict, DetectorParameters::default()))
    {
        let _ = detector.detect(&quiet_zone(&img, 16));
    }
}

/// Text → the detector-parameter reader. Accepted parameters that the detector also accepts
/// must run on a small image of one marker, and every marker found there must be finite.
pub fn detector_params(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(params) = DetectorParameters::from_opencv_yaml(text, Path::new("fuzz.yml")) else {
        return;
    };
    let Ok(dict) = Dictionary::predefined("4x4_50") else {
        return;
    };
    let Ok(mut detector) = Detector::new(dict.clone(), params) else {
        return;
    };
    let Ok(img) = marker_image(dict, 7, 48, 1) else {
        return;
    };
    if let Ok(found) = detector.detect(&quiet_zone(&img, 16)) {
        for m in &found.markers {
            assert!(finite(&m.corners), "marker corners {:?}", m.corners);
        }
    }
}

/// Text → the floor-map reader. An accepted map must validate and read back the same from
/// its JSON.
pub fn floor_map(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(map) = WorldMap::from_json(text) else {
        return;
    };
    assert!(map.validate().is_ok(), "accepted an invalid map: {map:?}");
    let json = match serde_json::to_string(&map) {
        Ok(json) => json,
        Err(e) => panic!("accepted map does not serialize: {e}"),
    };
    match WorldMap::from_json(&json) {
        Ok(back) => assert_eq!(back, map, "map JSON round trip:\n{json}"),
        Err(e) => panic!("map JSON does not read back: {e}\n{json}"),
    }
}

/// Bytes as a client sends them → split into lines as the server does (a line longer than
/// [`DEFAULT_MAX_LINE_BYTES`] is refused unread, non-UTF-8 is refused, the rest trimmed) →
/// the request handler, with no tracker state yet and with a state holding a seen and a
/// stale robot. Every reply must be a JSON object that serializes to one line without NaN.
pub fn server_request(data: &[u8]) {
    let state = fuzz_state();
    for line in data.split(|&b| b == b'\n') {
        if line.len() > DEFAULT_MAX_LINE_BYTES {
            continue;
        }
        let Ok(text) = std::str::from_utf8(line) else {
            continue;
        };
        let text = text.trim();
        if text.is_empty() {
            continue;
        }
        for st in [None, Some(&state)] {
            let reply = handle_request(text, st);
            assert!(reply.is_object(), "reply is not an object: {reply}");
            let out = reply.to_string();
            assert!(!out.contains('\n'), "reply spans lines: {out}");
            assert!(!out.contains("NaN"), "reply has NaN: {out}");
        }
    }
}

/// A tracker state with robot 1 seen (with a covariance and a ground truth) and robot 2
/// stale.
fn fuzz_state() -> State {
    let now = Instant::now();
    let earlier = now.checked_sub(Duration::from_secs(2)).unwrap_or(now);
    let pose = |x, y, yaw| WorldPose {
        x,
        y,
        z: 0.06,
        yaw,
        pitch: 0.0,
        roll: 0.0,
    };
    State {
        seq: 3,
        frame: 7,
        t_s: 0.25,
        captured_at: now,
        latency_ms: 4.0,
        image: None,
        world_visible: true,
        world_jump: Default::default(),
        floor_rejected: Vec::new(),
        robots: vec![
            RobotState {
                id: 1,
                pose: pose(0.3, -0.2, 0.7),
                covariance: Some(nalgebra::Matrix3::from_diagonal_element(1e-6)),
                seen: true,
                last_seen_frame: 7,
                last_seen_at: now,
                age_ms: 0.0,
                stale: false,
                truth: Some(Pose2 {
                    x: 0.31,
                    y: -0.2,
                    yaw: 0.69,
                }),
            },
            RobotState {
                id: 2,
                pose: pose(-0.5, 0.1, -2.0),
                covariance: None,
                seen: false,
                last_seen_frame: 1,
                last_seen_at: earlier,
                age_ms: 2000.0,
                stale: true,
                truth: None,
            },
        ],
        smoothed: false,
        status: Status::Ok,
    }
}

/// True when all four corners are finite.
fn finite(corners: &[Point2<f64>; 4]) -> bool {
    corners.iter().all(|p| p.x.is_finite() && p.y.is_finite())
}

/// `img` on a white margin of `margin` pixels (a printed marker's quiet zone).
fn quiet_zone(img: &GrayImage, margin: u32) -> GrayImage {
    let mut out = GrayImage::from_pixel(
        img.width() + 2 * margin,
        img.height() + 2 * margin,
        image::Luma([255]),
    );
    image::imageops::replace(&mut out, img, i64::from(margin), i64::from(margin));
    out
}
