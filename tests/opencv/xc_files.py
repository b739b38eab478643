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
  `"calibration": false` when the file has no camera_matrix node.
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
