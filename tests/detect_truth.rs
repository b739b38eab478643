//! Issue 3's ground-truth test: overcam's ArUco detector against OpenCV 4.14's on the rendered
//! views of `crates/overcam-tools/src/bin/render_views.rs` (≥ 500 views with exact corners, plus marker-free
//! images), each with corner refinement none, subpix (overcam's default) and contour.
//!
//! Scoring, per method: a detection matches a truth marker when its mean corner distance to it
//! (corners in the same order) is at most [`MATCH_FRACTION`] of the marker's side; a matched
//! detection with the truth's id is a hit, a detection on a truth marker (in any corner order)
//! with another id or order is a wrong id, anything else (including a second detection of a
//! marker) is a false positive. Recall counts the `expected` markers (fully visible, corners
//! at least 5 px inside the image) that are hit. Corner errors are raw Euclidean distances
//! between detected and true corners of hits on expected markers. The truth corners are the
//! exact outer corners of the black square; OpenCV's integer contour corners (refinement none)
//! sit on the outermost black pixels' centres, about 0.5 px inside, and are reported
//! uncorrected.
//!
//! Asserted (issue 3): overcam's recall ≥ OpenCV's for each refinement, and overcam's default
//! (subpix) ≥ OpenCV's best; no overcam false positive on marker-free images; overcam subpix
//! mean corner error ≤ OpenCV's best mean. The table is printed (`-- --nocapture`), written
//! to `target/detect_truth.json`, and copied into `BENCHMARKS-detect-truth.md`.
//!
//! The 200 further marker-free clutter views (`render_views --empty 200`, in `empty/`) are
//! searched with each of the five dictionaries: overcam with default parameters (its
//! verification `aruco::verify` on) must find nothing, and overcam with
//! `DetectorParameters::opencv_parity` exactly OpenCV's false positives (same ids, corners).

use crate::common;

use image::GrayImage;
use nalgebra::Point2;
use overcam::aruco::{CornerRefine, Detector, DetectorParameters, Dictionary};
use overcam::parity::{find_candidates, CandidateScratch};
use rayon::prelude::*;
use serde_json::{json, Value};
use std::collections::BTreeMap;
use std::path::PathBuf;

/// A detection belongs to a truth marker when its mean corner distance is at most this
/// fraction of the marker's mean side (far above any corner error, far below the spacing of
/// markers, which never overlap in the renders).
const MATCH_FRACTION: f64 = 0.25;

const REFINEMENTS: [(&str, CornerRefine); 3] = [
    ("none", CornerRefine::None),
    ("subpix", CornerRefine::Subpix),
    ("contour", CornerRefine::Contour),
];

type Quad = [Point2<f64>; 4];

/// One detection: id and corners.
#[derive(Clone)]
struct Det {
    id: usize,
    corners: Quad,
}

fn quad(v: &Value) -> Quad {
    let a = v.as_array().expect("4 corners");
    std::array::from_fn(|i| Point2::new(a[i][0].as_f64().expect("x"), a[i][1].as_f64().expect("y")))
}

fn mean_dist(a: &Quad, b: &Quad, shift: usize) -> f64 {
    (0..4)
        .map(|i| (a[i] - b[(i + shift) % 4]).norm())
        .sum::<f64>()
        / 4.0
}

fn renders_dir() -> Option<PathBuf> {
    let dir = std::env::var_os("OVERCAM_RENDERS")
        .map(PathBuf::from)
        .unwrap_or_else(|| common::root().join("target/renders"));
    if dir.join("truth.json").is_file() {
        return Some(dir);
    }
    assert!(
        !common::in_ci(),
        "CI=true and the rendered views {} are missing (tests/run.sh renders them)",
        dir.display()
    );
    eprintln!(
        "SKIPPED (not in CI): rendered views {} missing",
        dir.display()
    );
    None
}

/// Totals of one method, overall or in one band.
#[derive(Default, Clone)]
struct Score {
    expected: usize,
    hits: usize,
    false_positives: usize,
    false_positives_empty: usize,
    wrong_ids: usize,
    errors: Vec<f64>,
}

