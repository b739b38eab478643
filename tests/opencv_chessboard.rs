//! `find_chessboard` against OpenCV's `findChessboardCorners(gray, size, ADAPTIVE_THRESH |
//! NORMALIZE_IMAGE)` on every shared chessboard photo (fixtures from
//! `tests/opencv/xc_chessboard.py`, on the grey pixels OpenCV saw).
//!
//! Boards of the set's own pattern are also given to `findChessboardCornersSB` (NORMALIZE_IMAGE
//! | EXHAUSTIVE): a board either OpenCV detector finds must be found. Where only SB finds it
//! (classic OpenCV does not), ours is compared with SB's corners as point sets (SB may start
//! at another corner), within the order tolerance.
//!
//! Checked per image: the same found / not-found; the same order (corner by corner, OpenCV's
//! raw corners against ours); after the calibration refinement (`cornerSubPix` 11×11, 30
//! iterations, 0.001 px) on both sides, the distance between the two corner sets.
//!
//! Tolerances:
//! - `ORDER_TOL_SQUARES` = 0.3 of the smallest corner spacing: OpenCV's raw corners are its
//!   quad corners after a 5×5 cornerSubPix, which keeps the integer quad corner when it would
//!   move more than 2 px (a few px off); a wrong order moves a corner by a whole square.
//! - `SUBPIX_MEDIAN_TOL_PX` = 0.05 px and `SUBPIX_MAX_TOL_PX` = 0.2 px: the same refinement
//!   from two starting points a fraction of a pixel apart stops within its 0.001 px step
//!   rule of the same fixed point, except where the 23×23 window reaches neighbouring
//!   corners (small squares), where the fixed point is shallow.
//!
//! Crowded boards: where the squares are smaller than the 23×23 refinement window
//! (`spacing < 2·half-window + 1`, the stereopi set's far boards), the window covers
//! neighbouring corners and the 11×11 refinement has no well-defined fixed point: two starts
//! a fraction of a pixel apart can settle many pixels apart (13 px seen). Their distances
//! count towards the median and are printed, not held to the max bound.
//!
//! Not compared: OpenCV corners that are still integer quad corners after its 11×11
//! cornerSubPix (it keeps the start when the refinement would move more than the window;
//! in udacity calibration15 such a corner sits 19 px off, inside a square).
//!
//! The order is compared on every board, odd×odd (9x7) included: there OpenCV's choice
//! between the two 180°-related orders comes from the order of its quad graph, which
//! `order::odd_odd_start` replays. Exact on the shared photos. The fixture adds odd×odd
//! views that probe the rule from every direction: kind `turned` (the 9x7 photos turned by
//! 90°, 180°, 270° and mirrored; `transform` is applied here to the same grey pixels) and
//! `rendered` (a 9x7 board drawn at 24 angles, both colour phases). There
//! `ODD_ODD_ORDER_MISSES_MAX` = 3 of 139 may come out 180° turned: the replay reads OpenCV's
//! pixel rows from our sub-pixel corners, and where two squares' top corners (or a square's
//! two top corners) lie within about a pixel of the same height, OpenCV's choice comes from
//! pixel rounding of its binarised, dilated squares that our corners cannot see.
//!
//! Even×even boards (4x6, 8x6): OpenCV turns the order by 180° when the first corner of the
//! last row lies above corner 0. Where those two are within `EVEN_EVEN_TIE_PX` = 1 px of the
//! same height (a dome-shaped fisheye board: BoofCV `04`, 0.09 px), its unrefined quad corners
//! decide; there either order is accepted, and the boards are printed.
//!
//! Known misses, listed by name in [`KNOWN_MISSES`] (issue 17, chessboard detection under
//! strong distortion, still open): boards OpenCV finds and we do not on the fisheye sets.
//! The list must match exactly: a listed board we now find, or a new miss, fails the test
//! (listed boards of a set absent from the shared data are not checked).
//!
//! Known difference, reported and allowed: on a wrong, smaller size (8x6 on a 9x6 board)
//! OpenCV sometimes returns a sub-board; we never do.

use crate::common;

use image::GrayImage;
use nalgebra::Point2;
use overcam::calib::{
    find_chessboard, refine_corners, BoardSize, ChessboardParams, CALIB_SUBPIX_CRITERIA,
    CALIB_SUBPIX_HALF_WINDOW,
};
use serde_json::Value;
use std::collections::{BTreeMap, BTreeSet};

