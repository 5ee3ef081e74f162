"""Simulator faults seen while learning, counted by a callback that any SB3 algorithm can carry.

The ``c2f_envs`` tasks end an episode whose simulation became unstable with ``truncated=True`` and
``info["sim_error"]`` (the cause), so learning goes on from a fresh reset. :class:`SimFaultCounter` counts
those infos into ``model.n_sim_errors`` and logs the running total as ``rollout/sim_errors`` (only once
there is a fault, so fault-free logs keep their columns). CQN and ARSQ attach one to every ``learn()``;
pass one to an SB3 algorithm's ``learn(callback=...)`` to count its faults the same way.
"""

from __future__ import annotations

from stable_baselines3.common.callbacks import BaseCallback


class SimFaultCounter(BaseCallback):
    """Count the ``info["sim_error"]`` of every env step into ``model.n_sim_errors`` (all runs of the model
    together) and log ``rollout/sim_errors``; with the model's ``verbose >= 1`` each fault is printed."""

    def _on_step(self) -> bool:
        faults = [info["sim_error"] for info in self.locals.get("infos", ()) if info.get("sim_error")]
        total = int(getattr(self.model, "n_sim_errors", 0)) + len(faults)
        self.model.n_sim_errors = total  # type: ignore[attr-defined]
        if faults and self.model.verbose >= 1:
            for fault in faults:
                print(f"Simulator fault at step {self.num_timesteps} (episode truncated): {fault}")
        if total:  # recorded each step: the value stands until the next dump
            self.logger.record("rollout/sim_errors", total)
        return True


__all__ = ["SimFaultCounter"]
