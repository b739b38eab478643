"""cv2.fisheye fixtures for tests/opencv_fisheye.rs (area `fisheye`).

Cameras (all inputs drawn from the fixed seed or read from the shared data, and written out
beside OpenCV's answers, so both sides see the same numbers):
- `t265`: an Intel RealSense T265 style 163-degree lens, f ~ 286 on 848x800 with
  k ~ [-0.004, 0.04, -0.038, 0.006] (a round image circle inside the frame);
- `stereopi-author`: the stereopi author's cv2.fisheye.calibrate result, 320x240, from
  `stereopi-fisheye-left/set.json`;
- `wide200`: a 200-degree equidistant-like lens whose image circle (beyond 90 degrees) fits
  in a 1280x960 frame: the pixels past 90 degrees are where OpenCV clamps theta_d to pi/2;
- `fold`: k1 = -0.3 (theta_d stops rising at 60 degrees): pixels beyond the fold return
  OpenCV's (-1e6, -1e6) sentinel;
- `mild-NN`: random mild lenses (fields of 90 to 150 degrees across the diagonal, 640x480 to
  1920x1080, small k1..k4), half of them with a skew alpha.

Per camera (`cameras[i]` in `cases.json`; every array is `[offset, count]` in float64 units
into `data.bin`, raw little-endian float64; K is row-major 3x3 with K[0,1] = 0, D is 4
values):
- `project`: POSES random poses and one with rvec = 0, each with `alpha` (the camera's for
  the last two), `rvec`, `tvec`, object points `obj` (n x 3, in front of the camera up to
  89.5 degrees or just inside the fold, a few at that limit, and in the first pose three on
  or next to the axis), OpenCV's `img` (n x 2) and its Jacobian `jac` (2n x 15: fx fy cx cy
  k1..k4 r1..r3 t1..t3 alpha).
- `behind`: object points behind the camera (camera frame, R = I, t = 0) and OpenCV's
  projectPoints of them (mirrored: no test of the sign of Z).
- `distort`: normalized points `norm` and `cv2.fisheye.distortPoints` of them with alpha
  (`distorted`, keyword arguments only: four positional arguments bind the output).
- `undistort`: `pixels` (uniform over the image, the corners and edge midpoints, the
  principal point and a point 1e-7 px from it, a radial sweep up to and beyond the lens's
  field, and radii where OpenCV's Newton takes 8, 9, 10 and more than 10 steps), OpenCV's undistortPoints without R/P (`und`) and its own distortPoints of that
  (`und_reproj`), with P only (`und_p`, P = the balance-0.5 new camera matrix `p`, or K where
  that is NaN), with R and P (`und_rp`, rotation `r`, matrix `p_r`). Ground truth:
  normalized points `truth_norm` inside the field, their pixels `truth_px` (distortPoints)
  and OpenCV's undistortPoints of those (`truth_und`), and their pixels with the camera's
  skew `alpha` (`truth_px_alpha`).
- `maps`: initUndistortRectifyMap(K, D, R, P, size, CV_32FC1) for (R, P) pairs (the
  balance-0.5 matrix with a rotation, K, K with half the focal length, the balance-1 matrix
  for a new size, and for the T265 a 100-degree turn); the maps are
  stored on a deterministic grid (`cols`, `rows`: every MAP_STRIDE-th pixel plus the last
  column/row) as `map_x`, `map_y` (row-major over the grid, f32 values widened to f64,
  +-inf kept); for the FIXED_MAPS cameras also the CV_16SC2 map on the same grid
  (`fixed_xy`, 2 per entry, and `fixed_frac`). A matrix that is NaN gives no map.
- `estimate`: estimateNewCameraMatrixForUndistortRectify for balance {0, 0.5, 1}, fov_scale
  {1, 1.3}, R none or `r`, new_size none or (1.25 w, 0.9 h) (`matrix`), plus the four edge
  midpoints (`midpoints_px`), OpenCV's undistortPoints of them with that R (`midpoints`, to
  see sentinels) and OpenCV's distortPoints of their undistortion without R
  (`midpoints_reproj`: where it misses the midpoint, OpenCV's answer is no solution).
- `pnp`: planar 9x6 targets (2.5 cm), each `obj`, `img` (noise-free or 0.3 px noise), and
  `cv2.fisheye.solvePnP(..., flags=SOLVEPNP_IPPE)` (`rvec`, `tvec`).
"""

