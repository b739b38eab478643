"""Area `renders`: OpenCV's ArUco detector on the rendered ground-truth views.

Reads the views that `cargo run --release -p overcam-tools --bin render_views -- --out target/renders`
wrote (folder `OVERCAM_RENDERS`, default `target/renders`, relative to the crate root; a
missing folder is an error, so the area fails loudly) and writes `detections.json` into
`out/`: per image its file name and, for each of `none` (default parameters,
CORNER_REFINE_NONE), `subpix` (CORNER_REFINE_SUBPIX) and `contour` (CORNER_REFINE_CONTOUR),
the detected ids and corners (pixels, OpenCV's order). `tests/detect_truth.rs` scores them
against `truth.json` beside overcam's detections of the same PNG files.

The extra marker-free views (`render_views -- --empty 200 --out target/renders/empty`, in
`empty/` under the renders folder) are searched with every dictionary of the main set
(default parameters): `empty_detections.json` holds per image and dictionary the ids and
corners found, all of them false positives.
"""

import json
import os
import pathlib
import time

import cv2

DICTIONARIES = ["DICT_4X4_50", "DICT_5X5_100", "DICT_6X6_250", "DICT_APRILTAG_36h11",
                "DICT_ARUCO_ORIGINAL"]

REFINEMENTS = {
    "none": cv2.aruco.CORNER_REFINE_NONE,
    "subpix": cv2.aruco.CORNER_REFINE_SUBPIX,
    "contour": cv2.aruco.CORNER_REFINE_CONTOUR,
}


def renders_dir() -> pathlib.Path:
    root = pathlib.Path(__file__).resolve().parents[2]
    d = pathlib.Path(os.environ.get("OVERCAM_RENDERS", "target/renders"))
    if not d.is_absolute():
        d = root / d
    if not (d / "truth.json").is_file():
        raise FileNotFoundError(
            f"{d}/truth.json is missing: run "
            "`cargo run --release -p overcam-tools --bin render_views -- --out target/renders` first")
    return d


def generate(out: pathlib.Path, data: pathlib.Path) -> None:
    del data  # rendered views only
    src = renders_dir()
    truth = json.loads((src / "truth.json").read_text())
    detectors = {}
    results = []
    t0 = time.perf_counter()
    for image in truth["images"]:
        gray = cv2.imread(str(src / image["file"]), cv2.IMREAD_GRAYSCALE)
        if gray is None:
            raise FileNotFoundError(src / image["file"])
        name = image["opencv_dictionary"]
        entry = {"file": image["file"]}
        for refine, code in REFINEMENTS.items():
            key = (name, refine)
            if key not in detectors:
                params = cv2.aruco.DetectorParameters()
                params.cornerRefinementMethod = code
                dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, name))
                detectors[key] = cv2.aruco.ArucoDetector(dictionary, params)
            corners, ids, _ = detectors[key].detectMarkers(gray)
            ids = [] if ids is None else [int(i) for i in ids.ravel()]
            entry[refine] = [
                {"id": i, "corners": [[float(x), float(y)] for x, y in c.reshape(4, 2)]}
                for i, c in zip(ids, corners)
            ]
        results.append(entry)
    out.mkdir(parents=True, exist_ok=True)
    (out / "detections.json").write_text(json.dumps({
        "opencv": cv2.__version__,
        "seconds": time.perf_counter() - t0,
        "images": results,
    }))
    empty = src / "empty"
    if not (empty / "truth.json").is_file():
        raise FileNotFoundError(
            f"{empty}/truth.json is missing: run `cargo run --release -p overcam-tools --bin render_views "
            "-- --empty 200 --out target/renders/empty` first")
    t0 = time.perf_counter()
    plain = {name: cv2.aruco.ArucoDetector(
        cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, name)),
        cv2.aruco.DetectorParameters()) for name in DICTIONARIES}
    found = []
    for image in json.loads((empty / "truth.json").read_text())["images"]:
        gray = cv2.imread(str(empty / image["file"]), cv2.IMREAD_GRAYSCALE)
        if gray is None:
            raise FileNotFoundError(empty / image["file"])
        entry = {"file": image["file"]}
        for name, detector in plain.items():
            corners, ids, _ = detector.detectMarkers(gray)
            ids = [] if ids is None else [int(i) for i in ids.ravel()]
            entry[name] = [
                {"id": i, "corners": [[float(x), float(y)] for x, y in c.reshape(4, 2)]}
                for i, c in zip(ids, corners)
            ]
        found.append(entry)
    (out / "empty_detections.json").write_text(json.dumps({
        "opencv": cv2.__version__,
        "seconds": time.perf_counter() - t0,
        "dictionaries": DICTIONARIES,
        "images": found,
    }))
