"""Behaviour-cloning losses on demo rows, shared by CQN and ARSQ.

References: CQN (Seo et al., 2024), appendix A (margin and first-order stochastic
dominance losses); ARSQ (Liu et al., 2025), section 4.3 and appendix B.2 (BC on advantages,
BC-v). ARSQ's ``max(A(bin) - A(demo), C_m)`` equals CQN's margin term ``relu(m - (Q(demo) -
Q(bin)))`` minus the constant ``m`` with ``C_m = -m``, so one function serves both.
"""

from __future__ import annotations

import torch as th


def _other_bins(values: th.Tensor, demo_bins: th.Tensor) -> th.Tensor:
    """Mask ``[..., B]`` that is True on every bin except the demo bin."""
    return th.ones_like(values, dtype=th.bool).scatter(-1, demo_bins.unsqueeze(-1), False)


def margin_loss(values: th.Tensor, demo_bins: th.Tensor, margin: float) -> th.Tensor:
    """``relu(margin - (v(demo) - v(bin)))`` on every non-demo bin.

    :param values: ``[M, ..., B]`` scores of every bin (expected Q or advantage)
    :param demo_bins: ``[M, ...]`` long, the demo action's bin
    :param margin: ``m >= 0``
    :return: ``[M, ..., B]`` with zeros on the demo bins
    """
    demo = values.gather(-1, demo_bins.unsqueeze(-1))
    return th.relu(margin - (demo - values)) * _other_bins(values, demo_bins)


def fosd_loss(probs: th.Tensor, demo_bins: th.Tensor) -> th.Tensor:
    """First-order stochastic dominance of the demo bin's return distribution over every other bin.

    ``sum_atoms relu(CDF_demo - CDF_bin)``: zero when the demo distribution dominates.

    :param probs: ``[M, ..., B, atoms]``
    :param demo_bins: ``[M, ...]`` long
    :return: ``[M, ..., B]`` with zeros on the demo bins
    """
    cdf = th.cumsum(probs, dim=-1)
    idx = demo_bins.unsqueeze(-1).unsqueeze(-1).expand(*demo_bins.shape, 1, probs.shape[-1])
    cdf_demo = cdf.gather(-2, idx)
    return th.relu(cdf_demo - cdf).sum(dim=-1) * _other_bins(cdf[..., 0], demo_bins)


def logsumexp_margin_loss(values: th.Tensor, demo_bins: th.Tensor, floor: float) -> th.Tensor:
    """BC-v (ARSQ appendix B.2): ``max(logsumexp_{bin != demo} v(bin) - v(demo), floor)``.

    :param values: ``[M, ..., B]``
    :param demo_bins: ``[M, ...]`` long
    :param floor: ``C_m``
    :return: ``[M, ...]``
    """
    others = values.masked_fill(~_other_bins(values, demo_bins), float("-inf"))
    demo = values.gather(-1, demo_bins.unsqueeze(-1)).squeeze(-1)
    return th.clamp(th.logsumexp(others, dim=-1) - demo, min=floor)
