"""The demo-augmented replay buffer: n-step returns, stores, batches, demo flags, sampling, frame stacks."""

from __future__ import annotations

import pickle
import warnings
from copy import deepcopy

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from stable_baselines3.common.buffers import BaseBuffer, DictReplayBuffer, ReplayBuffer
from stable_baselines3.common.vec_env import DummyVecEnv, VecTransposeImage

from c2f_envs.frame_stack import FrameStack
from sb3_c2f.common.buffers import DemoDictReplayBuffer, DemoReplayBuffer, env_frame_stack
from sb3_c2f.common.stores import RowWeights

OBS = spaces.Box(-np.inf, np.inf, shape=(1,), dtype=np.float32)
ACT = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)


def make_buffer(size=100, n_envs=1, **kwargs) -> DemoReplayBuffer:
    return DemoReplayBuffer(size, OBS, ACT, device="cpu", n_envs=n_envs, **kwargs)


def episode(t, start=0.0, success=True, reward_scale=1.0):
    obs = np.arange(t + 1, dtype=np.float32).reshape(-1, 1) + start
    terms = np.zeros(t, dtype=bool)
    terms[-1] = success
    truncs = np.zeros(t, dtype=bool)
    truncs[-1] = not success
    return {
        "observations": obs,
        "actions": np.zeros((t, 1), dtype=np.float32),
        "rewards": (np.arange(t, dtype=np.float32) + 1) * reward_scale,
        "terminations": terms,
        "truncations": truncs,
        "infos": {"is_success": terms.copy()},
    }


def add_steps(buf, rewards, dones, timeouts=None, successes=None, start=0):
    timeouts = timeouts or [False] * len(rewards)
    successes = successes or [False] * len(rewards)
    for i, (r, d, to, s) in enumerate(zip(rewards, dones, timeouts, successes, strict=True)):
        buf.add(
            np.array([[start + i]], dtype=np.float32),
            np.array([[start + i + 1]], dtype=np.float32),
            np.zeros((1, 1), dtype=np.float32),
            np.array([r], dtype=np.float32),
            np.array([d]),
            [{"TimeLimit.truncated": to, "is_success": s}],
        )


# --- n-step returns and the two stores ---------------------------------------------------------------
def test_n_step_returns_against_hand_computation():
    gamma = 0.9
    buf = make_buffer(n_steps=3, gamma=gamma, demo_fraction=0)
    # Episode A: 4 steps ending in a termination; episode B: 2 steps ending in a time-limit truncation.
    add_steps(buf, [1, 2, 3, 4], [False, False, False, True])
    add_steps(buf, [5, 6], [False, True], timeouts=[False, True], start=10)
    returns, last, steps = buf.online.n_step_indices(np.arange(6), 3, gamma)
    np.testing.assert_allclose(
        returns,
        [1 + 0.9 * 2 + 0.81 * 3, 2 + 0.9 * 3 + 0.81 * 4, 3 + 0.9 * 4, 4, 5 + 0.9 * 6, 6],
        rtol=1e-6,
    )
    assert last.tolist() == [2, 3, 3, 3, 5, 5]
    assert steps.tolist() == [3, 3, 2, 1, 2, 1]
    # Termination stops bootstrapping; truncation does not.
    assert buf.online.terminations[last].tolist() == [False, True, True, True, False, False]


def test_sample_fields_and_discounts():
    buf = make_buffer(n_steps=2, gamma=0.5, demo_fraction=0)
    add_steps(buf, [1, 1, 1], [False, False, True])
    batch = buf.sample(64)
    obs = batch.observations.numpy().ravel()
    # Rows from obs 0 and 1 span 2 steps (discount 0.25), the window from obs 1 ends in the termination;
    # the row from obs 2 spans 1 step and is terminal.
    expected = {0: (2, 1.5, 0.0, 0.25), 1: (3, 1.5, 1.0, 0.25), 2: (3, 1.0, 1.0, 0.5)}
    for o, nxt, r, d, g in zip(
        obs,
        batch.next_observations.numpy().ravel(),
        batch.rewards.numpy().ravel(),
        batch.dones.numpy().ravel(),
        batch.discounts.numpy().ravel(),
        strict=True,
    ):
        assert (nxt, r, d, g) == expected[int(o)]
    assert set(obs.tolist()) == {0, 1, 2}


