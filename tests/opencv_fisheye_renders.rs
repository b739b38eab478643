//! `find_chessboard` against OpenCV's two detectors on rendered fisheye views whose corners are
//! known (fixtures from `tests/opencv/xc_fisheye_renders.py`, area `fisheye_renders`; the 40
//! T265-like views of `render_chessboards --fisheye --lens t265 --views 40`, boards spread to
//! the 190° image circle and tilted up to 60°, and the same 40 poses in low light, `--dim`:
//! ink 8 and paper 70 grey levels with a gradient and vignetting).
//!
//! Checked (issue 17: every view OpenCV finds is found):
//! - every view `findChessboardCorners` (ADAPTIVE_THRESH | NORMALIZE_IMAGE) or
//!   `findChessboardCornersSB` (NORMALIZE_IMAGE | EXHAUSTIVE) finds, ours finds, but for the
//!   views of [`KNOWN_MISSES`] (the list must match exactly);
//! - every board ours finds, OpenCV's or not, lies at the truth: after the calibration
//!   refinement (`refine_corners_adaptive`, as `overcam calibrate`), corners within
//!   [`CORNER_MEAN_PX`] mean of the true ones (either order: the board's half-turn symmetry).
//!   So a view only we find is a real board, not a false positive.

use crate::common;

use nalgebra::Point2;
use overcam::calib::{
    find_chessboard, refine_corners_adaptive, BoardSize, ChessboardParams, CALIB_SUBPIX_CRITERIA,
};
use std::collections::BTreeSet;
use std::path::PathBuf;

/// Views one of OpenCV's detectors finds and ours does not (none now; `fisheye_009.png`, tilted
/// 56° and found by SB only, was one until the early rejection counted foreshortened pairs).
const KNOWN_MISSES: [&str; 0] = [];

/// The same for the low-light views (`--dim`): none.
const KNOWN_MISSES_DIM: [&str; 0] = [];

/// Mean distance of refined corners to the truth, pixels (as `tests/fisheye_truth.rs`).
const CORNER_MEAN_PX: f64 = 0.15;

/// Mean corner distance, in the order that fits better (the board is symmetric under a half
/// turn).
fn mean_error(ours: &[Point2<f64>], truth: &[Point2<f64>]) -> f64 {
    let mean = |it: &mut dyn Iterator<Item = (&Point2<f64>, &Point2<f64>)>| {
        let (s, n) = it.fold((0.0, 0), |(s, n), (a, b)| (s + (a - b).norm(), n + 1));
        s / f64::from(n)
    };
    mean(&mut ours.iter().zip(truth)).min(mean(&mut ours.iter().rev().zip(truth)))
}

#[cfg_attr(
    overcam_missing = "opencv:fisheye_renders",
    ignore = "needs target/opencv/fisheye_renders: bash tests/run.sh"
)]
#[test]
fn every_fisheye_view_opencv_finds_is_found_at_the_truth() {
    check_renders("cases.json", &KNOWN_MISSES);
}

#[cfg_attr(
    overcam_missing = "opencv:fisheye_renders",
    ignore = "needs target/opencv/fisheye_renders: bash tests/run.sh"
)]
#[test]
fn every_low_light_fisheye_view_opencv_finds_is_found_at_the_truth() {
    check_renders("cases-dim.json", &KNOWN_MISSES_DIM);
}

/// The checks of the module doc on one fixture file of area `fisheye_renders`; `known_misses`
/// must be exactly the views OpenCV finds and ours does not.
fn check_renders(fixture_file: &str, known_misses: &[&str]) {
    let Some(dir) = common::opencv_dir("fisheye_renders") else {
        return;
    };
    let fixture = common::read_json(&dir.join(fixture_file));
    let renders = PathBuf::from(fixture["renders"].as_str().unwrap());
    let truth = common::read_json(&renders.join("truth.json"));
    let board = BoardSize {
        cols: fixture["pattern"][0].as_u64().unwrap() as usize,
        rows: fixture["pattern"][1].as_u64().unwrap() as usize,
    };
    let params = ChessboardParams::default();
    let (mut classic, mut sb, mut either, mut ours_found) = (0, 0, 0, 0);
    let mut only_ours = Vec::new();
    let mut missed = BTreeSet::new();
    let mut failures = Vec::new();
    let mut worst: f64 = 0.0;
    for (case, view) in fixture["cases"]
        .as_array()
        .unwrap()
        .iter()
        .zip(truth["views"].as_array().unwrap())
    {
        let file = case["file"].as_str().unwrap();
        assert_eq!(view["file"], file, "fixture and truth list the same views");
        let gray = image::open(renders.join(file))
            .unwrap_or_else(|e| panic!("{file}: {e}"))
            .to_luma8();
        let (c, s) = (case["classic"] == true, case["sb"] == true);
        classic += usize::from(c);
        sb += usize::from(s);
        either += usize::from(c || s);
        let ours = find_chessboard(&gray, board, &params).unwrap();
        let Some(mut corners) = ours else {
            if c || s {
                missed.insert(file.to_string());
                if !known_misses.contains(&file) {
                    failures.push(format!(
                        "{file}: OpenCV finds it (classic {c}, SB {s}), overcam does not"
                    ));
                }
            }
            continue;
        };
        ours_found += 1;
        if !(c || s) {
            only_ours.push(file.to_string());
        }
        refine_corners_adaptive(&gray, &mut corners, board, CALIB_SUBPIX_CRITERIA).unwrap();
        let error = mean_error(&corners, &common::points(&view["corners"]));
        worst = worst.max(error);
        if error > CORNER_MEAN_PX {
            failures.push(format!("{file}: corners {error:.3} px mean from the truth"));
        }
    }
    let n = fixture["cases"].as_array().unwrap().len();
    println!(
        "{fixture_file}: {n} views: OpenCV classic {classic}, SB {sb}, either {either}; overcam {ours_found} \
         (worst mean corner error {worst:.3} px); found only by overcam: {only_ours:?}; \
         missed: {missed:?}"
    );
    let listed: BTreeSet<String> = known_misses.iter().map(|s| s.to_string()).collect();
    assert_eq!(missed, listed, "KNOWN_MISSES is stale");
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
