"""The head-to-head benchmark: CQN and ARSQ against SB3 and sb3-contrib baselines, with the same demos.

``python -m sb3_c2f.benchmark`` (or ``sb3-c2f-benchmark``) runs a grid of tasks x algorithms x
seeds with one env-step budget, evaluates every run on held-out reset seeds, checkpoints so that
the same command resumes after an interruption, and writes ``results.csv``, ``results.md`` and
learning-curve PNGs. See ``docs/benchmark.md``.

Modules: :mod:`~sb3_c2f.benchmark.cli` (command line), :mod:`~sb3_c2f.benchmark.runner` (one run,
checkpoints, process pool and Ray backends), :mod:`~sb3_c2f.benchmark.algos` (algorithms, configs,
demos), :mod:`~sb3_c2f.benchmark.evaluation`, :mod:`~sb3_c2f.benchmark.report`,
:mod:`~sb3_c2f.benchmark.progress`.
"""

from sb3_c2f.benchmark.cli import main
from sb3_c2f.benchmark.runner import RunSpec, run_one

__all__ = ["RunSpec", "main", "run_one"]
