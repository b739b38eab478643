//! Calibration files against OpenCV's `cv2.FileStorage` (area `files`, fixtures written by
//! `tests/opencv/xc_files.py`) and write → read round trips.
//!
//! There are no tolerances: reading and writing numbers is deterministic, so every value is
//! compared bit for bit (`f64::to_bits`, which also tells -0.0 from 0.0), and the OpenCV text
//! overcam writes is compared byte for byte with the text cv2.FileStorage writes for the same
//! values. Fixture values are Python `repr` strings, parsed here with Rust's correctly rounded
//! `str::parse`, so the fixture's JSON reader plays no part.
//!
//! Directions checked:
//! - OpenCV → overcam: every calibration in the shared data, and 54 YAML and 18 XML files
//!   written by cv2.FileStorage, read to the same f64 values as OpenCV reads;
//! - overcam → OpenCV: files written by `write_calibration(OpenCvYaml)` read by cv2.FileStorage
//!   (run through `.venv/bin/python`) to the same f64 values, and cv2.FileStorage's own output
//!   for those values is byte-identical to ours (except for -0.0, which OpenCV writes as `0.`).
//!
//! The same for `cv::fisheye` calibrations (`fisheye_model: 1`, as OpenCV's calibration
//! tutorial writes them): files written by cv2.FileStorage, one of them an actual
//! `cv2.fisheye.calibrate` result, read as the fisheye model with OpenCV's values, and ours read
//! by cv2.FileStorage. Both directions also project points through the camera read from the
//! file and compare with `cv2.fisheye.projectPoints` (within 1e-6 px, the only tolerance here:
//! the projection's arithmetic, not the file, differs in the last bits), which checks that the
//! four numbers are read as the k1..k4 that cv::fisheye means.
//!
//! The other ways OpenCV users save a calibration, all written by cv2.FileStorage: FileStorage
//! JSON, gzip-compressed YAML/JSON/XML, and the matrices named `K`/`D`, `cameraMatrix`/
//! `distCoeffs` or `camera_matrix`/`dist_coeffs` (one K as float32), read bit-exactly and
//! round-tripped through every format, plain and gzip; our `.yml.gz` read by cv2. ROS files'
//! `projection_matrix` against `cv2.getOptimalNewCameraMatrix(K, D, size, 0)` (what ROS's
//! calibrator writes; relative 1e-12, the same arithmetic), and `rostopic echo` /
//! `ros2 topic echo` output with its `---` separators.

use crate::common;

use nalgebra::Vector2;
use overcam::camera::{
    format_calibration, format_limitation, read_calibration, write_calibration, CalibFileError,
    CalibFormat, Calibration, CameraModel, Distortion, ImageSize, Intrinsics,
};
use proptest::prelude::*;
use serde_json::Value;
use std::path::{Path, PathBuf};

const FORMATS: [CalibFormat; 4] = [
    CalibFormat::OpenCvYaml,
    CalibFormat::RosYaml,
    CalibFormat::Json,
    CalibFormat::Kalibr,
];

/// The largest distance (pixels) between overcam's and cv2.fisheye's projection of a point.
const PROJECTION_TOLERANCE_PX: f64 = 1e-6;

/// A fixture of the `files` area that fixtures generated before the fisheye cases lack:
/// skipped outside CI (with how to regenerate), a failure under CI.
fn area_fixture(name: &str) -> Option<PathBuf> {
    let path = common::opencv_dir("files")?.join(name);
    if path.is_file() {
        return Some(path);
    }
    if common::in_ci() {
        panic!("CI=true and the fixture {} is missing", path.display());
    }
    eprintln!(
        "SKIPPED (not in CI): {} is missing; regenerate it with \
         `.venv/bin/python tests/opencv/crosscheck.py --data ../shared/data --out target/opencv files`",
        path.display()
    );
    None
}

/// Checks that `cal` (a fisheye camera) projects each fixture point (a camera-frame point,
/// `{"point": [x, y, z], "pixel": [u, v]}` with repr strings) where cv2.fisheye.projectPoints
/// put it, and returns how many points were compared. A point beyond the angle where the
/// lens's θ_d(θ) stops rising (a calibrated polynomial can fold past the field its boards
/// covered) is where overcam deliberately differs: OpenCV projects it onto the folded part,
/// overcam reports it outside the field (a non-finite pixel here).
#[track_caller]
fn assert_projects_as_cv2_fisheye(cal: &Calibration, projection: &Value, what: &str) -> usize {
    let entries = projection.as_array().expect("projection is a list");
    let mut compared = 0;
    for e in entries {
        let p = reprs(&e["point"], what);
        let px = reprs(&e["pixel"], what);
        let ours = cal
            .model
            .pixel_from_normalized(Vector2::new(p[0] / p[2], p[1] / p[2]));
        let theta = (p[0].hypot(p[1])).atan2(p[2]);
        if theta > cal.model.distortion.fisheye_max_theta() {
            assert!(!ours.x.is_finite(), "{what}: {p:?} is beyond the field");
            continue;
        }
        compared += 1;
        let d = (ours - Vector2::new(px[0], px[1])).norm();
        assert!(
            d <= PROJECTION_TOLERANCE_PX,
            "{what}: point {p:?} projects to {ours:?} in overcam, {px:?} in cv2.fisheye ({d} px)"
        );
    }
    compared
}

/// A fixture's list of Python repr strings as f64.
fn reprs(v: &Value, what: &str) -> Vec<f64> {
    v.as_array()
        .unwrap_or_else(|| panic!("{what} is not a list"))
        .iter()
        .map(|s| {
            let s = s.as_str().unwrap_or_else(|| panic!("{what}: not a string"));
            s.parse::<f64>()
                .unwrap_or_else(|e| panic!("{what}: bad repr {s:?}: {e}"))
        })
        .collect()
}

fn k_values(cal: &Calibration) -> Vec<f64> {
    let k = cal.model.intrinsics.matrix();
    (0..3)
        .flat_map(|r| (0..3).map(move |c| k[(r, c)]))
        .collect()
}

