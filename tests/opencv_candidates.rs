//! Cross-check of the detector's first stage against OpenCV 4.14 on real photos
//! (fixtures from `tests/opencv/xc_candidates.py`, area `candidates`; every input is the grey
//! image OpenCV itself decoded, stored as PNG).
//!
//! Every comparison is exact; there is no tolerance:
//! - `gray_from_rgb` equals `cvtColor(BGR2GRAY)` on every pixel;
//! - `adaptive_threshold_mean_inv` equals `adaptiveThreshold(MEAN_C, BINARY_INV)` for windows
//!   3, 13, 23 (FNV-1a of all pixels, white count, and the full PNG where stored);
//! - `find_contours` equals `findContours(RETR_LIST, CHAIN_APPROX_NONE)`: count, total points,
//!   a hash of every contour in order, and per long contour its index, length, first two
//!   points and hash; some full contours;
//! - `approx_poly_dp_closed` and `is_contour_convex` equal OpenCV's on every contour of one
//!   image;
//! - every marker OpenCV's `detectMarkers` accepts has its corners (as a set of 4 points)
//!   among our group representatives or alternates, and every candidate OpenCV rejects is one
//!   of our representatives with the same corners in the same order.
//!
//! The command line's `detect --rejected` and `--dict auto` on the same fixtures are checked in
//! `crates/overcam-cli/tests/opencv_detect.rs`.
use crate::common;

use image::GrayImage;
use overcam::aruco::{gray_from_rgb, DetectorParameters, Pixel};
use overcam::imgproc::{
    adaptive_threshold_mean_inv, approx_poly_dp_closed, find_contours, is_contour_convex,
};
use overcam::parity::{find_candidates, CandidateScratch};
use serde_json::Value;
use std::collections::HashSet;
use std::path::Path;

const FNV_OFFSET: u64 = 0xCBF29CE484222325;
const FNV_PRIME: u64 = 0x100000001B3;

fn fnv1a(bytes: &[u8]) -> String {
    let mut h = FNV_OFFSET;
    for &b in bytes {
        h ^= u64::from(b);
        h = h.wrapping_mul(FNV_PRIME);
    }
    format!("{h:016x}")
}

fn points_bytes(c: &[Pixel], out: &mut Vec<u8>) {
    for p in c {
        out.extend_from_slice(&p.x.to_le_bytes());
        out.extend_from_slice(&p.y.to_le_bytes());
    }
}

fn load_gray(path: &Path) -> GrayImage {
    image::open(path)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()))
        .into_luma8()
}

fn point(v: &Value) -> Pixel {
    Pixel {
        x: v[0].as_i64().unwrap() as i32,
        y: v[1].as_i64().unwrap() as i32,
    }
}

fn fixture() -> Option<(std::path::PathBuf, Value)> {
    let dir = common::opencv_dir("candidates")?;
    let json = common::read_json(&dir.join("images.json"));
    Some((dir, json))
}

#[cfg_attr(
    overcam_missing = "opencv:candidates",
    ignore = "needs target/opencv/candidates: bash tests/run.sh"
)]
#[test]
fn grey_conversion_matches_opencv() {
    let Some((dir, _)) = fixture() else { return };
    let rgb = image::open(dir.join("colour.png")).unwrap().into_rgb8();
    let ours = gray_from_rgb(&rgb);
    let theirs = load_gray(&dir.join("colour_gray.png"));
    let differ = ours
        .pixels()
        .zip(theirs.pixels())
        .filter(|(a, b)| a != b)
        .count();
    assert_eq!(differ, 0, "{differ} of {} grey pixels differ", ours.len());
}

