"""Frame stacking of the suite's observations (``gym.make(env_id, frame_stack=K)``).

CQN stacks the last 8 observations for images and proprioception (Seo et al., "Continuous Control
with Coarse-to-fine Reinforcement Learning", 2024, Table 2c: 63.7% success with 1 frame, 77.5% with
8). As in the authors' code, the stack is filled with ``K`` copies of the reset observation and the
frames are concatenated along the channel axis, oldest first.
"""

from __future__ import annotations

import warnings
from collections import deque
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from c2f_episodes.frames import channel_axis


def _stack_box(space: spaces.Box, k: int, key: str | None) -> spaces.Box:
    shape = tuple(space.shape)
    axis = channel_axis(shape)
    if len(shape) == 3 and space.dtype == np.uint8 and k * shape[axis] >= min(np.delete(shape, axis)):
        warnings.warn(
            f"Stacking {k} frames of the image {key or 'observation'} of shape {shape} gives {k * shape[axis]} "
            "channels, not fewer than its height or width: SB3 tells channel-first from channel-last images by "
            "the smallest dimension and will misread the stack. Use larger images or fewer frames."
        )
    return spaces.Box(
        low=np.concatenate([space.low] * k, axis=axis),
        high=np.concatenate([space.high] * k, axis=axis),
        dtype=space.dtype,  # type: ignore[arg-type]
    )


def stacked_space(space: spaces.Space, k: int) -> spaces.Space:
    """The observation space of ``K`` stacked frames of ``space`` (a Box, or a Dict of Boxes)."""
    if isinstance(space, spaces.Dict):
        for key, sub in space.spaces.items():
            if not isinstance(sub, spaces.Box):
                raise ValueError(f"Frame stacking needs Box observations; key {key!r} is {sub}")
        return spaces.Dict({key: _stack_box(sub, k, key) for key, sub in space.spaces.items()})  # type: ignore[arg-type]
    if not isinstance(space, spaces.Box):
        raise ValueError(f"Frame stacking needs a Box or Dict observation space, got {space}")
    return _stack_box(space, k, None)


class FrameStack(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Stack the last ``frame_stack`` observations along the channel axis, oldest first.

    Images ``(H, W, C)`` become ``(H, W, K * C)`` (``(K * C, H, W)`` after SB3's
    ``VecTransposeImage``), vectors ``(d,)`` become ``(K * d,)``, each key of a Dict space is
    stacked on its own. At reset the stack holds ``K`` copies of the first observation (the
    authors' padding, which ``sb3_c2f.DemoReplayBuffer`` reproduces when it rebuilds stacks).

    :param env: the env to wrap
    :param frame_stack: number of frames ``K`` (readable as ``env.get_wrapper_attr("frame_stack")``
        and SB3's ``VecEnv.get_attr("frame_stack")``)
    """

    def __init__(self, env: gym.Env, frame_stack: int) -> None:
        if int(frame_stack) != frame_stack or frame_stack < 1:
            raise ValueError(f"frame_stack must be a positive int, got {frame_stack!r}")
        gym.utils.RecordConstructorArgs.__init__(self, frame_stack=int(frame_stack))
        gym.Wrapper.__init__(self, env)
        self.frame_stack = int(frame_stack)
        self.observation_space = stacked_space(env.observation_space, self.frame_stack)
        self._frames: deque[Any] = deque(maxlen=self.frame_stack)

    def _observation(self) -> Any:
        first = self._frames[0]
        if isinstance(first, dict):
            return {key: self._concat([f[key] for f in self._frames]) for key in first}
        return self._concat(list(self._frames))

    @staticmethod
    def _concat(frames: list[np.ndarray]) -> np.ndarray:
        arrays = [np.asarray(f) for f in frames]
        return np.concatenate(arrays, axis=channel_axis(arrays[0].shape))

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(seed=seed, options=options)
        self._frames.clear()
        self._frames.extend([obs] * self.frame_stack)
        return self._observation(), info

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._frames.append(obs)
        return self._observation(), reward, terminated, truncated, info