/// Fixture images (`<set>__<file>.png`) whose board OpenCV (classic or SB) finds and ours
/// does not.
const KNOWN_MISSES: [&str; 0] = [];

const ORDER_TOL_SQUARES: f64 = 0.3;
const SUBPIX_MEDIAN_TOL_PX: f64 = 0.05;
const SUBPIX_MAX_TOL_PX: f64 = 0.2;
const ODD_ODD_ORDER_MISSES_MAX: usize = 3;
/// How close to level (pixels) OpenCV's 180° test of an even×even board may be for either
/// of the two turned orders to count as OpenCV's.
const EVEN_EVEN_TIE_PX: f64 = 1.0;

/// The fixture's `transform` (see `xc_chessboard.py`): exact turns and mirrors of the pixels.
fn transformed(gray: GrayImage, transform: Option<&str>) -> GrayImage {
    use image::imageops::{flip_horizontal, rotate180, rotate270, rotate90};
    let Some(t) = transform else { return gray };
    let g = if t.starts_with("flip") {
        flip_horizontal(&gray)
    } else {
        gray
    };
    match t.trim_start_matches("flip").trim_start_matches('_') {
        "" => g,
        "rot90" => rotate90(&g),
        "rot180" => rotate180(&g),
        "rot270" => rotate270(&g),
        other => panic!("unknown transform {other}"),
    }
}

/// Median corner-to-corner distance: a wrong order moves most corners by a square, while a
/// single bad OpenCV corner (see `unrefined`) moves one.
fn median_dist(a: &[Point2<f64>], b: &[Point2<f64>]) -> f64 {
    let mut d: Vec<f64> = a.iter().zip(b).map(|(p, q)| (p - q).norm()).collect();
    d.sort_by(f64::total_cmp);
    d[d.len() / 2]
}

/// Smallest distance between neighbouring corners of a row-major board, pixels.
fn min_spacing(c: &[Point2<f64>], board: BoardSize) -> f64 {
    let mut best = f64::MAX;
    for k in 0..c.len() {
        let (r, col) = (k / board.cols, k % board.cols);
        if col + 1 < board.cols {
            best = best.min((c[k + 1] - c[k]).norm());
        }
        if r + 1 < board.rows {
            best = best.min((c[k + board.cols] - c[k]).norm());
        }
    }
    best
}

#[derive(Default)]
struct SetStats {
    images: usize,
    found_agree: usize,
    found_both: usize,
    order_agree: usize,
    dists: Vec<f64>,
}

