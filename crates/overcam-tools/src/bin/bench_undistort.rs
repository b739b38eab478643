//! Times overcam's undistortion on one image and prints JSON (used by
//! `benches/opencv_undistort.py`, which times OpenCV on the same image and machine).
//!
//! ```text
//! cargo run --release -p overcam-tools --bin bench_undistort -- IMAGE fx,fy,cx,cy d0,d1,... [REPS] [ONLY]
//! ```
//!
//! With ONLY (`remap_gray` or `remap_rgb`) just that remap is timed, REPS times in each pool
//! (for `valgrind --tool=callgrind` instruction counts of one kernel).
//!
//! Each figure is the median over REPS runs (default 30) in milliseconds, once in a rayon
//! pool of one thread and once in the default pool (all cores):
//! - `map_float`: `UndistortMap::new` (as `initUndistortRectifyMap(..., CV_32FC1)`);
//! - `map_fixed`: `FixedPointMap::new` (as `initUndistortRectifyMap(..., CV_16SC2)`);
//! - `undistorter_new`: `Undistorter::new` (fixed-point map plus the remap table);
//! - `remap_gray` / `remap_rgb`: `Undistorter::undistort_*_into` on a 1920x1080 frame (as
//!   `cv2.remap` with the maps built once);
//! - `undistort_gray` / `undistort_rgb`: `Undistorter::new` then one remap (as `cv2.undistort`,
//!   which builds its map on every call).

use overcam::camera::{
    CameraModel, Distortion, FixedPointMap, ImageSize, Intrinsics, UndistortMap, Undistorter,
};
use std::time::Instant;

fn parse_list(s: &str) -> Vec<f64> {
    s.split(',')
        .filter(|t| !t.is_empty())
        .map(|t| t.trim().parse().expect("a number"))
        .collect()
}

fn median_ms(reps: usize, mut f: impl FnMut()) -> f64 {
    f(); // warm-up
    let mut t: Vec<f64> = (0..reps)
        .map(|_| {
            let s = Instant::now();
            f();
            s.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[t.len() / 2]
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    if args.len() < 4 {
        eprintln!("usage: bench_undistort IMAGE fx,fy,cx,cy d0,d1,... [REPS]");
        std::process::exit(2);
    }
    let img = image::open(&args[1])?;
    let rgb = img.to_rgb8();
    let gray = img.to_luma8();
    let k = parse_list(&args[2]);
    if k.len() != 4 {
        return Err("intrinsics must be fx,fy,cx,cy".into());
    }
    let model = CameraModel::new(
        Intrinsics::new(k[0], k[1], k[2], k[3], 0.0)?,
        Distortion::from_coeffs(&parse_list(&args[3]))?,
    )?;
    let reps: usize = args.get(4).map(|s| s.parse()).transpose()?.unwrap_or(30);
    let size = ImageSize::new(rgb.width(), rgb.height())?;
    let new_k = model.intrinsics;
    if let Some(only) = args.get(5) {
        let und = Undistorter::new(&model, size, &new_k)?;
        let mut g_out = gray.clone();
        let mut c_out = rgb.clone();
        let mut time = || -> Result<f64, overcam::camera::CameraError> {
            let mut res = Ok(());
            let t = match only.as_str() {
                "remap_gray" => median_ms(reps, || {
                    res = res.clone().and(und.undistort_gray_into(&gray, &mut g_out))
                }),
                _ => median_ms(reps, || {
                    res = res.clone().and(und.undistort_rgb_into(&rgb, &mut c_out))
                }),
            };
            res.map(|()| t)
        };
        let one = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()?
            .install(&mut time)?;
        let all = time()?;
        println!(
            "{}",
            serde_json::json!({ "only": only, "single_thread": one, "all_threads": all })
        );
        return Ok(());
    }

    let run = || -> Result<serde_json::Value, overcam::camera::CameraError> {
        let und = Undistorter::new(&model, size, &new_k)?;
        let mut g_out = gray.clone();
        let mut c_out = rgb.clone();
        let mut err = None;
        let mut keep = |r: Result<(), overcam::camera::CameraError>| {
            if let Err(e) = r {
                err = Some(e);
            }
        };
        let map_float = median_ms(reps, || {
            keep(UndistortMap::new(&model, size, &new_k, None).map(drop))
        });
        let map_fixed = median_ms(reps, || {
            keep(FixedPointMap::new(&model, size, &new_k, None).map(drop))
        });
        let undistorter_new = median_ms(reps, || {
            keep(Undistorter::new(&model, size, &new_k).map(drop))
        });
        let remap_gray = median_ms(reps, || keep(und.undistort_gray_into(&gray, &mut g_out)));
        let remap_rgb = median_ms(reps, || keep(und.undistort_rgb_into(&rgb, &mut c_out)));
        let undistort_gray = median_ms(reps, || {
            keep(
                Undistorter::new(&model, size, &new_k)
                    .and_then(|u| u.undistort_gray(&gray).map(drop)),
            )
        });
        let undistort_rgb = median_ms(reps, || {
            keep(
                Undistorter::new(&model, size, &new_k)
                    .and_then(|u| u.undistort_rgb(&rgb).map(drop)),
            )
        });
        if let Some(e) = err {
            return Err(e);
        }
        Ok(serde_json::json!({
            "map_float": map_float,
            "map_fixed": map_fixed,
            "undistorter_new": undistorter_new,
            "remap_gray": remap_gray,
            "remap_rgb": remap_rgb,
            "undistort_gray": undistort_gray,
            "undistort_rgb": undistort_rgb,
        }))
    };
    let single = rayon::ThreadPoolBuilder::new().num_threads(1).build()?;
    let one = single.install(run)?;
    let all = run()?;
    let out = serde_json::json!({
        "width": size.width,
        "height": size.height,
        "reps": reps,
        "threads_all": rayon::current_num_threads(),
        "single_thread": one,
        "all_threads": all,
    });
    println!("{}", serde_json::to_string_pretty(&out)?);
    Ok(())
}
