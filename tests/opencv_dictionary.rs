//! Dictionaries, marker images and identification against OpenCV 4.14
//! (fixtures: `tests/opencv/xc_dictionary.py`, area `dictionary`).
//!
//! Everything here is deterministic, so every comparison is exact (no tolerances):
//! - the committed tables, with the rotations overcam derives, equal OpenCV's `bytesList` byte for
//!   byte, and markerSize / maxCorrectionBits / count agree, for all 22 predefined dictionaries
//!   and the tutorial's custom YAML dictionary;
//! - `marker_image` equals `generateImageMarker` pixel for pixel (sides 6 … 333 px, borders 1
//!   and 2), and refuses exactly the sizes OpenCV refuses;
//! - `identify` and `distance_to_id` give OpenCV's answers on rotated, corrupted and random bits.
//!
//! The bytes are packed here with OpenCV's rule (`getByteListFromBits`: cells row-major, each
//! byte filled from the LSB side so its first cell is the MSB, the last byte right-aligned),
//! written independently of the library. `conventions_*` pins the bit order, polarity and
//! rotation direction with DICT_4X4_50 marker 0 as printed in OpenCV's source table, without a
//! fixture.

use crate::common;

use overcam::aruco::{marker_image, Dictionary, MarkerBits};
use serde_json::Value;
use std::path::Path;

/// Cell (row, col) of a code of n cells per side, white = true (the library's documented order).
fn cell(code: u64, n: usize, row: usize, col: usize) -> bool {
    code >> (n * n - 1 - (row * n + col)) & 1 == 1
}

/// OpenCV's `getByteListFromBits` for one rotation.
fn opencv_bytes(code: u64, n: usize) -> Vec<u8> {
    let mut bytes = Vec::new();
    let (mut byte, mut filled) = (0u8, 0);
    for r in 0..n {
        for c in 0..n {
            byte = (byte << 1) | u8::from(cell(code, n, r, c));
            filled += 1;
            if filled == 8 {
                bytes.push(byte);
                (byte, filled) = (0, 0);
            }
        }
    }
    if filled > 0 {
        bytes.push(byte);
    }
    bytes
}

fn ascii(code: u64, n: usize) -> String {
    (0..n)
        .map(|r| {
            (0..n)
                .map(|c| if cell(code, n, r, c) { '.' } else { '#' })
                .collect::<String>()
        })
        .collect::<Vec<_>>()
        .join("\n")
}

fn compare_table(d: &Dictionary, entry: &Value, dir: &Path) {
    let name = d.name();
    let n = d.marker_size();
    assert_eq!(
        n as u64,
        entry["marker_size"].as_u64().unwrap(),
        "{name}: markerSize"
    );
    assert_eq!(
        u64::from(d.max_correction_bits()),
        entry["max_correction_bits"].as_u64().unwrap(),
        "{name}: maxCorrectionBits (ours {}, OpenCV {})",
        d.max_correction_bits(),
        entry["max_correction_bits"]
    );
    assert_eq!(
        d.len() as u64,
        entry["markers"].as_u64().unwrap(),
        "{name}: marker count"
    );
    let per_rot = entry["bytes_per_rotation"].as_u64().unwrap() as usize;
    assert_eq!(per_rot, (n * n).div_ceil(8), "{name}: bytes per rotation");
    let raw = std::fs::read(dir.join(entry["file"].as_str().unwrap())).unwrap();
    assert_eq!(raw.len(), d.len() * 4 * per_rot, "{name}: bytesList size");
    for (id, rotations) in d.codes().iter().enumerate() {
        for (rot, &code) in rotations.iter().enumerate() {
            let start = (id * 4 + rot) * per_rot;
            let theirs = &raw[start..start + per_rot];
            let ours = opencv_bytes(code, n);
            assert_eq!(
                ours,
                theirs,
                "{name} id {id} rotation {rot}: ours {ours:?} vs OpenCV {theirs:?}\nours:\n{}",
                ascii(code, n)
            );
        }
    }
}

