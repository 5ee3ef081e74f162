"""Write a graded dataset of a task as a local Minari dataset.

Usage::

    python -m c2f_envs.datasets --env C2F/MW-drawer-open-v3 --quality noisy --episodes 100
    python -m c2f_envs.datasets --env C2F/MW-pick-place-v3 --quality mixed --episodes 50 --seed 100 \\
        --path datasets/ --overwrite
    python -m c2f_envs.datasets --env C2F/FineReach-v0 --quality replay --episodes 200 --id c2f/toy/replay-v1
    python -m c2f_envs.datasets --env Hopper-v5 --quality medium --steps 100000   # after the SAC run, see
                                                                                 # c2f_envs.datasets.locomotion

Writes ``c2f/<task>/<quality>-v0`` (or ``--id``) under ``--path`` (default: ``MINARI_DATASETS_PATH``, else
``~/.minari/datasets``); ``demonstrations="minari:<id>"`` loads it (with ``MINARI_DATASETS_PATH`` pointing
at the same folder). Prints the dataset's success rate and mean return.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Any

from c2f_envs.datasets import QUALITIES, make_dataset
from c2f_envs.datasets.locomotion import LOCOMOTION_QUALITIES, LOCOMOTION_TASKS


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m c2f_envs.datasets", description="Write a graded dataset.")
    parser.add_argument("--env", required=True, help="task id, e.g. C2F/MW-drawer-open-v3 (or C2F/FineReach-v0)")
    parser.add_argument("--quality", required=True, choices=sorted({*QUALITIES, *LOCOMOTION_QUALITIES}))
    parser.add_argument("--episodes", type=int, default=None, help="number of episodes (scripted tasks)")
    parser.add_argument("--steps", type=int, default=None, help="number of transitions (locomotion tasks)")
    parser.add_argument("--reference", type=Path, default=None, help="the SAC run (locomotion; runs/locomotion/<env>)")
    parser.add_argument("--seed", type=int, default=0, help="first reset seed (default 0)")
    parser.add_argument("--id", default=None, help="Minari dataset id (default c2f/<task>/<quality>-v0)")
    parser.add_argument("--path", type=Path, default=None, help="Minari datasets folder (sets MINARI_DATASETS_PATH)")
    parser.add_argument("--overwrite", action="store_true", help="replace a dataset of the same id")
    parser.add_argument("--control", default=None, choices=["joint_delta", "ee_delta"], help="default: the env's")
    parser.add_argument("--obs", default=None, choices=["state", "pixels", "pixels+state"], help="default: the env's")
    parser.add_argument("--cameras", nargs="+", default=None, help="default: the env's (corner / agentview)")
    parser.add_argument("--image-size", type=int, default=None)
    args = parser.parse_args(argv)
    locomotion = args.env in LOCOMOTION_TASKS
    if not locomotion and (args.episodes is None or args.episodes < 1):
        parser.error("--episodes must be at least 1")
    make_kwargs: dict[str, Any] = {
        key: value
        for key, value in (
            ("control", args.control),
            ("obs", args.obs),
            ("cameras", args.cameras),
            ("image_size", args.image_size),
        )
        if value is not None
    }
    if args.path is not None:
        args.path.mkdir(parents=True, exist_ok=True)
        os.environ["MINARI_DATASETS_PATH"] = str(args.path.resolve())  # minari joins relative paths twice
    try:
        ds = make_dataset(
            args.env,
            args.quality,
            args.episodes,
            args.seed,
            n_steps=args.steps,
            reference=args.reference,
            dataset_id=args.id,
            overwrite=args.overwrite,
            **make_kwargs,
        )
    except (ValueError, FileExistsError) as exc:
        parser.error(str(exc))
    steps = sum(len(ep["actions"]) for ep in ds.episodes)
    quality = f"normalised score {ds.normalized_score:.1f}" if locomotion else f"success {ds.success_rate:.0%}"
    print(
        f"wrote Minari dataset {ds.dataset_id} to {ds.path}: {len(ds.episodes)} episodes, {steps} steps, "
        f"{quality}, mean return {ds.mean_return:.3f}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
