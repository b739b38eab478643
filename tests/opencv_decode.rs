//! Decoding candidates, corner refinement and detector-parameter files against OpenCV 4.14
//! (fixtures from `tests/opencv/xc_decode.py`, area `decode`).
//!
//! Tolerances:
//! - canonical images, cell ratios, ids, rotations, accept/reject: bit-exact (deterministic).
//! - `SUBPIX_TOL_PX` = 0 px: cornerSubPix on OpenCV's own corners is bit-exact: both sides
//!   sample the patch in IPP's order (cv2's `getRectSubPix` goes through IPP) and sum the same
//!   float terms in the same order.
//! - `SUBPIX_DETECT_TOL_PX` = 0.1 px: full detector with SUBPIX vs OpenCV's (issue target).
//! - `MIN_WITHIN_1PX` = 95 %: markers whose corners are within 1 px of OpenCV's (issue target).
//! - `CONTOUR_TOL_PX` = 0 px: contour line fits are bit-exact. cv2's `solve(DECOMP_NORMAL)`
//!   gets `Aᵀb` from OpenBLAS (the wheel's LAPACK HAL) for runs of 100 points or more, and
//!   overcam sums in OpenBLAS's order there (`aruco::refine`); `large.json` has runs longer
//!   than OpenBLAS's depth block, where the sums come in chunks. That is parity mode
//!   (`DetectorParameters::opencv_arithmetic`, `LineFit::OpenCvParity`); the default fits in
//!   `f64` (the same on every CPU) and stays within `ACCURATE_CONTOUR_TOL_PX` of OpenCV.

// Corner k of two quads is compared side by side.
#![allow(clippy::needless_range_loop)]

use crate::common;

use image::GrayImage;
use nalgebra::Point2;
use overcam::aruco::{DetectorParameters, Dictionary};
use overcam::parity::bits::{self, BitsScratch, CellReader};
use serde_json::Value;
use std::path::Path;

/// cornerSubPix on the same corners, same window: bit-exact.
const SUBPIX_TOL_PX: f64 = 0.0;
/// Full detector with SUBPIX vs OpenCV's SUBPIX detection: same corners in, same algorithm.
const SUBPIX_DETECT_TOL_PX: f64 = 0.1;
/// Issue target: share of markers whose 4 integer corners are within 1 px of OpenCV's.
const MIN_WITHIN_1PX: f64 = 0.95;
/// Contour-line refinement: the same `f32` sums in the same order.
const CONTOUR_TOL_PX: f64 = 0.0;
/// Contour-line refinement in the default mode (`LineFit::Accurate`, `f64`) against OpenCV's
/// `f32` normal equations.
const ACCURATE_CONTOUR_TOL_PX: f64 = 0.05;

fn load_gray(dir: &Path, png: &str) -> GrayImage {
    image::open(dir.join(png))
        .unwrap_or_else(|e| panic!("cannot read {png}: {e}"))
        .to_luma8()
}

fn dictionary(data: &Path, spec: &str) -> Dictionary {
    if spec.contains('/') {
        Dictionary::load(data.join(spec).to_str().unwrap()).unwrap()
    } else {
        Dictionary::predefined(spec).unwrap().clone()
    }
}

fn quad(v: &Value) -> [Point2<f32>; 4] {
    let p = |i: usize| {
        Point2::new(
            v[i][0].as_f64().unwrap() as f32,
            v[i][1].as_f64().unwrap() as f32,
        )
    };
    [p(0), p(1), p(2), p(3)]
}

/// A detection's marker corners as the `f32` OpenCV returns.
fn marker_quads(d: &overcam::aruco::Detection) -> Vec<[Point2<f32>; 4]> {
    d.markers
        .iter()
        .map(|m| m.corners.map(|p| Point2::new(p.x as f32, p.y as f32)))
        .collect()
}

fn rotate(q: &[Point2<f32>; 4], k: usize) -> [Point2<f32>; 4] {
    [q[k % 4], q[(k + 1) % 4], q[(k + 2) % 4], q[(k + 3) % 4]]
}

/// OpenCV's `correctCornerPosition`: new[i] = old[(i − r) mod 4].
fn correct(q: &[Point2<f32>; 4], r: u8) -> [Point2<f32>; 4] {
    let r = r as usize;
    [
        q[(4 - r) % 4],
        q[(5 - r) % 4],
        q[(6 - r) % 4],
        q[(7 - r) % 4],
    ]
}

struct Fixture {
    dir: std::path::PathBuf,
    data: std::path::PathBuf,
    images: Vec<Value>,
}

