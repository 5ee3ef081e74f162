"""What the baselines with a BC term share: a batch whose demo rows are flagged, and per-update statistics."""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm


def sample_with_demo_flags(model: OffPolicyAlgorithm, batch_size: int) -> tuple[Any, th.Tensor]:
    """A batch from ``model``'s replay buffer and its ``is_demo`` flags; a clear error for a buffer without them."""
    replay_data = model.replay_buffer.sample(batch_size, env=model._vec_normalize_env)  # type: ignore[union-attr]
    is_demo = getattr(replay_data, "is_demo", None)
    if is_demo is None:
        raise TypeError(
            f"{type(model).__name__} needs a replay buffer that flags demo rows (is_demo), got "
            f"{type(model.replay_buffer).__name__}: pass replay_buffer_class=sb3_c2f.DemoReplayBuffer and add the "
            "demos with add_episodes() (the benchmark runner does both)"
        )
    return replay_data, is_demo


def demo_batches(
    model: Any, gradient_steps: int, batch_size: int, extra_optimizers: Sequence[th.optim.Optimizer] = ()
) -> Iterator[tuple[Any, th.Tensor]]:
    """The start of a TD3-style ``train()``: training mode and the learning rates of the actor's, the critic's
    and ``extra_optimizers`` (e.g. a pixel encoder's), then ``gradient_steps`` batches with their ``is_demo``
    flags, each update counted in ``_n_updates`` as it starts."""
    model.policy.set_training_mode(True)
    model._update_learning_rate([model.actor.optimizer, model.critic.optimizer, *extra_optimizers])
    for _ in range(gradient_steps):
        model._n_updates += 1
        yield sample_with_demo_flags(model, batch_size)


def optimizer_step(optimizers: th.optim.Optimizer | Sequence[th.optim.Optimizer], loss: th.Tensor) -> None:
    """One gradient step on ``loss`` of each optimizer (one, or several that share the loss)."""
    group = [optimizers] if isinstance(optimizers, th.optim.Optimizer) else list(optimizers)
    for optimizer in group:
        optimizer.zero_grad()
    loss.backward()
    for optimizer in group:
        optimizer.step()


def smoothed_target_actions(model: Any, replay_data: Any, next_observations: Any = None) -> th.Tensor:
    """TD3's target policy smoothing: ``clip(mu'(s') + clip(N(0, sigma), -c, c), -1, 1)`` (model's sigma, c).

    :param next_observations: what the target actor reads (default: the batch's next observations)
    """
    if next_observations is None:
        next_observations = replay_data.next_observations
    noise = replay_data.actions.clone().normal_(0, model.target_policy_noise)
    noise = noise.clamp(-model.target_noise_clip, model.target_noise_clip)
    return (model.actor_target(next_observations) + noise).clamp(-1, 1)


class UpdateStats:
    """Means of per-update values over one ``train()`` call, recorded as ``train/<name>``."""

    def __init__(self) -> None:
        self.values: dict[str, list[float]] = {}

    def add(self, **values: th.Tensor | float) -> None:
        for key, value in values.items():
            self.values.setdefault(key, []).append(float(value))

    def record(self, model: OffPolicyAlgorithm) -> None:
        model.logger.record("train/n_updates", model._n_updates, exclude="tensorboard")
        for key, values in self.values.items():
            model.logger.record(f"train/{key}", float(np.mean(values)))
