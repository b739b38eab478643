//! `overcam detect` end to end on images whose marker corners are known by construction
//! (a marker image pasted at a known offset), plus the pose fields, annotation, thread-count
//! independence, and bad input.

use crate::common;

use image::{GrayImage, Luma};
use overcam::aruco::{marker_image, Dictionary};
use serde_json::Value;
use std::path::Path;
use std::process::Command;

use common::PINHOLE_400X300_YAML as CALIB;

/// Marker `id` of 4x4_50, `side` pixels including its black border, pasted at (x0, y0) on a
/// white 400x300 image. Its outer corners are the pixel centres (x0, y0) .. (x0+side-1, ...).
fn scene(markers: &[(u32, u32, u32, u32)]) -> GrayImage {
    let dict = Dictionary::predefined("4x4_50").unwrap();
    let mut img = GrayImage::from_pixel(400, 300, Luma([255]));
    for &(id, side, x0, y0) in markers {
        let m = marker_image(dict, id as usize, side, 1).unwrap();
        image::imageops::replace(&mut img, &m, x0 as i64, y0 as i64);
    }
    img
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
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("not JSON: {l}: {e}")))
        .collect()
}

fn setup(dir: &Path) {
    scene(&[(7, 120, 40, 60), (3, 90, 250, 100)])
        .save(dir.join("two.png"))
        .unwrap();
    GrayImage::from_pixel(64, 64, Luma([255]))
        .save(dir.join("empty.png"))
        .unwrap();
    std::fs::write(dir.join("cam.yaml"), CALIB).unwrap();
    std::fs::write(dir.join("junk.jpg"), b"\xff\xd8 truncated").unwrap();
}

fn corners(m: &Value) -> Vec<(f64, f64)> {
    m["corners"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| (c[0].as_f64().unwrap(), c[1].as_f64().unwrap()))
        .collect()
}

