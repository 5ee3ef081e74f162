"""Reliability (issue 11): bad data and inputs, non-finite losses, exact persistence, interrupted saves, memory.

Simulator faults of the MuJoCo envs are tested in ``tests/envs/test_sim_faults.py``.
"""

from __future__ import annotations

import collections
import copy
import errno
import io
import json
import os
import signal
import stat
import subprocess
import sys
import textwrap
import warnings
import zipfile
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from conftest import TINY, TinyImageEnv
from gymnasium import spaces

import c2f_envs.toy as toy
from c2f_envs.registration import register_task
from sb3_c2f import ARSQ, CQN, DemoReplayBuffer, NonFiniteLossError, save_episodes
from sb3_c2f.benchmark import algos
from sb3_c2f.benchmark.runner import RunSpec, RunState, check_checkpoint, read_json
from sb3_c2f.common import utils
from sb3_c2f.common.stores import RowWeights, TransitionStore, frame_layouts
from sb3_c2f.common.utils import atomic_write

ROOT = Path(__file__).resolve().parent.parent
TASK = "C2F/FineReach-v0"
# The same env under another id: a model of one must not silently load on the other.
register_task("C2F/FineReachCopy-v0", "c2f_envs.toy:FineReachEnv", max_episode_steps=50)
ALGOS = [CQN, ARSQ]


def tiny(**overrides: Any) -> dict[str, Any]:
    return {**TINY, **overrides}


def bad_episode(field: str, step: int, value: float = np.nan, key: str | None = None) -> dict[str, Any]:
    ep = {k: (dict(v) if isinstance(v, dict) else np.array(v)) for k, v in toy.fine_reach_demos(1, seed=3)[0].items()}
    arr = ep[field][key] if key is not None else ep[field]
    arr[(step, 0) if arr.ndim > 1 else step] = value  # one value
    return ep


def params_of(model: Any) -> dict[str, th.Tensor]:
    return {k: v.clone() for k, v in model.policy.state_dict().items()}


def assert_same(a: Any, b: Any, path: str = "") -> None:
    """Exact, recursive equality of what a save and a load produce (arrays and tensors bit for bit)."""
    if isinstance(a, np.ndarray):
        assert isinstance(b, np.ndarray) and a.dtype == b.dtype and a.shape == b.shape, path
        np.testing.assert_array_equal(a, b, err_msg=path)
    elif isinstance(a, th.Tensor):
        assert isinstance(b, th.Tensor) and a.dtype == b.dtype, path
        assert th.equal(a.cpu(), b.cpu()), path
    elif isinstance(a, dict):
        assert isinstance(b, dict) and list(a) == list(b), (path, list(a), list(b))
        for key in a:
            assert_same(a[key], b[key], f"{path}[{key!r}]")
    elif isinstance(a, list | tuple | collections.deque):
        assert type(a) is type(b) and len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            assert_same(x, y, f"{path}[{i}]")
    elif isinstance(a, spaces.Space):
        assert a == b, path
    elif isinstance(a, float) and np.isnan(a):
        assert isinstance(b, float) and np.isnan(b), path
    elif isinstance(a, RowWeights | TransitionStore) or type(a).__module__.startswith("sb3_c2f"):
        assert type(a) is type(b), path
        assert_same(vars(a), vars(b), path)
    elif callable(a) and not isinstance(a, type):  # schedules: same function of progress
        assert type(a) is type(b), path
        for p in (1.0, 0.5, 0.0):
            assert a(p) == b(p), path
    else:
        assert a == b, (path, a, b)


# --- demonstrations and datasets -----------------------------------------------------------------------


@pytest.mark.parametrize(
    ("field", "step", "value", "where"),
    [
        ("observations", 4, np.nan, "observations"),
        ("observations", 0, -np.inf, "observations"),
        ("actions", 2, np.inf, "actions"),
        ("rewards", 7, np.nan, "rewards"),
    ],
)
def test_non_finite_demos_are_rejected_with_episode_key_and_step(field, step, value, where):
    episodes = [toy.fine_reach_demos(1, seed=0)[0], bad_episode(field, step, value)]
    message = rf"^Episode 1: {where} hold a non-finite value .* at step {step} \(1 in all\)"
    with pytest.raises(ValueError, match=message):
        CQN("MlpPolicy", TASK, demonstrations=episodes, **tiny())


