"""Frame stacking in the envs (``gym.make(id, frame_stack=K)``) and with CQN (issue 8, item 3)."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco is first imported (pixel tests render offscreen)

import gymnasium as gym
import numpy as np
import pytest
from conftest import TINY, TinyImageEnv
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import VecTransposeImage

import c2f_envs
from c2f_envs.frame_stack import FrameStack
from c2f_envs.registration import ENTRY_POINT
from c2f_envs.toy import fine_reach_demos


def rollout(env: gym.Env, seed: int, steps: int) -> list:
    env.action_space.seed(seed)
    obs = [env.reset(seed=seed)[0]]
    for _ in range(steps):
        obs.append(env.step(env.action_space.sample())[0])
    return obs


def test_stacks_the_last_k_observations_padded_with_the_first():
    k = 3
    plain, stacked = gym.make("C2F/FineReach-v0"), gym.make("C2F/FineReach-v0", frame_stack=k)
    assert stacked.observation_space == gym.spaces.Box(
        np.tile(plain.observation_space.low, k), np.tile(plain.observation_space.high, k), dtype=np.float32
    )
    frames, stacks = rollout(plain, 0, 6), rollout(stacked, 0, 6)
    for t, obs in enumerate(stacks):
        # Oldest first; at the start K copies of the reset observation, as in the authors' env.
        np.testing.assert_array_equal(obs, np.concatenate([frames[max(t - j, 0)] for j in range(k - 1, -1, -1)]))
    assert stacked.get_wrapper_attr("frame_stack") == k and not plain.has_wrapper_attr("frame_stack")
    venv = make_vec_env("C2F/FineReach-v0", n_envs=2, env_kwargs={"frame_stack": k})
    assert venv.has_attr("frame_stack") and venv.get_attr("frame_stack") == [k, k]
    # Re-making the env from its spec stacks once, not twice.
    assert gym.make(stacked.spec).observation_space == stacked.observation_space
    assert gym.spec("C2F/FineReach-v0").entry_point == ENTRY_POINT
    with pytest.raises(ValueError, match="frame_stack must be a positive int"):
        gym.make("C2F/FineReach-v0", frame_stack=0)
    gym_check_env(stacked, skip_render_check=True)
    sb3_check_env(stacked, warn=True)


def test_images_stack_along_channels_and_dicts_per_key():
    env = FrameStack(TinyImageEnv(dict_obs=True), 2)
    assert env.observation_space["front"].shape == (36, 36, 6) and env.observation_space["proprio"].shape == (8,)
    first, _ = env.reset(seed=0)
    second = env.step(env.action_space.sample())[0]
    np.testing.assert_array_equal(first["front"][..., :3], first["front"][..., 3:])
    np.testing.assert_array_equal(second["front"][..., :3], first["front"][..., 3:])
    np.testing.assert_array_equal(second["proprio"][:4], first["proprio"][4:])
    # SB3's VecTransposeImage makes the stack channel-first, frames in the same order.
    venv = VecTransposeImage(make_vec_env(lambda: FrameStack(TinyImageEnv(dict_obs=True), 2)))
    assert venv.observation_space["front"].shape == (6, 36, 36)
    with pytest.warns(UserWarning, match="misread the stack"):
        FrameStack(TinyImageEnv(size=8), 3)  # 9 channels in an 8x8 image
    sb3_check_env(env, warn=True)


def test_stack_episode_frames_gives_what_the_wrapper_gave():
    """An episode's single frames stacked offline (BC's demos with a stacking env) equal the wrapper's stacks."""
    from c2f_episodes.frames import stack_episode_frames

    for k in (1, 3):
        single = rollout(TinyImageEnv(dict_obs=True), 0, 5)
        stacked = rollout(FrameStack(TinyImageEnv(dict_obs=True), k), 0, 5)
        frames = {key: np.stack([o[key] for o in single]) for key in single[0]}
        mine = stack_episode_frames(frames, k)
        for key in frames:
            np.testing.assert_array_equal(mine[key], np.stack([o[key] for o in stacked]))


