"""Demo-augmented replay buffers: episode stores, 50/50 batches, n-step returns and frame stacks.

Reference: Seo et al., "Continuous Control with Coarse-to-fine Reinforcement Learning" (CQN, 2024),
appendix B, and the authors' replay buffer (facts read from it are marked "authors").

**Stores.** An *online* ring buffer that the agent fills and a *demo* store that online data never
overwrites. ``sample(n)`` returns ``n`` rows: ``round(n * demo_fraction)`` demo rows after the online
ones (the 50/50 batches of CQN and ARSQ with the default 0.5). Rows are stored flat (not
``[steps, n_envs]`` as in SB3), each linked to the previous and the next row of its episode, so that
whole episodes from data and the interleaved transitions of several envs share one store, and n-step
returns and frame stacks follow episodes. The stores are :class:`sb3_c2f.common.stores.TransitionStore`.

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
from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import BaseBuffer, DictReplayBuffer, ReplayBuffer
from stable_baselines3.common.vec_env import VecNormalize

from sb3_c2f.common.demos import Episode, info_success, is_successful, match_observations, validate_episode
from sb3_c2f.common.stores import (
    MEMORY_CHECKS,
    NumpyObs,
    Transitions,
    TransitionStore,
    by_key,
    check_memory,
    frame_layouts,
)
from sb3_c2f.common.utils import (
    CHECK_FINITE_MODES,
    check_choice,
    check_saved_version,
    first_non_finite,
    package_version,
)

#: An observation batch on the torch device: one tensor, or one per key of a Dict space.
TensorObs = th.Tensor | dict[str, th.Tensor]

#: Values of ``sampling``.
SAMPLING_MODES = ("episode", "transition")
#: Redraws of rows with lost frame history before ``sample()`` gives up (each redraw is vectorised).
_MAX_REDRAWS = 100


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


class _OnlineStoreField:
    """A ``ReplayBuffer`` attribute of :class:`DemoReplayBuffer` that is its online store's, read-only.

    ``BaseBuffer.__init__`` and ``reset()`` assign ``pos = 0`` and ``full = False``, the values of an empty
    store: such an assignment passes, any other raises (the store owns its ring position and arrays).
    """

    def __init__(self, doc: str) -> None:
        self.__doc__ = doc

    def __set_name__(self, owner: type, name: str) -> None:
        self.name = name

    def __get__(self, buffer: Any, owner: type | None = None) -> Any:
        return self if buffer is None else getattr(buffer.online, self.name)

    def __set__(self, buffer: Any, value: Any) -> None:
        built = "online" in buffer.__dict__  # before the stores exist (BaseBuffer.__init__), nothing to keep
        if built and not (isinstance(value, int) and value == getattr(buffer.online, self.name)):
            raise AttributeError(f"DemoReplayBuffer.{self.name} is the online store's and is read-only")


class DemoReplayBuffer(ReplayBuffer):
    """Replay buffer with a demo store, 50/50 batches, n-step returns, demo flags and frame stacks.

    Reference: Seo et al., "Continuous Control with Coarse-to-fine Reinforcement Learning"
    (CQN, 2024), appendix B (demo store, relabelling); n-step returns as in
    ``stable_baselines3.common.buffers.NStepReplayBuffer``. See the module docstring for the
    sampling, demo flags and frame stacks.

    A subclass of SB3's ``ReplayBuffer`` (so SAC, TD3, TQC and CrossQ take it unmodified as
    ``replay_buffer_class``, and ``load_replay_buffer`` accepts it) with one difference of layout,
    which is its contract: it stores flat rows in two :class:`~sb3_c2f.common.stores.TransitionStore`
    (``online`` and ``demos``), not ``[steps, n_envs]`` arrays. ``__init__`` therefore runs
    ``BaseBuffer.__init__``, not ``ReplayBuffer.__init__`` (whose arrays of stacked observations would
    stay empty), and the ``ReplayBuffer`` attributes are the online store's: ``buffer_size`` counts its
    rows over all envs; ``pos`` and ``full`` are its ring position in rows (read-only: the store owns
    them); ``observations``, ``next_observations``, ``actions`` and ``rewards`` are its arrays,
    ``[buffer_size, ...]`` (one frame per row with ``frame_stack > 1``), and ``dones`` and
    ``timeouts`` copies of its flags. ``sample(n)`` returns exactly ``n`` rows, as SB3's does.

    :param buffer_size: rows of the online store (over all envs)
    :param observation_space: observation space (Box or Dict; stacked frames when ``frame_stack > 1``)
    :param action_space: action space
    :param device: torch device of the samples
    :param n_envs: number of parallel envs adding transitions
    :param optimize_memory_usage: not supported (must be False; ``frame_stack`` saves the memory)
    :param handle_timeout_termination: treat ``info["TimeLimit.truncated"]`` as truncation
        (bootstrap) instead of termination
    :param demo_fraction: the share of each batch drawn from the demo store, ``round(n * demo_fraction)``
        of ``n`` rows (0.5: the 50/50 batches of CQN, ARSQ and RLPD; 0 disables demo sampling); while one
        store is empty the other one provides the whole batch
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
        demo_fraction: float = 0.5,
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
        if not 0.0 <= demo_fraction <= 1.0:
            raise ValueError(f"demo_fraction must lie in [0, 1], got {demo_fraction!r}")
        if optimize_memory_usage:
            raise ValueError("DemoReplayBuffer does not support optimize_memory_usage=True; pass False")
        if n_steps < 1:
            raise ValueError(f"n_steps must be >= 1, got {n_steps}")
        if buffer_size < n_envs:
            raise ValueError(f"buffer_size ({buffer_size}) must be at least n_envs ({n_envs})")
        if int(frame_stack) != frame_stack or frame_stack < 1:
            raise ValueError(f"frame_stack must be a positive int, got {frame_stack!r}")
        check_choice("sampling", sampling, SAMPLING_MODES)
        check_choice("memory_check", memory_check, MEMORY_CHECKS)
        check_choice("check_finite", check_finite, CHECK_FINITE_MODES)
        self.optimize_memory_usage = False
        self.handle_timeout_termination = handle_timeout_termination
        self.demo_fraction = float(demo_fraction)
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
        self.layouts = frame_layouts(observation_space, self.frame_stack)
        demo_size = demo_buffer_size or buffer_size
        if memory_check != "off":
            check_memory(buffer_size, demo_size, self.layouts, self.action_dim, memory_check)
        self.online = TransitionStore(buffer_size, self.layouts, self.action_dim)
        self.demos = TransitionStore(demo_size, self.layouts, self.action_dim)
        self.n_relabelled = 0
        self.end_episodes()

    # --- SB3 interface ----------------------------------------------------------------------
    def size(self) -> int:
        """Rows in the online store."""
        return self.online.size()

    # SB3's ring counters and arrays are the online store's.
    pos = _OnlineStoreField("The row the online store writes next.")
    full = _OnlineStoreField("Whether the online store has wrapped around.")
    observations = _OnlineStoreField("The online store's observations, ``[buffer_size, *frame]`` (a view).")
    next_observations = _OnlineStoreField("The online store's next observations, ``[buffer_size, *frame]`` (a view).")
    actions = _OnlineStoreField("The online store's actions, ``[buffer_size, action_dim]`` (a view).")
    rewards = _OnlineStoreField("The online store's one-step rewards, ``[buffer_size]`` (a view).")

    @property
    def dones(self) -> np.ndarray:  # type: ignore[override]
        """Where the online store's episodes ended (termination or truncation), ``[buffer_size]`` (a copy)."""
        return self.online.ends.astype(np.float32)

    @property
    def timeouts(self) -> np.ndarray:  # type: ignore[override]
        """Where they ended by truncation, ``[buffer_size]`` (a copy)."""
        return (self.online.ends & ~self.online.terminations).astype(np.float32)

    def __getstate__(self) -> dict[str, Any]:
        # The version stamp lets a later sb3-c2f refuse this file clearly instead of misreading it.
        return {**self.__dict__, "saved_by": package_version()}

    def __setstate__(self, state: dict[str, Any]) -> None:
        state = dict(state)
        check_saved_version(state.pop("saved_by", None), "This replay buffer")
        state.setdefault("_succeeded", np.zeros(state["n_envs"], dtype=bool))  # saved before success at any step
        self.__dict__.update(state)

    def reset(self) -> None:
        """Empty the online store (the demo store is kept)."""
        self.online = TransitionStore(self.online.capacity, self.layouts, self.action_dim)
        super().reset()
        self.end_episodes()

    def end_episodes(self) -> None:
        """End the episodes in progress where they are (call when the envs are reset outside ``add``)."""
        for env_idx in range(len(getattr(self, "_episode_rows", []))):
            self._end_episode(env_idx)
        self._last_row = np.full(self.n_envs, -1, dtype=np.int64)
        self._episode_rows: list[list[int]] = [[] for _ in range(self.n_envs)]
        self._episode_ids = np.full(self.n_envs, -1, dtype=np.int64)
        self._succeeded = np.zeros(self.n_envs, dtype=bool)  # per env: the episode in progress succeeded

    def add(  # type: ignore[override]
        self,
        obs: NumpyObs,
        next_obs: NumpyObs,
        action: np.ndarray,
        reward: np.ndarray,
        done: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        """Store one step of each env (SB3's ``ReplayBuffer.add``): ``infos`` carry ``TimeLimit.truncated``
        and ``is_success``; an episode that ends successfully is copied into the demo store when
        ``relabel_successes``."""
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
        data = Transitions(self._newest_frames(obs), self._newest_frames(next_obs), action, reward, terminations, done)
        rows = store.add(data, prev, self._episode_ids.copy(), steps)
        for env_idx in range(self.n_envs):  # a loop over envs, for their episodes in progress
            self._episode_rows[env_idx].append(int(rows[env_idx]))
            # Success at any step (is_successful): a dense-reward episode runs on after reaching its goal.
            self._succeeded[env_idx] |= info_success(infos[env_idx])
            if done[env_idx]:
                if self.relabel_successes and self._succeeded[env_idx]:
                    self._relabel(env_idx)
                self._end_episode(env_idx)
        self._last_row = np.where(done, -1, rows)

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
        self._succeeded[env_idx] = False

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
        matched = match_observations(obs, self.observation_space, index, self.frame_stack, transpose=False)

        def newest(key: str | None, value: np.ndarray) -> np.ndarray:
            return self._newest(key, value) if value.shape[1:] == self.layouts[key].stacked else value

        if isinstance(matched, Mapping):
            return {key: newest(key, value) for key, value in matched.items()}
        return newest(None, matched)

    # --- sampling ------------------------------------------------------------------------------
    def sample(self, batch_size: int, env: VecNormalize | None = None) -> DemoReplayBufferSamples:  # type: ignore[override]
        """``batch_size`` rows: the online ones, then ``round(batch_size * demo_fraction)`` demo rows, with their
        demo flags. While one store is empty, the other one provides the whole batch.
        """
        n_online, n_demo = self.online.size(), self.demos.size()
        if n_online == 0 and n_demo == 0:
            raise RuntimeError("Cannot sample: the replay buffer holds no transitions and no demonstrations")
        k_demo = round(batch_size * self.demo_fraction) if n_demo > 0 else 0
        if n_online == 0:
            k_demo = batch_size
        k_online = batch_size - k_demo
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
            stored_next = by_key(store.next_observations)
            for key, frames in by_key(store.observations).items():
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


class DemoDictReplayBuffer(DemoReplayBuffer, DictReplayBuffer):  # type: ignore[misc]
    """:class:`DemoReplayBuffer` for Dict observation spaces (e.g. cameras plus proprioception)."""

    def __init__(self, buffer_size: int, observation_space: spaces.Space, *args: Any, **kwargs: Any) -> None:
        if not isinstance(observation_space, spaces.Dict):
            raise ValueError(f"DemoDictReplayBuffer needs a Dict observation space, got {observation_space}")
        super().__init__(buffer_size, observation_space, *args, **kwargs)


#: Which added episodes are BC data (``add_episodes(..., as_demos=...)``, the algorithms' ``bc_data``).
DEMO_MODES = ("successes", "all")


def demo_mode(as_demos: bool | str) -> str | None:
    """``"successes"``, ``"all"`` or ``None`` (no episode is BC data) from an ``as_demos`` argument."""
    if as_demos is True or as_demos is False:
        return "successes" if as_demos else None
    if as_demos not in DEMO_MODES:
        raise ValueError(f"as_demos must be one of {DEMO_MODES} or True/False, got {as_demos!r}")
    return str(as_demos)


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
