"""benchmarks/bc_ceiling.py: BC on a task's scripted demos, the runner's evaluation, the per-task table."""

import json
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import pytest
from conftest import load_benchmark_script


def test_summary_picks_the_tasks_where_bc_stays_below_the_threshold():
    script = load_benchmark_script("bc_ceiling")
    runs = [
        {"task": "C2F/MW-a-v3", "seed": 0, "success": 0.2},
        {"task": "C2F/MW-a-v3", "seed": 1, "success": 0.6},
        {"task": "C2F/MW-b-v3", "seed": 0, "success": 1.0},
        {"task": "C2F/RS-Lift-v0", "seed": 0, "success": 0.0},
    ]
    summary = script.summarise(runs, 0.5)
    expected = {"mean_success": pytest.approx(0.4), "per_seed": [0.2, 0.6], "seeds": [0, 1]}
    assert summary["tasks"]["C2F/MW-a-v3"] == expected
    assert summary["below_threshold"] == {"metaworld": ["C2F/MW-a-v3"], "robosuite": ["C2F/RS-Lift-v0"]}


def test_bc_ceiling_runs_a_task_resumes_and_refuses_other_settings(tmp_path):
    script = load_benchmark_script("bc_ceiling")
    out = tmp_path / "bc.json"
    argv = ["--tasks", "C2F/MW-reach-v3", "--seeds", "0", "--demos", "1", "--updates", "5", "--eval-episodes", "1",
            "--net-arch", "16", "--out", str(out)]  # fmt: skip
    script.main(argv)
    data = json.loads(out.read_text())
    (run,) = data["runs"]
    assert run["task"] == "C2F/MW-reach-v3" and run["seed"] == 0 and len(run["successes"]) == 1
    assert data["hardware"]["cpu_capability"] and "C2F/MW-reach-v3" in out.with_suffix(".md").read_text()
    script.main(argv)  # finished pairs are skipped
    assert len(json.loads(out.read_text())["runs"]) == 1
    with pytest.raises(SystemExit, match="holds runs made with"):
        script.main([*argv[:-2], "--updates", "6", "--out", str(out)])


def test_choose_tasks_takes_one_open_task_per_category_best_first():
    script = load_benchmark_script("bc_ceiling")
    bc = {  # task: mean BC success
        "C2F/MW-button-press-v3": 0.08,  # button
        "C2F/MW-coffee-button-v3": 0.96,  # button, not open
        "C2F/MW-faucet-close-v3": 0.16,  # faucet
        "C2F/MW-dial-turn-v3": 0.30,  # faucet: beats faucet-close in its category
        "C2F/MW-bin-picking-v3": 0.0,  # pick-and-place
        "C2F/MW-pick-place-v3": 0.0,  # pick-and-place, tie with bin-picking: the shorter episode limit wins
        "C2F/RS-Lift-v0": 0.24,
        "C2F/RS-Door-v0": 0.0,
        "C2F/RS-Stack-v0": 0.0,  # Door and Stack tie at 0: Stack's episode limit (150) is shorter than Door's (190)
    }
    tasks = {t: {"mean_success": v} for t, v in bc.items()}
    chosen = script.choose_tasks(tasks, 0.5, n_metaworld=2, n_robosuite=2)
    assert chosen == {
        "metaworld": ["C2F/MW-dial-turn-v3", "C2F/MW-button-press-v3"],
        "robosuite": ["C2F/RS-Lift-v0", "C2F/RS-Stack-v0"],
    }
    everything = script.choose_tasks(tasks, 0.5, n_metaworld=9, n_robosuite=9)["metaworld"]
    assert everything == ["C2F/MW-dial-turn-v3", "C2F/MW-button-press-v3", "C2F/MW-pick-place-v3"]


def test_the_ceiling_is_the_head_to_heads_bc():
    """bc_ceiling's defaults are zoo_configs/bc.yml's: the tasks are chosen by the BC the grid runs."""
    from sb3_c2f.benchmark.algos import _eval_policy_kwargs, load_hyperparams

    script = load_benchmark_script("bc_ceiling")
    defaults = vars(script.build_parser().parse_args([]))
    conf = load_hyperparams("bc", "C2F/MW-button-press-v3")
    assert defaults["net_arch"] == _eval_policy_kwargs(conf["policy_kwargs"])["net_arch"]
    assert (defaults["updates"], defaults["batch_size"], defaults["learning_rate"]) == (
        conf["offline_updates"],
        conf["batch_size"],
        conf["learning_rate"],
    )