fn fixture() -> Option<Fixture> {
    let dir = common::opencv_dir("decode")?;
    let data = common::data_dir()?;
    let images = common::read_json(&dir.join("images.json"))
        .as_array()
        .unwrap()
        .clone();
    Some(Fixture { dir, data, images })
}

#[cfg_attr(
    any(overcam_missing = "data", overcam_missing = "opencv:decode"),
    ignore = "needs the shared photographs (OVERCAM_DATA) and target/opencv/decode: bash tests/run.sh"
)]
#[test]
fn canonical_images_and_cell_ratios_match_opencv() {
    let Some(fx) = fixture() else { return };
    let entries = common::read_json(&fx.dir.join("canon.json"));
    let blob = std::fs::read(fx.dir.join("canon.bin")).unwrap();
    let grays: Vec<GrayImage> = fx
        .images
        .iter()
        .map(|e| load_gray(&fx.dir, e["png"].as_str().unwrap()))
        .collect();
    let params = DetectorParameters::default();
    let mut scratch = BitsScratch::default();
    let (mut images_ok, mut ratios_ok, mut total) = (0, 0, 0);
    let mut failures = Vec::new();
    for (k, e) in entries.as_array().unwrap().iter().enumerate() {
        let gray = &grays[e["image"].as_u64().unwrap() as usize];
        let corners = quad(&e["corners"]);
        let n = e["marker_size"].as_u64().unwrap() as usize;
        let cell = e["cell_size"].as_u64().unwrap() as usize;
        let side = e["side"].as_u64().unwrap() as usize;
        let off = e["offset"].as_u64().unwrap() as usize;
        let expected = &blob[off..off + side * side];
        let mut canon = Vec::new();
        bits::canonical_image(gray, &corners, side, &mut canon);
        total += 1;
        if canon == expected {
            images_ok += 1;
        } else if failures.len() < 5 {
            let diff = canon.iter().zip(expected).filter(|(a, b)| a != b).count();
            failures.push(format!(
                "entry {k} ({}): {diff} of {} canonical pixels differ, corners {corners:?}",
                e["source"],
                side * side
            ));
        }
        let mut p = params.clone();
        p.perspective_remove_pixel_per_cell = cell as i32;
        let reader = CellReader::new(n, &p);
        let ours = bits::cell_ratios(gray, &corners, &reader, &mut scratch).to_vec();
        let theirs: Vec<f32> = e["ratios"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap() as f32)
            .collect();
        if ours == theirs {
            ratios_ok += 1;
        } else if failures.len() < 10 {
            failures.push(format!(
                "entry {k}: ratios differ\n ours   {ours:?}\n opencv {theirs:?}"
            ));
        }
    }
    eprintln!(
        "canonical images identical: {images_ok}/{total}, ratios identical {ratios_ok}/{total}"
    );
    assert!(
        images_ok == total && ratios_ok == total,
        "{}",
        failures.join("\n")
    );
}

