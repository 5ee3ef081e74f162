"""Demonstration episodes: the Minari episode layout, validation against an env, and storage.

An episode (:class:`Episode`, defined in the numpy-only package :mod:`c2f_episodes` and re-exported here
with its recorder, checks and file format, so that both packages share one type) is a dict with

- ``observations``: ``T + 1`` rows (an array, or a dict of arrays for Dict spaces),
- ``actions``: ``[T, act_dim]`` in env units,
- ``rewards``, ``terminations``, ``truncations``: ``[T]``,
- optional ``infos`` (dict of ``[T]`` arrays, e.g. ``is_success``) and ``seed`` (the reset seed).

The project's own on-disk format is one compressed ``.npz`` per dataset, written
atomically (:func:`save_episodes` / :func:`load_episodes`). Minari datasets are read by
:func:`load_minari` when the optional ``datasets`` extra is installed; :func:`select_episodes` keeps
the top, middle or bottom share of a dataset by return.
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np
from gymnasium import spaces

from c2f_episodes import (
    Episode,
    EpisodeRecorder,
    channel_axis,
    check_finite_episode,
    episode_length,
    info_success,
    is_successful,
    load_episodes,
    save_episodes,
    single_frame_shape,
    validate_episode,
)

__all__ = [
    "DemoSource",
    "Episode",
    "EpisodeRecorder",
    "check_actions",
    "check_finite_episode",
    "episode_length",
    "info_success",
    "is_successful",
    "load_episodes",
    "load_minari",
    "match_observations",
    "parse_select",
    "resolve_demonstrations",
    "save_episodes",
    "select_episodes",
    "split_source",
    "validate_episode",
]

#: Where demonstrations come from: a file or folder of saved episodes, or the episodes themselves.
DemoSource = str | os.PathLike | Sequence[Episode]


def match_observations(
    obs: Any, space: spaces.Space, index: int = 0, frame_stack: int = 1, transpose: bool = True
) -> Any:
    """Return the episode observations in the layout of ``space``: the one frame-layout check of episode data.

    Images recorded channel-last (as envs emit them) are transposed when ``space`` is the
    channel-first space that SB3's ``VecTransposeImage`` produces (``transpose=False``: refused, as
    :meth:`sb3_c2f.DemoReplayBuffer.add_episodes` refuses them). With ``frame_stack=K`` (``space``
    then holds ``K`` stacked frames) the episode may hold either stacks or single frames (the
    Minari layout, as ``c2f_envs`` records them); single frames stay single frames, in the layout
    of one frame of ``space`` (:class:`sb3_c2f.DemoReplayBuffer` rebuilds the stacks). Anything
    else raises a ``ValueError`` naming the key and the shapes.
    """
    if isinstance(space, spaces.Dict):
        if not isinstance(obs, Mapping):
            raise ValueError(
                f"Episode {index}: the env has Dict observations {list(space.spaces)}, the demo has an array"
            )
        missing = sorted(set(space.spaces) - set(obs))
        if missing:
            raise ValueError(f"Episode {index}: demo observations lack keys {missing} of the env's Dict space")
        return {
            k: _match_box(np.asarray(obs[k]), sub, index, k, frame_stack, transpose) for k, sub in space.spaces.items()
        }
    if isinstance(obs, Mapping):
        raise ValueError(f"Episode {index}: the demo has Dict observations {list(obs)}, the env has {space}")
    return _match_box(np.asarray(obs), space, index, None, frame_stack, transpose)


def _match_box(
    arr: np.ndarray, space: spaces.Space, index: int, key: str | None, frame_stack: int, transpose: bool
) -> np.ndarray:
    shape = tuple(space.shape or ())
    where = f"observation key {key!r}" if key is not None else "observations"
    targets = [shape] if frame_stack == 1 else [shape, single_frame_shape(shape, frame_stack, key)]
    channel_first = transpose and len(shape) == 3 and channel_axis(shape) == 0
    for target in targets:
        if arr.shape[1:] == target:
            return arr.astype(space.dtype, copy=False)
        if channel_first and arr.ndim == 4 and arr.shape[1:] == (target[1], target[2], target[0]):
            return np.ascontiguousarray(arr.transpose(0, 3, 1, 2)).astype(space.dtype, copy=False)
    expected = f"{shape}" if frame_stack == 1 else f"{shape} ({frame_stack} stacked frames) or {targets[1]} (one frame)"
    raise ValueError(
        f"Episode {index}: {where} have shape {arr.shape[1:]} per step but the env expects {expected}. "
        "Record the demonstrations with the same observation settings (obs mode, cameras, image size)"
        + ("." if transpose else "; images go channel-first, as SB3 stores them (match_observations converts them).")
    )


def check_actions(actions: np.ndarray, space: spaces.Box, index: int = 0) -> np.ndarray:
    """Actions as float32 ``[T, act_dim]`` inside ``space`` (a small tolerance is clipped)."""
    actions = np.asarray(actions, dtype=np.float32)
    if actions.ndim == 1 and space.shape == (1,):
        actions = actions[:, None]
    if actions.shape[1:] != space.shape:
        raise ValueError(
            f"Episode {index}: actions have shape {actions.shape[1:]} per step but the env's action space is {space}"
        )
    span = space.high - space.low
    outside = (actions < space.low - 1e-3 * span) | (actions > space.high + 1e-3 * span)
    if outside.any():
        raise ValueError(
            f"Episode {index}: {int(outside.any(axis=1).sum())} demo actions lie outside the env's action bounds "
            f"[{space.low}, {space.high}]. Wrap the env with DemoActionScaling "
            "or record the demos in the same control mode."
        )
    return np.clip(actions, space.low, space.high)


#: ``select=`` values: ``top``, ``middle`` or ``bottom`` and a percentage, e.g. ``"top30"``.
_SELECT_RE = re.compile(r"(top|middle|bottom)(\d+)")


def parse_select(select: str) -> tuple[str, int]:
    """``"top30"`` -> ``("top", 30)``; a ``ValueError`` naming the accepted forms for anything else."""
    match = _SELECT_RE.fullmatch(select) if isinstance(select, str) else None
    if match is None or not 1 <= int(match.group(2)) <= 100:
        raise ValueError(
            f"select={select!r} is not a selection: use 'top<P>', 'middle<P>' or 'bottom<P>' with a percentage "
            "P from 1 to 100, e.g. 'top30'"
        )
    return match.group(1), int(match.group(2))


def select_episodes(episodes: Sequence[Episode], select: str) -> list[Episode]:
    """The top, middle or bottom ``P`` percent of ``episodes`` by return, as in the ARSQ paper's appendix.

    Episodes are ranked by return (the sum of their rewards), higher first; ties, common with sparse
    rewards (every success of the suite returns 1), go to the shorter episode, then to the earlier one.
    ``round(P / 100 * n)`` episodes (half up, at least one) are kept: the best ranks for ``top``, the
    worst for ``bottom``, and for ``middle`` those centred in the ranking (when the episodes left out
    do not split evenly, the extra one is left out below). They are returned in dataset order.

    :param select: ``"top30"``, ``"middle30"``, ``"bottom30"`` (any percentage from 1 to 100)
    :raises ValueError: for another ``select`` or no episodes
    """
    part, percent = parse_select(select)
    if not episodes:
        raise ValueError(f"select={select!r}: there are no episodes to select from")
    n = len(episodes)
    # Best first: higher return, then shorter, then earlier.
    ranked = sorted(range(n), key=lambda i: (-float(np.sum(episodes[i]["rewards"])), episode_length(episodes[i]), i))
    k = max(1, int(percent * n / 100 + 0.5))
    start = {"top": 0, "middle": (n - k) // 2, "bottom": n - k}[part]
    return [episodes[i] for i in sorted(ranked[start : start + k])]


def load_minari(dataset_id: str, select: str | None = None) -> list[Episode]:
    """Episodes of a local Minari dataset (needs the ``datasets`` extra), with their reset seeds.

    :param dataset_id: e.g. ``"c2f/mw-drawer-open/noisy-v0"`` (see :func:`c2f_envs.make_dataset`); Minari looks
        in ``MINARI_DATASETS_PATH`` (default ``~/.minari/datasets``)
    :param select: keep the top, middle or bottom share by return, e.g. ``"top30"`` (:func:`select_episodes`)
    """
    try:
        import minari
    except ImportError as exc:  # pragma: no cover - optional extra
        raise ImportError(
            f"Loading the Minari dataset {dataset_id!r} needs minari: pip install 'sb3-c2f[datasets]'"
        ) from exc
    dataset = minari.load_dataset(dataset_id)
    metadata = dataset.storage.get_episode_metadata(dataset.episode_indices)
    episodes: list[Episode] = []
    for ep, meta in zip(dataset.iterate_episodes(), metadata, strict=True):
        seed = meta.get("seed")
        episodes.append(
            {
                "observations": ep.observations,
                "actions": ep.actions,
                "rewards": ep.rewards,
                "terminations": ep.terminations,
                "truncations": ep.truncations,
                "infos": ep.infos if isinstance(ep.infos, dict) else {},
                "seed": None if seed is None else int(seed),
            }
        )
    return episodes if select is None else select_episodes(episodes, select)


def split_source(text: str) -> tuple[str, str | None]:
    """Split ``"<source>?select=<selection>"`` into the source and the selection (``None`` without one)."""
    source, sep, query = text.partition("?")
    if not sep:
        return text, None
    key, eq, value = query.partition("=")
    if key != "select" or not eq:
        raise ValueError(
            f"{text!r}: the only option after '?' is select, e.g. 'minari:c2f/mw-drawer-open/noisy-v0?select=top30'"
        )
    return source, value


def resolve_demonstrations(source: DemoSource | None) -> list[Episode]:
    """Turn a ``demonstrations=`` argument into a list of episodes.

    :param source: a list of episode dicts, a path to a file from :func:`save_episodes`,
        or ``"minari:<dataset_id>"`` for a Minari dataset; a string may end with ``?select=top30``
        (or ``middle30``, ``bottom30``, any percentage) to keep that share of the episodes by return
        (:func:`select_episodes`)
    """
    if source is None:
        return []
    if isinstance(source, str | os.PathLike):
        text, select = split_source(os.fspath(source))
        if text.startswith("minari:"):
            return load_minari(text[len("minari:") :], select)
        episodes = load_episodes(text)
        return episodes if select is None else select_episodes(episodes, select)
    if isinstance(source, Mapping):
        raise TypeError("demonstrations must be a list of episode dicts (or a path), not a single dict")
    episodes = list(source) if isinstance(source, Iterable) else None
    if episodes is None:
        raise TypeError(f"demonstrations must be a list of episodes or a path, got {type(source).__name__}")
    for i, ep in enumerate(episodes):
        validate_episode(ep, i)
    return episodes
