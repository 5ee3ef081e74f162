"""Success rate and return of the graded datasets (``c2f_envs.make_dataset``) per task and quality.

For every task and quality, makes the dataset's episodes (reset seeds ``seed .. seed + episodes - 1``,
default env options: joint-delta control, state observations) and reports the success rate with its
95% Wilson interval, the mean return and length, and the success rate of the top / middle / bottom
30% by return (``sb3_c2f.common.demos.select_episodes``).

Usage (from the repository root)::

    python -m benchmarks.dataset_quality                     # seeds 0-49 -> results/dataset_quality.{json,md}
    python -m benchmarks.dataset_quality --qualities noisy --seed 1000 --episodes 40 --out dataset_quality_tune

The second command uses the seeds the per-task noise scales (``c2f_envs.datasets.NOISE_SCALE``) were
tuned on; the first measures them on other seeds.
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
import torch as th

import c2f_envs
from c2f_envs.datasets import (
    QUALITIES,
    SUCCESS_BANDS,
    dataset_episodes,
    episode_return,
    episode_success,
    noise_settings,
)
from sb3_c2f.common.demos import select_episodes

RESULTS = Path(__file__).resolve().parent / "results"
TASKS = (
    "C2F/MW-drawer-open-v3",
    "C2F/MW-button-press-v3",
    "C2F/MW-door-open-v3",
    "C2F/MW-pick-place-v3",
    "C2F/RS-Lift-v0",
    "C2F/FineReach-v0",
)
SELECTIONS = ("top30", "middle30", "bottom30")


def wilson(successes: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95% Wilson score interval of a success rate."""
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def measure(task: str, quality: str, episodes: int, seed: int) -> dict[str, Any]:
    start = time.perf_counter()
    data = dataset_episodes(task, quality, episodes, seed)
    seconds = time.perf_counter() - start
    successes = [episode_success(ep) for ep in data]
    returns = [episode_return(ep) for ep in data]
    low, high = wilson(sum(successes), len(data))
    band = SUCCESS_BANDS[quality]
    rate = float(np.mean(successes))
    return {
        "task": task,
        "quality": quality,
        "episodes": len(data),
        "seeds": [ep["seed"] for ep in data],
        "successes": int(sum(successes)),
        "success_rate": rate,
        "success_ci95": [low, high],
        "band": list(band),
        "in_band": band[0] <= rate <= band[1],
        "mean_return": float(np.mean(returns)),
        "std_return": float(np.std(returns)),
        "mean_length": float(np.mean([len(ep["actions"]) for ep in data])),
        "selected_success": {
            s: float(np.mean([episode_success(ep) for ep in select_episodes(data, s)])) for s in SELECTIONS
        },
        "sigma": None if quality == "expert" else noise_settings(task).sigma,
        "seconds": round(seconds, 1),
    }


def markdown(rows: list[dict[str, Any]], args: argparse.Namespace) -> str:
    lines = [
        "# Graded datasets: success rate and return per task and quality",
        "",
        f"`python -m benchmarks.dataset_quality --episodes {args.episodes} --seed {args.seed}`: "
        f"{args.episodes} episodes per dataset, reset seeds {args.seed}-{args.seed + args.episodes - 1}, "
        "joint-delta control, state observations. Success: 95% Wilson interval in brackets; band: the "
        "documented range (`c2f_envs.datasets.SUCCESS_BANDS`). top/mid/bottom 30%: success rate of the "
        "episodes `select_episodes` keeps. Rewards are sparse (1 on success), so the mean return is the "
        "success rate.",
        "",
        "| task | quality | sigma | success [95% CI] | band | in band | mean return | mean length "
        "| top / mid / bottom 30% | s |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        low, high = r["success_ci95"]
        sel = " / ".join(f"{100 * r['selected_success'][s]:.0f}%" for s in SELECTIONS)
        sigma = "-" if r["sigma"] is None else f"{r['sigma']:g}"
        lines.append(
            f"| {r['task']} | {r['quality']} | {sigma} | {r['successes']}/{r['episodes']} "
            f"({100 * r['success_rate']:.0f}%) [{100 * low:.0f}, {100 * high:.0f}] "
            f"| {100 * r['band'][0]:.0f}-{100 * r['band'][1]:.0f}% | {'yes' if r['in_band'] else 'no'} "
            f"| {r['mean_return']:.3f} | {r['mean_length']:.1f} | {sel} | {r['seconds']:.0f} |"
        )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tasks", nargs="+", default=list(TASKS))
    parser.add_argument("--qualities", nargs="+", default=list(QUALITIES), choices=QUALITIES)
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="dataset_quality", help="file stem under benchmarks/results/")
    args = parser.parse_args(argv)
    th.set_num_threads(1)
    rows = []
    for task in args.tasks:
        for quality in args.qualities:
            row = measure(task, quality, args.episodes, args.seed)
            rows.append(row)
            print(
                f"{task} {quality}: success {row['successes']}/{row['episodes']}, "
                f"mean return {row['mean_return']:.3f}, {row['seconds']:.0f} s",
                flush=True,
            )
    RESULTS.mkdir(exist_ok=True)
    meta = {"platform": platform.platform(), "c2f_envs": c2f_envs.__file__, "args": vars(args)}
    (RESULTS / f"{args.out}.json").write_text(json.dumps({"meta": meta, "rows": rows}, indent=1) + "\n")
    (RESULTS / f"{args.out}.md").write_text(markdown(rows, args))
    print(f"wrote {RESULTS / args.out}.json and .md")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