#[cfg_attr(
    overcam_missing = "opencv:candidates",
    ignore = "needs target/opencv/candidates: bash tests/run.sh"
)]
#[test]
fn thresholds_and_contours_match_opencv() {
    let Some((dir, json)) = fixture() else { return };
    let c = json["c"].as_f64().unwrap();
    let mut pixels = 0usize;
    let mut contours_checked = 0usize;
    for img in json["images"].as_array().unwrap() {
        let name = img["name"].as_str().unwrap();
        let gray = load_gray(&dir.join(format!("images/{name}.png")));
        for w in img["windows"].as_array().unwrap() {
            let win = w["win"].as_u64().unwrap() as u32;
            let mut th = GrayImage::new(0, 0);
            adaptive_threshold_mean_inv(&gray, win, c, &mut th);
            if let Some(png) = w["thresh_png"].as_str() {
                let theirs = load_gray(&dir.join(png));
                let differ = th
                    .pixels()
                    .zip(theirs.pixels())
                    .filter(|(a, b)| a != b)
                    .count();
                assert_eq!(
                    differ, 0,
                    "{name} win {win}: {differ} threshold pixels differ"
                );
            }
            let white = th.pixels().filter(|p| p[0] != 0).count();
            assert_eq!(
                (fnv1a(th.as_raw()), white as u64),
                (
                    w["thresh_fnv"].as_str().unwrap().to_string(),
                    w["thresh_white"].as_u64().unwrap()
                ),
                "{name} win {win}: threshold (hash, white pixels) ours vs OpenCV"
            );
            pixels += th.len();

            let contours = find_contours(&th);
            let total: usize = contours.iter().map(Vec::len).sum();
            assert_eq!(
                (contours.len() as u64, total as u64),
                (
                    w["contour_count"].as_u64().unwrap(),
                    w["contour_points"].as_u64().unwrap()
                ),
                "{name} win {win}: (contours, points) ours vs OpenCV"
            );
            for rec in w["contours"].as_array().unwrap() {
                let i = rec[0].as_u64().unwrap() as usize;
                let ours = &contours[i];
                let mut bytes = Vec::new();
                points_bytes(ours, &mut bytes);
                let theirs = (
                    rec[1].as_u64().unwrap() as usize,
                    point(&rec[2]),
                    point(&rec[3]),
                );
                assert_eq!(
                    (ours.len(), ours[0], ours[1.min(ours.len() - 1)]),
                    theirs,
                    "{name} win {win} contour {i}: (length, first, second point) ours vs OpenCV"
                );
                assert_eq!(
                    fnv1a(&bytes),
                    rec[4].as_str().unwrap(),
                    "{name} win {win} contour {i}"
                );
            }
            if let Some(full) = w["full"].as_array() {
                for rec in full {
                    let i = rec[0].as_u64().unwrap() as usize;
                    let theirs: Vec<Pixel> = rec[1].as_array().unwrap().iter().map(point).collect();
                    assert_eq!(contours[i], theirs, "{name} win {win} contour {i}");
                }
            }
            let mut all = Vec::new();
            for ct in &contours {
                all.extend_from_slice(&(ct.len() as i32).to_le_bytes());
                points_bytes(ct, &mut all);
            }
            assert_eq!(
                fnv1a(&all),
                w["all_fnv"].as_str().unwrap(),
                "{name} win {win}: all contours"
            );
            contours_checked += contours.len();
        }
    }
    eprintln!("thresholds: {pixels} pixels identical; contours: {contours_checked} identical");
}

