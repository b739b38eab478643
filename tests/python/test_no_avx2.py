"""The wheel is built for the baseline x86-64 instruction set and chooses AVX2 + FMA at run
time: on a CPU without them it must run (no "Illegal instruction") and detect exactly what it
detects with them.

The CPU without AVX2 is qemu-user's SandyBridge model (AVX, no AVX2, no FMA): qemu64 and
Nehalem cannot run numpy 2.4 itself (it dies on import there), and overcam takes numpy arrays.
Without qemu-x86_64 the test is skipped, and fails under CI=true (tests/run.sh installs
qemu-user there).
"""

import os
import pathlib
import pickle
import platform
import shutil
import subprocess
import sys

import cv2
import numpy as np
import pytest

import overcam.aruco as oa
from test_aruco import assert_same, render

CI = os.environ.get("CI") == "true"
CPU = "SandyBridge"

CHILD = r"""
import pickle, sys
import numpy as np
from numpy._core._multiarray_umath import __cpu_features__ as features
import overcam.aruco as oa
image = np.load(sys.argv[1])
out = {"avx2": bool(features["AVX2"]), "fma": bool(features["FMA3"])}
for method in (0, 1, 2):
    p = oa.DetectorParameters()
    p.cornerRefinementMethod = method
    p.opencvArithmetic = True
    out[method] = oa.ArucoDetector(oa.getPredefinedDictionary(0), p).detectMarkers(image)
with open(sys.argv[2], "wb") as f:
    pickle.dump(out, f)
"""


def detections(image):
    out = {}
    for method in (0, 1, 2):
        p = oa.DetectorParameters()
        p.cornerRefinementMethod = method
        p.opencvArithmetic = True
        out[method] = oa.ArucoDetector(oa.getPredefinedDictionary(0), p).detectMarkers(image)
    return out


def test_runs_without_avx2_and_gives_the_same_detections(tmp_path: pathlib.Path):
    if platform.machine() != "x86_64":
        pytest.skip("x86-64 only")
    qemu = shutil.which("qemu-x86_64")
    if qemu is None:
        msg = "qemu-x86_64 not found (apt-get install qemu-user)"
        if CI:
            pytest.fail(msg)
        pytest.skip(msg)
    gray = render(cv2.aruco.DICT_4X4_50, [3, 17, 0, 42, 9, 25], seed=1)
    bgr = cv2.cvtColor(gray, cv2.COLOR_GRAY2BGR)
    np.save(tmp_path / "image.npy", bgr)
    (tmp_path / "child.py").write_text(CHILD)
    run = subprocess.run(
        [qemu, "-cpu", CPU, sys.executable, str(tmp_path / "child.py"),
         str(tmp_path / "image.npy"), str(tmp_path / "out.pkl")],
        capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, f"under qemu -cpu {CPU}: exit {run.returncode}\n{run.stderr[-2000:]}"
    with open(tmp_path / "out.pkl", "rb") as f:
        emulated = pickle.load(f)
    # The emulated CPU really lacks AVX2 and FMA (numpy's own run-time detection says so).
    assert emulated["avx2"] is False and emulated["fma"] is False
    native = detections(bgr)
    assert native[0][1] is not None and len(native[0][1]) == 6
    for method in (0, 1, 2):
        assert_same(emulated[method], native[method], f"method {method} without AVX2")
