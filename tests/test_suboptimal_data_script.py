"""benchmarks/suboptimal_data.py: the runner command it builds and its summary of run folders (exact values)."""

import argparse
import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import load_benchmark_script

from sb3_c2f.benchmark.algos import load_hyperparams
from sb3_c2f.benchmark.cli import parser as runner_parser

TASKS = ["C2F/MW-drawer-open-v3", "C2F/MW-button-press-v3"]
DENSE_CONFIGS = Path(__file__).resolve().parent.parent / "zoo_configs" / "metaworld_dense"


@pytest.fixture(scope="module")
def script():
    return load_benchmark_script("suboptimal_data")


def _fake_run(out: Path, task: str, algo: str, seed: int, success: list[float], finished: bool = True) -> None:
    """A run folder as the runner leaves it: run.json, evaluations.npz (4 eval episodes, steps 0/250/500) and the
    config entry it used (the packaged one)."""
    run_dir = out / algo / f"{task.replace('/', '-')}_{seed + 1}"
    (run_dir / task.replace("/", "-")).mkdir(parents=True)
    config = {**load_hyperparams(algo, task), "n_timesteps": 500}
    (run_dir / task.replace("/", "-") / "config.yml").write_text(yaml.safe_dump(config))
    settings = {"task": task, "algo": algo, "seed": seed, "steps": 500, "eval_every": 250, "eval_episodes": 4,
                "pretrain": 750, "demos": f"{task.replace('/', '-')}_noisy_4.npz"}  # fmt: skip
    (run_dir / "run.json").write_text(json.dumps({"settings": settings, "status": "finished" if finished else "x"}))
    hits = np.array([[i < round(4 * s) for i in range(4)] for s in success], dtype=np.float64)
    n = len(success)
    np.savez(
        run_dir / "evaluations.npz",
        timesteps=np.array([0, 250, 500][:n]),
        results=hits,
        ep_lengths=np.full((n, 4), 100),
        successes=hits,
        train_seconds=np.arange(1.0, n + 1),
        elapsed_seconds=np.arange(1.0, n + 1) * 60,
    )


def test_runner_argv_is_a_valid_runner_command(script):
    args = argparse.Namespace(tasks=TASKS, algos=["arsq", "cqn"], runs="runs", workers=1, threads=1, reward="sparse",
                              bc_data=None, conf_dir=None, **script.DEFAULTS)  # fmt: skip
    parsed = runner_parser().parse_args(script.runner_argv(args, "mixed"))
    assert (parsed.dataset, parsed.demos, parsed.pretrain, parsed.steps) == ("mixed", 50, 750, 500)
    assert parsed.out == str(Path("runs") / "ds_mixed") and parsed.seeds == [0, 1] and parsed.tasks == TASKS
    assert (parsed.reward, parsed.bc_data) == ("sparse", None)
    # The ARSQ paper's protocol (issue 24): dense rewards, every episode as BC data, its own run folders.
    paper = argparse.Namespace(**{**vars(args), "reward": "dense", "bc_data": "all", "conf_dir": "zoo_configs/d"})
    parsed = runner_parser().parse_args(script.runner_argv(paper, "mixed"))
    assert (parsed.reward, parsed.bc_data, parsed.out) == ("dense", "all", str(Path("runs") / "ds_mixed_dense_all"))
    assert parsed.conf_dir == "zoo_configs/d"


