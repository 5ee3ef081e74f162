"""Simulator faults (issue 11): a MuJoCo instability truncates the episode with ``info["sim_error"]``, never crashes.

Each test forces a bad state into a live simulation (NaN in qpos, a huge velocity, a body flung through the
scene, a MuJoCo error, a force above the bound) and checks the step that follows.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

from collections.abc import Iterator
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.logger import configure
from stable_baselines3.common.monitor import Monitor

pytest.importorskip("metaworld")

import mujoco  # noqa: E402

from sb3_c2f import CQN  # noqa: E402

ENVS = [
    ("C2F/MW-pick-place-v3", "joint_delta"),
    ("C2F/MW-pick-place-v3", "ee_delta"),
    ("C2F/RS-Lift-v0", "joint_delta"),
    ("C2F/RS-Lift-v0", "ee_delta"),
]


@pytest.fixture(scope="module", params=ENVS, ids=[f"{e}-{c}" for e, c in ENVS])
def env(request: Any) -> Iterator[gym.Env]:
    env_id, control = request.param
    if env_id.startswith("C2F/RS"):
        pytest.importorskip("robosuite")
    made = gym.make(env_id, control=control)
    yield made
    made.close()


def _free_joint_dof(model: Any) -> int:
    joint = next(j for j in range(model.njnt) if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE)
    return int(model.jnt_dofadr[joint])


def _force(env: gym.Env, kind: str, monkeypatch: pytest.MonkeyPatch) -> str:
    """Put the simulation into a bad state; return what ``info["sim_error"]`` must say."""
    u: Any = env.unwrapped
    data = u.data
    if kind == "nan_qpos":
        data.qpos[u._arm_qpos[0]] = np.nan
        return "MuJoCo warning mjWARN_BAD"  # QPOS, or QACC once MuJoCo reset the state
    if kind == "huge_qvel":
        data.qvel[:] = 1e12
        return "MuJoCo warning mjWARN_BADQVEL"
    if kind == "flung":
        if hasattr(u, "_rs"):
            data.qvel[_free_joint_dof(u.model)] = 3e4  # the cube sideways, faster than any contact stops it
        else:
            data.qvel[_free_joint_dof(u.model) + 2] = -1e4  # the object down through the table
        return "joint speed"
    if kind == "force":
        u.sim_faults.max_force = 1e-6  # any resting contact is above it: the force test path
        return "constraint force"
    if kind == "fatal":

        def boom(*args: Any, **kwargs: Any) -> None:
            raise mujoco.FatalError("mj_stackAlloc: out of memory")

        for name in ("mj_step", "mj_step1", "mj_step2", "mj_forward"):
            monkeypatch.setattr(mujoco, name, boom)
        if hasattr(u, "_rs"):  # robosuite steps through its MjSim wrapper
            monkeypatch.setattr(u._rs.sim, "step", boom)
            monkeypatch.setattr(u._rs.sim, "step1", boom, raising=False)
            monkeypatch.setattr(u._rs.sim, "forward", boom)
        return "MuJoCo error: mj_stackAlloc: out of memory"
    raise AssertionError(kind)


@pytest.fixture(autouse=True)
def _mujoco_log_elsewhere(tmp_path: Any, monkeypatch: pytest.MonkeyPatch) -> None:
    """MuJoCo appends each warning to MUJOCO_LOG.TXT in the working directory: keep it out of the repo."""
    monkeypatch.chdir(tmp_path)


@pytest.mark.parametrize("kind", ["nan_qpos", "huge_qvel", "flung", "force", "fatal"])
def test_forced_bad_state_truncates_with_sim_error_then_resets(env, kind, monkeypatch):
    u: Any = env.unwrapped
    obs, _ = env.reset(seed=0)
    for _ in range(2):
        obs, *_ = env.step(np.zeros(env.action_space.shape))
    count = u.n_sim_errors
    expected = _force(env, kind, monkeypatch)
    after, reward, terminated, truncated, info = env.step(env.action_space.sample())
    monkeypatch.undo()
    u.sim_faults.max_force = 1e6
    assert truncated and not terminated and reward == 0.0
    assert info["sim_error"].startswith(expected), info
    assert info["is_success"] is False and u.n_sim_errors == count + 1
    # The last sane observation comes back (finite, in the space), not one of the broken state.
    np.testing.assert_array_equal(after, obs)
    assert env.observation_space.contains(after)
    # The physics was reset at once; stepping on without reset() is refused with the fix.
    assert np.isfinite(u.data.qpos).all() and np.isfinite(u.data.qvel).all()
    with pytest.raises(RuntimeError, match="simulator fault .*call reset"):
        env.step(np.zeros(env.action_space.shape))
    # A reset gives a normal episode again.
    env.reset(seed=1)
    for _ in range(3):
        _, _, _, truncated, info = env.step(env.action_space.sample())
        assert not truncated and "sim_error" not in info


def test_normal_episodes_raise_no_fault():
    """No false alarms: random and scripted-like motion over full episodes stays below every bound."""
    env = gym.make("C2F/MW-pick-place-v3")
    rng = np.random.default_rng(0)
    for seed in range(2):
        env.reset(seed=seed)
        truncated = False
        while not truncated:
            _, _, terminated, truncated, info = env.step(rng.uniform(-1, 1, env.action_space.shape))
            assert "sim_error" not in info
            if terminated:
                break
    assert env.unwrapped.n_sim_errors == 0


class InjectFaults(gym.Wrapper):
    """Forces a NaN into the arm's joint position before the given steps (counted over episodes)."""

    def __init__(self, env: gym.Env, at: set[int]) -> None:
        super().__init__(env)
        self.at, self.t, self.injected = at, 0, 0

    def step(self, action: Any) -> Any:
        self.t += 1
        if self.t in self.at:
            u: Any = self.env.unwrapped
            u.data.qpos[u._arm_qpos[0]] = np.nan
            self.injected += 1
        return self.env.step(action)


