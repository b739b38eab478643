#!/usr/bin/env python3
"""Chessboard timing, side by side: OpenCV's findChessboardCorners (ADAPTIVE_THRESH |
NORMALIZE_IMAGE, + cornerSubPix 11x11/30/0.001 when found) against overcam's find_chessboard
(+ refine_corners), on the same grey pixels (decoded by cv2, written as PNG to a temporary
folder that `crates/overcam-tools/src/bin/bench_chessboard.rs`, release, reads), plus board-free
1080p and 1280x960 photos and a uniform 1080p frame. The sets are those of --data and of the
repository's tests/data (tests/opencv/photo_sets.py).

Per thread count (1 and 2) OpenCV runs in this process (cv2.setNumThreads) and overcam in a
subprocess; each side times every image --runs times after a warm-up and keeps the median.
Prints a table per set (mean of the per-image medians, ms) and the found counts.

--max-images N keeps the first N images of each set (a quick check of the script, not a
measurement); --sets NAME... only the named chessboard sets (and no board-free frames). With --json FILE the per-image medians also go to a JSON file
(benches/benchjson.py; read by benches/report.py).

Usage: .venv/bin/python benches/opencv_chessboard.py [--data DIR] [--runs 5] [--no-build]
       [--max-images N] [--sets NAME...] [--json FILE]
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

import benchjson

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests" / "opencv"))
from photo_sets import photo_sets  # noqa: E402  (the shared data, then tests/data)

EXE = ROOT / "target" / "release" / "bench_chessboard"
FLAGS = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
SUBPIX = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 0.001)


def median_ms(runs, fn):
    fn()
    t = []
    for _ in range(runs):
        start = time.perf_counter()
        fn()
        t.append((time.perf_counter() - start) * 1e3)
    return statistics.median(t)


def build_images(data, tmp, max_images=None, sets=None):
    images = []

    def add(group, name, gray, board):
        png = tmp / f"{len(images):03d}.png"
        cv2.imwrite(str(png), gray)
        images.append({"group": group, "name": name, "png": str(png), "gray": gray, "board": board})

    for set_name, set_dir, meta in photo_sets(data, kind="chessboard"):
        if sets and set_name not in sets:
            continue
        board = tuple(meta["pattern_size"])
        paths = sorted(p for p in set_dir.iterdir() if p.suffix.lower() in (".jpg", ".png"))
        for path in paths[:max_images]:
            gray = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
            add(set_name, f"{set_name}/{path.name}", gray, board)
    if sets:
        return images
    aruco = data / "kerbaljeb-webcam-aruco-4x4" / "aruco_near.jpg"
    gray = cv2.imread(str(aruco), cv2.IMREAD_GRAYSCALE)
    if gray is not None:
        add("board-free 1080p photo (9x6)", str(aruco.name), gray, (9, 6))
    # 1280x960, the size of the wide-angle sets, with markers and clutter: issue 17's rejection
    # goal (under 5 ms) is stated for this size.
    clutter = data / "ubiquity-fiducials-5x5" / "403.jpg"
    gray = cv2.imread(str(clutter), cv2.IMREAD_GRAYSCALE)
    if gray is not None:
        add("board-free 1280x960 photo (9x6)", str(clutter.name), gray, (9, 6))
    add("uniform 1080p frame (9x6)", "uniform", np.full((1080, 1920), 128, np.uint8), (9, 6))
    return images


def time_opencv(images, runs, threads):
    cv2.setNumThreads(threads)
    out = []
    for im in images:
        gray, board = im["gray"], im["board"]

        def run():
            found, c = cv2.findChessboardCorners(gray, board, flags=FLAGS)
            if found:
                cv2.cornerSubPix(gray, c, (11, 11), (-1, -1), SUBPIX)
            return found

        found = run()
        find_ms = median_ms(runs, lambda: cv2.findChessboardCorners(gray, board, flags=FLAGS))
        total_ms = median_ms(runs, run)
        out.append({"found": bool(found), "find_ms": find_ms, "total_ms": total_ms})
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", default=os.environ.get("OVERCAM_DATA", str(ROOT.parent / "shared" / "data")))
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--no-build", action="store_true")
    ap.add_argument("--max-images", type=int, help="only the first N images of each set (quick check)")
    ap.add_argument("--json", help="also write the numbers to this JSON file")
    ap.add_argument("--sets", nargs="+", help="only these chessboard sets (no board-free frames)")
    args = ap.parse_args()
    begin = benchjson.start()
    data = pathlib.Path(args.data)
    if not args.no_build:
        subprocess.run(["cargo", "build", "--release", "-p", "overcam-tools", "--bin", "bench_chessboard"], cwd=ROOT, check=True)
    load = subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    with tempfile.TemporaryDirectory(prefix="overcam-chessboard-") as tmp_name:
        tmp = pathlib.Path(tmp_name)
        images = build_images(data, tmp, args.max_images, args.sets)
        manifest = tmp / "manifest.json"
        manifest.write_text(json.dumps({"images": [{"path": im["png"], "board": list(im["board"])}
                                                   for im in images]}))
        lines = [f"OpenCV {cv2.__version__} findChessboardCorners (+ cornerSubPix 11x11 when found) vs "
                 f"overcam find_chessboard (+ refine_corners 11x11), ms per image (mean over the set of "
                 f"per-image medians of {args.runs} calls). Load: `{load}`.", ""]
        per_threads = {}
        for threads in (1, 2):
            cv = time_opencv(images, args.runs, threads)
            res = subprocess.run([str(EXE), str(manifest), "--threads", str(threads), "--runs", str(args.runs)],
                                 check=True, capture_output=True, text=True)
            ours = json.loads(res.stdout)["images"]
            per_threads[threads] = (cv, ours)
            lines += [f"### {threads} thread(s)", "",
                      "| images | n | OpenCV find | overcam find | ratio | OpenCV find+subpix | overcam find+subpix "
                      "| ratio | found (OpenCV / overcam) |",
                      "|---|---|---|---|---|---|---|---|---|"]
            groups = {}
            for i, im in enumerate(images):
                groups.setdefault(im["group"], []).append(i)
            for group, idx in groups.items():
                cf = statistics.fmean(cv[i]["find_ms"] for i in idx)
                of = statistics.fmean(ours[i]["find_ms"] for i in idx)
                ct = statistics.fmean(cv[i]["total_ms"] for i in idx)
                ot = statistics.fmean(ours[i]["find_ms"] + ours[i]["subpix_ms"] for i in idx)
                nf_cv = sum(cv[i]["found"] for i in idx)
                nf_o = sum(ours[i]["found"] for i in idx)
                lines.append(f"| {group} | {len(idx)} | {cf:.2f} | {of:.2f} | {cf / of:.2f}x | {ct:.2f} | "
                             f"{ot:.2f} | {ct / ot:.2f}x | {nf_cv} / {nf_o} |")
            lines.append("")
    print("\n".join(lines))
    groups = {}
    for i, im in enumerate(images):
        groups.setdefault(im["group"], []).append(i)
    out_groups = []
    for group, idx in groups.items():
        g = {"label": group, "n": len(idx), "board": list(images[idx[0]]["board"])}
        for threads, (cv, ours) in per_threads.items():
            g[str(threads)] = {
                "opencv_find_ms": statistics.fmean(cv[i]["find_ms"] for i in idx),
                "overcam_find_ms": statistics.fmean(ours[i]["find_ms"] for i in idx),
                "opencv_total_ms": statistics.fmean(cv[i]["total_ms"] for i in idx),
                "overcam_total_ms": statistics.fmean(ours[i]["find_ms"] + ours[i]["subpix_ms"] for i in idx),
                "found_opencv": sum(cv[i]["found"] for i in idx),
                "found_overcam": sum(bool(ours[i]["found"]) for i in idx),
            }
        out_groups.append(g)
    benchjson.write(args.json, "chessboard", begin, runs=args.runs, max_images=args.max_images, groups=out_groups)


if __name__ == "__main__":
    main()
