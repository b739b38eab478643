//! `overcam calibrate` end to end on the shared photo set `opencv-samples-left` (9x6 inner
//! corners) and on the GoPro wide set in `tests/data`: the summary JSON, the written OpenCV YAML file, per-photo rejections (an
//! unreadable file, a photo of another size, a wrong board size), `--check` on the same
//! photos, and the usage errors.
//!
//! Tolerances: [`FOCAL_REL`]: fx, fy within 0.5 % of `cv2.calibrateCamera` on OpenCV's own
//! corners (fixture `calibrate`; the detectors differ, the corners agree to a few hundredths
//! of a pixel); [`RMS_MAX_PX`]: the RMS below 0.5 px (OpenCV: 0.41 px). The webcam capture
//! loop (`--camera-frames`, rendered frames of a known camera, 6 views kept): fx, fy within
//! [`CAPTURE_FOCAL_REL`], cx, cy within [`CAPTURE_CENTRE_PX`], k1 within [`CAPTURE_K1_ABS`]
//! of the truth.

use crate::common;

use overcam::camera::read_calibration;
use serde_json::Value;
use std::path::Path;
use std::process::Command;

/// Relative bound on fx, fy against OpenCV.
const FOCAL_REL: f64 = 0.005;
/// Largest acceptable RMS on this set, pixels.
const RMS_MAX_PX: f64 = 0.5;
/// Relative bound on fx, fy from 6 rendered views (grey noise 1, blur 0.7 px).
const CAPTURE_FOCAL_REL: f64 = 0.01;
/// Bound on cx, cy from those views, pixels.
const CAPTURE_CENTRE_PX: f64 = 3.0;
/// Bound on k1 from those views.
const CAPTURE_K1_ABS: f64 = 0.02;

fn overcam(args: &[&std::ffi::OsStr], cwd: &Path) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_overcam"))
        .args(args)
        .current_dir(cwd)
        .output()
        .expect("run overcam")
}

/// The JSON summary of a run that must have succeeded (printed, for the test log).
fn successful_summary(out: &std::process::Output) -> Value {
    let summary = json_of(out);
    assert!(
        out.status.success(),
        "{summary}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    println!("{summary}");
    summary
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

/// A temporary folder with the set's photos (symlinked), an unreadable file, a dangling link
/// and a photo of another size.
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
    std::os::unix::fs::symlink(dir.path().join("gone.jpg"), photos.join("zz_dangling.jpg"))
        .unwrap();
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

#[cfg_attr(
    any(overcam_missing = "data", overcam_missing = "opencv:calibrate"),
    ignore = "needs the shared photographs (OVERCAM_DATA) and target/opencv/calibrate: bash tests/run.sh"
)]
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
    // Calibrated, but two photos are unreadable: exit code 1 (README: some inputs failed),
    // each named on stderr; the photo of another size is only rejected.
    let summary = json_of(&out);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{summary}\n{err}");
    for name in ["zz_junk.png", "zz_dangling.jpg"] {
        assert!(
            err.lines()
                .any(|l| l.contains(name) && l.contains("unreadable")),
            "{name}: {err}"
        );
    }
    assert!(!err.contains("zz_small.png"), "{err}");
    assert_eq!(summary["views_total"], 16);
    assert!(reason_of(&summary, "zz_junk.png").starts_with("unreadable"));
    assert!(reason_of(&summary, "zz_dangling.jpg").starts_with("unreadable"));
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
    // No drift, but the same two photos are unreadable: exit code 1 again.
    let check = json_of(&out);
    assert_eq!(out.status.code(), Some(1), "{check}");
    assert_eq!(check["verdict"], "ok", "{check}");
    assert!(check["rms"].as_f64().unwrap() <= rms * 1.05, "{check}");
}

#[cfg_attr(
    overcam_missing = "data",
    ignore = "needs the shared photographs (OVERCAM_DATA): bash tests/run.sh"
)]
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

