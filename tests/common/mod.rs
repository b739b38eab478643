//! Shared helpers for the integration tests: where the shared photographs and the OpenCV
//! fixtures live, and the rule that under `CI=true` a missing one is a failure, never a skip.
#![allow(dead_code)]

use std::path::PathBuf;

/// The library's fixed proptest seed and seeded generator, and its shared strategies (both
/// files name only proptest and nalgebra).
#[path = "../../src/test_seed.rs"]
pub mod test_seed;
#[path = "../../src/test_strategies.rs"]
pub mod test_strategies;

/// True when running under CI (`CI=true`), where nothing may be skipped.
pub fn in_ci() -> bool {
    std::env::var("CI").map(|v| v == "true").unwrap_or(false)
}

/// The workspace root (the folder of `Cargo.lock`): the tests of the library and of the
/// member crates under `crates/` (which include this module by path) read the same files.
pub fn root() -> PathBuf {
    let manifest = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    manifest
        .ancestors()
        .find(|dir| dir.join("Cargo.lock").is_file())
        .map_or_else(|| manifest.clone(), PathBuf::from)
}

/// The shared photographs (`OVERCAM_DATA`, default `../shared/data`). `None` means skip the
/// test; under CI a missing folder panics.
pub fn data_dir() -> Option<PathBuf> {
    let dir = std::env::var_os("OVERCAM_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| root().join("../shared/data"));
    if dir.join("README.md").is_file() {
        // Absolute, so that paths built from it (symlinks in temporary folders, arguments to
        // the binary) do not depend on the working directory: OVERCAM_DATA may be relative.
        return Some(dir.canonicalize().unwrap_or(dir));
    }
    missing(&format!("shared data folder {}", dir.display()))
}

/// The folder that `tests/opencv/crosscheck.py` wrote for one area (`OVERCAM_OPENCV`, default
/// `target/opencv`), e.g. `opencv_dir("camera")`. `None` means skip; under CI, panics.
pub fn opencv_dir(area: &str) -> Option<PathBuf> {
    let base = std::env::var_os("OVERCAM_OPENCV")
        .map(PathBuf::from)
        .unwrap_or_else(|| root().join("target/opencv"));
    let dir = base.join(area);
    if dir.join("done").is_file() {
        return Some(dir);
    }
    missing(&format!(
        "OpenCV fixtures {} (run `bash tests/run.sh`, which generates them)",
        dir.display()
    ))
}

/// The Python of the test venv, with the pinned OpenCV (`.venv`, created by `tests/run.sh`).
/// `None` means skip; under CI, panics.
pub fn venv_python() -> Option<PathBuf> {
    let python = root().join(".venv/bin/python");
    if python.is_file() {
        return Some(python);
    }
    missing(&format!(
        "Python venv with OpenCV {} (run `bash tests/run.sh`, which creates it)",
        python.display()
    ))
}

fn missing(what: &str) -> Option<PathBuf> {
    if in_ci() {
        panic!("CI=true and the {what} is missing: a cross-check may not be skipped in CI");
    }
    eprintln!("SKIPPED (not in CI): the {what} is missing");
    None
}

/// Reads a JSON fixture file.
pub fn read_json(path: &std::path::Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("cannot read fixture {}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("bad JSON in {}: {e}", path.display()))
}

/// A JSON list of `[x, y]` pairs (pixels) as vectors; panics on another shape (fixture bug).
pub fn points2(v: &serde_json::Value) -> Vec<nalgebra::Vector2<f64>> {
    v.as_array()
        .unwrap_or_else(|| panic!("not a point list: {v}"))
        .iter()
        .map(|p| {
            let c = |i: usize| p[i].as_f64().unwrap_or_else(|| panic!("bad point {p}"));
            nalgebra::Vector2::new(c(0), c(1))
        })
        .collect()
}

/// A localizer for the small synthetic server scenes: a 160x120 pinhole camera (f = 300 px),
/// DICT_4X4_50, world marker 0, robot 1 on the floor, 5 cm markers.
pub fn small_localizer() -> overcam::localize::Localizer {
    use overcam::aruco::{Detector, DetectorParameters, Dictionary};
    use overcam::camera::{CameraModel, Distortion, Intrinsics};
    use overcam::localize::{Localizer, LocalizerConfig, RobotSpec};
    let camera = CameraModel::new(
        Intrinsics::new(300.0, 300.0, 79.5, 59.5, 0.0).unwrap(),
        Distortion::from_coeffs(&[0.0; 5]).unwrap(),
    )
    .unwrap();
    let detector = Detector::new(
        Dictionary::predefined("4x4_50").unwrap().clone(),
        DetectorParameters::default(),
    )
    .unwrap();
    let config = LocalizerConfig::new(
        0,
        vec![RobotSpec::new(1, 0.0)],
        overcam::pose::MarkerLengths::uniform(0.05).unwrap(),
    );
    Localizer::new(camera, detector, config).unwrap()
}

/// OpenCV FileStorage YAML for a 400x300 pinhole camera without distortion (f = 500 px).
pub const PINHOLE_400X300_YAML: &str = "%YAML:1.0
---
image_width: 400
image_height: 300
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 500., 0., 199.5, 0., 500., 149.5, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ 0., 0., 0., 0., 0. ]
";

/// The views of a calibration fixture: its board (`cols`, `rows`, `square` or `square_m`)
/// at every view's `corners` (pixels).
pub fn board_views(fixture: &serde_json::Value) -> Vec<overcam::calib::View> {
    let b = &fixture["board"];
    let cols = b["cols"].as_u64().unwrap() as usize;
    let rows = b["rows"].as_u64().unwrap() as usize;
    let square = b["square"]
        .as_f64()
        .or_else(|| b["square_m"].as_f64())
        .unwrap();
    let object = overcam::calib::board_object_points(cols, rows, square);
    fixture["views"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| overcam::calib::View {
            object_points: object.clone(),
            image_points: points2(&v["corners"]),
        })
        .collect()
}

/// The `image_size` of a fixture.
pub fn image_size(fixture: &serde_json::Value) -> overcam::camera::ImageSize {
    let s = &fixture["image_size"];
    overcam::camera::ImageSize::new(s[0].as_u64().unwrap() as u32, s[1].as_u64().unwrap() as u32)
        .unwrap()
}

/// A child process killed (and reaped) when dropped, so that a failing test leaves no server.
pub struct Killed(pub std::process::Child);

impl Drop for Killed {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Starts `overcam localize ARGS --serve 127.0.0.1:0` and returns it with the address it
/// reports on stderr (`overcam: listening on ADDR`, within 60 s); stdout is discarded.
pub fn start_pose_server(overcam: &str, args: &[&str]) -> (Killed, String) {
    use std::io::BufRead;
    let mut child = std::process::Command::new(overcam)
        .arg("localize")
        .args(args)
        .args(["--serve", "127.0.0.1:0"])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("start overcam localize");
    let stderr = child.stderr.take().expect("piped stderr");
    let child = Killed(child);
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in std::io::BufReader::new(stderr)
            .lines()
            .map_while(Result::ok)
        {
            let _ = tx.send(line);
        }
    });
    loop {
        let line = rx
            .recv_timeout(std::time::Duration::from_secs(60))
            .expect("overcam reports `listening on ADDR` on stderr");
        if let Some(a) = line.strip_prefix("overcam: listening on ") {
            return (child, a.trim().to_string());
        }
    }
}

/// A fixture's corner list (`[[x, y], ...]`, pixels) as points.
pub fn points(v: &serde_json::Value) -> Vec<nalgebra::Point2<f64>> {
    v.as_array()
        .expect("corner list")
        .iter()
        .map(|p| nalgebra::Point2::new(p[0].as_f64().unwrap(), p[1].as_f64().unwrap()))
        .collect()
}
