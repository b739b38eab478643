//! Decoding stage of the ArUco detector: one candidate (perspective removal, Otsu, cells,
//! identification) for several dictionaries, cornerSubPix on one marker, and the full
//! `Detector::detect` on a 1080p photo (`OVERCAM_DATA`, default `../shared/data`; skipped when
//! absent) with 1 thread and with all threads.

use criterion::{criterion_group, criterion_main, Criterion};
use image::GrayImage;
use nalgebra::Point2;
use overcam::aruco::{gray_from_rgb, marker_image, Detector, DetectorParameters, Dictionary};
use overcam::calib::SubpixCriteria;
use overcam::parity::bits::{decode_candidate, BitsScratch};
use overcam::parity::refine::refine_subpix;
use std::hint::black_box;

/// A marker of `side` pixels on white at (40, 40) in a 1920x1080 image.
fn scene(dictionary: &Dictionary, side: u32) -> (GrayImage, [Point2<f32>; 4]) {
    let m = marker_image(dictionary, 3, side, 1).expect("marker image");
    let mut img = GrayImage::from_pixel(1920, 1080, image::Luma([250]));
    image::imageops::overlay(&mut img, &m, 40, 40);
    let (a, b) = (39.5f32, 39.5 + side as f32);
    (
        img,
        [
            Point2::new(a, a),
            Point2::new(b, a),
            Point2::new(b, b),
            Point2::new(a, b),
        ],
    )
}

fn bench(c: &mut Criterion) {
    let params = DetectorParameters::default();
    for name in ["4x4_50", "6x6_250", "apriltag_36h11"] {
        let d = Dictionary::predefined(name).expect("dictionary");
        let (img, corners) = scene(d, 120);
        let mut scratch = BitsScratch::default();
        c.bench_function(&format!("decode_candidate/{name}"), |b| {
            b.iter(|| {
                decode_candidate(
                    black_box(&img),
                    black_box(&corners),
                    d,
                    &params,
                    &mut scratch,
                )
            })
        });
        let mut other = corners;
        other[0].x += 30.0; // not a marker: fails at the border or the dictionary search
        c.bench_function(&format!("decode_candidate_reject/{name}"), |b| {
            b.iter(|| {
                decode_candidate(black_box(&img), black_box(&other), d, &params, &mut scratch)
            })
        });
    }
    let d = Dictionary::predefined("4x4_50").expect("dictionary");
    let (img, corners) = scene(d, 120);
    c.bench_function("refine_subpix/4x4_120px", |b| {
        b.iter(|| {
            let mut q = corners;
            refine_subpix(&img, &mut q, 4, 1, 0.3, 5, SubpixCriteria::default());
            q
        })
    });
}

fn bench_detect(c: &mut Criterion) {
    let data = std::env::var_os("OVERCAM_DATA")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| {
            std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/data")
        });
    let path = data.join("kerbaljeb-webcam-aruco-4x4/three_marker_WIN_20210715_16_19_54_Pro.jpg");
    let Ok(img) = image::open(&path) else {
        eprintln!("skipping detect bench: {} not found", path.display());
        return;
    };
    let gray = gray_from_rgb(&img.to_rgb8());
    let d = Dictionary::predefined("4x4_50")
        .expect("dictionary")
        .clone();
    let mut det = Detector::new(d, DetectorParameters::default()).expect("detector");
    let groups = overcam::parity::find_candidates(
        &gray,
        4,
        &DetectorParameters::default(),
        &mut overcam::parity::CandidateScratch::new(),
    );
    c.bench_function("decode_groups_1080p", |b| {
        b.iter(|| {
            det.decode_groups(black_box(&gray), &groups)
                .expect("decode")
        })
    });
    let all = rayon::current_num_threads();
    for threads in [1, all] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("pool");
        c.bench_function(&format!("detect_1080p/threads_{threads}"), |b| {
            b.iter(|| pool.install(|| det.detect(black_box(&gray)).expect("detect")))
        });
    }
}

criterion_group!(benches, bench, bench_detect);
criterion_main!(benches);
