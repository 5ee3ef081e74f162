"""Episode stores: flat ring storage of transitions linked into episodes, and its sampler.

The storage under :class:`sb3_c2f.common.buffers.DemoReplayBuffer` (which holds two of them, ``online`` and
``demos``). Reference: Seo et al., "Continuous Control with Coarse-to-fine Reinforcement Learning" (CQN,
2024), appendix B. Each row holds the newest frame of its observation and of its next observation, so a
``K``-frame stack costs two frames per row whatever ``K``; links to the previous and the next row of
its episode let n-step returns and frame stacks follow episodes; per-row weights ``1 / L`` draw an
episode uniformly, then a step in it (the authors' sampling).
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Mapping, Sequence
from typing import NamedTuple

import numpy as np
from gymnasium import spaces

from c2f_episodes import channel_axis, single_frame_shape
from sb3_c2f.common.utils import available_memory

#: An observation batch as the stores hold it: one array, or one per key of a Dict space.
NumpyObs = np.ndarray | dict[str, np.ndarray]

#: Values of ``memory_check``: what a buffer larger than the available memory does at construction.
MEMORY_CHECKS = ("error", "warn", "off")


class FrameLayout(NamedTuple):
    """How one observation array (a Box, or one key of a Dict) is stored.

    :param stacked: per-step shape of the observation (``K`` frames)
    :param frame: per-step shape of one stored frame
    :param axis: the channel axis along which frames are stacked (0 for channel-first images)
    :param dtype: dtype of the observation space
    """

    stacked: tuple[int, ...]
    frame: tuple[int, ...]
    axis: int
    dtype: np.dtype


def _map(obs: NumpyObs, fn: Callable[[str | None, np.ndarray], np.ndarray]) -> NumpyObs:
    if isinstance(obs, dict):
        return {k: fn(k, v) for k, v in obs.items()}
    return fn(None, obs)


def _alloc(layouts: dict[str | None, FrameLayout], capacity: int) -> NumpyObs:
    arrays = {k: np.zeros((capacity, *lay.frame), dtype=lay.dtype) for k, lay in layouts.items()}
    return arrays[None] if None in arrays else arrays  # type: ignore[return-value]


def _put(store: NumpyObs, rows: np.ndarray, values: NumpyObs) -> None:
    if isinstance(store, dict):
        assert isinstance(values, Mapping), "Dict observation space needs dict observations"
        for k, arr in store.items():
            arr[rows] = values[k]
    else:
        store[rows] = values


def _take(store: NumpyObs, rows: np.ndarray) -> NumpyObs:
    if isinstance(store, dict):
        return {k: v[rows] for k, v in store.items()}
    return store[rows]


def by_key(obs: NumpyObs) -> dict[str | None, np.ndarray]:
    """The arrays of a Box (key ``None``) or Dict observation."""
    arrays: dict[str | None, np.ndarray] = {None: obs} if isinstance(obs, np.ndarray) else dict(obs.items())
    return arrays


def _frames_equal(a: NumpyObs, rows_a: np.ndarray, b: NumpyObs, rows_b: np.ndarray) -> np.ndarray:
    """Whether the frames ``a[rows_a]`` and ``b[rows_b]`` are equal, row by row."""
    equal = np.ones(len(rows_a), dtype=bool)
    if len(rows_a):
        arrays_b = by_key(b)
        for key, x in by_key(a).items():
            equal &= (x[rows_a] == arrays_b[key][rows_b]).reshape(len(rows_a), -1).all(axis=1)
    return equal


class RowWeights:
    """Row weights with block sums, for ``sampling="episode"``.

    An update costs a few numpy calls whatever the number of rows; a draw of ``k`` rows costs
    ``O(n / block + k * block)`` (a cumulative sum over the blocks, then one within each drawn
    block), instead of the ``O(n)`` of a cumulative sum over the whole store after every change.

    :param n: number of rows
    :param block: rows per block
    """

    def __init__(self, n: int, block: int = 64) -> None:
        self.n = n
        self.block = max(1, min(block, n))
        self.n_blocks = -(-n // self.block)
        self.weights = np.zeros(self.n_blocks * self.block, dtype=np.float64)  # padded to whole blocks
        self.rebuild()

    def rebuild(self) -> None:
        """Recompute the block sums from ``weights`` (clears the rounding of many updates)."""
        self.sums = self.weights.reshape(self.n_blocks, self.block).sum(axis=1)
        self._updates = 0

    @property
    def total(self) -> float:
        return float(self.sums.sum())

    def set(self, rows: np.ndarray, values: np.ndarray | float) -> None:
        """Set the weights of ``rows`` (the last value wins for repeated rows)."""
        rows = np.asarray(rows, dtype=np.int64)
        values = np.full(rows.shape, values) if np.isscalar(values) else np.asarray(values, dtype=np.float64)
        if len(rows) > 1:
            rows, last = np.unique(rows[::-1], return_index=True)
            values = values[::-1][last]
        delta = values - self.weights[rows]
        self.weights[rows] = values
        np.add.at(self.sums, rows // self.block, delta)
        self._updates += len(rows)
        if self._updates > 4 * self.n:
            self.rebuild()

    def find(self, u: np.ndarray) -> np.ndarray:
        """For each ``u`` in ``[0, total)``, the row whose interval of the cumulative weights holds it."""
        cum = np.cumsum(self.sums)
        blocks = np.minimum(np.searchsorted(cum, u, side="right"), self.n_blocks - 1)
        rest = u - (cum[blocks] - self.sums[blocks])
        start = blocks * self.block
        within = np.cumsum(self.weights[start[:, None] + np.arange(self.block)], axis=1)
        # The first row whose cumulative weight exceeds the rest (rows of weight 0 are never it).
        offset = np.minimum((within <= rest[:, None]).sum(axis=1), self.block - 1)
        return np.minimum(start + offset, self.n - 1)


class Transitions(NamedTuple):
    """``k`` transitions as a store writes them: observations as single frames, ``[k, *frame]``."""

    obs: NumpyObs
    next_obs: NumpyObs
    actions: np.ndarray
    rewards: np.ndarray
    terminations: np.ndarray
    ends: np.ndarray  # terminated or truncated


class TransitionStore:
    """Flat ring storage of transitions, linked into episodes.

    Per row: the newest frame of the observation and of the next observation, the action, reward,
    termination and episode-end flags, the demo flag, and the episode bookkeeping: ``prev_row`` and
    ``next_row`` (the neighbouring rows of the same episode, -1 for none), ``episode`` (a unique id),
    ``step`` (index in the episode) and ``ep_len`` (the episode's length as written once it ended,
    0 while it is in progress; for ``sampling="episode"``). A backward link is trusted only while the
    linked row still holds the same episode at the previous step, so rows the ring overwrote are never
    followed; forward links are cut when the ring overwrites their target.

    :param capacity: number of rows
    :param layouts: storage layout of each observation key (``None`` for a Box space)
    :param action_dim: flat action size
    """

    def __init__(self, capacity: int, layouts: dict[str | None, FrameLayout], action_dim: int) -> None:
        if capacity < 1:
            raise ValueError(f"Store capacity must be positive, got {capacity}")
        self.capacity = capacity
        self.observations = _alloc(layouts, capacity)
        self.next_observations = _alloc(layouts, capacity)
        self.actions = np.zeros((capacity, action_dim), dtype=np.float32)
        self.rewards = np.zeros(capacity, dtype=np.float32)
        self.terminations = np.zeros(capacity, dtype=bool)
        self.ends = np.zeros(capacity, dtype=bool)  # episode ended here (termination or truncation)
        self.is_demo = np.zeros(capacity, dtype=bool)
        # The row's next frame equals its successor's frame (always so for SB3's and episode data):
        # sampling then reads it from the successor, one gather for the whole next stack.
        self.next_shared = np.zeros(capacity, dtype=bool)
        self.next_row = np.full(capacity, -1, dtype=np.int64)
        self.prev_row = np.full(capacity, -1, dtype=np.int64)
        self.episode = np.full(capacity, -1, dtype=np.int64)
        self.step = np.zeros(capacity, dtype=np.int32)
        self.ep_len = np.zeros(capacity, dtype=np.int32)  # 0 while the episode is in progress
        self.pos = 0
        self.full = False
        self.n_written = 0
        self.n_episodes = 0  # episode ids handed out
        # 1 / ep_len of the rows of finished episodes, for sampling="episode"; the rows of episodes
        # in progress weigh 0 here and are drawn through ``draw(open_episodes=...)``.
        self.weights = RowWeights(capacity)

    def size(self) -> int:
        return self.capacity if self.full else self.pos

    @property
    def nbytes(self) -> int:
        """Bytes of all arrays once written (numpy commits the memory lazily)."""
        arrays = [
            self.actions,
            self.rewards,
            self.terminations,
            self.ends,
            self.is_demo,
            self.next_shared,
            self.next_row,
            self.prev_row,
            self.episode,
            self.step,
            self.ep_len,
            self.weights.weights,
        ]
        for obs in (self.observations, self.next_observations):
            arrays += list(obs.values()) if isinstance(obs, dict) else [obs]
        return sum(a.nbytes for a in arrays)

    @staticmethod
    def planned_nbytes(capacity: int, layouts: dict[str | None, FrameLayout], action_dim: int) -> int:
        """:attr:`nbytes` of a store of ``capacity`` rows, computed without allocating it."""
        frames = sum(int(np.prod(lay.frame)) * np.dtype(lay.dtype).itemsize for lay in layouts.values())
        block = max(1, min(64, capacity))  # RowWeights pads its weights to whole blocks
        weights = -(-capacity // block) * block * 8
        # Two frames, the float32 action, then reward (4), four flags (4), three links (24), step and ep_len (8).
        return capacity * (2 * frames + 4 * action_dim + 40) + weights

    def new_episode_ids(self, k: int) -> np.ndarray:
        ids = self.n_episodes + np.arange(k, dtype=np.int64)
        self.n_episodes += k
        return ids

    # --- writing ------------------------------------------------------------------------------
    def add(
        self,
        data: Transitions,
        prev_rows: np.ndarray,
        episodes: np.ndarray,
        steps: np.ndarray,
        is_demo: np.ndarray | bool = False,
    ) -> np.ndarray:
        """Write ``k`` rows.

        :param prev_rows: the row each new row continues, -1 for none (an episode start, or a
            continuation whose previous row is lost: ``steps > 0`` then marks its history as lost)
        :param episodes: episode id of each row
        :param steps: index of each row in its episode
        :return: the rows written
        """
        obs, next_obs, actions, rewards, terminations, ends = data
        k = len(actions)
        if k > self.capacity:
            raise ValueError(f"Cannot write {k} rows at once into a store of capacity {self.capacity}")
        rows = (self.pos + np.arange(k)) % self.capacity
        # Unlink the rows being overwritten from the episodes they belonged to.
        old_prev = self.prev_row[rows]
        linked = old_prev >= 0
        stale = old_prev[linked][self.next_row[old_prev[linked]] == rows[linked]]
        self.next_row[stale] = -1
        prev_rows = np.asarray(prev_rows, dtype=np.int64).reshape(k)
        _put(self.observations, rows, obs)
        _put(self.next_observations, rows, next_obs)
        self.actions[rows] = np.asarray(actions, dtype=np.float32).reshape(k, -1)
        self.rewards[rows] = np.asarray(rewards, dtype=np.float32).reshape(k)
        self.terminations[rows] = np.asarray(terminations, dtype=bool).reshape(k)
        self.ends[rows] = np.asarray(ends, dtype=bool).reshape(k)
        self.is_demo[rows] = is_demo
        self.episode[rows] = episodes
        self.step[rows] = steps
        self.ep_len[rows] = 0
        self.next_row[rows] = -1
        self.next_shared[rows] = False
        self.prev_row[rows] = prev_rows
        has_prev = prev_rows >= 0
        linked_prev, linked_rows = prev_rows[has_prev], rows[has_prev]
        self.next_row[linked_prev] = linked_rows
        shared = _frames_equal(self.next_observations, linked_prev, self.observations, linked_rows)
        self.next_shared[linked_prev] = shared
        self.n_written += k
        self.pos = (self.pos + k) % self.capacity
        self.full = self.full or self.n_written >= self.capacity
        stale = rows[self.weights.weights[rows] != 0]  # overwritten rows of finished episodes
        if len(stale):
            self.weights.set(stale, 0.0)
        return rows

    def add_episode(
        self,
        obs: NumpyObs,
        actions: np.ndarray,
        rewards: np.ndarray,
        terminations: np.ndarray,
        truncations: np.ndarray,
        is_demo: bool,
    ) -> np.ndarray:
        """Write a whole episode: ``T + 1`` single-frame observations, ``T`` of the rest (actions in [-1, 1])."""
        terms = np.asarray(terminations, dtype=bool)
        ends = terms | np.asarray(truncations, dtype=bool)
        first, nxt = _map(obs, lambda _, v: v[:-1]), _map(obs, lambda _, v: v[1:])
        return self._add_linked(Transitions(first, nxt, actions, rewards, terms, ends), is_demo)

    def copy_rows_from(self, other: TransitionStore, rows: np.ndarray, is_demo: bool = True) -> np.ndarray:
        """Append ``rows`` of ``other`` (one whole episode, in order) as one linked episode."""
        data = Transitions(
            _take(other.observations, rows),
            _take(other.next_observations, rows),
            other.actions[rows],
            other.rewards[rows],
            other.terminations[rows],
            other.ends[rows],
        )
        return self._add_linked(data, is_demo)

    def _add_linked(self, data: Transitions, is_demo: bool) -> np.ndarray:
        """Write one whole episode as consecutive linked rows."""
        t = len(data.actions)
        ends = np.array(data.ends, dtype=bool)
        ends[-1] = True  # the stored episode ends here whatever its flags say
        prev = (self.pos + np.arange(t) - 1) % self.capacity
        prev[0] = -1
        episode = self.new_episode_ids(1)
        rows = self.add(data._replace(ends=ends), prev, episode, np.arange(t), is_demo)
        self.ep_len[rows] = t
        self.weights.set(rows, 1.0 / t)
        return rows

    def set_episode_length(self, rows: np.ndarray, episode: int, length: int) -> None:
        """End ``episode`` at ``length`` rows as written: its rows still stored weigh ``1 / length``."""
        rows = rows[self.episode[rows] == episode]
        self.ep_len[rows] = length
        self.weights.set(rows, 1.0 / length)

    # --- reading ------------------------------------------------------------------------------
    def draw(self, k: int, sampling: str, open_episodes: Sequence[tuple[np.ndarray, int]] = ()) -> np.ndarray:
        """``k`` rows: uniform over rows (``"transition"``), or an episode uniformly, then a step (``"episode"``).

        :param open_episodes: the stored rows and the length as written of each episode in progress;
            such an episode counts as an episode of its current length (its rows weigh ``1 / length``)
        """
        size = self.size()
        if sampling == "transition":
            return np.random.randint(0, size, size=k)
        masses = np.cumsum([self.weights.total] + [len(rows) / length for rows, length in open_episodes])
        if masses[-1] <= 0:
            return np.random.randint(0, size, size=k)
        u = np.random.random(k) * masses[-1]
        part = np.minimum(np.searchsorted(masses, u, side="right"), len(masses) - 1)
        out = np.empty(k, dtype=np.int64)
        finished = part == 0
        out[finished] = self.weights.find(u[finished])
        for i, (rows, _) in enumerate(open_episodes, start=1):  # one per env, not per drawn row
            chosen = np.flatnonzero(part == i)
            out[chosen] = rows[np.random.randint(0, len(rows), size=len(chosen))]
        return np.minimum(out, size - 1)

    def history(self, rows: np.ndarray, hops: int) -> tuple[np.ndarray, np.ndarray]:
        """The rows of each row's ``hops`` predecessors in its episode, padded at the episode start.

        :return: ``(chain, valid)``: ``[len(rows), hops + 1]`` rows, oldest first (the first row of
            the episode repeated where the episode is shorter), and whether every predecessor is
            still stored
        """
        chain = np.empty((len(rows), hops + 1), dtype=np.int64)
        chain[:, hops] = rows
        valid = np.ones(len(rows), dtype=bool)
        cur = rows
        for h in range(hops - 1, -1, -1):  # a loop over frames, not over rows
            at_start = self.step[cur] == 0
            prev = self.prev_row[cur]
            safe = np.where(prev >= 0, prev, cur)
            intact = (prev >= 0) & (self.episode[safe] == self.episode[cur]) & (self.step[safe] == self.step[cur] - 1)
            valid &= at_start | intact
            cur = np.where(at_start, cur, safe)
            chain[:, h] = cur
        return chain, valid

    def n_step_indices(self, rows: np.ndarray, n_steps: int, gamma: float) -> tuple[np.ndarray, ...]:
        """Follow episode links for up to ``n_steps`` transitions from each row.

        :return: ``(returns, last_rows, steps)``: the discounted reward sum, the row whose
            ``next_obs`` is bootstrapped from, and the number of transitions summed.
        """
        returns = self.rewards[rows].astype(np.float64)
        last = rows.copy()
        steps = np.ones(len(rows), dtype=np.int64)
        for k in range(1, n_steps):
            nxt = self.next_row[last]
            cont = (steps == k) & (nxt >= 0) & ~self.ends[last]
            safe = np.where(cont, nxt, last)
            returns += np.where(cont, gamma**k * self.rewards[safe], 0.0)
            last = safe
            steps += cont
        return returns.astype(np.float32), last, steps


def frame_layouts(space: spaces.Space, k: int) -> dict[str | None, FrameLayout]:
    """How each observation array of ``space`` is stored with ``frame_stack=k`` (key ``None`` for a Box)."""

    def layout(sub: spaces.Space, key: str | None) -> FrameLayout:
        if not isinstance(sub, spaces.Box):
            where = f"key {key!r}" if key is not None else "the observation space"
            raise ValueError(f"DemoReplayBuffer needs Box observations; {where} is {sub}")
        shape = tuple(sub.shape)
        if k == 1:
            return FrameLayout(shape, shape, max(len(shape) - 1, 0), sub.dtype)
        return FrameLayout(shape, single_frame_shape(shape, k, key), channel_axis(shape), sub.dtype)

    if isinstance(space, spaces.Dict):
        return {key: layout(sub, key) for key, sub in space.spaces.items()}
    return {None: layout(space, None)}


def check_memory(online: int, demos: int, layouts: dict[str | None, FrameLayout], action_dim: int, mode: str) -> None:
    """numpy commits memory lazily, so a buffer larger than memory would be killed late, when it fills:
    check before allocating."""
    available = available_memory()
    if available is None:  # not known on this platform
        return
    need_online = TransitionStore.planned_nbytes(online, layouts, action_dim)
    need_demos = TransitionStore.planned_nbytes(demos, layouts, action_dim)
    total = need_online + need_demos
    if total <= available:
        return
    message = (
        f"The replay buffer needs {total:,} bytes ({total / 1e9:.1f} GB) when full (online store: {online:,} rows, "
        f"{need_online:,} bytes; demo store: {demos:,} rows, {need_demos:,} bytes) but only {available:,} bytes "
        f"({available / 1e9:.1f} GB) of memory are available. Lower buffer_size and demo_buffer_size (images: "
        "frame_stack stores one frame per row whatever K, smaller images or fewer cameras also help), or pass "
        "memory_check='warn' (replay_buffer_kwargs of an algorithm) to build it anyway: memory is committed as "
        "rows are written, so a run that never fills it may fit."
    )
    if mode == "error":
        raise MemoryError(message)
    warnings.warn(message)
