"""Area `decode`: OpenCV's ArUco decoding stage, corner refinement and detector-parameter files.

Writes into `out/`:
- `images/*.png` + `images.json`: per real ArUco photo the grey image OpenCV saw, its dictionary,
  and `ArucoDetector.detectMarkers` with default parameters (`none`: ids, corners, rejected), with
  CORNER_REFINE_SUBPIX (`subpix`) and CORNER_REFINE_CONTOUR (`contour`); `own_subpix`:
  `cv2.cornerSubPix` on the `none` corners with the detector's window rule; `contours`: for each
  `none` marker the first contour (threshold scales 3, 13, 23) whose approxPolyDP corners are the
  marker's corners (null when none is found);
- `canon.json` + `canon.bin`: canonical images (`getPerspectiveTransform` + `warpPerspective`
  INTER_NEAREST, exactly as the detector calls them) and the cell ratios recomputed from them,
  for accepted and rejected candidates of the photos and for random quads on a noise image;
- `synthetic/*.png` + `synthetic.json`: markers with 0..k flipped cells, padded with white and
  warped, with OpenCV's detection; white-on-black markers (and a normal one) detected with
  `detectInvertedMarker` (`"detect_inverted_marker": true`, `"inverted"` says which);
- `large/*.png` + `large.json`: markers 450 to 1300 px across (contour runs longer than
  OpenBLAS's depth block, which changes how cv2 sums the contour line fits), detected with
  CORNER_REFINE_NONE (`none`) and CORNER_REFINE_CONTOUR (`contour`); `openblas.json`: the
  depth block and unroll by which cv2's OpenBLAS sums deep products on this CPU;
- `params/*.yml` + `params.json`: detector-parameter files as cv2 writes them and the values cv2
  reads back from them.
"""

import json
import pathlib

import cv2
import numpy as np

SETS = {
    "kerbaljeb-webcam-aruco-4x4": None,
    "opencv-contrib-aruco-tutorial": None,
    "ubiquity-fiducials-5x5": None,
    "apriltag-nasa-36h11": None,
}
CANON_PER_IMAGE = 24
# The 1080p webcam set has 32 near-identical photos; a few keep the fixture small.
KERBAL_KEEP = ("aruco_far", "aruco_med", "aruco_near", "indoor_z1_39m",
               "three_marker_WIN_20210715_16_19_54_Pro")


def dictionary_for(spec: str, data: pathlib.Path, set_dir: str):
    if spec.startswith("custom:"):
        rel = spec[len("custom:"):]
        fs = cv2.FileStorage(str(data / set_dir / rel), cv2.FILE_STORAGE_READ)
        d = cv2.aruco.Dictionary()
        d.readDictionary(fs.root())
        return d, str(pathlib.Path(set_dir) / rel)
    return cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, spec)), spec[len("DICT_"):].lower()


def detect(gray, d, method=cv2.aruco.CORNER_REFINE_NONE):
    p = cv2.aruco.DetectorParameters()
    p.cornerRefinementMethod = method
    det = cv2.aruco.ArucoDetector(d, p)
    corners, ids, rejected = det.detectMarkers(gray)
    ids = [] if ids is None else [int(i) for i in ids.ravel()]
    return {
        "ids": ids,
        "corners": [c.reshape(4, 2).astype(float).tolist() for c in corners],
        "rejected": [c.reshape(4, 2).astype(float).tolist() for c in rejected],
    }


def module_size(c, n, border=1):
    c = np.asarray(c, np.float32)
    s = np.float32(0)
    for i in range(4):
        s += np.float32(np.sqrt(np.float32(np.sum((c[i] - c[(i + 1) % 4]) ** 2, dtype=np.float32))))
    return s / np.float32(4 * (n + 2 * border))


