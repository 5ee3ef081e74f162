"""Q-prediction error of action decompositions (ARSQ paper, appendix G, Table 4).

A one-step task with a known Q landscape (``examples/one_step.py``: one optimal, two
suboptimal and two negative Gaussian modes). Each method trains offline on 2,000 uniform
samples and is scored on 1,000 other uniform samples by the squared error between its Q
estimate (``model.q_value``) and the true reward, over three seeds. Methods, all with the
same backbone widths, optimizer, batch and number of updates:

- ``independent``: CQN with one level of ``B ** L`` bins and a scalar critic: one Q per
  dimension, ``Q(a) = mean_d Q_d(a_d)`` (the paper's "independent decomposition");
- ``cqn_c2f``: CQN with the same ``L x B`` coarse-to-fine grid as ARSQ (coarser levels of
  all dimensions condition the finer ones), scalar critic;
- ``arsq_no_c2f``: ARSQ with one level of ``B ** L`` bins (dimensional conditioning only);
- ``arsq``: ARSQ with ``L`` levels of ``B`` bins.

Usage::

    python benchmarks/arsq_error_analysis.py --seeds 0 1 2

Results: ``benchmarks/results/arsq_error_analysis.json`` and ``.md``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch as th

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "examples"))

from _shared import RESULTS, add_numbers, run_meta, write_json  # noqa: E402
from one_step import OneStepEnv, constant_obs, error_analysis_reward, one_step_episodes, uniform_dataset  # noqa: E402

from sb3_c2f import ARSQ, CQN  # noqa: E402

METHODS = ("independent", "cqn_c2f", "arsq_no_c2f", "arsq")


def build(method: str, levels: int, bins: int, args: argparse.Namespace, seed: int) -> ARSQ | CQN:
    common: dict[str, Any] = {
        "learning_rate": args.lr,
        "batch_size": args.batch_size,
        "weight_decay": 0.0,
        "rl_coef": 1.0,
        "n_steps": 1,
        "buffer_size": args.n_train,
        "act_with": "online",
        "policy_kwargs": {"net_arch": list(args.net_arch), "optimizer_class": th.optim.Adam},
        "seed": seed,
    }
    env = OneStepEnv(error_analysis_reward)
    if method == "independent":
        return CQN("MlpPolicy", env, levels=1, bins=bins**levels, distributional=False, bc_loss="margin", **common)
    if method == "cqn_c2f":
        return CQN("MlpPolicy", env, levels=levels, bins=bins, distributional=False, bc_loss="margin", **common)
    if method == "arsq_no_c2f":
        return ARSQ("MlpPolicy", env, levels=1, bins=bins**levels, alpha=args.alpha, **common)
    return ARSQ("MlpPolicy", env, levels=levels, bins=bins, alpha=args.alpha, **common)


def run(method: str, seed: int, args: argparse.Namespace) -> dict[str, Any]:
    th.manual_seed(seed)
    train_a, train_r = uniform_dataset(error_analysis_reward, args.n_train, seed=seed)
    test_a, test_r = uniform_dataset(error_analysis_reward, args.n_test, seed=10_000 + seed)
    model = build(method, args.levels, args.bins, args, seed)
    model.add_demonstrations(one_step_episodes(train_a, train_r), as_demos=False)
    start = time.perf_counter()
    model.pretrain(args.updates, log_interval=args.updates)
    seconds = time.perf_counter() - start
    obs = constant_obs(args.n_test)
    pred = model.q_value(obs, test_a)
    err = pred - test_r
    greedy, _ = model.predict(constant_obs(), deterministic=True)
    return {
        "method": method,
        "seed": seed,
        "mse": float(np.mean(err**2)),
        "mae": float(np.mean(np.abs(err))),
        "greedy_action": greedy.tolist(),
        "greedy_reward": float(error_analysis_reward(greedy)[0]),
        "train_seconds": seconds,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--methods", nargs="+", default=list(METHODS), choices=METHODS)
    add_numbers(parser, levels=3, bins=5, alpha=0.01, updates=2000, batch_size=256, lr=1e-3)
    parser.add_argument("--net-arch", type=int, nargs="+", default=[256, 256])
    add_numbers(parser, n_train=2000, n_test=1000)
    parser.add_argument("--out", default="arsq_error_analysis")
    args = parser.parse_args()
    th.set_num_threads(1)

    rows = []
    for seed in args.seeds:
        for method in args.methods:
            row = run(method, seed, args)
            rows.append(row)
            print(json.dumps(row), flush=True)
    summary = {}
    for method in args.methods:
        mse = np.array([r["mse"] for r in rows if r["method"] == method])
        mae = np.array([r["mae"] for r in rows if r["method"] == method])
        summary[method] = {
            "mse_mean": float(mse.mean()),
            "mse_std": float(mse.std()),
            "mae_mean": float(mae.mean()),
            "mae_std": float(mae.std()),
        }
    true_max = float(error_analysis_reward(np.array([[0.55, 0.55]]))[0])
    test_min = float(error_analysis_reward(uniform_dataset(error_analysis_reward, args.n_test, 10_000)[0]).min())
    meta = run_meta(args, loadavg_end=os.getloadavg(), true_q_range_on_test=[test_min, true_max])
    write_json(RESULTS / f"{args.out}.json", {"meta": meta, "summary": summary, "runs": rows})
    labels = {
        "independent": f"Independent decomposition (CQN, 1 x {args.bins**args.levels} bins, scalar)",
        "cqn_c2f": f"CQN coarse-to-fine ({args.levels} x {args.bins}, scalar)",
        "arsq_no_c2f": f"ARSQ w/o coarse-to-fine (1 x {args.bins**args.levels} bins)",
        "arsq": f"ARSQ ({args.levels} x {args.bins})",
    }
    lines = [
        "# Q-prediction error on a one-step task (ARSQ paper appendix G, Table 4)",
        "",
        f"Command: `{meta['command']}`",
        "",
        f"{args.n_train} uniform training samples, {args.n_test} uniform test samples, seeds {args.seeds}, "
        f"{args.updates} updates of batch {args.batch_size}, MLP {args.net_arch}, Adam lr {args.lr}, "
        f"ARSQ alpha {args.alpha}. Error = squared error of `q_value` against the true Q (the reward) "
        "on the test samples, mean +- std over seeds.",
        "",
        "| Method | MSE | MAE |",
        "| --- | --- | --- |",
    ]
    for method in args.methods:
        s = summary[method]
        mse, mae = f"{s['mse_mean']:.3f} +- {s['mse_std']:.3f}", f"{s['mae_mean']:.3f} +- {s['mae_std']:.3f}"
        lines.append(f"| {labels[method]} | {mse} | {mae} |")
    lines += ["", f"Load average at the end: {tuple(round(x, 2) for x in meta['loadavg_end'])}", ""]
    (RESULTS / f"{args.out}.md").write_text("\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
