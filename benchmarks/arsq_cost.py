"""Computational cost of ARSQ versus CQN (ARSQ paper, appendix E, Table 3), measured in one run.

Both algorithms get the same task, features extractor, hidden widths (LayerNorm + SiLU MLP),
levels, bins and batch; the timings are interleaved round by round so that other load on
the machine affects both alike, and the load average is recorded.

- inference: ms per ``model.predict(obs)`` of one observation (acting while training,
  ``deterministic=False``; ``deterministic=True`` too), as one env step would call it; eager
  and with ``compile_acting=True`` for both (the first call's time, a cold compilation, is
  recorded as ``first_call_s``); ARSQ also with ``lookahead=0``;
- training: ms per gradient update (``model.train(1, batch_size)``: sampling the batch, the
  loss, the backward pass, the optimizer step and the target update), fp32 and bf16
  (``mixed_precision=True``);
- the work per call, independent of the machine: matmul/conv GFLOPs (``FlopCounterMode``,
  forward and backward) and the number of ATen operators dispatched (about one kernel each).

Configurations (``--configs``):

- ``d4rl_like``: state observations (``C2F/FineReach-v0`` with 3 action dims, like hopper),
  2 levels x 7 bins, MLP 3 x 512, batch 256 online + 256 demo;
- ``rlbench_like_state``: 8 action dims (7 joints + gripper), 3 levels x 5 bins, MLP 3 x 512,
  batch 256 + 256;
- ``rlbench_like_pixels``: one 84 x 84 RGB camera plus the same 8-dim actions; the CNN
  encoder makes this slow on a CPU, so the batch is ``--pixel-batch`` + ``--pixel-batch``.

Usage::

    python benchmarks/arsq_cost.py

Results: ``benchmarks/results/arsq_cost.json`` and ``.md``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
import time
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from _shared import RESULTS, add_numbers, run_meta, write_json
from cost import with_setting  # benchmarks/cost.py, beside this script
from gymnasium import spaces
from stable_baselines3.common.logger import configure
from torch.utils._python_dispatch import TorchDispatchMode
from torch.utils.flop_counter import FlopCounterMode

import c2f_envs.toy as toy
from sb3_c2f import ARSQ, CQN


class PixelEnv(gym.Env):
    """84 x 84 RGB observations (channel last), 8-dim actions; for timing only."""

    def __init__(self, dim: int = 8, size: int = 84) -> None:
        self.observation_space = spaces.Box(0, 255, shape=(size, size, 3), dtype=np.uint8)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(dim,), dtype=np.float32)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        return self.observation_space.sample(), {}

    def step(self, action: np.ndarray):
        return self.observation_space.sample(), 0.0, False, False, {}


def random_episodes(env: gym.Env, n_episodes: int, length: int, seed: int) -> list[dict[str, Any]]:
    """Successful random episodes (so that they enter the demo store too)."""
    rng = np.random.default_rng(seed)
    env.observation_space.seed(seed)
    assert env.action_space.shape is not None
    episodes = []
    for _ in range(n_episodes):
        obs = np.stack([env.observation_space.sample() for _ in range(length + 1)])
        rewards = np.zeros(length, dtype=np.float32)
        rewards[-1] = 1.0
        terms = np.zeros(length, dtype=bool)
        terms[-1] = True
        episodes.append(
            {
                "observations": obs,
                "actions": rng.uniform(-1, 1, size=(length, *env.action_space.shape)).astype(np.float32),
                "rewards": rewards,
                "terminations": terms,
                "truncations": np.zeros(length, dtype=bool),
            }
        )
    return episodes


CONFIGS: dict[str, dict[str, Any]] = {
    "d4rl_like": {"pixels": False, "dim": 3, "levels": 2, "bins": 7},
    "rlbench_like_state": {"pixels": False, "dim": 8, "levels": 3, "bins": 5},
    "rlbench_like_pixels": {"pixels": True, "dim": 8, "levels": 3, "bins": 5},
}


def build(algo: type[ARSQ] | type[CQN], cfg: dict[str, Any], batch: int, args: argparse.Namespace) -> Any:
    env = PixelEnv(cfg["dim"]) if cfg["pixels"] else toy.FineReachEnv(dim=cfg["dim"])
    policy = "CnnPolicy" if cfg["pixels"] else "MlpPolicy"
    model = algo(
        policy,
        env,
        levels=cfg["levels"],
        bins=cfg["bins"],
        batch_size=batch,
        demo_batch_size=batch,
        buffer_size=10_000,
        policy_kwargs={"net_arch": list(args.net_arch)},
        seed=0,
    )
    episodes = random_episodes(env, 4 if cfg["pixels"] else 20, 25, seed=0)
    model.add_demonstrations(episodes, as_demos=True)
    model.set_logger(configure(None, []))
    return model, env


def per_call_ms(fn: Callable[[], Any], n: int) -> float:
    start = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - start) / n * 1000.0


class OpCounter(TorchDispatchMode):
    """Counts the ATen operators a call dispatches (about one kernel launch each)."""

    def __init__(self) -> None:
        super().__init__()
        self.count = 0

    def __torch_dispatch__(self, func: Any, types: Any, args: Any = (), kwargs: Any = None) -> Any:
        self.count += 1
        return func(*args, **(kwargs or {}))


def work(fn: Callable[[], Any]) -> dict[str, float]:
    """Machine-independent size of one call: matmul and conv GFLOPs (forward and backward) and ATen ops."""
    with FlopCounterMode(display=False) as flops:
        fn()
    with OpCounter() as ops:
        fn()
    return {"gflops": flops.get_total_flops() / 1e9, "aten_ops": float(ops.count)}


def bench_config(name: str, args: argparse.Namespace) -> dict[str, Any]:
    """Interleaved rounds over the variants: ARSQ (default ``lookahead=1`` acting) and CQN, eager
    and with ``compile_acting``; ARSQ acting position by position (``lookahead=0``); updates in
    fp32 and with ``mixed_precision=True`` (bf16)."""
    cfg = CONFIGS[name]
    batch = args.pixel_batch if cfg["pixels"] else args.batch
    models = {algo.__name__: build(algo, cfg, batch, args) for algo in (ARSQ, CQN)}
    n_infer = args.infer_calls // (4 if cfg["pixels"] else 1)
    n_train = args.train_calls // (4 if cfg["pixels"] else 1)
    obs = {k: env.observation_space.sample() for k, (_, env) in models.items()}
    arsq = models["ARSQ"][0]

    calls: dict[str, tuple[Callable[[], Any], int]] = {}
    for key, (model, _) in models.items():
        o = obs[key]
        calls[f"{key}/infer"] = (lambda m=model, o=o: m.predict(o), n_infer)
        calls[f"{key}/infer_det"] = (lambda m=model, o=o: m.predict(o, deterministic=True), n_infer)
        for mode in ("infer", "infer_det"):
            calls[f"{key}/{mode}_compiled"] = (
                with_setting(model.policy, "compile_acting", True, calls[f"{key}/{mode}"][0]),
                n_infer,
            )
    for mode in ("infer", "infer_det"):
        calls[f"ARSQ/{mode}_lookahead0"] = (
            with_setting(arsq.policy, "lookahead", 0, calls[f"ARSQ/{mode}"][0]),
            n_infer,
        )
    for key, (model, _) in models.items():
        train = lambda m=model: m.train(1, batch)  # noqa: E731
        calls[f"{key}/train"] = (train, n_train)
        calls[f"{key}/train_bf16"] = (with_setting(model, "mixed_precision", True, train), n_train)
    warmup_s = {}
    for key, (fn, _) in calls.items():  # warm-up; for the compiled variants this is the compilation
        start = time.perf_counter()
        fn()
        warmup_s[key] = time.perf_counter() - start
    samples: dict[str, list[float]] = {k: [] for k in calls}
    load = [os.getloadavg()]
    for _ in range(args.rounds):
        for key, (fn, n) in calls.items():
            samples[key].append(per_call_ms(fn, n))
    load.append(os.getloadavg())
    # What each call does, independent of the machine's speed (eager, fp32).
    sizes = {key: work(calls[key][0]) for key in ("ARSQ/infer", "CQN/infer", "ARSQ/train", "CQN/train")}
    med = {k: statistics.median(v) for k, v in samples.items()}
    ratio = {
        m: med[f"ARSQ/{m}"] / med[f"CQN/{m.replace('_lookahead0', '')}"]
        for m in (
            "infer",
            "infer_det",
            "infer_lookahead0",
            "infer_det_lookahead0",
            "infer_compiled",
            "infer_det_compiled",
            "train",
            "train_bf16",
        )
    }
    params = {k: sum(p.numel() for p in m.policy.parameters() if p.requires_grad) for k, (m, _) in models.items()}
    return {
        "config": name,
        **cfg,
        "batch_online_plus_demo": [batch, batch],
        "median_ms": med,
        "ratio_arsq_over_cqn": ratio,
        "work_per_call": sizes,
        "first_call_s": warmup_s,
        "rounds_ms": samples,
        "trainable_params": params,
        "loadavg_start_end": load,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--configs", nargs="+", default=list(CONFIGS), choices=list(CONFIGS))
    parser.add_argument("--net-arch", type=int, nargs="+", default=[512, 512, 512])
    add_numbers(parser, batch=256, pixel_batch=32, rounds=5, infer_calls=200, train_calls=8, threads=1)
    parser.add_argument("--out", default="arsq_cost")
    args = parser.parse_args()
    th.set_num_threads(args.threads)
    # A fresh compile cache, so that first_call_s of the compiled variants is a cold compilation.
    os.environ["TORCHINDUCTOR_CACHE_DIR"] = tempfile.mkdtemp(prefix="arsq_cost_inductor_")
    results = []
    for name in args.configs:
        res = bench_config(name, args)
        results.append(res)
        print(json.dumps({k: v for k, v in res.items() if k != "rounds_ms"}), flush=True)
    meta = run_meta(args)
    write_json(RESULTS / f"{args.out}.json", {"meta": meta, "results": results})
    lines = [
        "# ARSQ versus CQN: ms per inference and per gradient update (ARSQ paper Table 3)",
        "",
        f"Command: `{meta['command']}` (CPU, {meta['threads']} thread(s), torch {meta['torch']}, "
        f"{meta['cpu_count']} cores shared with other jobs; medians of {args.rounds} interleaved rounds)",
        "",
        "Inference: one `predict` of one observation, stochastic (as when collecting data) and "
        "deterministic; ARSQ acts with `lookahead=1` (default) and position by position (`lookahead=0`); "
        "compiled: both with `policy_kwargs={'compile_acting': True}` (torch.compile).",
        "",
        "| Config | action dims | L x B | ARSQ infer | CQN infer | ratio | ARSQ infer (det.) | CQN infer (det.) "
        "| ratio | ratio, lookahead=0 (stoch. / det.) | ARSQ compiled | CQN compiled | ratio | "
        "ratio compiled (det.) | ATen ops ARSQ / CQN | load avg (start -> end) |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in results:
        m, q, w, la = r["median_ms"], r["ratio_arsq_over_cqn"], r["work_per_call"], r["loadavg_start_end"]
        lines.append(
            f"| {r['config']} | {r['dim']} | {r['levels']} x {r['bins']} | {m['ARSQ/infer']:.2f} | "
            f"{m['CQN/infer']:.2f} | {q['infer']:.2f}x | {m['ARSQ/infer_det']:.2f} | {m['CQN/infer_det']:.2f} | "
            f"{q['infer_det']:.2f}x | {q['infer_lookahead0']:.2f}x / {q['infer_det_lookahead0']:.2f}x | "
            f"{m['ARSQ/infer_compiled']:.2f} | {m['CQN/infer_compiled']:.2f} | {q['infer_compiled']:.2f}x | "
            f"{q['infer_det_compiled']:.2f}x | {w['ARSQ/infer']['aten_ops']:.0f} / {w['CQN/infer']['aten_ops']:.0f} | "
            f"{la[0][0]:.2f} -> {la[1][0]:.2f} |"
        )
    lines += [
        "",
        "Training: one gradient update (`model.train(1, batch_size)`), fp32 and with `mixed_precision=True` (bf16).",
        "",
        "| Config | batch | ARSQ train | CQN train | ratio | ARSQ train bf16 | CQN train bf16 | ratio "
        "| GFLOP ARSQ / CQN (ratio) |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in results:
        m, q, w = r["median_ms"], r["ratio_arsq_over_cqn"], r["work_per_call"]
        fa, fc = w["ARSQ/train"]["gflops"], w["CQN/train"]["gflops"]
        lines.append(
            f"| {r['config']} | {r['batch_online_plus_demo'][0]} + {r['batch_online_plus_demo'][1]} | "
            f"{m['ARSQ/train']:.1f} | {m['CQN/train']:.1f} | {q['train']:.2f}x | {m['ARSQ/train_bf16']:.1f} | "
            f"{m['CQN/train_bf16']:.1f} | {q['train_bf16']:.2f}x | {fa:.1f} / {fc:.1f} ({fa / fc:.2f}x) |"
        )
    lines += [
        "",
        f"Same MLP widths {args.net_arch} (LayerNorm + SiLU) and features extractor for both. "
        "ATen ops: operators dispatched by one eager `predict` (about one kernel launch each). GFLOP: matmul "
        "and conv FLOPs of one update, forward and backward (`torch.utils.flop_counter`). "
        "Paper (RTX 3090): inference ARSQ 4.1 vs CQN 2.6 ms (D4RL), 32.1 vs 6.9 ms (RLBench); training "
        "12.2 vs 11.6 ms (D4RL), 290.5 vs 260.5 ms (RLBench).",
        "",
    ]
    (RESULTS / f"{args.out}.md").write_text("\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