#[cfg_attr(
    overcam_missing = "opencv:dictionary",
    ignore = "needs target/opencv/dictionary: bash tests/run.sh"
)]
#[test]
fn every_predefined_table_equals_opencv_bytes_list_in_all_rotations() {
    let Some(dir) = common::opencv_dir("dictionary") else {
        return;
    };
    let tables = common::read_json(&dir.join("tables.json"));
    let names = Dictionary::predefined_names();
    assert_eq!(names.len(), 22);
    for name in names {
        let entry = &tables[name];
        assert!(entry.is_object(), "fixture has no table {name}");
        let d = Dictionary::predefined(entry["opencv_name"].as_str().unwrap()).unwrap();
        assert_eq!(d.name(), name);
        compare_table(d, entry, &dir);
    }
}

#[cfg_attr(
    any(overcam_missing = "data", overcam_missing = "opencv:dictionary"),
    ignore = "needs the shared photographs (OVERCAM_DATA) and target/opencv/dictionary: bash tests/run.sh"
)]
#[test]
fn tutorial_yaml_dictionary_reads_like_opencv_read_dictionary() {
    let (Some(dir), Some(data)) = (common::opencv_dir("dictionary"), common::data_dir()) else {
        return;
    };
    let tables = common::read_json(&dir.join("tables.json"));
    let entry = &tables["custom"];
    let path = data.join(entry["source"].as_str().unwrap());
    let d = Dictionary::load(path.to_str().unwrap()).unwrap();
    compare_table(&d, entry, &dir);
}

fn dictionary_of(name: &str) -> Dictionary {
    if name == "custom" {
        let data = common::data_dir().expect("custom dictionary cases need the shared data");
        Dictionary::load(
            data.join("opencv-contrib-aruco-tutorial/meta/tutorial_dict.yml")
                .to_str()
                .unwrap(),
        )
        .unwrap()
    } else {
        Dictionary::predefined(name).unwrap().clone()
    }
}

#[cfg_attr(
    any(overcam_missing = "data", overcam_missing = "opencv:dictionary"),
    ignore = "needs the shared photographs (OVERCAM_DATA) and target/opencv/dictionary: bash tests/run.sh"
)]
#[test]
fn marker_images_equal_generate_image_marker_pixel_for_pixel() {
    let (Some(dir), Some(_)) = (common::opencv_dir("dictionary"), common::data_dir()) else {
        return;
    };
    let cases = common::read_json(&dir.join("images.json"));
    let cases = cases.as_array().unwrap();
    assert!(cases.len() > 100);
    let mut drawn = 0;
    for case in cases {
        let d = dictionary_of(case["dict"].as_str().unwrap());
        let id = case["id"].as_u64().unwrap() as usize;
        let side = case["side"].as_u64().unwrap() as u32;
        let border = case["border"].as_u64().unwrap() as u32;
        let ours = marker_image(&d, id, side, border);
        if case["error"].as_bool() == Some(true) {
            assert!(ours.is_err(), "OpenCV refuses {case}, we drew it");
            continue;
        }
        let ours = ours.unwrap_or_else(|e| panic!("{case}: OpenCV draws it, we fail: {e}"));
        let theirs = image::open(dir.join(case["file"].as_str().unwrap()))
            .unwrap()
            .to_luma8();
        assert_eq!(ours.dimensions(), theirs.dimensions(), "{case}");
        if let Some((x, y, a, b)) = ours
            .enumerate_pixels()
            .zip(theirs.pixels())
            .find(|((_, _, a), b)| a != b)
            .map(|((x, y, a), b)| (x, y, a.0[0], b.0[0]))
        {
            panic!("{case}: pixel ({x}, {y}) ours {a} vs OpenCV {b}");
        }
        drawn += 1;
    }
    assert!(drawn > 100);
}

