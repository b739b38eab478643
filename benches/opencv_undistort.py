#!/usr/bin/env python3
"""Side-by-side timing of undistortion: OpenCV (cv2) and overcam, same image, same machine.

Times, on one 1920x1080 photo and the webcam calibration it was taken with:
- OpenCV: initUndistortRectifyMap (CV_32FC1 and CV_16SC2), remap (INTER_LINEAR,
  BORDER_CONSTANT) of the grey and the colour image with both map types, and undistort (which
  rebuilds its map on every call), with cv2.setNumThreads(1) and with the default thread count;
- overcam: `crates/overcam-tools/src/bin/bench_undistort.rs` (release build), which prints JSON medians for the same
  operations in a rayon pool of one thread and in the default pool.

The whole comparison is repeated --runs times (alternating OpenCV and overcam, so that load
from other processes hits both alike) and the table reports the median of the per-run medians.
Prints a Markdown table with the ratios OpenCV time / overcam time (above 1: overcam faster).

With --json FILE the same medians are also written as JSON (benches/benchjson.py; read by
benches/report.py, which scripts/bench-all.sh runs).

Usage (from the crate root):
  .venv/bin/python benches/opencv_undistort.py [--data ../shared/data] [--reps 30] [--runs 3]
       [--no-build] [--json FILE]
"""

import argparse
import json
import os
import pathlib
import platform
import statistics
import subprocess
import sys
import time

import cv2
import numpy as np

import benchjson

ROOT = pathlib.Path(__file__).resolve().parent.parent


def median_ms(fn, reps):
    fn()  # warm-up
    ts = []
    for _ in range(reps):
        t = time.perf_counter()
        fn()
        ts.append((time.perf_counter() - t) * 1e3)
    return statistics.median(ts)


def time_opencv(img, gray, k, d, reps):
    h, w = gray.shape
    size = (w, h)
    out = {}
    for label, threads in (("single_thread", 1), ("all_threads", -1)):
        cv2.setNumThreads(threads)
        mx, my = cv2.initUndistortRectifyMap(k, d, None, k, size, cv2.CV_32FC1)
        fxy, ffr = cv2.initUndistortRectifyMap(k, d, None, k, size, cv2.CV_16SC2)
        out[label] = {
            "map_float": median_ms(lambda: cv2.initUndistortRectifyMap(k, d, None, k, size, cv2.CV_32FC1), reps),
            "map_fixed": median_ms(lambda: cv2.initUndistortRectifyMap(k, d, None, k, size, cv2.CV_16SC2), reps),
            "remap_gray": median_ms(lambda: cv2.remap(gray, fxy, ffr, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT), reps),
            "remap_rgb": median_ms(lambda: cv2.remap(img, fxy, ffr, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT), reps),
            "remap_gray_f32maps": median_ms(lambda: cv2.remap(gray, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT), reps),
            "remap_rgb_f32maps": median_ms(lambda: cv2.remap(img, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT), reps),
            "undistort_gray": median_ms(lambda: cv2.undistort(gray, k, d), reps),
            "undistort_rgb": median_ms(lambda: cv2.undistort(img, k, d), reps),
        }
    cv2.setNumThreads(-1)
    return out


def time_overcam(exe, image, k, d, reps):
    kk = ",".join(repr(float(v)) for v in (k[0, 0], k[1, 1], k[0, 2], k[1, 2]))
    dd = ",".join(repr(float(v)) for v in d.ravel())
    res = subprocess.run([str(exe), str(image), kk, dd, str(reps)], check=True, capture_output=True, text=True)
    return json.loads(res.stdout)


