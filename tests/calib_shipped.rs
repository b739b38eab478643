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
//!
//! Fisheye sets (fixture `tests/opencv/xc_fisheye_calib.py`) ship fisheye calibrations
//! (`--model fisheye`). Where `cv2.fisheye.calibrate` (RECOMPUTE_EXTRINSIC | FIX_SKEW)
//! converges, the same bounds apply against it. Where it fails (the T265 set), the file must
//! still explain OpenCV's own corners on those photos: re-scored with its intrinsics fixed
//! (poses re-estimated), the RMS at most [`FISHEYE_RESCORE_RATIO`] × the file's RMS.

use crate::common;

use overcam::calib::check_calibration;
use overcam::camera::read_calibration;

const INTRINSICS_REL: f64 = 0.005;
const RMS_RATIO: f64 = 1.01;
/// Re-scoring OpenCV's corners with a shipped fisheye file: RMS at most this × the file's.
const FISHEYE_RESCORE_RATIO: f64 = 1.1;

/// The shipped file of `set`; a missing or unreadable one fails the test.
fn read_shipped(calib_dir: &std::path::Path, set: &str) -> overcam::camera::Calibration {
    read_calibration(&calib_dir.join(format!("{set}.yaml")))
        .unwrap_or_else(|e| panic!("calib/{set}.yaml is not shipped or unreadable: {e}"))
}

/// fx, fy, cx, cy of a shipped file within [`INTRINSICS_REL`] of OpenCV's answer `cv`
/// (`who` names OpenCV's function in the log).
fn assert_intrinsics_match(
    set: &str,
    i: &overcam::camera::Intrinsics,
    cv: &serde_json::Value,
    who: &str,
) {
    let k = |r: usize, c: usize| cv["camera_matrix"][r][c].as_f64().unwrap();
    for (name, a, b) in [
        ("fx", i.fx, k(0, 0)),
        ("fy", i.fy, k(1, 1)),
        ("cx", i.cx, k(0, 2)),
        ("cy", i.cy, k(1, 2)),
    ] {
        let rel = (a - b).abs() / b.abs();
        println!("{set} {name}: calib/ {a:.4}, {who} {b:.4}, relative {rel:.2e}");
        assert!(rel <= INTRINSICS_REL, "{set} {name}: ours {a}, OpenCV {b}");
    }
}

#[cfg_attr(
    any(
        overcam_missing = "opencv:calibrate",
        overcam_missing = "opencv:fisheye_calib"
    ),
    ignore = "needs target/opencv/calibrate and target/opencv/fisheye_calib: bash tests/run.sh"
)]
#[test]
fn shipped_calibrations_agree_with_opencv_on_the_same_photos() {
    let Some(fixtures) = common::opencv_dir("calibrate") else {
        return;
    };
    let sets: Vec<String> =
        serde_json::from_value(common::read_json(&fixtures.join("sets.json"))).unwrap();
    assert!(sets.len() >= 5, "{sets:?}");
    let calib_dir = common::root().join("calib");
    let Some(fish_dir) = common::opencv_dir("fisheye_calib") else {
        return;
    };
    let fisheye_sets: Vec<String> =
        serde_json::from_value(common::read_json(&fish_dir.join("sets.json"))).unwrap();
    for set in &fisheye_sets {
        let ours = read_shipped(&calib_dir, set);
        assert!(
            ours.model.distortion.is_fisheye(),
            "calib/{set}.yaml: not a fisheye model"
        );
        let fixture = common::read_json(&fish_dir.join(format!("{set}.json")));
        let cv = &fixture["opencv"]["baseline"];
        let rms = ours.rms_px.expect("the file records the RMS");
        if cv["ok"].as_bool().unwrap() {
            assert_intrinsics_match(set, &ours.model.intrinsics, cv, "cv2.fisheye");
            let cv_rms = cv["rms"].as_f64().unwrap();
            println!("{set} rms: calib/ {rms:.4}, cv2.fisheye {cv_rms:.4}");
            assert!(
                rms <= RMS_RATIO * cv_rms,
                "{set}: RMS {rms} vs OpenCV {cv_rms}"
            );
        } else {
            let views = common::board_views(&fixture);
            // A view with a corner beyond the field the file's model describes (a board
            // OpenCV found that ours did not, reaching past the calibrated field) cannot be
            // scored: it is counted, and must stay a minority.
            let (mut sum_sq, mut n, mut beyond) = (0.0, 0usize, 0);
            for v in &views {
                match check_calibration(&ours.model, std::slice::from_ref(v), Some(rms)) {
                    Ok(c) => {
                        sum_sq += c.rms * c.rms * v.object_points.len() as f64;
                        n += v.object_points.len();
                    }
                    Err(e)
                        if e.to_string().contains("model folds")
                            || e.to_string().contains("outside the fisheye model's field") =>
                    {
                        beyond += 1
                    }
                    Err(e) => panic!("{set}: {e}"),
                }
            }
            assert!(
                2 * beyond < views.len(),
                "{set}: {beyond} views beyond the field"
            );
            let rescored = (sum_sq / n as f64).sqrt();
            println!(
                "{set}: cv2.fisheye.calibrate fails; OpenCV's corners re-scored with calib/: \
                 {rescored:.4} px (file {rms:.4}; {beyond} of {} views beyond its field)",
                views.len()
            );
            assert!(
                rescored <= FISHEYE_RESCORE_RATIO * rms,
                "{set}: OpenCV's corners re-score at {rescored} px, the file says {rms}"
            );
        }
    }
    for set in sets.iter().filter(|s| !fisheye_sets.contains(s)) {
        let ours = read_shipped(&calib_dir, set);
        let fixture = common::read_json(&fixtures.join(format!("{set}.json")));
        let cv = &fixture["opencv"]["default"];
        assert_intrinsics_match(set, &ours.model.intrinsics, cv, "OpenCV");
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