/// Asserts two value lists are bit-identical, printing both sides on failure.
#[track_caller]
fn assert_bits(ours: &[f64], opencv: &[f64], what: &str) {
    let a: Vec<u64> = ours.iter().map(|x| x.to_bits()).collect();
    let b: Vec<u64> = opencv.iter().map(|x| x.to_bits()).collect();
    assert_eq!(a, b, "{what}: overcam {ours:?} vs OpenCV {opencv:?}");
}

#[cfg_attr(
    any(overcam_missing = "data", overcam_missing = "opencv:files"),
    ignore = "needs the shared photographs (OVERCAM_DATA) and target/opencv/files: bash tests/run.sh"
)]
#[test]
fn every_shared_calibration_loads_as_opencv_reads_it() {
    let (Some(data), Some(fixtures)) = (common::data_dir(), common::opencv_dir("files")) else {
        return;
    };
    let shared = common::read_json(&fixtures.join("shared.json"));
    let entries = shared.as_array().expect("shared.json is a list");
    let (mut calibrations, mut rejected) = (0, 0);
    for e in entries {
        let file = e["file"].as_str().expect("file");
        let path = data.join(file);
        let result = read_calibration(&path);
        if e["calibration"].as_bool() == Some(true) {
            let cal = result.unwrap_or_else(|err| panic!("{file}: {err}"));
            assert_bits(&k_values(&cal), &reprs(&e["camera_matrix"], file), file);
            assert_bits(
                cal.model.distortion.coeffs(),
                &reprs(&e["distortion"], file),
                file,
            );
            let size = e["image_size"].as_array().map(|s| {
                ImageSize::new(s[0].as_u64().unwrap() as u32, s[1].as_u64().unwrap() as u32)
                    .unwrap()
            });
            assert_eq!(cal.image_size, size, "{file}");
            let rms = e["rms"].as_str().map(|s| s.parse::<f64>().unwrap());
            assert_eq!(
                cal.rms_px.map(f64::to_bits),
                rms.map(f64::to_bits),
                "{file}"
            );
            calibrations += 1;
        } else {
            let msg = result
                .err()
                .unwrap_or_else(|| panic!("{file}: not a calibration for OpenCV, but it loaded"))
                .to_string();
            assert!(
                msg.contains(file) && msg.contains("not a camera calibration"),
                "{msg}"
            );
            rejected += 1;
        }
    }
    // The shared data has four calibrations and two other YAML files (ArUco dictionary and
    // detector parameters); a change in the data should be noticed here.
    assert_eq!((calibrations, rejected), (4, 2), "{entries:?}");
}

#[cfg_attr(
    overcam_missing = "data",
    ignore = "needs the shared photographs (OVERCAM_DATA): bash tests/run.sh"
)]
#[test]
fn every_shared_metadata_file_loads_or_is_rejected_by_name() {
    // Without the OpenCV fixtures: calibrations load, everything else (ArUco dictionary,
    // detector parameters, marker layouts, NumPy files) fails with a message naming the file.
    let Some(data) = common::data_dir() else {
        return;
    };
    let mut loaded = Vec::new();
    for set in std::fs::read_dir(&data).unwrap() {
        let set = set.unwrap().path();
        for sub in ["meta", "author_calibration"] {
            let Ok(entries) = std::fs::read_dir(set.join(sub)) else {
                continue;
            };
            for entry in entries {
                let path = entry.unwrap().path();
                if !path.is_file() {
                    continue;
                }
                let name = path.file_name().unwrap().to_string_lossy().to_string();
                match read_calibration(&path) {
                    Ok(_) => loaded.push(name),
                    Err(e) => {
                        let msg = e.to_string();
                        assert!(msg.contains(&path.display().to_string()), "{msg}");
                        let expected = match path.extension().and_then(|e| e.to_str()) {
                            Some("npz" | "npy") => "binary data",
                            _ => "not a camera calibration",
                        };
                        assert!(msg.contains(expected), "{msg}");
                        if name.ends_with(".npy") {
                            assert!(msg.contains("NumPy"), "{msg}");
                        }
                        if name == "tutorial_dict.yml" {
                            assert!(msg.contains("ArUco dictionary"), "{msg}");
                        }
                        if name == "detector_params.yml" {
                            assert!(msg.contains("detector parameter"), "{msg}");
                        }
                    }
                }
            }
        }
    }
    loaded.sort();
    assert_eq!(
        loaded,
        [
            "camera.yaml",
            "camera.yaml",
            "tutorial_camera_charuco.yml",
            "tutorial_camera_params.yml"
        ],
    );
}

#[cfg_attr(
    overcam_missing = "opencv:files",
    ignore = "needs target/opencv/files: bash tests/run.sh"
)]
#[test]
fn files_written_by_opencv_read_bit_exactly() {
    let Some(fixtures) = common::opencv_dir("files") else {
        return;
    };
    let manifest = common::read_json(&fixtures.join("written.json"));
    let entries = manifest.as_array().expect("written.json is a list");
    assert!(entries.len() >= 50, "{} fixtures", entries.len());
    let mut counts = std::collections::BTreeSet::new();
    for e in entries {
        let file = e["file"].as_str().expect("file");
        let cal = read_calibration(&fixtures.join(file)).unwrap_or_else(|err| panic!("{err}"));
        assert_bits(&k_values(&cal), &reprs(&e["camera_matrix"], file), file);
        let d = reprs(&e["distortion"], file);
        assert_bits(cal.model.distortion.coeffs(), &d, file);
        let rms: f64 = e["rms"].as_str().unwrap().parse().unwrap();
        assert_eq!(cal.rms_px.map(f64::to_bits), Some(rms.to_bits()), "{file}");
        let s = &e["image_size"];
        assert_eq!(
            cal.image_size,
            Some(
                ImageSize::new(s[0].as_u64().unwrap() as u32, s[1].as_u64().unwrap() as u32)
                    .unwrap()
            )
        );
        counts.insert((
            d.len(),
            e["column"].as_bool().unwrap(),
            file.ends_with(".xml"),
        ));
    }
    // Every coefficient count as a row and as a column, in YAML and in XML.
    assert_eq!(counts.len(), 20, "{counts:?}");
}

