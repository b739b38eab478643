#!/usr/bin/env python3
"""Assembles BENCHMARKS.md from one run of scripts/bench-all.sh.

Two commands, both run by scripts/bench-all.sh with the OpenCV venv's Python:

  report.py machine --out RUN/machine.json [--quick]
      at the start of the run: date and load average, CPU, memory, kernel, rustc/cargo, the
      overcam commit (and whether the tree is dirty), Python, numpy, cv2, and the versions of
      the main crates in Cargo.lock;
  report.py render --dir RUN --out BENCHMARKS.md
      at the end: reads RUN/machine.json, RUN/steps.tsv (one line per step: name, seconds,
      exit status), the JSON of every `benches/opencv_*.py --json`, the output of the accuracy
      tests (RUN/test_*.log, target/detect_truth.json copied to RUN) and the optional peer
      section (RUN/peers.md), and writes the whole file. Every ratio and every verdict is
      computed here from those numbers; the only fixed text is what each section compares.

A third, run by scripts/bench-before-after.sh:

  report.py compare --before RUN1 --after RUN2 --out FILE
      every comparison of two runs side by side: ratios, overcam's and OpenCV's times, the
      verdicts that changed.

Ratios are OpenCV / overcam for times (and overcam / OpenCV for rates): above 1, overcam is
faster; the speed goal is 2. For accuracy the ratio is OpenCV's error / overcam's error: the
goal is 1 (at least as accurate as OpenCV).
"""

import argparse
import datetime
import json
import os
import pathlib
import platform
import re
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parent.parent
SPEED_GOAL = 2.0
ACCURACY_GOAL = 1.0
# The ties of tests/pose_truth.rs (none since 2026-12-14: NO_WORSE on every statistic) and
# tests/calibrate_truth.rs (CLOSENESS_SLACK_REL, CLOSENESS_SLACK_PX): within them the two
# sides reached the same answer.
POSE_TIE = 1.0
POSE_T_TIE = 1.0
CAL_SLACK_REL = 1e-7
CAL_SLACK_PX = 1e-3
CRATES = ("image", "imageproc", "nalgebra", "rayon")


def sh(*cmd):
    try:
        return subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT).stdout.strip()
    except OSError:
        return ""


def utc_now():
    return datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M:%S UTC")


def loadavg():
    return " ".join(pathlib.Path("/proc/loadavg").read_text().split()[:3])


def lock_versions():
    """Versions of CRATES in Cargo.lock (a crate may appear more than once)."""
    out = {c: [] for c in CRATES}
    text = (ROOT / "Cargo.lock").read_text()
    for m in re.finditer(r'\[\[package\]\]\nname = "([^"]+)"\nversion = "([^"]+)"', text):
        if m.group(1) in out:
            out[m.group(1)].append(m.group(2))
    return {k: ", ".join(v) or "not in Cargo.lock" for k, v in out.items()}


def gib(kb):
    """'24683612 kB' as '23.5 GiB'."""
    try:
        return f"{int(kb.split()[0]) / 2**20:.1f} GiB"
    except (AttributeError, ValueError, IndexError):
        return "?"


def machine(args):
    import cv2
    import numpy

    lscpu = {}
    for line in sh("lscpu").splitlines():
        if ":" in line:
            k, v = line.split(":", 1)
            lscpu[k.strip()] = v.strip()
    mem = {}
    for line in pathlib.Path("/proc/meminfo").read_text().splitlines():
        k, v = line.split(":", 1)
        mem[k] = v.strip()
    dirty = sh("git", "status", "--porcelain", "--untracked-files=no")
    info = {
        "quick": args.quick,
        "command": args.command,
        "start_utc": utc_now(),
        "start_epoch": datetime.datetime.now(datetime.timezone.utc).timestamp(),
        "load_start": loadavg(),
        "cpu": lscpu.get("Model name", platform.processor() or "unknown"),
        "cpu_family_model": f"family {lscpu.get('CPU family', '?')} model {lscpu.get('Model', '?')}",
        "sockets_cores_threads": f"{lscpu.get('Socket(s)', '?')} socket(s), {lscpu.get('Core(s) per socket', '?')} "
                                 f"core(s) per socket, {lscpu.get('Thread(s) per core', '?')} thread(s) per core",
        "hypervisor": lscpu.get("Hypervisor vendor", "none"),
        "nproc": sh("nproc"),
        "mem_total": gib(mem.get("MemTotal")),
        "mem_available": gib(mem.get("MemAvailable")),
        "kernel": sh("uname", "-srm"),
        "rustc": sh("rustc", "-V"),
        "cargo": sh("cargo", "-V"),
        "commit": sh("git", "rev-parse", "HEAD"),
        "commit_subject": sh("git", "log", "-1", "--format=%s"),
        "dirty": [line for line in dirty.splitlines() if line.strip()],
        "python": platform.python_version(),
        "numpy": numpy.__version__,
        "cv2": cv2.__version__,
        "crates": lock_versions(),
    }
    pathlib.Path(args.out).write_text(json.dumps(info, indent=1))


# ---------------------------------------------------------------------------------------------
# Helpers for rendering


def fmt(v, d=2):
    return f"{v:.{d}f}"


def ratio_str(r):
    return f"{r:.2f}x"


class Summary:
    """Every comparison of the run, for the table at the top."""

    def __init__(self):
        self.rows = []  # (section, kind, label, ratio, goal text, met)
        self.missing = []  # sections without results
        self.times = {}  # (section, label) -> (OpenCV, overcam) in milliseconds, for `compare`

    def speed(self, section, label, opencv, overcam, unit_ms=1.0):
        """Times of one call (smaller is faster); `unit_ms` converts them to milliseconds."""
        r = opencv / overcam if overcam > 0 else float("inf")
        self.times[(section, label)] = (opencv * unit_ms, overcam * unit_ms)
        self.rows.append((section, "speed", label, r, f"{SPEED_GOAL:g}x", r >= SPEED_GOAL))
        return r

    def accuracy(self, section, label, opencv_err, overcam_err, tie=1.0, slack=0.0):
        """Errors (smaller is better). Met when overcam's is at most OpenCV's times `tie` plus
        `slack` (the tolerance of the test that asserts it, where the test allows one)."""
        if overcam_err == 0:
            r = float("inf") if opencv_err > 0 else 1.0
        else:
            r = opencv_err / overcam_err
        met = overcam_err <= opencv_err * tie + slack
        goal = "≥ 1x" + (f" (tie {tie:g})" if tie != 1.0 else "") + (f" (slack {slack:g})" if slack else "")
        self.rows.append((section, "accuracy", label, r, goal, met))
        return r, met

    def boolean(self, section, label, ok, detail):
        """An accuracy check that is not a ratio (recall, false positives, ids)."""
        self.rows.append((section, "check", f"{label} ({detail})", None, "", ok))
        return ok


def verdict(pairs, goal=SPEED_GOAL):
    """'met' or 'NOT met (1 thread 1.92x)' for a list of (config, ratio)."""
    bad = [(c, r) for c, r in pairs if not r >= goal]
    if not bad:
        return "met"
    return "**NOT met** (" + ", ".join(f"{c} {ratio_str(r)}" if c else ratio_str(r) for c, r in bad) + ")"


def from_key(line, key):
    """The part of a test's output line from `key` on (libtest's progress dots and "test x ... "
    can precede it on the same line)."""
    return line[line.index(key):].strip()


def load_json(run, name):
    p = run / name
    if not p.is_file():
        return None
    try:
        return json.loads(p.read_text())
    except json.JSONDecodeError:
        return None


