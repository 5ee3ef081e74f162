"""Coarse-to-fine action coding shared by CQN and ARSQ.

Each action dimension lives in ``[-1, 1]``. Level ``l`` (0-based) splits the current
interval of every dimension into ``bins`` equal parts, so after ``L`` levels the
interval width is ``2 / bins**L``. An action is therefore a base-``bins`` number with
``L`` digits per dimension; the executed action is the centroid of the finest interval.

References: Seo et al., "Continuous Control with Coarse-to-fine Reinforcement Learning"
(CQN, 2024), section 3; Liu et al., "Learning from Suboptimal Data in Continuous
Control via Auto-Regressive Soft Q-Network" (ARSQ, 2025), section 4.

All functions are batched over any leading shape and have no Python loop over batch
elements or dimensions; the loops over levels touch ``L`` small tensors only.
"""

from __future__ import annotations

import torch as th


class CoarseToFine:
    """Coarse-to-fine coding of ``action_dim`` dimensions with ``levels`` levels of ``bins`` bins.

    :param levels: number of levels ``L``
    :param bins: bins per level ``B``
    :param action_dim: number of action dimensions ``D``
    """

    def __init__(self, levels: int, bins: int, action_dim: int) -> None:
        if levels < 1 or bins < 2 or action_dim < 1:
            raise ValueError(f"Need levels >= 1, bins >= 2 and action_dim >= 1, got {levels}, {bins}, {action_dim}")
        self.levels = levels
        self.bins = bins
        self.action_dim = action_dim
        self._widths: dict[str, th.Tensor] = {}

    # --- widths -----------------------------------------------------------------------------
    def widths(self, device: th.device | str = "cpu") -> th.Tensor:
        """Bin width at each level, shape ``[L]``: ``2 / B**(l + 1)`` (cached per device: acting calls it often)."""
        key = str(device)
        if key not in self._widths:
            exps = th.arange(1, self.levels + 1, device=device, dtype=th.float64)
            self._widths[key] = (2.0 / self.bins**exps).float()
        return self._widths[key]

    @property
    def finest_width(self) -> float:
        return 2.0 / self.bins**self.levels

    # --- encoding ---------------------------------------------------------------------------
    def encode(self, actions: th.Tensor) -> th.Tensor:
        """Per-level bin indices of continuous actions.

        Closed form of the sequential rule ``idx = clip(floor((a - low) / w), 0, B - 1)``: the
        finest-level cell ``floor((a + 1) / w_L)`` (clipped) written in base ``B``.

        :param actions: ``[..., D]`` in ``[-1, 1]`` (values outside are clipped)
        :return: ``[..., L, D]`` long
        """
        n_cells = self.bins**self.levels
        # float64 keeps the cell index exact for any practical B**L.
        cell = th.floor((actions.double().clamp(-1.0, 1.0) + 1.0) / 2.0 * n_cells)
        cell = cell.clamp(0, n_cells - 1).long()
        powers = self.bins ** th.arange(self.levels - 1, -1, -1, device=actions.device)
        return (cell.unsqueeze(-2) // powers.view(-1, 1)) % self.bins

    def decode(self, indices: th.Tensor) -> th.Tensor:
        """Centroid of the finest interval, ``[..., L, D]`` long -> ``[..., D]`` float."""
        low = -1.0 + (indices.float() * self.widths(indices.device).view(-1, 1)).sum(dim=-2)
        return low + self.finest_width / 2.0

    def quantize(self, actions: th.Tensor) -> th.Tensor:
        """Map continuous actions to the centroid of their finest cell."""
        return self.decode(self.encode(actions))

    def centroids_after(self, indices: th.Tensor) -> th.Tensor:
        """Centroids after refining 0..L levels: ``[..., L, D]`` -> ``[..., L + 1, D]``.

        Row ``k`` is the centroid of the interval after the first ``k`` levels (row 0 is the
        centroid of ``[-1, 1]``, i.e. zero).
        """
        widths = self.widths(indices.device).view(-1, 1)
        lows = -1.0 + th.cumsum(indices.float() * widths, dim=-2)
        cents = lows + widths / 2.0
        zeros = th.zeros_like(cents[..., :1, :])
        return th.cat([zeros, cents], dim=-2)

    def level_inputs(self, indices: th.Tensor) -> th.Tensor:
        """Previous-level centroids fed to the critic at every level (teacher forcing).

        :param indices: ``[..., L, D]``
        :return: ``[..., L, D]``: row ``l`` holds the centroids after levels ``< l``
        """
        return self.centroids_after(indices)[..., :-1, :]

    # --- auto-regressive positions (ARSQ) -------------------------------------------------
    def position_order(self, dims_outer: bool = False) -> tuple[th.Tensor, th.Tensor]:
        """Order of the ``L * D`` positions ``(level, dim)``.

        :param dims_outer: ``False`` (paper): levels outer, dimensions inner; ``True``: the
            ablation with dimensions outer and levels inner.
        :return: ``(level, dim)`` long tensors of shape ``[L * D]``
        """
        lv, dm = th.meshgrid(th.arange(self.levels), th.arange(self.action_dim), indexing="ij")
        if dims_outer:
            lv, dm = lv.t(), dm.t()
        return lv.reshape(-1), dm.reshape(-1)

    def refined_levels(self, dims_outer: bool = False, dim_conditioning: bool = True) -> th.Tensor:
        """How many levels of each dimension the input of each position has seen refined.

        :param dims_outer: position order (see :meth:`position_order`)
        :param dim_conditioning: ``False`` (ARSQ's "w/o Dim Cond." ablation, levels outer only):
            every position of level ``l`` sees all dimensions refined up to level ``l - 1``, i.e.
            no conditioning on the dimensions chosen earlier in the same level
        :return: ``[L * D, D]`` long: entry ``(p, d')`` counts the positions before ``p`` whose
            dimension is ``d'`` (or level ``l`` of ``p`` without dimension conditioning)
        """
        lv, dm = self.position_order(dims_outer)
        if not dim_conditioning:
            if dims_outer:
                raise ValueError("dim_conditioning=False is defined for levels outer (dims_outer=False)")
            return lv.view(-1, 1).expand(-1, self.action_dim).clone()
        one_hot = th.nn.functional.one_hot(dm, self.action_dim)
        return th.cumsum(one_hot, dim=0) - one_hot

    def position_inputs(self, indices: th.Tensor, refined: th.Tensor) -> th.Tensor:
        """Current centroids seen at every position (teacher forcing).

        :param indices: ``[N, L, D]`` bin indices
        :param refined: ``[P, D]`` from :meth:`refined_levels`
        :return: ``[N, P, D]``
        """
        cents = self.centroids_after(indices)  # [N, L + 1, D]
        gather_idx = refined.to(indices.device).unsqueeze(0).expand(indices.shape[0], -1, -1)
        return th.gather(cents, 1, gather_idx)


def pick_bins(scores: th.Tensor, random_if_flat: bool = True, tie_tol: float = 1e-4) -> th.Tensor:
    """Greedy bin choice with random tie-breaks (CQN authors' code).

    Exact ties are broken uniformly at random (from torch's global generator, which SB3 seeds),
    so an untrained critic's deterministic action is not bin 0, an extreme action, everywhere.
    With ``random_if_flat`` a dimension whose bins all lie within ``tie_tol`` of each other
    (e.g. zero-initialised heads) gets a uniformly random bin, as in the authors' acting and
    target computation; otherwise it is the argmax.

    :param scores: ``[..., B]``
    :param random_if_flat: the authors' rule for near-flat scores (stochastic acting, targets)
    :param tie_tol: spread below which the scores count as flat
    :return: ``[...]`` long
    """
    best = scores.max(dim=-1, keepdim=True).values
    candidates = scores == best
    if random_if_flat:
        flat = best - scores.min(dim=-1, keepdim=True).values < tie_tol
        candidates = candidates | flat
    noise = th.rand(scores.shape, device=scores.device)
    return th.where(candidates, noise, -1.0).argmax(dim=-1)


def refine(low: th.Tensor, width: th.Tensor, chosen: th.Tensor, bins: int) -> tuple[th.Tensor, th.Tensor]:
    """One zoom-in step: the chosen bin of ``[low, low + width]`` becomes the new interval."""
    width = width / bins
    return low + chosen.to(low.dtype) * width, width
