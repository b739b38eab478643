//! `overcam marker` end to end: runs the binary and checks its files against the library and
//! OpenCV's `generateImageMarker` (fixture area `dictionary`, skipped when absent outside CI).
//!
//! PNGs are compared exactly. `SVG_MM_TOL` = 1e-5 mm: the SVG writes lengths with 6 decimals.
//! Exit codes follow `src/cli/mod.rs`: 2 when the command cannot run (bad id, bad folder).

use crate::common;

use overcam::aruco::{marker_image, Dictionary};
use std::path::Path;
use std::process::{Command, Output};

/// The SVG writes millimetres with 6 decimals, so a length is exact to half a micrometre.
const SVG_MM_TOL: f64 = 1e-5;

fn overcam(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_overcam"))
        .arg("marker")
        .args(args)
        .output()
        .expect("cannot run the overcam binary")
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

fn assert_same_image(ours: &image::GrayImage, theirs: &image::GrayImage, what: &str) {
    assert_eq!(ours.dimensions(), theirs.dimensions(), "{what}: size");
    let diff = ours
        .enumerate_pixels()
        .zip(theirs.pixels())
        .find(|((_, _, a), b)| a != b);
    if let Some(((x, y, a), b)) = diff {
        panic!("{what}: pixel ({x}, {y}) {} vs {}", a.0[0], b.0[0]);
    }
}

#[cfg_attr(
    overcam_missing = "opencv:dictionary",
    ignore = "needs target/opencv/dictionary: bash tests/run.sh"
)]
#[test]
fn png_equals_library_and_opencv() {
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("m.png");
    let out = overcam(&[
        "--dict",
        "DICT_4X4_50",
        "--id",
        "25",
        "--pixels",
        "201",
        "-o",
        file.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let written = image::open(&file).unwrap().to_luma8();
    let d = Dictionary::predefined("4x4_50").unwrap();
    assert_same_image(
        &written,
        &marker_image(d, 25, 201, 1).unwrap(),
        "CLI vs library",
    );
    if let Some(dir) = common::opencv_dir("dictionary") {
        let theirs = image::open(dir.join("images/4x4_50_25_201_1.png"))
            .unwrap()
            .to_luma8();
        assert_same_image(&written, &theirs, "CLI vs OpenCV");
    }
}

#[cfg_attr(
    any(overcam_missing = "data", overcam_missing = "opencv:dictionary"),
    ignore = "needs the shared photographs (OVERCAM_DATA) and target/opencv/dictionary: bash tests/run.sh"
)]
#[test]
fn custom_yaml_dictionary_png_equals_opencv() {
    let (Some(dir), Some(data)) = (common::opencv_dir("dictionary"), common::data_dir()) else {
        return;
    };
    let yml = data.join("opencv-contrib-aruco-tutorial/meta/tutorial_dict.yml");
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("c.png");
    let out = overcam(&[
        "--dict",
        yml.to_str().unwrap(),
        "--id",
        "34",
        "--pixels",
        "333",
        "--border-bits",
        "2",
        "-o",
        file.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let theirs = image::open(dir.join("images/custom_34_333_2.png"))
        .unwrap()
        .to_luma8();
    assert_same_image(
        &image::open(&file).unwrap().to_luma8(),
        &theirs,
        "CLI vs OpenCV",
    );
}

fn attr<'a>(svg: &'a str, name: &str) -> &'a str {
    let key = format!(" {name}=\"");
    let start = svg
        .find(&key)
        .unwrap_or_else(|| panic!("no {name} in {svg}"))
        + key.len();
    let len = svg[start..].find('"').unwrap();
    &svg[start..start + len]
}

#[test]
fn svg_black_square_is_the_requested_size() {
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("m.svg");
    let out = overcam(&[
        "--dict",
        "4x4_50",
        "--id",
        "7",
        "--svg",
        "--size-mm",
        "50",
        "-o",
        file.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let svg = std::fs::read_to_string(&file).unwrap();
    // 4 data cells + 2 border cells = 50 mm, so a cell is 50/6 mm; the quiet zone (default 1 cell)
    // adds 2 cells: width = 50 + 2·50/6 mm, viewBox 8 cells wide.
    let width = attr(&svg, "width");
    let width_mm: f64 = width.strip_suffix("mm").expect(width).parse().unwrap();
    let expected = 50.0 + 2.0 * 50.0 / 6.0;
    assert!(
        (width_mm - expected).abs() < SVG_MM_TOL,
        "width {width} vs {expected} mm"
    );
    let view: Vec<f64> = attr(&svg, "viewBox")
        .split_whitespace()
        .map(|v| v.parse().unwrap())
        .collect();
    assert_eq!(view[2], 8.0, "viewBox width in cells");
    let black_mm = 6.0 * width_mm / view[2];
    assert!(
        (black_mm - 50.0).abs() < SVG_MM_TOL,
        "black square {black_mm} mm"
    );
    let height_mm: f64 = attr(&svg, "height").trim_end_matches("mm").parse().unwrap();
    assert!(
        (height_mm / width_mm - view[3] / view[2]).abs() < 1e-6,
        "aspect of mm size and viewBox differ"
    );
    assert!(
        svg.contains("DICT_4X4_50 id 7 · 50 mm"),
        "label missing:\n{svg}"
    );
}

#[test]
fn bad_id_exits_2_naming_the_dictionary_count() {
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("m.png");
    let out = overcam(&[
        "--dict",
        "4x4_50",
        "--id",
        "50",
        "-o",
        file.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    let err = stderr(&out);
    assert!(err.contains("id 50") && err.contains("50 markers"), "{err}");
    assert!(!file.exists());
}

#[test]
fn missing_output_folder_is_named() {
    let tmp = tempfile::tempdir().unwrap();
    let folder = tmp.path().join("no_such_folder");
    let file = folder.join("m.png");
    let out = overcam(&["--id", "1", "-o", file.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    let err = stderr(&out);
    assert!(
        err.contains(&folder.display().to_string()) && err.contains("does not exist"),
        "{err}"
    );
}

#[test]
fn unknown_dictionary_lists_valid_names() {
    let out = overcam(&["--dict", "4x4_51", "--id", "1", "-o", "unused.png"]);
    assert_eq!(out.status.code(), Some(2));
    let err = stderr(&out);
    assert!(
        err.contains("4x4_51") && err.contains("apriltag_36h11"),
        "{err}"
    );
    assert!(!Path::new("unused.png").exists());
}

#[test]
fn list_prints_every_predefined_dictionary() {
    let out = overcam(&["--list"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let text = String::from_utf8(out.stdout).unwrap();
    let names: Vec<&str> = text
        .lines()
        .skip(1)
        .map(|l| l.split_whitespace().next().unwrap())
        .collect();
    assert_eq!(names, Dictionary::predefined_names());
    assert!(text.contains("DICT_APRILTAG_36h11"), "{text}");
}
