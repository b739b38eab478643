//! Undistortion of a 1920x1080 frame: building the map and remapping grey and colour images,
//! in a rayon pool of one thread and in the default pool (all cores).
//!
//! The camera is the shared webcam calibration (`kerbaljeb-webcam-aruco-4x4/meta/camera.yaml`,
//! 5 coefficients, strong barrel distortion) with newK = K; the image is synthetic (remap
//! speed does not depend on the content), so the bench needs no data files.
//! `benches/opencv_undistort.py` compares the same operations with OpenCV.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use image::{GrayImage, RgbImage};
use overcam::camera::{
    CameraModel, Distortion, FixedPointMap, ImageSize, Intrinsics, UndistortMap, Undistorter,
};
use std::hint::black_box;

// The values as the calibration file writes them.
#[allow(clippy::excessive_precision)]
fn camera() -> CameraModel {
    CameraModel::new(
        Intrinsics::new(
            1358.6135773923263,
            1345.1450913247304,
            974.28346450029835,
            587.12559509506332,
            0.0,
        )
        .expect("intrinsics"),
        Distortion::from_coeffs(&[
            -0.34193187556196247,
            0.12012323381126476,
            -0.0010301652345876711,
            -0.00039851262738623146,
            -0.024117646630521856,
        ])
        .expect("distortion"),
    )
    .expect("camera")
}

fn images(size: ImageSize) -> (GrayImage, RgbImage) {
    let rgb = RgbImage::from_fn(size.width, size.height, |x, y| {
        let h = x.wrapping_mul(2654435761) ^ y.wrapping_mul(40503);
        image::Rgb([(h >> 3) as u8, (x ^ y) as u8, (x / 7 + y / 5) as u8])
    });
    let gray = image::DynamicImage::ImageRgb8(rgb.clone()).to_luma8();
    (gray, rgb)
}

fn bench(c: &mut Criterion) {
    let model = camera();
    let size = ImageSize::new(1920, 1080).expect("size");
    let k = model.intrinsics;
    let (gray, rgb) = images(size);
    let und = Undistorter::new(&model, size, &k).expect("undistorter");
    let mut g = c.benchmark_group("undistort_1920x1080");
    g.throughput(Throughput::Elements(size.area() as u64));
    g.sample_size(20);
    let all = rayon::current_num_threads();
    for threads in [1, all] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("pool");
        let id = |name: &str| BenchmarkId::new(name, format!("{threads}_threads"));
        g.bench_function(id("map_float"), |b| {
            pool.install(|| b.iter(|| UndistortMap::new(&model, size, &k, None).map(black_box)))
        });
        g.bench_function(id("map_fixed"), |b| {
            pool.install(|| b.iter(|| FixedPointMap::new(&model, size, &k, None).map(black_box)))
        });
        g.bench_function(id("undistorter_new"), |b| {
            pool.install(|| b.iter(|| Undistorter::new(&model, size, &k).map(black_box)))
        });
        let mut g_out = GrayImage::new(size.width, size.height);
        g.bench_function(id("remap_gray"), |b| {
            pool.install(|| b.iter(|| und.undistort_gray_into(black_box(&gray), &mut g_out)))
        });
        let mut c_out = RgbImage::new(size.width, size.height);
        g.bench_function(id("remap_rgb"), |b| {
            pool.install(|| b.iter(|| und.undistort_rgb_into(black_box(&rgb), &mut c_out)))
        });
        if threads == all {
            break;
        }
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
