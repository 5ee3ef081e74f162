"""Exact checks of the coarse-to-fine action coding."""

import pytest
import torch as th

from sb3_c2f.common.c2f import CoarseToFine, pick_bins, refine


def sequential_encode(actions: th.Tensor, levels: int, bins: int) -> th.Tensor:
    """The rule as written in the paper, one level at a time."""
    low = th.full_like(actions, -1.0, dtype=th.float64)
    high = th.full_like(actions, 1.0, dtype=th.float64)
    out = []
    for _ in range(levels):
        w = (high - low) / bins
        idx = th.clamp(th.floor((actions.double() - low) / w), 0, bins - 1)
        out.append(idx.long())
        low = low + w * idx
        high = low + w
    return th.stack(out, dim=-2)


@pytest.mark.parametrize("levels,bins,dim", [(1, 5, 3), (3, 5, 4), (2, 7, 2), (4, 3, 1)])
def test_encode_matches_sequential_rule(levels, bins, dim):
    th.manual_seed(0)
    c2f = CoarseToFine(levels, bins, dim)
    actions = th.rand(257, dim) * 2 - 1
    actions[0] = -1.0
    actions[1] = 1.0
    assert th.equal(c2f.encode(actions), sequential_encode(actions, levels, bins))


@pytest.mark.parametrize("levels,bins", [(1, 5), (3, 5), (2, 7)])
def test_round_trip_within_half_finest_bin(levels, bins):
    c2f = CoarseToFine(levels, bins, 3)
    actions = th.linspace(-1, 1, 999).view(-1, 1).repeat(1, 3)
    decoded = c2f.decode(c2f.encode(actions))
    assert (decoded - actions).abs().max() <= c2f.finest_width / 2 + 1e-6
    # Centroids are fixed points.
    assert th.allclose(c2f.quantize(decoded), decoded)


def test_encode_batched_shapes_and_decode_values():
    c2f = CoarseToFine(3, 5, 2)
    idx = c2f.encode(th.zeros(4, 6, 2))
    assert idx.shape == (4, 6, 3, 2)
    # 0 lies in the middle bin at every level.
    assert (idx == 2).all()
    assert th.allclose(c2f.decode(idx), th.zeros(4, 6, 2), atol=1e-6)
    # Highest cell: centroid 1 - w_L / 2.
    top = th.full((1, 3, 2), 4)
    assert th.allclose(c2f.decode(top), th.full((1, 2), 1 - c2f.finest_width / 2))


def test_level_inputs_are_previous_centroids():
    c2f = CoarseToFine(3, 5, 1)
    idx = th.tensor([[[4], [0], [2]]])  # [1, L, D]
    inputs = c2f.level_inputs(idx)[0, :, 0]
    # Level 0 sees the centroid of [-1, 1]; level 1 that of [0.6, 1]; level 2 that of [0.6, 0.68].
    assert th.allclose(inputs, th.tensor([0.0, 0.8, 0.64]))


def test_position_inputs_levels_outer_and_dims_outer():
    c2f = CoarseToFine(2, 5, 2)
    idx = th.tensor([[[4, 0], [0, 4]]])  # level 0: dim0 bin 4, dim1 bin 0; level 1: dim0 bin 0, dim1 bin 4
    cents = c2f.centroids_after(idx)[0]  # [L + 1, D]
    lv, dm = c2f.position_order(dims_outer=False)
    assert lv.tolist() == [0, 0, 1, 1] and dm.tolist() == [0, 1, 0, 1]
    inputs = c2f.position_inputs(idx, c2f.refined_levels(False))[0]
    expected = th.stack(
        [
            th.stack([cents[0, 0], cents[0, 1]]),  # (l0, d0): nothing chosen
            th.stack([cents[1, 0], cents[0, 1]]),  # (l0, d1): dim 0 refined once
            th.stack([cents[1, 0], cents[1, 1]]),  # (l1, d0)
            th.stack([cents[2, 0], cents[1, 1]]),  # (l1, d1)
        ]
    )
    assert th.allclose(inputs, expected)
    lv, dm = c2f.position_order(dims_outer=True)
    assert lv.tolist() == [0, 1, 0, 1] and dm.tolist() == [0, 0, 1, 1]
    inputs = c2f.position_inputs(idx, c2f.refined_levels(True))[0]
    expected = th.stack(
        [
            th.stack([cents[0, 0], cents[0, 1]]),
            th.stack([cents[1, 0], cents[0, 1]]),
            th.stack([cents[2, 0], cents[0, 1]]),
            th.stack([cents[2, 0], cents[1, 1]]),
        ]
    )
    assert th.allclose(inputs, expected)


def test_refine_matches_encode():
    c2f = CoarseToFine(3, 5, 2)
    actions = th.rand(64, 2) * 2 - 1
    idx = c2f.encode(actions)
    low, width = th.full((64, 2), -1.0), th.full((64, 2), 2.0)
    for level in range(3):
        low, width = refine(low, width, idx[:, level], 5)
    assert th.allclose(low + width / 2, c2f.decode(idx), atol=1e-6)


def test_pick_bins_greedy_and_random_tie_break():
    scores = th.tensor([[0.0, 1.0, 0.5], [2.0, 0.0, 0.0]])
    assert pick_bins(scores).tolist() == [1, 0]
    ties = th.zeros(4000, 5)
    for random_if_flat in (True, False):  # exact ties: uniform in both modes, not always bin 0
        counts = th.bincount(pick_bins(ties, random_if_flat), minlength=5).float() / 4000
        assert (counts > 0.15).all(), counts
    # Authors' rule: a near tie of two bins is random only when ALL bins are within the tolerance.
    near = th.tensor([[1.0, 1.0 - 1e-6, 0.0]]).repeat(2000, 1)
    assert set(pick_bins(near).tolist()) == {0}
    flat = th.tensor([[1.0, 1.0 - 1e-6, 1.0 - 5e-5]]).repeat(2000, 1)
    assert set(pick_bins(flat).tolist()) == {0, 1, 2}
    assert set(pick_bins(flat, random_if_flat=False).tolist()) == {0}
