"""How far plain behaviour cloning gets on every task: the ceiling RL has to clear (issue 22).

For each registered Meta-World and robosuite task: the benchmark runner's 10 scripted demos (reset
seeds 0, 1, ...; the same episodes every algorithm of the head-to-head gets), :class:`sb3_c2f.baselines.BC`
built as the head-to-head's runner builds its ``bc`` (``sb3_c2f.benchmark.algos.prepare`` and
``build_model`` on ``zoo_configs/bc.yml``: a 256 x 256 MLP, MSE on the actions, 3,000 Adam steps of 256 rows at
learning rate 1e-3, no env interaction, and the config's data-driven action scaling), then the runner's
evaluation: the deterministic policy on the 25 held-out reset seeds (``sb3_c2f.benchmark.evaluation``), on
the same action-scaled env. Two seeds per task. The head-to-head's tasks are chosen from
this table: tasks where BC stays below 50% leave room for RL to show something.

Usage::

    python benchmarks/bc_ceiling.py                                   # every task, seeds 0 1
    python benchmarks/bc_ceiling.py --tasks C2F/MW-button-press-v3 --seeds 0
    python benchmarks/bc_ceiling.py --summary-only                    # rewrite the .md from the .json

Results go to ``benchmarks/results/bc_ceiling.{json,md}``; finished (task, seed) pairs are skipped,
so a stopped run resumes, and two processes with different ``--tasks`` can fill one file.
"""

from __future__ import annotations

import argparse
import fcntl
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np
import torch as th
from _shared import add_numbers

RESULTS = Path(__file__).parent / "results"
#: Settings that every run of one results file shares.
SETTINGS = ("demos", "updates", "batch_size", "learning_rate", "net_arch", "eval_episodes")
#: How the env and the demos are prepared: as the runner prepares them for ``bc`` (files without it predate that).
ENV_SETTING = "zoo_configs/bc.yml via sb3_c2f.benchmark.algos.prepare (demo action scaling)"


def run_task(task: str, seed: int, args: argparse.Namespace) -> dict[str, Any]:
    from sb3_c2f.benchmark import algos
    from sb3_c2f.benchmark.cli import make_demos
    from sb3_c2f.benchmark.evaluation import evaluate_policy

    start = time.perf_counter()
    demos = make_demos(task, args.demos)
    demo_s = time.perf_counter() - start
    # The grid's bc: its config entry (env kwargs, demo action scaling) with this script's model settings.
    hyperparams, make_env, demos = algos.prepare("bc", task, demos)
    hyperparams = {
        **hyperparams,
        "learning_rate": args.learning_rate,
        "batch_size": args.batch_size,
        "offline_updates": args.updates,
        "policy_kwargs": {"net_arch": args.net_arch},
    }
    model = algos.build_model("bc", make_env(), hyperparams, demos, seed, budget=0)
    algos.pretrain(model, algos.offline_updates(model, 0))
    train_s = time.perf_counter() - start - demo_s
    env = make_env()
    _, lengths, successes = evaluate_policy(model, env, args.eval_episodes)
    env.close()
    return {
        "task": task,
        "seed": seed,
        "success": float(np.mean(successes)),
        "successes": successes.astype(int).tolist(),
        "mean_length": float(np.mean(lengths)),
        "demo_rows": model.n_demo_rows,
        "demo_action_scaling": make_env.scaling is not None,
        "demo_seconds": round(demo_s, 1),
        "train_seconds": round(train_s, 1),
        "eval_seconds": round(time.perf_counter() - start - demo_s - train_s, 1),
    }


def _category(task: str) -> tuple[str, int]:
    """The task's category label and episode limit (``c2f_envs.tasks``); unknown ids form their own category."""
    from c2f_envs.tasks import RS_TASKS, TASKS

    spec = TASKS.get(task) or RS_TASKS.get(task)
    return (spec.category, spec.max_episode_steps) if spec is not None else (task, 0)