#[cfg_attr(
    any(overcam_missing = "data", overcam_missing = "opencv:decode"),
    ignore = "needs the shared photographs (OVERCAM_DATA) and target/opencv/decode: bash tests/run.sh"
)]
#[test]
fn opencv_markers_decode_to_their_id_and_corner_order() {
    let Some(fx) = fixture() else { return };
    let params = DetectorParameters::default();
    let mut scratch = BitsScratch::default();
    let (mut ok, mut total) = (0, 0);
    let mut failures = Vec::new();
    for e in &fx.images {
        let Some(spec) = e["dictionary"].as_str() else {
            continue;
        };
        let d = dictionary(&fx.data, spec);
        let gray = load_gray(&fx.dir, e["png"].as_str().unwrap());
        let none = &e["none"];
        for (m, c) in none["corners"].as_array().unwrap().iter().enumerate() {
            let out = quad(c);
            let id = none["ids"][m].as_u64().unwrap() as usize;
            for start in 0..4 {
                let input = rotate(&out, start);
                total += 1;
                match bits::decode_candidate(&gray, &input, &d, &params, &mut scratch) {
                    Some(dec)
                        if dec.identified.id == id
                            && correct(&input, dec.identified.rotation) == out =>
                    {
                        ok += 1
                    }
                    other => failures.push(format!(
                        "{} marker {m} (id {id}) start {start}: decoded {other:?}",
                        e["name"]
                    )),
                }
            }
        }
    }
    eprintln!("accepted markers decoded identically: {ok}/{total}");
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[cfg_attr(
    any(overcam_missing = "data", overcam_missing = "opencv:decode"),
    ignore = "needs the shared photographs (OVERCAM_DATA) and target/opencv/decode: bash tests/run.sh"
)]
#[test]
fn opencv_rejected_candidates_do_not_decode() {
    let Some(fx) = fixture() else { return };
    let params = DetectorParameters::default();
    let mut scratch = BitsScratch::default();
    let (mut rejected, mut total) = (0, 0);
    let mut failures = Vec::new();
    for e in &fx.images {
        let Some(spec) = e["dictionary"].as_str() else {
            continue;
        };
        let d = dictionary(&fx.data, spec);
        let gray = load_gray(&fx.dir, e["png"].as_str().unwrap());
        for c in e["none"]["rejected"].as_array().unwrap() {
            total += 1;
            match bits::decode_candidate(&gray, &quad(c), &d, &params, &mut scratch) {
                None => rejected += 1,
                Some(dec) => {
                    failures.push(format!("{}: rejected {c} decodes as {dec:?}", e["name"]))
                }
            }
        }
    }
    eprintln!("OpenCV's rejected candidates not decoded: {rejected}/{total}");
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// Default parameters, with `detectInvertedMarker` when the case says so.
fn synthetic_params(c: &Value) -> DetectorParameters {
    DetectorParameters {
        detect_inverted_marker: c["detect_inverted_marker"].as_bool().unwrap_or(false),
        ..Default::default()
    }
}

#[cfg_attr(
    any(overcam_missing = "data", overcam_missing = "opencv:decode"),
    ignore = "needs the shared photographs (OVERCAM_DATA) and target/opencv/decode: bash tests/run.sh"
)]
#[test]
fn flipped_cells_are_accepted_or_rejected_as_opencv() {
    let Some(fx) = fixture() else { return };
    let cases = common::read_json(&fx.dir.join("synthetic.json"));
    let mut scratch = BitsScratch::default();
    let mut failures = Vec::new();
    let mut checked = 0;
    for c in cases.as_array().unwrap() {
        let d = Dictionary::predefined(c["dictionary"].as_str().unwrap()).unwrap();
        let gray = load_gray(&fx.dir, c["png"].as_str().unwrap());
        let params = synthetic_params(c);
        let inverted = c["inverted"].as_bool().unwrap_or(false);
        for (m, q) in c["corners"].as_array().unwrap().iter().enumerate() {
            checked += 1;
            let id = c["ids"][m].as_u64().unwrap() as usize;
            let got = bits::decode_candidate(&gray, &quad(q), d, &params, &mut scratch);
            if got.map(|g| (g.identified.id, g.inverted)) != Some((id, inverted)) {
                failures.push(format!("{}: OpenCV id {id}, ours {got:?}", c["png"]));
            }
        }
        for q in c["rejected"].as_array().unwrap() {
            checked += 1;
            if let Some(g) = bits::decode_candidate(&gray, &quad(q), d, &params, &mut scratch) {
                failures.push(format!("{}: OpenCV rejected {q}, ours {g:?}", c["png"]));
            }
        }
    }
    eprintln!("synthetic candidates checked: {checked}");
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[cfg_attr(
    any(overcam_missing = "data", overcam_missing = "opencv:decode"),
    ignore = "needs the shared photographs (OVERCAM_DATA) and target/opencv/decode: bash tests/run.sh"
)]
#[test]
fn corner_subpix_matches_opencv_on_its_own_corners() {
    use overcam::calib::{corner_subpix, SubpixCriteria};
    let Some(fx) = fixture() else { return };
    let (mut worst, mut count) = (0.0f64, 0);
    let mut failures = Vec::new();
    for e in &fx.images {
        if e["dictionary"].is_null() {
            continue;
        }
        let gray = load_gray(&fx.dir, e["png"].as_str().unwrap());
        for (m, (c, s)) in e["none"]["corners"]
            .as_array()
            .unwrap()
            .iter()
            .zip(e["own_subpix"].as_array().unwrap())
            .enumerate()
        {
            let win = s["win"].as_u64().unwrap() as usize;
            let mut ours = quad(c);
            corner_subpix(
                &gray,
                &mut ours,
                (win, win),
                None,
                SubpixCriteria::default(),
            )
            .unwrap();
            let theirs = quad(&s["corners"]);
            for k in 0..4 {
                let d = f64::from((ours[k] - theirs[k]).norm());
                worst = worst.max(d);
                count += 1;
                if d > SUBPIX_TOL_PX {
                    failures.push(format!(
                        "{} marker {m} corner {k} (win {win}): ours {:?}, OpenCV {:?}",
                        e["name"], ours[k], theirs[k]
                    ));
                }
            }
        }
    }
    eprintln!("cornerSubPix: {count} corners, worst difference {worst:.2e} px");
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// OpenCV's SUBPIX and CONTOUR detections list the same markers as NONE, in the same order.
fn same_ids(e: &Value, key: &str) -> bool {
    e[key]["ids"] == e["none"]["ids"]
}

#[cfg_attr(
    any(overcam_missing = "data", overcam_missing = "opencv:decode"),
    ignore = "needs the shared photographs (OVERCAM_DATA) and target/opencv/decode: bash tests/run.sh"
)]
#[test]
fn aruco_subpix_rule_matches_opencv_subpix_detection() {
    use overcam::calib::SubpixCriteria;
    use overcam::parity::refine::refine_subpix;
    let Some(fx) = fixture() else { return };
    let (mut worst, mut count) = (0.0f64, 0);
    let mut failures = Vec::new();
    for e in &fx.images {
        let Some(spec) = e["dictionary"].as_str() else {
            continue;
        };
        assert!(
            same_ids(e, "subpix"),
            "{}: SUBPIX ids differ from NONE",
            e["name"]
        );
        let n = dictionary(&fx.data, spec).marker_size();
        let gray = load_gray(&fx.dir, e["png"].as_str().unwrap());
        for (m, (c, s)) in e["none"]["corners"]
            .as_array()
            .unwrap()
            .iter()
            .zip(e["subpix"]["corners"].as_array().unwrap())
            .enumerate()
        {
            let mut ours = quad(c);
            refine_subpix(&gray, &mut ours, n, 1, 0.3, 5, SubpixCriteria::default());
            let theirs = quad(s);
            for k in 0..4 {
                let d = f64::from((ours[k] - theirs[k]).norm());
                worst = worst.max(d);
                count += 1;
                if d > SUBPIX_TOL_PX {
                    failures.push(format!(
                        "{} marker {m} corner {k}: ours {:?}, OpenCV {:?}",
                        e["name"], ours[k], theirs[k]
                    ));
                }
            }
        }
    }
    eprintln!("SUBPIX detection: {count} corners, worst difference {worst:.2e} px");
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[cfg_attr(
    any(overcam_missing = "data", overcam_missing = "opencv:decode"),
    ignore = "needs the shared photographs (OVERCAM_DATA) and target/opencv/decode: bash tests/run.sh"
)]
#[test]
fn contour_refinement_matches_opencv() {
    use overcam::parity::refine::LineFit;
    // Parity mode: bit-exact. The default (f64 least squares, the same on every CPU) within
    // ACCURATE_CONTOUR_TOL_PX of OpenCV's f32 answer.
    contour_refinement_against_opencv(LineFit::opencv(), CONTOUR_TOL_PX);
    contour_refinement_against_opencv(LineFit::Accurate, ACCURATE_CONTOUR_TOL_PX);
}

fn contour_refinement_against_opencv(fit: overcam::parity::refine::LineFit, tol_px: f64) {
    use overcam::aruco::Pixel;
    use overcam::parity::refine::refine_contour_lines;
    let Some(fx) = fixture() else { return };
    let (mut worst, mut count, mut skipped) = (0.0f64, 0, 0);
    let mut failures = Vec::new();
    for e in &fx.images {
        if e["dictionary"].is_null() {
            continue;
        }
        assert!(
            same_ids(e, "contour"),
            "{}: CONTOUR ids differ from NONE",
            e["name"]
        );
        for (m, c) in e["none"]["corners"].as_array().unwrap().iter().enumerate() {
            let Some(contour) = e["contours"][m].as_array() else {
                skipped += 1;
                continue;
            };
            let contour: Vec<Pixel> = contour
                .iter()
                .map(|p| Pixel {
                    x: p[0].as_i64().unwrap() as i32,
                    y: p[1].as_i64().unwrap() as i32,
                })
                .collect();
            let mut ours = quad(c);
            assert!(
                refine_contour_lines(&contour, &mut ours, fit),
                "{} marker {m}",
                e["name"]
            );
            let theirs = quad(&e["contour"]["corners"][m]);
            for k in 0..4 {
                let d = f64::from((ours[k] - theirs[k]).norm());
                worst = worst.max(d);
                count += 1;
                if d > tol_px {
                    failures.push(format!(
                        "{} marker {m} corner {k}: ours {:?}, OpenCV {:?}",
                        e["name"], ours[k], theirs[k]
                    ));
                }
            }
        }
    }
    eprintln!("CONTOUR ({fit:?}): {count} corners, worst difference {worst:.2e} px, {skipped} markers without a matching contour");
    assert!(
        failures.is_empty(),
        "{} of {count}:\n{}",
        failures.len(),
        failures.join("\n")
    );
}

/// Our parameters as OpenCV's field names and Python values (floats widened to f64).
fn as_opencv_values(p: &DetectorParameters) -> serde_json::Map<String, Value> {
    let f = |v: f64| Value::from(v);
    let i = |v: i32| Value::from(v);
    let pairs: Vec<(&str, Value)> = vec![
        (
            "adaptiveThreshWinSizeMin",
            i(p.adaptive_thresh_win_size_min),
        ),
        (
            "adaptiveThreshWinSizeMax",
            i(p.adaptive_thresh_win_size_max),
        ),
        (
            "adaptiveThreshWinSizeStep",
            i(p.adaptive_thresh_win_size_step),
        ),
        ("adaptiveThreshConstant", f(p.adaptive_thresh_constant)),
        ("minMarkerPerimeterRate", f(p.min_marker_perimeter_rate)),
        ("maxMarkerPerimeterRate", f(p.max_marker_perimeter_rate)),
        (
            "polygonalApproxAccuracyRate",
            f(p.polygonal_approx_accuracy_rate),
        ),
        ("minCornerDistanceRate", f(p.min_corner_distance_rate)),
        ("minDistanceToBorder", i(p.min_distance_to_border)),
        ("minMarkerDistanceRate", f(p.min_marker_distance_rate)),
        ("minGroupDistance", f(f64::from(p.min_group_distance))),
        (
            "cornerRefinementMethod",
            i(p.corner_refinement_method.opencv_code()),
        ),
        ("cornerRefinementWinSize", i(p.corner_refinement_win_size)),
        (
            "relativeCornerRefinmentWinSize",
            f(f64::from(p.relative_corner_refinment_win_size)),
        ),
        (
            "cornerRefinementMaxIterations",
            i(p.corner_refinement_max_iterations),
        ),
        (
            "cornerRefinementMinAccuracy",
            f(p.corner_refinement_min_accuracy),
        ),
        ("markerBorderBits", i(p.marker_border_bits)),
        (
            "perspectiveRemovePixelPerCell",
            i(p.perspective_remove_pixel_per_cell),
        ),
        (
            "perspectiveRemoveIgnoredMarginPerCell",
            f(p.perspective_remove_ignored_margin_per_cell),
        ),
        (
            "maxErroneousBitsInBorderRate",
            f(p.max_erroneous_bits_in_border_rate),
        ),
        ("minOtsuStdDev", f(p.min_otsu_std_dev)),
        ("errorCorrectionRate", f(p.error_correction_rate)),
        (
            "aprilTagQuadDecimate",
            f(f64::from(p.april_tag_quad_decimate)),
        ),
        ("aprilTagQuadSigma", f(f64::from(p.april_tag_quad_sigma))),
        (
            "aprilTagMinClusterPixels",
            i(p.april_tag_min_cluster_pixels),
        ),
        ("aprilTagMaxNmaxima", i(p.april_tag_max_nmaxima)),
        (
            "aprilTagCriticalRad",
            f(f64::from(p.april_tag_critical_rad)),
        ),
        (
            "aprilTagMaxLineFitMse",
            f(f64::from(p.april_tag_max_line_fit_mse)),
        ),
        (
            "aprilTagMinWhiteBlackDiff",
            i(p.april_tag_min_white_black_diff),
        ),
        ("aprilTagDeglitch", i(p.april_tag_deglitch)),
        (
            "detectInvertedMarker",
            i(i32::from(p.detect_inverted_marker)),
        ),
        ("useAruco3Detection", i(i32::from(p.use_aruco3_detection))),
        (
            "minSideLengthCanonicalImg",
            i(p.min_side_length_canonical_img),
        ),
        (
            "minMarkerLengthRatioOriginalImg",
            f(f64::from(p.min_marker_length_ratio_original_img)),
        ),
        (
            "validBitIdThreshold",
            f(f64::from(p.valid_bit_id_threshold)),
        ),
    ];
    pairs.into_iter().map(|(k, v)| (k.to_string(), v)).collect()
}

fn close(a: Option<f64>, b: Option<f64>) -> bool {
    match (a, b) {
        (Some(a), Some(b)) => a == b || (a - b).abs() <= 1e-15 * a.abs().max(1.0),
        _ => false,
    }
}

fn same_values(ours: &serde_json::Map<String, Value>, theirs: &Value) -> Vec<String> {
    let theirs = theirs.as_object().unwrap();
    let mut diffs = Vec::new();
    for (k, v) in theirs {
        match ours.get(k) {
            // serde_json's float parsing may be 1 ulp off Python's repr.
            Some(o) if close(o.as_f64(), v.as_f64()) => {}
            o => diffs.push(format!("{k}: ours {o:?}, OpenCV {v}")),
        }
    }
    if ours.len() != theirs.len() {
        diffs.push(format!(
            "{} fields here, {} in OpenCV",
            ours.len(),
            theirs.len()
        ));
    }
    diffs
}

#[cfg_attr(
    any(overcam_missing = "data", overcam_missing = "opencv:decode"),
    ignore = "needs the shared photographs (OVERCAM_DATA) and target/opencv/decode: bash tests/run.sh"
)]
#[test]
fn detector_parameter_files_read_and_write_as_opencv() {
    let Some(fx) = fixture() else { return };
    let cases = common::read_json(&fx.dir.join("params.json"));
    for c in cases.as_array().unwrap() {
        let file = c["file"].as_str().unwrap();
        let text = std::fs::read_to_string(fx.dir.join(file)).unwrap();
        let (p, ignored) =
            DetectorParameters::from_opencv_yaml_with_ignored(&text, Path::new(file)).unwrap();
        let diffs = same_values(&as_opencv_values(&p), &c["read"]);
        assert!(
            diffs.is_empty(),
            "{file}: read differently:\n{}",
            diffs.join("\n")
        );
        if c.get("written_from").is_some() {
            // cv2 wrote this file from `written_from` (= what we just read): write it back.
            assert!(ignored.is_empty(), "{file}: {ignored:?}");
            assert_eq!(p.to_opencv_yaml(), text, "{file}: written text differs");
        } else {
            eprintln!("{file}: ignored keys {ignored:?}");
        }
    }
}

