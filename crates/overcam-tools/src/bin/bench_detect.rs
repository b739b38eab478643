//! Marker-detection timing for `benches/opencv_detect.py`: reads a JSON manifest of grey PNGs
//! (written by OpenCV, so both sides see identical pixels) with their dictionaries, runs
//! `Detector::detect` with default parameters (OpenCV's, `CORNER_REFINE_NONE`) `runs` times per
//! image in a rayon pool of 1 thread and/or in the default pool, and prints one JSON object with
//! the per-image median and minimum time (milliseconds) and the ids found.
//!
//! With `--stages`, each image is also split into the candidate stage (`find_candidates`, with
//! one adaptive threshold per window timed alone) and the decoding stage (`decode_groups`).
//! Every image also reports `allocations_per_call` (a counting global allocator). With
//! `--overhead`, no image is timed: instead the fixed cost of an empty `rayon::join` and of a
//! 3-item `par_iter` from the calling thread (µs), per thread configuration. With `--gap US`,
//! the timed calls are `US` microseconds apart (a sleep, as a stream waits for its next
//! frame) instead of back to back. With `--plan NAME`, every image runs the candidate stage's
//! plan NAME (`overcam::schedule::Plan`): `serial`, `paired`, `per-window` (one worker per
//! thread), `banded` (4 bands per thread), or `no-helper` (the pool's own choice without the
//! spinning helper thread); the default, `auto`, is the pool's own choice.
//!
//! Usage: `cargo run --release -p overcam-tools --bin bench_detect -- MANIFEST.json [--threads 1,0]
//! [--runs N] [--stages] [--overhead] [--gap US] [--plan NAME]`, where thread count 0 is rayon's
//! default pool. The manifest is
//! `{"images": [{"path": "a.png", "dictionary": "DICT_4X4_50" | "/path/dict.yml"}]}`.

use anyhow::{bail, Context, Result};
use image::GrayImage;
use overcam::aruco::{Detector, DetectorParameters, Dictionary};
use overcam::imgproc::{adaptive_threshold_mean_inv_with, ThresholdScratch};
use overcam::parity::{find_candidates_with, threshold_windows, CandidateScratch};
use overcam::schedule::{Execution, Plan, BANDS_PER_THREAD};
use serde::Deserialize;
use serde_json::{json, Value};
use std::alloc::{GlobalAlloc, Layout, System};
use std::hint::black_box;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

/// The system allocator, counting calls to `alloc`/`realloc` so a run can report how many
/// allocations one `detect` call makes (a stream should make almost none).
struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

// SAFETY: every call is forwarded unchanged to the system allocator.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: the caller's `alloc` contract, passed on unchanged.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` came from this allocator, i.e. from `System` (caller's contract).
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: `ptr` came from `System` with `layout` (caller's contract), passed on.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[derive(Deserialize)]
struct Entry {
    path: String,
    dictionary: String,
}

#[derive(Deserialize)]
struct Manifest {
    images: Vec<Entry>,
}

/// Median of `runs` timings of `f` (milliseconds), after one untimed warm-up call.
fn median_ms(runs: usize, f: impl FnMut()) -> f64 {
    timings_ms(runs, f).0
}

/// Microseconds slept before each timed call (`--gap`).
static GAP_US: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);