def choose_tasks(tasks: dict[str, Any], threshold: float, n_metaworld: int, n_robosuite: int) -> dict[str, list[str]]:
    """The head-to-head's open tasks: the rule, so that nobody picks them by hand.

    A task is open when BC's mean success is below ``threshold``. Each category of ``c2f_envs.tasks``
    (button, lever, faucet, pick-and-place, push, ...) offers its open task with the highest BC success
    (the most room above zero for every method within the grid's budget; ties: the shorter episode
    limit, then the id), and the categories' offers are taken in that order, best first, up to
    ``n_metaworld`` Meta-World and ``n_robosuite`` robosuite tasks: different kinds of task, none solved
    by BC.
    """

    def rank(task: str) -> tuple[float, int, str]:
        return (-tasks[task]["mean_success"], _category(task)[1], task)

    chosen: dict[str, list[str]] = {}
    for suite, prefix, n in (("metaworld", "C2F/MW-", n_metaworld), ("robosuite", "C2F/RS-", n_robosuite)):
        best: dict[str, str] = {}
        for task in sorted(
            (t for t in tasks if t.startswith(prefix) and tasks[t]["mean_success"] < threshold), key=rank
        ):
            best.setdefault(_category(task)[0], task)
        chosen[suite] = sorted(best.values(), key=rank)[:n]
    return chosen


def summarise(
    runs: list[dict[str, Any]], threshold: float, n_metaworld: int = 6, n_robosuite: int = 2
) -> dict[str, Any]:
    """Per task: mean success over seeds; the tasks below ``threshold`` by suite; the chosen open tasks."""
    tasks: dict[str, Any] = {}
    for task in sorted({r["task"] for r in runs}):
        mine = sorted((r for r in runs if r["task"] == task), key=lambda r: r["seed"])
        tasks[task] = {
            "mean_success": float(np.mean([r["success"] for r in mine])),
            "per_seed": [r["success"] for r in mine],
            "seeds": [r["seed"] for r in mine],
        }
    below = [t for t, v in tasks.items() if v["mean_success"] < threshold]
    return {
        "tasks": tasks,
        "threshold": threshold,
        "below_threshold": {
            "metaworld": [t for t in below if t.startswith("C2F/MW-")],
            "robosuite": [t for t in below if t.startswith("C2F/RS-")],
        },
        "chosen": choose_tasks(tasks, threshold, n_metaworld, n_robosuite),
    }


def markdown(data: dict[str, Any]) -> str:
    s = data["summary"]
    a = data["args"]
    lines = [
        "# Plain BC on the scripted demos: the ceiling per task",
        "",
        f"Command: `{data['command']}` (commit {data.get('commit') or 'unknown'}; {data['hardware']['cpu_model']}, "
        f"{data['torch_threads']} torch thread(s)).",
        "",
        f"BC: MLP {a['net_arch']}, MSE on the actions, {a['updates']} Adam steps of {a['batch_size']} rows at "
        f"learning rate {a['learning_rate']}, {a['demos']} scripted demos (the runner's), no env interaction; "
        f"env and demos: {a.get('env', 'the raw env (no demo action scaling)')}; "
        f"success of the deterministic policy on the runner's {a['eval_episodes']} held-out episodes.",
        "",
        "| task | category | mean success | per seed |",
        "| --- | --- | --- | --- |",
    ]
    for task, v in sorted(s["tasks"].items(), key=lambda kv: (kv[1]["mean_success"], kv[0])):
        per_seed = ", ".join(f"{x:.0%}" for x in v["per_seed"])
        lines.append(f"| {task} | {_category(task)[0]} | {v['mean_success']:.0%} | {per_seed} |")
    below = s["below_threshold"]
    minutes = [(r["demo_seconds"] + r["train_seconds"] + r["eval_seconds"]) / 60 for r in data["runs"]]
    lines += [
        "",
        f"Below {s['threshold']:.0%}: {len(below['metaworld'])} Meta-World "
        f"({', '.join(below['metaworld']) or 'none'}) and {len(below['robosuite'])} robosuite "
        f"({', '.join(below['robosuite']) or 'none'}).",
        "",
        f"Chosen for the head-to-head (`choose_tasks`: per category the open task with the highest BC "
        f"success, categories best first): Meta-World {', '.join(s['chosen']['metaworld']) or 'none'}; "
        f"robosuite {', '.join(s['chosen']['robosuite']) or 'none'}.",
        "",
        f"Runs: {len(minutes)}; minutes per run (demos + training + evaluation), mean "
        f"{np.mean(minutes) if minutes else 0:.1f}.",
    ]
    return "\n".join(lines) + "\n"


