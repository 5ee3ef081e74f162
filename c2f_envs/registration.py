"""Gymnasium registration of the suite (entry-point strings only: nothing heavy is imported here).

Every ``C2F/*`` id is registered with the factory :func:`make_env` as its entry point, so that
``gym.make(env_id, frame_stack=K)`` stacks frames for any task of any suite; the env class itself is
named by the ``env_entry_point`` keyword of the registration (see :func:`register_task`).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
from gymnasium.envs.registration import load_env_creator

from c2f_envs.tasks import RS_TASKS, TASKS, TOY_TASKS

#: The entry point of every registered id: :func:`make_env`.
ENTRY_POINT = "c2f_envs.registration:make_env"
#: The env class of the Meta-World tasks.
METAWORLD_ENTRY_POINT = "c2f_envs.metaworld_env:MetaWorldC2FEnv"
#: The env class of the robosuite tasks.
ROBOSUITE_ENTRY_POINT = "c2f_envs.robosuite_env:RobosuiteC2FEnv"
#: The suites of :func:`list_tasks`: the two benchmark suites, and the simulator-free toy tasks.
SUITES = ("metaworld", "robosuite", "toy")
#: The scripted planner (``"module:Class"``) of each benchmark suite; a toy task names its own.
PLANNERS = {
    "metaworld": "c2f_envs.demos:ScriptedPlanner",
    "robosuite": "c2f_envs.demos.robosuite:RobosuitePlanner",
}


def make_env(env_entry_point: str, frame_stack: int = 1, **kwargs: Any) -> gym.Env:
    """Build a task's env and stack its frames (the entry point of every ``C2F/*`` id).

    :param env_entry_point: ``"module:Class"`` of the env (or any callable returning a ``gym.Env``)
    :param frame_stack: number of stacked observations ``K`` (1: no stacking, the env as it is);
        see :class:`c2f_envs.frame_stack.FrameStack`
    :param kwargs: options of the env class
    """
    if int(frame_stack) != frame_stack or frame_stack < 1:
        raise ValueError(f"frame_stack must be a positive int, got {frame_stack!r}")
    env = load_env_creator(env_entry_point)(**kwargs)
    if not isinstance(env, gym.Env):
        raise TypeError(f"{env_entry_point} made a {type(env).__name__}, not a gymnasium.Env")
    if frame_stack == 1:
        return env
    from c2f_envs.frame_stack import FrameStack

    return FrameStack(env, int(frame_stack))


def register_task(env_id: str, env_entry_point: str, max_episode_steps: int | None, **kwargs: Any) -> None:
    """Register ``env_id`` through :func:`make_env` (idempotent), so that it takes ``frame_stack=K``.

    :param env_id: the Gymnasium id, e.g. ``"C2F/MW-drawer-open-v3"``
    :param env_entry_point: ``"module:Class"`` of the env
    :param max_episode_steps: time limit (``None``: none)
    :param kwargs: default options of the env class
    """
    if env_id in gym.registry:
        return
    gym.register(
        id=env_id,
        entry_point=ENTRY_POINT,
        max_episode_steps=max_episode_steps,
        kwargs={"env_entry_point": env_entry_point, **kwargs},
    )


def register_envs() -> None:
    """Register every task of :data:`c2f_envs.tasks.TASKS`, :data:`~c2f_envs.tasks.RS_TASKS` and
    :data:`~c2f_envs.tasks.TOY_TASKS` (idempotent)."""
    for env_id, spec in TASKS.items():
        register_task(env_id, METAWORLD_ENTRY_POINT, spec.max_episode_steps, task=spec.mw_name)
    for env_id, rs_spec in RS_TASKS.items():
        register_task(env_id, ROBOSUITE_ENTRY_POINT, rs_spec.max_episode_steps, task=rs_spec.rs_name)
    for env_id, toy_spec in TOY_TASKS.items():
        register_task(env_id, toy_spec.entry_point, toy_spec.max_episode_steps)


def suite_of(env_id: str) -> str | None:
    """The suite of a registered task id (one of :data:`SUITES`), ``None`` for any other id."""
    tables: tuple[dict[str, Any], ...] = (TASKS, RS_TASKS, TOY_TASKS)
    for suite, table in zip(SUITES, tables, strict=True):
        if env_id in table:
            return suite
    return None


def planner_entry_point(env_id: str) -> str | None:
    """``"module:Class"`` of the scripted planner of ``env_id`` (``None``: no scripted demos for it)."""
    suite = suite_of(env_id)
    if suite == "toy":
        return TOY_TASKS[env_id].planner
    return PLANNERS.get(suite or "")


def list_tasks(suite: str | None = None) -> list[str]:
    """Registered ids of the suite in the order of the tasks tables: Meta-World's, then robosuite's.

    :param suite: ``None`` (every task of the two benchmark suites), ``"metaworld"`` (e.g.
        ``"C2F/MW-drawer-open-v3"``), ``"robosuite"`` (e.g. ``"C2F/RS-Lift-v0"``) or ``"toy"`` (the
        simulator-free ``C2F/FineReach-v0`` and ``C2F/Precision-v0``, left out of ``None``: they are not benchmarks).
    """
    if suite not in (None, *SUITES):
        raise ValueError(f"Invalid suite={suite!r}; valid choices: None, {', '.join(repr(s) for s in SUITES)}")
    ids: list[str] = []
    if suite in (None, "metaworld"):
        ids += list(TASKS)
    if suite in (None, "robosuite"):
        ids += list(RS_TASKS)
    if suite == "toy":
        ids += list(TOY_TASKS)
    return ids


def toy_tasks_with_demos() -> list[str]:
    """The toy tasks that have a scripted planner (``generate_demos`` serves them beside :func:`list_tasks`)."""
    return [t for t in list_tasks("toy") if planner_entry_point(t) is not None]
