//! Renders the ground-truth calibration set of `tests/calibrate_truth.rs` and
//! `tests/opencv/xc_calibrate.py`: a known 1920×1080 camera with strong distortion
//! (k1 = −0.38, k2 = 0.18, p1 = 0.001, p2 = −0.0007, k3 = −0.045), a 9×6 chessboard of 40 mm
//! squares, deterministic poses (fixed seed).
//!
//! ```text
//! cargo run --release -p overcam-tools --bin render_chessboards -- --out target/renders/calib
//! cargo run --release -p overcam-tools --bin render_chessboards -- --views 100 --out target/renders/calib100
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
//!
//! # Fisheye sets
//! ```text
//! cargo run --release -p overcam-tools --bin render_chessboards -- --fisheye --out target/renders/calib-fisheye
//! cargo run --release -p overcam-tools --bin render_chessboards -- --fisheye --lens t265 --views 30 --blur 1.2 --noise 4
//! ```
//!
//! `--fisheye` renders [`FISHEYE_VIEWS`] images (`--views N` for N) of the same 9×6 board
//! through a simulated 190° fisheye ([`overcam_sim::FisheyeLens`]: `--lens wide`, the
//! default, 1280×960, f = 330 px, k = [0.02, −0.01, 0.004, −0.001]; `--lens t265`, 848×800,
//! f = 286, k = [−0.0045, 0.038, −0.036, 0.0061]), black beyond the image circle, boards
//! spread over the field by [`overcam_sim::spread_board_views`] (a quarter of them reaching
//! the edge of the image or of the image circle, tilts up to 60°, corners 8 px inside the
//! image and 3° inside the circle), 3×3 supersampling, room lighting, blur σ `--blur` px
//! (0.8) and grey noise σ `--noise` (2.0); `--dim` renders them in low light (ink 8, paper 70
//! grey levels, 40 % vignetting). Its `truth.json` has `"model": "fisheye"`, the 4 coefficients in
//! `dist_coeffs`, `field_of_view_deg`, and per view the pose, the true corners, the tilt,
//! the angles of the board's centre and outermost corner from the axis, and `reach` (how far
//! towards the edge of the seen area the outermost corner lies, 0..1). No noisy-corner views.

use image::codecs::png::{CompressionType, FilterType, PngEncoder};
use nalgebra::Vector3;
use overcam::calib::board_object_points;
use overcam::camera::{project_points, CameraModel, Distortion, ImageSize, Intrinsics};
use overcam::pose::Se3;
use overcam_sim::{
    chessboard_scene, spread_board_views, Background, BoardPoseOptions, Chessboard, FisheyeLens,
    Lighting, Renderer, Scene, SimRng, Texture,
};
use serde_json::json;
use std::path::PathBuf;

/// Views with noisy corners.
const CORNER_VIEWS: usize = 100;
/// Views rendered as images by default.
const IMAGE_VIEWS: usize = 20;
/// Fisheye views rendered by default.
const FISHEYE_VIEWS: usize = 24;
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

/// Writes a grey image as a fast-compressed PNG.
fn write_png(image: &image::GrayImage, path: &std::path::Path) -> anyhow::Result<()> {
    let file = std::fs::File::create(path)?;
    let encoder = PngEncoder::new_with_quality(
        std::io::BufWriter::new(file),
        CompressionType::Fast,
        FilterType::Adaptive,
    );
    image.write_with_encoder(encoder)?;
    Ok(())
}

/// The fisheye options of the command line.
struct FisheyeArgs {
    lens: FisheyeLens,
    views: usize,
    blur_px: f64,
    noise: f64,
    dim: bool,
}

