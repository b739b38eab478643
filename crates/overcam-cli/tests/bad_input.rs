//! Bad input, end to end through the real `overcam` binary: every input is generated here in a
//! temporary folder, and every bad one is mixed with good ones in the same run.
//!
//! Images (`detect`, `chessboard`, `undistort`, `localize --images`, `calibrate`): PNG and
//! JPEG cut in half, corrupt bytes in the middle, zero-byte files, headers declaring
//! 100000x100000 (PNG) and 65000x65000 (JPEG) and a 16384x16384 16-bit RGBA PNG (2 GiB) that
//! the decoder limits (`MAX_IMAGE_SIDE_PX`, `MAX_DECODE_ALLOC_BYTES` in `src/image_io.rs`)
//! must refuse before allocating, text named `.png`, a folder named `.png` and a missing path.
//! A complete 16000x16000 PNG of 250 KB and one just over the 64-megapixel budget are refused
//! from their header by every image command, and `--max-pixels` lets the latter through.
//! For each: the documented exit code (1: some inputs failed, the others processed), the bad
//! file named on stderr with its problem ([`BadImage::message`]), no panic, an `error` JSON
//! line in its place, and the good image's output present and right. Degenerate but valid
//! images (1x1, 2x2, uniform black and white) must be processed without error.
//!
//! Files (`--calib`, `--dict`, `--params`, and `/dev/zero` for each): one row per defect with
//! the message fragment the error must contain; the command exits 2, names the file, does not
//! panic, says nothing twice (an error chain whose cause is already quoted) and prints no
//! result line. Floor-map JSON (`localize --map`) through `WorldMap::load`.
//!
//! Folder listings: entries that are not frames (subfolders, pipes) are named on stderr.
//! File names that are not UTF-8, for every image command: processed, shown lossily in the
//! JSON with `"path_lossy": true`. Numeric options out of range: exit code 2 at parse time,
//! naming the option, within seconds (a subprocess that hangs is killed and reported).
//! Outputs: never over an input or each other, a trailing `/` creates the folder, a full disk
//! (`/dev/full`, only through a symlink so that a regression cannot replace the device), a
//! path under a file and an unsupported format are clear errors that truncate nothing, and
//! `calibrate` keeps its summary when `--out` fails. The pose server of `localize --serve`:
//! a client that half-closes gets every reply, then EOF.
//!
//! No tolerances: every check is exact (messages, exit codes, ids).

use crate::common;

use image::codecs::jpeg::JpegEncoder;
use image::{GrayImage, ImageEncoder, Luma};
use overcam::aruco::{marker_image, Dictionary};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use common::PINHOLE_400X300_YAML as CALIB;

/// The same camera as overcam JSON, without an image size.
const CALIB_JSON: &str = r#"{
  "schema_version": 1,
  "camera_matrix": [[500.0, 0.0, 199.5], [0.0, 500.0, 149.5], [0.0, 0.0, 1.0]],
  "dist_coeffs": [0.0, 0.0, 0.0, 0.0, 0.0]
}
"#;

/// The same camera as ROS camera_info YAML.
const CALIB_ROS: &str = "image_width: 400
image_height: 300
camera_name: cam
camera_matrix:
  rows: 3
  cols: 3
  data: [500.0, 0.0, 199.5, 0.0, 500.0, 149.5, 0.0, 0.0, 1.0]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [0.0, 0.0, 0.0, 0.0, 0.0]
";

/// The same camera as OpenCV FileStorage XML.
const CALIB_XML: &str = r#"<?xml version="1.0"?>
<opencv_storage>
<image_width>400</image_width>
<image_height>300</image_height>
<camera_matrix type_id="opencv-matrix">
  <rows>3</rows>
  <cols>3</cols>
  <dt>d</dt>
  <data>500. 0. 199.5 0. 500. 149.5 0. 0. 1.</data></camera_matrix>
<distortion_coefficients type_id="opencv-matrix">
  <rows>1</rows>
  <cols>5</cols>
  <dt>d</dt>
  <data>0. 0. 0. 0. 0.</data></distortion_coefficients>
</opencv_storage>
"#;

fn overcam<S: AsRef<std::ffi::OsStr>>(args: &[S]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_overcam"))
        .args(args)
        .env_remove("RUST_BACKTRACE")
        .output()
        .expect("run overcam")
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

fn lines(out: &Output) -> Vec<Value> {
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("not JSON: {l}: {e}")))
        .collect()
}

fn assert_no_panic(out: &Output, what: &str) {
    let err = stderr(out);
    assert!(
        !err.contains("panicked") && !err.contains("RUST_BACKTRACE"),
        "{what}: overcam panicked:\n{err}"
    );
    // A signal (abort on a failed allocation, stack overflow) leaves no exit code.
    assert!(
        out.status.code().is_some(),
        "{what}: killed: {:?}\n{err}",
        out.status
    );
}

/// Fails when a message repeats one of its `: `-separated parts (an error chain printed with
/// a cause that the message above it already quotes: "x.yaml: No such file or directory (os
/// error 2): No such file or directory (os error 2)").
fn assert_no_repeated_part(message: &str, what: &str) {
    let parts: Vec<&str> = message.split(": ").map(str::trim).collect();
    for (i, a) in parts.iter().enumerate() {
        assert!(
            a.len() < 8 || !parts[i + 1..].contains(a),
            "{what}: {a:?} printed twice in {message:?}"
        );
    }
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

// ---------------------------------------------------------------------------------------------
// Images
// ---------------------------------------------------------------------------------------------

/// Marker `id` of 4x4_50, `side` px, pasted at (x0, y0) on a white 400x300 image.
fn scene(markers: &[(usize, u32, i64, i64)]) -> GrayImage {
    let dict = Dictionary::predefined("4x4_50").unwrap();
    let mut img = GrayImage::from_pixel(400, 300, Luma([255]));
    for &(id, side, x0, y0) in markers {
        let m = marker_image(dict, id, side, 1).unwrap();
        image::imageops::replace(&mut img, &m, x0, y0);
    }
    img
}

/// A 9x6 (inner corners) chessboard of 30 px squares on a white 400x300 image.
fn board() -> GrayImage {
    GrayImage::from_fn(400, 300, |x, y| {
        let u = (x as f64 - 60.5) / 30.0 + 1.0;
        let v = (y as f64 - 50.5) / 30.0 + 1.0;
        let inside = u >= 0.0 && v >= 0.0 && u < 10.0 && v < 7.0;
        let black = inside && (u.floor() as i64 + v.floor() as i64) % 2 == 0;
        Luma([if black { 25 } else { 225 }])
    })
}

fn png_bytes(img: &GrayImage) -> Vec<u8> {
    let mut out = Vec::new();
    image::codecs::png::PngEncoder::new(&mut out)
        .write_image(
            img.as_raw(),
            img.width(),
            img.height(),
            image::ExtendedColorType::L8,
        )
        .unwrap();
    out
}

fn jpeg_bytes(img: &GrayImage) -> Vec<u8> {
    let mut out = Vec::new();
    JpegEncoder::new_with_quality(&mut out, 90)
        .write_image(
            img.as_raw(),
            img.width(),
            img.height(),
            image::ExtendedColorType::L8,
        )
        .unwrap();
    out
}

/// CRC-32 (IEEE) of PNG chunks.
fn crc32(bytes: &[u8]) -> u32 {
    let mut crc = !0u32;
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

/// A valid PNG whose IHDR declares `width` x `height` (bit depth, colour type given) followed by
/// the pixel data of a small image: the decoder must refuse it from the header alone.
fn png_with_header(width: u32, height: u32, bit_depth: u8, colour_type: u8) -> Vec<u8> {
    let mut png = png_bytes(&GrayImage::from_pixel(8, 8, Luma([128])));
    // Signature (8) + length (4) + "IHDR" (4), then width, height, depth, colour type.
    let ihdr = 8 + 4;
    png[ihdr + 4..ihdr + 8].copy_from_slice(&width.to_be_bytes());
    png[ihdr + 8..ihdr + 12].copy_from_slice(&height.to_be_bytes());
    png[ihdr + 12] = bit_depth;
    png[ihdr + 13] = colour_type;
    let crc = crc32(&png[ihdr..ihdr + 4 + 13]);
    png[ihdr + 17..ihdr + 21].copy_from_slice(&crc.to_be_bytes());
    png
}

/// A PNG chunk: length, type, data, CRC.
fn png_chunk(out: &mut Vec<u8>, kind: &[u8; 4], data: &[u8]) {
    out.extend_from_slice(&(data.len() as u32).to_be_bytes());
    let start = out.len();
    out.extend_from_slice(kind);
    out.extend_from_slice(data);
    let crc = crc32(&out[start..]);
    out.extend_from_slice(&crc.to_be_bytes());
}

/// A complete, valid 8-bit grey PNG of `width` x `height` black pixels, written row by row
/// through zlib so that the test never holds the image: 16000x16000 is 256 MB of pixels and
/// about 250 KB on disk, the issue's "small file that takes gigabytes".
fn uniform_png(width: u32, height: u32) -> Vec<u8> {
    use std::io::Write;
    let mut zlib = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::best());
    let row = vec![0u8; width as usize + 1]; // filter byte 0, then the pixels
    for _ in 0..height {
        zlib.write_all(&row).unwrap();
    }
    let idat = zlib.finish().unwrap();
    let mut png = b"\x89PNG\r\n\x1a\n".to_vec();
    let mut ihdr = Vec::new();
    ihdr.extend_from_slice(&width.to_be_bytes());
    ihdr.extend_from_slice(&height.to_be_bytes());
    ihdr.extend_from_slice(&[8, 0, 0, 0, 0]); // depth 8, grey, deflate, no filter, no interlace
    png_chunk(&mut png, b"IHDR", &ihdr);
    png_chunk(&mut png, b"IDAT", &idat);
    png_chunk(&mut png, b"IEND", &[]);
    png
}

/// A small JPEG whose SOF0 header is patched to declare `width` x `height`.
fn jpeg_with_header(width: u16, height: u16) -> Vec<u8> {
    let mut jpg = jpeg_bytes(&GrayImage::from_pixel(16, 16, Luma([128])));
    let sof = jpg
        .windows(2)
        .position(|w| w == [0xFF, 0xC0])
        .expect("baseline JPEG has SOF0");
    // FF C0, length (2), precision (1), height (2), width (2).
    jpg[sof + 5..sof + 7].copy_from_slice(&height.to_be_bytes());
    jpg[sof + 7..sof + 9].copy_from_slice(&width.to_be_bytes());
    jpg
}

/// `bytes` with 64 bytes in the middle overwritten by a pattern.
fn corrupted(mut bytes: Vec<u8>) -> Vec<u8> {
    let mid = bytes.len() / 2;
    for (i, b) in bytes[mid..mid + 64].iter_mut().enumerate() {
        *b = (i as u8).wrapping_mul(37) ^ 0x5A;
    }
    bytes
}

/// One bad image file: its name and the fragment the error message must contain.
struct BadImage {
    name: &'static str,
    /// Fragment of the message, matched case-insensitively; `None` where the format cannot
    /// tell (a JPEG with corrupt entropy data may still decode into a picture).
    message: Option<&'static str>,
}

/// Writes the bad image files into `dir` (built from `good`, a real image of the command's
/// kind, so that the truncated and corrupt files are cut from a real encoding).
fn write_bad_images(dir: &Path, good: &GrayImage) -> Vec<BadImage> {
    let png = png_bytes(good);
    let jpg = jpeg_bytes(good);
    let files: Vec<(&'static str, Vec<u8>, Option<&'static str>)> = vec![
        (
            "truncated.png",
            png[..png.len() / 2].to_vec(),
            Some("not a readable image"),
        ),
        ("truncated.jpg", jpg[..jpg.len() / 2].to_vec(), None),
        ("corrupt.png", corrupted(png.clone()), Some("decoding png")),
        ("corrupt.jpg", corrupted(jpg.clone()), None),
        ("empty.png", Vec::new(), Some("not a readable image")),
        ("empty.jpg", Vec::new(), Some("not a readable image")),
        (
            "huge.png",
            png_with_header(100_000, 100_000, 8, 0),
            Some("limit"),
        ),
        (
            "huge16.png",
            png_with_header(16_384, 16_384, 16, 6),
            Some("limit"),
        ),
        ("huge.jpg", jpeg_with_header(65_000, 65_000), Some("limit")),
        (
            "text.png",
            b"this is a text file, not a PNG\n".to_vec(),
            Some("not a readable image"),
        ),
    ];
    let mut bad = Vec::new();
    for (name, bytes, message) in files {
        std::fs::write(dir.join(name), bytes).unwrap();
        bad.push(BadImage { name, message });
    }
    std::fs::create_dir(dir.join("folder.png")).unwrap();
    bad.push(BadImage {
        name: "folder.png",
        message: Some("cannot"),
    });
    bad
}

/// Valid but degenerate images: they must be processed without error.
fn write_odd_images(dir: &Path) -> Vec<&'static str> {
    let odd = [
        ("one.png", GrayImage::from_pixel(1, 1, Luma([0]))),
        ("two.png", GrayImage::from_pixel(2, 2, Luma([255]))),
        ("black.png", GrayImage::from_pixel(400, 300, Luma([0]))),
        ("white.png", GrayImage::from_pixel(400, 300, Luma([255]))),
    ];
    for (name, img) in &odd {
        img.save(dir.join(name)).unwrap();
    }
    odd.map(|(n, _)| n).to_vec()
}