def own_subpix(gray, corners, n):
    out = []
    for c in corners:
        w = max(1, int(round(float(np.float32(0.3) * module_size(c, n)))))
        w = min(w, 5)
        pts = np.asarray(c, np.float32).reshape(-1, 1, 2).copy()
        cv2.cornerSubPix(gray, pts, (w, w), (-1, -1),
                         (cv2.TERM_CRITERIA_MAX_ITER | cv2.TERM_CRITERIA_EPS, 30, 0.1))
        out.append({"win": w, "corners": pts.reshape(4, 2).astype(float).tolist()})
    return out


def find_contours(gray, corners_list):
    """The contour whose approxPolyDP quad has exactly these corners, first scale first."""
    h, w = gray.shape
    found = [None] * len(corners_list)
    keys = [sorted(tuple(int(v) for v in p) for p in c) for c in corners_list]
    for win in (3, 13, 23):
        th = cv2.adaptiveThreshold(gray, 255, cv2.ADAPTIVE_THRESH_MEAN_C, cv2.THRESH_BINARY_INV, win, 7)
        contours, _ = cv2.findContours(th, cv2.RETR_LIST, cv2.CHAIN_APPROX_NONE)
        lo, hi = int(0.03 * max(w, h)), int(4 * max(w, h))
        for cnt in contours:
            if len(cnt) < lo or len(cnt) > hi:
                continue
            approx = cv2.approxPolyDP(cnt, len(cnt) * 0.03, True)
            if len(approx) != 4:
                continue
            key = sorted(tuple(int(v) for v in p) for p in approx.reshape(4, 2))
            for k, want in enumerate(keys):
                if found[k] is None and key == want:
                    found[k] = cnt.reshape(-1, 2).astype(int).tolist()
        if all(f is not None for f in found):
            break
    return found


