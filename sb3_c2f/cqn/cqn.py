"""CQN: Coarse-to-fine Q-Network.

Reference: Younggyo Seo, Jafar Uruç, Stephen James, "Continuous Control with
Coarse-to-fine Reinforcement Learning", CoRL 2024. https://arxiv.org/abs/2407.07787
"""

from __future__ import annotations

from typing import Any, ClassVar, TypeVar

import torch as th
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, Schedule
from stable_baselines3.common.utils import polyak_update
from torch.nn import functional as F

from sb3_c2f.common.buffers import DemoReplayBufferSamples
from sb3_c2f.common.demos import Episode
from sb3_c2f.common.distributional import check_support, clipped_mass, expectation, project
from sb3_c2f.common.losses import fosd_loss, margin_loss
from sb3_c2f.common.off_policy import C2FOffPolicyAlgorithm
from sb3_c2f.cqn.policies import CnnPolicy, CQNCritic, CQNPolicy, MlpPolicy, MultiInputPolicy, gather_bins

SelfCQN = TypeVar("SelfCQN", bound="CQN")

BC_LOSSES = ("margin+fosd", "margin", "fosd", "none")


class CQN(C2FOffPolicyAlgorithm):
    """Coarse-to-fine Q-Network (CQN), with demonstrations.

    A critic shared by all levels scores the ``B`` bins of each action dimension at each
    level; acting zooms in level by level. Trained with a distributional (C51) double-Q loss
    on 50/50 online/demo batches plus a BC loss on the demo rows. Defaults follow the authors'
    code for RLBench (``cqn.py``, ``cfgs/config_rlbench.yaml``): two dueling streams with their own
    trunks, target critic averaged whole and a C51 support of ``[-2, 2]`` (the paper's Table 4:
    ``[-1, 1]``; a support wider than the return range keeps the projected targets off the top atom).
    One exception: 3-step returns as in the paper's Table 4, not the released config's 1-step
    returns, which did worse on Meta-World button-press (docs/faithful.md; ``n_steps=1`` for theirs).

    Loss (``loss_normalization="authors"``)::

        rl_coef * CE(C51 target, logits of the taken bins)            mean over rows, levels, dims
        + bc_coef * sum_{demo rows} mean_{levels, dims, all B bins}(margin + FOSD terms) / n_demo

    where the demo bin's own terms are the constants ``m`` (margin) and 0 (FOSD). ``"mean"``
    averages the BC terms over the ``B - 1`` other bins instead (this project's first version).
    Every row flagged as a demo by the buffer gets BC, whichever half of the batch it is in.

    :param policy: ``"MlpPolicy"``, ``"CnnPolicy"``, ``"MultiInputPolicy"`` or a policy class
    :param env: env or env id
    :param learning_rate: AdamW learning rate (constant or schedule)
    :param num_atoms: C51 atoms
    :param v_min: lowest atom
    :param v_max: highest atom
    :param bc_margin: margin ``m`` of the margin BC loss
    :param bc_loss: ``"margin+fosd"`` (paper, distributional), ``"margin"``, ``"fosd"`` or ``"none"``
    :param exploration_std: Gaussian noise std (in ``[-1, 1]`` units) when acting stochastically
    :param distributional: C51 critic (paper) or scalar Q with a squared TD loss (ablation)
    :param dueling: dueling heads (paper) or plain heads (ablation)
    :param shared_dueling_body: value and advantage heads on one MLP stream (cheaper, see
        :class:`~sb3_c2f.cqn.policies.CQNCritic`) instead of the authors' two streams
    :param n_steps: n-step return length (3, the paper's; the authors' released RLBench config uses 1)
    :param kwargs: the shared arguments of :class:`~sb3_c2f.common.off_policy.C2FOffPolicyAlgorithm`
        (``levels``, ``bins``, ``act_with``, ``buffer_size``, ``batch_size``, ``demonstrations``, ``tau``, ...)
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {
        "MlpPolicy": MlpPolicy,
        "CnnPolicy": CnnPolicy,
        "MultiInputPolicy": MultiInputPolicy,
    }
    bc_losses = BC_LOSSES
    policy: CQNPolicy
    critic: CQNCritic
    critic_target: CQNCritic

    def __init__(
        self,
        policy: str | type[CQNPolicy],
        env: GymEnv | str | None,
        learning_rate: float | Schedule = 5e-5,
        *,
        num_atoms: int = 51,
        v_min: float = -2.0,
        v_max: float = 2.0,
        bc_margin: float = 0.01,
        bc_loss: str = "margin+fosd",
        exploration_std: float = 0.01,
        distributional: bool = True,
        dueling: bool = True,
        shared_dueling_body: bool = False,
        n_steps: int = 3,
        policy_kwargs: dict[str, Any] | None = None,
        **kwargs: Any,
    ) -> None:
        if not distributional and "fosd" in bc_loss:
            raise ValueError(
                f"bc_loss={bc_loss!r} needs return distributions: use bc_loss='margin' with distributional=False"
            )
        critic = {
            "num_atoms": num_atoms,
            "v_min": v_min,
            "v_max": v_max,
            "distributional": distributional,
            "dueling": dueling,
            "shared_dueling_body": shared_dueling_body,
            "exploration_std": exploration_std,
        }
        super().__init__(
            policy,
            env,
            learning_rate,
            bc_margin=bc_margin,
            bc_loss=bc_loss,
            n_steps=n_steps,
            policy_kwargs={**critic, **(policy_kwargs or {})},
            **kwargs,
        )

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
                next_probs = F.softmax(next_logits, dim=-1).reshape(-1, atoms)
                row_rewards = rewards.expand(n, levels, dims).reshape(-1)
                row_discounts = discounts.expand(n, levels, dims).reshape(-1)
                target = project(next_probs, policy.support, row_rewards, row_discounts).view(n, levels, dims, atoms)
                # The online data's returns are not checked as the demos' are (check_support): log the clipping.
                stats = {"target_clipped": clipped_mass(next_probs, policy.support, row_rewards, row_discounts)}
            else:
                target = rewards + discounts * next_logits.squeeze(-1)
                stats = {}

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

        self._optimize(loss, {"critic_loss": rl_loss, "bc_loss": bc_loss})
        polyak_update(self.critic.parameters(), self.critic_target.parameters(), self.tau)
        return {
            "loss": loss.detach(),
            "critic_loss": rl_loss.detach(),
            "bc_loss": bc_loss.detach(),
            "q_mean": q_taken.detach()[:, -1].mean(),
            "demo_fraction": data.is_demo.float().mean(),
            **stats,
        }

    def _bc_loss(self, logits: th.Tensor, act_idx: th.Tensor, is_demo: th.Tensor) -> th.Tensor:
        """BC on every row flagged as a demo (CQN appendix A), normalised as ``loss_normalization`` says."""
        demo_rows = is_demo.nonzero().squeeze(1)
        n_demo = demo_rows.numel()
        if self.bc_loss == "none" or n_demo == 0:
            return logits.new_zeros(())
        # Only the demo rows need the distributions of every bin.
        demo_logits, demo_idx = logits.index_select(0, demo_rows), act_idx.index_select(0, demo_rows)
        n_cells = n_demo * demo_idx.shape[1] * demo_idx.shape[2]  # demo rows x levels x dims
        authors = self.loss_normalization == "authors"
        # Authors: mean over all B bins, the demo bin's own margin term being the constant m; else B - 1.
        n_terms = n_cells * (self.policy.bins if authors else self.policy.bins - 1)
        probs = F.softmax(demo_logits, dim=-1) if self.policy.distributional else None
        total = logits.new_zeros(())
        if "margin" in self.bc_loss:
            q_bins = demo_logits.squeeze(-1) if probs is None else expectation(probs, self.policy.support)
            demo_bin_terms = self.bc_margin * n_cells if authors else 0.0
            total = total + (margin_loss(q_bins, demo_idx, self.bc_margin).sum() + demo_bin_terms) / n_terms
        if "fosd" in self.bc_loss:
            assert probs is not None
            total = total + fosd_loss(probs, demo_idx).sum() / n_terms
        return total

    def _check_demonstrations(self, episodes: list[Episode]) -> None:
        # A C51 support the returns lie far outside of clips every target: refuse it (check_support).
        policy = self.policy
        if policy.distributional:
            check_support(episodes, self.gamma, policy.v_min, policy.v_max, what="CQN's C51 support (v_min, v_max)")

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "critic", "critic_target"]


__all__ = ["CQN", "CQNPolicy"]