def measured_note(d):
    return (f"Measured in {d['elapsed_s']:.0f} s, load average {d['load_before'][0]:.2f} before and "
            f"{d['load_after'][0]:.2f} after (1-minute).")


def missing(title, step, steps, summ):
    summ.missing.append(title)
    st = steps.get(step)
    why = "the step did not run" if st is None else f"the step failed (exit {st[1]}, see its log in the run folder)"
    return [f"## {title}", "", f"**Missing from this run**: {why}.", ""]


# ---------------------------------------------------------------------------------------------
# Speed sections


def sec_undistort(run, steps, summ):
    d = load_json(run, "undistort.json")
    title = "Undistortion"
    if d is None:
        return missing(title, "undistort", steps, summ)
    n = d["threads_all"]
    out = [f"## {title}", "",
           f"One {d['size'][0]}x{d['size'][1]} photo (`kerbaljeb-webcam-aruco-4x4/aruco_near.jpg`) and the "
           "webcam calibration it was taken with (5 coefficients, strong barrel distortion), newK = K. "
           "OpenCV is called from Python (`cv2.setNumThreads(1)`, then the default); overcam is the release "
           "build of `crates/overcam-tools/src/bin/bench_undistort.rs` (a rayon pool of one thread, then the default pool). Both run "
           "alternating in one script; each figure is the median over "
           f"{d['runs']} runs of the median of {d['reps']} calls (ms).", "",
           f"| operation | OpenCV 1 thread | overcam 1 thread | ratio | OpenCV {n} threads | overcam {n} threads "
           "| ratio | goal ≥ 2x |",
           "|---|---:|---:|---:|---:|---:|---:|---|"]
    for row in d["rows"]:
        a, b = row["1"], row["all"]
        r1 = summ.speed("Undistortion", f"{row['label']}, 1 thread", a["opencv_ms"], a["overcam_ms"])
        ra = summ.speed("Undistortion", f"{row['label']}, {n} threads", b["opencv_ms"], b["overcam_ms"])
        out.append(f"| {row['label']} | {fmt(a['opencv_ms'])} | {fmt(a['overcam_ms'])} | {ratio_str(r1)} | "
                   f"{fmt(b['opencv_ms'])} | {fmt(b['overcam_ms'])} | {ratio_str(ra)} | "
                   f"{verdict([('1 thread', r1), (f'{n} threads', ra)])} |")
    out += ["",
            "What the rows compare:",
            "- **remap** is the per-frame cost: the map is built once (OpenCV `initUndistortRectifyMap`, overcam "
            "`Undistorter::new`), then every frame is remapped (INTER_LINEAR, BORDER_CONSTANT). Both sides produce "
            "bit-identical images (`tests/opencv_remap.rs`).",
            "- **map** rows compare only the map computation (float map, and the fixed-point map that "
            "`cv2.undistort` uses).",
            "- **prepare once** is `Undistorter::new`: the map plus the remap table that makes the per-frame remap "
            "fast; it is paid once per camera.",
            "- **one-shot** is `cv2.undistort`, which rebuilds its map on every call, against `Undistorter::new` "
            "plus one remap (the CLI builds the `Undistorter` once per camera and reuses it).",
            "",
            "Command: `.venv/bin/python benches/opencv_undistort.py --data DATA "
            f"--reps {d['reps']} --runs {d['runs']} --no-build`. {measured_note(d)}", ""]
    return out


def sec_detect(run, steps, summ):
    d = load_json(run, "detect.json")
    title = "Marker detection"
    if d is None:
        return missing(title, "detect", steps, summ)
    th = d["threads"]["default"]
    out = [f"## {title}", "",
           f"OpenCV {d['opencv']} (`cv2.aruco.ArucoDetector(dict, DetectorParameters()).detectMarkers(gray)`, called "
           "from Python) against overcam (`Detector::new(dict, DetectorParameters::default()).detect(&gray)`, "
           "`crates/overcam-tools/src/bin/bench_detect.rs`, release). Default parameters on both sides (CORNER_REFINE_NONE), identical "
           "grey pixels (decoded by cv2, passed as PNG); 4K frames are 1080p photos upscaled by "
           "`cv2.resize(INTER_LINEAR)`. Per image: the median of "
           f"{d['runs']} calls after a warm-up, then the median over {d['rounds']} rounds (OpenCV and overcam "
           "alternate which goes first), then the mean over the images of the group (ms per image).", "",
           f"| images | n | OpenCV 1 thread | overcam 1 thread | ratio | OpenCV default ({th['opencv']} threads) | "
           f"overcam default pool ({th['overcam']} threads) | ratio | markers (OpenCV / overcam) | goal ≥ 2x |",
           "|---|---:|---:|---:|---:|---:|---:|---:|---|---|"]
    for g in d["groups"]:
        a, b = g["1"], g["default"]
        r1 = summ.speed(title, f"{g['label']}, 1 thread", a["opencv_ms"], a["overcam_ms"])
        rd = summ.speed(title, f"{g['label']}, {th['overcam']} threads", b["opencv_ms"], b["overcam_ms"])
        out.append(f"| {g['label']} | {g['n']} | {fmt(a['opencv_ms'])} | {fmt(a['overcam_ms'])} | {ratio_str(r1)} | "
                   f"{fmt(b['opencv_ms'])} | {fmt(b['overcam_ms'])} | {ratio_str(rd)} | "
                   f"{g['markers_opencv']} / {g['markers_overcam']} | "
                   f"{verdict([('1 thread', r1), (str(th['overcam']) + ' threads', rd)])} |")
    diffs = [im for im in d["images"] if im["ids_opencv"] != im["ids_overcam"]]
    summ.boolean(title, "ids found identical on every image", not diffs,
                 f"{len(d['images']) - len(diffs)} of {len(d['images'])} images")
    out += ["", "Ids found: " + ("identical on every image." if not diffs else f"**{len(diffs)} image(s) differ**:")]
    for im in diffs:
        out.append(f"- `{im['name']}`: OpenCV {im['ids_opencv']}, overcam {im['ids_overcam']}")
    out += ["", "<details><summary>Per image (ms, median of medians)</summary>", "",
            "| image | size | OpenCV 1 | overcam 1 | ratio | OpenCV default | overcam default | ratio | markers |",
            "|---|---|---:|---:|---:|---:|---:|---:|---:|"]
    for im in d["images"]:
        a, b = im["1"], im["default"]
        out.append(f"| `{im['name']}` | {im['size'][0]}x{im['size'][1]} | {fmt(a['opencv_ms'])} | "
                   f"{fmt(a['overcam_ms'])} | {ratio_str(a['opencv_ms'] / a['overcam_ms'])} | {fmt(b['opencv_ms'])} | "
                   f"{fmt(b['overcam_ms'])} | {ratio_str(b['opencv_ms'] / b['overcam_ms'])} | "
                   f"{len(im['ids_overcam'])} |")
    out += ["", "</details>", ""]
    st = d.get("stages")
    if st:
        one, dflt = st["configs"]["1"], st["configs"]["default"]
        out += [f"### Where the time goes: `{st['image']}` ({st['size'][0]}x{st['size'][1]})", "",
                f"Median of {st['calls']} calls each, after the table. overcam stages: one "
                "`adaptive_threshold_mean_inv_with` per window (OpenCV: `cv2.adaptiveThreshold` MEAN_C, BINARY_INV, "
                "C = 7), `find_candidates` (all windows: threshold + contours + polygons + grouping), "
                "`Detector::decode_groups` on its groups (bits, identification), and the full `detect`.", "",
                "| stage | OpenCV 1 thread | overcam 1 thread | OpenCV default | overcam default |",
                "|---|---:|---:|---:|---:|"]
        w1, wd = one["overcam"]["threshold_one_window"], dflt["overcam"]["threshold_one_window"]
        for j, w in enumerate(w1):
            out.append(f"| threshold, window {w['window']} | {fmt(one['opencv_threshold_ms'][j])} | {fmt(w['ms'])} | "
                       f"{fmt(dflt['opencv_threshold_ms'][j])} | {fmt(wd[j]['ms'])} |")
        out.append(f"| threshold, all windows (sum) | {fmt(sum(one['opencv_threshold_ms']))} | "
                   f"{fmt(sum(w['ms'] for w in w1))} | {fmt(sum(dflt['opencv_threshold_ms']))} | "
                   f"{fmt(sum(w['ms'] for w in wd))} |")
        out.append(f"| `find_candidates` ({one['overcam']['groups']} groups) | | "
                   f"{fmt(one['overcam']['find_candidates_ms'])} | | {fmt(dflt['overcam']['find_candidates_ms'])} |")
        out.append(f"| `decode_groups` | | {fmt(one['overcam']['decode_groups_ms'])} | | "
                   f"{fmt(dflt['overcam']['decode_groups_ms'])} |")
        out.append(f"| full detect | {fmt(one['opencv_detect_ms'])} | {fmt(one['overcam_detect_ms'])} | "
                   f"{fmt(dflt['opencv_detect_ms'])} | {fmt(dflt['overcam_detect_ms'])} |")
        out.append("")
    out += ["Command: `.venv/bin/python benches/opencv_detect.py --data DATA "
            f"--rounds {d['rounds']} --runs {d['runs']} --upscale {d['upscale']} --no-build --no-write`. "
            f"{measured_note(d)}", ""]
    return out


