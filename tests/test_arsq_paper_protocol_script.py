"""benchmarks/arsq_paper_protocol.py: what ``--list`` reads from the grids' folders (no dataset is made)."""

import json

from conftest import load_benchmark_script


def test_runs_left_prices_each_run_at_its_algorithms_finished_runs_on_its_environment(tmp_path):
    """A run not finished (or not started) costs the mean ``elapsed_seconds`` of its algorithm's finished runs on
    its environment, else on any; an algorithm without a finished run costs 0 and is named."""
    script = load_benchmark_script("arsq_paper_protocol")
    runs = tmp_path / "runs"

    def run(grid: str, algo: str, task: str, seed: int, status: str, elapsed: float = 0.0) -> None:
        folder = runs / grid / algo / f"{task}_{seed + 1}"
        folder.mkdir(parents=True)
        info = {"status": status, "elapsed_seconds": elapsed, "settings": {"algo": algo, "task": task, "seed": seed}}
        (folder / "run.json").write_text(json.dumps(info))

    run("hopper-medium", "cqn", "Hopper-v5", 0, "finished", 3600.0)
    run("hopper-medium-replay", "cqn", "Hopper-v5", 0, "finished", 7200.0)
    run("hopper-medium-replay", "cqn", "Hopper-v5", 1, "running", 100.0)  # started: counts whole
    run("halfcheetah-medium", "cqn", "HalfCheetah-v5", 0, "finished", 9000.0)
    run("hopper-medium", "bc", "Hopper-v5", 0, "finished", 360.0)
    args = script.parser().parse_args(
        ["--runs", str(runs), "--datasets", "hopper-medium", "hopper-medium-replay", "halfcheetah-medium",
         "--bottom30", "", "--algos", "cqn", "bc", "arsq"]
    )  # fmt: skip
    n_left, hours, unknown = script.runs_left(args)
    # 3 grids x 3 algos x 2 seeds, 5 finished. cqn on Hopper: 2 left at Hopper's mean (1.5 h); on HalfCheetah:
    # 1 at 2.5 h. bc: 5 left at its one run (0.1 h), HalfCheetah's included. arsq: 6 at 0.
    assert n_left == 18 - 4
    assert hours == 2 * 5400.0 / 3600 + 9000.0 / 3600 + 5 * 360.0 / 3600
    assert unknown == ["arsq"]
