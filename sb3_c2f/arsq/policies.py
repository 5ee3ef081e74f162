"""ARSQ policies: soft value and auto-regressive dimensional soft advantage networks.

Reference: Liu et al., "Learning from Suboptimal Data in Continuous Control via
Auto-Regressive Soft Q-Network" (ARSQ, ICML 2025), sections 4.2-4.3, appendix B.1 and B.3.

The two value networks (and the two advantage networks) are held as one two-member
*ensemble* each: separate parameters, but evaluated by batched matrix products, so that the
pair costs one set of kernel launches instead of two. That matters most when acting, which
runs one small forward pass per (level, dimension) position. Each member owns its feature
trunks, as in the authors' code; only the camera encoder is shared (and online).
"""

from __future__ import annotations

import copy
from typing import Any

import torch as th
from gymnasium import spaces
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from torch import nn
from torch.nn import functional as F

from sb3_c2f.common.c2f import pick_bins
from sb3_c2f.common.distributional import floored_logsumexp
from sb3_c2f.common.networks import part_dims_of
from sb3_c2f.common.policies import C2FPolicy
from sb3_c2f.common.utils import check_choice


def _orthogonal_(weight: th.Tensor) -> None:
    """Orthogonal init of each member's ``[in, out]`` matrix, as ``nn.Linear`` would get it."""
    for member in weight.data:
        tmp = th.empty(member.shape[1], member.shape[0])
        nn.init.orthogonal_(tmp)
        member.copy_(tmp.t())


def _at_least_fp32(x: th.Tensor) -> th.Tensor:
    """``x`` in fp32 when it came out of a bf16 (autocast) product; fp64 stays fp64."""
    return x.to(th.promote_types(x.dtype, th.float32))


def _choose(scores: th.Tensor, gumbel: th.Tensor | None) -> th.Tensor:
    """A sample from ``softmax(scores)`` by Gumbel-max when ``gumbel`` (``log Exp(1)`` noise) is given,
    else the argmax with exact ties broken uniformly."""
    return pick_bins(scores, random_if_flat=False) if gumbel is None else (scores - gumbel).argmax(dim=-1)


class EnsembleTrunks(nn.Module):
    """Feature trunks of ``E`` networks: per feature part ``Linear -> LayerNorm -> Tanh``,
    separate weights per member (:class:`~sb3_c2f.common.networks.Trunks`, batched over members).

    :param n_members: ``E``
    :param part_dims: widths of the parts of the encoder features
    :param trunk_dim: output width per part, or None for no trunk (the features themselves)
    :param bias: a bias in each linear layer (False: the authors' trunks, blind to the norm of a part)
    """

    def __init__(self, n_members: int, part_dims: list[int], trunk_dim: int | None, bias: bool = True) -> None:
        super().__init__()
        self.n_members, self.part_dims, self.trunk_dim = n_members, list(part_dims), trunk_dim
        dims = [] if trunk_dim is None else self.part_dims
        self.weights = nn.ParameterList(nn.Parameter(th.empty(n_members, d, trunk_dim or 0)) for d in dims)
        for weight in self.weights:
            _orthogonal_(weight)
        # PyTorch's default bias init U(-1/sqrt(d), 1/sqrt(d)), not zero (a zero bias starts scale-invariant).
        self.biases = nn.ParameterList(
            nn.Parameter(th.empty(n_members, 1, trunk_dim or 0).uniform_(-(d**-0.5), d**-0.5))
            for d in (dims if bias else [])
        )
        self.norm_weights = nn.ParameterList(nn.Parameter(th.ones(n_members, 1, trunk_dim or 0)) for _ in dims)
        self.norm_biases = nn.ParameterList(nn.Parameter(th.zeros(n_members, 1, trunk_dim or 0)) for _ in dims)
        self.output_dim = sum(self.part_dims) if trunk_dim is None else trunk_dim * len(self.part_dims)

    def forward(self, features: th.Tensor) -> th.Tensor:
        """``[N, F]`` -> ``[E, N, T]`` (a broadcast view of the features when there is no trunk)."""
        if self.trunk_dim is None:
            return features.unsqueeze(0).expand(self.n_members, *features.shape)
        parts = th.split(features, self.part_dims, dim=-1)
        linear = [th.matmul(part, weight) for part, weight in zip(parts, self.weights, strict=True)]
        if len(self.biases):
            linear = [x + bias for x, bias in zip(linear, self.biases, strict=True)]
        out = [
            th.tanh(th.addcmul(shift, F.layer_norm(x, (self.trunk_dim,)), scale))
            for x, scale, shift in zip(linear, self.norm_weights, self.norm_biases, strict=True)
        ]
        return out[0] if len(out) == 1 else th.cat(out, dim=-1)


