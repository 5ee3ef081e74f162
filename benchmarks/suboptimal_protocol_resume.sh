#!/usr/bin/env bash
# Start or resume issue 24's Meta-World reruns of the suboptimal-data grid in the background, on this machine or a
# fresh one.
#
# Two grids of benchmarks/suboptimal_data.py, one after the other: the same protocol as the first grid but with
# every episode as BC data (--bc-data all, results suboptimal_data_sparse_all.{json,md}), then the ARSQ paper's
# protocol (dense rewards, every episode as BC data and the paper's dense-reward settings: --reward dense
# --bc-data all --conf-dir zoo_configs/metaworld_dense, results suboptimal_data_dense_all), so that both sit beside
# the first grid (suboptimal_data.md: sparse rewards, successful episodes as BC data). Each grid restores main's
# committed snapshot (benchmarks/results/<results>_runs/) first and writes it after each quality;
# `--snapshot-only` keeps the finished runs of a grid stopped mid-way (the end-of-session step). Each grid runs
# with one code version, a commit of main (SPARSE_PIN, DENSE_PIN: the dense grid needs the dense-reward configs,
# CQN's support check and success counted at any step of an episode, which came later: a dense-reward episode runs
# on after its goal, and a first dense grid at b5e0381, which counted the last step only, was discarded; plain BC
# runs in both, added to the sparse grid from its pinned code), from a git worktree at that commit; the summaries
# are written from main's checkout. Two lanes in all: WORKERS=1 beside the locomotion protocol's grid (WORKERS=1 bash
# benchmarks/arsq_protocol_resume.sh).
# Usage, from the main checkout after `make setup`:
#
#     bash benchmarks/suboptimal_protocol_resume.sh   # GRIDS="sparse dense" WORKERS=<lanes> OUT=<runs> LOG=<log>
#
# Defaults: GRIDS="sparse dense" (either alone: GRIDS=dense), WT=../wt_subopt (the sparse grid's worktree; the
# dense grid's is $WT-dense), OUT=../runs/suboptimal, LOG=/tmp/subopt.log, WORKERS=2. Keep what finished:
#     python benchmarks/suboptimal_data.py --runs $OUT --reward sparse --bc-data all --out suboptimal_data_sparse_all \
#         --snapshot-only
#     python benchmarks/suboptimal_data.py --runs $OUT --reward dense --bc-data all --out suboptimal_data_dense_all \
#         --conf-dir zoo_configs/metaworld_dense --snapshot-only
set -euo pipefail

ROOT=$(git rev-parse --show-toplevel)
WT=${WT:-$(dirname "$ROOT")/wt_subopt}
OUT=${OUT:-$(dirname "$ROOT")/runs/suboptimal}
LOG=${LOG:-/tmp/subopt.log}
WORKERS=${WORKERS:-2}
GRIDS=${GRIDS:-sparse dense}
SPARSE_PIN=e93c72d
DENSE_PIN=67aec4b

if pgrep -f "[b]enchmarks/suboptimal_data.py --runs $OUT" >/dev/null; then
    echo "the Meta-World reruns are running already (pgrep -af suboptimal_data)" >&2
    exit 1
fi
. "$ROOT/benchmarks/_pinned.sh"

START=""
for grid in $GRIDS; do
    case $grid in
        sparse) wt=$WT pin=$SPARSE_PIN flags="--reward sparse --bc-data all" ;;
        dense) wt=$WT-dense pin=$DENSE_PIN flags="--reward dense --bc-data all --conf-dir zoo_configs/metaworld_dense" ;;
        *) echo "unknown grid $grid in GRIDS (sparse, dense)" >&2; exit 1 ;;
    esac
    pinned_worktree "$ROOT" "$wt" "$pin" "Meta-World $grid rerun"
    # plain BC named for the sparse grid's pinned code, which predates it as a default method
    flags="--runs '$OUT' $flags --algos arsq cqn sac bc --out suboptimal_data_${grid}_all"
    # The venv's editable install points at the main checkout: PYTHONPATH makes the worktree's code the one imported.
    START="$START (cd '$wt' && PYTHONPATH='$wt' MUJOCO_GL=egl .venv/bin/python benchmarks/suboptimal_data.py $flags \
--snapshot '$ROOT/benchmarks/results/suboptimal_data_${grid}_all_runs' --workers $WORKERS --threads 1); \
(cd '$ROOT' && MUJOCO_GL=egl .venv/bin/python benchmarks/suboptimal_data.py $flags --summary-only);"
done
nohup bash -c "$START" >>"$LOG" 2>&1 &
echo "the Meta-World reruns ($GRIDS) run from their worktrees into $OUT with $WORKERS workers, pid $!; log: $LOG"
