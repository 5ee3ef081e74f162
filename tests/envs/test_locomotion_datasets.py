"""D4RL-style locomotion datasets (issue 24): a tiny SAC run, its datasets, Minari round trip, normalised score."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from c2f_envs import make_dataset
from c2f_envs.datasets import locomotion

TASK = "Hopper-v5"
TINY_SAC = {"learning_starts": 50, "batch_size": 16, "policy_kwargs": {"net_arch": [16]}}


def set_evaluations(folder, returns):
    """Give the run's checkpoints known returns (a 200-step run's are noise, often below random)."""
    path = folder / "progress.json"
    record = json.loads(path.read_text())
    record["evaluations"] = [[step, ret] for (step, _), ret in zip(record["evaluations"], returns, strict=False)]
    path.write_text(json.dumps(record))
    return locomotion.ReferenceRun.read(folder)


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("sac") / TASK
    trained = locomotion.train_reference(TASK, 200, folder, eval_every=100, eval_episodes=1, sac_kwargs=TINY_SAC)
    return set_evaluations(folder, [trained.random_return + 10.0, trained.random_return + 30.0])


def test_reference_run_records_checkpoints_references_and_resumes(run):
    assert [step for step, _ in run.evaluations] == [100, 200]
    assert all(run.checkpoint(step).exists() for step, _ in run.evaluations)
    # Expert: the best checkpoint; medium: the first to cover a third of the way from random to expert.
    assert (run.expert_step, run.expert_return, run.medium_step) == (200, run.random_return + 30.0, 100)
    assert (
        dataclasses.replace(
            run, evaluations=[(100, run.random_return + 9.0), (200, run.random_return + 30.0)]
        ).medium_step
        == 200
    )
    with pytest.raises(ValueError, match="has not beaten random actions yet"):
        _ = dataclasses.replace(run, evaluations=[(100, run.random_return - 1.0)]).medium_step
    resumed = locomotion.train_reference(TASK, 300, run.folder, eval_every=100, eval_episodes=1, sac_kwargs=TINY_SAC)
    assert resumed.evaluations[:2] == run.evaluations and resumed.steps == 300
    assert resumed.checkpoint(300).exists()
    set_evaluations(run.folder, [run.random_return + 10.0, run.random_return + 30.0, run.random_return + 20.0])
    with pytest.raises(ValueError, match="multiple of eval_every"):
        locomotion.train_reference(TASK, 150, run.folder, eval_every=100)


def test_medium_replay_is_the_replay_buffer_up_to_the_medium_checkpoint(run):
    episodes = locomotion.replay_episodes(run, 150)
    assert sum(len(ep["actions"]) for ep in episodes) == 150
    for ep in episodes:
        assert len(ep["observations"]) == len(ep["actions"]) + 1
        assert ep["terminations"][-1] or ep["truncations"][-1]
        assert not (ep["terminations"][:-1] | ep["truncations"][:-1]).any()  # one end, at the end
    assert episodes[-1]["truncations"][-1]  # cut at 150
    import pickle

    with open(run.folder / "replay_buffer.pkl", "rb") as f:
        buffer = pickle.load(f)
    np.testing.assert_array_equal(np.concatenate([ep["actions"] for ep in episodes]), buffer.actions[:150, 0])
    # Within an episode the next observation of a step is the observation of the next one.
    first = len(episodes[0]["actions"])
    np.testing.assert_array_equal(episodes[0]["observations"][1:], buffer.next_observations[:first, 0])


def test_dataset_round_trip_through_minari_with_its_normalised_score(run, tmp_path, monkeypatch):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    ds = make_dataset(TASK, "medium-expert", n_steps=60, reference=run.folder, dataset_id="c2f-test/hopper/me-v0")
    assert sum(len(ep["actions"]) for ep in ds.episodes) == 60
    assert ds.references == (run.random_return, run.expert_return)
    assert locomotion.dataset_references(ds.dataset_id) == ds.references
    from sb3_c2f.common.demos import load_minari

    loaded = load_minari(ds.dataset_id)
    returns = [float(np.sum(ep["rewards"])) for ep in loaded]
    np.testing.assert_allclose(returns, [float(np.sum(ep["rewards"])) for ep in ds.episodes], rtol=1e-6)
    scores = locomotion.normalized_score(returns, *locomotion.dataset_references(ds.dataset_id))
    expected = 100 * (np.asarray(returns) - run.random_return) / (run.expert_return - run.random_return)
    np.testing.assert_allclose(scores, expected)
    assert ds.normalized_score == pytest.approx(float(np.mean(expected)))
    random = make_dataset(TASK, "random", n_steps=40, seed=3, reference=run.folder, dataset_id="c2f-test/hopper/r-v0")
    assert sum(len(ep["actions"]) for ep in random.episodes) == 40
    assert [ep["seed"] for ep in random.episodes] == list(range(3, 3 + len(random.episodes)))


def test_bad_locomotion_arguments_name_the_fix(run, tmp_path):
    with pytest.raises(ValueError, match="give n_steps, not n_episodes"):
        make_dataset(TASK, "medium", 10, reference=run.folder)
    with pytest.raises(ValueError, match="quality must be one of"):
        make_dataset(TASK, "noisy", n_steps=10, reference=run.folder)
    with pytest.raises(FileNotFoundError, match="train one first"):
        make_dataset(TASK, "medium", n_steps=10, reference=tmp_path / "none")
    with pytest.raises(ValueError, match="No locomotion datasets"):
        locomotion.train_reference("Ant-v5", 100, tmp_path, eval_every=100)
    with pytest.raises(ValueError, match="n_steps and reference are for the locomotion tasks"):
        make_dataset("C2F/FineReach-v0", "expert", 2, n_steps=10)