class _EnsembleMLP(nn.Module):
    """Shared layout of the value and advantage ensembles: ``E`` MLPs with separate weights.

    Every layer's weight is stored as ``[E, in, out]``. The first linear layer is kept as one
    weight over the concatenated input so that callers can apply it to parts of the input
    separately (features once per observation, the rest per position); every hidden layer is
    ``(Linear -> [LayerNorm] -> activation)``. Linears are bias-free when a layer norm follows
    (it has its own shift).

    Two evaluation paths compute the same function: :meth:`body` runs all members at once with
    batched matmuls (few rows: acting, where kernel launches dominate), :meth:`member_body`
    runs one member (many rows: training, where the fused layer norm with its affine transform
    saves whole passes over the activations).
    """

    def __init__(
        self,
        n_members: int,
        input_dim: int,
        net_arch: list[int],
        activation_fn: type[nn.Module],
        layer_norm: bool,
    ) -> None:
        super().__init__()
        if not net_arch:
            raise ValueError("net_arch needs at least one hidden layer")
        self.n_members, self.widths, self.layer_norm = n_members, list(net_arch), layer_norm
        self.in_weight = nn.Parameter(th.empty(n_members, input_dim, net_arch[0]))
        # Weights of the hidden layers after the first; biases only without layer norm.
        pairs = zip(net_arch[:-1], net_arch[1:], strict=True)
        self.weights = nn.ParameterList(nn.Parameter(th.empty(n_members, last, width)) for last, width in pairs)
        for weight in (self.in_weight, *self.weights):
            _orthogonal_(weight)
        self.biases = nn.ParameterList(
            [] if layer_norm else [nn.Parameter(th.zeros(n_members, 1, width)) for width in net_arch]
        )
        self.norm_weights = nn.ParameterList(
            [nn.Parameter(th.ones(n_members, 1, width)) for width in net_arch] if layer_norm else []
        )
        self.norm_biases = nn.ParameterList(
            [nn.Parameter(th.zeros(n_members, 1, width)) for width in net_arch] if layer_norm else []
        )
        self.activation = activation_fn()
        self.hidden_dim = net_arch[-1]

    def _layer_in(self, x: th.Tensor, i: int) -> th.Tensor:
        """Pre-activation of layer ``i > 0`` for all members: ``[E, R, in] -> [E, R, out]``."""
        if self.layer_norm:
            return th.bmm(x, self.weights[i - 1])
        return th.baddbmm(self.biases[i], x, self.weights[i - 1])

    def body(self, pre: th.Tensor) -> th.Tensor:
        """All members: first layer's pre-activation ``[E, R, H0]`` -> last hidden layer ``[E, R, H]``."""
        x = pre
        for i, width in enumerate(self.widths):
            if i > 0:
                x = self._layer_in(x, i)
            if self.layer_norm:
                x = th.addcmul(self.norm_biases[i], F.layer_norm(x, (width,)), self.norm_weights[i])
            elif i == 0:
                x = x + self.biases[0]
            x = self.activation(x)
        return x

    def member_body(self, pre: th.Tensor, member: int) -> th.Tensor:
        """One member, same function as :meth:`body`: ``[R, H0]`` -> ``[R, H]``."""
        x = pre
        for i, width in enumerate(self.widths):
            if i > 0:
                weight = self.weights[i - 1][member]
                x = x @ weight if self.layer_norm else th.addmm(self.biases[i][member, 0], x, weight)
            if self.layer_norm:
                x = F.layer_norm(x, (width,), self.norm_weights[i][member, 0], self.norm_biases[i][member, 0])
            elif i == 0:
                x = x + self.biases[0][member, 0]
            x = self.activation(x)
        return x


