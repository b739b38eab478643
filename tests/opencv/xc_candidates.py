"""Area `candidates`: the detector's first stage on real photos, from grey pixels to candidates.

For a handful of photos from every ArUco set in the shared data (decoded by cv2.imread, so the
grey image is the one OpenCV saw), writes into `out/`:
- `images/<name>.png`: the grey image (`cvtColor(BGR2GRAY)`), the input of every Rust check;
  `colour.png` + `colour_gray.png`: one decoded colour photo and OpenCV's grey of it;
- `images.json`: per image its dictionary and marker size, and per window size (3, 13, 23):
  the FNV-1a 64 hash and white-pixel count of `adaptiveThreshold(MEAN_C, BINARY_INV, win, 7)`
  (the full threshold PNG under `thresh/` for the first images), and the contours of
  `findContours(RETR_LIST, CHAIN_APPROX_NONE)`: count, total points, the FNV-1a hash of all of
  them in order (each as int32 length then int32 (x, y) pairs), and per contour at least
  `min_len` = int(0.03*max(W, H)) points long its index, length, first two points and FNV-1a hash
  of its int32 (x, y) points; the first 40 full contours of length >= 50 for the first image;
  and `detectMarkers(grey)` with default parameters: accepted corners + ids and rejected corners
  (and under `inverted` the same with `detectInvertedMarker = True`);
- `approx.json` + `approx_contours.bin`: every contour of one image at window 13 (int32 x, y
  pairs, concatenated; lengths in the JSON) with `approxPolyDP(c, 0.03*len, True)` and
  `isContourConvex` of the result.
"""

import json
import pathlib

import cv2
import numpy as np

WINDOWS = [3, 13, 23]
C = 7
# (set, file, store threshold PNGs): every ArUco set, small enough for a few MB of fixtures.
IMAGES = [
    ("kerbaljeb-webcam-aruco-4x4", "aruco_med.jpg", True),
    ("kerbaljeb-webcam-aruco-4x4", "aruco_far.jpg", True),
    ("kerbaljeb-webcam-aruco-4x4", "three_marker_WIN_20210715_15_36_15_Pro.jpg", False),
    ("opencv-contrib-aruco-tutorial", "singlemarkersoriginal.jpg", True),
    ("opencv-contrib-aruco-tutorial", "img_00.jpg", False),
    ("ubiquity-fiducials-5x5", "403.jpg", False),
    ("apriltag-nasa-36h11", "34085369442_304b6bafd9_c.jpg", False),
]
APPROX_IMAGE = "singlemarkersoriginal"
COLOUR_IMAGE = ("opencv-contrib-aruco-tutorial", "img_00.jpg")
FULL_CONTOUR_MIN = 50
FULL_CONTOUR_COUNT = 40
# DetectorParameters().minMarkerPerimeterRate: contours shorter than this never matter.
MIN_PERIMETER_RATE = 0.03
FNV_OFFSET = 0xCBF29CE484222325
FNV_PRIME = 0x100000001B3


def fnv1a(data: bytes) -> str:
    # Vectorised over 8-byte lanes would change the hash; keep the byte-wise definition.
    h = FNV_OFFSET
    for b in data:
        h ^= b
        h = (h * FNV_PRIME) & 0xFFFFFFFFFFFFFFFF
    return f"{h:016x}"


def fnv1a_np(arr: np.ndarray) -> str:
    """FNV-1a of the bytes of `arr`, computed in NumPy column by column (same value)."""
    data = np.frombuffer(np.ascontiguousarray(arr).tobytes(), dtype=np.uint8)
    if data.size < 4096:
        return fnv1a(data.tobytes())
    h = FNV_OFFSET
    prime = FNV_PRIME
    # Pure-Python loop is slow for megabytes; chunk through int arithmetic on Python ints.
    for b in data.tolist():
        h = ((h ^ b) * prime) & 0xFFFFFFFFFFFFFFFF
    return f"{h:016x}"


def stem(file: str) -> str:
    return file.rsplit(".", 1)[0]


def points(c: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(c.reshape(-1, 2).astype("<i4"))


def dictionary_of(data: pathlib.Path, set_name: str, file: str):
    meta = json.loads((data / set_name / "set.json").read_text())
    name = meta["images"][file]["dictionary"]
    return name, cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, name))


