#!/usr/bin/env bash
# Start or resume the ARSQ paper-protocol grids (issue 24) in the background, on this machine or a fresh one.
#
# Two steps, both resumable, both on the two lanes:
#   1. the data: each dataset made from its committed action file (benchmarks/data/locomotion/<dataset>.npz:
#      the same episodes on every kind of CPU, checked against the digest it records), Hopper and HalfCheetah in
#      two processes side by side (one torch thread each; the datasets live in ~/.minari, outside the repository,
#      so a fresh machine makes them again); a dataset without a file comes from its task's SAC run, trained or
#      resumed up to 300,000 steps in $REF (another CPU trains another run: docs/datasets.md); then
#      locomotion_datasets.{json,md} in main's results;
#   2. the grids: benchmarks/arsq_paper_protocol.py with $WORKERS workers, which restores main's committed snapshot
#      (benchmarks/results/arsq_protocol/) of the runs finished elsewhere on the same data, runs the rest and
#      writes the snapshot and the summary (benchmarks/results/arsq_paper_protocol.{json,md}) when it ends.
# Both run with one code version, commit $PIN of main, from a git worktree at that commit, so that work on main
# never mixes into a running grid. Two lanes in all: with WAIT=1 it first waits for the pixel grid
# (benchmarks/h2h_pixels.py) and the Meta-World reruns (benchmarks/suboptimal_protocol_resume.sh) to end.
# Usage, from the main checkout after `make setup`:
#
#     bash benchmarks/arsq_protocol_resume.sh       # WT=<worktree> OUT=<grids folder> REF=<SAC runs> LOG=<log> WAIT=1
#
# Defaults: WT=../wt_arsq, OUT=../runs/arsq_protocol, REF=../runs/locomotion (beside the checkout), WORKERS=2 (the
# grids' lanes: 1 beside the Meta-World reruns, benchmarks/suboptimal_protocol_resume.sh), LOG=/tmp/arsq.log (the
# data step's two processes: $LOG.hopper, $LOG.halfcheetah). Check it with `tail $LOG` and
# `python benchmarks/arsq_paper_protocol.py --runs $OUT --list`.
set -euo pipefail

ROOT=$(git rev-parse --show-toplevel)
WT=${WT:-$(dirname "$ROOT")/wt_arsq}
OUT=${OUT:-$(dirname "$ROOT")/runs/arsq_protocol}
REF=${REF:-$(dirname "$ROOT")/runs/locomotion}
LOG=${LOG:-/tmp/arsq.log}
WAIT=${WAIT:-0}
WORKERS=${WORKERS:-2}
PIN=67aec4b

if pgrep -f "[b]enchmarks/arsq_paper_protocol.py" >/dev/null; then
    echo "the protocol is running already (pgrep -af arsq_paper_protocol)" >&2
    exit 1
fi
. "$ROOT/benchmarks/_pinned.sh"
pinned_worktree "$ROOT" "$WT" "$PIN" "protocol"

cd "$WT"
# The venv's editable install points at the main checkout: PYTHONPATH makes the worktree's code the one imported.
PROTOCOL="PYTHONPATH='$WT' MUJOCO_GL=egl .venv/bin/python benchmarks/arsq_paper_protocol.py --references '$REF' \
--results '$ROOT/benchmarks/results'"
DATA="$PROTOCOL --data-only --workers 1 --threads 1"
START="$DATA --datasets hopper-medium hopper-medium-replay hopper-medium-expert >>'$LOG.hopper' 2>&1 & \
$DATA --datasets halfcheetah-medium halfcheetah-medium-replay halfcheetah-medium-expert --bottom30 '' \
>>'$LOG.halfcheetah' 2>&1 & wait; $PROTOCOL --describe && \
$PROTOCOL --runs '$OUT' --snapshot '$ROOT/benchmarks/results/arsq_protocol' --workers $WORKERS --threads 1"
if [ "$WAIT" = 1 ]; then
    START="while pgrep -f '[b]enchmarks/(h2h_pixels.py --out|suboptimal_data.py --runs)' >/dev/null; do sleep 60; done; \
$START"
fi
nohup bash -c "$START" >>"$LOG" 2>&1 &
echo "the ARSQ protocol runs from $WT ($PIN) into $OUT$([ "$WAIT" = 1 ] && echo ' once the other grids end'), pid $!;" \
    "log: $LOG (data: $LOG.hopper, $LOG.halfcheetah)"