def test_non_finite_datasets_are_rejected_before_anything_is_added(tmp_path):
    good, bad = toy.fine_reach_demos(1, seed=0)[0], bad_episode("rewards", 5)
    # A dataset file: save_episodes refuses to write it, and a file written by hand is refused when read.
    with pytest.raises(ValueError, match="Episode 1: rewards .* step 5"):
        save_episodes(tmp_path / "bad.npz", [good, bad])
    arrays = {"format_version": np.array(1), "n_episodes": np.array(2)}
    for i, ep in enumerate([good, bad]):
        arrays.update({f"ep{i}/{k}": np.asarray(v) for k, v in ep.items() if k not in ("infos", "seed")})
    np.savez(tmp_path / "handmade.npz", **arrays)
    model = CQN("MlpPolicy", TASK, **tiny())
    with pytest.raises(ValueError, match="Episode 1: rewards .* step 5"):
        model.add_demonstrations(str(tmp_path / "handmade.npz"), as_demos=False)
    # Nothing went in, not even the good episode before the bad one.
    assert model.replay_buffer.size() == 0 and model.replay_buffer.n_demo_rows == 0
    # Dict observations name the key.
    env = TinyImageEnv(dict_obs=True)
    t = 6
    dict_ep = {
        "observations": {
            "front": np.zeros((t + 1, 36, 36, 3), np.uint8),
            "wrist": np.zeros((t + 1, 36, 36, 3), np.uint8),
            "proprio": np.zeros((t + 1, 4), np.float32),
        },
        "actions": np.zeros((t, 2), np.float32),
        "rewards": np.zeros(t, np.float32),
        "terminations": np.eye(t, dtype=bool)[-1],
        "truncations": np.zeros(t, bool),
    }
    dict_ep["observations"]["proprio"][3, 1] = np.nan
    kwargs = tiny(policy_kwargs={"net_arch": [8], "features_extractor_kwargs": {"cnn_channels": (4, 4, 4, 4)}})
    with pytest.raises(ValueError, match=r"Episode 0: observations\['proprio'\] hold a non-finite value .* at step 3"):
        CQN("MultiInputPolicy", env, demonstrations=[dict_ep], **kwargs)


def test_pretrain_validates_the_number_of_updates():
    model = CQN("MlpPolicy", TASK, **tiny())  # no data: a bad count is still reported as such
    for bad in (-5, 0, 2.5, True, "10", None):
        with pytest.raises(ValueError, match=r"pretrain\(\): gradient_steps must be a positive int, got"):
            model.pretrain(bad)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="batch_size must be a positive int, got -1"):
        model.pretrain(3, batch_size=-1)
    with pytest.raises(RuntimeError, match="needs data"):
        model.pretrain(3)
    model.add_demonstrations(toy.fine_reach_demos(1))
    model.pretrain(np.int64(2))
    assert model._n_updates == 2


def test_q_value_names_the_expected_shapes():
    model = CQN("MlpPolicy", TASK, **tiny())
    obs = np.stack([model.observation_space.sample() for _ in range(3)])
    assert model.q_value(obs, np.zeros((3, 2))).shape == (3,)
    assert model.q_value(obs[0], np.zeros(2)).shape == (1,)
    with pytest.raises(ValueError, match=r"actions have shape \(3, 5\); for 3 observations they must .* \(3, 2\)"):
        model.q_value(obs, np.zeros((3, 5)))
    with pytest.raises(ValueError, match=r"actions have shape \(2, 2\); for 3 observations .* \(3, 2\)"):
        model.q_value(obs, np.zeros((2, 2)))
    with pytest.raises(ValueError, match=r"actions have shape \(3,\); for 1 observation .* \(1, 2\) or \(2,\)"):
        model.q_value(obs[0], np.zeros(3))
    with pytest.raises(ValueError, match=r"nan in actions \(row 1, 1 value\); actions must be finite"):
        model.q_value(obs, np.array([[0, 0], [np.nan, 0], [0, 0]]))
    with pytest.raises(ValueError, match="Unexpected observation shape"):  # SB3's own check of observations
        model.q_value(obs[:, :4], np.zeros((3, 2)))


# --- acting and training ---------------------------------------------------------------------------------


