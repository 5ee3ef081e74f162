"""Plain behaviour cloning: the control that every RL method of a comparison has to beat.

An MLP maps observations to actions and is fitted to the demonstrations by mean squared error,
offline (:meth:`BC.pretrain`); interacting with the env (``learn``) collects steps but changes
nothing, so its learning curve is flat over env steps. The CQN paper's BC rows are of this kind
(Seo et al., 2024, Table 1c), and issue 22 of this project found that plain BC on 10 scripted demos
matches CQN on most of the first head-to-head's tasks.

Built on SB3's :class:`~stable_baselines3.TD3` for its deterministic actor (``Linear -> ReLU`` MLP
with a ``tanh`` output in ``[-1, 1]``), ``predict``/``save``/``load`` and logging; TD3's critics are
never trained.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, TypeVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3 import TD3
from stable_baselines3.common.type_aliases import GymEnv
from stable_baselines3.common.utils import obs_as_tensor
from torch.nn import functional as F

from c2f_episodes.frames import stack_episode_frames
from sb3_c2f.common.buffers import DEMO_MODES, env_frame_stack
from sb3_c2f.common.demos import (
    DemoSource,
    Episode,
    check_actions,
    is_successful,
    match_observations,
    resolve_demonstrations,
)
from sb3_c2f.common.networks import C2FFeaturesExtractor, augment_observations, image_keys
from sb3_c2f.common.policies import check_policy_space
from sb3_c2f.common.utils import check_choice, import_env_suite

SelfBC = TypeVar("SelfBC", bound="BC")


def _concat_observations(parts: Sequence[Any]) -> Any:
    if isinstance(parts[0], dict):
        return {key: np.concatenate([p[key] for p in parts]) for key in parts[0]}
    return np.concatenate(parts)


def _take(obs: Any, rows: np.ndarray) -> Any:
    return {key: value[rows] for key, value in obs.items()} if isinstance(obs, dict) else obs[rows]


class BC(TD3):
    """Behaviour cloning by MSE on the demonstrations' actions, trained offline.

    :param policy: ``"MlpPolicy"``, ``"CnnPolicy"`` or ``"MultiInputPolicy"`` (SB3's TD3 policies); the
        pixel policies encode images with CQN's camera encoder
        (:class:`~sb3_c2f.common.networks.C2FFeaturesExtractor`, the encoder CQN and DrQ-v2+ have) unless
        ``policy_kwargs`` names another ``features_extractor_class``
    :param env: env or env id
    :param demonstrations: episodes (a list, an ``.npz`` file or ``minari:<id>``), actions in env units
    :param bc_data: which episodes are BC data: ``"all"`` (default: every transition, successful or not)
        or ``"successes"`` (the successful episodes only, what CQN's demo store keeps by default)
    :param learning_rate: Adam learning rate of the actor
    :param batch_size: demo rows per update
    :param offline_updates: updates of :meth:`pretrain` when called without a count; the benchmark runner
        runs them before the first env step (an algorithm that learns offline declares this attribute)
    :param augment_images: randomly shift the demo images of each update by up to 4 pixels (DrQ-v2's
        augmentation, as the pixel RL methods have; pixel policies only)
    :param policy_kwargs: e.g. ``{"net_arch": [512, 512]}`` (the default: the width of CQN's critic)
    :param _init_setup_model: build the networks (and add ``demonstrations``) at construction
    :param kwargs: SB3's TD3 arguments (``seed``, ``device``, ``tensorboard_log``, ``verbose``, ...)
    """

    def __init__(
        self,
        policy: str,
        env: GymEnv | str,
        demonstrations: DemoSource | None = None,
        learning_rate: float = 1e-3,
        batch_size: int = 256,
        offline_updates: int = 3000,
        policy_kwargs: dict[str, Any] | None = None,
        buffer_size: int = 1,
        bc_data: str = "all",
        augment_images: bool = True,
        _init_setup_model: bool = True,
        **kwargs: Any,
    ) -> None:
        import_env_suite(env)
        check_choice("bc_data", bc_data, DEMO_MODES)
        policy_kwargs = dict(policy_kwargs or {})
        if policy in ("CnnPolicy", "MultiInputPolicy"):
            policy_kwargs.setdefault("features_extractor_class", C2FFeaturesExtractor)
        super().__init__(
            policy,
            env,
            learning_rate=learning_rate,
            batch_size=batch_size,
            buffer_size=buffer_size,
            learning_starts=0,
            policy_kwargs={"net_arch": [512, 512], **policy_kwargs},
            _init_setup_model=False,
            **kwargs,
        )
        if isinstance(policy, str) and getattr(self, "observation_space", None) is not None:
            check_policy_space(policy, self.observation_space)
        self.augment_images = augment_images
        self.offline_updates = offline_updates
        self.bc_data = bc_data
        self._demo_obs: Any = None
        self._demo_actions: np.ndarray | None = None
        self.n_bc_updates = 0
        # Added once the policy exists (its action scaling): in _setup_model, as the C2F algorithms do.
        self.demonstrations = None if demonstrations is None else resolve_demonstrations(demonstrations)
        if _init_setup_model:
            self._setup_model()

    def _setup_model(self) -> None:
        super()._setup_model()
        pending: list[Episode] | None = getattr(self, "demonstrations", None)
        if pending is not None:
            self.add_demonstrations(pending)
            self.demonstrations = None  # the episodes live in the BC data; keep the source out of saved models

    def add_demonstrations(self, episodes: Sequence[Episode]) -> int:
        """Add the episodes' transitions to the BC data (observations checked against the space, actions
        scaled to ``[-1, 1]``); returns the number of transitions added. The episodes hold single frames (as
        the suite records them); with an env made with ``frame_stack=K`` they are stacked as its
        ``FrameStack`` stacks them."""
        if not episodes:
            raise ValueError("add_demonstrations() got no episodes")
        if self.bc_data == "successes":
            episodes = [ep for ep in episodes if is_successful(ep)]
            if not episodes:
                raise ValueError("add_demonstrations() got no successful episodes (bc_data='successes')")
        assert isinstance(self.action_space, spaces.Box)
        obs_parts, action_parts = [], []
        frame_stack = env_frame_stack(self.env)
        for i, ep in enumerate(episodes):
            # Episodes hold single frames, as the suite records them (and as the demo buffers take them); an env
            # that stacks K frames gets the stacks its FrameStack would have returned.
            obs = match_observations(stack_episode_frames(ep["observations"], frame_stack), self.observation_space, i)
            actions = self.policy.scale_action(check_actions(ep["actions"], self.action_space, i))
            obs_parts.append(_take(obs, np.arange(len(actions))))  # the observation each action was taken in
            action_parts.append(actions.astype(np.float32))
        if self._demo_actions is not None:
            obs_parts.insert(0, self._demo_obs)
            action_parts.insert(0, self._demo_actions)
        self._demo_obs = _concat_observations(obs_parts)
        self._demo_actions = np.concatenate(action_parts)
        return int(sum(len(a) for a in action_parts[-len(episodes) :]))

    @property
    def n_demo_rows(self) -> int:
        """Transitions in the BC data."""
        return 0 if self._demo_actions is None else len(self._demo_actions)

    def pretrain(self, n_updates: int | None = None) -> None:
        """``n_updates`` (default: ``offline_updates``) Adam steps of the MSE between the actor's actions
        and the demos' (in ``[-1, 1]``)."""
        n_updates = self.offline_updates if n_updates is None else n_updates
        if isinstance(n_updates, bool) or not isinstance(n_updates, int | np.integer) or n_updates < 1:
            raise ValueError(f"pretrain(): n_updates must be a positive int, got {n_updates!r}")
        if self._demo_actions is None:
            raise RuntimeError("BC has no demonstrations: pass demonstrations= or call add_demonstrations() first")
        if getattr(self, "_logger", None) is None:
            from stable_baselines3.common.utils import configure_logger

            self._logger = configure_logger(self.verbose, self.tensorboard_log, "BC", True)
        self.policy.set_training_mode(True)
        optimizer = self.actor.optimizer
        keys = image_keys(self.observation_space) if self.augment_images else []
        losses: list[th.Tensor] = []
        for _ in range(n_updates):
            rows = np.random.randint(0, self.n_demo_rows, size=min(self.batch_size, self.n_demo_rows))
            obs = obs_as_tensor(_take(self._demo_obs, rows), self.device)
            if keys:
                obs = augment_observations(obs, keys)
            target = th.as_tensor(self._demo_actions[rows], device=self.device)
            loss = F.mse_loss(self.actor(obs), target)
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            losses.append(loss.detach())
        self.policy.set_training_mode(False)
        self.n_bc_updates += n_updates
        self.actor_target.load_state_dict(self.actor.state_dict())
        self.logger.record("train/bc_loss", th.stack(losses[-100:]).mean().item())  # one sync, not one per update
        self.logger.record("train/n_bc_updates", self.n_bc_updates)
        self.logger.dump(step=self.num_timesteps)

    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        """Online steps change nothing: BC learns offline only (its curve is flat over env steps)."""

    def _excluded_save_params(self) -> list[str]:
        # The demos are data, not model state: a loaded model acts without them (add them again to train).
        return [*super()._excluded_save_params(), "_demo_obs", "_demo_actions"]


__all__ = ["BC"]