impl Score {
    fn recall(&self) -> f64 {
        self.hits as f64 / self.expected.max(1) as f64
    }
    fn mean(&self) -> f64 {
        self.errors.iter().sum::<f64>() / self.errors.len().max(1) as f64
    }
    fn quantile(&self, q: f64) -> f64 {
        if self.errors.is_empty() {
            return f64::NAN;
        }
        let mut e = self.errors.clone();
        e.sort_by(f64::total_cmp);
        e[((e.len() - 1) as f64 * q).round() as usize]
    }
    fn json(&self) -> Value {
        json!({
            "expected": self.expected, "hits": self.hits, "recall": self.recall(),
            "false_positives": self.false_positives,
            "false_positives_marker_free": self.false_positives_empty,
            "wrong_ids": self.wrong_ids,
            "corner_error_mean_px": self.mean(),
            "corner_error_median_px": self.quantile(0.5),
            "corner_error_p95_px": self.quantile(0.95),
        })
    }
}

fn bands(image: &Value, m: &Value) -> Vec<String> {
    let tilt = m["tilt_deg"].as_f64().unwrap_or(0.0);
    let side = m["side_px"].as_f64().unwrap_or(0.0);
    let noise = image["noise_sigma"].as_f64().unwrap_or(0.0);
    let tb = if tilt < 25.0 {
        "tilt 0-25"
    } else if tilt < 50.0 {
        "tilt 25-50"
    } else {
        "tilt 50-70"
    };
    let sb = if side < 40.0 {
        "side <40px"
    } else if side < 100.0 {
        "side 40-100px"
    } else {
        "side >=100px"
    };
    let nb = if noise == 0.0 {
        "noise 0"
    } else if noise <= 2.0 {
        "noise 1-2"
    } else {
        "noise 4-8"
    };
    let db = if image["distorted"].as_bool().unwrap_or(false) {
        "distortion on"
    } else {
        "distortion off"
    };
    vec![tb.into(), sb.into(), nb.into(), db.into()]
}

/// Scores one method's detections (per image, in truth order).
fn score(truth: &[Value], dets: &[Vec<Det>]) -> (Score, BTreeMap<String, Score>) {
    let mut total = Score::default();
    let mut by_band: BTreeMap<String, Score> = BTreeMap::new();
    for (image, found) in truth.iter().zip(dets) {
        let markers = image["markers"].as_array().expect("markers");
        let empty = markers.is_empty();
        let tq: Vec<Quad> = markers.iter().map(|m| quad(&m["corners"])).collect();
        let mut hit = vec![false; markers.len()];
        let mut errs: Vec<Option<Vec<f64>>> = vec![None; markers.len()];
        for d in found {
            let mut best: Option<(usize, f64, usize)> = None;
            for (k, (m, q)) in markers.iter().zip(&tq).enumerate() {
                let side = m["side_px"].as_f64().expect("side");
                for shift in 0..4 {
                    let dist = mean_dist(&d.corners, q, shift);
                    if dist <= MATCH_FRACTION * side && best.is_none_or(|b| dist < b.1) {
                        best = Some((k, dist, shift));
                    }
                }
            }
            match best {
                Some((k, _, 0)) if markers[k]["id"].as_u64() == Some(d.id as u64) && !hit[k] => {
                    hit[k] = true;
                    errs[k] = Some((0..4).map(|i| (d.corners[i] - tq[k][i]).norm()).collect());
                }
                Some((k, _, _)) if !hit[k] || markers[k]["id"].as_u64() != Some(d.id as u64) => {
                    total.wrong_ids += 1
                }
                _ => {
                    total.false_positives += 1;
                    if empty {
                        total.false_positives_empty += 1;
                    }
                }
            }
        }
        for (k, m) in markers.iter().enumerate() {
            if !m["expected"].as_bool().unwrap_or(false) {
                continue;
            }
            let found = hit[k].then(|| errs[k].clone().unwrap_or_default());
            let add = |s: &mut Score| {
                s.expected += 1;
                if let Some(e) = &found {
                    s.hits += 1;
                    s.errors.extend(e);
                }
            };
            add(&mut total);
            for b in bands(image, m) {
                add(by_band.entry(b).or_default());
            }
        }
    }
    (total, by_band)
}

