"""Exact checks of the C51 support and projection."""

import torch as th

from sb3_c2f.common.distributional import expectation, make_support, project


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
    expected = th.tensor([
        [0, 1, 0, 0, 0], [0, 0, 1, 0, 0], [0, 0, 0, 1, 0], [0, 0, 0, 0, 1], [0, 0, 0, 0, 1.0]
    ])
    assert th.equal(out, expected)
    # Terminal (discount 0): everything lands on r.
    out = project(th.softmax(th.randn(3, 5), -1), support, th.tensor([1.0, -0.5, 3.0]), th.zeros(3))
    assert th.allclose(out, th.tensor([[0, 0, 0, 0, 1.0], [0, 1.0, 0, 0, 0], [0, 0, 0, 0, 1.0]]))


def test_projection_splits_between_neighbours_and_keeps_mean():
    support = make_support(-1.0, 1.0, 5)
    out = project(th.tensor([[0, 0, 1.0, 0, 0]]), support, th.tensor([0.2]), th.ones(1))
    assert th.allclose(out, th.tensor([[0, 0, 0.6, 0.4, 0]]))
    assert th.allclose(expectation(out, support), th.tensor([0.2]))
