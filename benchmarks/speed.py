"""Update and inference speed of CQN against SB3's SAC, in one run on this CPU.

Both use a 512x512 MLP (CQN in fp32, and with ``mixed_precision=True``) and a total batch of 512
(CQN: 256 online + 256 demo rows; SAC: 512).
Measurements of the two algorithms are interleaved in blocks so that any other load on the
machine affects both alike; the load average is recorded with the results.

Usage::

    python benchmarks/speed.py                  # writes benchmarks/results/speed.json

"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from stable_baselines3 import SAC

import c2f_envs.toy as toy
from sb3_c2f import CQN

RESULTS = Path(__file__).parent / "results"


def fill(model: Any, n: int) -> None:
    """Put ``n`` random transitions into the model's online buffer."""
    model.learning_starts = n + 1
    model.learn(n)


def time_updates(model: Any, batch_size: int, n: int) -> float:
    start = time.perf_counter()
    model.train(gradient_steps=n, batch_size=batch_size)
    return (time.perf_counter() - start) / n * 1000


def time_predict(model: Any, obs: np.ndarray, n: int) -> float:
    start = time.perf_counter()
    for _ in range(n):
        model.predict(obs, deterministic=False)
    return (time.perf_counter() - start) / n * 1000


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--dims", type=int, nargs="+", default=[2, 8], help="action dimensions of FineReach")
    parser.add_argument("--blocks", type=int, default=5)
    parser.add_argument("--updates-per-block", type=int, default=20)
    parser.add_argument("--predicts", type=int, default=500)
    args = parser.parse_args()
    results: dict[str, Any] = {
        "torch_threads": th.get_num_threads(),
        "cpu": platform.processor() or platform.machine(),
        "loadavg_start": os.getloadavg(),
        "per_task": {},
    }
    for dim in args.dims:
        kwargs = {"dim": dim}
        demos = toy.fine_reach_demos(10, dim=dim)
        cqn, cqn_bf16 = (
            CQN(
                "MlpPolicy",
                toy.FineReachEnv(**kwargs),
                demonstrations=demos,
                batch_size=256,
                demo_batch_size=256,
                policy_kwargs={"net_arch": [512, 512]},
                mixed_precision=mixed,
                seed=0,
            )
            for mixed in (False, True)
        )
        sac = SAC(
            "MlpPolicy", toy.FineReachEnv(**kwargs), batch_size=512, policy_kwargs={"net_arch": [512, 512]}, seed=0
        )
        for model in (cqn, cqn_bf16, sac):
            fill(model, 1000)
        # Warm-up, then interleaved blocks.
        time_updates(cqn, 256, 3)
        time_updates(cqn_bf16, 256, 3)
        time_updates(sac, 512, 3)
        cqn_ms, bf16_ms, sac_ms = [], [], []
        for _ in range(args.blocks):
            cqn_ms.append(time_updates(cqn, 256, args.updates_per_block))
            bf16_ms.append(time_updates(cqn_bf16, 256, args.updates_per_block))
            sac_ms.append(time_updates(sac, 512, args.updates_per_block))
        obs = cqn.observation_space.sample()
        time_predict(cqn, obs, 20)
        cqn_pred = [time_predict(cqn, obs, args.predicts // args.blocks) for _ in range(args.blocks)]
        sac_pred = [time_predict(sac, obs, args.predicts // args.blocks) for _ in range(args.blocks)]
        entry = {
            "action_dim": dim,
            "cqn_update_ms_median": float(np.median(cqn_ms)),
            "sac_update_ms_median": float(np.median(sac_ms)),
            "cqn_update_ms_blocks": cqn_ms,
            "sac_update_ms_blocks": sac_ms,
            "cqn_bf16_update_ms_median": float(np.median(bf16_ms)),
            "cqn_bf16_update_ms_blocks": bf16_ms,
            "cqn_over_sac": float(np.median(cqn_ms) / np.median(sac_ms)),
            "cqn_bf16_over_sac": float(np.median(bf16_ms) / np.median(sac_ms)),
            "cqn_predict_ms_median": float(np.median(cqn_pred)),
            "sac_predict_ms_median": float(np.median(sac_pred)),
        }
        results["per_task"][f"FineReach-dim{dim}"] = entry
        print(json.dumps(entry), flush=True)
    results["loadavg_end"] = os.getloadavg()
    RESULTS.mkdir(parents=True, exist_ok=True)
    path = RESULTS / "speed.json"
    path.write_text(json.dumps(results, indent=2))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
