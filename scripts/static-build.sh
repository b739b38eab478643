#!/usr/bin/env bash
# Builds a fully static x86_64 Linux `overcam` (webcam feature `camera` included) and checks it:
#
# 1. `ldd` must call it not dynamic ("not a dynamic executable" / "statically linked");
# 2. it must run with an empty environment (`env -i`: no PATH, no cargo, no rustup, no
#    LD_LIBRARY_PATH): its version, `cameras --help` (the webcam feature is in), a marker drawn,
#    and three frames of the synthetic arena tracked (render, detect, pose, world frame);
# 3. writes a stripped copy (the file to ship: the release profile keeps line-table debug info)
#    and prints both sizes.
#
# glibc's static-link warnings about dlopen/getaddrinfo, if any, are expected (nokhwa's V4L2 path and std's
# name resolution link them; neither is used for numeric addresses).
# The camera feature needs libclang-dev at build time (bindgen for V4L2).
#
# Output: target/x86_64-unknown-linux-gnu/release/overcam (with debug info) and
# target/static/overcam (stripped).
set -euo pipefail
cd "$(dirname "$0")/.."

TARGET=x86_64-unknown-linux-gnu
BIN="target/$TARGET/release/overcam"
OUT=target/static/overcam

start=$(date +%s)
# --target keeps the flag away from build scripts and proc macros (they stay dynamic host tools).
RUSTFLAGS='-C target-feature=+crt-static' cargo build --release --locked --target "$TARGET" -p overcam-cli --features camera
echo "static-build: built in $(( $(date +%s) - start )) s"

ldd_out=$(ldd "$BIN" 2>&1 || true)
case "$ldd_out" in
  *"not a dynamic executable"* | *"statically linked"*) echo "static-build: ldd: $ldd_out" ;;
  *) echo "static-build: $BIN is dynamic:" >&2; echo "$ldd_out" >&2; exit 1 ;;
esac
if command -v file >/dev/null 2>&1; then
  file "$BIN"
fi
mkdir -p "$(dirname "$OUT")"
cp "$BIN" "$OUT"
if command -v strip >/dev/null 2>&1; then
  strip "$OUT"
else
  echo "static-build: strip not found: $OUT keeps its debug info" >&2
fi

# Runs without Rust: an empty environment, from a folder outside the repository.
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
cp "$OUT" "$work/overcam"
(
  cd "$work"
  env -i ./overcam --version
  # Webcam support is in (the `cameras` subcommand exists only with the feature).
  env -i ./overcam cameras --help >/dev/null
  env -i ./overcam marker --dict 4x4_50 --id 7 --pixels 200 -o m.png
  # The synthetic arena: renders frames, detects the markers, solves the poses, tracks the robot.
  out=$(env -i ./overcam localize --synthetic --frames 3)
  echo "static-build: localize --synthetic: $(echo "$out" | wc -l) lines"
  case "$out" in
    *'"seen":true'*) ;;
    *) echo "static-build: the static binary tracked no robot in the synthetic arena:" >&2; echo "$out" >&2; exit 1 ;;
  esac
)

for f in "$BIN" "$OUT"; do
  size=$(stat -c %s "$f")
  echo "static-build: $f: $size bytes ($(( (size + 524288) / 1048576 )) MiB)"
done
