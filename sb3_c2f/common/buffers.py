"""Demo-augmented replay buffers: episode stores, 50/50 batches, n-step returns and frame stacks.

Reference: Seo et al., "Continuous Control with Coarse-to-fine Reinforcement Learning" (CQN, 2024),
appendix B, and the authors' replay buffer (facts read from it are marked "authors").

**Stores.** An *online* ring buffer that the agent fills and a *demo* store that online data never
overwrites. ``sample()`` draws ``batch_size`` online rows, then ``demo_batch_size`` demo rows (the
50/50 batches of CQN and ARSQ). Rows are stored flat (not ``[steps, n_envs]`` as in SB3), each
linked to the previous and the next row of its episode, so that whole episodes from data and the
interleaved transitions of several envs share one store, and n-step returns and frame stacks
follow episodes.

**Demo flags.** Every row carries ``is_demo``. Demonstrations (successful episodes added with
``add_episodes(..., as_demos="successes")``, the default, or every episode with ``as_demos="all"``) and
successful online episodes (relabelling) are stored in the
demo store *and* flagged in the online store, as in the authors' code; ``sample()`` returns the stored
flags for both halves of the batch, so the BC loss applies to every flagged row wherever it was
drawn from. Episodes added with ``as_demos=False`` are not flagged.

**Sampling.** ``sampling="episode"`` (default, the authors'): each store draws an episode uniformly,
then a step in it. Rows are weighted ``1 / L``, ``L`` the length of their episode as written: a
finished episode weighs 1, an episode in progress counts as an episode of its current length, and an
episode whose oldest rows the ring overwrote keeps the weight of its surviving rows (a partial
episode counts in proportion to what is left). Short episodes, typically successes, are drawn more
often than under ``sampling="transition"`` (uniform over rows). The authors draw only steps with a
full n-step window; here every row is drawn and the window is cut at the episode end.

**Frame stacks.** With ``frame_stack=K`` a row stores only the newest frame of its observation and of
its next observation (two frames per row whatever ``K``); ``sample()`` rebuilds the ``K``-frame stacks
from the episode's earlier rows, padded at the episode start with copies of its first frame, as
:class:`c2f_envs.frame_stack.FrameStack` and the authors pad. A row whose ``K - 1`` predecessors are no
longer all stored (the ring overwrote the start of its episode) is never returned: ``sample()`` draws
again for it. The buffer assumes that ``add`` sees each episode from its reset (SB3 does).

Memory per row: two frames per camera (uint8; ``2 * 84 * 84 * 3 = 42,336`` bytes for an 84x84 RGB
camera, for any ``K``), two frames of each low-dim array in the observation space's dtype, the
action (float32) and 48 bytes of rewards, flags, links and sampling weights.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import BaseBuffer, DictReplayBuffer, ReplayBuffer
from stable_baselines3.common.vec_env import VecNormalize

from c2f_episodes import channel_axis, single_frame_shape
from sb3_c2f.common.demos import Episode, is_successful, validate_episode
from sb3_c2f.common.utils import (
    CHECK_FINITE_MODES,
    available_memory,
    check_saved_version,
    first_non_finite,
    package_version,
)

TensorObs = th.Tensor | dict[str, th.Tensor]
NumpyObs = np.ndarray | dict[str, np.ndarray]

#: Values of ``sampling``.
SAMPLING_MODES = ("episode", "transition")
#: Redraws of rows with lost frame history before ``sample()`` gives up (each redraw is vectorised).
_MAX_REDRAWS = 100
#: Values of ``memory_check``: what a buffer larger than the available memory does at construction.
MEMORY_CHECKS = ("error", "warn", "off")


class DemoReplayBufferSamples(NamedTuple):
    """A batch: SB3's ``ReplayBufferSamples`` fields plus ``discounts`` and ``is_demo``.

    ``dones`` is 1 where the n-step window ended in a true termination (no bootstrap);
    ``discounts`` is ``gamma ** k`` for a window of ``k`` steps; ``rewards`` is the
    discounted n-step return; ``is_demo`` is the stored demo flag of each row (online rows
    first, then demo rows; use the mask, not the row order).
    """

    observations: TensorObs
    actions: th.Tensor
    next_observations: TensorObs
    dones: th.Tensor
    rewards: th.Tensor
    discounts: th.Tensor
    is_demo: th.Tensor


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


def _by_key(obs: NumpyObs) -> dict[str | None, np.ndarray]:
    """The arrays of a Box (key ``None``) or Dict observation."""
    arrays: dict[str | None, np.ndarray] = {None: obs} if isinstance(obs, np.ndarray) else dict(obs.items())
    return arrays


def _frames_equal(a: NumpyObs, rows_a: np.ndarray, b: NumpyObs, rows_b: np.ndarray) -> np.ndarray:
    """Whether the frames ``a[rows_a]`` and ``b[rows_b]`` are equal, row by row."""
    equal = np.ones(len(rows_a), dtype=bool)
    if len(rows_a):
        arrays_b = _by_key(b)
        for key, x in _by_key(a).items():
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
        obs: NumpyObs,
        next_obs: NumpyObs,
        actions: np.ndarray,
        rewards: np.ndarray,
        terminations: np.ndarray,
        ends: np.ndarray,
        prev_rows: np.ndarray,
        episodes: np.ndarray,
        steps: np.ndarray,
        is_demo: np.ndarray | bool = False,
    ) -> np.ndarray:
        """Write ``k`` rows (observations as single frames, ``[k, *frame]``).

        :param prev_rows: the row each new row continues, -1 for none (an episode start, or a
            continuation whose previous row is lost: ``steps > 0`` then marks its history as lost)
        :param episodes: episode id of each row
        :param steps: index of each row in its episode
        :return: the rows written
        """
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
        return self._add_linked(first, nxt, actions, rewards, terms, ends, is_demo)

    def copy_rows_from(self, other: TransitionStore, rows: np.ndarray, is_demo: bool = True) -> np.ndarray:
        """Append ``rows`` of ``other`` (one whole episode, in order) as one linked episode."""
        return self._add_linked(
            _take(other.observations, rows),
            _take(other.next_observations, rows),
            other.actions[rows],
            other.rewards[rows],
            other.terminations[rows],
            other.ends[rows],
            is_demo,
        )

    def _add_linked(
        self,
        obs: NumpyObs,
        next_obs: NumpyObs,
        actions: np.ndarray,
        rewards: np.ndarray,
        terminations: np.ndarray,
        ends: np.ndarray,
        is_demo: bool,
    ) -> np.ndarray:
        """Write one whole episode as consecutive linked rows."""
        t = len(actions)
        ends = np.array(ends, dtype=bool)
        ends[-1] = True  # the stored episode ends here whatever its flags say
        prev = (self.pos + np.arange(t) - 1) % self.capacity
        prev[0] = -1
        episode = self.new_episode_ids(1)
        rows = self.add(obs, next_obs, actions, rewards, terminations, ends, prev, episode, np.arange(t), is_demo)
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

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        if "weights" not in state:
            # Files of earlier versions left the weights out: rebuilt from ep_len (the block sums may
            # then differ from the saved ones in the last bits, and so may draws on a boundary).
            self.weights = RowWeights(self.capacity)
            size = self.size()
            lengths = self.ep_len[:size]
            self.weights.weights[:size] = np.where(lengths > 0, 1.0 / np.maximum(lengths, 1), 0.0)
            self.weights.rebuild()


if TYPE_CHECKING:
    # For type checkers the buffer is a ReplayBuffer, as it is at run time through
    # ``ReplayBuffer.register`` below (SB3 types ``replay_buffer_class`` as ``type[ReplayBuffer]``).
    _Base = ReplayBuffer
else:
    _Base = BaseBuffer


class DemoReplayBuffer(_Base):
    """Replay buffer with a demo store, 50/50 batches, n-step returns, demo flags and frame stacks.

    Reference: Seo et al., "Continuous Control with Coarse-to-fine Reinforcement Learning"
    (CQN, 2024), appendix B (demo store, relabelling); n-step returns as in
    ``stable_baselines3.common.buffers.NStepReplayBuffer``. See the module docstring for the
    sampling, demo flags and frame stacks.

    A :class:`~stable_baselines3.common.buffers.BaseBuffer` holding two :class:`TransitionStore`
    (``online`` and ``demos``); ``pos``, ``full`` and ``size()`` are those of the online store. It
    is registered as a virtual subclass of SB3's ``ReplayBuffer`` (its ``[steps, n_envs]`` arrays
    would go unused), so that SB3 accepts it as ``replay_buffer_class`` of any off-policy algorithm
    (SAC, TD3, TQC, CrossQ: they read ``rewards``, ``dones`` and ``discounts``) and in
    ``load_replay_buffer``.

    :param buffer_size: rows of the online store (over all envs)
    :param observation_space: observation space (Box or Dict; stacked frames when ``frame_stack > 1``)
    :param action_space: action space
    :param device: torch device of the samples
    :param n_envs: number of parallel envs adding transitions
    :param optimize_memory_usage: not supported (must be False; ``frame_stack`` saves the memory)
    :param handle_timeout_termination: treat ``info["TimeLimit.truncated"]`` as truncation
        (bootstrap) instead of termination
    :param demo_batch_size: demo rows per batch (0 disables demo sampling)
    :param demo_buffer_size: rows of the demo store (default: ``buffer_size``)
    :param n_steps: n-step return length
    :param gamma: discount of the n-step returns
    :param relabel_successes: flag successful online episodes as demos and copy them into the demo store
    :param frame_stack: number ``K`` of frames stacked along the channel axis of each observation (as
        :class:`c2f_envs.frame_stack.FrameStack` stacks them); only the newest frame is stored
    :param sampling: ``"episode"`` (an episode uniformly, then a step; the authors') or
        ``"transition"`` (uniform over rows)
    :param memory_check: what happens when both stores, once full, would need more memory than is
        available now: ``"error"`` (default) raises a ``MemoryError`` naming the bytes needed, before
        anything is allocated; ``"warn"`` warns and builds the buffer (numpy commits memory only as rows
        are written, so a run that never fills it may fit); ``"off"`` says nothing
    :param check_finite: ``"raise"`` (default): :meth:`add` rejects NaN and inf in observations,
        actions and rewards with a ``ValueError`` naming the array, the env and its episode step;
        ``"warn"``: warn once and store them, as SB3's ``VecCheckNan`` passes them on (training then
        stops at the first non-finite loss)
    """

    def __init__(
        self,
        buffer_size: int,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        device: th.device | str = "auto",
        n_envs: int = 1,
        optimize_memory_usage: bool = False,
        handle_timeout_termination: bool = True,
        demo_batch_size: int = 256,
        demo_buffer_size: int | None = None,
        n_steps: int = 1,
        gamma: float = 0.99,
        relabel_successes: bool = True,
        frame_stack: int = 1,
        sampling: str = "episode",
        memory_check: str = "error",
        check_finite: str = "raise",
    ) -> None:
        BaseBuffer.__init__(self, buffer_size, observation_space, action_space, device, n_envs=n_envs)
        if optimize_memory_usage:
            raise ValueError("DemoReplayBuffer does not support optimize_memory_usage=True; pass False")
        if n_steps < 1:
            raise ValueError(f"n_steps must be >= 1, got {n_steps}")
        if buffer_size < n_envs:
            raise ValueError(f"buffer_size ({buffer_size}) must be at least n_envs ({n_envs})")
        if int(frame_stack) != frame_stack or frame_stack < 1:
            raise ValueError(f"frame_stack must be a positive int, got {frame_stack!r}")
        if sampling not in SAMPLING_MODES:
            raise ValueError(f"sampling must be one of {SAMPLING_MODES}, got {sampling!r}")
        if memory_check not in MEMORY_CHECKS:
            raise ValueError(f"memory_check must be one of {MEMORY_CHECKS}, got {memory_check!r}")
        if check_finite not in CHECK_FINITE_MODES:
            raise ValueError(f"check_finite must be one of {CHECK_FINITE_MODES}, got {check_finite!r}")
        self.optimize_memory_usage = False
        self.handle_timeout_termination = handle_timeout_termination
        self.demo_batch_size = demo_batch_size
        self.n_steps = n_steps
        self.gamma = gamma
        self.relabel_successes = relabel_successes
        self.frame_stack = int(frame_stack)
        self.sampling = sampling
        self.memory_check = memory_check
        self.check_finite = check_finite
        #: The Gymnasium id of the task whose transitions these are (set by the algorithm when it saves).
        self.env_id: str | None = None
        self._finite_warned = False
        self.layouts = _layouts(observation_space, self.frame_stack)
        demo_size = demo_buffer_size or buffer_size
        if memory_check != "off":
            _check_memory(buffer_size, demo_size, self.layouts, self.action_dim, memory_check)
        self.online = TransitionStore(buffer_size, self.layouts, self.action_dim)
        self.demos = TransitionStore(demo_size, self.layouts, self.action_dim)
        self.n_relabelled = 0
        self.end_episodes()

    # --- SB3 interface ----------------------------------------------------------------------
    def size(self) -> int:
        """Rows in the online store."""
        return self.online.size()

    def _sync_position(self) -> None:
        # SB3's ring counters mirror the online store's (SB3 reads them, the store owns them).
        self.pos, self.full = self.online.pos, self.online.full

    def __getstate__(self) -> dict[str, Any]:
        # The version stamp lets a later sb3-c2f refuse this file clearly instead of misreading it.
        return {**self.__dict__, "saved_by": package_version()}

    def __setstate__(self, state: dict[str, Any]) -> None:
        state = dict(state)
        check_saved_version(state.pop("saved_by", None), "This replay buffer")
        # Buffers saved before these options existed behave as they were built.
        state.setdefault("memory_check", "warn")
        state.setdefault("check_finite", "raise")
        state.setdefault("_finite_warned", False)
        state.setdefault("env_id", None)
        self.__dict__.update(state)

    def reset(self) -> None:
        """Empty the online store (the demo store is kept)."""
        super().reset()
        self.online = TransitionStore(self.online.capacity, self.layouts, self.action_dim)
        self.end_episodes()

    def end_episodes(self) -> None:
        """End the episodes in progress where they are (call when the envs are reset outside ``add``)."""
        for env_idx in range(len(getattr(self, "_episode_rows", []))):
            self._end_episode(env_idx)
        self._last_row = np.full(self.n_envs, -1, dtype=np.int64)
        self._episode_rows: list[list[int]] = [[] for _ in range(self.n_envs)]
        self._episode_ids = np.full(self.n_envs, -1, dtype=np.int64)

    def add(  # type: ignore[override]
        self,
        obs: NumpyObs,
        next_obs: NumpyObs,
        action: np.ndarray,
        reward: np.ndarray,
        done: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        done = np.asarray(done, dtype=bool).reshape(self.n_envs)
        if not (self._finite_warned and self.check_finite == "warn"):
            self._check_finite(observations=obs, next_observations=next_obs, actions=action, rewards=reward)
        if self.handle_timeout_termination:
            timeouts = np.array([bool(info.get("TimeLimit.truncated", False)) for info in infos])
        else:
            timeouts = np.zeros(self.n_envs, dtype=bool)
        terminations = done & ~timeouts
        store = self.online
        steps = np.array([len(rows) for rows in self._episode_rows], dtype=np.int64)
        starts = steps == 0
        self._episode_ids[starts] = store.new_episode_ids(int(starts.sum()))
        prev = self._last_row.copy()
        # The previous row is trusted only if it still holds this episode (add_episodes or a long
        # episode may have overwritten it) and this write does not overwrite it (a store smaller
        # than two writes); otherwise the row continues its episode with its history lost.
        linked = prev >= 0
        linked[linked] = store.episode[prev[linked]] == self._episode_ids[linked]
        linked &= (prev - store.pos) % store.capacity >= self.n_envs
        prev[~linked] = -1
        rows = store.add(
            self._newest_frames(obs),
            self._newest_frames(next_obs),
            action,
            reward,
            terminations,
            done,
            prev,
            self._episode_ids.copy(),
            steps,
        )
        for env_idx in range(self.n_envs):  # a loop over envs, for their episodes in progress
            self._episode_rows[env_idx].append(int(rows[env_idx]))
            if done[env_idx]:
                if self.relabel_successes and _info_success(infos[env_idx]):
                    self._relabel(env_idx)
                self._end_episode(env_idx)
        self._last_row = np.where(done, -1, rows)
        self._sync_position()

    def _check_finite(self, **arrays: Any) -> None:
        """Reject (or, with ``check_finite="warn"``, report once) NaN and inf in what :meth:`add` receives."""
        for name, value in arrays.items():
            found = first_non_finite(value)
            if found is None:
                continue
            key, env_idx, count = found
            where = f"{name}[{key!r}]" if key is not None else name
            step = len(self._episode_rows[env_idx]) if env_idx < len(self._episode_rows) else 0
            source = "the policy (or the caller of add)" if name == "actions" else "the env"
            message = (
                f"A non-finite value (NaN or inf) in {where} of env {env_idx} (step {step} of its episode, {count} "
                f"value{'s' * (count != 1)}) reached the replay buffer; it came from {source}. Find the step that "
                "made it with SB3's VecCheckNan(env, raise_exception=True) and fix it there (c2f_envs envs end an "
                "unstable simulation with info['sim_error'] instead). check_finite='warn' stores such values anyway, "
                "as VecCheckNan passes them on; training then stops at the first non-finite loss."
            )
            if self.check_finite == "raise":
                raise ValueError(message)
            self._finite_warned = True
            warnings.warn(message)
            return

    def _end_episode(self, env_idx: int) -> None:
        rows = self._episode_rows[env_idx]
        if rows:
            self.online.set_episode_length(np.asarray(rows), int(self._episode_ids[env_idx]), len(rows))
        self._episode_rows[env_idx] = []

    def _open_episodes(self) -> list[tuple[np.ndarray, int]]:
        """The stored rows and the length as written of each episode in progress in the online store."""
        out = []
        for rows, episode in zip(self._episode_rows, self._episode_ids, strict=True):
            if rows:
                stored = np.asarray(rows, dtype=np.int64)
                stored = stored[self.online.episode[stored] == episode]
                if len(stored):
                    out.append((stored, len(rows)))
        return out

    def _relabel(self, env_idx: int) -> None:
        rows = np.asarray(self._episode_rows[env_idx], dtype=np.int64)
        alive = self.online.episode[rows] == self._episode_ids[env_idx]
        self.online.is_demo[rows[alive]] = True
        # Rows of a long episode may have been overwritten since it started: copy only if intact.
        if not alive.all() or len(rows) > self.demos.capacity:
            warnings.warn("A successful episode was longer than the store and was not relabelled as a demo")
            return
        self.demos.copy_rows_from(self.online, rows)
        self.n_relabelled += 1

    # --- episodes from data -------------------------------------------------------------------
    def add_episodes(self, episodes: Sequence[Episode], as_demos: bool | str = "successes") -> int:
        """Add whole episodes (Minari layout; observations in the buffer's layout, actions in [-1, 1]).

        Episodes always go into the online store. ``as_demos`` says which of them are BC data, flagged as
        demos there and also put into the demo store: ``"successes"`` (default; ``True`` is the same) the
        successful ones only, ``"all"`` every episode (the authors' D4RL code: the whole dataset is BC
        data), ``False`` none (plain offline data). With ``frame_stack=K`` observations may be single frames
        (the Minari layout) or ``K``-frame stacks, of which the newest frame is kept.

        :return: the number of episodes added to the demo store
        """
        mode = demo_mode(as_demos)
        n_demo = 0
        for i, ep in enumerate(episodes):
            validate_episode(ep, i)
            frames = self._episode_frames(ep["observations"], i)
            demo = mode == "all" or (mode == "successes" and is_successful(ep))
            fields = (ep["actions"], ep["rewards"], ep["terminations"], ep["truncations"])
            self.online.add_episode(frames, *fields, is_demo=demo)
            if demo:
                self.demos.add_episode(frames, *fields, is_demo=True)
                n_demo += 1
        self._sync_position()
        return n_demo

    @property
    def n_demo_rows(self) -> int:
        return self.demos.size()

    # --- frames -------------------------------------------------------------------------------
    def _newest(self, key: str | None, value: Any) -> np.ndarray:
        """``[n, *frame]``: the newest frame (the last one along the channel axis) of ``n`` stacked observations."""
        lay = self.layouts[key]
        arr = np.asarray(value).reshape(-1, *lay.stacked)
        if self.frame_stack == 1:
            return arr
        return arr[(slice(None),) * (1 + lay.axis) + (slice(-lay.frame[lay.axis], None),)]

    def _newest_frames(self, obs: NumpyObs) -> NumpyObs:
        if None in self.layouts:
            return self._newest(None, obs)
        assert isinstance(obs, Mapping), "Dict observation space needs dict observations"
        return {key: self._newest(key, obs[key]) for key in self.layouts if key is not None}

    def _episode_frames(self, obs: Any, index: int) -> NumpyObs:
        """An episode's ``T + 1`` observations as single frames (they may come as frames or as stacks)."""
        if (None in self.layouts) == isinstance(obs, Mapping):
            kind = "dict" if isinstance(obs, Mapping) else "array"
            raise ValueError(f"Episode {index}: {kind} observations for the observation space {self.observation_space}")
        frames: dict[str | None, np.ndarray] = {}
        for key, lay in self.layouts.items():
            value = np.asarray(obs[key] if key is not None else obs)
            if value.shape[1:] == lay.frame:
                frames[key] = value.astype(lay.dtype, copy=False)
            elif value.shape[1:] == lay.stacked:
                frames[key] = self._newest(key, value.astype(lay.dtype, copy=False))
            else:
                where = f"observation key {key!r}" if key is not None else "observations"
                takes = f"single frames {lay.frame} or {self.frame_stack}-frame stacks " if self.frame_stack > 1 else ""
                raise ValueError(
                    f"Episode {index}: {where} have shape {value.shape[1:]} per step; this buffer takes "
                    f"{takes}{lay.stacked} (images channel-first, as SB3 stores them; "
                    "sb3_c2f.common.demos.match_observations converts recorded episodes)"
                )
        return frames[None] if None in frames else frames  # type: ignore[return-value]

    # --- sampling ------------------------------------------------------------------------------
    def sample(self, batch_size: int, env: VecNormalize | None = None) -> DemoReplayBufferSamples:  # type: ignore[override]
        """``batch_size`` online rows followed by ``demo_batch_size`` demo rows, with their demo flags.

        If one store is empty, the other one provides the whole batch.
        """
        n_online, n_demo = self.online.size(), self.demos.size()
        if n_online == 0 and n_demo == 0:
            raise RuntimeError("Cannot sample: the replay buffer holds no transitions and no demonstrations")
        k_demo = self.demo_batch_size if n_demo > 0 else 0
        k_online = batch_size
        if n_online == 0:
            k_online, k_demo = 0, k_demo + batch_size
        draws = [(self.online, self._draw(self.online, k_online)), (self.demos, self._draw(self.demos, k_demo))]
        return self._samples(draws, env)

    def _get_samples(  # type: ignore[override]
        self, batch_inds: np.ndarray, env: VecNormalize | None = None, store: TransitionStore | None = None
    ) -> DemoReplayBufferSamples:
        """The rows ``batch_inds`` of ``store`` (default: the online store; SB3's ``BaseBuffer`` protocol)."""
        store = self.online if store is None else store
        batch_inds = np.asarray(batch_inds, dtype=np.int64)
        if not self._valid(store, batch_inds).all():
            raise ValueError("Some rows lost their frame history to the ring; sample() draws only valid rows")
        return self._samples([(store, batch_inds)], env)

    def _draw(self, store: TransitionStore, k: int) -> np.ndarray:
        """``k`` rows of ``store`` by ``self.sampling``, drawn again while their frame history is lost."""
        if k == 0:
            return np.zeros(0, dtype=np.int64)
        open_episodes = self._open_episodes() if store is self.online and self.sampling == "episode" else []
        rows = store.draw(k, self.sampling, open_episodes)
        if self.frame_stack == 1:
            return rows
        for _ in range(_MAX_REDRAWS):  # vectorised redraws; a handful of rows at most are ever lost
            lost = ~self._valid(store, rows)
            if not lost.any():
                return rows
            rows[lost] = store.draw(int(lost.sum()), self.sampling, open_episodes)
        raise RuntimeError(
            f"Could not draw rows with a complete frame history (frame_stack={self.frame_stack}) in {_MAX_REDRAWS} "
            "tries: the store is too small for its episodes; raise buffer_size"
        )

    def _valid(self, store: TransitionStore, rows: np.ndarray) -> np.ndarray:
        """Whether the frames of each row's stacked observation and n-step next observation are all stored."""
        if self.frame_stack == 1:
            return np.ones(len(rows), dtype=bool)
        _, valid = store.history(rows, self.frame_stack - 1)
        # The next observation's stack ends at the n-step end, a later row of the same episode:
        # its history lies inside the row's own or after it, so ``valid`` covers it.
        return valid

    def _samples(
        self, draws: list[tuple[TransitionStore, np.ndarray]], env: VecNormalize | None
    ) -> DemoReplayBufferSamples:
        """One batch of the rows drawn from each store, in order.

        The frames are gathered straight into ``[B, K, *frame]`` arrays (one gather per key, store
        and stack), whose reshape to ``[B, *stacked]`` is a view for channel-first images and vectors.
        """
        n = sum(len(rows) for _, rows in draws)
        k = self.frame_stack
        obs = {key: np.empty((n, k, *lay.frame), dtype=lay.dtype) for key, lay in self.layouts.items()}
        next_obs = {key: np.empty((n, k, *lay.frame), dtype=lay.dtype) for key, lay in self.layouts.items()}
        fields: list[tuple[np.ndarray, ...]] = []
        offset = 0
        for store, rows in draws:
            part = slice(offset, offset + len(rows))
            offset += len(rows)
            returns, last, steps = store.n_step_indices(rows, self.n_steps, self.gamma)
            fields.append((store.actions[rows], store.terminations[last], returns, steps, store.is_demo[rows]))
            obs_chain, _ = store.history(rows, k - 1)
            # The next observation's stack: the newest K - 1 frames of the n-step end's own stack, then
            # its next frame, read from its successor where that holds it, else from next_observations.
            next_chain, _ = store.history(last, k - 1)
            successor = store.next_row[last]
            shared = (successor >= 0) & store.next_shared[last]
            next_chain[:, :-1] = next_chain[:, 1:]
            next_chain[:, -1] = np.where(shared, successor, last)
            own = np.flatnonzero(~shared)
            stored_next = _by_key(store.next_observations)
            for key, frames in _by_key(store.observations).items():
                newest = stored_next[key]
                np.take(frames, obs_chain, axis=0, out=obs[key][part], mode="clip")
                np.take(frames, next_chain, axis=0, out=next_obs[key][part], mode="clip")
                next_obs[key][part][own, -1] = newest[last[own]]
        actions, dones, rewards, steps, is_demo = (np.concatenate([f[i] for f in fields]) for i in range(5))
        discounts = (self.gamma ** steps.astype(np.float64)).astype(np.float32)
        return DemoReplayBufferSamples(
            observations=self._obs_to_torch(self._normalize_obs(self._stacked(obs), env)),  # type: ignore[arg-type]
            actions=self.to_torch(actions, copy=False),
            next_observations=self._obs_to_torch(self._normalize_obs(self._stacked(next_obs), env)),  # type: ignore[arg-type]
            dones=self.to_torch(dones.astype(np.float32), copy=False).reshape(-1, 1),
            rewards=self.to_torch(self._normalize_reward(rewards.reshape(-1, 1), env), copy=False),
            discounts=self.to_torch(discounts, copy=False).reshape(-1, 1),
            is_demo=th.as_tensor(is_demo, device=self.device),
        )

    def _stacked(self, frames: dict[str | None, np.ndarray]) -> NumpyObs:
        """``[B, *stacked]`` from ``[B, K, *frame]`` frames, oldest first, concatenated along the channel axis."""

        def stack(key: str | None, arr: np.ndarray) -> np.ndarray:
            lay = self.layouts[key]
            # Move the frame axis next to the channel axis: merging the two is the concatenation.
            return np.moveaxis(arr, 1, 1 + lay.axis).reshape(len(arr), *lay.stacked)

        if None in frames:
            return stack(None, frames[None])
        return {key: stack(key, arr) for key, arr in frames.items() if key is not None}

    def _obs_to_torch(self, obs: NumpyObs) -> TensorObs:
        # The arrays are fresh: no copy on a CPU device.
        if isinstance(obs, dict):
            return {k: self.to_torch(v, copy=False) for k, v in obs.items()}
        return self.to_torch(obs, copy=False)


class DemoDictReplayBuffer(DemoReplayBuffer):
    """:class:`DemoReplayBuffer` for Dict observation spaces (e.g. cameras plus proprioception)."""

    def __init__(self, buffer_size: int, observation_space: spaces.Space, *args: Any, **kwargs: Any) -> None:
        if not isinstance(observation_space, spaces.Dict):
            raise ValueError(f"DemoDictReplayBuffer needs a Dict observation space, got {observation_space}")
        super().__init__(buffer_size, observation_space, *args, **kwargs)


# Virtual subclasses: SB3 checks ``isinstance(buffer, ReplayBuffer)`` in ``load_replay_buffer`` and
# types ``replay_buffer_class`` as a ReplayBuffer; the stores replace ReplayBuffer's own arrays.
ReplayBuffer.register(DemoReplayBuffer)
DictReplayBuffer.register(DemoDictReplayBuffer)


def _layouts(space: spaces.Space, k: int) -> dict[str | None, FrameLayout]:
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


def _check_memory(online: int, demos: int, layouts: dict[str | None, FrameLayout], action_dim: int, mode: str) -> None:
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


#: Which added episodes are BC data (``add_episodes(..., as_demos=...)``, the algorithms' ``bc_data``).
DEMO_MODES = ("successes", "all")


def demo_mode(as_demos: bool | str) -> str | None:
    """``"successes"``, ``"all"`` or ``None`` (no episode is BC data) from an ``as_demos`` argument."""
    if as_demos is True or as_demos is False:
        return "successes" if as_demos else None
    if as_demos not in DEMO_MODES:
        raise ValueError(f"as_demos must be one of {DEMO_MODES} or True/False, got {as_demos!r}")
    return str(as_demos)


def _info_success(info: dict[str, Any]) -> bool:
    return bool(info.get("is_success", info.get("success", False)))


def env_frame_stack(env: Any) -> int:
    """The ``frame_stack`` of a VecEnv's envs (``c2f_envs`` envs made with ``frame_stack=K``), 1 if they have none.

    :raises ValueError: when the envs stack different numbers of frames
    """
    if env is None or not env.has_attr("frame_stack"):
        return 1
    stacks = {int(k) for k in env.get_attr("frame_stack")}
    if len(stacks) != 1:
        raise ValueError(f"The envs stack different numbers of frames: {sorted(stacks)}")
    return stacks.pop()
