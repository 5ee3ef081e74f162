#!/usr/bin/env bash
# Resume the fair head-to-head grid (issue 22) in the background, on this machine or a fresh one.
#
# The grid's runs were made with one code version: commit 80d78ae with zoo_configs/td3bc.yml of af2fc71 (TD3+BC at
# the paper's lr 3e-4). That commit is not on main, so this script makes it in a git worktree, with a fixed author
# and date so that its hash is the same on every machine (990e0bb; the first such commit, 7c317c2, was made by hand
# with another date). Then it restores the committed snapshot's demo files and finished runs into the grid's folder
# and starts the grid there (it resumes: finished runs are skipped, unfinished ones restart from step 0 or their
# last checkpoint). Usage, from the main checkout after `make setup`:
#
#     bash benchmarks/h2h_fair_resume.sh          # WT=<worktree> OUT=<grid folder> LOG=<log file> to override
#
# Defaults: WT=../wt_grid, OUT=../runs/h2h_fair (beside the checkout), LOG=/tmp/grid.log. Check it with
# `tail $LOG` and `python benchmarks/h2h_fair.py --out $OUT --snapshot '' --list`.
set -euo pipefail

ROOT=$(git rev-parse --show-toplevel)
WT=${WT:-$(dirname "$ROOT")/wt_grid}
OUT=${OUT:-$(dirname "$ROOT")/runs/h2h_fair}
LOG=${LOG:-/tmp/grid.log}
BASE=80d78ae
TD3BC_FROM=af2fc71
EXPECTED=990e0bb

if pgrep -f "benchmarks/h2h_fair.py --out $OUT" >/dev/null; then
    echo "the grid is running already (pgrep -af h2h_fair)" >&2
    exit 1
fi
if [ ! -d "$WT" ]; then
    git -C "$ROOT" worktree add --detach "$WT" "$BASE"
    git -C "$WT" checkout "$TD3BC_FROM" -- zoo_configs/td3bc.yml
    GIT_AUTHOR_DATE="1797575568 +0000" GIT_COMMITTER_DATE="1797575568 +0000" \
        git -C "$WT" -c user.name="sb3-c2f grid" -c user.email="grid@localhost" commit -q \
        -m "The fair grid's code: 80d78ae with af2fc71's td3bc.yml (lr 3e-4), as 7c317c2 was"
    ln -s "$ROOT/.venv" "$WT/.venv"
fi
HEAD=$(git -C "$WT" rev-parse --short=7 HEAD)
if [ "$HEAD" != "$EXPECTED" ]; then
    echo "$WT is at $HEAD, not the grid's code ($EXPECTED): remove it (git worktree remove $WT) and run again" >&2
    exit 1
fi

# The snapshot of main (it has the digests and every finished run), before the grid's older code looks at $OUT.
"$ROOT/.venv/bin/python" - "$ROOT/benchmarks" "$OUT" <<'EOF'
import sys
from pathlib import Path

sys.path.insert(0, sys.argv[1])
from _shared import restore_demos, restore_runs  # noqa: E402

source, out = Path(sys.argv[1]) / "results" / "h2h_fair", Path(sys.argv[2])
restore_demos(source, out)
print(f"restored {restore_runs(source, out)} finished runs from {source} into {out}")
EOF

cd "$WT"
PYTHONPATH="$WT" MUJOCO_GL=egl nohup .venv/bin/python benchmarks/h2h_fair.py --out "$OUT" --no-progress \
    >>"$LOG" 2>&1 &
echo "the grid runs from $WT ($HEAD) into $OUT, pid $!; log: $LOG"
