#!/usr/bin/env python3
"""Whole calibration, side by side: for each shared chessboard set and the rendered 1080p views
of crates/overcam-tools/src/bin/render_chessboards.rs (the default 20-view set in --renders, and the 100-view set of
`render_chessboards --views 100` in --renders100, each when rendered) the time from image files
to camera matrix:

- OpenCV: cv2.imread (grey) + findChessboardCorners(ADAPTIVE_THRESH | NORMALIZE_IMAGE) +
  cornerSubPix(30, 0.001) on every image, with overcam calibrate's per-corner windows (a
  quarter of the distance to the nearest corner, 4..11 px, tests/opencv/xc_calibrate.py
  `half_windows`: the same work on both sides; the tutorial's fixed 11 biases small squares),
  then calibrateCamera (flags 0) on the views of the majority size, in this process, with
  cv2.setNumThreads(1) or OpenCV's default; on a set whose set.json says
  `"camera_model": "fisheye"`, cv2.fisheye.calibrate (RECOMPUTE_EXTRINSIC | FIX_SKEW, OpenCV's
  tutorial baseline) instead, and where it raises (InitExtrinsics' assert) the row says so;
- overcam: the release binary `overcam calibrate --board B --square 1 --out TMP DIR`, the whole
  process (start-up, decoding, detection, sub-pixel, calibration with standard deviations,
  writing the YAML), with RAYON_NUM_THREADS=1 or 2; `--model fisheye` on fisheye sets.

The sets are those of --data and of the repository's tests/data (tests/opencv/photo_sets.py).

Each side runs --runs times per thread count; the median is reported (seconds), with the
ratio OpenCV / overcam and both RMS values.

--rendered-runs N times the rendered sets N times instead of --runs (OpenCV takes about 2 s per
rendered image there, so one run of the 20-view set costs as much as all the photo sets).
--opencv-once-over N: on a set of more than N images OpenCV is timed once, with one thread, and
that time also fills its default-threads column (the JSON says so: "opencv_default_is_1_thread");
OpenCV's findChessboardCorners, which is nearly all of it there, gains nothing from its threads
(20-view set: 39.0 s with 1 thread, 39.2 s with 2), and the 100-view set costs ~200 s per
OpenCV run. --max-images N
keeps the first N images of each set (a quick check of the script, not a
measurement). With --json FILE the medians also go to a JSON file (benches/benchjson.py; read
by benches/report.py).

Usage: .venv/bin/python benches/opencv_calibrate.py [--data DIR] [--runs 3] [--renders DIR]
       [--renders100 DIR] [--rendered-runs N] [--opencv-once-over N] [--max-images N] [--json FILE]
"""

import argparse
import json
import os
import pathlib
import statistics
import subprocess
import sys
import tempfile
import time
from collections import Counter

import cv2
import numpy as np

import benchjson

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests" / "opencv"))
import xc_calibrate  # noqa: E402  (the fixture's refinement windows)
from photo_sets import photo_sets  # noqa: E402

EXE = ROOT / "target" / "release" / "overcam"
FLAGS = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
SUBPIX = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 0.001)
IMAGE_EXT = {".png", ".jpg", ".jpeg", ".bmp"}


def images(folder):
    return sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_EXT)


FISHEYE_FLAGS = cv2.fisheye.CALIB_RECOMPUTE_EXTRINSIC | cv2.fisheye.CALIB_FIX_SKEW
FISHEYE_CRITERIA = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 100, np.finfo(float).eps)


def opencv_run(files, cols, rows, fisheye):
    objp = np.zeros((cols * rows, 3), np.float32)
    objp[:, :2] = np.mgrid[0:cols, 0:rows].T.reshape(-1, 2)
    views = []
    for f in files:
        g = cv2.imread(str(f), cv2.IMREAD_GRAYSCALE)
        if g is None:
            continue
        ok, corners = cv2.findChessboardCorners(g, (cols, rows), flags=FLAGS)
        if ok:
            c = corners.reshape(-1, 2)
            halves = xc_calibrate.half_windows(c, cols, rows)
            for h in np.unique(halves):
                m = halves == h
                c[m] = cv2.cornerSubPix(g, c[m].reshape(-1, 1, 2).copy(), (int(h), int(h)), (-1, -1),
                                        SUBPIX).reshape(-1, 2)
            views.append(((g.shape[1], g.shape[0]), c.reshape(-1, 1, 2)))
    size = Counter(s for s, _ in views).most_common(1)[0][0]
    img = [c for s, c in views if s == size]
    if fisheye:
        obj = objp.reshape(-1, 1, 3).astype(np.float64)
        rms, *_ = cv2.fisheye.calibrate([obj] * len(img), [c.astype(np.float64) for c in img], size,
                                        np.eye(3), np.zeros(4), flags=FISHEYE_FLAGS,
                                        criteria=FISHEYE_CRITERIA)
    else:
        rms, *_ = cv2.calibrateCamera([objp] * len(img), img, size, None, None)
    return rms, len(img)


def overcam_run(folder, board, threads, out, fisheye):
    env = dict(os.environ, RAYON_NUM_THREADS=str(threads))
    model = ["--model", "fisheye"] if fisheye else []
    p = subprocess.run(
        [str(EXE), "calibrate", "--board", board, "--square", "1", *model, "--out", str(out), str(folder)],
        env=env,
        capture_output=True,
        text=True,
    )
    if p.returncode not in (0, 1):
        raise SystemExit(f"overcam calibrate failed on {folder}: {p.stderr}")
    summary = json.loads(p.stdout)
    return summary["rms"], summary["views_used"]