#[test]
fn ids_and_integer_corners_are_the_pasted_markers() {
    let dir = tempfile::tempdir().unwrap();
    setup(dir.path());
    let p = dir.path().join("two.png");
    let out = overcam(&[
        "detect".as_ref(),
        "--refine".as_ref(),
        "none".as_ref(),
        p.as_os_str(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let l = &lines(&out)[0];
    assert_eq!(l["width"], 400);
    assert_eq!(l["height"], 300);
    assert!(l["detect_ms"].as_f64().unwrap() >= 0.0);
    let markers = l["markers"].as_array().unwrap();
    let mut ids: Vec<u64> = markers.iter().map(|m| m["id"].as_u64().unwrap()).collect();
    ids.sort();
    assert_eq!(ids, vec![3, 7]);
    for m in markers {
        let (side, x0, y0) = if m["id"] == 7 {
            (120.0, 40.0, 60.0)
        } else {
            (90.0, 250.0, 100.0)
        };
        let e = side - 1.0;
        // Clockwise from the marker's top-left; the marker is upright.
        let expected = [(x0, y0), (x0 + e, y0), (x0 + e, y0 + e), (x0, y0 + e)];
        assert_eq!(corners(m), expected.to_vec(), "marker {}", m["id"]);
        assert_eq!(m["hamming"], 0);
        assert!(m.get("pose").is_none());
    }
}

#[test]
fn subpix_default_stays_near_the_true_corners() {
    let dir = tempfile::tempdir().unwrap();
    setup(dir.path());
    let out = overcam(&["detect".as_ref(), dir.path().join("two.png").as_os_str()]);
    assert!(out.status.success());
    for m in lines(&out)[0]["markers"].as_array().unwrap() {
        let (side, x0, y0) = if m["id"] == 7 {
            (120.0, 40.0, 60.0)
        } else {
            (90.0, 250.0, 100.0)
        };
        // The true edge of a pasted marker lies half a pixel outside the outer pixel centres.
        let t = [
            (x0 - 0.5, y0 - 0.5),
            (x0 + side - 0.5, y0 - 0.5),
            (x0 + side - 0.5, y0 + side - 0.5),
            (x0 - 0.5, y0 + side - 0.5),
        ];
        for (c, t) in corners(m).iter().zip(t) {
            assert!((c.0 - t.0).hypot(c.1 - t.1) < 0.75, "{c:?} vs {t:?}");
        }
    }
}

#[test]
fn pose_fields_with_calibration_and_per_id_lengths() {
    let dir = tempfile::tempdir().unwrap();
    setup(dir.path());
    let d = dir.path();
    let out = overcam(&[
        "detect".as_ref(),
        "--calib".as_ref(),
        d.join("cam.yaml").as_os_str(),
        "--marker-length".as_ref(),
        "7=0.12".as_ref(),
        d.join("two.png").as_os_str(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for m in lines(&out)[0]["markers"].as_array().unwrap() {
        if m["id"] == 7 {
            let pose = &m["pose"];
            let tz = pose["tvec"][2].as_f64().unwrap();
            // 120 px for 0.12 m at f = 500 px: about 0.5 m away.
            assert!((tz - 0.5).abs() < 0.01, "{pose}");
            assert!(pose["reprojection_error"].as_f64().unwrap() < 0.5);
            assert_eq!(pose["rvec"].as_array().unwrap().len(), 3);
            assert!(pose.get("alternative").is_some() && pose.get("ambiguity").is_some());
        } else {
            assert!(m.get("pose").is_none());
            assert!(m["pose_error"]
                .as_str()
                .unwrap()
                .contains("no --marker-length for id 3"));
        }
    }
}

#[test]
fn bad_files_are_reported_and_the_rest_processed() {
    let dir = tempfile::tempdir().unwrap();
    setup(dir.path());
    let d = dir.path();
    let ann = d.join("ann");
    std::fs::create_dir(&ann).unwrap();
    let out = overcam(&[
        "detect".as_ref(),
        "--annotate".as_ref(),
        ann.as_os_str(),
        d.join("junk.jpg").as_os_str(),
        d.join("two.png").as_os_str(),
        d.join("missing.png").as_os_str(),
        d.join("empty.png").as_os_str(),
    ]);
    assert_eq!(out.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("junk.jpg") && stderr.contains("missing.png"),
        "{stderr}"
    );
    let l = lines(&out);
    assert_eq!(l.len(), 4);
    assert!(l[0]["error"].is_string() && l[2]["error"].is_string());
    assert_eq!(l[1]["markers"].as_array().unwrap().len(), 2);
    assert_eq!(l[3]["markers"].as_array().unwrap().len(), 0);
    assert!(ann.join("two.png").is_file() && ann.join("empty.png").is_file());
    assert!(!ann.join("junk.png").exists());
}

#[test]
fn one_and_two_threads_give_the_same_markers() {
    let dir = tempfile::tempdir().unwrap();
    setup(dir.path());
    let p = dir.path().join("two.png");
    let run = |n: &str| {
        let mut l = lines(&overcam(&[
            "detect".as_ref(),
            "--threads".as_ref(),
            n.as_ref(),
            p.as_os_str(),
        ]))[0]
            .clone();
        l.as_object_mut().unwrap().remove("detect_ms");
        l
    };
    assert_eq!(run("1"), run("2"));
}

/// Over more images than threads the images are worked on in parallel: every thread count
/// prints the same lines (errors included) in the order of the arguments.
#[test]
fn many_images_on_several_threads_keep_their_lines_and_order() {
    let dir = tempfile::tempdir().unwrap();
    setup(dir.path());
    let d = dir.path();
    let mut names = Vec::new();
    for k in 0..9u32 {
        let name = format!("s{k}.png");
        scene(&[
            (k % 5, 60 + 8 * k, 20 + 10 * k, 30),
            (9, 70, 280, 150 + 5 * k),
        ])
        .save(d.join(&name))
        .unwrap();
        names.push(name);
    }
    names.insert(3, "junk.jpg".into());
    names.insert(6, "empty.png".into());
    names.push("missing.png".into());
    let run = |n: &str| {
        let mut args: Vec<std::ffi::OsString> = vec!["detect".into(), "--threads".into(), n.into()];
        args.extend(names.iter().map(|m| d.join(m).into_os_string()));
        let refs: Vec<&std::ffi::OsStr> = args.iter().map(|a| a.as_os_str()).collect();
        let out = overcam(&refs);
        assert_eq!(
            out.status.code(),
            Some(1),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let mut l = lines(&out);
        for line in &mut l {
            line.as_object_mut().unwrap().remove("detect_ms");
        }
        l
    };
    let one = run("1");
    assert_eq!(one.len(), names.len());
    for (line, name) in one.iter().zip(&names) {
        assert!(
            line["image"].as_str().unwrap().ends_with(name.as_str()),
            "{line}"
        );
    }
    assert_eq!(one[0]["markers"].as_array().unwrap().len(), 2, "{}", one[0]);
    assert!(one[3]["error"].is_string() && one[names.len() - 1]["error"].is_string());
    assert_eq!(run("2"), one);
    assert_eq!(run("3"), one);
}

#[test]
fn bad_arguments_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    setup(dir.path());
    let d = dir.path();
    for (args, needle) in [
        (vec!["--dict", "9x9_50"], "9x9_50"),
        (
            vec!["--calib", "cam.yaml", "--marker-length", "-1"],
            "positive",
        ),
        (
            vec!["--calib", "cam.yaml", "--marker-length", "x=0.1"],
            "not a marker id",
        ),
        (vec!["--annotate", "no/such/dir"], "no/such/dir"),
        (vec!["--threads", "0"], "threads"),
    ] {
        let mut full: Vec<std::ffi::OsString> = vec!["detect".into()];
        for a in &args {
            full.push(if a.ends_with(".yaml") {
                d.join(a).into()
            } else {
                a.into()
            });
        }
        full.push(d.join("two.png").into());
        let refs: Vec<&std::ffi::OsStr> = full.iter().map(|s| s.as_os_str()).collect();
        let out = overcam(&refs);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.contains(needle), "{args:?}: {stderr}");
        assert!(!stderr.contains("panicked"), "{stderr}");
    }
}

/// CRC-32 (IEEE) for hand-made PNG chunks.
fn crc32(bytes: &[u8]) -> u32 {
    let mut crc = 0xFFFF_FFFFu32;
    for &b in bytes {
        crc ^= u32::from(b);
        for _ in 0..8 {
            crc = if crc & 1 != 0 {
                (crc >> 1) ^ 0xEDB8_8320
            } else {
                crc >> 1
            };
        }
    }
    !crc
}

/// A PNG signature and IHDR chunk declaring `w`x`h` grey pixels, with no image data.
fn png_header_only(w: u32, h: u32) -> Vec<u8> {
    let mut out = b"\x89PNG\r\n\x1a\n".to_vec();
    let mut chunk = b"IHDR".to_vec();
    chunk.extend_from_slice(&w.to_be_bytes());
    chunk.extend_from_slice(&h.to_be_bytes());
    chunk.extend_from_slice(&[8, 0, 0, 0, 0]); // 8-bit grey, deflate, no filter, no interlace
    out.extend_from_slice(&13u32.to_be_bytes());
    out.extend_from_slice(&chunk);
    out.extend_from_slice(&crc32(&chunk).to_be_bytes());
    out
}

#[test]
fn degenerate_huge_and_busy_images_are_reported_or_processed_without_panic() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::write(d.join("huge.png"), png_header_only(100_000, 100_000)).unwrap();
    std::fs::write(d.join("zero.png"), b"").unwrap();
    let mut truncated = std::fs::read({
        let p = d.join("ok.png");
        scene(&[(7, 120, 40, 60)]).save(&p).unwrap();
        p
    })
    .unwrap();
    truncated.truncate(truncated.len() / 2);
    std::fs::write(d.join("truncated.png"), truncated).unwrap();
    GrayImage::from_pixel(1, 1, Luma([0]))
        .save(d.join("one.png"))
        .unwrap();
    GrayImage::from_pixel(2, 2, Luma([255]))
        .save(d.join("two_by_two.png"))
        .unwrap();
    GrayImage::from_pixel(640, 480, Luma([0]))
        .save(d.join("black.png"))
        .unwrap();
    GrayImage::from_pixel(640, 480, Luma([255]))
        .save(d.join("white.png"))
        .unwrap();
    let mut seed = 0x9E37_79B9_7F4A_7C15u64;
    GrayImage::from_fn(640, 480, |_, _| {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        Luma([(seed >> 56) as u8])
    })
    .save(d.join("noise.png"))
    .unwrap();
    // 3600 separate black 12x12 squares: every one is a quad candidate.
    GrayImage::from_fn(1920, 1080, |x, y| {
        Luma([if (x % 24) < 12 && (y % 24) < 12 {
            0
        } else {
            255
        }])
    })
    .save(d.join("quads.png"))
    .unwrap();
    let names = [
        "huge.png",
        "zero.png",
        "truncated.png",
        "one.png",
        "two_by_two.png",
        "black.png",
        "white.png",
        "noise.png",
        "quads.png",
        "ok.png",
    ];
    let paths: Vec<std::path::PathBuf> = names.iter().map(|n| d.join(n)).collect();
    let mut args: Vec<&std::ffi::OsStr> = vec!["detect".as_ref()];
    args.extend(paths.iter().map(|p| p.as_os_str()));
    let out = overcam(&args);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    let l = lines(&out);
    assert_eq!(l.len(), names.len(), "one line per input: {l:?}");
    for (line, name) in l.iter().zip(names) {
        assert!(line["image"].as_str().unwrap().ends_with(name), "{line}");
        let failed = matches!(name, "huge.png" | "zero.png" | "truncated.png");
        assert_eq!(line["error"].is_string(), failed, "{name}: {line}");
        if failed {
            assert!(
                stderr.contains(name),
                "{name} not named on stderr: {stderr}"
            );
        } else {
            assert_eq!(
                line["markers"].as_array().map(Vec::len),
                Some(usize::from(name == "ok.png")),
                "{name}: {line}"
            );
        }
    }
    let huge = l[0]["error"].as_str().unwrap();
    assert!(huge.contains("limit"), "huge header: {huge}");
}

/// Markers `(id, side, x0, y0)` of `dictionary` on a white 400x300 image, as [`scene`].
fn scene_of(dictionary: &str, markers: &[(u32, u32, u32, u32)]) -> GrayImage {
    let dict = Dictionary::predefined(dictionary).unwrap();
    let mut img = GrayImage::from_pixel(400, 300, Luma([255]));
    for &(id, side, x0, y0) in markers {
        let m = marker_image(dict, id as usize, side, 1).unwrap();
        image::imageops::replace(&mut img, &m, x0 as i64, y0 as i64);
    }
    img
}

fn stderr_of(out: &std::process::Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// A 6x6 marker seen with the 4x4 default dictionary is a rejected candidate whose corners are
/// the pasted square's (as a set: OpenCV does not orient what it cannot decode).
#[test]
fn rejected_candidates_give_their_corners_on_request() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("six.png");
    scene_of("6x6_250", &[(30, 120, 50, 70)]).save(&p).unwrap();
    let plain = lines(&overcam(&[
        "detect".as_ref(),
        "--refine".as_ref(),
        "none".as_ref(),
        p.as_os_str(),
    ]));
    assert_eq!(plain[0]["markers"].as_array().unwrap().len(), 0);
    assert!(
        plain[0]["rejected"].as_u64().unwrap() >= 1,
        "{:?}",
        plain[0]
    );
    assert!(plain[0].get("rejected_corners").is_none());

    let out = overcam(&[
        "detect".as_ref(),
        "--refine".as_ref(),
        "none".as_ref(),
        "--rejected".as_ref(),
        p.as_os_str(),
    ]);
    let l = &lines(&out)[0];
    let quads = l["rejected_corners"].as_array().unwrap();
    assert_eq!(quads.len() as u64, l["rejected"].as_u64().unwrap());
    let mut outer: Vec<(f64, f64)> =
        vec![(50.0, 70.0), (169.0, 70.0), (169.0, 189.0), (50.0, 189.0)];
    outer.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let found = quads.iter().any(|q| {
        let mut c: Vec<(f64, f64)> = q
            .as_array()
            .unwrap()
            .iter()
            .map(|p| (p[0].as_f64().unwrap(), p[1].as_f64().unwrap()))
            .collect();
        c.sort_by(|a, b| a.partial_cmp(b).unwrap());
        c == outer
    });
    assert!(found, "the pasted square is not among {quads:?}");
}

#[test]
fn dict_auto_names_the_dictionary_that_explains_the_markers() {
    let dir = tempfile::tempdir().unwrap();
    let a = dir.path().join("a.png");
    let b = dir.path().join("b.png");
    scene_of("6x6_250", &[(3, 100, 30, 40), (120, 100, 220, 120)])
        .save(&a)
        .unwrap();
    scene_of("6x6_250", &[(7, 110, 150, 90)]).save(&b).unwrap();
    let out = overcam(&[
        "detect".as_ref(),
        "--dict".as_ref(),
        "auto".as_ref(),
        a.as_os_str(),
        b.as_os_str(),
    ]);
    assert!(out.status.success(), "{}", stderr_of(&out));
    // Id 120 needs 6x6_250; 6x6_1000 explains the markers too, but is larger.
    assert!(
        stderr_of(&out).contains("--dict auto chose 6x6_250: 3 markers"),
        "{}",
        stderr_of(&out)
    );
    let l = lines(&out);
    let ids = |v: &Value| -> Vec<u64> {
        let mut ids: Vec<u64> = v["markers"]
            .as_array()
            .unwrap()
            .iter()
            .map(|m| m["id"].as_u64().unwrap())
            .collect();
        ids.sort();
        ids
    };
    assert_eq!((ids(&l[0]), ids(&l[1])), (vec![3, 120], vec![7]));
    assert!(l.iter().all(|v| v["dictionary"] == "6x6_250"), "{l:?}");

    // Nothing to explain: said, and the default used.
    let e = dir.path().join("e.png");
    GrayImage::from_pixel(64, 64, Luma([255])).save(&e).unwrap();
    let out = overcam(&[
        "detect".as_ref(),
        "--dict".as_ref(),
        "auto".as_ref(),
        e.as_os_str(),
    ]);
    assert!(out.status.success());
    assert!(
        stderr_of(&out).contains("no predefined dictionary identifies a marker"),
        "{}",
        stderr_of(&out)
    );
    assert_eq!(lines(&out)[0]["dictionary"], "4x4_50");
}

#[test]
fn the_default_dictionary_warns_when_another_explains_the_photo() {
    let dir = tempfile::tempdir().unwrap();
    let six = dir.path().join("six.png");
    scene_of("6x6_250", &[(3, 100, 30, 40), (120, 100, 220, 120)])
        .save(&six)
        .unwrap();
    let out = overcam(&["detect".as_ref(), six.as_os_str()]);
    assert!(out.status.success());
    let err = stderr_of(&out);
    assert!(
        err.contains("warning: no --dict was given, so 4x4_50 was used")
            && err.contains("6x6_250 identifies 2 marker(s) where 4x4_50 identifies 0")
            && err.contains("--dict 6x6_250"),
        "{err}"
    );
    assert_eq!(lines(&out)[0]["dictionary"], "4x4_50");

    // Right dictionary (given or the default): no warning.
    let out = overcam(&[
        "detect".as_ref(),
        "--dict".as_ref(),
        "6x6_250".as_ref(),
        six.as_os_str(),
    ]);
    assert!(!stderr_of(&out).contains("warning"), "{}", stderr_of(&out));
    setup(dir.path());
    let out = overcam(&["detect".as_ref(), dir.path().join("two.png").as_os_str()]);
    assert!(!stderr_of(&out).contains("warning"), "{}", stderr_of(&out));
}
