//! Renders the ground-truth detection set of `tests/detect_truth.rs`: a deterministic sweep of
//! marker views (fixed seeds) as PNG files plus `truth.json`, which OpenCV
//! (`tests/opencv/xc_renders.py`) and overcam both detect.
//!
//! ```text
//! cargo run --release -p overcam-tools --bin render_views -- --out target/renders
//! cargo run --release -p overcam-tools --bin render_views -- --empty 200 --out target/renders/empty
//! ```
//!
//! The sweep: [`MARKER_IMAGES`] images with 1 to 3 markers each (black square 20-300 px
//! across, tilt 0-70°, any tilt axis and roll, anywhere in the image), dictionaries
//! 4x4_50, 5x5_100, 6x6_250, apriltag_36h11 and aruco_original, cameras 640x480, 800x600 and
//! 1920x1080 with and without strong barrel distortion (k1 = −0.3, k2 = 0.1), noise σ 0-8 grey
//! levels, blur σ 0-1.5 px, random lighting gradients and vignetting, five background
//! textures; then [`EMPTY_IMAGES`] images without markers (clutter, wood, value noise,
//! checker) for false positives.
//!
//! `--empty N` renders only N further marker-free views, of busy clutter (the texture whose
//! dark frames can read as codes), with indices (seeds) after the main set's, so the main set
//! is unchanged: `tests/detect_truth.rs` searches them with every dictionary for false
//! positives.
//!
//! `truth.json` holds, per image: file name, width, height, dictionary (overcam's name and
//! OpenCV's constant), distortion flag, noise and blur σ, background texture, and per marker
//! its id, the true outer corners of the black square (pixels, OpenCV's order), whether it is
//! fully visible at least [`MARGIN_PX`] inside the image (`expected`), its tilt (degrees) and
//! its mean side (pixels).

use image::codecs::png::{CompressionType, FilterType, PngEncoder};
use nalgebra::{Point2, Vector2};
use overcam::aruco::Dictionary;
use overcam::camera::{CameraModel, Distortion, ImageSize, Intrinsics};
use overcam_sim::{
    Background, Lighting, MarkerTruth, PlacedMarker, Renderer, Scene, SimRng, Texture, View,
};
use serde_json::{json, Value};
use std::path::PathBuf;
use std::time::Instant;

/// Images with markers.
const MARKER_IMAGES: usize = 520;
/// Images without markers.
const EMPTY_IMAGES: usize = 55;
/// A marker counts as expected when all its corners are this far inside the pixel centres
/// (OpenCV's `minDistanceToBorder` is 3 px; 2 px more for the refinement window).
const MARGIN_PX: f64 = 5.0;
/// Supersampling factor of every renderer.
const SUPERSAMPLING: u32 = 2;
/// Side of every marker's black square, metres (the distance sets the pixel size).
const SIDE_M: f64 = 0.1;
/// Dictionaries, cycled per image.
const DICTIONARIES: [&str; 5] = [
    "4x4_50",
    "5x5_100",
    "6x6_250",
    "apriltag_36h11",
    "aruco_original",
];
/// Noise levels (grey levels), drawn per image.
const NOISE_LEVELS: [f64; 7] = [0.0, 0.0, 0.0, 1.0, 2.0, 4.0, 8.0];

/// One camera of the sweep: size, focal length (pixels), distortion on or off.
struct Cam {
    renderer: Renderer,
    f: f64,
    distorted: bool,
}

fn camera(width: u32, height: u32, f: f64, distorted: bool) -> anyhow::Result<Cam> {
    let k = Intrinsics::new(
        f,
        f,
        f64::from(width) / 2.0 - 0.5,
        f64::from(height) / 2.0 - 0.5,
        0.0,
    )?;
    let d = if distorted {
        Distortion::from_coeffs(&[-0.3, 0.1, 0.0, 0.0])?
    } else {
        Distortion::from_coeffs(&[0.0, 0.0, 0.0, 0.0])?
    };
    let model = CameraModel::new(k, d)?;
    Ok(Cam {
        renderer: Renderer::new(model, ImageSize::new(width, height)?, SUPERSAMPLING)?,
        f,
        distorted,
    })
}

