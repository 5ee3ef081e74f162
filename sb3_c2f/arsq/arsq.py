"""ARSQ: Auto-Regressive Soft Q-learning.

Reference: Jijia Liu, Feng Gao, Qingmin Liao, Chao Yu, Yu Wang, "Learning from Suboptimal
Data in Continuous Control via Auto-Regressive Soft Q-Network", ICML 2025.
https://sites.google.com/view/ar-soft-q
"""

from __future__ import annotations

from typing import Any, ClassVar, TypeVar

import torch as th
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.torch_layers import FlattenExtractor
from stable_baselines3.common.type_aliases import GymEnv, Schedule
from stable_baselines3.common.utils import polyak_update
from torch import nn

from sb3_c2f.arsq.policies import AdvantageEnsemble, ARSQPolicy, CnnPolicy, MlpPolicy, MultiInputPolicy, ValueEnsemble
from sb3_c2f.common.buffers import DemoReplayBufferSamples
from sb3_c2f.common.distributional import LOGSUMEXP_FLOOR
from sb3_c2f.common.losses import logsumexp_margin_loss, margin_loss
from sb3_c2f.common.off_policy import C2FOffPolicyAlgorithm

SelfARSQ = TypeVar("SelfARSQ", bound="ARSQ")

BC_LOSSES = ("margin", "bc-v", "none")