#[cfg_attr(
    overcam_missing = "opencv:files",
    ignore = "needs target/opencv/files: bash tests/run.sh"
)]
#[test]
fn our_opencv_text_is_byte_identical_to_cv2_filestorage() {
    let Some(fixtures) = common::opencv_dir("files") else {
        return;
    };
    let manifest = common::read_json(&fixtures.join("written.json"));
    let mut compared = 0;
    for e in manifest.as_array().expect("list") {
        let file = e["file"].as_str().unwrap();
        if e["column"].as_bool() == Some(true) || file.ends_with(".xml") {
            // overcam writes YAML, with the distortion as a 1xN row as calibrateCamera returns it
            continue;
        }
        let path = fixtures.join(file);
        let opencv_text = std::fs::read_to_string(&path).unwrap();
        let cal = read_calibration(&path).unwrap();
        let ours = format_calibration(&cal, CalibFormat::OpenCvYaml);
        assert_eq!(
            ours,
            opencv_text,
            "{}: overcam's text (left) differs from cv2.FileStorage's (right)",
            path.display()
        );
        compared += 1;
    }
    assert!(compared >= 25, "only {compared} files compared");
}

#[cfg_attr(
    overcam_missing = "opencv:files",
    ignore = "needs target/opencv/files: bash tests/run.sh"
)]
#[test]
fn fisheye_files_written_by_opencv_read_as_fisheye_bit_exactly() {
    let Some(manifest) = area_fixture("fisheye.json") else {
        return;
    };
    let dir = manifest.parent().unwrap();
    let manifest = common::read_json(&manifest);
    let entries = manifest.as_array().expect("fisheye.json is a list");
    let mut kinds = std::collections::BTreeSet::new();
    let mut projected = 0;
    for e in entries {
        let file = e["file"].as_str().expect("file");
        // What cv2.FileStorage read back from the file it wrote: the tutorial's fisheye marker
        // and the 4x1 column of cv2.fisheye.calibrate.
        assert_eq!(e["fisheye_model"], 1, "{file}");
        assert_eq!(e["distortion_shape"], serde_json::json!([4, 1]), "{file}");
        let cal = read_calibration(&dir.join(file)).unwrap_or_else(|err| panic!("{err}"));
        let k = cal
            .model
            .distortion
            .fisheye_coeffs()
            .unwrap_or_else(|| panic!("{file}: read as the standard model"));
        assert_bits(&k_values(&cal), &reprs(&e["camera_matrix"], file), file);
        assert_bits(&k, &reprs(&e["distortion"], file), file);
        let rms: f64 = e["rms"].as_str().unwrap().parse().unwrap();
        assert_eq!(cal.rms_px.map(f64::to_bits), Some(rms.to_bits()), "{file}");
        let s = &e["image_size"];
        assert_eq!(
            cal.image_size,
            Some(
                ImageSize::new(s[0].as_u64().unwrap() as u32, s[1].as_u64().unwrap() as u32)
                    .unwrap()
            ),
            "{file}"
        );
        // The fixture's lenses (like calibrated ones) fold at 65 to 180 degrees: the points up
        // to 65 degrees are always compared.
        let compared = assert_projects_as_cv2_fisheye(&cal, &e["projection"], file);
        assert!(compared >= 6, "{file}: only {compared} points in the field");
        projected += compared;
        kinds.insert((
            e["layout"].as_str().unwrap().to_string(),
            file.ends_with(".xml"),
        ));
    }
    // The tutorial's layout in YAML and XML, and overcam's field order in YAML.
    assert_eq!(kinds.len(), 3, "{kinds:?}");
    assert!(entries.len() >= 20, "{} fixtures", entries.len());
    assert!(projected > 6 * entries.len(), "{projected} points");
}

#[cfg_attr(
    overcam_missing = "opencv:files",
    ignore = "needs target/opencv/files: bash tests/run.sh"
)]
#[test]
fn our_fisheye_opencv_text_is_byte_identical_to_cv2_filestorage() {
    let Some(manifest) = area_fixture("fisheye.json") else {
        return;
    };
    let dir = manifest.parent().unwrap();
    let mut compared = 0;
    for e in common::read_json(&manifest).as_array().expect("list") {
        if e["layout"] != "ours" {
            continue;
        }
        let path = dir.join(e["file"].as_str().unwrap());
        let opencv_text = std::fs::read_to_string(&path).unwrap();
        let cal = read_calibration(&path).unwrap();
        let ours = format_calibration(&cal, CalibFormat::OpenCvYaml);
        assert_eq!(
            ours,
            opencv_text,
            "{}: overcam's text (left) differs from cv2.FileStorage's (right)",
            path.display()
        );
        compared += 1;
    }
    assert!(compared >= 10, "only {compared} files compared");
}

/// Values whose decimal forms are long or awkward: thirds, powers, subnormals, and -0.0 when
/// `negative_zero` (any zero is +0.0 otherwise).
fn nasty_calibration(n: usize, seed: u64, negative_zero: bool) -> Calibration {
    let mut s = seed;
    let mut next = || {
        // splitmix64: a fixed, dependency-free sequence
        s = s.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = s;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    };
    let fx = 500.0 + 3000.0 * next();
    let intrinsics = Intrinsics::new(fx, fx * (1.0 + 0.01 * next()), 1000.0 / 3.0, 719.5, 0.0)
        .expect("valid intrinsics");
    let pool = [
        -1.0 / 3.0,
        2.0f64.powi(-30) / 7.0,
        1e-310,
        -0.0,
        0.1 + 0.2,
        std::f64::consts::PI / 100.0,
        1e-17,
        -123.456e-9,
    ];
    let coeffs: Vec<f64> = (0..n)
        .map(|i| pool[i % pool.len()] * (0.5 + next()) * if i % 3 == 2 { 1.0 } else { -1.0 })
        .collect();
    let coeffs: Vec<f64> = coeffs
        .iter()
        .enumerate()
        .map(|(i, &c)| match (i, negative_zero) {
            (3, true) => -0.0,
            (_, false) if c == 0.0 => 0.0,
            _ => c,
        })
        .collect();
    Calibration {
        model: CameraModel::new(intrinsics, Distortion::from_coeffs(&coeffs).unwrap()).unwrap(),
        image_size: Some(ImageSize::new(1920, 1080).unwrap()),
        rms_px: Some(next()),
        camera_name: Some("overhead cam".to_string()),
    }
}

