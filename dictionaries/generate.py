#!/usr/bin/env python3
"""Dump every predefined ArUco/AprilTag dictionary of OpenCV into `dictionaries/<name>.txt`.

Run with the pinned OpenCV (`.venv/bin/python dictionaries/generate.py`); the files are committed
and compiled into overcam with `include_str!` (src/aruco/dictionary.rs).

Format of one file (plain text, diff-friendly):
- lines starting with `#` are comments;
- one header line `dictionary <name> marker_size <n> max_correction_bits <k> markers <count>`;
- then one line per marker id, in id order: the n*n cells of rotation 0 as one hexadecimal number
  of ceil(n*n/4) digits. Cells are taken row-major (row 0 left to right, then row 1, ...), the first
  cell is the most significant bit, 1 = white. Rotations 1..3 are not stored: overcam derives them
  and tests/opencv_dictionary.rs checks them against OpenCV's bytesList.
"""

import pathlib
import sys

import cv2
import numpy as np

HERE = pathlib.Path(__file__).resolve().parent

# OpenCV's constant name -> overcam's name (OpenCV's without DICT_, lower case).
NAMES = [
    "DICT_4X4_50", "DICT_4X4_100", "DICT_4X4_250", "DICT_4X4_1000",
    "DICT_5X5_50", "DICT_5X5_100", "DICT_5X5_250", "DICT_5X5_1000",
    "DICT_6X6_50", "DICT_6X6_100", "DICT_6X6_250", "DICT_6X6_1000",
    "DICT_7X7_50", "DICT_7X7_100", "DICT_7X7_250", "DICT_7X7_1000",
    "DICT_ARUCO_ORIGINAL", "DICT_ARUCO_MIP_36h12",
    "DICT_APRILTAG_16h5", "DICT_APRILTAG_25h9", "DICT_APRILTAG_36h10", "DICT_APRILTAG_36h11",
]


def marker_bits(d, i: int) -> np.ndarray:
    """The n x n 0/1 cells of marker i, rotation 0, as OpenCV unpacks them."""
    return cv2.aruco.Dictionary.getBitsFromByteList(d.bytesList[i : i + 1], d.markerSize)


def main() -> int:
    version = cv2.__version__
    for cv_name in NAMES:
        name = cv_name[len("DICT_"):].lower()
        d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, cv_name))
        n = d.markerSize
        digits = (n * n + 3) // 4
        lines = [
            f"# {cv_name} from opencv-contrib-python {version}, written by dictionaries/generate.py.",
            "# One row per id: rotation-0 cells row-major, first cell = most significant bit, 1 = white.",
            f"dictionary {name} marker_size {n} max_correction_bits {d.maxCorrectionBits} "
            f"markers {d.bytesList.shape[0]}",
        ]
        for i in range(d.bytesList.shape[0]):
            value = 0
            for b in marker_bits(d, i).reshape(-1):
                value = (value << 1) | int(b)
            lines.append(f"{value:0{digits}x}")
        (HERE / f"{name}.txt").write_text("\n".join(lines) + "\n")
        print(f"{name}: {d.bytesList.shape[0]} markers", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
