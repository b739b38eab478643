//! Scene renderer timings: building the ray map (once per camera), rendering 1080p scenes
//! with 2×2 supersampling on each background texture, and one frame of the default 1080p
//! arena (floor cached, one moving robot marker: [`Arena::frame`] through
//! `Renderer::render_over`). Set `RAYON_NUM_THREADS` to compare thread counts.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use nalgebra::Point2;
use overcam::aruco::Dictionary;
use overcam::camera::{CameraModel, Distortion, ImageSize, Intrinsics};
use overcam_sim::arena::Arena;
use overcam_sim::{Background, Lighting, PlacedMarker, Renderer, Scene, Texture, View};
use std::hint::black_box;
use std::time::Duration;

fn camera() -> CameraModel {
    let k = Intrinsics::new(1400.0, 1400.0, 960.0, 540.0, 0.0).expect("intrinsics");
    let d = Distortion::from_coeffs(&[-0.3, 0.1, 0.001, -0.001, -0.01]).expect("distortion");
    CameraModel::new(k, d).expect("camera")
}

fn scene(cam: &CameraModel, texture: Texture) -> Scene {
    let dict = Dictionary::predefined("4x4_50").expect("dictionary");
    let markers = (0..12)
        .map(|i| {
            let px = Point2::new(200.0 + 140.0 * f64::from(i), 200.0 + 60.0 * f64::from(i));
            let view = View::facing(1.5, px)
                .tilted(5.0 * f64::from(i), 30.0 * f64::from(i))
                .rolled(11.0 * f64::from(i));
            PlacedMarker::new(dict, i as usize, 0.1, view.pose(cam).expect("pose")).expect("marker")
        })
        .collect();
    let mut s = Scene::new(Background::fronto_parallel(texture, 2.0), markers);
    s.lighting = Lighting::room();
    s.blur_sigma_px = 0.8;
    s.noise_sigma = 2.0;
    s.seed = 1;
    s
}

fn bench_render(c: &mut Criterion) {
    let cam = camera();
    let size = ImageSize::new(1920, 1080).expect("size");
    let mut group = c.benchmark_group("sim_ray_map");
    group.sample_size(10);
    group.throughput(Throughput::Elements(size.area() as u64 * 4));
    group.bench_function("1080p_ss2", |b| {
        b.iter(|| black_box(Renderer::new(cam, size, 2).expect("renderer")))
    });
    group.finish();

    let renderer = Renderer::new(cam, size, 2).expect("renderer");
    let textures = [
        ("uniform", Texture::uniform(0.7)),
        (
            "noise",
            Texture::ValueNoise {
                feature_m: 0.3,
                octaves: 5,
                mean: 0.55,
                amplitude: 0.3,
                seed: 1,
            },
        ),
        (
            "wood",
            Texture::Wood {
                ring_m: 0.03,
                warp: 1.2,
                dark: 0.35,
                light: 0.75,
                seed: 2,
            },
        ),
        (
            "clutter",
            Texture::Clutter {
                extent_m: 3.0,
                count: 3000,
                max_size_m: 0.15,
                base: 0.8,
                seed: 3,
            },
        ),
    ];
    let mut group = c.benchmark_group("sim_render_1080p_ss2");
    group.sample_size(10);
    group.throughput(Throughput::Elements(size.area() as u64));
    for (name, texture) in textures {
        let s = scene(&cam, texture);
        group.bench_with_input(BenchmarkId::from_parameter(name), &s, |b, s| {
            b.iter(|| black_box(renderer.render(s).expect("render")))
        });
    }
    group.finish();
}

/// CPU time of this process (all threads, user + system) from `/proc/self/stat`, in clock
/// ticks of 10 ms; `None` off Linux.
fn process_cpu() -> Option<Duration> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the parenthesised command name; utime and stime are fields 14 and 15.
    let rest = stat.rsplit_once(')')?.1;
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let ticks: u64 = fields.get(11)?.parse::<u64>().ok()? + fields.get(12)?.parse::<u64>().ok()?;
    Some(Duration::from_millis(ticks * 10))
}

fn bench_arena(c: &mut Criterion) {
    let arena = Arena::default_1080p().expect("arena");
    let mut group = c.benchmark_group("sim_arena_1080p_ss2");
    group.sample_size(20);
    let mut index = 0u64;
    group.bench_function("frame", |b| {
        b.iter(|| {
            index = (index + 7) % 1200;
            black_box(arena.frame(index).expect("frame"))
        })
    });
    // The same frames timed in CPU time (all threads): steadier than wall time on a loaded
    // machine; with one thread it is the wall time on a free core.
    if process_cpu().is_some() {
        group.bench_function("frame_cpu_time", |b| {
            b.iter_custom(|iters| {
                let start = process_cpu().unwrap_or_default();
                for _ in 0..iters {
                    index = (index + 7) % 1200;
                    black_box(arena.frame(index).expect("frame"));
                }
                process_cpu().unwrap_or_default().saturating_sub(start)
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench_arena, bench_render);
criterion_main!(benches);
