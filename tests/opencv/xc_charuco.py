"""ChArUco and grid boards: OpenCV's geometry and images (area `charuco`).

Writes into `out/`:
- `boards.json`: for ChArUco boards (sizes, lengths, layouts, first ids) OpenCV's marker ids
  and object corners (`getIds`, `getObjPoints`), chessboard corners (`getChessboardCorners`),
  and `checkCharucoCornersCollinear` on id lists (the nearest markers, `getNearestMarkerIdx`,
  are not exposed to Python in 4.14: the detection fixtures test them through interpolation);
  for grid boards the ids and object corners;
- `images.json` + `images/*.png`: `generateImage` of ChArUco and grid boards for several sizes,
  margins and border widths (combinations OpenCV refuses are listed with `"error": true`).
- `detect.json` (+ `views/*.png`, `photos/*.png`): `CharucoDetector.detectBoard` (default
  parameters) on the ChArUco photo sets (`"kind": "charuco"` in the shared data and in
  `tests/data`, `photo_sets.py`; each photo's grey pixels as `imread(IMREAD_GRAYSCALE)` gave
  them, under `photos/`, and its set's folder as `dir`) and on views rendered here (a
  `generateImage` board warped by a random homography, blurred, with noise, partly outside the
  frame or occluded; their true corner positions are stored): ChArUco ids and corners, marker
  ids and corners, and the corners interpolated from OpenCV's own markers (`detectBoard` with
  markers given).
- `fisheye.json` (+ `views/fisheye_*.png`): detectBoard on 16 views of a board through a
  190-degree Kannala-Brandt camera (rendered here, the camera and the true corners stored);
- `calibrate.json`: OpenCV's calibrations of the ChArUco photo sets with at least
  `MIN_CALIBRATION_VIEWS` usable views from its own detections (views with at least 6 corners,
  not collinear): `calibrateCameraCharucoExtended` with flags 0 and RATIONAL_MODEL (run to
  convergence, `CALIB_CRITERIA`), and `matchImagePoints` + `fisheye.calibrate`; and each view's
  board pose with the standard calibration (`matchImagePoints` + `solvePnP`, what
  `estimatePoseCharucoBoard` does), beside the corners it was computed from.
The rendered inputs are generated here from a fixed seed.
"""

import json
import pathlib

import cv2
import numpy as np

from photo_sets import photo_sets

CHARUCO = [
    # squares, square length, marker length, dictionary, legacy, first id
    ((5, 7), 0.04, 0.02, "DICT_4X4_50", False, 0),
    ((7, 5), 0.04, 0.03, "DICT_5X5_100", False, 0),
    ((8, 6), 0.015, 0.012, "DICT_4X4_50", False, 0),
    ((8, 6), 0.015, 0.012, "DICT_4X4_50", True, 0),
    ((5, 4), 1.0, 0.8, "DICT_6X6_250", True, 10),
    ((12, 9), 0.06, 0.047, "DICT_5X5_100", False, 0),
    ((18, 9), 0.015, 0.012, "DICT_4X4_250", False, 0),
    ((3, 3), 0.035, 0.026, "DICT_4X4_50", False, 0),
    ((2, 2), 1.0, 0.5, "DICT_4X4_50", True, 7),
]
GRID = [
    # markers, marker length, separation, dictionary, first id
    ((4, 3), 0.04, 0.01, "DICT_4X4_50", 0),
    ((5, 7), 0.05, 0.0125, "DICT_6X6_250", 3),
    ((1, 1), 1.0, 0.3, "DICT_4X4_50", 0),
    ((6, 2), 1.0, 0.3, "DICT_5X5_100", 20),
]
SIZES = [(600, 500), (500, 700), (1000, 1000), (333, 517), (1234, 873), (2480, 3508)]
MARGINS = [0, 10, 23]


def charuco_board(squares, s, m, dname, legacy, first):
    d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, dname))
    probe = cv2.aruco.CharucoBoard(squares, s, m, d)
    n = len(probe.getIds())
    b = cv2.aruco.CharucoBoard(squares, s, m, d, np.arange(first, first + n, dtype=np.int32))
    b.setLegacyPattern(legacy)
    return b


def grid_board(markers, m, g, dname, first):
    d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, dname))
    n = markers[0] * markers[1]
    return cv2.aruco.GridBoard(markers, m, g, d, np.arange(first, first + n, dtype=np.int32))


def floats(a):
    return np.asarray(a, dtype=np.float64).tolist()


