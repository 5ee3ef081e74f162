"""Baselines of the head-to-head that are not in SB3 or sb3-contrib: the BC-alone controls

- :class:`BC`: plain behaviour cloning (an MLP, MSE on the demos' actions), offline.
- :class:`CBC`: CQN trained with its BC loss only (``rl_coef=0``; CQN paper, Table 1c), offline.

and RL baselines with a BC objective, as the CQN paper's baselines have one:

- :class:`DrQV2Plus`: the CQN paper's strong baseline (DrQ-v2 with a C51 critic and a BC term), from state or
  pixels (:class:`DrQV2PlusPixelPolicy`).
- :class:`TD3BC`: TD3 with the TD3+BC actor loss (Fujimoto and Gu, 2021) on the demo rows.

and :class:`RLPD` (Ball et al., 2023: SAC with LayerNorm critic ensembles and symmetric sampling of the
prior data; no BC term).
"""

from sb3_c2f.baselines.bc import BC
from sb3_c2f.baselines.cbc import CBC
from sb3_c2f.baselines.drqv2plus import DrQV2Plus, DrQV2PlusPixelPolicy
from sb3_c2f.baselines.rlpd import RLPD
from sb3_c2f.baselines.td3bc import TD3BC

__all__ = ["BC", "CBC", "RLPD", "TD3BC", "DrQV2Plus", "DrQV2PlusPixelPolicy"]