def test_learning_survives_sim_faults_and_counts_them(tmp_path):
    at = {15, 40, 41, 90}  # 41: right after a fault, the first step of the next episode
    env = Monitor(InjectFaults(gym.make("C2F/MW-drawer-open-v3"), at))
    model = CQN(
        "MlpPolicy",
        env,
        learning_starts=30,
        batch_size=16,
        demo_batch_size=16,
        buffer_size=1000,
        policy_kwargs={"net_arch": [16]},
        seed=0,
    )
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.learn(120, log_interval=1)
    assert env.env.injected == len(at) == model.n_sim_errors == env.unwrapped.n_sim_errors
    # No transition lost: one row per env step, the faulty ones stored as truncations.
    assert model.replay_buffer.size() == model.num_timesteps == 120
    # Every fault ended an episode, and the log counts them.
    assert len(env.get_episode_lengths()) >= len(at)
    lines = (tmp_path / "progress.csv").read_text().splitlines()
    column = lines[0].split(",").index("rollout/sim_errors")
    logged = [int(float(row.split(",")[column])) for row in lines[1:] if row.split(",")[column]]
    assert max(logged) == len(at)


def test_an_sb3_algorithm_counts_faults_with_the_callback_and_cqn_keeps_the_users_callbacks(tmp_path):
    from stable_baselines3 import SAC
    from stable_baselines3.common.callbacks import CheckpointCallback

    import c2f_envs  # noqa: F401  (registers the C2F ids: this test makes an env before any C2F algorithm)
    from sb3_c2f import SimFaultCounter

    env = InjectFaults(gym.make("C2F/MW-drawer-open-v3"), {5, 12})
    sac = SAC("MlpPolicy", env, learning_starts=100, policy_kwargs={"net_arch": [16]}, seed=0)
    sac.learn(20, callback=SimFaultCounter())
    assert sac.n_sim_errors == 2 == env.injected  # type: ignore[attr-defined]
    env = InjectFaults(gym.make("C2F/MW-drawer-open-v3"), {7})
    cqn = CQN("MlpPolicy", env, learning_starts=100, buffer_size=100, policy_kwargs={"net_arch": [16]}, seed=0)
    steps: list[int] = []
    cqn.learn(10, callback=[lambda _locals, _globals: steps.append(1) is None, CheckpointCallback(5, str(tmp_path))])
    assert cqn.n_sim_errors == 1 and len(steps) == 10 and sorted(p.name for p in tmp_path.glob("*.zip")) == [
        "rl_model_10_steps.zip", "rl_model_5_steps.zip"
    ]  # fmt: skip