/// Full-detector agreement with OpenCV (after the candidate stage): ids, corners, rejected.
#[cfg_attr(
    any(overcam_missing = "data", overcam_missing = "opencv:decode"),
    ignore = "needs the shared photographs (OVERCAM_DATA) and target/opencv/decode: bash tests/run.sh"
)]
#[test]
fn detector_matches_opencv_on_the_photos() {
    use overcam::aruco::{CornerRefine, Detector};
    let Some(fx) = fixture() else { return };
    let mut lines = Vec::new();
    let mut failures = Vec::new();
    let (mut markers, mut identical, mut within_1px) = (0, 0, 0);
    let (mut rejected_same, mut images) = (0, 0);
    let (mut subpix_worst, mut subpix_count) = (0.0f64, 0);
    for e in &fx.images {
        let Some(spec) = e["dictionary"].as_str() else {
            continue;
        };
        images += 1;
        let d = dictionary(&fx.data, spec);
        let gray = load_gray(&fx.dir, e["png"].as_str().unwrap());
        let mut det = Detector::new(d.clone(), DetectorParameters::default()).unwrap();
        let ours = det.detect(&gray).unwrap();
        let none = &e["none"];
        let their_ids: Vec<u64> = none["ids"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_u64().unwrap())
            .collect();
        let our_ids: Vec<u64> = ours.markers.iter().map(|m| u64::from(m.id)).collect();
        let mut a = their_ids.clone();
        let mut b = our_ids.clone();
        a.sort_unstable();
        b.sort_unstable();
        if a != b {
            failures.push(format!(
                "{}: ids ours {our_ids:?}, OpenCV {their_ids:?}",
                e["name"]
            ));
            continue;
        }
        if our_ids != their_ids {
            lines.push(format!(
                "{}: same ids, other order: ours {our_ids:?}, OpenCV {their_ids:?}",
                e["name"]
            ));
        }
        // Pair each OpenCV marker with ours of the same id and nearest first corner.
        for (m, c) in none["corners"].as_array().unwrap().iter().enumerate() {
            let theirs = quad(c);
            let best = ours
                .markers
                .iter()
                .filter(|o| u64::from(o.id) == their_ids[m])
                .map(|o| {
                    (0..4)
                        .map(|k| {
                            let t = theirs[k];
                            ((o.corners[k].x - f64::from(t.x)).powi(2)
                                + (o.corners[k].y - f64::from(t.y)).powi(2))
                            .sqrt()
                        })
                        .fold(0.0f64, f64::max)
                })
                .fold(f64::INFINITY, f64::min);
            markers += 1;
            if best == 0.0 {
                identical += 1;
            }
            if best <= 1.0 {
                within_1px += 1;
            } else {
                lines.push(format!(
                    "{} marker {m} (id {}): worst corner {best:.2} px off",
                    e["name"], their_ids[m]
                ));
            }
        }
        let their_rej: Vec<[Point2<f32>; 4]> = none["rejected"]
            .as_array()
            .unwrap()
            .iter()
            .map(quad)
            .collect();
        let our_rej: Vec<[Point2<f32>; 4]> = ours
            .rejected
            .iter()
            .map(|q| q.map(|p| Point2::new(p.x as f32, p.y as f32)))
            .collect();
        if their_rej == our_rej {
            rejected_same += 1;
        } else {
            lines.push(format!(
                "{}: rejected lists differ ({} ours, {} OpenCV)",
                e["name"],
                our_rej.len(),
                their_rej.len()
            ));
        }
        // SUBPIX on the same detections.
        let p = DetectorParameters {
            corner_refinement_method: CornerRefine::Subpix,
            ..Default::default()
        };
        let sub = Detector::new(d.clone(), p).unwrap().detect(&gray).unwrap();
        if sub.markers.len() == ours.markers.len() && our_ids == their_ids {
            for (o, c) in sub
                .markers
                .iter()
                .zip(e["subpix"]["corners"].as_array().unwrap())
            {
                let t = quad(c);
                for k in 0..4 {
                    let dd = ((o.corners[k].x - f64::from(t[k].x)).powi(2)
                        + (o.corners[k].y - f64::from(t[k].y)).powi(2))
                    .sqrt();
                    subpix_count += 1;
                    subpix_worst = subpix_worst.max(dd);
                    if dd > SUBPIX_DETECT_TOL_PX {
                        lines.push(format!(
                            "{} SUBPIX id {} corner {k}: {dd:.3} px",
                            e["name"], o.id
                        ));
                    }
                }
            }
        }
    }
    let frac = within_1px as f64 / markers.max(1) as f64;
    eprintln!(
        "detector: {images} images, {markers} markers, {identical} with identical corners, {within_1px} within 1 px ({:.1} %), rejected lists identical in {rejected_same}/{images} images; SUBPIX {subpix_count} corners, worst {subpix_worst:.2e} px",
        100.0 * frac
    );
    for l in &lines {
        eprintln!("  {l}");
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    assert!(
        frac >= MIN_WITHIN_1PX,
        "only {:.1} % of markers within 1 px",
        100.0 * frac
    );
    assert!(
        subpix_worst <= SUBPIX_DETECT_TOL_PX,
        "SUBPIX worst {subpix_worst} px"
    );
}

/// The detector gives the same output with 1 and 2 rayon threads.
#[cfg_attr(
    any(overcam_missing = "data", overcam_missing = "opencv:decode"),
    ignore = "needs the shared photographs (OVERCAM_DATA) and target/opencv/decode: bash tests/run.sh"
)]
#[test]
fn detector_output_does_not_depend_on_thread_count() {
    use overcam::aruco::Detector;
    let Some(fx) = fixture() else { return };
    for e in fx
        .images
        .iter()
        .filter(|e| !e["dictionary"].is_null())
        .take(6)
    {
        let d = dictionary(&fx.data, e["dictionary"].as_str().unwrap());
        let gray = load_gray(&fx.dir, e["png"].as_str().unwrap());
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| {
                Detector::new(d.clone(), DetectorParameters::default())
                    .unwrap()
                    .detect(&gray)
                    .unwrap()
            })
        };
        assert_eq!(run(1), run(2), "{}", e["name"]);
    }
}

