//! Marker pose, single thread: IPPE square with parity undistortion, with accurate
//! undistortion, and parity followed by LM refinement of both solutions.

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::Vector3;
use overcam::camera::{project_points, CameraModel, Distortion, Intrinsics, UndistortMode};
use overcam::pose::{marker_object_points, refine_pair, solve_square, RefineCriteria};
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let model = CameraModel::new(
        Intrinsics::new(1400.0, 1395.0, 962.0, 541.0, 0.0).unwrap(),
        Distortion::from_coeffs(&[-0.30, 0.11, 0.0008, -0.0005, -0.02]).unwrap(),
    )
    .unwrap();
    let obj = marker_object_points(0.1).unwrap();
    let corners = project_points(
        &model,
        &Vector3::new(3.0, 0.3, 0.2),
        &Vector3::new(0.3, -0.1, 1.4),
        &obj,
    )
    .unwrap();
    let crit = RefineCriteria::default();
    c.bench_function("ippe_square_parity", |b| {
        b.iter(|| {
            solve_square(
                &model,
                0.1,
                black_box(&corners),
                UndistortMode::OpenCvParity,
            )
        })
    });
    c.bench_function("ippe_square_accurate", |b| {
        b.iter(|| solve_square(&model, 0.1, black_box(&corners), UndistortMode::accurate()))
    });
    c.bench_function("ippe_square_parity_refined", |b| {
        b.iter(|| {
            let p = solve_square(
                &model,
                0.1,
                black_box(&corners),
                UndistortMode::OpenCvParity,
            )
            .unwrap();
            refine_pair(&model, &obj, &corners, &p, &crit)
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
