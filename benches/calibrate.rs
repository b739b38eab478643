//! Planar calibration (Zhang start + global LM, flags 0) from fixed corners:
//! - `calibrate_100_views_1080p`: the 100 noisy views of `crates/overcam-tools/src/bin/render_chessboards.rs`
//!   as OpenCV got them (fixture `target/opencv/calibrate/synthetic_corners.json`, whose
//!   `opencv.seconds` is `cv2.calibrateCameraExtended`'s time on the same corners); when the
//!   fixture is missing, 100 views generated here with the same camera;
//! - `calibrate_13_views_vga`: the 13 views of opencv-samples-left (OpenCV's corners), when
//!   the fixture exists;
//! - `fisheye_<set>`: the fisheye model on each shared fisheye set (OpenCV's corners,
//!   fixture `target/opencv/fisheye_calib/<set>.json`, whose `opencv.baseline.seconds` is
//!   `cv2.fisheye.calibrate`'s time, RECOMPUTE_EXTRINSIC | FIX_SKEW, on the same corners).
//!
//! rayon uses every core (views are accumulated in parallel).

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::{Vector2, Vector3};
use overcam::calib::{board_object_points, calibrate, CalibrationOptions, View};
use overcam::camera::{project_points, CameraModel, Distortion, ImageSize, Intrinsics, LensModel};
use overcam_sim::SimRng;
use std::hint::black_box;
use std::path::PathBuf;

fn fixture(name: &str) -> Option<serde_json::Value> {
    fixture_in("calibrate", name)
}

fn fixture_in(area: &str, name: &str) -> Option<serde_json::Value> {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("target/opencv")
        .join(area)
        .join(name);
    serde_json::from_str(&std::fs::read_to_string(p).ok()?).ok()
}

fn views_of(f: &serde_json::Value) -> (Vec<View>, ImageSize) {
    let b = &f["board"];
    let square = b["square"]
        .as_f64()
        .or_else(|| b["square_m"].as_f64())
        .unwrap_or(1.0);
    let object = board_object_points(
        b["cols"].as_u64().unwrap_or(9) as usize,
        b["rows"].as_u64().unwrap_or(6) as usize,
        square,
    );
    let views = f["views"]
        .as_array()
        .into_iter()
        .flatten()
        .map(|v| View {
            object_points: object.clone(),
            image_points: v["corners"]
                .as_array()
                .into_iter()
                .flatten()
                .map(|p| Vector2::new(p[0].as_f64().unwrap_or(0.0), p[1].as_f64().unwrap_or(0.0)))
                .collect(),
        })
        .collect();
    let s = &f["image_size"];
    let size = ImageSize::new(
        s[0].as_u64().unwrap_or(0) as u32,
        s[1].as_u64().unwrap_or(0) as u32,
    )
    .expect("image size");
    (views, size)
}

/// 100 views of a 9x6 board seen by the render example's camera, σ = 0.2 px noise.
fn generated() -> (Vec<View>, ImageSize) {
    let model = CameraModel::new(
        Intrinsics::new(1150.0, 1140.0, 967.3, 534.8, 0.0).unwrap(),
        Distortion::from_coeffs(&[-0.38, 0.18, 0.001, -0.0007, -0.045]).unwrap(),
    )
    .unwrap();
    let board = board_object_points(9, 6, 0.04);
    let mut rng = SimRng::new(7);
    let mut views = Vec::new();
    while views.len() < 100 {
        let rvec = Vector3::new(
            rng.range(-0.6, 0.6),
            rng.range(-0.6, 0.6),
            rng.range(-0.5, 0.5),
        );
        let tvec = Vector3::new(
            rng.range(-0.3, 0.1),
            rng.range(-0.2, 0.0),
            rng.range(0.5, 0.9),
        );
        let Ok(px) = project_points(&model, &rvec, &tvec, &board) else {
            continue;
        };
        if px
            .iter()
            .all(|p| p.x > 40.0 && p.y > 40.0 && p.x < 1880.0 && p.y < 1040.0)
        {
            views.push(View {
                object_points: board.clone(),
                image_points: px
                    .iter()
                    .map(|p| p + 0.2 * Vector2::new(rng.gaussian(), rng.gaussian()))
                    .collect(),
            });
        }
    }
    (views, ImageSize::new(1920, 1080).unwrap())
}

fn bench(c: &mut Criterion) {
    let options = CalibrationOptions::default();
    let (views, size) = match fixture("synthetic_corners.json") {
        Some(f) => {
            println!(
                "OpenCV calibrateCameraExtended on the same 100 views: {:.1} ms (fixture)",
                f["opencv"]["seconds"].as_f64().unwrap_or(f64::NAN) * 1e3
            );
            views_of(&f)
        }
        None => generated(),
    };
    let mut group = c.benchmark_group("calibrate");
    group.sample_size(10);
    group.bench_function("calibrate_100_views_1080p", |b| {
        b.iter(|| calibrate(black_box(&views), size, &options).expect("calibrates"))
    });
    if let Some(f) = fixture("opencv-samples-left.json") {
        println!(
            "OpenCV calibrateCameraExtended on opencv-samples-left: {:.1} ms (fixture)",
            f["opencv"]["default"]["seconds"]
                .as_f64()
                .unwrap_or(f64::NAN)
                * 1e3
        );
        let (views, size) = views_of(&f);
        group.bench_function("calibrate_13_views_vga", |b| {
            b.iter(|| calibrate(black_box(&views), size, &options).expect("calibrates"))
        });
    }
    let fisheye = CalibrationOptions {
        lens: LensModel::Fisheye,
        ..CalibrationOptions::default()
    };
    let sets = fixture_in("fisheye_calib", "sets.json");
    for set in sets.iter().flat_map(|s| s.as_array().into_iter().flatten()) {
        let Some(name) = set.as_str() else { continue };
        let Some(f) = fixture_in("fisheye_calib", &format!("{name}.json")) else {
            continue;
        };
        let o = &f["opencv"]["baseline"];
        match o["seconds"].as_f64() {
            Some(s) => println!(
                "cv2.fisheye.calibrate on {name}: {:.1} ms (fixture)",
                s * 1e3
            ),
            None => println!("cv2.fisheye.calibrate on {name}: failed ({})", o["error"]),
        }
        let (views, size) = views_of(&f);
        group.bench_function(format!("fisheye_{name}"), |b| {
            b.iter(|| calibrate(black_box(&views), size, &fisheye).expect("calibrates"))
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
