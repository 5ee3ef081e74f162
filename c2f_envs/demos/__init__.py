"""Scripted demonstrations for every task of the suite, in both control modes.

Episodes use the Minari layout: a dict with ``observations`` (``T + 1`` rows; for Dict observation
spaces a dict of arrays), ``actions`` ``[T, act_dim]`` float32, ``rewards`` ``[T]`` float32,
``terminations`` / ``truncations`` ``[T]`` bool, ``infos`` (``{"is_success": [T] bool}``) and ``seed``,
the reset seed that replays the episode: ``env.reset(seed=ep["seed"])`` then ``ep["actions"]`` in order
(:class:`c2f_episodes.Episode`). Observations are single frames, also for ``frame_stack=K``.

Meta-World: hand-space (``ee_delta``) demos come from Meta-World's scripted policies run in the env
itself. Joint-space (``joint_delta``) demos replay the joint trajectory of that expert, run on a hand-space
copy of the task from the same reset seed, as joint targets of the joint-delta env; only replays that
succeed in the joint-delta env are kept.

robosuite (which ships no experts): task-space phase scripts turned into actions of the env's control
mode by differential IK (``joint_delta``) or as OSC deltas (``ee_delta``), see
:mod:`c2f_envs.demos.robosuite`.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

from c2f_episodes import Episode, EpisodeRecorder, is_successful


class DemoGenerationError(RuntimeError):
    """The scripted expert could not produce the requested number of successful episodes."""


def _expert(mw_name: str) -> Callable[[np.ndarray], np.ndarray]:
    from metaworld.policies import ENV_POLICY_MAP

    policy_cls: Any = ENV_POLICY_MAP[mw_name]
    return policy_cls().get_action


#: Replay settings tried in turn for a joint-delta demo: (lookahead steps, integral gain). The lookahead
#: makes up for the PD controller's lag; the integral term pushes the target past the reference where
#: contact forces hold the arm back (the mocap weld of the hand-space expert pushes much harder).
REPLAY_VARIANTS: tuple[tuple[int, float], ...] = ((2, 0.0), (2, 0.2), (2, 0.5), (2, 1.0))
#: A replay may run this much longer than its reference (fraction of the reference length, at least
#: REPLAY_MIN_EXTRA steps): a replay that needs far longer than the expert is a poor demonstration.
REPLAY_EXTRA = 0.5
REPLAY_MIN_EXTRA = 30


def _planning_env(base: Any, control: str) -> Any:
    """A state-only, unwrapped copy of ``base`` (same task and controller settings) for cheap trial runs."""
    from c2f_envs.metaworld_env import MetaWorldC2FEnv

    # Planning copies run the sparse task: their termination on success is the planners' success signal.
    kwargs: dict[str, Any] = {
        **base.init_kwargs,
        "control": control,
        "obs": "state",
        "render_mode": None,
        "reward": "sparse",
    }
    return MetaWorldC2FEnv(**kwargs)


#: What a planner's ``rollout`` passes each action through before stepping (see :func:`hold_action`).
Perturbation = Callable[[np.ndarray], np.ndarray]


def hold_action(action: np.ndarray, gripper: bool = True) -> np.ndarray:
    """The action that holds the arm still: zero deltas, the gripper command (last dimension) of ``action`` kept.

    Every arm of the suite has delta control (a zero action holds the pose) and a position-like gripper
    command, where 0 would half-open the fingers and drop what they hold.

    :param gripper: whether the last dimension is a gripper (``False``: all zeros)
    """
    held = np.zeros_like(action)
    if gripper:
        held[-1] = action[-1]
    return held


def _expert_run(
    env: Any, seed: int, limit: int, expert: Callable[[np.ndarray], np.ndarray], perturb: Perturbation | None = None
) -> dict:
    """Run the hand-space expert closed loop in an unwrapped ``ee_delta`` env for at most ``limit`` steps.

    :param perturb: applied to each of the expert's actions before the step (the expert reacts to the result)
    :return: the ``actions`` ``[T, 4]``, the arm's ``joints`` ``[T + 1, 7]`` along the way and ``success``.
    """
    env.reset(seed=seed)
    joints = [env.joint_positions]
    actions = []
    terminated = False
    with warnings.catch_warnings():
        # Meta-World's policies warn whenever their P-controller output exceeds the [-1, 1] box.
        warnings.filterwarnings("ignore", message="Constant\\(s\\) may be too high")
        for _ in range(limit):
            action = np.clip(expert(env.expert_observation()), -1.0, 1.0).astype(np.float32)
            if perturb is not None:
                action = perturb(action)
            _, _, terminated, truncated, _ = env.step(action)
            actions.append(action)
            joints.append(env.joint_positions)
            if terminated or truncated:  # truncated: a simulator fault, the env needs a reset
                break
    return {"actions": np.stack(actions), "joints": np.stack(joints), "success": bool(terminated)}


def _joint_replay(
    env: Any,
    seed: int,
    limit: int,
    reference: dict,
    lookahead: int,
    gain: float,
    perturb: Perturbation | None = None,
) -> tuple[np.ndarray, bool]:
    """Track the reference joint trajectory with joint-target deltas in an unwrapped ``joint_delta`` env.

    The target of step ``t`` is the reference ``lookahead`` steps past ``t + 1`` plus an integral of the
    tracking error; past the end of the reference it holds the last pose and gripper command.

    :param perturb: applied to each action before the step (the tracking corrects what it did)
    :return: the actions ``[T, 8]`` (at most ``limit``) and whether the task succeeded.
    """
    joints, grips = reference["joints"], reference["actions"][:, -1]
    env.reset(seed=seed)
    correction = np.zeros(joints.shape[1])
    actions = []
    for t in range(limit):
        goal = joints[min(t + 1 + lookahead, len(joints) - 1)] + correction
        delta = np.clip((goal - env.joint_targets) / env.max_joint_delta, -1.0, 1.0)
        action = np.append(delta, grips[min(t, len(grips) - 1)]).astype(np.float32)
        if perturb is not None:
            action = perturb(action)
        _, _, terminated, truncated, _ = env.step(action)
        actions.append(action)
        if terminated or truncated:
            return np.stack(actions), bool(terminated)
        correction += gain * (joints[min(t + 1, len(joints) - 1)] - env.joint_positions)
    return np.stack(actions), False


class ScriptedPlanner:
    """Finds scripted action sequences that succeed, on state-only copies of an env (no rendering)."""

    def __init__(self, base: Any, limit: int) -> None:
        self.control = base.control
        self.limit = limit
        self.expert = _expert(base.task)
        self._ee = _planning_env(base, "ee_delta")
        self._joint = _planning_env(base, "joint_delta") if base.control == "joint_delta" else None

    def _replay(self, seed: int, reference: dict) -> tuple[tuple[int, float], np.ndarray] | None:
        """The first replay setting whose joint-delta replay of ``reference`` succeeds in time, with its actions."""
        assert self._joint is not None
        n_ref = len(reference["actions"])
        limit = min(self.limit, n_ref + max(REPLAY_MIN_EXTRA, int(REPLAY_EXTRA * n_ref)))
        for variant in REPLAY_VARIANTS:
            actions, success = _joint_replay(self._joint, seed, limit, reference, *variant)
            if success:
                return variant, actions
        return None

    def plan(self, seed: int) -> np.ndarray | None:
        """Actions that solve the task from ``reset(seed=seed)`` in the env's control mode, or ``None``."""
        reference = _expert_run(self._ee, seed, self.limit, self.expert)
        if not reference["success"]:
            return None
        if self._joint is None:
            return reference["actions"]
        found = self._replay(seed, reference)
        return None if found is None else found[1]

    def rollout(self, seed: int, perturb: Perturbation) -> np.ndarray:
        """The expert's actions from ``reset(seed=seed)``, each passed through ``perturb`` before its step.

        The expert acts closed loop on what the perturbed actions did, to the time limit or the end of
        the episode, successful or not. Joint-delta control tracks the clean hand-space expert's joint
        trajectory with the replay setting :meth:`plan` would use (the first one when none succeeds).
        """
        if self._joint is None:
            return _expert_run(self._ee, seed, self.limit, self.expert, perturb)["actions"]
        reference = _expert_run(self._ee, seed, self.limit, self.expert)
        found = self._replay(seed, reference) if reference["success"] else None
        variant = REPLAY_VARIANTS[0] if found is None else found[0]
        return _joint_replay(self._joint, seed, self.limit, reference, *variant, perturb)[0]

    def close(self) -> None:
        self._ee.close()
        if self._joint is not None:
            self._joint.close()


