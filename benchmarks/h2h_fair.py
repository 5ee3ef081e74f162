"""The fair head-to-head (issue 22): CQN against the papers' baselines with their BC term and the BC-alone controls.

The grid, in one place:

- Tasks: the open tasks :func:`bc_ceiling.choose_tasks` picks from ``benchmarks/results/bc_ceiling.json``
  (plain BC with 10 demos below 50% success; per category the open task with the highest BC success;
  6 Meta-World, 2 robosuite; :data:`OPEN_TASKS`), plus two tasks BC already solves as a sanity row
  (:data:`EASY_TASKS`, from the first grid).
- Algorithms: ``cqn drqv2plus bc`` on seeds 0, 1, 2; ``td3bc rlpd cbc sac`` on seeds 0, 1; ``arsq`` on
  seeds 0, 1 of :data:`ARSQ_TASKS`. Everything else is the runner's: the same 10 scripted demos per task,
  the packaged ``zoo_configs``, 10,000 env steps, the 25 held-out evaluation episodes at step 0 and every
  1,000 steps.
- Order: the runs are submitted in tiers, so that a grid stopped early (it takes days of CPU on 2 cores)
  has the comparison's core first: (1) seeds 0 and 1 of cqn, drqv2plus and bc; (2) seeds 0 and 1 of the
  other baselines; (3) seed 2 of cqn, drqv2plus and bc; (4) ARSQ. Within a tier: seed, task, algorithm.

Usage::

    python benchmarks/h2h_fair.py --list                      # the runs in submission order, and their state
    python benchmarks/h2h_fair.py                             # run (resumes; finished runs are skipped)
    python benchmarks/h2h_fair.py --tiers 1                   # only the first tier
    python benchmarks/h2h_fair.py --report-only               # rewrite the reports, claims.md and seeds.md
    python benchmarks/h2h_fair.py --snapshot-only             # copy reports and finished runs to the snapshot

Run it from a git worktree pinned at one commit (each run's ``run.json`` records the commit). The reports
(``results.md``, ``results.csv``, figures) are the runner's, in ``--out``; ``claims.md`` beside them
(:func:`claims`) is what the README may state per task: CQN against BC and against the strongest fair baseline,
with a verdict only where the paired interval excludes 0; ``seeds.md`` (:func:`seeds_markdown`) every finished
run's final success, seed by seed, for the tables of the README and ``docs/results.md``. ``--snapshot``
(``benchmarks/results/h2h_fair/``) keeps the reports and, under ``runs/``, the demo files with their digests
(``demos.json``) and the small files of every finished run (``run.json``, ``evaluations.npz``, monitor and config
files; no model, no checkpoint), which is all the runner needs to skip a run and the report to count it: a fresh
checkout restores them into ``--out`` before running, so the grid goes on across machines and sessions
(unfinished runs restart from step 0 there). The snapshot functions are ``_shared``'s (:func:`_shared.snapshot`,
:func:`_shared.restore_runs`), shared with ``h2h_pixels.py``, ``arsq_paper_protocol.py`` and ``suboptimal_data.py``.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")

from _shared import lane_hours, restore_demos, restore_runs, signed, snapshot  # noqa: E402

#: ``choose_tasks`` on ``benchmarks/results/bc_ceiling.json`` (``tests/test_h2h_fair_script.py`` checks it).
OPEN_TASKS: tuple[str, ...] = (
    "C2F/MW-shelf-place-v3",
    "C2F/MW-sweep-into-v3",
    "C2F/MW-pick-place-v3",
    "C2F/MW-disassemble-v3",
    "C2F/MW-coffee-pull-v3",
    "C2F/MW-lever-pull-v3",
    "C2F/RS-Lift-v0",
    "C2F/RS-Door-v0",
)
#: BC solves these already (bc_ceiling: 100% on both seeds of each): a sanity row, where RL must not fall below BC.
EASY_TASKS = ("C2F/MW-drawer-open-v3", "C2F/MW-coffee-button-v3")
#: ARSQ's tasks: the first three open Meta-World tasks.
ARSQ_TASKS: tuple[str, ...] = OPEN_TASKS[:3]

STEPS = 10_000
EVAL_EVERY = 1_000
#: (tier, algorithms, seeds, tasks or None for every task)
PLAN: tuple[tuple[int, tuple[str, ...], tuple[int, ...], tuple[str, ...] | None], ...] = (
    (1, ("cqn", "drqv2plus", "bc"), (0, 1), None),
    (2, ("td3bc", "rlpd", "cbc", "sac"), (0, 1), None),
    (3, ("cqn", "drqv2plus", "bc"), (2,), None),
    (4, ("arsq",), (0, 1), ARSQ_TASKS),
)


#: The RL baselines with the papers' BC term: the strongest of them per task is CQN's fair comparison.
FAIR_BASELINES = ("drqv2plus", "td3bc", "rlpd")


def tasks() -> tuple[str, ...]:
    return OPEN_TASKS + EASY_TASKS


def planned(tiers: Sequence[int]) -> list[tuple[int, str, str, int]]:
    """``(tier, task, algo, seed)`` of every planned run of ``tiers``, in submission order."""
    runs = [
        (tier, task, algo, seed)
        for tier, algos, seeds, only in PLAN
        if tier in tiers
        for seed in seeds
        for task in (only or tasks())
        for algo in algos
    ]
    return sorted(runs, key=lambda r: (r[0], r[3]))  # stable: task then algo order kept within a seed


def runner_args(argv: Sequence[str]) -> argparse.Namespace:
    from sb3_c2f.benchmark.cli import parser

    algos = sorted({a for _, algos, _, _ in PLAN for a in algos})
    seeds = sorted({s for _, _, seeds, _ in PLAN for s in seeds})
    return parser().parse_args(
        ["--tasks", *tasks(), "--algos", *algos, "--seeds", *map(str, seeds), "--steps", str(STEPS),
         "--eval-every", str(EVAL_EVERY), "--eval-episodes", "25", "--demos", "10", *argv]
    )  # fmt: skip


def specs(args: argparse.Namespace, tiers: Sequence[int]) -> list[Any]:
    """The runner's specs of the planned runs, in :func:`planned` order."""
    from sb3_c2f.benchmark.cli import build_specs

    by_key = {(s.task, s.algo, s.seed): s for s in build_specs(args)}
    return [by_key[(task, algo, seed)] for _, task, algo, seed in planned(tiers)]


