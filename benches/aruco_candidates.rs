//! Detector stage 1 at 1080p: adaptive threshold per window size and the whole
//! `find_candidates`, on one thread and on all threads (and contour following on the window-13
//! threshold image, which is single-threaded).
//!
//! The image is `kerbaljeb-webcam-aruco-4x4/aruco_med.jpg` from `OVERCAM_DATA` (default
//! `../shared/data`); without it a synthetic 1920×1080 image with a few black squares is used.
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use image::GrayImage;
use overcam::aruco::{gray_from_rgb, DetectorParameters};
use overcam::imgproc::{
    adaptive_threshold_mean_inv_with, for_each_contour, ContourScratch, ThresholdScratch,
};
use overcam::parity::{find_candidates, CandidateScratch};
use std::path::PathBuf;

/// Windows OpenCV's default detector runs.
const WINDOWS: [u32; 3] = [3, 13, 23];

fn image_1080p() -> (GrayImage, &'static str) {
    let dir = std::env::var_os("OVERCAM_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/data"));
    let path = dir.join("kerbaljeb-webcam-aruco-4x4/aruco_med.jpg");
    if let Ok(img) = image::open(&path) {
        return (gray_from_rgb(&img.into_rgb8()), "photo");
    }
    let mut img = GrayImage::from_pixel(1920, 1080, image::Luma([200]));
    for (i, &(x0, y0, side)) in [(100u32, 100u32, 300u32), (700, 300, 150), (1300, 600, 80)]
        .iter()
        .enumerate()
    {
        let cell = side / 6;
        for y in y0..y0 + side {
            for x in x0..x0 + side {
                let inner =
                    x >= x0 + cell && x < x0 + 5 * cell && y >= y0 + cell && y < y0 + 5 * cell;
                let white =
                    inner && ((x - x0) / cell + (y - y0) / cell + i as u32).is_multiple_of(2);
                img.put_pixel(x, y, image::Luma([if white { 230 } else { 25 }]));
            }
        }
    }
    (img, "synthetic")
}

fn pools() -> Vec<(String, rayon::ThreadPool)> {
    let all = std::thread::available_parallelism().map_or(1, |n| n.get());
    let mut v = vec![1];
    if all > 1 {
        v.push(all);
    }
    v.into_iter()
        .filter_map(|n| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(n)
                .build()
                .ok()?;
            Some((format!("{n}t"), pool))
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let (gray, source) = image_1080p();
    let params = DetectorParameters::default();
    let mut group = c.benchmark_group(format!(
        "aruco_candidates_{source}_{}x{}",
        gray.width(),
        gray.height()
    ));
    group.sample_size(20);
    for (threads, pool) in pools() {
        for win in WINDOWS {
            let mut dst = GrayImage::new(0, 0);
            let mut scratch = ThresholdScratch::new();
            group.bench_function(
                BenchmarkId::new(format!("threshold_win{win}"), &threads),
                |b| {
                    pool.install(|| {
                        b.iter(|| {
                            adaptive_threshold_mean_inv_with(
                                &gray,
                                win,
                                7.0,
                                &mut dst,
                                &mut scratch,
                            )
                        })
                    })
                },
            );
        }
        let mut binary = GrayImage::new(0, 0);
        adaptive_threshold_mean_inv_with(&gray, 13, 7.0, &mut binary, &mut ThresholdScratch::new());
        let mut contours = ContourScratch::new();
        group.bench_function(BenchmarkId::new("contours_win13", &threads), |b| {
            b.iter(|| {
                let mut n = 0usize;
                for_each_contour(&binary, &mut contours, |c| n += c.len());
                n
            })
        });
        let mut scratch = CandidateScratch::new();
        group.bench_function(BenchmarkId::new("find_candidates", &threads), |b| {
            pool.install(|| b.iter(|| find_candidates(&gray, 4, &params, &mut scratch)))
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
