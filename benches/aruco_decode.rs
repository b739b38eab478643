//! Decoding stage of the ArUco detector: one candidate (perspective removal, Otsu, cells,
//! identification) for several dictionaries, and cornerSubPix on one marker.

use criterion::{criterion_group, criterion_main, Criterion};
use image::GrayImage;
use nalgebra::Point2;
use overcam::aruco::bits::{decode_candidate, BitsScratch};
use overcam::aruco::refine::refine_subpix;
use overcam::aruco::{marker_image, DetectorParameters, Dictionary};
use overcam::calib::SubpixCriteria;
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

criterion_group!(benches, bench);
criterion_main!(benches);