def generate(out: pathlib.Path, data: pathlib.Path) -> None:
    rng = np.random.default_rng(19)
    boards = {"charuco": [], "grid": []}
    for squares, s, m, dname, legacy, first in CHARUCO:
        b = charuco_board(squares, s, m, dname, legacy, first)
        ncorners = (squares[0] - 1) * (squares[1] - 1)
        id_lists = [list(range(min(3, ncorners))), list(range(squares[0] - 1))]
        for _ in range(6):
            k = int(rng.integers(1, ncorners + 1))
            id_lists.append(sorted(rng.choice(ncorners, size=k, replace=False).tolist()))
        boards["charuco"].append({
            "squares": squares, "square_length": s, "marker_length": m, "dict": dname,
            "legacy": legacy, "first_id": first,
            "ids": b.getIds().ravel().tolist(),
            "obj_points": [floats(o) for o in b.getObjPoints()],
            "chessboard_corners": floats(b.getChessboardCorners()),
            "collinear": [{"ids": ids, "collinear": bool(b.checkCharucoCornersCollinear(
                np.array(ids, dtype=np.int32)))} for ids in id_lists],
        })
    for markers, m, g, dname, first in GRID:
        b = grid_board(markers, m, g, dname, first)
        boards["grid"].append({
            "markers": markers, "marker_length": m, "separation": g, "dict": dname, "first_id": first,
            "ids": b.getIds().ravel().tolist(), "obj_points": [floats(o) for o in b.getObjPoints()],
        })
    (out / "boards.json").write_text(json.dumps(boards))

    (out / "images").mkdir()
    cases = []

    def draw(kind, k, board, size, margin, border, desc):
        case = dict(desc, kind=kind, board=k, size=size, margin=margin, border=border)
        try:
            img = board.generateImage(size, marginSize=margin, borderBits=border)
        except cv2.error:
            case["error"] = True
            cases.append(case)
            return
        file = f"images/{kind}{k}_{size[0]}x{size[1]}_m{margin}_b{border}.png"
        cv2.imwrite(str(out / file), img)
        case["file"] = file
        cases.append(case)

    for k, (squares, s, m, dname, legacy, first) in enumerate(CHARUCO):
        b = charuco_board(squares, s, m, dname, legacy, first)
        for size in SIZES:
            for margin in MARGINS:
                for border in (1, 2):
                    if size == (2480, 3508) and (margin, border) != (23, 1):
                        continue  # one A4-at-300-dpi print per board keeps the fixtures small
                    draw("charuco", k, b, size, margin, border, {})
    for k, (markers, m, g, dname, first) in enumerate(GRID):
        b = grid_board(markers, m, g, dname, first)
        for size in [(600, 600), (600, 500), (801, 433)]:
            for margin in (0, 10):
                for border in (1, 2):
                    draw("grid", k, b, size, margin, border, {})
    (out / "images.json").write_text(json.dumps(cases, indent=0))
    generate_detection(out, data)
    generate_calibration(out, data)
    generate_fisheye(out)


# Detection: the ChArUco photo sets (`"kind": "charuco"` in the shared data and in `tests/data`,
# `photo_sets.py`) and views rendered here (a board image from generateImage warped by a known
# homography, partly outside the frame, partly occluded).
def charuco_sets(data: pathlib.Path):
    """(name, folder, board key) of every ChArUco photo set."""
    return [(name, d, (tuple(meta["squares"]), meta["square_length"], meta["marker_length"],
                       meta["dictionary"], meta["legacy_pattern"], 0))
            for name, d, meta in photo_sets(data, kind="charuco")]


# Sets calibrated by `generate_calibration`: at least this many usable views (a set of a few
# frames of one board pose, such as psegs-ios-charuco's 5, does not constrain a camera).
MIN_CALIBRATION_VIEWS = 8

# calibrateCamera's own default stops after 30 iterations; on a narrow lens with a weakly
# determined principal point (pycamset-mono-charuco, f = 2860 px, cx standard deviation 8.8 px)
# its rational fit has not converged by then (cx 608.8 after 30, 612.3 after 100 and after 1000
# iterations). The reference is the converged minimum.
CALIB_CRITERIA = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 200, float(np.finfo(np.float64).eps))
VIEWS = [
    # board index in CHARUCO, image size, views, occlude
    (1, (1280, 960), 8, False),
    (5, (1280, 960), 6, True),
    (3, (1024, 768), 6, False),
    (6, (1280, 720), 4, True),
]


def detector_for(squares, s, m, dname, legacy, first):
    board = charuco_board(squares, s, m, dname, legacy, first)
    return board, cv2.aruco.CharucoDetector(board)


