"""Area `fisheye_renders`: OpenCV's two chessboard detectors on rendered fisheye views with known
corners, for `tests/opencv_fisheye_renders.rs`.

Reads `<renders>/calib-fisheye/truth.json` and `<renders>/calib-fisheye-dim/truth.json`
(`OVERCAM_RENDERS`, default `target/renders`; written by `cargo run --release -p overcam-tools
--bin render_chessboards -- --fisheye --lens t265 --views 40 [--dim] --out ...`, which
`tests/run.sh` runs): 40 views of a 9x6 board through a T265-like 190-degree lens, spread to the
image circle and tilted up to 60 degrees, 3x3 supersampled, blurred and noisy; the second set in
low light (ink 8, paper 70 grey levels, a lighting gradient and vignetting). Per view,
`cases.json` (`cases-dim.json` for the low-light set) records whether
`findChessboardCorners(gray, pattern, ADAPTIVE_THRESH | NORMALIZE_IMAGE)` (`classic`) and
`findChessboardCornersSB(gray, pattern, NORMALIZE_IMAGE | EXHAUSTIVE)` (`sb`) find the board,
with their corners, and the folder of the renders so that the Rust side reads the same PNGs.
The renders are required: without them this area fails.
"""

import json
import os
import pathlib

import cv2

CLASSIC = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
SB = cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_EXHAUSTIVE


#: (render folder under OVERCAM_RENDERS, fixture file)
SETS = (("calib-fisheye", "cases.json"), ("calib-fisheye-dim", "cases-dim.json"))


def renders_dir(folder: str) -> pathlib.Path:
    root = pathlib.Path(__file__).resolve().parents[2]
    d = pathlib.Path(os.environ.get("OVERCAM_RENDERS", "target/renders"))
    if not d.is_absolute():
        d = root / d
    return d / folder


def generate(out: pathlib.Path, data: pathlib.Path) -> None:
    for folder, name in SETS:
        generate_set(out, renders_dir(folder), name)


def generate_set(out: pathlib.Path, src: pathlib.Path, name: str) -> None:
    truth_file = src / "truth.json"
    if not truth_file.is_file():
        raise FileNotFoundError(f"{truth_file} is missing (render_chessboards --fisheye, see tests/run.sh)")
    truth = json.loads(truth_file.read_text())
    pattern = (truth["board"]["cols"], truth["board"]["rows"])
    cases = []
    for v in truth["views"]:
        gray = cv2.imread(str(src / v["file"]), cv2.IMREAD_GRAYSCALE)
        case = {"file": v["file"]}
        for key, fn, flags in (("classic", cv2.findChessboardCorners, CLASSIC),
                               ("sb", cv2.findChessboardCornersSB, SB)):
            ok, corners = fn(gray, pattern, flags=flags)
            case[key] = bool(ok)
            if ok:
                case[f"{key}_corners"] = corners.reshape(-1, 2).astype(float).tolist()
        cases.append(case)
    (out / name).write_text(json.dumps({
        "renders": str(src),
        "lens": truth["lens"],
        "pattern": list(pattern),
        "cases": cases,
    }))