fn opencv_dets(entry: &Value, refine: &str) -> Vec<Det> {
    entry[refine]
        .as_array()
        .expect("detections")
        .iter()
        .map(|d| Det {
            id: d["id"].as_u64().expect("id") as usize,
            corners: quad(&d["corners"]),
        })
        .collect()
}

/// What holds today and CI enforces: overcam's recall is at least OpenCV's (like with like, and
/// overcam's default against OpenCV's best), and overcam has no more false positives on
/// marker-free images than OpenCV with the same refinement.
#[cfg_attr(
    overcam_missing = "opencv:renders",
    ignore = "needs target/opencv/renders: bash tests/run.sh"
)]
#[test]
fn overcam_matches_or_beats_opencv_on_rendered_views() {
    compare_with_opencv(false);
}

/// Issue 3's strict targets: zero false positives on marker-free textures (met by overcam's
/// verification: the clutter frame that OpenCV reads as aruco_original id 1023 is rejected),
/// and overcam's mean corner error with its default refinement (subpix) at most OpenCV's best
/// (met: overcam's cornerSubPix is bit-exact with cv2's, so the means are equal).
#[cfg_attr(
    overcam_missing = "opencv:renders",
    ignore = "needs target/opencv/renders: bash tests/run.sh"
)]
#[test]
fn issue3_strict_targets() {
    compare_with_opencv(true);
}

const EMPTY_DICTIONARIES: [(&str, &str); 5] = [
    ("4x4_50", "DICT_4X4_50"),
    ("5x5_100", "DICT_5X5_100"),
    ("6x6_250", "DICT_6X6_250"),
    ("apriltag_36h11", "DICT_APRILTAG_36h11"),
    ("aruco_original", "DICT_ARUCO_ORIGINAL"),
];

/// The extra marker-free clutter views, every dictionary: overcam (default) finds nothing,
/// overcam in OpenCV parity finds exactly OpenCV's false positives.
#[cfg_attr(
    overcam_missing = "opencv:renders",
    ignore = "needs target/opencv/renders: bash tests/run.sh"
)]
#[test]
fn no_false_positive_on_extra_marker_free_views() {
    let Some(cv_dir) = common::opencv_dir("renders") else {
        return;
    };
    let Some(dir) = renders_dir().map(|d| d.join("empty")) else {
        return;
    };
    let truth_file = dir.join("truth.json");
    let cv_file = cv_dir.join("empty_detections.json");
    if !truth_file.is_file() || !cv_file.is_file() {
        assert!(
            !common::in_ci(),
            "CI=true and {} or {} is missing (tests/run.sh renders and detects them)",
            truth_file.display(),
            cv_file.display()
        );
        eprintln!("SKIPPED (not in CI): extra marker-free views missing");
        return;
    }
    let truth = common::read_json(&truth_file)["images"]
        .as_array()
        .expect("images")
        .clone();
    let cv = common::read_json(&cv_file)["images"]
        .as_array()
        .expect("images")
        .clone();
    assert_eq!(
        truth.len(),
        cv.len(),
        "OpenCV fixture and views differ: rerun both"
    );
    assert!(truth
        .iter()
        .all(|i| i["markers"].as_array().is_some_and(|m| m.is_empty())));
    // Per image and dictionary: (overcam default, overcam parity) detections.
    let ours: Vec<Vec<(Vec<Det>, Vec<Det>)>> = truth
        .par_iter()
        .map(|image| {
            let file = image["file"].as_str().expect("file");
            let gray: GrayImage = image::open(dir.join(file))
                .unwrap_or_else(|e| panic!("{file}: {e}"))
                .to_luma8();
            EMPTY_DICTIONARIES
                .iter()
                .map(|(name, _)| {
                    let dict = Dictionary::predefined(name).expect("dictionary");
                    let run = |params: DetectorParameters| -> Vec<Det> {
                        Detector::new(dict.clone(), params)
                            .expect("detector")
                            .detect(&gray)
                            .expect("detect")
                            .markers
                            .iter()
                            .map(|m| Det {
                                id: m.id as usize,
                                corners: m.corners,
                            })
                            .collect()
                    };
                    (
                        run(DetectorParameters::default()),
                        run(DetectorParameters::default().opencv_parity()),
                    )
                })
                .collect()
        })
        .collect();
    let mut failures = Vec::new();
    let mut table = format!(
        "{} extra marker-free clutter views\n\n| dictionary | OpenCV false pos. | overcam parity | overcam default |\n|---|---|---|---|\n",
        truth.len()
    );
    for (k, (name, cv_name)) in EMPTY_DICTIONARIES.iter().enumerate() {
        let (mut n_cv, mut n_parity, mut n_default) = (0, 0, 0);
        for ((image, entry), o) in truth.iter().zip(&cv).zip(&ours) {
            let theirs = opencv_dets(entry, cv_name);
            let (default, parity) = &o[k];
            n_cv += theirs.len();
            n_parity += parity.len();
            n_default += default.len();
            let same = theirs.len() == parity.len()
                && theirs.iter().zip(parity).all(|(a, b)| {
                    a.id == b.id && (0..4).all(|i| (a.corners[i] - b.corners[i]).norm() == 0.0)
                });
            if !same {
                failures.push(format!(
                    "{} {name}: parity ids {:?}, OpenCV ids {:?}",
                    image["file"],
                    parity.iter().map(|d| d.id).collect::<Vec<_>>(),
                    theirs.iter().map(|d| d.id).collect::<Vec<_>>()
                ));
            }
            for d in default {
                failures.push(format!(
                    "{} {name}: overcam (default) false positive id {} at {:?}",
                    image["file"], d.id, d.corners
                ));
            }
        }
        table += &format!("| {name} | {n_cv} | {n_parity} | {n_default} |\n");
    }
    eprintln!("{table}");
    assert!(failures.is_empty(), "{}\n{table}", failures.join("\n"));
}

