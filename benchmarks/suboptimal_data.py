"""ARSQ against CQN (and SAC, and plain BC) on the graded suboptimal datasets: offline success, then online success.

The ARSQ paper's claim (its D4RL experiments: medium, medium-replay, medium-expert): ARSQ beats CQN when optimal
data is not predominant, and by most on mixtures. Here the datasets are ``c2f_envs.dataset_episodes``
of our scripted experts (``noisy``, ``mixed``, ``replay``; see docs/datasets.md). Every algorithm gets the
same episodes through the benchmark runner's offline-to-online recipe (``--dataset``): ``--pretrain``
updates on the dataset, an evaluation at step 0 (the *offline* success), then ``--steps`` online env steps
(the *final* success is the last evaluation). ``bc`` (plain BC, :class:`sb3_c2f.baselines.BC`) is fitted to the
same episodes for the same ``--pretrain`` updates and does not learn online: the control RL has to beat.

Usage (from the repository root)::

    python -m benchmarks.suboptimal_data                   # run the grid (resumable), then summarise
    python -m benchmarks.suboptimal_data --algos cqn --qualities mixed    # one lane of a split grid
    python -m benchmarks.suboptimal_data --summary-only    # summarise runs/ds_<quality> only
    python -m benchmarks.suboptimal_data --snapshot-only   # keep the finished runs of a grid stopped mid-way

The ARSQ paper's protocol (issue 24) is ``--reward dense --bc-data all --conf-dir zoo_configs/metaworld_dense``:
the simulators' shaped rewards, every episode as BC data and the paper's dense-reward settings; its runs live in
``ds_<quality>_dense_all`` beside the sparse-reward ones. Not with the packaged configs: their CQN support of
[-2, 2] is sized for sparse returns, and CQN refuses Meta-World's dense returns on it (docs/datasets.md).

Runs live in ``<runs>/ds_<quality>`` (the runner's layout and reports); the summary goes to
``benchmarks/results/suboptimal_data.{json,md}``. A grid may span sessions on machines that do not keep ``runs/``:
``--snapshot`` (default ``benchmarks/results/<out>_runs/<run folder>/``, committed) keeps each grid's reports, the
digest of its dataset files and its finished runs' small files, and is restored first (only runs whose dataset,
made again, has the recorded digest).
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from c2f_envs.datasets import episode_success
from sb3_c2f.benchmark import main as benchmark_main
from sb3_c2f.benchmark import report
from sb3_c2f.benchmark.algos import load_hyperparams
from sb3_c2f.benchmark.cli import dataset_path
from sb3_c2f.benchmark.runner import env_dir_name, read_json
from sb3_c2f.common.demos import load_episodes

try:  # run as a script (python benchmarks/suboptimal_data.py) or as a module (python -m benchmarks.suboptimal_data)
    from _shared import ratio_of_means, restore_runs, signed, snapshot
except ImportError:
    from benchmarks._shared import ratio_of_means, restore_runs, signed, snapshot

RESULTS = Path(__file__).resolve().parent / "results"
TASKS = ("C2F/MW-drawer-open-v3", "C2F/MW-button-press-v3", "C2F/MW-door-open-v3", "C2F/MW-pick-place-v3")
QUALITIES = ("noisy", "mixed", "replay")
ALGOS = ("arsq", "cqn", "sac", "bc")  # bc: plain BC on the same episodes, the control RL has to beat
# the budget of the grid quoted in the README (one session on a 2-core CPU): see ``--help``
DEFAULTS = dict(demos=50, pretrain=750, steps=500, eval_every=250, eval_episodes=20, seeds=[0, 1])


def run_folder(args: argparse.Namespace, quality: str) -> Path:
    """``<runs>/ds_<quality>``, with ``_dense`` and ``_<bc-data>`` for a protocol other than the default."""
    tags = [*(["dense"] if args.reward == "dense" else []), *([args.bc_data] if args.bc_data else [])]
    return Path(args.runs) / "_".join([f"ds_{quality}", *tags])


def runner_argv(args: argparse.Namespace, quality: str) -> list[str]:
    """The ``python -m sb3_c2f.benchmark`` command line of one quality."""
    return [
        "--tasks", *args.tasks,
        "--algos", *args.algos,
        "--dataset", quality,
        "--demos", str(args.demos),
        "--pretrain", str(args.pretrain),
        "--steps", str(args.steps),
        "--eval-every", str(args.eval_every),
        "--eval-episodes", str(args.eval_episodes),
        "--seeds", *map(str, args.seeds),
        "--out", str(run_folder(args, quality)),
        "--reward", args.reward,
        *(["--bc-data", args.bc_data] if args.bc_data else []),
        *(["--conf-dir", args.conf_dir] if args.conf_dir else []),
        "--workers", str(args.workers),
        "--threads", str(args.threads),
        "--no-progress",
    ]  # fmt: skip


def run_quality(args: argparse.Namespace, quality: str) -> int:
    """One quality's grid through the runner, with its snapshot (``--snapshot``/<run folder>): the finished runs
    restored first where this machine's dataset file has the digest they were made on, the snapshot written after
    (the grids span sessions, and a new machine keeps no ``runs/``)."""
    from sb3_c2f.benchmark import cli

    argv = runner_argv(args, quality)
    folder = run_folder(args, quality)
    dest = Path(args.snapshot) / folder.name if args.snapshot else None
    if dest is not None and dest.exists():
        cli.build_specs(cli.parser().parse_args(argv))  # the dataset file, made again where missing
        print(f"restored {restore_runs(dest, folder)} finished runs from {dest}", flush=True)
    code = benchmark_main(argv)
    if dest is not None:
        save_snapshot(args, quality)
    return code


def save_snapshot(args: argparse.Namespace, quality: str) -> int:
    """Write one quality's snapshot (``--snapshot``/<run folder>) of the runs finished in its run folder."""
    from sb3_c2f.benchmark import cli

    folder = run_folder(args, quality)
    dest = Path(args.snapshot) / folder.name
    kept = snapshot(folder, dest, cli.build_specs(cli.parser().parse_args(runner_argv(args, quality))))
    print(f"snapshot: {kept} finished runs -> {dest}", flush=True)
    return kept