def canon_entry(gray, corners, n, cell, margin_rate=0.13, min_std=5.0):
    cells = n + 2
    side = cells * cell
    src = np.asarray(corners, np.float32)
    dst = np.array([[0, 0], [side - 1, 0], [side - 1, side - 1], [0, side - 1]], np.float32)
    m = cv2.getPerspectiveTransform(src, dst)
    canon = cv2.warpPerspective(gray, m, (side, side), flags=cv2.INTER_NEAREST)
    inner = canon[cell // 2: side - cell // 2, cell // 2: side - cell // 2]
    mean, std = cv2.meanStdDev(inner)
    if std[0, 0] < min_std:
        ratios = np.full((cells, cells), 1.0 if mean[0, 0] > 127 else 0.0, np.float32)
    else:
        _, b = cv2.threshold(canon, 125, 255, cv2.THRESH_BINARY | cv2.THRESH_OTSU)
        mg = int(margin_rate * cell)
        ratios = np.zeros((cells, cells), np.float32)
        for y in range(cells):
            for x in range(cells):
                sq = b[y * cell + mg: (y + 1) * cell - mg, x * cell + mg: (x + 1) * cell - mg]
                ratios[y, x] = np.float32(np.count_nonzero(sq)) / np.float32(sq.size)
    return canon, ratios


def generate(out: pathlib.Path, data: pathlib.Path) -> None:
    (out / "images").mkdir()
    images = []
    canon_entries = []
    canon_blob = bytearray()

    def add_canon(image_index, gray, corners, n, cell, source):
        canon, ratios = canon_entry(gray, corners, n, cell)
        canon_entries.append({
            "image": image_index, "source": source, "marker_size": n, "cell_size": cell,
            "corners": np.asarray(corners, np.float32).astype(float).tolist(),
            "offset": len(canon_blob), "side": int(canon.shape[0]),
            "ratios": ratios.astype(float).ravel().tolist(),
        })
        canon_blob.extend(canon.tobytes())

    for set_dir in SETS:
        meta = json.loads((data / set_dir / "set.json").read_text())
        for name, info in sorted(meta["images"].items()):
            if set_dir.startswith("kerbaljeb") and pathlib.Path(name).stem not in KERBAL_KEEP:
                continue
            bgr = cv2.imread(str(data / set_dir / name), cv2.IMREAD_COLOR)
            if bgr is None:
                continue
            gray = cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)
            png = f"images/{set_dir}__{pathlib.Path(name).stem}.png"
            cv2.imwrite(str(out / png), gray)
            d, dict_spec = dictionary_for(info["dictionary"], data, set_dir)
            n = d.markerSize
            none = detect(gray, d)
            entry = {
                "set": set_dir, "name": name, "png": png, "dictionary": dict_spec,
                "width": gray.shape[1], "height": gray.shape[0],
                "none": none,
                "subpix": detect(gray, d, cv2.aruco.CORNER_REFINE_SUBPIX),
                "contour": detect(gray, d, cv2.aruco.CORNER_REFINE_CONTOUR),
                "own_subpix": own_subpix(gray, none["corners"], n),
                "contours": find_contours(gray, none["corners"]),
            }
            idx = len(images)
            images.append(entry)
            picks = [("accepted", c) for c in none["corners"]] + [("rejected", c) for c in none["rejected"]]
            for source, c in picks[:CANON_PER_IMAGE]:
                add_canon(idx, gray, c, n, 4, source)

    # Random quads on a noise image: every cell size and marker size, some partly outside.
    rng = np.random.default_rng(20261213)
    noise = rng.integers(0, 256, size=(120, 160), dtype=np.uint8)
    noise = cv2.GaussianBlur(noise, (5, 5), 1.5)
    noise[40:80, 50:110] = np.where(rng.random((40, 60)) < 0.5, 30, 220).astype(np.uint8)
    cv2.imwrite(str(out / "images/noise.png"), noise)
    noise_index = len(images)
    images.append({"set": "noise", "name": "noise", "png": "images/noise.png", "dictionary": None,
                   "width": 160, "height": 120, "none": None})
    for k in range(400):
        n = int(rng.integers(4, 8))
        cell = int(rng.choice([1, 2, 3, 4, 5, 8, 10]))
        cx, cy = rng.uniform(-10, 170), rng.uniform(-10, 130)
        r = rng.uniform(3, 70)
        a0 = rng.uniform(0, 2 * np.pi)
        pts = []
        for i in range(4):
            a = a0 + i * np.pi / 2 + rng.uniform(-0.4, 0.4)
            rr = r * rng.uniform(0.6, 1.2)
            pts.append([cx + rr * np.cos(a), cy + rr * np.sin(a)])
        if k % 3 == 0:
            pts = [[round(x), round(y)] for x, y in pts]
        add_canon(noise_index, noise, pts, n, cell, "noise")

    (out / "images.json").write_text(json.dumps(images))
    (out / "canon.bin").write_bytes(bytes(canon_blob))
    (out / "canon.json").write_text(json.dumps(canon_entries))

    synthetic(out, rng)
    large(out, rng)
    params(out, data)


