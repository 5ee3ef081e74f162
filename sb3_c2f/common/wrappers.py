"""Data-driven action scaling (CQN paper, appendix B; ARSQ follows it).

Coarse-to-fine agents spend their bins on ``[-1, 1]``. When demonstrations use only a
small part of the env's action range (joint deltas of a few milliradians, say), the
bins are wasted on actions nobody takes. :class:`DemoActionScaling` maps ``[-1, 1]`` onto
the range the demos actually use, widened by 20% on each side.
"""

from __future__ import annotations

from collections.abc import Sequence

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sb3_c2f.common.demos import Episode, validate_episode


def demo_action_bounds(
    episodes: Sequence[Episode],
    action_space: spaces.Box,
    widen: float = 0.2,
    keep_dims: Sequence[int] = (),
    min_width: float = 1e-6,
) -> tuple[np.ndarray, np.ndarray]:
    """Per-dimension bounds from demo actions: ``min - widen |min|`` and ``max + widen |max|``.

    The result is clipped to the env's bounds; ``keep_dims`` (e.g. ``(-1,)`` for a gripper)
    keep the env's own bounds, as do dimensions whose demo range is narrower than ``min_width``.
    """
    if not episodes:
        raise ValueError("Data-driven action scaling needs at least one demonstration episode")
    for i, ep in enumerate(episodes):
        validate_episode(ep, i)
    actions = np.concatenate(
        [np.asarray(ep["actions"], dtype=np.float64).reshape(len(ep["actions"]), -1) for ep in episodes]
    )
    if actions.shape[1:] != action_space.shape:
        raise ValueError(f"Demo actions have shape {actions.shape[1:]}, the env's action space is {action_space}")
    lo, hi = actions.min(axis=0), actions.max(axis=0)
    lo = np.maximum(lo - widen * np.abs(lo), action_space.low)
    hi = np.minimum(hi + widen * np.abs(hi), action_space.high)
    narrow = hi - lo < min_width
    lo = np.where(narrow, action_space.low, lo)
    hi = np.where(narrow, action_space.high, hi)
    for d in keep_dims:
        lo[d], hi[d] = action_space.low[d], action_space.high[d]
    return lo.astype(np.float32), hi.astype(np.float32)


class DemoActionScaling(gym.ActionWrapper):
    """Expose ``[-1, 1]^D`` actions that map linearly onto ``[low, high]`` of the wrapped env.

    Build it from demonstrations with :meth:`from_demos`, and pass the demos through
    :meth:`scale_episodes` so that they are expressed in the new action units.

    :param env: env with a bounded Box action space
    :param low: lower bounds in the env's units
    :param high: upper bounds in the env's units
    """

    def __init__(self, env: gym.Env, low: np.ndarray, high: np.ndarray) -> None:
        super().__init__(env)
        space = env.action_space
        if not isinstance(space, spaces.Box) or not (
            np.all(np.isfinite(space.low)) and np.all(np.isfinite(space.high))
        ):
            raise ValueError(f"DemoActionScaling needs a bounded Box action space, got {space}")
        self.low = np.asarray(low, dtype=np.float32).reshape(space.shape)
        self.high = np.asarray(high, dtype=np.float32).reshape(space.shape)
        if np.any(self.high <= self.low):
            raise ValueError("DemoActionScaling needs high > low in every dimension")
        self.action_space = spaces.Box(-1.0, 1.0, shape=space.shape, dtype=np.float32)

    @classmethod
    def from_demos(
        cls, env: gym.Env, episodes: Sequence[Episode], widen: float = 0.2, keep_dims: Sequence[int] = ()
    ) -> DemoActionScaling:
        """Wrap ``env`` with bounds taken from ``episodes`` (see :func:`demo_action_bounds`)."""
        low, high = demo_action_bounds(episodes, env.action_space, widen, keep_dims)  # type: ignore[arg-type]
        return cls(env, low, high)

    def action(self, action: np.ndarray) -> np.ndarray:
        action = np.clip(np.asarray(action, dtype=np.float32), -1.0, 1.0)
        return self.low + (action + 1.0) * 0.5 * (self.high - self.low)

    def reverse_action(self, action: np.ndarray) -> np.ndarray:
        scaled = 2.0 * (np.asarray(action, dtype=np.float32) - self.low) / (self.high - self.low) - 1.0
        return np.clip(scaled, -1.0, 1.0)

    def scale_episodes(self, episodes: Sequence[Episode]) -> list[Episode]:
        """Copies of ``episodes`` with actions expressed in this wrapper's ``[-1, 1]`` units."""
        return [{**ep, "actions": self.reverse_action(ep["actions"])} for ep in episodes]
