//! A fisheye calibration file "just works" in `overcam localize --images` and `overcam detect
//! --pose` (issue 17): an overhead arena rendered through the simulated 190° lens
//! (`FisheyeLens::Wide`: 1280×960, f = 330 px, cv::fisheye k = [0.02, −0.01, 0.004, −0.001]),
//! the camera 1.8 m above the floor, turned 20° and tilted 5°, 15 cm DICT_4X4_50 markers (about
//! 23 px across), the world marker at the origin, 1.25 m (36°) off the camera's nadir, and a
//! robot (marker 6 cm above the floor) driving a 2.2 m × 1.2 m figure of eight under the
//! camera, up to 35° from the nadir. The file is written as OpenCV YAML (`fisheye_model: 1`), as a lab
//! would get it from `overcam calibrate --model fisheye`.
//!
//! Checks, against the arena's exact truth (tolerances measured when written, with margin):
//! - every frame gives the robot within [`POSITION_TOL_M`] in x, y, [`YAW_TOL_RAD`] in yaw and
//!   [`Z_TOL_M`] in height (measured: at most 12.0 mm, 0.26°, 18 mm; the position error grows
//!   with the distance from the world marker, whose single-marker tilt carries it);
//! - `detect --pose` gives the world marker's camera-frame translation within
//!   [`TVEC_TOL_REL`] of its distance (measured 2.4 %) and its rotation within
//!   [`ROT_TOL_RAD`] (measured 1.9°);
//! - the same frames read with the lens taken for a pinhole (the file's k1..k4 dropped) are
//!   off by more than 10 cm in `localize` (measured 308 mm) and 5 % in `detect --pose`
//!   (measured 14.5 %): the fisheye model is what makes the answers right.

use nalgebra::{Rotation3, Vector3};
use overcam::camera::{write_calibration, CalibFormat, Calibration, CameraModel, Distortion};
use overcam::localize::odometry::wrap_angle;
use overcam::pose::Se3;
use overcam_sim::arena::{Arena, ArenaConfig, FloorMarker, RobotPath};
use overcam_sim::FisheyeLens;
use serde_json::Value;
use std::path::Path;
use std::process::{Command, Output};

/// Robot position error bound (x, y), metres.
const POSITION_TOL_M: f64 = 0.02;
/// Robot heading error bound, radians (1°).
const YAW_TOL_RAD: f64 = std::f64::consts::PI / 180.0;
/// Robot height error bound, metres.
const Z_TOL_M: f64 = 0.03;
/// World-marker translation error of `detect --pose`, relative to its distance: one 23 px
/// marker whose cornerSubPix corners sit 0.3-0.6 px inside the true ones (the rounded tip of
/// a blurred L corner, as with OpenCV's detector; `localize` re-measures corners from the
/// edges and does not have it), so the pose is 2.4 % too far.
const TVEC_TOL_REL: f64 = 0.035;
/// World-marker rotation error of `detect --pose`, radians (3°).
const ROT_TOL_RAD: f64 = 3.0 * std::f64::consts::PI / 180.0;
/// Marker side, metres.
const SIDE_M: f64 = 0.15;
/// Frames rendered (of the 40 s loop at 30 fps: every 5 s).
const FRAMES: [u64; 8] = [0, 150, 300, 450, 600, 750, 900, 1050];

fn overcam(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_overcam"))
        .args(args)
        .output()
        .expect("run overcam")
}

fn lines(out: &Output) -> Vec<Value> {
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("not JSON: {l}: {e}")))
        .collect()
}

fn f(v: &Value, k: &str) -> f64 {
    v[k].as_f64()
        .unwrap_or_else(|| panic!("no number {k} in {v}"))
}

/// The arena seen through the wide fisheye (see the module doc).
fn fisheye_arena() -> Arena {
    let lens = FisheyeLens::Wide;
    let mut config = ArenaConfig::default_1080p().unwrap();
    config.camera = lens.camera().unwrap();
    config.size = lens.image_size();
    let down = Rotation3::from_matrix_unchecked(nalgebra::Matrix3::new(
        1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0,
    ));
    let yaw = Rotation3::from_axis_angle(&Vector3::z_axis(), 20f64.to_radians());
    let tilt = Rotation3::from_axis_angle(&Vector3::x_axis(), 5f64.to_radians());
    config.T_world_cam = Se3::new(yaw * down * tilt, Vector3::new(1.1, 0.6, 1.8)).unwrap();
    config.floor_markers = vec![FloorMarker {
        id: 0,
        side_m: SIDE_M,
        pose: Default::default(),
    }];
    config.robots[0].side_m = SIDE_M;
    config.robots[0].path = RobotPath::FigureEight {
        cx: 1.2,
        cy: 0.7,
        a: 1.1,
        b: 0.6,
        period_s: 40.0,
    };
    config.world_hidden.clear();
    Arena::new(config).unwrap()
}

/// Writes the frames as PNG and the calibration as OpenCV YAML; returns the robot's truths.
fn setup(dir: &Path, arena: &Arena, camera: CameraModel, calib_name: &str) -> Vec<(f64, f64, f64)> {
    write_calibration(
        &dir.join(calib_name),
        &Calibration::new(camera),
        CalibFormat::OpenCvYaml,
    )
    .unwrap();
    let mut truths = Vec::new();
    for (k, &i) in FRAMES.iter().enumerate() {
        let frame = arena.frame(i).unwrap();
        assert!(
            frame.robots[0].visible && frame.world_visible,
            "frame {i}: robot visible {}, world {}",
            frame.robots[0].visible,
            frame.world_visible
        );
        frame
            .image
            .save(dir.join("frames").join(format!("f{k}.png")))
            .unwrap();
        let p = frame.robots[0].pose;
        truths.push((p.x, p.y, p.yaw));
    }
    truths
}

