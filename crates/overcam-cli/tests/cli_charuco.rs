//! `overcam board` and `overcam charuco` end to end: the binary's PNG equals the library's and
//! OpenCV's `generateImage` (fixture area `charuco`), its SVG has the board's true size, a
//! printed board is found again through its description file, the shared ChArUco photos give
//! OpenCV's ids, and bad input is refused with a message naming it.

use crate::common;

use std::process::{Command, Output};

fn overcam(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_overcam"))
        .args(args)
        .output()
        .expect("cannot run the overcam binary")
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

fn lines(out: &Output) -> Vec<serde_json::Value> {
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{l}: {e}")))
        .collect()
}

const BOARD: [&str; 8] = [
    "--squares",
    "7x5",
    "--square",
    "0.04",
    "--marker",
    "0.03",
    "--dictionary",
    "DICT_5X5_100",
];

#[cfg_attr(
    overcam_missing = "opencv:charuco",
    ignore = "needs target/opencv/charuco: bash tests/run.sh"
)]
#[test]
fn board_png_equals_opencv_generate_image() {
    let Some(dir) = common::opencv_dir("charuco") else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let png = tmp.path().join("b.png");
    let mut args = vec!["board", "charuco"];
    args.extend(BOARD);
    args.extend([
        "--out",
        png.to_str().unwrap(),
        "--pixels",
        "1000x1000",
        "--margin-px",
        "10",
    ]);
    let out = overcam(&args);
    assert!(out.status.success(), "{}", stderr(&out));
    let ours = image::open(&png).unwrap().to_luma8();
    // xc_charuco.py's board 1 is this board.
    let theirs = image::open(dir.join("images/charuco1_1000x1000_m10_b1.png"))
        .unwrap()
        .to_luma8();
    assert_eq!(ours.dimensions(), theirs.dimensions());
    let differing = ours
        .pixels()
        .zip(theirs.pixels())
        .filter(|(a, b)| a != b)
        .count();
    assert_eq!(differing, 0, "pixels differing from OpenCV's generateImage");
}