def detection(det, gray):
    cc, ci, mc, mi = det.detectBoard(gray)
    out = {
        "charuco_ids": [] if ci is None else ci.ravel().tolist(),
        "charuco_corners": [] if cc is None else floats(cc.reshape(-1, 2)),
        "marker_ids": [] if mi is None else mi.ravel().tolist(),
        "marker_corners": [floats(c.reshape(4, 2)) for c in mc],
    }
    # The interpolation alone, from OpenCV's own markers.
    if mi is not None and len(mi):
        cc2, ci2, _, _ = det.detectBoard(gray, markerCorners=mc, markerIds=mi)
        out["from_markers_ids"] = [] if ci2 is None else ci2.ravel().tolist()
        out["from_markers_corners"] = [] if cc2 is None else floats(cc2.reshape(-1, 2))
    return out


def random_view(rng, board_px, size, partial):
    """A homography from the board image to a view: tilted up to ~50 degrees, rotated, and
    with `partial` shifted so that part of the board leaves the frame."""
    bw, bh = board_px
    w, h = size
    src = np.float32([[0, 0], [bw, 0], [bw, bh], [0, bh]])
    scale = rng.uniform(0.55, 0.85) * min(w / bw, h / bh)
    cx, cy = w / 2 + rng.uniform(-0.1, 0.1) * w, h / 2 + rng.uniform(-0.1, 0.1) * h
    if partial:
        cx += rng.choice([-1, 1]) * rng.uniform(0.25, 0.4) * w
    ang = rng.uniform(-np.pi, np.pi)
    rot = np.array([[np.cos(ang), -np.sin(ang)], [np.sin(ang), np.cos(ang)]])
    pts = (src - [bw / 2, bh / 2]) * scale
    # perspective: shrink one side
    k = rng.uniform(0.0, 0.35)
    side = rng.integers(0, 4)
    idx = [(side + i) % 4 for i in range(2)]
    pts[idx] *= 1 - k
    dst = np.float32(pts @ rot.T + [cx, cy])
    return cv2.getPerspectiveTransform(src, dst)


