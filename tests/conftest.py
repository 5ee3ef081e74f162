"""Shared fixtures: tiny envs and tiny model settings for fast behaviour tests."""

from __future__ import annotations

import importlib.util
import os
import sys
from pathlib import Path
from types import ModuleType

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym
import numpy as np
import torch as th
from gymnasium import spaces

th.set_num_threads(1)


class TinyImageEnv(gym.Env):
    """36x36 RGB observations (channel last, as cameras give them), 2-D continuous actions."""

    def __init__(self, dict_obs: bool = False, size: int = 36):
        image = spaces.Box(0, 255, shape=(size, size, 3), dtype=np.uint8)
        if dict_obs:
            self.observation_space = spaces.Dict(
                {
                    "front": image,
                    "wrist": spaces.Box(0, 255, shape=(size, size, 3), dtype=np.uint8),
                    "proprio": spaces.Box(-1.0, 1.0, shape=(4,), dtype=np.float32),
                }
            )
        else:
            self.observation_space = image
        self.action_space = spaces.Box(-2.0, 2.0, shape=(2,), dtype=np.float32)
        self.dict_obs = dict_obs
        self._t = 0

    def _obs(self):
        img = self.np_random.integers(
            0,
            256,
            size=self.observation_space["front"].shape if self.dict_obs else self.observation_space.shape,
            dtype=np.uint8,
        )
        if not self.dict_obs:
            return img
        return {"front": img, "wrist": img[::-1].copy(), "proprio": self.np_random.uniform(-1, 1, 4).astype(np.float32)}

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self._t = 0
        return self._obs(), {}

    def step(self, action):
        self._t += 1
        reward = float(-np.abs(action).sum())
        return self._obs(), reward, False, self._t >= 10, {}


def grid_sample_shift(images: th.Tensor, pad: int = 4) -> th.Tensor:
    """DrQ-v2's formulation of the random shift (a bilinear grid_sample at pixel centres), a reference
    for ``sb3_c2f.common.networks.random_shift``: same draw of offsets, float output."""
    n, _, h, w = images.shape
    x = th.nn.functional.pad(images.float(), (pad, pad, pad, pad), mode="replicate")
    eps_h, eps_w = 1.0 / (h + 2 * pad), 1.0 / (w + 2 * pad)
    ar_h = th.linspace(-1.0 + eps_h, 1.0 - eps_h, h + 2 * pad)[:h]
    ar_w = th.linspace(-1.0 + eps_w, 1.0 - eps_w, w + 2 * pad)[:w]
    base = th.stack(th.meshgrid(ar_h, ar_w, indexing="ij")[::-1], dim=-1)
    shift = th.randint(0, 2 * pad + 1, (n, 1, 1, 2)).float() * th.tensor([2.0 * eps_w, 2.0 * eps_h])
    return th.nn.functional.grid_sample(x, base.unsqueeze(0) + shift, padding_mode="zeros", align_corners=False)


TINY = {
    "learning_starts": 20,
    "batch_size": 8,
    "demo_batch_size": 8,
    "buffer_size": 500,
    "policy_kwargs": {"net_arch": [16, 16]},
}


def load_benchmark_script(name: str) -> ModuleType:
    """Import ``benchmarks/<name>.py`` (the folder is a set of scripts, not a package: their sibling imports,
    such as ``_shared``, resolve as when a script runs)."""
    folder = Path(__file__).resolve().parents[1] / "benchmarks"
    if str(folder) not in sys.path:
        sys.path.append(str(folder))
    path = folder / f"{name}.py"
    spec = importlib.util.spec_from_file_location(f"c2f_benchmark_{name}", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module
