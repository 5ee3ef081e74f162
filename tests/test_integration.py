"""CQN on the project's own Meta-World tasks: real demos, real observation layouts."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym
import numpy as np
import pytest
from conftest import TINY

import c2f_envs
from sb3_c2f import CQN, DemoActionScaling


@pytest.mark.render
def test_cqn_multi_input_with_pixel_demos():
    kwargs = {"obs": "pixels+state", "cameras": ["corner"], "image_size": 64}
    demos = c2f_envs.generate_demos("C2F/MW-drawer-open-v3", 1, seed=0, **kwargs)
    env = gym.make("C2F/MW-drawer-open-v3", **kwargs)
    policy_kwargs = {"net_arch": [16], "features_extractor_kwargs": {"cnn_channels": (4, 4, 4, 4)}}
    model = CQN("MultiInputPolicy", env, demonstrations=demos, **{**TINY, "policy_kwargs": policy_kwargs})
    store = model.replay_buffer.demos
    # Camera frames were recorded channel-last and stored channel-first, as uint8.
    assert store.observations["corner"].dtype == np.uint8
    assert store.observations["corner"].shape[1:] == (3, 64, 64)
    assert model.replay_buffer.n_demo_rows == len(demos[0]["actions"])
    model.learn(25)
    assert model._n_updates > 0


def test_cqn_state_joint_delta_with_action_scaling():
    demos = c2f_envs.generate_demos("C2F/MW-button-press-v3", 1, seed=0)
    env = DemoActionScaling.from_demos(gym.make("C2F/MW-button-press-v3"), demos, keep_dims=(-1,))
    scaled = env.scale_episodes(demos)
    model = CQN("MlpPolicy", env, demonstrations=scaled, **TINY)
    model.pretrain(3)
    action, _ = model.predict(env.observation_space.sample(), deterministic=True)
    assert env.action_space.contains(action)
    with pytest.raises(ValueError, match="outside the env's action bounds"):
        CQN("MlpPolicy", gym.make("C2F/MW-button-press-v3"),
            demonstrations=[{**demos[0], "actions": demos[0]["actions"] * 3}], **TINY)