def record_episode(env: gym.Env, seed: int, actions: np.ndarray) -> Episode:
    """Play ``actions`` in ``env`` from ``reset(seed=seed)`` and record the episode in the Minari layout.

    Playback stops early if the episode terminates or is truncated, or at the first success: a
    demonstration ends where the task is solved. With ``reward="dense"`` the env does not terminate there,
    so that last step is recorded as a truncation (the return continues past it; nothing is terminal).
    """
    obs, _ = env.reset(seed=seed)
    rec = EpisodeRecorder(obs, seed)
    for action in actions:
        obs, reward, terminated, truncated, info = env.step(action)
        truncated = truncated or (bool(info.get("is_success", False)) and not terminated)
        rec.add(obs, action, float(reward), terminated, truncated, info)
        if terminated or truncated:
            break
    return rec.episode()


def _time_limit(env: gym.Env) -> int:
    spec = env.spec
    if spec is None or spec.max_episode_steps is None:
        raise ValueError("generate_demos needs an env registered with max_episode_steps")
    return int(spec.max_episode_steps)


def _planner(env_id: str, base: Any, limit: int) -> Any:
    """The scripted planner of ``env_id``'s suite (each has ``plan(seed)``, ``rollout(seed, perturb)``, ``close()``)."""
    import importlib

    from c2f_envs.registration import planner_entry_point

    entry_point = planner_entry_point(env_id)
    if entry_point is None:
        raise ValueError(f"{env_id!r} has no scripted planner: {_known_ids()}")
    module, name = entry_point.split(":")
    return getattr(importlib.import_module(module), name)(base, limit)


