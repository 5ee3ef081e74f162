"""The ARSQ paper's motivating example (Fig. 1, appendix C.1): independent versus
auto-regressive Q decomposition on a one-step task with a rare optimal mode.

The dataset has four quadrant modes: the optimal one (reward 1) holds 10% of the rows, a
suboptimal one (0.1) 40% and two bad ones (-1) 25% each. Scoring each action dimension on
its own (CQN) averages over the other dimension, so both dimensions prefer the frequent
suboptimal side; ARSQ scores the second dimension given the first and finds the optimum.

Usage::

    python examples/motivating_example.py            # the paper's 1 level x 2 bins
    python examples/motivating_example.py --levels 3 --bins 5 --updates 3000

Both algorithms train offline on the same data (``add_demonstrations(..., as_demos=False)``:
plain offline data, no BC) with the same network widths, optimizer and number of updates.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch as th

sys.path.insert(0, str(Path(__file__).parent))

from one_step import OneStepEnv, constant_obs, motivating_dataset, motivating_reward, one_step_episodes  # noqa: E402

from sb3_c2f import ARSQ, CQN  # noqa: E402


def train_offline(
    algo: type[ARSQ] | type[CQN],
    levels: int = 1,
    bins: int = 2,
    updates: int = 300,
    n_data: int = 500,
    net_arch: tuple[int, ...] = (32, 32),
    learning_rate: float = 3e-3,
    batch_size: int = 64,
    seed: int = 0,
) -> ARSQ | CQN:
    """Train ``algo`` on the motivating dataset only, with matched settings for both algorithms."""
    kwargs = {"alpha": 0.01} if algo is ARSQ else {"v_min": -1.5, "v_max": 1.5}
    model = algo(
        "MlpPolicy",
        OneStepEnv(motivating_reward),
        levels=levels,
        bins=bins,
        learning_rate=learning_rate,
        batch_size=batch_size,
        rl_coef=1.0,
        weight_decay=0.0,
        n_steps=1,
        buffer_size=n_data,
        act_with="online",
        policy_kwargs={"net_arch": list(net_arch)},
        seed=seed,
        **kwargs,
    )
    actions, rewards = motivating_dataset(n_data, seed=seed)
    model.add_demonstrations(one_step_episodes(actions, rewards), as_demos=False)
    model.pretrain(updates, log_interval=updates)
    return model


def greedy_action(model: ARSQ | CQN) -> np.ndarray:
    action, _ = model.predict(constant_obs(), deterministic=True)
    return action


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--levels", type=int, default=1)
    parser.add_argument("--bins", type=int, default=2)
    parser.add_argument("--updates", type=int, default=300)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    args = parser.parse_args()
    th.set_num_threads(1)
    print(f"levels={args.levels} bins={args.bins} updates={args.updates}")
    print("dataset modes: (+,+) r=1 (10%), (-,-) r=0.1 (40%), (+,-) and (-,+) r=-1 (25% each)")
    quadrants = np.array([[0.5, 0.5], [-0.5, -0.5], [0.5, -0.5], [-0.5, 0.5]], dtype=np.float32)
    for algo in (CQN, ARSQ):
        for seed in args.seeds:
            model = train_offline(algo, args.levels, args.bins, args.updates, seed=seed)
            action = greedy_action(model)
            reward = motivating_reward(action)[0]
            q = model.q_value(constant_obs(4), quadrants)
            print(
                f"{algo.__name__:4s} seed {seed}: deterministic action ({action[0]:+.2f}, {action[1]:+.2f}) "
                f"reward {reward:+.1f} {'(optimal mode)' if reward == 1.0 else '(not optimal)'}; "
                f"Q at the mode centres (+,+) {q[0]:+.2f} (-,-) {q[1]:+.2f} (+,-) {q[2]:+.2f} (-,+) {q[3]:+.2f}"
            )


if __name__ == "__main__":
    main()
