//! Renders the ground-truth calibration set of `tests/calibrate_truth.rs` and
//! `tests/opencv/xc_calibrate.py`: a known 1920×1080 camera with strong distortion
//! (k1 = −0.38, k2 = 0.18, p1 = 0.001, p2 = −0.0007, k3 = −0.045), a 9×6 chessboard of 40 mm
//! squares, deterministic poses (fixed seed).
//!
//! ```text
//! cargo run --release --example render_chessboards -- --out target/renders/calib
//! cargo run --release --example render_chessboards -- --views 100 --out target/renders/calib100
//! ```
//!
//! `--views N` renders N image views instead of [`IMAGE_VIEWS`] (the 100-view 1080p set of
//! `benches/opencv_calibrate.py`); the corner views and the first image views are the same
//! for every N (one random stream, corner views first).
//!
//! Writes `truth.json`: the camera (K, D, image size), the board (cols, rows, square_m), and
//! per view its true pose (rvec, tvec), its true corners (pixels, OpenCV's order) and
//! - for the [`CORNER_VIEWS`] "corner" views, the true corners plus Gaussian noise of
//!   σ = [`NOISE_PX`] px per coordinate (`noisy_corners`);
//! - for the [`IMAGE_VIEWS`] "image" views, a PNG rendered with the chessboard texture
//!   (supersampled, blurred, grey noise) in `file`, for findChessboardCorners + cornerSubPix.
//!
//! Every view keeps all corners at least [`MARGIN_PX`] inside the image.

use image::codecs::png::{CompressionType, FilterType, PngEncoder};
use nalgebra::Vector3;
use overcam::calib::board_object_points;
use overcam::camera::{project_points, CameraModel, Distortion, ImageSize, Intrinsics};
use overcam::pose::Se3;
use overcam::sim::{Background, Lighting, Renderer, Scene, SimRng, Texture};
use serde_json::json;
use std::path::PathBuf;

/// Views with noisy corners.
const CORNER_VIEWS: usize = 100;
/// Views rendered as images by default.
const IMAGE_VIEWS: usize = 20;
/// Corner noise, pixels per coordinate.
const NOISE_PX: f64 = 0.2;
/// Corners stay this far inside the image (cornerSubPix's 11 px half-window + slack).
const MARGIN_PX: f64 = 40.0;
/// Board.
const COLS: usize = 9;
const ROWS: usize = 6;
const SQUARE_M: f64 = 0.04;

fn camera() -> anyhow::Result<CameraModel> {
    Ok(CameraModel::new(
        Intrinsics::new(1150.0, 1140.0, 967.3, 534.8, 0.0)?,
        Distortion::from_coeffs(&[-0.38, 0.18, 0.001, -0.0007, -0.045])?,
    )?)
}

/// A pose (rvec, tvec) and the board's true corners, pixels.
type Pose = (Vector3<f64>, Vector3<f64>, Vec<nalgebra::Vector2<f64>>);

/// A random pose that keeps the whole board inside the image.
fn pose(rng: &mut SimRng, model: &CameraModel, size: ImageSize) -> anyhow::Result<Pose> {
    let board = board_object_points(COLS, ROWS, SQUARE_M);
    let centre = Vector3::new(
        (COLS - 1) as f64 * SQUARE_M / 2.0,
        (ROWS - 1) as f64 * SQUARE_M / 2.0,
        0.0,
    );
    loop {
        // Tilt up to ~50° about a random in-plane axis, any roll.
        let tilt = rng.range(0.15, 0.9);
        let axis = rng.range(0.0, std::f64::consts::TAU);
        let roll = rng.range(-0.6, 0.6);
        let r_tilt = nalgebra::Rotation3::from_axis_angle(
            &nalgebra::Unit::new_normalize(Vector3::new(axis.cos(), axis.sin(), 0.0)),
            tilt,
        );
        let r_roll = nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), roll);
        let rot = r_tilt * r_roll;
        let depth = rng.range(0.45, 0.95);
        let target = Vector3::new(rng.range(-0.45, 0.45), rng.range(-0.3, 0.3), 1.0) * depth;
        let tvec = target - rot * centre;
        let rvec = rot.scaled_axis();
        let Ok(px) = project_points(model, &rvec, &tvec, &board) else {
            continue;
        };
        let (w, h) = (f64::from(size.width), f64::from(size.height));
        if px.iter().all(|p| {
            p.x > MARGIN_PX
                && p.y > MARGIN_PX
                && p.x < w - 1.0 - MARGIN_PX
                && p.y < h - 1.0 - MARGIN_PX
        }) {
            return Ok((rvec, tvec, px));
        }
    }
}