/// As [`nasty_calibration`] with the fisheye model: the same awkward values as k1..k4 (all
/// below 1 in magnitude, so θ_d rises far beyond 90°).
fn nasty_fisheye(seed: u64, negative_zero: bool) -> Calibration {
    let mut cal = nasty_calibration(4, seed, negative_zero);
    let c = cal.model.distortion.coeffs();
    let k = [c[0], c[1], c[2], c[3]];
    cal.model.distortion = Distortion::fisheye(k).expect("monotonic fisheye coefficients");
    cal
}

fn bits(cal: &Calibration) -> (Vec<u64>, Vec<u64>) {
    (
        k_values(cal).iter().map(|x| x.to_bits()).collect(),
        cal.model
            .distortion
            .coeffs()
            .iter()
            .map(|x| x.to_bits())
            .collect(),
    )
}

/// Writes `cal` in `format` to `path`, reads it back and checks it bit for bit, with its lens
/// model (ROS drops the RMS error; Kalibr the RMS error and the name).
#[track_caller]
fn check_file_round_trip(path: &Path, cal: &Calibration, format: CalibFormat) {
    write_calibration(path, cal, format).unwrap_or_else(|e| panic!("{format}: {e}"));
    let back = read_calibration(path).unwrap_or_else(|e| panic!("{format}: {e}"));
    assert_eq!(
        back.model.distortion.lens(),
        cal.model.distortion.lens(),
        "{format}"
    );
    assert_eq!(
        bits(&back),
        bits(cal),
        "{format}, {:?}",
        cal.model.distortion
    );
    assert_eq!(back.image_size, cal.image_size);
    let (rms, name) = match format {
        CalibFormat::RosYaml => (None, cal.camera_name.clone()),
        CalibFormat::Kalibr => (None, None),
        _ => (cal.rms_px, cal.camera_name.clone()),
    };
    assert_eq!(back.camera_name, name, "{format}");
    assert_eq!(
        back.rms_px.map(f64::to_bits),
        rms.map(f64::to_bits),
        "{format}"
    );
}

#[test]
fn write_then_read_is_bit_exact_for_every_format_and_count() {
    let dir = tempfile::tempdir().unwrap();
    for n in [0, 4, 5, 8, 12, 14] {
        let cal = nasty_calibration(n, n as u64, true);
        for format in FORMATS {
            let path = dir.path().join(format!("cal_{n}_{format:?}.txt"));
            if format == CalibFormat::Kalibr && n > 4 {
                // Kalibr's radtan is k1 k2 p1 p2: a nonzero k3... is refused, not dropped.
                let err = write_calibration(&path, &cal, format).unwrap_err();
                assert!(
                    matches!(err, CalibFileError::NotRepresentable { .. }),
                    "{n}: {err}"
                );
                assert!(!path.exists());
                continue;
            }
            check_file_round_trip(&path, &cal, format);
        }
    }
}

#[test]
fn fisheye_write_then_read_is_bit_exact_in_every_format() {
    let dir = tempfile::tempdir().unwrap();
    for (i, negative_zero) in [false, true].into_iter().enumerate() {
        let cal = nasty_fisheye(100 + i as u64, negative_zero);
        for format in FORMATS {
            let path = dir.path().join(format!("fisheye_{i}_{format:?}.txt"));
            check_file_round_trip(&path, &cal, format);
        }
    }
}

proptest! {
    #![proptest_config(common::test_seed::config(48))]

    /// Fisheye cameras through the files on disk (write_calibration's atomic write, then
    /// read_calibration's detection) in every format, from any f64 bit patterns of k1..k4
    /// scaled below 1.
    #[test]
    fn fisheye_files_round_trip_through_disk(
        k in prop::array::uniform4(common::test_strategies::kb_coefficient(0..40)),
        f in 50.0f64..3000.0,
        c in (0.0f64..4000.0, 0.0f64..3000.0),
    ) {
        let cal = Calibration {
            model: CameraModel::new(
                Intrinsics::new(f, f * 1.001, c.0, c.1, 0.0).unwrap(),
                Distortion::fisheye(k).unwrap(),
            )
            .unwrap(),
            image_size: Some(ImageSize::new(1280, 960).unwrap()),
            rms_px: Some(0.25),
            camera_name: Some("fisheye".into()),
        };
        let dir = tempfile::tempdir().unwrap();
        for format in FORMATS {
            prop_assert_eq!(format_limitation(&cal, format), None);
            check_file_round_trip(&dir.path().join("cal.yaml"), &cal, format);
        }
    }
}

/// Reads each fisheye file with cv2.FileStorage as OpenCV's calibration tutorial reads its
/// output (fisheye_model, then the 4x1 distortion) and prints, per file, the values (repr
/// strings), the text cv2.FileStorage writes for those values in overcam's field order, and
/// cv2.fisheye.projectPoints of fixed camera-frame points (0 to 85 degrees off the axis)
/// through the camera read.
const CV2_READ_FISHEYE_SCRIPT: &str = r#"
import json, sys
import cv2
import numpy as np
pts = []
for t, a in [(0, 0.0), (10, 0.5), (30, 1.5), (45, 2.5), (60, 3.5), (75, 4.5), (85, 5.5)]:
    t = np.radians(t)
    pts.append([np.sin(t) * np.cos(a), np.sin(t) * np.sin(a), np.cos(t)])
