"""Baselines of the head-to-head that are not in SB3 or sb3-contrib: the BC-alone controls.

- :class:`BC`: plain behaviour cloning (an MLP, MSE on the demos' actions), offline.
- :class:`CBC`: CQN trained with its BC loss only (``rl_coef=0``; CQN paper, Table 1c), offline.
"""

from sb3_c2f.baselines.bc import BC
from sb3_c2f.baselines.cbc import CBC

__all__ = ["BC", "CBC"]
