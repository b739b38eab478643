"""OpenCV fixtures for point undistortion and getOptimalNewCameraMatrix (area `undistort_points`).

Cameras: every calibration with a camera_matrix in the shared sets (`*/meta/*.yml`,
`*/meta/camera.yaml`, `*/author_calibration/camera.yaml`, read with cv2.FileStorage; a file
without image_width/image_height is taken as 640x480, the size of the OpenCV tutorial images,
and flagged `size_assumed`), plus random cameras from a fixed seed with 4, 5, 8, 12 and 14
coefficients (strong barrel k1 = -0.4, the rational model, small thin prism and tilt).

Per camera:
- `pixels`: random pixels over the image plus its four corners; OpenCV's undistortPoints of
  them without P (`und`), with P = K (`und_pk`), and with a rotation R and another matrix P
  (`und_pr`).
- ground truth: normalized points `truth_norm` (chosen where the model is invertible: positive
  Jacobian determinant all along the ray from the centre, projection inside the image), their
  pixels from cv2.projectPoints (`truth_px`), and OpenCV's undistortPoints of those pixels
  (`truth_und`).
- getOptimalNewCameraMatrix for several alpha, new sizes and centerPrincipalPoint, with roi.

Every float is stored bit-exactly in `data.bin` (little-endian f64); `cases.json` gives, for
each array, `[offset, count]` in f64 units.
"""

import json
import pathlib

import cv2
import numpy as np

SEED = 20261213
N_RANDOM = 300
N_PIXELS = 40
N_TRUTH = 30
SIZES = [(640, 480), (800, 600), (1280, 720), (1920, 1080), (1280, 1024)]


class Blob:
    def __init__(self):
        self.parts = []
        self.n = 0

    def put(self, arr):
        a = np.ascontiguousarray(np.asarray(arr, dtype="<f8").ravel())
        off = self.n
        self.parts.append(a)
        self.n += a.size
        return [off, int(a.size)]

    def write(self, path):
        np.concatenate(self.parts).astype("<f8").tofile(path)


def shared_cameras(data: pathlib.Path):
    files = sorted(
        set(data.glob("*/meta/*.yml"))
        | set(data.glob("*/meta/camera.yaml"))
        | set(data.glob("*/author_calibration/camera.yaml"))
    )
    out = []
    for f in files:
        fs = cv2.FileStorage(str(f), cv2.FILE_STORAGE_READ)
        if not fs.isOpened():
            continue
        km = fs.getNode("camera_matrix")
        if km.empty():
            fs.release()
            continue
        k = km.mat().astype(np.float64)
        dn = fs.getNode("distortion_coefficients")
        d = dn.mat().astype(np.float64).ravel() if not dn.empty() else np.zeros(0)
        w, h = fs.getNode("image_width"), fs.getNode("image_height")
        assumed = w.empty() or h.empty()
        size = (640, 480) if assumed else (int(w.real()), int(h.real()))
        fs.release()
        out.append((str(f.relative_to(data)), k, d, size, assumed))
    return out


def random_camera(rng, i):
    w, h = SIZES[i % len(SIZES)]
    n = [4, 5, 8, 12, 14][i % 5]
    # Focal length so that the half-diagonal spans 0.45 .. 0.95 in normalized units.
    half_diag = 0.5 * np.hypot(w, h)
    f = half_diag / rng.uniform(0.45, 0.95)
    k = np.array(
        [
            [f, 0.0, w / 2 + rng.uniform(-0.03, 0.03) * w],
            [0.0, f * rng.uniform(0.98, 1.02), h / 2 + rng.uniform(-0.03, 0.03) * h],
            [0.0, 0.0, 1.0],
        ]
    )
    d = np.zeros(n)
    style = rng.integers(0, 3)
    if style == 0:  # strong barrel
        d[0] = -0.4
        d[1] = rng.uniform(0.05, 0.2)
    else:
        d[0] = rng.uniform(-0.35, 0.25)
        d[1] = rng.uniform(-0.15, 0.15)
    d[2:4] = rng.uniform(-2e-3, 2e-3, 2)
    if n >= 5:
        d[4] = rng.uniform(-0.05, 0.05)
    if n >= 8:
        if rng.uniform() < 0.5:  # rational style: large numerator and denominator
            a = rng.uniform(0.5, 3.0)
            d[0] += a
            d[5] = a + rng.uniform(-0.1, 0.3)
            d[1] += a * rng.uniform(0.0, 0.5)
            d[6] = d[1] + rng.uniform(-0.1, 0.1)
            d[7] = rng.uniform(0.0, 0.3)
            d[4] = d[7] + rng.uniform(-0.05, 0.05)
        else:
            d[5:8] = rng.uniform(-0.1, 0.1, 3) * [1.0, 0.3, 0.1]
    if n >= 12:
        d[8:12] = rng.uniform(-2e-3, 2e-3, 4)
    if n >= 14:
        d[12:14] = rng.uniform(-0.01, 0.01, 2)
    return f"random-{i:03d}-{n}", k, d, (w, h), False


def tilt(tx, ty):
    cx, sx, cy, sy = np.cos(tx), np.sin(tx), np.cos(ty), np.sin(ty)
    rx = np.array([[1, 0, 0], [0, cx, sx], [0, -sx, cx]])
    ry = np.array([[cy, 0, -sy], [0, 1, 0], [sy, 0, cy]])
    r = ry @ rx
    pz = np.array([[r[2, 2], 0, -r[0, 2]], [0, r[2, 2], -r[1, 2]], [0, 0, 1]])
    return pz @ r