@pytest.mark.parametrize("algo", ALGOS)
def test_predict_rejects_non_finite_observations(algo):
    model = algo("MlpPolicy", TASK, **tiny())
    obs = np.zeros((2, 6), np.float32)
    obs[1, 4] = np.nan
    with pytest.raises(ValueError, match=r"predict\(\): nan in the observation \(row 1, 1 value\)"):
        model.predict(obs)
    obs[1, 4] = np.inf
    with pytest.raises(ValueError, match=r"inf in the observation.*VecCheckNan"):
        model.predict(obs, deterministic=True)
    with pytest.raises(ValueError, match="check_finite must be one of"):
        algo("MlpPolicy", TASK, check_finite="ignore", **tiny())
    # Opt-in: warn once and act, as VecCheckNan(raise_exception=False) does.
    lenient = algo("MlpPolicy", TASK, check_finite="warn", **tiny())
    with pytest.warns(UserWarning, match="inf in the observation"):
        action, _ = lenient.predict(obs)
    assert action.shape == (2, 2)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        lenient.predict(obs)  # warned once
    # Dict observations: the key is named; integer images are always finite.
    env = TinyImageEnv(dict_obs=True)
    kwargs = tiny(policy_kwargs={"net_arch": [8], "features_extractor_kwargs": {"cnn_channels": (4, 4, 4, 4)}})
    pixel = algo("MultiInputPolicy", env, **kwargs)
    dict_obs, _ = env.reset(seed=0)
    pixel.predict(dict_obs)
    dict_obs["proprio"][2] = np.nan
    with pytest.raises(ValueError, match=r"nan in the observation\['proprio'\]"):
        pixel.predict(dict_obs)


def test_replay_buffer_rejects_non_finite_transitions():
    space = spaces.Box(-1, 1, (3,), np.float32)
    act = spaces.Box(-1, 1, (2,), np.float32)
    buf = DemoReplayBuffer(50, space, act, device="cpu", n_envs=2)

    def add(obs_nan=False, next_nan=False, act_inf=False, rew_nan=False):
        obs, nxt = np.zeros((2, 3), np.float32), np.zeros((2, 3), np.float32)
        action, reward = np.zeros((2, 2), np.float32), np.zeros(2, np.float32)
        obs[1, 0] = np.nan if obs_nan else 0
        nxt[0, 2] = np.nan if next_nan else 0
        action[1, 1] = np.inf if act_inf else 0
        reward[0] = np.nan if rew_nan else 0
        buf.add(obs, nxt, action, reward, np.zeros(2, bool), [{}, {}])

    add()
    add()
    for kwargs, text in (
        ({"obs_nan": True}, r"in observations of env 1 \(step 2 of its episode, 1 value\).*came from the env"),
        ({"next_nan": True}, r"in next_observations of env 0 \(step 2"),
        ({"act_inf": True}, r"in actions of env 1 .*came from the policy"),
        ({"rew_nan": True}, r"in rewards of env 0"),
    ):
        with pytest.raises(ValueError, match=text):
            add(**kwargs)
    assert buf.size() == 4  # nothing of the rejected transitions was stored
    lenient = DemoReplayBuffer(50, space, act, device="cpu", n_envs=2, check_finite="warn")
    buf = lenient
    with pytest.warns(UserWarning, match="in rewards of env 0"):
        add(rew_nan=True)
    add(rew_nan=True)  # warned once; stored, as VecCheckNan passes values on
    assert lenient.size() == 4 and np.isnan(lenient.online.rewards[[0, 2]]).all()


class NaNRewardEnv(gym.Wrapper):
    """FineReach whose reward turns NaN from a given step on."""

    def __init__(self, at: int) -> None:
        super().__init__(gym.make(TASK))
        self.at, self.t = at, 0

    def step(self, action: Any) -> Any:
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.t += 1
        return obs, (np.nan if self.t >= self.at else reward), terminated, truncated, info


def test_non_finite_rewards_from_the_env_stop_learn_at_the_buffer():
    model = CQN("MlpPolicy", NaNRewardEnv(at=30), **tiny())
    with pytest.raises(ValueError, match="in rewards of env 0 .*came from the env"):
        model.learn(60)
    assert model.replay_buffer.size() == 29  # the first bad transition was refused


@pytest.mark.parametrize("algo", ALGOS)
def test_non_finite_loss_stops_training_before_the_optimizer_step(algo, tmp_path):
    model = algo("MlpPolicy", TASK, **tiny(learning_starts=10))
    model.learn(30)
    model.save(tmp_path / "ckpt")
    before, optim = params_of(model), copy.deepcopy(model.policy.optimizer.state_dict())
    n = model._n_updates
    # Data that check_finite="warn" would have let in: every reward NaN.
    model.replay_buffer.online.rewards[:] = np.nan
    with pytest.raises(NonFiniteLossError) as info:
        model.train(gradient_steps=3, batch_size=8)
    err = info.value
    assert err.update == n + 1 and np.isnan(err.terms["critic_loss"]) and "bc_loss" in err.terms
    assert err.last_checkpoint == str(tmp_path / "ckpt.zip")
    text = str(err)
    assert f"Non-finite loss at update {n + 1} (loss=nan, critic_loss=nan, bc_loss=" in text
    assert f"hold the weights after update {n}" in text and f"Last checkpoint: {tmp_path / 'ckpt.zip'}" in text
    # Nothing was written: the networks and the optimizer are those of update n, the count too.
    after = model.policy.state_dict()
    assert all(th.equal(before[k], after[k]) for k in before)
    assert_same(model.policy.optimizer.state_dict(), optim, "optimizer")
    assert model._n_updates == n


