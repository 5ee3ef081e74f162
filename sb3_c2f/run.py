"""The main job (``make run``): train CQN with scripted demonstrations on a task and print its evaluation.

Usage::

    python -m sb3_c2f.run                                   # C2F/FineReach-v0, about 3 minutes on 2 cores
    python -m sb3_c2f.run --env C2F/MW-drawer-open-v3 --demos 10 --timesteps 20000
    python -m sb3_c2f.run --save runs/cqn_finereach          # also saves the model

Demonstrations come from the task's scripted expert (``c2f_envs``).
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import gymnasium as gym
import numpy as np

from sb3_c2f import CQN
from sb3_c2f.common.demos import Episode, info_success


def make_demos(env_id: str, n_episodes: int, seed: int) -> list[Episode]:
    import c2f_envs

    return c2f_envs.generate_demos(env_id, n_episodes, seed=seed)


def evaluate(model: CQN, env_id: str, n_episodes: int, seed: int) -> dict[str, float]:
    env = gym.make(env_id)
    returns, successes, lengths = [], [], []
    for i in range(n_episodes):
        obs, _ = env.reset(seed=seed + i)
        done, ret, steps, succeeded = False, 0.0, 0, False
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, reward, terminated, truncated, info = env.step(action)
            ret, steps, done = ret + float(reward), steps + 1, terminated or truncated
            succeeded |= info_success(info)  # at any step, as the benchmark's evaluation counts it
        returns.append(ret)
        lengths.append(steps)
        successes.append(float(succeeded))
    env.close()
    return {
        "success_rate": float(np.mean(successes)),
        "return_mean": float(np.mean(returns)),
        "episode_length_mean": float(np.mean(lengths)),
    }


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="C2F/FineReach-v0")
    parser.add_argument("--demos", type=int, default=50, help="scripted demonstration episodes")
    parser.add_argument("--pretrain-steps", type=int, default=3000, help="offline updates before interaction")
    parser.add_argument("--timesteps", type=int, default=3000, help="online env steps")
    parser.add_argument("--eval-episodes", type=int, default=50)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--save", default=None, help="where to save the trained model (.zip)")
    parser.add_argument("--tensorboard-log", default=None)
    args = parser.parse_args(argv)

    import c2f_envs  # noqa: F401  (registers the C2F/* tasks, C2F/FineReach-v0 included)

    start = time.perf_counter()
    demos = make_demos(args.env, args.demos, args.seed)
    model = CQN(
        "MlpPolicy",
        args.env,
        demonstrations=demos,
        learning_rate=1e-4,
        batch_size=128,
        demo_batch_size=128,
        learning_starts=0,
        policy_kwargs={"net_arch": [256, 256]},
        tensorboard_log=args.tensorboard_log,
        seed=args.seed,
        verbose=0,
    )
    print(f"{args.env}: {len(demos)} demos, pretraining {args.pretrain_steps} updates ...", flush=True)
    model.pretrain(args.pretrain_steps, progress_bar=True)
    before = evaluate(model, args.env, args.eval_episodes, seed=100_000)
    print(f"after pretraining: {before}", flush=True)
    model.learn(args.timesteps, progress_bar=True)
    after = evaluate(model, args.env, args.eval_episodes, seed=100_000)
    print(f"after {args.timesteps} online steps: {after}")
    print(f"relabelled successful online episodes: {model.replay_buffer.n_relabelled}")
    print(f"wall time: {time.perf_counter() - start:.0f} s")
    if args.save:
        model.save(args.save)
        print(f"saved {args.save}")
    return {"after_pretraining": before, "final": after}


if __name__ == "__main__":
    main()