#[test]
fn detector_survives_bad_images() {
    use overcam::aruco::Detector;
    let d = Dictionary::predefined("4x4_50").unwrap().clone();
    let mut det = Detector::new(d, DetectorParameters::default()).unwrap();
    assert!(det.detect(&GrayImage::new(0, 0)).is_err());
    assert!(det.detect(&GrayImage::new(0, 10)).is_err());
    for img in [
        GrayImage::new(1, 1),
        GrayImage::new(2, 300),
        GrayImage::from_pixel(64, 48, image::Luma([0])),
        GrayImage::from_pixel(64, 48, image::Luma([255])),
        GrayImage::from_fn(320, 240, |x, y| {
            let h = (x.wrapping_mul(2_654_435_761) ^ y.wrapping_mul(40_503))
                .wrapping_mul(2_246_822_519);
            image::Luma([(h >> 24) as u8])
        }),
    ] {
        let out = det.detect(&img).unwrap();
        assert!(out
            .markers
            .iter()
            .all(|m| m.corners.iter().all(|p| p.x.is_finite() && p.y.is_finite())));
    }
}

/// Full detector with CONTOUR refinement and on the flipped-cell markers.
#[cfg_attr(
    any(overcam_missing = "data", overcam_missing = "opencv:decode"),
    ignore = "needs the shared photographs (OVERCAM_DATA) and target/opencv/decode: bash tests/run.sh"
)]
#[test]
fn detector_contour_and_synthetic_match_opencv() {
    use overcam::aruco::{CornerRefine, Detector};
    let Some(fx) = fixture() else { return };
    let mut worst = 0.0f64;
    let mut failures = Vec::new();
    for e in fx.images.iter().filter(|e| !e["dictionary"].is_null()) {
        let d = dictionary(&fx.data, e["dictionary"].as_str().unwrap());
        let gray = load_gray(&fx.dir, e["png"].as_str().unwrap());
        let p = DetectorParameters {
            corner_refinement_method: CornerRefine::Contour,
            opencv_arithmetic: true,
            ..Default::default()
        };
        let ours = Detector::new(d, p).unwrap().detect(&gray).unwrap();
        let theirs = e["contour"]["corners"].as_array().unwrap();
        if ours.markers.len() != theirs.len() {
            failures.push(format!(
                "{}: {} markers, OpenCV {}",
                e["name"],
                ours.markers.len(),
                theirs.len()
            ));
            continue;
        }
        for (o, c) in ours.markers.iter().zip(theirs) {
            let t = quad(c);
            for k in 0..4 {
                let dd = ((o.corners[k].x - f64::from(t[k].x)).powi(2)
                    + (o.corners[k].y - f64::from(t[k].y)).powi(2))
                .sqrt();
                worst = worst.max(dd);
                if dd > CONTOUR_TOL_PX {
                    failures.push(format!(
                        "{} CONTOUR id {} corner {k}: {dd:.3} px",
                        e["name"], o.id
                    ));
                }
            }
        }
    }
    let cases = common::read_json(&fx.dir.join("synthetic.json"));
    let mut synthetic = 0;
    for c in cases.as_array().unwrap() {
        let d = Dictionary::predefined(c["dictionary"].as_str().unwrap())
            .unwrap()
            .clone();
        let gray = load_gray(&fx.dir, c["png"].as_str().unwrap());
        let ours = Detector::new(d, synthetic_params(c))
            .unwrap()
            .detect(&gray)
            .unwrap();
        let ids: Vec<u64> = ours.markers.iter().map(|m| u64::from(m.id)).collect();
        let corners: Vec<[Point2<f32>; 4]> =
            c["corners"].as_array().unwrap().iter().map(quad).collect();
        let our_corners = marker_quads(&ours);
        if corners != our_corners {
            failures.push(format!(
                "{}: corners ours {our_corners:?}, OpenCV {corners:?}",
                c["png"]
            ));
        }
        let theirs: Vec<u64> = c["ids"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_u64().unwrap())
            .collect();
        synthetic += 1;
        if ids != theirs {
            failures.push(format!("{}: ids ours {ids:?}, OpenCV {theirs:?}", c["png"]));
        }
    }
    // How OpenBLAS sums on the machine that ran cv2, probed there, and overcam's model of it.
    let probed = common::read_json(&fx.dir.join("openblas.json"))["block"].clone();
    let model = overcam::parity::refine::opencv_blas_block();
    assert_eq!(
        probed,
        serde_json::json!([model.0, model.1]),
        "cv2's OpenBLAS sums deep products in blocks {probed} on this CPU, overcam models \
         {model:?}: contour runs longer than the block would not match"
    );
    let large = common::read_json(&fx.dir.join("large.json"));
    let mut longest = 0.0f64;
    for c in large.as_array().unwrap() {
        let d = Dictionary::predefined(c["dictionary"].as_str().unwrap())
            .unwrap()
            .clone();
        let gray = load_gray(&fx.dir, c["png"].as_str().unwrap());
        for (method, key) in [
            (CornerRefine::None, "none"),
            (CornerRefine::Contour, "contour"),
        ] {
            let p = DetectorParameters {
                corner_refinement_method: method,
                opencv_arithmetic: true,
                ..Default::default()
            };
            let ours = Detector::new(d.clone(), p).unwrap().detect(&gray).unwrap();
            let theirs: Vec<[Point2<f32>; 4]> = c[key]["corners"]
                .as_array()
                .unwrap()
                .iter()
                .map(quad)
                .collect();
            let our_corners = marker_quads(&ours);
            if theirs.is_empty() || our_corners != theirs {
                failures.push(format!(
                    "{} {key}: ours {our_corners:?}, OpenCV {theirs:?}",
                    c["png"]
                ));
            }
            for q in &theirs {
                for k in 0..4 {
                    longest = longest.max(f64::from((q[k] - q[(k + 1) % 4]).norm()));
                }
            }
        }
    }
    // Runs past 2 × 448 points exercise every chunk rule of the sums.
    assert!(longest > 900.0, "longest side {longest:.0} px");
    eprintln!("CONTOUR detector worst {worst:.2e} px; {synthetic} synthetic images; large markers up to {longest:.0} px a side");
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