def sec_pose(run, steps, summ):
    d = load_json(run, "pose.json")
    title = "Marker pose"
    if d is None:
        return missing(title, "pose", steps, summ)
    out = [f"## {title}", "",
           f"Single thread, {d['markers']} square markers (10 cm, 0.5-2.5 m, tilted up to 50°, over the whole "
           "image) seen by a 1080p camera with k1 = -0.30; OpenCV called from Python in a loop "
           "(`cv2.setNumThreads(1)`, call overhead included: that is what a Python tracker pays), overcam from "
           f"Rust (`crates/overcam-tools/src/bin/bench_pose.rs`, release). Each rate is measured over {d['seconds']:g} s of repeated "
           "passes over the markers; ratio = overcam poses/s / OpenCV poses/s.", "",
           "| OpenCV call | poses/s | µs/pose | overcam call | poses/s | µs/pose | ratio | goal ≥ 2x |",
           "|---|---:|---:|---|---:|---:|---:|---|"]
    for row in d["rows"]:
        c, o = row["opencv_poses_per_s"], row["overcam_poses_per_s"]
        r = summ.speed(title, f"{row['opencv_call']} / {row['overcam_call']}", 1 / c, 1 / o, 1e3)
        out.append(f"| {row['opencv_call']} | {c:,.0f} | {1e6 / c:.2f} | {row['overcam_call']} | {o:,.0f} | "
                   f"{1e6 / o:.2f} | {ratio_str(r)} | {verdict([('', r)])} |")
    out += ["",
            "overcam's `solve_square` returns both solutions with their pixel errors (as `solvePnPGeneric`); "
            "`refine_pair` refines both solutions, OpenCV's row refines one.", "",
            f"Command: `.venv/bin/python benches/opencv_pose.py --seconds {d['seconds']:g} --no-build --no-write`. "
            f"{measured_note(d)}", ""]
    return out


def sec_chessboard(run, steps, summ):
    d = load_json(run, "chessboard.json")
    title = "Chessboard corners"
    if d is None:
        return missing(title, "chessboard", steps, summ)
    out = [f"## {title}", "",
           f"OpenCV {d['opencv']} `findChessboardCorners(gray, size, ADAPTIVE_THRESH | NORMALIZE_IMAGE)` (+ "
           "`cornerSubPix((11,11), (-1,-1), (EPS+MAX_ITER, 30, 0.001))` when found) against overcam's "
           "`find_chessboard` (+ `refine_corners`, 11 px half-window, the same criteria; "
           "`crates/overcam-tools/src/bin/bench_chessboard.rs`, release), on the same grey pixels (decoded by cv2, passed as PNG). "
           f"ms per image: per image the median of {d['runs']} calls after a warm-up, then the mean over the set. "
           "The board-free photos are `kerbaljeb-webcam-aruco-4x4/aruco_near.jpg` (1080p, markers and texture) "
           "and `ubiquity-fiducials-5x5/403.jpg` (1280x960, markers and clutter; issue 17 asks for a "
           "rejection under 5 ms at this size), searched for a 9x6 board; the uniform frame is grey 128 "
           "(rejection cost).", ""]
    if d.get("max_images"):
        out += [f"**Only the first {d['max_images']} images of each set (`--max-images`, a quick check).**", ""]
    for threads, head in (("1", "1 thread"), ("2", "2 threads (OpenCV's `setNumThreads(2)`, a rayon pool of 2)")):
        out += [f"#### {head}", "",
                "| images | n | OpenCV find | overcam find | ratio | OpenCV find+subpix | overcam find+subpix | ratio "
                "| found (OpenCV / overcam) | goal ≥ 2x |",
                "|---|---:|---:|---:|---:|---:|---:|---:|---|---|"]
        for g in d["groups"]:
            m = g[threads]
            rf = summ.speed(title, f"{g['label']}, find, {threads} thread(s)", m["opencv_find_ms"], m["overcam_find_ms"])
            rt = summ.speed(title, f"{g['label']}, find+subpix, {threads} thread(s)",
                            m["opencv_total_ms"], m["overcam_total_ms"])
            out.append(f"| {g['label']} | {g['n']} | {fmt(m['opencv_find_ms'])} | {fmt(m['overcam_find_ms'])} | "
                       f"{ratio_str(rf)} | {fmt(m['opencv_total_ms'])} | {fmt(m['overcam_total_ms'])} | "
                       f"{ratio_str(rt)} | {m['found_opencv']} / {m['found_overcam']} | "
                       f"{verdict([('find', rf), ('find+subpix', rt)])} |")
        out.append("")
    # At least OpenCV's classic count: overcam also finds the boards only findChessboardCornersSB
    # finds (which boards, and that each OpenCV board is among ours, is tests/opencv_chessboard.rs).
    found_all = all(g[t]["found_overcam"] >= g[t]["found_opencv"] for g in d["groups"] for t in ("1", "2"))
    summ.boolean(title, "boards found: at least as many as OpenCV's classic detector in every set", found_all,
                 "see the found column; which boards: tests/opencv_chessboard.rs, against classic and SB")
    out += [f"Command: `.venv/bin/python benches/opencv_chessboard.py --data DATA --runs {d['runs']} --no-build"
            + (f" --max-images {d['max_images']}" if d.get("max_images") else "") + f"`. {measured_note(d)}", ""]
    return out


