"""CQN: Coarse-to-fine Q-Network.

Reference: Younggyo Seo, Jafar Uruç, Stephen James, "Continuous Control with
Coarse-to-fine Reinforcement Learning", CoRL 2024. https://arxiv.org/abs/2407.07787
"""

from __future__ import annotations

from typing import Any, ClassVar, TypeVar

import torch as th
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, Schedule
from stable_baselines3.common.utils import polyak_update
from torch.nn import functional as F

from sb3_c2f.common.buffers import DemoReplayBufferSamples
from sb3_c2f.common.demos import DemoSource
from sb3_c2f.common.distributional import expectation, project
from sb3_c2f.common.losses import fosd_loss, margin_loss
from sb3_c2f.common.off_policy import C2FOffPolicyAlgorithm
from sb3_c2f.cqn.policies import CnnPolicy, CQNCritic, CQNPolicy, MlpPolicy, MultiInputPolicy, gather_bins

SelfCQN = TypeVar("SelfCQN", bound="CQN")

BC_LOSSES = ("margin+fosd", "margin", "fosd", "none")


class CQN(C2FOffPolicyAlgorithm):
    """Coarse-to-fine Q-Network (CQN), with demonstrations.

    A critic shared by all levels scores the ``B`` bins of each action dimension at each
    level; acting zooms in level by level. Trained with a distributional (C51) n-step
    double-Q loss on 50/50 online/demo batches plus a BC loss on the demo rows.
    Defaults follow the paper's RLBench setting (Table 4).

    :param policy: ``"MlpPolicy"``, ``"CnnPolicy"``, ``"MultiInputPolicy"`` or a policy class
    :param env: env or env id
    :param learning_rate: AdamW learning rate (constant or schedule)
    :param buffer_size: online store rows
    :param learning_starts: env steps of uniform (quantised) random actions before learning
    :param batch_size: online rows per batch
    :param tau: Polyak coefficient of the target critic, applied every update
    :param gamma: discount
    :param train_freq: update every ``train_freq`` steps (or ``(n, "episode")``)
    :param gradient_steps: updates per rollout (-1: one per collected transition)
    :param levels: coarse-to-fine levels ``L``
    :param bins: bins per level ``B``
    :param num_atoms: C51 atoms
    :param v_min: lowest atom
    :param v_max: highest atom
    :param n_steps: n-step return length
    :param weight_decay: AdamW weight decay
    :param demo_batch_size: demo rows per batch
    :param rl_coef: weight of the RL (cross-entropy) loss
    :param bc_coef: weight of the BC loss
    :param bc_margin: margin ``m`` of the margin BC loss
    :param bc_loss: ``"margin+fosd"`` (paper, distributional), ``"margin"``, ``"fosd"`` or ``"none"``
    :param exploration_std: Gaussian noise std (in ``[-1, 1]`` units) when acting stochastically
    :param act_with: ``"target"`` (paper, RLBench) or ``"online"`` critic for acting
    :param distributional: C51 critic (paper) or scalar Q with a squared TD loss (ablation)
    :param dueling: dueling heads (paper) or plain heads (ablation)
    :param augment_images: random shift of image observations in ``train()``
    :param demonstrations: episodes, a demo file or ``"minari:<id>"``
    :param demo_buffer_size: demo store rows (default: ``buffer_size``)
    :param relabel_successes: copy successful online episodes into the demo store
    :param max_grad_norm: gradient clipping (None: off, as in the paper)
    :param mixed_precision: run the update's matrix products under bf16 autocast (losses stay fp32);
        several times faster on GPUs and on CPUs with AVX512-BF16/AMX, slow on CPUs without them
    :param replay_buffer_class: replay buffer class (default: the demo-augmented buffer)
    :param replay_buffer_kwargs: its keyword arguments
    :param policy_kwargs: policy keyword arguments (``net_arch``, features extractor, ...)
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
    policy: CQNPolicy
    critic: CQNCritic
    critic_target: CQNCritic

    def __init__(
        self,
        policy: str | type[CQNPolicy],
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
        num_atoms: int = 51,
        v_min: float = -1.0,
        v_max: float = 1.0,
        n_steps: int = 3,
        weight_decay: float = 0.1,
        demo_batch_size: int = 256,
        rl_coef: float = 0.1,
        bc_coef: float = 1.0,
        bc_margin: float = 0.01,
        bc_loss: str = "margin+fosd",
        exploration_std: float = 0.01,
        act_with: str = "target",
        distributional: bool = True,
        dueling: bool = True,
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
        if not distributional and "fosd" in bc_loss:
            raise ValueError(
                f"bc_loss={bc_loss!r} needs return distributions: use bc_loss='margin' with distributional=False"
            )
        policy_kwargs = {
            "levels": levels,
            "bins": bins,
            "num_atoms": num_atoms,
            "v_min": v_min,
            "v_max": v_max,
            "distributional": distributional,
            "dueling": dueling,
            "act_with": act_with,
            "exploration_std": exploration_std,
            "optimizer_kwargs": {"weight_decay": weight_decay},
            **(policy_kwargs or {}),
        }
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

    def _create_aliases(self) -> None:
        self.critic = self.policy.critic
        self.critic_target = self.policy.critic_target

    # --- training -------------------------------------------------------------------------------
    def _update(self, data: DemoReplayBufferSamples) -> dict[str, th.Tensor]:
        """One gradient step; returns detached statistics."""
        policy = self.policy
        obs, next_obs = self._augmented(data)
        act_idx = policy.c2f.encode(data.actions)
        with self._autocast():
            features = policy.extract(obs)
            logits = policy.logits(features, act_idx)  # [N, L, D, B, atoms]
            with th.no_grad():
                next_features = policy.extract(next_obs)
                # Double Q: the online critic picks the next action, the target critic scores it.
                next_idx = policy.zoom_in(next_features, target=False)
                next_logits = gather_bins(policy.logits(next_features, next_idx, target=True), next_idx)
        with th.no_grad():
            discounts = (data.discounts * (1.0 - data.dones)).view(-1, 1, 1)
            rewards = data.rewards.view(-1, 1, 1)
            if policy.distributional:
                n, levels, dims, atoms = next_logits.shape
                target = project(
                    F.softmax(next_logits, dim=-1).reshape(-1, atoms),
                    policy.support,
                    rewards.expand(n, levels, dims).reshape(-1),
                    discounts.expand(n, levels, dims).reshape(-1),
                ).view(n, levels, dims, atoms)
            else:
                target = rewards + discounts * next_logits.squeeze(-1)

        taken = gather_bins(logits, act_idx)  # [N, L, D, atoms]
        if policy.distributional:
            log_probs = F.log_softmax(taken, dim=-1)
            rl_loss = -(target * log_probs).sum(-1).mean()
            q_taken = expectation(log_probs.exp(), policy.support)
        else:
            rl_loss = F.mse_loss(taken.squeeze(-1), target)
            q_taken = taken.squeeze(-1)
        bc_loss = self._bc_loss(logits, act_idx, data.is_demo)
        loss = self.rl_coef * rl_loss + self.bc_coef * bc_loss

        self._optimize(loss)
        polyak_update(self.critic.parameters(), self.critic_target.parameters(), self.tau)
        return {
            "loss": loss.detach(),
            "critic_loss": rl_loss.detach(),
            "bc_loss": bc_loss.detach(),
            "q_mean": q_taken.detach()[:, -1].mean(),
            "demo_fraction": data.is_demo.float().mean(),
        }

    def _bc_loss(self, logits: th.Tensor, act_idx: th.Tensor, is_demo: th.Tensor) -> th.Tensor:
        """BC on demo rows: mean over demo rows, levels, dimensions and non-demo bins."""
        n_demo = int(is_demo.sum())
        if self.bc_loss == "none" or n_demo == 0:
            return logits.new_zeros(())
        # Only the demo rows need the distributions of every bin. The buffer puts them last: a slice
        # back-propagates without the scatter that boolean indexing needs.
        start = len(is_demo) - n_demo
        rows = slice(start, None) if bool(is_demo[start:].all()) else is_demo
        demo_logits, demo_idx = logits[rows], act_idx[rows]
        n_terms = n_demo * demo_idx.shape[1] * demo_idx.shape[2] * (self.policy.bins - 1)
        probs = F.softmax(demo_logits, dim=-1) if self.policy.distributional else None
        total = logits.new_zeros(())
        if "margin" in self.bc_loss:
            q_bins = demo_logits.squeeze(-1) if probs is None else expectation(probs, self.policy.support)
            total = total + margin_loss(q_bins, demo_idx, self.bc_margin).sum() / n_terms
        if "fosd" in self.bc_loss:
            assert probs is not None
            total = total + fosd_loss(probs, demo_idx).sum() / n_terms
        return total

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "critic", "critic_target"]


__all__ = ["CQN", "CQNPolicy"]