def openblas_block(rng):
    """The depth block and unroll by which cv2.gemm's OpenBLAS sums a deep f32 product on this
    CPU: chunks of its driver's sizes, each a sequential f32 sum (None when no candidate fits)."""
    def chunks(k, q, u):
        ls, out = 0, []
        while ls < k:
            m = k - ls
            if m >= 2 * q:
                m = q
            elif m > q:
                m = ((m // 2 + u - 1) // u) * u
            out.append((ls, ls + m))
            ls += m
        return out

    def model(x, y, q, u):
        total = np.float32(0)
        for a, b in chunks(len(x), q, u):
            acc = np.float32(0)
            for xi, yi in zip(x[a:b], y[a:b]):
                acc = np.float32(acc + xi * yi)
            total = np.float32(total + acc)
        return total

    samples = []
    for n in (450, 700, 1000, 1500, 2500):
        for _ in range(3):
            x = rng.integers(0, 4000, n).astype(np.float32)
            y = rng.integers(0, 4000, n).astype(np.float32)
            a = np.stack([x, np.ones(n, np.float32)], 1)
            got = cv2.gemm(a, y.reshape(-1, 1), 1, None, 0, flags=cv2.GEMM_1_T)[0, 0]
            samples.append((x, y, got))
    for q, u in ((448, 16), (320, 8), (384, 8), (256, 8), (384, 16), (256, 16)):
        if all(model(x, y, q, u) == got for x, y, got in samples):
            return [q, u]
    return None


def large(out: pathlib.Path, rng) -> None:
    """Big markers in perspective on a grey canvas, for the contour refinement's long runs."""
    (out / "large").mkdir()
    (out / "openblas.json").write_text(json.dumps({"block": openblas_block(rng)}))
    cases = []
    d = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50)
    size = 1800
    for k, side in enumerate((450, 620, 980, 1150, 1300)):
        marker = cv2.aruco.generateImageMarker(d, k + 3, 600, borderBits=1)
        src = np.float32([[0, 0], [600, 0], [600, 600], [0, 600]])
        c = size / 2 + rng.uniform(-20, 20, 2)
        a = rng.uniform(0, 2 * np.pi)
        dst = []
        for i in range(4):
            ang = a + i * np.pi / 2
            r = side / np.sqrt(2) * rng.uniform(0.95, 1.0)
            dst.append([c[0] + r * np.cos(ang), c[1] + r * np.sin(ang)])
        m = cv2.getPerspectiveTransform(src, np.float32(dst))
        canvas = np.full((size, size), 200, np.uint8)
        img = cv2.warpPerspective(marker, m, (size, size), dst=canvas, flags=cv2.INTER_LINEAR,
                                  borderMode=cv2.BORDER_TRANSPARENT)
        name = f"large/side_{side}.png"
        cv2.imwrite(str(out / name), img)
        cases.append({"png": name, "dictionary": "4x4_50", "side": side,
                      "none": detect(img, d),
                      "contour": detect(img, d, cv2.aruco.CORNER_REFINE_CONTOUR)})
    (out / "large.json").write_text(json.dumps(cases))


def synthetic(out: pathlib.Path, rng) -> None:
    """Markers with flipped cells: OpenCV accepts up to int(maxCorrectionBits * 0.6) errors."""
    (out / "synthetic").mkdir()
    cases = []
    for dname, ids in (("DICT_4X4_50", [0, 7, 49]), ("DICT_6X6_250", [1, 100]),
                       ("DICT_5X5_1000", [3]), ("DICT_APRILTAG_36h11", [0, 5])):
        d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, dname))
        n = d.markerSize
        for mid in ids:
            for flips in range(0, 5):
                for variant in range(2):
                    cell = 12
                    tiny = np.zeros((n + 2, n + 2), np.uint8)
                    bits = d.getMarkerBits(mid) if hasattr(d, "getMarkerBits") else None
                    bits = np.asarray(bits, np.uint8).reshape(n, n)
                    tiny[1:-1, 1:-1] = bits * 255
                    cellsel = rng.choice(n * n, size=flips, replace=False)
                    for c in cellsel:
                        tiny[1 + c // n, 1 + c % n] ^= 255
                    img = cv2.resize(tiny, ((n + 2) * cell, (n + 2) * cell), interpolation=cv2.INTER_NEAREST)
                    img = cv2.copyMakeBorder(img, 3 * cell, 3 * cell, 3 * cell, 3 * cell,
                                             cv2.BORDER_CONSTANT, value=255)
                    if variant == 1:
                        s = img.shape[0]
                        src = np.float32([[0, 0], [s, 0], [s, s], [0, s]])
                        jit = rng.uniform(-0.12, 0.12, (4, 2)).astype(np.float32) * s
                        m = cv2.getPerspectiveTransform(src, src + jit)
                        img = cv2.warpPerspective(img, m, (s, s), flags=cv2.INTER_LINEAR,
                                                  borderValue=255)
                    name = f"synthetic/{dname}_{mid}_{flips}_{variant}.png"
                    cv2.imwrite(str(out / name), img)
                    res = detect(img, d)
                    cases.append({"png": name, "dictionary": dname[len("DICT_"):].lower(),
                                  "id": mid, "flips": flips, "variant": variant,
                                  "max_correction_bits": int(d.maxCorrectionBits), **res})
    # White-on-black markers with detectInvertedMarker, plus a normal one under the same flag.
    for dname, mid in (("DICT_4X4_50", 7), ("DICT_6X6_250", 1), ("DICT_5X5_1000", 3)):
        d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, dname))
        n = d.markerSize
        base = cv2.aruco.generateImageMarker(d, mid, (n + 2) * 12, borderBits=1)
        base = cv2.copyMakeBorder(base, 36, 36, 36, 36, cv2.BORDER_CONSTANT, value=255)
        for variant, img in enumerate((255 - base, base)):
            name = f"synthetic/inverted_{dname}_{mid}_{variant}.png"
            cv2.imwrite(str(out / name), img)
            p = cv2.aruco.DetectorParameters()
            p.detectInvertedMarker = True
            corners, ids, rejected = cv2.aruco.ArucoDetector(d, p).detectMarkers(img)
            cases.append({"png": name, "dictionary": dname[len("DICT_"):].lower(), "id": mid,
                          "flips": 0, "variant": variant, "inverted": variant == 0,
                          "detect_inverted_marker": True,
                          "max_correction_bits": int(d.maxCorrectionBits),
                          "ids": [] if ids is None else [int(i) for i in ids.ravel()],
                          "corners": [c.reshape(4, 2).astype(float).tolist() for c in corners],
                          "rejected": [c.reshape(4, 2).astype(float).tolist() for c in rejected]})
    (out / "synthetic.json").write_text(json.dumps(cases))


