"""OpenCV's undistortion maps and 8-bit bilinear remaps, for tests/opencv_remap.rs.

Cameras: the two shared calibrations (1920x1080 webcam, 640x480 ChArUco tutorial) and three
random 320x240 cameras with 5, 8 and 14 coefficients (fixed seed; the 14-coefficient one also
has a rectification rotation R). For each camera and two new camera matrices (newK = K, and a
zoomed, shifted one):

- `initUndistortRectifyMap(K, D, R, newK, size, CV_32FC1)` and `CV_16SC2`, sampled every
  `map_step`-th row and column (the full 1080p float map is 16 MB): `<case>.mapx.f32`,
  `.mapy.f32` (little-endian f32), `.xy.i16` (interleaved x, y), `.frac.u16`;
- images decoded by OpenCV (`imread`; the colour ones stay in OpenCV's BGR order, which does
  not matter since channels are independent), written losslessly as PNG inputs, and
  `cv2.undistort` (fixed-point maps inside) and `cv2.remap(INTER_LINEAR, BORDER_CONSTANT)` with
  the CV_32FC1 maps (OpenCV >= 4.11's float kernel) as PNG outputs.

`cases.json` lists everything with the numbers used.
"""

import json
import pathlib

import cv2
import numpy as np

BIG_STEP = 7  # map sampling for the 1080p camera (every 7th row and column)
SMALL_STEP = 3  # and for the smaller ones


def _read_calib(path: pathlib.Path):
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    k = fs.getNode("camera_matrix").mat().astype(np.float64)
    d = fs.getNode("distortion_coefficients").mat().astype(np.float64).ravel()
    w = int(fs.getNode("image_width").real())
    h = int(fs.getNode("image_height").real())
    fs.release()
    return k, d, (w, h)


def _other_newk(k: np.ndarray) -> np.ndarray:
    """A zoomed-out, shifted pinhole camera (exercises newK != K and the border)."""
    n = k.copy()
    n[0, 0] *= 0.8
    n[1, 1] *= 0.82
    n[0, 2] += 7.25
    n[1, 2] -= 4.5
    return n


def _random_camera(rng, ncoef: int, size):
    w, h = size
    f = rng.uniform(0.9, 1.3) * w
    k = np.array([[f, 0, w / 2 + rng.uniform(-8, 8)], [0, f * rng.uniform(0.98, 1.02), h / 2 + rng.uniform(-6, 6)], [0, 0, 1]])
    d = np.zeros(ncoef)
    d[0] = rng.uniform(-0.35, 0.1)
    d[1] = rng.uniform(-0.05, 0.08)
    d[2:4] = rng.uniform(-0.002, 0.002, 2)
    if ncoef >= 5:
        d[4] = rng.uniform(-0.01, 0.01)
    if ncoef >= 8:
        d[5:8] = rng.uniform(-0.05, 0.05, 3)
    if ncoef >= 12:
        d[8:12] = rng.uniform(-0.002, 0.002, 4)
    if ncoef >= 14:
        d[12:14] = rng.uniform(-0.02, 0.02, 2)
    return k, d


def _write_png(path: pathlib.Path, img: np.ndarray) -> None:
    if not cv2.imwrite(str(path), img, [cv2.IMWRITE_PNG_COMPRESSION, 3]):
        raise RuntimeError(f"cannot write {path}")


