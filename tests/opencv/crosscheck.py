#!/usr/bin/env python3
"""Run OpenCV on the inputs overcam's tests use and write what it returns as fixtures.

Each area is a module `xc_<area>.py` beside this file with a function
`generate(out: pathlib.Path, data: pathlib.Path) -> None` that writes into `out` (the folder
`<--out>/<area>/`). When it returns, this driver writes `<area>/done`; the Rust tests read only
areas that have it. Inputs are either the shared photographs (`--data`) or generated here from a
fixed seed and written out beside OpenCV's answers, so both sides see the same numbers.

Usage: crosscheck.py --data ../shared/data --out target/opencv [AREA ...]
"""

import argparse
import importlib
import json
import pathlib
import shutil
import sys
import time

HERE = pathlib.Path(__file__).resolve().parent


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=pathlib.Path, required=True, help="the shared photographs")
    ap.add_argument("--out", type=pathlib.Path, required=True, help="fixture folder")
    ap.add_argument("areas", nargs="*", help="areas to run (default: every xc_*.py)")
    args = ap.parse_args()

    import cv2

    if not (args.data / "README.md").is_file():
        print(f"crosscheck: data folder {args.data} not found", file=sys.stderr)
        return 2
    sys.path.insert(0, str(HERE))
    areas = args.areas or sorted(p.stem[3:] for p in HERE.glob("xc_*.py"))
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "versions.json").write_text(
        json.dumps({"opencv": cv2.__version__, "python": sys.version.split()[0]}, indent=1)
    )
    failed = []
    for area in areas:
        out = args.out / area
        if out.exists():
            shutil.rmtree(out)
        out.mkdir(parents=True)
        start = time.perf_counter()
        try:
            importlib.import_module(f"xc_{area}").generate(out, args.data.resolve())
        except Exception as e:  # report every area, then fail
            import traceback

            traceback.print_exc()
            failed.append(f"{area}: {e}")
            continue
        (out / "done").write_text("ok\n")
        print(f"crosscheck: {area} in {time.perf_counter() - start:.1f} s", file=sys.stderr)
    if failed:
        print("crosscheck: failed areas:\n  " + "\n  ".join(failed), file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