class ValueEnsemble(_EnsembleMLP):
    """Soft value networks ``V_1 .. V_E``, each with its own trunks: features ``[N, F]`` -> ``[E, N]``.

    :param part_dims: widths of the parts of the encoder features
    :param trunk_dim: trunk width per part (None: no trunk)
    :param net_arch: hidden widths
    :param activation_fn: activation
    :param layer_norm: LayerNorm after each hidden linear
    :param n_members: ``E``
    :param trunk_bias: a bias in the trunks' linear layers
    """

    def __init__(
        self,
        part_dims: list[int],
        trunk_dim: int | None,
        net_arch: list[int],
        activation_fn: type[nn.Module] = nn.SiLU,
        layer_norm: bool = True,
        n_members: int = 2,
        trunk_bias: bool = True,
    ) -> None:
        trunks = EnsembleTrunks(n_members, part_dims, trunk_dim, trunk_bias)
        super().__init__(n_members, trunks.output_dim, net_arch, activation_fn, layer_norm)
        self.trunks = trunks
        self.head_weight = nn.Parameter(th.zeros(n_members, self.hidden_dim, 1))
        self.head_bias = nn.Parameter(th.zeros(n_members, 1))

    def forward(self, features: th.Tensor) -> th.Tensor:
        embedded = self.trunks(features)
        values = [
            th.addmm(self.head_bias[e], self.member_body(embedded[e] @ self.in_weight[e], e), self.head_weight[e])
            for e in range(self.n_members)
        ]
        return th.cat(values, dim=1).t()


#: Backbone sharing of the advantage networks (ARSQ section 5.4, appendix C.3): one backbone for all
#: positions (ARSQ), one per coarse-to-fine level ("Level Shared") or one per position ("Separate",
#: as the authors' code builds it: one network per (level, dimension) position).
BACKBONES = ("shared", "level", "separate")


