"""Tests of the scripted demonstration generator and its command line."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco is first imported (pixel demos render offscreen)

import gymnasium as gym
import numpy as np
import pytest

import c2f_envs
from c2f_envs.demos import DemoGenerationError, generate_demos

pytest.importorskip("metaworld")


def _check_layout(ep: dict, env: gym.Env) -> None:
    t = len(ep["actions"])
    assert t > 0 and ep["actions"].dtype == np.float32 and ep["actions"].shape == (t, *env.action_space.shape)
    assert ep["rewards"].dtype == np.float32 and ep["rewards"].shape == (t,)
    assert ep["terminations"].dtype == bool and ep["truncations"].dtype == bool
    assert ep["infos"]["is_success"].shape == (t,)
    # Sparse reward: success (reward 1, termination) on the last step only.
    np.testing.assert_array_equal(ep["rewards"], np.eye(t, dtype=np.float32)[-1])
    np.testing.assert_array_equal(ep["terminations"], ep["rewards"] > 0)
    assert not ep["truncations"].any()
    assert isinstance(ep["seed"], int)
    obs = ep["observations"]
    if isinstance(obs, dict):
        assert set(obs) == set(env.observation_space.spaces)
        for key, arr in obs.items():
            assert arr.shape == (t + 1, *env.observation_space[key].shape)
            assert arr.dtype == env.observation_space[key].dtype
    else:
        assert obs.shape == (t + 1, *env.observation_space.shape) and obs.dtype == np.float32
    assert np.all(np.abs(ep["actions"]) <= 1.0)


def _replay(env: gym.Env, ep: dict) -> None:
    """Replaying the actions from the recorded reset seed reproduces the observations and the success."""
    obs, _ = env.reset(seed=ep["seed"])
    observations = [obs]
    for action in ep["actions"]:
        obs, reward, terminated, truncated, info = env.step(action)
        observations.append(obs)
    assert terminated and reward == 1.0 and info["is_success"]
    if isinstance(obs, dict):
        for key in obs:
            np.testing.assert_allclose(np.stack([o[key] for o in observations]), ep["observations"][key], atol=1e-5)
    else:
        np.testing.assert_allclose(np.stack(observations), ep["observations"], atol=1e-5)


@pytest.mark.parametrize("env_id", ["C2F/MW-drawer-open-v3", "C2F/MW-pick-place-v3", "C2F/MW-button-press-v3"])
@pytest.mark.parametrize("control", ["joint_delta", "ee_delta"])
def test_generate_demos_succeed_when_replayed(env_id: str, control: str) -> None:
    episodes = generate_demos(env_id, 2, seed=0, control=control)
    assert len(episodes) == 2
    assert len({ep["seed"] for ep in episodes}) == 2
    env = gym.make(env_id, control=control)
    for ep in episodes:
        _check_layout(ep, env)
        assert len(ep["actions"]) <= env.spec.max_episode_steps
        _replay(env, ep)
    env.close()


@pytest.mark.render
def test_pixel_demos_record_images() -> None:
    kwargs = {"control": "joint_delta", "obs": "pixels+state", "cameras": ["corner", "gripperPOV"], "image_size": 32}
    (ep,) = generate_demos("C2F/MW-reach-v3", 1, seed=5, **kwargs)
    env = gym.make("C2F/MW-reach-v3", **kwargs)
    _check_layout(ep, env)
    _replay(env, ep)
    env.close()
    assert ep["observations"]["corner"].std() > 5


def test_failure_names_task_and_success_count() -> None:
    with pytest.raises(DemoGenerationError, match=r"C2F/MW-reach-v3 \(joint_delta\): only 0 of 0"):
        generate_demos("C2F/MW-reach-v3", 1, max_attempts=0)


def test_unknown_env_id_lists_registered_ids() -> None:
    with pytest.raises(ValueError, match="C2F/MW-drawer-open-v3"):
        generate_demos("C2F/MW-nope-v3", 1)


def test_cli_writes_loadable_dataset(tmp_path) -> None:
    demos_io = pytest.importorskip("sb3_c2f.common.demos")
    from c2f_envs.demos.__main__ import main

    assert main(["--env", "C2F/MW-reach-v3", "--episodes", "2", "--out", str(tmp_path), "--no-minari"]) == 0
    (path,) = tmp_path.glob("*.npz")
    assert path.name == "reach-v3_joint_delta_state.npz"
    loaded = demos_io.load_episodes(path)
    assert len(loaded) == 2 and [ep["seed"] for ep in loaded] == [0, 1]
    expected = generate_demos("C2F/MW-reach-v3", 2)
    for got, want in zip(loaded, expected, strict=True):
        np.testing.assert_array_equal(got["actions"], want["actions"])
        np.testing.assert_array_equal(got["observations"], want["observations"])


def test_every_registered_task_has_a_scripted_expert() -> None:
    from metaworld.policies import ENV_POLICY_MAP

    for env_id in c2f_envs.list_tasks("metaworld"):
        assert c2f_envs.TASKS[env_id].mw_name in ENV_POLICY_MAP


@pytest.mark.slow
@pytest.mark.parametrize("env_id", c2f_envs.list_tasks("metaworld"))
def test_every_task_gives_demos_in_both_modes(env_id: str) -> None:
    for control in ("joint_delta", "ee_delta"):
        episodes = generate_demos(env_id, 2, control=control)
        env = gym.make(env_id, control=control)
        for ep in episodes:
            _replay(env, ep)
        env.close()