/// The stderr line naming `name` (exactly one is expected).
fn error_line_of<'a>(err: &'a str, name: &str) -> &'a str {
    let found: Vec<&str> = err.lines().filter(|l| l.contains(name)).collect();
    assert_eq!(found.len(), 1, "{name}: one stderr line expected:\n{err}");
    found[0]
}

/// Checks the per-input JSON lines of a run over `inputs` (in that order): the bad files have
/// an error line whose message is reported on stderr with the file's name; every other input
/// has a result line. Returns the lines by file name.
fn check_lines(
    out: &Output,
    inputs: &[PathBuf],
    bad: &[BadImage],
    what: &str,
) -> Vec<(String, Value)> {
    assert_no_panic(out, what);
    let err = stderr(out);
    assert_eq!(out.status.code(), Some(1), "{what}: exit code 1:\n{err}");
    let got = lines(out);
    assert_eq!(got.len(), inputs.len(), "{what}: one line per input");
    let mut named = Vec::new();
    for (path, line) in inputs.iter().zip(got) {
        let name = path.file_name().unwrap().to_str().unwrap().to_string();
        assert_eq!(line["image"].as_str(), path.to_str(), "{what}: order");
        match bad.iter().find(|b| b.name == name) {
            Some(b) => {
                if let Some(e) = line["error"].as_str() {
                    let reported = error_line_of(&err, &name);
                    assert_no_repeated_part(reported, what);
                    assert_no_repeated_part(e, what);
                    assert!(reported.contains(e), "{what}: {reported} vs {e}");
                    if let Some(fragment) = b.message {
                        assert!(
                            e.to_lowercase().contains(fragment),
                            "{what}: {name}: message {e:?} lacks {fragment:?}"
                        );
                    }
                } else {
                    assert!(b.message.is_none(), "{what}: {name} accepted: {line}");
                }
            }
            None if name == "missing.png" => {
                let e = line["error"].as_str().unwrap_or_else(|| panic!("{line}"));
                assert!(e.contains("cannot open"), "{what}: {e}");
                assert!(error_line_of(&err, &name).contains("No such file"));
                assert_no_repeated_part(error_line_of(&err, &name), what);
            }
            None => {}
        }
        named.push((name, line));
    }
    named
}

fn inputs(dir: &Path, good: &str, bad: &[BadImage], odd: &[&str]) -> Vec<PathBuf> {
    // The good image first and last, so that a bad input cannot spoil what follows it.
    let mut v = vec![dir.join(good)];
    v.extend(bad.iter().map(|b| dir.join(b.name)));
    v.push(dir.join("missing.png"));
    v.extend(odd.iter().map(|n| dir.join(n)));
    v.push(dir.join(good));
    v
}

#[test]
fn detect_reports_each_bad_image_and_processes_the_others() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let good = scene(&[(7, 120, 40, 60)]);
    good.save(d.join("good.png")).unwrap();
    let bad = write_bad_images(d, &good);
    let odd = write_odd_images(d);
    let all = inputs(d, "good.png", &bad, &odd);
    let out = overcam(&[&["detect".into()], &all[..]].concat());
    let named = check_lines(&out, &all, &bad, "detect");
    for (name, line) in &named {
        if name == "good.png" {
            let ids: Vec<u64> = line["markers"]
                .as_array()
                .unwrap()
                .iter()
                .map(|m| m["id"].as_u64().unwrap())
                .collect();
            assert_eq!(ids, [7], "{line}");
        }
        if odd.contains(&name.as_str()) {
            assert!(line.get("error").is_none(), "{name}: {line}");
            assert_eq!(line["markers"], serde_json::json!([]), "{line}");
        }
    }

    // With --calib and a pose, the same.
    std::fs::write(d.join("cam.yaml"), CALIB).unwrap();
    let args: Vec<PathBuf> = [
        "detect",
        "--calib",
        s(&d.join("cam.yaml")),
        "--marker-length",
    ]
    .iter()
    .map(PathBuf::from)
    .chain([PathBuf::from("0.05")])
    .chain(all.iter().cloned())
    .collect();
    let out = overcam(&args);
    let named = check_lines(&out, &all, &bad, "detect --calib");
    let good_line = &named[0].1;
    assert!(
        good_line["markers"][0]["pose"]["tvec"].is_array(),
        "{good_line}"
    );
}

/// The default pixel budget (`overcam::image_io::DEFAULT_MAX_PIXELS`), written out so that a
/// change of the default shows here.
const DEFAULT_BUDGET_PX: u64 = 64_000_000;

#[test]
fn images_beyond_the_pixel_budget_are_refused_from_the_header_and_the_budget_can_be_raised() {
    assert_eq!(overcam::image_io::DEFAULT_MAX_PIXELS, DEFAULT_BUDGET_PX);
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    scene(&[(7, 120, 40, 60)]).save(d.join("good.png")).unwrap();
    let giant = uniform_png(16_000, 16_000);
    assert!(giant.len() < 400_000, "{} bytes", giant.len());
    std::fs::write(d.join("giant.png"), &giant).unwrap();
    // One row more than the default budget allows: 8001 x 8000 = 64.008 MP.
    std::fs::write(d.join("over.png"), uniform_png(8_001, 8_000)).unwrap();
    let (good, giant, over) = (d.join("good.png"), d.join("giant.png"), d.join("over.png"));

    // Refused from the header: the whole run takes well under the seconds (and gigabytes) a
    // decode of 256 MP takes.
    let start = std::time::Instant::now();
    let out = overcam(&["detect", s(&good), s(&giant), s(&over), s(&good)]);
    let elapsed = start.elapsed();
    assert_no_panic(&out, "detect");
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(elapsed.as_secs_f64() < 3.0, "took {elapsed:?}");
    let got = lines(&out);
    assert_eq!(got.len(), 4, "{err}");
    for i in [0, 3] {
        assert_eq!(got[i]["markers"][0]["id"], 7, "{}", got[i]);
    }
    for (line, name, dims, needed) in [
        (
            &got[1],
            "giant.png",
            "16000x16000 is 256.0 megapixels",
            256_000_000u64,
        ),
        (
            &got[2],
            "over.png",
            "8001x8000 is 64.0 megapixels",
            64_008_000,
        ),
    ] {
        let e = line["error"].as_str().unwrap_or_else(|| panic!("{line}"));
        assert!(e.contains(dims), "{e}");
        assert!(e.contains("over the limit of 64.0 megapixels"), "{e}");
        assert!(e.contains(&format!("--max-pixels {needed}")), "{e}");
        assert!(error_line_of(&err, name).contains(e), "{err}");
    }

    // Every image command reads through the same budget.
    for cmd in [
        vec!["undistort", "--calib", "CALIB", "--out", "OUT"],
        vec!["chessboard", "--board", "9x6"],
        vec!["localize", "--images"],
    ] {
        std::fs::write(d.join("cam.yaml"), CALIB).unwrap();
        let mut args: Vec<String> = cmd
            .iter()
            .map(|a| match *a {
                "CALIB" => s(&d.join("cam.yaml")).to_string(),
                "OUT" => s(&d.join("out")).to_string(),
                a => a.to_string(),
            })
            .collect();
        if cmd[0] == "localize" {
            args.extend([
                s(&giant).to_string(),
                "--calib".into(),
                s(&d.join("cam.yaml")).to_string(),
                "--marker-length".into(),
                "0.05".into(),
                "--robot".into(),
                "1".into(),
            ]);
        } else {
            args.push(s(&giant).to_string());
        }
        let out = overcam(&args);
        assert_no_panic(&out, cmd[0]);
        let err = stderr(&out);
        assert!(
            err.contains("16000x16000 is 256.0 megapixels")
                && err.contains("--max-pixels 256000000"),
            "{}: {err}",
            cmd[0]
        );
    }

    // Raised just enough, the image one row over the default is decoded and processed.
    let out = overcam(&["--max-pixels", "64008000", "detect", s(&over), s(&good)]);
    assert_no_panic(&out, "detect --max-pixels");
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    let got = lines(&out);
    assert_eq!(got[0]["markers"], serde_json::json!([]), "{}", got[0]);
    assert_eq!(got[1]["markers"][0]["id"], 7, "{}", got[1]);
    // The flag goes after the command too; 0 is refused.
    let out = overcam(&["detect", "--max-pixels", "64007999", s(&over)]);
    assert_eq!(out.status.code(), Some(1), "{}", stderr(&out));
    let out = overcam(&["detect", "--max-pixels", "0", s(&good)]);
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("--max-pixels must be at least 1"));
}

#[test]
fn chessboard_reports_each_bad_image_and_processes_the_others() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let good = board();
    good.save(d.join("good.png")).unwrap();
    let bad = write_bad_images(d, &good);
    let odd = write_odd_images(d);
    let all = inputs(d, "good.png", &bad, &odd);
    let args: Vec<PathBuf> = ["chessboard", "--board", "9x6"]
        .iter()
        .map(PathBuf::from)
        .chain(all.iter().cloned())
        .collect();
    let out = overcam(&args);
    let named = check_lines(&out, &all, &bad, "chessboard");
    for (name, line) in &named {
        if name == "good.png" {
            assert_eq!(line["found"], true, "{line}");
            assert_eq!(line["corners"].as_array().unwrap().len(), 54);
        }
        // The 1x1 and 2x2 images are refused by name (a board needs 24x24 pixels); the
        // uniform frames are searched and the board is not found.
        if name == "one.png" || name == "two.png" {
            let e = line["error"].as_str().unwrap_or_else(|| panic!("{line}"));
            assert!(e.contains("too small for a chessboard"), "{e}");
            assert!(error_line_of(&stderr(&out), name).contains(e));
        } else if odd.contains(&name.as_str()) {
            assert_eq!(line["found"], false, "{name}: {line}");
        }
    }
}