/// `--help` says which options are required: `--square` (except with `--check`) and the
/// photos (except with `--camera`) were shown as optional.
#[test]
fn help_says_square_and_the_photos_are_required() {
    let dir = tempfile::tempdir().unwrap();
    let out = overcam(&["calibrate".as_ref(), "--help".as_ref()], dir.path());
    assert!(out.status.success());
    let help = String::from_utf8_lossy(&out.stdout);
    // The description of an option: its line and the lines up to the next option.
    let entry = |name: &str| -> String {
        let start = help
            .find(name)
            .unwrap_or_else(|| panic!("{name} not in:\n{help}"));
        let rest = &help[start..];
        let end = rest[name.len()..]
            .find("\n\n")
            .map_or(rest.len(), |e| e + name.len());
        rest[..end].to_string()
    };
    let square = entry("--square <METRES>");
    assert!(
        square.contains("required") && square.contains("--check"),
        "{square}"
    );
    let photos = entry("[IMAGE_OR_FOLDER]...\n");
    assert!(
        photos.contains("required") && photos.contains("--camera"),
        "{photos}"
    );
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

/// The webcam capture loop of `--camera`, fed by the `--camera-frames DIR` test hook: ten
/// rendered 640x480 frames of a 9x6 board (known camera) with a repeated pose, a pose seen
/// again later, a frame of another size and a frame without a board, in this order:
/// A, A (moved 2 px), B, C at 320x240, C, B, blank, D, E, F, G. With `--frames 6` the loop
/// keeps A B C D E F, rejects the small frame for its size, and stops before G.
#[test]
fn the_webcam_capture_loop_keeps_new_views_of_the_first_size() {
    use nalgebra::{Rotation3, Unit, Vector3};
    use overcam::camera::{project_points, CameraModel, Distortion, ImageSize, Intrinsics};
    use overcam::pose::Se3;
    use overcam_sim::{Background, Lighting, Renderer, Scene, Texture};

    let (cols, rows, square) = (9, 6, 0.03);
    let model = |scale: f64| {
        CameraModel::new(
            Intrinsics::new(
                600.0 * scale,
                595.0 * scale,
                322.0 * scale,
                238.0 * scale,
                0.0,
            )
            .unwrap(),
            Distortion::from_coeffs(&[-0.12, 0.03, 0.0, 0.0, 0.0]).unwrap(),
        )
        .unwrap()
    };
    let truth = model(1.0);
    let board = overcam::calib::board_object_points(cols, rows, square);
    let centre = Vector3::new(4.0 * square, 2.5 * square, 0.0);
    // (tilt axis angle, tilt, roll, board centre in the camera frame, metres).
    let pose = |axis: f64, tilt: f64, roll: f64, target: [f64; 3]| {
        let r = Rotation3::from_axis_angle(
            &Unit::new_normalize(Vector3::new(axis.cos(), axis.sin(), 0.0)),
            tilt,
        ) * Rotation3::from_axis_angle(&Vector3::z_axis(), roll);
        let t = Vector3::from(target) - r * centre;
        (r.scaled_axis(), t)
    };
    let a = pose(0.0, 0.4, 0.0, [-0.06, -0.04, 0.55]);
    let a_moved = (a.0, a.1 + Vector3::new(0.002, 0.0, 0.0));
    let b = pose(1.57, 0.45, 0.1, [0.06, 0.04, 0.5]);
    let c = pose(0.3, -0.45, 0.3, [0.04, -0.05, 0.6]);
    let d = pose(0.8, 0.4, -0.2, [-0.05, 0.05, 0.5]);
    let e = pose(1.9, -0.5, 0.0, [0.0, 0.0, 0.45]);
    let f = pose(2.5, 0.35, -0.3, [-0.02, 0.02, 0.65]);
    let g = pose(-0.7, 0.3, 0.5, [0.03, 0.0, 0.55]);
    let dir = tempfile::tempdir().unwrap();
    let frames = dir.path().join("frames");
    std::fs::create_dir(&frames).unwrap();
    let render = |(rvec, tvec): (Vector3<f64>, Vector3<f64>), scale: f64, name: &str| {
        let cam = model(scale);
        let size = ImageSize::new((640.0 * scale) as u32, (480.0 * scale) as u32).unwrap();
        let px = project_points(&cam, &rvec, &tvec, &board).unwrap();
        assert!(
            px.iter().all(|p| p.x > 30.0 * scale
                && p.y > 30.0 * scale
                && p.x < f64::from(size.width) - 30.0 * scale
                && p.y < f64::from(size.height) - 30.0 * scale),
            "{name}: board leaves the image"
        );
        let mut scene = Scene::new(
            Background {
                texture: Texture::Chessboard {
                    cols: cols as u32,
                    rows: rows as u32,
                    square_m: square,
                    margin_m: square,
                    dark: 0.08,
                    light: 0.85,
                },
                T_cam_plane: Se3::from_rvec_tvec(&rvec, &tvec).unwrap(),
                outside: 0.5,
            },
            Vec::new(),
        );
        scene.lighting = Lighting::room();
        scene.blur_sigma_px = 0.7;
        scene.noise_sigma = 1.0;
        let image = Renderer::new(cam, size, 2)
            .unwrap()
            .render(&scene)
            .unwrap()
            .image;
        image.save(frames.join(name)).unwrap();
    };
    render(a, 1.0, "frame00.png");
    render(a_moved, 1.0, "frame01.png");
    render(b, 1.0, "frame02.png");
    render(c, 0.5, "frame03.png");
    render(c, 1.0, "frame04.png");
    render(b, 1.0, "frame05.png");
    image::GrayImage::from_pixel(640, 480, image::Luma([128]))
        .save(frames.join("frame06.png"))
        .unwrap();
    render(d, 1.0, "frame07.png");
    render(e, 1.0, "frame08.png");
    render(f, 1.0, "frame09.png");
    render(g, 1.0, "frame10.png");

    let out = overcam(
        &[
            "calibrate".as_ref(),
            "--board".as_ref(),
            "9x6".as_ref(),
            "--square".as_ref(),
            "0.03".as_ref(),
            "--fix-k3".as_ref(),
            "--frames".as_ref(),
            "6".as_ref(),
            "--camera-frames".as_ref(),
            frames.as_os_str(),
        ],
        dir.path(),
    );
    let summary = successful_summary(&out);
    let kept: Vec<String> = summary["per_view_rms"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| {
            let p = Path::new(v["image"].as_str().unwrap());
            p.file_name().unwrap().to_string_lossy().into_owned()
        })
        .collect();
    assert_eq!(
        kept,
        [
            "frame00.png",
            "frame02.png",
            "frame04.png",
            "frame07.png",
            "frame08.png",
            "frame09.png"
        ],
        "{summary}"
    );
    assert_eq!(summary["views_used"], 6);
    assert_eq!(
        summary["views_total"], 10,
        "frame10 is never read: {summary}"
    );
    let rejected = summary["rejected"].as_array().unwrap();
    assert_eq!(rejected.len(), 1, "{summary}");
    assert!(reason_of(&summary, "frame03.png").contains("320x240 differs from 640x480"));
    assert_eq!(summary["image_size"], serde_json::json!([640, 480]));
    // The calibration from the kept views is the rendering camera's.
    let k = &summary["camera_matrix"];
    let got = [
        k[0][0].as_f64().unwrap(),
        k[1][1].as_f64().unwrap(),
        k[0][2].as_f64().unwrap(),
        k[1][2].as_f64().unwrap(),
    ];
    let want = [
        truth.intrinsics.fx,
        truth.intrinsics.fy,
        truth.intrinsics.cx,
        truth.intrinsics.cy,
    ];
    println!("fx fy cx cy {got:?}, truth {want:?}");
    for (g, w) in got[..2].iter().zip(&want[..2]) {
        assert!((g - w).abs() / w < CAPTURE_FOCAL_REL, "{got:?} vs {want:?}");
    }
    for (g, w) in got[2..].iter().zip(&want[2..]) {
        assert!((g - w).abs() < CAPTURE_CENTRE_PX, "{got:?} vs {want:?}");
    }
    let k1 = summary["dist_coeffs"][0].as_f64().unwrap();
    assert!((k1 + 0.12).abs() < CAPTURE_K1_ABS, "k1 {k1} vs -0.12");
    assert!(summary["rms"].as_f64().unwrap() < RMS_MAX_PX, "{summary}");
}

/// `--model fisheye` on the T265 set (a 163-degree lens where `cv2.fisheye.calibrate`'s
/// baseline asserts on corners refined with the tutorial's fixed 11 px window): the summary says fisheye with 4 coefficients,
/// the OpenCV YAML carries `fisheye_model: 1` and reads back as fisheye, and `--check` with
/// that file on the same photos finds no drift. `--model auto` picks fisheye and says why.
#[cfg_attr(
    overcam_missing = "data",
    ignore = "needs the shared photographs (OVERCAM_DATA): bash tests/run.sh"
)]
#[test]
fn fisheye_model_calibrates_the_t265_set_and_auto_picks_it() {
    let Some(data) = common::data_dir() else {
        return;
    };
    let set = data.join("pattylo-t265-fisheye");
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("t265.yaml");
    let out = overcam(
        &[
            "calibrate".as_ref(),
            "--board".as_ref(),
            "9x6".as_ref(),
            "--square".as_ref(),
            "0.025".as_ref(),
            "--model".as_ref(),
            "fisheye".as_ref(),
            "--out".as_ref(),
            file.as_os_str(),
            set.as_os_str(),
        ],
        dir.path(),
    );
    let s = successful_summary(&out);
    assert_eq!(s["model"], "fisheye");
    assert_eq!(s["dist_coeffs"].as_array().unwrap().len(), 4);
    assert!(s["std_devs"]["k4"].as_f64().unwrap() > 0.0);
    assert!(s["std_devs"].get("p1").is_none());
    let rms = s["rms"].as_f64().unwrap();
    assert!(rms < 0.7, "rms {rms}");
    // A 163-degree lens seen at 848x800: fx about 290 px (the equidistant f·θ over the field).
    let fx = s["camera_matrix"][0][0].as_f64().unwrap();
    assert!((270.0..310.0).contains(&fx), "fx {fx}");
    let text = std::fs::read_to_string(&file).unwrap();
    assert!(text.contains("fisheye_model: 1"), "{text}");
    let cal = read_calibration(&file).unwrap();
    assert!(cal.model.distortion.is_fisheye());

    let check = overcam(
        &[
            "calibrate".as_ref(),
            "--board".as_ref(),
            "9x6".as_ref(),
            "--square".as_ref(),
            "0.025".as_ref(),
            "--check".as_ref(),
            file.as_os_str(),
            set.as_os_str(),
        ],
        dir.path(),
    );
    let c = json_of(&check);
    assert!(check.status.success(), "{c}");
    assert_eq!(c["verdict"], "ok", "{c}");

    let auto = overcam(
        &[
            "calibrate".as_ref(),
            "--board".as_ref(),
            "9x6".as_ref(),
            "--square".as_ref(),
            "0.025".as_ref(),
            "--model".as_ref(),
            "auto".as_ref(),
            "--out".as_ref(),
            dir.path().join("auto.json").as_os_str(),
            "--format".as_ref(),
            "json".as_ref(),
            set.as_os_str(),
        ],
        dir.path(),
    );
    let a = successful_summary(&auto);
    assert_eq!(a["model"], "fisheye");
    let sel = &a["model_selection"];
    assert_eq!(sel["chosen"], "fisheye");
    assert!(
        sel["reason"]
            .as_str()
            .unwrap()
            .starts_with("fisheye: held-out RMS"),
        "{sel}"
    );
    assert_eq!(sel["candidates"].as_array().unwrap().len(), 3);
    let json_file = std::fs::read_to_string(dir.path().join("auto.json")).unwrap();
    assert!(json_file.contains("\"fisheye\""), "{json_file}");
}