fn texture(rng: &mut SimRng, kind: usize, busy: bool) -> (&'static str, Texture) {
    let seed = rng.next_u64();
    match kind {
        0 => ("uniform", Texture::uniform(rng.range(0.4, 0.9))),
        1 => (
            "noise",
            Texture::ValueNoise {
                feature_m: rng.range(0.05, 0.5),
                octaves: 5,
                mean: rng.range(0.4, 0.7),
                amplitude: if busy { 0.45 } else { 0.25 },
                seed,
            },
        ),
        2 => (
            "wood",
            Texture::Wood {
                ring_m: rng.range(0.01, 0.05),
                warp: 1.2,
                dark: if busy { 0.2 } else { 0.4 },
                light: 0.8,
                seed,
            },
        ),
        3 => (
            "checker",
            Texture::Checker {
                cell_m: rng.range(0.02, 0.15),
                dark: rng.range(0.05, 0.3),
                light: rng.range(0.7, 0.95),
            },
        ),
        _ => (
            "clutter",
            Texture::Clutter {
                extent_m: 2.5,
                count: if busy { 3000 } else { 800 },
                max_size_m: rng.range(0.05, 0.25),
                base: rng.range(0.7, 0.9),
                seed,
            },
        ),
    }
}

fn lighting(rng: &mut SimRng) -> Lighting {
    Lighting {
        black_level: rng.range(5.0, 50.0),
        white_level: rng.range(170.0, 250.0),
        gradient: Vector2::new(rng.range(-0.3, 0.3), rng.range(-0.3, 0.3)),
        vignetting: rng.range(0.0, 0.35),
    }
}

/// Axis-aligned bound of a marker's drawn area (black square plus quiet zone), pixels.
fn bound(t: &MarkerTruth) -> Option<[f64; 4]> {
    let c = t.corners?;
    let centre = t.centre?;
    // The quiet zone adds one cell of 4 to 8 cells: grow the square by 30 % about its centre.
    let grow = |p: Point2<f64>| centre + (p - centre) * 1.3;
    let pts = c.map(grow);
    let xs = pts.iter().map(|p| p.x);
    let ys = pts.iter().map(|p| p.y);
    Some([
        xs.clone().fold(f64::INFINITY, f64::min),
        ys.clone().fold(f64::INFINITY, f64::min),
        xs.fold(f64::NEG_INFINITY, f64::max),
        ys.fold(f64::NEG_INFINITY, f64::max),
    ])
}

fn overlaps(a: &[f64; 4], b: &[f64; 4]) -> bool {
    a[0] < b[2] && b[0] < a[2] && a[1] < b[3] && b[1] < a[3]
}

fn mean_side_px(c: &[Point2<f64>; 4]) -> f64 {
    (0..4).map(|i| (c[(i + 1) % 4] - c[i]).norm()).sum::<f64>() / 4.0
}