def sec_charuco(run, steps, summ):
    d = load_json(run, "charuco.json")
    title = "ChArUco detection"
    if d is None:
        return missing(title, "charuco", steps, summ)
    out = [f"## {title}", "",
           f"OpenCV {d['opencv']} `CharucoDetector(board).detectBoard(gray)` (default parameters: markers, "
           "local-homography interpolation, cornerSubPix, minMarkers 2, checkMarkers) against overcam's "
           "`CharucoDetector::detect_board` with the same defaults (`crates/overcam-tools/src/bin/bench_charuco.rs`, "
           "release), on the same grey pixels (written by cv2 as PNG): the shared GoPro ChArUco photos and 1080p "
           f"views of a 12x9 board warped by fixed homographies. ms per image: the median of {d['runs']} calls "
           "after a warm-up, then the mean over the set. Issue 19's goal: at 1080p at most half of OpenCV's time.",
           "", "| images | n | threads | OpenCV ms | overcam ms | ratio | corners (OpenCV / overcam) | goal ≥ 2x |",
           "|---|---:|---:|---:|---:|---:|---|---|"]
    same = True
    for g in d["groups"]:
        for threads in ("1", "2"):
            m = g[threads]
            r = summ.speed(title, f"{g['label']}, {threads} thread(s)", m["opencv_ms"], m["overcam_ms"])
            same &= m["corners_opencv"] == m["corners_overcam"]
            out.append(f"| {g['label']} | {g['n']} | {threads} | {fmt(m['opencv_ms'])} | {fmt(m['overcam_ms'])} | "
                       f"{ratio_str(r)} | {m['corners_opencv']} / {m['corners_overcam']} | {verdict([('', r)])} |")
    summ.boolean(title, "ChArUco corners found: as many as OpenCV on every set", same,
                 "the ids themselves: tests/opencv_charuco.rs")
    out += ["", f"Command: `.venv/bin/python benches/opencv_charuco.py --no-build --runs {d['runs']}`. "
            f"{measured_note(d)}", ""]
    return out


def sec_calibrate(run, steps, summ):
    d = load_json(run, "calibrate.json")
    title = "Calibration, whole pipeline"
    if d is None:
        return missing(title, "calibrate", steps, summ)
    out = [f"## {title}", "",
           "Seconds from image files to camera matrix, median of "
           f"{d['runs']} run(s)" + "".join(f" ({x['label']}: {x['runs']} run(s))" for x in d["sets"]
                                          if x.get("runs", d["runs"]) != d["runs"]) + ". OpenCV: `cv2.imread` (grey) + `findChessboardCorners` + `cornerSubPix(30, 0.001)` per "
           "image with overcam calibrate's per-corner windows (a quarter of the distance to the nearest corner, "
           "4..11 px: the same work on both sides), then `calibrateCamera` (flags 0) on the views of the majority "
           "size, or on the fisheye sets `cv2.fisheye.calibrate` (RECOMPUTE_EXTRINSIC | FIX_SKEW) against "
           "`overcam calibrate --model fisheye`, in the Python process (`cv2.setNumThreads(1)`, or OpenCV's default pool of "
           f"{d.get('opencv_default_threads', '?')} threads). overcam: the whole "
           "`overcam calibrate --board B --square 1 --out FILE DIR` process (start-up, JPEG/PNG decoding, "
           "detection, sub-pixel, LM with standard deviations, writing the YAML), `RAYON_NUM_THREADS=1` or 2. "
           "The rendered sets are the 1080p images of `crates/overcam-tools/src/bin/render_chessboards.rs` (k1 = −0.38): its default "
           "20 views, and 100 views (`--views 100`, the issue's 100-view set; its first 20 views are the 20-view "
           "set's).", ""]
    if d.get("max_images"):
        out += [f"**Only the first {d['max_images']} images of each set (`--max-images`, a quick check).**", ""]
    out += ["| set | images (used OpenCV / overcam) | OpenCV 1 thread | overcam 1 thread | ratio | "
            "OpenCV default threads | overcam 2 threads | ratio | RMS OpenCV / overcam | goal ≥ 2x |",
            "|---|---|---:|---:|---:|---:|---:|---:|---|---|"]
    for s in d["sets"]:
        if "error" in s:
            summ.boolean(title, f"{s['label']}: calibrated by both", False, s["error"])
            out.append(f"| {s['label']} | {s['images']} | **failed**: {s['error']} | | | | | | | |")
            continue
        if "opencv_error" in s:
            # OpenCV cannot calibrate this set: overcam's time alone, no ratio, the reason.
            out.append(f"| {s['label']} | {s['images']} (- / {s['used_overcam']}) | OpenCV fails: "
                       f"{s['opencv_error']} | {fmt(s['1']['overcam_s'], 3)} | - | - | "
                       f"{fmt(s['default']['overcam_s'], 3)} | - | - / {s['rms_overcam']:.4f} | "
                       "OpenCV cannot |")
            continue
        a, b = s["1"], s["default"]
        r1 = summ.speed(title, f"{s['label']}, 1 thread", a["opencv_s"], a["overcam_s"], 1e3)
        r2 = summ.speed(title, f"{s['label']}, 2 threads", b["opencv_s"], b["overcam_s"], 1e3)
        once = " †" if s.get("opencv_default_is_1_thread") else ""
        out.append(f"| {s['label']} | {s['images']} ({s['used_opencv']} / {s['used_overcam']}) | "
                   f"{fmt(a['opencv_s'], 3)} | {fmt(a['overcam_s'], 3)} | {ratio_str(r1)} | {fmt(b['opencv_s'], 3)}{once} | "
                   f"{fmt(b['overcam_s'], 3)} | {ratio_str(r2)} | {s['rms_opencv']:.4f} / {s['rms_overcam']:.4f} | "
                   f"{verdict([('1 thread', r1), ('2 threads', r2)])}"
                   + (" (OpenCV's answer diverged: its RMS is over 10x overcam's)"
                      if s["rms_opencv"] > 10 * s["rms_overcam"] else "") + " |")
    out += [""]
    if any(s.get("opencv_default_is_1_thread") for s in d["sets"]):
        out += [f"† OpenCV timed once, with 1 thread, on sets of more than {d.get('opencv_once_over')} images "
                "(`--opencv-once-over`): that time fills both OpenCV columns. On these 1080p renders nearly all of "
                "OpenCV's time is `findChessboardCorners`, which gains nothing from its thread pool (the 20-view set "
                "takes the same time with 1 and 2 threads), and one OpenCV run of the 100-view set takes minutes.", ""]
    out += ["The single-thread time of the photo sets includes JPEG decoding (zune-jpeg straight to luma against "
            "OpenCV's libjpeg-turbo) and process start-up; the calibration from fixed corners alone is the criterion bench "
            "`cargo bench --bench calibrate`.", "",
            f"Command: `.venv/bin/python benches/opencv_calibrate.py --data DATA --runs {d['runs']}"
            + (f" --rendered-runs {d['rendered_runs']}" if d.get("rendered_runs") else "")
            + (f" --opencv-once-over {d['opencv_once_over']}" if d.get("opencv_once_over") else "")
            + (f" --max-images {d['max_images']}" if d.get("max_images") else "") + f"`. {measured_note(d)}", ""]
    return out


def sec_localize(run, steps, summ):
    d = load_json(run, "localize.json")
    title = "Localization end to end"
    if d is None:
        return missing(title, "localize", steps, summ)
    out = [f"## {title}", "",
           f"Per 1080p frame of the rendered arena ({d['frames']} PNG frames of `crates/overcam-tools/src/bin/render_arena.rs`, "
           f"{d['runs']} runs, {d['rounds']} rounds, median). OpenCV's pipeline: `cv2.imdecode` (the PNG bytes in "
           "memory, both sides) + `ArucoDetector` (CORNER_REFINE_SUBPIX) + `solvePnP(IPPE_SQUARE)` for the world and "
           "robot markers + the rigid transform; overcam's: PNG decode + `Localizer::process` (detection, edge "
           "refinement, floor-plane flip choice, planar fit, world fusion, covariance; "
           "`crates/overcam-tools/src/bin/bench_localize.rs`, release).", "",
           "| config | OpenCV threads | overcam threads | OpenCV ms (PNG decode part) | overcam ms (PNG decode part) "
           "| overcam detector alone ms | ratio | ratio without decode | goal ≥ 2x |",
           "|---|---:|---:|---|---|---:|---:|---:|---|"]
    for row in d["rows"]:
        r = summ.speed(title, f"{row['label']}", row["opencv_ms"], row["overcam_ms"])
        rn = summ.speed(title, f"{row['label']}, without decode", row["opencv_ms"] - row["opencv_decode_ms"],
                        row["overcam_ms"] - row["overcam_decode_ms"])
        out.append(f"| {row['label']} | {row['opencv_threads']} | {row['overcam_threads']} | {fmt(row['opencv_ms'])} "
                   f"({fmt(row['opencv_decode_ms'])}) | {fmt(row['overcam_ms'])} ({fmt(row['overcam_decode_ms'])}) | "
                   f"{fmt(row['overcam_detect_ms'])} | {ratio_str(r)} | {ratio_str(rn)} | "
                   f"{verdict([('end to end', r), ('without decode', rn)])} |")
    out += ["", f"Command: `.venv/bin/python benches/opencv_localize.py --frames {d['frames']} --runs {d['runs']} "
            f"--rounds {d['rounds']} --no-build`. {measured_note(d)}", ""]
    return out


