"""Area `files`: calibration files written and read by cv2.FileStorage.

Writes into the fixture folder:
- `written/cal_NN.yml`: 50 random calibrations (full-precision doubles, distortion of length
  4/5/8/12/14 as 1xN or Nx1, dt d) plus `written/special_NN.yml` with values at the edges of
  OpenCV's number format (integers at the i32 limits, exponent-form thresholds, subnormals, a
  %.17g rounding tie), each written by cv2.FileStorage exactly as overcam's writer orders the
  fields: image_width, image_height, camera_matrix, distortion_coefficients,
  avg_reprojection_error; every third one also as FileStorage XML (`.xml`);
- `written.json`: for each file the values given to OpenCV (Python repr strings, so that the
  Rust side parses them exactly) and whether the distortion is a column;
- `shared.json`: for every `.yml`/`.yaml` file of the shared data (`*/meta/`,
  `*/author_calibration/`), what cv2.FileStorage reads: camera_matrix and
  distortion_coefficients (repr of each element as a double), image size, or
  `"calibration": false` when the file has no camera_matrix node;
- `fisheye/`: `cv::fisheye` calibrations written by cv2.FileStorage, YAML and XML:
  - `tutorial_NN`: in the layout of OpenCV's calibration tutorial (`camera_calibration.cpp`,
    `saveCameraParams` with the fisheye option): calibration_time, nr_of_frames, image size,
    board, square_size, the flags comment and `flags`, `fisheye_model: 1`, camera_matrix,
    distortion_coefficients as the 4x1 column cv2.fisheye.calibrate returns,
    avg_reprojection_error, per_view_reprojection_errors, extrinsic_parameters. tutorial_00 is
    an actual cv2.fisheye.calibrate run (tutorial flags FIX_SKEW | RECOMPUTE_EXTRINSIC) on a
    board projected through a known fisheye lens with cv2.fisheye.projectPoints;
  - `ours_NN.yml`: random fisheye calibrations in overcam's field order (image_width,
    image_height, fisheye_model, camera_matrix, distortion 4x1, avg_reprojection_error), so that
    the Rust side can compare its text byte for byte;
- `fisheye.json`: for each of those files what cv2.FileStorage reads back (values as repr,
  fisheye_model, the distortion's shape) and, as a check that the four numbers mean what
  cv::fisheye means by them, cv2.fisheye.projectPoints of fixed camera-frame points (up to 85
  degrees off the axis) through the camera read back from the file;
- `variants/`: calibrations written by cv2.FileStorage the other ways people write them:
  FileStorage JSON (`cvjson_NN.json`), gzip-compressed YAML, JSON and XML (`gz_NN.yml.gz`,
  `.json.gz`, `.xml.gz`: FileStorage compresses a name ending in `.gz`), and the camera matrix
  and distortion under other names (`K`/`D`, `cameraMatrix`/`distCoeffs`,
  `camera_matrix`/`dist_coeffs`; `names_NN_*.yml` and `.json`), one of them with K as float32
  (`dt: f`);
- `variants.json`: for each of those files the names used and what cv2.FileStorage reads back
  under them (values as repr), the lens model, the image size and the RMS error;
- `ros_projection.json`: for random standard-model cameras (4 to 14 coefficients, strong
  barrel and pincushion, a skew), `cv2.getOptimalNewCameraMatrix(K, D, size, 0)`, which ROS's
  calibrator (`camera_calibration/calibrator.py`, `set_alpha(0.0)`) writes into the
  projection matrix of a monocular camera.
"""

import json
import pathlib

import cv2
import numpy as np

SEED = 20261213
COUNTS = [4, 5, 8, 12, 14]
# Typical magnitude of each coefficient: k1 k2 p1 p2 k3 k4 k5 k6 s1 s2 s3 s4 tau_x tau_y.
SCALES = [0.3, 0.1, 1e-3, 1e-3, 0.05, 0.3, 0.1, 0.05, 1e-3, 1e-4, 1e-3, 1e-4, 1e-2, 1e-2]
SIZES = [(640, 480), (1280, 720), (1920, 1080), (640, 512), (3840, 2160)]


def r(x) -> str:
    return repr(float(x))


def write(path: pathlib.Path, size, k: np.ndarray, d: np.ndarray, rms: float) -> None:
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    fs.write("image_width", int(size[0]))
    fs.write("image_height", int(size[1]))
    fs.write("camera_matrix", k)
    fs.write("distortion_coefficients", d)
    fs.write("avg_reprojection_error", float(rms))
    fs.release()