#[test]
fn undistort_reports_each_bad_image_and_processes_the_others() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let good = scene(&[(7, 120, 40, 60)]);
    good.save(d.join("good.png")).unwrap();
    let bad = write_bad_images(d, &good);
    let odd = write_odd_images(d);
    // A calibration without an image size, so that the 1x1 and 2x2 images are undistorted too.
    std::fs::write(d.join("cam.json"), CALIB_JSON).unwrap();
    let out_dir = d.join("out");
    std::fs::create_dir(&out_dir).unwrap();
    let all = inputs(d, "good.png", &bad, &odd);
    let args: Vec<PathBuf> = [
        "undistort",
        "--calib",
        s(&d.join("cam.json")),
        "--out",
        s(&out_dir),
    ]
    .iter()
    .map(PathBuf::from)
    .chain(all.iter().cloned())
    .collect();
    let out = overcam(&args);
    let named = check_lines(&out, &all, &bad, "undistort");
    for (name, line) in &named {
        if name == "good.png" || odd.contains(&name.as_str()) {
            assert!(line.get("error").is_none(), "{name}: {line}");
            let written = image::open(out_dir.join(name)).unwrap();
            assert_eq!(
                [written.width(), written.height()],
                [
                    line["width"].as_u64().unwrap() as u32,
                    line["height"].as_u64().unwrap() as u32
                ]
            );
        }
    }
    for b in &bad {
        if b.message.is_some() {
            assert!(!out_dir.join(b.name).exists(), "{}: no output", b.name);
        }
    }

    // With the sized OpenCV calibration, an image of another size is refused by name.
    std::fs::write(d.join("cam.yaml"), CALIB).unwrap();
    let out = overcam(&[
        "undistort",
        "--calib",
        s(&d.join("cam.yaml")),
        "--out",
        s(&out_dir),
        s(&d.join("one.png")),
        s(&d.join("good.png")),
    ]);
    assert_no_panic(&out, "undistort sized");
    assert_eq!(out.status.code(), Some(1), "{}", stderr(&out));
    let line = error_line_of(&stderr(&out), "one.png").to_string();
    assert!(line.contains("image is 1x1 but the calibration"), "{line}");
    assert!(lines(&out)[1].get("error").is_none());
}

#[test]
fn localize_images_reports_each_bad_frame_and_processes_the_others() {
    let dir = tempfile::tempdir().unwrap();
    let frames = dir.path().join("frames");
    std::fs::create_dir(&frames).unwrap();
    let good = scene(&[(0, 100, 30, 40), (1, 80, 250, 150)]);
    good.save(frames.join("a_good.png")).unwrap();
    good.save(frames.join("z_good.png")).unwrap();
    let bad = write_bad_images(&frames, &good);
    let odd = write_odd_images(&frames);
    std::fs::write(dir.path().join("cam.yaml"), CALIB).unwrap();
    let out = overcam(&[
        "localize",
        "--calib",
        s(&dir.path().join("cam.yaml")),
        "--marker-length",
        "0.05",
        "--world-marker",
        "0",
        "--robot",
        "1",
        "--images",
        s(&frames),
    ]);
    assert_no_panic(&out, "localize");
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(1), "{err}");
    let got = lines(&out);
    let images: Vec<&str> = got.iter().filter_map(|l| l["image"].as_str()).collect();
    for b in &bad {
        // A folder named .png is not a frame: left out, and said so.
        if b.name == "folder.png" {
            let line = error_line_of(&err, "folder.png");
            assert!(line.contains("skipped: a folder"), "{line}");
            continue;
        }
        let reported = err.lines().find(|l| l.contains(b.name));
        match (reported, b.message) {
            (Some(l), Some(fragment)) => {
                assert!(l.to_lowercase().contains(fragment), "{l}: lacks {fragment}")
            }
            (Some(_), None) => {}
            (None, None) => assert!(images.iter().any(|i| i.ends_with(b.name))),
            (None, Some(_)) => panic!("{} not reported:\n{err}", b.name),
        }
    }
    for name in ["a_good.png", "z_good.png"] {
        let line = got
            .iter()
            .find(|l| l["image"].as_str().is_some_and(|i| i.ends_with(name)))
            .unwrap_or_else(|| panic!("{name}: no line:\n{err}"));
        assert_eq!(line["world_visible"], true, "{line}");
        assert_eq!(line["robots"][0]["seen"], true, "{line}");
    }
    for name in &odd {
        assert!(
            images.iter().any(|i| i.ends_with(name)),
            "{name} processed: {err}"
        );
    }
}

#[cfg_attr(
    overcam_missing = "data",
    ignore = "needs the shared photographs (OVERCAM_DATA): bash tests/run.sh"
)]
#[test]
fn calibrate_rejects_each_bad_photo_by_reason_and_calibrates_on_the_others() {
    let Some(data) = common::data_dir() else {
        return;
    };
    let set = data.join("opencv-samples-left");
    let dir = tempfile::tempdir().unwrap();
    let photos = dir.path().join("photos");
    std::fs::create_dir(&photos).unwrap();
    for n in ["left01", "left02", "left03", "left04", "left05", "left06"] {
        std::os::unix::fs::symlink(
            set.join(format!("{n}.jpg")),
            photos.join(format!("{n}.jpg")),
        )
        .unwrap();
    }
    let real = image::open(set.join("left01.jpg")).unwrap().to_luma8();
    let bad = write_bad_images(&photos, &real);
    let odd = write_odd_images(&photos);
    let out = overcam(&[
        "calibrate",
        "--board",
        "9x6",
        "--square",
        "0.025",
        "--out",
        s(&dir.path().join("cam.yaml")),
        s(&photos),
        s(&photos.join("missing.png")),
    ]);
    assert_no_panic(&out, "calibrate");
    let summary: Value =
        serde_json::from_slice(&out.stdout).unwrap_or_else(|e| panic!("{e}: {}", stderr(&out)));
    // Calibrated, but some photos could not be read: exit code 1, as the README's table says,
    // each unreadable photo named on stderr with its reason.
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(1), "{summary}\n{err}");
    assert!(dir.path().join("cam.yaml").is_file());
    assert_eq!(summary["views_used"], 6, "{summary}");
    let reason = |name: &str| -> String {
        summary["rejected"]
            .as_array()
            .unwrap()
            .iter()
            .find(|r| r["image"].as_str().unwrap().ends_with(name))
            .map(|r| r["reason"].as_str().unwrap().to_lowercase())
            .unwrap_or_else(|| panic!("{name} not rejected: {summary}"))
    };
    for b in &bad {
        if b.name == "folder.png" {
            continue; // not a file: not listed from the folder
        }
        let r = reason(b.name);
        if let Some(fragment) = b.message {
            assert!(r.contains(fragment), "{}: {r}", b.name);
            assert!(r.starts_with("unreadable"), "{}: {r}", b.name);
            let line = error_line_of(&err, b.name).to_lowercase();
            assert!(line.contains(fragment), "{}: {line}", b.name);
        }
    }
    assert!(reason("missing.png").contains("cannot open"));
    assert!(error_line_of(&err, "missing.png").contains("No such file"));
    // Photos read but without the board are not failures: not named on stderr.
    for name in &odd {
        assert!(!err.contains(name), "{name}: {err}");
    }
    for name in &odd {
        let r = reason(name);
        assert!(
            r.contains("not found") || r.contains("too small for a chessboard"),
            "{name}: {r}"
        );
    }

    // Only bad photos: exit 2 with the reason.
    let only_bad = dir.path().join("bad");
    std::fs::create_dir(&only_bad).unwrap();
    write_bad_images(&only_bad, &real);
    let out = overcam(&[
        "calibrate",
        "--board",
        "9x6",
        "--square",
        "0.025",
        "--out",
        s(&dir.path().join("none.yaml")),
        s(&only_bad),
    ]);
    assert_no_panic(&out, "calibrate, bad only");
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    // (The JPEG cut in half still decodes, so the size is known: no view has the board.)
    let err = stderr(&out);
    assert!(
        err.contains("0 view(s) given, a calibration needs at least 3"),
        "{err}"
    );
}

/// Folder entries that are not frames or photos are left out and each is named on stderr: a
/// subfolder (not searched), a folder named `.png`, a pipe named `.png` (reading it would
/// block); a dangling link named `.png` is read, fails and is reported as unreadable (exit
/// code 1). Files without an image extension are left out silently.
#[test]
fn localize_and_calibrate_name_each_folder_entry_they_skip() {
    let dir = tempfile::tempdir().unwrap();
    let frames = dir.path().join("frames");
    std::fs::create_dir_all(frames.join("sub")).unwrap();
    std::fs::create_dir(frames.join("folder.png")).unwrap();
    let good = scene(&[(0, 100, 30, 40), (1, 80, 250, 150)]);
    good.save(frames.join("a_good.png")).unwrap();
    good.save(frames.join("sub").join("b_inner.png")).unwrap();
    std::os::unix::fs::symlink(dir.path().join("nowhere.png"), frames.join("gone.png")).unwrap();
    let fifo = Command::new("mkfifo")
        .arg(frames.join("pipe.png"))
        .status()
        .expect("mkfifo");
    assert!(fifo.success());
    std::fs::write(frames.join("notes.txt"), "not a frame").unwrap();
    std::fs::write(dir.path().join("cam.yaml"), CALIB).unwrap();
    let check = |out: &Output, what: &str| {
        assert_no_panic(out, what);
        let err = stderr(out);
        assert_eq!(out.status.code(), Some(1), "{what}: {err}");
        for name in ["sub", "folder.png"] {
            let line = error_line_of(&err, &format!("{name}:"));
            assert!(line.contains("skipped: a folder"), "{what}: {line}");
        }
        let line = error_line_of(&err, "pipe.png");
        assert!(
            line.contains("skipped: not a regular file"),
            "{what}: {line}"
        );
        let line = error_line_of(&err, "gone.png");
        assert!(line.contains("No such file"), "{what}: {line}");
        assert!(!err.contains("notes.txt"), "{what}: {err}");
        assert!(!err.contains("b_inner.png"), "{what}: {err}");
    };
    let start = std::time::Instant::now();
    let out = overcam(&[
        "localize",
        "--calib",
        s(&dir.path().join("cam.yaml")),
        "--marker-length",
        "0.05",
        "--robot",
        "1",
        "--images",
        s(&frames),
    ]);
    check(&out, "localize");
    let got = lines(&out);
    assert_eq!(got.len(), 1, "{}", stderr(&out));
    assert!(got[0]["image"].as_str().unwrap().ends_with("a_good.png"));

    // calibrate lists a folder the same way (no board in these frames: exit 2 for that, the
    // entries are still named).
    let out = overcam(&[
        "calibrate",
        "--board",
        "9x6",
        "--square",
        "0.025",
        "--out",
        s(&dir.path().join("c.yaml")),
        s(&frames),
    ]);
    assert_no_panic(&out, "calibrate");
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(2), "{err}");
    for (name, says) in [
        ("sub:", "skipped: a folder"),
        ("folder.png:", "skipped: a folder"),
        ("pipe.png", "skipped: not a regular file"),
        ("gone.png", "No such file"),
    ] {
        let line = error_line_of(&err, name);
        assert!(line.contains(says), "calibrate: {line}");
    }
    assert!(!err.contains("notes.txt"), "{err}");
    // Nothing blocked on the pipe.
    assert!(start.elapsed() < std::time::Duration::from_secs(60));
}