def generate(out: pathlib.Path, data: pathlib.Path) -> None:
    rng = np.random.default_rng(20261213)
    cameras = []
    k, d, size = _read_calib(data / "kerbaljeb-webcam-aruco-4x4/meta/camera.yaml")
    cameras.append(dict(name="kerbal", k=k, d=d, size=size, r=None, step=BIG_STEP,
                        images=[("aruco_near", data / "kerbaljeb-webcam-aruco-4x4/aruco_near.jpg", cv2.IMREAD_COLOR)]))
    k, d, size = _read_calib(data / "opencv-contrib-aruco-tutorial/meta/tutorial_camera_charuco.yml")
    cameras.append(dict(name="charuco", k=k, d=d, size=size, r=None, step=SMALL_STEP,
                        images=[("left01", data / "opencv-samples-left/left01.jpg", cv2.IMREAD_GRAYSCALE)]))
    for ncoef in (5, 8, 14):
        size = (320, 240)
        k, d = _random_camera(rng, ncoef, size)
        r = None
        if ncoef == 14:
            r, _ = cv2.Rodrigues(np.array([0.02, -0.015, 0.01]))
        cameras.append(dict(name=f"random{ncoef}", k=k, d=d, size=size, r=r, step=SMALL_STEP,
                            images=[("left02_small", data / "opencv-samples-left/left02.jpg", cv2.IMREAD_GRAYSCALE),
                                    ("aruco_small", data / "kerbaljeb-webcam-aruco-4x4/aruco_med.jpg", cv2.IMREAD_COLOR)]))

    cases = []
    inputs = {}
    for cam in cameras:
        w, h = cam["size"]
        k, d, r, step = cam["k"], cam["d"], cam["r"], cam["step"]
        imgs = []
        for tag, path, flag in cam["images"]:
            img = cv2.imread(str(path), flag)
            if img is None:
                raise RuntimeError(f"cannot read {path}")
            if (img.shape[1], img.shape[0]) != (w, h):
                img = cv2.resize(img, (w, h), interpolation=cv2.INTER_AREA)
            name = f"input_{tag}_{w}x{h}.png"
            if name not in inputs:
                _write_png(out / name, img)
                inputs[name] = True
            imgs.append((tag, name, img))
        for variant, newk in (("k", k), ("newk", _other_newk(k))):
            case = f"{cam['name']}_{variant}"
            mx, my = cv2.initUndistortRectifyMap(k, d, r, newk, (w, h), cv2.CV_32FC1)
            fxy, ffrac = cv2.initUndistortRectifyMap(k, d, r, newk, (w, h), cv2.CV_16SC2)
            mx[::step, ::step].astype("<f4").tofile(out / f"{case}.mapx.f32")
            my[::step, ::step].astype("<f4").tofile(out / f"{case}.mapy.f32")
            fxy[::step, ::step].astype("<i2").tofile(out / f"{case}.xy.i16")
            ffrac[::step, ::step].astype("<u2").tofile(out / f"{case}.frac.u16")
            images = []
            for tag, name, img in imgs:
                und = cv2.undistort(img, k, d, None, newk) if r is None else None
                rem = cv2.remap(img, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
                rem16 = cv2.remap(img, fxy, ffrac, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
                entry = dict(input=name, channels=1 if img.ndim == 2 else 3)
                if und is not None:
                    entry["undistort"] = f"{case}_{tag}_undistort.png"
                    _write_png(out / entry["undistort"], und)
                entry["remap_float"] = f"{case}_{tag}_remap32f.png"
                _write_png(out / entry["remap_float"], rem)
                # Only for the small cameras: the fixed-point remap equals undistort there.
                if w <= 640:
                    entry["remap_fixed"] = f"{case}_{tag}_remap16s.png"
                    _write_png(out / entry["remap_fixed"], rem16)
                images.append(entry)
            cases.append(dict(
                name=case,
                width=w,
                height=h,
                camera_matrix=k.tolist(),
                dist_coeffs=d.tolist(),
                new_camera_matrix=newk.tolist(),
                rectification=None if r is None else r.tolist(),
                map_step=step,
                map_rows=len(range(0, h, step)),
                map_cols=len(range(0, w, step)),
                maps=dict(x=f"{case}.mapx.f32", y=f"{case}.mapy.f32", xy=f"{case}.xy.i16", frac=f"{case}.frac.u16"),
                images=images,
            ))
    (out / "cases.json").write_text(json.dumps(dict(opencv=cv2.__version__, cases=cases), indent=1))
