//! `overcam calibrate` end to end on the shared photo set `opencv-samples-left` (9x6 inner
//! corners): the summary JSON, the written OpenCV YAML file, per-photo rejections (an
//! unreadable file, a photo of another size, a wrong board size), `--check` on the same
//! photos, and the usage errors.
//!
//! Tolerances: [`FOCAL_REL`]: fx, fy within 0.5 % of `cv2.calibrateCamera` on OpenCV's own
//! corners (fixture `calibrate`; the detectors differ, the corners agree to a few hundredths
//! of a pixel); [`RMS_MAX_PX`]: the RMS below 0.5 px (OpenCV: 0.41 px).

mod common;

use overcam::camera::read_calibration;
use serde_json::Value;
use std::path::Path;
use std::process::Command;

/// Relative bound on fx, fy against OpenCV.
const FOCAL_REL: f64 = 0.005;
/// Largest acceptable RMS on this set, pixels.
const RMS_MAX_PX: f64 = 0.5;

fn overcam(args: &[&std::ffi::OsStr], cwd: &Path) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_overcam"))
        .args(args)
        .current_dir(cwd)
        .output()
        .expect("run overcam")
}

fn json_of(out: &std::process::Output) -> Value {
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "stdout is not JSON ({e}):\n{}\nstderr:\n{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        )
    })
}

/// A temporary folder with the set's photos (symlinked), an unreadable file and a photo of
/// another size.
fn photo_folder(set: &Path) -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    let photos = dir.path().join("photos");
    std::fs::create_dir(&photos).unwrap();
    for e in std::fs::read_dir(set).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "jpg") {
            std::os::unix::fs::symlink(&p, photos.join(p.file_name().unwrap())).unwrap();
        }
    }
    std::fs::write(photos.join("zz_junk.png"), b"not an image").unwrap();
    let small = image::open(set.join("left01.jpg")).unwrap().to_luma8();
    let small = image::imageops::resize(&small, 320, 240, image::imageops::FilterType::Triangle);
    small.save(photos.join("zz_small.png")).unwrap();
    dir
}

fn reason_of<'a>(summary: &'a Value, name: &str) -> &'a str {
    summary["rejected"]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["image"].as_str().unwrap().ends_with(name))
        .unwrap_or_else(|| panic!("{name} not rejected: {summary}"))["reason"]
        .as_str()
        .unwrap()
}

#[test]
fn calibrates_opencv_samples_left_and_rechecks_it() {
    let Some(data) = common::data_dir() else {
        return;
    };
    let set = data.join("opencv-samples-left");
    let dir = photo_folder(&set);
    let out = overcam(
        &[
            "calibrate".as_ref(),
            "--board".as_ref(),
            "9x6".as_ref(),
            "--square".as_ref(),
            "0.025".as_ref(),
            "photos".as_ref(),
        ],
        dir.path(),
    );
    let summary = json_of(&out);
    assert!(
        out.status.success(),
        "{summary}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    println!("{summary}");
    assert_eq!(summary["views_total"], 15);
    assert!(reason_of(&summary, "zz_junk.png").starts_with("unreadable"));
    assert!(reason_of(&summary, "zz_small.png").contains("differs from 640x480"));
    let used = summary["views_used"].as_u64().unwrap();
    assert!(used >= 12, "only {used} views used: {summary}");
    assert_eq!(
        summary["per_view_rms"].as_array().unwrap().len() as u64,
        used
    );
    assert_eq!(summary["image_size"], serde_json::json!([640, 480]));
    let rms = summary["rms"].as_f64().unwrap();
    assert!(rms < RMS_MAX_PX, "rms {rms}");
    let k = &summary["camera_matrix"];
    let (fx, fy) = (k[0][0].as_f64().unwrap(), k[1][1].as_f64().unwrap());
    if let Some(cv) = common::opencv_dir("calibrate") {
        let o = common::read_json(&cv.join("opencv-samples-left.json"));
        let ck = &o["opencv"]["default"]["camera_matrix"];
        let (cfx, cfy) = (ck[0][0].as_f64().unwrap(), ck[1][1].as_f64().unwrap());
        println!("fx {fx} fy {fy} vs OpenCV {cfx} {cfy}");
        assert!(
            (fx - cfx).abs() / cfx < FOCAL_REL,
            "fx {fx} vs OpenCV {cfx}"
        );
        assert!(
            (fy - cfy).abs() / cfy < FOCAL_REL,
            "fy {fy} vs OpenCV {cfy}"
        );
    }
    // The file: calib/<folder name>.yaml, OpenCV YAML, same numbers.
    let file = dir.path().join("calib/photos.yaml");
    assert_eq!(summary["file"], "calib/photos.yaml");
    let cal = read_calibration(&file).unwrap();
    assert_eq!(cal.model.intrinsics.fx, fx);
    assert_eq!(cal.rms_px, Some(rms));

    // Re-checked on its own photos: no drift.
    let out = overcam(
        &[
            "calibrate".as_ref(),
            "--board".as_ref(),
            "9x6".as_ref(),
            "--check".as_ref(),
            file.as_os_str(),
            "photos".as_ref(),
        ],
        dir.path(),
    );
    let check = json_of(&out);
    assert!(out.status.success(), "{check}");
    assert_eq!(check["verdict"], "ok", "{check}");
    assert!(check["rms"].as_f64().unwrap() <= rms * 1.05, "{check}");
}

#[test]
fn a_board_larger_than_the_printed_one_rejects_every_photo_with_a_reason() {
    let Some(data) = common::data_dir() else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let set = data.join("opencv-samples-left");
    let out = overcam(
        &[
            "calibrate".as_ref(),
            "--board".as_ref(),
            "12x10".as_ref(),
            "--square".as_ref(),
            "0.025".as_ref(),
            set.as_os_str(),
        ],
        dir.path(),
    );
    let summary = json_of(&out);
    assert_eq!(out.status.code(), Some(2), "{summary}");
    assert!(
        summary["error"].as_str().unwrap().contains("at least 3"),
        "{summary}"
    );
    let rejected = summary["rejected"].as_array().unwrap();
    assert_eq!(rejected.len(), 13);
    assert!(
        rejected
            .iter()
            .all(|r| r["reason"] == "board 12x10 not found"),
        "{summary}"
    );
    assert!(!dir.path().join("calib").exists());
}

#[test]
fn usage_errors_are_clear() {
    let dir = tempfile::tempdir().unwrap();
    let out = overcam(
        &[
            "calibrate".as_ref(),
            "--board".as_ref(),
            "9by6".as_ref(),
            "--square".as_ref(),
            "0.025".as_ref(),
            "x.png".as_ref(),
        ],
        dir.path(),
    );
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("COLSxROWS"));
    let out = overcam(
        &[
            "calibrate".as_ref(),
            "--board".as_ref(),
            "9x6".as_ref(),
            "x.png".as_ref(),
        ],
        dir.path(),
    );
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--square"));
}

#[cfg(not(feature = "camera"))]
#[test]
fn camera_capture_without_the_feature_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let out = overcam(
        &[
            "calibrate".as_ref(),
            "--board".as_ref(),
            "9x6".as_ref(),
            "--square".as_ref(),
            "0.025".as_ref(),
            "--camera".as_ref(),
            "0".as_ref(),
            "--frames".as_ref(),
            "10".as_ref(),
        ],
        dir.path(),
    );
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("`camera` feature"));
}