def sec_commands(run, steps, summ):
    d = load_json(run, "commands.json")
    title = "Whole commands, as users run them"
    if d is None:
        return missing(title, "commands", steps, summ)
    out = [f"## {title}", "",
           "The release binary over folders of real photos, the whole process (start-up, decoding, the work, "
           "the outputs), against the same steps in OpenCV's Python API on the same files in one process "
           "(`imread`, the call, `imwrite` where a file is written; interpreter start-up and `import cv2` left "
           "out, in OpenCV's favour), `--threads T` against `cv2.setNumThreads(T)`, runs alternating, median "
           f"of {d['runs']} (`benches/opencv_commands.py`, its docstring says what each side does). Issue 24's "
           "goal: at most half of OpenCV's time.", "",
           "| command | threads | OpenCV s | overcam s | ratio | goal ≥ 2x |",
           "|---|---:|---:|---:|---:|---|"]
    for row in d["rows"]:
        r = summ.speed(title, f"{row['command']}, {row['threads']} thread(s)", row["opencv_s"], row["overcam_s"],
                       unit_ms=1e3)
        out.append(f"| {row['label']} | {row['threads']} | {fmt(row['opencv_s'], 3)} | {fmt(row['overcam_s'], 3)} | "
                   f"{ratio_str(r)} | {verdict([('', r)])} |")
    out += ["", f"Command: `.venv/bin/python benches/opencv_commands.py --runs {d['runs']}`. {measured_note(d)}", ""]
    return out


# ---------------------------------------------------------------------------------------------
# Accuracy sections (from the tests' output)


def test_status(steps, step):
    st = steps.get(step)
    if st is None:
        return "did not run"
    return "passed" if st[1] == 0 else f"**FAILED** (exit {st[1]}: an assertion broke; see `{step}.log`)"


def sec_detect_truth(run, steps, summ):
    title = "Detection against ground truth (rendered views)"
    d = load_json(run, "detect_truth.json")
    if d is None:
        return missing(title, "test_detect_truth", steps, summ)
    out = [f"## {title}", "",
           "`cargo test -p overcam-tests --test truth -- detect_truth:: --nocapture` (test profile; " + test_status(steps, "test_detect_truth")
           + "). The views of `crates/overcam-tools/src/bin/render_views.rs` (1-3 markers each, 20-300 px, tilt 0-70°; 4x4_50, "
           "5x5_100, 6x6_250, apriltag_36h11, aruco_original; 640x480 / 800x600 / 1920x1080, barrel distortion "
           "on half of them; noise, blur, lighting gradients, vignetting; plus marker-free images of clutter, "
           "wood, value noise and checkers), OpenCV's detections from `tests/opencv/xc_renders.py` on the same "
           "PNGs. Both detectors use default parameters, with refinement none, subpix and contour. Corner "
           "errors are raw distances to the exact outer corners of the black square (integer contour corners "
           "sit about 0.5 px inside). A marker counts for recall when all its corners are at least 5 px inside "
           "the image.", "",
           d["table_markdown"].strip(), ""]
    methods = {m["method"]: m["total"] for m in d["methods"]}
    checks = []
    for r in ("none", "subpix", "contour"):
        o, c = methods.get(f"overcam {r}"), methods.get(f"opencv {r}")
        if not o or not c:
            continue
        ok = summ.boolean(title, f"recall {r} ≥ OpenCV's", o["recall"] >= c["recall"],
                          f"{o['recall']:.4f} vs {c['recall']:.4f}")
        checks.append(f"- recall, refinement {r}: overcam {o['recall']:.4f}, OpenCV {c['recall']:.4f}: "
                      + ("met" if ok else "**NOT met**"))
        ok = summ.boolean(title, f"false positives on marker-free images {r} ≤ OpenCV's",
                          o["false_positives_marker_free"] <= c["false_positives_marker_free"],
                          f"{o['false_positives_marker_free']} vs {c['false_positives_marker_free']}")
        checks.append(f"- false positives on marker-free images, {r}: overcam {o['false_positives_marker_free']}, "
                      f"OpenCV {c['false_positives_marker_free']}: " + ("met" if ok else "**NOT met**"))
        rr, ok = summ.accuracy(title, f"mean corner error, {r}", c["corner_error_mean_px"],
                               o["corner_error_mean_px"])
        checks.append(f"- mean corner error, {r}: overcam {o['corner_error_mean_px']:.6f} px, OpenCV "
                      f"{c['corner_error_mean_px']:.6f} px (ratio {rr:.6f}): " + ("met" if ok else "**NOT met**"))
    cv_best = min((m["corner_error_mean_px"] for k, m in methods.items() if k.startswith("opencv")), default=None)
    if cv_best is not None and "overcam subpix" in methods:
        o = methods["overcam subpix"]["corner_error_mean_px"]
        rr, ok = summ.accuracy(title, "overcam subpix mean corner error vs OpenCV's best", cv_best, o)
        checks.append(f"- overcam default (subpix) mean corner error {o:.6f} px against OpenCV's best refinement "
                      f"{cv_best:.6f} px (ratio {rr:.6f}): " + ("met" if ok else "**NOT met**"))
    zero_fp = methods.get("overcam subpix", {}).get("false_positives_marker_free")
    if zero_fp is not None:
        summ.boolean(title, "no false positive on marker-free images (overcam subpix)", zero_fp == 0,
                     f"{zero_fp}")
        checks.append(f"- no false positive on marker-free images (issue 3, overcam subpix): {zero_fp}: "
                      + ("met" if zero_fp == 0 else "**NOT met**"))
    out += ["Goals (overcam at least as good as OpenCV, refinement by refinement):", ""] + checks + [""]
    return out


def parse_pose_tables(text):
    """[(title, [(method, [rot med, rot p95, t med, t p95])])] from pose_truth's printed tables."""
    tables, title, rows = [], None, None
    for line in text.splitlines():
        s = line.strip()
        if s.startswith("| method") or s.startswith("|---"):
            continue
        if s.startswith("|") and rows is not None:
            cells = [c.strip() for c in s.strip("|").split("|")]
            try:
                rows.append((cells[0], [float(c) for c in cells[1:5]]))
            except (ValueError, IndexError):
                pass
            continue
        if rows:
            tables.append((title, rows))
            rows = None
        if s and not s.startswith("test ") and not s.startswith("running"):
            title, rows = s, []
    if rows:
        tables.append((title, rows))
    return [t for t in tables if t[1]]


