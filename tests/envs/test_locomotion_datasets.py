"""D4RL-style locomotion datasets (issue 24): a tiny SAC run, its datasets, Minari round trip, normalised score."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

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


def test_reference_run_is_reproducible_so_a_fresh_machine_makes_the_same_datasets(run, tmp_path):
    """The same seed and budget give the same SAC run, transition for transition (updates included): what lets the
    protocol's snapshot restore runs on datasets made again elsewhere (their digests match)."""
    import pickle

    again = locomotion.train_reference(TASK, 200, tmp_path / TASK, eval_every=100, eval_episodes=1, sac_kwargs=TINY_SAC)
    buffers = []
    for folder in (run.folder, again.folder):
        with open(folder / "replay_buffer.pkl", "rb") as f:
            buffers.append(pickle.load(f))
    assert buffers[1].full and buffers[1].buffer_size == 200  # every transition kept (the fixture's may be longer)
    for name in ("observations", "actions", "rewards"):
        assert np.array_equal(getattr(buffers[0], name)[:200], getattr(buffers[1], name)[:200]), name
    assert np.abs(buffers[1].actions[150:200]).sum() > 0  # after learning_starts: the trained policy's actions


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


def test_runner_scores_a_locomotion_grid_by_normalised_return(run, tmp_path, monkeypatch):
    """Issue 24: the benchmark runner takes a Gymnasium locomotion task with its Minari dataset and the
    per-dataset configs (zoo_configs/d4rl/<dataset>/), and scores its runs by D4RL's normalised score."""
    import csv
    from pathlib import Path

    from sb3_c2f.benchmark import algos, cli
    from sb3_c2f.benchmark.runner import read_json

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    ds = make_dataset(TASK, "medium", n_steps=80, reference=run.folder, dataset_id="c2f-test/hopper/m-v0")
    source = Path(__file__).resolve().parents[2] / "zoo_configs" / "d4rl" / "hopper-medium"
    tiny = {"policy_kwargs": "dict(net_arch=[16])", "batch_size": 8}
    conf = algos.write_configs(
        tmp_path / "conf", ["cqn"], [TASK], {**tiny, "demo_batch_size": 8, "learning_starts": 10}, source
    )
    algos.write_configs(conf, ["bc"], [TASK], {**tiny, "offline_updates": 5}, source)
    out = tmp_path / "grid"
    argv = ["--tasks", TASK, "--algos", "cqn", "bc", "--dataset", f"minari:{ds.dataset_id}", "--conf-dir", str(conf),
            "--steps", "30", "--eval-every", "15", "--eval-episodes", "1", "--seeds", "0", "--out", str(out),
            "--workers", "1", "--threads", "1", "--no-progress"]  # fmt: skip
    assert cli.main(argv) == 0
    refs = list(ds.references)
    for algo in ("cqn", "bc"):
        result = read_json(out / algo / "Hopper-v5_1" / "run.json")
        assert result["status"] == "finished" and result["settings"]["score_refs"] == refs
        expected = 100 * (result["final_return"] - refs[0]) / (refs[1] - refs[0])
        assert result["final_score"] == pytest.approx(expected)
        assert result["n_demo_episodes"] == len(ds.episodes)  # the whole dataset is BC data
        progress = read_json(out / algo / "Hopper-v5_1" / "progress.json")  # the live display's source
        assert progress["score"] == pytest.approx(result["final_score"])
    text = (out / "results.md").read_text()
    assert "final normalised score [95% CI]" in text and "final success" not in text
    rows = list(csv.DictReader((out / "results.csv").open()))
    last = [r for r in rows if r["algo"] == "cqn"][-1]
    score = 100 * (float(last["return_mean"]) - refs[0]) / (refs[1] - refs[0])
    assert float(last["normalised_score"]) == pytest.approx(score, abs=0.01)
    # Without a dataset a locomotion task is refused, naming the fix.
    with pytest.raises(SystemExit, match="Hopper-v5 has no scripted demos: give it a dataset, e.g. --dataset minari:"):
        cli.main(["--tasks", TASK, "--algos", "bc", "--out", str(tmp_path / "none")])


