"""Base policy of the coarse-to-fine algorithms: features, action coding and SB3 plumbing."""

from __future__ import annotations

import os
import shutil
import warnings
from abc import abstractmethod
from collections.abc import Callable
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.preprocessing import is_image_space
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule

from sb3_c2f.common.c2f import CoarseToFine
from sb3_c2f.common.networks import C2FFeaturesExtractor, image_keys
from sb3_c2f.common.utils import describe_non_finite


class C2FPolicy(BasePolicy):
    """Shared part of CQN and ARSQ policies.

    One features extractor (the per-camera CNNs, online) feeds every network of the algorithm,
    online and target alike, so that images are encoded once per observation; each network,
    and each target copy, owns its feature trunks (``trunk_dim``), as in the authors' code.
    Actions are the centroids of the finest coarse-to-fine cell, in ``[-1, 1]``
    (``squash_output=True``: ``predict`` maps them to the env's bounds).

    :param observation_space: observation space
    :param action_space: bounded Box action space
    :param lr_schedule: learning-rate schedule
    :param levels: coarse-to-fine levels
    :param bins: bins per level
    :param act_with: ``"target"`` (both papers' RLBench settings) or ``"online"`` networks for acting
    :param trunk_dim: width of each network's ``Linear -> LayerNorm -> Tanh`` trunk per feature part
        (authors: 64); None feeds the encoder output (or the state) to the networks directly
    :param trunk_bias: a bias in the trunks' linear layers. The authors' code has none, which makes
        each trunk blind to the norm of its input (``LayerNorm(W x) = LayerNorm(W c x)``, ``c > 0``);
        see :class:`~sb3_c2f.common.networks.Trunks` and ``docs/faithful.md``
    :param features_extractor_class: features extractor
    :param features_extractor_kwargs: its keyword arguments
    :param normalize_images: divide images by 255
    :param optimizer_class: optimizer (AdamW in both papers)
    :param optimizer_kwargs: its keyword arguments
    :param compile_acting: run acting (``predict``, and so data collection) through
        ``torch.compile``: the element-wise work around the small matmuls of one observation
        is fused, 1.2-1.5x (CQN) and 1.7-2x (ARSQ) faster per call on this project's CPU
        (``benchmarks/arsq_cost.py``). The first call per batch size and ``deterministic``
        flag compiles (3-28 s there, ``first_call_s``); on a CPU it needs a C++ compiler.

    ``predict`` rejects observations holding NaN or inf (``check_finite = "raise"``, the default) or
    warns once and acts on them (``"warn"``, as SB3's ``VecCheckNan`` does); the algorithm sets the
    attribute from its own ``check_finite``.
    """

    features_extractor: C2FFeaturesExtractor

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Box,
        lr_schedule: Schedule,
        *,
        levels: int,
        bins: int,
        act_with: str,
        trunk_dim: int | None = 64,
        trunk_bias: bool = True,
        features_extractor_class: type[C2FFeaturesExtractor] = C2FFeaturesExtractor,
        features_extractor_kwargs: dict[str, Any] | None = None,
        normalize_images: bool = True,
        optimizer_class: type[th.optim.Optimizer] = th.optim.AdamW,
        optimizer_kwargs: dict[str, Any] | None = None,
        compile_acting: bool = False,
    ) -> None:
        if act_with not in ("target", "online"):
            raise ValueError(f"act_with must be 'target' or 'online', got {act_with!r}")
        super().__init__(
            observation_space,
            action_space,
            features_extractor_class,
            features_extractor_kwargs or {},
            optimizer_class=optimizer_class,
            optimizer_kwargs=optimizer_kwargs or {},
            squash_output=True,
            normalize_images=normalize_images,
        )
        self.action_dim = int(np.prod(action_space.shape))
        self.levels = levels
        self.bins = bins
        self.act_with = act_with
        self.trunk_dim, self.trunk_bias = trunk_dim, trunk_bias
        self.c2f = CoarseToFine(levels, bins, self.action_dim)
        self.features_extractor = self.make_features_extractor()  # type: ignore[assignment]
        self.features_dim = self.features_extractor.features_dim
        self.compile_acting = compile_acting
        self._compiled_act: Callable[[PyTorchObs, bool], th.Tensor] | None = None
        #: ``"raise"`` or ``"warn"``: what ``predict`` does with a non-finite observation.
        self.check_finite = "raise"
        self._finite_warned = False

    @property
    def image_keys(self) -> list[str]:
        """Observation keys holding images ("" for a Box image space), for augmentation."""
        return image_keys(self.observation_space)

    def set_training_mode(self, mode: bool) -> None:
        # predict() calls this on every step; walking all modules when nothing changes costs ~0.3 ms.
        if self.training != mode:
            super().set_training_mode(mode)

    def extract(self, obs: PyTorchObs) -> th.Tensor:
        """Features of a preprocessed batch of observations."""
        return self.extract_features(obs, self.features_extractor)

    def quantize(self, scaled_actions: np.ndarray) -> np.ndarray:
        """Map actions in ``[-1, 1]`` to the centroid of their finest cell (numpy in, numpy out)."""
        flat = th.as_tensor(np.asarray(scaled_actions, dtype=np.float32)).reshape(-1, self.action_dim)
        return self.c2f.quantize(flat).numpy().reshape(np.shape(scaled_actions))

    def check_observation(self, observation: Any, caller: str = "predict") -> None:
        """Reject (or warn once about) NaN and inf in an observation before it reaches the networks.

        The networks would turn them into an ordinary-looking action; integer images are always finite.
        """
        if self.check_finite == "warn" and self._finite_warned:
            return
        problem = describe_non_finite("the observation", observation)
        if problem is None:
            return
        message = (
            f"{caller}(): {problem}; the networks would turn it into an arbitrary action. It came from the env "
            "(or the caller): find the step with SB3's VecCheckNan(env, raise_exception=True) and fix it there "
            "(c2f_envs envs end an unstable simulation with info['sim_error'] instead); check_finite='warn' acts "
            "on such observations anyway, as VecCheckNan passes them on."
        )
        if self.check_finite != "warn":
            raise ValueError(message)
        self._finite_warned = True
        warnings.warn(message)

    def predict(
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """SB3's ``predict``, after :meth:`check_observation`."""
        self.check_observation(observation)
        return super().predict(observation, state, episode_start, deterministic)

    def forward(self, obs: PyTorchObs, deterministic: bool = False) -> th.Tensor:
        return self._predict(obs, deterministic=deterministic)

    def _predict(self, observation: PyTorchObs, deterministic: bool = False) -> th.Tensor:
        if not self.compile_acting:
            # inference_mode (stricter than SB3's no_grad): no version counters, less per-op overhead.
            with th.inference_mode():
                return self._act(observation, deterministic)
        if self._compiled_act is None:
            check_compiler(self.device)
            self._compiled_act = th.compile(self._act, dynamic=False)
        return self._compiled_act(observation, deterministic)

    @abstractmethod
    def _act(self, observation: PyTorchObs, deterministic: bool) -> th.Tensor:
        """Actions in ``[-1, 1]`` for a preprocessed batch of observations; defined by each algorithm."""

    @abstractmethod
    def q_value(self, obs: PyTorchObs, actions: th.Tensor) -> th.Tensor:
        """One Q estimate per row for actions in ``[-1, 1]``; defined by each algorithm."""

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            levels=self.levels,
            bins=self.bins,
            act_with=self.act_with,
            trunk_dim=self.trunk_dim,
            trunk_bias=self.trunk_bias,
            features_extractor_class=self.features_extractor_class,
            features_extractor_kwargs=self.features_extractor_kwargs,
            normalize_images=self.normalize_images,
            optimizer_class=self.optimizer_class,
            optimizer_kwargs=self.optimizer_kwargs,
            compile_acting=self.compile_acting,
            lr_schedule=self._dummy_schedule,
        )
        return data


