"""cv2.solvePnPGeneric with SOLVEPNP_IPPE_SQUARE / SOLVEPNP_IPPE and cv2.solvePnPRefineLM, for
tests/opencv_ippe.rs and tests/pose_truth.rs.

Cases (`cases.json` + raw little-endian float64 `cases.f64`):
- photos: every image of `kerbaljeb-webcam-aruco-4x4` and `opencv-contrib-aruco-tutorial` with
  intrinsics. cv2.aruco.ArucoDetector (the dictionary from set.json; the custom tutorial
  dictionary read with Dictionary.readDictionary through FileStorage) gives OpenCV's own
  corners, which go to solvePnPGeneric(IPPE_SQUARE) as float64 exactly as stored here. The
  marker side comes from set.json (cm -> m); images without one (the custom-dictionary
  photos) use 1.0 with the tutorial camera: only the agreement with OpenCV is tested there.
- random: planar point sets (N = 4..20, object plane z = 0 or a general plane, random
  cameras with distortion, random poses, 0-1 px noise) with SOLVEPNP_IPPE, and square
  markers with SOLVEPNP_IPPE_SQUARE.
- every case also stores solvePnPRefineLM (default criteria) started from solution 0.

A case's block at `offset`: fx fy cx cy, dist (n_dist), object points (3n), image points
(2n), then per solution rvec (3) tvec (3) error (1), then, if `refined`, rvec (3) tvec (3).

Truth set (`truth.json` + `truth.f64`, camera fx fy cx cy and dist at offset 0): one
distorted 1920x1080 camera, 10 000 square markers
anywhere in the image (where the 5-iteration undistortion of OpenCV is worst: corners) at
random distances, tilts and in-plane rotations with Gaussian corner noise (sigma 0.1-1
px). Per case: side, true rvec (3), true tvec (3), noisy corners (8), OpenCV's solution 0
rvec (3) tvec (3) (IPPE_SQUARE), its solvePnPRefineLM rvec (3) tvec (3), and OpenCV's
solution 1 rvec (3) tvec (3) (solution 0 again when there is none).
"""

import json
import math
import pathlib

import cv2
import numpy as np

SEED = 20261213
RANDOM_PLANAR = 300
RANDOM_SQUARE = 300
TRUTH_CASES = 10000
TRUTH_K = np.array([[1400.0, 0.0, 962.0], [0.0, 1395.0, 541.0], [0.0, 0.0, 1.0]])
TRUTH_D = np.array([-0.30, 0.11, 0.0008, -0.0005, -0.02])
TRUTH_SIZE = (1920, 1080)


class Writer:
    def __init__(self):
        self.data = []
        self.cases = []

    def add(self, values):
        off = len(self.data)
        self.data.extend(float(v) for v in np.asarray(values, dtype=np.float64).ravel())
        return off

    def save(self, out: pathlib.Path, stem: str, header: dict):
        header = dict(header)
        header["cases"] = self.cases
        header["total_f64"] = len(self.data)
        (out / f"{stem}.json").write_text(json.dumps(header, indent=0))
        np.asarray(self.data, dtype="<f8").tofile(out / f"{stem}.f64")


def square_points(side):
    h = side / 2.0
    return np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]], dtype=np.float64)


def run_case(w, name, kind, flag, obj, img, K, D):
    obj = np.ascontiguousarray(obj, dtype=np.float64).reshape(-1, 3)
    img = np.ascontiguousarray(img, dtype=np.float64).reshape(-1, 2)
    D = np.asarray(D, dtype=np.float64).ravel()
    flags = cv2.SOLVEPNP_IPPE_SQUARE if flag == "IPPE_SQUARE" else cv2.SOLVEPNP_IPPE
    try:
        n_sol, rvecs, tvecs, errs = cv2.solvePnPGeneric(obj, img, K, D, flags=flags)
    except cv2.error:
        n_sol, rvecs, tvecs, errs = 0, [], [], None
    off = w.add([K[0, 0], K[1, 1], K[0, 2], K[1, 2]])
    w.add(D)
    w.add(obj)
    w.add(img)
    for i in range(n_sol):
        w.add(rvecs[i].ravel())
        w.add(tvecs[i].ravel())
        w.add([errs.ravel()[i]])
    refined = False
    if n_sol > 0:
        r = rvecs[0].reshape(3, 1).copy()
        t = tvecs[0].reshape(3, 1).copy()
        cv2.solvePnPRefineLM(obj, img, K, D, r, t)
        w.add(r.ravel())
        w.add(t.ravel())
        refined = True
    w.cases.append(
        dict(name=name, kind=kind, flag=flag, n=len(obj), n_dist=len(D), offset=off,
             solutions=int(n_sol), refined=refined)
    )


