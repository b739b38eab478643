"""Area `fisheye_calib`: `cv2.fisheye.calibrate` on the shared fisheye chessboard sets and on
a synthetic wide lens where it is known to fail.

The sets are those of the `--data` folder and of the repository's own `tests/data/`
(`photo_sets.py`) whose `set.json` has `"kind": "chessboard"` and `"camera_model": "fisheye"`.
Per set (`dir` is its folder):
- the corners of xc_calibrate.find_corners (findChessboardCorners ADAPTIVE_THRESH |
  NORMALIZE_IMAGE, then cornerSubPix with per-corner windows, 30 iterations, 0.001) are written, so overcam
  calibrates on the same points;
- cv2.fisheye.calibrate with RECOMPUTE_EXTRINSIC | FIX_SKEW (OpenCV's tutorial baseline,
  opencv-notes §9.5), with the same plus CHECK_COND, and with flags 0: K, D, rms, or the error
  message; the best of 3 timings (seconds) of the baseline.

`synthetic_wide.json`: a 1280x1280 sensor, f = 330, k = (0.02, -0.01, 0.004, -0.001), 16 views
of a 9x6 board projected with cv2.fisheye.projectPoints (fixed seed, 0.03 px noise): the case
where the start f = max(w, h)/2 = 640 makes `InitExtrinsics` assert (§9.5). The truth, the
corners and OpenCV's outcome are written.
"""

import json
import pathlib
import time

import cv2
import numpy as np

import xc_calibrate
from photo_sets import REPO_DATA, photo_sets

BASELINE = cv2.fisheye.CALIB_RECOMPUTE_EXTRINSIC | cv2.fisheye.CALIB_FIX_SKEW
FLAGS = {
    "baseline": BASELINE,
    "check_cond": BASELINE | cv2.fisheye.CALIB_CHECK_COND,
    "flags0": 0,
}
CRITERIA = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 100, np.finfo(float).eps)


def fisheye_calibrate(obj, img, size, flags, repeats=1):
    """OpenCV's answer, or its error message."""
    objs = [o.reshape(-1, 1, 3).astype(np.float64) for o in obj]
    imgs = [i.reshape(-1, 1, 2).astype(np.float64) for i in img]
    best = None
    try:
        for _ in range(repeats):
            t0 = time.perf_counter()
            rms, k, d, _rv, _tv = cv2.fisheye.calibrate(
                objs, imgs, size, np.eye(3), np.zeros(4), flags=flags, criteria=CRITERIA)
            dt = time.perf_counter() - t0
            best = dt if best is None else min(best, dt)
    except cv2.error as e:
        return {"ok": False, "error": str(e).strip().splitlines()[-1]}
    ok = bool(np.isfinite(rms) and np.all(np.isfinite(k)) and np.all(np.isfinite(d)))
    return {
        "ok": ok,
        "rms": float(rms),
        "camera_matrix": k.tolist(),
        "dist_coeffs": d.ravel().tolist(),
        "seconds": best,
    }


def shared_set(name, d, meta, out):
    """Writes `<name>.json` and returns the name."""
    cols, rows = meta["pattern_size"]
    square = float(meta.get("square_size", 1.0))
    files = sorted(p for p in d.iterdir() if p.suffix.lower() in (".jpg", ".jpeg", ".png"))
    views, rejected, size = [], [], None
    for p in files:
        g = cv2.imread(str(p), cv2.IMREAD_GRAYSCALE)
        if g is None:
            rejected.append({"image": p.name, "reason": "unreadable"})
            continue
        size = size or (g.shape[1], g.shape[0])
        c = xc_calibrate.find_corners(g, cols, rows)
        if c is None:
            rejected.append({"image": p.name, "reason": "board not found"})
            continue
        views.append({"image": p.name, "corners": c.tolist()})
    obj = xc_calibrate.object_points(cols, rows, square).astype(np.float64)
    # OpenCV calibrates on float32 corners in most programs; the fixture keeps float64.
    imgs = [np.array(v["corners"], np.float64) for v in views]
    results = {k: fisheye_calibrate([obj] * len(imgs), imgs, size, f, 3 if k == "baseline" else 1)
               for k, f in FLAGS.items()}
    (out / f"{name}.json").write_text(json.dumps({
        "set": name,
        "dir": str(d.resolve()),
        "board": {"cols": cols, "rows": rows, "square": square},
        "image_size": list(size),
        "views": views,
        "rejected": rejected,
        "opencv": results,
    }))
    return name


def synthetic_wide(out):
    size = (1280, 1280)
    k = np.array([[330.0, 0.0, 639.5], [0.0, 330.0, 639.5], [0.0, 0.0, 1.0]])
    d = np.array([0.02, -0.01, 0.004, -0.001])
    obj = xc_calibrate.object_points(9, 6, 0.04).astype(np.float64)
    rng = np.random.default_rng(20261224)
    views = []
    while len(views) < 16:
        z = rng.uniform(0.22, 0.45)
        rvec = np.array([rng.uniform(-0.7, 0.7), rng.uniform(-0.7, 0.7), rng.uniform(-0.5, 0.5)])
        tvec = np.array([rng.uniform(-1.6, 1.3) * z, rng.uniform(-1.5, 1.3) * z, z])
        cam = (cv2.Rodrigues(rvec)[0] @ obj.T).T + tvec
        if np.any(cam[:, 2] <= 0):
            continue
        p, _ = cv2.fisheye.projectPoints(obj.reshape(-1, 1, 3), rvec, tvec, k, d)
        p = p.reshape(-1, 2)
        if np.any(p < 2) or np.any(p > np.array(size) - 3):
            continue
        p = p + rng.normal(0.0, 0.03, p.shape)
        views.append({"rvec": rvec.tolist(), "tvec": tvec.tolist(), "corners": p.tolist()})
    imgs = [np.array(v["corners"]) for v in views]
    results = {name: fisheye_calibrate([obj] * len(imgs), imgs, size, f) for name, f in FLAGS.items()}
    (out / "synthetic_wide.json").write_text(json.dumps({
        "board": {"cols": 9, "rows": 6, "square": 0.04},
        "image_size": list(size),
        "truth": {"camera_matrix": k.tolist(), "dist_coeffs": d.tolist()},
        "noise_px": 0.03,
        "views": views,
        "opencv": results,
    }))


def generate(out, data):
    sets = [shared_set(name, d, meta, out)
            for name, d, meta in photo_sets(data, kind="chessboard", camera_model="fisheye")]
    if not sets:
        raise FileNotFoundError(f"no fisheye chessboard set in {data} or {REPO_DATA}")
    (out / "sets.json").write_text(json.dumps(sets))
    synthetic_wide(out)
