# Sourced (not run) by tests/run.sh and scripts/bench-all.sh from the crate root: checks that
# the shared photographs are there (OVERCAM_DATA, default ../shared/data) and creates .venv
# with the pinned OpenCV (tests/opencv/requirements.txt) if it is missing or incomplete.
# Sets PY to the venv's python. $1 names the calling script in the error message.
export OVERCAM_DATA="${OVERCAM_DATA:-$(pwd)/../shared/data}"
if [ ! -f "$OVERCAM_DATA/README.md" ]; then
  echo "$1: shared data not found at $OVERCAM_DATA (set OVERCAM_DATA)" >&2
  exit 1
fi

PY=.venv/bin/python
if [ ! -x "$PY" ] || ! "$PY" -m pip install -q --disable-pip-version-check -r tests/opencv/requirements.txt; then
  rm -rf .venv
  python3 -m venv .venv
  "$PY" -m pip install -q --disable-pip-version-check -r tests/opencv/requirements.txt
fi