def write(path: Path, data: dict[str, Any]) -> None:
    from sb3_c2f.common.utils import atomic_write

    atomic_write(path, "json", lambda f: f.write(json.dumps(data, indent=1).encode()))
    md = markdown(data).encode()
    atomic_write(path.with_suffix(".md"), "md", lambda f: f.write(md))


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tasks", nargs="+", default=None, help="default: every c2f_envs.list_tasks()")
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1])
    add_numbers(parser, demos=10, updates=3000, batch_size=256, learning_rate=1e-3)
    parser.add_argument("--net-arch", type=int, nargs="+", default=[256, 256])
    parser.add_argument("--eval-episodes", type=int, default=25)
    parser.add_argument("--threshold", type=float, default=0.5, help="BC success below which a task is 'open'")
    parser.add_argument(
        "--choose",
        type=int,
        nargs=2,
        default=[6, 2],
        metavar=("MW", "RS"),
        help="how many open Meta-World and robosuite tasks to choose for the head-to-head",
    )
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--out", default=str(RESULTS / "bc_ceiling.json"))
    parser.add_argument("--summary-only", action="store_true")
    return parser


def main(argv: list[str] | None = None) -> None:
    import c2f_envs

    parser = build_parser()
    args = parser.parse_args(argv)
    th.set_num_threads(args.threads)
    from sb3_c2f.common.precision import hardware_info
    from sb3_c2f.common.utils import source_commit

    path = Path(args.out)
    path.parent.mkdir(parents=True, exist_ok=True)
    settings: dict[str, Any] = {k: getattr(args, k) for k in SETTINGS}
    settings["env"] = ENV_SETTING
    tasks = args.tasks or c2f_envs.list_tasks()

    def update(result: dict[str, Any] | None) -> dict[str, Any]:
        with open(path.with_suffix(".lock"), "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)
            data = json.loads(path.read_text()) if path.exists() else {"args": settings, "runs": []}
            if data["args"] != settings:
                raise SystemExit(
                    f"{path} holds runs made with {data['args']}, not {settings}: use another --out or move it away"
                )
            if result is not None:
                data["runs"] = [r for r in data["runs"] if (r["task"], r["seed"]) != (result["task"], result["seed"])]
                data["runs"].append(result)
            if result is not None or "command" not in data:  # --summary-only keeps the runs' provenance
                data.update(
                    command="python benchmarks/bc_ceiling.py " + " ".join(sys.argv[1:] if argv is None else argv),
                    commit=source_commit(),
                    hardware=hardware_info(),
                    torch_threads=th.get_num_threads(),
                )
            data["summary"] = summarise(data["runs"], args.threshold, *args.choose)
            write(path, data)
            return data

    done = {(r["task"], r["seed"]) for r in update(None)["runs"]}
    if args.summary_only:
        return
    for task in tasks:
        for seed in args.seeds:
            if (task, seed) in done:
                continue
            result = run_task(task, seed, args)
            print(json.dumps(result), flush=True)
            update(result)
    print(markdown(update(None)))


if __name__ == "__main__":
    main()
