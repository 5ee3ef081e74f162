"""CQN policies: a level-conditioned dueling C51 critic (two streams) shared by all levels and dimensions.

Reference: Seo et al., "Continuous Control with Coarse-to-fine Reinforcement Learning"
(CQN, 2024), section 3 and appendix B.
"""

from __future__ import annotations

from typing import Any

import torch as th
from gymnasium import spaces
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from torch import nn
from torch.nn import functional as F

from sb3_c2f.common.c2f import pick_bins, refine
from sb3_c2f.common.distributional import expectation, make_support
from sb3_c2f.common.networks import Trunks, mlp, orthogonal_init, part_dims_of
from sb3_c2f.common.policies import C2FPolicy


def gather_bins(values: th.Tensor, indices: th.Tensor) -> th.Tensor:
    """Select one bin per ``(row, level, dim)``: ``[N, L, D, B, ...]`` and ``[N, L, D]`` -> ``[N, L, D, ...]``."""
    idx = indices.view(*indices.shape, 1, *([1] * (values.dim() - 4)))
    idx = idx.expand(*indices.shape, 1, *values.shape[4:])
    return values.gather(3, idx).squeeze(3)


class CriticStream(nn.Module):
    """One stream of the CQN critic: its own :class:`~sb3_c2f.common.networks.Trunks`, then the
    level-conditioned MLP over ``[trunk features, previous-level centroids, level one-hot]``.

    :param trunks: the stream's feature trunks
    :param extra_dim: width of the conditioning input (``D`` centroids and ``L`` one-hot entries)
    :param net_arch: hidden widths of the bias-free LayerNorm/SiLU MLP
    """

    def __init__(self, trunks: Trunks, extra_dim: int, net_arch: list[int]) -> None:
        super().__init__()
        self.trunks = trunks
        self.body = mlp(trunks.output_dim + extra_dim, net_arch)

    def hidden(self, embedded: th.Tensor, prev_centroids: th.Tensor, one_hot: th.Tensor) -> th.Tensor:
        """``[N, T]`` trunk output, ``[N, K, D]`` centroids, ``[N, K, L]`` one-hot -> ``[N, K, H]``."""
        n, k = prev_centroids.shape[:2]
        return self.body(th.cat([embedded.unsqueeze(1).expand(n, k, embedded.shape[1]), prev_centroids, one_hot], -1))