def test_non_finite_loss_in_the_middle_of_a_call_counts_the_good_updates():
    model = CQN("MlpPolicy", TASK, **tiny(learning_starts=10))
    model.learn(20)
    n = model._n_updates
    sample, calls = model.replay_buffer.sample, [0]

    def poisoned(*args: Any, **kwargs: Any) -> Any:
        calls[0] += 1
        batch = sample(*args, **kwargs)
        if calls[0] == 3:
            batch.rewards[0] = float("nan")
        return batch

    model.replay_buffer.sample = poisoned  # type: ignore[method-assign]
    with pytest.raises(NonFiniteLossError, match=f"update {n + 3} .*Last checkpoint: none"):
        model.train(gradient_steps=5, batch_size=8)
    assert model._n_updates == n + 2


def test_deferred_check_on_accelerators_keeps_the_weights_finite(monkeypatch):
    """The accelerator path (flags read once per train() call), run on the CPU."""
    model = CQN("MlpPolicy", TASK, **tiny(learning_starts=10))
    model.learn(20)
    n = model._n_updates
    sample, calls = model.replay_buffer.sample, [0]

    def poisoned(*args: Any, **kwargs: Any) -> Any:
        calls[0] += 1
        batch = sample(*args, **kwargs)
        if calls[0] == 2:
            batch.rewards[:] = float("nan")
        return batch

    model.replay_buffer.sample = poisoned  # type: ignore[method-assign]
    monkeypatch.setattr(model._loss_guard, "deferred", True)  # as on an accelerator
    with pytest.raises(NonFiniteLossError, match=f"update {n + 2} .*gradients were zeroed on the device"):
        model.train(gradient_steps=4, batch_size=8)
    monkeypatch.undo()
    assert model._n_updates == n + 4
    assert all(th.isfinite(p).all() for p in model.policy.parameters())


def test_warn_mode_lets_nan_rewards_in_and_the_loss_check_stops_learn():
    model = CQN("MlpPolicy", NaNRewardEnv(at=25), check_finite="warn", **tiny(learning_starts=20))
    with pytest.warns(UserWarning, match="in rewards"), pytest.raises(NonFiniteLossError, match="Non-finite loss"):
        model.learn(200)
    assert all(th.isfinite(p).all() for p in model.policy.parameters())


# --- persistence -------------------------------------------------------------------------------------------


def _trained(algo: type, tmp_path: Path, **kwargs: Any) -> Any:
    env = gym.make(TASK, frame_stack=2)
    model = algo(
        "MlpPolicy",
        env,
        demonstrations=toy.fine_reach_demos(2),
        n_steps=3,
        seed=0,
        **tiny(learning_starts=10, buffer_size=60, **kwargs),
    )
    model.learn(90)  # past the ring's capacity: overwritten rows, links and weights
    return model


@pytest.mark.parametrize("algo", ALGOS)
def test_model_round_trip_keeps_every_field_and_prediction(algo, tmp_path):
    model = _trained(algo, tmp_path)
    model.save(tmp_path / "model")
    loaded = algo.load(tmp_path / "model", env=gym.make(TASK, frame_stack=2))
    excluded = set(model._excluded_save_params())
    fields = [k for k in vars(model) if k not in excluded]
    assert {"sb3_c2f_version", "env_id", "n_sim_errors", "check_finite", "frame_stack"} <= set(fields)
    for name in fields:
        if name == "_last_obs":  # set_env(force_reset=True) drops it, as in SB3, so that learn() resets
            continue
        assert_same(getattr(model, name), getattr(loaded, name), name)
    assert loaded._last_obs is None
    assert_same(model.policy.state_dict(), loaded.policy.state_dict(), "policy")
    assert_same(model.policy.optimizer.state_dict(), loaded.policy.optimizer.state_dict(), "optimizer")
    assert loaded.last_checkpoint == str(tmp_path / "model.zip")  # SB3 read "model" as model.zip
    obs = np.stack([model.observation_space.sample() for _ in range(4)])
    np.testing.assert_array_equal(model.predict(obs, deterministic=True)[0], loaded.predict(obs, deterministic=True)[0])
    th.manual_seed(1)
    stochastic = model.predict(obs)[0]
    th.manual_seed(1)
    np.testing.assert_array_equal(stochastic, loaded.predict(obs)[0])
    acts = model.predict(obs, deterministic=True)[0]
    np.testing.assert_array_equal(model.q_value(obs, acts), loaded.q_value(obs, acts))


