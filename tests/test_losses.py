"""BC losses at known values."""

import torch as th

from sb3_c2f.common.losses import fosd_loss, logsumexp_margin_loss, margin_loss


def test_margin_loss_known_values():
    values = th.tensor([[1.0, 0.995, 0.5, 1.2]])
    demo = th.tensor([0])
    out = margin_loss(values, demo, margin=0.01)
    # bin 1: 0.01 - 0.005; bin 2: 0.01 - 0.5 < 0 -> 0; bin 3: 0.01 + 0.2.
    assert th.allclose(out, th.tensor([[0.0, 0.005, 0.0, 0.21]]), atol=1e-6)


def test_fosd_loss_known_values():
    # Demo bin puts all mass on the top atom: it dominates, loss 0 for every other bin.
    probs = th.tensor([[[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]])
    assert th.equal(fosd_loss(probs, th.tensor([0])), th.zeros(1, 3))
    # Demo on the bottom atom: CDF_demo = [1, 1, 1]; bin 0 CDF = [0, 0, 1] -> 2; bin 2 CDF = [0, 1, 1] -> 1.
    probs = th.tensor([[[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]])
    assert th.allclose(fosd_loss(probs, th.tensor([1])), th.tensor([[2.0, 0.0, 1.0]]))


def test_logsumexp_margin_loss_known_values():
    values = th.tensor([[0.0, th.log(th.tensor(2.0)).item(), th.log(th.tensor(3.0)).item()]])
    out = logsumexp_margin_loss(values, th.tensor([0]), floor=-1.0)
    assert th.allclose(out, th.log(th.tensor([5.0])))  # log(2 + 3) - 0
    out = logsumexp_margin_loss(th.tensor([[10.0, 0.0, 0.0]]), th.tensor([0]), floor=-1.0)
    assert th.allclose(out, th.tensor([-1.0]))  # clamped at C_m
