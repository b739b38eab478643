"""Area `chessboard`: OpenCV's findChessboardCorners and the calibration cornerSubPix on the
shared chessboard photos, for `tests/opencv_chessboard.rs`.

For every set whose `set.json` says `"kind": "chessboard"` (board from `pattern_size`), every
image is read with `cv2.imread(IMREAD_GRAYSCALE)` and written as `images/<set>__<stem>.png`,
so the Rust side sees the grey pixels OpenCV saw. `cases.json` lists, per case:
- `png`, `set`, `file`, `size` [W, H], `pattern` [cols, rows];
- `found` and `corners` of `findChessboardCorners(gray, pattern, ADAPTIVE_THRESH |
  NORMALIZE_IMAGE)` (row by row, pixels), `ms` its time (perf_counter, one call);
- `subpix`: those corners after `cornerSubPix(gray, c, (11, 11), (-1, -1), (EPS + MAX_ITER,
  30, 0.001))` (the calibration refinement);
- `kind`: `board` (the set's pattern), `transposed` (rows x cols, OpenCV finds the same board
  with rows of the other length), `wrong` (another size: 8x6, 10x7, 9x5; OpenCV's answer is
  recorded; it finds a sub-board of a larger board now and then) or `empty` (photos of the
  ArUco sets and a uniform 1920x1080 frame, 9x6).
"""

import json
import pathlib
import time

import cv2
import numpy as np

FLAGS = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
SUBPIX = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 0.001)
WRONG = [(8, 6), (10, 7), (9, 5)]
# Sets whose first images also get the wrong sizes and the transposed pattern.
WRONG_SETS = {"opencv-samples-left": 14, "udacity-carnd-camera-cal": 6}
EMPTY = [
    ("kerbaljeb-webcam-aruco-4x4", "aruco_near.jpg"),
    ("kerbaljeb-webcam-aruco-4x4", "aruco_far.jpg"),
    ("opencv-contrib-aruco-tutorial", "singlemarkersoriginal.jpg"),
    ("ubiquity-fiducials-5x5", "403.jpg"),
]


def detect(gray, pattern):
    start = time.perf_counter()
    found, corners = cv2.findChessboardCorners(gray, pattern, flags=FLAGS)
    ms = (time.perf_counter() - start) * 1e3
    case = {"pattern": list(pattern), "found": bool(found), "ms": ms}
    if found:
        c = corners.reshape(-1, 2)
        case["corners"] = c.astype(float).tolist()
        refined = cv2.cornerSubPix(gray, corners.copy(), (11, 11), (-1, -1), SUBPIX)
        case["subpix"] = refined.reshape(-1, 2).astype(float).tolist()
    return case


def generate(out: pathlib.Path, data: pathlib.Path) -> None:
    images = out / "images"
    images.mkdir()
    cases = []

    def add_image(set_name, path, gray):
        png = f"{set_name}__{path.stem}.png"
        cv2.imwrite(str(images / png), gray)
        return {"png": png, "set": set_name, "file": path.name,
                "size": [int(gray.shape[1]), int(gray.shape[0])]}

    for set_dir in sorted(p for p in data.iterdir() if (p / "set.json").is_file()):
        meta = json.loads((set_dir / "set.json").read_text())
        if meta.get("kind") != "chessboard":
            continue
        pattern = tuple(meta["pattern_size"])
        files = sorted(p for p in set_dir.iterdir() if p.suffix.lower() in (".jpg", ".png"))
        for k, path in enumerate(files):
            gray = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
            base = add_image(set_dir.name, path, gray)
            cases.append({**base, "kind": "board", **detect(gray, pattern)})
            if k < WRONG_SETS.get(set_dir.name, 0):
                cases.append({**base, "kind": "transposed", **detect(gray, pattern[::-1])})
                for wrong in WRONG:
                    c = {**base, "kind": "wrong", **detect(gray, wrong)}
                    c.pop("corners", None)
                    c.pop("subpix", None)
                    cases.append(c)

    for set_name, file in EMPTY:
        path = data / set_name / file
        gray = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
        if gray is None:
            continue
        cases.append({**add_image(set_name, path, gray), "kind": "empty", **detect(gray, (9, 6))})
    uniform = np.full((1080, 1920), 128, np.uint8)
    cv2.imwrite(str(images / "uniform_1080p.png"), uniform)
    cases.append({"png": "uniform_1080p.png", "set": "generated", "file": "uniform",
                  "size": [1920, 1080], "kind": "empty", **detect(uniform, (9, 6))})

    (out / "cases.json").write_text(json.dumps({"opencv": cv2.__version__, "cases": cases}))