pts = np.array(pts).reshape(-1, 1, 3)
out = []
for p in sys.argv[1:]:
    fs = cv2.FileStorage(p, cv2.FILE_STORAGE_READ)
    fisheye = int(fs.getNode("fisheye_model").real())
    k = fs.getNode("camera_matrix").mat()
    d = fs.getNode("distortion_coefficients").mat()
    w = int(fs.getNode("image_width").real())
    h = int(fs.getNode("image_height").real())
    rms = fs.getNode("avg_reprojection_error").real()
    fs.release()
    img, _ = cv2.fisheye.projectPoints(pts, np.zeros(3), np.zeros(3), k, d)
    ws = cv2.FileStorage(".yml", cv2.FILE_STORAGE_WRITE | cv2.FILE_STORAGE_MEMORY)
    ws.write("image_width", w)
    ws.write("image_height", h)
    ws.write("fisheye_model", fisheye)
    ws.write("camera_matrix", k)
    ws.write("distortion_coefficients", d)
    ws.write("avg_reprojection_error", rms)
    out.append({"fisheye_model": fisheye,
                "camera_matrix": [repr(float(x)) for x in k.ravel()],
                "distortion": [repr(float(x)) for x in d.ravel()],
                "shape": list(d.shape), "size": [w, h], "rms": repr(rms),
                "projection": [{"point": [repr(float(x)) for x in a.ravel()],
                                "pixel": [repr(float(x)) for x in b.ravel()]}
                               for a, b in zip(pts, img)],
                "text": ws.releaseAndGetString()})
print(json.dumps(out))
"#;

/// Reads each file with cv2.FileStorage and prints, per file, the values (repr strings) and
/// the text cv2.FileStorage writes for those same values in overcam's field order.
const CV2_READ_SCRIPT: &str = r#"
import json, sys
import cv2
out = []
for p in sys.argv[1:]:
    fs = cv2.FileStorage(p, cv2.FILE_STORAGE_READ)
    k = fs.getNode("camera_matrix").mat()
    d = fs.getNode("distortion_coefficients").mat()
    w = int(fs.getNode("image_width").real())
    h = int(fs.getNode("image_height").real())
    rms = fs.getNode("avg_reprojection_error").real()
    fs.release()
    ws = cv2.FileStorage(".yml", cv2.FILE_STORAGE_WRITE | cv2.FILE_STORAGE_MEMORY)
    ws.write("image_width", w)
    ws.write("image_height", h)
    ws.write("camera_matrix", k)
    ws.write("distortion_coefficients", d)
    ws.write("avg_reprojection_error", rms)
    out.append({"camera_matrix": [repr(float(x)) for x in k.ravel()],
                "distortion": [repr(float(x)) for x in d.ravel()],
                "shape": list(d.shape), "size": [w, h], "rms": repr(rms),
                "text": ws.releaseAndGetString()})
print(json.dumps(out))
"#;

