//! Chessboard timing for `benches/opencv_chessboard.py`: reads a JSON manifest of grey PNGs
//! (written by OpenCV, so both sides see identical pixels) with their board sizes, runs
//! `find_chessboard` (plus the calibration `refine_corners` 11×11 when found) `runs` times per
//! image in a rayon pool of `--threads` threads (0 = rayon's default pool), and prints one JSON
//! object with the per-image median times (milliseconds) and whether the board was found.
//!
//! With `--corners` each image's entry also carries the corners found (pixels), to compare two
//! builds' answers exactly.
//!
//! Usage: `cargo run --release -p overcam-tools --bin bench_chessboard -- MANIFEST.json [--threads 1]
//! [--runs N] [--corners]`; the manifest is `{"images": [{"path": "a.png", "board": [9, 6]}]}`.

use anyhow::{bail, Context, Result};
use overcam::calib::{
    find_chessboard, refine_corners, BoardSize, ChessboardParams, CALIB_SUBPIX_CRITERIA,
    CALIB_SUBPIX_HALF_WINDOW,
};
use overcam_tools::median_ms;
use serde::Deserialize;
use serde_json::{json, Value};
use std::hint::black_box;

#[derive(Deserialize)]
struct Entry {
    path: String,
    board: [usize; 2],
}

#[derive(Deserialize)]
struct Manifest {
    images: Vec<Entry>,
}

fn main() -> Result<()> {
    let mut manifest_path = None;
    let mut threads = 1usize;
    let mut runs = 5usize;
    let mut with_corners = false;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--threads" => {
                threads = args
                    .next()
                    .context("--threads needs a number")?
                    .parse()
                    .context("--threads: a count, 0 = default pool")?;
            }
            "--runs" => {
                runs = args
                    .next()
                    .context("--runs needs a number")?
                    .parse()
                    .context("--runs: a positive integer")?;
            }
            "--corners" => with_corners = true,
            _ if manifest_path.is_none() => manifest_path = Some(a),
            _ => bail!("unexpected argument {a:?}"),
        }
    }
    if runs == 0 {
        bail!("--runs must be at least 1");
    }
    let manifest_path = manifest_path.context("usage: bench_chessboard MANIFEST.json [options]")?;
    let text = std::fs::read_to_string(&manifest_path)
        .with_context(|| format!("reading {manifest_path}"))?;
    let manifest: Manifest = serde_json::from_str(&text).context("parsing the manifest")?;
    let params = ChessboardParams::default();
    let mut images = Vec::new();
    for e in &manifest.images {
        let gray = image::open(&e.path)
            .with_context(|| format!("decoding {}", e.path))?
            .to_luma8();
        images.push((e, gray));
    }
    let run_all = || -> Result<Vec<Value>> {
        images
            .iter()
            .map(|(e, gray)| {
                let board = BoardSize {
                    cols: e.board[0],
                    rows: e.board[1],
                };
                let found = find_chessboard(gray, board, &params)?;
                let find_ms = median_ms(runs, || {
                    black_box(find_chessboard(black_box(gray), board, &params).ok());
                });
                let subpix_ms = match &found {
                    Some(c) => median_ms(runs, || {
                        let mut c = c.clone();
                        black_box(
                            refine_corners(
                                gray,
                                &mut c,
                                CALIB_SUBPIX_HALF_WINDOW,
                                CALIB_SUBPIX_CRITERIA,
                            )
                            .ok(),
                        );
                    }),
                    None => 0.0,
                };
                let mut entry = json!({
                    "path": e.path,
                    "found": found.is_some(),
                    "find_ms": find_ms,
                    "subpix_ms": subpix_ms,
                });
                if with_corners {
                    let xy: Vec<[f64; 2]> = found.iter().flatten().map(|p| [p.x, p.y]).collect();
                    entry["corners"] = json!(xy);
                }
                Ok(entry)
            })
            .collect()
    };
    let (pool_threads, results) = if threads == 0 {
        (rayon::current_num_threads(), run_all()?)
    } else {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()?;
        let (t, r) = pool.install(|| (rayon::current_num_threads(), run_all()));
        (t, r?)
    };
    println!(
        "{}",
        json!({"runs": runs, "threads": pool_threads, "images": results})
    );
    Ok(())
}
