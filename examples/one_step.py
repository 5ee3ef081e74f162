"""One-step tasks with a known reward landscape, for offline analyses of Q decomposition.

The agent sees a constant observation (:func:`constant_obs`), picks a 2-D action in ``[-1, 1]^2``, gets
``reward(action)`` and the episode terminates, so the true Q-function is the reward
landscape. Used by ``motivating_example.py`` (ARSQ paper, Fig. 1 and appendix C.1), by
``benchmarks/arsq_error_analysis.py`` (appendix G, Table 4) and by the tests.

Reference: Liu et al., "Learning from Suboptimal Data in Continuous Control via
Auto-Regressive Soft Q-Network" (ARSQ, 2025), appendices C.1 and G.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

RewardFn = Callable[[np.ndarray], np.ndarray]


def constant_obs(n: int | None = None) -> np.ndarray:
    """The constant observation (``[1]``), or ``n`` rows of it. Not zero: the networks' feature
    trunks are bias-free linears followed by a layer norm (as in the authors' code), which map a
    zero input to a zero feature vector and would leave the critics no observation offset."""
    return np.ones(1 if n is None else (n, 1), dtype=np.float32)


class OneStepEnv(gym.Env):
    """Constant observation, one 2-D action, reward from ``reward_fn``, then termination.

    :param reward_fn: ``[N, 2] -> [N]`` reward of actions in ``[-1, 1]^2``
    """

    def __init__(self, reward_fn: RewardFn) -> None:
        self.reward_fn = reward_fn
        self.observation_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        return constant_obs(), {}

    def step(self, action: np.ndarray):
        reward = float(self.reward_fn(np.asarray(action, dtype=np.float64).reshape(1, 2))[0])
        return constant_obs(), reward, True, False, {}


def one_step_episodes(actions: np.ndarray, rewards: np.ndarray) -> list[dict[str, Any]]:
    """Terminal one-step episodes in the Minari layout, one per ``(action, reward)`` row."""
    obs = constant_obs(2)
    return [
        {
            "observations": obs,
            "actions": np.asarray(a, dtype=np.float32).reshape(1, 2),
            "rewards": np.asarray([r], dtype=np.float32),
            "terminations": np.array([True]),
            "truncations": np.array([False]),
        }
        for a, r in zip(actions, rewards, strict=True)
    ]


# --- Fig. 1: one rare optimal mode, frequent suboptimal ones ---------------------------------
#: Mode centres, rewards and how often the dataset holds each (appendix C.1: optimal r = 1 is
#: rare; r = 0.1 and r = -1 are more frequent). Each mode fills its own quadrant.
MOTIVATING_MODES: list[tuple[tuple[float, float], float, float]] = [
    ((0.5, 0.5), 1.0, 0.10),  # optimal, rare
    ((-0.5, -0.5), 0.1, 0.40),  # suboptimal, frequent
    ((0.5, -0.5), -1.0, 0.25),  # bad
    ((-0.5, 0.5), -1.0, 0.25),  # bad
]


def motivating_reward(actions: np.ndarray) -> np.ndarray:
    """Reward of the quadrant each action falls in."""
    actions = np.asarray(actions).reshape(-1, 2)
    rewards = np.empty(len(actions))
    for (cx, cy), r, _ in MOTIVATING_MODES:
        rewards[(np.sign(actions[:, 0]) == np.sign(cx)) & (np.sign(actions[:, 1]) == np.sign(cy))] = r
    return rewards


def motivating_dataset(n: int, seed: int = 0, spread: float = 0.35) -> tuple[np.ndarray, np.ndarray]:
    """``n`` actions drawn around the mode centres with the frequencies of :data:`MOTIVATING_MODES`."""
    rng = np.random.default_rng(seed)
    probs = np.array([p for *_, p in MOTIVATING_MODES])
    which = rng.choice(len(MOTIVATING_MODES), size=n, p=probs / probs.sum())
    centres = np.array([c for c, *_ in MOTIVATING_MODES])[which]
    actions = np.clip(centres + rng.uniform(-spread, spread, size=(n, 2)), -1.0, 1.0)
    return actions.astype(np.float32), motivating_reward(actions)


# --- Appendix G: a landscape with one optimal, two suboptimal and two negative modes ----------
#: ``(centre, height, width)`` of Gaussian bumps; the optimum (height 10) is narrow.
ERROR_ANALYSIS_BUMPS: list[tuple[tuple[float, float], float, float]] = [
    ((0.55, 0.55), 10.0, 0.20),  # optimal
    ((-0.55, 0.45), 6.0, 0.30),  # suboptimal
    ((0.45, -0.55), 6.0, 0.30),  # suboptimal
    ((-0.5, -0.5), -8.0, 0.30),  # negative
    ((0.0, 0.0), -6.0, 0.20),  # negative
]


def error_analysis_reward(actions: np.ndarray) -> np.ndarray:
    """Sum of the bumps of :data:`ERROR_ANALYSIS_BUMPS`: the true Q-function of the task."""
    actions = np.asarray(actions, dtype=np.float64).reshape(-1, 2)
    total = np.zeros(len(actions))
    for centre, height, width in ERROR_ANALYSIS_BUMPS:
        sq = ((actions - np.asarray(centre)) ** 2).sum(axis=1)
        total += height * np.exp(-sq / (2 * width**2))
    return total


def uniform_dataset(reward_fn: RewardFn, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """``n`` uniform actions on ``[-1, 1]^2`` and their rewards."""
    actions = np.random.default_rng(seed).uniform(-1.0, 1.0, size=(n, 2)).astype(np.float32)
    return actions, reward_fn(actions)