def distort(d, p):
    """Forward model on normalized points (n, 2), used only to choose invertible truth."""
    c = np.zeros(14)
    c[: d.size] = d
    x, y = p[:, 0], p[:, 1]
    r2 = x * x + y * y
    r4, r6 = r2 * r2, r2 * r2 * r2
    rad = (1 + c[0] * r2 + c[1] * r4 + c[4] * r6) / (1 + c[5] * r2 + c[6] * r4 + c[7] * r6)
    xd = x * rad + 2 * c[2] * x * y + c[3] * (r2 + 2 * x * x) + c[8] * r2 + c[9] * r4
    yd = y * rad + c[2] * (r2 + 2 * y * y) + 2 * c[3] * x * y + c[10] * r2 + c[11] * r4
    m = tilt(c[12], c[13])
    v = np.stack([xd, yd, np.ones_like(xd)]).T @ m.T
    return v[:, :2] / v[:, 2:3]


def invertible_along_ray(d, p, steps=24, h=1e-6):
    ok = np.ones(len(p), dtype=bool)
    for s in np.linspace(1.0 / steps, 1.0, steps):
        q = p * s
        jx = (distort(d, q + [h, 0]) - distort(d, q - [h, 0])) / (2 * h)
        jy = (distort(d, q + [0, h]) - distort(d, q - [0, h])) / (2 * h)
        det = jx[:, 0] * jy[:, 1] - jx[:, 1] * jy[:, 0]
        ok &= np.isfinite(det) & (det > 0.05)
    return ok


def und(px, k, d, r=None, p=None):
    return cv2.undistortPoints(px.reshape(-1, 1, 2), k, d, R=r, P=p).reshape(-1, 2)


def generate(out: pathlib.Path, data: pathlib.Path) -> None:
    rng = np.random.default_rng(SEED)
    blob = Blob()
    cams = shared_cameras(data) + [random_camera(rng, i) for i in range(N_RANDOM)]
    cases = []
    for name, k, d, (w, h), assumed in cams:
        pixels = np.vstack(
            [
                rng.uniform([0, 0], [w - 1, h - 1], (N_PIXELS, 2)),
                [[0, 0], [w - 1, 0], [0, h - 1], [w - 1, h - 1]],
            ]
        )
        rvec = rng.normal(0, 0.03, 3)
        r = cv2.Rodrigues(rvec)[0]
        p = k.copy()
        p[0, 0] *= rng.uniform(0.7, 1.1)
        p[1, 1] = p[0, 0] * rng.uniform(0.98, 1.02)
        p[0, 2] += rng.uniform(-20, 20)
        p[1, 2] += rng.uniform(-20, 20)
        # Ground truth: normalized points that land in the image, on the invertible branch.
        kinv = np.linalg.inv(k)
        truth = np.zeros((0, 2))
        for _ in range(20):
            q = rng.uniform([0, 0], [w - 1, h - 1], (4 * N_TRUTH, 2))
            cand = (np.hstack([q, np.ones((len(q), 1))]) @ kinv.T)[:, :2] * rng.uniform(
                0.6, 1.3, (len(q), 1)
            )
            proj = distort(d, cand) * [k[0, 0], k[1, 1]] + [k[0, 2], k[1, 2]]
            inside = (proj[:, 0] >= 0) & (proj[:, 0] <= w - 1) & (proj[:, 1] >= 0) & (proj[:, 1] <= h - 1)
            keep = inside & invertible_along_ray(d, cand)
            truth = np.vstack([truth, cand[keep]])[:N_TRUTH]
            if len(truth) >= N_TRUTH:
                break
        obj = np.hstack([truth, np.ones((len(truth), 1))])
        truth_px = cv2.projectPoints(obj.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), k, d)[0].reshape(-1, 2)
        optimal = []
        sizes = [(w, h), (int(round(w * 1.25)), int(round(h * 0.9)))]
        for alpha, new in [(a, sizes[0]) for a in (0.0, 0.25, 0.5, 1.0, -0.5, 1.5)] + [
            (a, sizes[1]) for a in (0.0, 0.5, 1.0)
        ]:
            for center in (False, True):
                m, roi = cv2.getOptimalNewCameraMatrix(k, d, (w, h), alpha, new, centerPrincipalPoint=center)
                optimal.append(
                    {
                        "alpha": alpha,
                        "new_size": list(new),
                        "center": center,
                        "matrix": blob.put(m),
                        "roi": [int(v) for v in roi],
                    }
                )
        cases.append(
            {
                "name": name,
                "size": [w, h],
                "size_assumed": assumed,
                "k": blob.put(k),
                "d": blob.put(d),
                "pixels": blob.put(pixels),
                "und": blob.put(und(pixels, k, d)),
                "und_pk": blob.put(und(pixels, k, d, p=k)),
                "r": blob.put(r),
                "p": blob.put(p),
                "und_pr": blob.put(und(pixels, k, d, r=r, p=p)),
                "truth_norm": blob.put(truth),
                "truth_px": blob.put(truth_px),
                "truth_und": blob.put(und(truth_px, k, d)),
                "optimal": optimal,
            }
        )
    blob.write(out / "data.bin")
    (out / "cases.json").write_text(
        json.dumps({"opencv": cv2.__version__, "seed": SEED, "cases": cases}, indent=0)
    )