def check_compiler(device: th.device) -> None:
    """``torch.compile`` on a CPU generates C++: fail early, with the fix, when no compiler is found."""
    if device.type != "cpu":
        return
    candidates = [os.environ.get("CXX") or "", "g++", "clang++", "c++"]
    if not any(name and shutil.which(name) for name in candidates):
        raise RuntimeError(
            "compile_acting=True needs a C++ compiler for torch.compile on the CPU (none of $CXX, g++, "
            "clang++, c++ is on PATH). Install one (e.g. `apt install g++`) or set compile_acting=False."
        )


def check_policy_space(policy_name: str, observation_space: spaces.Space) -> None:
    """Clear errors when a policy alias does not fit the observation space."""
    if policy_name == "CnnPolicy" and not is_image_space(observation_space, check_channels=False):
        raise ValueError(
            f"CnnPolicy needs an image observation space (uint8, 3-D), got {observation_space}. "
            "Use 'MlpPolicy' for state vectors or 'MultiInputPolicy' for Dict observations."
        )
    if policy_name == "MultiInputPolicy" and not isinstance(observation_space, spaces.Dict):
        raise ValueError(f"MultiInputPolicy needs a Dict observation space, got {observation_space}. Use 'MlpPolicy'.")
    if policy_name == "MlpPolicy" and isinstance(observation_space, spaces.Dict):
        raise ValueError("MlpPolicy does not take Dict observations: use 'MultiInputPolicy'.")