def read_camera(path: pathlib.Path):
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    K = fs.getNode("camera_matrix").mat().astype(np.float64)
    D = fs.getNode("distortion_coefficients").mat().astype(np.float64).ravel()
    fs.release()
    return K, D


def dictionary(set_dir: pathlib.Path, spec: str):
    if spec.startswith("custom:"):
        fs = cv2.FileStorage(str(set_dir / spec[len("custom:"):]), cv2.FILE_STORAGE_READ)
        d = cv2.aruco.Dictionary()
        d.readDictionary(fs.root())
        fs.release()
        return d
    return cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, spec))


def photos(w, data: pathlib.Path):
    for set_name in ["kerbaljeb-webcam-aruco-4x4", "opencv-contrib-aruco-tutorial"]:
        set_dir = data / set_name
        meta = json.loads((set_dir / "set.json").read_text())
        for image_name, info in sorted(meta["images"].items()):
            intr = info.get("intrinsics")
            lengths = info.get("marker_length", {})
            unit = info.get("marker_length_unit", "m")
            scale = 0.01 if unit.startswith("cm") else 1.0
            if intr is None:
                if not info["dictionary"].startswith("custom:"):
                    continue
                intr = "meta/tutorial_camera_params.yml"  # arbitrary: agreement only
                lengths = {"*": 1.0}
                scale = 1.0
            K, D = read_camera(set_dir / intr)
            gray = cv2.imread(str(set_dir / image_name), cv2.IMREAD_GRAYSCALE)
            if gray is None:
                continue
            det = cv2.aruco.ArucoDetector(dictionary(set_dir, info["dictionary"]), cv2.aruco.DetectorParameters())
            corners, ids, _ = det.detectMarkers(gray)
            if ids is None:
                continue
            for c, i in zip(corners, ids.ravel()):
                length = lengths.get(str(int(i)), lengths.get("*"))
                if length is None:
                    length = 0.05  # marker of unknown size: agreement only
                    scale_i = 1.0
                else:
                    scale_i = scale
                side = float(length) * scale_i
                img = c.reshape(4, 2).astype(np.float64)
                run_case(w, f"{set_name}/{image_name}#{int(i)}", "photo", "IPPE_SQUARE",
                         square_points(side), img, K, D)


def random_camera(rng):
    W, H = [(640, 480), (1280, 720), (1920, 1080)][rng.integers(3)]
    f = rng.uniform(500, 2000)
    K = np.array([[f, 0, W / 2 + rng.uniform(-20, 20)], [0, f * rng.uniform(0.98, 1.02), H / 2 + rng.uniform(-20, 20)], [0, 0, 1.0]])
    kind = rng.integers(3)
    if kind == 0:
        D = np.zeros(0)
    elif kind == 1:
        D = np.array([rng.uniform(-0.35, 0.1), rng.uniform(-0.05, 0.15), rng.uniform(-2e-3, 2e-3), rng.uniform(-2e-3, 2e-3), rng.uniform(-0.03, 0.01)])
    else:
        D = np.array([rng.uniform(-0.2, 0.1), rng.uniform(-0.05, 0.1), rng.uniform(-1e-3, 1e-3), rng.uniform(-1e-3, 1e-3)])
    return K, D, (W, H)


def rot(axis, angle):
    return cv2.Rodrigues(np.asarray(axis, float).reshape(3, 1) * angle)[0]


def random_pose(rng, K, size, radius, dmin, dmax, tilt_max_deg, margin=0.2):
    """A plane pose: object z towards the camera, tilted, centre inside the image."""
    W, H = size
    for _ in range(100):
        depth = rng.uniform(dmin, dmax)
        u = rng.uniform(margin * W, (1 - margin) * W)
        v = rng.uniform(margin * H, (1 - margin) * H)
        centre = np.array([(u - K[0, 2]) / K[0, 0] * depth, (v - K[1, 2]) / K[1, 1] * depth, depth])
        spin = rot([0, 0, 1], rng.uniform(-math.pi, math.pi))
        az = rng.uniform(0, 2 * math.pi)
        tilt = rot([math.cos(az), math.sin(az), 0], math.radians(rng.uniform(0, tilt_max_deg)))
        facing = rot([1, 0, 0], math.pi)  # object z -> camera -z
        R = tilt @ facing @ spin
        rvec = cv2.Rodrigues(R)[0].ravel()
        return rvec, centre
    raise RuntimeError("no pose")


def project(obj, rvec, tvec, K, D):
    p, _ = cv2.projectPoints(obj, rvec.reshape(3, 1), tvec.reshape(3, 1), K, D)
    return p.reshape(-1, 2)


