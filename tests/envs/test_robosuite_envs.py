"""Tests of the c2f_envs robosuite suite: registration, options, sparse reward, joint-delta control, demos."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco is first imported (pixel tests render offscreen)

import gymnasium as gym
import numpy as np
import pytest

import c2f_envs
from c2f_envs.demos import generate_demos

pytest.importorskip("robosuite")

from c2f_envs.robosuite_env import PROPRIO_DIM, PROPRIO_KEY, RS_TASK_NAMES, RobosuiteC2FEnv  # noqa: E402

RS_IDS = c2f_envs.list_tasks("robosuite")


@pytest.fixture(scope="module")
def lift() -> RobosuiteC2FEnv:
    """One state-only joint-delta Lift env shared by the control tests (a robosuite env takes 1-3 s to make)."""
    env = gym.make("C2F/RS-Lift-v0").unwrapped
    yield env
    env.close()


def test_registration_lists_the_tasks_after_metaworld() -> None:
    ids = c2f_envs.list_tasks()
    assert len(RS_IDS) >= 6 and ids[-len(RS_IDS) :] == RS_IDS
    assert ids[: -len(RS_IDS)] == c2f_envs.list_tasks("metaworld")
    from c2f_envs.demos.robosuite import EXPERTS

    for env_id in RS_IDS:
        spec = gym.spec(env_id)
        assert env_id.startswith(c2f_envs.RS_ID_PREFIX) and env_id.endswith("-v0")
        assert spec.kwargs["env_entry_point"] == "c2f_envs.robosuite_env:RobosuiteC2FEnv"
        assert spec.kwargs["task"] in RS_TASK_NAMES and spec.kwargs["task"] in EXPERTS
        assert 0 < spec.max_episode_steps <= 500
    for required in ("Lift", "Stack", "Door", "PickPlaceCan", "NutAssemblyRound"):
        assert f"C2F/RS-{required}-v0" in RS_IDS
    with pytest.raises(ValueError, match="'robosuite'"):
        c2f_envs.list_tasks("dm_control")


def test_import_is_light() -> None:
    import subprocess
    import sys

    code = "import sys, c2f_envs; print(int(any(m in sys.modules for m in ('mujoco', 'robosuite'))))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "0"


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"control": "torque"}, "joint_delta"),
        ({"obs": "rgb"}, "pixels\\+state"),
        ({"obs": "pixels", "cameras": ["nope"]}, "robot0_eye_in_hand"),
        ({"obs": "pixels", "cameras": []}, "agentview"),
        ({"image_size": 0}, "image_size"),
    ],
)
def test_bad_options_name_valid_choices(kwargs: dict, match: str) -> None:
    # All checked before the simulator is built.
    with pytest.raises(ValueError, match=match):
        gym.make("C2F/RS-Lift-v0", **kwargs)


def test_unknown_task_and_missing_scene_camera_name_valid_choices() -> None:
    with pytest.raises(ValueError, match="NutAssemblyRound"):
        RobosuiteC2FEnv("Wipe")
    # The PickPlace scenes have no sideview camera: the error lists the scene's cameras.
    with pytest.raises(ValueError, match=r"PickPlaceCan.*agentview.*robot0_eye_in_hand") as info:
        gym.make("C2F/RS-PickPlaceCan-v0", obs="pixels", cameras=["sideview"])
    assert "'sideview'" not in str(info.value).split("valid choices:")[1]


def _check(env: gym.Env) -> None:
    from gymnasium.utils.env_checker import check_env as gym_check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    gym_check_env(env.unwrapped, skip_render_check=True)
    sb3_check_env(env, warn=True)


@pytest.mark.parametrize("env_id", RS_IDS)
def test_state_env_checkers(env_id: str) -> None:
    env = gym.make(env_id)
    _check(env)
    obs, info = env.reset(seed=0)
    assert obs.dtype == np.float32 and obs.shape == env.observation_space.shape and obs.shape[0] > PROPRIO_DIM + 7
    assert env.action_space.shape == (8,)
    assert info == {"is_success": False, "success": False}
    env.close()


@pytest.mark.parametrize("env_id", [pytest.param(i, marks=pytest.mark.slow) if i != RS_IDS[0] else i for i in RS_IDS])
def test_ee_delta_env_checkers(env_id: str) -> None:
    env = gym.make(env_id, control="ee_delta")
    _check(env)
    assert env.action_space.shape == (7,)
    env.close()


def _pixel_cases() -> list:
    cases = []
    for env_id in RS_IDS:
        for control in ("joint_delta", "ee_delta"):
            for obs in ("pixels", "pixels+state"):
                default = env_id == "C2F/RS-Lift-v0" and control == "joint_delta"
                marks = [pytest.mark.render] + ([] if default else [pytest.mark.slow])
                cases.append(pytest.param(env_id, control, obs, marks=marks))
    return cases


@pytest.mark.parametrize(("env_id", "control", "obs_mode"), _pixel_cases())
def test_pixel_env_checkers(env_id: str, control: str, obs_mode: str) -> None:
    cameras = ("agentview", "robot0_eye_in_hand")
    env = gym.make(env_id, control=control, obs=obs_mode, cameras=cameras, image_size=32)
    _check(env)
    obs, _ = env.reset(seed=0)
    assert set(obs) == set(cameras) | ({PROPRIO_KEY} if obs_mode == "pixels+state" else set())
    for cam in cameras:
        assert obs[cam].shape == (32, 32, 3) and obs[cam].dtype == np.uint8
        assert obs[cam].std() > 5  # a rendered scene, not a blank frame
    if obs_mode == "pixels+state":
        assert obs[PROPRIO_KEY].shape == (PROPRIO_DIM,)
    env.close()


@pytest.mark.render
def test_images_are_upright_and_rendering_leaves_physics_alone(lift: RobosuiteC2FEnv) -> None:
    from robosuite.utils.binding_utils import MjRenderContextOffscreen

    cameras = ["agentview", "frontview", "robot0_eye_in_hand"]
    env = RobosuiteC2FEnv("Lift", obs="pixels+state", cameras=cameras, render_mesh_cell=0.0)
    obs, _ = env.reset(seed=2)
    sim = env.robosuite_env.sim
    context = MjRenderContextOffscreen(sim, device_id=-1)
    context.vopt.geomgroup[0] = 0  # visual meshes only, as the env draws them
    for cam in cameras:
        raw = sim.render(camera_name=cam, width=84, height=84)  # robosuite's own images come bottom-up
        upright = np.abs(obs[cam].astype(int) - raw[::-1].astype(int)).mean()
        flipped = np.abs(obs[cam].astype(int) - raw.astype(int)).mean()
        assert upright < 2.0 < flipped
    del context
    # The coarsened visual meshes and the renderer do not change the dynamics: same proprioception as a
    # state-only env under the same actions.
    coarse = RobosuiteC2FEnv("Lift", obs="pixels+state", cameras=["agentview"])
    lift.reset(seed=2)
    coarse.reset(seed=2)
    rng = np.random.default_rng(0)
    for _ in range(15):
        action = rng.uniform(-1, 1, size=8).astype(np.float32)
        state, *_ = lift.step(action)
        pixels, *_ = coarse.step(action)
    np.testing.assert_array_equal(state[:PROPRIO_DIM], pixels[PROPRIO_KEY])
    coarse.close()
    env.close()


def test_missing_offscreen_renderer_gives_a_clear_error(monkeypatch: pytest.MonkeyPatch) -> None:
    import mujoco

    def no_gl(*args, **kwargs):
        raise mujoco.FatalError("gladLoadGL error")

    monkeypatch.setattr(mujoco, "Renderer", no_gl)
    with pytest.raises(RuntimeError, match=r"MUJOCO_GL=egl.*libosmesa6"):
        gym.make("C2F/RS-Door-v0", obs="pixels")


def test_zero_action_holds_the_arm_still(lift: RobosuiteC2FEnv) -> None:
    lift.reset(seed=0)
    q0 = lift.joint_positions
    for _ in range(60):
        lift.step(np.zeros(8, dtype=np.float32))
    np.testing.assert_allclose(lift.joint_positions, q0, atol=1e-4)


def test_constant_delta_is_reached(lift: RobosuiteC2FEnv) -> None:
    lift.reset(seed=0)
    q0 = lift.joint_positions
    action = np.zeros(8, dtype=np.float32)
    action[[0, 3, 5]] = (0.4, -0.4, 0.4)  # 0.02 rad per step at the default max_joint_delta 0.05
    n = 20
    for _ in range(n):
        lift.step(action)
    expected = action[:7] * lift.max_joint_delta * n
    np.testing.assert_allclose(lift.joint_targets - q0, expected, atol=1e-9)
    # Within 5% of the commanded 0.4 rad while the target still moves, within 2 mrad three steps after it stops.
    np.testing.assert_allclose(lift.joint_positions - q0, expected, atol=0.05 * 0.02 * n)
    for _ in range(3):
        lift.step(np.zeros(8, dtype=np.float32))
    np.testing.assert_allclose(lift.joint_positions - q0, expected, atol=2e-3)


def test_random_actions_stay_finite_and_reset_restores_the_start(lift: RobosuiteC2FEnv) -> None:
    obs0, _ = lift.reset(seed=1)
    rng = np.random.default_rng(0)
    for _ in range(100):
        obs, *_ = lift.step(rng.uniform(-1, 1, size=8).astype(np.float32))
        assert np.all(np.isfinite(obs)) and np.all(np.isfinite(lift.data.qvel))
    obs1, _ = lift.reset(seed=1)
    np.testing.assert_array_equal(obs1, obs0)
    np.testing.assert_array_equal(lift.joint_targets, lift.joint_positions)


def test_seeding_reproduces_object_placement(lift: RobosuiteC2FEnv) -> None:
    rs = lift.robosuite_env

    def cube_after_reset(seed: int | None) -> np.ndarray:
        lift.reset(seed=seed)
        return np.concatenate([lift.data.xpos[rs.cube_body_id], lift.data.xquat[rs.cube_body_id], lift.joint_positions])

    a, b, c = cube_after_reset(3), cube_after_reset(3), cube_after_reset(4)
    np.testing.assert_array_equal(a, b)
    assert np.abs(a[:2] - c[:2]).max() > 1e-3  # cube position
    assert np.abs(a[7:] - c[7:]).max() > 1e-4  # the arm's initial joint noise
    # A fresh env gives the same placement for the same seed.
    other = gym.make("C2F/RS-Lift-v0").unwrapped
    other.reset(seed=3)
    np.testing.assert_array_equal(other.data.xpos[rs.cube_body_id], a[:3])
    other.close()


def test_sparse_reward_and_truncation_without_success(lift: RobosuiteC2FEnv) -> None:
    limit = gym.spec("C2F/RS-Lift-v0").max_episode_steps
    env = gym.wrappers.TimeLimit(lift, max_episode_steps=limit)
    env.reset(seed=0)
    zero = np.zeros(8, dtype=np.float32)
    for t in range(limit):
        _, reward, terminated, truncated, info = env.step(zero)
        assert reward == 0.0 and not terminated and info["is_success"] is False
        assert truncated == (t == limit - 1)


def _replay(env: gym.Env, ep: dict) -> None:
    obs, _ = env.reset(seed=ep["seed"])
    observations = [obs]
    rewards = []
    for action in ep["actions"]:
        obs, reward, terminated, truncated, info = env.step(action)
        observations.append(obs)
        rewards.append(reward)
    # Sparse reward: 1.0 and termination exactly on the (last) success step.
    assert terminated and info["is_success"] and not truncated
    np.testing.assert_array_equal(rewards, np.eye(len(rewards))[-1])
    if isinstance(obs, dict):
        for key in obs:
            np.testing.assert_array_equal(np.stack([o[key] for o in observations]), ep["observations"][key])
    else:
        np.testing.assert_array_equal(np.stack(observations), ep["observations"])


@pytest.mark.parametrize("env_id", ["C2F/RS-Lift-v0", "C2F/RS-Stack-v0"])
def test_generate_demos_replay_in_a_fresh_env(env_id: str) -> None:
    episodes = generate_demos(env_id, 2, seed=0)
    assert [ep["seed"] for ep in episodes] == [0, 1]
    env = gym.make(env_id)
    for ep in episodes:
        t = len(ep["actions"])
        assert ep["actions"].shape == (t, 8) and ep["actions"].dtype == np.float32 and t <= env.spec.max_episode_steps
        assert np.all(np.abs(ep["actions"]) <= 1.0)
        np.testing.assert_array_equal(ep["rewards"], np.eye(t, dtype=np.float32)[-1])
        np.testing.assert_array_equal(ep["terminations"], ep["rewards"] > 0)
        assert not ep["truncations"].any() and ep["infos"]["is_success"][-1]
        _replay(env, ep)
    env.close()


def test_cli_writes_a_robosuite_dataset(tmp_path) -> None:
    demos_io = pytest.importorskip("sb3_c2f.common.demos")
    from c2f_envs.demos.__main__ import main

    assert main(["--env", "C2F/RS-Lift-v0", "--episodes", "1", "--out", str(tmp_path), "--no-minari"]) == 0
    (path,) = tmp_path.glob("*.npz")
    assert path.name == "Lift-v0_joint_delta_state.npz"
    (ep,) = demos_io.load_episodes(path)
    assert ep["seed"] == 0 and ep["rewards"][-1] == 1.0


@pytest.mark.slow
@pytest.mark.parametrize("env_id", RS_IDS)
@pytest.mark.parametrize("control", ["joint_delta", "ee_delta"])
def test_every_task_gives_demos(env_id: str, control: str) -> None:
    episodes = generate_demos(env_id, 2, control=control)
    env = gym.make(env_id, control=control)
    for ep in episodes:
        _replay(env, ep)
    env.close()


@pytest.mark.slow
@pytest.mark.render
def test_pixel_demos_record_images() -> None:
    kwargs = {"obs": "pixels+state", "cameras": ["agentview", "robot0_eye_in_hand"], "image_size": 32}
    (ep,) = generate_demos("C2F/RS-Door-v0", 1, seed=5, **kwargs)
    env = gym.make("C2F/RS-Door-v0", **kwargs)
    _replay(env, ep)
    env.close()
    assert ep["observations"]["agentview"].std() > 5


def test_dense_reward_is_robosuites_shaped_reward_with_the_sparse_tasks_success() -> None:
    (sparse,) = generate_demos("C2F/RS-Lift-v0", 1, seed=0)
    env = gym.make("C2F/RS-Lift-v0", reward="dense")
    env.reset(seed=sparse["seed"])
    rewards, successes = [], []
    for action in sparse["actions"]:
        _, reward, terminated, truncated, info = env.step(action)
        assert not terminated and not truncated
        rewards.append(reward)
        successes.append(info["is_success"])
    np.testing.assert_array_equal(successes, sparse["infos"]["is_success"])
    # robosuite's staged Lift reward: reaching and grasping below 1, 1 once the cube is lifted (success).
    assert env.unwrapped._rs.reward_shaping and successes[-1] and rewards[-1] == pytest.approx(1.0)
    assert 0.0 < rewards[0] < rewards[-2] < 1.0
    env.close()
