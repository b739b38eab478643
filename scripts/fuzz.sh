#!/usr/bin/env bash
# Runs cargo-fuzz targets of fuzz/ one after the other, each for SECONDS (default 60) on one
# core: `scripts/fuzz.sh SECONDS [TARGET...]` (all targets when none is named).
#
# Each target is one line calling overcam::fuzzing::<target> (src/fuzzing.rs says what each
# feeds and checks): image_detect, chessboard, calib_files, dictionary, detector_params,
# floor_map, server_request. Seeds: the committed regression corpus fuzz/regressions/<target>/
# (read, never written) and, for calib_files, the shipped calib/*.yaml; new inputs go to the
# working corpus fuzz/corpus/<target>/ (not committed).
#
# Per target it prints the run time and libFuzzer's executions (stat::number_of_executed_units,
# from -print_final_stats=1); the full log is fuzz/logs/<target>.log. A crash, timeout or
# out-of-memory input is left in fuzz/artifacts/<target>/ and makes the script fail; minimize
# it with `cd fuzz && cargo +nightly fuzz tmin <target> artifacts/<target>/<file>`, fix the
# library, and add the minimized input to fuzz/regressions/<target>/ (tests/fuzz_regressions.rs
# replays it on stable under `cargo test`).
#
# Needs cargo-fuzz (`cargo install cargo-fuzz --locked`) and a nightly toolchain (or
# RUSTC_BOOTSTRAP=1 on stable).
set -euo pipefail
cd "$(dirname "$0")/.."
SECONDS_EACH="${1:-60}"
shift || true
ALL=(image_detect chessboard calib_files dictionary detector_params floor_map server_request)
if [ $# -gt 0 ]; then
  TARGETS=("$@")
else
  TARGETS=("${ALL[@]}")
fi
for t in "${TARGETS[@]}"; do
  if [ ! -f "fuzz/fuzz_targets/$t.rs" ]; then
    echo "fuzz: no target '$t' (targets: ${ALL[*]})" >&2
    exit 2
  fi
done

TOOLCHAIN=+nightly
if ! rustup toolchain list 2>/dev/null | grep -q '^nightly'; then
  TOOLCHAIN=
  export RUSTC_BOOTSTRAP=1
fi

mkdir -p fuzz/logs
for t in "${TARGETS[@]}"; do
  mkdir -p "fuzz/corpus/$t"
done
if [ -d fuzz/corpus/calib_files ]; then
  cp calib/*.yaml fuzz/corpus/calib_files/
fi

# Longest input tried, bytes: images up to 16 KiB, text up to 8 KiB (the long-line and deep
# nesting regressions are longer: libFuzzer reads them truncated, the stable replay whole).
max_len() {
  case "$1" in
    image_detect | chessboard) echo 16384 ;;
    *) echo 8192 ;;
  esac
}

# Seconds one input may take before libFuzzer calls it a hang. detector_params accepts
# legitimate but slow parameters (1021 threshold windows: 10-20 s under ASan on a loaded machine,
# 2 s in the stable replay), so it gets more.
unit_timeout() {
  case "$1" in
    detector_params) echo 60 ;;
    *) echo 10 ;;
  esac
}

# Build first (all targets in one cargo run) so that the times below are fuzzing only.
(cd fuzz && cargo $TOOLCHAIN fuzz build)

status=0
summary=()
for t in "${TARGETS[@]}"; do
  log="fuzz/logs/$t.log"
  echo "== fuzz $t for ${SECONDS_EACH} s (log: $log)"
  start=$(date +%s)
  result=ok
  if ! (cd fuzz && cargo $TOOLCHAIN fuzz run "$t" "corpus/$t" "regressions/$t" -- \
        -max_total_time="$SECONDS_EACH" -max_len="$(max_len "$t")" -rss_limit_mb=2048 \
        -timeout="$(unit_timeout "$t")" -print_final_stats=1) >"$log" 2>&1; then
    result=FAILED
    status=1
  fi
  elapsed=$(($(date +%s) - start))
  execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -n 1)
  corpus=$(find "fuzz/corpus/$t" -type f | wc -l)
  line=$(printf '%-16s %5d s  %10s execs  %5d corpus files  %s' "$t" "$elapsed" "${execs:-?}" \
    "$corpus" "$result")
  echo "$line"
  summary+=("$line")
  if [ "$result" = FAILED ]; then
    grep -E '^(==[0-9]+==ERROR|SUMMARY|thread .* panicked|artifact_prefix|Test unit written)' \
      "$log" | head -n 8 >&2 || true
    echo "fuzz: $t failed; the input is in fuzz/artifacts/$t/ (see $log)" >&2
  fi
done
echo "== summary (${SECONDS_EACH} s each)"
printf '%s\n' "${summary[@]}"
exit $status
