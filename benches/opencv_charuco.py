#!/usr/bin/env python3
"""ChArUco detection, overcam against OpenCV, on the same images and the same machine.

OpenCV: `cv2.aruco.CharucoDetector(board).detectBoard(gray)` (default parameters: markers,
local-homography interpolation, cornerSubPix, minMarkers 2, checkMarkers), called from Python.
overcam: `CharucoDetector::detect_board` with the same defaults, timed in Rust
(`crates/overcam-tools/src/bin/bench_charuco.rs`, release). Inputs, written here as grey PNGs
so both sides see identical pixels: the shared GoPro ChArUco photos (1280x720) and 1080p views
of a 12x9 board (DICT_5X5_100) warped by fixed homographies, blurred, with noise. Each side
times every image --runs times after a warm-up and keeps the median; 1 and 2 threads
(`cv2.setNumThreads`, the Rust pool size).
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

import cv2
import numpy as np

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benches"))
import benchjson  # noqa: E402

EXE = ROOT / "target" / "release" / "bench_charuco"
BOARD_1080 = ((12, 9), 0.06, 0.047, "DICT_5X5_100", False)


def board_of(squares, s, m, dname, legacy):
    d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, dname))
    b = cv2.aruco.CharucoBoard(squares, s, m, d)
    b.setLegacyPattern(legacy)
    return b


def views_1080(rng, n):
    """n 1920x1080 views of BOARD_1080: tilted, rotated, blurred, with noise."""
    squares = BOARD_1080[0]
    px = 60
    bimg = board_of(*BOARD_1080).generateImage((squares[0] * px + 2 * px, squares[1] * px + 2 * px),
                                               marginSize=px)
    bh, bw = bimg.shape
    out = []
    for _ in range(n):
        src = np.float32([[0, 0], [bw, 0], [bw, bh], [0, bh]])
        scale = rng.uniform(1.0, 1.35)
        ang = rng.uniform(-0.4, 0.4)
        rot = np.array([[np.cos(ang), -np.sin(ang)], [np.sin(ang), np.cos(ang)]])
        pts = (src - [bw / 2, bh / 2]) * scale
        k = rng.uniform(0.0, 0.3)
        pts[[0, 1]] *= 1 - k
        dst = np.float32(pts @ rot.T + [960 + rng.uniform(-80, 80), 540 + rng.uniform(-60, 60)])
        view = cv2.warpPerspective(bimg, cv2.getPerspectiveTransform(src, dst), (1920, 1080),
                                   flags=cv2.INTER_LINEAR, borderValue=190)
        view = cv2.GaussianBlur(view, (3, 3), 0.8)
        view = np.clip(view.astype(np.float64) * 0.8 + 30 + rng.normal(0, 3.0, view.shape), 0, 255)
        out.append(view.astype(np.uint8))
    return out


def median_ms(runs, f):
    f()
    t = []
    for _ in range(runs):
        start = time.perf_counter()
        f()
        t.append((time.perf_counter() - start) * 1e3)
    return statistics.median(t)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", default=os.environ.get("OVERCAM_DATA", str(ROOT.parent / "shared" / "data")))
    ap.add_argument("--runs", type=int, default=7)
    ap.add_argument("--views", type=int, default=8, help="1080p views")
    ap.add_argument("--no-build", action="store_true")
    ap.add_argument("--json", help="also write the numbers to this JSON file")
    args = ap.parse_args()
    begin = benchjson.start()
    if not args.no_build:
        subprocess.run(["cargo", "build", "--release", "-p", "overcam-tools", "--bin", "bench_charuco"],
                       cwd=ROOT, check=True)
    data = pathlib.Path(args.data)
    rng = np.random.default_rng(24)
    images = []  # (group, gray, board key)
    name = "pycalib-gopro-charuco"
    meta = json.loads((data / name / "set.json").read_text())
    key = (tuple(meta["squares"]), meta["square_length"], meta["marker_length"], meta["dictionary"],
           meta["legacy_pattern"])
    for p in sorted((data / name).glob("*.jpg")):
        images.append((f"{name} (1280x720, 18x9)", cv2.imread(str(p), cv2.IMREAD_GRAYSCALE), key))
    for v in views_1080(rng, args.views):
        images.append(("rendered 1080p views (12x9, 5x5_100)", v, BOARD_1080))
    with tempfile.TemporaryDirectory(prefix="overcam-charuco-") as tmp_name:
        tmp = pathlib.Path(tmp_name)
        entries = []
        for i, (_, gray, k) in enumerate(images):
            png = tmp / f"{i}.png"
            cv2.imwrite(str(png), gray)
            entries.append({"path": str(png), "squares": list(k[0]), "square_length": k[1],
                            "marker_length": k[2], "dict": k[3], "legacy": k[4]})
        manifest = tmp / "manifest.json"
        manifest.write_text(json.dumps({"images": entries}))
        per_threads = {}
        for threads in (1, 2):
            cv2.setNumThreads(threads)
            cv = []
            for _, gray, k in images:
                det = cv2.aruco.CharucoDetector(board_of(*k))
                _, ids, _, _ = det.detectBoard(gray)
                cv.append({"ms": median_ms(args.runs, lambda: det.detectBoard(gray)),
                           "corners": 0 if ids is None else len(ids)})
            res = subprocess.run([str(EXE), str(manifest), "--threads", str(threads), "--runs", str(args.runs)],
                                 check=True, capture_output=True, text=True)
            per_threads[threads] = (cv, json.loads(res.stdout)["images"])
    groups = {}
    for i, (g, _, _) in enumerate(images):
        groups.setdefault(g, []).append(i)
    out_groups = []
    print("| images | n | threads | OpenCV ms | overcam ms | ratio | corners (OpenCV / overcam) |")
    print("|---|---:|---:|---:|---:|---:|---|")
    for g, idx in groups.items():
        entry = {"label": g, "n": len(idx)}
        for threads, (cv, ours) in per_threads.items():
            c = statistics.fmean(cv[i]["ms"] for i in idx)
            o = statistics.fmean(ours[i]["ms"] for i in idx)
            nc, no = sum(cv[i]["corners"] for i in idx), sum(ours[i]["corners"] for i in idx)
            entry[str(threads)] = {"opencv_ms": c, "overcam_ms": o, "corners_opencv": nc, "corners_overcam": no}
            print(f"| {g} | {len(idx)} | {threads} | {c:.2f} | {o:.2f} | {c / o:.2f}x | {nc} / {no} |")
        out_groups.append(entry)
    benchjson.write(args.json, "charuco", begin, runs=args.runs, groups=out_groups)


if __name__ == "__main__":
    main()