def generate_detection(out: pathlib.Path, data: pathlib.Path) -> None:
    rng = np.random.default_rng(1919)
    (out / "views").mkdir()
    cases = []
    (out / "photos").mkdir()
    for name, folder, key in charuco_sets(data):
        _, det = detector_for(*key)
        for img in sorted(folder.glob("*.jpg")):
            gray = cv2.imread(str(img), cv2.IMREAD_GRAYSCALE)
            # The grey pixels OpenCV saw: the Rust detection checks run on these, so that they
            # compare the detectors and not the JPEG decoders (zune-jpeg's IDCT differs from
            # libjpeg-turbo's by one grey level on about 0.6 % of pixels, tests/opencv_image_io.rs).
            grey_file = f"photos/{name}__{img.stem}.png"
            cv2.imwrite(str(out / grey_file), gray)
            cases.append(dict(detection(det, gray), image=f"data:{name}/{img.name}", gray=grey_file,
                              dir=str(folder.resolve()),
                              board=dict(zip(["squares", "square_length", "marker_length", "dict",
                                              "legacy", "first_id"], key))))
    for k, size, n, occlude in VIEWS:
        key = CHARUCO[k]
        board, det = detector_for(*key)
        squares = key[0]
        px = 60
        bimg = board.generateImage((squares[0] * px + 2 * px, squares[1] * px + 2 * px), marginSize=px)
        for v in range(n):
            hmat = random_view(rng, bimg.shape[::-1], size, partial=(v % 3 == 2))
            view = cv2.warpPerspective(bimg, hmat, size, flags=cv2.INTER_LINEAR, borderValue=200)
            # Soften and add noise, as a camera would.
            view = cv2.GaussianBlur(view, (3, 3), 0.8)
            noise = rng.normal(0, 3.0, view.shape)
            view = np.clip(view.astype(np.float64) * 0.8 + 30 + noise, 0, 255).astype(np.uint8)
            if occlude and v % 2 == 1:
                x0, y0 = int(rng.uniform(0.3, 0.6) * size[0]), int(rng.uniform(0.3, 0.6) * size[1])
                view[y0:y0 + size[1] // 6, x0:x0 + size[0] // 8] = 90
            file = f"views/board{k}_{v}.png"
            cv2.imwrite(str(out / file), view)
            # True corner positions: the board's corners in the board image (a square edge lies
            # half a pixel before the first pixel of the square, pixel centres at integers),
            # through the warp (which maps pixel centres to pixel centres).
            obj = board.getChessboardCorners()[:, :2] / key[1] * px + px - 0.5
            true = cv2.perspectiveTransform(obj.reshape(-1, 1, 2).astype(np.float64), hmat).reshape(-1, 2)
            cases.append(dict(detection(det, view), image=file, truth=floats(true),
                              board=dict(zip(["squares", "square_length", "marker_length", "dict",
                                              "legacy", "first_id"], key))))
    (out / "detect.json").write_text(json.dumps(cases))


def generate_calibration(out: pathlib.Path, data: pathlib.Path) -> None:
    """OpenCV's calibrations from its own ChArUco detections of the photo sets:
    `calibrateCameraCharucoExtended` (flags 0 and RATIONAL_MODEL) and, as OpenCV has no
    ChArUco path through cv::fisheye, `matchImagePoints` + `fisheye.calibrate`."""
    results = []
    for name, folder, key in charuco_sets(data):
        board, det = detector_for(*key)
        corners, ids, size = [], [], None
        for img in sorted(folder.glob("*.jpg")):
            gray = cv2.imread(str(img), cv2.IMREAD_GRAYSCALE)
            size = gray.shape[::-1]
            cc, ci, _, _ = det.detectBoard(gray)
            if ci is not None and len(ci) >= 6 and not board.checkCharucoCornersCollinear(ci):
                corners.append(cc)
                ids.append(ci)
        if len(corners) < MIN_CALIBRATION_VIEWS:
            continue
        entry = {"set": name, "dir": str(folder.resolve()), "views": len(corners), "image_size": list(size),
                 "models": {}}
        for model, flags in (("standard", 0), ("rational", cv2.CALIB_RATIONAL_MODEL)):
            rms, k, d, *_ = cv2.aruco.calibrateCameraCharucoExtended(corners, ids, board, size, None, None,
                                                                      flags=flags, criteria=CALIB_CRITERIA)
            entry["models"][model] = {"rms": rms, "camera_matrix": floats(k), "dist_coeffs": floats(d.ravel())}
        # Board poses with the standard calibration (estimatePoseCharucoBoard = matchImagePoints +
        # solvePnP ITERATIVE), on OpenCV's own corners, which are stored with them.
        k_std = np.array(entry["models"]["standard"]["camera_matrix"])
        d_std = np.array(entry["models"]["standard"]["dist_coeffs"])
        entry["poses"] = []
        for cc, ci in zip(corners, ids):
            o, i = board.matchImagePoints(cc, ci)
            ok, rvec, tvec = cv2.solvePnP(o, i, k_std, d_std)
            entry["poses"].append({"charuco_ids": ci.ravel().tolist(), "charuco_corners": floats(cc.reshape(-1, 2)),
                                   "rvec": floats(rvec.ravel()), "tvec": floats(tvec.ravel()), "ok": bool(ok)})
        obj, imgp = [], []
        for cc, ci in zip(corners, ids):
            o, i = board.matchImagePoints(cc, ci)
            obj.append(o.astype(np.float64).reshape(-1, 1, 3))
            imgp.append(i.astype(np.float64).reshape(-1, 1, 2))
        flags = cv2.fisheye.CALIB_RECOMPUTE_EXTRINSIC | cv2.fisheye.CALIB_FIX_SKEW
        crit = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 100, 1e-10)
        rms, k, d, _, _ = cv2.fisheye.calibrate(obj, imgp, size, None, None, flags=flags, criteria=crit)
        entry["models"]["fisheye"] = {"rms": rms, "camera_matrix": floats(k), "dist_coeffs": floats(d.ravel())}
        results.append(entry)
    (out / "calibrate.json").write_text(json.dumps(results, indent=1))


# Fisheye views: a Kannala-Brandt camera (cv::fisheye) of 1280x960 with a 190-degree diagonal
# field, boards posed in 3D at up to ~70 degrees off the axis. Each view is rendered through a
# virtual pinhole canvas (the board warped into it by its exact homography) resampled at the
# fisheye image's undistorted rays; true corners go through cv2.fisheye.distortPoints.
FISHEYE_K = np.array([[380.0, 0, 639.5], [0, 380.0, 479.5], [0, 0, 1]])
FISHEYE_D = np.array([0.02, -0.006, 0.001, -0.0002])
FISHEYE_SIZE = (1280, 960)
FISHEYE_BOARD = 1  # CHARUCO[1]: 7x5, 0.04 / 0.03, DICT_5X5_100


def rodrigues(rng, max_tilt):
    axis = rng.normal(size=3)
    axis[2] = 0
    axis /= np.linalg.norm(axis)
    r, _ = cv2.Rodrigues(axis * rng.uniform(0.2, max_tilt))
    return r


