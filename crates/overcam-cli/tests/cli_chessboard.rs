//! `overcam chessboard` end to end: JSON lines in input order, corners of a synthetic board
//! whose inner corners are known by construction, not-found lines, an error line for an
//! unreadable file (exit code 1, the other images still processed) and bad arguments (2).

use image::{GrayImage, Luma};
use serde_json::Value;
use std::path::Path;
use std::process::Command;

/// Largest distance of a printed corner from the constructed one, pixels (cornerSubPix on a
/// hard-edged synthetic board lands within a few hundredths).
const CORNER_TOL_PX: f64 = 0.1;

/// 9x6 inner corners, 30 px squares, inner corner (c, r) at (60.5 + 30c, 50.5 + 30r), black
/// square at the top-left board corner, on a white 400x300 image.
fn board() -> GrayImage {
    GrayImage::from_fn(400, 300, |x, y| {
        let u = (x as f64 - 60.5) / 30.0 + 1.0;
        let v = (y as f64 - 50.5) / 30.0 + 1.0;
        let inside = u >= 0.0 && v >= 0.0 && u < 10.0 && v < 7.0;
        let black = inside && (u.floor() as i64 + v.floor() as i64) % 2 == 0;
        Luma([if black { 25 } else { 225 }])
    })
}

fn overcam(args: &[&std::ffi::OsStr]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_overcam"))
        .args(args)
        .output()
        .expect("run overcam")
}

fn lines(out: &std::process::Output) -> Vec<Value> {
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("bad JSON line {l:?}: {e}")))
        .collect()
}

fn write_inputs(dir: &Path) -> (std::path::PathBuf, std::path::PathBuf, std::path::PathBuf) {
    let good = dir.join("board.png");
    board().save(&good).unwrap();
    let blank = dir.join("blank.png");
    GrayImage::from_pixel(320, 240, Luma([200]))
        .save(&blank)
        .unwrap();
    let broken = dir.join("broken.png");
    std::fs::write(&broken, b"not an image").unwrap();
    (good, blank, broken)
}

#[test]
fn prints_one_line_per_image_in_order_with_an_error_line() {
    let dir = tempfile::tempdir().unwrap();
    let (good, blank, broken) = write_inputs(dir.path());
    let out = overcam(&[
        "chessboard".as_ref(),
        "--board".as_ref(),
        "9x6".as_ref(),
        blank.as_os_str(),
        good.as_os_str(),
        broken.as_os_str(),
        good.as_os_str(),
    ]);
    assert_eq!(
        out.status.code(),
        Some(1),
        "stderr: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("broken.png"), "stderr: {stderr}");
    let v = lines(&out);
    assert_eq!(v.len(), 4);
    assert_eq!(v[0]["image"], blank.to_str().unwrap());
    assert_eq!(v[0]["found"], false);
    assert!(v[0].get("corners").is_none());
    assert!(v[2]["error"].is_string(), "{}", v[2]);
    assert_eq!(v[2]["image"], broken.to_str().unwrap());
    for line in [&v[1], &v[3]] {
        assert_eq!(line["found"], true, "{line}");
        let corners = line["corners"].as_array().unwrap();
        assert_eq!(corners.len(), 54);
        for (k, c) in corners.iter().enumerate() {
            let (ex, ey) = (60.5 + 30.0 * (k % 9) as f64, 50.5 + 30.0 * (k / 9) as f64);
            let (x, y) = (c[0].as_f64().unwrap(), c[1].as_f64().unwrap());
            assert!(
                (x - ex).abs() < CORNER_TOL_PX && (y - ey).abs() < CORNER_TOL_PX,
                "corner {k}: ({x}, {y}) vs ({ex}, {ey})"
            );
        }
    }
}

#[test]
fn no_subpix_and_threads_give_the_board_too() {
    let dir = tempfile::tempdir().unwrap();
    let (good, _, _) = write_inputs(dir.path());
    let out = overcam(&[
        "chessboard".as_ref(),
        "--board".as_ref(),
        "9X6".as_ref(),
        "--no-subpix".as_ref(),
        "--threads".as_ref(),
        "1".as_ref(),
        good.as_os_str(),
    ]);
    assert_eq!(out.status.code(), Some(0));
    let v = lines(&out);
    assert_eq!(v[0]["found"], true);
    assert_eq!(v[0]["corners"].as_array().unwrap().len(), 54);
}

#[test]
fn bad_board_size_is_a_usage_error() {
    let dir = tempfile::tempdir().unwrap();
    let (good, _, _) = write_inputs(dir.path());
    for bad in ["2x6", "9by6"] {
        let out = overcam(&[
            "chessboard".as_ref(),
            "--board".as_ref(),
            bad.as_ref(),
            good.as_os_str(),
        ]);
        assert_eq!(out.status.code(), Some(2), "--board {bad}");
    }
}