import json
import math
import pathlib

import cv2
import numpy as np

SEED = 17170417
N_MILD = 8
N_PIXELS = 60
N_TRUTH = 40
POSES = 3
POINTS_PER_POSE = 24
MAP_STRIDE = 7
SENTINEL = -1.0e6
# Cameras whose maps are also stored in the fixed-point form (CV_16SC2).
FIXED_MAPS = ("t265", "stereopi-author", "fold")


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


def theta_d(k, t):
    t2 = t * t
    return t * (1 + k[0] * t2 + k[1] * t2**2 + k[2] * t2**3 + k[3] * t2**4)


def slope(k, t):
    t2 = t * t
    return 1 + 3 * k[0] * t2 + 5 * k[1] * t2**2 + 7 * k[2] * t2**3 + 9 * k[3] * t2**4


def field_limit(k):
    """The first angle (radians, <= pi) where theta_d stops rising (a fine grid is enough:
    points are kept well inside it)."""
    ts = np.linspace(0, math.pi, 200001)[1:]
    bad = np.nonzero(slope(k, ts) <= 0)[0]
    return float(ts[bad[0] - 1]) if bad.size else math.pi


def invert(k, td, limit):
    """theta in [0, limit] with theta_d(theta) = td by bisection (float64 truth)."""
    lo, hi = 0.0, limit
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if theta_d(k, mid) < td:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def newton_steps(k, td):
    """How many Newton steps OpenCV's undistortPoints takes (default criteria: stop when a
    step is below 1e-8; more than 10 means its sentinel). Only used to choose inputs."""
    td = min(td, math.pi / 2)
    th = td
    for j in range(1, 40):
        t2 = th * th
        a, b, c, e = k[0] * t2, k[1] * t2**2, k[2] * t2**3, k[3] * t2**4
        fix = (th * (1 + a + b + c + e) - td) / (1 + 3 * a + 5 * b + 7 * c + 9 * e)
        th -= fix
        if abs(fix) < 1e-8:
            return j
    return 99


def slow_radii(k):
    """Distorted radii (normalized) where OpenCV's Newton needs 8, 9, 10 and more than 10
    steps: near a fold or near the pi/2 clamp, where a wrong iteration count changes the
    answer or the sentinel."""
    top = min(theta_d(k, min(field_limit(k), math.pi)) * 1.02, math.pi / 2)
    out = {}
    for td in np.linspace(0.01, top, 100000):
        n = newton_steps(k, td)
        if n >= 8 and min(n, 11) not in out:
            out[min(n, 11)] = td
    return [out[c] for c in sorted(out)]


def rotation(rng, sigma):
    return cv2.Rodrigues(rng.normal(0, sigma, 3))[0]


