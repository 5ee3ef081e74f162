"""Shared fixtures: tiny envs and tiny model settings for fast behaviour tests."""

from __future__ import annotations

import importlib.util
import os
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


TINY = {
    "learning_starts": 20,
    "batch_size": 8,
    "demo_batch_size": 8,
    "buffer_size": 500,
    "policy_kwargs": {"net_arch": [16, 16]},
}


def load_benchmark_script(name: str) -> ModuleType:
    """Import ``benchmarks/<name>.py`` (the folder is a set of scripts, not a package)."""
    path = Path(__file__).resolve().parents[1] / "benchmarks" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(f"c2f_benchmark_{name}", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module
