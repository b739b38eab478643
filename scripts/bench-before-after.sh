#!/usr/bin/env bash
# Before and after a change, measured in one run: bench-all at an older revision, then at the
# checked-out commit, then one table of both.
#
#   bash scripts/bench-before-after.sh REV [--quick]
#
# 1. checks REV out as a detached worktree in target/before-after/tree (its own target/ there,
#    so its builds never touch this tree's), with this tree's .venv and a copy of this tree's
#    rendered inputs and OpenCV fixtures (target/renders, target/opencv): both runs read the
#    same images and the same fixtures, and neither renders nor regenerates what exists;
# 2. runs that revision's own scripts/bench-all.sh there (--out target/before-after/before.md),
#    keeping its raw results as target/before-after/before/;
# 3. runs this tree's scripts/bench-all.sh (--out target/before-after/after.md; the raw results
#    stay in target/bench-all and are copied to target/before-after/after/);
# 4. writes target/before-after/BEFORE-AFTER.md with `benches/report.py compare` (this tree's
#    report reads both runs' JSON).
#
# The two runs follow each other without a pause; run it on a quiet machine, with this tree
# clean (the after run states whether it was). REV must have scripts/bench-all.sh with --out.
# Expect about twice a bench-all run plus REV's cold build (10-20 minutes on 2 cores).
set -euo pipefail
cd "$(dirname "$0")/.."
REV="${1:?usage: bench-before-after.sh REV [--quick]}"
shift
QUICK=()
[ "${1:-}" = --quick ] && QUICK=(--quick)

OUT=target/before-after
TREE="$OUT/tree"
mkdir -p "$OUT"
if [ -d "$TREE" ]; then
  git -C "$TREE" checkout --quiet --force --detach "$REV"
else
  git worktree add --detach "$TREE" "$REV"
fi
git -C "$TREE" show -s --format='before: %h %s' HEAD
# A checkout inside this workspace's tree is taken for an unlisted member of it (cargo searches
# the parent directories, and the member "." covers every path below): a revision from before
# the workspace gets an empty [workspace] table of its own (its run then says the tree is dirty).
grep -q '^\[workspace\]' "$TREE/Cargo.toml" || printf '\n[workspace]\n' >> "$TREE/Cargo.toml"
# The same venv and the same inputs for both runs.
[ -e "$TREE/.venv" ] || [ ! -d .venv ] || ln -s "$(pwd)/.venv" "$TREE/.venv"
mkdir -p "$TREE/target"
for d in renders opencv; do
  if [ -d "target/$d" ]; then
    rm -rf "${TREE:?}/target/$d"
    cp -r "target/$d" "$TREE/target/$d"
  fi
done

(cd "$TREE" && bash scripts/bench-all.sh "${QUICK[@]}" --out "$(cd .. && pwd)/before.md")
rm -rf "$OUT/before"
cp -r "$TREE/target/bench-all" "$OUT/before"

bash scripts/bench-all.sh "${QUICK[@]}" --out "$OUT/after.md"
rm -rf "$OUT/after"
cp -r target/bench-all "$OUT/after"

PY=.venv/bin/python
[ -x "$PY" ] || PY=python3
"$PY" benches/report.py compare --before "$OUT/before" --after "$OUT/after" --label "$REV" \
  --out "$OUT/BEFORE-AFTER.md"
echo "before/after: $OUT/BEFORE-AFTER.md"
