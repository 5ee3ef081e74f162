#!/usr/bin/env bash
# Start or resume the pixel head-to-head grid (issue 25) in the background, on this machine or a fresh one.
#
# The grid runs with one code version, commit $PIN of main (the last commit whose code the clean-clone CI passed
# before the grid started; later commits changed no code the grid uses), from a git worktree at that commit, so
# that work on main never mixes into a running grid. Its runs go to $OUT; main's snapshot
# (benchmarks/results/h2h_pixels/) is restored into $OUT first and written again when the grid ends
# (`--snapshot`), so the grid goes on across sessions and machines. Two lanes in all: with WAIT=1 it waits for the
# fair grid (benchmarks/h2h_fair.py) to end before it starts. Usage, from the main checkout after `make setup`:
#
#     bash benchmarks/h2h_pixels_resume.sh          # WT=<worktree> OUT=<grid folder> LOG=<log file> WAIT=1
#
# Defaults: WT=../wt_px, OUT=../runs/h2h_pixels (beside the checkout), LOG=/tmp/px.log. Check it with
# `tail $LOG` and `python benchmarks/h2h_pixels.py --out $OUT --snapshot '' --list`.
set -euo pipefail

ROOT=$(git rev-parse --show-toplevel)
WT=${WT:-$(dirname "$ROOT")/wt_px}
OUT=${OUT:-$(dirname "$ROOT")/runs/h2h_pixels}
LOG=${LOG:-/tmp/px.log}
WAIT=${WAIT:-0}
PIN=1538924

if pgrep -f "benchmarks/h2h_pixels.py --out $OUT" >/dev/null; then
    echo "the pixel grid is running already (pgrep -af h2h_pixels)" >&2
    exit 1
fi
. "$ROOT/benchmarks/_pinned.sh"
pinned_worktree "$ROOT" "$WT" "$PIN" "pixel grid"

cd "$WT"
# The venv's editable install points at the main checkout: PYTHONPATH makes the worktree's code the one imported.
START="PYTHONPATH='$WT' MUJOCO_GL=egl .venv/bin/python benchmarks/h2h_pixels.py --out '$OUT' \
--snapshot '$ROOT/benchmarks/results/h2h_pixels' --no-progress"
if [ "$WAIT" = 1 ]; then
    START="while pgrep -f '[b]enchmarks/h2h_fair.py --out' >/dev/null; do sleep 60; done; $START"
fi
nohup bash -c "$START" >>"$LOG" 2>&1 &
echo "the pixel grid runs from $WT ($PIN) into $OUT$([ "$WAIT" = 1 ] && echo ' once the fair grid ends'), pid $!; log: $LOG"
