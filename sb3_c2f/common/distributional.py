"""Categorical (C51) value distributions and softmax numerics.

Reference: Bellemare et al., "A Distributional Perspective on Reinforcement Learning"
(2017), algorithm 1; used by CQN (Seo et al., 2024) for its critic. :func:`floored_logsumexp`
serves ARSQ's soft advantages (Liu et al., 2025, eq. 16).
"""

from __future__ import annotations

import torch as th

#: How far below a row's maximum :func:`floored_logsumexp` raises its inputs. ``exp(-50) = 2e-22`` is
#: far below the rounding of a sum that holds ``exp(0) = 1`` (fp32 and fp64 alike), while the
#: probabilities and gradients it forms stay clear of the subnormal range (below 1.2e-38 in fp32).
LOGSUMEXP_FLOOR = 50.0


def floored_logsumexp(x: th.Tensor, dim: int = -1, keepdim: bool = False, floor: float = LOGSUMEXP_FLOOR) -> th.Tensor:
    """``logsumexp`` over ``dim`` that never forms subnormal floats, forward or backward.

    Inputs more than ``floor`` below their row's maximum are raised to ``max - floor`` (without a
    gradient). Their share of the sum is under ``exp(-floor)``, so the value is the same in float
    arithmetic and their gradient (that share) is 0 instead of a subnormal number. Subnormals are
    what ARSQ's ``u / alpha`` at ``alpha = 0.001`` produces once the advantages spread during
    training: ``softmax`` entries of ``exp(-90)`` and the gradients multiplied by them, which x86
    CPUs compute 10-100x slower; every matmul of the backward pass that reads them slowed down,
    and the update cost grew with the training step (issue 15).

    :param x: scores, any float dtype
    :param dim: dimension to reduce
    :param keepdim: keep the reduced dimension
    :param floor: distance below the maximum at which inputs are floored (> 0)
    """
    with th.no_grad():
        low = x.amax(dim=dim, keepdim=True) - floor
    return th.logsumexp(th.maximum(x, low), dim=dim, keepdim=keepdim)


def make_support(v_min: float, v_max: float, num_atoms: int, device: th.device | str = "cpu") -> th.Tensor:
    """Atoms ``linspace(v_min, v_max, num_atoms)``."""
    if not v_max > v_min:
        raise ValueError(f"v_max must be larger than v_min, got v_min={v_min}, v_max={v_max}")
    if num_atoms < 2:
        raise ValueError(f"A categorical distribution needs num_atoms >= 2, got {num_atoms}")
    return th.linspace(v_min, v_max, num_atoms, device=device)


def expectation(probs: th.Tensor, support: th.Tensor) -> th.Tensor:
    """Mean of distributions ``[..., atoms]`` on ``support`` (one matrix-vector product, no temporary)."""
    return probs @ support


def project(
    probs: th.Tensor,
    support: th.Tensor,
    rewards: th.Tensor,
    discounts: th.Tensor,
) -> th.Tensor:
    """Project ``r + discount * Z`` back onto the fixed support.

    Values outside ``[v_min, v_max]`` are clipped to the nearest end atom; mass is split
    between the two neighbouring atoms linearly, so mass is conserved and a target that
    falls exactly on an atom lands there whole.

    :param probs: next-state distributions ``[N, atoms]``
    :param support: ``[atoms]``
    :param rewards: ``[N]`` (n-step returns)
    :param discounts: ``[N]``, ``gamma**n * (1 - terminal)``
    :return: projected distributions ``[N, atoms]``
    """
    n_atoms = support.shape[0]
    v_min, v_max = support[0], support[-1]
    delta = (v_max - v_min) / (n_atoms - 1)
    tz = (rewards.unsqueeze(-1) + discounts.unsqueeze(-1) * support).clamp(v_min, v_max)
    b = ((tz - v_min) / delta).clamp(0, n_atoms - 1)
    # Snap float noise so that on-grid targets put all their mass on one atom.
    b_round = b.round()
    b = th.where((b - b_round).abs() < 1e-4, b_round, b)
    # The clamp changes nothing for finite targets; a NaN one (NaN rewards) would otherwise become an
    # out-of-range index and crash scatter_add_: clamped, it stays NaN, and so does the loss it enters.
    lower = b.floor().long().clamp(0, n_atoms - 1)
    upper = (lower + 1).clamp(max=n_atoms - 1)
    frac_upper = b - lower.to(b.dtype)
    out = th.zeros_like(probs)
    out.scatter_add_(-1, lower, probs * (1.0 - frac_upper))
    out.scatter_add_(-1, upper, probs * frac_upper)
    return out