#[test]
fn board_svg_has_the_true_size_and_is_found_again() {
    let tmp = tempfile::tempdir().unwrap();
    let svg = tmp.path().join("b.svg");
    let desc = tmp.path().join("b.json");
    let mut args = vec!["board", "charuco"];
    args.extend(BOARD);
    args.extend([
        "--out",
        svg.to_str().unwrap(),
        "--margin-mm",
        "10",
        "--describe",
        desc.to_str().unwrap(),
    ]);
    let out = overcam(&args);
    assert!(out.status.success(), "{}", stderr(&out));
    let text = std::fs::read_to_string(&svg).unwrap();
    // 7 x 40 mm + 2 x 10 mm margin.
    assert!(text.contains(r#"width="300mm""#), "{}", &text[..300]);
    assert_eq!(
        text.matches("<rect x=").count(),
        18,
        "black squares of a 7x5 board"
    );
    assert!(text.contains("DICT_5X5_100"));

    // A PNG of the same board at 300 dpi, detected through the description file.
    let png = tmp.path().join("b.png");
    let mut args = vec!["board", "charuco"];
    args.extend(BOARD);
    args.extend(["--out", png.to_str().unwrap()]);
    let out = overcam(&args);
    assert!(out.status.success(), "{}", stderr(&out));
    let out = overcam(&[
        "charuco",
        "--board",
        desc.to_str().unwrap(),
        png.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let found = lines(&out);
    assert_eq!(found.len(), 1);
    assert_eq!(found[0]["charuco_ids"].as_array().unwrap().len(), 24);
    assert_eq!(found[0]["marker_ids"].as_array().unwrap().len(), 17);
}

/// `--refine accurate` finds the corners of a marker painted over, which OpenCV's mode drops.
#[test]
fn refine_accurate_finds_the_corners_of_a_hidden_marker() {
    let tmp = tempfile::tempdir().unwrap();
    let png = tmp.path().join("hidden.png");
    let dict = overcam::aruco::Dictionary::predefined("DICT_5X5_100")
        .unwrap()
        .clone();
    let board = overcam::aruco::CharucoBoard::new((7, 5), 0.04, 0.03, dict).unwrap();
    // 60 px squares, 40 px margin: marker 0 fills square (1, 0), pixels 100..160 x 40..100.
    let mut img = board.image(7 * 60 + 80, 5 * 60 + 80, 40, 1).unwrap();
    for y in 52..88 {
        for x in 112..148 {
            img.put_pixel(x, y, image::Luma([128]));
        }
    }
    img.save(&png).unwrap();
    let count = |extra: &[&str]| {
        let mut args = vec!["charuco"];
        args.extend(BOARD);
        args.extend(extra);
        args.push(png.to_str().unwrap());
        let out = overcam(&args);
        assert!(out.status.success(), "{}", stderr(&out));
        lines(&out)[0]["charuco_ids"].as_array().unwrap().len()
    };
    // Marker 0 touches corners 0 and 1.
    assert_eq!(count(&[]), 22);
    assert_eq!(count(&["--refine", "accurate"]), 24);
}

#[test]
fn grid_and_chessboard_boards_are_drawn() {
    let tmp = tempfile::tempdir().unwrap();
    let grid = tmp.path().join("g.svg");
    let out = overcam(&[
        "board",
        "grid",
        "--markers",
        "4x3",
        "--marker",
        "0.05",
        "--separation",
        "0.01",
        "--dictionary",
        "DICT_4X4_50",
        "--out",
        grid.to_str().unwrap(),
        "--margin-mm",
        "5",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    // 4 x 50 + 3 x 10 + 2 x 5 mm.
    assert!(std::fs::read_to_string(&grid)
        .unwrap()
        .contains(r#"width="240mm""#));
    let chess = tmp.path().join("c.png");
    let out = overcam(&[
        "board",
        "chessboard",
        "--squares",
        "10x7",
        "--square",
        "0.02",
        "--out",
        chess.to_str().unwrap(),
        "--pixels",
        "1100x800",
        "--margin-px",
        "50",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let img = image::open(&chess).unwrap().to_luma8();
    let found = overcam::calib::find_chessboard(
        &img,
        "9x6".parse().unwrap(),
        &overcam::calib::ChessboardParams::default(),
    )
    .unwrap();
    assert!(found.is_some(), "the printed chessboard is not found");
}

#[cfg_attr(
    any(overcam_missing = "data", overcam_missing = "opencv:charuco"),
    ignore = "needs the shared photographs (OVERCAM_DATA) and target/opencv/charuco: bash tests/run.sh"
)]
#[test]
fn photos_give_opencvs_ids() {
    let (Some(dir), Some(data)) = (common::opencv_dir("charuco"), common::data_dir()) else {
        return;
    };
    let cases = common::read_json(&dir.join("detect.json"));
    let photos: Vec<&serde_json::Value> = cases
        .as_array()
        .unwrap()
        .iter()
        .filter(|c| c["image"].as_str().unwrap().starts_with("data:pycalib"))
        .collect();
    assert!(photos.len() >= 9);
    let paths: Vec<String> = photos
        .iter()
        .map(|c| {
            let rel = c["image"].as_str().unwrap().trim_start_matches("data:");
            data.join(rel).to_str().unwrap().to_string()
        })
        .collect();
    let mut args = vec![
        "charuco",
        "--squares",
        "18x9",
        "--square",
        "0.015",
        "--marker",
        "0.012",
        "--dictionary",
        "DICT_4X4_250",
    ];
    args.extend(paths.iter().map(String::as_str));
    let out = overcam(&args);
    assert!(out.status.success(), "{}", stderr(&out));
    for (line, case) in lines(&out).iter().zip(&photos) {
        assert_eq!(
            line["charuco_ids"], case["charuco_ids"],
            "{}",
            case["image"]
        );
        let mut ours: Vec<u64> = line["marker_ids"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_u64().unwrap())
            .collect();
        let mut theirs: Vec<u64> = case["marker_ids"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_u64().unwrap())
            .collect();
        ours.sort_unstable();
        theirs.sort_unstable();
        assert_eq!(ours, theirs, "{}", case["image"]);
    }
}

#[test]
fn bad_input_is_refused_with_the_reason() {
    let tmp = tempfile::tempdir().unwrap();
    // A marker not smaller than its square.
    let out = overcam(&[
        "board",
        "charuco",
        "--squares",
        "5x5",
        "--square",
        "0.03",
        "--marker",
        "0.03",
        "--dictionary",
        "DICT_4X4_50",
        "--out",
        tmp.path().join("x.svg").to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        stderr(&out).contains("smaller than the square"),
        "{}",
        stderr(&out)
    );
    // More markers than the dictionary has.
    let out = overcam(&[
        "board",
        "charuco",
        "--squares",
        "12x9",
        "--square",
        "0.03",
        "--marker",
        "0.02",
        "--dictionary",
        "DICT_4X4_50",
        "--out",
        tmp.path().join("x.svg").to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        stderr(&out).contains("not in DICT_4X4_50"),
        "{}",
        stderr(&out)
    );
    // A board file that is not one.
    let bad = tmp.path().join("bad.json");
    std::fs::write(&bad, r#"{"kind": "charuco", "squares": [5]}"#).unwrap();
    let out = overcam(&["charuco", "--board", bad.to_str().unwrap(), "x.png"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("bad.json"), "{}", stderr(&out));
    // One unreadable image among good ones: it is named, the others still run.
    let png = tmp.path().join("b.png");
    let mut args = vec!["board", "charuco"];
    args.extend(BOARD);
    args.extend(["--out", png.to_str().unwrap()]);
    assert!(overcam(&args).status.success());
    let missing = tmp.path().join("missing.png");
    let mut args = vec!["charuco"];
    args.extend(BOARD);
    args.extend([missing.to_str().unwrap(), png.to_str().unwrap()]);
    let out = overcam(&args);
    assert_eq!(out.status.code(), Some(1));
    assert!(stderr(&out).contains("missing.png"), "{}", stderr(&out));
    let found = lines(&out);
    assert!(found[0].get("error").is_some());
    assert_eq!(found[1]["charuco_ids"].as_array().unwrap().len(), 24);
}

/// `overcam calibrate --charuco` on the shared GoPro ChArUco photos: every photo is a view and
/// the focal lengths are OpenCV's `calibrateCameraCharucoExtended` ones within 0.5 % (standard
/// model) and its `fisheye.calibrate` ones (fisheye model).
#[cfg_attr(
    any(overcam_missing = "data", overcam_missing = "opencv:charuco"),
    ignore = "needs the shared photographs (OVERCAM_DATA) and target/opencv/charuco: bash tests/run.sh"
)]
#[test]
fn calibrate_charuco_matches_opencv() {
    let (Some(dir), Some(data)) = (common::opencv_dir("charuco"), common::data_dir()) else {
        return;
    };
    let fixture = common::read_json(&dir.join("calibrate.json"));
    let set = &fixture[0];
    let photos = data.join(set["set"].as_str().unwrap());
    let tmp = tempfile::tempdir().unwrap();
    for model in ["standard", "fisheye"] {
        let out_file = tmp.path().join(format!("{model}.yaml"));
        let out = overcam(&[
            "calibrate",
            "--charuco",
            "18x9",
            "--square",
            "0.015",
            "--marker",
            "0.012",
            "--dictionary",
            "DICT_4X4_250",
            "--model",
            model,
            "--out",
            out_file.to_str().unwrap(),
            photos.to_str().unwrap(),
        ]);
        assert!(out.status.success(), "{}", stderr(&out));
        let summary: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(summary["views_used"], set["views"], "{model}");
        let k = &summary["camera_matrix"];
        let want = &set["models"][model]["camera_matrix"];
        for (r, c) in [(0, 0), (1, 1)] {
            let (a, b) = (k[r][c].as_f64().unwrap(), want[r][c].as_f64().unwrap());
            assert!(
                (a / b - 1.0).abs() <= 0.005,
                "{model}: K[{r}][{c}] {a} vs OpenCV {b}"
            );
        }
        assert!(out_file.is_file());
    }
    // A ChArUco calibration needs the marker and the dictionary.
    let out = overcam(&[
        "calibrate",
        "--charuco",
        "18x9",
        "--square",
        "0.015",
        photos.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
}

/// A board declared with the wrong layout gives no corners, and stderr says why and what to try.
#[test]
fn a_wrong_layout_is_explained() {
    let tmp = tempfile::tempdir().unwrap();
    let png = tmp.path().join("b.png");
    let board = [
        "--squares",
        "6x4",
        "--square",
        "0.04",
        "--marker",
        "0.03",
        "--dictionary",
        "DICT_4X4_50",
    ];
    let mut args = vec!["board", "charuco"];
    args.extend(board);
    args.extend(["--out", png.to_str().unwrap()]);
    assert!(overcam(&args).status.success());
    let mut args = vec!["charuco", "--legacy"];
    args.extend(board);
    args.push(png.to_str().unwrap());
    let out = overcam(&args);
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(lines(&out)[0]["charuco_ids"].as_array().unwrap().len(), 0);
    assert!(stderr(&out).contains("--legacy"), "{}", stderr(&out));
}

/// A board declared with the wrong dictionary finds none of its markers, and stderr says which
/// board was looked for and how to name the one in the photo.
#[test]
fn a_wrong_dictionary_is_explained() {
    let tmp = tempfile::tempdir().unwrap();
    let png = tmp.path().join("b.png");
    let board = ["--squares", "6x4", "--square", "0.04", "--marker", "0.03"];
    let mut args = vec!["board", "charuco"];
    args.extend(board);
    args.extend([
        "--dictionary",
        "DICT_4X4_50",
        "--out",
        png.to_str().unwrap(),
    ]);
    assert!(overcam(&args).status.success());
    let mut args = vec!["charuco"];
    args.extend(board);
    args.extend(["--dictionary", "DICT_5X5_50", png.to_str().unwrap()]);
    let out = overcam(&args);
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(lines(&out)[0]["marker_ids"].as_array().unwrap().len(), 0);
    let err = stderr(&out);
    assert!(
        err.contains("b.png") && err.contains("no marker of the board (ids 0..11 of 5x5_50)"),
        "{err}"
    );
    assert!(err.contains("overcam board guess"), "{err}");
}