class AdvantageEnsemble(_EnsembleMLP):
    """Dimensional soft advantage networks ``A_1 .. A_E``: one backbone shared by all positions,
    one linear head per (level, dimension) position.

    The input of position ``p`` is ``[trunk features, current centroids (D)]`` (and ``one-hot(p)``
    with ``position_input=True``): as in the authors' code, the position enters through which head
    is read. The first layer is linear, so it is applied piecewise: the features part once per
    observation, the centroid part per position, and the one-hot part is the ``p``-th row of its
    weight (a learned per-position bias). This is the same function as the concatenated input.

    With ``backbone="level"`` or ``"separate"`` (ablations) there are ``G`` backbones, one per
    level or per position, each an ensemble of ``E``: member ``g * E + e`` is network ``e`` of group
    ``g``, with its own trunks.

    :param part_dims: widths of the parts of the encoder features
    :param trunk_dim: trunk width per part (None: no trunk)
    :param action_dim: ``D``
    :param levels: ``L``
    :param n_positions: ``P = L * D``
    :param bins: ``B``
    :param net_arch: backbone widths
    :param activation_fn: backbone activation
    :param layer_norm: LayerNorm after each backbone linear
    :param n_members: ``E`` (2: the two advantage networks of ARSQ)
    :param position_input: add ``one-hot(p)`` to the input (this project's first version)
    :param group_of_position: ``[P]`` long, the backbone of each position (default: one backbone)
    :param trunk_bias: a bias in the trunks' linear layers
    """

    group_of_position: th.Tensor

    def __init__(
        self,
        part_dims: list[int],
        trunk_dim: int | None,
        action_dim: int,
        n_positions: int,
        bins: int,
        net_arch: list[int],
        activation_fn: type[nn.Module] = nn.SiLU,
        layer_norm: bool = True,
        n_members: int = 2,
        position_input: bool = False,
        group_of_position: th.Tensor | None = None,
        trunk_bias: bool = True,
    ) -> None:
        groups = th.zeros(n_positions, dtype=th.long) if group_of_position is None else group_of_position.long()
        n_groups = int(groups.max()) + 1
        trunks = EnsembleTrunks(n_members * n_groups, part_dims, trunk_dim, trunk_bias)
        n_pos_inputs = n_positions if position_input else 0
        super().__init__(
            n_members * n_groups, trunks.output_dim + action_dim + n_pos_inputs, net_arch, activation_fn, layer_norm
        )
        self.trunks = trunks
        self.n_networks, self.n_groups = n_members, n_groups
        self.features_dim = trunks.output_dim  # width of the trunk output the backbone reads
        self.action_dim, self.n_positions, self.bins = action_dim, n_positions, bins
        self.position_input = position_input
        self.register_buffer("group_of_position", groups, persistent=False)
        self._positions_of_group = [th.nonzero(groups == g).view(-1).tolist() for g in range(n_groups)]
        # Zero heads: every bin starts with the same advantage, so acting starts uniformly random.
        self.head_weight = nn.Parameter(th.zeros(n_members, n_positions, self.hidden_dim, bins))
        self.head_bias = nn.Parameter(th.zeros(n_members, n_positions, 1, bins))

    def features_part(self, features: th.Tensor) -> th.Tensor:
        """Trunks and first-layer contribution of the features, once per observation: ``[N, F] -> [M, N, H0]``
        for all ``M = G * E`` members."""
        if self.trunks.trunk_dim is None:
            return th.matmul(features, self.in_weight[:, : self.features_dim])  # broadcast over members
        return th.bmm(self.trunks(features), self.in_weight[:, : self.features_dim])

    def forward(self, features_part: th.Tensor, centroids: th.Tensor, positions: th.Tensor) -> th.Tensor:
        """Unnormalised head outputs ``u`` for ``K`` positions of every row.

        :param features_part: ``[M, N, H0]`` from :meth:`features_part`
        :param centroids: ``[K, N, D]`` current centroids seen at each position
        :param positions: ``[K]`` long, which positions
        :return: ``[E, K, N, B]``
        """
        if self.n_groups == 1:
            return self._group_forward(features_part, centroids, positions, 0)
        # Ablations with several backbones: each group of positions through its own members.
        wanted = positions.tolist()
        outs, order = [], []
        for g, members in enumerate(self._positions_of_group):
            sel = [i for i, p in enumerate(wanted) if p in members]
            if sel:
                index = th.tensor(sel, device=positions.device)
                outs.append(self._group_forward(features_part, centroids[index], positions[index], g))
                order += sel
        inverse = th.empty(len(order), dtype=th.long, device=positions.device)
        inverse[th.tensor(order, device=positions.device)] = th.arange(len(order), device=positions.device)
        return th.cat(outs, dim=1).index_select(1, inverse)

    def _group_forward(self, features_part: th.Tensor, centroids: th.Tensor, positions: th.Tensor, g: int) -> th.Tensor:
        k, n, d = centroids.shape
        f, h0 = self.features_dim, features_part.shape[-1]
        centroids = centroids.to(features_part.dtype).reshape(k * n, d)
        heads = self.head_weight.index_select(1, positions)  # [E, K, H, B]
        head_bias = self.head_bias.index_select(1, positions)  # [E, K, 1, B]
        # One member at a time: with K * N rows the fused per-member layer norm beats the batched path.
        out = []
        for e in range(self.n_networks):
            m = g * self.n_networks + e
            pre = (centroids @ self.in_weight[m, f : f + d]).view(k, n, h0)
            pre = pre.add_(features_part[m])  # in place: add needs no saved inputs
            if self.position_input:
                pre = pre.add_(self.in_weight[m, f + d :].index_select(0, positions).unsqueeze(1))
            hidden = self.member_body(pre.view(k * n, h0), m).view(k, n, self.hidden_dim)
            out.append(th.baddbmm(head_bias[e], hidden, heads[e]))  # all position heads: [K, N, H] @ [K, H, B]
        return th.stack(out)