def test_paper_protocol_script_builds_one_runner_grid_per_dataset():
    """The fast smoke of the end-to-end test below: the grids and the runner command of each (exact)."""
    from conftest import load_benchmark_script

    script = load_benchmark_script("arsq_paper_protocol")
    args = script.parser().parse_args(["--runs", "r", "--conf-root", "c"])
    names = [name for name, _, _ in script.grids(args)]
    hopper, cheetah = ([f"{t}-{q}" for q in script.QUALITIES] for t in ("hopper", "halfcheetah"))
    assert names == [*hopper, "hopper-medium-replay-bottom30", *cheetah]  # the bottom-30% grid beside its task's
    name, dataset, source = script.grids(args)[3]
    assert source == "minari:c2f/hopper/medium-replay-v0?select=bottom30"
    argv = [
        "--tasks", "Hopper-v5", "--algos", "arsq", "cqn", "bc", "--dataset", source, "--bc-data", "all",
        "--conf-dir", "c/hopper-medium-replay", "--steps", "10000", "--eval-every", "2000", "--eval-episodes", "10",
        "--checkpoint-every", "500", "--seeds", "0", "1", "--out", "r/hopper-medium-replay-bottom30", "--workers", "2",
        "--threads", "1", "--no-progress",
    ]  # fmt: skip
    assert script.runner_argv(args, name, dataset, source) == argv
    seed_1 = script.runner_argv(args, name, dataset, source, [1])  # one seed tier
    assert seed_1[seed_1.index("--seeds") : seed_1.index("--out")] == ["--seeds", "1"]
    assert len(script.grids(script.parser().parse_args(["--walker", "--bottom30", ""]))) == 9


def test_paper_protocol_summary_shows_each_grids_mean_learning_curve_and_says_when_partial():
    """A short budget's final scores do not say whether a method was still rising: the summary's curve table does
    (mean over each algorithm's finished runs, exact; a mean that rounds to zero prints 0.0, not -0.0)."""
    from conftest import load_benchmark_script

    script = load_benchmark_script("arsq_paper_protocol")
    steps = [0, 5, 10]
    rows = [
        {"algo": "cqn", "seed": 0, "curve": [0.0, 10.0, 30.0], "timesteps": steps},
        {"algo": "cqn", "seed": 1, "curve": [-0.02, 20.0, 10.0], "timesteps": steps},
        {"algo": "bc", "seed": 0, "curve": [25.0, 25.0, 25.0], "timesteps": steps},
    ]
    summary = {"grids": {"hopper-medium": {"rows": rows}, "halfcheetah-medium": {"rows": []}}}
    assert script.curves_markdown(summary, ["arsq", "cqn", "bc"])[-3:] == [
        "|---|---|---|---|---|---|",
        "| hopper-medium | cqn | 2 | 0.0 | 15.0 | 20.0 |",
        "| hopper-medium | bc | 1 | 25.0 | 25.0 | 25.0 |",
    ]
    assert script.curves_markdown({"grids": {"hopper-medium": {"rows": []}}}, ["cqn"]) == []
    # A summary of unfinished grids says so at the top: 3 of 2 grids x 3 algorithms x 2 seeds.
    args = {"algos": ["arsq", "cqn", "bc"], "seeds": [0, 1], "steps": 10, "eval_every": 5, "eval_episodes": 1,
            "dataset_steps": 60, "conf_root": "c"}  # fmt: skip
    meta = {"command": "python benchmarks/arsq_paper_protocol.py", "commit": "0" * 40, "machine": "m", "args": args}
    grids = {name: {**grid, "pairs": 0, "mean": {}} for name, grid in summary["grids"].items()}
    text = script.markdown({"grids": grids, "pooled": {}}, meta)
    assert "**Partial: 3 of 12 runs finished** (the others have not finished yet)." in text
    assert "| hopper-medium | cqn | 2 | 0.0 | 15.0 | 20.0 |" in text


