#!/usr/bin/env bash
# Every comparison against OpenCV, measured in one run, written to BENCHMARKS.md.
#
#   bash scripts/bench-all.sh [--quick] [--out FILE]
#
# 1. records the machine and versions (benches/report.py machine): date, load average, CPU,
#    memory, kernel, rustc/cargo, the overcam commit (and whether the tree is dirty), Python,
#    numpy, cv2, and the main crates' versions from Cargo.lock;
# 2. creates .venv with the pinned OpenCV if it is missing (exactly as tests/run.sh does);
# 3. builds the release binary and every bench driver and renderer (overcam-tools) once, and
#    the accuracy tests;
# 4. renders the inputs that are missing (overcam-tools' render_views, render_chessboards,
#    render_arena; the same commands as tests/run.sh; and, not in --quick, the 100-view 1080p
#    calibration set `render_chessboards --views 100` into target/renders/calib100, read only by
#    benches/opencv_calibrate.py) and the OpenCV fixtures the accuracy
#    tests read (tests/opencv/crosscheck.py, areas renders, ippe, calibrate, localize);
# 5. runs, in sequence, every side-by-side timing (benches/opencv_{undistort,detect,pose,charuco,
#    chessboard,calibrate,localize,commands}.py --json), the peer comparison if
#    crates/overcam-peers/src/main.rs exists, and the accuracy tables of tests/{detect,pose,calibrate,localize}_truth.rs;
# 6. writes FILE (default BENCHMARKS.md) entirely from this run (benches/report.py render):
#    ratios and verdicts against the goal are computed, not written by hand.
#
# --quick: one or a few calls per measurement and only the first images of each chessboard set,
#          to test the script (a few minutes); the file then says QUICK at the top. Write it
#          elsewhere (--out target/BENCHMARKS-quick.md), never over the real BENCHMARKS.md.
# --out FILE: where to write (default BENCHMARKS.md in the crate root; a relative FILE is
#             relative to the current directory).
#
# Raw results of the run (JSON, logs) stay in target/bench-all/. A full run is estimated at
# 14-20 minutes on the 2-core machine of BENCHMARKS.md when quiet (about 10 of them timing,
# 4 accuracy tests, the rest builds and missing renders); the file states the measured
# duration and the seconds of every step. --quick took 8 minutes with the machine loaded
# (load 18), 18 minutes from a state without renders or fixtures (load 20-25). Run it on a
# quiet machine: every figure is a wall-clock time. A failing step does not stop the run; its
# section says so. OVERCAM_DATA points at the shared photographs (default ../shared/data).
set -euo pipefail
ARGS=("$@")
CALLER_PWD="$(pwd)"
SELF="$(cd "$(dirname "$0")" && pwd)/$(basename "$0")"
cd "$(dirname "$0")/.."

QUICK=0
OUT=BENCHMARKS.md
while [ $# -gt 0 ]; do
  case "$1" in
    --quick) QUICK=1 ;;
    --out) OUT="$(cd "$CALLER_PWD" && realpath -m "${2:?--out needs a file}")"; shift ;;
    --out=*) OUT="$(cd "$CALLER_PWD" && realpath -m "${1#--out=}")" ;;
    -h|--help) awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "$SELF"; exit 0 ;;
    *) echo "bench-all.sh: unknown argument $1 (use --quick, --out FILE)" >&2; exit 2 ;;
  esac
  shift
done

# shellcheck source=scripts/setup-env.sh
source scripts/setup-env.sh bench-all.sh

RUN=target/bench-all
rm -rf "$RUN"
mkdir -p "$RUN"
STEPS="$RUN/steps.tsv"
: > "$STEPS"
QUICK_FLAG=()
[ "$QUICK" = 1 ] && QUICK_FLAG=(--quick)
"$PY" benches/report.py machine --out "$RUN/machine.json" "${QUICK_FLAG[@]}" \
  --command "bash scripts/bench-all.sh${ARGS[*]:+ ${ARGS[*]}}"

# step NAME CMD...: runs CMD with its output in $RUN/NAME.log (and on the terminal), records
# the seconds and the exit status; a failure is recorded, not fatal.
step() {
  local name="$1"; shift
  echo "== $name: $*"
  local t0 rc
  t0=$(date +%s%N)
  set +e
  "$@" 2>&1 | tee "$RUN/$name.log"
  rc=${PIPESTATUS[0]}
  set -e
  printf '%s\t%d\t%d\n' "$name" "$(( ($(date +%s%N) - t0) / 1000000000 ))" "$rc" >> "$STEPS"
  [ "$rc" = 0 ] || echo "== $name FAILED (exit $rc), continuing"
  return 0
}

PEERS=0
[ -f crates/overcam-peers/src/main.rs ] && PEERS=1
BINS=(bench_undistort bench_detect bench_pose bench_chessboard bench_charuco bench_localize
          render_views render_chessboards render_arena)
BIN_ARGS=()
for e in "${BINS[@]}"; do BIN_ARGS+=(--bin "$e"); done

# Builds must work: without them nothing below means anything.
echo "== build: release binary, renderers and bench drivers (overcam-tools), accuracy tests"
t0=$(date +%s)
cargo build --release --quiet -p overcam-cli --bin overcam
cargo build --release --quiet -p overcam-tools "${BIN_ARGS[@]}"
# A build of its own: kornia changes the features of the library's dependencies.
[ "$PEERS" = 1 ] && cargo build --release --quiet -p overcam-peers
cargo test -p overcam-tests --quiet --no-run --test truth
printf 'build\t%d\t0\n' "$(( $(date +%s) - t0 ))" >> "$STEPS"