#[cfg_attr(
    any(overcam_missing = "data", overcam_missing = "opencv:dictionary"),
    ignore = "needs the shared photographs (OVERCAM_DATA) and target/opencv/dictionary: bash tests/run.sh"
)]
#[test]
fn identify_and_distance_equal_opencv() {
    let (Some(dir), Some(_)) = (common::opencv_dir("dictionary"), common::data_dir()) else {
        return;
    };
    let cases = common::read_json(&dir.join("identify.json"));
    let (mut found, mut missed) = (0, 0);
    let mut dict_cache: Vec<(String, Dictionary)> = Vec::new();
    for case in cases.as_array().unwrap() {
        let name = case["dict"].as_str().unwrap();
        if !dict_cache.iter().any(|(n, _)| n == name) {
            dict_cache.push((name.to_string(), dictionary_of(name)));
        }
        let d = &dict_cache.iter().find(|(n, _)| n == name).unwrap().1;
        let text = case["bits"].as_str().unwrap();
        let n = d.marker_size();
        let bits = MarkerBits::from_fn(n, |r, c| text.as_bytes()[r * n + c] == b'1').unwrap();
        for answer in case["answers"].as_array().unwrap() {
            let rate = answer["rate"].as_f64().unwrap();
            let ours = d.identify(&bits, rate);
            let ok = answer["ok"].as_bool().unwrap();
            let theirs = ok.then(|| {
                (
                    answer["id"].as_u64().unwrap() as usize,
                    answer["rotation"].as_u64().unwrap() as u8,
                )
            });
            assert_eq!(
                ours.map(|f| (f.id, f.rotation)),
                theirs,
                "{name} rate {rate} bits {text}: ours {ours:?} vs OpenCV (ok, id, rotation) {answer}"
            );
            if ok {
                found += 1;
            } else {
                missed += 1;
            }
        }
        for dist in case["distances"].as_array().unwrap() {
            let id = dist["id"].as_u64().unwrap() as usize;
            let all = dist["all_rotations"].as_bool().unwrap();
            let ours = d.distance_to_id(&bits, id, all).unwrap();
            let theirs = dist["distance"].as_u64().unwrap() as u32;
            assert_eq!(
                ours, theirs,
                "{name} id {id} all_rotations {all} bits {text}"
            );
        }
    }
    // The fixture must exercise both outcomes.
    assert!(
        found > 100 && missed > 100,
        "found {found}, missed {missed}"
    );
}

/// DICT_4X4_50 marker 0 as OpenCV's source table stores it: rotation bytes (181, 50),
/// (235, 72), (76, 173), (18, 215). 181 = 1011 0101, 50 = 0011 0010 → rows 1011/0101/0011/0010
/// with 1 = white; rotation k is the marker turned k×90° counter-clockwise.
#[test]
fn conventions_dict_4x4_50_marker_0_matches_opencv_source_table() {
    let d = Dictionary::predefined("DICT_4X4_50").unwrap();
    let expected_art = "\
.#..
#.#.
##..
##.#
";
    let bits = d.bits(0).unwrap();
    assert_eq!(bits.to_string(), expected_art, "ours:\n{bits}");
    let rows = bits.rows();
    assert_eq!(rows[0], [true, false, true, true]);
    let opencv: [[u8; 2]; 4] = [[181, 50], [235, 72], [76, 173], [18, 215]];
    for (rot, want) in opencv.iter().enumerate() {
        let code = d.codes()[0][rot];
        assert_eq!(
            opencv_bytes(code, 4),
            want,
            "rotation {rot}:\n{}",
            ascii(code, 4)
        );
    }
    // The stored rotation 1 is what a camera sees when the printed marker is turned 90° CCW,
    // and identify reports that rotation.
    let seen = bits.rotated_ccw(1);
    let found = d.identify(&seen, 0.0).unwrap();
    assert_eq!((found.id, found.rotation, found.hamming), (0, 1, 0));
}
