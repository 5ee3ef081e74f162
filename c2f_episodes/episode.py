"""The episode: the Minari layout, a recorder for it, and its validation.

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

from collections.abc import Mapping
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


_REQUIRED = ("observations", "actions", "rewards", "terminations", "truncations")


def _obs_len(obs: Any) -> int:
    if isinstance(obs, Mapping):
        lengths = {len(v) for v in obs.values()}
        if len(lengths) != 1:
            raise ValueError(f"Observation keys of an episode have different lengths: {sorted(lengths)}")
        return lengths.pop()
    return len(obs)


def episode_length(episode: Episode) -> int:
    """The number of steps ``T`` of ``episode`` (its actions; it has ``T + 1`` observations)."""
    return len(episode["actions"])


def validate_episode(episode: Episode, index: int = 0) -> None:
    """Check that ``episode`` follows the Minari layout (``T + 1`` observations, ``T`` of the rest)
    and that its observations, actions and rewards are finite.

    :raises ValueError: naming the episode, the key and the first step at fault
    """
    if not isinstance(episode, Mapping):
        raise TypeError(f"Episode {index} must be a dict with keys {_REQUIRED}, got {type(episode).__name__}")
    missing = [k for k in _REQUIRED if k not in episode]
    if missing:
        raise ValueError(f"Episode {index} lacks {missing}; an episode needs {list(_REQUIRED)} (Minari layout)")
    t = episode_length(episode)
    if t == 0:
        raise ValueError(f"Episode {index} has no transitions")
    if _obs_len(episode["observations"]) != t + 1:
        raise ValueError(
            f"Episode {index} has {t} actions but {_obs_len(episode['observations'])} observations; "
            f"it needs T + 1 = {t + 1} observations (the final observation included)"
        )
    for key in ("rewards", "terminations", "truncations"):
        if len(episode[key]) != t:
            raise ValueError(f"Episode {index}: {key} has {len(episode[key])} rows, expected {t} (one per action)")
    check_finite_episode(episode, index)


def check_finite_episode(episode: Episode, index: int = 0) -> None:
    """Reject NaN and inf in an episode's observations, actions and rewards (one pass over each array).

    A single NaN in a demonstration turns every loss it enters into NaN; found here, it is reported
    with its place before anything is trained on it.

    :raises ValueError: naming the episode, the key and the first step holding a non-finite value
    """
    for name in ("observations", "actions", "rewards"):
        found = first_non_finite(episode[name])  # type: ignore[literal-required]
        if found is None:
            continue
        key, step, count = found
        where = f"{name}[{key!r}]" if key is not None else name
        raise ValueError(
            f"Episode {index}: {where} hold a non-finite value (NaN or inf) at step {step} ({count} in all). "
            "Demonstrations and datasets must be finite: repair or drop that episode (or re-record it)."
        )


def info_success(info: Mapping[str, Any]) -> bool:
    """The success flag of one step's ``info``: ``is_success`` (SB3's key), else ``success`` (Meta-World's)."""
    return bool(info.get("is_success", info.get("success", False)))


def is_successful(episode: Episode) -> bool:
    """An episode counts as a success if ``infos['is_success']``/``['success']`` is set at any of its steps, or
    (without infos) it ended in a termination with positive reward.

    Any step, as Meta-World and robosuite count success: a sparse-reward task ends on its first success, so there
    the last step says the same; a dense-reward one runs to its time limit, and an episode that reached the goal
    and then left it still succeeded.
    """
    infos = episode.get("infos") or {}
    for key in ("is_success", "success"):
        if key in infos and len(infos[key]) > 0:
            return bool(np.any(infos[key]))
    return bool(np.asarray(episode["terminations"])[-1]) and float(np.asarray(episode["rewards"])[-1]) > 0


def first_non_finite(value: Any) -> tuple[str | None, int, int] | None:
    """Where a float array (or a dict of them) first holds NaN or inf.

    :return: ``(key, row, count)``: the dict key (``None`` for an array), the first row along the
        leading axis with a non-finite value and the number of non-finite values; ``None`` if all
        values are finite (integer and bool arrays always are)
    """
    items = value.items() if isinstance(value, Mapping) else [(None, value)]
    for key, arr in items:
        arr = np.asarray(arr)
        if arr.dtype.kind not in "fc" or np.isfinite(arr).all():
            continue
        bad = ~np.isfinite(arr)
        rows = bad.reshape(len(arr), -1).any(axis=1) if arr.ndim else bad.reshape(1)
        return key, int(np.argmax(rows)), int(bad.sum())
    return None
