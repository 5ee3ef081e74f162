"""Scripted-demonstration success rate per task and control mode, for the Meta-World or the robosuite suite.

For every registered task of ``--suite`` and each control mode, runs the demo generator's planner
(:class:`c2f_envs.demos.ScriptedPlanner`, :class:`c2f_envs.demos.robosuite.RobosuitePlanner`) on reset
seeds ``0 .. episodes - 1`` and counts the seeds that give a successful episode, with the episode lengths.

Usage::

    python benchmarks/envs_demo_success.py                    # registered limits -> envs_demo_success.{json,md}
    python benchmarks/envs_demo_success.py --unlimited        # 500-step limit -> envs_episode_lengths.{json,md}
    python benchmarks/envs_demo_success.py --suite robosuite  # -> robosuite_demo_success.{json,md}
    python benchmarks/envs_demo_success.py --suite robosuite --unlimited  # -> robosuite_episode_lengths.*

The ``--unlimited`` run is the one the registered episode limits are derived from (1.5 x the longest
successful episode in either mode, rounded up to a multiple of 10, at most 500). Until commit 3615d16 the
robosuite runs were ``benchmarks/robosuite_demo_success.py``, the same measurement.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from _shared import RESULTS, machine

import c2f_envs

CONTROLS = ("joint_delta", "ee_delta")


@dataclass(frozen=True)
class Suite:
    """What differs between the suites: the tasks, the planner and the result files."""

    name: str  # c2f_envs.list_tasks(name)
    title: str
    results: str  # prefix of the result files
    task_target: float  # success every task should reach
    mean_target: float | None

    def tasks(self) -> dict[str, Any]:
        return dict(c2f_envs.TASKS) if self.name == "metaworld" else dict(c2f_envs.RS_TASKS)

    def planner(self, env_id: str, control: str, limit: int) -> tuple[Any, Any]:
        """The base env and its scripted planner."""
        spec = self.tasks()[env_id]
        if self.name == "metaworld":
            from c2f_envs.demos import ScriptedPlanner
            from c2f_envs.metaworld_env import MetaWorldC2FEnv

            base = MetaWorldC2FEnv(spec.mw_name, control=control)
            return base, ScriptedPlanner(base, limit)
        from c2f_envs.demos.robosuite import RobosuitePlanner
        from c2f_envs.robosuite_env import RobosuiteC2FEnv

        base = RobosuiteC2FEnv(spec.rs_name, control=control)
        return base, RobosuitePlanner(base, limit)


SUITES = {
    name: Suite(name, title, results, task_target, mean_target)
    for name, title, results, task_target, mean_target in (
        ("metaworld", "Scripted-demo success", "envs", 0.9, None),
        ("robosuite", "robosuite scripted-demo success", "robosuite", 0.8, 0.9),
    )
}


def measure(suite: Suite, env_id: str, control: str, limit: int, episodes: int) -> dict[str, Any]:
    """Success count and lengths of scripted episodes on seeds ``0 .. episodes - 1``."""
    base, planner = suite.planner(env_id, control, limit)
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


def derived_limit(row: dict[str, Any], controls: tuple[str, ...]) -> int:
    longest = max(row[control]["max_length"] or 0 for control in controls)
    return min(500, int(math.ceil(1.5 * longest / 10.0) * 10))


def write_markdown(
    path: Path, suite: Suite, results: dict[str, Any], controls: tuple[str, ...], unlimited: bool
) -> None:
    lines = [
        f"# {suite.title} over {results['episodes']} seeds per task and control mode",
        "",
        f"Command: `{results['command']}`; {results['machine']}; {results['date']}.",
        "",
        "| task | limit | "
        + " | ".join(f"{c} success | {c} mean / max length | {c} s" for c in controls)
        + " |"
        + (" derived limit |" if unlimited else ""),
        "|---|---|" + "---|---|---|" * len(controls) + ("---|" if unlimited else ""),
    ]
    for env_id, row in results["tasks"].items():
        cells = [env_id, str(row["limit"])]
        for control in controls:
            r = row[control]
            cells.append(f"{r['successes']}/{r['episodes']} ({100 * r['success_rate']:.0f}%)")
            cells.append(f"{r['mean_length']:.0f} / {r['max_length']}" if r["max_length"] else "-")
            cells.append(f"{r['seconds']:.0f}")
        if unlimited:
            cells.append(str(row["derived_limit"]))
        lines.append("| " + " | ".join(cells) + " |")
    lines.append("")
    for control in controls:
        rates = [row[control]["success_rate"] for row in results["tasks"].values()]
        target = f"every task >= {100 * suite.task_target:.0f}%"
        if suite.mean_target is not None:
            target += f", mean >= {100 * suite.mean_target:.0f}%"
        lines.append(
            f"{control}: mean success {100 * np.mean(rates):.1f}%, minimum {100 * min(rates):.0f}%, "
            f"{sum(r >= suite.task_target for r in rates)}/{len(rates)} tasks at >= {100 * suite.task_target:.0f}% "
            f"(target: {target})."
        )
    path.write_text("\n".join(lines) + "\n")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--suite", choices=sorted(SUITES), default="metaworld")
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--tasks", nargs="*", default=None, help="registered ids (default: all tasks of the suite)")
    parser.add_argument("--controls", nargs="*", default=list(CONTROLS), choices=CONTROLS)
    parser.add_argument("--unlimited", action="store_true", help="500-step limit instead of the registered one")
    args = parser.parse_args()
    suite = SUITES[args.suite]
    env_ids = args.tasks or c2f_envs.list_tasks(args.suite)
    unknown = sorted(set(env_ids) - set(suite.tasks()))
    if unknown:
        parser.error(f"not {args.suite} tasks: {unknown}")
    controls = tuple(args.controls)
    name = f"{suite.results}_{'episode_lengths' if args.unlimited else 'demo_success'}"
    command = "python benchmarks/envs_demo_success.py"
    for flag, used in ((f" --suite {args.suite}", args.suite != "metaworld"), (" --unlimited", args.unlimited),
                       (f" --episodes {args.episodes}", args.episodes != 50),
                       (" --controls " + " ".join(controls), controls != CONTROLS),
                       (" --tasks " + " ".join(args.tasks or []), bool(args.tasks))):  # fmt: skip
        command += flag if used else ""
    results: dict[str, Any] = {
        "command": command,
        "episodes": args.episodes,
        "machine": machine(),
        "date": time.strftime("%Y-%m-%d"),
        "tasks": {},
    }
    RESULTS.mkdir(parents=True, exist_ok=True)
    for env_id in env_ids:
        limit = 500 if args.unlimited else suite.tasks()[env_id].max_episode_steps
        row: dict[str, Any] = {"limit": limit}
        for control in controls:
            row[control] = measure(suite, env_id, control, limit, args.episodes)
        if args.unlimited:
            row["derived_limit"] = derived_limit(row, controls)
        results["tasks"][env_id] = row
        print(env_id, {c: f"{row[c]['successes']}/{args.episodes}" for c in controls}, flush=True)
        # Written after every task so that a long run leaves partial results behind.
        (RESULTS / f"{name}.json").write_text(json.dumps(results, indent=1) + "\n")
        write_markdown(RESULTS / f"{name}.md", suite, results, controls, args.unlimited)


if __name__ == "__main__":
    main()