/// `calibrate --check` with photos of another size than the calibration says so (it said "the
/// board was found in no photo", though the board was in every photo), in the JSON and on
/// stderr, exit code 2; photos of both sizes: the others are rejected by size and the check
/// runs.
#[test]
fn calibrate_check_with_photos_of_another_size_says_the_size() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    for n in ["a", "b"] {
        board().save(d.join(format!("{n}.png"))).unwrap();
    }
    let cal = d.join("cam640.yaml");
    std::fs::write(
        &cal,
        CALIB
            .replace("image_width: 400", "image_width: 640")
            .replace("image_height: 300", "image_height: 480"),
    )
    .unwrap();
    let out = overcam(&[
        "calibrate",
        "--board",
        "9x6",
        "--check",
        s(&cal),
        s(&d.join("a.png")),
        s(&d.join("b.png")),
    ]);
    assert_no_panic(&out, "calibrate --check");
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(2), "{err}");
    let summary: Value =
        serde_json::from_slice(&out.stdout).unwrap_or_else(|e| panic!("{e}: {err}"));
    let e = summary["error"]
        .as_str()
        .unwrap_or_else(|| panic!("{summary}"));
    for needle in ["640x480", "400x300", "cam640.yaml", "2 photo"] {
        assert!(e.contains(needle), "{needle}: {e}");
    }
    assert!(!e.contains("found in no photo"), "{e}");
    assert!(err.contains(e), "{err}");
}

// ---------------------------------------------------------------------------------------------
// File names that are not UTF-8
// ---------------------------------------------------------------------------------------------

/// `dir/<stem>\xFF<ext>`: a file name that is not UTF-8 (Linux allows any byte but `/` and NUL).
fn non_utf8(dir: &Path, stem: &str, ext: &str) -> PathBuf {
    use std::os::unix::ffi::OsStringExt;
    let mut name = stem.as_bytes().to_vec();
    name.push(0xFF);
    name.extend_from_slice(ext.as_bytes());
    dir.join(std::ffi::OsString::from_vec(name))
}

/// A non-UTF-8 path in a JSON object: shown with U+FFFD for the bad byte, and flagged.
fn assert_lossy(obj: &Value, key: &str, path: &Path, what: &str) {
    assert_eq!(
        obj[key].as_str(),
        Some(path.to_string_lossy().as_ref()),
        "{what}: {obj}"
    );
    assert_eq!(obj["path_lossy"], true, "{what}: {obj}");
}

/// `detect` (with a custom dictionary and `--annotate`), `chessboard` and `undistort` (with a
/// calibration) on a good image, a copy of it under a non-UTF-8 name and a missing non-UTF-8
/// name, with non-UTF-8 names for the dictionary, calibration and output folders: no panic,
/// exit code 1 (the missing file), the copy processed like the good image, the missing file
/// named on stderr; the JSON shows those names lossily with `"path_lossy": true`, and the files
/// written keep the exact bytes of the name.
#[test]
fn file_names_that_are_not_utf8_are_processed_and_shown_lossily() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let dict = non_utf8(d, "dict", ".yml");
    std::fs::write(
        &dict,
        "%YAML:1.0\n---\nnmarkers: 2\nmarkersize: 3\nmaxCorrectionBits: 0\n\
         marker_0: \"101010101\"\nmarker_1: \"110011001\"\n",
    )
    .unwrap();
    let calib = non_utf8(d, "cam", ".json");
    std::fs::write(&calib, CALIB_JSON).unwrap();
    let ann = non_utf8(d, "ann", "");
    let und = non_utf8(d, "und", "");
    std::fs::create_dir(&ann).unwrap();
    std::fs::create_dir(&und).unwrap();
    let runs: [(&str, GrayImage, Vec<std::ffi::OsString>); 4] = [
        ("detect", scene(&[(7, 120, 40, 60)]), vec!["detect".into()]),
        (
            "detect --dict --annotate",
            scene(&[(7, 120, 40, 60)]),
            vec![
                "detect".into(),
                "--dict".into(),
                dict.clone().into(),
                "--annotate".into(),
                ann.clone().into(),
            ],
        ),
        (
            "chessboard",
            board(),
            vec!["chessboard".into(), "--board".into(), "9x6".into()],
        ),
        (
            "undistort",
            scene(&[(7, 120, 40, 60)]),
            vec![
                "undistort".into(),
                "--calib".into(),
                calib.clone().into(),
                "-o".into(),
                und.clone().into(),
            ],
        ),
    ];
    for (what, img, args) in runs {
        let sub = d.join(what.replace(' ', "_"));
        std::fs::create_dir(&sub).unwrap();
        let good = sub.join("good.png");
        img.save(&good).unwrap();
        let odd = non_utf8(&sub, "odd", ".png");
        std::fs::copy(&good, &odd).unwrap();
        let missing = non_utf8(&sub, "missing", ".png");
        let mut full = args.clone();
        full.extend([
            good.clone().into(),
            odd.clone().into(),
            missing.clone().into(),
        ]);
        let out = overcam(&full);
        assert_no_panic(&out, what);
        let err = stderr(&out);
        assert_eq!(out.status.code(), Some(1), "{what}: {err}");
        let got = lines(&out);
        assert_eq!(got.len(), 3, "{what}: {err}");
        assert!(got[0].get("error").is_none(), "{what}: {}", got[0]);
        if what == "undistort" {
            // Written into the non-UTF-8 folder: the output path is the lossy one.
            assert_lossy(&got[0], "output", &und.join("good.png"), what);
            assert_eq!(got[0]["image"].as_str(), good.to_str());
        } else {
            assert!(got[0].get("path_lossy").is_none(), "{what}: {}", got[0]);
        }
        assert!(got[1].get("error").is_none(), "{what}: {}", got[1]);
        assert_lossy(&got[1], "image", &odd, what);
        assert_lossy(&got[2], "image", &missing, what);
        assert!(got[2]["error"].as_str().unwrap().contains("cannot open"));
        let missing_shown = missing.to_string_lossy();
        assert!(
            err.lines()
                .any(|l| l.contains(missing_shown.as_ref()) && l.contains("No such file")),
            "{what}: {err}"
        );
        // The same result for the copy as for the good image.
        let strip = |v: &Value| {
            let mut v = v.clone();
            for k in ["image", "path_lossy", "detect_ms", "output"] {
                v.as_object_mut().unwrap().remove(k);
            }
            v
        };
        assert_eq!(strip(&got[0]), strip(&got[1]), "{what}");
        if what == "chessboard" {
            assert_eq!(got[1]["found"], true, "{}", got[1]);
        } else if what.starts_with("detect") && !what.contains("--dict") {
            assert_eq!(got[1]["markers"][0]["id"], 7, "{}", got[1]);
        }
    }
    // The files written keep the bytes of the names.
    assert!(non_utf8(&ann, "odd", ".png").is_file());
    assert!(non_utf8(&und, "odd", ".png").is_file());
}

/// `localize --images` on a folder with a good frame, a copy under a non-UTF-8 name and a
/// dangling link with a non-UTF-8 name: no panic, both frames tracked, the copy's line
/// flagged `"path_lossy": true`, the dangling link named on stderr, exit code 1.
#[test]
fn localize_reads_frames_whose_names_are_not_utf8() {
    let dir = tempfile::tempdir().unwrap();
    let frames = dir.path().join("frames");
    std::fs::create_dir(&frames).unwrap();
    let good = frames.join("a_good.png");
    scene(&[(0, 100, 30, 40), (1, 80, 250, 150)])
        .save(&good)
        .unwrap();
    let odd = non_utf8(&frames, "b_odd", ".png");
    std::fs::copy(&good, &odd).unwrap();
    let dangling = non_utf8(&frames, "c_gone", ".png");
    std::os::unix::fs::symlink(dir.path().join("nowhere.png"), &dangling).unwrap();
    let calib = non_utf8(dir.path(), "cam", ".yaml");
    std::fs::write(&calib, CALIB).unwrap();
    let out = overcam(&[
        std::ffi::OsStr::new("localize"),
        "--calib".as_ref(),
        calib.as_os_str(),
        "--marker-length".as_ref(),
        "0.05".as_ref(),
        "--robot".as_ref(),
        "1".as_ref(),
        "--images".as_ref(),
        frames.as_os_str(),
    ]);
    assert_no_panic(&out, "localize");
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(1), "{err}");
    let got = lines(&out);
    assert_eq!(got.len(), 2, "{err}");
    assert!(got[0].get("path_lossy").is_none(), "{}", got[0]);
    assert_lossy(&got[1], "image", &odd, "localize");
    for line in &got {
        assert_eq!(line["robots"][0]["seen"], true, "{line}");
    }
    let shown = dangling.to_string_lossy();
    assert!(
        err.lines().any(|l| l.contains(shown.as_ref())),
        "{shown}: {err}"
    );
}

/// `calibrate` and `calibrate --check` with a photo linked under a non-UTF-8 name, a missing
/// non-UTF-8 photo and a non-UTF-8 output file: no panic, the photo used, exit code 1 (the
/// missing photo, named on stderr), the file written under its exact name, every path in the
/// summary shown lossily in an object flagged `"path_lossy": true`.
#[cfg_attr(
    overcam_missing = "data",
    ignore = "needs the shared photographs (OVERCAM_DATA): bash tests/run.sh"
)]
#[test]
fn calibrate_takes_photos_and_files_whose_names_are_not_utf8() {
    let Some(data) = common::data_dir() else {
        return;
    };
    let set = data.join("opencv-samples-left");
    let dir = tempfile::tempdir().unwrap();
    let photos = dir.path().join("photos");
    std::fs::create_dir(&photos).unwrap();
    for n in ["left01", "left02", "left03", "left04", "left05"] {
        std::os::unix::fs::symlink(
            set.join(format!("{n}.jpg")),
            photos.join(format!("{n}.jpg")),
        )
        .unwrap();
    }
    let odd = non_utf8(&photos, "left06", ".jpg");
    std::os::unix::fs::symlink(set.join("left06.jpg"), &odd).unwrap();
    let missing = non_utf8(dir.path(), "missing", ".jpg");
    let file = non_utf8(dir.path(), "cam", ".yaml");
    let out = overcam(&[
        std::ffi::OsStr::new("calibrate"),
        "--board".as_ref(),
        "9x6".as_ref(),
        "--square".as_ref(),
        "0.025".as_ref(),
        "--out".as_ref(),
        file.as_os_str(),
        photos.as_os_str(),
        missing.as_os_str(),
    ]);
    assert_no_panic(&out, "calibrate");
    let err = stderr(&out);
    let summary: Value =
        serde_json::from_slice(&out.stdout).unwrap_or_else(|e| panic!("{e}: {err}"));
    assert_eq!(out.status.code(), Some(1), "{summary}\n{err}");
    assert_eq!(summary["views_used"], 6, "{summary}");
    assert!(file.is_file());
    assert_lossy(&summary, "file", &file, "calibrate");
    let per_view = summary["per_view_rms"].as_array().unwrap();
    let odd_view = per_view
        .iter()
        .find(|v| v.get("path_lossy").is_some())
        .unwrap_or_else(|| panic!("{summary}"));
    assert_lossy(odd_view, "image", &odd, "calibrate");
    assert_eq!(
        per_view
            .iter()
            .filter(|v| v.get("path_lossy").is_some())
            .count(),
        1
    );
    let rejected = &summary["rejected"][0];
    assert_lossy(rejected, "image", &missing, "calibrate");
    assert!(err.contains(missing.to_string_lossy().as_ref()), "{err}");

    let out = overcam(&[
        std::ffi::OsStr::new("calibrate"),
        "--board".as_ref(),
        "9x6".as_ref(),
        "--check".as_ref(),
        file.as_os_str(),
        photos.as_os_str(),
        missing.as_os_str(),
    ]);
    assert_no_panic(&out, "calibrate --check");
    let err = stderr(&out);
    let check: Value = serde_json::from_slice(&out.stdout).unwrap_or_else(|e| panic!("{e}: {err}"));
    assert_eq!(out.status.code(), Some(1), "{check}\n{err}");
    assert_eq!(check["verdict"], "ok", "{check}");
    assert_lossy(&check, "calibration", &file, "calibrate --check");
    assert!(check["per_view_rms"]
        .as_array()
        .unwrap()
        .iter()
        .any(|v| v["path_lossy"] == true));
    assert_lossy(
        &check["rejected"][0],
        "image",
        &missing,
        "calibrate --check",
    );
}