#: Two-sided 95% quantile of the normal distribution (the evaluation-noise bound of :func:`paired_difference`).
Z95 = 1.959964


def evaluation_noise(mine: Sequence[float], other: Sequence[float], episodes: tuple[int, int]) -> float:
    """Half-width at 95% of the mean paired difference of success rates that the evaluations' own binomial noise
    gives when the two methods are equally good: per seed the two rates pooled (the two-proportion test's null),
    variance ``p (1 - p) (1 / n1 + 1 / n2)``, for the mean over ``k`` seeds summed and divided by ``k ** 2``.

    A seed's difference varies at least this much from one set of evaluation episodes to another, whatever the
    seeds' own spread: three seeds that happen to agree make a narrow t-interval, not a sure difference.

    :param mine: one method's success rate per seed
    :param other: the other method's, seed by seed
    :param episodes: evaluation episodes per run of each method
    """
    n1, n2 = episodes
    pooled = (np.asarray(mine) * n1 + np.asarray(other) * n2) / (n1 + n2)
    variance = float(np.sum(pooled * (1 - pooled)) * (1 / n1 + 1 / n2)) / len(pooled) ** 2
    return Z95 * variance**0.5


def paired_difference(
    mine: dict[int, float], other: dict[int, float], episodes: tuple[int, int] | None = None
) -> dict[str, Any]:
    """``mine`` minus ``other`` (CQN minus a baseline, or one setting minus another) over the seeds both finished
    (the runs share demos and evaluation seeds): the mean, its Student-t 95% interval and the verdict.

    The same difference on every seed (8% against 4% twice: two successful episodes of 25 against one) gives a
    t-interval of zero width, which would call any such difference certain: there is no interval then, and no
    verdict (``"n/a (the same difference on every seed)"``), as with a single pair.

    With ``episodes`` (evaluation episodes per run of each; success rates only) the result also holds
    ``noise95``, :func:`evaluation_noise`, and ``beyond_noise``: whether the difference is larger than it. The
    verdict is the t-interval's alone (the rule the grid was read with); ``beyond_noise`` False beside an "ahead"
    or "behind" marks a verdict that the evaluation episodes' noise alone could have given.
    """
    from sb3_c2f.benchmark.report import mean_ci

    seeds = sorted(set(mine) & set(other))
    if not seeds:
        return {"seeds": 0, "diff": None, "ci95": None, "verdict": "n/a"}
    diffs = [mine[s] - other[s] for s in seeds]
    diff, low, high = mean_ci(diffs)
    noise: dict[str, Any] = {}
    if episodes is not None:
        bound = evaluation_noise([mine[s] for s in seeds], [other[s] for s in seeds], episodes)
        noise = {"noise95": bound, "beyond_noise": bool(abs(diff) > bound)}
    if len(seeds) < 2:
        return {"seeds": 1, "diff": diff, "ci95": None, "verdict": "n/a", **noise}  # no interval from one pair
    if np.ptp(diffs) < 1e-9:
        same = "n/a (the same difference on every seed)"
        return {"seeds": len(seeds), "diff": diff, "ci95": None, "verdict": same, **noise}
    verdict = "ahead" if low > 0 else "behind" if high < 0 else "level (CI includes 0)"
    return {"seeds": len(seeds), "diff": diff, "ci95": [low, high], "verdict": verdict, **noise}


