"""Scripted-demonstration success rate per task and control mode (c2f_envs).

For every registered task and both control modes, runs the demo generator's planner on reset seeds
``0 .. episodes - 1`` and counts the seeds that give a successful episode, with the episode lengths.

Usage::

    python benchmarks/envs_demo_success.py                 # registered time limits -> envs_demo_success.{json,md}
    python benchmarks/envs_demo_success.py --unlimited     # 500-step limit -> envs_episode_lengths.{json,md}

The ``--unlimited`` run is the one the registered episode limits are derived from (1.5 x the longest
successful episode in either mode, rounded up to a multiple of 10).
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import time
from pathlib import Path
from typing import Any

import numpy as np

import c2f_envs
from c2f_envs.demos import ScriptedPlanner
from c2f_envs.metaworld_env import MetaWorldC2FEnv

RESULTS = Path(__file__).resolve().parent / "results"
CONTROLS = ("joint_delta", "ee_delta")
TARGET = 0.9


def measure(mw_name: str, control: str, limit: int, episodes: int) -> dict[str, Any]:
    """Success count and lengths of scripted episodes on seeds ``0 .. episodes - 1``."""
    base = MetaWorldC2FEnv(mw_name, control=control)
    planner = ScriptedPlanner(base, limit)
    lengths: list[int] = []
    failed: list[int] = []
    start = time.perf_counter()
    for seed in range(episodes):
        actions = planner.plan(seed)
        if actions is None:
            failed.append(seed)
        else:
            lengths.append(len(actions))
    planner.close()
    base.close()
    return {
        "successes": len(lengths),
        "episodes": episodes,
        "success_rate": len(lengths) / episodes,
        "failed_seeds": failed,
        "mean_length": float(np.mean(lengths)) if lengths else None,
        "max_length": max(lengths) if lengths else None,
        "seconds": round(time.perf_counter() - start, 1),
    }


def derived_limit(row: dict[str, dict[str, Any]]) -> int:
    longest = max(row[control]["max_length"] or 0 for control in CONTROLS)
    return min(500, int(math.ceil(1.5 * longest / 10.0) * 10))


def write_markdown(path: Path, results: dict[str, Any], unlimited: bool) -> None:
    lines = [
        f"# Scripted-demo success over {results['episodes']} seeds per task and control mode",
        "",
        f"Command: `{results['command']}`; {results['machine']}; {results['date']}.",
        "",
        "| task | limit | joint_delta success | joint_delta mean / max length | ee_delta success "
        "| ee_delta mean / max length |" + (" derived limit |" if unlimited else ""),
        "|---|---|---|---|---|---|" + ("---|" if unlimited else ""),
    ]
    for env_id, row in results["tasks"].items():
        cells = [env_id, str(row["limit"])]
        for control in CONTROLS:
            r = row[control]
            cells.append(f"{r['successes']}/{r['episodes']} ({100 * r['success_rate']:.0f}%)")
            cells.append(f"{r['mean_length']:.0f} / {r['max_length']}" if r["max_length"] else "-")
        if unlimited:
            cells.append(str(row["derived_limit"]))
        lines.append("| " + " | ".join(cells) + " |")
    jd = [row["joint_delta"]["success_rate"] for row in results["tasks"].values()]
    lines += [
        "",
        f"joint_delta: mean success {100 * np.mean(jd):.1f}%, minimum {100 * min(jd):.0f}%, "
        f"{sum(r >= TARGET for r in jd)}/{len(jd)} tasks at >= {100 * TARGET:.0f}%.",
    ]
    path.write_text("\n".join(lines) + "\n")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--tasks", nargs="*", default=None, help="registered ids (default: all)")
    parser.add_argument("--unlimited", action="store_true", help="500-step limit instead of the registered one")
    args = parser.parse_args()
    env_ids = args.tasks or c2f_envs.list_tasks("metaworld")
    name = "envs_episode_lengths" if args.unlimited else "envs_demo_success"
    command = "python benchmarks/envs_demo_success.py" + (" --unlimited" if args.unlimited else "")
    if args.episodes != 50:
        command += f" --episodes {args.episodes}"
    results: dict[str, Any] = {
        "command": command,
        "episodes": args.episodes,
        "machine": f"{platform.processor() or platform.machine()}, {platform.python_version()}",
        "date": time.strftime("%Y-%m-%d"),
        "tasks": {},
    }
    RESULTS.mkdir(parents=True, exist_ok=True)
    for env_id in env_ids:
        spec = c2f_envs.TASKS[env_id]
        limit = 500 if args.unlimited else spec.max_episode_steps
        row: dict[str, Any] = {"limit": limit}
        for control in CONTROLS:
            row[control] = measure(spec.mw_name, control, limit, args.episodes)
        if args.unlimited:
            row["derived_limit"] = derived_limit(row)
        results["tasks"][env_id] = row
        print(env_id, {c: f"{row[c]['successes']}/{args.episodes}" for c in CONTROLS}, flush=True)
        # Written after every task so that a long run leaves partial results behind.
        (RESULTS / f"{name}.json").write_text(json.dumps(results, indent=1) + "\n")
        write_markdown(RESULTS / f"{name}.md", results, args.unlimited)


if __name__ == "__main__":
    main()