fn main() -> anyhow::Result<()> {
    let mut out = PathBuf::from("target/renders");
    let mut extra_empty: Option<usize> = None;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--out" => {
                out = PathBuf::from(
                    args.next()
                        .ok_or_else(|| anyhow::anyhow!("--out needs a path"))?,
                )
            }
            "--empty" => {
                let n = args
                    .next()
                    .ok_or_else(|| anyhow::anyhow!("--empty needs a count"))?;
                extra_empty = Some(n.parse()?);
            }
            other => anyhow::bail!("unknown argument {other} (usage: [--empty N] --out DIR)"),
        }
    }
    std::fs::create_dir_all(&out)?;
    let t0 = Instant::now();
    // Mostly VGA (3 in 4), some SVGA, 1080p every 100th image.
    let cams = [
        camera(640, 480, 560.0, false)?,
        camera(640, 480, 560.0, true)?,
        camera(800, 600, 700.0, false)?,
        camera(800, 600, 700.0, true)?,
        camera(1920, 1080, 1400.0, false)?,
        camera(1920, 1080, 1400.0, true)?,
    ];
    let mut images: Vec<Value> = Vec::new();
    let main_set = MARKER_IMAGES + EMPTY_IMAGES;
    let indices = match extra_empty {
        Some(n) => main_set..main_set + n,
        None => 0..main_set,
    };
    for index in indices {
        let empty = index >= MARKER_IMAGES;
        let mut rng = SimRng::stream(0x0ce1_7a3e, index as u64);
        let cam_index = if index % 100 == 17 {
            4 + index / 100 % 2
        } else if index % 4 == 3 {
            2 + index / 4 % 2
        } else {
            index % 2
        };
        let cam = &cams[cam_index];
        let size = cam.renderer.size();
        let (w, h) = (f64::from(size.width), f64::from(size.height));
        let f = cam.f;
        let dict_name = DICTIONARIES[index % DICTIONARIES.len()];
        let dict = Dictionary::predefined(dict_name)?;

        let mut markers: Vec<PlacedMarker> = Vec::new();
        let mut tilts: Vec<f64> = Vec::new();
        let mut bounds: Vec<[f64; 4]> = Vec::new();
        if !empty {
            let wanted = 1 + (rng.next_u64() % 3) as usize;
            let mut tries = 0;
            while markers.len() < wanted && tries < 40 {
                tries += 1;
                // Log-uniform side 20-300 px (at tilt 0, image centre).
                let side_px = (20f64.ln() + rng.uniform() * (300f64 / 20.0).ln()).exp();
                let tilt = rng.range(0.0, 70.0);
                let axis = rng.range(0.0, 360.0);
                let roll = rng.range(-180.0, 180.0);
                let half = side_px * 0.75;
                let px = Point2::new(
                    rng.range(half.min(w / 2.0), (w - half).max(w / 2.0)),
                    rng.range(half.min(h / 2.0), (h - half).max(h / 2.0)),
                );
                let view = View::facing(f * SIDE_M / side_px, px)
                    .tilted(tilt, axis)
                    .rolled(roll);
                let Ok(pose) = view.pose(cam.renderer.camera()) else {
                    continue;
                };
                let id = (rng.next_u64() % dict.len() as u64) as usize;
                if markers.iter().any(|m| m.id == id) {
                    continue;
                }
                let marker = PlacedMarker::new(dict, id, SIDE_M, pose)?;
                let probe = Scene::new(Background::uniform(0.5), vec![marker.clone()]);
                let truth = cam.renderer.truth(&probe)?;
                let Some(b) = bound(&truth[0]) else {
                    continue;
                };
                if !truth[0].visible() || bounds.iter().any(|o| overlaps(o, &b)) {
                    continue;
                }
                bounds.push(b);
                tilts.push(tilt);
                markers.push(marker);
            }
        }
        let kind = if index >= main_set {
            4
        } else if empty {
            1 + index % 4
        } else {
            (rng.next_u64() % 5) as usize
        };
        let (texture_name, tex) = texture(&mut rng, kind, empty);
        let mut scene = Scene::new(
            Background::fronto_parallel(tex, rng.range(1.0, 4.0)),
            markers,
        );
        scene.lighting = lighting(&mut rng);
        scene.noise_sigma = NOISE_LEVELS[(rng.next_u64() % NOISE_LEVELS.len() as u64) as usize];
        scene.blur_sigma_px = if rng.uniform() < 0.3 {
            0.0
        } else {
            rng.range(0.3, 1.5)
        };
        scene.seed = rng.next_u64();
        let rendered = cam.renderer.render(&scene)?;
        let file = format!("view_{index:04}.png");
        // Adaptive filtering: lighting gradients compress far better than with the default.
        let encoder = PngEncoder::new_with_quality(
            std::io::BufWriter::new(std::fs::File::create(out.join(&file))?),
            CompressionType::Default,
            FilterType::Adaptive,
        );
        rendered.image.write_with_encoder(encoder)?;

        let marker_json: Vec<Value> = rendered
            .truth
            .iter()
            .zip(&tilts)
            .map(|(t, tilt)| {
                let corners = t.corners.unwrap_or([Point2::origin(); 4]);
                json!({
                    "id": t.id,
                    "corners": corners.iter().map(|p| [p.x, p.y]).collect::<Vec<_>>(),
                    "visible": t.visible(),
                    "expected": t.visible_with_margin(size, MARGIN_PX),
                    "tilt_deg": tilt,
                    "side_px": mean_side_px(&corners),
                })
            })
            .collect();
        images.push(json!({
            "file": file,
            "width": size.width,
            "height": size.height,
            "dictionary": dict_name,
            "opencv_dictionary": dict.label(),
            "distorted": cam.distorted,
            "noise_sigma": scene.noise_sigma,
            "blur_sigma_px": scene.blur_sigma_px,
            "background": texture_name,
            "markers": marker_json,
        }));
    }
    let n_markers: usize = images
        .iter()
        .map(|i| i["markers"].as_array().map_or(0, Vec::len))
        .sum();
    std::fs::write(
        out.join("truth.json"),
        serde_json::to_string_pretty(&json!({
            "supersampling": SUPERSAMPLING,
            "margin_px": MARGIN_PX,
            "images": images,
        }))?,
    )?;
    println!(
        "render_views: {} images ({} without markers), {} markers, {:.1} s, wrote {}",
        images.len(),
        images.len()
            - images
                .iter()
                .filter(|i| i["markers"].as_array().is_some_and(|m| !m.is_empty()))
                .count(),
        n_markers,
        t0.elapsed().as_secs_f64(),
        out.display()
    );
    Ok(())
}
