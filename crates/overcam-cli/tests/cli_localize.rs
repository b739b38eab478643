//! `overcam localize` end to end: a folder of synthetic-arena frames rendered here (every
//! frame processed, in order, an unreadable file reported and skipped), `--synthetic` with
//! the arena's truth, smoothing flagged, and bad arguments.
//!
//! Tolerances, against the arena's exact truth:
//! - `POSITION_TOL_M` = 1 cm: what the task asks of a 5 cm marker seen from 1.5 m at 1080p;
//! - `YAW_TOL_RAD` = 2°: the same for the heading;
//! - `Z_TOL_M` = 3 cm: height comes from depth, the weakest direction of a single 5 cm marker
//!   at 1.5 m (about 1.4 cm measured).

use overcam::camera::{write_calibration, CalibFormat, Calibration};
use overcam::localize::odometry::wrap_angle;
use overcam_sim::arena::Arena;
use serde_json::{json, Value};
use std::path::Path;
use std::process::{Command, Output};

const POSITION_TOL_M: f64 = 0.01;
const YAW_TOL_RAD: f64 = 2.0 * std::f64::consts::PI / 180.0;
const Z_TOL_M: f64 = 0.03;

fn overcam(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_overcam"))
        .arg("localize")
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

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

fn f(v: &Value, k: &str) -> f64 {
    v[k].as_f64()
        .unwrap_or_else(|| panic!("no number {k} in {v}"))
}

/// Checks a robot entry against a truth (x, y, yaw).
fn assert_near(robot: &Value, truth: (f64, f64, f64), what: &str) {
    let d = (f(robot, "x") - truth.0).hypot(f(robot, "y") - truth.1);
    let dyaw = wrap_angle(f(robot, "yaw") - truth.2).abs();
    assert!(
        d < POSITION_TOL_M && dyaw < YAW_TOL_RAD,
        "{what}: ours {robot} vs truth {truth:?}: {:.2} mm, {:.3}°",
        d * 1e3,
        dyaw.to_degrees()
    );
}

#[test]
fn images_are_all_processed_in_order_and_an_unreadable_file_is_skipped() {
    let arena = Arena::default_1080p().unwrap();
    let dir = tempfile::tempdir().unwrap();
    let frames: Vec<u64> = vec![0, 10, 20, 30];
    let mut truths = Vec::new();
    for (k, &i) in frames.iter().enumerate() {
        let frame = arena.frame(i).unwrap();
        frame
            .image
            .save(dir.path().join(format!("frame{k}.png")))
            .unwrap();
        truths.push(frame.robots[0].pose);
        assert!(frame.robots[0].visible && frame.world_visible);
    }
    // Sorts between frame1.png and frame2.png.
    std::fs::write(dir.path().join("frame1b.png"), b"not a png at all").unwrap();
    std::fs::write(
        dir.path().join("notes.txt"),
        b"not an image extension: ignored",
    )
    .unwrap();
    let calib = dir.path().join("calib.json");
    write_calibration(
        &calib,
        &Calibration::new(*arena.camera()),
        CalibFormat::Json,
    )
    .unwrap();

    let images = dir.path().to_str().unwrap();
    let out = overcam(&[
        "--calib",
        calib.to_str().unwrap(),
        "--marker-length",
        "0.05",
        "--world-marker",
        "0",
        "--robot",
        "1:0.06",
        "--images",
        images,
    ]);
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(1), "one input failed: {err}");
    assert!(err.contains("frame1b.png"), "the bad file is named: {err}");
    assert_eq!(err.matches("frame1b.png").count(), 1, "{err}");
    let got = lines(&out);
    // Folder positions: frame0 frame1 frame1b frame2 frame3 (the skipped one keeps its number).
    let numbers: Vec<u64> = got.iter().map(|l| l["frame"].as_u64().unwrap()).collect();
    assert_eq!(numbers, [0, 1, 3, 4], "none dropped, in order");
    for (k, (line, truth)) in got.iter().zip(&truths).enumerate() {
        let want = Path::new(images).join(format!("frame{k}.png"));
        assert_eq!(line["image"].as_str(), want.to_str(), "{line}");
        assert_eq!(line["world_visible"], true);
        let robots = line["robots"].as_array().unwrap();
        assert_eq!(robots.len(), 1, "{line}");
        let r = &robots[0];
        assert_eq!(r["id"], 1);
        assert_eq!(r["seen"], true);
        assert!(r["age_ms"].as_f64().unwrap() >= 0.0);
        assert!(r.get("truth").is_none(), "no truth for images");
        assert_near(r, (truth.x, truth.y, truth.yaw), &format!("image {k}"));
        assert!((f(r, "z") - 0.06).abs() < Z_TOL_M, "{r}");
    }
    assert!(err.contains("4 processed, 0 dropped, 1 skipped"), "{err}");

    // A glob picks a subset, in natural order.
    let out = overcam(&[
        "--calib",
        calib.to_str().unwrap(),
        "--marker-length",
        "0.05",
        "--robot",
        "1:0.06",
        "--images",
        dir.path().join("frame?.png").to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    let numbers: Vec<u64> = lines(&out)
        .iter()
        .map(|l| l["frame"].as_u64().unwrap())
        .collect();
    assert_eq!(numbers, [0, 1, 2, 3]);
}

#[test]
fn synthetic_frames_carry_the_truth_and_are_within_a_centimetre() {
    let out = overcam(&["--synthetic", "--frames", "20"]);
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    let got = lines(&out);
    let numbers: Vec<u64> = got.iter().map(|l| l["frame"].as_u64().unwrap()).collect();
    assert_eq!(numbers, (0..20).collect::<Vec<_>>(), "unpaced: every frame");
    let mut worst: f64 = 0.0;
    for line in &got {
        assert!(line.get("image").is_none());
        assert!(
            line.get("smoothed").is_none(),
            "smoothing is off by default"
        );
        let t = f(line, "t");
        let n = line["frame"].as_u64().unwrap() as f64;
        assert!((t - n / 30.0).abs() < 1e-9, "arena time: {line}");
        let r = &line["robots"][0];
        assert_eq!(r["stale"], false, "{line}");
        let truth = &r["truth"];
        assert_near(
            r,
            (f(truth, "x"), f(truth, "y"), f(truth, "yaw")),
            &format!("frame {n}"),
        );
        worst = worst.max((f(r, "x") - f(truth, "x")).hypot(f(r, "y") - f(truth, "y")));
    }
    eprintln!("worst position error over 20 frames: {:.2} mm", worst * 1e3);
}

#[test]
fn smoothing_is_flagged_in_every_line() {
    let out = overcam(&["--synthetic", "--frames", "4", "--smooth"]);
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    let got = lines(&out);
    assert_eq!(got.len(), 4);
    for line in &got {
        assert_eq!(line["smoothed"], true, "{line}");
        let r = &line["robots"][0];
        let truth = &r["truth"];
        assert_near(
            r,
            (f(truth, "x"), f(truth, "y"), f(truth, "yaw")),
            "smoothed",
        );
        assert!(r["cov"].as_array().is_some_and(|c| c.len() == 3), "{r}");
    }
}

#[test]
fn bad_arguments_exit_2_with_a_message() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path().to_str().unwrap();
    let cases: &[(&[&str], &str)] = &[
        (&[], "required"),
        (&["--synthetic", "--images", d], "cannot be used with"),
        (&["--synthetic", "--robot", "abc"], "not a marker id"),
        (&["--synthetic", "--robot", "1:high"], "not a height"),
        (&["--synthetic", "--fps", "0"], "--fps"),
        (&["--synthetic", "--frames", "0"], "--frames"),
        (&["--synthetic", "--marker-length", "-1"], "positive"),
        (&["--synthetic", "--serve", "0.0.0.0:0"], "not a loopback"),
        (&["--synthetic", "--serve", "nonsense"], "address"),
        (
            &["--images", d, "--robot", "1", "--marker-length", "0.05"],
            "--calib",
        ),
        (
            &[
                "--images",
                d,
                "--calib",
                "/nonexistent.yml",
                "--robot",
                "1",
                "--marker-length",
                "0.05",
            ],
            "nonexistent",
        ),
    ];
    for (args, needle) in cases {
        let out = overcam(args);
        let err = stderr(&out);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(
            err.contains(needle),
            "{args:?}: expected '{needle}' in: {err}"
        );
        assert!(out.stdout.is_empty(), "{args:?}");
    }
}

#[test]
fn an_empty_image_folder_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let calib = dir.path().join("c.json");
    let arena_camera = overcam_sim::arena::ArenaConfig::default_1080p()
        .unwrap()
        .camera;
    write_calibration(&calib, &Calibration::new(arena_camera), CalibFormat::Json).unwrap();
    let out = overcam(&[
        "--calib",
        calib.to_str().unwrap(),
        "--marker-length",
        "0.05",
        "--robot",
        "1",
        "--images",
        dir.path().join("*.png").to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(stderr(&out).contains("no images"), "{}", stderr(&out));
}

#[cfg(unix)]
#[test]
fn ctrl_c_stops_cleanly_with_exit_0() {
    use std::io::{BufRead, BufReader};
    use std::process::Stdio;
    let mut child = Command::new(env!("CARGO_BIN_EXE_overcam"))
        .args(["localize", "--synthetic", "--fps", "5"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start overcam");
    let mut stdout = BufReader::new(child.stdout.take().unwrap());
    let mut first = String::new();
    stdout.read_line(&mut first).unwrap();
    let v: Value = serde_json::from_str(&first).unwrap();
    assert_eq!(v["frame"], 0);
    let pid = child.id().to_string();
    let killed = Command::new("kill").args(["-INT", &pid]).status().unwrap();
    assert!(killed.success());
    let mut rest = String::new();
    std::io::Read::read_to_string(&mut stdout, &mut rest).unwrap();
    let out = child.wait_with_output().unwrap();
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    for line in rest.lines() {
        serde_json::from_str::<Value>(line).unwrap_or_else(|e| panic!("cut line {line}: {e}"));
    }
    assert!(stderr(&out).contains("processed"), "{}", stderr(&out));
}

/// `--map FILE` (the README's floor map): frames in which the world marker is covered, seen
/// only through the three other floor markers of the map, give the robot in the world frame;
/// without the map the same frames have no world frame. A malformed map is refused by name.
#[test]
fn a_floor_map_gives_the_world_when_the_world_marker_is_covered() {
    use overcam_sim::arena::ArenaConfig;
    let cfg = ArenaConfig::default_1080p().unwrap().with_floor_map();
    let map = cfg.world_map();
    let arena = Arena::new(cfg).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let frames_dir = dir.path().join("frames");
    std::fs::create_dir(&frames_dir).unwrap();
    let mut truths = Vec::new();
    for (k, i) in [605u64, 615, 625].into_iter().enumerate() {
        assert!(arena.world_hidden(i));
        let frame = arena.frame(i).unwrap();
        frame
            .image
            .save(frames_dir.join(format!("f{k}.png")))
            .unwrap();
        truths.push(frame.robots[0].pose);
    }
    let calib = dir.path().join("calib.json");
    write_calibration(
        &calib,
        &Calibration::new(*arena.camera()),
        CalibFormat::Json,
    )
    .unwrap();
    let map_file = dir.path().join("map.json");
    std::fs::write(&map_file, serde_json::to_string(&map).unwrap()).unwrap();
    let base = [
        "--calib",
        calib.to_str().unwrap(),
        "--marker-length",
        "0.05",
        "--robot",
        "1:0.06",
        "--images",
        frames_dir.to_str().unwrap(),
    ];
    let with_map = overcam(&[&base[..], &["--map", map_file.to_str().unwrap()]].concat());
    assert_eq!(with_map.status.code(), Some(0), "{}", stderr(&with_map));
    let got = lines(&with_map);
    assert_eq!(got.len(), 3);
    for (k, (line, t)) in got.iter().zip(&truths).enumerate() {
        assert_eq!(line["world_visible"], true, "{line}");
        let r = &line["robots"][0];
        assert_near(r, (t.x, t.y, t.yaw), &format!("frame {k} with the map"));
    }
    let without = overcam(&base);
    let got = lines(&without);
    assert!(
        got.iter().all(|l| l["world_visible"] == false),
        "no world marker, no map: {got:?}"
    );

    std::fs::write(
        &map_file,
        b"{\"markers\": [{\"id\": 0, \"x\": 0}, {\"id\": 0, \"x\": 1}]}",
    )
    .unwrap();
    let bad = overcam(&[&base[..], &["--map", map_file.to_str().unwrap()]].concat());
    let err = stderr(&bad);
    assert_eq!(bad.status.code(), Some(2), "{err}");
    assert!(err.contains("map.json"), "names the file: {err}");
    assert!(!err.contains("panicked"), "{err}");
}

/// Stills taken from two camera positions (the camera moved 12 cm and turned 6° between the
/// second and third photo): `--images` re-anchors the world frame at the first moved photo and
/// says so (`"world_jump": "reanchored"`), so every robot pose stays right; asked to hold the
/// old world for 3 frames (`--jump-frames 3`), the moved photos say `"held"` and their poses
/// are visibly off.
#[test]
fn a_moved_camera_is_detected_and_re_anchored() {
    use nalgebra::{Rotation3, Vector3};
    use overcam_sim::arena::ArenaConfig;
    let dir = tempfile::tempdir().unwrap();
    let frames_dir = dir.path().join("frames");
    std::fs::create_dir(&frames_dir).unwrap();
    let a = ArenaConfig::default_1080p().unwrap();
    let mut b = a.clone();
    let turn = Rotation3::from_axis_angle(&Vector3::z_axis(), 6f64.to_radians());
    b.T_world_cam = overcam::pose::Se3::new(
        turn * a.T_world_cam.rotation(),
        a.T_world_cam.translation() + Vector3::new(0.12, -0.05, 0.0),
    )
    .unwrap();
    let calib = dir.path().join("calib.json");
    write_calibration(&calib, &Calibration::new(a.camera), CalibFormat::Json).unwrap();
    let mut truths = Vec::new();
    for (k, (cfg, i)) in [(&a, 0u64), (&a, 40), (&b, 80), (&b, 120)]
        .into_iter()
        .enumerate()
    {
        let arena = Arena::new(cfg.clone()).unwrap();
        let frame = arena.frame(i).unwrap();
        assert!(frame.robots[0].visible && frame.world_visible, "photo {k}");
        frame
            .image
            .save(frames_dir.join(format!("p{k}.png")))
            .unwrap();
        truths.push(frame.robots[0].pose);
    }
    let run = |extra: &[&str]| {
        let mut args = vec![
            "--calib",
            calib.to_str().unwrap(),
            "--marker-length",
            "0.05",
            "--robot",
            "1:0.06",
            "--images",
            frames_dir.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        let out = overcam(&args);
        assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
        lines(&out)
    };
    let got = run(&[]);
    let jumps: Vec<&Value> = got.iter().map(|l| &l["world_jump"]).collect();
    assert_eq!(
        jumps,
        [
            &Value::Null,
            &Value::Null,
            &json!("reanchored"),
            &Value::Null
        ],
        "{got:?}"
    );
    for (k, (line, t)) in got.iter().zip(&truths).enumerate() {
        assert_near(&line["robots"][0], (t.x, t.y, t.yaw), &format!("photo {k}"));
        assert!(
            (f(&line["robots"][0], "z") - 0.06).abs() < Z_TOL_M,
            "{line}"
        );
    }

    let held = run(&["--jump-frames", "3"]);
    assert_eq!(held[2]["world_jump"], "held", "{held:?}");
    assert_eq!(held[3]["world_jump"], "held", "{held:?}");
    let r = &held[2]["robots"][0];
    let off = (f(r, "x") - truths[2].x).hypot(f(r, "y") - truths[2].y);
    assert!(off > 0.05, "the held world is {off} m off only");

    for (bad, msg) in [
        (&["--jump-px", "0"][..], "--jump-px"),
        (&["--jump-px", "nan"][..], "--jump-px"),
        (&["--jump-frames", "0"][..], "--jump-frames"),
    ] {
        let mut args = vec!["--synthetic", "--frames", "1"];
        args.extend_from_slice(bad);
        let out = overcam(&args);
        assert_eq!(out.status.code(), Some(2), "{bad:?}");
        assert!(stderr(&out).contains(msg), "{bad:?}: {}", stderr(&out));
    }
}

/// `--world-board`: the grid board `overcam board grid --describe` wrote lies on the floor of
/// the arena (its markers placed where the board has them, bottom-left corner at
/// `(0.335, 0.215)` of the arena's world, under the robot's path), the default world marker is
/// gone. Every frame has a world, and the robot is reported in the board's frame (the truth
/// shifted by the board's corner). A board whose dictionary is not --dict, a robot id on the
/// board and a missing board file are refused by name.
#[test]
fn a_floor_board_gives_the_world_frame() {
    use overcam::aruco::BoardSpec;
    use overcam::localize::Pose2;
    use overcam::localize::WorldMap;
    use overcam_sim::arena::{ArenaConfig, FloorMarker};
    let dir = tempfile::tempdir().unwrap();
    let board_file = dir.path().join("floor.json");
    let svg = dir.path().join("floor.svg");
    let made = Command::new(env!("CARGO_BIN_EXE_overcam"))
        .args(["board", "grid", "--markers", "4x3", "--marker", "0.05"])
        .args([
            "--separation",
            "0.01",
            "--dictionary",
            "DICT_4X4_50",
            "--first-id",
            "10",
        ])
        .args([
            "--out",
            svg.to_str().unwrap(),
            "--describe",
            board_file.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert_eq!(made.status.code(), Some(0), "{}", stderr(&made));
    let board = BoardSpec::load(&board_file).unwrap().build().unwrap();
    let (x0, y0) = (0.335, 0.215);
    let mut cfg = ArenaConfig::default_1080p().unwrap();
    cfg.floor_markers = WorldMap::from_board(&board)
        .markers
        .iter()
        .map(|m| FloorMarker {
            id: m.id,
            side_m: 0.05,
            pose: Pose2::new(m.x + x0, m.y + y0, m.yaw),
        })
        .collect();
    let arena = Arena::new(cfg).unwrap();
    let frames_dir = dir.path().join("frames");
    std::fs::create_dir(&frames_dir).unwrap();
    let mut truths = Vec::new();
    for (k, i) in [0u64, 300, 605].into_iter().enumerate() {
        let frame = arena.frame(i).unwrap();
        frame
            .image
            .save(frames_dir.join(format!("f{k}.png")))
            .unwrap();
        let t = frame.robots[0].pose;
        truths.push((t.x - x0, t.y - y0, t.yaw));
    }
    let calib = dir.path().join("calib.json");
    write_calibration(
        &calib,
        &Calibration::new(*arena.camera()),
        CalibFormat::Json,
    )
    .unwrap();
    let run = |extra: &[&str]| {
        let base = [
            "--calib",
            calib.to_str().unwrap(),
            "--marker-length",
            "0.05",
            "--images",
            frames_dir.to_str().unwrap(),
        ];
        overcam(&[&base[..], extra].concat())
    };
    let board_arg = board_file.to_str().unwrap();
    let out = run(&["--robot", "1:0.06", "--world-board", board_arg]);
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    let got = lines(&out);
    assert_eq!(got.len(), 3);
    for (k, (line, t)) in got.iter().zip(&truths).enumerate() {
        assert_eq!(line["world_visible"], true, "{line}");
        assert_near(&line["robots"][0], *t, &format!("frame {k} on the board"));
    }
    // The same dictionary given explicitly is fine; another one is refused by name.
    let same = run(&[
        "--robot",
        "1:0.06",
        "--world-board",
        board_arg,
        "--dict",
        "4x4_50",
    ]);
    assert_eq!(same.status.code(), Some(0), "{}", stderr(&same));
    for (extra, needles) in [
        (
            vec![
                "--robot",
                "1:0.06",
                "--world-board",
                board_arg,
                "--dict",
                "5x5_50",
            ],
            vec!["--dict 5x5_50", "floor.json", "DICT_4X4_50"],
        ),
        (
            vec!["--robot", "12:0.06", "--world-board", board_arg],
            vec!["12", "twice"],
        ),
        (
            vec![
                "--robot",
                "1:0.06",
                "--world-board",
                "/nonexistent/floor.json",
            ],
            vec!["/nonexistent/floor.json"],
        ),
    ] {
        let bad = run(&extra);
        let err = stderr(&bad);
        assert_ne!(bad.status.code(), Some(0), "{extra:?}: {err}");
        for n in needles {
            assert!(err.contains(n), "{extra:?}: {n:?} not in {err}");
        }
        assert!(!err.contains("panicked"), "{err}");
    }
}