// ---------------------------------------------------------------------------------------------
// Numeric arguments
// ---------------------------------------------------------------------------------------------

/// Runs overcam, killing it after `limit` (a hang is an `Err`, not a stuck test).
fn overcam_within(
    args: &[&str],
    limit: std::time::Duration,
) -> Result<(Output, std::time::Duration), String> {
    let start = std::time::Instant::now();
    let mut child = Command::new(env!("CARGO_BIN_EXE_overcam"))
        .args(args)
        .env_remove("RUST_BACKTRACE")
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("run overcam");
    while child.try_wait().expect("wait").is_none() {
        if start.elapsed() > limit {
            child.kill().ok();
            let out = child.wait_with_output().expect("wait");
            return Err(format!(
                "{args:?}: still running after {limit:?}, killed:\n{}",
                String::from_utf8_lossy(&out.stderr)
            ));
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    Ok((child.wait_with_output().expect("wait"), start.elapsed()))
}

/// Every numeric option of every subcommand, out of its documented range (README, `--help`):
/// exit code 2, a message naming the option, no panic, nothing on stdout, no file written, and
/// within seconds (before the fix `localize --fps 1e-20` panicked, `--fps 1e-19` panicked a
/// thread and hung, `--threads 5000` took 35 s, `marker --pixels 4000000000` aborted on a
/// 32 GB allocation and `--pixels 100000` ran for minutes).
#[test]
fn out_of_range_numbers_are_refused_by_name_before_any_work() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let img_path = d.join("good.png");
    scene(&[(0, 100, 30, 40)]).save(&img_path).unwrap();
    std::fs::write(d.join("cam.yaml"), CALIB).unwrap();
    let (img, cam) = (s(&img_path), d.join("cam.yaml"));
    let cam = s(&cam);
    let out_png = d.join("out.png");
    let o = s(&out_png);
    let demo_dir = d.join("demo");
    let demo = s(&demo_dir);
    let ud = |opt: &'static str, v: &'static str| -> Vec<&str> {
        vec!["undistort", "--calib", cam, opt, v, "-o", o, img]
    };
    let mk = |extra: &[&'static str]| -> Vec<&str> {
        let mut v = vec!["marker", "--id", "1", "-o", o];
        v.extend_from_slice(extra);
        v
    };
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec!["localize", "--synthetic", "--fps", "1e-20"], "--fps"),
        (vec!["localize", "--synthetic", "--fps", "1e-19"], "--fps"),
        (vec!["localize", "--synthetic", "--fps", "1e9"], "--fps"),
        (vec!["localize", "--synthetic", "--fps", "nan"], "--fps"),
        (vec!["localize", "--synthetic", "--fps", "-5"], "--fps"),
        (vec!["localize", "--synthetic", "--frames", "0"], "--frames"),
        (
            vec!["localize", "--synthetic", "--stale-ms", "0"],
            "--stale-ms",
        ),
        (
            vec!["localize", "--synthetic", "--stale-ms", "99999999999999"],
            "--stale-ms",
        ),
        (
            vec!["localize", "--synthetic", "--robot", "1:1e300"],
            "--robot",
        ),
        (
            vec!["localize", "--synthetic", "--robot", "1:nan"],
            "--robot",
        ),
        (
            vec!["localize", "--synthetic", "--marker-length", "1e300"],
            "--marker-length",
        ),
        (
            vec!["localize", "--synthetic", "--camera", "100000"],
            "--camera",
        ),
        (
            vec!["localize", "--synthetic", "--world-marker", "60"],
            "--world-marker",
        ),
        (
            vec!["localize", "--synthetic", "--robot", "4000"],
            "--robot",
        ),
        (
            vec![
                "localize",
                "--camera",
                "0",
                "--resolution",
                "0x0",
                "--synthetic",
            ],
            "--resolution",
        ),
        (
            vec![
                "localize",
                "--camera",
                "0",
                "--resolution",
                "100000x100000",
                "--synthetic",
            ],
            "--resolution",
        ),
        (vec!["detect", "--threads", "5000", img], "--threads"),
        (vec!["detect", "--threads", "0", img], "--threads"),
        (
            vec!["detect", "--calib", cam, "--marker-length", "1e300", img],
            "--marker-length",
        ),
        (
            vec!["detect", "--calib", cam, "--marker-length", "7=0", img],
            "--marker-length",
        ),
        (
            vec!["chessboard", "--board", "9x6", "--threads", "5000", img],
            "--threads",
        ),
        (
            vec!["chessboard", "--board", "9x6", "--subpix", "0", img],
            "--subpix",
        ),
        (
            vec![
                "chessboard",
                "--board",
                "9x6",
                "--subpix",
                "1000000000000",
                img,
            ],
            "--subpix",
        ),
        (ud("--alpha", "1.5"), "--alpha"),
        (ud("--alpha", "nan"), "--alpha"),
        (ud("--balance", "-0.1"), "--balance"),
        (ud("--fov-scale", "0"), "--fov-scale"),
        (ud("--fov-scale", "1e300"), "--fov-scale"),
        (ud("--fov-scale", "inf"), "--fov-scale"),
        (
            vec!["calibrate", "--board", "9x6", "--square", "0", img],
            "--square",
        ),
        (
            vec!["calibrate", "--board", "9x6", "--square", "1e300", img],
            "--square",
        ),
        (
            vec!["calibrate", "--board", "9x6", "--square", "nan", img],
            "--square",
        ),
        (
            vec![
                "calibrate",
                "--board",
                "9x6",
                "--square",
                "0.025",
                "--camera",
                "0",
                "--frames",
                "2",
            ],
            "--frames",
        ),
        (
            vec![
                "calibrate",
                "--board",
                "9x6",
                "--square",
                "0.025",
                "--camera",
                "0",
                "--frames",
                "100000000",
            ],
            "--frames",
        ),
        (
            vec![
                "calibrate",
                "--board",
                "9x6",
                "--square",
                "0.025",
                "--camera",
                "70000",
                "--frames",
                "5",
            ],
            "--camera",
        ),
        (mk(&["--pixels", "4000000000"]), "--pixels"),
        (mk(&["--pixels", "100000"]), "--pixels"),
        (mk(&["--pixels", "0"]), "--pixels"),
        (mk(&["--border-bits", "4000000000"]), "--border-bits"),
        (mk(&["--border-bits", "0"]), "--border-bits"),
        (mk(&["--svg", "--size-mm", "1e308"]), "--size-mm"),
        (mk(&["--svg", "--size-mm", "0"]), "--size-mm"),
        (mk(&["--svg", "--quiet-zone", "4000000000"]), "--quiet-zone"),
        (vec!["demo", "--seeds", "100000", "--out", demo], "--seeds"),
        (vec!["demo", "--seeds", "0", "--out", demo], "--seeds"),
        (
            vec!["demo", "--camera-fps", "1e-20", "--out", demo],
            "--camera-fps",
        ),
        (
            vec!["demo", "--camera-fps", "1e20", "--out", demo],
            "--camera-fps",
        ),
        (
            vec!["demo", "--threads", "5000", "--out", demo],
            "--threads",
        ),
    ];
    let mut failures = Vec::new();
    for (args, option) in &cases {
        let (out, took) = match overcam_within(args, std::time::Duration::from_secs(30)) {
            Ok(done) => done,
            Err(hang) => {
                failures.push(hang);
                continue;
            }
        };
        let err = stderr(&out);
        // (A panic or an abort is a failure of this row, reported with the others.)
        if err.contains("panicked")
            || err.contains("RUST_BACKTRACE")
            || out.status.code() != Some(2)
            || !err.contains(option)
            || !out.stdout.is_empty()
            || took > std::time::Duration::from_secs(10)
        {
            failures.push(format!(
                "{args:?}: exit {:?} after {took:?}, want 2 naming {option}:\n{err}",
                out.status.code()
            ));
        }
        if out_png.exists() {
            failures.push(format!("{args:?} wrote {o}"));
            std::fs::remove_file(&out_png).unwrap();
        }
        if demo_dir.exists() {
            failures.push(format!("{args:?} created {demo}"));
            std::fs::remove_dir_all(&demo_dir).unwrap();
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

// ---------------------------------------------------------------------------------------------
// Outputs
// ---------------------------------------------------------------------------------------------

/// The outputs of one run never overwrite an input (compared as resolved files: through a
/// symlinked folder too) nor each other (two inputs, one output name): the run is refused
/// before any work with exit code 2, naming the files, and nothing is written. The same input
/// given twice is not a collision.
#[test]
fn outputs_never_overwrite_inputs_or_each_other() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    for sub in ["a", "b", "out", "ann"] {
        std::fs::create_dir(d.join(sub)).unwrap();
    }
    let img = scene(&[(7, 120, 40, 60)]);
    let (ax, bx) = (d.join("a/x.png"), d.join("b/x.png"));
    img.save(&ax).unwrap();
    img.save(&bx).unwrap();
    std::fs::write(d.join("a/x.jpg"), jpeg_bytes(&img)).unwrap();
    std::os::unix::fs::symlink(d.join("a"), d.join("a_link")).unwrap();
    std::fs::write(d.join("cam.json"), CALIB_JSON).unwrap();
    let original = std::fs::read(&ax).unwrap();
    let cam = d.join("cam.json");
    let und = |out: &Path, inputs: &[&Path]| -> Vec<String> {
        let mut v: Vec<String> = ["undistort", "--calib", s(&cam), "-o", s(out)]
            .map(String::from)
            .to_vec();
        v.extend(inputs.iter().map(|p| s(p).to_string()));
        v
    };
    let dict = d.join("dict.yml");
    let dict_text = "%YAML:1.0\n---\nnmarkers: 2\nmarkersize: 3\nmaxCorrectionBits: 0\n\
                     marker_0: \"101010101\"\nmarker_1: \"110011001\"\n";
    std::fs::write(&dict, dict_text).unwrap();
    let refused: Vec<(Vec<String>, Vec<&str>)> = vec![
        // Two inputs, one output name.
        (
            und(&d.join("out"), &[&ax, &bx]),
            vec!["a/x.png", "b/x.png", "out/x.png"],
        ),
        // The output folder is the input's folder: the original would be replaced.
        (und(&d.join("a"), &[&ax]), vec!["a/x.png", "input"]),
        (und(&d.join("a/"), &[&ax, &bx]), vec!["a/x.png", "input"]),
        (und(&d.join("a_link"), &[&ax]), vec!["x.png", "input"]),
        (und(&ax, &[&ax]), vec!["a/x.png", "input"]),
        // The calibration file is an input too.
        (und(&cam, &[&ax]), vec!["cam.json", "input"]),
        // x.jpg and x.png are both annotated as x.png.
        (
            [
                "detect",
                "--annotate",
                s(&d.join("ann")),
                s(&d.join("a/x.jpg")),
                s(&ax),
            ]
            .map(String::from)
            .to_vec(),
            vec!["a/x.jpg", "a/x.png", "ann/x.png"],
        ),
        (
            ["detect", "--annotate", s(&d.join("a")), s(&ax)]
                .map(String::from)
                .to_vec(),
            vec!["a/x.png", "input"],
        ),
        (
            [
                "calibrate",
                "--board",
                "9x6",
                "--square",
                "0.025",
                "--out",
                s(&ax),
                s(&ax),
            ]
            .map(String::from)
            .to_vec(),
            vec!["a/x.png", "input"],
        ),
        (
            ["marker", "--dict", s(&dict), "--id", "0", "-o", s(&dict)]
                .map(String::from)
                .to_vec(),
            vec!["dict.yml", "input"],
        ),
    ];
    let mut failures = Vec::new();
    for (args, says) in &refused {
        let out = overcam(args);
        assert_no_panic(&out, &format!("{args:?}"));
        let err = stderr(&out);
        if out.status.code() != Some(2) || !says.iter().all(|w| err.contains(w)) {
            failures.push(format!(
                "{args:?}: exit {:?}, want 2 and {says:?}:\n{err}",
                out.status.code()
            ));
        }
        if d.join("out/x.png").exists() || d.join("ann/x.png").exists() {
            failures.push(format!("{args:?}: wrote an output"));
            let _ = std::fs::remove_file(d.join("out/x.png"));
            let _ = std::fs::remove_file(d.join("ann/x.png"));
        }
        // An input replaced is a failure of the row; put it back for the next.
        for (path, bytes) in [
            (&ax, &original[..]),
            (&dict, dict_text.as_bytes()),
            (&cam, CALIB_JSON.as_bytes()),
        ] {
            if std::fs::read(path).ok().as_deref() != Some(bytes) {
                failures.push(format!("{args:?}: replaced the input {}", path.display()));
                std::fs::write(path, bytes).unwrap();
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));

    // The same input twice is written twice, to the same file: not a collision.
    let out = overcam(&und(&d.join("out"), &[&ax, &ax]));
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    assert!(d.join("out/x.png").is_file());
}

/// An output name ending in `/` is a folder, created when missing (`undistort -o und/` wrote
/// nothing and failed: "cannot write und/"); without the slash a missing folder is refused
/// with a hint. A command whose output is a file refuses a folder name.
#[cfg_attr(
    overcam_missing = "data",
    ignore = "needs the shared photographs (OVERCAM_DATA): bash tests/run.sh"
)]
#[test]
fn a_trailing_slash_names_an_output_folder_which_is_created() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let img = d.join("x.png");
    scene(&[(7, 120, 40, 60)]).save(&img).unwrap();
    scene(&[(3, 100, 40, 60)]).save(d.join("y.png")).unwrap();
    std::fs::write(d.join("cam.json"), CALIB_JSON).unwrap();
    std::fs::write(d.join("plain"), "a file").unwrap();
    let cam = d.join("cam.json");
    let with_slash = |p: &Path| format!("{}/", p.display());

    let und = d.join("und");
    let out = overcam(&[
        "undistort",
        "--calib",
        s(&cam),
        "-o",
        &with_slash(&und),
        s(&img),
    ]);
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    assert!(und.join("x.png").is_file());
    assert_eq!(
        lines(&out)[0]["output"].as_str(),
        und.join("x.png").to_str()
    );

    let deep = d.join("new/deeper");
    let y = d.join("y.png");
    let out = overcam(&[
        "undistort",
        "--calib",
        s(&cam),
        "-o",
        &with_slash(&deep),
        s(&img),
        s(&y),
    ]);
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    assert!(deep.join("x.png").is_file() && deep.join("y.png").is_file());

    // Several inputs into a missing folder without the slash: refused, with the hint.
    let out = overcam(&[
        "undistort",
        "--calib",
        s(&cam),
        "-o",
        s(&d.join("nope")),
        s(&img),
        s(&y),
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("end it with /"), "{}", stderr(&out));
    assert!(!d.join("nope").exists());

    let ann = d.join("ann");
    let out = overcam(&["detect", "--annotate", &with_slash(&ann), s(&img)]);
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    assert!(ann.join("x.png").is_file());

    // A trailing slash on a file, or a file as a folder: refused by name.
    for args in [
        vec!["undistort", "--calib", s(&cam), "-o", "PLAIN/", s(&img)],
        vec!["detect", "--annotate", "PLAIN/", s(&img)],
        vec!["marker", "--id", "1", "-o", "MDIR/"],
    ] {
        let plain = with_slash(&d.join("plain"));
        let mdir = with_slash(&d.join("mdir"));
        let args: Vec<&str> = args
            .iter()
            .map(|a| match *a {
                "PLAIN/" => plain.as_str(),
                "MDIR/" => mdir.as_str(),
                a => a,
            })
            .collect();
        let out = overcam(&args);
        assert_no_panic(&out, &format!("{args:?}"));
        let err = stderr(&out);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(
            err.contains("plain") || err.contains("mdir"),
            "{args:?}: {err}"
        );
        assert!(err.contains("folder"), "{args:?}: {err}");
    }
    assert!(!d.join("mdir").exists());

    // calibrate --out DIR/: the default file name inside the created folder.
    let Some(data) = common::data_dir() else {
        return;
    };
    let cdir = d.join("cals");
    let out = overcam(&[
        "calibrate",
        "--board",
        "9x6",
        "--square",
        "0.025",
        "--name",
        "left",
        "--out",
        &with_slash(&cdir),
        s(&data.join("opencv-samples-left")),
    ]);
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    assert!(cdir.join("left.yaml").is_file());
}