#[cfg_attr(
    overcam_missing = "venv",
    ignore = "needs .venv with OpenCV: bash tests/run.sh"
)]
#[test]
fn cv2_filestorage_reads_our_files_bit_exactly() {
    let Some(python) = common::venv_python() else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let mut cals = Vec::new();
    let mut paths = Vec::new();
    for (i, n) in [4, 5, 8, 12, 14].iter().cycle().take(20).enumerate() {
        let mut cal = nasty_calibration(*n, 1000 + i as u64, i % 2 == 0);
        cal.camera_name = None; // not an OpenCV field: keep the text comparable
        let path = dir.path().join(format!("ours_{i:02}.yml"));
        write_calibration(&path, &cal, CalibFormat::OpenCvYaml).unwrap();
        cals.push(cal);
        paths.push(path);
    }
    let output = std::process::Command::new(&python)
        .arg("-c")
        .arg(CV2_READ_SCRIPT)
        .args(&paths)
        .output()
        .expect("running python");
    assert!(
        output.status.success(),
        "cv2 script failed: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    let results: Value = serde_json::from_slice(&output.stdout).expect("JSON from the script");
    let results = results.as_array().expect("a list");
    assert_eq!(results.len(), cals.len());
    let mut identical = 0;
    for ((cal, path), r) in cals.iter().zip(&paths).zip(results) {
        let what = path.display().to_string();
        assert_bits(&k_values(cal), &reprs(&r["camera_matrix"], &what), &what);
        assert_bits(
            cal.model.distortion.coeffs(),
            &reprs(&r["distortion"], &what),
            &what,
        );
        let rms: f64 = r["rms"].as_str().unwrap().parse().unwrap();
        assert_eq!(Some(rms.to_bits()), cal.rms_px.map(f64::to_bits), "{what}");
        assert_eq!(r["size"], serde_json::json!([1920, 1080]));
        let ours = std::fs::read_to_string(path).unwrap();
        let theirs = r["text"].as_str().unwrap();
        if cal
            .model
            .distortion
            .coeffs()
            .iter()
            .any(|c| *c == 0.0 && c.is_sign_negative())
        {
            // OpenCV writes -0.0 as "0." (losing the sign); overcam writes "-0.".
            assert_eq!(
                ours.replace("-0.,", "0.,").replace("-0. ]", "0. ]"),
                theirs,
                "{what}"
            );
        } else {
            assert_eq!(
                ours, theirs,
                "{what}: overcam (left) vs cv2.FileStorage (right)"
            );
            identical += 1;
        }
    }
    // Half the files have no -0.0 and must match cv2.FileStorage's text exactly.
    assert_eq!(identical, cals.len() / 2);
}

#[cfg_attr(
    overcam_missing = "venv",
    ignore = "needs .venv with OpenCV: bash tests/run.sh"
)]
#[test]
fn cv2_reads_our_fisheye_files_as_the_tutorial_reads_its_own() {
    let Some(python) = common::venv_python() else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let mut cals = Vec::new();
    let mut paths = Vec::new();
    for i in 0..8 {
        let mut cal = nasty_fisheye(2000 + i as u64, i % 2 == 0);
        cal.camera_name = None; // not an OpenCV field: keep the text comparable
        let path = dir.path().join(format!("fisheye_{i:02}.yml"));
        write_calibration(&path, &cal, CalibFormat::OpenCvYaml).unwrap();
        cals.push(cal);
        paths.push(path);
    }
    let output = std::process::Command::new(&python)
        .arg("-c")
        .arg(CV2_READ_FISHEYE_SCRIPT)
        .args(&paths)
        .output()
        .expect("running python");
    assert!(
        output.status.success(),
        "cv2 script failed: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    let results: Value = serde_json::from_slice(&output.stdout).expect("JSON from the script");
    let results = results.as_array().expect("a list");
    assert_eq!(results.len(), cals.len());
    let mut identical = 0;
    for ((cal, path), r) in cals.iter().zip(&paths).zip(results) {
        let what = path.display().to_string();
        assert_eq!(r["fisheye_model"], 1, "{what}");
        assert_eq!(r["shape"], serde_json::json!([4, 1]), "{what}");
        assert_bits(&k_values(cal), &reprs(&r["camera_matrix"], &what), &what);
        assert_bits(
            &cal.model.distortion.fisheye_coeffs().unwrap(),
            &reprs(&r["distortion"], &what),
            &what,
        );
        let rms: f64 = r["rms"].as_str().unwrap().parse().unwrap();
        assert_eq!(Some(rms.to_bits()), cal.rms_px.map(f64::to_bits), "{what}");
        assert_eq!(r["size"], serde_json::json!([1920, 1080]));
        assert_projects_as_cv2_fisheye(cal, &r["projection"], &what);
        let ours = std::fs::read_to_string(path).unwrap();
        let theirs = r["text"].as_str().unwrap();
        if cal
            .model
            .distortion
            .coeffs()
            .iter()
            .any(|c| *c == 0.0 && c.is_sign_negative())
        {
            // OpenCV writes -0.0 as "0." (losing the sign); overcam writes "-0.".
            assert_eq!(
                ours.replace("-0.,", "0.,").replace("-0. ]", "0. ]"),
                theirs,
                "{what}"
            );
        } else {
            assert_eq!(
                ours, theirs,
                "{what}: overcam (left) vs cv2.FileStorage (right)"
            );
            identical += 1;
        }
    }
    assert_eq!(identical, cals.len() / 2);
}

/// The camera matrix values of a ROS file's `projection_matrix` (12 values, row-major), read
/// from the text as YAML.
fn ros_projection_of(text: &str) -> Vec<f64> {
    let lines: Vec<&str> = text.lines().collect();
    let at = lines
        .iter()
        .position(|l| *l == "projection_matrix:")
        .expect("a projection_matrix");
    let data = lines[at + 3]
        .strip_prefix("  data: [")
        .and_then(|l| l.strip_suffix(']'))
        .unwrap_or_else(|| panic!("data line: {}", lines[at + 3]));
    data.split(", ").map(|v| v.parse().unwrap()).collect()
}

/// `getOptimalNewCameraMatrix` entries, relative: the blend of parity-undistorted border
/// points is the same arithmetic as OpenCV's, so only ulps may differ (as in
/// `tests/opencv_undistort_points.rs`).
const NEW_CAMERA_REL_TOL: f64 = 1e-12;

#[cfg_attr(
    overcam_missing = "opencv:files",
    ignore = "needs target/opencv/files: bash tests/run.sh"
)]
#[test]
fn ros_projection_matrix_is_what_ros_calibrator_writes() {
    let Some(path) = area_fixture("ros_projection.json") else {
        return;
    };
    let cases = common::read_json(&path);
    let cases = cases.as_array().expect("a list");
    assert!(cases.len() >= 40, "{} cases", cases.len());
    let (mut worst, mut degenerate) = (0.0f64, 0usize);
    for (i, case) in cases.iter().enumerate() {
        let what = format!("ros_projection case {i}");
        let k = reprs(&case["camera_matrix"], &what);
        let d = reprs(&case["distortion"], &what);
        let size = ImageSize::new(
            case["image_size"][0].as_u64().unwrap() as u32,
            case["image_size"][1].as_u64().unwrap() as u32,
        )
        .unwrap();
        let intrinsics = Intrinsics::new(k[0], k[4], k[2], k[5], k[1]).unwrap();
        let model = CameraModel::new(intrinsics, Distortion::from_coeffs(&d).unwrap()).unwrap();
        let mut cal = Calibration::new(model);
        cal.image_size = Some(size);
        let text = format_calibration(&cal, CalibFormat::RosYaml);
        let p = ros_projection_of(&text);
        let opencv = reprs(&case["new_camera_matrix"], &what);
        if !(opencv.iter().all(|v| v.is_finite()) && opencv[0] > 0.0 && opencv[4] > 0.0) {
            // A distortion that folds inside the image: OpenCV's matrix is degenerate (what
            // ROS would write is unusable), overcam writes the unrectified [K | 0].
            let expect: Vec<f64> = (0..3)
                .flat_map(|r| [k[3 * r], k[3 * r + 1], k[3 * r + 2], 0.0])
                .collect();
            assert_eq!(p, expect, "{what}: OpenCV degenerate {opencv:?}");
            degenerate += 1;
            continue;
        }
        for r in 0..3 {
            for c in 0..3 {
                let (ours, theirs) = (p[4 * r + c], opencv[3 * r + c]);
                let rel = (ours - theirs).abs() / theirs.abs().max(1.0);
                assert!(
                    rel <= NEW_CAMERA_REL_TOL,
                    "{what}: P[{r}][{c}] = {ours}, cv2.getOptimalNewCameraMatrix {theirs}\n{text}"
                );
                worst = worst.max(rel);
            }
            assert_eq!(p[4 * r + 3].to_bits(), 0.0f64.to_bits(), "{what}: Tx/Ty");
        }
        // The camera itself (K and D) reads back unchanged: P is not read.
        let (back, _) = overcam::camera::parse_calibration(&text, Path::new("ros.yaml")).unwrap();
        assert_eq!(bits(&back), bits(&cal), "{what}");
    }
    assert!(
        degenerate <= cases.len() / 4,
        "{degenerate} degenerate cases"
    );
    println!(
        "ros projection: {} cameras match cv2.getOptimalNewCameraMatrix(alpha 0), worst \
         relative difference {worst:e}; {degenerate} degenerate in OpenCV written as [K | 0]",
        cases.len() - degenerate
    );

    // Without an image size there is no new camera matrix: the unrectified [K | 0]. For a
    // fisheye camera ROS's calibrator writes K with fx, fy divided by 1 + alpha: K at alpha 0.
    let mut plain = nasty_calibration(5, 7, false);
    plain.image_size = None;
    let fisheye = nasty_fisheye(8, false);
    assert!(fisheye.image_size.is_some());
    for cal in [&plain, &fisheye] {
        let p = ros_projection_of(&format_calibration(cal, CalibFormat::RosYaml));
        let k = k_values(cal);
        let expect: Vec<f64> = (0..3)
            .flat_map(|r| [k[3 * r], k[3 * r + 1], k[3 * r + 2], 0.0])
            .collect();
        assert_eq!(p, expect, "{:?}", cal.model.distortion.lens());
    }
}

