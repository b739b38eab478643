//! Single-thread marker-pose timing for `benches/opencv_pose.py`: prints one JSON object with
//! poses per second and microseconds per pose of `solve_square` (parity and accurate
//! undistortion) and of parity + LM refinement of both solutions.
//!
//! Usage: `cargo run --release --example bench_pose [-- SECONDS_PER_METHOD]`.

use nalgebra::{Vector2, Vector3};
use overcam::camera::{project_points, CameraModel, Distortion, Intrinsics, UndistortMode};
use overcam::pose::{marker_object_points, refine_pair, solve_square, RefineCriteria};
use std::hint::black_box;
use std::time::Instant;

/// The camera `benches/opencv_pose.py` uses (a 1080p webcam with k1 = −0.30).
fn camera() -> CameraModel {
    CameraModel::new(
        Intrinsics::new(1400.0, 1395.0, 962.0, 541.0, 0.0).expect("valid intrinsics"),
        Distortion::from_coeffs(&[-0.30, 0.11, 0.0008, -0.0005, -0.02]).expect("valid distortion"),
    )
    .expect("valid camera")
}

/// 1000 markers (side 10 cm) at 0.5-2.5 m, tilted up to 50°, spread over the image.
fn markers(model: &CameraModel) -> Vec<Vec<Vector2<f64>>> {
    let obj = marker_object_points(0.1).expect("positive side");
    let mut out = Vec::new();
    let mut k = 0u32;
    while out.len() < 1000 {
        k += 1;
        let f = |a: u32, m: f64| ((k.wrapping_mul(a) % 1000) as f64 / 1000.0) * m;
        let depth = 0.5 + f(7919, 2.0);
        let tvec = Vector3::new(
            (f(104_729, 1.6) - 0.8) * depth,
            (f(1299, 0.9) - 0.45) * depth,
            depth,
        );
        let tilt = f(31, 0.87);
        let rvec = Vector3::new(std::f64::consts::PI + tilt * 0.6, tilt * 0.8, f(17, 0.5));
        if let Ok(px) = project_points(model, &rvec, &tvec, &obj) {
            if px
                .iter()
                .all(|p| p.x > 0.0 && p.x < 1919.0 && p.y > 0.0 && p.y < 1079.0)
            {
                out.push(px);
            }
        }
    }
    out
}

fn time<F: FnMut(&[Vector2<f64>])>(sets: &[Vec<Vector2<f64>>], seconds: f64, mut f: F) -> f64 {
    let start = Instant::now();
    let mut n = 0u64;
    while start.elapsed().as_secs_f64() < seconds {
        for s in sets {
            f(s);
        }
        n += sets.len() as u64;
    }
    n as f64 / start.elapsed().as_secs_f64()
}

fn main() {
    let seconds: f64 = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(1.0);
    let model = camera();
    let sets = markers(&model);
    let obj = marker_object_points(0.1).expect("positive side");
    let crit = RefineCriteria::default();
    let parity = time(&sets, seconds, |c| {
        black_box(solve_square(&model, 0.1, black_box(c), UndistortMode::OpenCvParity).ok());
    });
    let accurate = time(&sets, seconds, |c| {
        black_box(solve_square(&model, 0.1, black_box(c), UndistortMode::accurate()).ok());
    });
    let refined = time(&sets, seconds, |c| {
        if let Ok(p) = solve_square(&model, 0.1, black_box(c), UndistortMode::OpenCvParity) {
            black_box(refine_pair(&model, &obj, c, &p, &crit).ok());
        }
    });
    let entry = |name: &str, rate: f64| {
        format!(
            "\"{name}\": {{\"poses_per_s\": {rate:.1}, \"us_per_pose\": {:.4}}}",
            1e6 / rate
        )
    };
    println!(
        "{{{}, {}, {}, \"markers\": {}}}",
        entry("square_parity", parity),
        entry("square_accurate", accurate),
        entry("square_parity_refined", refined),
        sets.len()
    );
}
