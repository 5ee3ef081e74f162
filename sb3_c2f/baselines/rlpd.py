"""RLPD: SAC configured and extended for learning with prior data.

Reference: Philip J. Ball, Laura Smith, Ilya Kostrikov, Sergey Levine, "Efficient Online Reinforcement
Learning with Offline Data", ICML 2023 (https://arxiv.org/abs/2302.02948). What it adds to SAC:

- symmetric sampling: half of every batch from the prior data (the benchmark runner's demo buffer,
  ``demo_batch_size = batch_size / 2``);
- LayerNorm in the critics (``Linear -> LayerNorm -> ReLU``);
- an ensemble of 10 critics; the TD target takes the minimum over 2 of them drawn at random for each
  update (REDQ's trick), the actor maximises the mean over the ensemble;
- target entropy ``-|A| / 2``;
- a high update-to-data ratio (20 in the paper): ``gradient_steps`` here. This project's CPU configs
  state theirs (``zoo_configs/rlpd.yml``).

RLPD has no BC term: its prior data enter through the sampling and the critics only.
"""

from __future__ import annotations

from typing import Any, ClassVar

import torch as th
from stable_baselines3 import SAC
from stable_baselines3.common.policies import BasePolicy, ContinuousCritic
from stable_baselines3.common.preprocessing import get_action_dim
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from stable_baselines3.common.utils import polyak_update
from stable_baselines3.sac.policies import SACPolicy
from torch import nn
from torch.nn import functional as F

from sb3_c2f.baselines.common import UpdateStats, optimizer_step
from sb3_c2f.common.utils import import_env_suite


class LayerNormCritic(ContinuousCritic):
    """SB3's critic ensemble with ``Linear -> LayerNorm -> ReLU`` hidden layers (RLPD's critics)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        last = self.features_extractor.features_dim + get_action_dim(self.action_space)
        self.q_networks = []
        for idx in range(self.n_critics):
            layers: list[nn.Module] = []
            width = last
            for hidden in kwargs["net_arch"]:
                layers += [nn.Linear(width, hidden), nn.LayerNorm(hidden), nn.ReLU()]
                width = hidden
            q_net = nn.Sequential(*layers, nn.Linear(width, 1))
            self.add_module(f"qf{idx}", q_net)  # replaces SB3's critic of the same name
            self.q_networks.append(q_net)


class RLPDPolicy(SACPolicy):
    """SAC's policy with an ensemble of :class:`LayerNormCritic` critics (default 10)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("n_critics", 10)
        super().__init__(*args, **kwargs)

    def make_critic(self, features_extractor: BaseFeaturesExtractor | None = None) -> LayerNormCritic:
        critic_kwargs = self._update_features_extractor(self.critic_kwargs, features_extractor)
        return LayerNormCritic(**critic_kwargs).to(self.device)


class RLPD(SAC):
    """SAC with RLPD's critics, target and entropy target.

    :param policy: ``"MlpPolicy"``
    :param env: env or env id
    :param num_min_qs: critics drawn at random for the minimum of each TD target (RLPD: 2)
    :param target_entropy: ``"auto"`` is RLPD's ``-|A| / 2`` (SAC's is ``-|A|``)
    :param gradient_steps: updates per env step, the update-to-data ratio (RLPD: 20)
    :param policy_kwargs: e.g. ``{"net_arch": [256, 256], "n_critics": 10}``
    :param kwargs: SB3's SAC arguments
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MlpPolicy": RLPDPolicy}
    policy: RLPDPolicy

    def __init__(
        self,
        policy: Any,
        env: Any,
        num_min_qs: int = 2,
        target_entropy: str | float = "auto",
        gradient_steps: int = 20,
        **kwargs: Any,
    ) -> None:
        import_env_suite(env)
        self.num_min_qs = num_min_qs
        super().__init__(policy, env, target_entropy=target_entropy, gradient_steps=gradient_steps, **kwargs)

    def _setup_model(self) -> None:
        rlpd_entropy = self.target_entropy == "auto"
        super()._setup_model()
        if rlpd_entropy:  # SAC's "auto" is -|A|; RLPD's is half of it
            self.target_entropy = -float(get_action_dim(self.action_space)) / 2.0
        if not 1 <= self.num_min_qs <= self.critic.n_critics:
            raise ValueError(f"num_min_qs must be in [1, n_critics={self.critic.n_critics}], got {self.num_min_qs}")

    def train(self, gradient_steps: int, batch_size: int = 64) -> None:
        """SAC's update with RLPD's target (min over ``num_min_qs`` random critics) and actor (ensemble mean)."""
        self.policy.set_training_mode(True)
        optimizers = [self.actor.optimizer, self.critic.optimizer]
        if self.ent_coef_optimizer is not None:
            optimizers.append(self.ent_coef_optimizer)
        self._update_learning_rate(optimizers)
        stats = UpdateStats()
        for gradient_step in range(gradient_steps):
            replay_data = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)  # type: ignore[union-attr]
            discounts = replay_data.discounts if replay_data.discounts is not None else self.gamma
            actions_pi, log_prob = self.actor.action_log_prob(replay_data.observations)
            log_prob = log_prob.reshape(-1, 1)
            if self.ent_coef_optimizer is not None and self.log_ent_coef is not None:
                ent_coef = th.exp(self.log_ent_coef.detach())
                assert isinstance(self.target_entropy, float)
                ent_coef_loss = -(self.log_ent_coef * (log_prob + self.target_entropy).detach()).mean()
                optimizer_step(self.ent_coef_optimizer, ent_coef_loss)
                stats.add(ent_coef_loss=ent_coef_loss.detach())
            else:
                ent_coef = self.ent_coef_tensor
            with th.no_grad():
                next_actions, next_log_prob = self.actor.action_log_prob(replay_data.next_observations)
                next_q = th.cat(self.critic_target(replay_data.next_observations, next_actions), dim=1)
                subset = th.randperm(next_q.shape[1], device=next_q.device)[: self.num_min_qs]
                next_q = next_q[:, subset].min(dim=1, keepdim=True).values - ent_coef * next_log_prob.reshape(-1, 1)
                target_q = replay_data.rewards + (1 - replay_data.dones) * discounts * next_q
            current_q = self.critic(replay_data.observations, replay_data.actions)
            critic_loss = 0.5 * sum(F.mse_loss(q, target_q) for q in current_q)
            assert isinstance(critic_loss, th.Tensor)
            optimizer_step(self.critic.optimizer, critic_loss)
            q_pi = th.cat(self.critic(replay_data.observations, actions_pi), dim=1).mean(dim=1, keepdim=True)
            actor_loss = (ent_coef * log_prob - q_pi).mean()
            optimizer_step(self.actor.optimizer, actor_loss)
            if gradient_step % self.target_update_interval == 0:
                polyak_update(self.critic.parameters(), self.critic_target.parameters(), self.tau)
                polyak_update(self.batch_norm_stats, self.batch_norm_stats_target, 1.0)
            stats.add(critic_loss=critic_loss.detach(), actor_loss=actor_loss.detach(), ent_coef=ent_coef)
        self._n_updates += gradient_steps
        stats.record(self)


__all__ = ["RLPD", "RLPDPolicy"]
