"""Gymnasium registration of the suite (entry-point strings only: nothing heavy is imported here)."""

from __future__ import annotations

import gymnasium as gym

from c2f_envs.tasks import TASKS

ENTRY_POINT = "c2f_envs.metaworld_env:MetaWorldC2FEnv"


def register_envs() -> None:
    """Register every task of :data:`c2f_envs.tasks.TASKS` with its time limit (idempotent)."""
    for env_id, spec in TASKS.items():
        if env_id in gym.registry:
            continue
        gym.register(
            id=env_id,
            entry_point=ENTRY_POINT,
            max_episode_steps=spec.max_episode_steps,
            kwargs={"task": spec.mw_name},
        )


def list_tasks() -> list[str]:
    """Every registered id of the suite, e.g. ``"C2F/MW-drawer-open-v3"``, in the order of the tasks table."""
    return list(TASKS)
