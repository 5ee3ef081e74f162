"""The Meta-World v3 and robosuite tasks of the suite, their ids and episode limits.

This module is import-light: it only holds data (no MuJoCo, no Meta-World).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

#: Namespace of every registered id: ``C2F/MW-<meta-world task without -v3>-v3``.
ID_PREFIX = "C2F/MW-"


class _SuiteTaskSpec:
    """What the task specs of the simulator suites share: frozen dataclasses of the task's name in its
    simulator, ``max_episode_steps`` and ``category``, registered under an id made from the name.

    A subclass gives its id as a :meth:`str.format` template of the spec, e.g.
    ``class TaskSpec(_SuiteTaskSpec, id_template=ID_PREFIX + "{0.mw_name}")``.

    :param max_episode_steps: time limit of the registered env, derived from the scripted expert's
        episode lengths (see ``benchmarks/envs_demo_success.py --unlimited``, with ``--suite robosuite``
        for robosuite).
    :param category: a short label grouping the task with similar RLBench tasks.
    """

    _id_template: ClassVar[str]

    def __init_subclass__(cls, id_template: str, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        cls._id_template = id_template

    @property
    def env_id(self) -> str:
        """The Gymnasium id under which the task is registered."""
        return self._id_template.format(self)


@dataclass(frozen=True)
class TaskSpec(_SuiteTaskSpec, id_template=ID_PREFIX + "{0.mw_name}"):
    """One Meta-World task of the suite (``max_episode_steps`` and ``category``: see :class:`_SuiteTaskSpec`).

    :param mw_name: the Meta-World v3 environment name (e.g. ``"drawer-open-v3"``).
    """

    mw_name: str
    max_episode_steps: int
    category: str


# Episode limits: 1.5 x the longest successful scripted demo over seeds 0-49 in either control mode, rounded up
# to a multiple of 10, at most 500 (measured by `benchmarks/envs_demo_success.py --unlimited`; see docs/envs.md).
_TASKS: tuple[TaskSpec, ...] = (
    TaskSpec("drawer-open-v3", 140, "drawer"),
    TaskSpec("drawer-close-v3", 120, "drawer"),
    TaskSpec("door-open-v3", 180, "door"),
    TaskSpec("door-close-v3", 120, "door"),
    TaskSpec("door-unlock-v3", 150, "door"),
    TaskSpec("window-open-v3", 150, "window"),
    TaskSpec("window-close-v3", 140, "window"),
    TaskSpec("button-press-v3", 130, "button"),
    TaskSpec("coffee-button-v3", 70, "button"),
    TaskSpec("handle-press-v3", 80, "button"),
    TaskSpec("lever-pull-v3", 170, "lever"),
    TaskSpec("faucet-open-v3", 120, "faucet"),
    TaskSpec("faucet-close-v3", 130, "faucet"),
    TaskSpec("dial-turn-v3", 180, "faucet"),
    TaskSpec("pick-place-v3", 100, "pick-and-place"),
    TaskSpec("pick-out-of-hole-v3", 190, "pick-and-place"),
    TaskSpec("bin-picking-v3", 410, "pick-and-place"),
    TaskSpec("push-v3", 150, "push"),
    TaskSpec("plate-slide-v3", 110, "push"),
    TaskSpec("coffee-pull-v3", 170, "push"),
    TaskSpec("peg-insert-side-v3", 500, "peg insertion"),
    TaskSpec("assembly-v3", 160, "assembly"),
    TaskSpec("disassemble-v3", 470, "assembly"),
    TaskSpec("shelf-place-v3", 190, "shelf placing"),
    TaskSpec("sweep-into-v3", 100, "sweeping"),
    TaskSpec("sweep-v3", 170, "sweeping"),
    TaskSpec("hammer-v3", 120, "hammering"),
    TaskSpec("basketball-v3", 500, "basketball"),
    TaskSpec("reach-v3", 110, "reaching"),
    TaskSpec("stick-push-v3", 130, "tool use"),
)

#: The Meta-World tasks by id.
TASKS: dict[str, TaskSpec] = {spec.env_id: spec for spec in _TASKS}


#: Namespace of the robosuite ids: ``C2F/RS-<robosuite environment>-v0``.
RS_ID_PREFIX = "C2F/RS-"


@dataclass(frozen=True)
class RobosuiteTaskSpec(_SuiteTaskSpec, id_template=RS_ID_PREFIX + "{0.rs_name}-v0"):
    """One robosuite task of the suite, Panda arm, 20 steps per second (the other fields: :class:`_SuiteTaskSpec`).

    :param rs_name: the robosuite environment name (e.g. ``"Lift"``).
    """

    rs_name: str
    max_episode_steps: int
    category: str


# Episode limits: 1.5 x the longest successful scripted demo over seeds 0-49 in either control mode, rounded up
# to a multiple of 10 (measured by `benchmarks/envs_demo_success.py --suite robosuite --unlimited`; see docs/envs.md).
_RS_TASKS: tuple[RobosuiteTaskSpec, ...] = (
    RobosuiteTaskSpec("Lift", max_episode_steps=60, category="pick-and-lift"),
    RobosuiteTaskSpec("Stack", max_episode_steps=150, category="stacking"),
    RobosuiteTaskSpec("Door", max_episode_steps=190, category="door"),
    RobosuiteTaskSpec("PickPlaceCan", max_episode_steps=300, category="pick-and-place"),
    RobosuiteTaskSpec("NutAssemblyRound", max_episode_steps=290, category="assembly"),
    RobosuiteTaskSpec("NutAssemblySquare", max_episode_steps=320, category="assembly"),
)

#: The robosuite tasks by id.
RS_TASKS: dict[str, RobosuiteTaskSpec] = {spec.env_id: spec for spec in _RS_TASKS}


@dataclass(frozen=True)
class ToyTaskSpec:
    """One simulator-free toy task (``c2f_envs.toy``): registered, planned and recorded like the suites' tasks.

    :param env_id: the Gymnasium id
    :param entry_point: ``"module:Class"`` of the env
    :param max_episode_steps: time limit of the registered env
    :param planner: ``"module:Class"`` of its scripted planner (``None``: no scripted demos)
    """

    env_id: str
    entry_point: str
    max_episode_steps: int
    planner: str | None


FINE_REACH_ID = "C2F/FineReach-v0"
PRECISION_ID = "C2F/Precision-v0"
_TOY_TASKS: tuple[ToyTaskSpec, ...] = (
    ToyTaskSpec(FINE_REACH_ID, "c2f_envs.toy:FineReachEnv", 50, "c2f_envs.toy:FineReachPlanner"),
    ToyTaskSpec(PRECISION_ID, "c2f_envs.toy:PrecisionEnv", 1, None),
)

#: The simulator-free toy tasks by id.
TOY_TASKS: dict[str, ToyTaskSpec] = {spec.env_id: spec for spec in _TOY_TASKS}