def _known_ids() -> str:
    from c2f_envs.registration import list_tasks, toy_tasks_with_demos

    return f"scripted demos exist for {', '.join(list_tasks())} and the toy {', '.join(toy_tasks_with_demos())}"


def generate_demos(
    env_id: str,
    n_episodes: int,
    seed: int = 0,
    max_attempts: int | None = None,
    **make_kwargs: Any,
) -> list[Episode]:
    """Generate ``n_episodes`` successful scripted episodes of a registered task.

    The env is made with ``gym.make(env_id, **make_kwargs)`` (so ``control``, ``obs``, ``cameras`` and
    ``image_size`` apply, and images are recorded for pixel envs). Reset seeds ``seed``, ``seed + 1``, ...
    are tried in turn and failed episodes are skipped, up to ``max_attempts`` (default
    ``2 * n_episodes + 10``) tries.

    :param env_id: a task with a scripted planner: :func:`c2f_envs.list_tasks`, or the toy ``C2F/FineReach-v0``.
    :param n_episodes: number of successful episodes to return.
    :param seed: first reset seed.
    :param max_attempts: bound on the number of episodes tried.
    :param make_kwargs: options of the env (see :class:`c2f_envs.metaworld_env.MetaWorldC2FEnv` and
        :class:`c2f_envs.robosuite_env.RobosuiteC2FEnv`). A
        ``frame_stack`` option is ignored: episodes in the Minari layout keep single frames, and the
        replay buffer rebuilds the stacks of any ``K`` from them.
    :return: the episodes, each a dict in the Minari layout with its reset ``seed``.
    :raises DemoGenerationError: when fewer than ``n_episodes`` succeed within ``max_attempts``.
    """
    from c2f_envs.registration import planner_entry_point

    if planner_entry_point(env_id) is None:
        raise ValueError(f"Unknown env id {env_id!r}; {_known_ids()}")
    if n_episodes < 0:
        raise ValueError(f"n_episodes must be >= 0, got {n_episodes}")
    attempts = 2 * n_episodes + 10 if max_attempts is None else int(max_attempts)
    make_kwargs.pop("frame_stack", None)  # recorded as single frames, whatever K the learner stacks
    env = gym.make(env_id, **make_kwargs)
    base: Any = env.unwrapped
    planner = _planner(env_id, base, _time_limit(env))
    episodes: list[Episode] = []
    tried = 0
    try:
        while len(episodes) < n_episodes and tried < attempts:
            episode_seed = seed + tried
            tried += 1
            actions = planner.plan(episode_seed)
            if actions is None:
                continue
            # The plan comes from a state-only copy; MuJoCo is deterministic, but the recorded playback in
            # the requested env is what counts.
            episode = record_episode(env, episode_seed, actions)
            if is_successful(episode):
                episodes.append(episode)
    finally:
        planner.close()
        env.close()
    if len(episodes) < n_episodes:
        raise DemoGenerationError(
            f"{env_id} ({getattr(base, 'control', 'toy')}): only {len(episodes)} of {tried} scripted episodes "
            "succeeded "
            f"(seeds {seed}..{seed + tried - 1}), {n_episodes} requested; raise max_attempts or try another seed"
        )
    return episodes
