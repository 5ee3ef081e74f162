"""Networks: shapes, random-shift augmentation, bias-free MLP, the authors' encoder and trunks."""

import itertools

import numpy as np
import pytest
import torch as th
from conftest import grid_sample_shift
from gymnasium import spaces
from torch import nn

from sb3_c2f.common.networks import (
    C2FFeaturesExtractor,
    CameraEncoder,
    ChannelLayerNorm,
    Trunks,
    augment_observations,
    mlp,
    random_shift,
)


def test_random_shift_is_an_integer_crop_of_the_padded_image():
    th.manual_seed(0)
    images = th.rand(16, 3, 20, 20)
    shifted = random_shift(images, pad=4)
    padded = th.nn.functional.pad(images, (4, 4, 4, 4), mode="replicate")
    for i in range(16):
        crops = [padded[i, :, dy : dy + 20, dx : dx + 20] for dy in range(9) for dx in range(9)]
        assert min((c - shifted[i]).abs().max().item() for c in crops) == 0.0  # exact
    assert not th.allclose(shifted, images)  # some sample moved


def test_random_shift_equals_drq_grid_sample_and_keeps_uint8():
    images = th.randint(0, 256, (32, 9, 21, 17), dtype=th.uint8)  # frame-stacked, not square
    th.manual_seed(3)
    shifted = random_shift(images, pad=4)
    th.manual_seed(3)  # the same offsets
    reference = grid_sample_shift(images, pad=4)
    assert shifted.dtype == th.uint8 and shifted.shape == images.shape
    assert th.allclose(shifted.float(), reference, atol=1e-3)


def test_augment_only_touches_images():
    obs = {"cam": th.rand(2, 3, 12, 12), "state": th.rand(2, 4)}
    out = augment_observations(obs, ["cam"])
    assert out["state"] is obs["state"] and out["cam"].shape == (2, 3, 12, 12)


def test_mlp_is_bias_free_with_layer_norm():
    net = mlp(10, [32, 32])
    linears = [m for m in net if isinstance(m, nn.Linear)]
    assert all(m.bias is None for m in linears)
    assert sum(isinstance(m, nn.LayerNorm) for m in net) == 2


def test_features_extractor_is_the_encoder_and_trunks_belong_to_the_networks():
    state = spaces.Box(-1, 1, shape=(5,), dtype=np.float32)
    ext = C2FFeaturesExtractor(state)
    assert ext(th.ones(2, 5)).shape == (2, 5) and ext.part_dims == [5]  # the state itself
    image = spaces.Box(0, 255, shape=(3, 36, 36), dtype=np.uint8)
    ext = C2FFeaturesExtractor(image, cnn_channels=(4, 4, 4, 4))
    assert ext(th.zeros(2, 3, 36, 36)).shape == (2, 4 * 2 * 2)  # 36 -> 18 -> 9 -> 4 -> 2
    both = spaces.Dict({"a": image, "b": image, "s": state})
    ext = C2FFeaturesExtractor(both, cnn_channels=(4, 4, 4, 4))
    out = ext({"a": th.zeros(2, 3, 36, 36), "b": th.ones(2, 3, 36, 36), "s": th.zeros(2, 5)})
    assert out.shape == (2, 16 + 16 + 5) and ext.part_dims == [16, 16, 5]
    assert len(ext.encoders) == 2  # one CNN per camera
    trunks = Trunks(ext.part_dims, 8)
    assert trunks(out).shape == (2, 24) and trunks.output_dim == 24
    assert all(layer[0].bias is not None for layer in trunks.layers)  # Linear -> LayerNorm -> Tanh
    assert all(layer[0].bias is None for layer in Trunks(ext.part_dims, 8, bias=False).layers)  # the authors'
    assert Trunks(ext.part_dims, None)(out) is out


@pytest.mark.parametrize("ensemble", [False, True])
def test_trunks_without_bias_lose_the_norm_of_their_input_and_with_bias_keep_it(ensemble):
    """Issue 27: ``LayerNorm(W x)`` equals ``LayerNorm(W c x)`` for ``c > 0`` (only the LayerNorm's eps
    tells them apart), so a bias-free trunk cannot tell a target from half of it."""
    from sb3_c2f.arsq.policies import EnsembleTrunks

    th.manual_seed(0)
    x = th.rand(64, 3) * 1.6 - 0.8
    for bias, blind in ((False, True), (True, False)):
        trunk = EnsembleTrunks(2, [3], 64, bias=bias) if ensemble else Trunks([3], 64, bias=bias)
        with th.no_grad():
            for p in trunk.parameters():
                p.normal_()  # a trained trunk: non-zero biases (they start at zero)
        gap = (trunk(x) - trunk(0.5 * x)).abs().max().item()
        assert (gap < 0.05) == blind, (bias, gap)


def test_channel_layer_norm_normalises_each_pixel_over_channels():
    th.manual_seed(0)
    norm = ChannelLayerNorm(6)
    with th.no_grad():
        norm.weight.normal_()
        norm.bias.normal_()
    x = th.randn(3, 6, 5, 7)
    expected = th.empty_like(x)
    for n, h, w in itertools.product(range(3), range(5), range(7)):
        v = x[n, :, h, w]
        expected[n, :, h, w] = (v - v.mean()) / th.sqrt(v.var(unbiased=False) + norm.eps) * norm.weight + norm.bias
    th.testing.assert_close(norm(x), expected)
    th.testing.assert_close(norm(x.contiguous(memory_format=th.channels_last)), expected)


def test_camera_encoder_centres_images_and_uses_orthogonal_init():
    enc = CameraEncoder(3, (36, 36), channels=(8, 8, 8, 8))
    conv = enc.net[0]
    w = conv.weight.detach().flatten(1)  # [8, 48]: orthogonal rows
    th.testing.assert_close(w @ w.t(), th.eye(8), atol=1e-5, rtol=0)
    assert isinstance(enc.net[1], ChannelLayerNorm)
    x = th.rand(2, 3, 36, 36)  # SB3 gives [0, 1]; the authors' encoder sees [-0.5, 0.5]
    th.testing.assert_close(enc(x), enc.net(x - 0.5).flatten(1))
    legacy = CameraEncoder(3, (36, 36), channels=(8, 8, 8, 8), norm="group", center=False)
    assert isinstance(legacy.net[1], th.nn.GroupNorm) and legacy.output_dim == enc.output_dim
    with pytest.raises(ValueError, match="norm"):
        CameraEncoder(3, (36, 36), norm="batch")