def test_multi_env_transitions_follow_their_own_episode():
    buf = make_buffer(n_envs=2, n_steps=2, gamma=1.0, demo_fraction=0)
    for t in range(3):
        buf.add(
            np.array([[t], [100 + t]], dtype=np.float32),
            np.array([[t + 1], [101 + t]], dtype=np.float32),
            np.zeros((2, 1), dtype=np.float32),
            np.array([1.0, 10.0], dtype=np.float32),
            np.array([False, False]),
            [{}, {}],
        )
    returns, last, _ = buf.online.n_step_indices(np.array([0, 1]), 2, 1.0)
    assert returns.tolist() == [2.0, 20.0]
    assert buf.online.next_observations[last].ravel().tolist() == [2.0, 102.0]


def test_demo_store_survives_wrap_around():
    buf = make_buffer(size=10, demo_fraction=0.5)
    buf.add_episodes([episode(5, start=1000.0)])
    add_steps(buf, [0.0] * 50, [False] * 50)
    assert buf.online.full and buf.n_demo_rows == 5
    batch = buf.sample(8)
    demo_obs = batch.observations[batch.is_demo].numpy().ravel()
    assert len(demo_obs) == 4 and (demo_obs >= 1000).all()
    # The demo rows were overwritten in the online store, not in the demo store.
    assert (buf.online.observations < 1000).all() and not buf.online.is_demo.any()


def test_overwritten_rows_are_unlinked():
    buf = make_buffer(size=4, n_steps=3, gamma=1.0, demo_fraction=0)
    add_steps(buf, [1.0] * 6, [False] * 6)  # one long episode wrapping a 4-row store
    # Row 1 (obs 5) is the newest; its successor would be row 2, which holds the older obs 2.
    _, last, steps = buf.online.n_step_indices(np.array([1]), 3, 1.0)
    assert steps.tolist() == [1] and last.tolist() == [1]


def test_fifty_fifty_batches_and_empty_stores():
    buf = make_buffer(demo_fraction=0.5)
    with pytest.raises(RuntimeError, match="no transitions"):
        buf.sample(16)
    buf.add_episodes([episode(5, start=100.0)])
    add_steps(buf, [0.0] * 5, [False] * 5)  # unflagged online rows (obs < 100)
    batch = buf.sample(16)
    # Exactly 16 rows, as SB3's buffers return: 8 online rows, then 8 from the demo store.
    obs = batch.observations.numpy().ravel()
    assert len(obs) == 16 and (obs[8:] >= 100).all() and bool(batch.is_demo[8:].all())
    # The demos also sit in the online store, flagged: every flagged row carries BC, wherever it was drawn.
    assert batch.is_demo.numpy().tolist() == (obs >= 100).tolist()
    # round(n * demo_fraction) demo rows for any n.
    for n, k_demo in ((7, 4), (3, 2)):  # round(n * demo_fraction) demo rows, last
        obs = buf.sample(n).observations.numpy().ravel()
        assert len(obs) == n and (obs[n - k_demo :] >= 100).all()
    only_demos = make_buffer(demo_fraction=0.5)
    only_demos.demos.add_episode(**_fields(episode(5)), is_demo=True)
    batch = only_demos.sample(16)
    assert len(batch.is_demo) == 16 and bool(batch.is_demo.all())
    only_online = make_buffer(demo_fraction=0.5)
    add_steps(only_online, [0.0] * 5, [False] * 5)
    assert len(only_online.sample(16).is_demo) == 16
    with pytest.raises(ValueError, match=r"demo_fraction must lie in \[0, 1\]"):
        make_buffer(demo_fraction=1.5)


