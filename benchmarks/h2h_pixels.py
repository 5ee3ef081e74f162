"""The pixel head-to-head (issue 25): CQN from a camera against DrQ-v2+ and BC with the same demos, on a CPU.

The grid, in one place:

- Tasks: the first two of the fair head-to-head's tasks (``h2h_fair.OPEN_TASKS``: per category the open task
  with the highest BC success from state, categories best first; shelf-place and sweep-into, 48% and 46% for
  BC from state in ``results/bc_ceiling.json``). The rule was fixed before any pixel run and does not look
  at what CQN did on them from state (there CQN trails BC on shelf-place and leads on sweep-into; both level).
- Observations: ``pixels+state``: the task's default camera at the config's image size and the 8-d
  proprioception (joint positions and gripper; the object's pose only in the image).
- Algorithms: ``cqn``, ``drqv2plus`` (the CQN paper's baseline from pixels, with its BC term: the encoder CQN
  has, trained by the critic, random shifts) and ``bc`` (the same encoder, offline on the demos), seeds 0 and
  1, the ``pixels`` entries of ``zoo_configs`` (64x64 images, 32 + 32 rows per batch, a quarter of the
  authors' encoder channels; ``--device cuda`` picks the ``pixels-gpu`` entries, the paper's sizes).
- Frame stacking (the CQN paper's Table 2c): ``cqn`` with ``--frame-stack 4`` on the first task, seeds 0
  and 1, against the same seeds at 1 frame from the first grid.
- Budget: 10 scripted demos, 10,000 env steps, the 25 held-out evaluation episodes at step 0 and every
  2,000 steps (a pixel evaluation renders every step: every 1,000 would add about a third to a run).
- Order: tier 1 (the comparison, seed 0 of every run before seed 1), tier 2 (frame stack 4). All runs go
  into one pool of ``--workers`` lanes; each grid has its own folder (the runner keeps one observation mode
  per folder): ``<out>/frame_stack1`` and ``<out>/frame_stack4``.

Usage::

    python benchmarks/h2h_pixels.py --list            # the runs in submission order, and their state
    python benchmarks/h2h_pixels.py                   # run (resumes; finished runs are skipped)
    python benchmarks/h2h_pixels.py --report-only     # rewrite the reports, claims.md and frame_stack.md
    python benchmarks/h2h_pixels.py --snapshot-only   # copy reports and finished runs' small files

As ``h2h_fair.py``: run it from a git worktree pinned at one commit; ``--snapshot``
(``benchmarks/results/h2h_pixels/``) keeps each grid's reports, the digests of its demo files and its finished
runs' small files, and is restored into ``--out`` first, so the grid goes on across sessions and machines. The
pixel demos (megabytes) stay out of it: a fresh folder makes them again and restores only the runs whose demos
have the recorded digest (the scripted demos are deterministic).
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from h2h_fair import (
    OPEN_TASKS,
    claims,
    claims_markdown,
    diff,
    grid_parser,
    paired_difference,
    pct,
    seed_mean,
)

os.environ.setdefault("MUJOCO_GL", "egl")

from _shared import restore_demos, restore_runs, snapshot  # noqa: E402

TASKS: tuple[str, ...] = OPEN_TASKS[:2]
ALGOS = ("cqn", "drqv2plus", "bc")
SEEDS = (0, 1)
#: The RL baselines of the pixel grid with the papers' BC term.
FAIR_BASELINES = ("drqv2plus",)
STEPS = 10_000
EVAL_EVERY = 2_000
#: (tier, grid folder, frame stack, algorithms, tasks)
PLAN: tuple[tuple[int, str, int, tuple[str, ...], tuple[str, ...]], ...] = (
    (1, "frame_stack1", 1, ALGOS, TASKS),
    (2, "frame_stack4", 4, ("cqn",), TASKS[:1]),
)


def runner_argv(grid: str, frame_stack: int, algos: Sequence[str], tasks: Sequence[str], out: Path,
                rest: Sequence[str]) -> list[str]:  # fmt: skip
    """The runner's command line of one grid (``rest``, e.g. ``--device cuda``, has the last word)."""
    return [
        "--tasks", *tasks, "--algos", *algos, "--seeds", *map(str, SEEDS), "--steps", str(STEPS),
        "--eval-every", str(EVAL_EVERY), "--eval-episodes", "25", "--demos", "10", "--obs", "pixels+state",
        "--frame-stack", str(frame_stack), "--out", str(out / grid), *rest,
    ]  # fmt: skip


def grids(tiers: Sequence[int], out: Path, rest: Sequence[str]) -> list[tuple[int, str, argparse.Namespace]]:
    """``(tier, grid folder, runner arguments)`` of the planned grids of ``tiers``."""
    from sb3_c2f.benchmark.cli import parser

    return [
        (tier, grid, parser().parse_args(runner_argv(grid, stack, algos, tasks, out, rest)))
        for tier, grid, stack, algos, tasks in PLAN
        if tier in tiers
    ]


def specs(planned: Sequence[tuple[int, str, argparse.Namespace]]) -> list[Any]:
    """The runner's specs of every planned run, in submission order: tier, then seed (task and algorithm
    order kept within a seed)."""
    from sb3_c2f.benchmark.cli import build_specs

    ranked = [(tier, spec) for tier, _, args in planned for spec in build_specs(args)]
    return [spec for _, spec in sorted(ranked, key=lambda r: (r[0], r[1].seed))]


