"""Small simulator-free tasks with scripted experts, for tests, quick starts and benchmarks.

``C2F/FineReach-v0``: a point in ``[-1, 1]^D`` moves by ``step_size * action`` per step and must
end within ``tolerance`` (per dimension) of a random target; reward 1 on success, which
terminates the episode, 0 otherwise. With ``step_size=0.1`` and ``tolerance=0.01`` the last
move must be accurate to 0.1 in action units. A single level of 5 bins moves the point on a
fixed lattice of spacing 0.04 around its start, so at best 25% of 2-D targets are reachable
(``(2 * 0.01 / 0.04) ** 2``); three levels of 5 bins (a 0.016 action grid) reach every target.
This is the kind of task where coarse-to-fine resolution matters (CQN paper, Table 1a).

``C2F/Precision-v0``: one step per episode. The observation is the target ``t``, drawn uniformly in
``[-0.8, 0.8]^D``; the action is the guess. Reward 1 (and termination) when ``|a_d - t_d| <
tolerance`` in every dimension, else 0 and the episode is truncated. The demos act exactly on
target, so the task is nearly supervised: it checks that the network resolves the target to the
finest level. With ``tolerance=0.03`` a single level of 5 bins (centroids 0.4 apart) hits almost
never, three levels (a 0.016 grid) every time.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from c2f_envs.tasks import FINE_REACH_ID, PRECISION_ID
from c2f_episodes import Episode

__all__ = [
    "FINE_REACH_ID",
    "PRECISION_ID",
    "FineReachEnv",
    "FineReachPlanner",
    "PrecisionEnv",
    "fine_reach_demos",
    "precision_demos",
]


class FineReachEnv(gym.Env):
    """Sparse-reward precision reaching.

    Observation: ``[position (D), target - position (D), clip((target - position) / step_size, -1, 1) (D)]``;
    the last part is the action that would reach the target in one step, so the task tests action
    resolution, not perception.

    :param dim: number of action dimensions ``D``
    :param step_size: displacement per unit action
    :param tolerance: success when ``|target - position| < tolerance`` in every dimension
    :param max_episode_steps: documented limit (the registered env wraps it in a TimeLimit)
    """

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        dim: int = 2,
        step_size: float = 0.1,
        tolerance: float = 0.01,
        max_episode_steps: int = 50,
        render_mode: str | None = None,
    ):
        self.render_mode = render_mode
        self.dim, self.step_size, self.tolerance = dim, step_size, tolerance
        self.max_episode_steps = max_episode_steps
        self.observation_space = spaces.Box(-2.0, 2.0, shape=(3 * dim,), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(dim,), dtype=np.float32)
        self._pos = np.zeros(dim)
        self._target = np.zeros(dim)

    def _obs(self) -> np.ndarray:
        offset = self._target - self._pos
        return np.concatenate([self._pos, offset, np.clip(offset / self.step_size, -1.0, 1.0)]).astype(np.float32)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self._pos = self.np_random.uniform(-0.5, 0.5, self.dim)
        self._target = self.np_random.uniform(-0.8, 0.8, self.dim)
        return self._obs(), {"is_success": False}

    def step(self, action: np.ndarray):
        action = np.clip(np.asarray(action, dtype=np.float64).reshape(self.dim), -1.0, 1.0)
        self._pos = np.clip(self._pos + self.step_size * action, -1.0, 1.0)
        success = bool(np.all(np.abs(self._target - self._pos) < self.tolerance))
        return self._obs(), float(success), success, False, {"is_success": success}

    def render(self) -> np.ndarray:
        """A 64x64 top view of the first two dimensions: the point in white, the target in red."""
        img = np.zeros((64, 64, 3), dtype=np.uint8)
        for xy, colour in ((self._target, (255, 0, 0)), (self._pos, (255, 255, 255))):
            col, row = (np.clip((xy[:2] + 1) / 2 * 63, 0, 63)).astype(int).tolist() + [0] * (2 - min(2, self.dim))
            img[max(row - 1, 0) : row + 2, max(col - 1, 0) : col + 2] = colour
        return img

    def expert_action(self) -> np.ndarray:
        """Proportional controller: cover half of the remaining offset per step (at most one full step).

        Halving the error gives demonstrations with actions of every size, not only saturated ones.
        """
        return np.clip(0.5 * (self._target - self._pos) / self.step_size, -1.0, 1.0).astype(np.float32)


class FineReachPlanner:
    """Runs the expert of :class:`FineReachEnv` in a copy of an env; the interface of the suite's planners.

    :param base: the unwrapped env whose settings are copied
    :param limit: the episode's step limit
    """

    def __init__(self, base: FineReachEnv, limit: int) -> None:
        self.limit = limit
        self.env = FineReachEnv(base.dim, base.step_size, base.tolerance, base.max_episode_steps)

    def _run(self, seed: int, perturb: Callable[[np.ndarray], np.ndarray] | None) -> tuple[np.ndarray, bool]:
        self.env.reset(seed=seed)
        actions = []
        for _ in range(self.limit):
            action = self.env.expert_action()
            if perturb is not None:
                action = perturb(action)
            _, _, terminated, _, _ = self.env.step(action)
            actions.append(action)
            if terminated:
                return np.stack(actions), True
        return np.stack(actions), False

    def plan(self, seed: int) -> np.ndarray | None:
        """The expert's actions from ``reset(seed=seed)`` if they reach the target in time, else ``None``."""
        actions, success = self._run(seed, None)
        return actions if success else None

    def rollout(self, seed: int, perturb: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
        """The expert's actions, each passed through ``perturb`` before its step, to the limit or success."""
        return self._run(seed, perturb)[0]

    def close(self) -> None:
        self.env.close()


def fine_reach_demos(n_episodes: int, seed: int = 0, **env_kwargs: Any) -> list[Episode]:
    """Successful scripted episodes of ``C2F/FineReach-v0`` (Minari layout), reset seeds ``seed``, ``seed + 1``, ...

    :func:`c2f_envs.generate_demos` on the toy task (its planner is :class:`FineReachPlanner`). Observations
    are single frames whatever ``frame_stack`` says (the replay buffer stacks them).
    """
    from c2f_envs.demos import generate_demos

    return generate_demos(FINE_REACH_ID, n_episodes, seed=seed, **env_kwargs)


class PrecisionEnv(gym.Env):
    """One-step precision task: hit a target given in the observation (see the module docstring).

    :param dim: number of action dimensions ``D``
    :param tolerance: success when ``|a_d - t_d| < tolerance`` in every dimension
    :param target_range: targets are drawn uniformly in ``[-target_range, target_range]^D``
    """

    metadata: dict[str, Any] = {"render_modes": [], "render_fps": 1}

    def __init__(self, dim: int = 3, tolerance: float = 0.03, target_range: float = 0.8, render_mode: None = None):
        if not 0.0 < target_range <= 1.0:
            raise ValueError(f"target_range must be in (0, 1] (actions are in [-1, 1]), got {target_range}")
        self.render_mode = render_mode
        self.dim, self.tolerance, self.target_range = dim, tolerance, target_range
        self.observation_space = spaces.Box(-1.0, 1.0, shape=(dim,), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(dim,), dtype=np.float32)
        self._target = np.zeros(dim, dtype=np.float32)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self._target = self.np_random.uniform(-self.target_range, self.target_range, self.dim).astype(np.float32)
        return self._target.copy(), {"is_success": False}

    def step(self, action: np.ndarray):
        action = np.clip(np.asarray(action, dtype=np.float64).reshape(self.dim), -1.0, 1.0)
        success = bool(np.all(np.abs(action - self._target) < self.tolerance))
        # A miss ends the episode by truncation (the registered one-step time limit), a hit by termination.
        return self._target.copy(), float(success), success, False, {"is_success": success}

    def expert_action(self) -> np.ndarray:
        """The target itself."""
        return self._target.copy()


def precision_demos(n_episodes: int, seed: int = 0, **env_kwargs: Any) -> list[Episode]:
    """``n_episodes`` one-step episodes of ``C2F/Precision-v0`` acting exactly on target.

    Reset seeds ``seed, seed + 1, ...``; the benchmark evaluates on seeds below 100,000 and draws demos above.
    """
    from c2f_envs.demos import record_episode

    env_kwargs.pop("frame_stack", None)
    env = gym.make(PRECISION_ID, **env_kwargs)
    base = env.unwrapped
    assert isinstance(base, PrecisionEnv)
    episodes = []
    for ep_seed in range(seed, seed + n_episodes):
        env.reset(seed=ep_seed)
        episodes.append(record_episode(env, ep_seed, base.expert_action()[None]))
    env.close()
    return episodes
