"""Area `chessboard`: OpenCV's findChessboardCorners and the calibration cornerSubPix on the
shared chessboard photos, for `tests/opencv_chessboard.rs`.

For every set (the shared data and `tests/data`, `photo_sets.py`) whose `set.json` says `"kind": "chessboard"` (board from `pattern_size`), every
image is read with `cv2.imread(IMREAD_GRAYSCALE)` and written as `images/<set>__<stem>.png`,
so the Rust side sees the grey pixels OpenCV saw. `cases.json` lists, per case:
- `png`, `set`, `file`, `size` [W, H], `pattern` [cols, rows];
- `found` and `corners` of `findChessboardCorners(gray, pattern, ADAPTIVE_THRESH |
  NORMALIZE_IMAGE)` (row by row, pixels), `ms` its time (perf_counter, one call);
- `subpix`: those corners after `cornerSubPix(gray, c, (11, 11), (-1, -1), (EPS + MAX_ITER,
  30, 0.001))` (the calibration refinement);
- for the set's own pattern (`kind` `board`) also `sb_found`, `sb_corners` and `sb_ms` of
  `findChessboardCornersSB(gray, pattern, CALIB_CB_NORMALIZE_IMAGE | CALIB_CB_EXHAUSTIVE)`,
  the sector-based detector searching its hardest (`CALIB_CB_ACCURACY` only refines, and
  triples the time): a board either detector finds must be found;
- `kind`: `board` (the set's pattern), `transposed` (rows x cols, OpenCV finds the same board
  with rows of the other length), `wrong` (another size: 8x6, 10x7, 9x5; OpenCV's answer is
  recorded; it finds a sub-board of a larger board now and then) or `empty` (photos of the
  ArUco sets and a uniform 1920x1080 frame, 9x6);
- `turned` (the 9x7 photos of `TURNED_SETS` turned by 90°, 180°, 270° and mirrored, a
  `transform` applied by the Rust side to the same png: exact pixel permutations) and
  `rendered` (`images/rendered_*.png`, a 9x7 board drawn here at 24 in-plane angles with a
  little perspective, both colour phases): odd×odd boards, where OpenCV's order depends on
  the geometry of its quad graph, seen from every direction.
"""

import json
import pathlib
import time

import cv2
import numpy as np

from photo_sets import photo_sets

FLAGS = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
SUBPIX = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 0.001)
WRONG = [(8, 6), (10, 7), (9, 5)]
# Sets whose first images also get the wrong sizes and the transposed pattern.
WRONG_SETS = {"opencv-samples-left": 14, "udacity-carnd-camera-cal": 6}
# Odd×odd sets whose photos are also fed turned and mirrored (`transform`, applied before
# detection: rot90 = 90° clockwise; flip = mirrored left-right, applied first).
TURNED_SETS = {"kerbaljeb-webcam-chessboard"}
TRANSFORMS = {
    "rot90": lambda g: cv2.rotate(g, cv2.ROTATE_90_CLOCKWISE),
    "rot180": lambda g: cv2.rotate(g, cv2.ROTATE_180),
    "rot270": lambda g: cv2.rotate(g, cv2.ROTATE_90_COUNTERCLOCKWISE),
    "flip": lambda g: cv2.flip(g, 1),
    "flip_rot90": lambda g: cv2.rotate(cv2.flip(g, 1), cv2.ROTATE_90_CLOCKWISE),
    "flip_rot180": lambda g: cv2.rotate(cv2.flip(g, 1), cv2.ROTATE_180),
    "flip_rot270": lambda g: cv2.rotate(cv2.flip(g, 1), cv2.ROTATE_90_COUNTERCLOCKWISE),
}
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


SB_FLAGS = cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_EXHAUSTIVE


def detect_sb(gray, pattern):
    start = time.perf_counter()
    found, corners = cv2.findChessboardCornersSB(gray, pattern, flags=SB_FLAGS)
    case = {"sb_found": bool(found), "sb_ms": (time.perf_counter() - start) * 1e3}
    if found:
        case["sb_corners"] = corners.reshape(-1, 2).astype(float).tolist()
    return case


def render_board(angle_deg, first_black, cols=9, rows=7, sq=28, size=(640, 480)):
    """A board of (cols + 1) x (rows + 1) squares with a one-square white margin, turned by
    `angle_deg` about the image centre with a little perspective, blurred (sigma 0.8 px)."""
    nx, ny = cols + 1, rows + 1
    bw, bh = (nx + 2) * sq, (ny + 2) * sq
    board = np.full((bh, bw), 230, np.uint8)
    for j in range(ny):
        for i in range(nx):
            if ((i + j) % 2 == 0) == first_black:
                board[(j + 1) * sq:(j + 2) * sq, (i + 1) * sq:(i + 2) * sq] = 30
    t = np.deg2rad(angle_deg)
    to_centre = np.array([[1, 0, -bw / 2], [0, 1, -bh / 2], [0, 0, 1]])
    turn = np.array([[np.cos(t), -np.sin(t), 0], [np.sin(t), np.cos(t), 0], [0, 0, 1]])
    tilt = np.array([[1, 0, 0], [0, 1, 0], [0.25 * np.cos(3 * t) / bw, 0.2 * np.sin(2 * t) / bh, 1]])
    to_image = np.array([[1, 0, size[0] / 2], [0, 1, size[1] / 2], [0, 0, 1]])
    h = to_image @ turn @ tilt @ to_centre
    img = cv2.warpPerspective(board, h, size, flags=cv2.INTER_LINEAR, borderValue=140)
    return cv2.GaussianBlur(img, (0, 0), 0.8)


def generate(out: pathlib.Path, data: pathlib.Path) -> None:
    images = out / "images"
    images.mkdir()
    cases = []

    def add_image(set_name, path, gray):
        png = f"{set_name}__{path.stem}.png"
        cv2.imwrite(str(images / png), gray)
        return {"png": png, "set": set_name, "file": path.name,
                "size": [int(gray.shape[1]), int(gray.shape[0])]}

    for set_name, set_dir, meta in photo_sets(data, kind="chessboard"):
        pattern = tuple(meta["pattern_size"])
        files = sorted(p for p in set_dir.iterdir() if p.suffix.lower() in (".jpg", ".png"))
        for k, path in enumerate(files):
            gray = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
            base = add_image(set_name, path, gray)
            cases.append({**base, "kind": "board", **detect(gray, pattern), **detect_sb(gray, pattern)})
            if set_name in TURNED_SETS:
                for name, turn in TRANSFORMS.items():
                    cases.append({**base, "kind": "turned", "transform": name,
                                  **detect(turn(gray), pattern)})
            if k < WRONG_SETS.get(set_name, 0):
                cases.append({**base, "kind": "transposed", **detect(gray, pattern[::-1])})
                for wrong in WRONG:
                    c = {**base, "kind": "wrong", **detect(gray, wrong)}
                    c.pop("corners", None)
                    c.pop("subpix", None)
                    cases.append(c)

    for first_black in (True, False):
        for k in range(24):
            angle = 15.0 * k + 2.0
            gray = render_board(angle, first_black)
            png = f"rendered_{'b' if first_black else 'w'}{k:02}.png"
            cv2.imwrite(str(images / png), gray)
            cases.append({"png": png, "set": "generated", "file": f"angle {angle} deg",
                          "size": [640, 480], "kind": "rendered", **detect(gray, (9, 7))})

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