def timed(runs, fn):
    t, result = [], None
    for _ in range(runs):
        start = time.perf_counter()
        result = fn()
        t.append(time.perf_counter() - start)
    return statistics.median(t), result


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=pathlib.Path, default=ROOT.parent / "shared" / "data")
    ap.add_argument("--renders", type=pathlib.Path, default=ROOT / "target" / "renders" / "calib")
    ap.add_argument("--renders100", type=pathlib.Path, default=ROOT / "target" / "renders" / "calib100",
                    help="the 100-view set (render_chessboards --views 100)")
    ap.add_argument("--opencv-once-over", type=int,
                    help="on sets of more than N images, time OpenCV once with 1 thread (see above)")
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--rendered-runs", type=int, help="runs for the rendered set (default: --runs)")
    ap.add_argument("--max-images", type=int, help="only the first N images of each set (quick check)")
    ap.add_argument("--json", help="also write the medians to this JSON file")
    args = ap.parse_args()
    begin = benchjson.start()
    default_threads = cv2.getNumThreads()  # before any setNumThreads
    if not EXE.is_file():
        raise SystemExit(f"{EXE} missing: cargo build --release")
    sets = []
    for name, d, m in photo_sets(args.data, kind="chessboard"):
        cols, rows = m["pattern_size"]
        fisheye = m.get("camera_model") == "fisheye"
        sets.append((name + (" (fisheye)" if fisheye else ""), d, cols, rows, args.runs, fisheye))
    for label, folder in (("rendered 1080p (render_chessboards)", args.renders),
                          ("rendered 1080p, 100 views (render_chessboards --views 100)", args.renders100)):
        truth = folder / "truth.json"
        if truth.is_file():
            b = json.loads(truth.read_text())["board"]
            sets.append((label, folder, b["cols"], b["rows"], args.rendered_runs or args.runs, False))
    print(f"OpenCV {cv2.__version__}, nproc {os.cpu_count()}, load {os.getloadavg()[0]:.1f}, median of {args.runs} runs (s)")
    print()
    print("| set | images | OpenCV 1 thread | overcam 1 thread | ratio | OpenCV default threads | overcam 2 threads | ratio | RMS OpenCV / overcam |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---|")
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        out = pathlib.Path(tmp) / "cal.yaml"
        for name, folder, cols, rows, runs, fisheye in sets:
            files = images(folder)
            if args.max_images:
                # overcam reads a folder: give it one with only the kept images.
                files = files[: args.max_images]
                folder = pathlib.Path(tmp) / f"set{len(results)}"
                folder.mkdir()
                for f in files:
                    (folder / f.name).symlink_to(f.resolve())
                files = images(folder)
            row = []
            cv_once = args.opencv_once_over is not None and len(files) > args.opencv_once_over
            try:
                cv_error = None
                for threads in (1, 2):
                    if cv_error is None and (threads == 1 or not cv_once):
                        cv2.setNumThreads(1 if threads == 1 else -1)
                        try:
                            cv_t, (cv_rms, cv_n) = timed(runs, lambda: opencv_run(files, cols, rows, fisheye))
                        except cv2.error as e:
                            if not fisheye:
                                raise
                            # cv2.fisheye.calibrate's assert: overcam is still timed.
                            cv_error = str(e).strip().splitlines()[-1]
                    oc_t, (oc_rms, oc_n) = timed(
                        runs, lambda: overcam_run(folder, f"{cols}x{rows}", threads, out, fisheye))
                    row.append((None if cv_error else cv_t, oc_t))
                if cv_error:
                    print(f"| {name} | {len(files)} | OpenCV failed: {cv_error} | {row[0][1]:.3f} | | | {row[1][1]:.3f} "
                          f"| | - / {oc_rms:.4f} |", flush=True)
                    results.append({"label": name, "images": len(files), "runs": runs, "board": [cols, rows],
                                    "model": "fisheye", "opencv_error": cv_error, "used_overcam": oc_n,
                                    "rms_overcam": oc_rms, "1": {"overcam_s": row[0][1]},
                                    "default": {"overcam_s": row[1][1]}})
                    continue
            except (SystemExit, cv2.error, IndexError) as e:
                # One set that cannot be calibrated (too few boards found) does not end the run.
                print(f"| {name} | {len(files)} | failed: {str(e).strip()} |", flush=True)
                results.append({"label": name, "images": len(files), "runs": runs, "error": str(e).strip()})
                continue
            print(
                f"| {name} | {len(files)} ({cv_n} / {oc_n} used) | {row[0][0]:.3f} | {row[0][1]:.3f} | {row[0][0] / row[0][1]:.2f} "
                f"| {row[1][0]:.3f}{' (1 thread, timed once)' if cv_once else ''} | {row[1][1]:.3f} "
                f"| {row[1][0] / row[1][1]:.2f} | {cv_rms:.4f} / {oc_rms:.4f} |",
                flush=True,
            )
            results.append({"label": name, "images": len(files), "runs": runs, "board": [cols, rows],
                            "model": "fisheye" if fisheye else "standard", "used_opencv": cv_n, "used_overcam": oc_n, "rms_opencv": cv_rms, "rms_overcam": oc_rms,
                            "1": {"opencv_s": row[0][0], "overcam_s": row[0][1]},
                            "default": {"opencv_s": row[1][0], "overcam_s": row[1][1]},
                            "opencv_default_is_1_thread": cv_once})
    benchjson.write(args.json, "calibrate", begin, runs=args.runs, rendered_runs=args.rendered_runs,
                    max_images=args.max_images, opencv_once_over=args.opencv_once_over,
                    opencv_default_threads=default_threads, sets=results)


if __name__ == "__main__":
    main()