def test_replay_buffer_round_trip_keeps_stores_bookkeeping_and_sampling(tmp_path):
    model = _trained(CQN, tmp_path, relabel_successes=True)
    buf = model.replay_buffer
    assert buf.frame_stack == 2 and buf.n_steps == 3 and buf.online.full  # the ring wrapped
    # A relabelled success and an episode in progress, so that their bookkeeping is not trivially empty.
    obs, act = np.zeros((1, 12), np.float32), np.zeros((1, 2), np.float32)
    for t in range(3):
        buf.add(obs + t, obs + t + 1, act, np.ones(1, np.float32), np.array([t == 2]), [{"is_success": t == 2}])
    buf.add(obs, obs + 1, act, np.zeros(1, np.float32), np.array([False]), [{}])
    assert buf.n_relabelled >= 1 and buf._episode_rows[0]
    model.save_replay_buffer(tmp_path / "buffer")
    fresh = CQN("MlpPolicy", gym.make(TASK, frame_stack=2), n_steps=3, **tiny(buffer_size=60))
    fresh.load_replay_buffer(tmp_path / "buffer.pkl")
    loaded = fresh.replay_buffer
    assert_same(vars(buf), vars(loaded), "buffer")  # both stores, weights and block sums bit for bit
    for seed in (0, 1):
        np.random.seed(seed)
        a = buf.sample(16)
        np.random.seed(seed)
        b = loaded.sample(16)
        for x, y in zip(a, b, strict=True):
            assert th.equal(x, y)
    # The episode in progress continues in both alike.
    for b in (buf, loaded):
        b.add(obs + 1, obs + 2, act, np.ones(1, np.float32), np.array([True]), [{"is_success": True}])
    assert_same(vars(buf), vars(loaded), "buffer after add")


def test_benchmark_checkpoint_round_trip(tmp_path):
    spec = RunSpec(TASK, "cqn", 0, 200, 50, 2, 50, str(tmp_path / "demos.npz"), str(tmp_path / "out"))
    hyper = {"policy": "MlpPolicy", **tiny(learning_starts=10)}
    demos = toy.fine_reach_demos(2)
    model = algos.build_model("cqn", gym.make(TASK), hyper, demos, seed=0, budget=200)
    model.learn(60)
    run = RunState(spec)
    run.checkpoint(model)
    state = read_json(run.ckpt_dir / "latest.json")
    assert state["timesteps"] == 60 and state["task"] == TASK and state["sb3_c2f_version"] == utils.package_version()
    assert model.last_checkpoint == str(run.ckpt_dir / "60" / "model.zip")
    # Resume as run_one does.
    check_checkpoint(state, spec, run.ckpt_dir)
    loaded = algos.load_model("cqn", run.ckpt_dir / "60" / "model.zip", gym.make(TASK), device="cpu")
    loaded.load_replay_buffer(run.ckpt_dir / "60" / "replay_buffer.pkl")
    for name in [k for k in vars(model) if k not in set(model._excluded_save_params()) and k != "_last_obs"]:
        assert_same(getattr(model, name), getattr(loaded, name), name)
    assert_same(model.policy.state_dict(), loaded.policy.state_dict(), "policy")
    assert_same(vars(model.replay_buffer), vars(loaded.replay_buffer), "buffer")
    obs = np.stack([model.observation_space.sample() for _ in range(3)])
    np.testing.assert_array_equal(model.predict(obs, deterministic=True)[0], loaded.predict(obs, deterministic=True)[0])
    # Another version's checkpoint, or another run's, is refused with the fix.
    with pytest.raises(ValueError, match=r"written by sb3-c2f 0\.0\.1.*delete .*checkpoint"):
        check_checkpoint({**state, "sb3_c2f_version": "0.0.1"}, spec, run.ckpt_dir)
    with pytest.raises(ValueError, match="belongs to task 'C2F/MW-drawer-open-v3'"):
        check_checkpoint({**state, "task": "C2F/MW-drawer-open-v3"}, spec, run.ckpt_dir)
    with pytest.warns(UserWarning, match="no sb3-c2f version stamp"):
        check_checkpoint({k: v for k, v in state.items() if k != "sb3_c2f_version"}, spec, run.ckpt_dir)


