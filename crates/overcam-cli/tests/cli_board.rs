//! `overcam board --out F.pdf` and `overcam board guess` end to end. The PDF's page is the
//! board's true size in points and its filled rectangles, rasterised, are the board's own
//! raster (`CharucoBoard::image`) cell for cell. `board guess` names a board printed by
//! `overcam board` (parameters the test chose) and the shared GoPro photos' board (18x9,
//! SOURCES.md), writes a description `overcam charuco --board` uses, and reports bad photos
//! by name while guessing from the others.

use crate::common;
use overcam::aruco::{CharucoBoard, Dictionary, GridBoard};
use std::path::Path;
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

/// A page of a PDF as the test reads it: MediaBox (points) and the filled rectangles of its
/// (uncompressed) content stream in page points, y up.
struct Page {
    media_box: [f64; 4],
    filled: Vec<[f64; 4]>,
    text: Vec<String>,
    /// Where each shown string starts (the text origin after `Td`), page points.
    text_at: Vec<(f64, f64)>,
}

/// The file as text, one char a byte (offsets are bytes, and the header's comment line is
/// binary).
fn ascii(bytes: &[u8]) -> String {
    bytes
        .iter()
        .map(|&b| if b.is_ascii() { char::from(b) } else { '~' })
        .collect()
}

/// Checks the file structure a reader relies on: the header, `startxref` pointing at the
/// cross-reference table, each in-use entry's offset at `N 0 obj` of its own number, the
/// trailer's /Size the entry count, and `%%EOF` at the end.
fn check_structure(bytes: &[u8]) {
    assert!(bytes.starts_with(b"%PDF-1."), "no PDF header");
    let text = ascii(bytes);
    assert!(text.trim_end().ends_with("%%EOF"), "no %%EOF at the end");
    let start: usize = text
        .rsplit("startxref")
        .next()
        .and_then(|t| t.split_whitespace().next())
        .and_then(|t| t.parse().ok())
        .expect("no startxref offset");
    let table = &text[start..];
    assert!(
        table.starts_with("xref"),
        "startxref does not point at xref"
    );
    let mut lines = table.lines().skip(1);
    let header: Vec<usize> = lines
        .next()
        .unwrap()
        .split_whitespace()
        .map(|t| t.parse().unwrap())
        .collect();
    assert_eq!(header[0], 0, "one xref section from object 0");
    let count = header[1];
    assert!(count >= 5, "catalog, pages, page, font, contents: {count}");
    for number in 0..count {
        let entry: Vec<&str> = lines.next().unwrap().split_whitespace().collect();
        if entry[2] == "n" {
            let offset: usize = entry[0].parse().unwrap();
            assert!(
                text[offset..].starts_with(&format!("{number} 0 obj")),
                "xref entry {number} points at {:?}",
                &text[offset..(offset + 12).min(text.len())]
            );
        }
    }
    assert!(
        text.contains(&format!("/Size {count}")),
        "trailer /Size is not {count}"
    );
}

