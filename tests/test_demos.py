"""Demo episodes: storage, validation and data-driven action scaling."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

import c2f_envs.toy as toy
from sb3_c2f.common.demos import (
    check_actions,
    is_successful,
    load_episodes,
    match_observations,
    resolve_demonstrations,
    save_episodes,
    validate_episode,
)
from sb3_c2f.common.wrappers import DemoActionScaling, demo_action_bounds


def test_save_load_round_trip(tmp_path):
    episodes = toy.fine_reach_demos(3)
    episodes[1]["observations"] = {
        "state": episodes[1]["observations"],
        "extra": np.zeros((len(episodes[1]["observations"]), 2)),
    }
    path = save_episodes(tmp_path / "demos", episodes)
    assert path.name == "demos.npz" and not list(tmp_path.glob("*.tmp"))
    loaded = load_episodes(path)
    assert len(loaded) == 3
    for a, b in zip(episodes, loaded, strict=True):
        assert a["seed"] == b["seed"]
        np.testing.assert_array_equal(a["actions"], b["actions"])
        np.testing.assert_array_equal(a["infos"]["is_success"], b["infos"]["is_success"])
    np.testing.assert_array_equal(loaded[1]["observations"]["extra"], np.zeros((len(episodes[1]["actions"]) + 1, 2)))
    assert resolve_demonstrations(str(path))[0]["seed"] == episodes[0]["seed"]
    with pytest.raises(FileNotFoundError, match="No demonstration file"):
        load_episodes(tmp_path / "missing.npz")


def test_validation_errors():
    ep = toy.fine_reach_demos(1)[0]
    validate_episode(ep)
    with pytest.raises(ValueError, match="lacks"):
        validate_episode({k: v for k, v in ep.items() if k != "rewards"})
    with pytest.raises(ValueError, match="T \\+ 1"):
        validate_episode({**ep, "observations": ep["observations"][:-1]})
    with pytest.raises(TypeError, match="list of episode dicts"):
        resolve_demonstrations(ep)
    assert is_successful(ep)
    assert not is_successful({**ep, "infos": {"is_success": np.zeros(len(ep["actions"]), dtype=bool)}})
    # At any step: a dense-reward episode that reached the goal and left it still succeeded.
    mid = np.zeros(len(ep["actions"]), dtype=bool)
    mid[len(mid) // 2] = True
    assert is_successful({**ep, "infos": {"is_success": mid}})


def test_observation_matching_transposes_images_and_names_mismatches():
    space = spaces.Box(0, 255, shape=(3, 8, 8), dtype=np.uint8)
    hwc = np.zeros((4, 8, 8, 3), dtype=np.uint8)
    assert match_observations(hwc, space).shape == (4, 3, 8, 8)
    with pytest.raises(ValueError, match="same observation settings"):
        match_observations(np.zeros((4, 16, 16, 3), dtype=np.uint8), space)
    dict_space = spaces.Dict({"cam": space})
    with pytest.raises(ValueError, match="lack keys"):
        match_observations({"other": hwc}, dict_space)


def test_observation_matching_with_frame_stacks():
    stacked = spaces.Box(0, 255, shape=(9, 16, 16), dtype=np.uint8)  # 3 frames, channel first (VecTransposeImage)
    frames = (np.arange(4 * 16 * 16 * 3) % 256).astype(np.uint8).reshape(4, 16, 16, 3)
    # Single frames (the Minari layout) stay single frames, transposed channel-first.
    np.testing.assert_array_equal(match_observations(frames, stacked, frame_stack=3), frames.transpose(0, 3, 1, 2))
    assert match_observations(np.zeros((4, 3, 16, 16)), stacked, frame_stack=3).dtype == np.uint8
    # Stacks pass as stacks.
    assert match_observations(np.zeros((4, 16, 16, 9), dtype=np.uint8), stacked, frame_stack=3).shape == (4, 9, 16, 16)
    vector = spaces.Dict({"proprio": spaces.Box(-1.0, 1.0, shape=(12,))})
    assert match_observations({"proprio": np.zeros((4, 4))}, vector, frame_stack=3)["proprio"].shape == (4, 4)
    with pytest.raises(ValueError, match=r"key 'proprio' have shape \(5,\).*\(12,\) \(3 stacked frames\) or \(4,\)"):
        match_observations({"proprio": np.zeros((4, 5))}, vector, frame_stack=3)


def test_one_episode_type_for_both_packages():
    import subprocess
    import sys

    import c2f_envs.demos
    import c2f_episodes
    import sb3_c2f.common.demos as demos

    assert demos.Episode is c2f_episodes.Episode is c2f_envs.demos.Episode
    assert demos.EpisodeRecorder is c2f_episodes.EpisodeRecorder is c2f_envs.demos.EpisodeRecorder
    assert demos.save_episodes is c2f_episodes.save_episodes and demos.load_episodes is c2f_episodes.load_episodes
    rec = demos.EpisodeRecorder(np.zeros(2), seed=3)
    rec.add(np.ones(2), np.zeros(1), 1.0, True, False, {"is_success": True})
    ep = rec.episode()
    validate_episode(ep)
    assert ep["seed"] == 3 and is_successful(ep) and set(ep) == set(demos.Episode.__annotations__)
    # The envs package stays import-light: no torch, no simulator.
    code = "import sys, c2f_envs; print(sorted({'torch', 'mujoco', 'metaworld'} & set(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
    # The episode package needs numpy alone; the algorithms do not import the env suite (nor register its ids).
    code = "import sys, c2f_episodes; print(sorted({'torch', 'gymnasium', 'c2f_envs', 'sb3_c2f'} & set(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
    code = (
        "import sys, gymnasium as gym, sb3_c2f, sb3_c2f.cqn, sb3_c2f.arsq, sb3_c2f.baselines\n"
        "print([m for m in sys.modules if m.split('.')[0] in ('c2f_envs', 'metaworld', 'robosuite', 'mujoco')],"
        " [i for i in gym.registry if i.startswith('C2F/')])"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[] []"


def test_check_actions_bounds():
    space = spaces.Box(-1.0, 1.0, shape=(2,))
    assert check_actions(np.full((3, 2), 1.0005), space).max() == 1.0
    with pytest.raises(ValueError, match="outside the env's action bounds"):
        check_actions(np.full((3, 2), 1.5), space)


def test_demo_action_scaling_bounds_and_round_trip():
    space = spaces.Box(-1.0, 1.0, shape=(3,))
    episodes = [
        {
            "observations": np.zeros((3, 1)),
            "actions": np.array([[0.1, -0.2, 0.0], [0.05, -0.5, 1.0]]),
            "rewards": np.zeros(2),
            "terminations": np.zeros(2, bool),
            "truncations": np.zeros(2, bool),
        }
    ]
    low, high = demo_action_bounds(episodes, space, keep_dims=(-1,))
    np.testing.assert_allclose(low, [0.05 - 0.01, -0.5 - 0.1, -1.0])
    np.testing.assert_allclose(high, [0.1 + 0.02, -0.2 + 0.04, 1.0])
    env = gym.make("C2F/FineReach-v0", dim=3)
    wrapped = DemoActionScaling(env, low, high)
    assert wrapped.action_space == spaces.Box(-1.0, 1.0, shape=(3,))
    scaled = wrapped.scale_episodes(episodes)[0]["actions"]
    assert np.all(np.abs(scaled) <= 1.0)
    np.testing.assert_allclose(wrapped.action(scaled), episodes[0]["actions"], atol=1e-6)
    np.testing.assert_allclose(wrapped.action(np.array([-1.0, -1.0, -1.0])), low)
    with pytest.raises(ValueError, match="bounded Box"):
        DemoActionScaling(gym.make("CartPole-v1"), low, high)


def test_minari_round_trip(tmp_path, monkeypatch):
    from c2f_envs.demos.__main__ import write_minari

    episodes = toy.fine_reach_demos(3)
    write_minari(tmp_path, "c2f/finereach-test-v0", "C2F/FineReach-v0", episodes, {})
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    loaded = resolve_demonstrations("minari:c2f/finereach-test-v0")
    assert len(loaded) == 3
    for a, b in zip(episodes, loaded, strict=True):
        np.testing.assert_allclose(a["actions"], b["actions"])
        np.testing.assert_allclose(a["observations"], b["observations"])
        assert b["terminations"][-1]


def test_the_toy_tasks_are_a_suite_like_the_others():
    import c2f_envs
    from c2f_envs.registration import planner_entry_point, suite_of

    assert c2f_envs.list_tasks("toy") == ["C2F/FineReach-v0", "C2F/Precision-v0"]
    assert "C2F/FineReach-v0" not in c2f_envs.list_tasks()  # the benchmark suites only
    assert [suite_of(t) for t in ("C2F/MW-reach-v3", "C2F/RS-Lift-v0", "C2F/FineReach-v0", "Pendulum-v1")] == [
        "metaworld",
        "robosuite",
        "toy",
        None,
    ]
    # Its demos come from generate_demos and its planner, as for every suite.
    assert planner_entry_point("C2F/FineReach-v0") == "c2f_envs.toy:FineReachPlanner"
    ours, generated = toy.fine_reach_demos(3, seed=5), c2f_envs.generate_demos("C2F/FineReach-v0", 3, seed=5)
    for a, b in zip(ours, generated, strict=True):
        assert a["seed"] == b["seed"] and np.array_equal(a["actions"], b["actions"])
        assert b["infos"]["is_success"][-1]
    with pytest.raises(ValueError, match="Unknown env id 'C2F/Precision-v0'.*the toy C2F/FineReach-v0"):
        c2f_envs.generate_demos("C2F/Precision-v0", 1)