def _fields(ep):
    """The arguments of ``TransitionStore.add_episode`` from an episode."""
    return {"obs": ep["observations"], **{k: ep[k] for k in ("actions", "rewards", "terminations", "truncations")}}


# --- demo flags (issue 8, item 6) ---------------------------------------------------------------------
def test_demo_flags_on_every_stored_row():
    buf = make_buffer(demo_fraction=0.2)
    buf.add_episodes([episode(3, start=100.0)])  # a demo: flagged in both stores
    buf.add_episodes([episode(4, start=200.0)], as_demos=False)  # offline data: not flagged
    buf.add_episodes([episode(2, start=300.0, success=False)])  # a failed "demo": online only, not flagged
    add_steps(buf, [0, 1], [False, True], successes=[False, True], start=400)  # relabelled success
    add_steps(buf, [0, 0], [False, True], timeouts=[False, True], start=500)  # a time-out: not flagged
    size = buf.size()
    flags = dict(zip(buf.online.observations[:size].ravel().tolist(), buf.online.is_demo[:size], strict=True))
    assert [flags[o] for o in (100, 101, 102, 200, 201, 202, 203, 300, 301, 400, 401, 500, 501)] == (
        [True] * 3 + [False] * 4 + [False] * 2 + [True] * 2 + [False] * 2
    )
    assert buf.n_demo_rows == 5 and buf.demos.is_demo[:5].all() and buf.n_relabelled == 1
    # sample() returns the stored flag of every row, in both halves; the online half comes first.
    batch = buf.sample(320)  # 256 online rows, 64 demo rows
    obs, is_demo = batch.observations.numpy().ravel(), batch.is_demo.numpy()
    assert is_demo.tolist() == [flags[o] for o in obs[:256]] + [True] * 64
    assert 0 < is_demo[:256].sum() < 256


def test_an_episode_that_succeeded_at_any_step_is_relabelled():
    # Dense rewards run on after the goal: success at the second step, lost by the time limit ends the episode.
    buf = make_buffer(demo_fraction=0.5)
    add_steps(buf, [0, 1, 0], [False, False, True], timeouts=[False, False, True], successes=[False, True, False])
    add_steps(buf, [0, 0], [False, True], timeouts=[False, True], start=10)  # never succeeded: not relabelled
    assert buf.n_relabelled == 1 and buf.n_demo_rows == 3
    assert buf.online.is_demo[:5].tolist() == [True] * 3 + [False] * 2


def test_as_demos_all_makes_every_episode_bc_data_and_successes_keeps_todays_rows():
    def stored(as_demos):
        buf = make_buffer(demo_fraction=0.5)
        n = buf.add_episodes([episode(3, start=100.0), episode(2, start=300.0, success=False)], as_demos=as_demos)
        online = buf.online.observations[: buf.size()].ravel().tolist()
        flags = buf.online.is_demo[: buf.size()].tolist()
        demo_rows = buf.demos.observations[: buf.n_demo_rows].ravel().tolist()
        return n, flags, demo_rows, online

    # "successes" (the default, and True): the failed episode is online data only.
    assert (
        stored("successes") == stored(True) == (1, [True] * 3 + [False] * 2, [100, 101, 102], [100, 101, 102, 300, 301])
    )
    # "all" (the authors' D4RL code): every row of every episode, flagged, also in the demo store.
    n, flags, demo_rows, online = stored("all")
    assert (n, flags, demo_rows, online) == (2, [True] * 5, [100, 101, 102, 300, 301], [100, 101, 102, 300, 301])
    assert stored(False)[:3] == (0, [False] * 5, [])
    with pytest.raises(ValueError, match="as_demos must be one of"):
        make_buffer().add_episodes([episode(2)], as_demos="failures")