def test_demos_keep_single_frames():
    episodes = fine_reach_demos(2, frame_stack=4)
    space = gym.make("C2F/FineReach-v0").observation_space
    assert all(ep["observations"].shape[1:] == space.shape for ep in episodes)


# --- Meta-World -----------------------------------------------------------------------------------
metaworld = pytest.mark.skipif(
    __import__("importlib").util.find_spec("metaworld") is None, reason="needs the envs extra"
)


@metaworld
def test_metaworld_state_frame_stack():
    env = gym.make("C2F/MW-drawer-open-v3", frame_stack=4)
    assert env.observation_space.shape == (4 * 47,) and env.get_wrapper_attr("frame_stack") == 4
    obs, _ = env.reset(seed=0)
    np.testing.assert_array_equal(obs[:47], obs[-47:])
    gym_check_env(env, skip_render_check=True)
    sb3_check_env(env, warn=True)
    env.close()


@metaworld
@pytest.mark.render
def test_cqn_learns_from_single_frame_pixel_demos_with_frame_stack(tmp_path):
    """Pixels and proprioception stacked 3 times: spaces, env checkers, demos, the buffer's stacks and a CQN run."""
    from sb3_c2f import CQN

    kwargs = {"obs": "pixels+state", "cameras": ["corner"], "image_size": 32}
    env = gym.make("C2F/MW-drawer-open-v3", frame_stack=3, **kwargs)
    assert env.observation_space["corner"].shape == (32, 32, 9) and env.observation_space["proprio"].shape == (24,)
    gym_check_env(env, skip_render_check=True)
    sb3_check_env(env, warn=True)
    demos = c2f_envs.generate_demos("C2F/MW-drawer-open-v3", 1, seed=0, frame_stack=3, **kwargs)
    # Recorded as single frames, whatever K the env stacks.
    assert demos[0]["observations"]["corner"].shape[1:] == (32, 32, 3)
    assert demos[0]["observations"]["proprio"].shape[1:] == (8,)
    policy_kwargs = {"net_arch": [16, 16], "features_extractor_kwargs": {"cnn_channels": (4, 4, 4, 4)}}
    # 1-step returns: each row's next observation is the next step's (compared with the env below).
    model = CQN(
        "MultiInputPolicy", env, demonstrations=demos, **{**TINY, "policy_kwargs": policy_kwargs}, n_steps=1, seed=0
    )
    buffer = model.replay_buffer
    assert buffer.frame_stack == 3 and buffer.demos.observations["corner"].shape[1:] == (3, 32, 32)
    # The stacks rebuilt from the demo's single frames are the env's own stacks along the episode.
    replay = VecTransposeImage(make_vec_env(lambda: gym.make("C2F/MW-drawer-open-v3", frame_stack=3, **kwargs)))
    replay.seed(demos[0]["seed"])
    stacks = [replay.reset()]
    for action in demos[0]["actions"][:5]:
        stacks.append(replay.step(action[None])[0])
    batch = buffer._get_samples(np.arange(5), store=buffer.demos)
    for t in range(5):
        for key in ("corner", "proprio"):
            np.testing.assert_array_equal(batch.observations[key][t], stacks[t][key][0], err_msg=f"{key} step {t}")
            np.testing.assert_array_equal(batch.next_observations[key][t], stacks[t + 1][key][0], err_msg=f"{key} {t}")
    model.learn(30)
    assert model._n_updates > 0 and model.replay_buffer.sample(12).observations["corner"].shape == (12, 9, 32, 32)
    model.save_replay_buffer(tmp_path / "buffer.pkl")
    model.load_replay_buffer(tmp_path / "buffer.pkl")
    assert model.replay_buffer.frame_stack == 3
    model.learn(5, reset_num_timesteps=False)
    env.close()
    replay.close()
