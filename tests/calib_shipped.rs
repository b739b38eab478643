//! The calibrations shipped in `calib/` (computed by `overcam calibrate` from the shared
//! chessboard sets, see `calib/README.md`) against `cv2.calibrateCamera` on the same photos
//! (fixture `tests/opencv/xc_calibrate.py`, OpenCV's own corners): a stale or wrong file fails.
//!
//! Tolerances:
//! - `INTRINSICS_REL` = 0.5 %: fx, fy, cx, cy (issue 5's bound for overcam against OpenCV; our
//!   corners and OpenCV's differ by up to 0.135 px on one board, so bit-equality is not
//!   expected).
//! - `RMS_RATIO` = 1.01: the file's RMS at most 1.01 × OpenCV's (issue 5's bound).
//! - `IMAGE_SIZE`: exact.

mod common;

use overcam::camera::read_calibration;
use std::path::PathBuf;

const INTRINSICS_REL: f64 = 0.005;
const RMS_RATIO: f64 = 1.01;

#[test]
fn shipped_calibrations_agree_with_opencv_on_the_same_photos() {
    let Some(fixtures) = common::opencv_dir("calibrate") else {
        return;
    };
    let sets: Vec<String> =
        serde_json::from_value(common::read_json(&fixtures.join("sets.json"))).unwrap();
    assert!(sets.len() >= 5, "{sets:?}");
    let calib_dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("calib");
    for set in &sets {
        let path = calib_dir.join(format!("{set}.yaml"));
        let ours = read_calibration(&path)
            .unwrap_or_else(|e| panic!("calib/{set}.yaml is not shipped or unreadable: {e}"));
        let fixture = common::read_json(&fixtures.join(format!("{set}.json")));
        let cv = &fixture["opencv"]["default"];
        let k = |r: usize, c: usize| cv["camera_matrix"][r][c].as_f64().unwrap();
        let i = &ours.model.intrinsics;
        for (name, a, b) in [
            ("fx", i.fx, k(0, 0)),
            ("fy", i.fy, k(1, 1)),
            ("cx", i.cx, k(0, 2)),
            ("cy", i.cy, k(1, 2)),
        ] {
            let rel = (a - b).abs() / b.abs();
            println!("{set} {name}: calib/ {a:.4}, OpenCV {b:.4}, relative {rel:.2e}");
            assert!(rel <= INTRINSICS_REL, "{set} {name}: ours {a}, OpenCV {b}");
        }
        let size = ours.image_size.expect("the file records the image size");
        assert_eq!(
            [u64::from(size.width), u64::from(size.height)],
            [
                fixture["image_size"][0].as_u64().unwrap(),
                fixture["image_size"][1].as_u64().unwrap()
            ],
            "{set}"
        );
        let rms = ours.rms_px.expect("the file records the RMS");
        let cv_rms = cv["rms"].as_f64().unwrap();
        println!("{set} rms: calib/ {rms:.4}, OpenCV {cv_rms:.4}");
        assert!(
            rms <= RMS_RATIO * cv_rms,
            "{set}: RMS {rms} vs OpenCV {cv_rms}"
        );
    }
}
