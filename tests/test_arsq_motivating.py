"""The ARSQ paper's motivating example (Fig. 1, appendix C.1), as a fast deterministic test.

A one-step task whose dataset holds a rare optimal mode and frequent suboptimal ones. After
offline training on it, ARSQ's deterministic action lies in the optimal mode and CQN's
(independent dimensions) does not. Tiny networks, 300 updates, 1 level x 2 bins (as in the
paper's figure); ``examples/motivating_example.py`` runs the same code and prints the results.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "examples"))

from motivating_example import greedy_action, train_offline  # noqa: E402
from one_step import constant_obs, motivating_dataset, motivating_reward  # noqa: E402

from sb3_c2f import ARSQ, CQN  # noqa: E402

CENTRES = np.array([[0.5, 0.5], [-0.5, -0.5], [0.5, -0.5], [-0.5, 0.5]], dtype=np.float32)


def test_dataset_has_a_rare_optimal_mode():
    actions, rewards = motivating_dataset(500)
    frac = {r: float(np.mean(rewards == r)) for r in (1.0, 0.1, -1.0)}
    assert frac[1.0] < 0.15 and frac[0.1] > 0.3 and frac[-1.0] > 0.4
    # Per dimension, the positive side has the lower mean reward: what misleads independent scoring.
    for d in (0, 1):
        assert rewards[actions[:, d] > 0].mean() < rewards[actions[:, d] < 0].mean()


@pytest.mark.parametrize("seed", [0, 1])
def test_arsq_finds_the_rare_optimal_mode(seed):
    model = train_offline(ARSQ, seed=seed)
    assert motivating_reward(greedy_action(model))[0] == 1.0
    # The learnt Q = min_i (V_i + sum A_i) recovers every mode's reward.
    q = model.q_value(constant_obs(4), CENTRES)
    np.testing.assert_allclose(q, [1.0, 0.1, -1.0, -1.0], atol=0.1)


def test_cqn_with_independent_dimensions_misses_it():
    model = train_offline(CQN, seed=0)
    action = greedy_action(model)
    assert motivating_reward(action)[0] == 0.1
    assert np.all(action < 0)  # both dimensions on the frequent suboptimal side


@pytest.mark.slow
def test_three_levels_of_five_bins():
    """The same claim with the default 3 x 5 coarse-to-fine grid (about a minute on one core)."""
    arsq, cqn = (train_offline(algo, levels=3, bins=5, updates=1500, seed=0) for algo in (ARSQ, CQN))
    assert motivating_reward(greedy_action(arsq))[0] == 1.0
    assert motivating_reward(greedy_action(cqn))[0] != 1.0
