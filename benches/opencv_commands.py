#!/usr/bin/env python3
"""Whole commands as users run them, side by side: `overcam <command> FILES...` (the release
binary, the whole process: start-up, decoding, the work, printing or writing the outputs)
against the same steps in OpenCV's Python API on the same files, 1 and 2 threads.

- detect: the ArUco photos of kerbaljeb-webcam-aruco-4x4 (JPEG, one 140x174 crop and 1920x1080
  frames). overcam `detect --dict 4x4_50 --threads T FILES` (cornerSubPix refinement, its
  default) against `imread(IMREAD_GRAYSCALE)` + `ArucoDetector(DICT_4X4_50,
  CORNER_REFINE_SUBPIX).detectMarkers` per file.
- undistort: the 1920x1080 frames of the same set with the author's calibration
  (meta/camera.yaml). overcam `undistort --calib camera.yaml --threads T -o DIR FILES` (JPEG
  out) against `imread` (colour) + `undistort` + `imwrite` (JPEG, OpenCV's default quality 95).
- chessboard: the shared chessboard sets of `set.json` kind chessboard, ordinary lenses
  (kerbaljeb-webcam-chessboard, opencv-samples-left, udacity-carnd-camera-cal). overcam
  `chessboard --board CxR --threads T FILES` against `imread(IMREAD_GRAYSCALE)` +
  `findChessboardCorners(ADAPTIVE_THRESH | NORMALIZE_IMAGE)` + `cornerSubPix(11x11, 30, 0.001)`
  (overcam's default half-window) per file.

OpenCV is timed inside this process around its loop only (interpreter start-up and
`import cv2` left out, in its favour), with `cv2.setNumThreads(T)`; overcam as the wall time
of the whole process. Runs alternate (OpenCV, overcam, OpenCV, ...) so that load from other
processes hits both alike; the median of --runs runs is reported with the ratio
OpenCV / overcam (above 1: overcam faster; the goal of issue 24 is at least 2).

Usage (from the crate root, after `cargo build --release -p overcam-cli`):
  .venv/bin/python benches/opencv_commands.py [--data ../shared/data] [--runs 3] [--json FILE]
"""

import argparse
import json
import os
import pathlib
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

import cv2

import benchjson

ROOT = pathlib.Path(__file__).resolve().parent.parent
CHESS_SETS = ("kerbaljeb-webcam-chessboard", "opencv-samples-left", "udacity-carnd-camera-cal")


def images(folder):
    return sorted(p for p in folder.iterdir() if p.suffix.lower() in (".jpg", ".jpeg", ".png"))


def overcam_seconds(exe, args):
    t = time.perf_counter()
    subprocess.run([str(exe), *map(str, args)], check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t


def opencv_detect(files):
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    det = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50), params)
    n = 0
    for f in files:
        corners, ids, _ = det.detectMarkers(cv2.imread(str(f), cv2.IMREAD_GRAYSCALE))
        n += 0 if ids is None else len(ids)
    return n


def opencv_undistort(files, k, d, out):
    for f in files:
        cv2.imwrite(str(out / f.name), cv2.undistort(cv2.imread(str(f), cv2.IMREAD_COLOR), k, d))


def opencv_chessboard(files, size):
    found = 0
    crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 0.001)
    for f in files:
        g = cv2.imread(str(f), cv2.IMREAD_GRAYSCALE)
        ok, c = cv2.findChessboardCorners(g, size, cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE)
        if ok:
            cv2.cornerSubPix(g, c, (11, 11), (-1, -1), crit)
            found += 1
    return found


def timed(fn):
    t = time.perf_counter()
    fn()
    return time.perf_counter() - t


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", default=os.environ.get("OVERCAM_DATA", str(ROOT.parent / "shared" / "data")))
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--json")
    args = ap.parse_args()
    begin = benchjson.start()
    data = pathlib.Path(args.data)
    exe = ROOT / "target" / "release" / "overcam"
    if not exe.is_file():
        sys.exit(f"{exe} is missing: cargo build --release -p overcam-cli")

    aruco = data / "kerbaljeb-webcam-aruco-4x4"
    aruco_set = json.loads((aruco / "set.json").read_text())["images"]
    detect_files = [aruco / n for n in sorted(aruco_set)]
    undist_files = [aruco / n for n in sorted(aruco_set) if "intrinsics" in aruco_set[n]]
    calib = aruco / "meta" / "camera.yaml"
    fs = cv2.FileStorage(str(calib), cv2.FILE_STORAGE_READ)
    k, d = fs.getNode("camera_matrix").mat(), fs.getNode("distortion_coefficients").mat()
    fs.release()
    chess = []
    for name in CHESS_SETS:
        folder = data / name
        spec = json.loads((folder / "set.json").read_text())
        chess.append((name, images(folder), tuple(spec["pattern_size"])))

    tmp = pathlib.Path(tempfile.mkdtemp(prefix="overcam-commands-"))
    rows = []
    try:
        for threads in (1, 2):
            cv2.setNumThreads(threads)
            t = str(threads)
            cases = [
                ("detect", f"`overcam detect --dict 4x4_50` over {len(detect_files)} JPEGs",
                 lambda: opencv_detect(detect_files),
                 ["detect", "--dict", "4x4_50", "--threads", t, *detect_files]),
                ("undistort", f"`overcam undistort` {len(undist_files)} JPEGs 1920x1080 → JPEG",
                 lambda: opencv_undistort(undist_files, k, d, tmp / "cv"),
                 ["undistort", "--calib", calib, "--threads", t, "-o", str(tmp / "oc") + "/", *undist_files]),
            ]
            for name, files, size in chess:
                cases.append((f"chessboard {name}", f"`overcam chessboard --board {size[0]}x{size[1]}` "
                              f"over {len(files)} images of {name}",
                              lambda files=files, size=size: opencv_chessboard(files, size),
                              ["chessboard", "--board", f"{size[0]}x{size[1]}", "--threads", t, *files]))
            for key, label, cv_fn, oc_args in cases:
                (tmp / "cv").mkdir(exist_ok=True)
                cv_times, oc_times = [], []
                for _ in range(args.runs):
                    cv_times.append(timed(cv_fn))
                    oc_times.append(overcam_seconds(exe, oc_args))
                row = {"command": key, "label": label, "threads": threads,
                       "opencv_s": statistics.median(cv_times), "overcam_s": statistics.median(oc_times)}
                rows.append(row)
                print(f"{label}, {threads} thread(s): OpenCV {row['opencv_s']:.3f} s, overcam "
                      f"{row['overcam_s']:.3f} s, ratio {row['opencv_s'] / row['overcam_s']:.2f}x", flush=True)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    benchjson.write(args.json, "commands", begin, runs=args.runs, rows=rows)


if __name__ == "__main__":
    main()
