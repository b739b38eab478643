"""cv2.projectPoints with its Jacobian, for tests/opencv_project.rs.

Cameras: every calibration in the shared data that has a camera_matrix (`*/meta/*.yml`,
`*/meta/*.yaml` and any `camera.yaml`, read with cv2.FileStorage), each with a few random poses,
plus 300 random cameras (fx 200..3000, principal point near the centre, 4, 5, 8, 12 and 14
distortion coefficients with realistic magnitudes, including strong barrel k1 = -0.4, the
rational model with large cancelling numerator/denominator terms as real rational
calibrations produce, thin prism and tilt) and a few with no distortion at all. Object points
are drawn in front of the camera inside its field of view (where the distortion polynomial
stays sane) and moved into the object frame with the inverse pose.

Everything is in `cases.json` (one entry per camera/pose: name, n_dist, n_points, jac_cols and
the offset in float64 units into `data.f64`) and `data.f64` (raw little-endian float64). A
case's block is: fx fy cx cy, dist (n_dist), rvec (3), tvec (3), object points (n_points x 3),
OpenCV's image points (n_points x 2), OpenCV's Jacobian (2 n_points x jac_cols, row-major).
"""

import json
import math
import pathlib

import cv2
import numpy as np

SEED = 4242
RANDOM_CAMERAS = 300
POINTS_PER_RANDOM_CAMERA = 12
POSES_PER_SHARED_CAMERA = 3
POINTS_PER_SHARED_POSE = 30


def _shared_calibrations(data: pathlib.Path):
    files = sorted(set(data.glob("*/meta/*.yml")) | set(data.glob("*/meta/*.yaml")) | set(data.glob("**/camera.yaml")))
    out = []
    for f in files:
        try:
            fs = cv2.FileStorage(str(f), cv2.FILE_STORAGE_READ)
        except cv2.error:
            continue
        if not fs.isOpened():
            continue
        node = fs.getNode("camera_matrix")
        if node.empty():
            fs.release()
            continue
        K = node.mat()
        d = fs.getNode("distortion_coefficients")
        dist = d.mat().ravel() if not d.empty() else np.zeros(0)
        w = fs.getNode("image_width")
        h = fs.getNode("image_height")
        size = (int(w.real()), int(h.real())) if not w.empty() and not h.empty() else (int(2 * K[0, 2]), int(2 * K[1, 2]))
        fs.release()
        out.append((str(f.relative_to(data)), K.astype(float), dist.astype(float), size))
    return out


def _random_camera(rng, i):
    w, h = [(640, 480), (800, 600), (1280, 720), (1920, 1080), (2592, 1944)][rng.integers(5)]
    fx = rng.uniform(200, 3000)
    fy = fx * rng.uniform(0.97, 1.03)
    cx = w / 2 + rng.normal(0, 0.02 * w)
    cy = h / 2 + rng.normal(0, 0.02 * h)
    K = np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1.0]])
    n = [4, 5, 8, 12, 14][i % 5]
    d = np.zeros(14)
    d[0] = -0.4 if i % 10 == 0 else rng.uniform(-0.45, 0.25)
    d[1] = rng.uniform(-0.2, 0.3)
    d[2], d[3] = rng.uniform(-0.005, 0.005, size=2)
    d[4] = rng.uniform(-0.1, 0.1)
    if n >= 8:
        if i % 3 == 0:
            # Rational calibrations often land on large, nearly cancelling terms.
            d[0] = rng.uniform(1, 20)
            d[5] = d[0] + rng.uniform(0.1, 0.6)
            d[1] = rng.uniform(-5, 10)
            d[6] = d[1] + rng.uniform(-0.5, 0.5)
            d[4] = rng.uniform(-1, 1)
            d[7] = d[4] + rng.uniform(-0.3, 0.3)
        else:
            d[5] = rng.uniform(-0.3, 0.6)
            d[6] = rng.uniform(-0.1, 0.2)
            d[7] = rng.uniform(-0.05, 0.1)
    if n >= 12:
        d[8:12] = rng.uniform(-0.003, 0.003, size=4)
    if n >= 14 and i % 4 != 0:
        d[12:14] = rng.uniform(-0.05, 0.05, size=2)
    return K, d[:n], (w, h)


def _rodrigues_matrix(rvec):
    R, _ = cv2.Rodrigues(np.asarray(rvec, dtype=float))
    return R


def _model_ok(d, x, y):
    """The distortion is usable here: denominator and radial factor well away from zero."""
    k = np.zeros(14)
    k[: len(d)] = d
    r2 = x * x + y * y
    num = 1 + k[0] * r2 + k[1] * r2**2 + k[4] * r2**3
    den = 1 + k[5] * r2 + k[6] * r2**2 + k[7] * r2**3
    return den > 0.2 and num / den > 0.3


def _pose_and_points(rng, K, d, size, n):
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    rvec = axis * rng.uniform(0, math.pi)
    tvec = rng.uniform([-0.5, -0.5, 0.2], [0.5, 0.5, 3.0])
    R = _rodrigues_matrix(rvec)
    w, h = size
    xmax = min((w / 2) / K[0, 0], 1.2)
    ymax = min((h / 2) / K[1, 1], 1.2)
    pts = []
    while len(pts) < n:
        x, y = rng.uniform(-xmax, xmax), rng.uniform(-ymax, ymax)
        if not _model_ok(d, x, y):
            continue
        depth = rng.uniform(0.3, 5.0)
        pc = np.array([x * depth, y * depth, depth])
        pts.append(R.T @ (pc - tvec))
    return rvec, tvec, np.array(pts)


def generate(out: pathlib.Path, data: pathlib.Path) -> None:
    rng = np.random.default_rng(SEED)
    cameras = [(name, K, d, size, POSES_PER_SHARED_CAMERA, POINTS_PER_SHARED_POSE)
               for name, K, d, size in _shared_calibrations(data)]
    assert cameras, f"no calibration with a camera_matrix under {data}"
    for i in range(RANDOM_CAMERAS):
        K, d, size = _random_camera(rng, i)
        cameras.append((f"random-{i:03}-n{len(d)}", K, d, size, 1, POINTS_PER_RANDOM_CAMERA))
    for i in range(10):
        K, _, size = _random_camera(rng, i)
        cameras.append((f"pinhole-{i}", K, np.zeros(0), size, 1, POINTS_PER_RANDOM_CAMERA))

    blocks, cases, offset = [], [], 0
    for name, K, d, size, poses, n in cameras:
        for p in range(poses):
            rvec, tvec, obj = _pose_and_points(rng, K, d, size, n)
            dist = d if len(d) else None
            img, jac = cv2.projectPoints(obj, rvec, tvec, K, dist)
            img = img.reshape(-1, 2)
            block = np.concatenate([
                [K[0, 0], K[1, 1], K[0, 2], K[1, 2]], d, rvec, tvec, obj.ravel(), img.ravel(), jac.ravel(),
            ])
            cases.append({"name": f"{name}#{p}", "n_dist": int(len(d)), "n_points": int(n),
                          "jac_cols": int(jac.shape[1]), "offset": offset})
            blocks.append(block)
            offset += len(block)
    np.concatenate(blocks).astype("<f8").tofile(out / "data.f64")
    (out / "cases.json").write_text(json.dumps(cases, indent=0))
