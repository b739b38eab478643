"""Area `charuco_wide`: OpenCV's `CharucoDetector.detectBoard` on ChArUco views through a wide
pinhole lens with strong distortion, with and without the camera matrix and distortion
coefficients (OpenCV's camera path: solvePnP on the markers, projectPoints of every corner),
for `tests/charuco_truth.rs`.

The lens: 1280x800, f = 520 px, the rational model k1 = 0.2667, k4 = 0.6 (a Pade fit of an
equidistant lens, about 135 degrees across the width), p1 = 0.001, p2 = -0.0005 (the camera of
the in-process renders of `tests/charuco_truth.rs`). Each view: `generateImage` of a 10x7 board
(40 mm squares, 30 mm DICT_4X4_50 markers), every other one with a grey rotated rectangle
painted over it (an occluder), warped by the board's exact homography into a pinhole canvas,
resampled at the wide image's undistorted rays (`undistortPointsIter` to 1e-12, rays whose
reprojection misses by more than 0.01 px are left grey), 2x2 supersampled, blurred
(sigma 0.7 px) and noisy (sigma 2). True corners: `projectPoints`. Writes `wide.json` (per view:
the image, the camera, the truth, each corner's visibility, OpenCV's corners without and with
the camera) and `views/*.png`; `wide_calibration.json`: `calibrateCameraCharucoExtended`
(rational model) from OpenCV's own corners of the views with at least 6, beside the true
camera matrix. Inputs are generated here from a fixed seed.
"""

import json
import pathlib

import cv2
import numpy as np

K = np.array([[520.0, 0, 639.5], [0, 520.0, 399.5], [0, 0, 1]])
D = np.array([0.2667, 0.0, 0.001, -0.0005, 0.0, 0.6, 0.0, 0.0])
SIZE = (1280, 800)
SQUARES, S, M, DICT = (10, 7), 0.04, 0.03, "DICT_4X4_50"
VIEWS = 12


def floats(a):
    return np.asarray(a, dtype=np.float64).tolist()


def detection(det, gray):
    corners, ids, _, _ = det.detectBoard(gray)
    if ids is None:
        return {"charuco_ids": [], "charuco_corners": []}
    return {"charuco_ids": ids.ravel().astype(int).tolist(),
            "charuco_corners": corners.reshape(-1, 2).astype(float).tolist()}