def test_summary_pairs_runs_and_computes_offline_and_final(script, tmp_path, monkeypatch):
    out = tmp_path / "ds_noisy"
    # drawer-open: ARSQ 50% -> 100%, CQN 25% -> 50%; button-press: ARSQ 0% -> 25%, CQN 25% -> 25%
    _fake_run(out, TASKS[0], "arsq", 0, [0.5, 0.75, 1.0])
    _fake_run(out, TASKS[0], "cqn", 0, [0.25, 0.25, 0.5])
    _fake_run(out, TASKS[1], "arsq", 0, [0.0, 0.0, 0.25])
    _fake_run(out, TASKS[1], "cqn", 0, [0.25, 0.5, 0.25])
    _fake_run(out, TASKS[1], "arsq", 1, [0.75, 1.0], finished=False)  # unfinished: an offline value only
    _fake_run(out, TASKS[1], "cqn", 1, [0.5, 0.5, 0.5])
    _fake_run(out, TASKS[1], "cqn", 2, [1.0, 1.0, 1.0])  # a seed outside --seeds
    from sb3_c2f.common.demos import save_episodes

    episode = {"observations": np.zeros((3, 2), np.float32), "actions": np.zeros((2, 1), np.float32),
               "terminations": np.zeros(2, bool), "truncations": np.array([False, True])}  # fmt: skip
    save_episodes(
        out / "demos" / f"{TASKS[0].replace('/', '-')}_noisy_4.npz",
        [
            {**episode, "rewards": np.array([0.0, r], np.float32), "infos": {"is_success": np.array([False, r > 0])}}
            for r in (1.0, 0.0, 0.0, 1.0)
        ],  # fmt: skip
    )
    monkeypatch.setattr(script, "RESULTS", tmp_path / "results")
    small = ["--qualities", "noisy", "--algos", "arsq", "cqn", "--demos", "4", "--eval-episodes", "4"]
    assert script.main(["--summary-only", "--runs", str(tmp_path), "--tasks", *TASKS, *small, "--seeds", "0", "1"]) == 0
    summary = json.loads((tmp_path / "results" / "suboptimal_data.json").read_text())
    offline, final = summary["aggregate"]["noisy"]["offline"], summary["aggregate"]["noisy"]["final"]
    assert offline["pairs"] == 3 and final["pairs"] == 2  # the unfinished run has an offline value only
    assert offline["mean"] == {"arsq": pytest.approx((0.5 + 0.0 + 0.75) / 3), "cqn": pytest.approx(1 / 3)}
    assert final["mean"] == {"arsq": pytest.approx(0.625), "cqn": pytest.approx(0.375)}
    assert final["arsq_minus_cqn"]["mean"] == pytest.approx(0.25)  # (+0.5, 0.0)
    assert final["arsq_over_cqn"] == pytest.approx(0.625 / 0.375)
    assert summary["datasets"]["noisy"] == {TASKS[0]: 0.5, TASKS[1]: None}
    text = (tmp_path / "results" / "suboptimal_data.md").read_text()
    assert "| noisy | final | 2 | 62% | 38% | +25 pp [" in text
    assert "--summary-only" not in summary["meta"]["command"]
    assert f"| noisy | {TASKS[0]} | 50% | 50% (50%) | 100% (100%) | 25% (25%) | 50% (50%) |" in text
    with pytest.raises(ValueError, match=r"another setting \(pretrain: 750 there, 1000 asked\)"):
        script.main(["--summary-only", "--runs", str(tmp_path), *small, "--pretrain", "1000"])
    # Runs made with the packaged configs are not the dense-reward configs' runs (the config entries differ).
    with pytest.raises(ValueError, match=r"another setting \(.*levels: None there, 1 asked"):
        script.main(["--summary-only", "--runs", str(tmp_path), *small, "--conf-dir", str(DENSE_CONFIGS)])


def test_no_ratio_where_cqns_success_is_under_ten_percent(script):
    """6% against 3% success is not "2.00x": under a CQN mean of 10% (or with ARSQ's below 0) the ratio is None,
    the paired difference is still given."""

    def agg(arsq: list[float], cqn: list[float]) -> dict:
        rows = [{"task": "T", "seed": s, "algo": a, "final": v}
                for a, vals in (("arsq", arsq), ("cqn", cqn)) for s, v in enumerate(vals)]  # fmt: skip
        return script.compare(rows, ["arsq", "cqn"], "final")

    low = agg([0.05, 0.07], [0.02, 0.04])
    assert low["arsq_over_cqn"] is None and low["arsq_minus_cqn"]["mean"] == pytest.approx(0.03)
    assert agg([0.05, 0.15], [0.1, 0.1])["arsq_over_cqn"] == pytest.approx(1.0)  # at the floor: given
    assert agg([0.2, 0.2], [0.0, 0.1])["arsq_over_cqn"] is None


