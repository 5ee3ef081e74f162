"""Exact checks of the C51 support and projection, and of the floored logsumexp."""

import math

import numpy as np
import pytest
import torch as th

from sb3_c2f.common.distributional import (
    LOGSUMEXP_FLOOR,
    check_support,
    clipped_mass,
    expectation,
    floored_logsumexp,
    make_support,
    project,
    returns_to_go,
)


def test_projection_conserves_mass():
    th.manual_seed(0)
    support = make_support(-1.0, 1.0, 51)
    probs = th.softmax(th.randn(100, 51), dim=-1)
    out = project(probs, support, th.randn(100) * 2, th.rand(100))
    assert th.allclose(out.sum(-1), th.ones(100), atol=1e-5)
    assert (out >= 0).all()


def test_projection_exact_on_grid():
    support = make_support(-1.0, 1.0, 5)  # atoms -1, -0.5, 0, 0.5, 1
    probs = th.eye(5)
    # r = 0.5, discount 1: atom i moves to atom i + 1 (the last one clips at 1).
    out = project(probs, support, th.full((5,), 0.5), th.ones(5))
    expected = th.tensor([[0, 1, 0, 0, 0], [0, 0, 1, 0, 0], [0, 0, 0, 1, 0], [0, 0, 0, 0, 1], [0, 0, 0, 0, 1.0]])
    assert th.equal(out, expected)
    # Terminal (discount 0): everything lands on r.
    out = project(th.softmax(th.randn(3, 5), -1), support, th.tensor([1.0, -0.5, 3.0]), th.zeros(3))
    assert th.allclose(out, th.tensor([[0, 0, 0, 0, 1.0], [0, 1.0, 0, 0, 0], [0, 0, 0, 0, 1.0]]))


def test_projection_splits_between_neighbours_and_keeps_mean():
    support = make_support(-1.0, 1.0, 5)
    out = project(th.tensor([[0, 0, 1.0, 0, 0]]), support, th.tensor([0.2]), th.ones(1))
    assert th.allclose(out, th.tensor([[0, 0, 0.6, 0.4, 0]]))
    assert th.allclose(expectation(out, support), th.tensor([0.2]))


def test_clipped_mass_is_the_probability_of_the_atoms_projection_clips():
    th.manual_seed(0)
    support = make_support(-1.0, 1.0, 5)  # atoms -1, -0.5, 0, 0.5, 1
    # r = 0.5, discount 1: only atom 1.0 leaves the support (to 1.5); atom 0.5 lands on the edge, not clipped.
    probs = th.tensor([[0.1, 0.2, 0.3, 0.15, 0.25], [0.0, 0.0, 0.0, 1.0, 0.0]])
    assert th.isclose(clipped_mass(probs, support, th.full((2,), 0.5), th.ones(2)), th.tensor(0.125))
    # Terminal rows: all of a row's mass is clipped, or none (r on the edge), whatever the distribution.
    out = clipped_mass(th.softmax(th.randn(2, 5), -1), support, th.tensor([3.0, -1.0]), th.zeros(2))
    assert th.isclose(out, th.tensor(0.5))
    # Float noise at the edge is not clipping: in float32 0.963 + 0.679 * 3 exceeds 3 by 2.4e-7.
    wide = make_support(-3.0, 3.0, 5)
    r, d = th.full((5,), 0.963), th.full((5,), 0.679)
    assert (r + d * wide).max() > 3
    assert clipped_mass(th.eye(5), wide, r, d) == 0
    # Nothing clipped <=> projecting then taking the mean keeps r + d * E[Z] (C51's projection is mean-preserving).
    probs, r, d = th.softmax(th.randn(64, 5), -1), th.rand(64) * 0.2 - 0.1, th.full((64,), 0.8)
    assert clipped_mass(probs, support, r, d) == 0
    kept = expectation(project(probs, support, r, d), support)
    assert th.allclose(kept, r + d * expectation(probs, support), atol=1e-4)  # up to project's on-grid snap


def _subnormal(x: th.Tensor) -> th.Tensor:
    """Mask of subnormal (denormal) entries: non-zero and smaller in magnitude than the smallest normal."""
    return (x != 0) & (x.abs() < th.finfo(x.dtype).tiny)


@pytest.mark.parametrize("dtype", [th.float32, th.float64])
def test_floored_logsumexp_is_logsumexp_without_subnormals(dtype):
    g = th.Generator().manual_seed(0)
    # Scores as ARSQ forms them at alpha = 0.001: a spread of 0.2 is a spread of 200 in u / alpha.
    x = (0.1 * th.randn(64, 3, 5, generator=g, dtype=dtype) / 0.001).requires_grad_(True)
    upstream = 1e-4 * th.randn(64, 3, generator=g, dtype=dtype)
    plain = th.logsumexp(x, dim=-1)
    floored = floored_logsumexp(x, dim=-1)
    assert th.equal(floored, plain)
    (grad_plain,) = th.autograd.grad(plain, x, upstream)
    (grad_floored,) = th.autograd.grad(floored, x, upstream)
    # The plain gradient holds subnormals at this spread (the mechanism of issue 15); the floored one
    # does not and differs from it only by entries smaller than exp(-LOGSUMEXP_FLOOR) times the upstream.
    if dtype == th.float32:
        assert _subnormal(grad_plain).any()
    assert not _subnormal(grad_floored).any()
    bound = math.exp(-LOGSUMEXP_FLOOR) * upstream.abs().max()
    assert (grad_floored - grad_plain).abs().max() <= bound
    # Floored entries get exactly no gradient; the others the softmax weight.
    far = x.detach() < x.detach().amax(-1, keepdim=True) - LOGSUMEXP_FLOOR
    assert far.any() and th.all(grad_floored[far] == 0)
    keepdim = floored_logsumexp(x, dim=-1, keepdim=True)
    assert keepdim.shape == (64, 3, 1) and th.equal(keepdim.squeeze(-1), plain)


def _loop_returns(rewards, gamma):
    out, acc = [], 0.0
    for r in reversed(rewards):
        acc = r + gamma * acc
        out.append(acc)
    return out[::-1]


@pytest.mark.parametrize("length", [1, 7, 256, 257, 600])
def test_returns_to_go_equal_the_backward_recursion(length):
    rewards = np.random.default_rng(length).normal(size=length)
    np.testing.assert_allclose(returns_to_go(rewards, 0.99), _loop_returns(rewards, 0.99), rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(returns_to_go(rewards, 0.0), rewards)


def _episode(rewards):
    return {"rewards": np.asarray(rewards, dtype=np.float32)}


def test_check_support_accepts_covered_returns_warns_near_and_refuses_far(recwarn):
    check_support([_episode([0.0, 0.0, 1.0])], 0.99, -2.0, 2.0)  # a sparse success: G = 0.98, 0.99, 1
    assert not recwarn.list
    with pytest.warns(UserWarning, match=r"33.3% of their steps"):
        check_support([_episode([0.0, 0.0, -3.0])], 0.5, -2.0, 2.0)  # G = -0.75, -1.5, -3: one step clipped
    dense = [_episode(np.full(140, 10.0))]  # Meta-World's dense reward at its top for a whole episode
    with pytest.raises(ValueError, match=r"\[-2, 2\] does not cover .* \[10, 755.1\].*v_max=756"):
        check_support(dense, 0.99, -2.0, 2.0)
    check_support(dense, 0.99, 0.0, 1000.0)
