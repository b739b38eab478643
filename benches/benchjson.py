"""Machine-readable results of the `benches/opencv_*.py` comparisons (their `--json FILE`).

Each script writes one JSON object: `section`, the OpenCV version, the parameters of the run,
the load average before and after, the wall time, and its measurements in a section-specific
shape that `benches/report.py` turns into the tables of BENCHMARKS.md (ratios and verdicts are
computed there, from these numbers, never written by hand).
"""

import json
import os
import pathlib
import time

import cv2


def start():
    """Load average and clock at the start of a measurement."""
    return {"load_before": list(os.getloadavg()), "started": time.time()}


def write(path, section, begin, **fields):
    """Writes the result object of one section to `path` (no-op when `path` is None)."""
    if path is None:
        return
    out = {
        "section": section,
        "opencv": cv2.__version__,
        "load_before": begin["load_before"],
        "load_after": list(os.getloadavg()),
        "elapsed_s": time.time() - begin["started"],
    }
    out.update(fields)
    pathlib.Path(path).write_text(json.dumps(out, indent=1))