#[cfg_attr(
    overcam_missing = "opencv:candidates",
    ignore = "needs target/opencv/candidates: bash tests/run.sh"
)]
#[test]
fn approx_poly_dp_matches_opencv_on_every_contour() {
    let Some((dir, _)) = fixture() else { return };
    let json = common::read_json(&dir.join("approx.json"));
    let blob = std::fs::read(dir.join("approx_contours.bin")).unwrap();
    let ints: Vec<i32> = blob
        .chunks_exact(4)
        .map(|b| i32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect();
    let mut at = 0usize;
    let cases = json["cases"].as_array().unwrap();
    let mut quads = 0;
    for (k, case) in cases.iter().enumerate() {
        let len = case["len"].as_u64().unwrap() as usize;
        let contour: Vec<Pixel> = ints[at..at + 2 * len]
            .chunks_exact(2)
            .map(|p| Pixel { x: p[0], y: p[1] })
            .collect();
        at += 2 * len;
        let eps = case["epsilon"].as_f64().unwrap();
        let ours = approx_poly_dp_closed(&contour, eps);
        let theirs: Vec<Pixel> = case["approx"]
            .as_array()
            .unwrap()
            .iter()
            .map(point)
            .collect();
        assert_eq!(ours, theirs, "contour {k} ({len} points, epsilon {eps})");
        assert_eq!(
            is_contour_convex(&ours),
            case["convex"].as_bool().unwrap(),
            "contour {k}"
        );
        quads += usize::from(ours.len() == 4);
    }
    eprintln!(
        "approxPolyDP: {} contours identical ({quads} quads)",
        cases.len()
    );
}

type Quad = [(i32, i32); 4];

fn quad_of_json(v: &Value) -> Quad {
    let mut q = [(0, 0); 4];
    for (i, p) in v.as_array().unwrap().iter().enumerate() {
        q[i] = (p[0].as_f64().unwrap() as i32, p[1].as_f64().unwrap() as i32);
    }
    q
}

fn quad_of(c: &[nalgebra::Point2<f32>; 4]) -> Quad {
    c.map(|p| (p.x as i32, p.y as i32))
}

fn as_set(q: &Quad) -> Quad {
    let mut s = *q;
    s.sort();
    s
}

/// Checks one detector run: OpenCV's accepted ⊆ our representatives ∪ alternates (as sets of
/// corners), OpenCV's rejected ⊆ our representatives (same order), and each of our groups is
/// one of OpenCV's accepted or rejected. Returns (groups, accepted, rejected) counts.
fn check_tree(
    name: &str,
    gray: &GrayImage,
    marker_size: usize,
    params: &DetectorParameters,
    run: &Value,
) -> (usize, usize, usize) {
    let mut scratch = CandidateScratch::new();
    let groups = find_candidates(gray, marker_size, params, &mut scratch);
    let accepted: Vec<Quad> = run["accepted"]
        .as_array()
        .unwrap()
        .iter()
        .map(quad_of_json)
        .collect();
    let rejected: Vec<Quad> = run["rejected"]
        .as_array()
        .unwrap()
        .iter()
        .map(quad_of_json)
        .collect();
    let accepted_sets: HashSet<Quad> = accepted.iter().map(as_set).collect();
    let rejected_set: HashSet<Quad> = rejected.iter().copied().collect();
    let mut any: HashSet<Quad> = HashSet::new();
    let mut reps: HashSet<Quad> = HashSet::new();
    for (k, g) in groups.iter().enumerate() {
        let rep = quad_of(&g.candidate.corners);
        reps.insert(rep);
        let mut members = vec![rep];
        members.extend(g.alternates.iter().map(|a| quad_of(&a.corners)));
        any.extend(members.iter().map(as_set));
        let known = rejected_set.contains(&rep)
            || members.iter().any(|m| accepted_sets.contains(&as_set(m)));
        assert!(known, "{name}: our group {k} {members:?} is neither an OpenCV marker nor an OpenCV rejected candidate");
    }
    for (k, q) in accepted.iter().enumerate() {
        assert!(
            any.contains(&as_set(q)),
            "{name}: OpenCV marker {k} {q:?} is not among our candidates"
        );
    }
    for (k, q) in rejected.iter().enumerate() {
        assert!(
            reps.contains(q),
            "{name}: OpenCV rejected candidate {k} {q:?} is not one of our representatives (same corner order)"
        );
    }
    (groups.len(), accepted.len(), rejected.len())
}

#[cfg_attr(
    overcam_missing = "opencv:candidates",
    ignore = "needs target/opencv/candidates: bash tests/run.sh"
)]
#[test]
fn candidate_tree_matches_opencv_markers_and_rejects() {
    let Some((dir, json)) = fixture() else { return };
    let normal = DetectorParameters::default();
    let inverted = DetectorParameters {
        detect_inverted_marker: true,
        ..DetectorParameters::default()
    };
    for (label, params, key) in [
        ("default", &normal, None),
        ("detectInvertedMarker", &inverted, Some("inverted")),
    ] {
        let (mut groups, mut acc, mut rej) = (0, 0, 0);
        for img in json["images"].as_array().unwrap() {
            let name = img["name"].as_str().unwrap();
            let gray = load_gray(&dir.join(format!("images/{name}.png")));
            let marker_size = img["marker_size"].as_u64().unwrap() as usize;
            let run = key.map_or(img, |k| &img[k]);
            let (g, a, r) = check_tree(name, &gray, marker_size, params, run);
            eprintln!("{label} {name}: {g} groups; OpenCV {a} accepted + {r} rejected");
            groups += g;
            acc += a;
            rej += r;
        }
        eprintln!("{label}: OpenCV markers found {acc}/{acc}, rejected reproduced exactly {rej}/{rej}, our groups {groups}");
    }
}