def claims(
    runs: Sequence[Any], task_list: Sequence[str] | None = None, baselines: Sequence[str] = FAIR_BASELINES
) -> list[dict[str, Any]]:
    """Per task, CQN's final success against ``bc`` and against the strongest fair baseline (of ``baselines``,
    the highest mean final success over its finished seeds): the means and the paired difference with its
    Student-t 95% interval. The verdict says ``ahead`` or ``behind`` only where that interval excludes 0: one
    rule for every task and comparison, whatever the numbers show. Each difference also has the bound of
    :func:`evaluation_noise` for the runs' evaluation episodes (``noise95``, ``beyond_noise``).

    :param runs: the runner's :class:`~sb3_c2f.benchmark.report.RunData` of the grid
    :param task_list: the tasks, in the table's order (default: this grid's, :func:`tasks`)
    :param baselines: the RL baselines with a BC term (default: :data:`FAIR_BASELINES`)
    """
    finals: dict[tuple[str, str | None], dict[int, float]] = {}
    episodes: dict[tuple[str, str | None], int] = {}  # the fewest evaluation episodes of a (task, algo)'s runs
    for r in runs:
        if r.finished:
            finals.setdefault((r.task, r.algo), {})[r.seed] = r.final_success
            episodes[(r.task, r.algo)] = min(r.eval_episodes, episodes.get((r.task, r.algo), r.eval_episodes))

    def versus(task: str, other: str | None) -> dict[str, Any]:
        n1, n2 = episodes.get((task, "cqn")), episodes.get((task, other))
        pair = (n1, n2) if n1 and n2 else None
        return paired_difference(finals.get((task, "cqn"), {}), finals.get((task, other), {}), pair)

    rows = []
    for task in task_list or tasks():
        fair = {a: finals[(task, a)] for a in baselines if (task, a) in finals}
        best = max(fair, key=lambda a: float(np.mean(list(fair[a].values()))), default=None)
        row: dict[str, Any] = {"task": task, "strongest_fair_baseline": best}
        for name, algo in (("cqn", "cqn"), ("bc", "bc"), ("fair", best)):
            row[name] = seed_mean(finals.get((task, algo), {}))
        row["cqn_minus_bc"] = versus(task, "bc")
        row["cqn_minus_fair"] = versus(task, best)
        rows.append(row)
    return rows


def pct(x: float | None) -> str:
    """A success rate in percent, ``-`` for none."""
    return "-" if x is None else f"{100 * x:.0f}%"


def diff(c: dict[str, Any]) -> str:
    """A :func:`paired_difference` in points: the mean, its interval, the seeds and the verdict."""
    if c["diff"] is None:
        return "-"
    ci = "" if c["ci95"] is None else f" [{signed(100 * c['ci95'][0])}, {signed(100 * c['ci95'][1])}]"
    noise = ""
    if c["verdict"] in ("ahead", "behind") and "noise95" in c:
        where = "beyond" if c["beyond_noise"] else "within"
        noise = f", {where} the evaluation noise (±{100 * c['noise95']:.0f})"
    return f"{signed(100 * c['diff'])}{ci} ({c['seeds']} seed{'s' * (c['seeds'] != 1)}): {c['verdict']}{noise}"