def generate(out: pathlib.Path, data: pathlib.Path) -> None:
    rng = np.random.default_rng(1919)
    d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, DICT))
    board = cv2.aruco.CharucoBoard(SQUARES, S, M, d)
    px = 40  # board image pixels per square
    to_m = np.array([[S / px, 0, 0.5 * S / px], [0, S / px, 0.5 * S / px], [0, 0, 1]])
    cw, ch, cf = 6000, 4000, 380.0
    kp = np.array([[cf, 0, cw / 2 - 0.5], [0, cf, ch / 2 - 0.5], [0, 0, 1]])
    w2, h2 = 2 * SIZE[0], 2 * SIZE[1]
    u, v = np.meshgrid((np.arange(w2) + 0.5) / 2 - 0.5, (np.arange(h2) + 0.5) / 2 - 0.5)
    pix = np.stack([u.ravel(), v.ravel()], axis=1).reshape(-1, 1, 2)
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-12)
    und = cv2.undistortPointsIter(pix, K, D, None, None, crit).reshape(-1, 2)
    back, _ = cv2.projectPoints(np.column_stack([und, np.ones(len(und))]), np.zeros(3), np.zeros(3), K, D)
    bad = np.linalg.norm(back.reshape(-1, 2) - pix.reshape(-1, 2), axis=1) > 0.01
    mapx = (und[:, 0] * cf + kp[0, 2]).astype(np.float32)
    mapy = (und[:, 1] * cf + kp[1, 2]).astype(np.float32)
    mapx[bad] = -1e4
    mapx, mapy = mapx.reshape(h2, w2), mapy.reshape(h2, w2)
    plain = cv2.aruco.CharucoDetector(board)
    params = cv2.aruco.CharucoParameters()
    params.cameraMatrix = K
    params.distCoeffs = D
    with_camera = cv2.aruco.CharucoDetector(board, params)
    obj = board.getChessboardCorners().astype(np.float64)
    (out / "views").mkdir(exist_ok=True)
    cases = []
    for k in range(VIEWS):
        bimg = board.generateImage((SQUARES[0] * px, SQUARES[1] * px), marginSize=0)
        hidden = np.zeros(len(obj), dtype=bool)
        if k % 2 == 1:
            c = (rng.uniform(1.5, 8.5) * S, rng.uniform(1.5, 5.5) * S)
            size = (rng.uniform(1.5, 2.5) * S, rng.uniform(1.0, 2.0) * S)
            ang = rng.uniform(0, 180)
            rect = ((c[0] / S * px - 0.5, c[1] / S * px - 0.5), (size[0] / S * px, size[1] / S * px), ang)
            cv2.fillPoly(bimg, [np.round(cv2.boxPoints(rect)).astype(np.int32)], 115)
            # hidden: inside the rectangle grown by a tenth of a square
            ca, sa = np.cos(np.radians(ang)), np.sin(np.radians(ang))
            dx, dy = obj[:, 0] - c[0], obj[:, 1] - c[1]
            uu, vv = ca * dx + sa * dy, -sa * dx + ca * dy
            hidden = (np.abs(uu) < size[0] / 2 + 0.1 * S) & (np.abs(vv) < size[1] / 2 + 0.1 * S)
        theta = np.radians(rng.uniform(0, 55))
        phi = rng.uniform(0, 2 * np.pi)
        dirn = np.array([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)])
        x0 = np.array([1.0, 0, 0]) - dirn * dirn[0]
        x0 /= np.linalg.norm(x0)
        y0 = np.cross(dirn, x0)
        base = np.stack([x0, y0, dirn], axis=1)
        roll, _ = cv2.Rodrigues(np.array([0, 0, rng.uniform(-0.6, 0.6)]))
        a = rng.uniform(0, 2 * np.pi)
        axis = x0 * np.cos(a) + y0 * np.sin(a)
        tilt, _ = cv2.Rodrigues(axis * np.radians(rng.uniform(0, 55)))
        r = tilt @ base @ roll
        centre = np.array([SQUARES[0] * S / 2, SQUARES[1] * S / 2, 0])
        t = dirn * rng.uniform(0.3, 0.7) - r @ centre
        h = kp @ np.column_stack([r[:, 0], r[:, 1], t]) @ to_m
        canvas = cv2.warpPerspective(bimg, h, (cw, ch), flags=cv2.INTER_LINEAR, borderValue=255)
        view = cv2.remap(canvas, mapx, mapy, cv2.INTER_LINEAR, borderValue=128)
        view = cv2.resize(view, SIZE, interpolation=cv2.INTER_AREA)
        view = cv2.GaussianBlur(view, (0, 0), 0.7)
        view = np.clip(view.astype(np.float64) + rng.normal(0, 2.0, view.shape), 0, 255).astype(np.uint8)
        rvec, _ = cv2.Rodrigues(r)
        true, _ = cv2.projectPoints(obj, rvec, t, K, D)
        true = true.reshape(-1, 2)
        cam = (r @ obj.T).T + t
        inside = (true[:, 0] >= 0) & (true[:, 1] >= 0) & (true[:, 0] <= SIZE[0] - 1) & (true[:, 1] <= SIZE[1] - 1)
        # corners of unmapped rays (beyond the model's usable field) are not visible either
        ix = np.clip(np.round(true[:, 0] * 2 + 0.5).astype(int), 0, w2 - 1)
        iy = np.clip(np.round(true[:, 1] * 2 + 0.5).astype(int), 0, h2 - 1)
        mapped = ~bad.reshape(h2, w2)[iy, ix]
        visible = inside & mapped & (cam[:, 2] > 0) & ~hidden
        file = f"views/wide_{k}.png"
        cv2.imwrite(str(out / file), view)
        cases.append({
            "image": file,
            "camera": {"camera_matrix": floats(K), "dist_coeffs": floats(D)},
            "truth": floats(true),
            "visible": visible.tolist(),
            "without_camera": detection(plain, view),
            "with_camera": detection(with_camera, view),
        })
    (out / "wide.json").write_text(json.dumps(cases))
    # Calibration from OpenCV's own corners (no camera given) of every view with at least 6,
    # rational model (the lens's own), run to convergence, against the true K and D.
    corners, ids = [], []
    for c in cases:
        det = c["without_camera"]
        if len(det["charuco_ids"]) >= 6:
            corners.append(np.array(det["charuco_corners"], dtype=np.float32).reshape(-1, 1, 2))
            ids.append(np.array(det["charuco_ids"], dtype=np.int32).reshape(-1, 1))
    crit = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 200, float(np.finfo(np.float64).eps))
    rms, k, dist, *_ = cv2.aruco.calibrateCameraCharucoExtended(
        corners, ids, board, SIZE, None, None, flags=cv2.CALIB_RATIONAL_MODEL, criteria=crit)
    (out / "wide_calibration.json").write_text(json.dumps({
        "views": len(corners), "rms": float(rms), "camera_matrix": floats(k),
        "dist_coeffs": floats(dist.ravel()), "true_camera_matrix": floats(K)}))
