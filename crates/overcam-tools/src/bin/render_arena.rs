//! Renders the default arena sequence (`overcam_sim::arena`, the world marker covered in
//! frames 600-629) as grey PNG frames plus `truth.json`, for the OpenCV localization pipeline
//! (`tests/opencv/xc_localize.py`) and `tests/localize_truth.rs`, which both read the same
//! files.
//!
//! ```text
//! cargo run --release -p overcam-tools --bin render_arena -- --out target/renders/arena --frames 150 --stride 8
//! ```
//!
//! `truth.json`: the camera (`K` row-major, `dist` OpenCV's coefficients), image size, marker
//! side (metres), world marker id, robot ids and marker heights, and per frame its file, index,
//! whether the world marker is in view, and each robot's true world pose (x, y metres, yaw
//! radians) and visibility. `map.json` is the floor map ([`overcam::localize::WorldMap`]'s
//! format). With `--floor-map` three more floor markers are laid out
//! (`ArenaConfig::with_floor_map`). Frames are rendered in parallel (rayon); a 1080p frame is
//! about 0.9 MB of PNG.

use anyhow::{bail, Context, Result};
use overcam_sim::arena::{Arena, ArenaConfig, ARENA_MARKER_SIDE_M, ARENA_WORLD_ID};
use rayon::prelude::*;
use serde_json::{json, Value};
use std::path::PathBuf;
use std::time::Instant;

fn main() -> Result<()> {
    let mut out = PathBuf::from("target/renders/arena");
    let (mut frames, mut stride) = (150u64, 8u64);
    let mut floor_map = false;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut value = |name: &str| args.next().with_context(|| format!("{name} needs a value"));
        match a.as_str() {
            "--out" => out = PathBuf::from(value("--out")?),
            "--frames" => frames = value("--frames")?.parse().context("--frames: a count")?,
            "--stride" => stride = value("--stride")?.parse().context("--stride: a count")?,
            "--floor-map" => floor_map = true,
            _ => bail!(
                "unexpected argument {a:?} (use --out DIR --frames N --stride S [--floor-map])"
            ),
        }
    }
    if frames == 0 || stride == 0 {
        bail!("--frames and --stride must be at least 1");
    }
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let mut config = ArenaConfig::default_1080p()?;
    if floor_map {
        config = config.with_floor_map();
    }
    let arena = Arena::new(config)?;
    let start = Instant::now();
    let entries: Vec<Value> = (0..frames)
        .into_par_iter()
        .map(|k| -> Result<Value> {
            let index = k * stride;
            let frame = arena.frame(index)?;
            let file = format!("frame_{index:05}.png");
            frame
                .image
                .save(out.join(&file))
                .with_context(|| format!("writing {file}"))?;
            let robots: Vec<Value> = frame
                .robots
                .iter()
                .map(|r| {
                    json!({"id": r.id, "x": r.pose.x, "y": r.pose.y, "yaw": r.pose.yaw,
                           "z": r.z_m, "visible": r.visible})
                })
                .collect();
            Ok(
                json!({"file": file, "index": index, "world_visible": frame.world_visible,
                      "robots": robots}),
            )
        })
        .collect::<Result<_>>()?;
    let c = arena.config();
    let k = c.camera.intrinsics.matrix_row_major();
    let truth = json!({
        "camera": {"K": k, "dist": c.camera.distortion.coeffs()},
        "size": [c.size.width, c.size.height],
        "marker_side_m": ARENA_MARKER_SIDE_M,
        "world_marker": ARENA_WORLD_ID,
        "dictionary": "DICT_4X4_50",
        "robots": c.robots.iter().map(|r| json!({"id": r.id, "height_m": r.height_m})).collect::<Vec<_>>(),
        "stride": stride,
        "frames": entries,
    });
    std::fs::write(
        out.join("truth.json"),
        serde_json::to_string_pretty(&truth)?,
    )?;
    std::fs::write(
        out.join("map.json"),
        serde_json::to_string_pretty(&c.world_map())?,
    )?;
    eprintln!(
        "{} frames (stride {stride}) in {} in {:.1} s",
        frames,
        out.display(),
        start.elapsed().as_secs_f64()
    );
    Ok(())
}