/// Renders a fisheye calibration set (see the module doc).
fn render_fisheye(out: &std::path::Path, a: &FisheyeArgs) -> anyhow::Result<()> {
    // 3×3: the squares shrink to about 10 px near the image circle, where 2×2's aliasing
    // moves corners by 0.1 px.
    let renderer = a.lens.renderer(3)?;
    let model = *renderer.camera();
    let size = renderer.size();
    let board = Chessboard::new(COLS, ROWS, SQUARE_M)?;
    let mut rng = SimRng::new(0xf15e);
    let poses = spread_board_views(
        &renderer,
        &board,
        a.views,
        &BoardPoseOptions::default(),
        &mut rng,
    )?;
    let mut views = Vec::new();
    for (i, v) in poses.iter().enumerate() {
        let mut scene = chessboard_scene(&board, v);
        scene.lighting = if a.dim {
            Lighting {
                black_level: 8.0,
                white_level: 70.0,
                gradient: nalgebra::Vector2::new(0.3, -0.1),
                vignetting: 0.4,
            }
        } else {
            Lighting::room()
        };
        scene.blur_sigma_px = a.blur_px;
        scene.noise_sigma = a.noise;
        scene.seed = i as u64;
        let rendered = renderer.render(&scene)?;
        let name = format!("fisheye_{i:03}.png");
        write_png(&rendered.image, &out.join(&name))?;
        let (rvec, tvec) = v.T_cam_board.to_rvec_tvec();
        views.push(json!({
            "file": name,
            "rvec": rvec.as_slice(),
            "tvec": tvec.as_slice(),
            "corners": v.corners.iter().map(|p| [p.x, p.y]).collect::<Vec<_>>(),
            "tilt_deg": v.tilt_deg,
            "centre_theta_deg": v.centre_theta_deg,
            "max_theta_deg": v.max_theta_deg,
            "reach": v.reach,
        }));
    }
    let k = model.intrinsics;
    let truth = json!({
        "model": "fisheye",
        "lens": a.lens.name(),
        "image_size": [size.width, size.height],
        "camera_matrix": [[k.fx, 0.0, k.cx], [0.0, k.fy, k.cy], [0.0, 0.0, 1.0]],
        "dist_coeffs": model.distortion.coeffs(),
        "field_of_view_deg": a.lens.field_of_view_deg(),
        "board": {"cols": COLS, "rows": ROWS, "square_m": SQUARE_M},
        "blur_sigma_px": a.blur_px,
        "noise_sigma": a.noise,
        "dim": a.dim,
        "views": views,
    });
    std::fs::write(out.join("truth.json"), serde_json::to_string(&truth)?)?;
    eprintln!(
        "render_chessboards: {} fisheye images ({}, {}x{}) in {}",
        poses.len(),
        a.lens.name(),
        size.width,
        size.height,
        out.display()
    );
    Ok(())
}

/// The next argument parsed as a non-negative finite number.
fn number(args: &mut impl Iterator<Item = String>, flag: &str) -> anyhow::Result<f64> {
    args.next()
        .and_then(|n| n.parse::<f64>().ok())
        .filter(|v| v.is_finite() && *v >= 0.0)
        .ok_or_else(|| anyhow::anyhow!("{flag} needs a non-negative number"))
}

fn main() -> anyhow::Result<()> {
    let mut out = None;
    let mut image_views = None;
    let mut fisheye = false;
    // Fisheye-only options (None: not given).
    let (mut lens, mut blur_px, mut noise, mut dim) = (None, None, None, false);
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--views" => {
                image_views = Some(
                    args.next()
                        .and_then(|n| n.parse().ok())
                        .filter(|&n| n > 0)
                        .ok_or_else(|| anyhow::anyhow!("--views needs a positive number"))?,
                )
            }
            "--out" => {
                out = Some(PathBuf::from(
                    args.next()
                        .ok_or_else(|| anyhow::anyhow!("--out needs a folder"))?,
                ))
            }
            "--fisheye" => fisheye = true,
            "--lens" => {
                lens = Some(match args.next().as_deref() {
                    Some("wide") => FisheyeLens::Wide,
                    Some("t265") => FisheyeLens::T265,
                    _ => anyhow::bail!("--lens needs wide or t265"),
                })
            }
            "--blur" => blur_px = Some(number(&mut args, "--blur")?),
            "--noise" => noise = Some(number(&mut args, "--noise")?),
            "--dim" => dim = true,
            other => anyhow::bail!("unknown argument {other}"),
        }
    }
    if fisheye {
        let out = out.unwrap_or_else(|| PathBuf::from("target/renders/calib-fisheye"));
        std::fs::create_dir_all(&out)?;
        let a = FisheyeArgs {
            lens: lens.unwrap_or(FisheyeLens::Wide),
            views: image_views.unwrap_or(FISHEYE_VIEWS),
            blur_px: blur_px.unwrap_or(0.8),
            noise: noise.unwrap_or(2.0),
            dim,
        };
        return render_fisheye(&out, &a);
    }
    if dim || lens.is_some() || blur_px.is_some() || noise.is_some() {
        anyhow::bail!("--lens, --blur, --noise and --dim apply to --fisheye sets only");
    }
    let out = out.unwrap_or_else(|| PathBuf::from("target/renders/calib"));
    let image_views = image_views.unwrap_or(IMAGE_VIEWS);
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
            write_png(&rendered.image, &out.join(&name))?;
            view["file"] = json!(name);
        }
        views.push(view);
    }
    let k = model.intrinsics;
    let truth = json!({
        "model": "standard",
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