_KILL_SCRIPT = textwrap.dedent(
    """
    import io, json, os, sys, time
    import numpy as np
    import torch as th
    th.set_num_threads(1)
    import c2f_envs.toy as toy
    from sb3_c2f import CQN

    what, path = sys.argv[1], sys.argv[2]
    model = CQN("MlpPolicy", "C2F/FineReach-v0", learning_starts=10, batch_size=8, demo_batch_size=8,
                buffer_size=300, policy_kwargs={"net_arch": [16, 16]}, demonstrations=toy.fine_reach_demos(2), seed=0)
    model.learn(40)
    save = model.save if what == "model" else model.save_replay_buffer
    save(path)
    obs = np.linspace(-1, 1, 6, dtype=np.float32)
    print(json.dumps({"action": model.predict(obs, deterministic=True)[0].tolist(),
                      "rows": model.replay_buffer.size(), "demo_rows": model.replay_buffer.n_demo_rows}), flush=True)
    model.learn(60, reset_num_timesteps=False)  # a different model and buffer, about to be saved over the first

    class Stalling(io.BufferedWriter):
        # A file that stalls once its first kilobyte reached the disk: the writer gets killed mid-write.
        written = 0
        def write(self, data):
            n = super().write(data)
            self.written += n
            if self.written > 1000:
                self.flush()
                print("WRITING", flush=True)
                time.sleep(600)
            return n

    os.fdopen = lambda fd, *args, **kwargs: Stalling(io.FileIO(fd, "w"))  # what atomic_write opens
    save(path)
    """
)


