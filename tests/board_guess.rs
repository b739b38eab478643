//! `guess_board` on boards it was not told about: the markers OpenCV 4.14 detected in the
//! ChArUco fixtures (`target/opencv/charuco/detect.json` and `fisheye.json`: views of four
//! boards warped by known homographies or seen through a 190° fisheye, and the GoPro photos),
//! grouped by the board OpenCV rendered or was given, and overcam's own detections in the
//! GoPro photos. The truth is the board each fixture names; rows are checked against the
//! smallest board that holds the ids seen, which is what the guess promises.

use crate::common;
use overcam::aruco::{guess_board, Detector, DetectorParameters, Dictionary, GuessedBoard, Marker};
use serde_json::Value;
use std::collections::BTreeMap;

fn markers_of(case: &Value) -> Vec<Marker> {
    let ids = case["marker_ids"].as_array().unwrap();
    let corners = case["marker_corners"].as_array().unwrap();
    ids.iter()
        .zip(corners)
        .map(|(id, c)| {
            let p = common::points(c);
            Marker {
                id: id.as_u64().unwrap() as u32,
                corners: [p[0], p[1], p[2], p[3]],
                hamming: 0,
                inverted: false,
            }
        })
        .collect()
}

/// Whether the views show a marker of the first and of the last row pair of the board, so
/// that the smallest board holding the ids seen is the printed one (pyCamSet's close-ups of a
/// 20x20 board do not: ids 13..194 of 0..199).
fn shows_first_and_last_rows(board: &Value, seen: &[u32]) -> bool {
    let sq = board["squares"].as_array().unwrap();
    let (w, h) = (
        sq[0].as_u64().unwrap() as u32,
        sq[1].as_u64().unwrap() as u32,
    );
    let first = board["first_id"].as_u64().unwrap() as u32;
    let (lo, hi) = (seen[0], seen[seen.len() - 1]);
    lo - first < w / 2 && (first + w * h / 2 - 1 - hi) < w / 2
}

/// The board a fixture names, as the guess would state it: the smallest board that holds the
/// ids seen (first id and rows from the smallest and largest ids), the layout flag only where
/// it changes the board (even rows).
fn expected(board: &Value) -> (u32, u32, bool, u32, f64) {
    let sq = board["squares"].as_array().unwrap();
    let (w, h) = (
        sq[0].as_u64().unwrap() as u32,
        sq[1].as_u64().unwrap() as u32,
    );
    let legacy = board["legacy"].as_bool().unwrap() && h % 2 == 0;
    let first = board["first_id"].as_u64().unwrap() as u32;
    let ratio = board["marker_length"].as_f64().unwrap() / board["square_length"].as_f64().unwrap();
    (w, h, legacy, first, ratio)
}

fn check(name: &str, views: &[Vec<Marker>], board: &Value, ratio_tolerance: f64) {
    let dict = Dictionary::predefined(board["dict"].as_str().unwrap()).unwrap();
    let mut seen: Vec<u32> = views.iter().flatten().map(|m| m.id).collect();
    seen.sort_unstable();
    seen.dedup();
    let (w, h, legacy, first, ratio) = expected(board);
    let full = shows_first_and_last_rows(board, &seen);
    let guess = match guess_board(views, dict) {
        Ok(guess) => guess,
        // Rows never seen: shifted boards can explain the photos equally, and the guess must
        // say so rather than pick one (pyCamSet's close-ups: first id 9 or 10).
        Err(e) if !full && e.to_string().contains("do not tell them apart") => {
            eprintln!("{name}: {e}");
            return;
        }
        Err(e) => panic!("{name}: {e}"),
    };
    let GuessedBoard::Charuco {
        squares,
        legacy: l,
        first_id,
        marker_ratio,
    } = guess.best.board
    else {
        panic!("{name}: guessed {}", guess.best.board);
    };
    eprintln!(
        "{name}: {} ({} of {} markers, rms {:.3} sides); next: {}",
        guess.best.board,
        guess.best.inliers,
        guess.best.tested,
        guess.best.rms_sides,
        guess
            .runners_up
            .first()
            .map_or("none".into(), |c| format!("{} ({})", c.board, c.inliers))
    );
    if full {
        assert_eq!(
            (squares, l, first_id),
            ((w, h), legacy, first),
            "{name}: {}",
            guess.best.board
        );
    } else {
        // Rows never seen cannot be told apart from rows that are not there: the guess is
        // the part of the printed board that holds the ids seen, as wide as the print.
        assert_eq!(squares.0, w, "{name}: {}", guess.best.board);
        assert!(
            squares.1 <= h && first_id >= first && first_id <= seen[0],
            "{name}: {}",
            guess.best.board
        );
        assert!(
            guess.best.inliers * 100 >= guess.best.tested * 95,
            "{name}: {} of {} detections explained",
            guess.best.inliers,
            guess.best.tested
        );
    }
    assert!(
        (marker_ratio - ratio).abs() <= ratio_tolerance,
        "{name}: ratio {marker_ratio:.4}, board {ratio:.4}"
    );
}

#[cfg_attr(
    any(overcam_missing = "data", overcam_missing = "opencv:charuco"),
    ignore = "needs target/opencv/charuco: bash tests/run.sh"
)]
#[test]
fn boards_of_opencv_detections_are_recovered() {
    let Some(dir) = common::opencv_dir("charuco") else {
        return;
    };
    // Views grouped by the board they show (its JSON text as the key).
    let mut groups: BTreeMap<String, (Value, Vec<Vec<Marker>>)> = BTreeMap::new();
    for file in ["detect.json", "fisheye.json"] {
        for case in common::read_json(&dir.join(file)).as_array().unwrap() {
            let image = case["image"].as_str().unwrap();
            let kind = if image.starts_with("data:") {
                "photos"
            } else if image.contains("fisheye") {
                "fisheye"
            } else {
                "views"
            };
            let key = format!("{kind} {}", case["board"]);
            groups
                .entry(key)
                .or_insert_with(|| (case["board"].clone(), Vec::new()))
                .1
                .push(markers_of(case));
        }
    }
    assert_eq!(groups.len(), 8, "{:?}", groups.keys());
    for (name, (board, views)) in &groups {
        // Rendered views: the ratio to 0.02. The GoPro photos show a screen through a wide
        // lens; the sources measured about 0.77 for the printed 0.8.
        let tolerance = if name.starts_with("photos") {
            0.05
        } else {
            0.02
        };
        check(name, views, board, tolerance);
    }
}

#[cfg_attr(
    overcam_missing = "data",
    ignore = "needs the shared photos (OVERCAM_DATA)"
)]
#[test]
fn gopro_photos_name_their_board() {
    let Some(data) = common::data_dir() else {
        return;
    };
    let dir = data.join("pycalib-gopro-charuco");
    let dict = Dictionary::predefined("DICT_4X4_250").unwrap();
    let mut det = Detector::new(dict.clone(), DetectorParameters::default()).unwrap();
    let views: Vec<Vec<Marker>> = (1..=9)
        .map(|k| {
            let path = dir.join(format!("{k:08}.jpg"));
            let gray = overcam::image_io::open_gray(&path).unwrap();
            det.detect(&gray).unwrap().markers
        })
        .collect();
    // SOURCES.md: 18x9 squares, ids 0-80, caption 15 mm / 12 mm, measured ratio about 0.77.
    let board = serde_json::json!({"squares": [18, 9], "square_length": 1.0,
        "marker_length": 0.77, "dict": "DICT_4X4_250", "legacy": false, "first_id": 0});
    check("gopro (overcam's markers)", &views, &board, 0.04);
}
