"""ARSQ: Auto-Regressive Soft Q-learning.

Reference: Jijia Liu, Feng Gao, Qingmin Liao, Chao Yu, Yu Wang, "Learning from Suboptimal
Data in Continuous Control via Auto-Regressive Soft Q-Network", ICML 2025.
https://sites.google.com/view/ar-soft-q
"""

from __future__ import annotations

from typing import Any, ClassVar, TypeVar

import torch as th
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.torch_layers import FlattenExtractor
from stable_baselines3.common.type_aliases import GymEnv, Schedule
from stable_baselines3.common.utils import polyak_update
from torch import nn
from torch.nn import functional as F

from sb3_c2f.arsq.policies import AdvantageEnsemble, ARSQPolicy, CnnPolicy, MlpPolicy, MultiInputPolicy, ValueEnsemble
from sb3_c2f.common.buffers import DemoReplayBufferSamples
from sb3_c2f.common.demos import DemoSource
from sb3_c2f.common.losses import logsumexp_margin_loss, margin_loss
from sb3_c2f.common.off_policy import C2FOffPolicyAlgorithm

SelfARSQ = TypeVar("SelfARSQ", bound="ARSQ")

BC_LOSSES = ("margin", "bc-v", "none")


class ARSQ(C2FOffPolicyAlgorithm):
    """Auto-Regressive Soft Q-learning (ARSQ), with demonstrations.

    Actions are coarse-to-fine bin indices chosen position by position, ``L * D`` positions
    (level, dimension), levels outer and dimensions inner. Two soft value networks ``V_i`` and
    two advantage networks ``A_i`` (a shared backbone with one head per position) give
    ``Q_i(s, a) = V_i(s) + sum_p A_i,p``, with each head normalised so that
    ``sum_bins exp(A / alpha) = 1`` (theorem 4.3). Loss on 50/50 online/demo batches::

        rl_coef * sum_i 0.5 * (V_i(s) + A_i(s, a) - y)^2,   y = r_n + gamma^n (1 - terminal) min_i V_i'(s')
        + bc_coef * BC(A_i) on demo rows

    where ``V_i'`` are EMA targets (eq. 17-18). The paper's equation 18 has the factor 1/2;
    its weight against BC is ``rl_coef``. Defaults follow the paper's RLBench column (Table 2);
    :attr:`DENSE_STATE_PRESET` holds its D4RL column for dense-reward state tasks.

    :param policy: ``"MlpPolicy"``, ``"CnnPolicy"``, ``"MultiInputPolicy"`` or a policy class
    :param env: env or env id
    :param learning_rate: learning rate (constant or schedule)
    :param buffer_size: online store rows
    :param learning_starts: env steps of uniform (quantised) random actions before learning
    :param batch_size: online rows per batch
    :param tau: Polyak coefficient of the EMA targets (value and advantage), applied every update
    :param gamma: discount
    :param train_freq: update every ``train_freq`` steps (or ``(n, "episode")``)
    :param gradient_steps: updates per rollout (-1: one per collected transition)
    :param levels: coarse-to-fine levels ``L``
    :param bins: bins per level ``B``
    :param alpha: soft Q-learning temperature
    :param n_steps: n-step return length
    :param weight_decay: optimizer weight decay (AdamW on RLBench)
    :param demo_batch_size: demo rows per batch
    :param rl_coef: weight of the TD loss (paper code: 0.1 on RLBench, 1 on D4RL)
    :param bc_coef: weight ``beta`` of the BC loss
    :param bc_margin: ``C_m`` of the BC loss (paper: -0.01 on RLBench, -1 on D4RL)
    :param bc_loss: ``"margin"`` (eq. 15: ``sum_{bins != demo} max(A(bin) - A(demo), C_m)``),
        ``"bc-v"`` (eq. 22: ``max(logsumexp_{bins != demo} A - A(demo), C_m)``) or ``"none"``;
        averaged over positions and demo rows, summed over the two advantage networks
    :param act_with: ``"target"`` (paper, RLBench) or ``"online"`` (D4RL) advantage networks for acting
    :param dims_outer: condition dimensions outer and levels inner (the paper's "Swap" ablation)
    :param augment_images: random shift of image observations in ``train()``
    :param demonstrations: episodes, a demo file or ``"minari:<id>"``
    :param demo_buffer_size: demo store rows (default: ``buffer_size``)
    :param relabel_successes: copy successful online episodes into the demo store
    :param max_grad_norm: gradient clipping (None: off)
    :param mixed_precision: run the update's matrix products under bf16 autocast; the head
        outputs are cast to fp32 before the ``alpha``-normalisation and the losses, acting stays
        fp32. Several times faster on GPUs and on CPUs with AVX512-BF16/AMX, slow on CPUs without
        them. bf16 keeps about three significant digits of ``u``, and ``u / alpha`` magnifies
        that rounding by ``1 / alpha`` (1000 at the default): a speed switch, off by default
    :param replay_buffer_class: replay buffer class (default: the demo-augmented buffer)
    :param replay_buffer_kwargs: its keyword arguments
    :param policy_kwargs: policy keyword arguments (``net_arch``, ``activation_fn``,
        ``layer_norm``, ``optimizer_class``, features extractor, ...)
    :param stats_window_size: episodes in the rollout statistics
    :param tensorboard_log: tensorboard log folder
    :param verbose: verbosity
    :param seed: random seed
    :param device: torch device
    :param _init_setup_model: build the networks at construction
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
            "optimizer_class": th.optim.Adam,
            "features_extractor_class": FlattenExtractor,
        },
    }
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
        buffer_size: int = 1_000_000,
        learning_starts: int = 100,
        batch_size: int = 256,
        tau: float = 0.02,
        gamma: float = 0.99,
        train_freq: int | tuple[int, str] = 1,
        gradient_steps: int = 1,
        levels: int = 3,
        bins: int = 5,
        alpha: float = 0.001,
        n_steps: int = 3,
        weight_decay: float = 0.1,
        demo_batch_size: int = 256,
        rl_coef: float = 0.1,
        bc_coef: float = 1.0,
        bc_margin: float = -0.01,
        bc_loss: str = "margin",
        act_with: str = "target",
        dims_outer: bool = False,
        augment_images: bool = True,
        demonstrations: DemoSource | None = None,
        demo_buffer_size: int | None = None,
        relabel_successes: bool = True,
        max_grad_norm: float | None = None,
        mixed_precision: bool = False,
        replay_buffer_class: type[ReplayBuffer] | None = None,
        replay_buffer_kwargs: dict[str, Any] | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
    ) -> None:
        if bc_loss not in BC_LOSSES:
            raise ValueError(f"bc_loss must be one of {BC_LOSSES}, got {bc_loss!r}")
        policy_kwargs = {
            "levels": levels,
            "bins": bins,
            "alpha": alpha,
            "act_with": act_with,
            "dims_outer": dims_outer,
            **(policy_kwargs or {}),
        }
        policy_kwargs["optimizer_kwargs"] = {"weight_decay": weight_decay, **policy_kwargs.get("optimizer_kwargs", {})}
        super().__init__(
            policy,
            env,
            learning_rate,
            buffer_size=buffer_size,
            learning_starts=learning_starts,
            batch_size=batch_size,
            tau=tau,
            gamma=gamma,
            train_freq=train_freq,
            gradient_steps=gradient_steps,
            demonstrations=demonstrations,
            demo_batch_size=demo_batch_size,
            demo_buffer_size=demo_buffer_size,
            n_steps=n_steps,
            relabel_successes=relabel_successes,
            rl_coef=rl_coef,
            bc_coef=bc_coef,
            bc_margin=bc_margin,
            bc_loss=bc_loss,
            augment_images=augment_images,
            max_grad_norm=max_grad_norm,
            mixed_precision=mixed_precision,
            replay_buffer_class=replay_buffer_class,
            replay_buffer_kwargs=replay_buffer_kwargs,
            policy_kwargs=policy_kwargs,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            verbose=verbose,
            seed=seed,
            device=device,
        )
        if _init_setup_model:
            self._setup_model()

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
        rl_loss = 0.5 * (q - target.unsqueeze(0)).pow(2).mean(dim=1).sum()
        bc_loss = self._bc_loss(adv, act_idx, data.is_demo)
        loss = self.rl_coef * rl_loss + self.bc_coef * bc_loss

        self._optimize(loss)
        polyak_update(
            [*self.value_net.parameters(), *self.advantage_net.parameters()],
            [*self.value_net_target.parameters(), *self.advantage_net_target.parameters()],
            self.tau,
        )
        with th.no_grad():
            probs = F.softmax(adv[0].detach() / policy.alpha, dim=-1)
            entropy = -(probs * th.log(probs.clamp_min(1e-12))).sum(-1).sum(0).mean()
        return {
            "loss": loss.detach(),
            "critic_loss": rl_loss.detach(),
            "bc_loss": bc_loss.detach(),
            "q_mean": q.detach().min(dim=0).values.mean(),
            "policy_entropy": entropy,
            "demo_fraction": data.is_demo.float().mean(),
        }

    def _bc_loss(self, adv: th.Tensor, act_idx: th.Tensor, is_demo: th.Tensor) -> th.Tensor:
        """BC on demo rows (eq. 15 or 22): mean over demo rows and positions, summed over the two networks."""
        n_demo = int(is_demo.sum())
        if self.bc_loss == "none" or n_demo == 0:
            return adv.new_zeros(())
        demo_adv = adv[:, :, is_demo]  # [E, P, M, B]
        demo_bins = self.policy.position_bins(act_idx[is_demo]).unsqueeze(0).expand(demo_adv.shape[0], -1, -1)
        if self.bc_loss == "margin":
            # max(A(bin) - A(demo), C_m) = relu(-C_m - (A(demo) - A(bin))) + C_m on each non-demo bin.
            hinge = margin_loss(demo_adv, demo_bins, -self.bc_margin).sum(-1)
            per_pos = hinge + self.bc_margin * (self.policy.bins - 1)
        else:
            per_pos = logsumexp_margin_loss(demo_adv, demo_bins, self.bc_margin)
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