def in_view(obj, rvec, tvec, px, size):
    R = cv2.Rodrigues(rvec.reshape(3, 1))[0]
    z = (obj @ R.T + tvec)[:, 2]
    W, H = size
    return bool(np.all(z > 0) and np.all(px[:, 0] > 0) and np.all(px[:, 0] < W - 1) and np.all(px[:, 1] > 0) and np.all(px[:, 1] < H - 1))


def random_cases(w, rng):
    made = 0
    while made < RANDOM_PLANAR:
        K, D, size = random_camera(rng)
        n = int(rng.integers(4, 21))
        extent = rng.uniform(0.1, 1.0)
        pts = np.column_stack([rng.uniform(-extent / 2, extent / 2, (n, 2)), np.zeros(n)])
        rvec, tvec = random_pose(rng, K, size, extent, 3 * extent, 8 * extent, 60)
        if made % 3 == 2:
            # A general object plane: move the points off z = 0 and compensate in the pose.
            Rp = rot(rng.normal(size=3) / np.linalg.norm(rng.normal(size=3)), rng.uniform(0.2, 1.5))
            Rp = cv2.Rodrigues(cv2.Rodrigues(Rp)[0])[0]
            tp = rng.uniform(-0.5, 0.5, 3)
            obj = pts @ Rp.T + tp
            R = cv2.Rodrigues(rvec.reshape(3, 1))[0] @ Rp.T
            tvec = tvec - R @ tp
            rvec = cv2.Rodrigues(R)[0].ravel()
        else:
            obj = pts
        px = project(obj, rvec, tvec, K, D)
        if not in_view(obj, rvec, tvec, px, size):
            continue
        px = px + rng.normal(0, rng.uniform(0, 1.0), px.shape)
        run_case(w, f"planar{made}", "random", "IPPE", obj, px, K, D)
        made += 1
    made = 0
    while made < RANDOM_SQUARE:
        K, D, size = random_camera(rng)
        side = rng.uniform(0.02, 0.3)
        obj = square_points(side)
        rvec, tvec = random_pose(rng, K, size, side, 4 * side, 40 * side, 75)
        px = project(obj, rvec, tvec, K, D)
        if not in_view(obj, rvec, tvec, px, size):
            continue
        px = px + rng.normal(0, rng.uniform(0, 1.0), px.shape)
        run_case(w, f"square{made}", "random", "IPPE_SQUARE", obj, px, K, D)
        # The same corners through the planar solver.
        run_case(w, f"square{made}-as-planar", "random", "IPPE", obj, px, K, D)
        made += 1


def truth(out: pathlib.Path, rng):
    w = Writer()
    K, D, size = TRUTH_K, TRUTH_D, TRUTH_SIZE
    w.add([K[0, 0], K[1, 1], K[0, 2], K[1, 2]])  # camera at offset 0, then dist
    w.add(D)
    made = 0
    while made < TRUTH_CASES:
        side = rng.uniform(0.03, 0.2)
        obj = square_points(side)
        rvec, tvec = random_pose(rng, K, size, side, 0.3, 4.0, 70, margin=0.02)
        px = project(obj, rvec, tvec, K, D)
        if not in_view(obj, rvec, tvec, px, size):
            continue
        # The marker must be at least ~8 px wide to be detectable.
        if np.linalg.norm(px[0] - px[2]) < 12:
            continue
        sigma = rng.uniform(0.1, 1.0)
        noisy = px + rng.normal(0, sigma, px.shape)
        n_sol, rvecs, tvecs, _ = cv2.solvePnPGeneric(obj, noisy, K, D, flags=cv2.SOLVEPNP_IPPE_SQUARE)
        if n_sol == 0:
            continue
        r = rvecs[0].reshape(3, 1).copy()
        t = tvecs[0].reshape(3, 1).copy()
        cv2.solvePnPRefineLM(obj, noisy, K, D, r, t)
        off = w.add([side])
        w.add(rvec)
        w.add(tvec)
        w.add(noisy)
        w.add(rvecs[0].ravel())
        w.add(tvecs[0].ravel())
        w.add(r.ravel())
        w.add(t.ravel())
        second = n_sol > 1
        w.add(rvecs[1].ravel() if second else rvecs[0].ravel())
        w.add(tvecs[1].ravel() if second else tvecs[0].ravel())
        w.cases.append(dict(offset=off, sigma_px=sigma, second=bool(second)))
        made += 1
    w.save(out, "truth", dict(n_dist=len(D), size=list(size), block_f64=33))


def generate(out: pathlib.Path, data: pathlib.Path) -> None:
    rng = np.random.default_rng(SEED)
    w = Writer()
    photos(w, data)
    random_cases(w, rng)
    w.save(out, "cases", dict(opencv=cv2.__version__))
    truth(out, rng)