def cameras(rng, data: pathlib.Path):
    out = []

    def cam(name, fx, fy, cx, cy, d, size, alpha):
        k = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
        out.append((name, k, np.asarray(d, dtype=float), size, alpha))

    cam("t265", 285.7212, 286.8345, 424.8649, 399.5137, [-0.00403, 0.03961, -0.03774, 0.00618], (848, 800), 0.0)
    s = json.loads((data / "stereopi-fisheye-left/set.json").read_text())["author_intrinsics"]
    kk = np.array(s["K"], dtype=float)
    cam("stereopi-author", kk[0, 0], kk[1, 1], kk[0, 2], kk[1, 2], s["D_fisheye"], tuple(s["image_size"]), 0.0)
    # 200 degrees across a 960 px circle: theta_d(100 deg) * f = 470 px.
    kw = [0.012, -0.004, 0.0008, -0.00005]
    fw = 470.0 / theta_d(kw, math.radians(100))
    cam("wide200", fw, fw * 1.002, 641.3, 479.2, kw, (1280, 960), 0.003)
    cam("fold", 300.0, 299.0, 320.5, 239.5, [-0.3, 0.0, 0.0, 0.0], (640, 480), 0.0)
    sizes = [(640, 480), (1280, 720), (1920, 1080), (1280, 960)]
    for i in range(N_MILD):
        w, h = sizes[i % len(sizes)]
        fov = math.radians(rng.uniform(90, 150))  # across the diagonal
        d = [rng.uniform(-0.05, 0.1), rng.uniform(-0.05, 0.05), rng.uniform(-0.02, 0.02), rng.uniform(-0.01, 0.01)]
        f = 0.5 * math.hypot(w, h) / theta_d(d, fov / 2)
        alpha = rng.uniform(1e-3, 5e-3) * rng.choice([-1, 1]) if i % 2 else 0.0
        cam(
            f"mild-{i:02d}", f, f * rng.uniform(0.98, 1.02),
            w / 2 + rng.uniform(-0.02, 0.02) * w, h / 2 + rng.uniform(-0.02, 0.02) * h, d, (w, h), alpha,
        )
    return out


def usable(k):
    """Angles (radians) where both models agree: below the fold and below 90 degrees."""
    return min(field_limit(k), math.pi / 2)


