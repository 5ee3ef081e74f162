"""Categorical (C51) value distributions and softmax numerics.

Reference: Bellemare et al., "A Distributional Perspective on Reinforcement Learning"
(2017), algorithm 1; used by CQN (Seo et al., 2024) for its critic. :func:`floored_logsumexp`
serves ARSQ's soft advantages (Liu et al., 2025, eq. 16).
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import torch as th

#: How far below a row's maximum :func:`floored_logsumexp` raises its inputs. ``exp(-50) = 2e-22`` is
#: far below the rounding of a sum that holds ``exp(0) = 1`` (fp32 and fp64 alike), while the
#: probabilities and gradients it forms stay clear of the subnormal range (below 1.2e-38 in fp32).
LOGSUMEXP_FLOOR = 50.0
_RTG_BLOCK = 256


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


def clipped_mass(probs: th.Tensor, support: th.Tensor, rewards: th.Tensor, discounts: th.Tensor) -> th.Tensor:
    """Mean share of the targets' mass that :func:`project` clips: the atoms whose ``r + discount * z`` lies outside
    ``[v_min, v_max]`` (by more than float noise), weighted by their probability.

    The online counterpart of :func:`check_support`, which sees only the demonstrations: logged by CQN as
    ``train/target_clipped``; well above 0, the support is too small for the rewards the agent collects.

    :param probs: next-state distributions ``[N, atoms]``
    :param support: ``[atoms]``
    :param rewards: ``[N]``
    :param discounts: ``[N]``
    :return: a scalar in ``[0, 1]``
    """
    tol = 1e-4 * (support[-1] - support[0]) / (support.shape[0] - 1)  # project's on-grid snap, in value units
    tz = rewards.unsqueeze(-1) + discounts.unsqueeze(-1) * support
    outside = (tz < support[0] - tol) | (tz > support[-1] + tol)
    return (probs * outside).sum(-1).mean()


def returns_to_go(rewards: np.ndarray, gamma: float) -> np.ndarray:
    """Discounted returns ``G_t = sum_{k >= t} gamma^(k - t) r_k`` of one episode (float64, vectorised in blocks).

    For an episode cut by a time limit ``G_t`` lacks the bootstrapped tail, so it is a lower bound of the value
    for non-negative rewards: enough to show that a support is too small, never that it is large enough.
    """
    r = np.asarray(rewards, dtype=np.float64).reshape(-1)
    if gamma == 0:
        return r.copy()
    out = np.empty_like(r)
    tail = 0.0  # G at the start of the block after the current one
    # G_t = sum_{k >= t} gamma^k r_k / gamma^t within a block; blocks of 256 keep gamma^k clear of underflow
    for end in range(len(r), 0, -_RTG_BLOCK):
        start = max(end - _RTG_BLOCK, 0)
        powers = gamma ** np.arange(end - start, dtype=np.float64)
        block = np.cumsum((r[start:end] * powers)[::-1])[::-1] / powers
        out[start:end] = block + tail * gamma ** (end - start - np.arange(end - start))
        tail = out[start]
    return out


def support_coverage(
    episodes: Sequence[Mapping[str, Any]], gamma: float, v_min: float, v_max: float
) -> tuple[float, float, float]:
    """The lowest and highest discounted return-to-go of the episodes' steps, and the share of steps whose return
    lies outside ``[v_min, v_max]`` (the targets :func:`project` clips)."""
    g = np.concatenate([returns_to_go(ep["rewards"], gamma) for ep in episodes])
    return float(g.min()), float(g.max()), float(np.mean((g < v_min) | (g > v_max)))


def check_support(
    episodes: Sequence[Mapping[str, Any]], gamma: float, v_min: float, v_max: float, what: str = "The C51 support"
) -> None:
    """Refuse a C51 support that the episodes' discounted returns lie far outside of.

    :func:`project` clips every target to ``[v_min, v_max]``: returns beyond it are learnt as the edge atom, so a
    support sized for sparse rewards (``[-2, 2]``) under a dense reward (Meta-World's 0-10 per step) gives a critic
    that cannot rank actions, and no error. A return more than the support's width outside it raises; one outside
    by less warns, with the share of steps it concerns (the authors' D4RL support ``[0, 4000]`` clips the negative
    returns of a HalfCheetah running backwards: 54% of the steps of this project's ``medium-replay``, see
    ``benchmarks/results/locomotion_datasets.md``).

    :param episodes: Minari-layout episodes (``rewards`` are read)
    :param gamma: the discount of the returns
    :raises ValueError: naming the returns' range, the support and the fix (``v_min``/``v_max``)
    """
    if not episodes:
        return
    low, high, outside = support_coverage(episodes, gamma, v_min, v_max)
    width = v_max - v_min
    message = (
        f"{what} [{v_min:g}, {v_max:g}] does not cover the demonstrations' discounted returns (gamma={gamma:g}), "
        f"which range over [{low:.4g}, {high:.4g}]"
    )
    if low < v_min - width or high > v_max + width:
        raise ValueError(
            f"{message}: the critic would learn clipped targets. Set v_min/v_max to cover the returns (e.g. "
            f"v_min={min(v_min, np.floor(low)):g}, v_max={max(v_max, np.ceil(high)):g}; with dense rewards the "
            f"value can reach max reward / (1 - gamma))"
        )
    if outside > 0:  # stacklevel: the caller of CQN's add_demonstrations (through _check_demonstrations)
        warnings.warn(f"{message}: {outside:.1%} of their steps get clipped targets", stacklevel=4)
