"""Tests of the c2f_envs Meta-World suite: registration, options, sparse reward and joint-delta control."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco is first imported (pixel tests render offscreen)

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import c2f_envs
from c2f_envs.metaworld_env import PROPRIO_DIM, PROPRIO_KEY, MetaWorldC2FEnv

pytest.importorskip("metaworld")

CHECK_TASKS = ("C2F/MW-drawer-open-v3", "C2F/MW-pick-place-v3")


def test_registration_lists_at_least_20_tasks() -> None:
    ids = c2f_envs.list_tasks("metaworld")
    assert len(ids) >= 20
    assert len(set(ids)) == len(ids)
    for env_id in ids:
        spec = gym.spec(env_id)
        assert env_id.startswith(c2f_envs.ID_PREFIX)
        assert spec.entry_point == "c2f_envs.registration:make_env"  # takes frame_stack=K for any suite
        assert spec.kwargs["env_entry_point"] == "c2f_envs.metaworld_env:MetaWorldC2FEnv"
        assert 0 < spec.max_episode_steps <= 500


def test_import_is_light() -> None:
    import subprocess
    import sys

    code = "import sys, c2f_envs; print(int('mujoco' in sys.modules or 'metaworld' in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "0"


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"control": "torque"}, "joint_delta"),
        ({"obs": "rgb"}, "pixels\\+state"),
        ({"obs": "pixels", "cameras": ["nope"]}, "corner"),
        ({"image_size": 0}, "image_size"),
    ],
)
def test_bad_options_name_valid_choices(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        gym.make("C2F/MW-drawer-open-v3", **kwargs)


def test_unknown_task_names_valid_choices() -> None:
    with pytest.raises(ValueError, match="drawer-open-v3"):
        MetaWorldC2FEnv("drawer-opne-v3")


@pytest.mark.parametrize("env_id", CHECK_TASKS)
@pytest.mark.parametrize("control", ["joint_delta", "ee_delta"])
def test_state_env_checkers(env_id: str, control: str) -> None:
    from gymnasium.utils.env_checker import check_env as gym_check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make(env_id, control=control)
    gym_check_env(env.unwrapped, skip_render_check=True)
    sb3_check_env(env, warn=True)
    obs, info = env.reset(seed=0)
    assert obs.dtype == np.float32 and obs.shape == (PROPRIO_DIM + 39,)
    assert env.action_space.shape == ((8,) if control == "joint_delta" else (4,))
    assert info == {"is_success": False, "success": False}
    env.close()


def test_seeded_reset_and_step_are_deterministic() -> None:
    def rollout(seed: int) -> np.ndarray:
        env = gym.make("C2F/MW-push-v3")
        env.action_space.seed(seed)
        obs = [env.reset(seed=seed)[0]]
        for _ in range(20):
            obs.append(env.step(env.action_space.sample())[0])
        env.close()
        return np.stack(obs)

    a, b, c = rollout(3), rollout(3), rollout(4)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a[0], c[0])  # object and goal positions depend on the seed


def test_sparse_reward_timelimit_and_success_info() -> None:
    env = gym.make("C2F/MW-drawer-close-v3")
    env.reset(seed=0)
    limit = env.spec.max_episode_steps
    zero = np.zeros(env.action_space.shape, dtype=np.float32)
    for t in range(limit):
        _, reward, terminated, truncated, info = env.step(zero)
        assert reward == 0.0 and not terminated and info["is_success"] is False
        assert truncated == (t == limit - 1)
    env.close()


def _joint_env(**kwargs) -> MetaWorldC2FEnv:
    return gym.make("C2F/MW-reach-v3", **kwargs).unwrapped


def test_zero_action_holds_the_arm_still() -> None:
    env = _joint_env()
    env.reset(seed=0)
    q0 = env.joint_positions
    for _ in range(100):
        env.step(np.zeros(8, dtype=np.float32))
    np.testing.assert_allclose(env.joint_positions, q0, atol=1e-4)
    env.close()


def test_constant_delta_moves_joints_by_about_that_delta() -> None:
    env = _joint_env()
    env.reset(seed=0)
    q0 = env.joint_positions
    action = np.zeros(8, dtype=np.float32)
    action[[0, 3, 5]] = (0.4, -0.4, 0.4)  # 0.02 rad per step at the default max_joint_delta 0.05
    n = 20
    for _ in range(n):
        env.step(action)
    moved = env.joint_positions - q0
    expected = action[:7] * env.max_joint_delta * n
    np.testing.assert_allclose(moved, expected, atol=0.1 * 0.02 * n)
    np.testing.assert_allclose(env.joint_targets - q0, expected, atol=1e-9)
    env.close()


def test_random_actions_keep_the_simulation_finite_and_reset_restores_start_pose() -> None:
    env = _joint_env()
    obs0, _ = env.reset(seed=1)
    q0 = env.joint_positions
    rng = np.random.default_rng(0)
    for _ in range(300):
        obs, *_ = env.step(rng.uniform(-1, 1, size=8).astype(np.float32))
        assert np.all(np.isfinite(obs))
        assert np.all(np.isfinite(env.data.qvel))
    assert np.abs(env.joint_positions - q0).max() > 0.1
    obs1, _ = env.reset(seed=1)
    np.testing.assert_allclose(env.joint_positions, q0, atol=1e-6)
    np.testing.assert_allclose(obs1, obs0, atol=1e-6)
    np.testing.assert_allclose(env.joint_targets, q0, atol=1e-12)
    env.close()


def test_state_observation_layout() -> None:
    env = gym.make("C2F/MW-pick-place-v3").unwrapped
    obs, _ = env.reset(seed=0)
    np.testing.assert_allclose(obs[:7], env.joint_positions, atol=1e-6)
    mw = env.expert_observation()
    np.testing.assert_allclose(obs[PROPRIO_DIM:], mw, atol=1e-6)
    assert obs[7] == pytest.approx(mw[3], abs=1e-6)  # gripper opening
    assert np.any(mw[-3:] != 0)  # goal observable
    env.close()


@pytest.mark.render
@pytest.mark.parametrize("control", ["joint_delta", "ee_delta"])
@pytest.mark.parametrize("obs_mode", ["pixels", "pixels+state"])
def test_pixel_env_checkers(control: str, obs_mode: str) -> None:
    from gymnasium.utils.env_checker import check_env as gym_check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    cameras = ("corner", "topview")
    env = gym.make("C2F/MW-drawer-open-v3", control=control, obs=obs_mode, cameras=cameras, image_size=32)
    gym_check_env(env.unwrapped, skip_render_check=True)
    sb3_check_env(env, warn=True)
    obs, _ = env.reset(seed=0)
    expected_keys = set(cameras) | ({PROPRIO_KEY} if obs_mode == "pixels+state" else set())
    assert set(obs) == expected_keys
    for cam in cameras:
        assert obs[cam].shape == (32, 32, 3) and obs[cam].dtype == np.uint8
        assert obs[cam].std() > 5  # a rendered scene, not a blank frame
    if obs_mode == "pixels+state":
        assert obs[PROPRIO_KEY].shape == (PROPRIO_DIM,)
    env.close()


@pytest.mark.render
def test_rotated_cameras_are_flipped_upright() -> None:
    import mujoco

    from c2f_envs.metaworld_env import _ROTATED_CAMERAS

    env = gym.make("C2F/MW-drawer-open-v3", obs="pixels", cameras=sorted(_ROTATED_CAMERAS), image_size=48)
    obs, _ = env.reset(seed=0)
    base = env.unwrapped
    raw_renderer = mujoco.Renderer(base.model, height=48, width=48)
    for cam in _ROTATED_CAMERAS:
        # MuJoCo draws the camera's y axis upwards; these cameras have it pointing down in the world.
        cam_y_axis = base.data.cam_xmat[base.model.camera(cam).id].reshape(3, 3)[:, 1]
        assert cam_y_axis[2] < 0
        raw_renderer.update_scene(base.data, camera=cam)
        np.testing.assert_array_equal(obs[cam], raw_renderer.render()[::-1, ::-1])
    raw_renderer.close()
    env.close()


def test_missing_offscreen_renderer_gives_a_clear_error(monkeypatch: pytest.MonkeyPatch) -> None:
    import mujoco

    def no_gl(*args, **kwargs):
        raise mujoco.FatalError("gladLoadGL error")

    monkeypatch.setattr(mujoco, "Renderer", no_gl)
    with pytest.raises(RuntimeError, match=r"MUJOCO_GL=egl.*libosmesa6"):
        gym.make("C2F/MW-reach-v3", obs="pixels")


def test_dense_reward_is_meta_worlds_shaped_reward_with_the_sparse_tasks_success() -> None:
    from c2f_envs.demos import generate_demos

    (sparse,) = generate_demos("C2F/MW-drawer-close-v3", 1, seed=0)
    env = gym.make("C2F/MW-drawer-close-v3", reward="dense")
    env.reset(seed=sparse["seed"])
    mw = env.unwrapped._mw
    rewards, successes = [], []
    for action in sparse["actions"]:
        obs, reward, terminated, truncated, info = env.step(action)
        # Meta-World's own reward function on the same state (its 4-d action: only the gripper effort exists).
        expected, _ = mw.evaluate_state(obs[8:], np.array([0.0, 0.0, 0.0, action[-1]]))
        assert reward == pytest.approx(expected) and not terminated and not truncated
        rewards.append(reward)
        successes.append(info["is_success"])
    # The same success signal on the same seed; the task's shaped reward reaches its maximum, 10, there.
    np.testing.assert_array_equal(successes, sparse["infos"]["is_success"])
    assert successes[-1] and rewards[-1] == pytest.approx(10.0) and 0.0 < min(rewards) < 10.0
    env.close()
    # Demos of the dense task end at success, recorded as a truncation (nothing is terminal).
    (dense,) = generate_demos("C2F/MW-drawer-close-v3", 1, seed=0, reward="dense")
    np.testing.assert_array_equal(dense["actions"], sparse["actions"])
    np.testing.assert_allclose(dense["rewards"], rewards, rtol=1e-6)
    assert not dense["terminations"].any() and dense["truncations"][-1] and not dense["truncations"][:-1].any()
    with pytest.raises(ValueError, match="reward"):
        gym.make("C2F/MW-drawer-close-v3", reward="shaped")


def test_is_success_is_the_episodes_success_and_success_the_steps(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # A dense-reward episode runs on after its goal: SB3 reads info["is_success"] at the last step
    # (rollout/success_rate, EvalCallback), so it stays set once the task succeeded; "success" is the step's own.
    env = gym.make("C2F/MW-reach-v3", reward="dense")
    _, info = env.reset(seed=0)
    assert info == {"is_success": False, "success": False}
    steps = iter([False, True, False, False])
    env.unwrapped._evaluate = lambda action, outcome: next(steps)
    infos = [env.step(np.zeros(8))[4] for _ in range(4)]
    assert [i["success"] for i in infos] == [False, True, False, False]
    assert [i["is_success"] for i in infos] == [False, True, True, True]
    _, info = env.reset(seed=1)
    assert not info["is_success"]
    env.unwrapped._evaluate = lambda action, outcome: False
    assert not env.step(np.zeros(8))[4]["is_success"]  # a new episode starts unsolved
    # An episode that reached its goal, then ended in a simulator fault, still succeeded.
    monkeypatch.chdir(tmp_path)  # MuJoCo logs the fault's warning to MUJOCO_LOG.TXT in the working directory
    env.unwrapped._evaluate = lambda action, outcome: True
    env.step(np.zeros(8))
    env.unwrapped.data.qvel[:] = 1e12
    _, _, _, truncated, info = env.step(np.zeros(8))
    assert truncated and "sim_error" in info and info["is_success"] and not info["success"]
    env.close()
