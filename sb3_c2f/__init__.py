"""sb3-c2f: coarse-to-fine value-based RL (CQN, ARSQ) for Stable-Baselines3.

Importing this package does not import any simulator.
"""

from sb3_c2f.arsq import ARSQ
from sb3_c2f.common.buffers import DemoDictReplayBuffer, DemoReplayBuffer
from sb3_c2f.common.demos import load_episodes, save_episodes
from sb3_c2f.common.loss_guard import NonFiniteLossError
from sb3_c2f.common.sim_faults import SimFaultCounter
from sb3_c2f.common.wrappers import DemoActionScaling
from sb3_c2f.cqn import CQN
from sb3_c2f.version import __version__

__all__ = [
    "ARSQ",
    "CQN",
    "DemoActionScaling",
    "DemoDictReplayBuffer",
    "DemoReplayBuffer",
    "NonFiniteLossError",
    "SimFaultCounter",
    "__version__",
    "load_episodes",
    "save_episodes",
]
