"""Baselines of the head-to-head that are not in SB3 or sb3-contrib: the BC-alone control (:class:`BC`)."""

from sb3_c2f.baselines.bc import BC

__all__ = ["BC"]
