//! Single-thread marker-pose timing for `benches/opencv_pose.py`: prints one JSON object with
//! poses per second and microseconds per pose of `solve_square` (parity and accurate
//! undistortion) and of parity + LM refinement of both solutions.
//!
//! Usage: `cargo run --release -p overcam-tools --bin bench_pose [-- SECONDS_PER_METHOD]`.

use nalgebra::Vector2;
use overcam::camera::UndistortMode;
use overcam::pose::{marker_object_points, refine_pair, solve_square, RefineCriteria};
use std::hint::black_box;
use std::time::Instant;

use overcam_tools::pose_markers;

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
    let model = pose_markers::camera();
    let sets: Vec<Vec<Vector2<f64>>> = pose_markers::markers(&model)
        .into_iter()
        .map(|m| m.corners)
        .collect();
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
