"""DrQ-v2+: the CQN paper's strong baseline, from state and from pixels.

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

From pixels (``"CnnPolicy"``, ``"MultiInputPolicy"``; :class:`DrQV2PlusPixelPolicy`), as the authors'
``drqv2plus.py``: CQN's camera encoder per image, shared by actor, critic and their targets and trained by
the critic's loss alone (its own AdamW, the same learning rate and weight decay); each batch randomly
shifted (DrQ-v2's augmentation, 4 pixels) and encoded once, the next observations by the online encoder
without gradients; the actor's update reads the features detached; actor and critic each own a trunk
per part (each camera's features, the low-dimensional state).

Departures. The critic target is this project's C51 projection, as issue 22 asks
(:func:`sb3_c2f.common.distributional.project`, the one CQN uses) of the next-state distribution of the
head with the smaller expected value, where the authors two-hot encode the scalar ``r + gamma *
min(E[Q1'], E[Q2'])``. Both put the target on the same support; the C51 form keeps the distribution's
shape. The target action comes from a Polyak-averaged copy of the actor (TD3's ``actor_target``, tau
0.01), where the authors' DrQ-v2+ takes it from the online actor: the fair head-to-head's DrQ-v2+ runs
(commit 7c317c2) used this form, so it stays while those results stand. The hidden width is a
constructor choice (``net_arch``; the config's 1,024, the benchmark's CPU-sized 256 x 256 in
``zoo_configs/drqv2plus.yml``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, ClassVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3 import TD3
from stable_baselines3.common.noise import NormalActionNoise
from stable_baselines3.common.policies import BasePolicy, ContinuousCritic
from stable_baselines3.common.preprocessing import get_action_dim
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, create_mlp
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from stable_baselines3.common.utils import polyak_update
from stable_baselines3.td3.policies import TD3Policy
from torch import nn
from torch.nn import functional as F

from sb3_c2f.baselines.common import UpdateStats, demo_batches, optimizer_step, smoothed_target_actions
from sb3_c2f.common.distributional import expectation, make_support, project
from sb3_c2f.common.networks import C2FFeaturesExtractor, Trunks, augment_observations, image_keys, part_dims_of
from sb3_c2f.common.policies import check_policy_space
from sb3_c2f.common.utils import import_env_suite


class TrunkExtractor(BaseFeaturesExtractor):
    """Flat features through a ``Linear -> LayerNorm -> Tanh`` trunk per part, concatenated (DrQ-v2's
    ``trunk``; the authors' DrQ-v2+ has one for the camera features and one for the low-dimensional state).

    :param observation_space: a flat Box space: the state, or the camera encoder's features
        (:class:`DrQV2PlusPixelPolicy`)
    :param trunk_dim: output width per part (DrQ-v2+: 64)
    :param part_dims: widths of the parts, in order (default: one part, the whole vector)
    """

    def __init__(
        self, observation_space: spaces.Space, trunk_dim: int = 64, part_dims: Sequence[int] | None = None
    ) -> None:
        if not isinstance(observation_space, spaces.Box) or len(observation_space.shape) != 1:
            raise ValueError(
                f"DrQV2Plus's MlpPolicy takes flat state observations, got {observation_space}: use 'CnnPolicy' "
                "for images or 'MultiInputPolicy' for Dict observations (the pixel modes of the tasks)"
            )
        dims = [int(d) for d in (part_dims or [observation_space.shape[0]])]
        if sum(dims) != observation_space.shape[0]:
            raise ValueError(f"part_dims {dims} do not add up to the features' width {observation_space.shape[0]}")
        super().__init__(observation_space, trunk_dim * len(dims))
        self.trunk = Trunks(dims, trunk_dim)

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


class DrQV2PlusPixelPolicy(DrQV2PlusPolicy):
    """DrQ-v2+ from images (a Box image or a Dict of cameras and state), as the authors' ``drqv2plus.py``.

    One features extractor (``encoder``, CQN's :class:`~sb3_c2f.common.networks.C2FFeaturesExtractor` by
    default: a camera encoder per image, the state passed through) is shared by the actor, the critic and
    their targets, which read its features through their own :class:`TrunkExtractor` (a trunk per camera and
    one for the state). Only the critic's loss trains it, with its own optimizer (``encoder_optimizer``, the
    policy's optimizer class, learning rate and weight decay); :class:`DrQV2Plus` encodes each batch once.

    :param trunk_dim: width of each trunk (authors: 64)
    :param kwargs: :class:`DrQV2PlusPolicy`'s arguments; ``features_extractor_class`` and
        ``features_extractor_kwargs`` are the encoder's (e.g. ``{"cnn_channels": (8, 16, 32, 64)}``)
    """

    encoder: BaseFeaturesExtractor
    encoder_optimizer: th.optim.Optimizer

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Box,
        lr_schedule: Schedule,
        *args: Any,
        trunk_dim: int = 64,
        **kwargs: Any,
    ) -> None:
        if kwargs.get("share_features_extractor"):
            raise ValueError(
                "DrQV2PlusPixelPolicy shares its encoder by design (trained by the critic's loss); "
                "share_features_extractor=True would hand it to the actor's optimizer: leave it out"
            )
        self.trunk_dim = trunk_dim
        kwargs.setdefault("features_extractor_class", C2FFeaturesExtractor)
        super().__init__(observation_space, action_space, lr_schedule, *args, **kwargs)

    def _build(self, lr_schedule: Schedule) -> None:
        self.encoder = self.make_features_extractor().to(self.device)
        # Actor and critic take the encoder's features, so their own preprocessing is a plain float cast.
        features = spaces.Box(-np.inf, np.inf, (self.encoder.features_dim,), np.float32)
        self.actor_kwargs["observation_space"] = self.critic_kwargs["observation_space"] = features
        super()._build(lr_schedule)
        self.encoder_optimizer = self.optimizer_class(  # type: ignore[call-arg]
            self.encoder.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs
        )

    def _trunk(self) -> TrunkExtractor:
        space = self.actor_kwargs["observation_space"]
        assert isinstance(space, spaces.Box)
        return TrunkExtractor(space, self.trunk_dim, part_dims=part_dims_of(self.encoder))

    def make_actor(self, features_extractor: BaseFeaturesExtractor | None = None) -> Any:
        return super().make_actor(features_extractor or self._trunk())

    def make_critic(self, features_extractor: BaseFeaturesExtractor | None = None) -> DistributionalCritic:
        return super().make_critic(features_extractor or self._trunk())

    def encode(self, observations: PyTorchObs) -> th.Tensor:
        """The encoder's features of a batch of observations (images scaled to ``[0, 1]`` first)."""
        return self.extract_features(observations, self.encoder)

    def _predict(self, observation: PyTorchObs, deterministic: bool = False) -> th.Tensor:
        return self.actor(self.encode(observation))

    def set_training_mode(self, mode: bool) -> None:
        super().set_training_mode(mode)
        self.encoder.train(mode)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(trunk_dim=self.trunk_dim)
        return data


class DrQV2Plus(TD3):
    """DrQ-v2+: a deterministic actor with a BC term and a twin C51 critic, from state or from pixels.

    :param policy: ``"MlpPolicy"`` (flat state observations), ``"CnnPolicy"`` (an image) or
        ``"MultiInputPolicy"`` (a Dict of cameras and state): :class:`DrQV2PlusPixelPolicy`
    :param env: env or env id
    :param learning_rate: AdamW learning rate of actor and critic (authors: 1e-4)
    :param bc_lambda: weight of the BC term on the demo rows (authors: 1.0)
    :param exploration_std: std of the acting noise and of the target action's noise (authors: 0.01)
    :param noise_clip: clip of the target action's noise (authors: 0.3)
    :param tau: Polyak rate of the targets (authors: 0.01)
    :param augment_images: randomly shift the images of each training batch by up to 4 pixels (DrQ-v2's
        augmentation; pixel policies only)
    :param policy_kwargs: e.g. ``{"net_arch": [1024, 1024], "num_atoms": 101, "v_min": -2, "v_max": 2}``
    :param kwargs: SB3's TD3 arguments; ``replay_buffer_class`` must flag demo rows (the runner's demo buffer)
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {
        "MlpPolicy": DrQV2PlusPolicy,
        "CnnPolicy": DrQV2PlusPixelPolicy,
        "MultiInputPolicy": DrQV2PlusPixelPolicy,
    }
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
        augment_images: bool = True,
        policy_kwargs: dict[str, Any] | None = None,
        **kwargs: Any,
    ) -> None:
        import_env_suite(env)
        self.bc_lambda, self.exploration_std = bc_lambda, exploration_std
        self.augment_images = augment_images
        init_setup_model = kwargs.pop("_init_setup_model", True)
        super().__init__(
            policy,
            env,
            learning_rate=learning_rate,
            tau=tau,
            policy_delay=1,
            target_policy_noise=exploration_std,
            target_noise_clip=noise_clip,
            policy_kwargs={"net_arch": [1024, 1024], **(policy_kwargs or {})},
            _init_setup_model=False,
            **kwargs,
        )
        if isinstance(policy, str) and getattr(self, "observation_space", None) is not None:
            check_policy_space(policy, self.observation_space)  # before the networks: a clear error, not theirs
        if init_setup_model:
            self._setup_model()
        if self.action_noise is None and exploration_std > 0 and getattr(self, "action_space", None) is not None:
            dim = get_action_dim(self.action_space)
            self.action_noise = NormalActionNoise(np.zeros(dim), exploration_std * np.ones(dim))

    def q_values(self, logits: tuple[th.Tensor, ...]) -> th.Tensor:
        """Expected value of each head: ``n_critics x [N, atoms]`` logits -> ``[N, n_critics]``."""
        return th.stack([expectation(F.softmax(z, dim=-1), self.policy.support) for z in logits], dim=1)

    def encoded(self, replay_data: Any) -> tuple[Any, Any]:
        """What actor and critic read from a batch: the observations as stored (state), or (pixel policies) the
        encoder's features of the randomly shifted observations, with gradients, and of the next observations,
        without (the authors' update encodes each batch once)."""
        obs, next_obs = replay_data.observations, replay_data.next_observations
        if not isinstance(self.policy, DrQV2PlusPixelPolicy):
            return obs, next_obs
        if self.augment_images:
            keys = image_keys(self.observation_space)
            obs, next_obs = augment_observations(obs, keys), augment_observations(next_obs, keys)
        features = self.policy.encode(obs)
        with th.no_grad():
            next_features = self.policy.encode(next_obs)
        return features, next_features

    def critic_target_distribution(self, replay_data: Any, next_observations: Any = None) -> th.Tensor:
        """C51 target: the next-state distribution of the head with the smaller expected value, projected.

        :param next_observations: what the target networks read for the next states (default: the batch's
            next observations; pixel policies pass the encoder's features, :meth:`encoded`)
        """
        if next_observations is None:
            next_observations = replay_data.next_observations
        with th.no_grad():
            next_actions = smoothed_target_actions(self, replay_data, next_observations)
            logits = self.critic_target(next_observations, next_actions)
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
        """One critic step (cross-entropy to the C51 target, summed over heads; it trains the pixel encoder too)
        and one actor step per update (on the features detached, so the actor's loss leaves the encoder alone)."""
        stats = UpdateStats()
        critic_optimizers = [self.critic.optimizer]
        if isinstance(self.policy, DrQV2PlusPixelPolicy):
            critic_optimizers.append(self.policy.encoder_optimizer)
        for replay_data, is_demo in demo_batches(self, gradient_steps, batch_size, critic_optimizers[1:]):
            obs, next_obs = self.encoded(replay_data)
            target = self.critic_target_distribution(replay_data, next_obs)
            logits = self.critic(obs, replay_data.actions)
            critic_loss = sum(-(target * F.log_softmax(z, dim=-1)).sum(-1).mean() for z in logits)
            assert isinstance(critic_loss, th.Tensor)
            stats.add(critic_loss=critic_loss.detach())
            optimizer_step(critic_optimizers, critic_loss)
            actor_loss, parts = self.actor_loss(obs.detach(), replay_data.actions, is_demo)
            stats.add(actor_loss=actor_loss.detach(), **parts)
            optimizer_step(self.actor.optimizer, actor_loss)
            polyak_update(self.critic.parameters(), self.critic_target.parameters(), self.tau)
            polyak_update(self.actor.parameters(), self.actor_target.parameters(), self.tau)
        stats.record(self)

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        state_dicts, tensors = super()._get_torch_save_params()
        if isinstance(self.policy, DrQV2PlusPixelPolicy):
            state_dicts = [*state_dicts, "policy.encoder_optimizer"]
        return state_dicts, tensors


__all__ = ["DrQV2Plus", "DrQV2PlusPixelPolicy", "DrQV2PlusPolicy"]