fn main() -> anyhow::Result<()> {
    let mut out = PathBuf::from("target/renders/calib");
    let mut image_views = IMAGE_VIEWS;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--views" => {
                image_views = args
                    .next()
                    .and_then(|n| n.parse().ok())
                    .filter(|&n| n > 0)
                    .ok_or_else(|| anyhow::anyhow!("--views needs a positive number"))?
            }
            "--out" => {
                out = PathBuf::from(
                    args.next()
                        .ok_or_else(|| anyhow::anyhow!("--out needs a folder"))?,
                )
            }
            other => anyhow::bail!("unknown argument {other}"),
        }
    }
    std::fs::create_dir_all(&out)?;
    let model = camera()?;
    let size = ImageSize::new(1920, 1080)?;
    let renderer = Renderer::new(model, size, 2)?;
    let mut rng = SimRng::new(0xca1b);
    let mut views = Vec::new();
    for i in 0..CORNER_VIEWS + image_views {
        let (rvec, tvec, px) = pose(&mut rng, &model, size)?;
        let mut view = json!({
            "rvec": rvec.as_slice(),
            "tvec": tvec.as_slice(),
            "corners": px.iter().map(|p| [p.x, p.y]).collect::<Vec<_>>(),
        });
        if i < CORNER_VIEWS {
            let noisy: Vec<[f64; 2]> = px
                .iter()
                .map(|p| {
                    [
                        p.x + NOISE_PX * rng.gaussian(),
                        p.y + NOISE_PX * rng.gaussian(),
                    ]
                })
                .collect();
            view["noisy_corners"] = json!(noisy);
        } else {
            let texture = Texture::Chessboard {
                cols: COLS as u32,
                rows: ROWS as u32,
                square_m: SQUARE_M,
                margin_m: SQUARE_M,
                dark: 0.08,
                light: 0.85,
            };
            let mut scene = Scene::new(
                Background {
                    texture,
                    T_cam_plane: Se3::from_rvec_tvec(&rvec, &tvec)?,
                    outside: 0.5,
                },
                Vec::new(),
            );
            scene.lighting = Lighting::room();
            scene.blur_sigma_px = 0.8;
            scene.noise_sigma = 2.0;
            scene.seed = i as u64;
            let rendered = renderer.render(&scene)?;
            let name = format!("board_{i:03}.png");
            let file = std::fs::File::create(out.join(&name))?;
            let encoder = PngEncoder::new_with_quality(
                std::io::BufWriter::new(file),
                CompressionType::Fast,
                FilterType::Adaptive,
            );
            rendered.image.write_with_encoder(encoder)?;
            view["file"] = json!(name);
        }
        views.push(view);
    }
    let k = model.intrinsics;
    let truth = json!({
        "image_size": [size.width, size.height],
        "camera_matrix": [[k.fx, 0.0, k.cx], [0.0, k.fy, k.cy], [0.0, 0.0, 1.0]],
        "dist_coeffs": model.distortion.coeffs(),
        "board": {"cols": COLS, "rows": ROWS, "square_m": SQUARE_M},
        "noise_px": NOISE_PX,
        "views": views,
    });
    std::fs::write(out.join("truth.json"), serde_json::to_string(&truth)?)?;
    eprintln!(
        "render_chessboards: {} corner views and {} images in {}",
        CORNER_VIEWS,
        image_views,
        out.display()
    );
    Ok(())
}