def generate(out: pathlib.Path, data: pathlib.Path) -> None:
    (out / "images").mkdir()
    (out / "thresh").mkdir()
    records = []
    for set_name, file, store_thresh in IMAGES:
        bgr = cv2.imread(str(data / set_name / file), cv2.IMREAD_COLOR)
        grey = cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)
        name = stem(file)
        cv2.imwrite(str(out / "images" / f"{name}.png"), grey)
        if (set_name, file) == COLOUR_IMAGE:
            cv2.imwrite(str(out / "colour.png"), bgr)
            cv2.imwrite(str(out / "colour_gray.png"), grey)
        dict_name, dictionary = dictionary_of(data, set_name, file)
        rec = {
            "name": name,
            "set": set_name,
            "width": int(grey.shape[1]),
            "height": int(grey.shape[0]),
            "dictionary": dict_name,
            "marker_size": int(dictionary.markerSize),
            "windows": [],
        }
        for win in WINDOWS:
            th = cv2.adaptiveThreshold(grey, 255, cv2.ADAPTIVE_THRESH_MEAN_C, cv2.THRESH_BINARY_INV, win, C)
            w = {"win": win, "thresh_fnv": fnv1a_np(th), "thresh_white": int((th > 0).sum())}
            if store_thresh:
                w["thresh_png"] = f"thresh/{name}_{win}.png"
                cv2.imwrite(str(out / w["thresh_png"]), th)
            contours, _ = cv2.findContours(th, cv2.RETR_LIST, cv2.CHAIN_APPROX_NONE)
            pts = [points(c) for c in contours]
            w["contour_count"] = len(pts)
            w["contour_points"] = int(sum(len(p) for p in pts))
            blob = b"".join(np.int32(len(p)).astype("<i4").tobytes() + p.tobytes() for p in pts)
            w["all_fnv"] = fnv1a_np(np.frombuffer(blob, dtype=np.uint8))
            min_len = int(MIN_PERIMETER_RATE * max(grey.shape))
            w["min_len"] = min_len
            w["contours"] = [
                [i, int(len(p)), p[0].tolist(), p[min(1, len(p) - 1)].tolist(), fnv1a(p.tobytes())]
                for i, p in enumerate(pts)
                if len(p) >= min_len
            ]
            if records == []:
                w["full"] = [[i, p.tolist()] for i, p in enumerate(pts) if len(p) >= FULL_CONTOUR_MIN][:FULL_CONTOUR_COUNT]
            rec["windows"].append(w)
            if name == APPROX_IMAGE and win == 13:
                write_approx(out, pts)
        detector = cv2.aruco.ArucoDetector(dictionary, cv2.aruco.DetectorParameters())
        corners, ids, rejected = detector.detectMarkers(grey)
        rec["accepted"] = [c.reshape(4, 2).tolist() for c in corners]
        rec["ids"] = [] if ids is None else [int(i) for i in ids.reshape(-1)]
        rec["rejected"] = [c.reshape(4, 2).tolist() for c in rejected]
        inv_params = cv2.aruco.DetectorParameters()
        inv_params.detectInvertedMarker = True
        corners, ids, rejected = cv2.aruco.ArucoDetector(dictionary, inv_params).detectMarkers(grey)
        rec["inverted"] = {
            "accepted": [c.reshape(4, 2).tolist() for c in corners],
            "rejected": [c.reshape(4, 2).tolist() for c in rejected],
        }
        records.append(rec)
    (out / "images.json").write_text(json.dumps({"c": C, "images": records}))


def write_approx(out: pathlib.Path, pts: list) -> None:
    cases = []
    blob = bytearray()
    for p in pts:
        eps = 0.03 * len(p)
        approx = cv2.approxPolyDP(p.reshape(-1, 1, 2), eps, True).reshape(-1, 2)
        convex = bool(cv2.isContourConvex(approx.reshape(-1, 1, 2))) if len(approx) >= 1 else False
        cases.append({"len": int(len(p)), "epsilon": eps, "approx": approx.tolist(), "convex": convex})
        blob += p.tobytes()
    (out / "approx_contours.bin").write_bytes(bytes(blob))
    (out / "approx.json").write_text(json.dumps({"image": APPROX_IMAGE, "win": 13, "cases": cases}))
