//! End-to-end localization timing for `benches/opencv_localize.py`: per 1080p arena frame,
//! PNG decode (from bytes in memory) + detection (CORNER_REFINE_SUBPIX) + edge refinement +
//! world frame + robot poses (`Localizer::process`, default configuration), in a rayon pool
//! of 1 thread and/or rayon's default pool. Prints one JSON object with the median time per
//! frame (milliseconds) of the whole pipeline and of its decode part, and of the detector
//! alone on the decoded frame (timed separately, for the breakdown).
//!
//! Usage: `cargo run --release -p overcam-tools --bin bench_localize -- DIR [--threads 1,0] [--frames N]
//! [--runs R]`, DIR being `crates/overcam-tools/src/bin/render_arena.rs`'s output (truth.json + PNGs).

use anyhow::{bail, Context, Result};
use overcam::aruco::{CornerRefine, Detector, DetectorParameters, Dictionary};
use overcam::camera::{CameraModel, Distortion, Intrinsics};
use overcam::localize::{Localizer, LocalizerConfig, RobotSpec};
use overcam::pose::MarkerLengths;
use serde_json::{json, Value};
use std::hint::black_box;
use std::path::PathBuf;
use std::time::Instant;

fn median(mut t: Vec<f64>) -> f64 {
    t.sort_by(f64::total_cmp);
    let n = t.len();
    if n == 0 {
        return f64::NAN;
    }
    if n % 2 == 1 {
        t[n / 2]
    } else {
        (t[n / 2 - 1] + t[n / 2]) / 2.0
    }
}

fn subpix() -> DetectorParameters {
    DetectorParameters {
        corner_refinement_method: CornerRefine::Subpix,
        ..DetectorParameters::default()
    }
}

fn localizer(truth: &Value) -> Result<Localizer> {
    let k: Vec<f64> = serde_json::from_value(truth["camera"]["K"].clone())?;
    let d: Vec<f64> = serde_json::from_value(truth["camera"]["dist"].clone())?;
    let camera = CameraModel::new(
        Intrinsics::new(k[0], k[4], k[2], k[5], k[1])?,
        Distortion::from_coeffs(&d)?,
    )?;
    let side = truth["marker_side_m"].as_f64().context("marker_side_m")?;
    let robots = truth["robots"]
        .as_array()
        .context("robots")?
        .iter()
        .map(|r| {
            Ok(RobotSpec::new(
                r["id"].as_u64().context("robot id")? as u32,
                r["height_m"].as_f64().context("robot height")?,
            ))
        })
        .collect::<Result<Vec<_>>>()?;
    let config = LocalizerConfig::new(
        truth["world_marker"].as_u64().context("world_marker")? as u32,
        robots,
        MarkerLengths::uniform(side)?,
    );
    let detector = Detector::new(Dictionary::load("4x4_50")?, subpix())?;
    Ok(Localizer::new(camera, detector, config)?)
}

fn main() -> Result<()> {
    let mut dir = None;
    let mut threads = vec![1usize, 0];
    let (mut frames, mut runs) = (20usize, 5usize);
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--threads" => {
                threads = args
                    .next()
                    .context("--threads needs a list, e.g. 1,0")?
                    .split(',')
                    .map(|s| s.trim().parse::<usize>())
                    .collect::<Result<_, _>>()
                    .context("--threads: comma-separated counts, 0 = default pool")?;
            }
            "--frames" => frames = args.next().context("--frames N")?.parse()?,
            "--runs" => runs = args.next().context("--runs R")?.parse()?,
            _ if dir.is_none() => dir = Some(PathBuf::from(a)),
            _ => bail!("unexpected argument {a:?}"),
        }
    }
    if frames == 0 || runs == 0 {
        bail!("--frames and --runs must be at least 1");
    }
    let dir = dir.context("usage: bench_localize DIR [--threads 1,0] [--frames N] [--runs R]")?;
    let truth: Value = serde_json::from_str(
        &std::fs::read_to_string(dir.join("truth.json")).context("reading truth.json")?,
    )?;
    let files: Vec<String> = truth["frames"]
        .as_array()
        .context("frames")?
        .iter()
        .take(frames)
        .map(|f| f["file"].as_str().unwrap_or_default().to_string())
        .collect();
    let bytes: Vec<Vec<u8>> = files
        .iter()
        .map(|f| std::fs::read(dir.join(f)).with_context(|| format!("reading {f}")))
        .collect::<Result<_>>()?;
    let mut configs = Vec::new();
    for &n in &threads {
        let run = || -> Result<(usize, [f64; 3], usize)> {
            let mut loc = localizer(&truth)?;
            let mut detector = Detector::new(Dictionary::load("4x4_50")?, subpix())?;
            let (mut total, mut decode, mut detect) = (Vec::new(), Vec::new(), Vec::new());
            let mut robots = 0;
            for r in 0..=runs {
                for b in &bytes {
                    let start = Instant::now();
                    let gray = image::load_from_memory(black_box(b))?.to_luma8();
                    let decoded = start.elapsed().as_secs_f64() * 1e3;
                    let est = loc.process(&gray)?;
                    let all = start.elapsed().as_secs_f64() * 1e3;
                    if r > 0 {
                        // The first pass warms up (and fills the fused world).
                        total.push(all);
                        decode.push(decoded);
                        robots += est.robots.len();
                        // The detector alone (not part of the total), for the breakdown.
                        let start = Instant::now();
                        black_box(detector.detect(&gray)?);
                        detect.push(start.elapsed().as_secs_f64() * 1e3);
                    }
                }
            }
            Ok((
                rayon::current_num_threads(),
                [median(total), median(decode), median(detect)],
                robots,
            ))
        };
        let (t, [total, decode, detect], robots) = if n == 0 {
            run()?
        } else {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(n).build()?;
            pool.install(run)?
        };
        configs.push(json!({
            "requested_threads": n, "threads": t, "median_ms": total, "decode_ms": decode, "detect_ms": detect,
            "robots_reported": robots, "frames": bytes.len(), "runs": runs,
        }));
    }
    println!("{}", json!({"configs": configs}));
    Ok(())
}