def dataset_success(out: Path, task: str, quality: str, episodes: int, reward: str = "sparse") -> float | None:
    """Success rate of the dataset file the runner trained on (``None`` if it is not there)."""
    path = dataset_path(out, task, quality, episodes, reward)
    return float(np.mean([episode_success(ep) for ep in load_episodes(path)])) if path.exists() else None


def run_rows(runs: list[report.RunData], quality: str) -> list[dict[str, Any]]:
    """One row per run: offline success (the evaluation at step 0) and final success (finished runs)."""
    rows = []
    for r in runs:
        at_zero = np.flatnonzero(r.timesteps == 0)
        rows.append(
            {
                "task": r.task,
                "quality": quality,
                "algo": r.algo,
                "seed": r.seed,
                "offline": float(r.success[at_zero[0]]) if len(at_zero) else None,
                "final": r.final_success if r.finished else None,
                "timesteps": r.timesteps.tolist(),
                "success": r.success.tolist(),
                "run_minutes": round(float(r.elapsed_seconds[-1]) / 60, 1),
            }
        )
    return rows


def _values(rows: list[dict[str, Any]], algo: str, phase: str) -> dict[tuple[str, int], float]:
    return {(r["task"], r["seed"]): r[phase] for r in rows if r["algo"] == algo and r[phase] is not None}


def compare(rows: list[dict[str, Any]], algos: list[str], phase: str, ratio_floor: float = 0.1) -> dict[str, Any]:
    """Mean success per algorithm over the (task, seed) pairs every algorithm finished, and ARSQ - CQN.

    ``arsq_minus_cqn`` is the paired difference with a Student-t 95% interval; ``arsq_over_cqn`` the
    ratio of the means (the paper's "1.62x CQN" is such a ratio), None where CQN's mean is below ``ratio_floor``
    (in the rows' units; 0.1: 10% success) or ARSQ's below 0 (:func:`_shared.ratio_of_means`).
    """
    values = {a: _values(rows, a, phase) for a in algos}
    keys = sorted(set.intersection(*(set(v) for v in values.values())))
    if not keys:
        return {"pairs": 0, "mean": dict.fromkeys(algos)}
    means = {a: float(np.mean([values[a][k] for k in keys])) for a in algos}
    out: dict[str, Any] = {"pairs": len(keys), "mean": means}
    if {"arsq", "cqn"} <= set(algos):
        diff = [values["arsq"][k] - values["cqn"][k] for k in keys]
        mean, low, high = report.mean_ci(diff)
        out["arsq_minus_cqn"] = {"mean": mean, "ci95": [low, high]}
        out["arsq_over_cqn"] = ratio_of_means(means["arsq"], means["cqn"], ratio_floor)
    return out