# --- sampling (issue 8, item 7) --------------------------------------------------------------------------
@pytest.mark.parametrize(("sampling", "short_share"), [("episode", 0.5), ("transition", 0.2)])
def test_episode_and_transition_sampling(sampling, short_share):
    np.random.seed(0)
    buf = make_buffer(demo_fraction=0, sampling=sampling)
    buf.add_episodes([episode(2, start=0.0), episode(8, start=100.0)], as_demos=False)
    obs = np.concatenate([buf.sample(1000).observations.numpy().ravel() for _ in range(20)])
    share = float((obs < 100).mean())
    # 20,000 draws: the standard error of a share near 0.5 is 0.0035.
    assert abs(share - short_share) < 0.015, share
    # Within an episode the steps are uniform.
    assert abs((obs == 0).mean() - short_share / 2) < 0.015


def test_episode_weights_in_progress_and_overwritten():
    buf = make_buffer(size=10, demo_fraction=0)
    add_steps(buf, [0.0] * 8, [False] * 7 + [True], start=0)  # episode A: 8 rows
    add_steps(buf, [0.0] * 4, [False] * 4, start=100)  # episode B in progress: 4 rows, 2 of A overwritten
    # Each row weighs 1 / (its episode's length as written): A keeps 6 of its 8 rows (mass 0.75),
    # B, in progress, counts as a 4-step episode (mass 1).
    obs = buf.online.observations.ravel()
    assert dict(zip(obs.tolist(), buf.online.ep_len.tolist(), strict=True)) == {
        100: 0,
        101: 0,
        2: 8,
        3: 8,
        4: 8,
        5: 8,
        6: 8,
        7: 8,
        102: 0,
        103: 0,  # 0: in progress
    }
    np.testing.assert_allclose(buf.online.weights.total, 0.75)
    np.random.seed(1)
    drawn = obs[buf._draw(buf.online, 20_000)]
    assert abs((drawn >= 100).mean() - 1 / 1.75) < 0.015
    assert abs((drawn == 2).mean() - 0.125 / 1.75) < 0.006 and abs((drawn == 101).mean() - 0.25 / 1.75) < 0.01
    # Ending the episodes in progress (an env reset outside add) gives B its weights.
    buf.end_episodes()
    assert buf.online.ep_len[obs >= 100].tolist() == [4, 4, 4, 4]
    np.testing.assert_allclose(buf.online.weights.total, 1.75)


def test_row_weights_draw_by_weight():
    weights_of = RowWeights(37, block=8)
    weights = np.random.default_rng(0).random(37) * (np.arange(37) % 3 > 0)  # every third row weighs 0
    weights_of.set(np.arange(37), weights)
    weights_of.set(np.array([5, 5]), np.array([9.0, 2.0]))  # the last value wins
    weights[5] = 2.0
    np.testing.assert_allclose(weights_of.total, weights.sum())
    u = np.linspace(0, weights_of.total, 1000, endpoint=False)
    np.testing.assert_array_equal(weights_of.find(u), np.searchsorted(np.cumsum(weights), u, side="right"))
    assert (weights[weights_of.find(u)] > 0).all()


def test_invalid_arguments():
    with pytest.raises(ValueError, match="sampling"):
        make_buffer(sampling="uniform")
    with pytest.raises(ValueError, match="frame_stack"):
        make_buffer(frame_stack=0)
    with pytest.raises(ValueError, match="multiple of frame_stack=2"):
        DemoReplayBuffer(10, spaces.Box(0, 1, shape=(3,)), ACT, frame_stack=2)


