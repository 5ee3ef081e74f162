"""How far each finished run's policy ends from the demonstrations: a diagnostic of the fair head-to-head.

For every finished run of a grid (``--out``, the runner's layout), the final model's deterministic action on
every state of its task's demos (the 10 scripted episodes the run had) is compared with the demo's action, both
in the run's action units (the demo action scaling recorded in its ``config.yml``): the mean squared error per
action dimension, and the share of dimensions within 0.1. A policy that keeps to the demos has a small error;
one that the Q term pulled away has a large one. Beside it, the run's final success.

Why: TD3+BC ends at 0% on every task of the fair grid while BC alone, with the same demos, does not; this
says whether its actor kept to the demos at all.

Usage (the runs' models load with the code that wrote them: run it with that commit's package on the path)::

    PYTHONPATH=/work/wt_grid python benchmarks/demo_distance.py --out /work/runs/h2h_fair \\
        --algos td3bc drqv2plus bc --name h2h_fair_demo_distance
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from _shared import RESULTS, machine, run_meta, write_json


def run_distance(run_dir: Path, algo: str, task: str) -> dict[str, float]:
    """The final model's deterministic actions on its demos' states against the demos' actions."""
    import gymnasium as gym
    import torch as th
    import yaml

    from c2f_episodes.storage import load_episodes
    from sb3_c2f.benchmark.algos import ALGOS
    from sb3_c2f.benchmark.runner import env_dir_name
    from sb3_c2f.common.wrappers import DemoActionScaling

    info = json.loads((run_dir / "run.json").read_text())
    demos = load_episodes(run_dir.parent.parent / "demos" / info["settings"]["demos"])
    config = yaml.safe_load((run_dir / env_dir_name(task) / "config.yml").read_text())
    env: gym.Env = gym.make(task)
    for wrapper in config.get("env_wrapper") or []:
        (bounds,) = wrapper.values()
        env = DemoActionScaling(env, np.asarray(bounds["low"]), np.asarray(bounds["high"]))
    scaled = env.scale_episodes(demos) if isinstance(env, DemoActionScaling) else demos
    obs = np.concatenate([ep["observations"][: len(ep["actions"])] for ep in scaled]).astype(np.float32)
    actions = np.concatenate([ep["actions"] for ep in scaled]).astype(np.float32)
    th.set_num_threads(1)
    model = ALGOS[algo].load().load(run_dir / f"{env_dir_name(task)}.zip", env=env, device="cpu")
    predicted, _ = model.predict(obs, deterministic=True)
    err = (np.asarray(predicted, dtype=np.float32) - actions) ** 2
    env.close()
    return {
        "mse": float(err.mean()),
        "within_0.1": float((np.sqrt(err) <= 0.1).mean()),
        "final_success": float(info["final_success"]),
        "demo_states": len(obs),
    }


def summarise(rows: Sequence[dict[str, Any]]) -> dict[str, dict[str, dict[str, float]]]:
    """Per task and algorithm: the means over seeds."""
    cells: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in rows:
        cells.setdefault((r["task"], r["algo"]), []).append(r)
    out: dict[str, dict[str, dict[str, float]]] = {}
    for (task, algo), runs in sorted(cells.items()):
        out.setdefault(task, {})[algo] = {
            key: float(np.mean([r[key] for r in runs])) for key in ("mse", "within_0.1", "final_success")
        } | {"seeds": len(runs)}
    return out


def markdown(summary: dict[str, dict[str, dict[str, float]]], algos: Sequence[str], meta: dict[str, Any]) -> str:
    lines = [
        "# Distance of each final policy to the demonstrations",
        "",
        "Mean squared error per action dimension between the final model's deterministic action and the demo's, "
        "on every state of the task's 10 demos, in the run's (scaled) action units; in brackets the final "
        "success. Means over the finished seeds.",
        f"Command: `{meta['command']}` (commit {meta['commit'][:7]}; models of the grid at their own commit).",
        "",
        "| task | " + " | ".join(algos) + " |",
        "|---|" + "---|" * len(algos),
    ]
    for task, cells in summary.items():
        row = []
        for algo in algos:
            c = cells.get(algo)
            row.append("-" if c is None else f"{c['mse']:.4f} ({100 * c['final_success']:.0f}%)")
        lines.append(f"| `{task}` | " + " | ".join(row) + " |")
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", required=True, help="the grid's folder (the runner's --out)")
    p.add_argument("--algos", nargs="+", default=["td3bc", "drqv2plus", "bc"])
    p.add_argument("--name", default="demo_distance", help="results/<name>.{json,md}")
    args = p.parse_args(argv)
    out = Path(args.out)
    rows = []
    for algo in args.algos:
        for info_path in sorted((out / algo).glob("*/run.json")):
            info = json.loads(info_path.read_text())
            if info.get("status") != "finished":
                continue
            task, seed = info["settings"]["task"], info["settings"]["seed"]
            rows.append({"task": task, "algo": algo, "seed": seed, **run_distance(info_path.parent, algo, task)})
            print(f"{algo:10s} {task:28s} seed {seed}: mse {rows[-1]['mse']:.4f}", flush=True)
    meta = run_meta(args, machine=machine())
    summary = summarise(rows)
    write_json(RESULTS / f"{args.name}.json", {"meta": meta, "runs": rows, "summary": summary})
    (RESULTS / f"{args.name}.md").write_text(markdown(summary, args.algos, meta))
    print((RESULTS / f"{args.name}.md").read_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
