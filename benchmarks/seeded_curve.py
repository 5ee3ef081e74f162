"""A seeded FineReach learning curve of CQN, ARSQ and SAC with the demo buffer, to compare two commits.

Behaviour-preserving refactors (issue 23) must give the same curve for the same seed: this script
trains each algorithm for three chunks of ``--chunk`` env steps on ``C2F/FineReach-v0`` with 5 scripted
demos (small networks, one torch thread), and records after each chunk the success rate of the
deterministic policy on 5 held-out seeds and the sum of ``|w|`` over every policy parameter (a
checksum that any difference in the updates changes). Run it at the two commits and compare the
files: equal checksums mean equal updates.

Usage::

    PYTHONPATH=<checkout> python benchmarks/seeded_curve.py --out results/seeded_curve_<commit>.json
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from _shared import RESULTS, commit, write_json
from stable_baselines3 import SAC

import c2f_envs.toy as toy
from sb3_c2f import ARSQ, CQN, DemoReplayBuffer

TASK = "C2F/FineReach-v0"


def success_rate(model: Any, episodes: int = 5) -> float:
    env = gym.make(TASK)
    successes = []
    for seed in range(episodes):
        obs, _ = env.reset(seed=1000 + seed)
        done, info = False, {}
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, _, terminated, truncated, info = env.step(action)
            done = terminated or truncated
        successes.append(float(info.get("is_success", 0.0)))
    return float(np.mean(successes))


def checksum(model: Any) -> float:
    with th.no_grad():
        return float(sum(p.double().abs().sum() for p in model.policy.parameters()))


def build(name: str) -> Any:
    small = {"learning_starts": 100, "batch_size": 32, "buffer_size": 5000, "seed": 0}
    demos = toy.fine_reach_demos(5)
    if name == "cqn":
        return CQN("MlpPolicy", TASK, demonstrations=demos, demo_batch_size=32, policy_kwargs={"net_arch": [32, 32]},
                   **small)  # fmt: skip
    if name == "arsq":
        return ARSQ("MlpPolicy", TASK, demonstrations=demos, demo_batch_size=32, **small)
    model = SAC("MlpPolicy", TASK, replay_buffer_class=DemoReplayBuffer, policy_kwargs={"net_arch": [32, 32]}, **small)
    model.replay_buffer.add_episodes(demos)  # 16 online + 16 demo rows per batch of 32
    return model


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--chunk", type=int, default=400, help="env steps between two evaluations")
    parser.add_argument("--out", type=Path, default=RESULTS / "seeded_curve.json")
    args = parser.parse_args(argv)
    th.set_num_threads(1)
    curves: dict[str, list[dict[str, float]]] = {}
    for name in ("cqn", "arsq", "sac"):
        model = build(name)
        curves[name] = []
        for _ in range(3):
            model.learn(args.chunk, reset_num_timesteps=False)
            curves[name].append({"env_steps": model.num_timesteps, "success": success_rate(model),
                                 "param_abs_sum": checksum(model)})  # fmt: skip
        print(name, curves[name], flush=True)
    write_json(args.out, {"task": TASK, "chunk": args.chunk, "commit": commit(), "curves": curves}, indent=1)


if __name__ == "__main__":
    main()
