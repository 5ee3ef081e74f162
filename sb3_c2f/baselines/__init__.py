"""Baselines of the head-to-head that are not in SB3 or sb3-contrib: the BC-alone controls

- :class:`BC`: plain behaviour cloning (an MLP, MSE on the demos' actions), offline.
- :class:`CBC`: CQN trained with its BC loss only (``rl_coef=0``; CQN paper, Table 1c), offline.

and an RL baseline with a BC objective:

- :class:`TD3BC`: TD3 with the TD3+BC actor loss (Fujimoto and Gu, 2021) on the demo rows.
"""

from sb3_c2f.baselines.bc import BC
from sb3_c2f.baselines.cbc import CBC
from sb3_c2f.baselines.td3bc import TD3BC

__all__ = ["BC", "CBC", "TD3BC"]
