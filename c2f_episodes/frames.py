"""Frame layout: the axis along which observations are stacked, and the shape of one frame of a stack.

The suite's ``FrameStack`` wrapper (``c2f_envs.frame_stack``) stacks along this axis and the replay buffer
(``sb3_c2f.DemoReplayBuffer(frame_stack=K)``) rebuilds stacks from single frames along it: one rule for both.
"""

from __future__ import annotations

import numpy as np


def channel_axis(shape: tuple[int, ...]) -> int:
    """The axis along which frames are stacked: the channel axis of an observation array.

    ``0`` for a channel-first image (SB3's rule: the smallest of three dimensions comes first, as
    after ``VecTransposeImage``), otherwise the last axis (channel-last images, vectors).
    """
    if not shape:
        raise ValueError("Cannot stack scalar observations: frame stacking needs arrays with at least one axis")
    if len(shape) == 3 and int(np.argmin(shape)) == 0:
        return 0
    return len(shape) - 1


def single_frame_shape(shape: tuple[int, ...], k: int, key: str | None = None) -> tuple[int, ...]:
    """The shape of one frame of a ``k``-frame stack of ``shape`` (the channel axis divided by ``k``)."""
    axis = channel_axis(shape)
    if shape[axis] % k:
        where = f"observation key {key!r}" if key is not None else "observations"
        raise ValueError(
            f"The {where} of shape {shape} cannot hold {k} stacked frames: axis {axis} ({shape[axis]}) "
            f"is not a multiple of frame_stack={k}"
        )
    return shape[:axis] + (shape[axis] // k,) + shape[axis + 1 :]


def stack_episode_frames(
    observations: np.ndarray | dict[str, np.ndarray], k: int
) -> np.ndarray | dict[str, np.ndarray]:
    """The ``k``-frame stacks of an episode's single-frame observations ``[T + 1, *frame]`` (or a Dict of them), as
    the suite's ``FrameStack`` would have returned them: oldest first, concatenated along :func:`channel_axis`,
    the first observation repeated before the episode's start. One gather per key, no loop over steps.
    """
    if k == 1:
        return observations
    if isinstance(observations, dict):
        return {key: np.asarray(stack_episode_frames(value, k)) for key, value in observations.items()}
    frames = np.asarray(observations)
    steps = np.arange(len(frames))
    window = np.clip(steps[:, None] - (k - 1) + np.arange(k)[None, :], 0, None)  # [T + 1, k], oldest first
    axis = channel_axis(frames.shape[1:])
    gathered = np.moveaxis(frames[window], 1, 1 + axis)  # the frame axis just before the channel axis
    shape = frames.shape[1:]
    return gathered.reshape(len(frames), *shape[:axis], k * shape[axis], *shape[axis + 1 :])