# --- the buffer contract -------------------------------------------------------------------------------
def test_sb3_buffer_contract():
    buf = make_buffer(size=6, n_envs=1, demo_fraction=0.5)
    # A ReplayBuffer by inheritance (SB3's isinstance checks, load_replay_buffer), not by registration.
    assert ReplayBuffer in DemoReplayBuffer.__mro__ and BaseBuffer in DemoReplayBuffer.__mro__
    dict_space = spaces.Dict({"a": OBS})
    assert DictReplayBuffer in type(DemoDictReplayBuffer(4, dict_space, ACT)).__mro__
    assert buf.buffer_size == 6 and buf.obs_shape == (1,) and buf.handle_timeout_termination
    add_steps(buf, [0.0] * 8, [False] * 7 + [True], timeouts=[False] * 7 + [True])
    # SB3's ring counters are the online store's (rows), and read-only.
    assert (buf.pos, buf.full, buf.size()) == (2, True, 6)
    with pytest.raises(AttributeError, match="read-only"):
        buf.pos = 0
    # ReplayBuffer's arrays are the online store's rows.
    assert buf.observations.ravel().tolist() == [6.0, 7.0, 2.0, 3.0, 4.0, 5.0]
    assert buf.rewards.shape == (6,) and buf.actions.shape == (6, 1)
    assert buf.dones.tolist() == [0, 1, 0, 0, 0, 0] and buf.timeouts.tolist() == [0, 1, 0, 0, 0, 0]
    batch = buf._get_samples(np.array([0, 1]))
    assert batch.observations.ravel().tolist() == [6.0, 7.0] and not batch.is_demo.any()
    buf.add_episodes([episode(2, start=50.0)])
    buf.reset()
    assert (buf.pos, buf.full, buf.size(), buf.n_demo_rows) == (0, False, 0, 2)


def test_n_envs_change_ends_the_episodes_in_progress():
    buf = make_buffer(n_envs=1, demo_fraction=0, n_steps=2, gamma=1.0)
    add_steps(buf, [1.0, 1.0], [False, False])
    # What C2FOffPolicyAlgorithm._setup_learn does when a loaded buffer meets a model with more envs.
    buf.n_envs = 2
    buf.end_episodes()
    assert buf.online.ep_len[:2].tolist() == [2, 2]
    for t in range(2):
        buf.add(
            np.array([[10 + t], [20 + t]], dtype=np.float32),
            np.array([[11 + t], [21 + t]], dtype=np.float32),
            np.zeros((2, 1), dtype=np.float32),
            np.ones(2, dtype=np.float32),
            np.array([False, t == 1]),
            [{}, {}],
        )
    # The new episodes are not linked to the old one, each env's rows to its own.
    returns, last, _ = buf.online.n_step_indices(np.arange(6), 2, 1.0)
    assert returns.tolist() == [2.0, 1.0, 2.0, 2.0, 1.0, 1.0]
    assert buf.online.next_observations[last].ravel().tolist() == [2.0, 2.0, 12.0, 22.0, 12.0, 22.0]


def test_pickle_round_trip_keeps_every_field():
    buf = make_buffer(size=20, n_envs=1, demo_fraction=0.2, n_steps=2, sampling="episode")
    buf.add_episodes([episode(3, start=100.0)])
    add_steps(buf, [0, 0, 1], [False, False, True], successes=[False, False, True])
    add_steps(buf, [0, 0], [False, False], start=10)  # an episode in progress
    buf.sample(4)
    loaded = pickle.loads(pickle.dumps(buf))
    for store, other in ((buf.online, loaded.online), (buf.demos, loaded.demos)):
        for name, value in vars(store).items():
            if name == "weights":
                np.testing.assert_allclose(value.weights, other.weights.weights)
                np.testing.assert_allclose(value.sums, other.weights.sums)
            elif isinstance(value, np.ndarray):
                np.testing.assert_array_equal(value, getattr(other, name), err_msg=name)
            else:
                assert value == getattr(other, name), name
    for name in ("n_relabelled", "frame_stack", "sampling", "n_steps", "gamma", "demo_fraction", "pos", "full"):
        assert getattr(buf, name) == getattr(loaded, name)
    np.testing.assert_array_equal(buf._last_row, loaded._last_row)
    assert buf._episode_rows == loaded._episode_rows
    np.random.seed(3)
    a = buf.sample(16)
    np.random.seed(3)
    b = loaded.sample(16)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x.numpy(), y.numpy())
    # The episode in progress continues after loading.
    add_steps(loaded, [0], [True], start=12)
    assert loaded.online.ep_len[loaded.online.observations.ravel() == 10].tolist() == [3]