def params(out: pathlib.Path, data: pathlib.Path) -> None:
    (out / "params").mkdir()
    fields = [a for a in dir(cv2.aruco.DetectorParameters()) if not a.startswith("_")
              and not callable(getattr(cv2.aruco.DetectorParameters(), a))]

    def values(p):
        return {f: (float(getattr(p, f)) if isinstance(getattr(p, f), float) else int(getattr(p, f)))
                for f in fields}

    cases = []
    p = cv2.aruco.DetectorParameters()
    fs = cv2.FileStorage(str(out / "params/default.yml"), cv2.FILE_STORAGE_WRITE)
    p.writeDetectorParameters(fs)
    fs.release()
    cases.append({"file": "params/default.yml", "written_from": values(p), "read": values(p)})
    q = cv2.aruco.DetectorParameters()
    q.adaptiveThreshWinSizeMax = 33
    q.adaptiveThreshConstant = 5.5
    q.minMarkerPerimeterRate = 0.01
    q.cornerRefinementMethod = 2
    q.relativeCornerRefinmentWinSize = 0.25
    q.minGroupDistance = 0.3
    q.perspectiveRemovePixelPerCell = 8
    q.errorCorrectionRate = 0.33
    q.useAruco3Detection = True
    q.minMarkerLengthRatioOriginalImg = 0.02
    fs = cv2.FileStorage(str(out / "params/modified.yml"), cv2.FILE_STORAGE_WRITE)
    q.writeDetectorParameters(fs)
    fs.release()
    cases.append({"file": "params/modified.yml", "written_from": values(q), "read": values(q)})
    for src in ("opencv-contrib-aruco-tutorial/meta/detector_params.yml",):
        text = (data / src).read_text()
        dst = "params/" + pathlib.Path(src).name
        (out / dst).write_text(text)
        fs = cv2.FileStorage(str(data / src), cv2.FILE_STORAGE_READ)
        r = cv2.aruco.DetectorParameters()
        r.readDetectorParameters(fs.root())
        cases.append({"file": dst, "read": values(r)})
    (out / "params.json").write_text(json.dumps(cases, indent=1))
