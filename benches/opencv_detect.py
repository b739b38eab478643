#!/usr/bin/env python3
"""Marker detection timing, side by side: OpenCV's ArucoDetector against overcam's Detector.

Both sides get the same grey pixels: the photos are decoded by cv2 (IMREAD_GRAYSCALE) and
written as PNG into a temporary folder, which `crates/overcam-tools/src/bin/bench_detect.rs` (release) reads. 4K
frames are 1080p photos upscaled with cv2.resize(INTER_LINEAR) and written the same way.

Per configuration (1 thread; OpenCV's default thread count against rayon's default pool) and
per round, OpenCV runs in this process (`cv2.setNumThreads`) and overcam in a subprocess, the
order alternating between rounds; each side times every image `--runs` times after a warm-up
call and keeps the median, and the table shows the median over rounds (median of medians),
averaged over the images of a group. Both use default parameters (CORNER_REFINE_NONE). The ids
each side found are compared per image.

Writes BENCHMARKS-detect.md (unless --no-write) and prints it; with --json FILE the same
numbers go to a JSON file too (benches/benchjson.py; read by benches/report.py).

Usage: .venv/bin/python benches/opencv_detect.py [--data DIR] [--rounds 3] [--runs 7]
       [--upscale 3] [--no-build] [--no-write] [--json FILE]
"""

import argparse
import json
import os
import pathlib
import platform
import statistics
import subprocess
import tempfile
import time

import cv2

import benchjson

ROOT = pathlib.Path(__file__).resolve().parent.parent
EXE = ROOT / "target" / "release" / "bench_detect"


def load_set(data, name):
    return json.loads((data / name / "set.json").read_text())["images"]


def opencv_dictionary(data, set_name, spec):
    """(cv2 dictionary, the spec overcam's Dictionary::load takes)."""
    if spec.startswith("custom:"):
        path = data / set_name / spec[len("custom:"):]
        fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
        d = cv2.aruco.Dictionary()
        d.readDictionary(fs.root())
        fs.release()
        return d, str(path.resolve())
    return cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, spec)), spec


