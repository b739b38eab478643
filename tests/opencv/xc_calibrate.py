"""Area `calibrate`: OpenCV's chessboard calibration on the shared photos and on overcam's
ground-truth renders.

Per set with `"kind": "chessboard"` (`<set>.json`; the shared data and `tests/data`, see
`photo_sets.py`; `dir` is the set's folder, `camera_model` its set.json's, default "standard"):
- every image is read in grey; images whose size differs from the set's majority size are
  skipped (recorded in `rejected` with the reason), like udacity's two 1281x721 photos;
- findChessboardCorners(flags ADAPTIVE_THRESH | NORMALIZE_IMAGE), or where it finds nothing
  findChessboardCornersSB (NORMALIZE_IMAGE | EXHAUSTIVE; the view's `detector` says which), then
  cornerSubPix((h, h), (-1, -1), (EPS + MAX_ITER, 30, 0.001)) with overcam's per-corner h
  (`half_windows`, 4..11 px); the corners (float64) of each
  image where the board was found are written, so overcam calibrates on the same points;
- object points (c·s, r·s, 0) with s = the set's square_size;
- calibrateCameraExtended with flags 0, CALIB_FIX_K3 and CALIB_RATIONAL_MODEL: K, D, rms,
  per-view errors, intrinsic standard deviations, and the best of 3 timings (seconds) of
  calibrateCameraExtended (`seconds`) and of plain calibrateCamera (`seconds_plain`).

From `target/renders/calib/truth.json` (`OVERCAM_RENDERS`, written by
`cargo run --release -p overcam-tools --bin render_chessboards -- --out target/renders/calib`):
- `synthetic_corners.json`: calibrateCameraExtended (flags 0) on the noisy true corners;
- `synthetic_images.json`: cornerSubPix on the rendered images (started from the true corners
  moved by up to 1.5 px: findChessboardCorners is too slow on these 1080p renders), then
  calibrateCameraExtended (flags 0); the start points and OpenCV's corners are written for
  overcam.
The renders are required: without them this area fails after writing the shared sets.
"""

import json
import os
import pathlib
import time

import cv2
import numpy as np

from photo_sets import photo_sets

CRITERIA = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 0.001)
FLAGS = {
    "default": 0,
    "fix_k3": cv2.CALIB_FIX_K3,
    "rational": cv2.CALIB_RATIONAL_MODEL,
}


def object_points(cols, rows, square):
    g = np.zeros((rows * cols, 3), np.float32)
    g[:, :2] = np.mgrid[0:cols, 0:rows].T.reshape(-1, 2) * square
    return g


def calibrate(obj, img, size, flags, repeats=3):
    best = None
    result = None
    for _ in range(repeats):
        t0 = time.perf_counter()
        r = cv2.calibrateCameraExtended(obj, img, size, None, None, flags=flags)
        dt = time.perf_counter() - t0
        best = dt if best is None else min(best, dt)
        result = r
    rms, k, d, _rv, _tv, std_in, _std_ex, per_view = result
    plain = None
    for _ in range(repeats):
        t0 = time.perf_counter()
        cv2.calibrateCamera(obj, img, size, None, None, flags=flags)
        dt = time.perf_counter() - t0
        plain = dt if plain is None else min(plain, dt)
    return {
        "seconds_plain": plain,
        "rms": float(rms),
        "camera_matrix": k.tolist(),
        "dist_coeffs": d.ravel().tolist(),
        "per_view_rms": per_view.ravel().tolist(),
        "std_devs": std_in.ravel().tolist(),
        "seconds": best,
    }


def half_windows(c, cols, rows):
    """overcam's calibration half-windows (`adaptive_half_windows`): a quarter of each corner's
    distance to its nearest row, column or (divided by sqrt 2) diagonal neighbour, rounded,
    clamped to 4..11 px."""
    p = c.reshape(rows, cols, 2).astype(np.float64)
    near = np.full((rows, cols), np.inf)

    def link(a, b, d):
        near[a] = np.minimum(near[a], d)
        near[b] = np.minimum(near[b], d)

    s = np.s_
    link(s[:, :-1], s[:, 1:], np.linalg.norm(p[:, 1:] - p[:, :-1], axis=2))
    link(s[:-1, :], s[1:, :], np.linalg.norm(p[1:, :] - p[:-1, :], axis=2))
    link(s[:-1, :-1], s[1:, 1:], np.linalg.norm(p[1:, 1:] - p[:-1, :-1], axis=2) / np.sqrt(2))
    link(s[:-1, 1:], s[1:, :-1], np.linalg.norm(p[1:, :-1] - p[:-1, 1:], axis=2) / np.sqrt(2))
    # np.round is half-to-even, Rust's f64::round half-away: use floor(x + 0.5) (x >= 0).
    return np.clip(np.floor(near / 4.0 + 0.5), 4, 11).astype(int).ravel()


def find_corners(gray, cols, rows):
    """The corners of `find_corners_by`, without the detector's name."""
    found = find_corners_by(gray, cols, rows)
    return None if found is None else found[0]