def check_setting(run: report.RunData, args: argparse.Namespace, quality: str) -> None:
    """Refuse to summarise a run folder made with another budget than the one the summary states."""
    expected = {k: getattr(args, k) for k in ("steps", "eval_every", "eval_episodes", "pretrain")}
    expected["demos"] = dataset_path(run_folder(args, quality), run.task, quality, args.demos, args.reward).name
    if args.bc_data:
        expected["bc_data"] = args.bc_data
    settings = read_json(run.run_dir / "run.json")["settings"]
    diff = {k: (settings.get(k), v) for k, v in expected.items() if settings.get(k) != v}
    # The run's config entry as used (config.yml) against the one asked for (--conf-dir, else the packaged).
    used = yaml.safe_load((run.run_dir / env_dir_name(run.task) / "config.yml").read_text())
    asked = load_hyperparams(run.algo, run.task, args.conf_dir)
    diff |= {k: (used.get(k), v) for k, v in asked.items() if k != "n_timesteps" and used.get(k) != v}
    if diff:
        changes = ", ".join(f"{k}: {a!r} there, {b!r} asked" for k, (a, b) in diff.items())
        raise ValueError(
            f"{run.run_dir} was made with another setting ({changes}): pass that setting, or another --runs"
        )


def conf_dir_name(conf_dir: str) -> str:
    """``conf_dir`` relative to the repository when it is inside it (the summary names no machine's paths)."""
    path = Path(conf_dir).resolve()
    root = Path(__file__).resolve().parent.parent
    return str(path.relative_to(root)) if path.is_relative_to(root) else str(conf_dir)


def summarise(args: argparse.Namespace) -> dict[str, Any]:
    rows: list[dict[str, Any]] = []
    datasets: dict[str, dict[str, float | None]] = {}
    for quality in args.qualities:
        out = run_folder(args, quality)
        runs = [
            r for r in report.collect(out) if r.task in args.tasks and r.algo in args.algos and r.seed in args.seeds
        ]
        for run in runs:
            check_setting(run, args, quality)
        rows += run_rows(runs, quality)
        datasets[quality] = {t: dataset_success(out, t, quality, args.demos, args.reward) for t in args.tasks}
    aggregate = {
        q: {phase: compare([r for r in rows if r["quality"] == q], args.algos, phase) for phase in ("offline", "final")}
        for q in args.qualities
    }
    per_algo = {a: [r["run_minutes"] for r in rows if r["algo"] == a] for a in args.algos}
    minutes = {a: float(np.mean(m)) for a, m in per_algo.items() if m}
    setting = {k: getattr(args, k) for k in ("tasks", "qualities", "algos", "reward", "bc_data", *DEFAULTS)}
    setting["conf_dir"] = None if args.conf_dir is None else conf_dir_name(args.conf_dir)
    return {"setting": setting, "datasets": datasets, "aggregate": aggregate, "run_minutes": minutes, "runs": rows}


def _pct(x: float | None) -> str:
    return "-" if x is None else f"{100 * x:.0f}%"


