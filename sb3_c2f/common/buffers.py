"""Demo-augmented replay buffers with n-step returns.

Two stores share one layout: an *online* ring buffer that the agent fills and a *demo*
store that online data never overwrites. ``sample()`` draws ``batch_size`` online rows
and ``demo_batch_size`` demo rows (the 50/50 batches of CQN and ARSQ) with an
``is_demo`` mask. Successful online episodes are copied into the demo store
(relabelling, CQN paper section 4 / appendix B).

Rows are stored flat (not ``[steps, n_envs]`` as in SB3), with a link from each row to the
next row of the same episode, so that whole episodes from data and interleaved
transitions from several envs live in the same store and n-step returns follow episodes.

Memory: every transition stores ``obs`` and ``next_obs``, i.e. two frames per row; an
84x84 RGB camera costs ``2 * 84 * 84 * 3 = 42,336`` bytes per row per camera (uint8),
times the frame stack. Low-dim arrays keep the observation space's dtype.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import BaseBuffer, DictReplayBuffer, ReplayBuffer
from stable_baselines3.common.vec_env import VecNormalize

from sb3_c2f.common.demos import Episode, is_successful

TensorObs = th.Tensor | dict[str, th.Tensor]
NumpyObs = np.ndarray | dict[str, np.ndarray]


class DemoReplayBufferSamples(NamedTuple):
    """A batch: SB3's ``ReplayBufferSamples`` fields plus ``is_demo``.

    ``dones`` is 1 where the n-step window ended in a true termination (no bootstrap);
    ``discounts`` is ``gamma ** k`` for a window of ``k`` steps; ``rewards`` is the
    discounted n-step return.
    """

    observations: TensorObs
    actions: th.Tensor
    next_observations: TensorObs
    dones: th.Tensor
    rewards: th.Tensor
    discounts: th.Tensor
    is_demo: th.Tensor


def _alloc(space: spaces.Space, capacity: int) -> NumpyObs:
    if isinstance(space, spaces.Dict):
        return {k: np.zeros((capacity, *(s.shape or ())), dtype=s.dtype) for k, s in space.spaces.items()}
    return np.zeros((capacity, *(space.shape or ())), dtype=space.dtype)


def _put(store: NumpyObs, rows: np.ndarray, values: NumpyObs) -> None:
    if isinstance(store, dict):
        assert isinstance(values, Mapping), "Dict observation space needs dict observations"
        for k, arr in store.items():
            arr[rows] = np.asarray(values[k]).reshape(len(rows), *arr.shape[1:])
    else:
        store[rows] = np.asarray(values).reshape(len(rows), *store.shape[1:])


def _take(store: NumpyObs, rows: np.ndarray) -> NumpyObs:
    if isinstance(store, dict):
        return {k: v[rows] for k, v in store.items()}
    return store[rows]


class TransitionStore:
    """Flat ring storage of transitions with per-row episode links.

    ``next_row[i]`` is the row holding the next transition of the same episode, or -1 when
    the episode ended at ``i`` or its continuation is not (yet, or any more) stored.

    :param capacity: number of rows
    :param observation_space: observation space (Box or Dict)
    :param action_dim: flat action size
    """

    def __init__(self, capacity: int, observation_space: spaces.Space, action_dim: int) -> None:
        if capacity < 1:
            raise ValueError(f"Store capacity must be positive, got {capacity}")
        self.capacity = capacity
        self.observations = _alloc(observation_space, capacity)
        self.next_observations = _alloc(observation_space, capacity)
        self.actions = np.zeros((capacity, action_dim), dtype=np.float32)
        self.rewards = np.zeros(capacity, dtype=np.float32)
        self.terminations = np.zeros(capacity, dtype=bool)
        self.ends = np.zeros(capacity, dtype=bool)  # episode ended here (termination or truncation)
        self.next_row = np.full(capacity, -1, dtype=np.int64)
        self.prev_row = np.full(capacity, -1, dtype=np.int64)
        self.stamp = np.full(capacity, -1, dtype=np.int64)  # write counter, to detect overwritten rows
        self.pos = 0
        self.full = False
        self.n_written = 0

    def size(self) -> int:
        return self.capacity if self.full else self.pos

    @property
    def nbytes(self) -> int:
        """Bytes of all arrays once written (numpy commits the memory lazily)."""
        arrays = [self.actions, self.rewards, self.terminations, self.ends, self.next_row, self.prev_row, self.stamp]
        for obs in (self.observations, self.next_observations):
            arrays += list(obs.values()) if isinstance(obs, dict) else [obs]
        return sum(a.nbytes for a in arrays)

    def add(
        self,
        obs: NumpyObs,
        next_obs: NumpyObs,
        actions: np.ndarray,
        rewards: np.ndarray,
        terminations: np.ndarray,
        ends: np.ndarray,
        prev_rows: np.ndarray,
    ) -> np.ndarray:
        """Write ``k`` rows; ``prev_rows[j]`` is the row that row ``j`` continues (-1: starts an episode).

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
        _put(self.observations, rows, obs)
        _put(self.next_observations, rows, next_obs)
        self.actions[rows] = np.asarray(actions, dtype=np.float32).reshape(k, -1)
        self.rewards[rows] = np.asarray(rewards, dtype=np.float32).reshape(k)
        self.terminations[rows] = np.asarray(terminations, dtype=bool).reshape(k)
        self.ends[rows] = np.asarray(ends, dtype=bool).reshape(k)
        self.next_row[rows] = -1
        prev_rows = np.asarray(prev_rows, dtype=np.int64).reshape(k)
        self.prev_row[rows] = prev_rows
        has_prev = prev_rows >= 0
        self.next_row[prev_rows[has_prev]] = rows[has_prev]
        self.stamp[rows] = self.n_written + np.arange(k)
        self.n_written += k
        self.pos = (self.pos + k) % self.capacity
        self.full = self.full or self.n_written >= self.capacity
        return rows

    def add_episode(self, episode: Episode) -> np.ndarray:
        """Write a whole episode (Minari layout, actions already scaled to the buffer's units)."""
        t = len(episode["actions"])
        obs = episode["observations"]
        first = {k: v[:-1] for k, v in obs.items()} if isinstance(obs, Mapping) else obs[:-1]
        nxt = {k: v[1:] for k, v in obs.items()} if isinstance(obs, Mapping) else obs[1:]
        terms = np.asarray(episode["terminations"], dtype=bool)
        ends = terms | np.asarray(episode["truncations"], dtype=bool)
        ends[-1] = True  # the stored episode ends here whatever its flags say
        prev = (self.pos + np.arange(t) - 1) % self.capacity
        prev[0] = -1
        return self.add(first, nxt, episode["actions"], episode["rewards"], terms, ends, prev)

    def copy_rows_from(self, other: TransitionStore, rows: np.ndarray) -> np.ndarray:
        """Append ``rows`` of ``other`` (one episode, in order) as one linked episode."""
        t = len(rows)
        prev = (self.pos + np.arange(t) - 1) % self.capacity
        prev[0] = -1
        ends = other.ends[rows].copy()
        ends[-1] = True
        return self.add(
            _take(other.observations, rows),
            _take(other.next_observations, rows),
            other.actions[rows],
            other.rewards[rows],
            other.terminations[rows],
            ends,
            prev,
        )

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


