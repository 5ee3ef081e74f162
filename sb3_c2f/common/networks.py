"""Networks shared by CQN and ARSQ: MLPs, the per-camera CNN, feature trunks and image augmentation.

Reference: Seo et al., "Continuous Control with Coarse-to-fine Reinforcement Learning"
(CQN, 2024), appendix B; Yarats et al., "Mastering Visual Continuous Control" (DrQ-v2,
2021) for the random-shift augmentation.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch as th
from gymnasium import spaces
from stable_baselines3.common.preprocessing import is_image_space
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn
from torch.nn import functional as F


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


def trunk(input_dim: int, output_dim: int = 64) -> nn.Sequential:
    """Feature trunk ``Linear -> LayerNorm -> Tanh`` (bounded features for the critic)."""
    return nn.Sequential(nn.Linear(input_dim, output_dim), nn.LayerNorm(output_dim), nn.Tanh())


class CameraEncoder(nn.Module):
    """Per-camera CNN: four stride-2 convolutions (32/64/128/256 channels), each followed by a
    layer norm over (C, H, W) and SiLU.

    :param in_channels: channels of one (possibly frame-stacked) camera image, channel first
    :param image_hw: image height and width, used to size the output
    :param channels: output channels of the four convolutions
    """

    def __init__(self, in_channels: int, image_hw: tuple[int, int], channels: Sequence[int] = (32, 64, 128, 256)):
        super().__init__()
        layers: list[nn.Module] = []
        last = in_channels
        for c in channels:
            # GroupNorm with one group is a layer norm over (C, H, W) that does not fix H and W.
            layers += [nn.Conv2d(last, c, kernel_size=4, stride=2, padding=1), nn.GroupNorm(1, c), nn.SiLU()]
            last = c
        layers.append(nn.Flatten())
        self.net = nn.Sequential(*layers)
        with th.no_grad():
            self.output_dim = int(self.net(th.zeros(1, in_channels, *image_hw)).shape[1])

    def forward(self, x: th.Tensor) -> th.Tensor:
        return self.net(x)


class C2FFeaturesExtractor(BaseFeaturesExtractor):
    """Features for coarse-to-fine critics, for Box and Dict observation spaces.

    Each image (a Box image space, or each image key of a Dict) goes through its own
    :class:`CameraEncoder` and a :func:`trunk`; all low-dimensional inputs are flattened,
    concatenated and go through one trunk; the results are concatenated.
    Images arrive as SB3 preprocesses them: channel first, scaled to ``[0, 1]``.

    :param observation_space: Box (state or image) or Dict space
    :param trunk_dim: output width of each trunk
    :param cnn_channels: channels of the camera encoder
    """

    def __init__(
        self,
        observation_space: spaces.Space,
        trunk_dim: int = 64,
        cnn_channels: Sequence[int] = (32, 64, 128, 256),
    ) -> None:
        subspaces = (
            dict(observation_space.spaces) if isinstance(observation_space, spaces.Dict) else {"": observation_space}
        )
        image_keys = [k for k, s in subspaces.items() if is_image_space(s, check_channels=False)]
        state_keys = [k for k in subspaces if k not in image_keys]
        n_parts = len(image_keys) + (1 if state_keys else 0)
        super().__init__(observation_space, features_dim=trunk_dim * n_parts)
        self.image_keys = image_keys
        self.state_keys = state_keys
        self.encoders = nn.ModuleDict()
        self.image_trunks = nn.ModuleDict()
        for key in image_keys:
            shape = subspaces[key].shape
            if shape is None or len(shape) != 3:
                raise ValueError(f"Image observation {key!r} must be 3-D (C, H, W), got shape {shape}")
            enc = CameraEncoder(shape[0], (shape[1], shape[2]), cnn_channels)
            self.encoders[_module_key(key)] = enc
            self.image_trunks[_module_key(key)] = trunk(enc.output_dim, trunk_dim)
        self.state_trunk: nn.Module | None = None
        if state_keys:
            state_dim = sum(int(th.tensor(subspaces[k].shape).prod()) for k in state_keys)
            self.state_trunk = trunk(state_dim, trunk_dim)

    def forward(self, observations: th.Tensor | dict[str, th.Tensor]) -> th.Tensor:
        obs = observations if isinstance(observations, dict) else {"": observations}
        parts = [self.image_trunks[_module_key(k)](self.encoders[_module_key(k)](obs[k])) for k in self.image_keys]
        if self.state_trunk is not None:
            state = th.cat([obs[k].flatten(1).float() for k in self.state_keys], dim=1)
            parts.append(self.state_trunk(state))
        return th.cat(parts, dim=1)


def _module_key(key: str) -> str:
    # ModuleDict keys cannot be empty or contain dots.
    return "obs_" + key.replace(".", "_")


def random_shift(images: th.Tensor, pad: int = 4) -> th.Tensor:
    """Random-shift augmentation (DrQ-v2): replicate-pad by ``pad`` pixels and crop back at a
    random integer offset, independently per sample, in one ``grid_sample`` call.

    :param images: ``[N, C, H, W]`` float (any scale; uint8 input is converted to float)
    """
    n, _, h, w = images.shape
    x = F.pad(images.float(), (pad, pad, pad, pad), mode="replicate")
    eps_h, eps_w = 1.0 / (h + 2 * pad), 1.0 / (w + 2 * pad)
    ar_h = th.linspace(-1.0 + eps_h, 1.0 - eps_h, h + 2 * pad, device=images.device)[:h]
    ar_w = th.linspace(-1.0 + eps_w, 1.0 - eps_w, w + 2 * pad, device=images.device)[:w]
    base = th.stack(th.meshgrid(ar_h, ar_w, indexing="ij")[::-1], dim=-1)  # [H, W, 2] as (x, y)
    shift = th.randint(0, 2 * pad + 1, (n, 1, 1, 2), device=images.device).float()
    shift = shift * th.tensor([2.0 * eps_w, 2.0 * eps_h], device=images.device)
    grid = base.unsqueeze(0) + shift
    return F.grid_sample(x, grid, padding_mode="zeros", align_corners=False)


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