fn read_pdf(bytes: &[u8]) -> Page {
    check_structure(bytes);
    let text = ascii(bytes);
    let mb = text.split("/MediaBox [").nth(1).expect("no MediaBox");
    let mb: Vec<f64> = mb
        .split(']')
        .next()
        .unwrap()
        .split_whitespace()
        .map(|t| t.parse().unwrap())
        .collect();
    // The content stream: /Length bytes after `stream`, then the end-of-line and `endstream`.
    let length: usize = text
        .split("/Length ")
        .nth(1)
        .and_then(|t| t.split_whitespace().next())
        .and_then(|t| t.parse().ok())
        .expect("no stream /Length");
    let start = text.find(">>\nstream\n").expect("no content stream") + ">>\nstream\n".len();
    let stream = &text[start..start + length];
    assert!(
        text[start + length..].starts_with("\nendstream"),
        "the stream does not end at its /Length"
    );
    assert!(
        !text.contains("/Filter"),
        "the test reads uncompressed streams"
    );
    // A small interpreter of the operators a board uses: q Q cm g re f BT Tf Td Tj ET.
    let (mut stack, mut ctm, mut saved) = (
        Vec::<f64>::new(),
        [1.0, 0.0, 0.0, 1.0, 0.0, 0.0],
        Vec::new(),
    );
    let (mut path, mut filled, mut shown) = (Vec::new(), Vec::new(), Vec::new());
    let (mut origin, mut text_at) = ((0.0, 0.0), Vec::new());
    let apply =
        |m: &[f64; 6], x: f64, y: f64| (m[0] * x + m[2] * y + m[4], m[1] * x + m[3] * y + m[5]);
    let mut tokens = stream.split_whitespace().peekable();
    while let Some(tok) = tokens.next() {
        if let Ok(v) = tok.parse::<f64>() {
            stack.push(v);
            continue;
        }
        if tok.starts_with('/') {
            // A name operand (the font of Tf): no number on the stack.
            continue;
        }
        if tok.starts_with('(') {
            let mut s = tok.to_string();
            while !s.ends_with(')') {
                s.push(' ');
                s.push_str(tokens.next().unwrap());
            }
            shown.push(s[1..s.len() - 1].to_string());
            continue;
        }
        match tok {
            "q" => saved.push(ctm),
            "Q" => ctm = saved.pop().unwrap(),
            "cm" => {
                let m: [f64; 6] = stack[stack.len() - 6..].try_into().unwrap();
                // new = m × ctm
                let c = ctm;
                ctm = [
                    m[0] * c[0] + m[1] * c[2],
                    m[0] * c[1] + m[1] * c[3],
                    m[2] * c[0] + m[3] * c[2],
                    m[2] * c[1] + m[3] * c[3],
                    m[4] * c[0] + m[5] * c[2] + c[4],
                    m[4] * c[1] + m[5] * c[3] + c[5],
                ];
            }
            "re" => {
                let r: [f64; 4] = stack[stack.len() - 4..].try_into().unwrap();
                let (x0, y0) = apply(&ctm, r[0], r[1]);
                let (x1, y1) = apply(&ctm, r[0] + r[2], r[1] + r[3]);
                path.push([x0.min(x1), y0.min(y1), x0.max(x1), y0.max(y1)]);
            }
            "f" => filled.append(&mut path),
            "g" => assert_eq!(stack.last(), Some(&0.0), "fills are black"),
            "BT" => origin = apply(&ctm, 0.0, 0.0),
            "Td" => {
                let [x, y] = stack[stack.len() - 2..].try_into().unwrap();
                origin = apply(&ctm, x, y);
            }
            "Tj" => text_at.push(origin),
            "ET" | "Tf" => {}
            other => panic!("unexpected PDF operator {other}"),
        }
        stack.clear();
    }
    Page {
        media_box: [mb[0], mb[1], mb[2], mb[3]],
        filled,
        text: shown,
        text_at,
    }
}

const PT_PER_MM: f64 = 72.0 / 25.4;

/// Whether the page point of board point (x, y) mm (margin `m` mm, page height `h` pt) is in
/// a filled rectangle.
fn black_at(page: &Page, m: f64, x_mm: f64, y_mm: f64) -> bool {
    let (x, y) = (
        (m + x_mm) * PT_PER_MM,
        page.media_box[3] - (m + y_mm) * PT_PER_MM,
    );
    page.filled
        .iter()
        .any(|r| x > r[0] && x < r[2] && y > r[1] && y < r[3])
}