def sec_pose_truth(run, steps, summ):
    title = "Marker pose against ground truth"
    p = run / "test_pose_truth.log"
    if not p.is_file():
        return missing(title, "test_pose_truth", steps, summ)
    text = p.read_text()
    tables = parse_pose_tables(text)
    out = [f"## {title}", "",
           "`cargo test -p overcam-tests --test truth -- pose_truth:: --nocapture` (" + test_status(steps, "test_pose_truth") + "). Synthetic "
           "square markers (3-20 cm, 0.3-4 m, tilts up to 70°, anywhere in the image) seen by a distorted 1080p "
           "camera (k1 = −0.30), corner noise σ 0.1-1 px; the poses of `tests/opencv/xc_ippe.py` come with "
           "OpenCV's `solvePnPGeneric(IPPE_SQUARE)` and `solvePnPRefineLM` answers on the same corners. "
           "Rotation error in degrees, translation error in mm; median and p95.", ""]
    for t, rows in tables:
        out += [t, "", "| method | rot median ° | rot p95 ° | t median mm | t p95 mm |", "|---|---:|---:|---:|---:|"]
        for name, v in rows:
            out.append(f"| {name} | {v[0]:.4f} | {v[1]:.4f} | {v[2]:.3f} | {v[3]:.3f} |")
        out.append("")
    exact = next((line for line in text.splitlines() if "noise-free, " in line), None)
    if exact:
        out += ["- " + from_key(exact, "noise-free, "), ""]
    flip_line = next((line for line in text.splitlines() if "flipped (rotation error" in line), None)
    if flip_line:
        out += [from_key(flip_line, "flipped (rotation error"), ""]
    # Verdicts, with the tolerances of tests/pose_truth.rs: overcam accurate against OpenCV's
    # IPPE_SQUARE on the same corners (and refined against refined). Returned solution,
    # nearer solution and the poses where OpenCV's undistortion is biased: no worse
    # (POSE_TIE, POSE_T_TIE); flips no more often.
    checks = []
    names = ["rotation median", "rotation p95", "translation median", "translation p95"]
    for t, rows in tables:
        byname = dict(rows)
        if "xc_ippe" in t:
            kind, pairs = "returned solution", [("overcam accurate", "OpenCV IPPE_SQUARE"),
                                                ("overcam accurate + LM", "OpenCV IPPE_SQUARE + RefineLM")]
        elif "flip choice removed" in t:
            kind, pairs = "nearer solution", [("overcam accurate", "OpenCV IPPE_SQUARE")]
        elif "undistortion alone" in t:
            kind, pairs = "poses where OpenCV's undistortion is biased", [("overcam accurate", "OpenCV IPPE_SQUARE")]
        else:
            continue
        for ours, cv in pairs:
            if ours not in byname or cv not in byname:
                continue
            for k, n in enumerate(names):
                tie = POSE_TIE
                if kind.startswith("poses where"):
                    tie = 1.0 if k < 2 else POSE_T_TIE
                r, ok = summ.accuracy(title, f"{ours} vs {cv}, {kind}, {n}", byname[cv][k], byname[ours][k], tie=tie)
                if not ok:
                    checks.append(f"- {ours} against {cv}, {kind}, {n}: {byname[ours][k]} vs "
                                  f"{byname[cv][k]} (ratio {r:.4f}, tie {tie:g}): **NOT met**")
    if flip_line:
        f = dict((k.strip(), int(v)) for v, k in
                 [(m.group(2), m.group(1)) for m in re.finditer(r"([A-Za-z+ ]+?) (\d+)(?:,|;)", flip_line.split(":", 1)[1])])
        for ours, cv in (("accurate", "OpenCV"), ("accurate + LM", "OpenCV + RefineLM")):
            if ours in f and cv in f:
                ok = summ.boolean(title, f"flipped solutions, overcam {ours} ≤ {cv}", f[ours] <= f[cv],
                                  f"{f[ours]} vs {f[cv]}")
                if not ok:
                    checks.append(f"- flipped solutions, overcam {ours} {f[ours]} against {cv} {f[cv]}: **NOT met**")
    out += ["Goal (at least as accurate as OpenCV on the same corners, with the ties of `tests/pose_truth.rs`): "
            + ("met on every statistic above (overcam accurate against OpenCV IPPE_SQUARE, refined against "
               "refined, flips)." if not checks else "not met on:"), ""] + checks + ([""] if checks else [])
    return out


ROW_RE = re.compile(r"(?P<name>\S.*?)\s+n\s+(?P<n>\d+)\s+pos mm median (?P<pm>[\d.naN]+) p95 (?P<pp>[\d.naN]+) "
                    r"max (?P<px>[\d.naN]+)\s+yaw deg median (?P<ym>[\d.naN]+) p95 (?P<yp>[\d.naN]+) max (?P<yx>[\d.naN]+)")


def parse_localize_rows(text):
    """[(table, name, n, [pos median, p95, max, yaw median, p95, max])] from localize_truth's
    output; the table is "sequence", "opencv" or "map" after the line that introduces it."""
    rows, table = [], None
    for line in text.splitlines():
        if line.startswith("."):  # libtest's progress dot: a test ended
            table = None
        if "frames of 0.." in line:
            table = "sequence"
        elif "frames of target/renders/arena" in line:
            table = "opencv"
        m = ROW_RE.search(line)
        if m:
            name = m.group("name").split(" ... ")[-1].strip().lstrip(".")
            if name.startswith("test "):
                continue
            t = "map" if name.startswith("map,") else (table or "other")
            rows.append((t, name, int(m.group("n")),
                         [float(m.group(k)) for k in ("pm", "pp", "px", "ym", "yp", "yx")]))
    return rows


LOCALIZE_TABLES = (
    ("sequence", "Every frame of the 1020-frame sequence (the world marker covered in 600-629), overcam's variants:"),
    ("opencv", "Side by side with OpenCV on the frames of `target/renders/arena` (those where the world marker is "
               "visible, and the last row with every frame):"),
    ("map", "Three more floor markers, the world marker hidden (frames 600-629): the world comes from the others."),
    ("other", "Other rows:"),
)


def sec_localize_truth(run, steps, summ, quick):
    title = "Localization against ground truth"
    p = run / "test_localize_truth.log"
    if not p.is_file():
        return missing(title, "test_localize_truth", steps, summ)
    text = p.read_text()
    rows = parse_localize_rows(text)
    out = [f"## {title}", "",
           "`cargo test -p overcam-tests --test truth -- localize_truth:: --nocapture` (" + test_status(steps, "test_localize_truth") + "). "
           "The default arena of `crates/overcam-sim/src/arena.rs`: 1920x1080, f = 1400 px, k1 = −0.12, k2 = 0.08, 1.5 m above "
           "the floor, tilted 8° and turned 20° against the world marker, 5 cm DICT_4X4_50 markers, the robot's "
           "6 cm above the floor on a figure of eight, room lighting, blur, noise; the world marker is covered in "
           "frames 600-629. Errors in the floor plane (mm) and of the heading (degrees). The side-by-side rows "
           "use the frames of `target/renders/arena` and OpenCV's answers from `tests/opencv/xc_localize.py` "
           "(ArucoDetector subpix + solvePnP IPPE_SQUARE + rigid transform, and the original script's "
           "camera-frame subtraction) on the same PNGs, on the frames where OpenCV sees the world marker.", ""]
    if quick:
        out += ["**`--quick`: the 1020-frame sequence (`default_arena_meets_the_targets`) was skipped.**", ""]
    for key, head in LOCALIZE_TABLES:
        sel = [r for r in rows if r[0] == key]
        if not sel:
            continue
        out += [head, "", "| pipeline | frames | position median / p95 / max (mm) | yaw median / p95 / max (°) |",
                "|---|---:|---|---|"]
        for _, name, n, v in sel:
            out.append(f"| {name} | {n} | {v[0]:.3f} / {v[1]:.3f} / {v[2]:.3f} | {v[3]:.3f} / {v[4]:.3f} / "
                       f"{v[5]:.3f} |")
        out.append("")
    for line in text.splitlines():
        for key in ("script subtraction:", "frames of 0..", "frames of target/renders/arena"):
            if key in line:
                out += ["- " + line.split(" ... ")[-1].strip().lstrip(".")]
    out.append("")
    by = {name: v for t, name, _, v in rows if t == "opencv"}
    ours, cv = by.get("overcam (planar, fused, edges)"), by.get("opencv subpix + IPPE + rigid")
    if ours and cv:
        stats = ["position median", "position p95", "position max", "yaw median", "yaw p95", "yaw max"]
        res = []
        for k, n in enumerate(stats):
            r, ok = summ.accuracy(title, f"overcam default vs OpenCV rigid, {n}", cv[k], ours[k])
            res.append((n, r, ok))
        bad = [f"{n} (ratio {r:.2f})" for n, r, ok in res if not ok]
        out += ["Goal (overcam's default at least as accurate as the OpenCV pipeline on the same frames): "
                + ("met on all six statistics; OpenCV's error / overcam's: "
                   + ", ".join(f"{n} {r:.1f}x" for n, r, _ in res) + "." if not bad else "**NOT met** on " + ", ".join(bad)
                   + "."), ""]
    return out


