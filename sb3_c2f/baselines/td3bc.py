"""TD3+BC: TD3 whose actor also regresses onto the demonstrations' actions.

Reference: Scott Fujimoto, Shixiang Shane Gu, "A Minimalist Approach to Offline Reinforcement
Learning", NeurIPS 2021 (https://arxiv.org/abs/2106.06860). The actor loss is::

    -lambda * mean_{all rows} Q1(s, mu(s))  +  mean_{demo rows, action dims} (mu(s) - a_demo)^2,
    lambda = alpha / mean_{all rows} |Q1(s, mu(s))|   (not differentiated; alpha = 2.5)

The BC term is on the rows the replay buffer flags as demos only (``is_demo`` of
:class:`~sb3_c2f.common.buffers.DemoReplayBuffer` samples), so it needs a demo buffer: the benchmark
runner gives it a ``DemoReplayBuffer`` with the scripted demos in its demo store, as it does for
SAC and TD3. The critic update is TD3's (clipped double Q, target policy smoothing, n-step
``discounts`` when the buffer has them).
"""

from __future__ import annotations

from typing import Any

import torch as th
from stable_baselines3 import TD3
from stable_baselines3.common.utils import polyak_update
from torch.nn import functional as F

from sb3_c2f.baselines.common import UpdateStats, demo_batches, optimizer_step, smoothed_target_actions
from sb3_c2f.common.utils import import_env_suite


class TD3BC(TD3):
    """TD3 with the TD3+BC actor loss on the demo rows of each batch.

    :param policy: SB3's TD3 policies (``"MlpPolicy"``, ``"CnnPolicy"``, ``"MultiInputPolicy"``)
    :param env: env or env id
    :param alpha: TD3+BC's ``alpha`` (2.5 in the paper): the weight of the Q term, normalised by ``|Q|``
    :param kwargs: SB3's TD3 arguments; ``replay_buffer_class`` must yield ``is_demo`` (a demo buffer)
    """

    def __init__(self, policy: Any, env: Any, alpha: float = 2.5, **kwargs: Any) -> None:
        import_env_suite(env)
        if alpha < 0:
            raise ValueError(f"alpha must be >= 0, got {alpha}")
        self.alpha = alpha
        super().__init__(policy, env, **kwargs)

    def actor_loss(self, observations: Any, actions: th.Tensor, is_demo: th.Tensor) -> tuple[th.Tensor, dict]:
        """TD3+BC's actor loss on one batch (actions in ``[-1, 1]``) and its parts, for logging."""
        pi = self.actor(observations)
        q = self.critic.q1_forward(observations, pi)
        lmbda = self.alpha / q.abs().mean().detach().clamp(min=1e-6)
        demo = is_demo.float().view(-1, 1)
        n_demo = demo.sum()
        # Squared error per demo row and action dimension, averaged over those (0 without demo rows).
        bc = (((pi - actions) ** 2) * demo).sum() / (n_demo * actions.shape[1]).clamp(min=1.0)
        loss = -lmbda * q.mean() + bc
        return loss, {"bc_loss": bc.detach(), "lambda": lmbda.detach(), "q_pi": q.mean().detach()}

    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        """TD3's update with :meth:`actor_loss` in the delayed actor step."""
        stats = UpdateStats()
        for replay_data, is_demo in demo_batches(self, gradient_steps, batch_size):
            discounts = replay_data.discounts if replay_data.discounts is not None else self.gamma
            with th.no_grad():
                next_actions = smoothed_target_actions(self, replay_data)
                next_q = th.cat(self.critic_target(replay_data.next_observations, next_actions), dim=1)
                next_q = next_q.min(dim=1, keepdim=True)[0]
                target_q = replay_data.rewards + (1 - replay_data.dones) * discounts * next_q
            current_q = self.critic(replay_data.observations, replay_data.actions)
            critic_loss = sum(F.mse_loss(q, target_q) for q in current_q)
            assert isinstance(critic_loss, th.Tensor)
            stats.add(critic_loss=critic_loss.detach())
            optimizer_step(self.critic.optimizer, critic_loss)
            if self._n_updates % self.policy_delay == 0:
                actor_loss, parts = self.actor_loss(replay_data.observations, replay_data.actions, is_demo)
                stats.add(actor_loss=actor_loss.detach(), **parts)
                optimizer_step(self.actor.optimizer, actor_loss)
                polyak_update(self.critic.parameters(), self.critic_target.parameters(), self.tau)
                polyak_update(self.actor.parameters(), self.actor_target.parameters(), self.tau)
                polyak_update(self.critic_batch_norm_stats, self.critic_batch_norm_stats_target, 1.0)
                polyak_update(self.actor_batch_norm_stats, self.actor_batch_norm_stats_target, 1.0)
        stats.record(self)


__all__ = ["TD3BC"]