class ARSQPolicy(C2FPolicy):
    """ARSQ policy: features, two soft value networks, two advantage networks, their EMA
    targets, and position-by-position acting.

    Positions are the ``L * D`` (level, dimension) pairs, levels outer and dimensions inner
    (``dims_outer=True``: the paper's "Swap" ablation, section 5.4). Each advantage head is
    normalised, ``A = u - alpha * logsumexp(u / alpha)``, so that ``sum_bins exp(A / alpha) = 1``
    (theorem 4.3) and ``Q(s, a) = V(s) + sum_p A_p(s, a_<p, a_p)``. Acting (appendix B.1,
    algorithm 2) takes ``min(A_1, A_2)`` at each position and samples from
    ``softmax(min(A_1, A_2) / alpha)``, or takes its argmax when deterministic.

    :param observation_space: observation space
    :param action_space: bounded Box action space
    :param lr_schedule: learning-rate schedule
    :param alpha: temperature of soft Q-learning
    :param net_arch: advantage backbone widths (paper: 3 x 512)
    :param value_net_arch: value network widths (default: ``net_arch``)
    :param activation_fn: activation (paper: SiLU with LayerNorm on RLBench, Tanh on D4RL)
    :param layer_norm: LayerNorm after each hidden linear (paper: on RLBench, off on D4RL)
    :param dims_outer: position order with dimensions outer and levels inner (ablation)
    :param lookahead: positions evaluated ahead in each acting step (speed only, the same
        distribution): a step evaluates position ``p`` and, for every combination of bins at
        ``p .. p + j - 1``, position ``p + j`` (``1 + B + ... + B^lookahead`` rows per observation)
        in one backbone call, then walks the tree. With one observation a call costs about the
        same for a few rows as for one, so 1 halves the sequential steps (``benchmarks/arsq_cost.py``
        compares it with 0, the plain position-by-position loop); larger values grow the rows as
        ``B^k`` and were slower than 1 on this project's CPU during development.
    :param position_input: feed ``one-hot(position)`` to the advantage backbone as well (this
        project's first version); the authors' network tells positions apart by their heads only
    :param dim_conditioning: ``False`` is the paper's "w/o Dim Cond." ablation (section 5.4): each
        level's dimensions see only the previous levels' centroids. With ``levels=1`` and
        ``bins=B ** L`` it is the "Plain" ablation (no coarse-to-fine, no dimension conditioning)
    :param backbone: ``"shared"`` (ARSQ), ``"level"`` (the "Level Shared" ablation: one advantage
        backbone per level) or ``"separate"`` (one per position, as the authors' code builds the
        "Separate" ablation); the ablations act by one teacher-forced pass per position (slower)
    :param kwargs: the arguments of :class:`~sb3_c2f.common.policies.C2FPolicy` (``levels``, ``bins``,
        ``act_with``: the paper's RLBench runs act with the targets, its D4RL runs with the online
        networks; the trunks, the features extractor, the optimizer, ``compile_acting``)
    """

    position_levels: th.Tensor
    position_dims: th.Tensor
    positions: th.Tensor
    refined: th.Tensor
    centroid_shift: th.Tensor

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Box,
        lr_schedule: Schedule,
        *,
        alpha: float,
        dims_outer: bool,
        net_arch: list[int] | None = None,
        value_net_arch: list[int] | None = None,
        activation_fn: type[nn.Module] = nn.SiLU,
        layer_norm: bool = True,
        lookahead: int = 1,
        position_input: bool = False,
        dim_conditioning: bool = True,
        backbone: str = "shared",
        **kwargs: Any,
    ) -> None:
        super().__init__(observation_space, action_space, lr_schedule, **kwargs)
        if alpha <= 0:
            raise ValueError(f"alpha must be positive, got {alpha}")
        self.alpha = alpha
        self.net_arch = list(net_arch) if net_arch is not None else [512, 512, 512]
        self.value_net_arch = list(value_net_arch) if value_net_arch is not None else list(self.net_arch)
        self.activation_fn, self.layer_norm = activation_fn, layer_norm
        if lookahead < 0:
            raise ValueError(f"lookahead must be >= 0, got {lookahead}")
        check_choice("backbone", backbone, BACKBONES)
        self.dims_outer, self.lookahead = dims_outer, lookahead
        self.position_input, self.dim_conditioning, self.backbone = position_input, dim_conditioning, backbone
        self.n_positions = self.levels * self.action_dim
        level_of, dim_of = self.c2f.position_order(dims_outer)
        self.register_buffer("position_levels", level_of, persistent=False)
        self.register_buffer("position_dims", dim_of, persistent=False)
        self.register_buffer("positions", th.arange(self.n_positions), persistent=False)
        self.register_buffer("refined", self.c2f.refined_levels(dims_outer, dim_conditioning), persistent=False)
        self._order = list(zip(level_of.tolist(), dim_of.tolist(), strict=True))
        # Centroid shift of a dimension when bin b is chosen at level l: (b - (B - 1) / 2) * 2 / B^(l + 1).
        widths = self.c2f.widths()
        shift = (th.arange(self.bins).float() - (self.bins - 1) / 2.0) * widths.view(-1, 1)
        self.register_buffer("centroid_shift", shift, persistent=False)

        parts = part_dims_of(self.features_extractor)
        groups = {"shared": None, "level": level_of, "separate": self.positions}[backbone]
        self.value_net = ValueEnsemble(
            parts, self.trunk_dim, self.value_net_arch, activation_fn, layer_norm, trunk_bias=self.trunk_bias
        )
        self.advantage_net = AdvantageEnsemble(
            parts,
            self.trunk_dim,
            self.action_dim,
            self.n_positions,
            self.bins,
            self.net_arch,
            activation_fn,
            layer_norm,
            position_input=position_input,
            group_of_position=groups,
            trunk_bias=self.trunk_bias,
        )
        self.value_net_target = copy.deepcopy(self.value_net).requires_grad_(False)
        self.advantage_net_target = copy.deepcopy(self.advantage_net).requires_grad_(False)
        params = [*self.features_extractor.parameters(), *self.value_net.parameters(), *self.advantage_net.parameters()]
        self.optimizer = self.optimizer_class(params, lr=lr_schedule(1), **self.optimizer_kwargs)  # type: ignore[call-arg]

    # --- values -------------------------------------------------------------------------------
    def normalize(self, u: th.Tensor) -> th.Tensor:
        """Dimensional soft advantage (eq. 16): ``u - alpha * logsumexp(u / alpha)`` over bins, in fp32.

        The logsumexp is :func:`~sb3_c2f.common.distributional.floored_logsumexp`: at small ``alpha``
        the plain one makes subnormal gradients that slow every later update on a CPU.
        """
        u = _at_least_fp32(u)  # under bf16 autocast u comes out of a bf16 matmul
        return u - self.alpha * floored_logsumexp(u / self.alpha, dim=-1, keepdim=True)

    def position_bins(self, indices: th.Tensor) -> th.Tensor:
        """Bin chosen at each position: ``[N, L, D] -> [P, N]``."""
        return indices[:, self.position_levels, self.position_dims].t()

    def advantages(self, features: th.Tensor, indices: th.Tensor, target: bool = False) -> th.Tensor:
        """All ``P`` positions in one pass, teacher-forced on ``indices`` ``[N, L, D]``.

        :return: normalised advantages of every bin, ``[E, P, N, B]``
        """
        net = self.advantage_net_target if target else self.advantage_net
        centroids = self.c2f.position_inputs(indices, self.refined).transpose(0, 1)  # [P, N, D]
        return self.normalize(net(net.features_part(features), centroids, self.positions))

    def values(self, features: th.Tensor, target: bool = False) -> th.Tensor:
        """Soft values ``[E, N]`` (fp32)."""
        return _at_least_fp32((self.value_net_target if target else self.value_net)(features))

    def taken_advantages(self, advantages: th.Tensor, indices: th.Tensor) -> th.Tensor:
        """Advantage of the taken bin at each position: ``[E, P, N, B]`` -> ``[E, P, N]``."""
        bins = self.position_bins(indices).unsqueeze(0).expand(advantages.shape[0], -1, -1)
        return advantages.gather(-1, bins.unsqueeze(-1)).squeeze(-1)

    def q_values(self, obs: PyTorchObs, actions: th.Tensor) -> th.Tensor:
        """``V_i(s) + sum_p A_i`` of each pair (online networks): ``[E, N]``."""
        features = self.extract(obs)
        indices = self.c2f.encode(actions)
        return self.values(features) + self.taken_advantages(self.advantages(features, indices), indices).sum(dim=1)

    def q_value(self, obs: PyTorchObs, actions: th.Tensor) -> th.Tensor:
        """``min_i (V_i(s) + sum_p A_i(s, a_<p, a_p))`` over the two online pairs, one per row."""
        return self.q_values(obs, actions).min(dim=0).values

    def action_log_prob(self, obs: PyTorchObs, actions: th.Tensor, target: bool | None = None) -> th.Tensor:
        """Log-probability of ``actions`` under the acting distribution, teacher-forced.

        ``sum_p log softmax(min_i A_i / alpha)[a_p]`` with the networks used for acting
        (``target=None``: those of ``act_with``).
        """
        target = self.act_with == "target" if target is None else target
        indices = self.c2f.encode(actions)
        adv = self.advantages(self.extract(obs), indices, target=target).min(dim=0).values  # [P, N, B]
        logp = F.log_softmax(adv / self.alpha, dim=-1)
        return logp.gather(-1, self.position_bins(indices).unsqueeze(-1)).squeeze(-1).sum(dim=0)

    # --- acting -------------------------------------------------------------------------------
    def act(self, features: th.Tensor, target: bool = False, deterministic: bool = False) -> th.Tensor:
        """Position-by-position action selection with ``min(A_1, A_2)`` (algorithm 2).

        The same function as :meth:`advantages` evaluated one position at a time, written
        for latency: the first layer's pre-activation is kept and updated in place of the
        input (choosing a bin moves one centroid, i.e. adds a known multiple of one column of
        the first weight), and each step resolves ``1 + lookahead`` positions with one
        backbone call over the candidate prefixes (see ``lookahead``).

        Exact ties of a deterministic choice (an untrained network) are broken uniformly at random.

        :return: bin indices ``[N, L, D]``
        """
        net = self.advantage_net_target if target else self.advantage_net
        n, f, dims, bins = features.shape[0], net.features_dim, self.action_dim, self.bins
        # Gumbel-max: -log(Exp(1)) noise per position gives one sample per row from softmax(min_i A_i / alpha).
        noise = None if deterministic else features.new_empty(self.n_positions, n, bins).exponential_().log_()
        if self.backbone != "shared" or not self.dim_conditioning:
            return self._act_teacher_forced(features, net, noise)
        w_centroid = net.in_weight[:, f : f + dims]  # [E, D, H0]
        w_position = net.in_weight[:, f + dims :] if net.position_input else None  # [E, P, H0]
        e, h0 = w_centroid.shape[0], w_centroid.shape[-1]
        inv_alpha = 1.0 / self.alpha
        pre = net.features_part(features)  # [E, N, H0]; all centroids start at 0
        chosen_bins: list[th.Tensor] = []
        p = 0
        while p < self.n_positions:
            depth = min(self.lookahead + 1, self.n_positions - p)
            # Group j: the pre-activation of position p + j after every combination of bins at p .. p + j - 1.
            groups = [pre.unsqueeze(2)]  # [E, N, B^j, H0]
            for j in range(1, depth):
                level, dim = self._order[p + j - 1]
                delta = self.centroid_shift[level].view(1, bins, 1) * w_centroid[:, dim].unsqueeze(1)  # [E, B, H0]
                groups.append((groups[-1].unsqueeze(3) + delta.view(e, 1, 1, bins, h0)).view(e, n, -1, h0))
            if w_position is not None:
                groups = [g + w_position[:, p + j].view(e, 1, 1, h0) for j, g in enumerate(groups)]
            rows = th.cat(groups, dim=2)
            hidden = net.body(rows.view(e, -1, h0)).view(e, n, rows.shape[2], -1)
            node = None  # index of the chosen prefix within group j (group 0 has one row)
            for j in range(depth):
                if node is None:
                    h = hidden[:, :, 0]
                else:
                    group = hidden[:, :, (bins**j - 1) // (bins - 1) :]  # groups 0 .. j-1 hold 1 + B + ... rows
                    h = group.gather(2, node.view(1, n, 1, 1).expand(e, n, 1, hidden.shape[-1])).squeeze(2)
                # u / alpha in one call; log_softmax(u / alpha) = A / alpha, then the min over the two networks.
                bias, weight = net.head_bias[:, p + j], net.head_weight[:, p + j]
                u = th.baddbmm(bias, h, weight, beta=inv_alpha, alpha=inv_alpha)
                scores = F.log_softmax(u, dim=-1).min(dim=0).values  # [N, B]
                chosen = _choose(scores, None if noise is None else noise[p + j])
                chosen_bins.append(chosen)
                if j + 1 < depth:
                    node = chosen if node is None else node * bins + chosen
                if p + j + 1 < self.n_positions:
                    level, dim = self._order[p + j]
                    shift = self.centroid_shift[level].index_select(0, chosen)
                    pre = th.addcmul(pre, shift.view(1, n, 1), w_centroid[:, dim : dim + 1])
            p += depth
        order = th.stack(chosen_bins, dim=1)  # [N, P] in position order
        if self.dims_outer:
            return order.view(n, dims, self.levels).transpose(1, 2).contiguous()
        return order.view(n, self.levels, dims)

    def _act_teacher_forced(self, features: th.Tensor, net: AdvantageEnsemble, noise: th.Tensor | None) -> th.Tensor:
        """Acting for the ablations (several backbones, no dimension conditioning): position by
        position, each one a teacher-forced pass of :meth:`advantages` restricted to that position."""
        n = features.shape[0]
        part = net.features_part(features)
        indices = th.zeros((n, self.levels, self.action_dim), dtype=th.long, device=features.device)
        for p, (level, dim) in enumerate(self._order):
            centroids = self.c2f.position_inputs(indices, self.refined[p : p + 1]).transpose(0, 1)  # [1, N, D]
            adv = self.normalize(net(part, centroids, self.positions[p : p + 1]))[:, 0]  # [E, N, B]
            scores = adv.min(dim=0).values / self.alpha
            chosen = _choose(scores, None if noise is None else noise[p])
            indices[:, level, dim] = chosen
        return indices

    def _act(self, observation: PyTorchObs, deterministic: bool) -> th.Tensor:
        indices = self.act(self.extract(observation), target=self.act_with == "target", deterministic=deterministic)
        return self.c2f.decode(indices)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            alpha=self.alpha,
            net_arch=self.net_arch,
            value_net_arch=self.value_net_arch,
            activation_fn=self.activation_fn,
            layer_norm=self.layer_norm,
            dims_outer=self.dims_outer,
            lookahead=self.lookahead,
            position_input=self.position_input,
            dim_conditioning=self.dim_conditioning,
            backbone=self.backbone,
        )
        return data


MlpPolicy = ARSQPolicy
CnnPolicy = ARSQPolicy
MultiInputPolicy = ARSQPolicy

__all__ = [
    "BACKBONES",
    "ARSQPolicy",
    "AdvantageEnsemble",
    "CnnPolicy",
    "EnsembleTrunks",
    "MlpPolicy",
    "MultiInputPolicy",
    "ValueEnsemble",
]