def test_dict_buffer():
    space = spaces.Dict(
        {
            "image": spaces.Box(0, 255, shape=(3, 8, 8), dtype=np.uint8),
            "state": spaces.Box(-1, 1, shape=(2,), dtype=np.float32),
        }
    )
    buf = DemoDictReplayBuffer(20, space, ACT, device="cpu", demo_fraction=0.5)
    obs = {"image": np.full((1, 3, 8, 8), 7, dtype=np.uint8), "state": np.zeros((1, 2), dtype=np.float32)}
    buf.add(obs, obs, np.zeros((1, 1)), np.zeros(1), np.array([True]), [{"is_success": True}])
    batch = buf.sample(4)
    assert batch.observations["image"].dtype.is_floating_point is False
    assert batch.observations["image"].shape == (4, 3, 8, 8) and batch.is_demo.sum() == 4
    with pytest.raises(ValueError, match="Dict observation space"):
        DemoDictReplayBuffer(10, OBS, ACT)


# --- frame stacks (issue 8, item 3) ----------------------------------------------------------------------
class CounterEnv(gym.Env):
    """Observations that name their env, episode and step, ``[env, episode, t]``; the Dict variant adds an image.

    Episodes of the given lengths in turn, even ones terminate (success), odd ones are truncated.
    """

    def __init__(self, env_id: int = 0, lengths: tuple[int, ...] = (3, 1, 5, 2, 7), dict_obs: bool = False):
        self.env_id, self.lengths, self.dict_obs = env_id, lengths, dict_obs
        state = spaces.Box(-1.0, 1000.0, shape=(3,), dtype=np.float32)
        image = spaces.Box(0, 255, shape=(16, 16, 3), dtype=np.uint8)
        self.observation_space = spaces.Dict({"image": image, "state": state}) if dict_obs else state
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self.ep, self.t = -1, 0

    def _obs(self):
        state = np.array([self.env_id, self.ep, self.t], dtype=np.float32)
        if not self.dict_obs:
            return state
        image = np.zeros((16, 16, 3), dtype=np.uint8)
        image[..., 0], image[..., 1], image[..., 2] = self.env_id, self.ep, self.t
        image[0, 0] = 255  # not constant: a transposed or shuffled frame would show
        return {"image": image, "state": state}

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.ep, self.t = self.ep + 1, 0
        return self._obs(), {}

    def step(self, action):
        self.t += 1
        end = self.t >= self.lengths[self.ep % len(self.lengths)]
        success = end and self.ep % 2 == 0
        return self._obs(), float(self.t), success, end and not success, {"is_success": success}


def counter_venv(k: int, dict_obs: bool, n_envs: int = 2):
    lengths = [(3, 1, 5, 2, 7), (4, 6, 1, 2)]
    venv = DummyVecEnv([lambda i=i: FrameStack(CounterEnv(i, lengths[i % 2], dict_obs), k) for i in range(n_envs)])
    return VecTransposeImage(venv) if dict_obs else venv


def rollout(buf, venv, steps, check=None):
    """Fill ``buf`` as SB3 does; returns the env's own stacked (obs, next_obs) by the newest frame's id."""
    records = {}
    obs = venv.reset()
    for _ in range(steps):
        actions = np.zeros((venv.num_envs, 1), dtype=np.float32)
        new_obs, rewards, dones, infos = venv.step(actions)
        next_obs = deepcopy(new_obs)
        for i, done in enumerate(dones):
            if done:
                term = infos[i]["terminal_observation"]
                if isinstance(next_obs, dict):  # VecTransposeImage transposed it already
                    for key in next_obs:
                        next_obs[key][i] = term[key]
                else:
                    next_obs[i] = term
        buf.add(obs, next_obs, actions, rewards, dones, infos)
        for i in range(venv.num_envs):
            pick = (lambda o, i=i: {k: v[i] for k, v in o.items()}) if isinstance(obs, dict) else (lambda o, i=i: o[i])
            records[frame_id(pick(obs))] = (pick(obs), pick(next_obs))
        obs = new_obs
        if check is not None:
            check(records)
    return records


