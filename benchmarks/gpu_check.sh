#!/usr/bin/env bash
# One prepared check for a lent accelerator (issue 25): within about 10 minutes on one GPU it measures the cost
# table on CUDA and runs a short pixel head-to-head at the paper's batch sizes, writing its results files under
# $OUT (the device tool brings that folder back) or benchmarks/results/gpu_check/ by default.
#
#   bash benchmarks/gpu_check.sh                       # on the GPU machine, from the repository root
#   OUT=/tmp/out STEPS=2000 bash benchmarks/gpu_check.sh
#
# What it runs (each step has its own time limit, so one slow part cannot eat the others' time):
#   1. the set-up (make setup: the virtualenv and every extra);
#   2. benchmarks/cost.py --device cuda: the limits, update and acting sections (bf16 where the GPU has it);
#   3. the runner from pixels+state, one camera, 84x84 (the zoo configs' pixels-gpu entries: 256 + 256 rows for
#      CQN and DrQ-v2+, 256 demo rows for BC), CQN against the fair pixel baselines (DrQ-v2+ with its BC term,
#      BC with the same encoder) with the same 10 demos, one seed, $STEPS env steps, on one task, three lanes.
set -uo pipefail
cd "$(dirname "$0")/.."
OUT="${OUT:-benchmarks/results/gpu_check}"
STEPS="${STEPS:-2000}"
TASK="${TASK:-C2F/MW-pick-place-v3}"
export MUJOCO_GL="${MUJOCO_GL:-egl}"
mkdir -p "$OUT"
status=0
{
  echo "commit $(git rev-parse --short HEAD 2>/dev/null || echo unknown), $(date -u +%FT%TZ)"
  nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader 2>/dev/null || echo "no nvidia-smi"
} | tee "$OUT/machine.txt"

timeout 120 make setup > "$OUT/setup.log" 2>&1 || { echo "set-up failed: $OUT/setup.log"; exit 1; }
PY=.venv/bin/python

echo "cost table on CUDA ..."
timeout 180 "$PY" benchmarks/cost.py --device cuda --sections limits update act --out "$OUT" > "$OUT/cost.log" 2>&1 \
  || { echo "cost.py failed or ran out of time: $OUT/cost.log"; status=1; }

echo "pixel head-to-head ($TASK, $STEPS steps) ..."
timeout 300 "$PY" -m sb3_c2f.benchmark --tasks "$TASK" --algos cqn drqv2plus bc --seeds 0 --steps "$STEPS" \
  --eval-every $((STEPS / 2)) --eval-episodes 5 --obs pixels+state --image-size 84 --device cuda \
  --workers 3 --threads 4 --no-progress --out "$OUT/h2h_pixels" > "$OUT/h2h_pixels.log" 2>&1 \
  || { echo "pixel head-to-head failed or ran out of time (it resumes if run again): $OUT/h2h_pixels.log"; status=1; }
# The run folders hold checkpoints and models; the reports and each run's run.json are what comes back.
find "$OUT/h2h_pixels" -name "*.zip" -delete -o -name "*.pkl" -delete 2>/dev/null
exit $status
