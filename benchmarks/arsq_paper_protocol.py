"""ARSQ against CQN and BC under the ARSQ paper's D4RL protocol (issue 24), on D4RL-style datasets made locally.

The protocol, as the paper runs it (Liu et al. 2025, Sec. 5.1 and appendix; the authors' ``d4rl`` configs):

- Data: ``medium``, ``medium-replay`` and ``medium-expert`` of Gymnasium's ``Hopper-v5`` and ``HalfCheetah-v5``
  (``--walker`` adds ``Walker2d-v5``), made by D4RL's recipe from one SB3 SAC run per task of
  ``--reference-steps`` env steps (:mod:`c2f_envs.datasets.locomotion`, trained first where missing, resumable;
  D4RL itself cannot be downloaded here). A dataset with a committed action file (``--actions``,
  ``benchmarks/data/locomotion/<dataset>.npz``, written by ``--save-actions``) is made from it instead: the same
  episodes on every kind of CPU, where a SAC run is not the same (docs/datasets.md). Every episode is BC data
  (``--bc-data all``: the authors' ``demo_ratio: 100``), the rewards are Gymnasium's dense ones.
- Methods: ``arsq``, ``cqn`` and ``bc`` with the per-dataset settings of ``zoo_configs/d4rl/<dataset>/`` (bins,
  BC weights, temperature, Bellman weight 1.0, CQN with 1-step returns; BC trained offline only).
- Online: the dataset in the demo store from the first step, then ``--steps`` env steps (the paper: 500k; it
  reports convergence after 25k-50k), evaluated every ``--eval-every`` steps on ``--eval-episodes`` held-out
  episodes (checkpointed every ``--checkpoint-every``); the score is D4RL's normalised score (100 = the SAC run's
  best checkpoint, 0 = random actions).
- The bottom-30% study (the paper's Fig. 5): ``--bottom30 <dataset>`` adds a grid whose BC data are the dataset's
  bottom 30% of episodes by return (``minari:<id>?select=bottom30``), run after its task's other grids.
- Budget (a CPU one, decided in issue 24; ``docs/datasets.md``): 10,000 env steps per run, the paper's batch and
  networks. Order: every dataset is made first, then every run goes into one pool of ``--workers`` lanes in seed
  tiers (seed 0 of every grid first, then seed 1), so that a grid stopped early has one seed of everything; each
  grid's reports are written at the end over all its finished runs.

Usage (from the repository root; every step resumes)::

    python benchmarks/arsq_paper_protocol.py --list             # the grids, their state and the lane-hours left
    python benchmarks/arsq_paper_protocol.py                    # SAC runs, datasets, grids, summary
    python benchmarks/arsq_paper_protocol.py --summary-only
    python benchmarks/arsq_paper_protocol.py --data-only --workers 1   # SAC runs and datasets only, one lane
    python benchmarks/arsq_paper_protocol.py --estimate 20             # ms per update, the grids' lane-hours
    python benchmarks/arsq_paper_protocol.py --describe                # results/locomotion_datasets.{json,md}
    python benchmarks/arsq_paper_protocol.py --save-actions            # datasets made here -> their action files

Each dataset's grid is the benchmark runner's (``<runs>/<dataset>/``: run folders, ``results.md``, figures); the
summary goes to ``benchmarks/results/arsq_paper_protocol.{json,md}``. Run the grids from a git worktree pinned at
one commit (each ``run.json`` records it). The grids take several sessions, which may run on different machines:
``--snapshot`` (``benchmarks/results/arsq_protocol/<grid>/``, committed) keeps each grid's reports, the digest of
its data file (``runs/demos.json``) and its finished runs' small files. On a fresh machine the command makes the
datasets again (from their action files), then restores every finished run whose data has the recorded digest and
runs the rest; a run whose data differs is not restored, and says so (it runs again on this machine's data).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from pathlib import Path
from typing import Any

os.environ.setdefault("MUJOCO_GL", "egl")

from _shared import (  # noqa: E402
    RESULTS,
    add_numbers,
    lane_hours,
    machine,
    restore_runs,
    run_meta,
    snapshot,
    write_json,
    write_text,
)
from suboptimal_data import compare  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
TASKS = {"hopper": "Hopper-v5", "halfcheetah": "HalfCheetah-v5", "walker2d": "Walker2d-v5"}
QUALITIES = ("medium", "medium-replay", "medium-expert")
ALGOS = ("arsq", "cqn", "bc")
#: The paper's headline ratios of ARSQ's score to CQN's (abstract and Sec. 5.1, Fig. 4 and 5).
PAPER_RATIOS = {"all": 1.62, "bottom30": 2.0}
#: A ratio of normalised scores is given only where CQN's mean is at least this far above the random policy's 0
#: (a tenth of the way to the expert's 100) and ARSQ's not below 0: near 0 a ratio is noise over noise (CQN's 0.6
#: on hopper-medium-replay seed 0 made ARSQ's 12.3 a "20.9x"). The difference and its interval are always given.
RATIO_FLOOR = 10.0
#: ``reference_steps``: the SAC run that makes each task's datasets (trained first where missing; 0: never train).
#: ``checkpoint_every``: a HalfCheetah CQN run takes about 1 s per env step on one CPU thread; a run stopped between
#: checkpoints redoes at most this many.
DEFAULTS = dict(
    steps=10_000,
    eval_every=2_000,
    eval_episodes=10,
    checkpoint_every=500,
    dataset_steps=100_000,
    reference_steps=300_000,
)


def datasets(walker: bool) -> list[str]:
    """The datasets of the grid, e.g. ``hopper-medium-replay``."""
    tasks = [t for t in TASKS if walker or t != "walker2d"]
    return [f"{t}-{q}" for t in tasks for q in QUALITIES]


def task_of(dataset: str) -> str:
    return TASKS[dataset.split("-", 1)[0]]


def quality_of(dataset: str) -> str:
    return dataset.split("-", 1)[1]


def dataset_id(dataset: str) -> str:
    """The Minari id the grid trains on: ``c2f/<task>/<quality>-v0`` (:func:`c2f_envs.make_dataset`'s default)."""
    from c2f_envs.datasets import default_dataset_id

    return default_dataset_id(task_of(dataset), quality_of(dataset))


def ensure_dataset(dataset: str, args: argparse.Namespace) -> str:
    """Make the dataset from the task's SAC run unless it exists; returns its Minari id."""
    import minari

    from c2f_envs import make_dataset

    ds_id = dataset_id(dataset)
    if ds_id in minari.list_local_datasets():
        return ds_id
    actions = actions_file(dataset, args)
    if actions.exists():  # the committed actions: the same dataset on every machine, no SAC run needed
        from c2f_envs.datasets.locomotion import dataset_from_actions

        print(f"dataset: {ds_id} from {actions} ...", flush=True)
        dataset_from_actions(actions, ds_id)
        return ds_id
    reference = Path(args.references) / task_of(dataset)
    if args.reference_steps:  # the task's SAC run, trained or resumed up to the budget (a no-op once there)
        import torch as th

        from c2f_envs.datasets.locomotion import train_reference

        th.set_num_threads(args.workers * args.threads)  # the grid's lanes, before the grid uses them
        print(f"SAC reference: {task_of(dataset)} up to {args.reference_steps:,} steps in {reference} ...", flush=True)
        train_reference(task_of(dataset), args.reference_steps, reference, verbose=True)
    elif not (reference / "progress.json").exists():
        raise SystemExit(
            f"{dataset}: no SAC reference run in {reference}; train it first (--reference-steps 300000, or "
            f"python -m c2f_envs.datasets.locomotion --env {task_of(dataset)} --steps 300000)"
        )
    print(f"dataset: {ds_id} from {reference} ...", flush=True)
    make_dataset(task_of(dataset), quality_of(dataset), n_steps=args.dataset_steps, reference=reference)
    return ds_id


def actions_file(dataset: str, args: argparse.Namespace) -> Path:
    """The committed action file of a dataset (:func:`c2f_envs.datasets.locomotion.save_actions`)."""
    return Path(args.actions) / f"{dataset}.npz"


def save_actions(args: argparse.Namespace) -> list[Path]:
    """Write the action file of every dataset of the grids that is made here (replayed once to check it)."""
    import minari

    from c2f_envs.datasets.locomotion import save_actions as save

    local = set(minari.list_local_datasets())
    written = []
    for dataset in sorted({d for _, d, _ in grids(args)}):
        if dataset_id(dataset) in local:
            written.append(save(dataset_id(dataset), actions_file(dataset, args)))
            print(f"{dataset_id(dataset)} -> {written[-1]} ({written[-1].stat().st_size / 1e6:.1f} MB)", flush=True)
    return written


def grids(args: argparse.Namespace) -> list[tuple[str, str, str]]:
    """``(name, dataset, source)`` of every grid: one per dataset, plus the bottom-30% grid if asked."""
    out = [(d, d, f"minari:{dataset_id(d)}") for d in (args.datasets or datasets(args.walker))]
    if args.bottom30:
        task = task_of(args.bottom30)
        after = max((i for i, (_, d, _) in enumerate(out) if task_of(d) == task), default=len(out) - 1)
        extra = (f"{args.bottom30}-bottom30", args.bottom30, f"minari:{dataset_id(args.bottom30)}?select=bottom30")
        out.insert(after + 1, extra)  # beside its task's grids: the cheap Hopper runs come first
    return out


def grid_state(folder: Path) -> str:
    """How far a grid's runs got: the finished ones, and the env steps of the others (their last progress record;
    ``started``, not ``running``: a run whose process ended with the session says ``running`` too)."""
    from sb3_c2f.benchmark.runner import read_json

    finished, started = [], []
    for path in sorted(folder.glob("*/*/run.json")):
        run, info = path.parent, read_json(path)
        status, label = info.get("status"), f"{run.parent.name} seed {info['settings']['seed']}"
        if status == "finished":
            finished.append(label)
        else:
            steps = (read_json(run / "progress.json") or {}).get("timesteps", 0)
            started.append(f"{label} at {steps:,} steps" + (" (failed)" if status == "failed" else ""))
    return f"finished: {', '.join(finished) or 'none'}; started: {', '.join(started) or 'none'}"


def runs_left(args: argparse.Namespace) -> tuple[int, float, list[str]]:
    """The grids' runs not finished, the lane-hours they should take (:func:`_shared.lane_hours`: each at the mean
    ``elapsed_seconds`` of its algorithm's finished runs on its environment, else on any; an unfinished run counts
    whole) and the algorithms with no finished run (priced at 0). Read from the runs' folders alone, so that
    ``--list`` never makes a dataset."""
    from sb3_c2f.benchmark.runner import read_json

    finished: dict[tuple[str, str], list[float]] = {}
    left: list[tuple[str, str]] = []
    for name, dataset, _ in grids(args):
        task, done = task_of(dataset), set()
        for path in (Path(args.runs) / name).glob("*/*/run.json"):  # <grid>/<algo>/<run>/run.json
            info, algo = read_json(path) or {}, path.parent.parent.name
            if info.get("status") == "finished":
                finished.setdefault((algo, task), []).append(float(info["elapsed_seconds"]))
                done.add((algo, info["settings"]["seed"]))
        left += [(algo, task) for algo in args.algos for seed in args.seeds if (algo, seed) not in done]
    unknown = sorted({algo for algo, _ in left} - {algo for algo, _ in finished})
    return len(left), lane_hours(finished, left), unknown


def runner_argv(
    args: argparse.Namespace, name: str, dataset: str, source: str, seeds: list[int] | None = None
) -> list[str]:
    """The ``python -m sb3_c2f.benchmark`` command line of one grid (``seeds``: only these of ``--seeds``)."""
    return [
        "--tasks", task_of(dataset),
        "--algos", *args.algos,
        "--dataset", source,
        "--bc-data", "all",
        "--conf-dir", str(Path(args.conf_root) / dataset),
        "--steps", str(args.steps),
        "--eval-every", str(args.eval_every),
        "--eval-episodes", str(args.eval_episodes),
        "--checkpoint-every", str(args.checkpoint_every),
        "--seeds", *map(str, args.seeds if seeds is None else seeds),
        "--out", str(Path(args.runs) / name),
        "--workers", str(args.workers),
        "--threads", str(args.threads),
        "--no-progress",
    ]  # fmt: skip


def run_tiers(args: argparse.Namespace) -> None:
    """Every grid's runs in one pool of ``--workers`` lanes, submitted in seed tiers (seed 0 of every grid, then
    seed 1): a lane never waits for another grid's long run or for the end of a tier; then each grid's reports
    over all its finished runs."""
    from sb3_c2f.benchmark import cli

    argvs = [runner_argv(args, *grid, [seed]) for seed in args.seeds for grid in grids(args)]
    specs = [spec for argv in argvs for spec in cli.build_specs(cli.parser().parse_args(argv))]  # writes the data
    dest = Path(args.snapshot) if args.snapshot else None
    if dest is not None and dest.exists():  # runs finished elsewhere, where this machine's data is the same
        restored = sum(restore_runs(dest / name, Path(args.runs) / name) for name, _, _ in grids(args))
        print(f"restored {restored} finished runs from {dest}", flush=True)
    if cli.run_grid(specs, cli.parser().parse_args(argvs[0]), Path(args.runs), reports=False):
        print("some runs failed (their run.json and error.txt say why)", file=sys.stderr)
    for name, _, _ in grids(args):
        if list((Path(args.runs) / name).glob("*/*/run.json")):
            cli.main(["--report-only", "--out", str(Path(args.runs) / name)])
    if dest is not None:
        save_snapshot(args, specs)


def save_snapshot(args: argparse.Namespace, specs: list[Any]) -> int:
    """Each grid's reports, data digests and finished runs' small files in ``--snapshot``/<grid> (the datasets
    themselves stay out: a fresh machine makes them again from their action files, and restores only the runs whose data
    has the recorded digest), and the summary of those runs in ``--snapshot``; returns the number of finished runs
    kept."""
    kept = 0
    for name, _, _ in grids(args):
        grid = [spec for spec in specs if Path(spec.out).name == name]
        if (Path(args.runs) / name).exists():
            kept += snapshot(Path(args.runs) / name, Path(args.snapshot) / name, grid)
    write_summary(args, Path(args.snapshot))  # the state of the grids the snapshot holds, partial or not
    print(f"snapshot: {kept} finished runs -> {args.snapshot}", flush=True)
    return kept


def summarise(args: argparse.Namespace) -> dict[str, Any]:
    """Final normalised scores per grid and algorithm (finished runs), ARSQ - CQN, ARSQ / CQN (where CQN's mean is
    at least :data:`RATIO_FLOOR` and ARSQ's not below 0: else None) and the steps of the SAC run behind each task's
    datasets."""
    import minari

    from sb3_c2f.benchmark import report

    summary: dict[str, Any] = {"grids": {}, "paper_ratios": PAPER_RATIOS}
    pooled: dict[str, list[dict[str, Any]]] = {"all": [], "bottom30": []}
    for name, _, source in grids(args):
        runs = [r for r in report.collect(Path(args.runs) / name) if r.finished and r.algo in args.algos]
        rows = [
            {"task": name, "algo": r.algo, "seed": r.seed, "final": 100 * r.final_score,
             "curve": (100 * r.score).round(2).tolist(), "timesteps": r.timesteps.tolist(),
             "run_minutes": round(float(r.elapsed_seconds[-1]) / 60, 1)}
            for r in runs
        ]  # fmt: skip
        summary["grids"][name] = {
            "dataset": source,
            "rows": rows,
            **compare(rows, list(args.algos), "final", RATIO_FLOOR),
        }
        pooled["bottom30" if name.endswith("-bottom30") else "all"].extend(rows)
    summary["pooled"] = {k: compare(v, list(args.algos), "final", RATIO_FLOOR) for k, v in pooled.items() if v}
    # The datasets' metadata record their SAC run's length: on a fresh machine (datasets made from the committed
    # action files) the SAC run itself is absent.
    summary["sac_steps"] = {}
    local = set(minari.list_local_datasets())
    for _, dataset, _ in grids(args):
        if task_of(dataset) not in summary["sac_steps"] and dataset_id(dataset) in local:
            run = recorded_run(dataset_id(dataset), Path(args.results), task_of(dataset))
            summary["sac_steps"][task_of(dataset)] = int(run["steps"])
    return summary


def estimate(args: argparse.Namespace, n_updates: int) -> dict[str, Any]:
    """Seconds per gradient update of each RL algorithm at each dataset's config (the median of three timings of
    ``n_updates`` updates on random-action episodes as BC data) and the lane-hours of the grids at ``--steps``:
    the configs update once per env step, so a run costs about ``steps`` updates (evaluations not counted)."""
    import time

    import gymnasium as gym
    import numpy as np
    import torch as th

    from c2f_envs.datasets.locomotion import locomotion_episodes
    from sb3_c2f.benchmark import algos

    th.set_num_threads(args.threads)
    per_update: dict[str, dict[str, float]] = {}
    for dataset in sorted({d for _, d, _ in grids(args)}):
        task = task_of(dataset)
        demos = locomotion_episodes(task, "random", 2_000, reference=None)  # type: ignore[arg-type]
        per_update[dataset] = {}
        for algo in (a for a in args.algos if a != "bc"):
            env = gym.make(task)
            hyperparams = algos.load_hyperparams(algo, task, Path(args.conf_root) / dataset)
            model = algos.build_model(algo, env, hyperparams, demos, seed=0, budget=2_000, bc_data="all")
            algos.pretrain(model, 5)  # warm-up: allocations, the first optimizer step
            times = []
            for _ in range(3):
                start = time.perf_counter()
                algos.pretrain(model, n_updates)
                times.append((time.perf_counter() - start) / n_updates)
            per_update[dataset][algo] = float(np.median(times))
            env.close()
            print(f"{dataset} {algo}: {1000 * per_update[dataset][algo]:.0f} ms per update", flush=True)
    lane_hours = {
        name: sum(per_update[dataset].values()) * args.steps * len(args.seeds) / 3600
        for name, dataset, _ in grids(args)
    }
    return {
        "seconds_per_update": per_update,
        "lane_hours_at_steps": lane_hours,
        "total_lane_hours": sum(lane_hours.values()),
    }


def describe(args: argparse.Namespace) -> dict[str, Any]:
    """What each dataset of the grids made so far holds (episodes, transitions, returns, D4RL's normalised score on
    its stored references) and the SAC run it came from (random return, medium and expert checkpoints)."""
    import minari

    from c2f_envs.datasets import GradedDataset, episode_return, locomotion
    from sb3_c2f.benchmark import algos
    from sb3_c2f.common.demos import load_minari

    local = set(minari.list_local_datasets())
    out: dict[str, Any] = {"datasets": {}, "reference_runs": {}}
    for dataset in sorted({d for _, d, _ in grids(args)}):
        ds_id = dataset_id(dataset)
        if ds_id not in local:
            continue
        refs = locomotion.dataset_references(ds_id)
        ds = GradedDataset(ds_id, None, task_of(dataset), quality_of(dataset), load_minari(ds_id), refs)
        task, conf = task_of(dataset), Path(args.conf_root) / dataset
        returns = [episode_return(ep) for ep in ds.episodes]
        out["datasets"][dataset] = {
            "id": ds_id, "episodes": len(ds.episodes),
            "transitions": int(sum(len(ep["actions"]) for ep in ds.episodes)), "return_mean": ds.mean_return,
            "return_min": min(returns), "return_max": max(returns),
            "references": list(refs), "normalised_score": ds.normalized_score,
            "cqn_support": support_coverage(ds.episodes, algos.load_hyperparams("cqn", task, conf)),
        }  # fmt: skip
        folder = Path(args.references) / task_of(dataset)
        if task_of(dataset) in out["reference_runs"]:
            continue
        if (folder / "progress.json").exists():
            run = locomotion.ReferenceRun.read(folder)
            out["reference_runs"][task_of(dataset)] = {
                "steps": run.steps, "random_return": run.random_return, "expert_step": run.expert_step,
                "expert_return": run.expert_return, "medium_step": run.medium_step,
                "evaluations": [list(e) for e in run.evaluations],
            }  # fmt: skip
        else:  # made from its action file: the run as the dataset records it, its evaluations from the last record
            out["reference_runs"][task_of(dataset)] = recorded_run(ds_id, Path(args.results), task_of(dataset))
    return out


def support_coverage(episodes: list[Any], cqn: dict[str, Any]) -> dict[str, Any]:
    """The episodes' discounted returns-to-go (at CQN's discount) against its config's C51 support: their range and
    the share of steps outside it, whose targets the C51 projection clips (the authors' [0, 4000] has no room for
    the negative returns of a HalfCheetah that runs backwards)."""
    from sb3_c2f.common import distributional

    gamma, v_min, v_max = float(cqn.get("gamma", 0.99)), float(cqn["v_min"]), float(cqn["v_max"])
    low, high, outside = distributional.support_coverage(episodes, gamma, v_min, v_max)
    return {
        "gamma": gamma, "support": [v_min, v_max], "return_to_go_min": low, "return_to_go_max": high,
        "share_outside": outside,
    }  # fmt: skip


def recorded_run(ds_id: str, results: Path, task: str) -> dict[str, Any]:
    """A dataset's SAC run as its metadata records it (steps, references, medium and expert checkpoints), with the
    evaluations of ``locomotion_datasets.json`` where that file describes the same run (else None)."""
    import json

    import minari

    metadata = minari.load_dataset(ds_id).storage.metadata
    info = json.loads(metadata["c2f_dataset"])
    run = {
        "steps": info["sac_steps"], "random_return": float(metadata["ref_min_score"]),
        "expert_step": info["expert_step"], "expert_return": float(metadata["ref_max_score"]),
        "medium_step": info["medium_step"], "evaluations": None,
    }  # fmt: skip
    path = results / "locomotion_datasets.json"
    before = json.loads(path.read_text()).get("reference_runs", {}).get(task) if path.exists() else None
    if before and all(before.get(k) == v for k, v in run.items() if k != "evaluations"):
        run["evaluations"] = before.get("evaluations")
    return run


def describe_markdown(record: dict[str, Any]) -> str:
    lines = [
        "# The locomotion datasets made so far (issue 24)",
        "",
        f"`{record['meta']['command']}` at {record['meta']['commit'][:7]}.",
        "",
        "Discounted returns: each step's return-to-go at CQN's discount, against its config's C51 support (targets "
        "outside it are clipped).",
        "",
        "| dataset | episodes | transitions | mean return (min, max) | normalised score | discounted returns "
        "(min, max) | outside CQN's support |",
        "|---|---|---|---|---|---|---|",
    ]
    for d in record["datasets"].values():
        c = d.get("cqn_support")
        coverage = "- | -" if c is None else (
            f"{c['return_to_go_min']:,.0f}, {c['return_to_go_max']:,.0f} | {100 * c['share_outside']:.1f}% of "
            f"[{c['support'][0]:g}, {c['support'][1]:g}]"
        )  # fmt: skip
        lines.append(
            f"| `{d['id']}` | {d['episodes']:,} | {d['transitions']:,} | {d['return_mean']:,.0f} "
            f"({d['return_min']:,.0f}, {d['return_max']:,.0f}) | {d['normalised_score']:.1f} | {coverage} |"
        )
    lines += [
        "",
        "| SAC run | steps | random return | medium checkpoint | expert checkpoint (return) |",
        "|---|---|---|---|---|",
    ]
    for task, r in record["reference_runs"].items():
        lines.append(
            f"| {task} | {r['steps']:,} | {r['random_return']:.1f} | {r['medium_step']:,} | "
            f"{r['expert_step']:,} ({r['expert_return']:,.1f}) |"
        )
    return "\n".join(lines) + "\n"


def _cell(value: float | None) -> str:
    return "-" if value is None or not math.isfinite(value) else f"{round(value, 1) + 0.0:.1f}"  # never -0.0


def curves_markdown(summary: dict[str, Any], algos: list[str]) -> list[str]:
    """The mean learning curve of each grid's algorithms (their finished runs): whether a score was still rising
    when the budget ran out, which a short budget's final scores alone do not say."""
    import numpy as np

    steps = next((r["timesteps"] for g in summary["grids"].values() for r in g["rows"]), None)
    if steps is None:
        return []
    lines = [
        "",
        "Mean score at each evaluation (the algorithm's finished runs; BC is trained before step 0, then fixed):",
        "",
        f"| grid | algo | seeds | {' | '.join(f'{t:,}' for t in steps)} |",
        "|---|---|---|" + "---|" * len(steps),
    ]
    for name, grid in summary["grids"].items():
        for algo in algos:
            curves = [r["curve"] for r in grid["rows"] if r["algo"] == algo and r["timesteps"] == steps]
            if curves:
                mean = np.mean(curves, axis=0)
                lines.append(f"| {name} | {algo} | {len(curves)} | {' | '.join(_cell(float(v)) for v in mean)} |")
    return lines


def markdown(summary: dict[str, Any], meta: dict[str, Any]) -> str:
    args = meta["args"]
    algos = args["algos"]
    sac = summary.get("sac_steps") or {}
    sac_text = ", ".join(f"{task} {steps:,} steps" for task, steps in sac.items()) or "unknown length"
    lines = [
        "# ARSQ under the paper's D4RL protocol (issue 24)",
        "",
        f"`{meta['command']}` at {meta['commit'][:7]} on {meta['machine']}. Budget: "
        f"{args['steps']:,} online env steps per run (the paper: 500k), evaluations every {args['eval_every']:,} "
        f"steps on {args['eval_episodes']} held-out episodes, seeds {args['seeds']}, datasets of "
        f"{args['dataset_steps']:,} transitions made locally by D4RL's recipe from SAC runs ({sac_text}; "
        "medium-replay: the SAC run's buffer up to its medium checkpoint). "
        f"Every episode is BC data; dense rewards; the authors' per-dataset settings (`{args['conf_root']}`). "
        "Score: D4RL's normalised score of the last evaluation (100 = the SAC run's best "
        "checkpoint), mean over the seeds every algorithm finished.",
        "",
    ]
    finished = sum(len(g["rows"]) for g in summary["grids"].values())
    planned = len(summary["grids"]) * len(algos) * len(args["seeds"])
    if finished < planned:
        lines += [f"**Partial: {finished} of {planned} runs finished** (the others have not finished yet).", ""]
    lines += [
        f"| grid | pairs | {' | '.join(algos)} | ARSQ - CQN [95% CI] | ARSQ / CQN |",
        "|---|---|" + "---|" * (len(algos) + 2),
    ]
    for name, grid in [*summary["grids"].items(), *(("pooled: " + k, v) for k, v in summary["pooled"].items())]:
        diff = grid.get("arsq_minus_cqn")
        diff_text = "-" if diff is None else f"{diff['mean']:.1f} [{_cell(diff['ci95'][0])}, {_cell(diff['ci95'][1])}]"
        ratio = grid.get("arsq_over_cqn")
        lines.append(
            f"| {name} | {grid['pairs']} | {' | '.join(_cell(grid['mean'].get(a)) for a in algos)} | {diff_text} | "
            f"{'n/a' if ratio is None else f'{ratio:.2f}x'} |"
        )
    lines += [
        "",
        f"The paper's ratios of ARSQ's score to CQN's: {PAPER_RATIOS['all']}x over the nine datasets, about "
        f"{PAPER_RATIOS['bottom30']}x with the bottom 30% of the data as BC data. A ratio is given only where CQN's "
        f"mean score is at least {RATIO_FLOOR:g} and ARSQ's not below 0 (n/a otherwise: near the random policy's 0 "
        "a ratio is noise over noise); the difference and its interval always.",
        *curves_markdown(summary, algos),
    ]
    return "\n".join(lines) + "\n"


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    add_numbers(p, **DEFAULTS)
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    p.add_argument("--algos", nargs="+", default=list(ALGOS))
    p.add_argument("--walker", action="store_true", help="add Walker2d-v5's three datasets")
    p.add_argument("--datasets", nargs="+", help="only these datasets, e.g. hopper-medium (default: all)")
    p.add_argument(
        "--conf-root", default=str(ROOT / "zoo_configs" / "d4rl"), help="folder of the <dataset>/<algo>.yml configs"
    )
    p.add_argument("--bottom30", default="hopper-medium-replay", help="the dataset of the bottom-30%% grid ('' none)")
    p.add_argument("--runs", default="runs/arsq_protocol", help="the grids' folders")
    p.add_argument("--references", default="runs/locomotion", help="the SAC reference runs (train_reference)")
    p.add_argument(
        "--actions",
        default=str(ROOT / "benchmarks" / "data" / "locomotion"),
        help="the datasets' committed action files (<dataset>.npz): a missing dataset is made from its file first",
    )
    p.add_argument(
        "--save-actions", action="store_true", help="write the action files of the datasets made here, run nothing"
    )
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--results", default=str(RESULTS), help="where arsq_paper_protocol.{json,md} go")
    p.add_argument(
        "--snapshot",
        default=str(RESULTS / "arsq_protocol"),
        help="the grids' committed snapshot: restored into --runs before running, written after ('' none)",
    )
    p.add_argument(
        "--snapshot-only",
        action="store_true",
        help="only write the snapshot of --runs, with the summary of its finished runs (arsq_paper_protocol.*) in it",
    )
    p.add_argument("--list", action="store_true", help="print the grids and their state, run nothing")
    p.add_argument("--summary-only", action="store_true", help="summarise the grids' finished runs only")
    p.add_argument(
        "--estimate",
        type=int,
        default=0,
        metavar="N",
        help="time N updates of each RL algorithm per dataset config, print the grids' lane-hours, run nothing",
    )
    p.add_argument(
        "--describe", action="store_true", help="write locomotion_datasets.{json,md} of the datasets made so far only"
    )
    p.add_argument(
        "--data-only", action="store_true", help="train the SAC runs and make the datasets, run no grid (one lane)"
    )
    return p


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    for name in [*(args.datasets or []), *([args.bottom30] if args.bottom30 else [])]:
        if name not in datasets(True):
            raise SystemExit(f"{name}: not a dataset of the protocol; choose from {', '.join(datasets(True))}")
    if args.list:
        for name, _, source in grids(args):
            print(f"{name}: {source}, {len(args.algos) * len(args.seeds)} runs, {grid_state(Path(args.runs) / name)}")
        n_left, hours, unknown = runs_left(args)
        print(f"left: {n_left} runs, about {hours:.1f} lane-hours at the finished runs' wall-clock "
              f"({hours / args.workers:.1f} h on {args.workers} lanes)"
              + (f" (no finished run yet, counted as 0: {', '.join(unknown)})" if unknown else ""))  # fmt: skip
        return 0
    if args.estimate:
        cost = estimate(args, args.estimate)
        write_json(Path(args.results) / "arsq_protocol_cost.json", {"meta": run_meta(args, machine=machine()), **cost})
        for name, hours in cost["lane_hours_at_steps"].items():
            print(f"{name}: {hours:.1f} lane-hours at {args.steps:,} steps x {len(args.seeds)} seeds")
        print(f"all grids: {cost['total_lane_hours']:.1f} lane-hours ({args.workers} lanes: "
              f"{cost['total_lane_hours'] / args.workers:.1f} h)")  # fmt: skip
        return 0
    if args.save_actions:
        save_actions(args)
        return 0
    if args.snapshot_only:
        from sb3_c2f.benchmark import cli

        argvs = [runner_argv(args, *grid) for grid in grids(args) if (Path(args.runs) / grid[0] / "demos").exists()]
        save_snapshot(args, [spec for argv in argvs for spec in cli.build_specs(cli.parser().parse_args(argv))])
        return 0
    if not (args.summary_only or args.describe):
        for _, dataset, _ in grids(args):
            ensure_dataset(dataset, args)
        if not args.data_only:
            run_tiers(args)
    if args.data_only or args.describe:
        record = {"meta": run_meta(args, machine=machine()), **describe(args)}
        write_json(Path(args.results) / "locomotion_datasets.json", record)
        write_text(Path(args.results) / "locomotion_datasets.md", describe_markdown(record))
        print(describe_markdown(record))
        return 0
    print(write_summary(args, Path(args.results)))
    return 0


def write_summary(args: argparse.Namespace, folder: Path) -> str:
    """Summarise the grids' finished runs into ``folder``/arsq_paper_protocol.{json,md}; returns the markdown."""
    summary = summarise(args)
    meta = run_meta(args, machine=machine())
    write_json(folder / "arsq_paper_protocol.json", {"meta": meta, **summary})
    text = markdown(summary, meta)
    write_text(folder / "arsq_paper_protocol.md", text)
    return text


if __name__ == "__main__":
    sys.exit(main())