@pytest.mark.parametrize("what", ["model", "buffer"])
def test_kill_9_during_save_leaves_the_previous_file_loadable(what, tmp_path):
    path = tmp_path / ("model.zip" if what == "model" else "buffer.pkl")
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.Popen(
        [sys.executable, "-c", _KILL_SCRIPT, what, str(path)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        cwd=ROOT,
    )
    try:
        line = proc.stdout.readline()  # type: ignore[union-attr]
        assert line, proc.stderr.read()[-3000:]  # type: ignore[union-attr]
        first = json.loads(line)
        assert proc.stdout.readline().strip() == "WRITING"  # type: ignore[union-attr]
        temps = list(tmp_path.glob(f".{path.name}.{proc.pid}.*.tmp"))
        assert len(temps) == 1 and temps[0].stat().st_size > 1000  # a partial new file exists
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.kill()
        proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    obs = np.linspace(-1, 1, 6, dtype=np.float32)
    if what == "model":
        model = CQN.load(path, env=gym.make(TASK))
        assert model.predict(obs, deterministic=True)[0].tolist() == first["action"]
        assert model.num_timesteps == 40
    else:
        model = CQN("MlpPolicy", TASK, **tiny(buffer_size=300))
        model.load_replay_buffer(path)
        assert model.replay_buffer.size() == first["rows"] and model.replay_buffer.n_demo_rows == first["demo_rows"]
    # The next save of the same path removes the dead writer's temp file.
    (model.save if what == "model" else model.save_replay_buffer)(path)
    assert not list(tmp_path.glob("*.tmp"))


class _FullDisk(io.BufferedWriter):
    """A file on a disk that fills up after 500 bytes."""

    def write(self, data: Any) -> int:
        if self.tell() + len(memoryview(data).cast("B")) > 500:
            raise OSError(errno.ENOSPC, "No space left on device")
        return super().write(data)


# zipfile's finaliser retries the write on the full disk and fails again, harmlessly.
@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")
def test_full_disk_during_save_leaves_the_previous_file_intact(tmp_path, monkeypatch):
    model = CQN("MlpPolicy", TASK, demonstrations=toy.fine_reach_demos(1), **tiny(learning_starts=10))
    model.learn(20)
    model.save(tmp_path / "model.zip")
    model.save_replay_buffer(tmp_path / "buffer.pkl")
    save_episodes(tmp_path / "demos.npz", toy.fine_reach_demos(1))
    saved = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    model.learn(10, reset_num_timesteps=False)
    monkeypatch.setattr(os, "fdopen", lambda fd, *args, **kwargs: _FullDisk(io.FileIO(fd, "w")))
    for name, save in (
        ("model.zip", lambda p: model.save(p)),
        ("buffer.pkl", lambda p: model.save_replay_buffer(p)),
        ("demos.npz", lambda p: save_episodes(p, toy.fine_reach_demos(2))),
    ):
        with pytest.raises(OSError, match=r"No space left on device\. Nothing was replaced .*is intact"):
            save(tmp_path / name)
    monkeypatch.undo()
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == saved  # unchanged, no temp files
    assert CQN.load(tmp_path / "model.zip").num_timesteps == 20


def test_file_size_limit_in_a_subprocess_leaves_the_previous_file_intact(tmp_path):
    """A real kernel-level write failure (EFBIG under RLIMIT_FSIZE), as a full disk gives ENOSPC."""
    path = tmp_path / "model.zip"
    script = textwrap.dedent(
        """
        import resource, signal, sys
        import torch as th
        th.set_num_threads(1)
        from sb3_c2f import CQN
        small = CQN("MlpPolicy", "C2F/FineReach-v0", buffer_size=100, policy_kwargs={"net_arch": [8]})
        small.save(sys.argv[1])
        big = CQN("MlpPolicy", "C2F/FineReach-v0", buffer_size=100, policy_kwargs={"net_arch": [512, 512]})
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # get EFBIG instead of being killed
        resource.setrlimit(resource.RLIMIT_FSIZE, (200_000, 200_000))
        try:
            big.save(sys.argv[1])
        except OSError as exc:
            print("ERROR", exc)
        """
    )
    result = subprocess.run(
        [sys.executable, "-c", script, str(path)], capture_output=True, text=True, timeout=120, cwd=ROOT
    )
    assert result.returncode == 0, result.stderr[-2000:]
    assert "ERROR [Errno 27]" in result.stdout and "Nothing was replaced" in result.stdout
    assert CQN.load(path).policy_kwargs["net_arch"] == [8]
    assert not list(tmp_path.glob("*.tmp"))


def test_files_of_another_version_or_env_are_refused(tmp_path, monkeypatch):
    model = CQN("MlpPolicy", TASK, **tiny())
    model.save(tmp_path / "model.zip")
    model.save_replay_buffer(tmp_path / "buffer.pkl")
    # Another env: same spaces, another task; other spaces.
    with pytest.raises(ValueError, match=r"holds a model of 'C2F/FineReach-v0', but the env given is 'C2F/FineReachC"):
        CQN.load(tmp_path / "model.zip", env=gym.make("C2F/FineReachCopy-v0"))
    with pytest.raises(ValueError, match="holds a model of C2F/FineReach-v0 whose spaces differ"):
        CQN.load(tmp_path / "model.zip", env=gym.make("C2F/FineReach-v0", dim=3))
    other = CQN("MlpPolicy", "C2F/FineReachCopy-v0", **tiny())
    with pytest.raises(ValueError, match="holds transitions of 'C2F/FineReach-v0', this model learns 'C2F/FineRe"):
        other.load_replay_buffer(tmp_path / "buffer.pkl")
    wider = CQN("MlpPolicy", gym.make(TASK, dim=3), **tiny())  # same id, other spaces
    with pytest.raises(ValueError, match="was built for the observation_space Box"):
        wider.load_replay_buffer(tmp_path / "buffer.pkl")
    # Another package version.
    for module in ("persistence", "buffers"):  # where the stamps are written
        monkeypatch.setattr(f"sb3_c2f.common.{module}.package_version", lambda: "0.0.1")
    model.save(tmp_path / "old.zip")
    model.save_replay_buffer(tmp_path / "old.pkl")
    monkeypatch.undo()
    with pytest.raises(ValueError, match=r"was written by sb3-c2f 0\.0\.1, this is .*pip install sb3-c2f==0\.0\.1"):
        CQN.load(tmp_path / "old.zip")
    with pytest.raises(ValueError, match=r"This replay buffer was written by sb3-c2f 0\.0\.1"):
        model.load_replay_buffer(tmp_path / "old.pkl")
    # A file without a stamp (written before stamps existed) loads with a warning.
    with zipfile.ZipFile(tmp_path / "model.zip") as src, zipfile.ZipFile(tmp_path / "unstamped.zip", "w") as dst:
        for item in src.namelist():
            data = src.read(item)
            if item == "data":
                content = json.loads(data)
                del content["sb3_c2f_version"]
                data = json.dumps(content).encode()
            dst.writestr(item, data)
    with pytest.warns(UserWarning, match="carries no sb3-c2f version stamp"):
        CQN.load(tmp_path / "unstamped.zip")
    # A file cut off mid-write by a non-atomic writer.
    (tmp_path / "cut.zip").write_bytes((tmp_path / "model.zip").read_bytes()[:3000])
    with pytest.raises(ValueError, match="is not a complete model file .*cut off"):
        CQN.load(tmp_path / "cut.zip")


# --- memory and file permissions ------------------------------------------------------------------------------


def test_a_buffer_larger_than_memory_fails_at_construction_naming_the_bytes(monkeypatch, tmp_path):
    image = spaces.Box(0, 255, (3, 84, 84), np.uint8)
    act = spaces.Box(-1, 1, (7,), np.float32)
    layouts = frame_layouts(image, 1)
    per_row = TransitionStore.planned_nbytes(1000, layouts, 7) / 1000
    available = utils.available_memory()
    assert available is not None
    rows = int(available / per_row) + 1  # online and demo store together: about twice the memory
    need = 2 * TransitionStore.planned_nbytes(rows, layouts, 7)
    with pytest.raises(MemoryError, match=rf"needs {need:,} bytes .* only [\d,]+ bytes .* memory_check='warn'"):
        DemoReplayBuffer(rows, image, act, device="cpu")
    # "warn" keeps the former behaviour, "off" says nothing (memory made scarce so that both build small).
    monkeypatch.setattr("sb3_c2f.common.stores.available_memory", lambda: 1000)
    with pytest.warns(UserWarning, match="needs 4,"):
        DemoReplayBuffer(50, image, act, device="cpu", memory_check="warn")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        DemoReplayBuffer(50, image, act, device="cpu", memory_check="off")
    with pytest.raises(ValueError, match="memory_check must be one of"):
        DemoReplayBuffer(50, image, act, device="cpu", memory_check="maybe")
    # An algorithm checks at construction; a model being loaded (for inference, or before its buffer is
    # loaded) only warns for the empty buffer it builds.
    monkeypatch.undo()
    model = CQN("MlpPolicy", TASK, **tiny())
    model.save(tmp_path / "model.zip")
    monkeypatch.setattr("sb3_c2f.common.stores.available_memory", lambda: 1000)
    with pytest.raises(MemoryError, match="needs"):
        CQN("MlpPolicy", TASK, **tiny())
    with pytest.warns(UserWarning, match="needs"):
        loaded = CQN.load(tmp_path / "model.zip")
    assert "memory_check" not in loaded.replay_buffer_kwargs
    # The planned size is what the stores allocate.
    state, stacked = spaces.Box(-1, 1, (47,), np.float32), spaces.Box(0, 255, (6, 8, 8), np.uint8)
    for space, k in ((image, 1), (state, 1), (stacked, 2)):
        buf = DemoReplayBuffer(130, space, act, device="cpu", frame_stack=k, memory_check="off")
        assert buf.online.nbytes == TransitionStore.planned_nbytes(130, buf.layouts, 7)


def test_default_state_buffer_is_small():
    """CI and the tests build 1,000,000-row state buffers (the default): the check must pass them."""
    state = spaces.Box(-1, 1, (47,), np.float32)
    need = 2 * TransitionStore.planned_nbytes(1_000_000, frame_layouts(state, 1), 8)
    assert need < 1.0e9  # ~0.9 GB (committed only as rows are written)
    model = CQN("MlpPolicy", TASK, policy_kwargs={"net_arch": [8]})
    assert model.replay_buffer.online.capacity == 1_000_000


def test_atomic_write_uses_umask_permissions_and_keeps_existing_ones(tmp_path):
    old = os.umask(0o022)
    try:
        path = atomic_write(tmp_path / "a", "bin", lambda f: f.write(b"x"))
        assert path.name == "a.bin" and stat.S_IMODE(path.stat().st_mode) == 0o644
        os.umask(0o077)
        assert stat.S_IMODE(atomic_write(tmp_path / "b.bin", "bin", lambda f: f.write(b"x")).stat().st_mode) == 0o600
        os.chmod(path, 0o640)
        atomic_write(path, "bin", lambda f: f.write(b"y"))
        assert stat.S_IMODE(path.stat().st_mode) == 0o640 and path.read_bytes() == b"y"
    finally:
        os.umask(old)
    # A temp file of a dead writer is removed by the next write; one of a live writer is left alone.
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    stale = tmp_path / f".a.bin.{int(dead.stdout)}.xyz.tmp"
    live = tmp_path / f".a.bin.{os.getppid()}.xyz.tmp"
    stale.write_bytes(b"partial")
    live.write_bytes(b"partial")
    atomic_write(path, "bin", lambda f: f.write(b"z"))
    assert not stale.exists() and live.exists()
