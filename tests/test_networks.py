"""Networks: shapes, random-shift augmentation, bias-free MLP."""

import numpy as np
import torch as th
from gymnasium import spaces
from torch import nn

from sb3_c2f.common.networks import C2FFeaturesExtractor, augment_observations, mlp, random_shift


def test_random_shift_is_an_integer_crop_of_the_padded_image():
    th.manual_seed(0)
    images = th.rand(16, 3, 20, 20)
    shifted = random_shift(images, pad=4)
    padded = th.nn.functional.pad(images, (4, 4, 4, 4), mode="replicate")
    for i in range(16):
        crops = [padded[i, :, dy : dy + 20, dx : dx + 20] for dy in range(9) for dx in range(9)]
        assert min((c - shifted[i]).abs().max().item() for c in crops) < 1e-5
    assert not th.allclose(shifted, images)  # some sample moved


def test_augment_only_touches_images():
    obs = {"cam": th.rand(2, 3, 12, 12), "state": th.rand(2, 4)}
    out = augment_observations(obs, ["cam"])
    assert out["state"] is obs["state"] and out["cam"].shape == (2, 3, 12, 12)


def test_mlp_is_bias_free_with_layer_norm():
    net = mlp(10, [32, 32])
    linears = [m for m in net if isinstance(m, nn.Linear)]
    assert all(m.bias is None for m in linears)
    assert sum(isinstance(m, nn.LayerNorm) for m in net) == 2


def test_features_extractor_box_image_and_dict():
    state = spaces.Box(-1, 1, shape=(5,), dtype=np.float32)
    assert C2FFeaturesExtractor(state, trunk_dim=8)(th.zeros(2, 5)).shape == (2, 8)
    image = spaces.Box(0, 255, shape=(3, 36, 36), dtype=np.uint8)
    ext = C2FFeaturesExtractor(image, trunk_dim=8, cnn_channels=(4, 4, 4, 4))
    assert ext(th.zeros(2, 3, 36, 36)).shape == (2, 8)
    both = spaces.Dict({"a": image, "b": image, "s": state})
    ext = C2FFeaturesExtractor(both, trunk_dim=8, cnn_channels=(4, 4, 4, 4))
    out = ext({"a": th.zeros(2, 3, 36, 36), "b": th.ones(2, 3, 36, 36), "s": th.zeros(2, 5)})
    assert out.shape == (2, 24) and ext.features_dim == 24
    assert len(ext.encoders) == 2  # one CNN per camera