def test_paper_protocol_gives_a_ratio_only_where_cqns_score_is_clear_of_the_random_policys():
    """ARSQ / CQN of normalised scores: none where CQN's mean is under the floor (near 0 it is noise over noise),
    ARSQ's is below 0 or either is missing; otherwise the plain ratio of the means."""
    from conftest import load_benchmark_script

    script = load_benchmark_script("arsq_paper_protocol")
    ratio = load_benchmark_script("_shared").ratio_of_means
    assert script.RATIO_FLOOR == 10.0
    assert ratio(12.3, 0.6, 10.0) is None and ratio(30.0, 9.99, 10.0) is None and ratio(-1.0, 40.0, 10.0) is None
    assert ratio(16.1, None, 10.0) is None and ratio(None, 34.7, 10.0) is None
    assert ratio(0.0, 10.0, 10.0) == 0.0 and ratio(16.2, 32.4, 10.0) == pytest.approx(0.5)

    def grid(cqn: list[float]) -> dict:
        rows = [{"task": "h", "seed": s, "algo": a, "final": v}
                for a, vals in (("arsq", [12.0, 14.0]), ("cqn", cqn)) for s, v in enumerate(vals)]  # fmt: skip
        return script.compare(rows, ["arsq", "cqn"], "final", script.RATIO_FLOOR)

    assert grid([0.2, 1.0])["arsq_over_cqn"] is None  # the summary's rule: hopper-medium-replay's 0.6
    assert grid([20.0, 32.0])["arsq_over_cqn"] == pytest.approx(0.5)


def test_paper_protocol_list_says_which_runs_finished_and_how_far_the_others_got(tmp_path, capsys):
    import json

    from conftest import load_benchmark_script

    script = load_benchmark_script("arsq_paper_protocol")
    grid = tmp_path / "hopper-medium"
    for algo, seed, status, steps in [("cqn", 0, "finished", 10_000), ("arsq", 0, "running", 4_951),
                                      ("arsq", 1, "failed", None)]:  # fmt: skip
        run = grid / algo / f"Hopper-v5_{seed + 1}"
        run.mkdir(parents=True)
        info = {"status": status, "settings": {"seed": seed}, "elapsed_seconds": 3600.0}
        (run / "run.json").write_text(json.dumps(info))
        if steps is not None:
            (run / "progress.json").write_text(json.dumps({"status": status, "timesteps": steps}))
    assert script.grid_state(grid) == (
        "finished: cqn seed 0; started: arsq seed 0 at 4,951 steps, arsq seed 1 at 0 steps (failed)"
    )
    assert script.grid_state(tmp_path / "none") == "finished: none; started: none"
    assert script.main(["--runs", str(tmp_path), "--datasets", "hopper-medium", "--bottom30", "", "--list"]) == 0
    assert capsys.readouterr().out == (
        "hopper-medium: minari:c2f/hopper/medium-v0, 6 runs, finished: cqn seed 0; started: arsq seed 0 at 4,951 "
        "steps, arsq seed 1 at 0 steps (failed)\n"
        "left: 5 runs, about 1.0 lane-hours at the finished runs' wall-clock (0.5 h on 2 lanes) (no finished run "
        "yet, counted as 0: arsq, bc)\n"
    )


def test_paper_protocol_prices_each_run_left_at_its_algorithms_finished_runs_on_its_environment(tmp_path):
    """A run not finished (or not started) costs the mean ``elapsed_seconds`` of its algorithm's finished runs on
    its environment, else on any; an algorithm without a finished run costs 0 and is named."""
    import json

    from conftest import load_benchmark_script

    script = load_benchmark_script("arsq_paper_protocol")

    def run(grid: str, algo: str, seed: int, status: str, elapsed: float) -> None:
        folder = tmp_path / grid / algo / f"Env-v5_{seed + 1}"
        folder.mkdir(parents=True)
        (folder / "run.json").write_text(json.dumps({"status": status, "elapsed_seconds": elapsed,
                                                     "settings": {"seed": seed}}))  # fmt: skip

    run("hopper-medium", "cqn", 0, "finished", 3600.0)
    run("hopper-medium-replay", "cqn", 0, "finished", 7200.0)
    run("hopper-medium-replay", "cqn", 1, "running", 100.0)  # started: counts whole
    run("halfcheetah-medium", "cqn", 0, "finished", 9000.0)
    run("hopper-medium", "bc", 0, "finished", 360.0)
    args = script.parser().parse_args(
        ["--runs", str(tmp_path), "--datasets", "hopper-medium", "hopper-medium-replay", "halfcheetah-medium",
         "--bottom30", "", "--algos", "cqn", "bc", "arsq"]
    )  # fmt: skip
    n_left, hours, unknown = script.runs_left(args)
    # 3 grids x 3 algos x 2 seeds, 4 finished. cqn on Hopper: 2 left at Hopper's mean (1.5 h); on HalfCheetah:
    # 1 at 2.5 h. bc: 5 left at its one run (0.1 h), HalfCheetah's included. arsq: 6 at 0.
    assert n_left == 18 - 4
    assert hours == (2 * 5400.0 + 9000.0 + 5 * 360.0) / 3600
    assert unknown == ["arsq"]