/// Outputs that cannot be written: a full disk (`/dev/full`, reached through a symlink so
/// that a regression cannot replace the device node: a rename over the link replaces only the
/// link), a path under a regular file, an unsupported format. Each is a clear error naming the
/// file and exits non-zero, without a panic; a good file already at the output is never
/// truncated (a failed `save` left 0 bytes there); `calibrate` still prints its summary.
#[cfg_attr(
    overcam_missing = "data",
    ignore = "needs the shared photographs (OVERCAM_DATA): bash tests/run.sh"
)]
#[test]
fn unwritable_outputs_are_clear_errors_and_never_truncate_a_good_file() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let img = d.join("x.png");
    scene(&[(7, 120, 40, 60)]).save(&img).unwrap();
    std::fs::write(d.join("cam.json"), CALIB_JSON).unwrap();
    let cam = d.join("cam.json");
    let full = d.join("full.png");
    std::os::unix::fs::symlink("/dev/full", &full).unwrap();
    let full_yaml = d.join("full.yaml");
    std::os::unix::fs::symlink("/dev/full", &full_yaml).unwrap();
    std::fs::write(d.join("plain"), "a file").unwrap();
    let under_file = d.join("plain/out.png");
    let keep = d.join("keep.bmp");
    std::fs::write(&keep, "a good file").unwrap();
    let still_a_device = || {
        use std::os::unix::fs::FileTypeExt;
        let meta = std::fs::metadata("/dev/full").unwrap();
        assert!(meta.file_type().is_char_device(), "/dev/full replaced");
        assert!(std::fs::symlink_metadata(&full)
            .unwrap()
            .file_type()
            .is_symlink());
    };

    // Per-input write failures of undistort and detect --annotate: exit code 1, the input
    // named with the output and the reason.
    for (out_path, says) in [(&full, "No space left on device"), (&keep, "not supported")] {
        let out = overcam(&["undistort", "--calib", s(&cam), "-o", s(out_path), s(&img)]);
        assert_no_panic(&out, "undistort");
        let err = stderr(&out);
        assert_eq!(out.status.code(), Some(1), "{err}");
        let line = error_line_of(&err, "x.png");
        assert!(line.contains(s(out_path)) && line.contains(says), "{line}");
        assert_no_repeated_part(line, "undistort");
        still_a_device();
    }
    assert_eq!(std::fs::read_to_string(&keep).unwrap(), "a good file");

    // Whole-command outputs: exit code 2 with the file and the reason.
    for (args, says) in [
        (
            vec![
                "undistort",
                "--calib",
                s(&cam),
                "-o",
                s(&under_file),
                s(&img),
            ],
            "plain",
        ),
        (
            vec!["marker", "--id", "1", "-o", s(&full)],
            "No space left on device",
        ),
        (vec!["marker", "--id", "1", "-o", s(&under_file)], "plain"),
        (
            vec!["demo", "--seeds", "1", "--out", s(&d.join("plain/demo"))],
            "plain",
        ),
    ] {
        let out = overcam(&args);
        assert_no_panic(&out, &format!("{args:?}"));
        let err = stderr(&out);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(says), "{args:?}: {err}");
        assert_no_repeated_part(err.lines().next().unwrap_or(""), "write");
        still_a_device();
    }

    // calibrate: the summary is printed even though --out cannot be written, then the write
    // error, exit code 2 (it lost its result before: nothing on stdout).
    let Some(data) = common::data_dir() else {
        return;
    };
    for target in [&full_yaml, &d.join("plain/cam.yaml")] {
        let out = overcam(&[
            "calibrate",
            "--board",
            "9x6",
            "--square",
            "0.025",
            "--out",
            s(target),
            s(&data.join("opencv-samples-left")),
        ]);
        assert_no_panic(&out, "calibrate");
        let err = stderr(&out);
        assert_eq!(out.status.code(), Some(2), "{err}");
        let summary: Value =
            serde_json::from_slice(&out.stdout).unwrap_or_else(|e| panic!("{e}: {err}"));
        assert!(summary["camera_matrix"].is_array(), "{summary}");
        assert_eq!(summary["file"], Value::Null, "{summary}");
        let e = summary["write_error"]
            .as_str()
            .unwrap_or_else(|| panic!("{summary}"));
        assert!(e.contains(s(target)), "{e}");
        assert!(err.contains(e), "{err}");
        still_a_device();
    }
}

// ---------------------------------------------------------------------------------------------
// Calibration, dictionary and detector-parameter files
// ---------------------------------------------------------------------------------------------

/// One defective file: its name, its bytes, the fragment its error message must contain.
type FileCase = (&'static str, Vec<u8>, &'static str);

fn text(s: &str) -> Vec<u8> {
    s.as_bytes().to_vec()
}

