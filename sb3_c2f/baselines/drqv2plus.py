"""DrQ-v2+: the CQN paper's strong baseline, in its state-based form.

Reference: Seo et al., "Continuous Control with Coarse-to-fine Reinforcement Learning" (CoRL 2024),
section 4 and Table 5: DrQ-v2 (Yarats et al., 2022) with a distributional critic, an auxiliary BC
objective on the demos, relabelling of successful episodes and the RLBench settings. Values from the
authors' ``drqv2plus.py`` and ``cfgs/config_rlbench_drqv2plus.yaml`` (younggyoseo/CQN):

- a deterministic actor ``mu(s)`` (TD3-style; DrQ-v2 updates it every step, no policy delay), acting
  with Gaussian noise of std 0.01 and the same noise, clipped at 0.3, on the target action;
- twin critics, each a categorical distribution over atoms on ``[-2, 2]`` (101 atoms in the config);
- the actor loss ``-min(Q1, Q2)(s, mu(s)) + bc_lambda * sum_dims (mu(s) - a_demo)^2`` on the demo rows
  (summed over action dimensions, averaged over the demo rows, as the authors' ``get_bc_loss``), with
  ``bc_lambda = 1``;
- ``Linear -> LayerNorm -> Tanh`` trunks of 64 (with a bias, as the authors' DrQ-v2+ has) in the actor
  and in the critic, ReLU MLPs; AdamW, learning rate 1e-4, weight decay 0.1; Polyak tau 0.01; 1-step
  returns. Relabelling of successful episodes and data-driven action scaling come from the benchmark
  runner's demo buffer and ``demo_action_scaling``, as for every algorithm.

One departure, as issue 22 asks: the critic target is this project's C51 projection
(:func:`sb3_c2f.common.distributional.project`, the one CQN uses) of the next-state distribution of the
head with the smaller expected value, where the authors two-hot encode the scalar ``r + gamma *
min(E[Q1'], E[Q2'])``. Both put the target on the same support; the C51 form keeps the distribution's
shape. The hidden width is a constructor choice (``net_arch``; the config's 1,024, the benchmark's
CPU-sized 256 x 256 in ``zoo_configs/drqv2plus.yml``).
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3 import TD3
from stable_baselines3.common.noise import NormalActionNoise
from stable_baselines3.common.policies import BasePolicy, ContinuousCritic
from stable_baselines3.common.preprocessing import get_action_dim
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, create_mlp
from stable_baselines3.common.utils import polyak_update
from stable_baselines3.td3.policies import TD3Policy
from torch import nn
from torch.nn import functional as F

from sb3_c2f.baselines.common import UpdateStats, demo_batches, optimizer_step, smoothed_target_actions
from sb3_c2f.common.distributional import expectation, make_support, project
from sb3_c2f.common.networks import Trunks
from sb3_c2f.common.utils import import_env_suite


class TrunkExtractor(BaseFeaturesExtractor):
    """The flattened state through a ``Linear -> LayerNorm -> Tanh`` trunk (DrQ-v2's ``trunk``).

    :param observation_space: a Box space
    :param trunk_dim: output width (DrQ-v2+: 64)
    """

    def __init__(self, observation_space: spaces.Space, trunk_dim: int = 64) -> None:
        if not isinstance(observation_space, spaces.Box) or len(observation_space.shape) != 1:
            raise ValueError(
                f"DrQV2Plus runs on flat state observations (its state-based form), got {observation_space}; "
                "use a state observation mode of the task"
            )
        super().__init__(observation_space, trunk_dim)
        self.trunk = Trunks([int(observation_space.shape[0])], trunk_dim)

    def forward(self, observations: th.Tensor) -> th.Tensor:
        return self.trunk(observations.float())


class DistributionalCritic(ContinuousCritic):
    """SB3's twin critic with each head giving ``num_atoms`` logits instead of one value.

    :param num_atoms: atoms of each head's categorical distribution
    :param kwargs: :class:`~stable_baselines3.common.policies.ContinuousCritic`'s arguments
    """

    def __init__(self, *args: Any, num_atoms: int = 101, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        action_dim = get_action_dim(self.action_space)
        features_dim = self.features_extractor.features_dim
        net_arch, activation = kwargs["net_arch"], kwargs.get("activation_fn", nn.ReLU)
        self.q_networks = []
        for idx in range(self.n_critics):
            q_net = nn.Sequential(*create_mlp(features_dim + action_dim, num_atoms, net_arch, activation))
            self.add_module(f"qf{idx}", q_net)  # replaces the scalar head of the same name
            self.q_networks.append(q_net)


class DrQV2PlusPolicy(TD3Policy):
    """TD3's policy with :class:`DistributionalCritic` heads on ``linspace(v_min, v_max, num_atoms)``.

    :param num_atoms: atoms per critic head (authors: 101)
    :param v_min: lowest atom (authors: -2)
    :param v_max: highest atom (authors: 2)
    :param kwargs: :class:`~stable_baselines3.td3.policies.TD3Policy`'s arguments
    """

    support: th.Tensor

    def __init__(
        self, *args: Any, num_atoms: int = 101, v_min: float = -2.0, v_max: float = 2.0, **kwargs: Any
    ) -> None:
        self.num_atoms, self.v_min, self.v_max = num_atoms, v_min, v_max
        kwargs.setdefault("features_extractor_class", TrunkExtractor)
        kwargs.setdefault("optimizer_class", th.optim.AdamW)
        kwargs.setdefault("optimizer_kwargs", {"weight_decay": 0.1})
        super().__init__(*args, **kwargs)
        self.register_buffer("support", make_support(v_min, v_max, num_atoms))

    def make_critic(self, features_extractor: BaseFeaturesExtractor | None = None) -> DistributionalCritic:
        critic_kwargs = self._update_features_extractor(self.critic_kwargs, features_extractor)
        return DistributionalCritic(**critic_kwargs, num_atoms=self.num_atoms).to(self.device)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(num_atoms=self.num_atoms, v_min=self.v_min, v_max=self.v_max)
        return data


class DrQV2Plus(TD3):
    """DrQ-v2+ (state-based): a deterministic actor with a BC term and a twin C51 critic.

    :param policy: ``"MlpPolicy"`` (flat state observations)
    :param env: env or env id
    :param learning_rate: AdamW learning rate of actor and critic (authors: 1e-4)
    :param bc_lambda: weight of the BC term on the demo rows (authors: 1.0)
    :param exploration_std: std of the acting noise and of the target action's noise (authors: 0.01)
    :param noise_clip: clip of the target action's noise (authors: 0.3)
    :param tau: Polyak rate of the targets (authors: 0.01)
    :param policy_kwargs: e.g. ``{"net_arch": [1024, 1024], "num_atoms": 101, "v_min": -2, "v_max": 2}``
    :param kwargs: SB3's TD3 arguments; ``replay_buffer_class`` must flag demo rows (the runner's demo buffer)
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MlpPolicy": DrQV2PlusPolicy}
    policy: DrQV2PlusPolicy

    def __init__(
        self,
        policy: Any,
        env: Any,
        learning_rate: float = 1e-4,
        bc_lambda: float = 1.0,
        exploration_std: float = 0.01,
        noise_clip: float = 0.3,
        tau: float = 0.01,
        policy_kwargs: dict[str, Any] | None = None,
        **kwargs: Any,
    ) -> None:
        import_env_suite(env)
        self.bc_lambda, self.exploration_std = bc_lambda, exploration_std
        super().__init__(
            policy,
            env,
            learning_rate=learning_rate,
            tau=tau,
            policy_delay=1,
            target_policy_noise=exploration_std,
            target_noise_clip=noise_clip,
            policy_kwargs={"net_arch": [1024, 1024], **(policy_kwargs or {})},
            **kwargs,
        )
        if self.action_noise is None and exploration_std > 0 and getattr(self, "action_space", None) is not None:
            dim = get_action_dim(self.action_space)
            self.action_noise = NormalActionNoise(np.zeros(dim), exploration_std * np.ones(dim))

    def q_values(self, logits: tuple[th.Tensor, ...]) -> th.Tensor:
        """Expected value of each head: ``n_critics x [N, atoms]`` logits -> ``[N, n_critics]``."""
        return th.stack([expectation(F.softmax(z, dim=-1), self.policy.support) for z in logits], dim=1)

    def critic_target_distribution(self, replay_data: Any) -> th.Tensor:
        """C51 target: the next-state distribution of the head with the smaller expected value, projected."""
        with th.no_grad():
            next_actions = smoothed_target_actions(self, replay_data)
            logits = self.critic_target(replay_data.next_observations, next_actions)
            probs = th.stack([F.softmax(z, dim=-1) for z in logits], dim=1)  # [N, heads, atoms]
            lowest = (probs @ self.policy.support).argmin(dim=1)
            next_probs = probs[th.arange(len(lowest)), lowest]
            discounts = replay_data.discounts if replay_data.discounts is not None else self.gamma
            discounts = (1 - replay_data.dones) * discounts
            return project(next_probs, self.policy.support, replay_data.rewards.view(-1), discounts.view(-1))

    def actor_loss(self, observations: Any, actions: th.Tensor, is_demo: th.Tensor) -> tuple[th.Tensor, dict]:
        """``-min(Q1, Q2)(s, mu(s))`` over all rows plus ``bc_lambda`` times the BC term on the demo rows."""
        mu = self.actor(observations)
        q = self.q_values(self.critic(observations, mu)).min(dim=1).values
        demo = is_demo.float().view(-1, 1)
        bc = (((mu - actions) ** 2) * demo).sum() / demo.sum().clamp(min=1.0)
        loss = -q.mean() + self.bc_lambda * bc
        return loss, {"bc_loss": bc.detach(), "q_pi": q.mean().detach()}

    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        """One critic step (cross-entropy to the C51 target, summed over heads) and one actor step per update."""
        stats = UpdateStats()
        for replay_data, is_demo in demo_batches(self, gradient_steps, batch_size):
            target = self.critic_target_distribution(replay_data)
            logits = self.critic(replay_data.observations, replay_data.actions)
            critic_loss = sum(-(target * F.log_softmax(z, dim=-1)).sum(-1).mean() for z in logits)
            assert isinstance(critic_loss, th.Tensor)
            stats.add(critic_loss=critic_loss.detach())
            optimizer_step(self.critic.optimizer, critic_loss)
            actor_loss, parts = self.actor_loss(replay_data.observations, replay_data.actions, is_demo)
            stats.add(actor_loss=actor_loss.detach(), **parts)
            optimizer_step(self.actor.optimizer, actor_loss)
            polyak_update(self.critic.parameters(), self.critic_target.parameters(), self.tau)
            polyak_update(self.actor.parameters(), self.actor_target.parameters(), self.tau)
        stats.record(self)


__all__ = ["DrQV2Plus", "DrQV2PlusPolicy"]