/// (median, minimum) of `runs` timings of `f` (milliseconds), after one untimed warm-up call.
/// The minimum is the steadier figure on a machine shared with other jobs.
fn timings_ms(runs: usize, mut f: impl FnMut()) -> (f64, f64) {
    f();
    let gap = Duration::from_micros(GAP_US.load(Ordering::Relaxed));
    let mut t: Vec<f64> = (0..runs)
        .map(|_| {
            if !gap.is_zero() {
                std::thread::sleep(gap);
            }
            let start = Instant::now();
            f();
            start.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    t.sort_by(f64::total_cmp);
    let n = t.len();
    let median = if n % 2 == 1 {
        t[n / 2]
    } else {
        (t[n / 2 - 1] + t[n / 2]) / 2.0
    };
    (median, t[0])
}

/// Busy-waits `us` microseconds (lets idle rayon workers fall asleep, as the sequential parts
/// of a detection do).
fn spin_us(us: u64) {
    let end = Instant::now() + Duration::from_micros(us);
    while Instant::now() < end {
        std::hint::spin_loop();
    }
}

/// The fixed cost of rayon from the calling thread (microseconds, medians of `runs`): an empty
/// `rayon::join` and a 3-item `par_iter` (the detector's three windows), back to back and
/// after a busy gap of `gap_us` (sleeping workers must be woken).
fn rayon_overhead(runs: usize) -> Value {
    use rayon::prelude::*;
    let us = |gap: u64, f: &dyn Fn()| {
        let mut t: Vec<f64> = (0..runs)
            .map(|_| {
                spin_us(gap);
                let start = Instant::now();
                f();
                start.elapsed().as_secs_f64() * 1e6
            })
            .collect();
        t.sort_by(f64::total_cmp);
        t[t.len() / 2]
    };
    let join = || {
        black_box(rayon::join(|| black_box(1), || black_box(2)));
    };
    let three = || {
        let v: Vec<u32> = [1u32, 2, 3].par_iter().map(|&x| black_box(x)).collect();
        black_box(v);
    };
    let mut out = json!({"on_worker_thread": rayon::current_thread_index().is_some()});
    for gap in [0u64, 20, 200] {
        out[format!("join_us_gap{gap}")] = json!(us(gap, &join));
        out[format!("par3_us_gap{gap}")] = json!(us(gap, &three));
    }
    out
}

/// The execution `--plan NAME` asks for, in the current rayon pool.
fn execution(plan: &str) -> Result<Execution> {
    let current = Execution::current();
    let threads = current.threads();
    Ok(match plan {
        "auto" => current,
        "no-helper" => current.spinning_helper(false),
        "serial" => current.forced(Plan::Serial),
        "paired" => current.forced(Plan::Paired),
        "per-window" => current.forced(Plan::PerWindow { workers: threads }),
        "banded" => current.forced(Plan::Banded {
            bands: threads * BANDS_PER_THREAD,
        }),
        _ => bail!("--plan: auto, no-helper, serial, paired, per-window or banded, not {plan:?}"),
    })
}

/// Times one image in the current rayon pool.
fn time_image(
    gray: &GrayImage,
    dictionary: &Dictionary,
    runs: usize,
    stages: bool,
    plan: &str,
) -> Result<Value> {
    let params = DetectorParameters::default();
    let execution = execution(plan)?;
    let windows = threshold_windows(&params).map_or(0, |w| w.len());
    let mut detector = Detector::new(dictionary.clone(), params.clone())?;
    let detection = detector.detect_with(gray, &execution)?;
    let mut ids: Vec<u32> = detection.markers.iter().map(|m| m.id).collect();
    ids.sort_unstable();
    let (detect_ms, min_ms) = timings_ms(runs, || {
        black_box(detector.detect_with(black_box(gray), &execution).ok());
    });
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    for _ in 0..runs {
        black_box(detector.detect_with(black_box(gray), &execution).ok());
    }
    let allocs = (ALLOCATIONS.load(Ordering::Relaxed) - before) as f64 / runs as f64;
    let mut out = json!({
        "allocations_per_call": allocs,
        "median_ms": detect_ms,
        "min_ms": min_ms,
        "markers": ids.len(),
        "ids": ids,
        "threads": rayon::current_num_threads(),
        "plan": format!("{:?}", execution.plan_for(gray.width(), gray.height(), windows)),
    });
    if stages {
        let size = dictionary.marker_size();
        let mut scratch = CandidateScratch::new();
        let groups = find_candidates_with(gray, size, &params, &mut scratch, &execution);
        let candidates_ms = median_ms(runs, || {
            black_box(find_candidates_with(
                black_box(gray),
                size,
                &params,
                &mut scratch,
                &execution,
            ));
        });
        let decode_ms = median_ms(runs, || {
            black_box(
                detector
                    .decode_groups_with(black_box(gray), &groups, &execution)
                    .ok(),
            );
        });
        let mut dst = GrayImage::new(gray.width(), gray.height());
        let mut th = ThresholdScratch::new();
        let windows = threshold_windows(&params).unwrap_or_default();
        let threshold: Vec<Value> = windows
            .iter()
            .map(|&w| {
                let ms = median_ms(runs, || {
                    adaptive_threshold_mean_inv_with(
                        black_box(gray),
                        w,
                        params.adaptive_thresh_constant,
                        &mut dst,
                        &mut th,
                    );
                    black_box(&dst);
                });
                json!({"window": w, "ms": ms})
            })
            .collect();
        out["stages"] = json!({
            "threshold_one_window": threshold,
            "find_candidates_ms": candidates_ms,
            "decode_groups_ms": decode_ms,
            "groups": groups.len(),
        });
    }
    Ok(out)
}

fn main() -> Result<()> {
    let mut manifest_path = None;
    let mut threads = vec![1usize, 0];
    let mut runs = 10usize;
    let mut stages = false;
    let mut overhead = false;
    let mut plan = String::from("auto");
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--threads" => {
                let v = args.next().context("--threads needs a list, e.g. 1,0")?;
                threads = v
                    .split(',')
                    .map(|s| s.trim().parse::<usize>())
                    .collect::<Result<_, _>>()
                    .context("--threads: comma-separated counts, 0 = default pool")?;
            }
            "--runs" => {
                runs = args
                    .next()
                    .context("--runs needs a number")?
                    .parse()
                    .context("--runs: a positive integer")?;
            }
            "--gap" => {
                let us: u64 = args
                    .next()
                    .context("--gap needs microseconds")?
                    .parse()
                    .context("--gap: microseconds, a whole number")?;
                GAP_US.store(us, Ordering::Relaxed);
            }
            "--plan" => plan = args.next().context("--plan needs a name")?,
            "--stages" => stages = true,
            "--overhead" => overhead = true,
            _ if manifest_path.is_none() => manifest_path = Some(a),
            _ => bail!("unexpected argument {a:?}"),
        }
    }
    if runs == 0 {
        bail!("--runs must be at least 1");
    }
    let manifest_path = manifest_path.context("usage: bench_detect MANIFEST.json [options]")?;
    let text = std::fs::read_to_string(&manifest_path)
        .with_context(|| format!("reading {manifest_path}"))?;
    let manifest: Manifest = serde_json::from_str(&text).context("parsing the manifest")?;

    let mut images = Vec::new();
    for e in &manifest.images {
        let gray = image::open(&e.path)
            .with_context(|| format!("decoding {}", e.path))?
            .to_luma8();
        let dictionary = Dictionary::load(&e.dictionary)
            .with_context(|| format!("dictionary {}", e.dictionary))?;
        images.push((e, gray, dictionary));
    }

    let mut configs = Vec::new();
    for &n in &threads {
        let run_all = || -> Result<Vec<Value>> {
            if overhead {
                return Ok(vec![rayon_overhead(runs)]);
            }
            images
                .iter()
                .map(|(e, gray, dict)| {
                    let mut v = time_image(gray, dict, runs, stages, &plan)?;
                    v["path"] = json!(e.path);
                    v["size"] = json!([gray.width(), gray.height()]);
                    Ok(v)
                })
                .collect()
        };
        let (pool_threads, results) = if n == 0 {
            (rayon::current_num_threads(), run_all()?)
        } else {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(n).build()?;
            let (t, r) = pool.install(|| (rayon::current_num_threads(), run_all()));
            (t, r?)
        };
        configs.push(json!({
            "requested_threads": n,
            "threads": pool_threads,
            "images": results,
        }));
    }
    println!("{}", json!({"runs": runs, "configs": configs}));
    Ok(())
}