EX=target/release
# Inputs: rendered only when missing; fixtures regenerated when missing or when their renders were.
RENDERED=0
if [ ! -f target/renders/truth.json ]; then
  step render_views cargo run --release --quiet -p overcam-tools --bin render_views -- --out target/renders; RENDERED=1
fi
if [ ! -f target/renders/empty/truth.json ]; then
  step render_views_empty cargo run --release --quiet -p overcam-tools --bin render_views -- --empty 200 --out target/renders/empty; RENDERED=1
fi
if [ ! -f target/renders/calib/truth.json ]; then
  step render_chessboards cargo run --release --quiet -p overcam-tools --bin render_chessboards -- --out target/renders/calib; RENDERED=1
fi
# The 100-view 1080p set: only the whole-calibration timing reads it (no fixture).
if [ "$QUICK" = 0 ] && [ ! -f target/renders/calib100/truth.json ]; then
  step render_chessboards100 cargo run --release --quiet -p overcam-tools --bin render_chessboards -- --views 100 --out target/renders/calib100
fi
if [ ! -f target/renders/arena/truth.json ]; then
  step render_arena cargo run --release --quiet -p overcam-tools --bin render_arena -- --out target/renders/arena --frames 150 --stride 8; RENDERED=1
fi
AREAS=()
for a in renders ippe calibrate localize; do
  if [ "$RENDERED" = 1 ] || [ ! -f "target/opencv/$a/done" ] \
    || { [ "$a" = renders ] && [ ! -f target/opencv/renders/empty_detections.json ]; }; then AREAS+=("$a"); fi
done
if [ ${#AREAS[@]} -gt 0 ]; then
  step fixtures "$PY" tests/opencv/crosscheck.py --data "$OVERCAM_DATA" --out target/opencv "${AREAS[@]}"
fi

if [ "$QUICK" = 1 ]; then
  UNDISTORT=(--reps 5 --runs 1)
  DETECT=(--rounds 1 --runs 1 --upscale 1)
  POSE=(--seconds 0.1)
  CHESS=(--runs 1 --max-images 3)
  CHARUCO=(--runs 1 --views 2)
  CALIB=(--runs 1 --max-images 5)
  LOCALIZE=(--frames 4 --runs 1 --rounds 1)
  COMMANDS=(--runs 1)
  LOCALIZE_TRUTH_SKIP=(--skip default_arena_meets_the_targets)
else
  UNDISTORT=(--reps 30 --runs 3)
  DETECT=(--rounds 3 --runs 7 --upscale 3)
  POSE=(--seconds 1.0)
  CHESS=(--runs 5)
  CHARUCO=(--runs 7)
  CALIB=(--runs 3 --rendered-runs 1 --opencv-once-over 50)
  LOCALIZE=(--frames 20 --runs 5 --rounds 3)
  COMMANDS=(--runs 3)
  LOCALIZE_TRUTH_SKIP=()
fi

# Timings first (the accuracy tests below only need to be correct, not quiet).
step undistort "$PY" benches/opencv_undistort.py --data "$OVERCAM_DATA" --no-build "${UNDISTORT[@]}" --json "$RUN/undistort.json"
step detect "$PY" benches/opencv_detect.py --data "$OVERCAM_DATA" --no-build --no-write "${DETECT[@]}" --json "$RUN/detect.json"
step pose "$PY" benches/opencv_pose.py --no-build --no-write "${POSE[@]}" --json "$RUN/pose.json"
step chessboard "$PY" benches/opencv_chessboard.py --data "$OVERCAM_DATA" --no-build "${CHESS[@]}" --json "$RUN/chessboard.json"
step charuco "$PY" benches/opencv_charuco.py --data "$OVERCAM_DATA" --no-build "${CHARUCO[@]}" --json "$RUN/charuco.json"
step calibrate "$PY" benches/opencv_calibrate.py --data "$OVERCAM_DATA" "${CALIB[@]}" --json "$RUN/calibrate.json"
step localize "$PY" benches/opencv_localize.py --no-build "${LOCALIZE[@]}" --json "$RUN/localize.json"
step commands "$PY" benches/opencv_commands.py --data "$OVERCAM_DATA" "${COMMANDS[@]}" --json "$RUN/commands.json"
if [ "$PEERS" = 1 ]; then
  step peers bash -c '"$1" --data "$2" --json "$3" > "$4"; rc=$?; cat "$4"; exit $rc' _ \
    "$EX/bench_peers" "$OVERCAM_DATA" "$RUN/peers.json" "$RUN/peers.md"
else
  echo "== peers: skipped, crates/overcam-peers/src/main.rs does not exist"
fi

# Accuracy against OpenCV and the truth (test profile, as CI runs them). CI=true: a missing
# fixture fails instead of skipping.
export CI=true
rm -f target/detect_truth.json
step test_detect_truth cargo test -p overcam-tests --quiet --test truth -- detect_truth:: --nocapture --test-threads=1
[ -f target/detect_truth.json ] && cp target/detect_truth.json "$RUN/"
step test_pose_truth cargo test -p overcam-tests --quiet --test truth -- pose_truth:: --nocapture --test-threads=1
step test_calibrate_truth cargo test -p overcam-tests --quiet --test truth -- calibrate_truth:: --nocapture --test-threads=1
step test_localize_truth cargo test -p overcam-tests --quiet --test truth -- localize_truth:: --nocapture --test-threads=1 "${LOCALIZE_TRUTH_SKIP[@]}"

"$PY" benches/report.py render --dir "$RUN" --out "$OUT"
