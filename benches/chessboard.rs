//! Criterion benchmark of `find_chessboard` on synthetic frames: a 9x6 board at 640x480 and
//! at 1920x1080 (board found), and a uniform 1920x1080 frame (early rejection).

use criterion::{criterion_group, criterion_main, Criterion};
use image::{GrayImage, Luma};
use overcam::calib::{find_chessboard, BoardSize, ChessboardParams};
use std::hint::black_box;

/// A 9x6 board with `sq`-pixel squares at (x0, y0) on a `w`×`h` white frame.
fn board(w: u32, h: u32, sq: f64, x0: f64, y0: f64) -> GrayImage {
    GrayImage::from_fn(w, h, |x, y| {
        let u = (x as f64 - x0) / sq + 1.0;
        let v = (y as f64 - y0) / sq + 1.0;
        let inside = u >= 0.0 && v >= 0.0 && u < 10.0 && v < 7.0;
        let black = inside && (u.floor() as i64 + v.floor() as i64) % 2 == 0;
        Luma([if black { 30 } else { 220 }])
    })
}

fn bench(c: &mut Criterion) {
    let size = BoardSize { cols: 9, rows: 6 };
    let params = ChessboardParams::default();
    let vga = board(640, 480, 40.0, 120.5, 100.5);
    let hd = board(1920, 1080, 100.0, 460.5, 240.5);
    let empty = GrayImage::from_pixel(1920, 1080, Luma([128]));
    c.bench_function("find_chessboard 640x480 board", |b| {
        b.iter(|| find_chessboard(black_box(&vga), size, &params))
    });
    c.bench_function("find_chessboard 1920x1080 board", |b| {
        b.iter(|| find_chessboard(black_box(&hd), size, &params))
    });
    c.bench_function("find_chessboard 1920x1080 uniform", |b| {
        b.iter(|| find_chessboard(black_box(&empty), size, &params))
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
