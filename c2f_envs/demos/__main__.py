"""Write scripted demonstrations of a task to disk.

Usage::

    python -m c2f_envs.demos --env C2F/MW-drawer-open-v3 --episodes 10 --out demos/
    python -m c2f_envs.demos --env C2F/MW-pick-place-v3 --episodes 5 --obs pixels+state \\
        --cameras corner topview --out demos/
    python -m c2f_envs.demos --env C2F/RS-Lift-v0 --episodes 10 --out demos/

Writes ``OUT/<task>_<control>_<obs>.npz`` with ``sb3_c2f.common.demos.save_episodes`` (the project's
format) and, when ``minari`` is installed (``pip install "sb3-c2f[datasets]"``), a Minari dataset
``c2f/<task>-<control>-<obs>-v0`` under ``OUT/minari``. Observations are single frames: the replay buffer
rebuilds the stacks of an env made with ``frame_stack=K`` from them, for any ``K``.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Any

from c2f_envs.demos import generate_demos
from c2f_episodes import Episode


def _dataset_stem(env_id: str, control: str, obs: str) -> str:
    task = env_id.split("/")[-1].removeprefix("MW-").removeprefix("RS-")
    return f"{task}_{control}_{obs.replace('+', '-')}"


def _expert_name(env_id: str) -> str:
    from c2f_envs.tasks import RS_TASKS

    return "c2f_envs robosuite scripted expert" if env_id in RS_TASKS else "Meta-World scripted policy"


def write_minari(out: Path, dataset_id: str, env_id: str, episodes: list[Episode], make_kwargs: dict) -> Path:
    """Write ``episodes`` as the Minari dataset ``dataset_id`` under ``out`` (needs ``minari[hdf5]``)."""
    from c2f_envs.datasets import write_minari as write

    os.environ["MINARI_DATASETS_PATH"] = str(out.resolve())  # minari joins relative paths twice
    return write(
        dataset_id,
        env_id,
        episodes,
        make_kwargs,
        algorithm_name=f"{_expert_name(env_id)} (c2f_envs.generate_demos)",
        description=f"{len(episodes)} successful scripted episodes of {env_id}; reset seeds "
        f"{[ep['seed'] for ep in episodes]}, options {make_kwargs}",
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m c2f_envs.demos", description="Write scripted demonstrations.")
    parser.add_argument("--env", required=True, help="registered id, e.g. C2F/MW-drawer-open-v3")
    parser.add_argument("--episodes", type=int, required=True, help="number of successful episodes")
    parser.add_argument("--out", type=Path, required=True, help="output directory")
    parser.add_argument("--seed", type=int, default=0, help="first reset seed (default 0)")
    parser.add_argument("--control", default="joint_delta", choices=["joint_delta", "ee_delta"])
    parser.add_argument("--obs", default="state", choices=["state", "pixels", "pixels+state"])
    parser.add_argument("--cameras", nargs="+", default=None, help="default: the env's (corner / agentview)")
    parser.add_argument("--image-size", type=int, default=84)
    parser.add_argument("--max-attempts", type=int, default=None)
    parser.add_argument("--no-minari", action="store_true", help="skip the Minari dataset even if minari is installed")
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error("--episodes must be at least 1")

    make_kwargs: dict[str, Any] = {"control": args.control, "obs": args.obs}
    if args.obs != "state":
        make_kwargs["image_size"] = args.image_size
        if args.cameras is not None:
            make_kwargs["cameras"] = args.cameras
    episodes = generate_demos(args.env, args.episodes, seed=args.seed, max_attempts=args.max_attempts, **make_kwargs)

    # The on-disk format belongs to the algorithm package; imported here so that c2f_envs never needs it.
    from c2f_episodes import save_episodes

    args.out.mkdir(parents=True, exist_ok=True)
    stem = _dataset_stem(args.env, args.control, args.obs)
    path = args.out / f"{stem}.npz"
    save_episodes(path, episodes)
    lengths = [len(ep["actions"]) for ep in episodes]
    print(f"wrote {len(episodes)} episodes ({sum(lengths)} steps, lengths {min(lengths)}-{max(lengths)}) to {path}")

    if not args.no_minari:
        try:
            import minari  # noqa: F401
        except ImportError:
            print("minari is not installed: no Minari dataset written (pip install 'minari[hdf5]==0.5.3')")
        else:
            dataset_id = f"c2f/{stem.replace('_', '-')}-v0"
            where = write_minari(args.out / "minari", dataset_id, args.env, episodes, make_kwargs)
            print(f"wrote Minari dataset {dataset_id} to {where}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
