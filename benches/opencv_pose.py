#!/usr/bin/env python3
"""Marker pose timing, side by side: OpenCV from Python against overcam (single thread).

OpenCV: cv2.solvePnP(..., flags=SOLVEPNP_IPPE_SQUARE) called in a Python loop over 1000
marker corner sets (what a Python tracking script pays per marker, call overhead included),
cv2.solvePnPGeneric (both solutions and their errors, what overcam's solve_square returns),
and solvePnP followed by solvePnPRefineLM. overcam: `crates/overcam-tools/src/bin/bench_pose.rs` in release mode,
which prints JSON; it uses the same camera and the same marker generator.

Writes the table to BENCHMARKS-pose.md (section "Marker pose (issue 4)") unless --no-write;
with --json FILE the rates also go to a JSON file (benches/benchjson.py; read by
benches/report.py).

Usage: .venv/bin/python benches/opencv_pose.py [--seconds 1.0] [--no-build] [--no-write]
       [--json FILE]
"""

import argparse
import json
import math
import pathlib
import subprocess
import time

import cv2
import numpy as np

import benchjson

ROOT = pathlib.Path(__file__).resolve().parent.parent
K = np.array([[1400.0, 0.0, 962.0], [0.0, 1395.0, 541.0], [0.0, 0.0, 1.0]])
D = np.array([-0.30, 0.11, 0.0008, -0.0005, -0.02])
SIDE = 0.1


def square_points(side):
    h = side / 2.0
    return np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])


def markers():
    """The generator of crates/overcam-tools/src/bin/bench_pose.rs, step for step."""
    obj = square_points(SIDE)
    out = []
    k = 0
    while len(out) < 1000:
        k += 1

        def f(a, m):
            return ((k * a) % (1 << 32) % 1000) / 1000.0 * m

        depth = 0.5 + f(7919, 2.0)
        tvec = np.array([(f(104729, 1.6) - 0.8) * depth, (f(1299, 0.9) - 0.45) * depth, depth])
        tilt = f(31, 0.87)
        rvec = np.array([math.pi + tilt * 0.6, tilt * 0.8, f(17, 0.5)])
        px, _ = cv2.projectPoints(obj, rvec, tvec, K, D)
        px = px.reshape(4, 2)
        if np.all((px[:, 0] > 0) & (px[:, 0] < 1919) & (px[:, 1] > 0) & (px[:, 1] < 1079)):
            out.append(np.ascontiguousarray(px, dtype=np.float64))
    return out


def rate(sets, seconds, fn):
    start = time.perf_counter()
    n = 0
    while time.perf_counter() - start < seconds:
        for c in sets:
            fn(c)
        n += len(sets)
    return n / (time.perf_counter() - start)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=1.0)
    ap.add_argument("--no-build", action="store_true", help="use the already built release example")
    ap.add_argument("--no-write", action="store_true", help="only print, do not write BENCHMARKS-pose.md")
    ap.add_argument("--json", help="also write the rates to this JSON file")
    args = ap.parse_args()
    begin = benchjson.start()
    cv2.setNumThreads(1)
    sets = markers()
    obj = square_points(SIDE)
    flag = cv2.SOLVEPNP_IPPE_SQUARE

    def refined(c):
        _, r, t = cv2.solvePnP(obj, c, K, D, flags=flag)
        cv2.solvePnPRefineLM(obj, c, K, D, r, t)

    cv = {
        "solvePnP": rate(sets, args.seconds, lambda c: cv2.solvePnP(obj, c, K, D, flags=flag)),
        "solvePnPGeneric": rate(sets, args.seconds, lambda c: cv2.solvePnPGeneric(obj, c, K, D, flags=flag)),
        "refined": rate(sets, args.seconds, refined),
    }
    if not args.no_build:
        subprocess.run(["cargo", "build", "--release", "-p", "overcam-tools", "--bin", "bench_pose"], cwd=ROOT, check=True)
    exe = ROOT / "target" / "release" / "bench_pose"
    ours = json.loads(subprocess.run([str(exe), str(args.seconds)], check=True, capture_output=True, text=True).stdout)

    def row(name, cv_rate, our_rate, our_name):
        return (f"| {name} | {cv_rate:,.0f} | {1e6 / cv_rate:.2f} | {our_name} | {our_rate:,.0f} | "
                f"{1e6 / our_rate:.2f} | {our_rate / cv_rate:.1f}x |")

    lines = [
        "## Marker pose (issue 4)",
        "",
        f"Single thread, 1000 square markers (10 cm, 0.5-2.5 m, tilted up to 50°, over the whole "
        f"image) seen by a 1080p camera with k1 = -0.30; OpenCV {cv2.__version__} called from Python "
        f"(`cv2.setNumThreads(1)`, call overhead included: that is what a Python tracker pays), "
        f"overcam from Rust (`crates/overcam-tools/src/bin/bench_pose.rs`, release).",
        "",
        "| OpenCV call | poses/s | µs/pose | overcam call | poses/s | µs/pose | speed-up |",
        "|---|---|---|---|---|---|---|",
        row("`solvePnP(IPPE_SQUARE)`", cv["solvePnP"], ours["square_parity"]["poses_per_s"],
            "`solve_square` parity"),
        row("`solvePnPGeneric(IPPE_SQUARE)`", cv["solvePnPGeneric"], ours["square_parity"]["poses_per_s"],
            "`solve_square` parity"),
        row("`solvePnPGeneric(IPPE_SQUARE)`", cv["solvePnPGeneric"], ours["square_accurate"]["poses_per_s"],
            "`solve_square` accurate"),
        row("`solvePnP` + `solvePnPRefineLM`", cv["refined"], ours["square_parity_refined"]["poses_per_s"],
            "`solve_square` + `refine_pair` (both solutions)"),
        "",
        "overcam's `solve_square` returns both solutions with their pixel errors (as "
        "`solvePnPGeneric`); `refine_pair` refines both solutions, OpenCV's row refines one.",
        "",
        "Command: `.venv/bin/python benches/opencv_pose.py` (criterion: `cargo bench --bench pose`).",
        "",
    ]
    text = "\n".join(lines)
    pairs = [("`solvePnP(IPPE_SQUARE)`", "solvePnP", "`solve_square` parity", "square_parity"),
             ("`solvePnPGeneric(IPPE_SQUARE)`", "solvePnPGeneric", "`solve_square` parity", "square_parity"),
             ("`solvePnPGeneric(IPPE_SQUARE)`", "solvePnPGeneric", "`solve_square` accurate", "square_accurate"),
             ("`solvePnP` + `solvePnPRefineLM`", "refined", "`solve_square` + `refine_pair` (both solutions)",
              "square_parity_refined")]
    benchjson.write(args.json, "pose", begin, seconds=args.seconds, markers=len(sets),
                    rows=[{"opencv_call": a, "overcam_call": c, "opencv_poses_per_s": cv[b],
                           "overcam_poses_per_s": ours[d]["poses_per_s"]} for a, b, c, d in pairs])
    if not args.no_write:
        (ROOT / "BENCHMARKS-pose.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