#[cfg_attr(
    overcam_missing = "opencv:chessboard",
    ignore = "needs target/opencv/chessboard: bash tests/run.sh"
)]
#[test]
fn chessboard_matches_opencv() {
    let Some(dir) = common::opencv_dir("chessboard") else {
        return;
    };
    let fixture = common::read_json(&dir.join("cases.json"));
    let params = ChessboardParams::default();
    let mut stats: BTreeMap<String, SetStats> = BTreeMap::new();
    let mut failures = Vec::new();
    let mut sub_boards = 0;
    let mut odd_odd_misses = Vec::new();
    let mut even_even_ties = Vec::new();
    let mut unrefined = 0;
    let mut missed_known: BTreeSet<String> = BTreeSet::new();
    let mut crowded_dists: Vec<f64> = Vec::new();
    let mut sb_boards = 0;
    let mut sb_only: Vec<String> = Vec::new();
    let mut images: BTreeMap<String, GrayImage> = BTreeMap::new();
    let fixture_pngs: BTreeSet<&str> = fixture["cases"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|c| c["kind"] == "board")
        .filter_map(|c| c["png"].as_str())
        .collect();
    for case in fixture["cases"].as_array().unwrap() {
        let png = case["png"].as_str().unwrap();
        let gray = images
            .entry(png.to_string())
            .or_insert_with(|| {
                image::open(dir.join("images").join(png))
                    .unwrap_or_else(|e| panic!("{png}: {e}"))
                    .to_luma8()
            })
            .clone();
        let kind = case["kind"].as_str().unwrap();
        let transform = case.get("transform").and_then(Value::as_str);
        let gray = transformed(gray, transform);
        let pattern = &case["pattern"];
        let board = BoardSize {
            cols: pattern[0].as_u64().unwrap() as usize,
            rows: pattern[1].as_u64().unwrap() as usize,
        };
        let cv_found = case["found"].as_bool().unwrap();
        let ours =
            find_chessboard(&gray, board, &params).unwrap_or_else(|e| panic!("{png} {board}: {e}"));
        let label = format!("{png} {board} ({kind} {})", transform.unwrap_or(""));
        let key = format!("{} [{kind}]", case["set"].as_str().unwrap());
        let st = stats.entry(key).or_default();
        st.images += 1;
        if kind == "wrong" {
            match (ours.is_some(), cv_found) {
                (true, false) => failures.push(format!(
                    "{label}: overcam found a board of this size, OpenCV did not"
                )),
                (false, true) => sub_boards += 1,
                _ => st.found_agree += 1,
            }
            continue;
        }
        let sb_found = kind == "board"
            && case["sb_found"]
                .as_bool()
                .unwrap_or_else(|| panic!("{png}: the fixture has no sb_found (regenerate it)"));
        if sb_found {
            sb_boards += 1;
        }
        if (cv_found || sb_found)
            && ours.is_none()
            && KNOWN_MISSES.contains(&png)
            && kind == "board"
        {
            println!("{label}: known miss (issue 17)");
            missed_known.insert(png.to_string());
            continue;
        }
        if sb_found && !cv_found {
            // Only SB finds it: ours must too, on SB's corners.
            let Some(ours) = &ours else {
                failures.push(format!(
                    "{label}: findChessboardCornersSB finds it, overcam does not"
                ));
                continue;
            };
            let sb = common::points(&case["sb_corners"]);
            let tol = ORDER_TOL_SQUARES * min_spacing(&sb, board);
            let mut nearest: Vec<f64> = ours
                .iter()
                .map(|p| sb.iter().map(|q| (p - q).norm()).fold(f64::MAX, f64::min))
                .collect();
            nearest.sort_by(f64::total_cmp);
            let med = nearest[nearest.len() / 2];
            if med > tol {
                failures.push(format!(
                    "{label}: found where only SB finds it, {med:.2} px from SB's corners (tolerance {tol:.2})"
                ));
            }
            sb_only.push(format!("{png} ({med:.3} px)"));
            continue;
        }
        if ours.is_some() != cv_found {
            failures.push(format!(
                "{label}: OpenCV found = {cv_found}, overcam found = {}",
                ours.is_some()
            ));
            continue;
        }
        st.found_agree += 1;
        let Some(mut ours) = ours else { continue };
        st.found_both += 1;
        let cv_raw = common::points(&case["corners"]);
        let cv_sub = common::points(&case["subpix"]);
        let spacing = min_spacing(&cv_raw, board);
        let tol = ORDER_TOL_SQUARES * spacing;
        let direct = median_dist(&ours, &cv_raw);
        if direct > tol && (kind == "turned" || kind == "rendered") {
            let turned: Vec<Point2<f64>> = ours.iter().rev().copied().collect();
            if median_dist(&turned, &cv_raw) <= tol {
                odd_odd_misses.push(format!("{label} ({})", case["file"].as_str().unwrap()));
                continue;
            }
        }
        if direct > tol && board.cols.is_multiple_of(2) && board.rows.is_multiple_of(2) {
            // OpenCV turns an even×even board by 180° when the first corner of its last row
            // is above corner 0 (`order::opencv_order`); within EVEN_EVEN_TIE_PX of level,
            // its raw quad corners decide, which ours cannot see.
            let level = (cv_raw[(board.rows - 1) * board.cols].y - cv_raw[0].y).abs();
            let turned: Vec<Point2<f64>> = ours.iter().rev().copied().collect();
            if level < EVEN_EVEN_TIE_PX && median_dist(&turned, &cv_raw) <= tol {
                even_even_ties.push(format!("{label} ({level:.2} px from level)"));
                continue;
            }
        }
        if direct > tol {
            failures.push(format!(
                "{label}: order or position differs by {direct:.2} px (tolerance {tol:.2}); OpenCV corner 0 {:?}, \
                 1 {:?}; overcam corner 0 {:?}, 1 {:?}",
                cv_raw[0], cv_raw[1], ours[0], ours[1]
            ));
            continue;
        }
        st.order_agree += 1;
        let crowded = spacing < (2 * CALIB_SUBPIX_HALF_WINDOW + 1) as f64;
        refine_corners(
            &gray,
            &mut ours,
            CALIB_SUBPIX_HALF_WINDOW,
            CALIB_SUBPIX_CRITERIA,
        )
        .unwrap();
        for ((p, q), raw) in ours.iter().zip(&cv_sub).zip(&cv_raw) {
            if q == raw && q.x.fract() == 0.0 && q.y.fract() == 0.0 {
                // OpenCV kept an integer quad corner that its cornerSubPix would move too far.
                unrefined += 1;
                continue;
            }
            if crowded {
                crowded_dists.push((p - q).norm());
            } else {
                st.dists.push((p - q).norm());
            }
        }
    }
    let mut all = Vec::new();
    println!(
        "set [kind]: images, found/not-found agreeing, found by both, same order, \
         subpix distance median / max (px)"
    );
    for (key, st) in &mut stats {
        st.dists.sort_by(f64::total_cmp);
        let med = st.dists.get(st.dists.len() / 2).copied().unwrap_or(0.0);
        let max = st.dists.last().copied().unwrap_or(0.0);
        println!(
            "{key}: {} images, {} agree, {} found, {} same order, {med:.4} / {max:.4}",
            st.images, st.found_agree, st.found_both, st.order_agree
        );
        all.extend_from_slice(&st.dists);
    }
    // The max bound is on the well-posed corners; the median takes every corner.
    all.sort_by(f64::total_cmp);
    let max = all.last().copied().unwrap_or(0.0);
    crowded_dists.sort_by(f64::total_cmp);
    println!(
        "crowded boards (squares under the refinement window): {} corners, max {:.4} px",
        crowded_dists.len(),
        crowded_dists.last().copied().unwrap_or(0.0)
    );
    all.extend_from_slice(&crowded_dists);
    all.sort_by(f64::total_cmp);
    let med = all.get(all.len() / 2).copied().unwrap_or(0.0);
    println!(
        "all: {} corners, median {med:.4} px, max {max:.4} px (well-posed corners); wrong sizes where OpenCV \
         returned a sub-board (we do not): {sub_boards}; OpenCV corners left unrefined \
         (integer quad corners, not compared): {unrefined}",
        all.len()
    );
    println!(
        "findChessboardCornersSB found {sb_boards} of the boards; {} found by SB and not by the classic detector, found by overcam (median distance to SB's corners): {sb_only:?}",
        sb_only.len()
    );
    println!(
        "odd×odd views in OpenCV's order turned by 180° (at most {ODD_ODD_ORDER_MISSES_MAX}): {}: {:?}",
        odd_odd_misses.len(),
        odd_odd_misses
    );
    println!(
        "even×even boards 180° turned where OpenCV's test is within {EVEN_EVEN_TIE_PX} px of level: {}: {:?}",
        even_even_ties.len(),
        even_even_ties
    );
    assert!(
        odd_odd_misses.len() <= ODD_ODD_ORDER_MISSES_MAX,
        "{} odd×odd views 180° turned: {odd_odd_misses:?}",
        odd_odd_misses.len()
    );
    // Every listed board that is in the fixture must still be missed (a board found now is
    // progress: take it off the list); a set absent from the shared data is not checked.
    let listed: BTreeSet<String> = KNOWN_MISSES
        .iter()
        .filter(|p| fixture_pngs.contains(**p))
        .map(|s| s.to_string())
        .collect();
    assert_eq!(
        missed_known, listed,
        "KNOWN_MISSES is stale: listed boards that were not missed"
    );
    assert!(
        failures.is_empty(),
        "{} failures:\n{}",
        failures.len(),
        failures.join("\n")
    );
    assert!(
        med <= SUBPIX_MEDIAN_TOL_PX,
        "median {med} px > {SUBPIX_MEDIAN_TOL_PX}"
    );
    assert!(
        max <= SUBPIX_MAX_TOL_PX,
        "max {max} px > {SUBPIX_MAX_TOL_PX}"
    );
}