fn calib_cases() -> Vec<FileCase> {
    let k = "data: [ 500., 0., 199.5, 0., 500., 149.5, 0., 0., 1. ]";
    let with_k = |new: &str| text(&CALIB.replace(k, new));
    let d = "data: [ 0., 0., 0., 0., 0. ]";
    let json_k = "[[500.0, 0.0, 199.5], [0.0, 500.0, 149.5], [0.0, 0.0, 1.0]]";
    let mut big = CALIB.to_string();
    big.push_str(&format!("# {}\n", "x".repeat(65 << 20)));
    vec![
        ("empty.yaml", Vec::new(), "the file is empty"),
        ("spaces.yaml", text("  \n\n  \n"), "empty"),
        (
            "garbage.yaml",
            (0..4096u32)
                .map(|i| (i.wrapping_mul(2654435761) >> 13) as u8)
                .collect(),
            "",
        ),
        ("png.yaml", png_bytes(&GrayImage::new(4, 4)), "binary data"),
        (
            "latin1.yaml",
            b"%YAML:1.0\ncamera_name: caf\xe9\n".to_vec(),
            "not utf-8",
        ),
        (
            "truncated.yaml",
            text(&CALIB[..CALIB.find("149.5").unwrap()]),
            "",
        ),
        (
            "no_matrix.yaml",
            text(&CALIB.replace("camera_matrix:", "camera_matrx:")),
            "missing field `camera_matrix`",
        ),
        (
            "two_names.yaml",
            text(&format!(
                "{CALIB}K: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   {k}\n"
            )),
            "both `camera_matrix` and `K` are given",
        ),
        (
            "two_cameras.yaml",
            text(&format!(
                "{}---\n{}",
                CALIB_ROS,
                CALIB_ROS.replace("500.0, 0.0, 199.5", "510.0, 0.0, 199.5")
            )),
            "2 YAML documents (separated by `---`), and document 2 is a different calibration",
        ),
        (
            "corrupt.yaml.gz",
            {
                let mut gz = vec![0x1f, 0x8b, 8, 0, 0, 0, 0, 0, 0, 3];
                gz.extend_from_slice(b"not deflate data at all");
                gz
            },
            "gzip-compressed, but it does not decompress",
        ),
        (
            "no_dist.yaml",
            text(CALIB.split("distortion_coefficients").next().unwrap()),
            "distortion_coefficients",
        ),
        (
            "k_2x3.yaml",
            text(
                &CALIB
                    .replacen("rows: 3", "rows: 2", 1)
                    .replace(k, "data: [ 500., 0., 199.5, 0., 500., 149.5 ]"),
            ),
            "is 2x3",
        ),
        (
            "k_short.yaml",
            with_k("data: [ 500., 0., 199.5, 0., 500., 149.5, 0., 0. ]"),
            "declares rows x cols",
        ),
        (
            "k_nan.yaml",
            with_k("data: [ .nan, 0., 199.5, 0., 500., 149.5, 0., 0., 1. ]"),
            "`camera_matrix.data[0]` is nan, not a finite number",
        ),
        (
            "k_inf.yaml",
            with_k("data: [ 500., 0., 199.5, 0., .inf, 149.5, 0., 0., 1. ]"),
            "`camera_matrix.data[4]` is inf, not a finite number",
        ),
        (
            "k_negative.yaml",
            with_k("data: [ -500., 0., 199.5, 0., 500., 149.5, 0., 0., 1. ]"),
            "must be finite and positive",
        ),
        (
            "k_zero.yaml",
            with_k("data: [ 0., 0., 199.5, 0., 500., 149.5, 0., 0., 1. ]"),
            "must be finite and positive",
        ),
        (
            "k_text.yaml",
            with_k("data: [ 500., 0., abc, 0., 500., 149.5, 0., 0., 1. ]"),
            "abc",
        ),
        (
            "k_huge.yaml",
            with_k("data: [ 1e400, 0., 199.5, 0., 500., 149.5, 0., 0., 1. ]"),
            "finite",
        ),
        (
            "k_bottom.yaml",
            with_k("data: [ 500., 0., 199.5, 0., 500., 149.5, 0., 0., 2. ]"),
            "pinhole camera matrix",
        ),
        (
            "k_skew_row.yaml",
            with_k("data: [ 500., 0., 199.5, 3., 500., 149.5, 0., 0., 1. ]"),
            "camera_matrix[1][0]",
        ),
        (
            "d_three.yaml",
            text(
                &CALIB
                    .replace("cols: 5", "cols: 3")
                    .replace(d, "data: [ 0., 0., 0. ]"),
            ),
            "3 distortion coefficients",
        ),
        (
            "d_nan.yaml",
            text(&CALIB.replace(d, "data: [ 0., .nan, 0., 0., 0. ]")),
            "finite",
        ),
        (
            "size_zero.yaml",
            text(&CALIB.replace("image_width: 400", "image_width: 0")),
            "image_width",
        ),
        (
            "size_negative.yaml",
            text(&CALIB.replace("image_width: 400", "image_width: -400")),
            "image_width",
        ),
        (
            "size_huge.yaml",
            text(&CALIB.replace("image_width: 400", "image_width: 99999999999")),
            "image_width",
        ),
        ("big.yaml", text(&big), "limit"),
        // JSON
        ("empty.json", Vec::new(), "the file is empty"),
        (
            "truncated.json",
            text(&CALIB_JSON[..CALIB_JSON.len() / 2]),
            "",
        ),
        (
            "no_version.json",
            text(&CALIB_JSON.replace("\"schema_version\": 1,", "")),
            "schema_version",
        ),
        (
            "version_99.json",
            text(&CALIB_JSON.replace("\"schema_version\": 1", "\"schema_version\": 99")),
            "schema_version 99",
        ),
        (
            "k_rows.json",
            text(&CALIB_JSON.replace(json_k, "[[500.0, 0.0, 199.5], [0.0, 500.0, 149.5]]")),
            "camera_matrix",
        ),
        (
            "k_nan.json",
            text(&CALIB_JSON.replace("[[500.0", "[[NaN")),
            "",
        ),
        (
            "k_string.json",
            text(&CALIB_JSON.replace("[[500.0", "[[\"500\"")),
            "camera_matrix",
        ),
        (
            "k_negative.json",
            text(&CALIB_JSON.replace("[[500.0", "[[-500.0")),
            "must be finite and positive",
        ),
        (
            "k_huge.json",
            text(&CALIB_JSON.replace("[[500.0", "[[1e999")),
            "",
        ),
        (
            "d_seven.json",
            text(&CALIB_JSON.replace(
                "[0.0, 0.0, 0.0, 0.0, 0.0]",
                "[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]",
            )),
            "7 distortion coefficients",
        ),
        (
            "misspelt.json",
            text(&CALIB_JSON.replace("dist_coeffs", "dist_coefs")),
            "dist_coefs",
        ),
        ("array.json", text("[1, 2, 3]\n"), ""),
        // ROS
        (
            "ros_model.yaml",
            // Five coefficients are not the fisheye model's k1..k4.
            text(&CALIB_ROS.replace("plumb_bob", "fisheye")),
            "fisheye model (distortion_model: fisheye) has exactly 4",
        ),
        (
            "ros_d_short.yaml",
            text(&CALIB_ROS.replace(
                "data: [0.0, 0.0, 0.0, 0.0, 0.0]",
                "data: [0.0, 0.0, 0.0, 0.0]",
            )),
            "distortion_coefficients",
        ),
        (
            "ros_no_k.yaml",
            text(&CALIB_ROS.replace("camera_matrix:", "camera_matrixx:")),
            "camera_matrix",
        ),
        // XML
        (
            "truncated.xml",
            text(&CALIB_XML[..CALIB_XML.find("<distortion").unwrap()]),
            "",
        ),
        (
            "k_text.xml",
            text(&CALIB_XML.replace("500. 0. 199.5", "500. zero 199.5")),
            "zero",
        ),
        (
            "no_k.xml",
            text(&CALIB_XML.replace("camera_matrix", "camera_matri")),
            "camera_matrix",
        ),
    ]
}