ROWS = [
    # (label, OpenCV key, overcam key)
    ("map, float (`initUndistortRectifyMap` CV_32FC1 / `UndistortMap::new`)", "map_float", "map_float"),
    ("map, fixed point (CV_16SC2 / `FixedPointMap::new`)", "map_fixed", "map_fixed"),
    ("prepare once (CV_16SC2 map / `Undistorter::new`: map + remap table)", "map_fixed", "undistorter_new"),
    ("remap grey (CV_16SC2 maps / `undistort_gray_into`)", "remap_gray", "remap_gray"),
    ("remap colour (CV_16SC2 maps / `undistort_rgb_into`)", "remap_rgb", "remap_rgb"),
    ("remap grey (CV_32FC1 maps / `undistort_gray_into`)", "remap_gray_f32maps", "remap_gray"),
    ("remap colour (CV_32FC1 maps / `undistort_rgb_into`)", "remap_rgb_f32maps", "remap_rgb"),
    ("one-shot grey (`cv2.undistort` / `Undistorter::new` + remap)", "undistort_gray", "undistort_gray"),
    ("one-shot colour (`cv2.undistort` / `Undistorter::new` + remap)", "undistort_rgb", "undistort_rgb"),
]


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=pathlib.Path, default=pathlib.Path(os.environ.get("OVERCAM_DATA", ROOT / "../shared/data")))
    ap.add_argument("--reps", type=int, default=30, help="timed calls per operation and run")
    ap.add_argument("--runs", type=int, default=3, help="repetitions of the whole comparison")
    ap.add_argument("--no-build", action="store_true", help="do not run cargo build first")
    ap.add_argument("--json", type=pathlib.Path, help="also write the medians to this JSON file")
    args = ap.parse_args()
    begin = benchjson.start()

    image = args.data / "kerbaljeb-webcam-aruco-4x4/aruco_near.jpg"
    calib = args.data / "kerbaljeb-webcam-aruco-4x4/meta/camera.yaml"
    fs = cv2.FileStorage(str(calib), cv2.FILE_STORAGE_READ)
    k = fs.getNode("camera_matrix").mat()
    d = fs.getNode("distortion_coefficients").mat()
    fs.release()
    img = cv2.imread(str(image), cv2.IMREAD_COLOR)
    if img is None:
        sys.exit(f"cannot read {image}")
    gray = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)

    if not args.no_build:
        subprocess.run(["cargo", "build", "--release", "--quiet", "-p", "overcam-tools", "--bin", "bench_undistort"], cwd=ROOT, check=True)
    exe = ROOT / "target/release/bench_undistort"

    runs_cv, runs_oc = [], []
    for r in range(args.runs):
        runs_cv.append(time_opencv(img, gray, k, d, args.reps))
        runs_oc.append(time_overcam(exe, image, k, d, args.reps))
        print(f"run {r + 1}/{args.runs} done", file=sys.stderr)

    def med(runs, threads, key):
        return statistics.median(run[threads][key] for run in runs)

    threads_all = runs_oc[0]["threads_all"]
    cpu = "unknown"
    try:
        cpu = next(line.split(":", 1)[1].strip() for line in subprocess.run(["lscpu"], capture_output=True, text=True).stdout.splitlines() if line.startswith("Model name"))
    except (StopIteration, OSError):
        pass
    print(f"Image {img.shape[1]}x{img.shape[0]}, OpenCV {cv2.__version__}, numpy {np.__version__}, "
          f"Python {platform.python_version()}; machine: `nproc` = {os.cpu_count()}, CPU: {cpu}; "
          f"{args.runs} runs x {args.reps} calls, median of the per-run medians (ms).")
    print()
    print(f"| operation | OpenCV 1 thread | overcam 1 thread | ratio | OpenCV {threads_all} threads | overcam {threads_all} threads | ratio |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    rows = []
    for label, kc, ko in ROWS:
        c1, o1 = med(runs_cv, "single_thread", kc), med(runs_oc, "single_thread", ko)
        ca, oa = med(runs_cv, "all_threads", kc), med(runs_oc, "all_threads", ko)
        print(f"| {label} | {c1:.2f} | {o1:.2f} | {c1 / o1:.2f} | {ca:.2f} | {oa:.2f} | {ca / oa:.2f} |")
        rows.append({"label": label, "opencv_key": kc, "overcam_key": ko,
                     "1": {"opencv_ms": c1, "overcam_ms": o1},
                     "all": {"opencv_ms": ca, "overcam_ms": oa}})
    benchjson.write(args.json, "undistort", begin, image=str(image), size=[img.shape[1], img.shape[0]],
                    reps=args.reps, runs=args.runs, threads_all=threads_all, rows=rows)


if __name__ == "__main__":
    main()