def markdown(summary: dict[str, Any], command: str) -> str:
    s = summary["setting"]
    algos = s["algos"]
    lines = [
        "# Suboptimal data: ARSQ vs CQN (and SAC, BC) on the graded datasets",
        "",
        f"Command: `{command}`. {s['demos']} episodes per dataset (`c2f_envs.dataset_episodes`, reset seeds "
        f"0-{s['demos'] - 1}), {s['pretrain']:,} offline updates, then {s['steps']:,} online env steps; success of the "
        f"deterministic policy on {s['eval_episodes']} held-out episodes, seeds {', '.join(map(str, s['seeds']))}. "
        "*offline*: the evaluation after pretraining (step 0); *final*: the last evaluation. "
        f"{s.get('reward', 'sparse').capitalize()} rewards; BC data: "
        f"{'every episode' if s.get('bc_data') == 'all' else s.get('bc_data') or 'each algorithm default'}. "
        "State observations, "
        + (f"the configs of `{s['conf_dir']}`" if s.get("conf_dir") else "the packaged zoo configs (faithful defaults)")
        + ". Per-seed values in brackets. Minutes per run (mean): "
        + ", ".join(f"{a} {m:.1f}" for a, m in summary["run_minutes"].items())
        + ".",
        "",
        "## Mean over tasks and seeds",
        "",
        "| quality | phase | pairs | " + " | ".join(algos) + " | ARSQ - CQN [95% CI] | ARSQ / CQN |",
        "|---|---|---|" + "---|" * len(algos) + "---|---|",
    ]
    for q, phases in summary["aggregate"].items():
        for phase, agg in phases.items():
            diff = agg.get("arsq_minus_cqn")
            diff_text = "-" if diff is None else (
                f"{signed(100 * diff['mean'])} pp [{signed(100 * diff['ci95'][0])}, {signed(100 * diff['ci95'][1])}]"
                if np.isfinite(diff["ci95"][0]) else f"{signed(100 * diff['mean'])} pp"
            )  # fmt: skip
            ratio = agg.get("arsq_over_cqn")
            lines.append(
                f"| {q} | {phase} | {agg['pairs']} | " + " | ".join(_pct(agg["mean"][a]) for a in algos)
                + f" | {diff_text} | {'-' if ratio is None else f'{ratio:.2f}x'} |"
            )  # fmt: skip
    lines += ["", "## Per task", "", "| quality | task | data success | "
              + " | ".join(f"{a} offline | {a} final" for a in algos) + " |",
              "|---|---|---|" + "---|---|" * len(algos)]  # fmt: skip
    for q in s["qualities"]:
        for task in s["tasks"]:
            cells = []
            for a in algos:
                mine = sorted((r for r in summary["runs"] if (r["quality"], r["task"], r["algo"]) == (q, task, a)),
                              key=lambda r: r["seed"])  # fmt: skip
                for phase in ("offline", "final"):
                    vals = [r[phase] for r in mine if r[phase] is not None]
                    cells.append(f"{_pct(float(np.mean(vals)))} ({', '.join(_pct(v) for v in vals)})" if vals else "-")
            lines.append(f"| {q} | {task} | {_pct(summary['datasets'][q].get(task))} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tasks", nargs="+", default=list(TASKS))
    parser.add_argument("--qualities", nargs="+", default=list(QUALITIES), choices=QUALITIES)
    parser.add_argument("--algos", nargs="+", default=list(ALGOS))
    parser.add_argument("--demos", type=int, default=DEFAULTS["demos"], help="episodes per dataset")
    parser.add_argument("--pretrain", type=int, default=DEFAULTS["pretrain"], help="offline updates")
    parser.add_argument("--steps", type=int, default=DEFAULTS["steps"], help="online env steps")
    parser.add_argument("--eval-every", type=int, default=DEFAULTS["eval_every"])
    parser.add_argument("--eval-episodes", type=int, default=DEFAULTS["eval_episodes"])
    parser.add_argument("--seeds", type=int, nargs="+", default=DEFAULTS["seeds"])
    parser.add_argument("--runs", default="runs", help="folder of the run folders ds_<quality>")
    parser.add_argument("--reward", choices=("sparse", "dense"), default="sparse", help="the tasks' reward")
    parser.add_argument("--bc-data", choices=("successes", "all"), default=None, help="BC data (default: each's)")
    parser.add_argument(
        "--conf-dir",
        default=None,
        help="folder of the <algo>.yml configs (default: the packaged zoo_configs; the dense-reward protocol: "
        "zoo_configs/metaworld_dense)",
    )
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--summary-only", action="store_true", help="only summarise the runs already there")
    parser.add_argument("--out", default="suboptimal_data", help="file stem under benchmarks/results/")
    parser.add_argument(
        "--snapshot",
        default=None,
        help="folder of the grids' committed snapshot, restored before and written after each quality's grid "
        "(default: benchmarks/results/<out>_runs; '' none)",
    )
    parser.add_argument(
        "--snapshot-only",
        action="store_true",
        help="only write the snapshot of each quality's finished runs (a grid stopped mid-way keeps them)",
    )
    args = parser.parse_args(argv)
    if args.snapshot is None:
        args.snapshot = str(RESULTS / f"{args.out}_runs")
    if args.snapshot_only:
        for quality in args.qualities:
            if run_folder(args, quality).exists() and args.snapshot:
                save_snapshot(args, quality)
        return 0
    if not args.summary_only:
        for quality in args.qualities:
            if run_quality(args, quality) != 0:
                return 1
    summary = summarise(args)
    given = sys.argv[1:] if argv is None else argv  # run as a script: its command line
    grid = [a for a in given if a != "--summary-only"]  # the command that makes the runs
    command = " ".join(["python -m benchmarks.suboptimal_data", *grid])
    summary["meta"] = {"command": command, "date": time.strftime("%Y-%m-%d"), "machine": platform.machine(),
                       "python": platform.python_version()}  # fmt: skip
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / f"{args.out}.json").write_text(json.dumps(summary, indent=1) + "\n")
    (RESULTS / f"{args.out}.md").write_text(markdown(summary, command))
    print(markdown(summary, command))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
