"""The demo-augmented replay buffer: n-step returns, stores, batches, relabelling."""

import numpy as np
import pytest
from gymnasium import spaces

from sb3_c2f.common.buffers import DemoDictReplayBuffer, DemoReplayBuffer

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


def test_n_step_returns_against_hand_computation():
    gamma = 0.9
    buf = make_buffer(n_steps=3, gamma=gamma, demo_batch_size=0)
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
    buf = make_buffer(n_steps=2, gamma=0.5, demo_batch_size=0)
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
    buf = make_buffer(n_envs=2, n_steps=2, gamma=1.0, demo_batch_size=0)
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
    buf = make_buffer(size=10, demo_batch_size=4)
    buf.add_episodes([episode(5, start=1000.0)])
    add_steps(buf, [0.0] * 50, [False] * 50)
    assert buf.online.full and buf.n_demo_rows == 5
    batch = buf.sample(4)
    demo_obs = batch.observations[batch.is_demo].numpy().ravel()
    assert len(demo_obs) == 4 and (demo_obs >= 1000).all()
    # The demo rows were overwritten in the online store, not in the demo store.
    assert (buf.online.observations < 1000).all()


def test_overwritten_rows_are_unlinked():
    buf = make_buffer(size=4, n_steps=3, gamma=1.0, demo_batch_size=0)
    add_steps(buf, [1.0] * 6, [False] * 6)  # one long episode wrapping a 4-row store
    # Row 1 (obs 5) is the newest; its successor would be row 2, which holds the older obs 2.
    _, last, steps = buf.online.n_step_indices(np.array([1]), 3, 1.0)
    assert steps.tolist() == [1] and last.tolist() == [1]


def test_fifty_fifty_batches_and_empty_stores():
    buf = make_buffer(demo_batch_size=8)
    with pytest.raises(RuntimeError, match="no transitions"):
        buf.sample(8)
    buf.add_episodes([episode(5)])
    assert buf.sample(8).is_demo.sum() == 8  # online store holds the demos too
    add_steps(buf, [0.0] * 20, [False] * 20, start=500)
    batch = buf.sample(8)
    assert batch.is_demo.tolist() == [False] * 8 + [True] * 8
    only_demos = make_buffer(demo_batch_size=8)
    only_demos.demos.add_episode(episode(5))
    batch = only_demos.sample(8)
    assert len(batch.is_demo) == 16 and bool(batch.is_demo.all())
    only_online = make_buffer(demo_batch_size=8)
    add_steps(only_online, [0.0] * 5, [False] * 5)
    assert len(only_online.sample(8).is_demo) == 8


def test_relabelling_successful_episodes():
    buf = make_buffer(demo_batch_size=4)
    add_steps(buf, [0, 0, 1], [False, False, True], successes=[False, False, True])
    add_steps(buf, [0, 0], [False, True], timeouts=[False, True], start=10)
    assert buf.n_relabelled == 1 and buf.n_demo_rows == 3
    assert buf.demos.observations[:3].ravel().tolist() == [0, 1, 2]
    assert buf.demos.next_row[:3].tolist() == [1, 2, -1]
    off = make_buffer(demo_batch_size=4, relabel_successes=False)
    add_steps(off, [0, 1], [False, True], successes=[False, True])
    assert off.n_demo_rows == 0


def test_add_episodes_as_offline_data():
    buf = make_buffer(demo_batch_size=4)
    assert buf.add_episodes([episode(3), episode(4)], as_demos=False) == 0
    assert buf.size() == 7 and buf.n_demo_rows == 0


def test_dict_buffer():
    space = spaces.Dict(
        {
            "image": spaces.Box(0, 255, shape=(3, 8, 8), dtype=np.uint8),
            "state": spaces.Box(-1, 1, shape=(2,), dtype=np.float32),
        }
    )
    buf = DemoDictReplayBuffer(20, space, ACT, device="cpu", demo_batch_size=2)
    obs = {"image": np.full((1, 3, 8, 8), 7, dtype=np.uint8), "state": np.zeros((1, 2), dtype=np.float32)}
    buf.add(obs, obs, np.zeros((1, 1)), np.zeros(1), np.array([True]), [{"is_success": True}])
    batch = buf.sample(2)
    assert batch.observations["image"].dtype.is_floating_point is False
    assert batch.observations["image"].shape == (4, 3, 8, 8) and batch.is_demo.sum() == 2
    with pytest.raises(ValueError, match="Dict observation space"):
        DemoDictReplayBuffer(10, OBS, ACT)