/// Writes `cases` into `dir` and returns (path, fragment) pairs, plus a folder and a missing
/// file with their fragments.
fn write_cases(dir: &Path, cases: Vec<FileCase>) -> Vec<(PathBuf, &'static str)> {
    let mut out: Vec<(PathBuf, &'static str)> = cases
        .into_iter()
        .map(|(name, bytes, fragment)| {
            let p = dir.join(name);
            std::fs::write(&p, bytes).unwrap();
            (p, fragment)
        })
        .collect();
    let folder = dir.join("folder.yaml");
    std::fs::create_dir(&folder).unwrap();
    out.push((folder, "director"));
    out.push((dir.join("missing.yaml"), "no such file"));
    out
}

/// Runs `args` (with `{}` replaced by the file) for each case; checks exit code 2, the file
/// named in a message containing the fragment, no panic and no result on stdout.
fn check_file_cases(cases: &[(PathBuf, &'static str)], args: &[&str], what: &str) {
    let mut failures = Vec::new();
    for (path, fragment) in cases {
        let args: Vec<&str> = args
            .iter()
            .map(|a| if *a == "{}" { s(path) } else { a })
            .collect();
        let out = overcam(&args);
        let name = path.file_name().unwrap().to_str().unwrap();
        assert_no_panic(&out, &format!("{what} {name}"));
        let err = stderr(&out);
        eprintln!("{what} {name}: {}", err.trim_end());
        let first = err.lines().next().unwrap_or("");
        assert_no_repeated_part(first, &format!("{what} {name}"));
        if out.status.code() != Some(2)
            || !first.contains(name)
            || !first.to_lowercase().contains(&fragment.to_lowercase())
            || !out.stdout.is_empty()
        {
            failures.push(format!(
                "{name}: exit {:?}, want 2 and a message with the file name and {fragment:?}:\n{err}stdout: {}",
                out.status.code(),
                String::from_utf8_lossy(&out.stdout)
            ));
        }
        if let Some(word) = RUST_WORDS.iter().find(|w| err.contains(*w)) {
            failures.push(format!(
                "{name}: the message names the Rust API ({word}):\n{err}"
            ));
        }
    }
    assert!(failures.is_empty(), "{what}:\n{}", failures.join("\n"));
}

#[test]
fn every_calibration_file_defect_is_refused_by_every_command_that_reads_one() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let img = d.join("good.png");
    scene(&[(0, 100, 30, 40), (1, 80, 250, 150)])
        .save(&img)
        .unwrap();
    let mut cases = write_cases(d, calib_cases());
    // A device without a length: read up to the limit, not forever.
    cases.push((PathBuf::from("/dev/zero"), "limit"));
    // The good files are read by the same commands.
    for (name, body) in [
        ("ok.yaml", CALIB),
        ("ok.json", CALIB_JSON),
        ("ok_ros.yaml", CALIB_ROS),
        ("ok.xml", CALIB_XML),
    ] {
        std::fs::write(d.join(name), body).unwrap();
        let out = overcam(&[
            "detect",
            "--calib",
            s(&d.join(name)),
            "--marker-length",
            "0.05",
            s(&img),
        ]);
        assert_eq!(out.status.code(), Some(0), "{name}: {}", stderr(&out));
        assert!(lines(&out)[0]["markers"][1]["pose"].is_object());
    }
    // A huge but finite k1 is a valid file: the poses fail by marker, with a readable residual.
    std::fs::write(
        d.join("d_huge.yaml"),
        CALIB.replace(
            "data: [ 0., 0., 0., 0., 0. ]",
            "data: [ 1e308, 0., 0., 0., 0. ]",
        ),
    )
    .unwrap();
    let out = overcam(&[
        "detect",
        "--calib",
        s(&d.join("d_huge.yaml")),
        "--marker-length",
        "0.05",
        s(&img),
    ]);
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    let e = lines(&out)[0]["markers"][0]["pose_error"].to_string();
    assert!(
        e.contains("could not be undistorted") && e.len() < 200,
        "{e}"
    );

    let out_dir = d.join("out");
    std::fs::create_dir(&out_dir).unwrap();
    let img = s(&img);
    check_file_cases(
        &cases,
        &["detect", "--calib", "{}", "--marker-length", "0.05", img],
        "detect",
    );
    check_file_cases(
        &cases,
        &["undistort", "--calib", "{}", "--out", s(&out_dir), img],
        "undistort",
    );
    check_file_cases(
        &cases,
        &[
            "localize",
            "--calib",
            "{}",
            "--marker-length",
            "0.05",
            "--robot",
            "1",
            "--images",
            img,
        ],
        "localize",
    );
    check_file_cases(
        &cases,
        &["calibrate", "--board", "9x6", "--check", "{}", img],
        "calibrate --check",
    );
}

fn dictionary_cases() -> Vec<FileCase> {
    let good = "%YAML:1.0\n---\nnmarkers: 2\nmarkersize: 3\nmaxCorrectionBits: 0\n\
                marker_0: \"101010101\"\nmarker_1: \"110011001\"\n";
    vec![
        ("empty.yml", Vec::new(), "missing field 'nmarkers'"),
        (
            "garbage.yml",
            (0..4096u32)
                .map(|i| (i.wrapping_mul(2654435761) >> 13) as u8)
                .collect(),
            "cannot read dictionary file",
        ),
        (
            "no_nmarkers.yml",
            text(&good.replace("nmarkers: 2\n", "")),
            "missing field 'nmarkers'",
        ),
        (
            "no_size.yml",
            text(&good.replace("markersize: 3\n", "")),
            "missing field 'markersize'",
        ),
        (
            "nmarkers_text.yml",
            text(&good.replace("nmarkers: 2", "nmarkers: two")),
            "'nmarkers' must be a non-negative integer",
        ),
        (
            "nmarkers_negative.yml",
            text(&good.replace("nmarkers: 2", "nmarkers: -2")),
            "'nmarkers' must be a non-negative integer",
        ),
        (
            "nmarkers_zero.yml",
            text(&good.replace("nmarkers: 2", "nmarkers: 0")),
            "no markers",
        ),
        (
            "nmarkers_huge.yml",
            text(&good.replace("nmarkers: 2", "nmarkers: 999999999999")),
            "",
        ),
        (
            "nmarkers_more.yml",
            text(&good.replace("nmarkers: 2", "nmarkers: 3")),
            "marker_2",
        ),
        (
            "nmarkers_less.yml",
            text(&good.replace("nmarkers: 2", "nmarkers: 1")),
            "nmarkers is 1 but the file has 2",
        ),
        (
            "size_zero.yml",
            text(&good.replace("markersize: 3", "markersize: 0")),
            "out of range",
        ),
        (
            "size_huge.yml",
            text(&good.replace("markersize: 3", "markersize: 100")),
            "out of range",
        ),
        (
            "bits_short.yml",
            text(&good.replace("\"110011001\"", "\"11001100\"")),
            "has 8 bits",
        ),
        (
            "bits_char.yml",
            text(&good.replace("\"110011001\"", "\"1100x1001\"")),
            "character 'x'",
        ),
        (
            "correction_text.yml",
            text(&good.replace("maxCorrectionBits: 0", "maxCorrectionBits: many")),
            "maxCorrectionBits",
        ),
        (
            "malformed.yml",
            text(&format!("{good}this line has no colon\n")),
            "not valid YAML at line",
        ),
        ("truncated.yml", text(&good[..good.len() - 8]), ""),
    ]
}

#[test]
fn every_dictionary_file_defect_is_refused_by_detect_marker_and_localize() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let img = d.join("good.png");
    scene(&[(7, 120, 40, 60)]).save(&img).unwrap();
    let mut cases = write_cases(d, dictionary_cases());
    cases.push((PathBuf::from("/dev/zero"), "limit"));
    let img = s(&img);
    check_file_cases(&cases, &["detect", "--dict", "{}", img], "detect");
    check_file_cases(
        &cases,
        &[
            "marker",
            "--dict",
            "{}",
            "--id",
            "0",
            "-o",
            s(&d.join("m.png")),
        ],
        "marker",
    );
    std::fs::write(d.join("cam.yaml"), CALIB).unwrap();
    check_file_cases(
        &cases,
        &[
            "localize",
            "--dict",
            "{}",
            "--calib",
            s(&d.join("cam.yaml")),
            "--marker-length",
            "0.05",
            "--robot",
            "1",
            "--images",
            img,
        ],
        "localize",
    );
}

fn params_cases() -> Vec<FileCase> {
    let p = |body: &str| text(&format!("%YAML:1.0\n---\n{body}\n"));
    vec![
        (
            "text.yml",
            p("adaptiveThreshWinSizeMin: three"),
            "adaptiveThreshWinSizeMin",
        ),
        (
            "win_zero.yml",
            p("adaptiveThreshWinSizeMin: 0"),
            "adaptiveThreshWinSizeMin = 0",
        ),
        (
            "win_max_below.yml",
            p("adaptiveThreshWinSizeMin: 9\nadaptiveThreshWinSizeMax: 5"),
            "adaptiveThreshWinSizeMax = 5",
        ),
        (
            "win_max_huge.yml",
            p("adaptiveThreshWinSizeMax: 2000000000"),
            "adaptiveThreshWinSizeMax",
        ),
        (
            "win_int_overflow.yml",
            p("adaptiveThreshWinSizeMax: 99999999999"),
            "adaptiveThreshWinSizeMax",
        ),
        (
            "step_zero.yml",
            p("adaptiveThreshWinSizeStep: 0"),
            "adaptiveThreshWinSizeStep",
        ),
        (
            "rate_nan.yml",
            p("minMarkerPerimeterRate: .nan"),
            "minMarkerPerimeterRate",
        ),
        (
            "rate_negative.yml",
            p("minMarkerPerimeterRate: -0.03"),
            "minMarkerPerimeterRate",
        ),
        (
            "rate_inf.yml",
            p("maxMarkerPerimeterRate: .inf"),
            "maxMarkerPerimeterRate",
        ),
        (
            "constant_inf.yml",
            p("adaptiveThreshConstant: -.inf"),
            "adaptiveThreshConstant",
        ),
        (
            "method_3.yml",
            p("cornerRefinementMethod: 3"),
            "cornerRefinementMethod",
        ),
        (
            "aruco3.yml",
            p("useAruco3Detection: 1"),
            "useAruco3Detection",
        ),
        (
            "cell_huge.yml",
            p("perspectiveRemovePixelPerCell: 100000"),
            "canonical image",
        ),
        (
            "margin.yml",
            p("perspectiveRemoveIgnoredMarginPerCell: 0.9"),
            "perspectiveRemoveIgnoredMarginPerCell",
        ),
        (
            "subpix_win.yml",
            p("cornerRefinementMethod: 1\ncornerRefinementWinSize: 0"),
            "cornerRefinementWinSize",
        ),
        (
            "border_bits.yml",
            p("markerBorderBits: 0"),
            "markerBorderBits",
        ),
        (
            "malformed.yml",
            p("adaptiveThreshWinSizeMin 3"),
            "not `key: value` fields",
        ),
        (
            "garbage.yml",
            (0..4096u32)
                .map(|i| (i.wrapping_mul(2654435761) >> 13) as u8)
                .collect(),
            "cannot read",
        ),
    ]
}

#[test]
fn every_detector_parameter_defect_is_refused_by_detect() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let img = d.join("good.png");
    scene(&[(7, 120, 40, 60)]).save(&img).unwrap();
    let mut cases = write_cases(d, params_cases());
    cases.push((PathBuf::from("/dev/zero"), "limit"));
    check_file_cases(&cases, &["detect", "--params", "{}", s(&img)], "detect");
    // An empty file keeps OpenCV's defaults, as readDetectorParameters does.
    std::fs::write(d.join("empty.yml"), b"").unwrap();
    let out = overcam(&["detect", "--params", s(&d.join("empty.yml")), s(&img)]);
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    assert_eq!(lines(&out)[0]["markers"][0]["id"], 7);
}

/// No subcommand reads a floor map yet (`overcam localize` defines the world by one marker), so
/// the map reader is checked through the library: each defect is an error naming the file and
/// the problem, never a panic.
#[test]
fn every_world_map_defect_is_refused_with_the_file_and_the_problem() {
    use overcam::localize::WorldMap;
    let good = r#"{"markers": [{"id": 0, "x": 0, "y": 0, "yaw": 0, "size": 0.05},
                               {"id": 3, "x": 1.2, "y": 0.4, "yaw": 1.57}]}"#;
    let cases: Vec<FileCase> = vec![
        ("empty.json", Vec::new(), "EOF while parsing"),
        ("text.json", text("markers: none"), "expected value"),
        (
            "truncated.json",
            text(&good[..good.len() / 2]),
            "EOF while parsing",
        ),
        ("no_markers.json", text("{}"), "missing field `markers`"),
        (
            "a_string.json",
            text("\"markers\""),
            "expected a map {\"markers\"",
        ),
        (
            "marker_string.json",
            text(r#"{"markers": ["zero"]}"#),
            "expected a marker {\"id\"",
        ),
        (
            "size_text.json",
            text(&good.replace("\"size\": 0.05", "\"size\": \"5 cm\"")),
            "expected a number (metres or radians)",
        ),
        (
            "markers_object.json",
            text(r#"{"markers": {}}"#),
            "invalid type",
        ),
        ("empty_list.json", text(r#"{"markers": []}"#), "no markers"),
        (
            "twice.json",
            text(&good.replace("\"id\": 3", "\"id\": 0")),
            "marker id 0 is listed twice",
        ),
        (
            "no_y.json",
            text(&good.replace(", \"y\": 0.4", "")),
            "missing field `y`",
        ),
        (
            "id_negative.json",
            text(&good.replace("\"id\": 3", "\"id\": -3")),
            "expected a marker id (an integer from 0)",
        ),
        (
            "id_text.json",
            text(&good.replace("\"id\": 3", "\"id\": \"3\"")),
            "invalid type",
        ),
        (
            "x_huge.json",
            text(&good.replace("\"x\": 1.2", "\"x\": 1e999")),
            "out of range",
        ),
        (
            "size_zero.json",
            text(&good.replace("\"size\": 0.05", "\"size\": 0")),
            "must be positive metres",
        ),
        (
            "size_negative.json",
            text(&good.replace("\"size\": 0.05", "\"size\": -0.05")),
            "must be positive metres",
        ),
        (
            "garbage.json",
            (0..4096u32)
                .map(|i| (i.wrapping_mul(2654435761) >> 13) as u8)
                .collect(),
            "cannot read world map",
        ),
    ];
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("good.json"), good).unwrap();
    assert_eq!(
        WorldMap::load(&dir.path().join("good.json"))
            .unwrap()
            .markers
            .len(),
        2
    );
    let mut cases = write_cases(dir.path(), cases);
    cases.push((PathBuf::from("/dev/zero"), "limit"));
    let mut failures = Vec::new();
    for (path, fragment) in &cases {
        let name = path.file_name().unwrap().to_str().unwrap();
        match WorldMap::load(path) {
            Ok(map) => failures.push(format!("{name}: accepted: {map:?}")),
            Err(e) => {
                let e = e.to_string();
                if !e.contains(name) || !e.to_lowercase().contains(&fragment.to_lowercase()) {
                    failures.push(format!("{name}: {e:?} lacks the name or {fragment:?}"));
                }
                // The JSON reader's Rust type names are not for the person whose file it is.
                if let Some(word) = RUST_WORDS.iter().find(|w| e.contains(*w)) {
                    failures.push(format!("{name}: {e:?} names the Rust API ({word})"));
                }
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// Words of a Rust programmer's that no error message may show a user: type and function
/// names that serde and the YAML reader put in their messages.
const RUST_WORDS: [&str; 9] = [
    "struct ", "u32", "u64", "f64", "i64", "Option<", "String", "from_str", "::",
];

/// A client that sends its requests, half-closes (`shutdown(SHUT_WR)`) and reads to EOF gets a
/// reply to every request, the last one without a newline included, from the real binary's
/// server (the library-level test is in `tests/localize_server.rs`).
#[test]
fn a_half_closed_client_of_the_binary_gets_every_reply() {
    use std::io::{Read, Write};
    use std::net::{Shutdown, TcpStream};
    use std::time::Duration;
    let (_server, addr) = common::start_pose_server(
        env!("CARGO_BIN_EXE_overcam"),
        &["--synthetic", "--fps", "10"],
    );
    let mut conn = TcpStream::connect(&addr).unwrap();
    conn.set_read_timeout(Some(Duration::from_secs(30)))
        .unwrap();
    let requests: Vec<String> = (0..20)
        .map(|k| {
            format!(r#"{{"robot": 1, "odom": {{"x": 0.1, "y": 0, "yaw": 0}}, "request_id": {k}}}"#)
        })
        .collect();
    conn.write_all(requests.join("\n").as_bytes()).unwrap();
    conn.shutdown(Shutdown::Write).unwrap();
    let mut text = String::new();
    conn.read_to_string(&mut text)
        .expect("EOF after the replies");
    let ids: Vec<u64> = text
        .lines()
        .filter_map(|l| serde_json::from_str::<Value>(l).ok())
        .filter_map(|v| v.get("request_id").and_then(Value::as_u64))
        .collect();
    assert_eq!(ids, (0..20).collect::<Vec<u64>>(), "{text}");
}