class CQNCritic(nn.Module):
    """Dueling C51 critic for every level and dimension (CQN, section 3 and appendix B).

    Two streams as in the authors' code: a value stream and an advantage stream, each with its
    own trunks and MLP, combined on logits as ``V + A - mean_bins(A)``. ``shared_dueling_body=True``
    puts both heads on one stream (half the MLP work; the dueling head then folds into one
    matrix, see :meth:`head_parameters`); ``dueling=False`` keeps the advantage stream alone.
    The trunks belong to the critic, so its target copy owns and averages them too.

    :param part_dims: widths of the parts of the encoder features
    :param trunk_dim: trunk width per part (authors: 64; None: no trunk)
    :param action_dim: ``D``
    :param levels: ``L``
    :param bins: ``B``
    :param num_atoms: atoms per distribution (1: a scalar Q per bin)
    :param net_arch: hidden widths of each stream's MLP
    :param dueling: ``q = V + A - mean_bins(A)`` on logits
    :param shared_dueling_body: value and advantage heads on one stream
    :param trunk_bias: a bias in the trunks' linear layers (False: the authors' trunks)
    """

    level_one_hot: th.Tensor

    def __init__(
        self,
        part_dims: list[int],
        trunk_dim: int | None,
        action_dim: int,
        levels: int,
        bins: int,
        num_atoms: int,
        net_arch: list[int],
        dueling: bool = True,
        shared_dueling_body: bool = False,
        trunk_bias: bool = True,
    ) -> None:
        super().__init__()
        self.action_dim, self.levels, self.bins, self.num_atoms = action_dim, levels, bins, num_atoms
        self.dueling, self.shared_dueling_body = dueling, shared_dueling_body and dueling

        def new_stream() -> CriticStream:
            return CriticStream(Trunks(part_dims, trunk_dim, trunk_bias), action_dim + levels, net_arch)

        self.advantage_stream = new_stream()
        self.value_stream = new_stream() if dueling and not self.shared_dueling_body else None
        self.advantage = nn.Linear(net_arch[-1], action_dim * bins * num_atoms)
        self.value = nn.Linear(net_arch[-1], action_dim * num_atoms) if dueling else None
        for stream in (self.advantage_stream, self.value_stream):
            if stream is not None:
                stream.apply(orthogonal_init)
                stream.trunks.reset_biases()  # orthogonal_init zeroed them: a zero bias starts scale-invariant
        # Zero heads: every bin starts with the same value, so acting starts uniformly random. (No orthogonal init
        # first: the QR of a wide head, dims x bins x atoms columns, would cost seconds for nothing.)
        for head in (self.advantage, self.value):
            if head is not None:
                nn.init.zeros_(head.weight)
                nn.init.zeros_(head.bias)
        self.register_buffer("level_one_hot", th.eye(levels), persistent=False)

    def embed(self, features: th.Tensor) -> tuple[th.Tensor, th.Tensor | None]:
        """Trunk outputs of the advantage and value streams, once per observation: ``[N, F] -> [N, T]``."""
        value = self.value_stream.trunks(features) if self.value_stream is not None else None
        return self.advantage_stream.trunks(features), value

    def forward(
        self,
        embedded: tuple[th.Tensor, th.Tensor | None],
        prev_centroids: th.Tensor,
        levels: th.Tensor | slice,
        head: tuple[th.Tensor, th.Tensor] | None = None,
    ) -> th.Tensor:
        """Logits for the levels ``levels`` of every row.

        :param embedded: :meth:`embed` of the features
        :param prev_centroids: ``[N, K, D]`` centroids before each of the ``K`` levels
        :param levels: which ``K`` levels (index tensor or slice into ``0..L-1``)
        :param head: :meth:`head_parameters`, when the caller reuses them over several calls
        :return: ``[N, K, D, B, atoms]``
        """
        n, k = prev_centroids.shape[:2]
        one_hot = self.level_one_hot[levels].expand(n, k, self.levels)
        h = self.advantage_stream.hidden(embedded[0], prev_centroids, one_hot)
        # .float(): under bf16 autocast the matmuls run in bf16, the distributions stay fp32.
        shape = (n, k, self.action_dim, self.bins, self.num_atoms)
        value_shape = (n, k, self.action_dim, 1, self.num_atoms)
        few_rows = head is None and n * k < h.shape[-1]
        if self.value is not None and few_rows:
            # Few rows (acting): dueling on the small output is cheaper than folding the weights.
            h_value = h
            if self.value_stream is not None:
                assert embedded[1] is not None
                h_value = self.value_stream.hidden(embedded[1], prev_centroids, one_hot)
            adv = self.advantage(h).float().view(shape)
            return self.value(h_value).float().view(value_shape) + adv - adv.mean(dim=3, keepdim=True)
        weight, bias = head if head is not None else self.head_parameters()
        out = F.linear(h, weight, bias).float().view(shape)
        if self.value_stream is not None:
            # Two streams: the centring is folded into the advantage head; the value stream adds its own.
            assert self.value is not None and embedded[1] is not None
            h_value = self.value_stream.hidden(embedded[1], prev_centroids, one_hot)
            out = out + self.value(h_value).float().view(value_shape)
        return out

    def head_parameters(self) -> tuple[th.Tensor, th.Tensor]:
        """Weight and bias of the advantage stream's head with the dueling centring folded in.

        ``A - mean_bins(A)`` is linear in the hidden features, so it is one linear map whose weights
        are the advantage head's minus their mean over bins; with a shared body the value head folds
        in too (``V + A - mean_bins(A)`` is one matrix), with two streams the value stream's output is
        added to it. Either way the ``[N, K, D, B, atoms]`` output comes out of one matmul, without
        the passes that form and subtract its mean over bins (same result, up to float rounding).
        Folding costs one pass over the head's weights, so it pays off for batches, not for acting on
        one row.
        """
        if self.value is None:
            return self.advantage.weight, self.advantage.bias
        hidden = self.advantage.weight.shape[1]
        w = self.advantage.weight.view(self.action_dim, self.bins, self.num_atoms, hidden)
        b = self.advantage.bias.view(self.action_dim, self.bins, self.num_atoms)
        w, b = w - w.mean(dim=1, keepdim=True), b - b.mean(dim=1, keepdim=True)
        if self.value_stream is None:
            w = w + self.value.weight.view(self.action_dim, 1, self.num_atoms, hidden)
            b = b + self.value.bias.view(self.action_dim, 1, self.num_atoms)
        return w.reshape(-1, hidden), b.reshape(-1)


