"""Graded datasets (c2f_envs.datasets): Minari round trip into the demo store, success bands, determinism,
selection by return, errors and the command line."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import c2f_envs
from c2f_envs.datasets import QUALITIES, SUCCESS_BANDS, dataset_episodes, episode_success, make_dataset
from c2f_envs.datasets.__main__ import main as datasets_main
from sb3_c2f import CQN
from sb3_c2f.common.demos import (
    Episode,
    is_successful,
    load_minari,
    resolve_demonstrations,
    save_episodes,
    select_episodes,
)

TOY = "C2F/FineReach-v0"
MW = "C2F/MW-drawer-open-v3"
KEYS = ("observations", "actions", "rewards", "terminations", "truncations")


@pytest.fixture
def minari_dir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """Minari writes and reads under a temporary folder (removed with tmp_path), never ~/.minari."""
    path = tmp_path / "minari"
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(path))
    return path


def assert_same_episodes(a: list[Episode], b: list[Episode]) -> None:
    assert [ep["seed"] for ep in a] == [ep["seed"] for ep in b]
    for x, y in zip(a, b, strict=True):
        for key in KEYS:
            np.testing.assert_array_equal(x[key], y[key], err_msg=key)  # type: ignore[literal-required]
        np.testing.assert_array_equal(x["infos"]["is_success"], y["infos"]["is_success"])


def check_round_trip(env_id: str, quality: str, n: int) -> list[Episode]:
    """make_dataset -> Minari -> demonstrations="minari:<id>": same episodes, seeds, demo store rows."""
    ds = make_dataset(env_id, quality, n)
    assert ds.dataset_id == c2f_envs.datasets.default_dataset_id(env_id, quality) and ds.path is not None
    assert ds.path.is_dir() and len(ds.episodes) == n
    assert_same_episodes(ds.episodes, load_minari(ds.dataset_id))
    model = CQN(
        "MlpPolicy",
        gym.make(env_id),
        demonstrations=f"minari:{ds.dataset_id}",
        policy_kwargs={"net_arch": [32, 32]},
        batch_size=8,
        demo_batch_size=8,
        buffer_size=10_000,
        seed=0,
    )
    # Every episode is in the online store; the successful ones are also demos (BC, demo half of each batch).
    lengths = [len(ep["actions"]) for ep in ds.episodes]
    assert model.replay_buffer.size() == sum(lengths)
    successes = [n for n, ep in zip(lengths, ds.episodes, strict=True) if is_successful(ep)]
    assert model.replay_buffer.n_demo_rows == sum(successes)
    if quality == "expert":
        assert model.replay_buffer.n_demo_rows == sum(lengths)
    return ds.episodes


@pytest.mark.parametrize("quality", QUALITIES)
def test_toy_dataset_round_trips_through_minari_into_the_demo_store(quality: str, minari_dir: Path) -> None:
    episodes = check_round_trip(TOY, quality, 10)
    assert [ep["seed"] for ep in episodes] == list(range(10))  # the toy expert never fails
    assert all(ep["observations"].shape == (len(ep["actions"]) + 1, 6) for ep in episodes)


@pytest.mark.parametrize("quality", QUALITIES)
def test_toy_success_rate_is_in_the_band_and_the_same_for_the_same_seed(quality: str) -> None:
    episodes = dataset_episodes(TOY, quality, 100, seed=0)
    rate = np.mean([episode_success(ep) for ep in episodes])
    low, high = SUCCESS_BANDS[quality]
    assert low <= rate <= high, (quality, rate)
    assert_same_episodes(episodes, dataset_episodes(TOY, quality, 100, seed=0))
    assert [ep["seed"] for ep in dataset_episodes(TOY, quality, 3, seed=100)] == [100, 101, 102]


def test_noisy_episode_is_the_same_in_every_dataset_that_holds_it() -> None:
    noisy = dataset_episodes(TOY, "noisy", 10)
    mixed = dataset_episodes(TOY, "mixed", 10)  # 2 expert episodes (seeds 0, 1), then noisy from seed 2
    assert [ep["seed"] for ep in mixed] == list(range(10))
    assert_same_episodes(noisy[2:], mixed[2:])
    replay = dataset_episodes(TOY, "replay", 10)  # the last episode has no random actions
    assert_same_episodes(noisy[-1:], replay[-1:])
    # The first replay episode is all uniform random actions: far from the expert's.
    assert np.abs(replay[0]["actions"]).mean() > 0.4


@pytest.mark.parametrize("quality", QUALITIES)
def test_metaworld_dataset_round_trips_and_repeats(quality: str, minari_dir: Path) -> None:
    episodes = check_round_trip(MW, quality, 3)  # mixed: 1 expert episode, 2 noisy
    assert_same_episodes(episodes, dataset_episodes(MW, quality, 3))
    assert all(np.all(np.abs(ep["actions"]) <= 1.0) for ep in episodes)
    ends = [bool(ep["terminations"][-1] or ep["truncations"][-1]) for ep in episodes]
    assert all(ends), "every episode ends in a success or at the time limit"


@pytest.mark.slow
@pytest.mark.parametrize("quality", QUALITIES)
def test_metaworld_success_rate_is_in_the_band(quality: str) -> None:
    episodes = dataset_episodes(MW, quality, 20)
    rate = np.mean([episode_success(ep) for ep in episodes])
    low, high = SUCCESS_BANDS[quality]
    assert low <= rate <= high, (quality, rate)


def _episode(ret: float, length: int, seed: int) -> Episode:
    rewards = np.zeros(length, dtype=np.float32)
    rewards[-1] = ret
    return {
        "observations": np.zeros((length + 1, 2), dtype=np.float32),
        "actions": np.zeros((length, 1), dtype=np.float32),
        "rewards": rewards,
        "terminations": np.eye(length, dtype=bool)[-1],
        "truncations": np.zeros(length, dtype=bool),
        "seed": seed,
    }


# Returns of episodes 0-9; the three returns of 1.0 tie: the shorter episode 3 ranks first, then 2 before 6.
RETURNS = [0.5, 3.0, 1.0, 1.0, 2.0, 0.0, 1.0, -1.0, 4.0, 2.5]
LENGTHS = [5, 5, 5, 2, 5, 5, 8, 5, 5, 5]  # ranking: 8, 1, 9, 4, 3, 2, 6, 0, 5, 7


@pytest.mark.parametrize(
    ("select", "seeds"),
    [
        ("top30", [1, 8, 9]),
        ("middle30", [2, 3, 4]),
        ("bottom30", [0, 5, 7]),
        ("top50", [1, 3, 4, 8, 9]),
        ("middle20", [2, 3]),  # ranks 4 and 5
        ("top10", [8]),
        ("bottom1", [7]),  # at least one episode
        ("top100", list(range(10))),
    ],
)
def test_selection_by_return_keeps_the_expected_episodes(select: str, seeds: list[int]) -> None:
    episodes = [_episode(r, n, i) for i, (r, n) in enumerate(zip(RETURNS, LENGTHS, strict=True))]
    assert [ep["seed"] for ep in select_episodes(episodes, select)] == seeds


def test_selection_in_the_source_string_and_bad_values(tmp_path: Path) -> None:
    episodes = [_episode(r, n, i) for i, (r, n) in enumerate(zip(RETURNS, LENGTHS, strict=True))]
    path = save_episodes(tmp_path / "ranked.npz", episodes)
    assert [ep["seed"] for ep in resolve_demonstrations(f"{path}?select=bottom30")] == [0, 5, 7]
    assert len(resolve_demonstrations(path)) == 10
    for bad in ("top0", "top101", "best30", "top", "TOP30", "top30%"):
        with pytest.raises(ValueError, match="is not a selection.*'top30'"):
            select_episodes(episodes, bad)
    with pytest.raises(ValueError, match="no episodes"):
        select_episodes([], "top30")
    with pytest.raises(ValueError, match="only option after '\\?' is select"):
        resolve_demonstrations(f"{path}?top=30")


def test_minari_loader_selects_by_return(minari_dir: Path) -> None:
    ds = make_dataset(TOY, "noisy", 10)
    top = load_minari(ds.dataset_id, select="top30")
    assert [ep["seed"] for ep in top] == [ep["seed"] for ep in select_episodes(ds.episodes, "top30")]
    assert all(episode_success(ep) for ep in top)  # 3 of the 10 succeed
    bottom = resolve_demonstrations(f"minari:{ds.dataset_id}?select=bottom30")
    assert not any(episode_success(ep) for ep in bottom)


def test_clear_errors(minari_dir: Path) -> None:
    with pytest.raises(ValueError, match="Unknown dataset quality 'medium'; choose one of expert, noisy"):
        make_dataset(TOY, "medium", 5)
    with pytest.raises(ValueError, match="Unknown env id 'C2F/MW-nothing-v3'.*list_tasks"):
        make_dataset("C2F/MW-nothing-v3", "noisy", 5)
    for bad in (0, -1, 2.5, True):
        with pytest.raises(ValueError, match="n_episodes must be a positive int"):
            make_dataset(TOY, "noisy", bad)  # type: ignore[arg-type]
    make_dataset(TOY, "expert", 2)
    with pytest.raises(FileExistsError, match="exists already.*overwrite=True"):
        make_dataset(TOY, "expert", 3)
    assert len(make_dataset(TOY, "expert", 3, overwrite=True).episodes) == 3
    assert len(load_minari("c2f/finereach/expert-v0")) == 3


def test_cli_writes_a_loadable_dataset(tmp_path: Path, minari_dir: Path, capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "elsewhere"
    args = ["--env", TOY, "--quality", "mixed", "--episodes", "5", "--seed", "3", "--path", str(out)]
    assert datasets_main([*args, "--id", "c2f/toy/mixed-v1"]) == 0
    text = capsys.readouterr().out
    assert "wrote Minari dataset c2f/toy/mixed-v1" in text and "5 episodes" in text and "success" in text
    assert (out / "c2f" / "toy" / "mixed-v1").is_dir()
    assert [ep["seed"] for ep in load_minari("c2f/toy/mixed-v1")] == [3, 4, 5, 6, 7]
    with pytest.raises(SystemExit):
        datasets_main([*args, "--id", "c2f/toy/mixed-v1"])  # exists: refused without --overwrite
    assert "--overwrite" in capsys.readouterr().err


def test_dataset_ids_name_the_options_that_differ_from_the_default() -> None:
    ids = c2f_envs.datasets.default_dataset_id
    assert ids("C2F/MW-drawer-open-v3", "noisy") == "c2f/mw-drawer-open/noisy-v0"
    assert ids("C2F/MW-drawer-open-v3", "noisy", reward="sparse", obs="state") == "c2f/mw-drawer-open/noisy-v0"
    assert ids("C2F/MW-drawer-open-v3", "noisy", reward="dense") == "c2f/mw-drawer-open-dense/noisy-v0"
    assert ids("C2F/RS-Lift-v0", "mixed", control="ee_delta", reward="dense") == "c2f/rs-lift-ee_delta-dense/mixed-v0"
