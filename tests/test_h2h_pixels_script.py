"""benchmarks/h2h_pixels.py: the pixel grid's tasks, algorithms, observation mode and order, and its tables."""

import json
from pathlib import Path

import numpy as np
import pytest
from conftest import load_benchmark_script

RESULTS = Path(__file__).resolve().parents[1] / "benchmarks" / "results"


@pytest.fixture
def no_demos(monkeypatch):
    """The runner's demo files named but not rendered."""
    import sb3_c2f.benchmark.cli as cli

    monkeypatch.setattr(cli, "demo_file", lambda out, task, n, view=None: Path(out) / "demos" / f"{n}.npz")


def test_tasks_are_open_meta_world_tasks_of_the_fair_grid_chosen_by_its_rule():
    px, fair = load_benchmark_script("h2h_pixels"), load_benchmark_script("h2h_fair")
    assert px.TASKS == fair.OPEN_TASKS[:2] and all(t.startswith("C2F/MW-") for t in px.TASKS)
    runs = json.loads((RESULTS / "bc_ceiling.json").read_text())["runs"]
    for task in px.TASKS:  # BC from state is below 100% on both seeds: the question is open
        assert all(r["success"] < 1.0 for r in runs if r["task"] == task)


def test_the_grid_compares_cqn_with_drqv2plus_and_bc_from_pixels_then_stacks_frames(tmp_path, no_demos):
    px = load_benchmark_script("h2h_pixels")
    planned = px.grids([1, 2], tmp_path, ["--workers", "2"])
    grid = px.specs(planned)
    first = [s for s in grid if s.run_dir.parent.parent.name == "frame_stack1"]
    stacked = [s for s in grid if s.run_dir.parent.parent.name == "frame_stack4"]
    assert {(s.task, s.algo, s.seed) for s in first} == {
        (t, a, seed) for t in px.TASKS for a in ("cqn", "drqv2plus", "bc") for seed in (0, 1)
    }
    assert {(s.task, s.algo, s.seed) for s in stacked} == {(px.TASKS[0], "cqn", 0), (px.TASKS[0], "cqn", 1)}
    assert grid[-2:] == stacked and [s.seed for s in first] == sorted(s.seed for s in first)  # tiers, then seeds
    for spec in grid:
        env = spec.settings()["env"]
        assert env["obs"] == "pixels+state" and env.get("frame_stack", 1) == (4 if spec in stacked else 1)
        assert (spec.steps, spec.eval_every, spec.eval_episodes) == (10_000, 2_000, 25)
    assert len({s.run_dir for s in grid}) == len(grid)


def test_frame_stack_table_pairs_seeds_and_claims_name_drqv2plus(tmp_path):
    from sb3_c2f.benchmark.report import RunData

    px = load_benchmark_script("h2h_pixels")
    task = px.TASKS[0]

    def run(algo, seed, final, grid="one"):
        zeros = np.zeros(2)
        return RunData(task, algo, seed, 10_000, True, np.array([0, 10_000]), np.array([0.0, final]),
                       zeros, zeros, zeros, zeros, zeros, 25, tmp_path / grid)  # fmt: skip

    one = [run("cqn", 0, 0.4), run("cqn", 1, 0.6), run("drqv2plus", 0, 0.2), run("drqv2plus", 1, 0.3),
           run("bc", 0, 0.5), run("bc", 1, 0.5)]  # fmt: skip
    four = [run("cqn", 0, 0.6, "four"), run("cqn", 1, 0.9, "four")]
    (row,) = px.frame_stack_rows(one, four)
    assert row["frames_4"] == {"mean": pytest.approx(0.75), "seeds": 2}
    assert row["four_minus_one"]["diff"] == pytest.approx(0.25) and row["four_minus_one"]["seeds"] == 2
    assert f"| `{task}` | 75% (2) | 50% (2) | +25 [" in px.frame_stack_markdown([row])
    (claim, _) = px.claims(one, px.TASKS, px.FAIR_BASELINES)
    assert claim["strongest_fair_baseline"] == "drqv2plus"
    assert claim["cqn_minus_fair"]["diff"] == pytest.approx(0.25)


@pytest.mark.slow
def test_the_script_runs_a_tiny_pixel_grid_and_writes_its_tables_and_snapshot(tmp_path, capsys):
    """Both grids in one pool with tiny networks and 40-step episodes: each grid's reports, claims.md,
    frame_stack.md, and a snapshot that a fresh folder restores (nothing is run twice)."""
    import yaml
    from test_benchmark import TINY

    px = load_benchmark_script("h2h_pixels")
    conf = tmp_path / "conf"
    conf.mkdir()
    tiny_cnn = "features_extractor_kwargs=dict(cnn_channels=(4, 4, 4, 4))"
    extra = {"cqn": "", "drqv2plus": ", num_atoms=11", "bc": ""}
    for algo in px.ALGOS:
        pixels = {"batch_size": 4, "env_kwargs": {"image_size": 64},
                  "policy_kwargs": f"dict(net_arch=[16]{extra[algo]}, {tiny_cnn})"}  # fmt: skip
        if algo == "cqn":
            pixels["demo_batch_size"] = 4
        entry = {"policy": "MlpPolicy", **TINY[algo], "buffer_size": 2000, "env_kwargs": {"max_episode_steps": 40}}
        (conf / f"{algo}.yml").write_text(yaml.safe_dump({t: entry for t in px.TASKS} | {"pixels": pixels}))
    out, snap = tmp_path / "out", tmp_path / "snap"
    tiny = ["--conf-dir", str(conf), "--steps", "20", "--eval-every", "20", "--eval-episodes", "1", "--demos", "1",
            "--bootstrap-reps", "50", "--no-progress"]  # fmt: skip
    assert px.main(["--out", str(out), "--snapshot", str(snap), *tiny]) == 0
    assert (out / "frame_stack1" / "results.md").exists() and (out / "frame_stack4" / "results.md").exists()
    claims = (snap / "claims.md").read_text()
    assert all(f"`{t}`" in claims for t in px.TASKS) and "drqv2plus" in claims
    assert f"`{px.TASKS[0]}`" in (snap / "frame_stack.md").read_text()
    runs = sorted(p.parent.relative_to(snap) for p in snap.glob("*/runs/*/*/run.json"))
    assert len(runs) == 14 and not list(snap.rglob("*.zip"))
    fresh = tmp_path / "fresh"
    capsys.readouterr()
    assert px.main(["--out", str(fresh), "--snapshot", str(snap), "--list", *tiny]) == 0
    listed = capsys.readouterr().out
    assert "restored 14 finished runs" in listed and listed.count("finished") == 15 and "not started" not in listed
