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
