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

mod common;

use overcam::camera::{
    format_calibration, read_calibration, write_calibration, CalibFormat, Calibration, CameraModel,
    Distortion, ImageSize, Intrinsics,
};
use serde_json::Value;
use std::path::{Path, PathBuf};

const FORMATS: [CalibFormat; 3] = [
    CalibFormat::OpenCvYaml,
    CalibFormat::RosYaml,
    CalibFormat::Json,
];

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

#[test]
fn write_then_read_is_bit_exact_for_every_format_and_count() {
    let dir = tempfile::tempdir().unwrap();
    for n in [0, 4, 5, 8, 12, 14] {
        let cal = nasty_calibration(n, n as u64, true);
        for format in FORMATS {
            let path = dir.path().join(format!("cal_{n}_{format:?}.txt"));
            write_calibration(&path, &cal, format).unwrap();
            let back = read_calibration(&path).unwrap_or_else(|e| panic!("{format}: {e}"));
            assert_eq!(bits(&back), bits(&cal), "{format}, {n} coefficients");
            assert_eq!(back.image_size, cal.image_size);
            assert_eq!(back.camera_name, cal.camera_name, "{format}");
            let rms = if format == CalibFormat::RosYaml {
                None
            } else {
                cal.rms_px
            };
            assert_eq!(
                back.rms_px.map(f64::to_bits),
                rms.map(f64::to_bits),
                "{format}"
            );
        }
    }
}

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

fn python() -> Option<PathBuf> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join(".venv/bin/python");
    if p.is_file() {
        return Some(p);
    }
    if common::in_ci() {
        panic!(
            "CI=true and {} is missing: the cv2 cross-check may not be skipped",
            p.display()
        );
    }
    eprintln!("SKIPPED (not in CI): {} is missing", p.display());
    None
}

#[test]
fn cv2_filestorage_reads_our_files_bit_exactly() {
    let Some(python) = python() else { return };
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