def seed_mean(values: dict[int, float]) -> dict[str, Any]:
    """The mean over the seeds of ``{seed: value}`` (None for none) and their number."""
    return {"mean": float(np.mean(list(values.values()))) if values else None, "seeds": len(values)}


def claims_markdown(
    rows: Sequence[dict[str, Any]],
    baselines: Sequence[str] = FAIR_BASELINES,
    title: str = "The fair head-to-head",
    command: str = "python benchmarks/h2h_fair.py --report-only",
) -> str:
    """The claims table (``claims.md``): what the README's head-to-head may state, per task."""

    lines = [
        f"# {title}: CQN against BC and the strongest fair baseline, per task",
        "",
        "Final success (mean over finished seeds; seeds in brackets). The strongest fair baseline is the one of "
        f"{', '.join(baselines)} (the RL baselines with the papers' BC term) with the highest mean on the task. "
        "Differences in points, paired by seed, with a Student-t 95% interval; 'ahead' or 'behind' only where the "
        "interval excludes 0, none where every seed gives the same difference (a t-interval of zero width). "
        "Beside each verdict, whether the difference is beyond or within ±x points, what the evaluation episodes' "
        "binomial noise alone gives at 95% when both methods are equally good (the two-proportion bound of "
        "`h2h_fair.evaluation_noise`, each seed's two success rates pooled; added after the fair grid had been "
        "read with the t-interval alone): read a verdict within it as weak. "
        f"Written by `{command}`.",
        "",
        "| task | cqn | bc | strongest fair baseline | CQN - BC | CQN - strongest |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        fair = "-" if r["strongest_fair_baseline"] is None else (
            f"{r['strongest_fair_baseline']} {pct(r['fair']['mean'])} ({r['fair']['seeds']})"
        )  # fmt: skip
        lines.append(
            f"| `{r['task']}` | {pct(r['cqn']['mean'])} ({r['cqn']['seeds']}) | {pct(r['bc']['mean'])} "
            f"({r['bc']['seeds']}) | {fair} | {diff(r['cqn_minus_bc'])} | {diff(r['cqn_minus_fair'])} |"
        )
    return "\n".join(lines) + "\n"


#: The column order of ``seeds.md``: ours, the BC-alone controls, the RL baselines with a BC term, those without.
SEED_TABLE_ALGOS = ("cqn", "arsq", "bc", "cbc", "drqv2plus", "td3bc", "rlpd", "sac")


def lane_hours_left(grid: Sequence[Any]) -> tuple[int, float]:
    """The runs of ``grid`` not finished and the lane-hours they should take (:func:`_shared.lane_hours`: each at
    the mean ``elapsed_seconds`` of the finished runs of its algorithm on its task, else of its algorithm; an
    unfinished run counts whole). Runs of an algorithm with no finished run count 0 (the estimate says so)."""
    import json

    from sb3_c2f.benchmark.runner import run_status

    finished: dict[tuple[str, str], list[float]] = {}
    left = []
    for spec in grid:
        if run_status(spec) == "finished":
            info = json.loads((spec.run_dir / "run.json").read_text())
            finished.setdefault((spec.algo, spec.task), []).append(float(info["elapsed_seconds"]))
        else:
            left.append((spec.algo, spec.task))
    return len(left), lane_hours(finished, left)


def _seed_list(seeds: Sequence[int]) -> str:
    return f"seed{'s' * (len(seeds) > 1)} {', '.join(map(str, seeds))}"