def test_paper_protocol_makes_every_dataset_first_then_runs_seed_tiers(tmp_path, monkeypatch):
    """Every dataset is made before any run; then one pool (one ``run_grid`` call, no report of its own) with
    seed 0 of every grid first, then seed 1; then each grid that has runs gets one report over all of them."""
    from conftest import load_benchmark_script

    from sb3_c2f.benchmark import cli

    script = load_benchmark_script("arsq_paper_protocol")
    calls: list[tuple[Any, ...]] = []
    monkeypatch.setattr(script, "ensure_dataset", lambda dataset, args: calls.append(("data", dataset)))

    def build_specs(args: Any) -> list[tuple[str, str, int]]:
        return [(Path(args.out).name, algo, seed) for algo in args.algos for seed in args.seeds]

    def run_grid(specs: list[Any], args: Any, out: Path, reports: bool = True) -> int:
        calls.append(("pool", specs, args.workers, reports))
        return 0

    def report_only(argv: list[str]) -> int:
        assert argv[0] == "--report-only"
        calls.append(("report", Path(argv[argv.index("--out") + 1]).name))
        return 0

    monkeypatch.setattr(cli, "build_specs", build_specs)
    monkeypatch.setattr(cli, "run_grid", run_grid)
    monkeypatch.setattr(cli, "main", report_only)
    monkeypatch.setattr(script, "summarise", lambda args: {"grids": {}, "pooled": {}})
    monkeypatch.setattr(script, "save_snapshot", lambda args, specs: calls.append(("snapshot", len(specs))))
    finished = tmp_path / "runs" / "halfcheetah-medium" / "cqn" / "HalfCheetah-v5_1"
    finished.mkdir(parents=True)
    (finished / "run.json").write_text("{}")
    argv = ["--datasets", "hopper-medium", "halfcheetah-medium", "--bottom30", "", "--seeds", "0", "1",
            "--algos", "cqn", "bc", "--runs", str(tmp_path / "runs"), "--results", str(tmp_path),
            "--snapshot", str(tmp_path / "snapshot")]  # fmt: skip
    assert script.main(argv) == 0
    tier = [(grid, algo) for grid in ("hopper-medium", "halfcheetah-medium") for algo in ("cqn", "bc")]
    assert calls == [
        ("data", "hopper-medium"), ("data", "halfcheetah-medium"),
        ("pool", [*((g, a, 0) for g, a in tier), *((g, a, 1) for g, a in tier)], 2, False),
        ("report", "halfcheetah-medium"), ("snapshot", 8),
    ]  # fmt: skip
    calls.clear()
    monkeypatch.setattr(script, "describe", lambda args: {"datasets": {}, "reference_runs": {}})
    assert script.main([*argv, "--data-only"]) == 0
    assert calls == [("data", "hopper-medium"), ("data", "halfcheetah-medium")]  # --data-only: no run, no report


