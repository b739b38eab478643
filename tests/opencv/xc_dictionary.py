"""Area `dictionary`: OpenCV's predefined dictionaries, marker images and identification.

Writes into `out/`:
- `tables.json` + `tables/<name>.bin`: per predefined dictionary markerSize, maxCorrectionBits and
  the raw `bytesList` (rows x [rotation][byte], exactly the Mat's memory), plus the tutorial's
  custom dictionary read by `Dictionary.readDictionary` (`custom`);
- `images.json` + `images/*.png`: `generateImageMarker` for several dictionaries x ids x sides x
  borderBits (combinations OpenCV refuses are listed with `"error": true`);
- `identify.json`: bit matrices (the marker rotated and with flipped cells, or random) with
  OpenCV's `identify(bits, rate)` and `getDistanceToId(bits, id, allRotations)` answers.
Inputs are generated from a fixed seed and stored beside the answers.
"""

import json
import pathlib

import cv2
import numpy as np

NAMES = [
    "DICT_4X4_50", "DICT_4X4_100", "DICT_4X4_250", "DICT_4X4_1000",
    "DICT_5X5_50", "DICT_5X5_100", "DICT_5X5_250", "DICT_5X5_1000",
    "DICT_6X6_50", "DICT_6X6_100", "DICT_6X6_250", "DICT_6X6_1000",
    "DICT_7X7_50", "DICT_7X7_100", "DICT_7X7_250", "DICT_7X7_1000",
    "DICT_ARUCO_ORIGINAL", "DICT_ARUCO_MIP_36h12",
    "DICT_APRILTAG_16h5", "DICT_APRILTAG_25h9", "DICT_APRILTAG_36h10", "DICT_APRILTAG_36h11",
]
IMAGE_DICTS = ["4x4_50", "5x5_1000", "6x6_250", "7x7_100", "aruco_original", "apriltag_36h11"]
SIDES = [6, 7, 8, 9, 34, 50, 64, 200, 201, 333]
IDENTIFY_DICTS = ["4x4_50", "4x4_1000", "5x5_100", "6x6_250", "7x7_1000", "aruco_original",
                  "aruco_mip_36h12", "apriltag_16h5", "apriltag_36h11"]
RATES = [0.0, 0.25, 0.5, 0.6, 1.0, 1.5]
TUTORIAL = "opencv-contrib-aruco-tutorial/meta/tutorial_dict.yml"


def short(cv_name: str) -> str:
    return cv_name[len("DICT_"):].lower()


def bits_of(d, i: int) -> np.ndarray:
    return cv2.aruco.Dictionary.getBitsFromByteList(d.bytesList[i : i + 1], d.markerSize)


def bit_string(bits: np.ndarray) -> str:
    return "".join(str(int(b)) for b in bits.reshape(-1))


def table_entry(d, out: pathlib.Path, name: str) -> dict:
    (out / "tables" / f"{name}.bin").write_bytes(np.ascontiguousarray(d.bytesList).tobytes())
    return {
        "marker_size": int(d.markerSize),
        "max_correction_bits": int(d.maxCorrectionBits),
        "markers": int(d.bytesList.shape[0]),
        "bytes_per_rotation": int(d.bytesList.shape[1]),
        "file": f"tables/{name}.bin",
    }


def images(dicts: dict, out: pathlib.Path) -> list:
    cases = []
    for name, d in dicts.items():
        count = d.bytesList.shape[0]
        for marker_id in sorted({0, 1, count // 2, count - 1}):
            for side in SIDES:
                for border in (1, 2):
                    case = {"dict": name, "id": marker_id, "side": side, "border": border}
                    try:
                        img = d.generateImageMarker(marker_id, side, borderBits=border)
                    except cv2.error:
                        case["error"] = True
                        cases.append(case)
                        continue
                    file = f"images/{name}_{marker_id}_{side}_{border}.png"
                    cv2.imwrite(str(out / file), img)
                    case["file"] = file
                    cases.append(case)
    return cases


def identify(dicts: dict, rng: np.random.Generator) -> list:
    cases = []
    for name, d in dicts.items():
        n, count = d.markerSize, d.bytesList.shape[0]
        inputs = []
        for _ in range(40):
            true_id = int(rng.integers(count))
            bits = np.rot90(bits_of(d, true_id), int(rng.integers(4))).copy()
            flips = int(rng.integers(d.maxCorrectionBits + 4))
            for cell in rng.choice(n * n, size=min(flips, n * n), replace=False):
                bits.flat[cell] ^= 1
            inputs.append((true_id, bits))
        for _ in range(10):
            inputs.append((int(rng.integers(count)), rng.integers(0, 2, (n, n)).astype(np.uint8)))
        for true_id, bits in inputs:
            bits = bits.astype(np.uint8)
            other = int(rng.integers(count))
            case = {
                "dict": name,
                "bits": bit_string(bits),
                "answers": [],
                "distances": [
                    {"id": i, "all_rotations": a, "distance": int(d.getDistanceToId(bits, i, a))}
                    for i in (true_id, other)
                    for a in (True, False)
                ],
            }
            for rate in RATES:
                ok, idx, rot = d.identify(bits, rate)
                case["answers"].append(
                    {"rate": rate, "ok": bool(ok), "id": int(idx), "rotation": int(rot)}
                )
            cases.append(case)
    return cases


def generate(out: pathlib.Path, data: pathlib.Path) -> None:
    (out / "tables").mkdir()
    (out / "images").mkdir()
    dicts, tables = {}, {}
    for cv_name in NAMES:
        d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, cv_name))
        name = short(cv_name)
        dicts[name] = d
        tables[name] = dict(table_entry(d, out, name), opencv_name=cv_name)

    fs = cv2.FileStorage(str(data / TUTORIAL), cv2.FILE_STORAGE_READ)
    custom = cv2.aruco.Dictionary()
    if not custom.readDictionary(fs.root()):
        raise RuntimeError(f"OpenCV cannot read {TUTORIAL}")
    fs.release()
    tables["custom"] = dict(table_entry(custom, out, "custom"), source=TUTORIAL)
    (out / "tables.json").write_text(json.dumps(tables, indent=1))

    image_dicts = {name: dicts[name] for name in IMAGE_DICTS}
    image_dicts["custom"] = custom
    (out / "images.json").write_text(json.dumps(images(image_dicts, out), indent=0))

    rng = np.random.default_rng(20261213)
    id_dicts = {name: dicts[name] for name in IDENTIFY_DICTS}
    id_dicts["custom"] = custom
    (out / "identify.json").write_text(json.dumps(identify(id_dicts, rng)))