def build_images(data, tmp, upscale):
    """List of dicts: group, name, png, dictionary (overcam spec), cv_dict."""
    images = []

    def add(group, set_name, file, spec, gray=None):
        if gray is None:
            gray = cv2.imread(str(data / set_name / file), cv2.IMREAD_GRAYSCALE)
            if gray is None:
                raise SystemExit(f"cannot read {data / set_name / file}")
        png = tmp / f"{len(images):03d}_{pathlib.Path(file).stem}.png"
        cv2.imwrite(str(png), gray)
        cv_dict, spec_ours = opencv_dictionary(data, set_name, spec)
        images.append({"group": group, "name": f"{set_name}/{file}", "png": str(png),
                       "dictionary": spec_ours, "cv_dict": cv_dict, "gray": gray,
                       "size": (gray.shape[1], gray.shape[0])})
        return gray

    kerbal = "kerbaljeb-webcam-aruco-4x4"
    full_hd = []
    for file, facts in sorted(load_set(data, kerbal).items()):
        gray = cv2.imread(str(data / kerbal / file), cv2.IMREAD_GRAYSCALE)
        if gray.shape == (1080, 1920):
            add("1080p webcam (kerbaljeb 4x4_50)", kerbal, file, facts["dictionary"], gray)
            full_hd.append((file, facts["dictionary"], gray))
        else:
            add(f"{gray.shape[1]}x{gray.shape[0]} crop (kerbaljeb 4x4_50)", kerbal, file,
                facts["dictionary"], gray)
    tut = "opencv-contrib-aruco-tutorial"
    for file, facts in sorted(load_set(data, tut).items()):
        if facts["dictionary"].startswith("custom:"):
            group = "640x480 tutorial, custom dictionary (6x6, 35 ids)"
        else:
            group = "640x480 tutorial (6x6_250)"
        add(group, tut, file, facts["dictionary"])
    for set_name, group in (("ubiquity-fiducials-5x5", "1280x960 ubiquity (5x5_1000)"),
                            ("apriltag-nasa-36h11", "799x533 AprilTag 36h11")):
        for file, facts in sorted(load_set(data, set_name).items()):
            add(group, set_name, file, facts["dictionary"])
    # 4K: spread the picks over the 1080p photos.
    step = max(1, len(full_hd) // max(1, upscale))
    for file, spec, gray in full_hd[::step][:upscale]:
        big = cv2.resize(gray, (3840, 2160), interpolation=cv2.INTER_LINEAR)
        add("3840x2160 (1080p webcam upscaled, 4x4_50)", kerbal, file, spec, big)
    return images


def median_ms(runs, fn):
    fn()
    t = []
    for _ in range(runs):
        start = time.perf_counter()
        fn()
        t.append((time.perf_counter() - start) * 1e3)
    return statistics.median(t)


def time_opencv(images, runs, threads):
    cv2.setNumThreads(threads)
    out = []
    params = cv2.aruco.DetectorParameters()
    for im in images:
        det = cv2.aruco.ArucoDetector(im["cv_dict"], params)
        gray = im["gray"]
        _, ids, _ = det.detectMarkers(gray)
        ids = sorted(int(i) for i in ids.ravel()) if ids is not None else []
        out.append({"median_ms": median_ms(runs, lambda: det.detectMarkers(gray)), "ids": ids})
    return out


def run_overcam(manifest, runs, threads, stages=False):
    cmd = [str(EXE), str(manifest), "--threads", str(threads), "--runs", str(runs)]
    if stages:
        cmd.append("--stages")
    res = subprocess.run(cmd, check=True, capture_output=True, text=True)
    return json.loads(res.stdout)["configs"][0]


def uptime():
    return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()


def cpu_model():
    for line in pathlib.Path("/proc/cpuinfo").read_text().splitlines():
        if line.startswith("model name"):
            return line.split(":", 1)[1].strip()
    return platform.processor() or "unknown"


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", default=os.environ.get("OVERCAM_DATA", str(ROOT.parent / "shared" / "data")))
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--runs", type=int, default=7, help="timed calls per image per round")
    ap.add_argument("--upscale", type=int, default=3, help="how many 1080p photos to upscale to 4K")
    ap.add_argument("--stage-image", default="kerbaljeb-webcam-aruco-4x4/aruco_near.jpg",
                    help="1080p photo for the per-stage breakdown")
    ap.add_argument("--no-build", action="store_true", help="use the already built release example")
    ap.add_argument("--no-write", action="store_true", help="only print, do not write BENCHMARKS-detect.md")
    ap.add_argument("--json", help="also write the numbers to this JSON file")
    args = ap.parse_args()
    begin = benchjson.start()
    data = pathlib.Path(args.data)
    default_threads = cv2.getNumThreads()
    if not args.no_build:
        subprocess.run(["cargo", "build", "--release", "-p", "overcam-tools", "--bin", "bench_detect"], cwd=ROOT, check=True)
    load_before = uptime()
    started = time.time()

    with tempfile.TemporaryDirectory(prefix="overcam-detect-") as tmp_name:
        tmp = pathlib.Path(tmp_name)
        images = build_images(data, tmp, args.upscale)
        manifest = tmp / "manifest.json"
        manifest.write_text(json.dumps({"images": [{"path": im["png"], "dictionary": im["dictionary"]}
                                                   for im in images]}))
        # config key -> side -> per image list of medians over rounds
        configs = {"1": (1, 1), "default": (default_threads, 0)}
        times = {k: {"cv": [[] for _ in images], "ours": [[] for _ in images]} for k in configs}
        ids = {"cv": {}, "ours": {}}
        our_threads = {}
        for r in range(args.rounds):
            for key, (cv_threads, our_req) in configs.items():
                def do_cv():
                    for i, res in enumerate(time_opencv(images, args.runs, cv_threads)):
                        times[key]["cv"][i].append(res["median_ms"])
                        ids["cv"].setdefault(i, res["ids"])

                def do_ours():
                    cfg = run_overcam(manifest, args.runs, our_req)
                    our_threads[key] = cfg["threads"]
                    for i, res in enumerate(cfg["images"]):
                        times[key]["ours"][i].append(res["median_ms"])
                        ids["ours"].setdefault(i, res["ids"])

                order = (do_cv, do_ours) if r % 2 == 0 else (do_ours, do_cv)
                for f in order:
                    f()
                print(f"round {r + 1}/{args.rounds} config {key} done", flush=True)

        # Per-stage breakdown of one 1080p photo.
        stage = next((i for i, im in enumerate(images) if im["name"] == args.stage_image), None)
        stage_rows = []
        if stage is not None:
            im = images[stage]
            one = tmp / "stage.json"
            one.write_text(json.dumps({"images": [{"path": im["png"], "dictionary": im["dictionary"]}]}))
            for key, (cv_threads, our_req) in configs.items():
                cfg = run_overcam(one, args.runs * 3, our_req, stages=True)
                st = cfg["images"][0]["stages"]
                cv2.setNumThreads(cv_threads)
                gray = im["gray"]
                cv_thr = [median_ms(args.runs * 3, lambda w=w["window"]: cv2.adaptiveThreshold(
                    gray, 255, cv2.ADAPTIVE_THRESH_MEAN_C, cv2.THRESH_BINARY_INV, w, 7))
                    for w in st["threshold_one_window"]]
                det = cv2.aruco.ArucoDetector(im["cv_dict"], cv2.aruco.DetectorParameters())
                cv_total = median_ms(args.runs * 3, lambda: det.detectMarkers(gray))
                stage_rows.append((key, cv_threads, cfg["threads"], st, cv_thr, cv_total,
                                   cfg["images"][0]["median_ms"]))
        cv2.setNumThreads(default_threads)

    load_after = uptime()
    elapsed = time.time() - started

    # Aggregate per group.
    med = {k: {s: [statistics.median(v) for v in times[k][s]] for s in ("cv", "ours")} for k in configs}
    by_group = {}
    for i, im in enumerate(images):
        by_group.setdefault(im["group"], []).append(i)
    groups = list(by_group.items())

    def mean(key, side, idx):
        return statistics.fmean(med[key][side][i] for i in idx)

    lines = [
        "## Marker detection (issue 3)",
        "",
        f"OpenCV {cv2.__version__} (`cv2.aruco.ArucoDetector(dict, DetectorParameters()).detectMarkers(gray)`, "
        f"called from Python) against overcam (`Detector::new(dict, DetectorParameters::default()).detect(&gray)`, "
        f"`crates/overcam-tools/src/bin/bench_detect.rs`, release). Default parameters on both sides (CORNER_REFINE_NONE). "
        f"Identical grey pixels (decoded by cv2, passed as PNG). Times are ms per image: per image the median "
        f"of {args.runs} calls after a warm-up, the median of that over {args.rounds} interleaved rounds, "
        f"then the mean over the images of the group. Ratio = OpenCV / overcam (goal ≥ 2).",
        "",
        f"| images | n | OpenCV 1 thread | overcam 1 thread | ratio | OpenCV default ({default_threads} threads) "
        f"| overcam default pool ({our_threads.get('default', '?')} threads) | ratio | markers (OpenCV / overcam) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for group, idx in groups:
        c1, o1 = mean("1", "cv", idx), mean("1", "ours", idx)
        cd, od = mean("default", "cv", idx), mean("default", "ours", idx)
        n_cv = sum(len(ids["cv"][i]) for i in idx)
        n_ours = sum(len(ids["ours"][i]) for i in idx)
        lines.append(f"| {group} | {len(idx)} | {c1:.2f} | {o1:.2f} | {c1 / o1:.2f}x | {cd:.2f} | {od:.2f} | "
                     f"{cd / od:.2f}x | {n_cv} / {n_ours} |")
    diffs = [(images[i]["name"], images[i]["size"], ids["cv"][i], ids["ours"][i])
             for i in range(len(images)) if ids["cv"][i] != ids["ours"][i]]
    lines += ["", "Ids found: " + ("identical on every image." if not diffs else
                                   f"{len(diffs)} image(s) differ:")]
    for name, size, a, b in diffs:
        lines.append(f"- `{name}` ({size[0]}x{size[1]}): OpenCV {a}, overcam {b}")

    lines += ["", "<details><summary>Per image (ms, median of medians)</summary>", "",
              "| image | size | OpenCV 1 | overcam 1 | OpenCV default | overcam default | markers |",
              "|---|---|---|---|---|---|---|"]
    for i, im in enumerate(images):
        lines.append(f"| `{im['name']}` | {im['size'][0]}x{im['size'][1]} | {med['1']['cv'][i]:.2f} | "
                     f"{med['1']['ours'][i]:.2f} | {med['default']['cv'][i]:.2f} | "
                     f"{med['default']['ours'][i]:.2f} | {len(ids['ours'][i])} |")
    lines += ["", "</details>", ""]

    if stage_rows:
        im = images[stage]
        lines += [f"### Where the time goes: `{im['name']}` ({im['size'][0]}x{im['size'][1]})", "",
                  f"Median of {args.runs * 3} calls each, measured after the table. overcam stages: one "
                  f"`adaptive_threshold_mean_inv_with` per window (OpenCV: `cv2.adaptiveThreshold` MEAN_C, "
                  f"BINARY_INV, C = 7), `find_candidates` (all windows: threshold + contours + polygons + "
                  f"grouping, windows in parallel), `Detector::decode_groups` on its groups (bits, identification), "
                  f"and the full `detect`.", "",
                  "| stage | OpenCV 1 thread | overcam 1 thread | OpenCV default | overcam default |",
                  "|---|---|---|---|---|"]
        by = {row[0]: row for row in stage_rows}
        one, dflt = by["1"], by["default"]
        for j, w in enumerate(one[3]["threshold_one_window"]):
            lines.append(f"| threshold, window {w['window']} | {one[4][j]:.2f} | {w['ms']:.2f} | "
                         f"{dflt[4][j]:.2f} | {dflt[3]['threshold_one_window'][j]['ms']:.2f} |")
        lines.append(f"| threshold, all windows (sum) | {sum(one[4]):.2f} | "
                     f"{sum(w['ms'] for w in one[3]['threshold_one_window']):.2f} | {sum(dflt[4]):.2f} | "
                     f"{sum(w['ms'] for w in dflt[3]['threshold_one_window']):.2f} |")
        lines.append(f"| `find_candidates` ({one[3]['groups']} groups) | | {one[3]['find_candidates_ms']:.2f} | | "
                     f"{dflt[3]['find_candidates_ms']:.2f} |")
        lines.append(f"| `decode_groups` | | {one[3]['decode_groups_ms']:.2f} | | {dflt[3]['decode_groups_ms']:.2f} |")
        lines.append(f"| full detect | {one[5]:.2f} | {one[6]:.2f} | {dflt[5]:.2f} | {dflt[6]:.2f} |")
        lines.append("")

    lines += [
        "Machine: " + f"{os.cpu_count()} CPUs (`nproc` {subprocess.run(['nproc'], capture_output=True, text=True).stdout.strip()}), "
        f"{cpu_model()}, shared with other jobs. Load before: `{load_before}`; after: `{load_after}` "
        f"(run took {elapsed:.0f} s).",
        "",
        f"Command: `cargo build --release -p overcam-tools --bin bench_detect && .venv/bin/python benches/opencv_detect.py "
        f"--data {args.data} --rounds {args.rounds} --runs {args.runs} --upscale {args.upscale} --no-build`",
        "",
    ]
    text = "\n".join(lines)
    stage_json = None
    if stage_rows:
        by = {row[0]: row for row in stage_rows}
        stage_json = {"image": images[stage]["name"], "size": list(images[stage]["size"]), "calls": args.runs * 3,
                      "configs": {key: {"opencv_threads": r[1], "overcam_threads": r[2], "overcam": r[3],
                                        "opencv_threshold_ms": r[4], "opencv_detect_ms": r[5],
                                        "overcam_detect_ms": r[6]} for key, r in by.items()}}
    benchjson.write(
        args.json, "detect", begin, rounds=args.rounds, runs=args.runs, upscale=args.upscale,
        threads={"1": {"opencv": 1, "overcam": our_threads.get("1", 1)},
                 "default": {"opencv": default_threads, "overcam": our_threads.get("default")}},
        groups=[{"label": g, "n": len(idx),
                 "markers_opencv": sum(len(ids["cv"][i]) for i in idx),
                 "markers_overcam": sum(len(ids["ours"][i]) for i in idx),
                 **{k: {"opencv_ms": mean(k, "cv", idx), "overcam_ms": mean(k, "ours", idx)} for k in configs}}
                for g, idx in groups],
        images=[{"name": im["name"], "size": list(im["size"]), "group": im["group"],
                 "ids_opencv": ids["cv"][i], "ids_overcam": ids["ours"][i],
                 **{k: {"opencv_ms": med[k]["cv"][i], "overcam_ms": med[k]["ours"][i]} for k in configs}}
                for i, im in enumerate(images)],
        stages=stage_json)
    if not args.no_write:
        (ROOT / "BENCHMARKS-detect.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