def test_paper_protocol_estimate_times_each_config_and_sizes_the_grids(tmp_path):
    """``--estimate N``: seconds per update of each RL algorithm at the dataset's config, the grids'
    lane-hours from them (updates = env steps, times seeds), and no grid run."""
    import json

    from conftest import load_benchmark_script

    from sb3_c2f.benchmark import algos

    script = load_benchmark_script("arsq_paper_protocol")
    source = script.ROOT / "zoo_configs" / "d4rl" / "hopper-medium"
    conf = tmp_path / "conf" / "hopper-medium"
    tiny = {"policy_kwargs": "dict(net_arch=[16])", "batch_size": 8, "demo_batch_size": 8}
    algos.write_configs(conf, ["cqn"], [TASK], tiny, source)
    argv = ["--estimate", "2", "--datasets", "hopper-medium", "--bottom30", "", "--algos", "cqn", "bc",
            "--steps", "1000", "--seeds", "0", "1", "--conf-root", str(conf.parent), "--runs", str(tmp_path / "runs"),
            "--results", str(tmp_path)]  # fmt: skip
    assert script.main(argv) == 0
    cost = json.loads((tmp_path / "arsq_protocol_cost.json").read_text())
    per_update = cost["seconds_per_update"]["hopper-medium"]
    assert list(per_update) == ["cqn"] and per_update["cqn"] > 0  # bc trains offline: not an RL update
    assert cost["lane_hours_at_steps"] == {"hopper-medium": pytest.approx(per_update["cqn"] * 1000 * 2 / 3600)}
    assert cost["total_lane_hours"] == pytest.approx(cost["lane_hours_at_steps"]["hopper-medium"])
    assert not (tmp_path / "runs").exists()


def test_paper_protocol_describe_lists_the_datasets_made_and_their_sac_run(run, tmp_path, monkeypatch):
    """``--describe``: each dataset made so far with its size, returns and normalised score, the SAC run's
    checkpoints; datasets not made yet are left out."""
    from conftest import load_benchmark_script

    script = load_benchmark_script("arsq_paper_protocol")
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    ds = make_dataset(TASK, "medium", n_steps=60, reference=run.folder)
    argv = ["--describe", "--datasets", "hopper-medium", "hopper-medium-expert", "--bottom30", "",
            "--references", str(run.folder.parent), "--results", str(tmp_path)]  # fmt: skip
    assert script.main(argv) == 0
    record = json.loads((tmp_path / "locomotion_datasets.json").read_text())
    assert list(record["datasets"]) == ["hopper-medium"]
    made = record["datasets"]["hopper-medium"]
    assert (made["id"], made["episodes"], made["transitions"]) == (ds.dataset_id, len(ds.episodes), 60)
    assert made["normalised_score"] == pytest.approx(ds.normalized_score)
    # Its discounted returns against the CQN config's support: the share of steps whose targets get clipped.
    from sb3_c2f.common.distributional import returns_to_go

    g = np.concatenate([returns_to_go(ep["rewards"], 0.99) for ep in ds.episodes])
    coverage = made["cqn_support"]
    assert coverage["support"] == [0.0, 4000.0] and coverage["return_to_go_max"] == pytest.approx(g.max())
    assert coverage["share_outside"] == pytest.approx(np.mean(g < 0))
    sac = record["reference_runs"][TASK]
    assert (sac["medium_step"], sac["expert_step"]) == (run.medium_step, run.expert_step)
    assert "| `c2f/hopper/medium-v0` |" in (tmp_path / "locomotion_datasets.md").read_text()
    # A machine that made the dataset from its action file has no SAC run: the run as the dataset records it, with
    # the evaluations of the last record where that describes the same run.
    elsewhere = [*argv[: argv.index("--references") + 1], str(tmp_path / "no-runs"), *argv[argv.index("--results") :]]
    assert script.main(elsewhere) == 0
    assert json.loads((tmp_path / "locomotion_datasets.json").read_text())["reference_runs"][TASK] == sac
    (tmp_path / "locomotion_datasets.json").unlink()
    assert script.main(elsewhere) == 0
    recorded = json.loads((tmp_path / "locomotion_datasets.json").read_text())["reference_runs"][TASK]
    assert recorded == {**sac, "evaluations": None}


