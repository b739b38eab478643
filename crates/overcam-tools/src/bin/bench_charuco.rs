//! ChArUco timing for `benches/opencv_charuco.py`: reads a JSON manifest of grey PNGs (written
//! by OpenCV, so both sides see identical pixels) with their boards, runs
//! `CharucoDetector::detect_board` (markers, interpolation, cornerSubPix, checks) `runs` times
//! per image in a rayon pool of `--threads` threads, and prints one JSON object with the
//! per-image median times (milliseconds) and the number of ChArUco corners found.
//!
//! Usage: `cargo run --release -p overcam-tools --bin bench_charuco -- MANIFEST.json
//! [--threads 1] [--runs N]`; the manifest is `{"images": [{"path": "a.png", "squares": [7, 5],
//! "square_length": 0.04, "marker_length": 0.03, "dict": "DICT_5X5_100", "legacy": false}]}`.

use anyhow::{bail, Context, Result};
use overcam::aruco::{
    CharucoBoard, CharucoDetector, CharucoParameters, DetectorParameters, Dictionary,
};
use overcam_tools::median_ms;
use serde::Deserialize;
use serde_json::json;
use std::hint::black_box;

#[derive(Deserialize)]
struct Entry {
    path: String,
    squares: [u32; 2],
    square_length: f64,
    marker_length: f64,
    dict: String,
    legacy: bool,
}

#[derive(Deserialize)]
struct Manifest {
    images: Vec<Entry>,
}

fn main() -> Result<()> {
    let (mut manifest_path, mut threads, mut runs) = (None, 1usize, 5usize);
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--threads" => {
                threads = args.next().context("--threads needs a number")?.parse()?;
            }
            "--runs" => runs = args.next().context("--runs needs a number")?.parse()?,
            _ if manifest_path.is_none() => manifest_path = Some(a),
            _ => bail!("unexpected argument {a:?}"),
        }
    }
    if runs == 0 {
        bail!("--runs must be at least 1");
    }
    let manifest_path = manifest_path.context("usage: bench_charuco MANIFEST.json [options]")?;
    let text = std::fs::read_to_string(&manifest_path)
        .with_context(|| format!("reading {manifest_path}"))?;
    let manifest: Manifest = serde_json::from_str(&text).context("parsing the manifest")?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()?;
    let mut out = Vec::new();
    for e in &manifest.images {
        let gray = image::open(&e.path)
            .with_context(|| format!("decoding {}", e.path))?
            .to_luma8();
        let dict = Dictionary::predefined(&e.dict)?.clone();
        let board = CharucoBoard::new(
            (e.squares[0], e.squares[1]),
            e.square_length,
            e.marker_length,
            dict,
        )?
        .legacy(e.legacy);
        let mut det = CharucoDetector::new(
            board,
            DetectorParameters::default(),
            CharucoParameters::default(),
        )?;
        let (ms, corners) = pool.install(|| -> Result<(f64, usize)> {
            let corners = det.detect_board(&gray)?.charuco_ids.len();
            let ms = median_ms(runs, || {
                black_box(det.detect_board(black_box(&gray)).ok());
            });
            Ok((ms, corners))
        })?;
        out.push(json!({"path": e.path, "ms": ms, "corners": corners}));
    }
    println!(
        "{}",
        json!({ "threads": threads, "runs": runs, "images": out })
    );
    Ok(())
}