/// The 575 views with overcam's verification off: the same table as before the check, the
/// same false positive as OpenCV (a regression guard for `opencv_parity`).
#[cfg_attr(
    overcam_missing = "opencv:renders",
    ignore = "needs target/opencv/renders: bash tests/run.sh"
)]
#[test]
fn opencv_parity_keeps_opencvs_false_positive() {
    let Some(cv_dir) = common::opencv_dir("renders") else {
        return;
    };
    let Some(dir) = renders_dir() else {
        return;
    };
    let truth = common::read_json(&dir.join("truth.json"))["images"]
        .as_array()
        .expect("images")
        .clone();
    let cv = common::read_json(&cv_dir.join("detections.json"))["images"]
        .as_array()
        .expect("images")
        .clone();
    let empty: Vec<usize> = (0..truth.len())
        .filter(|&i| truth[i]["markers"].as_array().is_some_and(|m| m.is_empty()))
        .collect();
    let mismatches: Vec<String> = empty
        .par_iter()
        .filter_map(|&i| {
            let file = truth[i]["file"].as_str().expect("file");
            let gray: GrayImage = image::open(dir.join(file))
                .unwrap_or_else(|e| panic!("{file}: {e}"))
                .to_luma8();
            let dict = Dictionary::predefined(truth[i]["dictionary"].as_str().expect("dict"))
                .expect("dictionary");
            let ours: Vec<usize> =
                Detector::new(dict.clone(), DetectorParameters::default().opencv_parity())
                    .expect("detector")
                    .detect(&gray)
                    .expect("detect")
                    .markers
                    .iter()
                    .map(|m| m.id as usize)
                    .collect();
            let theirs: Vec<usize> = opencv_dets(&cv[i], "none").iter().map(|d| d.id).collect();
            (ours != theirs).then(|| format!("{file}: parity {ours:?}, OpenCV {theirs:?}"))
        })
        .collect();
    assert!(mismatches.is_empty(), "{}", mismatches.join("\n"));
}

