//! `overcam demo` end to end: its help, refused arguments and output folders (exit code 2
//! with the path named, before any run), and one short real run (one seed, the camera at
//! 1 Hz to keep the debug build near 20 s) whose table, `results.json` and PNGs are checked
//! for shape, not for values (the experiment's own tests check those).

use serde_json::Value;
use std::path::Path;
use std::process::{Command, Output};

fn overcam(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_overcam"))
        .arg("demo")
        .args(args)
        .output()
        .expect("run overcam")
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

#[test]
fn help_names_every_option() {
    let out = overcam(&["--help"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let help = String::from_utf8_lossy(&out.stdout);
    for opt in ["--out", "--seeds", "--camera-fps", "--threads"] {
        assert!(help.contains(opt), "{opt} missing from\n{help}");
    }
}

#[test]
fn an_out_path_that_is_a_file_fails_naming_it() {
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("not-a-folder");
    std::fs::write(&file, b"x").unwrap();
    let out = overcam(&["--seeds", "1", "--out", file.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(stderr(&out).contains("not-a-folder"), "{}", stderr(&out));
    assert!(out.stdout.is_empty(), "a table despite the error");
}

#[test]
fn an_out_folder_under_a_file_fails_naming_it() {
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("plain-file");
    std::fs::write(&file, b"x").unwrap();
    let target = file.join("demo");
    let out = overcam(&["--seeds", "1", "--out", target.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(stderr(&out).contains("plain-file"), "{}", stderr(&out));
}

#[test]
fn bad_numbers_are_refused() {
    for args in [
        ["--seeds", "0"],
        ["--camera-fps", "0"],
        ["--camera-fps", "nan"],
        ["--threads", "0"],
    ] {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("out");
        let mut all = args.to_vec();
        all.extend(["--out", dir.to_str().unwrap()]);
        let out = overcam(&all);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {}", stderr(&out));
        assert!(stderr(&out).contains(args[0]), "{args:?}: {}", stderr(&out));
    }
}

fn png_size(path: &Path) -> (u32, u32) {
    let img = image::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    (img.width(), img.height())
}

#[test]
fn one_seed_writes_the_table_results_json_and_plots() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("nested").join("demo");
    let out = overcam(&[
        "--seeds",
        "1",
        "--camera-fps",
        "1",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let table = String::from_utf8_lossy(&out.stdout);
    for row in [
        "final position error, median (mm)",
        "final heading error, max (°)",
        "heading error after the",
        "min clearance",
        "runs with collisions / runs",
        "camera frames the localizer saw the robot in",
    ] {
        assert!(table.contains(row), "{row} missing from\n{table}");
    }
    let json: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("results.json")).unwrap()).unwrap();
    for c in ["odometry", "camera"] {
        let s = &json["conditions"][c];
        for stat in ["final_position_error_mm", "final_heading_error_deg"] {
            for k in ["median", "max"] {
                assert!(s[stat][k].is_number(), "{c}.{stat}.{k}: {s}");
            }
        }
        assert!(s["collisions"].is_u64(), "{c}: {s}");
    }
    assert_eq!(json["runs"].as_array().map(Vec::len), Some(2), "{json}");
    assert_eq!(
        png_size(&dir.join("arena.png")),
        overcam_sim::plot::ARENA_PLOT_SIZE_PX
    );
    assert_eq!(
        png_size(&dir.join("errors.png")),
        overcam_sim::plot::ERROR_PLOT_SIZE_PX
    );
    assert!(stderr(&out).contains("results.json"), "{}", stderr(&out));
}