@pytest.mark.slow
def test_paper_protocol_script_makes_the_dataset_runs_its_grid_and_summarises(run, tmp_path, monkeypatch, capsys):
    """benchmarks/arsq_paper_protocol.py end to end at a tiny size: the dataset from its action file, the runner's
    grid with the dataset's configs, the summary of normalised scores (issue 24); its snapshot restored elsewhere."""
    import json

    import minari
    from conftest import load_benchmark_script

    from sb3_c2f.benchmark import algos

    script = load_benchmark_script("arsq_paper_protocol")
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    source = script.ROOT / "zoo_configs" / "d4rl" / "hopper-medium"
    conf = tmp_path / "conf" / "hopper-medium"
    tiny = {"policy_kwargs": "dict(net_arch=[16])", "batch_size": 8}
    algos.write_configs(conf, ["cqn"], [TASK], {**tiny, "demo_batch_size": 8, "learning_starts": 10}, source)
    algos.write_configs(conf, ["bc"], [TASK], {**tiny, "offline_updates": 5}, source)
    argv = ["--datasets", "hopper-medium", "--bottom30", "", "--algos", "cqn", "bc", "--seeds", "0",
            "--steps", "20", "--eval-every", "10", "--eval-episodes", "1", "--dataset-steps", "60",
            "--runs", str(tmp_path / "runs"), "--references", str(run.folder.parent), "--reference-steps", "0",
            "--conf-root", str(conf.parent), "--results", str(tmp_path / "results"), "--workers", "1",
            "--snapshot", str(tmp_path / "snapshot")]  # fmt: skip
    assert script.main(argv) == 0
    record = json.loads((tmp_path / "results" / "arsq_paper_protocol.json").read_text())
    grid = record["grids"]["hopper-medium"]
    assert grid["dataset"] == "minari:c2f/hopper/medium-v0" and grid["pairs"] == 1
    refs = locomotion.dataset_references("c2f/hopper/medium-v0")
    for row in grid["rows"]:
        run_dir = tmp_path / "runs" / "hopper-medium" / row["algo"] / "Hopper-v5_1"
        result = json.loads((run_dir / "run.json").read_text())
        assert row["final"] == pytest.approx(result["final_score"])
        assert row["final"] == pytest.approx(100 * (result["final_return"] - refs[0]) / (refs[1] - refs[0]))
        assert grid["mean"][row["algo"]] == pytest.approx(row["final"])  # one seed: the mean is the run
    text = (tmp_path / "results" / "arsq_paper_protocol.md").read_text()
    assert "| hopper-medium | 1 |" in text and "500k" in text and "| hopper-medium | cqn | 1 | " in text
    assert "Partial" not in text  # every run of the grid finished
    # The length of the SAC run the dataset came from, as its metadata records it: here the committed action file's
    # (benchmarks/data/locomotion/), not the tiny run --references points at. No ratio without an ARSQ row.
    steps = json.loads(minari.load_dataset("c2f/hopper/medium-v0").storage.metadata["c2f_dataset"])["sac_steps"]
    assert steps == 300_000 != locomotion.ReferenceRun.read(run.folder).steps
    assert record["sac_steps"] == {"Hopper-v5": steps} and f"Hopper-v5 {steps:,} steps" in text
    assert grid.get("arsq_over_cqn") is None
    with pytest.raises(SystemExit, match="not a dataset of the protocol"):
        script.main(["--datasets", "hopper-easy", "--list"])
    # Another machine: a fresh --runs restores both finished runs from the snapshot (the data it writes again has the
    # recorded digest) and runs nothing again.
    kept = tmp_path / "snapshot" / "hopper-medium" / "runs"
    assert sorted(p.parent.parent.name for p in kept.glob("*/*/run.json")) == ["bc", "cqn"]
    assert (kept / "demos.json").exists()  # the data's digest (the file itself too, at this tiny size)
    # The snapshot has the summary of the runs it holds (at a session's end: of the grids so far).
    assert (tmp_path / "snapshot" / "arsq_paper_protocol.md").read_text().split("\n")[3:] == text.split("\n")[3:]
    # No SAC run there (the datasets come from their action files): the summary reads its length from the dataset.
    fresh = [*argv, "--runs", str(tmp_path / "fresh"), "--references", str(tmp_path / "no-sac-runs")]
    capsys.readouterr()
    assert script.main(fresh) == 0
    printed = capsys.readouterr().out
    assert "restored 2 finished runs" in printed and "not restored" not in printed
    assert json.loads((tmp_path / "results" / "arsq_paper_protocol.json").read_text())["sac_steps"] == {TASK: steps}
    assert not list((tmp_path / "fresh" / "hopper-medium").glob("*/*/checkpoint*"))  # nothing trained here