class ARSQ(C2FOffPolicyAlgorithm):
    """Auto-Regressive Soft Q-learning (ARSQ), with demonstrations.

    Actions are coarse-to-fine bin indices chosen position by position, ``L * D`` positions
    (level, dimension), levels outer and dimensions inner. Two soft value networks ``V_i`` and
    two advantage networks ``A_i`` (a shared backbone with one head per position), each with its
    own feature trunks, give ``Q_i(s, a) = V_i(s) + sum_p A_i,p``, with each head normalised so
    that ``sum_bins exp(A / alpha) = 1`` (theorem 4.3). Loss on 50/50 online/demo batches
    (``loss_normalization="authors"``, as in the authors' D4RL ``sqar.py``)::

        rl_coef * sum_i mean_rows (V_i(s) + A_i(s, a) - y)^2,   y = r_n + gamma^n (1 - terminal) min_i V_i'(s')
        + bc_coef * sum_i sum_{demo rows} sum_positions BC_p(A_i) / n_demo

    where ``V_i'`` are EMA targets (eq. 17-18) and ``BC_p`` is the mean over the ``B - 1`` other
    bins of ``max(A(bin) - A(demo), C_m)`` (margin type). ``"mean"`` is this project's first
    version: the paper's ``1/2`` on the squared error and BC averaged over positions and summed
    over bins (its BC:RL weight is ``2 (B - 1) / (L D)`` times the authors'). Every row flagged as
    a demo by the buffer gets BC. Defaults follow the RLBench column of the paper (Table 2) and
    the authors' code (1-step returns: an n-step return would drop the intermediate
    ``-alpha log pi`` terms of the soft target); :attr:`DENSE_STATE_PRESET` holds the D4RL column.

    :param policy: ``"MlpPolicy"``, ``"CnnPolicy"``, ``"MultiInputPolicy"`` or a policy class
    :param env: env or env id
    :param learning_rate: learning rate (constant or schedule)
    :param alpha: soft Q-learning temperature
    :param bc_margin: ``C_m`` of the BC loss (paper: -0.01 on RLBench, -1 on D4RL)
    :param bc_loss: ``"margin"`` (eq. 15: ``max(A(bin) - A(demo), C_m)`` on the other bins),
        ``"bc-v"`` (eq. 22: ``max(logsumexp_{bins != demo} A - A(demo), C_m)``) or ``"none"``
    :param dims_outer: condition dimensions outer and levels inner (the paper's "Swap" ablation)
    :param n_steps: n-step return length (1, the authors' released configs)
    :param mixed_precision: run the update's matrix products under bf16 autocast (``"auto"``: only
        where bf16 is native, see :mod:`sb3_c2f.common.precision`); the head outputs are cast to fp32
        before the ``alpha``-normalisation and the losses, acting stays fp32. bf16 keeps about three
        significant digits of ``u``, and ``u / alpha`` magnifies that rounding by ``1 / alpha`` (1000
        at the default): a speed switch, off by default
    :param policy_kwargs: policy keyword arguments (``net_arch``, ``activation_fn``, ``layer_norm``,
        ``trunk_dim``, the ablations ``dim_conditioning`` / ``backbone`` / ``position_input``, ...;
        see :class:`~sb3_c2f.arsq.policies.ARSQPolicy`)
    :param kwargs: the shared arguments of :class:`~sb3_c2f.common.off_policy.C2FOffPolicyAlgorithm`
        (``levels``, ``bins``, ``act_with`` (the paper: targets on RLBench, online networks on D4RL),
        ``buffer_size``, ``batch_size``, ``demonstrations``, ``tau``, ``rl_coef``, ...)
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {
        "MlpPolicy": MlpPolicy,
        "CnnPolicy": CnnPolicy,
        "MultiInputPolicy": MultiInputPolicy,
    }
    #: The paper's D4RL column (Table 2) for dense-reward state tasks:
    #: ``ARSQ("MlpPolicy", env, **ARSQ.DENSE_STATE_PRESET)`` or :meth:`dense_state`.
    #: Table 2 lists a batch of 512 for both columns; as in the RLBench defaults that is
    #: 256 online + 256 demo rows (set ``batch_size=512`` when there are no demos).
    #: Features come straight from the flattened state (appendix B.3), no trunk.
    DENSE_STATE_PRESET: ClassVar[dict[str, Any]] = {
        "alpha": 0.01,
        "levels": 2,
        "bins": 7,
        "learning_rate": 3e-4,
        "weight_decay": 0.0,
        "tau": 0.005,
        "batch_size": 256,
        "demo_batch_size": 256,
        "rl_coef": 1.0,
        "bc_margin": -1.0,
        "act_with": "online",
        "policy_kwargs": {
            "net_arch": [512, 512, 512],
            "activation_fn": nn.Tanh,
            "layer_norm": False,
            "trunk_dim": None,
            "optimizer_class": th.optim.Adam,
            "features_extractor_class": FlattenExtractor,
        },
    }
    bc_losses = BC_LOSSES
    policy: ARSQPolicy
    value_net: ValueEnsemble
    value_net_target: ValueEnsemble
    advantage_net: AdvantageEnsemble
    advantage_net_target: AdvantageEnsemble

    def __init__(
        self,
        policy: str | type[ARSQPolicy],
        env: GymEnv | str | None,
        learning_rate: float | Schedule = 5e-5,
        *,
        alpha: float = 0.001,
        bc_margin: float = -0.01,
        bc_loss: str = "margin",
        dims_outer: bool = False,
        n_steps: int = 1,
        policy_kwargs: dict[str, Any] | None = None,
        **kwargs: Any,
    ) -> None:
        super().__init__(
            policy,
            env,
            learning_rate,
            n_steps=n_steps,
            bc_margin=bc_margin,
            bc_loss=bc_loss,
            policy_kwargs={"alpha": alpha, "dims_outer": dims_outer, **(policy_kwargs or {})},
            **kwargs,
        )

    @classmethod
    def dense_state(
        cls: type[SelfARSQ], policy: str | type[ARSQPolicy], env: GymEnv | str | None, **kwargs: Any
    ) -> SelfARSQ:
        """An ARSQ with :attr:`DENSE_STATE_PRESET`; ``kwargs`` override it (``policy_kwargs`` are merged)."""
        preset = {**cls.DENSE_STATE_PRESET, **kwargs}
        preset["policy_kwargs"] = {**cls.DENSE_STATE_PRESET["policy_kwargs"], **kwargs.get("policy_kwargs", {})}
        return cls(policy, env, **preset)

    def _create_aliases(self) -> None:
        self.value_net = self.policy.value_net
        self.value_net_target = self.policy.value_net_target
        self.advantage_net = self.policy.advantage_net
        self.advantage_net_target = self.policy.advantage_net_target

    # --- training -------------------------------------------------------------------------------
    def _update(self, data: DemoReplayBufferSamples) -> dict[str, th.Tensor]:
        """One gradient step; returns detached statistics."""
        policy = self.policy
        obs, next_obs = self._augmented(data)
        act_idx = policy.c2f.encode(data.actions)
        with self._autocast():
            features = policy.extract(obs)
            with th.no_grad():
                # Soft Bellman target (eq. 17): the smaller of the two EMA value targets at s'.
                next_value = policy.values(policy.extract(next_obs), target=True).min(dim=0).values
            adv = policy.advantages(features, act_idx)  # [E, P, N, B], teacher-forced, fp32
            value = policy.values(features)
        target = data.rewards.view(-1) + (data.discounts * (1.0 - data.dones)).view(-1) * next_value
        q = value + policy.taken_advantages(adv, act_idx).sum(dim=1)  # [E, N]
        # Authors: mean squared error per network pair; the paper's eq. 18 (and "mean") has a factor 1/2.
        td_scale = 1.0 if self.loss_normalization == "authors" else 0.5
        rl_loss = td_scale * (q - target.unsqueeze(0)).pow(2).mean(dim=1).sum()
        bc_loss = self._bc_loss(adv, act_idx, data.is_demo)
        loss = self.rl_coef * rl_loss + self.bc_coef * bc_loss

        self._optimize(loss, {"critic_loss": rl_loss, "bc_loss": bc_loss})
        polyak_update(
            [*self.value_net.parameters(), *self.advantage_net.parameters()],
            [*self.value_net_target.parameters(), *self.advantage_net_target.parameters()],
            self.tau,
        )
        with th.no_grad():
            # adv / alpha is log pi (normalised heads); floored so that exp() forms no subnormal floats.
            log_probs = (adv[0].detach() / policy.alpha).clamp_min(-LOGSUMEXP_FLOOR)
            entropy = -(log_probs.exp() * log_probs).sum(-1).sum(0).mean()
        return {
            "loss": loss.detach(),
            "critic_loss": rl_loss.detach(),
            "bc_loss": bc_loss.detach(),
            "q_mean": q.detach().min(dim=0).values.mean(),
            "policy_entropy": entropy,
            "demo_fraction": data.is_demo.float().mean(),
        }

    def _bc_loss(self, adv: th.Tensor, act_idx: th.Tensor, is_demo: th.Tensor) -> th.Tensor:
        """BC on every row flagged as a demo (eq. 15 or 22), summed over the two networks.

        ``"authors"``: per demo row the sum over positions of the per-position term (for
        ``"margin"`` the mean over the other bins), averaged over demo rows. ``"mean"``: the
        mean over positions and demo rows of the per-position term (for ``"margin"`` summed
        over the other bins).
        """
        demo_rows = is_demo.nonzero().squeeze(1)
        if self.bc_loss == "none" or demo_rows.numel() == 0:
            return adv.new_zeros(())
        demo_adv = adv.index_select(2, demo_rows)  # [E, P, M, B]
        demo_idx = act_idx.index_select(0, demo_rows)
        demo_bins = self.policy.position_bins(demo_idx).unsqueeze(0).expand(demo_adv.shape[0], -1, -1)
        authors = self.loss_normalization == "authors"
        if self.bc_loss == "margin":
            # max(A(bin) - A(demo), C_m) = relu(-C_m - (A(demo) - A(bin))) + C_m on each non-demo bin.
            hinge = margin_loss(demo_adv, demo_bins, -self.bc_margin).sum(-1) + self.bc_margin * (self.policy.bins - 1)
            per_pos = hinge / (self.policy.bins - 1) if authors else hinge
        else:
            per_pos = logsumexp_margin_loss(demo_adv, demo_bins, self.bc_margin)
        if authors:
            return per_pos.sum(dim=1).mean(dim=1).sum()  # sum over positions, mean over demo rows
        return per_pos.mean(dim=(1, 2)).sum()

    def _excluded_save_params(self) -> list[str]:
        return [
            *super()._excluded_save_params(),
            "value_net",
            "value_net_target",
            "advantage_net",
            "advantage_net_target",
        ]


__all__ = ["ARSQ", "ARSQPolicy"]