CAL_PARAM_RE = re.compile(r"(\S+\.json) (fx|fy|cx|cy): truth ([\d.]+), ours ([\d.]+) \(rel err ([\d.e+-]+)\), "
                          r"OpenCV ([\d.]+) \(rel err ([\d.e+-]+)\)")
CAL_LENS_RE = re.compile(r"(\S+\.json): (\d+) views, lens model error to truth ([\d.]+) px \(OpenCV ([\d.]+) px\), "
                         r"rms ([\d.]+) \(OpenCV ([\d.]+)\)")


def sec_calibrate_truth(run, steps, summ):
    title = "Calibration against ground truth"
    p = run / "test_calibrate_truth.log"
    if not p.is_file():
        return missing(title, "test_calibrate_truth", steps, summ)
    text = p.read_text()
    out = [f"## {title}", "",
           "`cargo test -p overcam-tests --test truth -- calibrate_truth:: --nocapture` (" + test_status(steps, "test_calibrate_truth") + "). "
           "A known 1920x1080 camera (k1 = −0.38) calibrated by overcam and by `cv2.calibrateCameraExtended` "
           "(`tests/opencv/xc_calibrate.py`) on the same corners: `synthetic_corners` is 100 views of true corners "
           "+ Gaussian noise σ = 0.2 px, `synthetic_images` the rendered images of `crates/overcam-tools/src/bin/render_chessboards.rs` "
           "through OpenCV's cornerSubPix. Relative errors of fx, fy, cx, cy to the truth, and the lens model's "
           "largest pixel error to the truth at the observed corners.", "",
           "| corners | parameter | truth | overcam (rel. error) | OpenCV (rel. error) | goal |", "|---|---|---:|---|---|---|"]
    lens = []
    for line in text.splitlines():
        m = CAL_PARAM_RE.search(line)
        if m:
            f, par, t, o, oe, c, ce = m.groups()
            tv = float(t)
            our_e, cv_e = abs(float(o) - tv) / tv, abs(float(c) - tv) / tv
            _, ok = summ.accuracy(title, f"{f} {par} relative error", cv_e, our_e, slack=CAL_SLACK_REL)
            out.append(f"| {f} | {par} | {t} | {o} ({float(oe):.2e}) | {c} ({float(ce):.2e}) | "
                       + ("met" if ok else "**NOT met**") + " |")
        m = CAL_LENS_RE.search(line)
        if m:
            lens.append(m.groups())
    out.append("")
    if lens:
        out += ["| corners | views | lens error to truth px, overcam / OpenCV | RMS px, overcam / OpenCV | goal |",
                "|---|---:|---|---|---|"]
        for f, n, ol, cl, orms, crms in lens:
            _, ok = summ.accuracy(title, f"{f} lens model error", float(cl), float(ol), slack=CAL_SLACK_PX)
            out.append(f"| {f} | {n} | {ol} / {cl} | {orms} / {crms} | " + ("met" if ok else "**NOT met**") + " |")
        out.append("")
    for line in text.splitlines():
        if "overcam subpix + calibrate on" in line:
            out += ["- " + from_key(line, "overcam subpix + calibrate on"), ""]
    out += [f"Goal: overcam's error at most OpenCV's plus the slack of `tests/calibrate_truth.rs` (relative "
            f"{CAL_SLACK_REL:g} for the parameters, {CAL_SLACK_PX:g} px for the lens model): both sides reach the same "
            "minimum, so a difference below the slack is a tie. The parameters are printed to 4 decimals.", ""]
    return out


def sec_peers(run, steps):
    p = run / "peers.md"
    st = steps.get("peers")
    if st is None:
        return ["## Peers (kornia)", "", "Not run: `crates/overcam-peers/src/main.rs` does not exist in this tree.", ""]
    if st[1] != 0 or not p.is_file():
        return ["## Peers (kornia)", "", f"**`bench_peers` failed** (exit {st[1]}; see `peers.log`).", ""]
    text = p.read_text().strip()
    out = [] if text.lstrip().startswith("#") else ["## Peers (kornia)", ""]
    return out + [text, "", "Command: `cargo run --release -p overcam-peers -- --data DATA --json FILE`.", ""]


# ---------------------------------------------------------------------------------------------


def read_steps(run):
    steps = {}
    p = run / "steps.tsv"
    if p.is_file():
        for line in p.read_text().splitlines():
            parts = line.split("\t")
            if len(parts) == 3:
                steps[parts[0]] = (float(parts[1]), int(parts[2]))
    return steps


def summary_table(summ):
    sections = []
    for row in summ.rows:
        if row[0] not in sections:
            sections.append(row[0])
    out = ["## Goal vs measured", "",
           "Speed goal: at least twice as fast as OpenCV (ratio OpenCV time / overcam time ≥ 2). Accuracy goal: at "
           "least as accurate as OpenCV (ratio OpenCV error / overcam error ≥ 1, within the tie the test of that "
           "section allows, where it allows one), or the check stated.", "",
           "| section | kind | comparisons | goal met | worst ratio | not met |", "|---|---|---:|---:|---:|---:|"]
    below = []
    for sec in sections:
        for kind in ("speed", "accuracy", "check"):
            rows = [x for x in summ.rows if x[0] == sec and x[1] == kind]
            if not rows:
                continue
            notmet = [x for x in rows if not x[5]]
            below += notmet
            ratios = [x[3] for x in rows if x[3] is not None]
            ws = (f"{min(ratios):.2f}x" if kind == "speed" else f"{min(ratios):.4f}") if ratios else ""
            out.append(f"| {sec} | {kind} | {len(rows)} | {len(rows) - len(notmet)} | {ws} | {len(notmet) or ''} |")
    out.append("")
    if below:
        out += [f"Every comparison below its goal ({len(below)} of {len(summ.rows)}):", ""]
        for sec, kind, label, r, goal, _ in below:
            if r is None:
                out.append(f"- {sec}: {label}: NOT met")
            elif kind == "speed":
                out.append(f"- {sec}: {label}: NOT met ({r:.2f}x, goal {goal})")
            else:
                out.append(f"- {sec}: {label}: NOT met (ratio {r:.6f}, goal {goal})")
        out.append("")
    elif summ.rows:
        out += ["Every comparison meets its goal.", ""]
    if summ.missing:
        out += ["**Sections missing from this run** (a step failed or did not run): "
                + ", ".join(summ.missing) + ".", ""]
    return out