class CQNPolicy(C2FPolicy):
    """CQN policy: features, online and target critics, and greedy coarse-to-fine acting.

    :param observation_space: observation space
    :param action_space: bounded Box action space
    :param lr_schedule: learning-rate schedule
    :param num_atoms: C51 atoms (ignored when ``distributional=False``)
    :param v_min: lowest atom
    :param v_max: highest atom
    :param distributional: C51 critic (paper) or a scalar Q per bin (ablation)
    :param dueling: dueling heads over bins (paper) or plain heads (ablation)
    :param shared_dueling_body: value and advantage heads on one MLP stream instead of the authors'
        two streams (about half the critic's matmul work: one trunk set and one MLP per critic)
    :param exploration_std: Gaussian noise std in ``[-1, 1]`` units when acting stochastically
    :param net_arch: MLP widths of each critic stream
    :param kwargs: the arguments of :class:`~sb3_c2f.common.policies.C2FPolicy` (``levels``, ``bins``,
        ``act_with``, the trunks, the features extractor, the optimizer, ``compile_acting``)
    """

    support: th.Tensor

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Box,
        lr_schedule: Schedule,
        *,
        num_atoms: int,
        v_min: float,
        v_max: float,
        distributional: bool,
        dueling: bool,
        shared_dueling_body: bool,
        exploration_std: float,
        net_arch: list[int] | None = None,
        **kwargs: Any,
    ) -> None:
        super().__init__(observation_space, action_space, lr_schedule, **kwargs)
        self.num_atoms = num_atoms
        self.n_outputs = num_atoms if distributional else 1  # atoms per bin actually produced
        self.v_min, self.v_max = v_min, v_max
        self.distributional, self.dueling, self.shared_dueling_body = distributional, dueling, shared_dueling_body
        self.net_arch = list(net_arch) if net_arch is not None else [512, 512]
        self.exploration_std = exploration_std
        self.register_buffer("support", make_support(v_min, v_max, num_atoms) if distributional else th.zeros(1))
        self.critic = self._make_critic()
        self.critic_target = self._make_critic()
        self.critic_target.load_state_dict(self.critic.state_dict())
        self.critic_target.requires_grad_(False)
        params = [*self.features_extractor.parameters(), *self.critic.parameters()]
        self.optimizer = self.optimizer_class(params, lr=lr_schedule(1), **self.optimizer_kwargs)  # type: ignore[call-arg]

    def _make_critic(self) -> CQNCritic:
        return CQNCritic(
            part_dims_of(self.features_extractor),
            self.trunk_dim,
            self.action_dim,
            self.levels,
            self.bins,
            self.n_outputs,
            self.net_arch,
            self.dueling,
            self.shared_dueling_body,
            self.trunk_bias,
        )

    # --- values -------------------------------------------------------------------------------
    def logits(self, features: th.Tensor, indices: th.Tensor, target: bool = False) -> th.Tensor:
        """All levels in one pass, teacher-forced on ``indices`` ``[N, L, D]`` -> ``[N, L, D, B, atoms]``."""
        critic = self.critic_target if target else self.critic
        return critic(critic.embed(features), self.c2f.level_inputs(indices), slice(None))

    def q_from_logits(self, logits: th.Tensor) -> th.Tensor:
        """Expected Q per bin: ``[..., atoms]`` -> ``[...]``."""
        if not self.distributional:
            return logits.squeeze(-1)
        return expectation(F.softmax(logits, dim=-1), self.support)

    def zoom_in(self, features: th.Tensor, target: bool = False, random_if_flat: bool = True) -> th.Tensor:
        """Greedy coarse-to-fine action selection: one critic call per level.

        :param random_if_flat: draw a bin uniformly where all bins are within ``1e-4`` (the authors'
            rule, for exploration and targets); exact ties are always broken uniformly
        :return: bin indices ``[N, L, D]``
        """
        critic = self.critic_target if target else self.critic
        n = features.shape[0]
        embedded = critic.embed(features)  # trunks once per observation, not per level
        low = th.full((n, self.action_dim), -1.0, device=features.device)
        width = th.full_like(low, 2.0)
        chosen = []
        # Fold the dueling head once for all levels when the batch is large enough for folding to pay.
        fold = n >= self.net_arch[-1]
        head = critic.head_parameters() if fold else None
        for level in range(self.levels):
            centroid = (low + width / 2.0).unsqueeze(1)
            q = self.q_from_logits(critic(embedded, centroid, slice(level, level + 1), head))[:, 0]  # [N, D, B]
            idx = pick_bins(q, random_if_flat)
            chosen.append(idx)
            low, width = refine(low, width, idx, self.bins)
        return th.stack(chosen, dim=1)

    def q_value(self, obs: PyTorchObs, actions: th.Tensor) -> th.Tensor:
        """Factorised value (Seyde et al.): mean over dimensions of the finest level's expected Q."""
        indices = self.c2f.encode(actions)
        q = self.q_from_logits(gather_bins(self.logits(self.extract(obs), indices), indices))
        return q[:, -1].mean(dim=-1)

    # --- acting -------------------------------------------------------------------------------
    def _act(self, observation: PyTorchObs, deterministic: bool) -> th.Tensor:
        features = self.extract(observation)
        indices = self.zoom_in(features, target=self.act_with == "target", random_if_flat=not deterministic)
        actions = self.c2f.decode(indices)
        if not deterministic and self.exploration_std > 0:
            noisy = (actions + self.exploration_std * th.randn_like(actions)).clamp(-1.0, 1.0)
            actions = self.c2f.quantize(noisy)
        return actions

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            num_atoms=self.num_atoms,
            v_min=self.v_min,
            v_max=self.v_max,
            distributional=self.distributional,
            dueling=self.dueling,
            shared_dueling_body=self.shared_dueling_body,
            net_arch=self.net_arch,
            exploration_std=self.exploration_std,
        )
        return data


MlpPolicy = CQNPolicy
CnnPolicy = CQNPolicy
MultiInputPolicy = CQNPolicy