#[cfg_attr(
    overcam_missing = "opencv:files",
    ignore = "needs target/opencv/files: bash tests/run.sh"
)]
#[test]
fn opencv_json_gzip_and_other_names_written_by_cv2_read_bit_exactly() {
    let (Some(manifest), Some(fixtures)) =
        (area_fixture("variants.json"), common::opencv_dir("files"))
    else {
        return;
    };
    let manifest = common::read_json(&manifest);
    let entries = manifest.as_array().expect("a list");
    assert!(entries.len() >= 50, "{} fixtures", entries.len());
    let dir = tempfile::tempdir().unwrap();
    let (mut json, mut gz, mut named, mut float32) = (0, 0, 0, 0);
    for (i, e) in entries.iter().enumerate() {
        let file = e["file"].as_str().unwrap();
        let cal = read_calibration(&fixtures.join(file)).unwrap_or_else(|err| panic!("{err}"));
        assert_bits(&k_values(&cal), &reprs(&e["camera_matrix"], file), file);
        assert_bits(
            cal.model.distortion.coeffs(),
            &reprs(&e["distortion"], file),
            file,
        );
        let lens = if e["fisheye"].as_bool().unwrap() {
            overcam::camera::LensModel::Fisheye
        } else {
            overcam::camera::LensModel::Standard
        };
        assert_eq!(cal.model.distortion.lens(), lens, "{file}");
        let size = &e["image_size"];
        assert_eq!(
            cal.image_size,
            Some(
                ImageSize::new(
                    size[0].as_u64().unwrap() as u32,
                    size[1].as_u64().unwrap() as u32
                )
                .unwrap()
            ),
            "{file}"
        );
        let rms: f64 = e["rms"].as_str().unwrap().parse().unwrap();
        assert_eq!(cal.rms_px.map(f64::to_bits), Some(rms.to_bits()), "{file}");
        json += usize::from(file.ends_with(".json"));
        gz += usize::from(file.ends_with(".gz"));
        named +=
            usize::from(e["k_name"] != "camera_matrix" || e["d_name"] != "distortion_coefficients");
        float32 += usize::from(e["camera_matrix_dtype"] == "float32");
        // Round trip through every format, plain and gzip-compressed.
        for format in FORMATS {
            if format_limitation(&cal, format).is_some() {
                continue;
            }
            for ext in ["txt", "txt.gz"] {
                check_file_round_trip(&dir.path().join(format!("rt_{i}.{ext}")), &cal, format);
            }
        }
    }
    assert!(
        json >= 20 && gz >= 15 && named >= 20 && float32 == 2,
        "{json} {gz} {named} {float32}"
    );
}

