"""Networks shared by CQN and ARSQ: MLPs, the per-camera CNN, feature trunks and image augmentation.

Reference: Seo et al., "Continuous Control with Coarse-to-fine Reinforcement Learning"
(CQN, 2024), appendix B; Yarats et al., "Mastering Visual Continuous Control" (DrQ-v2,
2021) for the random-shift augmentation.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.preprocessing import is_image_space
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn
from torch.nn import functional as F

from sb3_c2f.common.utils import check_choice


def mlp(
    input_dim: int,
    hidden: Sequence[int],
    activation: type[nn.Module] = nn.SiLU,
    layer_norm: bool = True,
    bias: bool = False,
) -> nn.Sequential:
    """``(Linear -> LayerNorm -> activation) * len(hidden)``; the linears are bias-free by default
    because the LayerNorm that follows has its own shift (CQN's critic trunk)."""
    layers: list[nn.Module] = []
    last = input_dim
    for width in hidden:
        layers.append(nn.Linear(last, width, bias=bias or not layer_norm))
        if layer_norm:
            layers.append(nn.LayerNorm(width))
        layers.append(activation())
        last = width
    return nn.Sequential(*layers)


class Trunks(nn.Module):
    """Feature trunks of one network: ``Linear -> LayerNorm -> Tanh`` per part, concatenated.

    Each network (every CQN critic stream, every ARSQ value and advantage network, and each of
    their target copies) owns its trunks, as in the authors' code; only the camera encoder is shared.
    A part is one camera's encoder output or the flattened low-dimensional state
    (:attr:`C2FFeaturesExtractor.part_dims`). ``trunk_dim=None`` passes the features through
    unchanged (ARSQ's dense-state setting, appendix B.3).

    Why the linear has a bias (``bias=True``, as in DrQ-v2's trunk; the authors' CQN and ARSQ code
    leave it out): without one, ``LayerNorm(W x)`` is the same for ``x`` and ``c * x`` for every
    ``c > 0``, so the trunk keeps only the direction of each part and drops its norm. On a small
    state that is a lost degree of freedom: CQN could not tell a target ``t`` from ``t / 2`` and fell
    from 0.98 to 0.09 success on ``C2F/Precision-v0`` (issue 27, ``docs/faithful.md``). The bias starts
    as PyTorch's default ``U(-1/sqrt(d), 1/sqrt(d))`` for a part of width ``d``, not at zero
    (:meth:`reset_biases`; a zero bias would start the trunk scale-invariant, and the precision task
    then reached 0.80 instead of 0.93 after 1,000 updates).

    :param part_dims: widths of the parts of the features, in order
    :param trunk_dim: output width per part (CQN: 64), or None for no trunk
    :param bias: a bias in each trunk's linear layer (False: the authors' scale-invariant trunk)
    """

    def __init__(self, part_dims: Sequence[int], trunk_dim: int | None = 64, bias: bool = True) -> None:
        super().__init__()
        self.part_dims = [int(d) for d in part_dims]
        self.trunk_dim = trunk_dim
        self.layers = nn.ModuleList(
            []
            if trunk_dim is None
            else [
                nn.Sequential(nn.Linear(d, trunk_dim, bias=bias), nn.LayerNorm(trunk_dim), nn.Tanh())
                for d in self.part_dims
            ]
        )
        self.output_dim = sum(self.part_dims) if trunk_dim is None else trunk_dim * len(self.part_dims)
        self.reset_biases()

    def reset_biases(self) -> None:
        """Draw the linear layers' biases from ``U(-1/sqrt(d), 1/sqrt(d))`` (PyTorch's default for a
        ``Linear`` of fan-in ``d``). Call it again after an init hook that zeroes biases
        (:func:`orthogonal_init` does)."""
        for layer in self.layers:
            assert isinstance(layer, nn.Sequential)
            linear = layer[0]
            assert isinstance(linear, nn.Linear)
            if linear.bias is not None:
                bound = 1.0 / math.sqrt(linear.in_features)
                nn.init.uniform_(linear.bias, -bound, bound)

    def forward(self, features: th.Tensor) -> th.Tensor:
        if self.trunk_dim is None:
            return features
        if len(self.layers) == 1:
            return self.layers[0](features)
        parts = th.split(features, self.part_dims, dim=-1)
        return th.cat([layer(part) for layer, part in zip(self.layers, parts, strict=True)], dim=-1)


class ChannelLayerNorm(nn.LayerNorm):
    """Layer norm over the channels at each pixel of ``[N, C, H, W]``, affine per channel.

    The authors' camera encoder normalises this way (not over C, H and W). It runs as one fused
    ``layer_norm`` on the channels-last view: the encoder keeps its activations in
    ``channels_last`` memory format, where that view is contiguous and costs no copy.
    """

    def forward(self, x: th.Tensor) -> th.Tensor:
        out = F.layer_norm(x.permute(0, 2, 3, 1), self.normalized_shape, self.weight, self.bias, self.eps)
        return out.permute(0, 3, 1, 2)


#: Normalisations of :class:`CameraEncoder`: ``"channel"`` (the authors') or ``"group"`` (one group,
#: i.e. over C, H and W: this project's first version).
ENCODER_NORMS = ("channel", "group")


class CameraEncoder(nn.Module):
    """Per-camera CNN: four 4x4 stride-2 convolutions (32/64/128/256 channels), each followed by a
    normalisation and SiLU, orthogonal initialisation (CQN's encoder).

    Images arrive in ``[0, 1]`` (SB3 divides by 255) and are centred to ``[-0.5, 0.5]`` first.

    :param in_channels: channels of one (possibly frame-stacked) camera image, channel first
    :param image_hw: image height and width, used to size the output
    :param channels: output channels of the four convolutions
    :param norm: ``"channel"`` (authors': per pixel over channels) or ``"group"`` (over C, H, W)
    :param center: subtract 0.5 from the input (authors'); False keeps ``[0, 1]``
    """

    def __init__(
        self,
        in_channels: int,
        image_hw: tuple[int, int],
        channels: Sequence[int] = (32, 64, 128, 256),
        norm: str = "channel",
        center: bool = True,
    ) -> None:
        super().__init__()
        check_choice("norm", norm, ENCODER_NORMS)
        self.center = center
        self.channels_last = norm == "channel"
        layers: list[nn.Module] = []
        last = in_channels
        for c in channels:
            normalization = ChannelLayerNorm(c) if norm == "channel" else nn.GroupNorm(1, c)
            layers += [nn.Conv2d(last, c, kernel_size=4, stride=2, padding=1), normalization, nn.SiLU()]
            last = c
        self.net = nn.Sequential(*layers)
        self.apply(orthogonal_init)
        if self.channels_last:
            self.net.to(memory_format=th.channels_last)  # type: ignore[call-overload]
        with th.no_grad():
            self.output_dim = int(self.forward(th.zeros(1, in_channels, *image_hw)).shape[1])

    def forward(self, x: th.Tensor) -> th.Tensor:
        if self.center:
            x = x - 0.5
        if self.channels_last:
            x = x.contiguous(memory_format=th.channels_last)
        return self.net(x).flatten(1)


class C2FFeaturesExtractor(BaseFeaturesExtractor):
    """The shared, online part of the coarse-to-fine networks: one :class:`CameraEncoder` per image.

    Box and Dict observation spaces. The output concatenates each camera's flattened encoder output
    and the flattened low-dimensional inputs (all non-image keys, concatenated), in that order;
    :attr:`part_dims` gives the width of each part, so that every network can apply its own
    :class:`Trunks`. Images arrive as SB3 preprocesses them: channel first, scaled to ``[0, 1]``.

    :param observation_space: Box (state or image) or Dict space
    :param cnn_channels: channels of the camera encoder
    :param norm: encoder normalisation, see :class:`CameraEncoder`
    :param center_images: centre images to ``[-0.5, 0.5]`` (authors') before the encoder
    """

    def __init__(
        self,
        observation_space: spaces.Space,
        cnn_channels: Sequence[int] = (32, 64, 128, 256),
        norm: str = "channel",
        center_images: bool = True,
    ) -> None:
        subspaces = (
            dict(observation_space.spaces) if isinstance(observation_space, spaces.Dict) else {"": observation_space}
        )
        image_keys = [k for k, s in subspaces.items() if is_image_space(s, check_channels=False)]
        state_keys = [k for k in subspaces if k not in image_keys]
        encoders = {}
        for key in image_keys:
            shape = subspaces[key].shape
            if shape is None or len(shape) != 3:
                raise ValueError(f"Image observation {key!r} must be 3-D (C, H, W), got shape {shape}")
            encoder = CameraEncoder(shape[0], (shape[1], shape[2]), cnn_channels, norm, center_images)
            encoders[_module_key(key)] = encoder
        state_dim = sum(int(np.prod(subspaces[k].shape or ())) for k in state_keys)
        part_dims = [enc.output_dim for enc in encoders.values()] + ([state_dim] if state_keys else [])
        super().__init__(observation_space, features_dim=sum(part_dims))
        self.image_keys = image_keys
        self.state_keys = state_keys
        self.encoders = nn.ModuleDict(encoders)
        #: Width of each part of the features, in order (the cameras' encodings, then the state).
        self.part_dims = part_dims

    def forward(self, observations: th.Tensor | dict[str, th.Tensor]) -> th.Tensor:
        obs = observations if isinstance(observations, dict) else {"": observations}
        parts = [self.encoders[_module_key(k)](obs[k]) for k in self.image_keys]
        if self.state_keys:
            parts.append(th.cat([obs[k].flatten(1).float() for k in self.state_keys], dim=1))
        return parts[0] if len(parts) == 1 else th.cat(parts, dim=1)


def part_dims_of(extractor: BaseFeaturesExtractor) -> list[int]:
    """Part widths of a features extractor: :attr:`C2FFeaturesExtractor.part_dims`, or one part
    for any other SB3 extractor (e.g. ``FlattenExtractor``)."""
    return list(getattr(extractor, "part_dims", [extractor.features_dim]))


def _module_key(key: str) -> str:
    # ModuleDict keys cannot be empty or contain dots.
    return "obs_" + key.replace(".", "_")


def random_shift(images: th.Tensor, pad: int = 4) -> th.Tensor:
    """Random-shift augmentation (DrQ-v2): replicate-pad by ``pad`` pixels and crop back at a
    random integer offset, independently per sample.

    DrQ-v2 writes this as a bilinear ``grid_sample`` whose sampling points fall on pixel centres;
    here it is the exact integer crop that computes: one ``gather`` at clamped pixel coordinates
    (clamping is the replicate padding). It keeps the input's dtype, so uint8 images are cropped
    before SB3 turns them into floats. The offsets are drawn as in the ``grid_sample`` form (one
    ``randint`` of shape ``[N, 1, 1, 2]``, x then y), so a seed gives the same shifts in both.

    :param images: ``[N, C, H, W]`` images, any dtype
    :param pad: largest shift in pixels
    """
    n, c, h, w = images.shape
    shift = th.randint(0, 2 * pad + 1, (n, 1, 1, 2), device=images.device).view(n, 2) - pad
    rows = (th.arange(h, device=images.device) + shift[:, 1:]).clamp_(0, h - 1)  # [N, H]
    cols = (th.arange(w, device=images.device) + shift[:, :1]).clamp_(0, w - 1)  # [N, W]
    pixel = (rows.unsqueeze(2) * w + cols.unsqueeze(1)).view(n, 1, h * w)  # flat source pixel of each output pixel
    return images.reshape(n, c, h * w).gather(2, pixel.expand(n, c, h * w)).view(n, c, h, w)


def image_keys(space: spaces.Space) -> list[str]:
    """Keys of a (Dict) observation space that hold images, ``[""]`` for a Box image space, ``[]`` for state:
    the parts :func:`augment_observations` shifts."""
    if isinstance(space, spaces.Dict):
        return [k for k, s in space.spaces.items() if is_image_space(s, check_channels=False)]
    return [""] if is_image_space(space, check_channels=False) else []


def augment_observations(observations: th.Tensor | dict[str, th.Tensor], image_keys: Sequence[str], pad: int = 4):
    """Apply :func:`random_shift` to the image parts of a (dict) observation batch."""
    if not image_keys:
        return observations
    if isinstance(observations, dict):
        return {k: random_shift(v, pad) if k in image_keys else v for k, v in observations.items()}
    return random_shift(observations, pad)


def orthogonal_init(module: nn.Module) -> None:
    """Orthogonal weights and zero biases for linear and conv layers (``module.apply`` hook)."""
    if isinstance(module, nn.Linear | nn.Conv2d):
        nn.init.orthogonal_(module.weight.data)
        if module.bias is not None:
            module.bias.data.fill_(0.0)
