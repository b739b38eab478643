#!/usr/bin/env bash
# The whole test suite, exactly as CI runs it (.ci/run calls this script).
#
# 1. creates .venv with the pinned OpenCV (tests/opencv/requirements.txt), if it is not there;
# 2. runs tests/opencv/crosscheck.py, which writes OpenCV's answers to target/opencv/;
# 3. checks formatting and clippy, then runs every Rust test of the workspace;
# 4. builds the Python wheel (crates/overcam-py, maturin) and runs tests/python against cv2;
# 5. under CI, builds and checks the fully static binary (scripts/static-build.sh).
# With libclang available (CI installs it) the webcam feature `camera` is built and tested too.
# OVERCAM_DATA points at the shared photographs (default ../shared/data).
set -euo pipefail
cd "$(dirname "$0")/.."

# shellcheck source=scripts/setup-env.sh
source scripts/setup-env.sh tests/run.sh
echo "== rendered ground-truth views (crates/overcam-tools/src/bin/render_views.rs, read by xc_renders.py)"
cargo run --release --quiet -p overcam-tools --bin render_views -- --out target/renders
cargo run --release --quiet -p overcam-tools --bin render_views -- --empty 200 --out target/renders/empty
echo "== rendered calibration views (crates/overcam-tools/src/bin/render_chessboards.rs, read by xc_calibrate.py)"
cargo run --release --quiet -p overcam-tools --bin render_chessboards -- --out target/renders/calib
echo "== rendered fisheye calibration views (render_chessboards --fisheye, read by xc_fisheye_renders.py)"
cargo run --release --quiet -p overcam-tools --bin render_chessboards -- --fisheye --lens t265 --views 40 --out target/renders/calib-fisheye
cargo run --release --quiet -p overcam-tools --bin render_chessboards -- --fisheye --lens t265 --views 40 --dim --out target/renders/calib-fisheye-dim
echo "== rendered arena (crates/overcam-tools/src/bin/render_arena.rs, read by xc_localize.py and tests/localize_truth.rs)"
cargo run --release --quiet -p overcam-tools --bin render_arena -- --out target/renders/arena --frames 150 --stride 8
echo "== OpenCV fixtures ($("$PY" -c 'import cv2; print(cv2.__version__)'))"
"$PY" tests/opencv/crosscheck.py --data "$OVERCAM_DATA" --out target/opencv

have_libclang() { dpkg -s libclang-dev >/dev/null 2>&1 || ldconfig -p 2>/dev/null | grep -q 'libclang[-0-9.]*\.so '; }
FEATURES=()
if [ "${CI:-}" = "true" ] && ! have_libclang; then
  echo "== installing libclang-dev for the camera feature"
  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libclang-dev) >/dev/null
fi
if have_libclang; then
  FEATURES=(--all-features)
else
  echo "== libclang not found: the camera feature is not built (CI builds it)"
fi

echo "== cargo fmt / clippy"
cargo fmt --all -- --check
cargo clippy --workspace --all-targets "${FEATURES[@]}" -- -D warnings
if [ ${#FEATURES[@]} -gt 0 ]; then
  echo "== the default build (no features) must build on its own too"
  cargo clippy --workspace --all-targets -- -D warnings
fi
echo "== cargo test --workspace ${FEATURES[*]}"
# --workspace: the library, the simulator, the command line (its binary tests) and the tools;
# plain `cargo test` would leave out overcam-sim and overcam-tools (not default members).
cargo test --workspace "${FEATURES[@]}"

echo "== Python wheel (crates/overcam-py, maturin) and tests/python against cv2.aruco"
# Into the one target/ (release, as the renderers above), then into .venv beside the pinned
# OpenCV. Not all of the release build is shared: the wheel's numpy crate turns on features of
# nalgebra's dependencies (matrixmultiply cgemm, num-complex and num-integer default) that the
# renderers' build lacks, so nalgebra and the library compile once more for the wheel (the
# library alone: 159 s on the shared 2-core machine under load 6).
"$PY" -m pip install -q --disable-pip-version-check -r tests/python/requirements.txt
# tests/python/test_no_avx2.py runs the wheel on an emulated CPU without AVX2 (skipped without
# qemu-x86_64 outside CI)
if [ "${CI:-}" = "true" ] && [ "$(uname -m)" = "x86_64" ] && ! command -v qemu-x86_64 >/dev/null; then
  echo "== installing qemu-user for the wheel's no-AVX2 test"
  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq qemu-user) >/dev/null
fi
rm -rf target/wheels
"$PY" -m maturin build --release --quiet -m crates/overcam-py/Cargo.toml -o target/wheels
"$PY" -m pip install -q --disable-pip-version-check --force-reinstall --no-deps target/wheels/overcam-*.whl
"$PY" -m pytest -q -rs tests/python

# A second release build (measured on the shared 2-core machine: 24 minutes from scratch,
# 3 minutes when only overcam changed):
# always under CI, elsewhere only with OVERCAM_STATIC=1.
if [ "${CI:-}" = "true" ] || [ "${OVERCAM_STATIC:-}" = "1" ]; then
  echo "== static binary (scripts/static-build.sh: ldd, runs with an empty environment, size)"
  bash scripts/static-build.sh
else
  echo "== static binary: skipped outside CI (set OVERCAM_STATIC=1 to build and check it)"
fi