class DemoReplayBuffer(ReplayBuffer):
    """Replay buffer with a separate demo store, 50/50 batches and n-step returns.

    Reference: Seo et al., "Continuous Control with Coarse-to-fine Reinforcement Learning"
    (CQN, 2024), appendix B (demo store, relabelling); n-step returns as in
    ``stable_baselines3.common.buffers.NStepReplayBuffer``.

    :param buffer_size: rows of the online store (over all envs)
    :param observation_space: observation space
    :param action_space: action space
    :param device: torch device of the samples
    :param n_envs: number of parallel envs adding transitions
    :param optimize_memory_usage: not supported (must be False)
    :param handle_timeout_termination: treat ``info["TimeLimit.truncated"]`` as truncation
        (bootstrap) instead of termination
    :param demo_batch_size: demo rows per batch (0 disables demo sampling)
    :param demo_buffer_size: rows of the demo store (default: ``buffer_size``)
    :param n_steps: n-step return length
    :param gamma: discount of the n-step returns
    :param relabel_successes: copy online episodes that end in success into the demo store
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
    ) -> None:
        # Skip ReplayBuffer.__init__: it would allocate SB3's [steps, n_envs] arrays that this buffer does not use.
        BaseBuffer.__init__(self, buffer_size, observation_space, action_space, device, n_envs=n_envs)
        if optimize_memory_usage:
            raise ValueError("DemoReplayBuffer does not support optimize_memory_usage=True; pass False")
        if n_steps < 1:
            raise ValueError(f"n_steps must be >= 1, got {n_steps}")
        if buffer_size < n_envs:
            raise ValueError(f"buffer_size ({buffer_size}) must be at least n_envs ({n_envs})")
        self.optimize_memory_usage = False
        self.handle_timeout_termination = handle_timeout_termination
        self.demo_batch_size = demo_batch_size
        self.n_steps = n_steps
        self.gamma = gamma
        self.relabel_successes = relabel_successes
        self.online = TransitionStore(buffer_size, observation_space, self.action_dim)
        self.demos = TransitionStore(demo_buffer_size or buffer_size, observation_space, self.action_dim)
        _warn_if_too_large((self.online, self.demos))
        self.n_relabelled = 0
        self.end_episodes()

    # --- SB3 interface ----------------------------------------------------------------------
    def size(self) -> int:
        """Rows in the online store."""
        return self.online.size()

    @property
    def full(self) -> bool:  # type: ignore[override]
        return self.online.full

    @full.setter
    def full(self, value: bool) -> None:
        # BaseBuffer.__init__/reset assign it; the stores own the state.
        pass

    @property
    def pos(self) -> int:  # type: ignore[override]
        return self.online.pos

    @pos.setter
    def pos(self, value: int) -> None:
        pass

    def reset(self) -> None:
        """Empty the online store (the demo store is kept)."""
        if hasattr(self, "online"):
            self.online = TransitionStore(self.online.capacity, self.observation_space, self.action_dim)
            self.end_episodes()

    def end_episodes(self) -> None:
        """Forget the episodes in progress (call when the envs are reset outside ``add``)."""
        self._last_row = np.full(self.n_envs, -1, dtype=np.int64)
        self._episode_rows: list[list[int]] = [[] for _ in range(self.n_envs)]
        self._episode_stamp = np.full(self.n_envs, -1, dtype=np.int64)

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
        if self.handle_timeout_termination:
            timeouts = np.array([bool(info.get("TimeLimit.truncated", False)) for info in infos])
        else:
            timeouts = np.zeros(self.n_envs, dtype=bool)
        terminations = done & ~timeouts
        rows = self.online.add(obs, next_obs, action, reward, terminations, done, self._last_row)
        for env_idx in range(self.n_envs):
            if not self._episode_rows[env_idx]:
                self._episode_stamp[env_idx] = self.online.stamp[rows[env_idx]]
            self._episode_rows[env_idx].append(int(rows[env_idx]))
            if done[env_idx]:
                if self.relabel_successes and _info_success(infos[env_idx]):
                    self._relabel(env_idx)
                self._episode_rows[env_idx] = []
        self._last_row = np.where(done, -1, rows)

    def _relabel(self, env_idx: int) -> None:
        rows = np.asarray(self._episode_rows[env_idx], dtype=np.int64)
        # Rows of a long episode may have been overwritten since it started: copy only if intact.
        if self.online.stamp[rows[0]] != self._episode_stamp[env_idx] or len(rows) > self.demos.capacity:
            warnings.warn("A successful episode was longer than the store and was not relabelled as a demo")
            return
        self.demos.copy_rows_from(self.online, rows)
        self.n_relabelled += 1

    # --- episodes from data -------------------------------------------------------------------
    def add_episodes(self, episodes: Sequence[Episode], as_demos: bool = True) -> int:
        """Add whole episodes (Minari layout; observations in the buffer's layout, actions in [-1, 1]).

        Episodes always go into the online store; with ``as_demos`` the successful ones also go
        into the demo store (the demo store keeps only successes).

        :return: the number of episodes added to the demo store
        """
        n_demo = 0
        for ep in episodes:
            self.online.add_episode(ep)
            if as_demos and is_successful(ep):
                self.demos.add_episode(ep)
                n_demo += 1
        return n_demo

    @property
    def n_demo_rows(self) -> int:
        return self.demos.size()

    # --- sampling ------------------------------------------------------------------------------
    def sample(self, batch_size: int, env: VecNormalize | None = None) -> DemoReplayBufferSamples:  # type: ignore[override]
        """``batch_size`` online rows followed by ``demo_batch_size`` demo rows.

        If one store is empty, the other one provides the whole batch.
        """
        n_online, n_demo = self.online.size(), self.demos.size()
        if n_online == 0 and n_demo == 0:
            raise RuntimeError("Cannot sample: the replay buffer holds no transitions and no demonstrations")
        k_demo = self.demo_batch_size if n_demo > 0 else 0
        k_online = batch_size
        if n_online == 0:
            k_online, k_demo = 0, k_demo + batch_size
        online_rows = np.random.randint(0, n_online, size=k_online) if k_online else np.zeros(0, dtype=np.int64)
        demo_rows = np.random.randint(0, n_demo, size=k_demo) if k_demo else np.zeros(0, dtype=np.int64)
        parts = [self._gather(self.online, online_rows), self._gather(self.demos, demo_rows)]
        obs = _concat([p[0] for p in parts])
        next_obs = _concat([p[2] for p in parts])
        actions, dones, rewards, discounts = (np.concatenate([p[i] for p in parts]) for i in (1, 3, 4, 5))
        is_demo = np.concatenate([np.zeros(k_online, dtype=bool), np.ones(k_demo, dtype=bool)])
        return DemoReplayBufferSamples(
            observations=self._obs_to_torch(self._normalize_obs(obs, env)),  # type: ignore[arg-type]
            actions=self.to_torch(actions),
            next_observations=self._obs_to_torch(self._normalize_obs(next_obs, env)),  # type: ignore[arg-type]
            dones=self.to_torch(dones.astype(np.float32)).reshape(-1, 1),
            rewards=self.to_torch(self._normalize_reward(rewards.reshape(-1, 1), env)),
            discounts=self.to_torch(discounts.astype(np.float32)).reshape(-1, 1),
            is_demo=th.as_tensor(is_demo, device=self.device),
        )

    def _gather(self, store: TransitionStore, rows: np.ndarray) -> tuple[Any, ...]:
        returns, last, steps = store.n_step_indices(rows, self.n_steps, self.gamma)
        return (
            _take(store.observations, rows),
            store.actions[rows],
            _take(store.next_observations, last),
            store.terminations[last],
            returns,
            self.gamma ** steps.astype(np.float64),
        )

    def _obs_to_torch(self, obs: NumpyObs) -> TensorObs:
        if isinstance(obs, dict):
            return {k: self.to_torch(v) for k, v in obs.items()}
        return self.to_torch(obs)


class DemoDictReplayBuffer(DemoReplayBuffer, DictReplayBuffer):  # type: ignore[misc]
    """:class:`DemoReplayBuffer` for Dict observation spaces (e.g. cameras plus proprioception)."""

    def __init__(self, buffer_size: int, observation_space: spaces.Space, *args: Any, **kwargs: Any) -> None:
        if not isinstance(observation_space, spaces.Dict):
            raise ValueError(f"DemoDictReplayBuffer needs a Dict observation space, got {observation_space}")
        DemoReplayBuffer.__init__(self, buffer_size, observation_space, *args, **kwargs)


def _concat(parts: list[NumpyObs]) -> NumpyObs:
    if isinstance(parts[0], dict):
        return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}  # type: ignore[index]
    return np.concatenate(parts)  # type: ignore[arg-type]


def _warn_if_too_large(stores: Sequence[TransitionStore]) -> None:
    """numpy allocates lazily, so a buffer larger than memory fails late: say so up front."""
    try:
        pages, page_size = os.sysconf("SC_AVPHYS_PAGES"), os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):  # not available on this platform
        return
    total = sum(store.nbytes for store in stores)
    if total > pages * page_size:
        warnings.warn(
            f"The replay buffer needs {total / 1e9:.1f} GB when full but only {pages * page_size / 1e9:.1f} GB "
            "of memory are free: lower buffer_size (and demo_buffer_size)."
        )


def _info_success(info: dict[str, Any]) -> bool:
    return bool(info.get("is_success", info.get("success", False)))
