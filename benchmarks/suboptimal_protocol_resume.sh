#!/usr/bin/env bash
# Start or resume issue 24's Meta-World reruns of the suboptimal-data grid in the background, on this machine or a
# fresh one.
#
# Two grids of benchmarks/suboptimal_data.py, one after the other: the ARSQ paper's protocol (dense rewards and
# every episode as BC data: --reward dense --bc-data all, results suboptimal_data_dense_all.{json,md}; only with
# DENSE=1, see below) and the same with sparse rewards (--bc-data all, suboptimal_data_sparse_all), so that both sit
# beside the first grid (suboptimal_data.md: sparse rewards, successful episodes as BC data). Each grid restores
# main's committed snapshot (benchmarks/results/<results>_runs/) first and writes it after each quality;
# `--snapshot-only` keeps the finished runs of a grid stopped mid-way (the end-of-session step). The grids run with
# one code version, commit $PIN of main, from a git worktree at that commit; the summaries are written from main's
# checkout. Two lanes in all: WORKERS=1 beside the locomotion protocol's grid (WORKERS=1 bash
# benchmarks/arsq_protocol_resume.sh).
# Usage, from the main checkout after `make setup`:
#
#     bash benchmarks/suboptimal_protocol_resume.sh   # WT=<worktree> OUT=<runs folder> LOG=<log> WORKERS=<lanes>
#
# Defaults: WT=../wt_subopt, OUT=../runs/suboptimal, LOG=/tmp/subopt.log, WORKERS=2. Keep what finished:
#     python benchmarks/suboptimal_data.py --runs $OUT --reward sparse --bc-data all --out suboptimal_data_sparse_all \
#         --snapshot-only
set -euo pipefail

ROOT=$(git rev-parse --show-toplevel)
WT=${WT:-$(dirname "$ROOT")/wt_subopt}
OUT=${OUT:-$(dirname "$ROOT")/runs/suboptimal}
LOG=${LOG:-/tmp/subopt.log}
WORKERS=${WORKERS:-2}
PIN=e93c72d

if pgrep -f "[b]enchmarks/suboptimal_data.py --runs $OUT" >/dev/null; then
    echo "the Meta-World reruns are running already (pgrep -af suboptimal_data)" >&2
    exit 1
fi
. "$ROOT/benchmarks/_pinned.sh"
pinned_worktree "$ROOT" "$WT" "$PIN" "Meta-World reruns"

cd "$WT"
# The dense grid waits for a fix (found in session 23): the Meta-World configs give CQN a C51 support of [-2, 2],
# sized for sparse returns, and Meta-World's dense reward is 0-10 per step (discounted returns up to about 1,000),
# which that support clips: its CQN runs would measure a broken critic. DENSE=1 runs it once a dense-reward config
# sizes the support to those returns (the authors' D4RL CQN: [0, 4000]); until then only the sparse grid runs.
PROTOCOLS=("sparse_all --reward sparse --bc-data all")
if [ "${DENSE:-0}" = 1 ]; then
    PROTOCOLS=("dense_all --reward dense --bc-data all" "${PROTOCOLS[@]}")
fi
START=""
for protocol in "${PROTOCOLS[@]}"; do
    name=${protocol%% *}
    flags="--runs '$OUT' ${protocol#* } --out suboptimal_data_$name"
    # The venv's editable install points at the main checkout: PYTHONPATH makes the worktree's code the one imported.
    START="$START PYTHONPATH='$WT' MUJOCO_GL=egl .venv/bin/python benchmarks/suboptimal_data.py $flags \
--snapshot '$ROOT/benchmarks/results/suboptimal_data_${name}_runs' --workers $WORKERS --threads 1; \
(cd '$ROOT' && MUJOCO_GL=egl .venv/bin/python benchmarks/suboptimal_data.py $flags --summary-only);"
done
nohup bash -c "$START" >>"$LOG" 2>&1 &
echo "the Meta-World reruns run from $WT ($PIN) into $OUT with $WORKERS workers, pid $!; log: $LOG"