def frame_id(obs) -> tuple[int, int, int]:
    state = obs["state"] if isinstance(obs, dict) else obs
    return tuple(int(v) for v in np.asarray(state).reshape(-1)[-3:])


def row(obs, j):
    return {k: v[j].numpy() for k, v in obs.items()} if isinstance(obs, dict) else obs[j].numpy()


def check_batch(batch, records, n_steps):
    """Each sampled stack is the env's own stacked observation of that step, and the next one that of the n-step end."""
    for j in range(len(batch.actions)):
        env_id, ep, t = frame_id(row(batch.observations, j))
        steps = int(round(np.log(batch.discounts[j].item()) / np.log(0.5)))
        assert 1 <= steps <= n_steps
        expected_obs, _ = records[(env_id, ep, t)]
        _, expected_next = records[(env_id, ep, t + steps - 1)]
        for got, want in ((batch.observations, expected_obs), (batch.next_observations, expected_next)):
            if isinstance(got, dict):
                for key in got:
                    np.testing.assert_array_equal(got[key][j].numpy(), want[key], err_msg=f"{key} {env_id, ep, t}")
            else:
                np.testing.assert_array_equal(got[j].numpy(), want, err_msg=str((env_id, ep, t)))


@pytest.mark.parametrize("dict_obs", [False, True], ids=["box", "dict"])
@pytest.mark.parametrize("n_steps", [1, 3])
def test_frame_stacks_equal_the_env_stacks(dict_obs, n_steps):
    k = 3
    venv = counter_venv(k, dict_obs)
    assert env_frame_stack(venv) == k
    cls = DemoDictReplayBuffer if dict_obs else DemoReplayBuffer
    buf = cls(500, venv.observation_space, ACT, device="cpu", n_envs=2, n_steps=n_steps, gamma=0.5, frame_stack=k)
    records = rollout(buf, venv, 40)
    # Only the newest frame of each observation is stored.
    stored = buf.online.observations["image"] if dict_obs else buf.online.observations
    assert stored.shape[1:] == ((3, 16, 16) if dict_obs else (3,))
    # Every row, finished episodes and the two in progress, against the env wrapper's own stacks.
    batch = buf._get_samples(np.arange(buf.size()))
    check_batch(batch, records, n_steps)
    # The n-step windows are as long as the episode allows (the wrapper pads starts with K copies).
    steps = np.round(np.log(batch.discounts.numpy().ravel()) / np.log(0.5)).astype(int)
    ids = [frame_id(row(batch.observations, j)) for j in range(len(steps))]
    written = {}
    for env_id, ep, t in ids:
        written[env_id, ep] = max(written.get((env_id, ep), 0), t + 1)
    assert steps.tolist() == [min(n_steps, written[e, ep] - t) for e, ep, t in ids]
    # The episode starts are padded as the wrapper pads them: K copies of the first frame.
    first = records[(0, 0, 0)][0]
    state = first["state"] if dict_obs else first
    np.testing.assert_array_equal(state, np.tile([0, 0, 0], k))


@pytest.mark.parametrize("dict_obs", [False, True], ids=["box", "dict"])
def test_overwritten_history_is_never_sampled(dict_obs):
    k, n_steps = 4, 3
    venv = counter_venv(k, dict_obs)
    cls = DemoDictReplayBuffer if dict_obs else DemoReplayBuffer
    buf = cls(13, venv.observation_space, ACT, device="cpu", n_envs=2, n_steps=n_steps, gamma=0.5,
              frame_stack=k, demo_fraction=0)  # fmt: skip
    lost_seen = []

    def check(records):
        if buf.size() < 13:
            return
        lost_seen.append(int((~buf._valid(buf.online, np.arange(buf.size()))).sum()))
        check_batch(buf.sample(32), records, n_steps)

    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="A successful episode was longer than the store")
        rollout(buf, venv, 60, check)
    # The ring kept overwriting the starts of live episodes; those rows were drawn again, never returned.
    assert sum(lost_seen) > 10


