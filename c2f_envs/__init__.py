"""c2f_envs: sparse-reward Meta-World v3 and robosuite suites with joint-delta control, pixels and scripted demos.

``import c2f_envs`` registers the tasks with Gymnasium (``gym.make("C2F/MW-drawer-open-v3")``,
``gym.make("C2F/RS-Lift-v0")``) without importing MuJoCo, Meta-World or robosuite; they are imported when
the first env is made. It also registers the simulator-free toy task ``C2F/FineReach-v0``
(``c2f_envs.toy``). :func:`make_dataset` writes graded offline datasets of the tasks (expert, noisy, mixed,
replay) as local Minari datasets (``c2f_envs.datasets``).
"""

from c2f_envs.datasets import QUALITIES, GradedDataset, dataset_episodes, make_dataset
from c2f_envs.demos import DemoGenerationError, generate_demos
from c2f_envs.registration import list_tasks, register_envs
from c2f_envs.tasks import ID_PREFIX, RS_ID_PREFIX, RS_TASKS, TASKS, TOY_TASKS, RobosuiteTaskSpec, TaskSpec, ToyTaskSpec
from c2f_envs.toy import fine_reach_demos

register_envs()

__all__ = [
    "ID_PREFIX",
    "QUALITIES",
    "RS_ID_PREFIX",
    "RS_TASKS",
    "TASKS",
    "TOY_TASKS",
    "DemoGenerationError",
    "GradedDataset",
    "RobosuiteTaskSpec",
    "TaskSpec",
    "ToyTaskSpec",
    "dataset_episodes",
    "fine_reach_demos",
    "generate_demos",
    "list_tasks",
    "make_dataset",
    "register_envs",
]
