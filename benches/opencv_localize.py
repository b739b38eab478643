#!/usr/bin/env python3
"""End-to-end localization timing, side by side: the OpenCV pipeline against overcam's
Localizer, per 1080p arena frame.

Both sides decode the same PNG bytes (the frames of `crates/overcam-tools/src/bin/render_arena.rs`, default
target/renders/arena) held in memory. OpenCV: cv2.imdecode(IMREAD_GRAYSCALE) +
ArucoDetector(DICT_4X4_50, CORNER_REFINE_SUBPIX) + solvePnP(IPPE_SQUARE) for the world marker
and the robot + the rigid transform (numpy). overcam: `crates/overcam-tools/src/bin/bench_localize.rs` (release):
image::load_from_memory + Localizer::process (detection with subpix, edge refinement, fused
world, planar robot fit, covariance). Per configuration (1 thread; 2 threads = cv2's default
against rayon's default pool on this machine) and round, the sides alternate order; each
times every frame `--runs` times after a warm-up pass and keeps the median; the table shows
the median over rounds. Prints a markdown table (writes nothing, except with --json FILE the
same medians as JSON: benches/benchjson.py, read by benches/report.py).

Usage: .venv/bin/python benches/opencv_localize.py [--dir target/renders/arena] [--frames 20]
       [--runs 5] [--rounds 3] [--no-build] [--json FILE]
"""

import argparse
import json
import math
import os
import pathlib
import statistics
import subprocess
import time

import cv2
import numpy as np

import benchjson

ROOT = pathlib.Path(__file__).resolve().parent.parent
EXE = ROOT / "target" / "release" / "bench_localize"


def opencv_times(truth, blobs, runs, threads):
    cv2.setNumThreads(threads)
    k = np.array(truth["camera"]["K"], dtype=np.float64).reshape(3, 3)
    dist = np.array(truth["camera"]["dist"], dtype=np.float64)
    h = truth["marker_side_m"] / 2.0
    obj = np.array([[-h, h, 0], [h, h, 0], [h, -h, 0], [-h, -h, 0]], dtype=np.float64)
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    det = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50), params)
    world_id = truth["world_marker"]
    robot_ids = [r["id"] for r in truth["robots"]]

    def frame(blob):
        gray = cv2.imdecode(blob, cv2.IMREAD_GRAYSCALE)
        corners, ids, _ = det.detectMarkers(gray)
        if ids is None:
            return 0
        found = {int(i): c.reshape(4, 1, 2).astype(np.float64) for i, c in zip(ids.ravel(), corners)}
        if world_id not in found:
            return 0
        _, rw, tw = cv2.solvePnP(obj, found[world_id], k, dist, flags=cv2.SOLVEPNP_IPPE_SQUARE)
        r_w, _ = cv2.Rodrigues(rw)
        n = 0
        for rid in robot_ids:
            if rid in found:
                _, rr, tr = cv2.solvePnP(obj, found[rid], k, dist, flags=cv2.SOLVEPNP_IPPE_SQUARE)
                r_r, _ = cv2.Rodrigues(rr)
                r_wr = r_w.T @ r_r
                t_wr = r_w.T @ (tr - tw)
                math.atan2(r_wr[1, 0], r_wr[0, 0]), t_wr
                n += 1
        return n

    for b in blobs:
        frame(b)
    t, dec = [], []
    for _ in range(runs):
        for b in blobs:
            start = time.perf_counter()
            frame(b)
            t.append((time.perf_counter() - start) * 1e3)
            start = time.perf_counter()
            cv2.imdecode(b, cv2.IMREAD_GRAYSCALE)
            dec.append((time.perf_counter() - start) * 1e3)
    return statistics.median(t), statistics.median(dec)


def overcam_times(directory, frames, runs, threads):
    cmd = [str(EXE), str(directory), "--threads", str(threads), "--frames", str(frames),
           "--runs", str(runs)]
    res = subprocess.run(cmd, check=True, capture_output=True, text=True)
    return json.loads(res.stdout)["configs"][0]


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dir", default=str(ROOT / "target" / "renders" / "arena"))
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--no-build", action="store_true")
    ap.add_argument("--json", help="also write the medians to this JSON file")
    args = ap.parse_args()
    begin = benchjson.start()
    directory = pathlib.Path(args.dir)
    truth = json.loads((directory / "truth.json").read_text())
    files = [f["file"] for f in truth["frames"]][: args.frames]
    blobs = [np.frombuffer((directory / f).read_bytes(), dtype=np.uint8) for f in files]
    if not args.no_build:
        subprocess.run(["cargo", "build", "--release", "-p", "overcam-tools", "--bin", "bench_localize"], cwd=ROOT, check=True)
    default_threads = cv2.getNumThreads()
    load = subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    configs = {"1 thread": (1, 1), f"default ({default_threads} cv2 threads, rayon pool)": (default_threads, 0)}
    rows = []
    for name, (cv_threads, ours_req) in configs.items():
        cv_t, cv_dec, ours_t, dec_t, det_t, threads = [], [], [], [], [], None
        for r in range(args.rounds):
            def do_cv():
                total, dec = opencv_times(truth, blobs, args.runs, cv_threads)
                cv_t.append(total)
                cv_dec.append(dec)

            def do_ours():
                nonlocal threads
                c = overcam_times(directory, len(files), args.runs, ours_req)
                ours_t.append(c["median_ms"])
                dec_t.append(c["decode_ms"])
                det_t.append(c["detect_ms"])
                threads = c["threads"]

            for f in ((do_cv, do_ours) if r % 2 == 0 else (do_ours, do_cv)):
                f()
        cv_m, ours_m = statistics.median(cv_t), statistics.median(ours_t)
        rows.append((name, threads, cv_m, statistics.median(cv_dec), ours_m,
                     statistics.median(dec_t), statistics.median(det_t), cv_m / ours_m))
    print(f"Localization end to end per 1080p arena frame ({len(files)} frames x {args.runs} runs, "
          f"{args.rounds} rounds; OpenCV {cv2.__version__}; load before: {load})\n")
    print("| config | overcam threads | OpenCV ms (PNG decode part) | overcam ms (PNG decode part) "
          "| overcam detector alone ms | OpenCV / overcam | same without decode |")
    print("|---|---|---|---|---|---|---|")
    for name, threads, cv_m, cv_dec, ours_m, dec, det, ratio in rows:
        print(f"| {name} | {threads} | {cv_m:.2f} ({cv_dec:.2f}) | {ours_m:.2f} ({dec:.2f}) "
              f"| {det:.2f} | {ratio:.2f}x | {(cv_m - cv_dec) / (ours_m - dec):.2f}x |")
    benchjson.write(args.json, "localize", begin, frames=len(files), runs=args.runs, rounds=args.rounds,
                    rows=[{"label": name, "overcam_threads": threads, "opencv_threads": cfg[0],
                           "opencv_ms": cv_m, "opencv_decode_ms": cv_dec, "overcam_ms": ours_m,
                           "overcam_decode_ms": dec, "overcam_detect_ms": det}
                          for (name, threads, cv_m, cv_dec, ours_m, dec, det, _), cfg in zip(rows, configs.values())])


if __name__ == "__main__":
    main()
