"""The episode type shared by ``c2f_envs`` and ``sb3_c2f``: the Minari layout, and a recorder for it.

One place for both packages: the envs record episodes, the algorithms validate, store and replay
them (``sb3_c2f.common.demos`` re-exports both names). It lives here, next to the envs, because
``import c2f_envs`` must stay cheap (numpy and gymnasium only, no torch, no simulator).

An episode of ``T`` transitions holds

- ``observations``: ``T + 1`` rows, the reset observation first (an array, or a dict of arrays for
  Dict spaces). Frame-stacked envs are recorded with single frames: the replay buffer rebuilds the
  stacks (``sb3_c2f.DemoReplayBuffer(frame_stack=K)``), so one recording serves every ``K``;
- ``actions``: ``[T, act_dim]`` float32, in env units;
- ``rewards`` ``[T]`` float32, ``terminations`` and ``truncations`` ``[T]`` bool;
- optional ``infos`` (a dict of ``[T]`` arrays, e.g. ``is_success``) and ``seed``, the reset seed
  that replays the episode (``env.reset(seed=ep["seed"])`` then ``ep["actions"]`` in order).
"""

from __future__ import annotations

from typing import Any, TypedDict

import numpy as np


class Episode(TypedDict, total=False):
    """One episode in the Minari layout (see the module docstring); plain dicts with these keys qualify."""

    observations: np.ndarray | dict[str, np.ndarray]
    actions: np.ndarray
    rewards: np.ndarray
    terminations: np.ndarray
    truncations: np.ndarray
    infos: dict[str, np.ndarray]
    seed: int | None


def _stack_observations(observations: list[Any]) -> np.ndarray | dict[str, np.ndarray]:
    if isinstance(observations[0], dict):
        return {key: np.stack([o[key] for o in observations]) for key in observations[0]}
    return np.stack(observations)


class EpisodeRecorder:
    """Collects one episode's transitions in the Minari layout.

    :param first_obs: the observation returned by ``reset``
    :param seed: the reset seed (``None`` if the reset was not seeded)
    """

    def __init__(self, first_obs: Any, seed: int | None) -> None:
        self.seed = seed
        self.observations = [first_obs]
        self.actions: list[np.ndarray] = []
        self.rewards: list[float] = []
        self.terminations: list[bool] = []
        self.truncations: list[bool] = []
        self.successes: list[bool] = []

    def add(self, obs: Any, action: np.ndarray, reward: float, terminated: bool, truncated: bool, info: dict) -> None:
        """Record one step: the observation ``step`` returned and what led to it."""
        self.observations.append(obs)
        self.actions.append(np.asarray(action, dtype=np.float32))
        self.rewards.append(float(reward))
        self.terminations.append(bool(terminated))
        self.truncations.append(bool(truncated))
        self.successes.append(bool(info.get("is_success", False)))

    def episode(self) -> Episode:
        """The recorded steps as an :class:`Episode`."""
        return {
            "observations": _stack_observations(self.observations),
            "actions": np.stack(self.actions).astype(np.float32),
            "rewards": np.asarray(self.rewards, dtype=np.float32),
            "terminations": np.asarray(self.terminations, dtype=bool),
            "truncations": np.asarray(self.truncations, dtype=bool),
            "infos": {"is_success": np.asarray(self.successes, dtype=bool)},
            "seed": None if self.seed is None else int(self.seed),
        }
