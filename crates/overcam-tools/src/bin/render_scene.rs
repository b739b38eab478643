//! Renders a demonstration scene and writes it as a PNG, plus a copy with the ground-truth
//! corners drawn in colour (red top-left, then green, blue, yellow clockwise).
//!
//! ```text
//! cargo run --release -p overcam-tools --bin render_scene -- [OUT_DIR] [TEXTURE]
//! ```
//! TEXTURE is one of `uniform`, `noise`, `checker`, `wood`, `clutter` (default `wood`).

use image::{Rgb, RgbImage};
use nalgebra::Point2;
use overcam::aruco::Dictionary;
use overcam::camera::{CameraModel, Distortion, ImageSize, Intrinsics};
use overcam_sim::{Background, Lighting, PlacedMarker, Renderer, Scene, Texture, View};
use std::path::PathBuf;
use std::time::Instant;

fn texture(name: &str) -> anyhow::Result<Texture> {
    Ok(match name {
        "uniform" => Texture::uniform(0.7),
        "noise" => Texture::ValueNoise {
            feature_m: 0.3,
            octaves: 6,
            mean: 0.55,
            amplitude: 0.35,
            seed: 1,
        },
        "checker" => Texture::Checker {
            cell_m: 0.1,
            dark: 0.15,
            light: 0.85,
        },
        "wood" => Texture::Wood {
            ring_m: 0.03,
            warp: 1.2,
            dark: 0.35,
            light: 0.75,
            seed: 2,
        },
        "clutter" => Texture::Clutter {
            extent_m: 3.0,
            count: 2400,
            max_size_m: 0.15,
            base: 0.8,
            seed: 3,
        },
        other => anyhow::bail!("unknown texture {other}"),
    })
}

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let out = PathBuf::from(args.next().unwrap_or_else(|| "target/render_scene".into()));
    let texture_name = args.next().unwrap_or_else(|| "wood".into());
    std::fs::create_dir_all(&out)?;

    let size = ImageSize::new(1280, 720)?;
    let k = Intrinsics::new(800.0, 800.0, 640.0, 360.0, 0.0)?;
    let camera = CameraModel::new(k, Distortion::from_coeffs(&[-0.32, 0.12, 0.0, 0.0, -0.02])?)?;
    let t0 = Instant::now();
    let renderer = Renderer::new(camera, size, 2)?;
    let t_map = t0.elapsed();

    let dict = Dictionary::predefined("4x4_50")?;
    let views = [
        (0, View::facing(1.0, Point2::new(640.0, 360.0))),
        (
            1,
            View::facing(1.2, Point2::new(250.0, 180.0)).tilted(40.0, 0.0),
        ),
        (
            2,
            View::facing(1.1, Point2::new(1030.0, 200.0))
                .tilted(60.0, 90.0)
                .rolled(25.0),
        ),
        (
            3,
            View::facing(0.9, Point2::new(220.0, 560.0)).rolled(-30.0),
        ),
        (
            4,
            View::facing(1.3, Point2::new(1080.0, 560.0)).tilted(70.0, 45.0),
        ),
        (5, View::facing(1.0, Point2::new(1250.0, 360.0))),
    ];
    let mut markers = Vec::new();
    for (id, view) in views {
        markers.push(PlacedMarker::new(dict, id, 0.12, view.pose(&camera)?)?);
    }
    let mut scene = Scene::new(
        Background::fronto_parallel(texture(&texture_name)?, 1.6),
        markers,
    );
    scene.lighting = Lighting::room();
    scene.blur_sigma_px = 0.6;
    scene.noise_sigma = 2.0;
    scene.seed = 42;

    let t1 = Instant::now();
    let rendered = renderer.render(&scene)?;
    let t_render = t1.elapsed();
    let plain = out.join(format!("scene_{texture_name}.png"));
    rendered.image.save(&plain)?;

    let mut rgb: RgbImage = image::DynamicImage::ImageLuma8(rendered.image.clone()).to_rgb8();
    let colours = [
        Rgb([255, 0, 0]),
        Rgb([0, 255, 0]),
        Rgb([0, 80, 255]),
        Rgb([255, 255, 0]),
    ];
    for t in &rendered.truth {
        println!(
            "marker {}: {:?}, corners {:?}",
            t.id, t.visibility, t.corners
        );
        if let Some(corners) = t.corners {
            for (c, colour) in corners.iter().zip(colours) {
                for dy in -2i64..=2 {
                    for dx in -2i64..=2 {
                        let (x, y) = (c.x.round() as i64 + dx, c.y.round() as i64 + dy);
                        if x >= 0
                            && y >= 0
                            && x < i64::from(rgb.width())
                            && y < i64::from(rgb.height())
                        {
                            rgb.put_pixel(x as u32, y as u32, colour);
                        }
                    }
                }
            }
        }
    }
    let marked = out.join(format!("scene_{texture_name}_truth.png"));
    rgb.save(&marked)?;
    println!(
        "ray map {:.1} ms, render {:.1} ms; wrote {} and {}",
        t_map.as_secs_f64() * 1e3,
        t_render.as_secs_f64() * 1e3,
        plain.display(),
        marked.display()
    );
    Ok(())
}
