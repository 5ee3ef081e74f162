"""CBC: CQN trained with its BC loss alone (Seo et al., 2024, Table 1c), the coarse-to-fine BC control.

The critic, the action coding and the margin + FOSD losses on the demo rows are CQN's; the RL loss is
off (``rl_coef=0``), so the critic only ranks the demo bins above the others. As for
:class:`~sb3_c2f.baselines.bc.BC`, it learns offline (:meth:`CBC.pretrain`, ``offline_updates`` updates),
and ``learn`` steps the env without updating, so its curve is flat over env steps: the share of CQN's
result that its BC term gives.
"""

from __future__ import annotations

from typing import Any

from sb3_c2f.cqn import CQN


class CBC(CQN):
    """CQN with ``rl_coef=0``, trained offline only.

    :param policy: as for :class:`~sb3_c2f.CQN`
    :param env: env or env id
    :param offline_updates: updates of :meth:`pretrain` when called without a count; the benchmark runner
        runs them before the first env step
    :param kwargs: :class:`~sb3_c2f.CQN`'s arguments (``demonstrations``, ``levels``, ``bins``, ...);
        ``rl_coef`` is fixed at 0
    """

    def __init__(self, policy: Any, env: Any, *, offline_updates: int = 3000, **kwargs: Any) -> None:
        if kwargs.pop("rl_coef", 0.0) != 0.0:
            raise ValueError("CBC is CQN with rl_coef=0; use CQN for a non-zero RL loss")
        super().__init__(policy, env, rl_coef=0.0, **kwargs)
        self.offline_updates = offline_updates

    def pretrain(self, gradient_steps: int | None = None, *args: Any, **kwargs: Any) -> CBC:  # type: ignore[override]
        """``gradient_steps`` (default: ``offline_updates``) BC-only updates on the demos."""
        self._offline = True
        try:
            super().pretrain(self.offline_updates if gradient_steps is None else gradient_steps, *args, **kwargs)
        finally:
            self._offline = False
        return self

    def train(self, gradient_steps: int, batch_size: int = 256) -> None:
        """Updates only inside :meth:`pretrain`: online steps change nothing (a flat curve over env steps)."""
        if getattr(self, "_offline", False):
            super().train(gradient_steps, batch_size)


__all__ = ["CBC"]