def sections(run, steps, summ, quick):
    """Every section of one run, in the order of the file; fills `summ`."""
    body = []
    for f in (sec_undistort, sec_detect, sec_detect_truth, sec_pose, sec_pose_truth, sec_chessboard,
              sec_charuco, sec_calibrate, sec_calibrate_truth, sec_localize, sec_commands):
        body += f(run, steps, summ)
    return body + sec_localize_truth(run, steps, summ, quick)


def render(args):
    run = pathlib.Path(args.dir)
    m = json.loads((run / "machine.json").read_text())
    steps = read_steps(run)
    end_utc, end_load = utc_now(), loadavg()
    elapsed = datetime.datetime.now(datetime.timezone.utc).timestamp() - m["start_epoch"]
    summ = Summary()
    body = sections(run, steps, summ, m["quick"])
    body += sec_peers(run, steps)

    head = []
    if m["quick"]:
        head += ["> **QUICK RUN (`scripts/bench-all.sh --quick`): a few calls per measurement, for testing the "
                 "script only. These numbers are not benchmarks.**", ""]
    head += ["# Benchmarks", "",
             "Every comparison against OpenCV below was measured in one run of one command, "
             f"`{m.get('command', 'bash scripts/bench-all.sh')}`, which also wrote this whole file "
             "(nothing in it is edited by hand). overcam and `opencv-contrib-python-headless` on the same "
             "images, the same machine, in sequence. Ratios are OpenCV / overcam (above 1: overcam is faster or "
             "more accurate). Accuracy against OpenCV at the level of single functions (the cross-check "
             "tolerances) is in `PARITY.md`.", "",
             "## Run", "",
             f"- Started {m['start_utc']}, finished {end_utc}: **{elapsed / 60:.1f} minutes** "
             "(builds, renders and fixtures included)",
             f"- Load average (1, 5, 15 min): {m['load_start']} at the start, {end_load} at the end",
             f"- CPU: {m['cpu']} ({m['cpu_family_model']}; {m['sockets_cores_threads']}; hypervisor: "
             f"{m['hypervisor']}), `nproc` = {m['nproc']}",
             f"- Memory: {m['mem_total']} total, {m['mem_available']} available at the start",
             f"- Kernel: {m['kernel']}",
             f"- Rust: {m['rustc']}; {m['cargo']}",
             f"- overcam: commit `{m['commit'][:12]}` ({m['commit_subject']})"
             + (f", **tree dirty** ({len(m['dirty'])} modified tracked file(s): "
                + ", ".join(f"`{d.split()[-1]}`" for d in m['dirty'][:8])
                + (", ..." if len(m['dirty']) > 8 else "") + ")" if m['dirty'] else ", clean tree"),
             f"- Python {m['python']}, numpy {m['numpy']}, OpenCV (cv2) {m['cv2']}",
             "- Crates (Cargo.lock): " + ", ".join(f"{k} {v}" for k, v in m["crates"].items()),
             ""]
    if steps:
        head += ["<details><summary>Steps of the run (seconds)</summary>", "", "| step | seconds | exit |",
                 "|---|---:|---:|"]
        for name, (sec, rc) in steps.items():
            head.append(f"| {name} | {sec:.0f} | {rc} |")
        head += ["", "</details>", ""]
    text = "\n".join(head + summary_table(summ) + body).rstrip() + "\n"
    pathlib.Path(args.out).write_text(text)
    print(f"wrote {args.out} ({len(summ.rows)} comparisons, {elapsed / 60:.1f} min)")


def run_summary(run):
    run = pathlib.Path(run)
    m = json.loads((run / "machine.json").read_text())
    summ = Summary()
    sections(run, read_steps(run), summ, m["quick"])
    return m, summ


def pct(before, after):
    return f"{(after / before - 1) * 100:+.0f} %" if before > 0 else ""


def compare(args):
    """One table of every comparison of two runs: before (an older commit) and after."""
    mb, sb = run_summary(args.before)
    ma, sa = run_summary(args.after)
    key = lambda row: (row[0], row[1], row[2])  # noqa: E731
    before = {key(r): r for r in sb.rows}
    after = {key(r): r for r in sa.rows}
    keys = list(before) + [k for k in after if k not in before]
    run = lambda m: (f"`{m['commit'][:12]}` ({m['commit_subject'][:90]}), started {m['start_utc']}, "  # noqa: E731
                     f"load {m['load_start']}" + (", QUICK" if m["quick"] else ""))
    out = ["# Before and after", "",
           f"Two runs of `scripts/bench-all.sh`, one after the other on this machine "
           f"(`bash scripts/bench-before-after.sh {args.label}`), on the same rendered inputs and fixtures:", "",
           f"- before: {run(mb)}", f"- after: {run(ma)}", "",
           "Speed: the ratio is OpenCV's time / overcam's in that run; overcam's own time is compared too, "
           "because OpenCV's time moves between runs as well. Accuracy: OpenCV's error / overcam's. A row in "
           "one run only is marked —.", ""]
    met = lambda rows: sum(1 for r in rows.values() if r[5])  # noqa: E731
    out += [f"Goals met: before {met(before)} of {len(before)}, after {met(after)} of {len(after)}.", ""]
    changed = [k for k in keys if k in before and k in after and before[k][5] != after[k][5]]
    if changed:
        out += ["Verdicts that changed:", ""]
        out += [f"- {k[0]}: {k[2]}: {'met' if before[k][5] else 'NOT met'} -> {'met' if after[k][5] else 'NOT met'}"
                for k in changed]
        out.append("")
    out += ["| section | comparison | ratio before | ratio after | overcam ms before | overcam ms after | "
            "overcam change | OpenCV ms before | OpenCV ms after |", "|---|---|---:|---:|---:|---:|---:|---:|---:|"]
    for k in keys:
        b, a = before.get(k), after.get(k)
        rat = lambda r: "—" if r is None else ("check " + ("met" if r[5] else "NOT met") if r[3] is None  # noqa: E731
                                               else (ratio_str(r[3]) if r[1] == "speed" else f"{r[3]:.4f}"))
        tb, ta = sb.times.get((k[0], k[2])), sa.times.get((k[0], k[2]))
        ms = lambda t, i: f"{t[i]:.3f}" if t else ""  # noqa: E731
        out.append(f"| {k[0]} | {k[2]} | {rat(b)} | {rat(a)} | {ms(tb, 1)} | {ms(ta, 1)} | "
                   f"{pct(tb[1], ta[1]) if tb and ta else ''} | {ms(tb, 0)} | {ms(ta, 0)} |")
    pathlib.Path(args.out).write_text("\n".join(out) + "\n")
    print(f"wrote {args.out} ({len(keys)} comparisons)")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    a = sub.add_parser("machine")
    a.add_argument("--out", required=True)
    a.add_argument("--quick", action="store_true")
    a.add_argument("--command", default="bash scripts/bench-all.sh", help="the command line of the run")
    b = sub.add_parser("render")
    b.add_argument("--dir", required=True)
    b.add_argument("--out", required=True)
    c = sub.add_parser("compare")
    c.add_argument("--before", required=True, help="target/bench-all of the older run")
    c.add_argument("--after", required=True, help="target/bench-all of the newer run")
    c.add_argument("--label", default="REV", help="the revision argument of bench-before-after.sh")
    c.add_argument("--out", required=True)
    args = ap.parse_args()
    {"machine": machine, "render": render, "compare": compare}[args.cmd](args)


if __name__ == "__main__":
    sys.exit(main())