#[test]
fn board_pdf_has_true_size_and_the_boards_cells() {
    let tmp = tempfile::tempdir().unwrap();
    let dict = Dictionary::predefined("DICT_4X4_50").unwrap();
    // A 5x4 legacy board of 40 mm squares and 30 mm markers, ids from 7: a marker is 6
    // cells of 5 mm and sits (40 − 30)/2 = 5 mm inside its square, so a 5 mm grid holds
    // every edge of the drawing.
    let pdf = tmp.path().join("b.pdf");
    let out = overcam(&[
        "board",
        "charuco",
        "--squares",
        "5x4",
        "--square",
        "0.04",
        "--marker",
        "0.03",
        "--dictionary",
        "DICT_4X4_50",
        "--legacy",
        "--first-id",
        "7",
        "--margin-mm",
        "12",
        "--out",
        pdf.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let page = read_pdf(&std::fs::read(&pdf).unwrap());
    // True size: 200 mm + two 12 mm margins across, in points; down, the board, the margins
    // and the caption strip below (at least the board and margins).
    assert_eq!(page.media_box[..2], [0.0, 0.0]);
    assert!(
        (page.media_box[2] - 224.0 * PT_PER_MM).abs() < 1e-3,
        "{:?}",
        page.media_box
    );
    assert!(
        page.media_box[3] > 184.0 * PT_PER_MM,
        "{:?}",
        page.media_box
    );
    // The parameters, in the bottom margin (below the board, above the page's edge).
    let caption = page.text.join(" ");
    for part in [
        "ChArUco 5x4 squares",
        "square 40 mm",
        "marker 30 mm",
        "DICT_4X4_50",
        "first id 7",
        "legacy",
    ] {
        assert!(caption.contains(part), "{part:?} not in {caption:?}");
    }
    let (_, caption_y) = page.text_at[0];
    assert!(
        caption_y > 0.0 && caption_y < page.media_box[3] - (12.0 + 160.0) * PT_PER_MM,
        "caption at y {caption_y} pt"
    );
    // The board's raster at 1 px a millimetre, sampled at the centre of each 5 mm cell.
    let board = CharucoBoard::new((5, 4), 0.04, 0.03, dict.clone())
        .unwrap()
        .with_first_id(7)
        .unwrap()
        .legacy(true);
    let img = board.image(200, 160, 0, 1).unwrap();
    let mut differ = Vec::new();
    for cy in 0..32 {
        for cx in 0..40 {
            let raster_black = img.get_pixel(cx * 5 + 2, cy * 5 + 2)[0] < 128;
            let pdf_black = black_at(
                &page,
                12.0,
                f64::from(cx) * 5.0 + 2.5,
                f64::from(cy) * 5.0 + 2.5,
            );
            if raster_black != pdf_black {
                differ.push((cx, cy));
            }
        }
    }
    assert!(differ.is_empty(), "cells differ: {differ:?}");
    // Nothing black in the margins.
    assert!(!black_at(&page, 12.0, -6.0, 80.0) && !black_at(&page, 12.0, 100.0, -6.0));

    // A grid board the same way: 3x2 markers of 30 mm, 10 mm apart (a 5 mm grid again).
    let pdf = tmp.path().join("g.PDF");
    let out = overcam(&[
        "board",
        "grid",
        "--markers",
        "3x2",
        "--marker",
        "0.03",
        "--separation",
        "0.01",
        "--dictionary",
        "DICT_4X4_50",
        "--margin-mm",
        "10",
        "--out",
        pdf.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let page = read_pdf(&std::fs::read(&pdf).unwrap());
    assert!(
        (page.media_box[2] - 130.0 * PT_PER_MM).abs() < 1e-3,
        "{:?}",
        page.media_box
    );
    let grid = GridBoard::new((3, 2), 0.03, 0.01, dict.clone()).unwrap();
    let img = grid.image(110, 70, 0, 1).unwrap();
    for cy in 0..14 {
        for cx in 0..22 {
            let raster_black = img.get_pixel(cx * 5 + 2, cy * 5 + 2)[0] < 128;
            let pdf_black = black_at(
                &page,
                10.0,
                f64::from(cx) * 5.0 + 2.5,
                f64::from(cy) * 5.0 + 2.5,
            );
            assert_eq!(raster_black, pdf_black, "grid cell ({cx}, {cy})");
        }
    }

    // A chessboard: 5x4 squares of 30 mm, 10 mm margins; black where the raster is black.
    let pdf = tmp.path().join("c.pdf");
    let out = overcam(&[
        "board",
        "chessboard",
        "--squares",
        "5x4",
        "--square",
        "0.03",
        "--out",
        pdf.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let page = read_pdf(&std::fs::read(&pdf).unwrap());
    assert!(
        (page.media_box[2] - 170.0 * PT_PER_MM).abs() < 1e-3,
        "{:?}",
        page.media_box
    );
    let caption = page.text.join(" ");
    assert!(
        caption.contains("5x4 squares") && caption.contains("square 30 mm"),
        "{caption:?}"
    );
    let img = overcam::aruco::chessboard_image((5, 4), 150, 120, 0).unwrap();
    let mut blacks = 0;
    for cy in 0..4 {
        for cx in 0..5 {
            let raster_black = img.get_pixel(cx * 30 + 15, cy * 30 + 15)[0] < 128;
            let pdf_black = black_at(
                &page,
                10.0,
                f64::from(cx) * 30.0 + 15.0,
                f64::from(cy) * 30.0 + 15.0,
            );
            assert_eq!(raster_black, pdf_black, "chessboard square ({cx}, {cy})");
            blacks += usize::from(pdf_black);
        }
    }
    assert_eq!(blacks, 10);
}

#[test]
fn board_out_with_an_unknown_extension_is_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let bad = tmp.path().join("board.eps");
    let out = overcam(&[
        "board",
        "chessboard",
        "--squares",
        "5x4",
        "--square",
        "0.03",
        "--out",
        bad.to_str().unwrap(),
    ]);
    assert!(!out.status.success());
    assert!(
        stderr(&out).contains("board.eps: give a .svg, .pdf or .png"),
        "{}",
        stderr(&out)
    );
    assert!(!bad.exists());
}

fn guess(args: &[&str]) -> (Output, Option<serde_json::Value>) {
    let mut all = vec!["board", "guess"];
    all.extend(args);
    let out = overcam(&all);
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    let json = serde_json::from_str(text.trim()).ok();
    (out, json)
}

fn print_board(path: &Path, args: &[&str]) {
    let mut all = vec!["board", "charuco"];
    all.extend(args);
    all.extend(["--out", path.to_str().unwrap(), "--margin-mm", "8"]);
    let out = overcam(&all);
    assert!(out.status.success(), "{}", stderr(&out));
}

#[test]
fn guess_names_a_printed_board_and_its_description_detects_it() {
    let tmp = tempfile::tempdir().unwrap();
    let png = tmp.path().join("board.png");
    // 8x6 squares, legacy layout, ids from 20, 25 mm squares and 18 mm markers (0.72).
    print_board(
        &png,
        &[
            "--squares",
            "8x6",
            "--square",
            "0.025",
            "--marker",
            "0.018",
            "--dictionary",
            "DICT_5X5_100",
            "--legacy",
            "--first-id",
            "20",
        ],
    );
    let missing = tmp.path().join("missing.png");
    let json = tmp.path().join("guessed.json");
    let (out, spec) = guess(&[
        "--dictionary",
        "DICT_5X5_100",
        "--marker",
        "0.018",
        png.to_str().unwrap(),
        missing.to_str().unwrap(),
        "--out",
        json.to_str().unwrap(),
    ]);
    let err = stderr(&out);
    // The missing photo is named and makes the exit status 1; the board is still guessed.
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("missing.png"), "{err}");
    assert!(err.contains("smallest board"), "{err}");
    let spec = spec.unwrap_or_else(|| panic!("no JSON on stdout: {err}"));
    assert_eq!(spec["kind"], "charuco");
    assert_eq!(spec["squares"], serde_json::json!([8, 6]));
    assert_eq!(spec["legacy"], true);
    assert_eq!(spec["first_id"], 20);
    assert_eq!(spec["dictionary"], "DICT_5X5_100");
    assert_eq!(spec["marker_length"], 0.018);
    let square = spec["square_length"].as_f64().unwrap();
    assert!((square - 0.025).abs() < 0.025 * 0.02, "square {square}");
    // 8x6 squares hold 24 markers, all in the rendering, each with neighbours on a flat
    // undistorted board: every one is tested and predicted by its neighbours.
    let g = &spec["guess"];
    assert_eq!(g["ids_seen"], 24, "{g}");
    assert_eq!(g["id_range"], serde_json::json!([20, 43]), "{g}");
    assert_eq!(g["photos"], 1, "{g}");
    assert_eq!(g["detections_tested"], 24, "{g}");
    assert_eq!(g["detections_explained"], 24, "{g}");
    assert!(g["rms_marker_sides"].as_f64().unwrap() < 0.05, "{g}");
    // --out is the description alone: stdout less "guess".
    let mut alone = spec.clone();
    alone.as_object_mut().unwrap().remove("guess");
    let written: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(written, alone);
    // Both the file and stdout saved as it is are board files: each finds every corner of
    // the printed board, 7x5 = 35.
    let saved = tmp.path().join("stdout.json");
    std::fs::write(&saved, &out.stdout).unwrap();
    for board in [&json, &saved] {
        let out = overcam(&[
            "charuco",
            "--board",
            board.to_str().unwrap(),
            png.to_str().unwrap(),
        ]);
        assert!(out.status.success(), "{}", stderr(&out));
        let line: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(line["charuco_ids"].as_array().unwrap().len(), 35, "{line}");
    }
}

#[test]
fn guess_without_enough_markers_says_why() {
    let tmp = tempfile::tempdir().unwrap();
    let png = tmp.path().join("small.png");
    // 3x3 squares: 4 markers, fewer than a guess needs.
    print_board(
        &png,
        &[
            "--squares",
            "3x3",
            "--square",
            "0.04",
            "--marker",
            "0.03",
            "--dictionary",
            "DICT_4X4_50",
        ],
    );
    let (out, spec) = guess(&["--dictionary", "DICT_4X4_50", png.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(spec.is_none());
    assert!(
        stderr(&out).contains("4 distinct markers detected"),
        "{}",
        stderr(&out)
    );
    // A photo of no markers (a blank page): it says it found none.
    let blank = tmp.path().join("blank.png");
    image::GrayImage::from_pixel(320, 240, image::Luma([255]))
        .save(&blank)
        .unwrap();
    let (out, spec) = guess(&["--dictionary", "DICT_4X4_50", blank.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(spec.is_none());
    assert!(
        stderr(&out).contains("blank.png: 0 markers")
            && stderr(&out).contains("0 distinct markers detected"),
        "{}",
        stderr(&out)
    );
    // Not a picture at all: named, and then nothing to guess from.
    let txt = tmp.path().join("notes.png");
    std::fs::write(&txt, "not an image").unwrap();
    let (out, _) = guess(&["--dictionary", "DICT_4X4_50", txt.to_str().unwrap()]);
    assert!(!out.status.success());
    assert!(stderr(&out).contains("notes.png"), "{}", stderr(&out));
    assert!(
        stderr(&out).contains("no photo could be read"),
        "{}",
        stderr(&out)
    );
}

#[test]
fn guess_names_a_printed_grid_board() {
    let tmp = tempfile::tempdir().unwrap();
    let png = tmp.path().join("grid.png");
    // 5x4 markers of 40 mm, 10 mm apart (separation/marker 0.25), ids from 3.
    let out = overcam(&[
        "board",
        "grid",
        "--markers",
        "5x4",
        "--marker",
        "0.04",
        "--separation",
        "0.01",
        "--dictionary",
        "DICT_4X4_50",
        "--first-id",
        "3",
        "--out",
        png.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    // 300 dpi and 10 mm margins: 240 x 190 mm is 2835 x 2244 px plus 2 x 118; OpenCV's
    // placement rounds the last row of markers one pixel past that height, so the default
    // size may grow by up to 2 px.
    let (w, h) = image::image_dimensions(&png).unwrap();
    assert!(
        (3071..=3073).contains(&w) && (2480..=2482).contains(&h),
        "{w}x{h}"
    );
    let (out, spec) = guess(&[
        "--dictionary",
        "DICT_4X4_50",
        "--marker",
        "0.04",
        png.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let spec = spec.unwrap_or_else(|| panic!("no JSON on stdout: {}", stderr(&out)));
    assert_eq!(spec["kind"], "grid", "{spec}");
    assert_eq!(spec["markers"], serde_json::json!([5, 4]), "{spec}");
    assert_eq!(spec["first_id"], 3, "{spec}");
    assert_eq!(spec["marker_length"], 0.04, "{spec}");
    let separation = spec["separation"].as_f64().unwrap();
    assert!((separation - 0.01).abs() < 0.01 * 0.05, "{spec}");
    assert_eq!(spec["guess"]["ids_seen"], 20, "{spec}");
    // --square names a ChArUco length: refused for a grid, with the flag to use instead.
    let (out, spec) = guess(&[
        "--dictionary",
        "DICT_4X4_50",
        "--square",
        "0.04",
        png.to_str().unwrap(),
    ]);
    assert!(!out.status.success());
    assert!(spec.is_none());
    assert!(stderr(&out).contains("give --marker"), "{}", stderr(&out));
}

#[cfg_attr(
    overcam_missing = "data",
    ignore = "needs the shared photos (OVERCAM_DATA)"
)]
#[test]
fn guess_names_the_gopro_board() {
    let Some(data) = common::data_dir() else {
        return;
    };
    let dir = data.join("pycalib-gopro-charuco");
    let photos: Vec<String> = (1..=9)
        .map(|k| {
            dir.join(format!("{k:08}.jpg"))
                .to_string_lossy()
                .into_owned()
        })
        .collect();
    let mut args = vec!["--dictionary", "DICT_4X4_250", "--square", "0.015"];
    args.extend(photos.iter().map(String::as_str));
    let (out, spec) = guess(&args);
    assert!(out.status.success(), "{}", stderr(&out));
    let spec = spec.unwrap();
    // SOURCES.md: 18x9 squares, ids 0-80 (all seen, so the smallest board is the board),
    // marker/square about 0.77 measured (0.8 printed).
    assert_eq!(spec["squares"], serde_json::json!([18, 9]), "{spec}");
    assert_eq!(spec["first_id"], 0);
    let marker = spec["marker_length"].as_f64().unwrap();
    assert!((marker / 0.015 - 0.77).abs() < 0.03, "{spec}");
    assert!(stderr(&out).contains("rows (9)"), "{}", stderr(&out));
    // Every id of the board is in some photo; through the wide lens most markers are still
    // where their neighbours put them (a neighbourhood is two or three squares).
    let g = &spec["guess"];
    assert_eq!(g["ids_seen"], 81, "{g}");
    assert_eq!(g["id_range"], serde_json::json!([0, 80]), "{g}");
    assert_eq!(g["photos"], 9, "{g}");
    let (explained, tested) = (
        g["detections_explained"].as_f64().unwrap(),
        g["detections_tested"].as_f64().unwrap(),
    );
    assert!(tested >= 81.0 && explained >= 0.8 * tested, "{g}");
}