#[cfg_attr(
    overcam_missing = "venv",
    ignore = "needs .venv with OpenCV: bash tests/run.sh"
)]
#[test]
fn cv2_filestorage_reads_our_gzip_files() {
    let Some(python) = common::venv_python() else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let mut cals = Vec::new();
    let mut paths = Vec::new();
    for (i, n) in [4, 5, 8, 14].iter().enumerate() {
        let mut cal = nasty_calibration(*n, 3000 + i as u64, false);
        cal.camera_name = None;
        let path = dir.path().join(format!("ours_{i:02}.yml.gz"));
        write_calibration(&path, &cal, CalibFormat::OpenCvYaml).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(&bytes[..2], &[0x1f, 0x8b], "gzip magic");
        cals.push(cal);
        paths.push(path);
    }
    let output = std::process::Command::new(&python)
        .arg("-c")
        .arg(CV2_READ_SCRIPT)
        .args(&paths)
        .output()
        .expect("running python");
    assert!(
        output.status.success(),
        "cv2 script failed: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    let results: Value = serde_json::from_slice(&output.stdout).expect("JSON from the script");
    let results = results.as_array().expect("a list");
    assert_eq!(results.len(), cals.len());
    for ((cal, path), r) in cals.iter().zip(&paths).zip(results) {
        let what = path.display().to_string();
        assert_bits(&k_values(cal), &reprs(&r["camera_matrix"], &what), &what);
        assert_bits(
            cal.model.distortion.coeffs(),
            &reprs(&r["distortion"], &what),
            &what,
        );
        // What cv2 writes for the values is our text, decompressed.
        let ours = format_calibration(cal, CalibFormat::OpenCvYaml);
        assert_eq!(ours, r["text"].as_str().unwrap(), "{what}");
    }
}

/// One `sensor_msgs/msg/CameraInfo` message as `ros2 topic echo /camera_info` prints it.
///
/// Where the shape comes from: ros2cli's `ros2topic/verb/echo.py` prints, for each message,
/// `message_to_yaml(msg, ...) + '---'`; rosidl_runtime_py's `message_to_yaml`
/// (`convert.py`) is `yaml.dump(message_to_ordereddict(msg), allow_unicode=True,
/// width=sys.maxsize, default_flow_style=False)`, the fields in the order of
/// `sensor_msgs/msg/CameraInfo.msg` (header, height, width, distortion_model, d, k, r, p,
/// binning_x, binning_y, roi), arrays as PyYAML's indentless block lists and floats as
/// Python's `repr`. The values are the EuRoC MAV `cam0` calibration (752x480, plumb_bob), as a
/// driver publishing it would send them.
fn ros2_echo_message(sec: u64, k0: &str) -> String {
    format!(
        "header:
  stamp:
    sec: {sec}
    nanosec: 763555527
  frame_id: cam0
height: 480
width: 752
distortion_model: plumb_bob
d:
- -0.28340811
- 0.07395907
- 0.00019359
- 1.76187114e-05
- 0.0
k:
- {k0}
- 0.0
- 367.215
- 0.0
- 457.296
- 248.375
- 0.0
- 0.0
- 1.0
r:
- 1.0
- 0.0
- 0.0
- 0.0
- 1.0
- 0.0
- 0.0
- 0.0
- 1.0
p:
- 381.3415
- 0.0
- 370.8624
- 0.0
- 0.0
- 397.3951
- 247.7802
- 0.0
- 0.0
- 0.0
- 1.0
- 0.0
binning_x: 0
binning_y: 0
roi:
  x_offset: 0
  y_offset: 0
  height: 0
  width: 0
  do_rectify: false
---
"
    )
}

/// The EuRoC `cam0` camera the echo messages carry.
fn euroc_cam0(fx: f64) -> (Vec<u64>, Vec<u64>) {
    let k = [fx, 0.0, 367.215, 0.0, 457.296, 248.375, 0.0, 0.0, 1.0];
    let d = [-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05, 0.0];
    (
        k.iter().map(|v: &f64| v.to_bits()).collect(),
        d.iter().map(|v: &f64| v.to_bits()).collect(),
    )
}

#[test]
fn ros_topic_echo_output_reads_as_the_camera_it_carries() {
    let dir = tempfile::tempdir().unwrap();
    let read = |name: &str, text: &str| {
        let path = dir.path().join(name);
        std::fs::write(&path, text).unwrap();
        read_calibration(&path)
    };
    let size = Some(ImageSize::new(752, 480).unwrap());

    // `ros2 topic echo --once /camera_info > cam.yaml`: one message and its `---`.
    let once = ros2_echo_message(1403636579, "458.654");
    let cal = read("once.yaml", &once).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(bits(&cal), euroc_cam0(458.654));
    assert_eq!(cal.image_size, size);
    // A leading `---` too.
    let cal = read("lead.yaml", &format!("---\n{once}")).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(bits(&cal), euroc_cam0(458.654));

    // Without --once, until Ctrl-C: the same camera in every message (stamps differ).
    let stream: String = (0..5)
        .map(|i| ros2_echo_message(1403636579 + i, "458.654"))
        .collect();
    let cal = read("stream.yaml", &stream).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(bits(&cal), euroc_cam0(458.654));

    // Messages that disagree: refused, naming the count and the first that differs.
    let changed = format!(
        "{}{}{}",
        ros2_echo_message(1, "458.654"),
        ros2_echo_message(2, "458.654"),
        ros2_echo_message(3, "460.0")
    );
    let err = read("changed.yaml", &changed).unwrap_err().to_string();
    assert!(err.contains("changed.yaml: 3 YAML documents"), "{err}");
    assert!(
        err.contains("document 3 is a different calibration"),
        "{err}"
    );
    assert!(err.contains("ros2 topic echo --once"), "{err}");
    // A later message that is not a camera at all: named as well.
    let broken = format!("{once}{}", once.replace("k:\n", "kk:\n"));
    let err = read("broken.yaml", &broken).unwrap_err().to_string();
    assert!(err.contains("document 2 cannot be read"), "{err}");
    assert!(!err.contains("from_str"), "{err}");

    // `ros2 topic echo --flow-style`: the same message on one line.
    let flow = "{header: {stamp: {sec: 1403636579, nanosec: 763555527}, frame_id: cam0}, \
                height: 480, width: 752, distortion_model: plumb_bob, d: [-0.28340811, \
                0.07395907, 0.00019359, 1.76187114e-05, 0.0], k: [458.654, 0.0, 367.215, 0.0, \
                457.296, 248.375, 0.0, 0.0, 1.0], r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, \
                1.0], p: [381.3415, 0.0, 370.8624, 0.0, 0.0, 397.3951, 247.7802, 0.0, 0.0, 0.0, \
                1.0, 0.0], binning_x: 0, binning_y: 0, roi: {x_offset: 0, y_offset: 0, height: \
                0, width: 0, do_rectify: false}}\n---\n";
    let cal = read("flow.yaml", flow).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(bits(&cal), euroc_cam0(458.654));

    // ROS 1 `rostopic echo -n 1 /camera_info`: genpy's text (`K`/`D`, `seq`, quoted strings,
    // "key: " before a nested map).
    let ros1 = "header: \n  seq: 42\n  stamp: \n    secs: 1403636579\n    nsecs: 763555527\n  \
                frame_id: \"cam0\"\nheight: 480\nwidth: 752\ndistortion_model: \"plumb_bob\"\n\
                D: [-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05, 0.0]\n\
                K: [458.654, 0.0, 367.215, 0.0, 457.296, 248.375, 0.0, 0.0, 1.0]\n\
                R: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]\n\
                P: [381.3415, 0.0, 370.8624, 0.0, 0.0, 397.3951, 247.7802, 0.0, 0.0, 0.0, 1.0, 0.0]\n\
                binning_x: 0\nbinning_y: 0\nroi: \n  x_offset: 0\n  y_offset: 0\n  height: 0\n  \
                width: 0\n  do_rectify: False\n---\n";
    let cal = read("ros1.yaml", ros1).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(bits(&cal), euroc_cam0(458.654));
    assert_eq!(cal.image_size, size);

    // A fisheye camera_info (`equidistant`, k1..k4).
    let fisheye = once
        .replace(
            "distortion_model: plumb_bob",
            "distortion_model: equidistant",
        )
        .replace("- 1.76187114e-05\n- 0.0\nk:", "- 1.76187114e-05\nk:");
    let cal = read("fisheye.yaml", &fisheye).unwrap_or_else(|e| panic!("{e}"));
    assert!(cal.model.distortion.is_fisheye());
}