def directions(rng, n, tmax):
    """Unit rays in front of the camera up to tmax, a few of them close to it."""
    t = rng.uniform(0, tmax, n)
    t[: max(1, n // 8)] = tmax * rng.uniform(0.99, 1.0, max(1, n // 8))
    p = rng.uniform(-math.pi, math.pi, n)
    return np.stack([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)], axis=1)


def project_cases(rng, blob, k, d, alpha_cam):
    tmax = min(usable(d) * 0.995, math.radians(89.5))
    out = []
    for pose in range(POSES + 1):
        rvec = rng.normal(size=3)
        rvec *= rng.uniform(0, math.pi) / np.linalg.norm(rvec)
        if pose == POSES:
            rvec = np.zeros(3)  # the Rodrigues derivative at the identity
        tvec = rng.uniform([-0.5, -0.5, 0.2], [0.5, 0.5, 3.0])
        r = cv2.Rodrigues(rvec)[0]
        rays = directions(rng, POINTS_PER_POSE, tmax)
        if pose == 0:
            # On the axis and within OpenCV's r <= 1e-8 branch (cdist = 1), and just outside it.
            for i, t in enumerate((0.0, 1e-9, 3e-8)):
                rays[-1 - i] = [math.sin(t) * 0.6, math.sin(t) * 0.8, math.cos(t)]
        cam_pts = rays * rng.uniform(0.3, 5.0, (POINTS_PER_POSE, 1))
        obj = (cam_pts - tvec) @ r  # R^T (P - t), row-wise
        alpha = alpha_cam if pose >= POSES - 1 else 0.0
        img, jac = cv2.fisheye.projectPoints(obj.reshape(-1, 1, 3), rvec, tvec, k, d, alpha=alpha)
        out.append(
            {
                "alpha": alpha,
                "rvec": blob.put(rvec),
                "tvec": blob.put(tvec),
                "obj": blob.put(obj),
                "img": blob.put(img.reshape(-1, 2)),
                "jac": blob.put(jac),
                "jac_cols": int(jac.shape[1]),
            }
        )
    return out


def und(px, k, d, r=None, p=None):
    return cv2.fisheye.undistortPoints(px.reshape(-1, 1, 2), k, d, R=r, P=p).reshape(-1, 2)


def undistort_case(rng, blob, k, d, size, alpha):
    w, h = size
    fx, fy, cx, cy = k[0, 0], k[1, 1], k[0, 2], k[1, 2]
    lim = field_limit(d)
    td_lim = theta_d(d, min(lim, math.pi))
    sweep = []
    # Along a few directions: theta up to and past min(fold, 90 deg), theta_d past the fold
    # (no preimage) and past pi/2 (OpenCV clamps), in normalized distorted units.
    for phi in rng.uniform(-math.pi, math.pi, 6):
        u = np.array([math.cos(phi), math.sin(phi)])
        radii = [theta_d(d, t) for t in (0.9 * usable(d), 0.99 * usable(d), 0.9999 * usable(d))]
        radii += [theta_d(d, min(lim, math.pi / 2) * 1.02), td_lim * 1.05, math.pi / 2 * 1.1, 3.0]
        sweep += [u * rr for rr in radii]
    for td in slow_radii(d):
        phi = rng.uniform(-math.pi, math.pi)
        sweep.append(np.array([math.cos(phi), math.sin(phi)]) * td)
    sweep = np.array(sweep) * [fx, fy] + [cx, cy]
    pixels = np.vstack(
        [
            rng.uniform([0, 0], [w - 1, h - 1], (N_PIXELS, 2)),
            [[0, 0], [w - 1, 0], [0, h - 1], [w - 1, h - 1], [w // 2, 0], [w, h // 2], [w // 2, h], [0, h // 2]],
            [[cx, cy], [cx + 1e-7, cy]],
            sweep,
        ]
    )
    r = rotation(rng, 0.05)
    p = cv2.fisheye.estimateNewCameraMatrixForUndistortRectify(k, d, size, np.eye(3), balance=0.5)
    p_r = cv2.fisheye.estimateNewCameraMatrixForUndistortRectify(k, d, size, r, balance=0.5)
    # Where an edge midpoint is OpenCV's sentinel those are NaN: use K instead.
    p = p if np.all(np.isfinite(p)) else k.copy()
    p_r = p_r if np.all(np.isfinite(p_r)) else k.copy()
    # Ground truth inside the field (theta below min(fold, 89 deg)).
    tmax = min(usable(d) * 0.98, math.radians(89.0))
    rays = directions(rng, N_TRUTH, tmax)
    truth = rays[:, :2] / rays[:, 2:3]
    truth_px = cv2.fisheye.distortPoints(truth.reshape(-1, 1, 2), K=k, D=d).reshape(-1, 2)
    truth_px_alpha = cv2.fisheye.distortPoints(truth.reshape(-1, 1, 2), K=k, D=d, alpha=alpha).reshape(-1, 2)
    u0 = und(pixels, k, d)
    return r, {
        "pixels": blob.put(pixels),
        "und": blob.put(u0),
        # OpenCV's forward model of its own answer (the sentinel too): where this is not the
        # input pixel, the answer is not a solution (theta_d clamped, or a root past 90 deg).
        "und_reproj": blob.put(cv2.fisheye.distortPoints(u0.reshape(-1, 1, 2), K=k, D=d).reshape(-1, 2)),
        "p": blob.put(p),
        "und_p": blob.put(und(pixels, k, d, p=p)),
        "r": blob.put(r),
        "p_r": blob.put(p_r),
        "und_rp": blob.put(und(pixels, k, d, r=r, p=p_r)),
        "truth_norm": blob.put(truth),
        "truth_px": blob.put(truth_px),
        "truth_und": blob.put(und(truth_px, k, d)),
        "alpha": alpha,
        "truth_px_alpha": blob.put(truth_px_alpha),
    }


def grid(n):
    g = list(range(0, n, MAP_STRIDE))
    if g[-1] != n - 1:
        g.append(n - 1)
    return g


def map_cases(rng, blob, k, d, size, big_turn, fixed):
    w, h = size
    pairs = []
    r = rotation(rng, 0.05)
    pairs.append(("balance0.5+R", r, cv2.fisheye.estimateNewCameraMatrixForUndistortRectify(k, d, size, r, balance=0.5), size))
    pairs.append(("K", np.eye(3), k.copy(), size))
    # Half the focal length: a wide view, past the fold of the lenses that have one.
    pairs.append(("K/2", np.eye(3), k * [[0.5], [0.5], [1.0]], size))
    new = (int(round(w * 1.25)), int(round(h * 0.9)))
    pairs.append(
        ("balance1+new_size", np.eye(3),
         cv2.fisheye.estimateNewCameraMatrixForUndistortRectify(k, d, size, np.eye(3), balance=1.0, new_size=new), new)
    )
    if big_turn:
        # 100 degrees about y: most rays end up behind the new camera (w <= 0: +-inf).
        pairs.append(("turn100", cv2.Rodrigues(np.array([0.0, math.radians(100), 0.0]))[0], k.copy(), size))
    out = []
    for name, rr, pp, (mw, mh) in pairs:
        if not np.all(np.isfinite(pp)):
            # A sentinel edge midpoint makes OpenCV's new matrix NaN (the estimate cases
            # check that ours is an error there): no map to compare.
            continue
        m1, m2 = cv2.fisheye.initUndistortRectifyMap(k, d, rr, pp, (mw, mh), cv2.CV_32FC1)
        cols, rows = grid(mw), grid(mh)
        sx = m1[np.ix_(rows, cols)].astype(np.float64)
        sy = m2[np.ix_(rows, cols)].astype(np.float64)
        entry = {
            "name": name,
            "size": [mw, mh],
            "r": blob.put(rr),
            "p": blob.put(pp),
            "cols": cols,
            "rows": rows,
            "map_x": blob.put(sx),
            "map_y": blob.put(sy),
        }
        if fixed:
            # The CV_16SC2 + CV_16UC1 pair that undistortImage builds.
            f1, f2 = cv2.fisheye.initUndistortRectifyMap(k, d, rr, pp, (mw, mh), cv2.CV_16SC2)
            entry["fixed_xy"] = blob.put(f1[np.ix_(rows, cols)].astype(np.float64))
            entry["fixed_frac"] = blob.put(f2[np.ix_(rows, cols)].astype(np.float64))
        out.append(entry)
    return out


def estimate_cases(blob, k, d, size, r):
    w, h = size
    mids = np.array([[w // 2, 0], [w, h // 2], [w // 2, h], [0, h // 2]], dtype=float)
    # OpenCV's own forward model of its undistorted midpoints (before R): where this misses
    # a midpoint, OpenCV's answer there is no solution (theta_d clamped, a mirrored root
    # past 90 degrees, or the sentinel).
    mid_reproj = cv2.fisheye.distortPoints(und(mids, k, d).reshape(-1, 1, 2), K=k, D=d).reshape(-1, 2)
    out = []
    for rot_name, rr in (("none", None), ("r", r)):
        mid_und = und(mids, k, d, r=rr)
        for new in (None, (int(round(w * 1.25)), int(round(h * 0.9)))):
            for balance in (0.0, 0.5, 1.0):
                for fov in (1.0, 1.3):
                    kw = {"balance": balance, "fov_scale": fov}
                    if new is not None:
                        kw["new_size"] = new
                    m = cv2.fisheye.estimateNewCameraMatrixForUndistortRectify(
                        k, d, size, np.eye(3) if rr is None else rr, **kw
                    )
                    out.append(
                        {
                            "balance": balance,
                            "fov_scale": fov,
                            "r": rot_name,
                            "new_size": list(new) if new else None,
                            "matrix": blob.put(m),
                            "midpoints": blob.put(mid_und),
                            "midpoints_px": blob.put(mids),
                            "midpoints_reproj": blob.put(mid_reproj),
                        }
                    )
    return out


def pnp_cases(rng, blob, k, d):
    gx, gy = np.meshgrid(np.arange(9), np.arange(6))
    board = np.stack([gx.ravel() * 0.025, gy.ravel() * 0.025, np.zeros(54)], axis=1)
    board -= board.mean(axis=0) * [1, 1, 0]
    tmax = min(usable(d) * 0.9, math.radians(80))
    out = []
    for i in range(4):
        for _ in range(1000):
            rvec = rng.normal(0, 0.5, 3) + [math.pi, 0, 0]
            depth = rng.uniform(0.2, 0.8)
            ang = rng.uniform(0, tmax * 0.8)
            phi = rng.uniform(-math.pi, math.pi)
            tvec = depth * np.array([math.tan(ang) * math.cos(phi), math.tan(ang) * math.sin(phi), 1.0])
            cam_pts = board @ cv2.Rodrigues(rvec)[0].T + tvec
            th = np.arctan2(np.hypot(cam_pts[:, 0], cam_pts[:, 1]), cam_pts[:, 2])
            if np.all(cam_pts[:, 2] > 0) and th.max() < tmax:
                break
        img, _ = cv2.fisheye.projectPoints(board.reshape(-1, 1, 3), rvec, tvec, k, d)
        img = img.reshape(-1, 2)
        noise = 0.3 if i % 2 else 0.0
        img = img + rng.normal(0, noise, img.shape)
        # Both point arrays must be 2- and 3-channel (the internal undistortPoints asserts).
        ok, rv, tv = cv2.fisheye.solvePnP(
            board.reshape(-1, 1, 3), img.reshape(-1, 1, 2), k, d, flags=cv2.SOLVEPNP_IPPE
        )
        assert ok
        out.append(
            {
                "noise_px": noise,
                "obj": blob.put(board),
                "img": blob.put(img),
                "true_rvec": blob.put(rvec),
                "true_tvec": blob.put(tvec),
                "rvec": blob.put(rv),
                "tvec": blob.put(tv),
            }
        )
    return out


def generate(out: pathlib.Path, data: pathlib.Path) -> None:
    rng = np.random.default_rng(SEED)
    blob = Blob()
    cases = []
    for name, k, d, size, alpha in cameras(rng, data):
        behind = directions(rng, 8, min(math.radians(80), 0.95 * usable(d)))
        behind = behind * [1, 1, -1] * rng.uniform(0.5, 3.0, (8, 1))
        behind_img, _ = cv2.fisheye.projectPoints(behind.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), k, d)
        tmax = min(usable(d) * 0.995, math.radians(89.9))
        rays = directions(rng, 30, tmax)
        norm = rays[:, :2] / rays[:, 2:3]
        distorted = cv2.fisheye.distortPoints(norm.reshape(-1, 1, 2), K=k, D=d, alpha=alpha).reshape(-1, 2)
        r, undistort = undistort_case(rng, blob, k, d, size, alpha)
        case = {
            "name": name,
            "size": list(size),
            "k": blob.put(k),
            "d": blob.put(d),
            "alpha": alpha,
            "field_limit_deg": math.degrees(field_limit(d)),
            "project": project_cases(rng, blob, k, d, alpha),
            "behind": {"obj": blob.put(behind), "img": blob.put(behind_img.reshape(-1, 2))},
            "distort": {"alpha": alpha, "norm": blob.put(norm), "distorted": blob.put(distorted)},
            "undistort": undistort,
            "maps": map_cases(rng, blob, k, d, size, big_turn=(name == "t265"), fixed=name in FIXED_MAPS),
            "pnp": pnp_cases(rng, blob, k, d),
            "estimate": estimate_cases(blob, k, d, size, r),
        }
        cases.append(case)
    blob.write(out / "data.bin")
    (out / "cases.json").write_text(
        json.dumps({"opencv": cv2.__version__, "seed": SEED, "sentinel": SENTINEL, "cameras": cases}, indent=0)
    )