def find_corners_by(gray, cols, rows):
    """findChessboardCorners, or where it finds no board findChessboardCornersSB
    (NORMALIZE_IMAGE | EXHAUSTIVE: a board either OpenCV detector finds is a view, as overcam
    must find it too), then cornerSubPix with overcam's per-corner half-windows (`half_windows`;
    the tutorial's fixed (11, 11) pulls corners of small squares towards their neighbours, even
    onto them), corners of one window size in one call. Returns (corners, "classic" | "sb")."""
    flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
    ok, c = cv2.findChessboardCorners(gray, (cols, rows), flags=flags)
    detector = "classic"
    if not ok:
        sb_flags = cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_EXHAUSTIVE
        ok, c = cv2.findChessboardCornersSB(gray, (cols, rows), flags=sb_flags)
        detector = "sb"
    if not ok:
        return None
    c = c.reshape(-1, 2).astype(np.float32)
    halves = half_windows(c, cols, rows)
    out = c.copy()
    for h in np.unique(halves):
        m = halves == h
        out[m] = cv2.cornerSubPix(gray, c[m].reshape(-1, 1, 2).copy(), (int(h), int(h)), (-1, -1),
                                  CRITERIA).reshape(-1, 2)
    return out.astype(np.float64), detector


def shared_set(set_name: str, d: pathlib.Path, meta: dict, out: pathlib.Path):
    cols, rows = meta["pattern_size"]
    square = float(meta.get("square_size", 1.0))
    files = sorted(p for p in d.iterdir() if p.suffix.lower() in (".jpg", ".jpeg", ".png"))
    grays = {p.name: cv2.imread(str(p), cv2.IMREAD_GRAYSCALE) for p in files}
    sizes = {}
    for name, g in grays.items():
        if g is not None:
            sizes.setdefault((g.shape[1], g.shape[0]), []).append(name)
    size = max(sizes, key=lambda s: len(sizes[s]))
    views, rejected = [], []
    for name, g in grays.items():
        if g is None:
            rejected.append({"image": name, "reason": "unreadable"})
            continue
        if (g.shape[1], g.shape[0]) != size:
            rejected.append({"image": name, "reason": f"size {g.shape[1]}x{g.shape[0]} differs from {size[0]}x{size[1]}"})
            continue
        found = find_corners_by(g, cols, rows)
        if found is None:
            rejected.append({"image": name, "reason": "board not found"})
            continue
        views.append({"image": name, "corners": found[0].tolist(), "detector": found[1]})
    obj = object_points(cols, rows, square)
    objs = [obj] * len(views)
    imgs = [np.array(v["corners"], np.float32).reshape(-1, 1, 2) for v in views]
    results = {k: calibrate(objs, imgs, size, f, 3 if f == 0 else 1) for k, f in FLAGS.items()}
    fixture = {
        "set": set_name,
        "dir": str(d.resolve()),
        "camera_model": meta.get("camera_model", "standard"),
        "board": {"cols": cols, "rows": rows, "square": square},
        "image_size": list(size),
        "views": views,
        "rejected": rejected,
        "opencv": results,
    }
    (out / f"{set_name}.json").write_text(json.dumps(fixture))


def renders_dir() -> pathlib.Path:
    root = pathlib.Path(__file__).resolve().parents[2]
    d = pathlib.Path(os.environ.get("OVERCAM_RENDERS", "target/renders"))
    if not d.is_absolute():
        d = root / d
    return d / "calib"


def synthetic(out: pathlib.Path):
    src = renders_dir()
    truth_file = src / "truth.json"
    if not truth_file.is_file():
        raise FileNotFoundError(
            f"{truth_file} missing: run `cargo run --release -p overcam-tools --bin render_chessboards -- "
            "--out target/renders/calib` first")
    truth = json.loads(truth_file.read_text())
    b = truth["board"]
    size = tuple(truth["image_size"])
    obj = object_points(b["cols"], b["rows"], b["square_m"])
    noisy = [v for v in truth["views"] if "noisy_corners" in v]
    imgs = [np.array(v["noisy_corners"], np.float32).reshape(-1, 1, 2) for v in noisy]
    # float32 is what OpenCV calibrates on; overcam gets the same rounded values.
    rounded = [i.reshape(-1, 2).astype(np.float64).tolist() for i in imgs]
    (out / "synthetic_corners.json").write_text(json.dumps({
        "image_size": list(size),
        "board": b,
        "views": [{"view": i, "corners": c} for i, c in enumerate(rounded)],
        "opencv": calibrate([obj] * len(imgs), imgs, size, 0),
    }))
    views, rejected = [], []
    rng = np.random.default_rng(20261213)
    for i, v in enumerate(truth["views"]):
        if "file" not in v:
            continue
        g = cv2.imread(str(src / v["file"]), cv2.IMREAD_GRAYSCALE)
        # findChessboardCorners takes ~5 s per rendered 1080p image here, so cornerSubPix
        # starts instead from the true corners moved by up to 1.5 px (a detector's error).
        start = np.array(v["corners"], np.float32) + rng.uniform(-1.5, 1.5, (len(v["corners"]), 2)).astype(np.float32)
        c = cv2.cornerSubPix(g, start.reshape(-1, 1, 2).copy(), (11, 11), (-1, -1), CRITERIA)
        views.append({
            "image": v["file"],
            "view": i,
            "start": start.astype(np.float64).tolist(),
            "corners": c.reshape(-1, 2).astype(np.float64).tolist(),
        })
    imgs = [np.array(v["corners"], np.float32).reshape(-1, 1, 2) for v in views]
    (out / "synthetic_images.json").write_text(json.dumps({
        "image_size": list(size),
        "board": b,
        "views": views,
        "rejected": rejected,
        "opencv": calibrate([obj] * len(imgs), imgs, size, 0),
    }))


def generate(out: pathlib.Path, data: pathlib.Path) -> None:
    sets = []
    for name, d, meta in photo_sets(data, kind="chessboard"):
        shared_set(name, d, meta, out)
        sets.append(name)
    (out / "sets.json").write_text(json.dumps(sets))
    synthetic(out)