def seeds_markdown(runs: Sequence[Any], task_list: Sequence[str] | None = None) -> str:
    """Every finished run's final success, per task and algorithm, seed by seed (``seeds.md``): the table the README
    and ``docs/results.md`` quote while the grid is under way ("36%, 60%": seed 0, then seed 1; "-": not finished).

    :param runs: the runner's :class:`~sb3_c2f.benchmark.report.RunData` of the grid
    :param task_list: the tasks, in the table's order (default: this grid's, :func:`tasks`)
    """
    finals: dict[tuple[str, str], dict[int, float]] = {}
    for r in runs:
        if r.finished:
            finals.setdefault((r.task, r.algo), {})[r.seed] = r.final_success
    algos = [a for a in SEED_TABLE_ALGOS if any(algo == a for _, algo in finals)]
    seeds = {a: sorted({s for (_, algo), v in finals.items() if algo == a for s in v}) for a in algos}
    lines = [
        "# The fair head-to-head: final success of every finished run, seed by seed",
        "",
        f"{sum(len(v) for v in finals.values())} finished runs. Final success on 25 held-out episodes after 10,000 env "
        "steps, per seed in seed order (seed 0 first); '-': that seed has not finished. Written by "
        "`python benchmarks/h2h_fair.py --report-only`.",
        "",
        "| task | " + " | ".join(f"{a} ({_seed_list(seeds[a])})" for a in algos) + " |",
        "|---|" + "---|" * len(algos),
    ]
    for task in task_list or tasks():
        cells = []
        for a in algos:
            mine = finals.get((task, a), {})
            cells.append(", ".join(pct(mine.get(s)) for s in seeds[a]) if mine else "-")
        sanity = " (sanity)" if task in EASY_TASKS else ""
        lines.append(f"| `{task}`{sanity} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def grid_parser(description: str | None, tiers: Sequence[int], name: str) -> argparse.ArgumentParser:
    """The options of a tiered grid script (this one, ``h2h_pixels.py``): its output folder ``runs/<name>``, its
    snapshot ``results/<name>``, the tiers to run, lanes and threads; the rest goes to the runner."""
    p = argparse.ArgumentParser(description=description, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--tiers", type=int, nargs="+", default=list(tiers))
    p.add_argument("--out", default=f"runs/{name}")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--list", action="store_true", help="print the runs in submission order and their state")
    p.add_argument("--report-only", action="store_true")
    p.add_argument(
        "--snapshot",
        default=str(Path(__file__).parent / "results" / name),
        help="folder of the committed snapshot: restored into --out first, written after the grid",
    )
    p.add_argument("--snapshot-only", action="store_true", help="only write the snapshot of --out")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    own, rest = grid_parser(__doc__, [tier for tier, *_ in PLAN], "h2h_fair").parse_known_args(argv)
    if not OPEN_TASKS:
        raise SystemExit("OPEN_TASKS is empty: run benchmarks/bc_ceiling.py and copy its 'chosen' tasks here")
    from sb3_c2f.benchmark.cli import run_grid
    from sb3_c2f.benchmark.report import write_reports
    from sb3_c2f.benchmark.runner import run_status

    args = runner_args(["--out", own.out, "--workers", str(own.workers), "--threads", str(own.threads), *rest])
    out, dest = Path(own.out), Path(own.snapshot)
    restoring = not own.snapshot_only and dest.exists()
    if restoring:  # the runs' own demo files first, so that the grid reuses them
        restore_demos(dest, out)
    grid = specs(args, own.tiers)
    if restoring:
        print(f"restored {restore_runs(dest, out)} finished runs from {dest}", flush=True)
    if own.snapshot_only:
        print(f"snapshot: {snapshot(out, dest, grid)} finished runs -> {dest}")
        return 0
    if own.report_only:
        from sb3_c2f.benchmark.report import collect

        write_reports(out, grid, reps=args.bootstrap_reps)
        runs = collect(out, grid)
        (out / "claims.md").write_text(claims_markdown(claims(runs)))
        (out / "seeds.md").write_text(seeds_markdown(runs))
        print((out / "results.md").read_text())
        print((out / "claims.md").read_text())
        return 0
    if own.list:
        tier_of = {(t, a, s): tier for tier, t, a, s in planned(own.tiers)}
        for spec in grid:
            tier = tier_of[(spec.task, spec.algo, spec.seed)]
            print(f"tier {tier}  {spec.name:48s} {run_status(spec) or 'not started'}")
        n_left, hours = lane_hours_left(grid)
        unknown = sorted({s.algo for s in grid if s.algo not in {f.algo for f in grid if run_status(f) == "finished"}})
        print(f"left: {n_left} runs, about {hours:.1f} lane-hours at the finished runs' wall-clock"
              + (f" (no finished run yet, counted as 0: {', '.join(unknown)})" if unknown else ""))  # fmt: skip
        return 0
    code = run_grid(grid, args, out)
    print(f"snapshot: {snapshot(out, dest, grid)} finished runs -> {dest}")
    return code


if __name__ == "__main__":
    sys.exit(main())