fn compare_with_opencv(strict: bool) {
    let Some(cv_dir) = common::opencv_dir("renders") else {
        return;
    };
    let Some(dir) = renders_dir() else {
        return;
    };
    let truth = common::read_json(&dir.join("truth.json"));
    let truth = truth["images"].as_array().expect("images").clone();
    let cv = common::read_json(&cv_dir.join("detections.json"));
    let cv = cv["images"].as_array().expect("images").clone();
    assert_eq!(
        truth.len(),
        cv.len(),
        "OpenCV fixture and renders differ: rerun both"
    );
    assert!(truth.len() >= 500, "only {} rendered views", truth.len());

    // overcam on every image, the candidate stage once for all three refinements.
    let ours_and_parity: Vec<([Vec<Det>; 3], Vec<Det>)> = truth
        .par_iter()
        .map(|image| {
            let file = image["file"].as_str().expect("file");
            let gray: GrayImage = image::open(dir.join(file))
                .unwrap_or_else(|e| panic!("{file}: {e}"))
                .to_luma8();
            let dict = Dictionary::predefined(image["dictionary"].as_str().expect("dict"))
                .expect("dictionary");
            let base = DetectorParameters::default();
            let groups = find_candidates(
                &gray,
                dict.marker_size(),
                &base,
                &mut CandidateScratch::new(),
            );
            let run = |params: DetectorParameters| -> Vec<Det> {
                let mut det = Detector::new(dict.clone(), params).expect("detector");
                det.decode_groups(&gray, &groups)
                    .expect("detect")
                    .markers
                    .iter()
                    .map(|m| Det {
                        id: m.id as usize,
                        corners: m.corners,
                    })
                    .collect()
            };
            let refined = REFINEMENTS.map(|(_, r)| {
                run(DetectorParameters {
                    corner_refinement_method: r,
                    ..DetectorParameters::default()
                })
            });
            // CONTOUR with OpenCV's arithmetic (parity mode), which must be bit-exact.
            let parity = run(DetectorParameters {
                corner_refinement_method: CornerRefine::Contour,
                opencv_arithmetic: true,
                ..DetectorParameters::default()
            });
            (refined, parity)
        })
        .collect();
    let (ours, parity): (Vec<[Vec<Det>; 3]>, Vec<Vec<Det>>) = ours_and_parity.into_iter().unzip();

    // Views where overcam returns exactly OpenCV's markers (ids, order, corners as f32).
    let as_f32 = |d: &[Det]| -> Vec<(usize, [[f32; 2]; 4])> {
        d.iter()
            .map(|m| (m.id, m.corners.map(|p| [p.x as f32, p.y as f32])))
            .collect()
    };
    let identical: Vec<usize> = REFINEMENTS
        .iter()
        .enumerate()
        .map(|(i, (name, _))| {
            ours.iter()
                .zip(&cv)
                .filter(|(o, e)| as_f32(&o[i]) == as_f32(&opencv_dets(e, name)))
                .count()
        })
        .collect();
    let identical_parity = parity
        .iter()
        .zip(&cv)
        .filter(|(o, e)| as_f32(o) == as_f32(&opencv_dets(e, "contour")))
        .count();
    let mut rows: Vec<(String, Score, BTreeMap<String, Score>)> = Vec::new();
    for (i, (name, _)) in REFINEMENTS.iter().enumerate() {
        let d: Vec<Vec<Det>> = ours.iter().map(|o| o[i].clone()).collect();
        let (s, b) = score(&truth, &d);
        rows.push((format!("overcam {name}"), s, b));
    }
    for (name, _) in REFINEMENTS {
        let d: Vec<Vec<Det>> = cv.iter().map(|e| opencv_dets(e, name)).collect();
        let (s, b) = score(&truth, &d);
        rows.push((format!("opencv {name}"), s, b));
    }

    let n_empty = truth
        .iter()
        .filter(|i| i["markers"].as_array().is_some_and(|m| m.is_empty()))
        .count();
    let mut table = format!(
        "{} images ({} marker-free), {} expected markers\n\n\
         | method | recall | hits/expected | false pos. (marker-free) | wrong ids | mean px | median px | p95 px |\n\
         |---|---|---|---|---|---|---|---|\n",
        truth.len(),
        n_empty,
        rows[0].1.expected
    );
    for (name, s, _) in &rows {
        table += &format!(
            "| {name} | {:.4} | {}/{} | {} ({}) | {} | {:.3} | {:.3} | {:.3} |\n",
            s.recall(),
            s.hits,
            s.expected,
            s.false_positives,
            s.false_positives_empty,
            s.wrong_ids,
            s.mean(),
            s.quantile(0.5),
            s.quantile(0.95)
        );
    }
    table += "\nRecall / mean corner error (px) per band:\n\n| band |";
    for (name, _, _) in &rows {
        table += &format!(" {name} |");
    }
    table += "\n|---|";
    table += &"---|".repeat(rows.len());
    table += "\n";
    for band in rows[0].2.keys() {
        table += &format!("| {band} (n={}) |", rows[0].2[band].expected);
        for (_, _, b) in &rows {
            let s = &b[band];
            table += &format!(" {:.3} / {:.3} |", s.recall(), s.mean());
        }
        table += "\n";
    }
    table += &format!(
        "\nViews where overcam returns exactly OpenCV's markers (ids, order, corners): none {}/{n}, \
         subpix {}/{n}, contour {}/{n} (parity mode {identical_parity}/{n}; the default fits \
         the contour lines in f64)\n",
        identical[0],
        identical[1],
        identical[2],
        n = truth.len()
    );
    eprintln!("{table}");
    let report = json!({
        "methods": rows.iter().map(|(n, s, b)| json!({
            "method": n,
            "total": s.json(),
            "bands": b.iter().map(|(k, v)| (k.clone(), v.json())).collect::<serde_json::Map<_, _>>(),
        })).collect::<Vec<_>>(),
        "table_markdown": table,
    });
    let out = common::root().join("target/detect_truth.json");
    std::fs::write(&out, serde_json::to_string_pretty(&report).expect("json")).expect("write");

    let mut failures = Vec::new();
    if identical_parity < identical[0] {
        failures.push(format!(
            "contour in parity mode matches OpenCV on {identical_parity} views, unrefined on {}",
            identical[0]
        ));
    }
    let mut targets = Vec::new();
    for i in 0..3 {
        let (o, c) = (&rows[i], &rows[i + 3]);
        if o.1.false_positives_empty > c.1.false_positives_empty {
            failures.push(format!(
                "{}: {} false positives on marker-free images, {} has {}",
                o.0, o.1.false_positives_empty, c.0, c.1.false_positives_empty
            ));
        }
        if o.1.recall() < c.1.recall() {
            failures.push(format!(
                "{} recall {:.4} < {} recall {:.4}",
                o.0,
                o.1.recall(),
                c.0,
                c.1.recall()
            ));
        }
        if o.1.false_positives_empty > 0 {
            targets.push(format!(
                "{}: {} false positives on marker-free images",
                o.0, o.1.false_positives_empty
            ));
        }
    }
    let best_recall = rows[3..].iter().map(|r| r.1.recall()).fold(0.0, f64::max);
    if rows[1].1.recall() < best_recall {
        failures.push(format!(
            "overcam subpix recall {:.4} < OpenCV's best {best_recall:.4}",
            rows[1].1.recall()
        ));
    }
    let best_mean = rows[3..]
        .iter()
        .map(|r| r.1.mean())
        .fold(f64::INFINITY, f64::min);
    if rows[1].1.mean() > best_mean {
        targets.push(format!(
            "overcam subpix mean corner error {:.4} px > OpenCV's best {best_mean:.4} px",
            rows[1].1.mean()
        ));
    }
    if !targets.is_empty() {
        eprintln!("issue 3 targets NOT MET:\n{}", targets.join("\n"));
    }
    if strict {
        failures.extend(targets);
    }
    assert!(
        failures.is_empty(),
        "issue 3 requirements not met:\n{}\n{table}",
        failures.join("\n")
    );
}
