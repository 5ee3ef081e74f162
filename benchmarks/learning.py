"""Learning evidence for CQN.

1. ``finereach``: sparse-reward precision reaching (``C2F/FineReach-v0``) from 50 scripted
   demos. CQN (3 levels x 5 bins) against the single-level variant with the same 5 bins per
   level (the paper's Table 1a claim: coarse-to-fine resolution matters).
2. ``precision``: the one-step ``C2F/Precision-v0`` (hit a target given in the observation within
   ``--tolerance`` in each of ``--dim`` dimensions) from exact demos, at CQN's defaults but for the
   issue's batch and learning rate (issue 27): 3 x 5 against 1 x 5, ``pretrain`` then online steps,
   success of the deterministic policy on 300 held-out targets.
3. ``pendulum``: CQN without demos on dense-reward ``Pendulum-v1``.
4. ``metaworld``: CQN with 10 scripted demos on sparse Meta-World tasks (state observations), the
   same explicit settings whatever the library defaults are, so that two versions of the code can
   be compared (run it with ``PYTHONPATH`` pointing at an older checkout for the "before" side).

Usage::

    python benchmarks/learning.py --task finereach --seeds 0 1 2
    python benchmarks/learning.py --task precision --seeds 0 1
    python benchmarks/learning.py --task precision --seeds 0 --levels 3 \
        --cqn-kwargs '{"policy_kwargs": {"trunk_bias": false}}' --tag authors_trunks
    python benchmarks/learning.py --task pendulum --seeds 0 1
    python benchmarks/learning.py --task pendulum-random --seeds 0 1   # random-policy reference
    python benchmarks/learning.py --task metaworld --seeds 0 1 --tag after
    python benchmarks/learning.py --task metaworld --seeds 0 1 --envs C2F/MW-button-press-v3 \
        --cqn-kwargs '{"n_steps": 3}' --tag after_nstep3

Results go to ``benchmarks/results/learning_<task>.json``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common.evaluation import evaluate_policy

import c2f_envs.toy as toy
from sb3_c2f import CQN
from sb3_c2f.common.precision import hardware_info
from sb3_c2f.common.utils import source_commit

RESULTS = Path(__file__).parent / "results"


def success_rate(model: CQN, env_id: str, n_episodes: int, seed: int) -> float:
    env = gym.make(env_id)
    wins = 0
    for i in range(n_episodes):
        obs, _ = env.reset(seed=10_000 + seed * 1000 + i)
        done, info = False, dict[str, Any]()
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, _, terminated, truncated, info = env.step(action)
            done = terminated or truncated
        wins += bool(info.get("is_success", False))
    return wins / n_episodes


def demo_cqn(env_id: str, demos: list, seed: int, **kwargs: Any) -> CQN:
    """CQN with the settings of these runs: 128 + 128 rows, lr 1e-4, 256 x 256, learning from step 0."""
    return CQN(
        "MlpPolicy",
        env_id,
        demonstrations=demos,
        batch_size=128,
        demo_batch_size=128,
        learning_rate=1e-4,
        learning_starts=0,
        policy_kwargs={"net_arch": [256, 256]},
        seed=seed,
        **kwargs,
    )


def success_curve(model: CQN, env_id: str, seed: int, args: argparse.Namespace) -> list[dict[str, float]]:
    """Success before interaction (after any pretraining), then after each quarter of the online steps."""
    curve = [{"env_steps": 0, "success": success_rate(model, env_id, args.eval_episodes, seed)}]
    for _ in range(4):
        model.learn(args.timesteps // 4, reset_num_timesteps=False)
        curve.append(
            {"env_steps": model.num_timesteps, "success": success_rate(model, env_id, args.eval_episodes, seed)}
        )
        print(env_id, seed, curve[-1], flush=True)
    return curve


def timed_curve(
    model: CQN, env_id: str, seed: int, args: argparse.Namespace, pretrain_steps: int | None = None
) -> dict[str, Any]:
    """The timed part of a demo run (FineReach, Meta-World) and its result: ``pretrain_steps`` offline updates
    (``None``: no pretraining), then the success curve; ``wall_s`` counts both."""
    start = time.perf_counter()
    if pretrain_steps is not None:
        model.pretrain(pretrain_steps)
    curve = success_curve(model, env_id, seed, args)
    return {
        "curve": curve,
        "final_success": curve[-1]["success"],
        "wall_s": round(time.perf_counter() - start, 1),
        "relabelled_episodes": model.replay_buffer.n_relabelled,
    }


def run_finereach(seed: int, levels: int, bins: int, args: argparse.Namespace) -> dict[str, Any]:
    env_id = "C2F/FineReach-v0"
    model = demo_cqn(env_id, toy.fine_reach_demos(args.demos, seed=1000 * seed), seed, levels=levels, bins=bins)
    return {"seed": seed, "levels": levels, "bins": bins, **timed_curve(model, env_id, seed, args, args.pretrain_steps)}


def precision_success(model: CQN, n_targets: int, env_kwargs: dict[str, Any]) -> float:
    """Deterministic success on the held-out targets of reset seeds ``0 .. n_targets - 1``
    (the demos use seeds from 100,000 on)."""
    env = gym.make(toy.PRECISION_ID, **env_kwargs)
    wins = 0
    for i in range(n_targets):
        obs, _ = env.reset(seed=i)
        action, _ = model.predict(obs, deterministic=True)
        wins += bool(env.step(action)[4]["is_success"])
    return wins / n_targets


def run_precision(seed: int, levels: int, args: argparse.Namespace) -> dict[str, Any]:
    env_kwargs = {"dim": args.dim, "tolerance": args.tolerance}
    env = gym.make(toy.PRECISION_ID, **env_kwargs)
    model = CQN(
        "MlpPolicy",
        env,
        levels=levels,
        bins=5,
        demonstrations=toy.precision_demos(args.demos, seed=100_000, **env_kwargs),
        learning_starts=100,
        batch_size=128,
        demo_batch_size=128,
        learning_rate=3e-4,
        seed=seed,
        **json.loads(args.cqn_kwargs),
    )
    start = time.perf_counter()
    model.pretrain(args.pretrain_steps)
    curve = [{"env_steps": 0, "success": precision_success(model, args.eval_episodes, env_kwargs)}]
    print("precision", levels, seed, curve[-1], flush=True)
    model.learn(args.timesteps)
    curve.append(
        {"env_steps": model.num_timesteps, "success": precision_success(model, args.eval_episodes, env_kwargs)}
    )
    return {
        "seed": seed,
        "levels": levels,
        "bins": 5,
        "curve": curve,
        "final_success": curve[-1]["success"],
        "wall_s": round(time.perf_counter() - start, 1),
    }


def run_metaworld(env_id: str, seed: int, args: argparse.Namespace) -> dict[str, Any]:
    import c2f_envs

    demos = c2f_envs.generate_demos(env_id, args.demos, seed=1000 * (seed + 1))
    model = demo_cqn(env_id, demos, seed, **json.loads(args.cqn_kwargs))
    return {"env_id": env_id, "seed": seed, **timed_curve(model, env_id, seed, args)}


def run_pendulum(seed: int, args: argparse.Namespace) -> dict[str, Any]:
    model = CQN(
        "MlpPolicy",
        "Pendulum-v1",
        v_min=-300.0,
        v_max=0.0,
        learning_rate=3e-4,
        weight_decay=0.0,
        batch_size=256,
        demo_batch_size=0,
        rl_coef=1.0,
        bc_loss="none",
        act_with="online",
        exploration_std=0.1,
        tau=0.01,
        learning_starts=1000,
        policy_kwargs={"net_arch": [256, 256]},
        seed=seed,
    )
    start = time.perf_counter()
    curve = []
    chunk = args.timesteps // 5
    for _ in range(5):
        model.learn(chunk, reset_num_timesteps=False)
        returns, _ = evaluate_policy(
            model, gym.make("Pendulum-v1"), n_eval_episodes=args.eval_episodes, return_episode_rewards=True
        )
        curve.append(
            {
                "env_steps": model.num_timesteps,
                "return_mean": float(np.mean(returns)),
                "return_std": float(np.std(returns)),
            }
        )
    return {
        "seed": seed,
        "curve": curve,
        "final_return": curve[-1]["return_mean"],
        "wall_s": round(time.perf_counter() - start, 1),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument(
        "--task", choices=["finereach", "precision", "pendulum", "pendulum-random", "metaworld"], required=True
    )
    parser.add_argument("--envs", nargs="+", default=["C2F/MW-drawer-open-v3", "C2F/MW-button-press-v3"])
    parser.add_argument("--tag", default="", help="suffix of the results file, e.g. before / after")
    parser.add_argument("--cqn-kwargs", default="{}", help="metaworld: extra CQN arguments as a JSON object")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--timesteps", type=int, default=None)
    parser.add_argument("--pretrain-steps", type=int, default=3000)
    parser.add_argument("--demos", type=int, default=None, help="finereach 50, precision 1000, metaworld 10")
    parser.add_argument("--levels", type=int, nargs="+", default=[3, 1], help="finereach/precision: CQN levels")
    parser.add_argument("--dim", type=int, default=3, help="precision: action dimensions")
    parser.add_argument("--tolerance", type=float, default=0.03, help="precision: success window per dimension")
    parser.add_argument("--eval-episodes", type=int, default=None)
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    th.set_num_threads(args.threads)
    RESULTS.mkdir(parents=True, exist_ok=True)
    path = RESULTS / f"learning_{args.task}{'_' + args.tag if args.tag else ''}.json"
    if args.task == "pendulum-random":
        write_results(path, args, [], pendulum_random(args))
        return
    todo: list[tuple[dict[str, Any], Any]] = []
    # Per task: default env steps, evaluation episodes and demos (pendulum: no demos).
    defaults = {"finereach": (4000, 50, 50), "precision": (1500, 300, 1000), "metaworld": (6000, 25, 10)}
    timesteps, eval_episodes, demos = defaults.get(args.task, (15000, 10, args.demos))
    args.timesteps = args.timesteps or timesteps
    args.eval_episodes = args.eval_episodes or eval_episodes
    args.demos = args.demos or demos
    by_levels = {
        "finereach": lambda s, n: run_finereach(s, n, 5, args),
        "precision": lambda s, n: run_precision(s, n, args),
    }
    if args.task in by_levels:
        run_levels = by_levels[args.task]
        for seed in args.seeds:
            for levels in args.levels:
                todo.append(({"seed": seed, "levels": levels}, lambda s=seed, n=levels: run_levels(s, n)))
    elif args.task == "metaworld":
        for env_id in args.envs:
            for seed in args.seeds:
                todo.append(({"env_id": env_id, "seed": seed}, lambda e=env_id, s=seed: run_metaworld(e, s, args)))
    else:
        for seed in args.seeds:
            todo.append(({"seed": seed}, lambda s=seed: run_pendulum(s, args)))
    if args.task != "precision":
        args.dim = args.tolerance = None  # settings of the precision task only
    check_settings(path, args)
    for key, run in todo:
        # Runs already in the file are skipped: a killed invocation resumes, and two processes with
        # different --seeds/--envs fill one file.
        if any(_matches(r, key) for r in read_runs(path)):
            print("already in", path, key, flush=True)
            continue
        result = run()
        print(json.dumps(result), flush=True)
        merge_run(path, args, key, result)
    summary = json.loads(path.read_text())["summary"]
    print(json.dumps(summary, indent=2))
    print(f"wrote {path}")


def pendulum_random(args: argparse.Namespace) -> dict[str, Any]:
    """Reference point: the uniform random policy, evaluated like the trained agents."""
    args.eval_episodes = args.eval_episodes or 10
    env = gym.make("Pendulum-v1")
    returns = []
    for seed in args.seeds:
        env.action_space.seed(seed)
        for i in range(args.eval_episodes):
            env.reset(seed=seed * 1000 + i)
            done, ret = False, 0.0
            while not done:
                _, reward, terminated, truncated, _ = env.step(env.action_space.sample())
                ret, done = ret + float(reward), terminated or truncated
            returns.append(ret)
    return {"random_return_mean": float(np.mean(returns)), "random_return_std": float(np.std(returns))}


def summarise(task: str, runs: list[dict[str, Any]]) -> dict[str, Any]:
    """Per-variant means over the runs in a results file."""
    if task in ("finereach", "precision"):
        return {
            f"{levels}x5": {
                "final_success_mean": float(np.mean([r["final_success"] for r in mine])),
                "final_success_per_seed": [r["final_success"] for r in mine],
                "after_pretrain_per_seed": [r["curve"][0]["success"] for r in mine],
            }
            for levels in sorted({r["levels"] for r in runs}, reverse=True)
            if (mine := [r for r in runs if r["levels"] == levels])
        }
    if task == "metaworld":
        return {
            env_id: {
                "final_success_mean": float(np.mean([r["final_success"] for r in mine])),
                "final_success_per_seed": [r["final_success"] for r in mine],
                "curve_mean": [float(np.mean([r["curve"][i]["success"] for r in mine])) for i in range(5)],
            }
            for env_id in sorted({r["env_id"] for r in runs})
            if (mine := [r for r in runs if r["env_id"] == env_id])
        }
    return {
        "final_return_per_seed": [r["final_return"] for r in runs],
        "final_return_mean": float(np.mean([r["final_return"] for r in runs])),
    }


def _matches(run: dict[str, Any], key: dict[str, Any]) -> bool:
    return all(run.get(k) == v for k, v in key.items())


#: Arguments that must match for runs to share a results file (not the seeds, envs or threads).
SETTINGS = ("task", "tag", "cqn_kwargs", "timesteps", "pretrain_steps", "demos", "eval_episodes", "dim", "tolerance")


def check_settings(path: Path, args: argparse.Namespace) -> None:
    """Refuse to add runs with other settings to an existing results file."""
    if not path.exists():
        return
    stored = json.loads(path.read_text())["args"]
    differ = {k: (stored.get(k), getattr(args, k)) for k in SETTINGS if stored.get(k) != getattr(args, k)}
    if differ:
        raise SystemExit(
            f"{path} holds runs made with other settings {differ} (stored, given): "
            "choose another --tag, or move the file away to start afresh"
        )


def read_runs(path: Path) -> list[dict[str, Any]]:
    return json.loads(path.read_text())["runs"] if path.exists() else []


def merge_run(path: Path, args: argparse.Namespace, key: dict[str, Any], result: dict[str, Any]) -> None:
    """Add one run to the results file under a lock (read, merge, atomic rewrite)."""
    import fcntl

    with open(path.with_suffix(".lock"), "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        runs = [r for r in read_runs(path) if not _matches(r, key)] + [result]
        runs.sort(key=lambda r: tuple(str(r.get(k)) for k in ("env_id", "seed", "levels")))
        write_results(path, args, runs, summarise(args.task, runs))


def write_results(path: Path, args: argparse.Namespace, runs: list[dict[str, Any]], summary: dict[str, Any]) -> None:
    import sb3_c2f
    from sb3_c2f.common.utils import atomic_write

    out = {
        "task": args.task,
        "args": {k: v for k, v in vars(args).items() if k not in ("seeds", "envs", "levels")},
        "summary": summary,
        "runs": runs,
        "torch_threads": th.get_num_threads(),
        "sb3_c2f_path": str(Path(sb3_c2f.__file__).parent),
        "commit": source_commit(),
        "hardware": hardware_info(),
    }
    data = json.dumps(out, indent=2).encode()

    def write(f: Any) -> None:
        f.write(data)

    atomic_write(path, "json", write)


if __name__ == "__main__":
    main()