def test_each_quality_grid_is_snapshotted_and_restored_on_a_fresh_runs_folder(script, tmp_path, monkeypatch):
    """``--snapshot``: after each quality's grid its finished runs are kept; a fresh ``--runs`` folder (another
    machine) gets them back where its dataset file has the recorded digest, so nothing runs twice."""
    import sb3_c2f.benchmark.cli as cli
    from sb3_c2f import save_episodes
    from sb3_c2f.benchmark.runner import RunSpec

    ran: list[str] = []

    def build_specs(args):  # the runner's: the dataset file written once (deterministic), then the specs
        data = cli.dataset_path(Path(args.out), args.tasks[0], args.dataset, args.demos)
        if not data.exists():
            data.parent.mkdir(parents=True, exist_ok=True)
            episode = {"observations": np.zeros((3, 2)), "actions": np.zeros((2, 1)), "rewards": np.array([0.0, 1.0]),
                       "terminations": np.array([False, True]), "truncations": np.array([False, False]),
                       "infos": {"is_success": np.array([False, False, True])}}  # fmt: skip
            save_episodes(data, [episode])
        return [RunSpec(args.tasks[0], "cqn", 0, args.steps, args.eval_every, args.eval_episodes, args.eval_every,
                        str(data), args.out, pretrain=args.pretrain)]  # fmt: skip

    def benchmark_main(argv):
        for spec in build_specs(runner_parser().parse_args(argv)):
            if not (spec.run_dir / "run.json").exists():
                ran.append(spec.out)
                _fake_run(Path(spec.out), spec.task, spec.algo, spec.seed, [0.0, 0.5, 1.0])
                info = json.loads((spec.run_dir / "run.json").read_text())
                (spec.run_dir / "run.json").write_text(json.dumps({**info, "settings": spec.settings()}))
        return 0

    monkeypatch.setattr(cli, "build_specs", build_specs)
    monkeypatch.setattr(script, "benchmark_main", benchmark_main)
    monkeypatch.setattr(script, "RESULTS", tmp_path / "results")
    argv = ["--tasks", TASKS[0], "--qualities", "noisy", "--algos", "cqn", "--seeds", "0",
            "--snapshot", str(tmp_path / "snap")]  # fmt: skip
    assert script.main([*argv, "--runs", str(tmp_path / "here")]) == 0
    assert ran == [str(tmp_path / "here" / "ds_noisy")]
    assert (tmp_path / "snap" / "ds_noisy" / "runs" / "demos.json").exists()
    assert script.main([*argv, "--runs", str(tmp_path / "there")]) == 0
    assert ran == [str(tmp_path / "here" / "ds_noisy")]  # restored there, not run again
    assert (tmp_path / "there" / "ds_noisy" / "cqn" / f"{TASKS[0].replace('/', '-')}_1" / "run.json").exists()
    # --snapshot-only: a grid stopped mid-way keeps what finished (here: into a new snapshot folder), runs nothing.
    only = ["--tasks", TASKS[0], "--qualities", "noisy", "mixed", "--algos", "cqn", "--seeds", "0",
            "--runs", str(tmp_path / "there"), "--snapshot", str(tmp_path / "snap2"), "--snapshot-only"]  # fmt: skip
    assert script.main(only) == 0
    assert ran == [str(tmp_path / "here" / "ds_noisy")]
    assert len(list((tmp_path / "snap2" / "ds_noisy" / "runs").glob("*/*/run.json"))) == 1
    assert not (tmp_path / "snap2" / "ds_mixed").exists()  # no run folder there: nothing to keep