/// Issue 17's GoPro-class case: the real GoPro HERO4 wide set in `tests/data` (1280x960, 8x6,
/// boards filling the frame). Every view OpenCV's detectors accept is used (29 of 30; both miss
/// the board cut by the edge, `GOPR0055`), and fx, fy land within [`FOCAL_REL`] of
/// `cv2.calibrateCamera` (standard model) and of `cv2.fisheye.calibrate` (fisheye model) on
/// OpenCV's own corners.
#[cfg_attr(
    any(
        overcam_missing = "opencv:calibrate",
        overcam_missing = "opencv:fisheye_calib"
    ),
    ignore = "needs target/opencv/calibrate and target/opencv/fisheye_calib: bash tests/run.sh"
)]
#[test]
fn calibrates_the_gopro_wide_set_as_opencv_does() {
    let set = common::root().join("tests/data/udacity-gopro-wide");
    let (Some(standard), Some(fisheye)) = (
        common::opencv_dir("calibrate"),
        common::opencv_dir("fisheye_calib"),
    ) else {
        return;
    };
    let cv_standard = common::read_json(&standard.join("udacity-gopro-wide.json"));
    let cv_fisheye = common::read_json(&fisheye.join("udacity-gopro-wide.json"));
    let opencv_views = cv_standard["views"].as_array().unwrap().len() as u64;
    assert_eq!(opencv_views, 29, "the fixture's views");
    let dir = tempfile::tempdir().unwrap();
    for (model, want) in [
        (
            "standard",
            &cv_standard["opencv"]["default"]["camera_matrix"],
        ),
        (
            "fisheye",
            &cv_fisheye["opencv"]["baseline"]["camera_matrix"],
        ),
    ] {
        let out = overcam(
            &[
                "calibrate".as_ref(),
                "--board".as_ref(),
                "8x6".as_ref(),
                "--square".as_ref(),
                "1".as_ref(),
                "--model".as_ref(),
                model.as_ref(),
                "--out".as_ref(),
                dir.path().join(format!("{model}.yaml")).as_os_str(),
                set.as_os_str(),
            ],
            dir.path(),
        );
        let s = successful_summary(&out);
        assert_eq!(s["views_used"], opencv_views, "{model}: {s}");
        assert!(
            reason_of(&s, "GOPR0055.jpg").contains("not found"),
            "{model}: {s}"
        );
        let k = &s["camera_matrix"];
        for (i, name) in [(0, "fx"), (1, "fy")] {
            let (ours, cv) = (k[i][i].as_f64().unwrap(), want[i][i].as_f64().unwrap());
            println!("{model} {name} {ours} vs OpenCV {cv}");
            assert!(
                (ours - cv).abs() / cv < FOCAL_REL,
                "{model} {name} {ours} vs OpenCV {cv}"
            );
        }
    }
}

/// Options of one model given with another are usage errors, not silently ignored.
#[test]
fn model_options_that_do_not_fit_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    for (args, needle) in [
        (&["--model", "fisheye", "--fix-k3"][..], "--fix-k3"),
        (&["--model", "fisheye", "--rational"][..], "--rational"),
    ] {
        let mut full: Vec<&std::ffi::OsStr> = vec![
            "calibrate".as_ref(),
            "--board".as_ref(),
            "9x6".as_ref(),
            "--square".as_ref(),
            "0.025".as_ref(),
        ];
        full.extend(args.iter().map(|a| std::ffi::OsStr::new(*a)));
        full.push(dir.path().as_os_str());
        let out = overcam(&full, dir.path());
        assert!(!out.status.success());
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(needle), "{err}");
    }
}