def frame_stack_rows(one: Sequence[Any], four: Sequence[Any]) -> list[dict[str, Any]]:
    """CQN's final success with 4 stacked frames against 1, per task, paired by seed (runner ``RunData``)."""

    def finals(runs: Sequence[Any], task: str) -> dict[int, float]:
        return {r.seed: r.final_success for r in runs if r.finished and r.algo == "cqn" and r.task == task}

    rows = []
    for task in sorted({r.task for r in four}):
        stacked, single = finals(four, task), finals(one, task)
        rows.append({
            "task": task,
            "frames_4": seed_mean(stacked),
            "frames_1": seed_mean(single),
            "four_minus_one": paired_difference(stacked, single),
        })  # fmt: skip
    return rows


def frame_stack_markdown(rows: Sequence[dict[str, Any]]) -> str:
    lines = [
        "# Frame stacking: CQN from pixels+state with 4 frames against 1",
        "",
        "Final success (mean over finished seeds; seeds in brackets); the difference in points, paired by seed, "
        "with a Student-t 95% interval ('ahead' or 'behind' only where it excludes 0; none where both seeds give "
        "the same difference). The CQN paper's Table 2c "
        "asks the same on RLBench. Written by `python benchmarks/h2h_pixels.py --report-only`.",
        "",
        "| task | 4 frames | 1 frame | 4 - 1 |",
        "|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| `{r['task']}` | {pct(r['frames_4']['mean'])} ({r['frames_4']['seeds']}) | "
            f"{pct(r['frames_1']['mean'])} ({r['frames_1']['seeds']}) | {diff(r['four_minus_one'])} |"
        )
    return "\n".join(lines) + "\n"


def write_all_reports(out: Path, planned: Sequence[tuple[int, str, argparse.Namespace]]) -> None:
    """Each grid's runner reports, the claims table of the comparison and the frame-stack table, in ``out``."""
    from sb3_c2f.benchmark.cli import build_specs
    from sb3_c2f.benchmark.report import collect, write_reports

    data = {}
    for _, grid, args in planned:
        grid_specs = build_specs(args)
        if any((spec.run_dir / "run.json").exists() for spec in grid_specs):
            write_reports(out / grid, grid_specs, reps=args.bootstrap_reps)
        data[grid] = collect(out / grid, grid_specs) if (out / grid).exists() else []
    if "frame_stack1" in data:
        rows = claims(data["frame_stack1"], TASKS, FAIR_BASELINES)
        text = claims_markdown(rows, FAIR_BASELINES, "The pixel head-to-head (pixels+state)",
                               "python benchmarks/h2h_pixels.py --report-only")  # fmt: skip
        (out / "claims.md").write_text(text)
    if "frame_stack4" in data:
        rows = frame_stack_rows(data.get("frame_stack1", []), data["frame_stack4"])
        (out / "frame_stack.md").write_text(frame_stack_markdown(rows))


def main(argv: Sequence[str] | None = None) -> int:
    own, rest = grid_parser(__doc__, [tier for tier, *_ in PLAN], "h2h_pixels").parse_known_args(argv)
    from sb3_c2f.benchmark.cli import build_specs, run_grid
    from sb3_c2f.benchmark.runner import run_status

    out, dest = Path(own.out), Path(own.snapshot)
    planned = grids(own.tiers, out, ["--workers", str(own.workers), "--threads", str(own.threads), *rest])
    restoring = [grid for _, grid, _ in planned if (dest / grid).exists()] if not own.snapshot_only else []
    for grid in restoring:  # small demo files first, so that the grid reuses them
        restore_demos(dest / grid, out / grid)
    if restoring:  # the demos made (the runner's demo_file), then the runs on the same data
        for _, _, args in planned:
            build_specs(args)
        restored = sum(restore_runs(dest / grid, out / grid) for grid in restoring)
        print(f"restored {restored} finished runs from {dest}", flush=True)

    def save_snapshot() -> None:
        done = sum(snapshot(out / grid, dest / grid, build_specs(args)) for _, grid, args in planned)
        for name in ("claims.md", "frame_stack.md"):
            if (out / name).exists():
                (dest / name).write_text((out / name).read_text())
        print(f"snapshot: {done} finished runs -> {dest}")

    if own.snapshot_only:
        save_snapshot()
        return 0
    if own.report_only:
        write_all_reports(out, planned)
        for name in ("claims.md", "frame_stack.md"):
            if (out / name).exists():
                print((out / name).read_text())
        return 0
    grid = specs(planned)
    if own.list:
        tier_of = {spec.run_dir: tier for tier, _, args in planned for spec in build_specs(args)}
        for spec in grid:
            label = f"{spec.run_dir.parent.parent.name}/{spec.name}"
            print(f"tier {tier_of[spec.run_dir]}  {label:56s} {run_status(spec) or 'not started'}")
        return 0
    code = run_grid(grid, planned[0][2], out, reports=False)
    write_all_reports(out, planned)
    save_snapshot()
    return code


if __name__ == "__main__":
    sys.exit(main())