/// `localize --images` on the frames with `calib`: the robot entries, one per frame.
fn localize(dir: &Path, calib: &str) -> Vec<Value> {
    let side = SIDE_M.to_string();
    let out = overcam(&[
        "localize",
        "--calib",
        dir.join(calib).to_str().unwrap(),
        "--marker-length",
        &side,
        "--world-marker",
        "0",
        "--robot",
        "1:0.06",
        "--images",
        dir.join("frames").to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{err}");
    let got = lines(&out);
    assert_eq!(got.len(), FRAMES.len(), "{err}");
    got.iter()
        .map(|l| {
            let r = l["robots"].as_array().expect("robots");
            assert_eq!(r.len(), 1, "{l}");
            r[0].clone()
        })
        .collect()
}

#[test]
fn a_fisheye_calibration_localizes_and_poses_markers_through_the_lens() {
    let arena = fisheye_arena();
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir(dir.path().join("frames")).unwrap();
    let camera = *arena.camera();
    let truths = setup(dir.path(), &arena, camera, "fisheye.yaml");
    let text = std::fs::read_to_string(dir.path().join("fisheye.yaml")).unwrap();
    assert!(text.contains("fisheye_model: 1"), "{text}");

    let (mut worst_d, mut worst_yaw, mut worst_z) = (0.0f64, 0.0f64, 0.0f64);
    for (k, (r, t)) in localize(dir.path(), "fisheye.yaml")
        .iter()
        .zip(&truths)
        .enumerate()
    {
        assert_eq!(r["seen"], true, "frame {k}: {r}");
        let d = (f(r, "x") - t.0).hypot(f(r, "y") - t.1);
        let dyaw = wrap_angle(f(r, "yaw") - t.2).abs();
        let dz = (f(r, "z") - 0.06).abs();
        let (cx, cy) = (1.1, 0.6);
        let off_axis = ((t.0 - cx).hypot(t.1 - cy)).atan2(1.8 - 0.06).to_degrees();
        println!(
            "frame {k}: truth ({:.3}, {:.3}, {:.1}°, {off_axis:.0}° from the camera's nadir), error {:.1} mm, {:.2}°, z {:.1} mm",
            t.0,
            t.1,
            t.2.to_degrees(),
            d * 1e3,
            dyaw.to_degrees(),
            dz * 1e3
        );
        worst_d = worst_d.max(d);
        worst_yaw = worst_yaw.max(dyaw);
        worst_z = worst_z.max(dz);
    }
    println!(
        "worst: {:.1} mm, {:.2}°, z {:.1} mm",
        worst_d * 1e3,
        worst_yaw.to_degrees(),
        worst_z * 1e3
    );
    assert!(worst_d < POSITION_TOL_M, "position {worst_d} m");
    assert!(worst_yaw < YAW_TOL_RAD, "yaw {worst_yaw} rad");
    assert!(worst_z < Z_TOL_M, "height {worst_z} m");

    // detect --pose: the world marker's pose in the camera frame.
    let truth = arena.config().T_world_cam.inverse();
    let (rel, rot) = world_marker_pose_error(dir.path(), "fisheye.yaml", &truth);
    println!(
        "detect --pose, world marker: {:.2} % of its distance, rotation {:.2}°",
        rel * 100.0,
        rot.to_degrees()
    );
    assert!(rel < TVEC_TOL_REL, "tvec {rel}");
    assert!(rot < ROT_TOL_RAD, "rotation {rot} rad");

    // The lens taken for a pinhole: same intrinsics, no distortion.
    let pinhole = CameraModel::new(camera.intrinsics, Distortion::none()).unwrap();
    setup(dir.path(), &arena, pinhole, "pinhole.yaml");
    let off = localize(dir.path(), "pinhole.yaml")
        .iter()
        .zip(&truths)
        .map(|(r, t)| (f(r, "x") - t.0).hypot(f(r, "y") - t.1))
        .fold(0.0f64, f64::max);
    let (rel, _) = world_marker_pose_error(dir.path(), "pinhole.yaml", &truth);
    println!(
        "the same frames as a pinhole: worst {:.0} mm; detect --pose {:.1} % off",
        off * 1e3,
        rel * 100.0
    );
    assert!(off > 0.1, "a pinhole reading is {off} m off only");
    assert!(rel > 0.05, "a pinhole pose is {rel} off only");
}

/// `detect --calib FILE --marker-length` on the first frame: the world marker's translation
/// error relative to its distance, and its rotation error (radians), against `truth`
/// (`T_cam_world`: the world marker's frame is the world frame).
fn world_marker_pose_error(dir: &Path, calib: &str, truth: &Se3) -> (f64, f64) {
    let side = SIDE_M.to_string();
    let out = overcam(&[
        "detect",
        "--calib",
        dir.join(calib).to_str().unwrap(),
        "--marker-length",
        &side,
        dir.join("frames/f0.png").to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{err}");
    let line = &lines(&out)[0];
    let m = line["markers"]
        .as_array()
        .unwrap()
        .iter()
        .find(|m| m["id"] == 0)
        .unwrap_or_else(|| panic!("world marker not detected: {line}"));
    let vec3 = |v: &Value| {
        let a: Vec<f64> = v
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect();
        Vector3::new(a[0], a[1], a[2])
    };
    let t = vec3(&m["pose"]["tvec"]);
    let r = Rotation3::from_scaled_axis(vec3(&m["pose"]["rvec"]));
    let t_true = truth.translation();
    (
        (t - t_true).norm() / t_true.norm(),
        (r.inverse() * truth.rotation()).angle(),
    )
}
