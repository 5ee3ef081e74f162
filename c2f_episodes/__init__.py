"""c2f_episodes: the episode data shared by ``c2f_envs`` and ``sb3_c2f``, with numpy as its only dependency.

The envs record episodes (:class:`EpisodeRecorder`), the algorithms validate, store and replay them; both
use this package, so that ``import sb3_c2f`` does not import the env suite and ``import c2f_envs`` does not
import torch. It holds the episode type (the Minari layout, :class:`Episode`) and its checks
(:mod:`c2f_episodes.episode`), the project's file format with atomic writes (:mod:`c2f_episodes.storage`) and
the frame layout of stacked observations (:mod:`c2f_episodes.frames`).
"""

from c2f_episodes.episode import (
    Episode,
    EpisodeRecorder,
    check_finite_episode,
    episode_length,
    first_non_finite,
    info_success,
    is_successful,
    validate_episode,
)
from c2f_episodes.frames import channel_axis, single_frame_shape
from c2f_episodes.storage import FORMAT_VERSION, atomic_write, load_episodes, save_episodes

__all__ = [
    "FORMAT_VERSION",
    "Episode",
    "EpisodeRecorder",
    "atomic_write",
    "channel_axis",
    "check_finite_episode",
    "episode_length",
    "first_non_finite",
    "info_success",
    "is_successful",
    "load_episodes",
    "save_episodes",
    "single_frame_shape",
    "validate_episode",
]