def record(name, size, k, d, rms, column):
    return {
        "file": name,
        "image_size": [int(size[0]), int(size[1])],
        "camera_matrix": [r(x) for x in k.ravel()],
        "distortion": [r(x) for x in d.ravel()],
        "rms": r(rms),
        "column": bool(column),
    }


def random_cases(rng):
    cases = []
    for i in range(50):
        n = COUNTS[i % len(COUNTS)]
        column = (i // len(COUNTS)) % 2 == 1
        size = SIZES[i % len(SIZES)]
        fx = rng.uniform(200.0, 4000.0)
        fy = fx * rng.uniform(0.95, 1.05)
        if i % 7 == 0:  # a round principal point, as with CALIB_FIX_PRINCIPAL_POINT
            cx, cy = (size[0] - 1) / 2, (size[1] - 1) / 2
        else:
            cx = size[0] / 2 + rng.normal(0, 20)
            cy = size[1] / 2 + rng.normal(0, 20)
        skew = rng.normal(0, 0.5) if i % 10 == 3 else 0.0
        d = rng.normal(size=n) * np.array(SCALES[:n])
        if i % 9 == 4:  # tiny and exactly-zero coefficients
            d[1] = 3.5e-9
            d[2] = 0.0
        k = np.array([[fx, skew, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
        rms = rng.uniform(0.05, 2.0)
        cases.append((f"cal_{i:02d}.yml", size, k, d, rms, column))
    return cases


def special_cases():
    """Values at the edges of OpenCV's doubleToString: `N.` versus %.17g."""
    specials = [
        # fx, fy, cx, cy, distortion
        (2147483647.0, 2147483648.0, -2147483648.0, -2147483649.0, [1e-5, 0.1, 1e16, 1e17]),
        (123456789012345.625, 0.5, 1e-4, 9.999e-5, [1e-320, 5e-324, -1.5, 2.0**60, 0.41]),
        (1.7976931348623157e308, 1e-300, 0.0, 1e22, [123.456, -0.001, 1e-7, 99999999999999999.0, 0.0]),
        (800.0, 800.0, 319.5, 239.5, [0.0] * 8),
    ]
    cases = []
    for i, (fx, fy, cx, cy, d) in enumerate(specials):
        k = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
        cases.append((f"special_{i:02d}.yml", (640, 480), k, np.array(d), 0.25 * (i + 1), False))
    return cases


def read_shared(data: pathlib.Path):
    files = sorted(data.glob("*/meta/*")) + sorted(data.glob("*/author_calibration/*"))
    out = []
    for p in files:
        if p.suffix not in (".yml", ".yaml"):
            continue
        entry = {"file": str(p.relative_to(data))}
        fs = cv2.FileStorage(str(p), cv2.FILE_STORAGE_READ)
        k = fs.getNode("camera_matrix")
        d = fs.getNode("distortion_coefficients")
        entry["calibration"] = not k.isNone()
        if not k.isNone():
            km, dm = k.mat(), d.mat()
            entry["camera_matrix"] = [r(x) for x in km.ravel()]
            entry["camera_matrix_dtype"] = str(km.dtype)
            entry["distortion"] = [r(x) for x in dm.ravel()]
            entry["distortion_shape"] = list(dm.shape)
            w, h = fs.getNode("image_width"), fs.getNode("image_height")
            entry["image_size"] = None if w.isNone() else [int(w.real()), int(h.real())]
            e = fs.getNode("avg_reprojection_error")
            entry["rms"] = None if e.isNone() else r(e.real())
        fs.release()
        out.append(entry)
    return out


# Camera-frame points (rvec = tvec = 0) at 0 to 85 degrees from the optical axis, in several
# directions: what the Rust side projects through the camera it reads from each fisheye file.
FISHEYE_POINTS = [
    [np.sin(np.radians(t)) * np.cos(a), np.sin(np.radians(t)) * np.sin(a), np.cos(np.radians(t))]
    for t, a in [(0, 0.0), (5, 0.3), (20, 1.1), (35, 2.0), (50, 2.9), (65, 3.7), (75, 4.6), (85, 5.5)]
]
# Typical magnitudes of k1..k4 for real fisheye lenses (cv2.fisheye.calibrate results).
FISHEYE_SCALES = [0.05, 0.05, 0.03, 0.01]


def fisheye_projection(k: np.ndarray, d: np.ndarray):
    pts = np.array(FISHEYE_POINTS, dtype=np.float64).reshape(-1, 1, 3)
    zero = np.zeros(3)
    img, _ = cv2.fisheye.projectPoints(pts, zero, zero, k, d)
    return [
        {"point": [r(x) for x in p], "pixel": [r(q[0]), r(q[1])]}
        for p, q in zip(pts.reshape(-1, 3), img.reshape(-1, 2))
    ]


def fisheye_calibration_run(rng):
    """cv2.fisheye.calibrate, with the tutorial's flags, on a 9x6 board seen in 15 poses through
    a known lens: a calibration as the tutorial would save it."""
    size = (1280, 960)
    k_true = np.array([[420.0, 0.0, 641.3], [0.0, 419.2, 478.9], [0.0, 0.0, 1.0]])
    d_true = np.array([[0.031], [-0.012], [0.004], [-0.0007]])
    board = np.array([[x * 0.03, y * 0.03, 0.0] for y in range(6) for x in range(9)])
    board -= board.mean(axis=0)
    obj, img = [], []
    while len(obj) < 15:
        rvec = rng.normal(0, 0.5, 3)
        tvec = np.array([rng.uniform(-0.15, 0.15), rng.uniform(-0.1, 0.1), rng.uniform(0.25, 0.5)])
        px, _ = cv2.fisheye.projectPoints(board.reshape(-1, 1, 3), rvec, tvec, k_true, d_true)
        px = px.reshape(-1, 2)
        if not ((px > 5).all() and (px[:, 0] < size[0] - 5).all() and (px[:, 1] < size[1] - 5).all()):
            continue
        obj.append(board.reshape(-1, 1, 3).copy())
        img.append((px + rng.normal(0, 0.1, px.shape)).reshape(-1, 1, 2))
    flags = cv2.fisheye.CALIB_FIX_SKEW | cv2.fisheye.CALIB_RECOMPUTE_EXTRINSIC
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12)
    rms, k, d, rvecs, tvecs = cv2.fisheye.calibrate(obj, img, size, None, None, flags=flags, criteria=criteria)
    per_view = []
    for o, i, rv, tv in zip(obj, img, rvecs, tvecs):
        p, _ = cv2.fisheye.projectPoints(o, rv, tv, k, d)
        per_view.append(np.sqrt(np.mean(np.sum((p - i) ** 2, axis=2))))
    extrinsics = np.hstack([np.array(rvecs).reshape(-1, 3), np.array(tvecs).reshape(-1, 3)])
    return size, k, d, rms, flags, np.array(per_view, dtype=np.float32).reshape(-1, 1), extrinsics


def write_tutorial(path: pathlib.Path, size, k, d, rms, flags, per_view, extrinsics) -> None:
    """saveCameraParams of camera_calibration.cpp with the fisheye option."""
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    fs.write("calibration_time", "Sat 13 Dec 2025 10:00:00 AM UTC")
    fs.write("nr_of_frames", int(len(per_view)))
    fs.write("image_width", int(size[0]))
    fs.write("image_height", int(size[1]))
    fs.write("board_width", 9)
    fs.write("board_height", 6)
    fs.write("square_size", 30.0)
    names = [
        (cv2.fisheye.CALIB_FIX_SKEW, " +fix_skew"),
        (cv2.fisheye.CALIB_FIX_K1, " +fix_k1"),
        (cv2.fisheye.CALIB_FIX_K2, " +fix_k2"),
        (cv2.fisheye.CALIB_FIX_K3, " +fix_k3"),
        (cv2.fisheye.CALIB_FIX_K4, " +fix_k4"),
        (cv2.fisheye.CALIB_RECOMPUTE_EXTRINSIC, " +recompute_extrinsic"),
    ]
    fs.writeComment("flags:" + "".join(n for bit, n in names if flags & bit))
    fs.write("flags", int(flags))
    fs.write("fisheye_model", 1)
    fs.write("camera_matrix", k)
    fs.write("distortion_coefficients", d)
    fs.write("avg_reprojection_error", float(rms))
    fs.write("per_view_reprojection_errors", per_view)
    fs.write("extrinsic_parameters", extrinsics)
    fs.release()


def write_ours_order(path: pathlib.Path, size, k, d, rms) -> None:
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    fs.write("image_width", int(size[0]))
    fs.write("image_height", int(size[1]))
    fs.write("fisheye_model", 1)
    fs.write("camera_matrix", k)
    fs.write("distortion_coefficients", d)
    fs.write("avg_reprojection_error", float(rms))
    fs.release()


def read_back(path: pathlib.Path):
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    k = fs.getNode("camera_matrix").mat()
    d = fs.getNode("distortion_coefficients").mat()
    entry = {
        "fisheye_model": int(fs.getNode("fisheye_model").real()),
        "camera_matrix": [r(x) for x in k.ravel()],
        "distortion": [r(x) for x in d.ravel()],
        "distortion_shape": list(d.shape),
        "image_size": [int(fs.getNode("image_width").real()), int(fs.getNode("image_height").real())],
        "rms": r(fs.getNode("avg_reprojection_error").real()),
        "projection": fisheye_projection(k, d),
    }
    fs.release()
    return entry


def generate_fisheye(out: pathlib.Path, rng) -> list:
    folder = out / "fisheye"
    folder.mkdir()
    manifest = []
    size, k, d, rms, flags, per_view, extrinsics = fisheye_calibration_run(rng)
    tutorial = [(size, k, d, rms, flags, per_view, extrinsics)]
    for i in range(3):  # more tutorial files with random lenses, as the tutorial would save them
        fx = rng.uniform(200.0, 900.0)
        ki = np.array([[fx, 0.0, rng.uniform(300, 700)], [0.0, fx * rng.uniform(0.99, 1.01), rng.uniform(200, 500)], [0, 0, 1.0]])
        di = (rng.normal(size=4) * FISHEYE_SCALES).reshape(4, 1)
        tutorial.append((SIZES[i], ki, di, rng.uniform(0.1, 1.0), flags, per_view, extrinsics))
    for i, (size, k, d, rms, flags, per_view, extrinsics) in enumerate(tutorial):
        for ext in ("yml", "xml"):
            name = f"fisheye/tutorial_{i:02d}.{ext}"
            write_tutorial(out / name, size, k, d, rms, flags, per_view, extrinsics)
            manifest.append({"file": name, "layout": "tutorial", **read_back(out / name)})
    for i in range(12):
        size = SIZES[i % len(SIZES)]
        fx = rng.uniform(150.0, 1500.0)
        k = np.array([[fx, 0.0, size[0] / 2 + rng.normal(0, 10)], [0.0, fx * rng.uniform(0.98, 1.02), size[1] / 2 + rng.normal(0, 10)], [0, 0, 1.0]])
        d = (rng.normal(size=4) * FISHEYE_SCALES).reshape(4, 1)
        if i == 5:
            d[2, 0] = 0.0  # an exactly-zero coefficient, as with CALIB_FIX_K3
        name = f"fisheye/ours_{i:02d}.yml"
        write_ours_order(out / name, size, k, d, rng.uniform(0.05, 2.0))
        manifest.append({"file": name, "layout": "ours", **read_back(out / name)})
    return manifest


# The names the camera matrix and the distortion vector are written under besides OpenCV's
# samples' camera_matrix / distortion_coefficients.
OTHER_NAMES = [("K", "D"), ("cameraMatrix", "distCoeffs"), ("camera_matrix", "dist_coeffs")]


def write_named(path: pathlib.Path, size, k, d, rms, fisheye, k_name, d_name) -> None:
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    fs.write("image_width", int(size[0]))
    fs.write("image_height", int(size[1]))
    if fisheye:
        fs.write("fisheye_model", 1)
    fs.write(k_name, k)
    fs.write(d_name, d)
    fs.write("avg_reprojection_error", float(rms))
    fs.release()


def read_named(path: pathlib.Path, k_name, d_name, fisheye):
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    k = fs.getNode(k_name).mat()
    d = fs.getNode(d_name).mat()
    entry = {
        "k_name": k_name,
        "d_name": d_name,
        "fisheye": bool(fisheye),
        "camera_matrix": [r(x) for x in k.ravel()],
        "camera_matrix_dtype": str(k.dtype),
        "distortion": [r(x) for x in d.ravel()],
        "image_size": [int(fs.getNode("image_width").real()), int(fs.getNode("image_height").real())],
        "rms": r(fs.getNode("avg_reprojection_error").real()),
    }
    fs.release()
    return entry


def generate_variants(out: pathlib.Path, rng) -> list:
    folder = out / "variants"
    folder.mkdir()
    cases = []
    for i, n in enumerate([5, 8, 14, 4, 5]):
        size = SIZES[i % len(SIZES)]
        fx = rng.uniform(300.0, 2500.0)
        k = np.array([[fx, 0.0, size[0] / 2 + rng.normal(0, 15)], [0.0, fx * rng.uniform(0.97, 1.03), size[1] / 2 + rng.normal(0, 15)], [0.0, 0.0, 1.0]])
        fisheye = i == 3
        if fisheye:
            d = (rng.normal(size=4) * FISHEYE_SCALES).reshape(4, 1)
        else:
            d = (rng.normal(size=n) * np.array(SCALES[:n])).reshape(1, n)
        cases.append((size, k, d, rng.uniform(0.1, 1.5), fisheye))
    manifest = []
    for i, (size, k, d, rms, fisheye) in enumerate(cases):
        files = [(f"variants/cvjson_{i:02d}.json", "camera_matrix", "distortion_coefficients", k)]
        files += [(f"variants/gz_{i:02d}.{ext}", "camera_matrix", "distortion_coefficients", k) for ext in ("yml.gz", "json.gz", "xml.gz")]
        for j, (k_name, d_name) in enumerate(OTHER_NAMES):
            # Case 1 stores K as float32 (dt f), as a script that built it with np.float32 would.
            kk = k.astype(np.float32) if (i == 1 and j == 0) else k
            for ext in ("yml", "json"):
                files.append((f"variants/names_{i:02d}_{k_name}.{ext}", k_name, d_name, kk))
        for name, k_name, d_name, kk in files:
            write_named(out / name, size, kk, d, rms, fisheye, k_name, d_name)
            manifest.append({"file": name, **read_named(out / name, k_name, d_name, fisheye)})
    return manifest


def ros_projection_cases(rng) -> list:
    out = []
    for i in range(40):
        n = COUNTS[i % len(COUNTS)]
        size = SIZES[i % len(SIZES)]
        fx = rng.uniform(250.0, 3000.0)
        skew = 1.5 if i == 7 else 0.0
        k = np.array([[fx, skew, size[0] / 2 + rng.normal(0, 20)], [0.0, fx * rng.uniform(0.95, 1.05), size[1] / 2 + rng.normal(0, 20)], [0.0, 0.0, 1.0]])
        d = rng.normal(size=n) * np.array(SCALES[:n])
        if i % 4 == 1:
            d[0] = -abs(d[0]) - 0.2  # strong barrel
        elif i % 4 == 2:
            d[0] = abs(d[0]) + 0.1  # pincushion
        m, _ = cv2.getOptimalNewCameraMatrix(k, d, size, 0.0)
        out.append({
            "image_size": [int(size[0]), int(size[1])],
            "camera_matrix": [r(x) for x in k.ravel()],
            "distortion": [r(x) for x in d],
            "new_camera_matrix": [r(x) for x in np.asarray(m).ravel()],
        })
    return out


def generate(out: pathlib.Path, data: pathlib.Path) -> None:
    rng = np.random.default_rng(SEED)
    written = out / "written"
    written.mkdir()
    manifest = []
    for i, (name, size, k, d, rms, column) in enumerate(random_cases(rng) + special_cases()):
        dm = d.reshape(-1, 1) if column else d.reshape(1, -1)
        write(written / name, size, k, dm, rms)
        manifest.append(record(f"written/{name}", size, k, d, rms, column))
        if i % 3 == 0:  # the same calibration as FileStorage XML
            xml = name.replace(".yml", ".xml")
            write(written / xml, size, k, dm, rms)
            manifest.append(record(f"written/{xml}", size, k, d, rms, column))
    (out / "written.json").write_text(json.dumps(manifest, indent=1))
    (out / "shared.json").write_text(json.dumps(read_shared(data), indent=1))
    # A separate generator, so that the standard-model fixtures above keep their values.
    fisheye = generate_fisheye(out, np.random.default_rng(SEED + 1))
    (out / "fisheye.json").write_text(json.dumps(fisheye, indent=1))
    # Separate generators again, so that the fixtures above keep their values.
    variants = generate_variants(out, np.random.default_rng(SEED + 2))
    (out / "variants.json").write_text(json.dumps(variants, indent=1))
    ros = ros_projection_cases(np.random.default_rng(SEED + 3))
    (out / "ros_projection.json").write_text(json.dumps(ros, indent=1))