def test_frame_stack_memory():
    def nbytes(k):
        space = spaces.Box(0, 255, shape=(3 * k, 84, 84), dtype=np.uint8)
        buf = DemoReplayBuffer(1000, space, ACT, frame_stack=k, demo_buffer_size=100)
        return buf.online.nbytes + buf.demos.nbytes

    one, eight = nbytes(1), nbytes(8)
    # Two frames per row (observation and next observation) whatever K; a full 8-stack would cost 8x.
    assert eight == one
    assert one < 1.01 * 1100 * 2 * 84 * 84 * 3


def test_add_episodes_takes_single_frames_or_stacks():
    space = spaces.Box(-10.0, 10.0, shape=(6,), dtype=np.float32)  # 3 frames of 2 values
    frames = np.arange(10, dtype=np.float32).reshape(5, 2)
    stacks = np.stack([np.concatenate([frames[max(t - j, 0)] for j in (2, 1, 0)]) for t in range(5)])
    ep = {**episode(4), "observations": frames}
    single = DemoReplayBuffer(20, space, ACT, frame_stack=3, demo_fraction=0)
    stacked = DemoReplayBuffer(20, space, ACT, frame_stack=3, demo_fraction=0)
    single.add_episodes([ep])
    stacked.add_episodes([{**ep, "observations": stacks}])
    for buf in (single, stacked):
        batch = buf._get_samples(np.arange(4))
        np.testing.assert_array_equal(batch.observations.numpy(), stacks[:4])
        np.testing.assert_array_equal(batch.next_observations.numpy(), stacks[1:])
    with pytest.raises(ValueError, match=r"observations have shape \(4,\) per step.*\(6,\).*\(2,\)"):
        single.add_episodes([{**ep, "observations": np.zeros((5, 4), dtype=np.float32)}])
    dict_buf = DemoDictReplayBuffer(20, spaces.Dict({"cam": spaces.Box(0, 255, (6, 9, 9), np.uint8)}), ACT,
                                    frame_stack=2)  # fmt: skip
    with pytest.raises(ValueError, match=r"key 'cam' have shape \(9, 9, 3\).*\(6, 9, 9\).*\(3, 9, 9\)"):
        dict_buf.add_episodes([{**ep, "observations": {"cam": np.zeros((5, 9, 9, 3), dtype=np.uint8)}}])


# --- SB3's algorithms with the buffer ------------------------------------------------------------------
@pytest.mark.parametrize("algo", ["SAC", "TD3", "TQC", "CrossQ"])
def test_sb3_algorithms_learn_with_the_buffer(algo, tmp_path):
    import sb3_contrib
    import stable_baselines3

    cls = getattr(stable_baselines3, algo, None) or getattr(sb3_contrib, algo)
    # Batches of exactly batch_size rows (TQC and CrossQ assume it), half of them from the demo store.
    model = cls(
        "MlpPolicy",
        "Pendulum-v1",
        replay_buffer_class=DemoReplayBuffer,
        replay_buffer_kwargs={"n_steps": 2},
        learning_starts=10,
        batch_size=8,
        policy_kwargs={"net_arch": [16, 16]},
        seed=0,
    )
    model.replay_buffer.add_episodes([{**episode(5), "observations": np.zeros((6, 3), dtype=np.float32)}])
    model.learn(30)
    batch = model.replay_buffer.sample(8)
    assert batch._fields == ("observations", "actions", "next_observations", "dones", "rewards", "discounts", "is_demo")
    assert len(batch.is_demo) == 8 and bool(batch.is_demo[4:].all())
    if algo == "SAC":
        model.save_replay_buffer(tmp_path / "buffer.pkl")
        fresh = cls("MlpPolicy", "Pendulum-v1", replay_buffer_class=DemoReplayBuffer, learning_starts=10, batch_size=8)
        fresh.load_replay_buffer(tmp_path / "buffer.pkl")
        assert fresh.replay_buffer.size() == 35 and fresh.replay_buffer.n_demo_rows == 5  # the demos sit online too
        fresh.learn(12)