def fisheye_views(rng, n):
    squares, s, m, dname, legacy, first = CHARUCO[FISHEYE_BOARD]
    board = charuco_board(squares, s, m, dname, legacy, first)
    px = 40  # board image pixels per square
    bimg = board.generateImage((squares[0] * px, squares[1] * px), marginSize=0)
    # board image pixel (centre convention) -> board metres
    to_m = np.array([[s / px, 0, 0.5 * s / px], [0, s / px, 0.5 * s / px], [0, 0, 1]])
    cw, ch, cf = 4800, 3600, 380.0
    kp = np.array([[cf, 0, cw / 2 - 0.5], [0, cf, ch / 2 - 0.5], [0, 0, 1]])
    # the fisheye image's rays on the canvas, sampled 2x2 per pixel (averaged below)
    w2, h2 = 2 * FISHEYE_SIZE[0], 2 * FISHEYE_SIZE[1]
    u, v = np.meshgrid((np.arange(w2) + 0.5) / 2 - 0.5, (np.arange(h2) + 0.5) / 2 - 0.5)
    pix = np.stack([u.ravel(), v.ravel()], axis=1).reshape(-1, 1, 2)
    und = cv2.fisheye.undistortPoints(pix, FISHEYE_K, FISHEYE_D).reshape(-1, 2)
    mapx = (und[:, 0] * cf + kp[0, 2]).reshape(h2, w2).astype(np.float32)
    mapy = (und[:, 1] * cf + kp[1, 2]).reshape(h2, w2).astype(np.float32)
    # rays beyond about 83 degrees have no useful pinhole point: off the canvas
    theta_d = np.hypot((pix[:, 0, 0] - FISHEYE_K[0, 2]) / FISHEYE_K[0, 0],
                       (pix[:, 0, 1] - FISHEYE_K[1, 2]) / FISHEYE_K[1, 1])
    mapx[(theta_d > 1.45).reshape(h2, w2)] = -1e4
    views = []
    for _ in range(n):
        off = rng.uniform(0.3, 1.2)  # angle of the board centre off the axis, radians
        az = rng.uniform(-np.pi, np.pi)
        dist = rng.uniform(0.22, 0.4)
        centre = dist * np.array([np.sin(off) * np.cos(az), np.sin(off) * np.sin(az), np.cos(off)])
        r = rodrigues(rng, 0.6)
        # face the camera roughly, then tilt
        look = -centre / np.linalg.norm(centre)
        z = -look
        x = np.cross([0, 1, 0], z)
        x /= np.linalg.norm(x)
        y = np.cross(z, x)
        r = np.stack([x, y, z], axis=1) @ r
        half = np.array([squares[0] * s / 2, squares[1] * s / 2, 0])
        t = centre - r @ half
        h = kp @ np.column_stack([r[:, 0], r[:, 1], t]) @ to_m
        canvas = cv2.warpPerspective(bimg, h, (cw, ch), flags=cv2.INTER_LINEAR, borderValue=170)
        view = cv2.remap(canvas, mapx, mapy, cv2.INTER_LINEAR, borderValue=170)
        view = cv2.resize(view, FISHEYE_SIZE, interpolation=cv2.INTER_AREA)
        view = cv2.GaussianBlur(view, (3, 3), 0.7)
        view = np.clip(view.astype(np.float64) * 0.85 + 20 + rng.normal(0, 2.5, view.shape), 0, 255)
        obj = np.column_stack([board.getChessboardCorners()[:, :2], np.zeros(len(board.getChessboardCorners()))])
        cam = (r @ obj.T).T + t
        norm = cam[:, :2] / cam[:, 2:3]
        true = cv2.fisheye.distortPoints(norm.reshape(-1, 1, 2), FISHEYE_K, FISHEYE_D).reshape(-1, 2)
        views.append((view.astype(np.uint8), true))
    return board, views


def generate_fisheye(out: pathlib.Path) -> None:
    rng = np.random.default_rng(1717)
    board, views = fisheye_views(rng, 16)
    det = cv2.aruco.CharucoDetector(board)
    key = CHARUCO[FISHEYE_BOARD]
    cases = []
    for k, (view, true) in enumerate(views):
        file = f"views/fisheye_{k}.png"
        cv2.imwrite(str(out / file), view)
        cases.append(dict(detection(det, view), image=file, truth=floats(true),
                          camera={"camera_matrix": floats(FISHEYE_K), "dist_coeffs": floats(FISHEYE_D)},
                          board=dict(zip(["squares", "square_length", "marker_length", "dict", "legacy",
                                          "first_id"], key))))
    (out / "fisheye.json").write_text(json.dumps(cases))