@pytest.mark.parametrize("quality", ["medium-expert", "medium-replay"])
def test_action_file_makes_the_same_dataset_again(run, tmp_path, monkeypatch, quality):
    """A dataset kept as its actions (portable: MuJoCo's rollouts are the same on every CPU, a SAC run is not)
    is made again bit for bit, policy episodes (seeded resets) and the replay buffer's (SB3's unseeded resets
    and action unscaling) alike; a file whose actions give other episodes is refused."""
    from sb3_c2f.common.demos import load_minari

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    ds_id = f"c2f-test/hopper/{quality}-v0"
    made = make_dataset(TASK, quality, n_steps=60, reference=run.folder, dataset_id=ds_id)
    original = load_minari(ds_id)
    assert len(original) > 1  # Hopper's early episodes end fast: several resets to replay
    path = locomotion.save_actions(ds_id, tmp_path / "actions" / f"{quality}.npz")
    with np.load(path) as f:
        assert f["actions"].shape == (sum(len(ep["actions"]) for ep in original), 3)
        assert f["transform"].item() == ("sb3_unscale" if quality == "medium-replay" else "none")
    again = locomotion.dataset_from_actions(path, "c2f-test/hopper/again-v0")
    assert again.references == made.references == locomotion.dataset_references("c2f-test/hopper/again-v0")
    loaded = load_minari("c2f-test/hopper/again-v0")
    assert locomotion.episodes_digest(loaded) == locomotion.episodes_digest(original)
    for a, b in zip(loaded, original, strict=True):
        for key in ("observations", "actions", "rewards", "terminations", "truncations"):
            assert a[key].dtype == b[key].dtype and np.array_equal(a[key], b[key]), key
        assert a["seed"] == b["seed"]
    with pytest.raises(FileExistsError, match="overwrite=True"):
        locomotion.dataset_from_actions(path, "c2f-test/hopper/again-v0")
    with np.load(path) as f:
        tampered = {k: f[k] for k in f.files}
    tampered["actions"] = tampered["actions"] * np.float32(0.999)
    np.savez(tmp_path / "tampered.npz", **tampered)
    with pytest.raises(ValueError, match="other episodes on this machine|ends at step"):
        locomotion.dataset_from_actions(tmp_path / "tampered.npz", "c2f-test/hopper/tampered-v0")
    np.savez(tmp_path / "other.npz", actions=tampered["actions"])
    with pytest.raises(ValueError, match="not an action file"):
        locomotion.dataset_from_actions(tmp_path / "other.npz")


def test_paper_protocol_saves_action_files_and_makes_missing_datasets_from_them(run, tmp_path, monkeypatch):
    """``--save-actions`` writes ``<dataset>.npz`` for the datasets made here; on a machine without the dataset
    (and without any SAC run) ``ensure_dataset`` makes it from that file, the same episodes."""
    import minari
    from conftest import load_benchmark_script

    from sb3_c2f.common.demos import load_minari

    script = load_benchmark_script("arsq_paper_protocol")
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    make_dataset(TASK, "medium", n_steps=60, reference=run.folder)
    original = locomotion.episodes_digest(load_minari("c2f/hopper/medium-v0"))
    common = ["--datasets", "hopper-medium", "hopper-medium-expert", "--bottom30", "",
              "--actions", str(tmp_path / "actions")]  # fmt: skip
    assert script.main([*common, "--save-actions"]) == 0
    assert sorted(p.name for p in (tmp_path / "actions").iterdir()) == ["hopper-medium.npz"]  # only what is made
    minari.delete_dataset("c2f/hopper/medium-v0")
    args = script.parser().parse_args(
        [*common, "--references", str(tmp_path / "no-sac-runs"), "--reference-steps", "0"]
    )
    assert script.ensure_dataset("hopper-medium", args) == "c2f/hopper/medium-v0"
    assert locomotion.episodes_digest(load_minari("c2f/hopper/medium-v0")) == original
    with pytest.raises(SystemExit, match="no SAC reference run"):  # no file, no run: the fix is named
        script.ensure_dataset("hopper-medium-expert", args)
