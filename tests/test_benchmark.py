"""The head-to-head benchmark runner: grid, reports, resume after SIGKILL, Ray backend, statistics, configs."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch as th
import yaml
from gymnasium import spaces
from stable_baselines3 import SAC
from stable_baselines3.common.logger import configure

import c2f_envs
import c2f_envs.toy  # noqa: F401
from sb3_c2f import CQN
from sb3_c2f.benchmark import algos, cli, report, runner
from sb3_c2f.benchmark.evaluation import evaluate_policy, load_evaluations
from sb3_c2f.benchmark.runner import RunSpec, execute, schedule
from sb3_c2f.common.buffers import DemoReplayBuffer
from sb3_c2f.common.demos import load_episodes
from sb3_c2f.zoo import config_dir, scaled_config

ROOT = Path(__file__).resolve().parent.parent
TASK = "C2F/FineReach-v0"
TINY = {
    "cqn": {"learning_starts": 0, "batch_size": 8, "demo_batch_size": 8, "policy_kwargs": "dict(net_arch=[16, 16])"},
    "sac": {"learning_starts": 0, "batch_size": 8, "policy_kwargs": "dict(net_arch=[16, 16])"},
    "td3": {"learning_starts": 0, "batch_size": 8, "noise_type": "normal", "policy_kwargs": "dict(net_arch=[16])"},
    "td3bc": {"learning_starts": 0, "batch_size": 8, "noise_type": "normal", "policy_kwargs": "dict(net_arch=[16])"},
    "drqv2plus": {"learning_starts": 0, "batch_size": 8, "policy_kwargs": "dict(net_arch=[16], num_atoms=11)"},
    "rlpd": {"learning_starts": 0, "batch_size": 8, "policy_kwargs": "dict(net_arch=[16], n_critics=4)"},
    "tqc": {"learning_starts": 0, "batch_size": 8, "policy_kwargs": "dict(net_arch=[16], n_quantiles=5)"},
    "crossq": {"learning_starts": 0, "batch_size": 8, "policy_kwargs": "dict(net_arch=dict(pi=[16], qf=[16]))"},
    "bc": {"batch_size": 8, "offline_updates": 20, "policy_kwargs": "dict(net_arch=[16])"},
    "cbc": {"batch_size": 8, "demo_batch_size": 8, "offline_updates": 5, "policy_kwargs": "dict(net_arch=[16])"},
}


@pytest.fixture
def tiny_conf(tmp_path: Path) -> Path:
    conf = tmp_path / "conf"
    conf.mkdir()
    for algo, entry in TINY.items():
        (conf / f"{algo}.yml").write_text(yaml.safe_dump({TASK: {"policy": "MlpPolicy", **entry}}))
    return conf


def _args(out: Path, conf: Path, algos_: list[str], steps: int, **extra: str) -> list[str]:
    args = [
        "--tasks", TASK, "--algos", *algos_, "--seeds", "0", "--steps", str(steps), "--demos", "2",
        "--eval-every", "100", "--eval-episodes", "3", "--out", str(out), "--conf-dir", str(conf),
        "--threads", "1", "--no-progress", "--bootstrap-reps", "200",
    ]  # fmt: skip
    for key, value in extra.items():
        args += [f"--{key.replace('_', '-')}", value]
    return args


def _env() -> dict[str, str]:
    return {**os.environ, "OMP_NUM_THREADS": "1", "MPLBACKEND": "Agg"}


def test_tiny_grid_writes_reports_then_skips_finished_runs(tmp_path, tiny_conf, capsys):
    out = tmp_path / "bench"
    assert cli.main(_args(out, tiny_conf, ["cqn", "sac"], 200, workers="2")) == 0
    for name in ("results.csv", "results.md", "learning_curves.png", "aggregate.png"):
        assert (out / name).exists(), name
    assert (out / "learning_curves.png").read_bytes()[:4] == b"\x89PNG"
    rows = (out / "results.csv").read_text().splitlines()
    assert len(rows) == 1 + 2 * 3  # header, 2 runs x 3 evaluations (step 0, then every 100 steps)
    text = (out / "results.md").read_text()
    assert "| C2F/FineReach-v0 | cqn | 1/1 |" in text and "| sac |" in text and "IQM" in text
    for algo in ("cqn", "sac"):
        run_dir = out / algo / "C2F-FineReach-v0_1"
        ev = load_evaluations(run_dir / "evaluations.npz")
        assert ev["timesteps"].tolist() == [0, 100, 200]  # step 0: the policy before any env step
        assert ev["results"].shape == ev["successes"].shape == ev["ep_lengths"].shape == (3, 3)
        assert (run_dir / "C2F-FineReach-v0.zip").exists()
        assert (run_dir / "C2F-FineReach-v0" / "config.yml").exists()
        assert not (run_dir / "checkpoint").exists()
        info = json.loads((run_dir / "run.json").read_text())
        assert info["status"] == "finished" and info["n_demo_rows"] > 0
        # plot_train reads the monitor files with SB3's loader.
        from stable_baselines3.common.monitor import load_results

        assert load_results(str(run_dir))["l"].sum() <= 200
    first = (out / "sac" / "C2F-FineReach-v0_1" / "run.json").stat().st_mtime_ns
    capsys.readouterr()
    assert cli.main(_args(out, tiny_conf, ["cqn", "sac"], 200)) == 0
    assert "2 finished already, 0 to run" in capsys.readouterr().out
    assert (out / "sac" / "C2F-FineReach-v0_1" / "run.json").stat().st_mtime_ns == first


def test_pixel_mode_merges_the_pixel_entry_and_is_a_run_setting(tmp_path, tiny_conf):
    """Issue 25, fast: --obs puts the algorithm's pixel entry and the MultiInputPolicy on top of the task's entry,
    passes the mode to every env and into the run's settings; errors name the fix."""
    (tiny_conf / "cqn.yml").write_text(
        yaml.safe_dump(
            {TASK: {"policy": "MlpPolicy", "batch_size": 8, "env_kwargs": {"dim": 2}},
             "pixels": {"batch_size": 4, "env_kwargs": {"image_size": 64}}}
        )
    )  # fmt: skip
    overrides = {"obs": "pixels", "image_size": 32}
    hyperparams, factory, _ = algos.prepare("cqn", TASK, [], tiny_conf, env_overrides=overrides, device="cpu")
    assert hyperparams["policy"] == "MultiInputPolicy" and hyperparams["batch_size"] == 4
    assert factory.env_kwargs == {"dim": 2, "image_size": 32, "obs": "pixels"}  # the command line has the last word
    with pytest.raises(ValueError, match="no 'pixels' entry.*run the others from state"):
        algos.prepare("sac", TASK, [], tiny_conf, env_overrides=overrides, device="cpu")
    with pytest.raises(ValueError, match="no 'pixels-gpu' entry"):
        algos.pixel_entry("cqn", "cuda", tiny_conf)
    spec = RunSpec(
        TASK, "cqn", 0, 10, 10, 1, 10, "d.npz", str(tmp_path), obs="pixels+state", image_size=64, frame_stack=4
    )
    assert spec.settings()["env"] == {"obs": "pixels+state", "image_size": 64, "frame_stack": 4}
    assert "env" not in RunSpec(TASK, "cqn", 0, 10, 10, 1, 10, "d.npz", str(tmp_path)).settings()  # old runs resume
    assert report.describe_observations(spec.settings()["env"]) == "pixels+state (64x64, frame stack 4)"
    with pytest.raises(SystemExit, match="need a pixel mode"):
        cli.main(_args(tmp_path / "bench", tiny_conf, ["cqn"], 10, image_size="32"))
    with pytest.raises(SystemExit, match="--dataset holds state observations"):
        cli.main(_args(tmp_path / "bench", tiny_conf, ["cqn"], 10, obs="pixels", dataset="noisy"))


@pytest.mark.slow
def test_tiny_pixel_grid_records_its_observation_mode(tmp_path, capsys):
    """Issue 25: --obs pixels+state with two stacked frames for CQN, SAC and the fair pixel baselines (DrQ-v2+,
    BC): single-frame images in the demos, stacks in the envs, the MultiInputPolicy, the mode in run.json,
    config.yml and the report; the same grid from state is refused in that folder."""
    task = "C2F/MW-reach-v3"
    conf = tmp_path / "conf"
    conf.mkdir()
    tiny_cnn = "features_extractor_kwargs=dict(cnn_channels=(4, 4, 4, 4))"
    entries = {
        "cqn": ({**TINY["cqn"], "buffer_size": 2000}, f"dict(net_arch=[16], {tiny_cnn})"),
        "sac": (
            {**TINY["sac"], "buffer_size": 2000},
            "dict(net_arch=[16], features_extractor_kwargs=dict(cnn_output_dim=8))",
        ),
        "drqv2plus": ({**TINY["drqv2plus"], "buffer_size": 2000}, f"dict(net_arch=[16], num_atoms=11, {tiny_cnn})"),
        "bc": (TINY["bc"], f"dict(net_arch=[16], {tiny_cnn})"),
    }
    for algo, (entry, pixel_policy) in entries.items():
        pixels = {"batch_size": 4, "env_kwargs": {"image_size": 64}, "policy_kwargs": pixel_policy}
        if algo == "cqn":
            pixels["demo_batch_size"] = 4
        # Episodes of 40 steps (the task's are 500), so that the evaluations stay short.
        entry = {"policy": "MlpPolicy", **entry, "env_kwargs": {"max_episode_steps": 40}}
        (conf / f"{algo}.yml").write_text(yaml.safe_dump({task: entry, "pixels": pixels}))
    out = tmp_path / "bench"
    args = [
        "--tasks", task, "--algos", *entries, "--seeds", "0", "--steps", "30", "--demos", "1",
        "--eval-every", "30", "--eval-episodes", "1", "--out", str(out), "--conf-dir", str(conf),
        "--threads", "1", "--workers", "1", "--no-progress", "--bootstrap-reps", "50", "--frame-stack", "2",
        "--obs", "pixels+state",
    ]  # fmt: skip
    assert cli.main(args) == 0
    demos = load_episodes(out / "demos" / "C2F-MW-reach-v3_1_pixels-state_default_64.npz")
    assert demos[0]["observations"]["corner"].shape[1:] == (64, 64, 3)
    for algo in entries:
        run_dir = out / algo / "C2F-MW-reach-v3_1"
        info = json.loads((run_dir / "run.json").read_text())
        assert info["status"] == "finished", info.get("error")
        assert info["settings"]["env"] == {"obs": "pixels+state", "image_size": 64, "frame_stack": 2}
        config = yaml.safe_load((run_dir / "C2F-MW-reach-v3" / "config.yml").read_text())
        assert config["policy"] == "MultiInputPolicy" and config["env_kwargs"]["obs"] == "pixels+state"
    assert "Observations: pixels+state (64x64, frame stack 2)." in (out / "results.md").read_text()
    with pytest.raises(SystemExit, match="other settings"):
        cli.main([a for a in args if a not in ("--obs", "pixels+state")])
    capsys.readouterr()


@pytest.mark.slow
def test_rl_zoo3_all_plots_reads_the_grid(tmp_path, tiny_conf):
    """rl-zoo3's all_plots reads the layout (results and successes of evaluations.npz): a subprocess of rl-zoo3."""
    out = tmp_path / "bench"
    assert cli.main(_args(out, tiny_conf, ["cqn", "sac"], 100, workers="2")) == 0
    cmd = [sys.executable, "-m", "rl_zoo3.cli", "all_plots", "-a", "cqn", "sac", "-e", "C2F-FineReach-v0",
           "-f", str(out), "--no-display", "-k", "successes", "-o", str(tmp_path / "plots")]  # fmt: skip
    result = subprocess.run(cmd, capture_output=True, text=True, timeout=120, env=_env())
    assert result.returncode == 0, result.stderr[-2000:]
    assert "C2F-FineReach-v0" in result.stdout and "CQN" in result.stdout and "SAC" in result.stdout


def test_progress_names_runs_of_several_grids_by_their_grid_and_keeps_their_states_apart(tmp_path):
    """One pool may run several grids (``arsq_paper_protocol``'s seed tiers): runs with the same algo, task and
    seed in two ``out`` folders get their own line and state; a single grid keeps the plain names."""
    import io

    from rich.console import Console

    from sb3_c2f.benchmark.progress import GridProgress

    a, b = (RunSpec(TASK, "cqn", 0, 10, 10, 1, 10, "d.npz", str(tmp_path / g)) for g in ("medium", "replay"))
    text = io.StringIO()
    progress = GridProgress([a, b], console=Console(file=text, width=200), live=False)
    progress.mark(a, "submitted")
    progress.set_status(b, "finished", "final normalised score 12.0")
    assert progress.status == {
        "medium/cqn/C2F-FineReach-v0_1": "submitted",
        "replay/cqn/C2F-FineReach-v0_1": "finished",
    }
    assert text.getvalue() == "replay/cqn/C2F-FineReach-v0_1: finished final normalised score 12.0\n"
    assert [row for row in progress.table().columns[0].cells] == list(progress.status)
    assert GridProgress([a]).label(a) == "cqn/C2F-FineReach-v0_1"


def test_scheduler_retries_a_run_whose_worker_died_and_not_one_that_failed_by_itself(tmp_path):
    """Issue 28: a dead worker (the handle raises) means a new attempt, first in the queue, up to ``retries``;
    a run's own failure (a failed result) is reported at once; the other runs go on."""
    specs = [RunSpec(TASK, algo, 0, 10, 10, 1, 10, "d.npz", str(tmp_path)) for algo in ("cqn", "sac", "td3", "bc")]
    deaths = {"cqn": 1, "td3": 5}  # cqn's worker dies once, td3's every time; sac fails by itself
    submitted: list[str] = []
    done: dict[str, dict] = {}

    def result_of(handle):
        algo, attempt = handle
        if attempt < deaths.get(algo, 0):
            raise BrokenPipeError("worker killed")
        return {"status": "failed", "error": "bad config"} if algo == "sac" else {"status": "finished"}

    def submit(spec):
        submitted.append(spec.algo)
        return (spec.algo, submitted.count(spec.algo) - 1)

    schedule(specs, 1, submit, lambda handles: handles[:1], result_of, lambda h: None,
             lambda spec, result: done.__setitem__(spec.algo, result), lambda: None, retries=2)  # fmt: skip
    assert submitted == ["cqn", "cqn", "sac", "td3", "td3", "td3", "bc"]  # a retry goes first; td3 gives up
    assert done["cqn"] == {"status": "finished"} and done["bc"] == {"status": "finished"}
    assert done["sac"] == {"status": "failed", "error": "bad config"}  # not retried
    assert done["td3"]["status"] == "failed" and "died 3 times" in done["td3"]["error"]


def test_ray_workers_lower_their_niceness_where_they_may_and_the_driver_warns_once(capsys):
    """Issue 28: Ray's workers start at niceness 15; a worker lowers it where permitted, and a run that still ran
    above 0 gets one warning naming the fix."""
    code = "import os; os.nice(5); from sb3_c2f.benchmark.runner import lower_niceness; print(lower_niceness())"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=_env(), check=True)
    may_lower = os.geteuid() == 0  # root (or CAP_SYS_NICE) may raise a process's priority again
    assert int(done.stdout.split()[-1]) == (0 if may_lower else 5)
    warned: list[int] = []
    runner.warn_niceness({"worker": {"niceness": 0}}, warned)
    assert capsys.readouterr().err == ""
    runner.warn_niceness({"worker": {"niceness": 15}}, warned)
    runner.warn_niceness({"worker": {"niceness": 15}}, warned)
    err = capsys.readouterr().err
    assert err.count("warning:") == 1 and "RAY_worker_niceness=0 ray start" in err


def test_changed_settings_are_refused(tmp_path, tiny_conf):
    out = tmp_path / "bench"
    spec = RunSpec(TASK, "sac", 0, 100, 100, 3, 100, str(out / "demos" / "C2F-FineReach-v0_2.npz"), str(out))
    spec.run_dir.mkdir(parents=True)
    (spec.run_dir / "run.json").write_text(json.dumps({"status": "finished", "settings": spec.settings()}))
    with pytest.raises(SystemExit, match="other settings.*steps: 100 there, 200 now"):
        cli.main(_args(out, tiny_conf, ["sac"], 200))


def test_a_run_held_by_another_process_is_left_alone(tmp_path):
    import fcntl

    out = tmp_path / "bench"
    spec = RunSpec(TASK, "sac", 0, 100, 100, 3, 100, str(out / "demos" / "C2F-FineReach-v0_2.npz"), str(out))
    spec.run_dir.mkdir(parents=True)
    info = json.dumps({"status": "running", "settings": spec.settings()})
    (spec.run_dir / "run.json").write_text(info)
    with open(spec.run_dir / ".lock", "w") as held:
        fcntl.flock(held, fcntl.LOCK_EX | fcntl.LOCK_NB)  # as the process training it holds it
        result = execute(spec)
    assert result["status"] == "failed" and "being trained by another process" in result["error"]
    assert (spec.run_dir / "run.json").read_text() == info and not (spec.run_dir / "error.txt").exists()


def test_dataset_offline_to_online_evaluates_after_pretraining(tmp_path, tiny_conf):
    out = tmp_path / "bench"
    assert cli.main(_args(out, tiny_conf, ["cqn", "sac"], 200, dataset="noisy", pretrain="50")) == 0
    rows = [line.split(",") for line in (out / "results.csv").read_text().splitlines()[1:]]
    assert sorted((r[1], int(r[3])) for r in rows) == [(a, t) for a in ("cqn", "sac") for t in (0, 100, 200)]
    for algo, cls in (("cqn", CQN), ("sac", SAC)):
        run_dir = out / algo / "C2F-FineReach-v0_1"
        info = json.loads((run_dir / "run.json").read_text())
        assert info["settings"]["demos"] == "C2F-FineReach-v0_noisy_2.npz" and info["settings"]["pretrain"] == 50
        ev = load_evaluations(run_dir / "evaluations.npz")
        assert ev["timesteps"].tolist() == [0, 100, 200]
        # The offline success is the step-0 evaluation's, after the 50 offline updates.
        assert info["pretrain_updates"] == 50 and info["offline_success"] == pytest.approx(ev["successes"][0].mean())
        # 50 offline updates, then one per env step (learning_starts 0, train_freq 1).
        assert cls.load(run_dir / "C2F-FineReach-v0.zip")._n_updates == 50 + 200
    with pytest.raises(SystemExit, match="other settings.*pretrain: 50 there, 10 now"):
        cli.main(_args(out, tiny_conf, ["sac"], 200, dataset="noisy", pretrain="10"))
    with pytest.raises(SystemExit, match="demos: 'C2F-FineReach-v0_noisy_2.npz' there, 'C2F-FineReach-v0_2.npz' now"):
        cli.main(_args(out, tiny_conf, ["sac"], 200, pretrain="50"))


def test_bad_dataset_options_give_clear_errors(tmp_path, tiny_conf, monkeypatch):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    out = tmp_path / "bench"
    for dataset, message in (
        ("medium", "give a quality \\(expert, noisy, mixed, replay\\) or minari:<dataset id>"),
        ("noisy?select=best30", "is not a selection"),
        ("minari:c2f/finereach/noisy-v0", "not found locally"),
    ):
        with pytest.raises(SystemExit, match=message):
            cli.main(_args(out, tiny_conf, ["sac"], 100, dataset=dataset))
    with pytest.raises(SystemExit, match="--pretrain must be >= 0"):
        cli.main(_args(out, tiny_conf, ["sac"], 100, pretrain="-1"))
    c2f_envs.make_dataset("C2F/FineReach-v0", "noisy", 3)
    with pytest.raises(SystemExit, match="holds one task's data"):
        cli.check_dataset("minari:c2f/finereach/noisy-v0", ["C2F/FineReach-v0", "C2F/MW-reach-v3"])
    with pytest.raises(SystemExit, match="recorded on C2F/FineReach-v0, not on C2F/MW-reach-v3"):
        cli.check_dataset("minari:c2f/finereach/noisy-v0", ["C2F/MW-reach-v3"])
    # A Minari dataset (with a selection) is copied into the run folder once, as the demo file of every run.
    path = cli.dataset_file(out, "C2F/FineReach-v0", "minari:c2f/finereach/noisy-v0?select=top30", 99)
    assert path.name == "C2F-FineReach-v0_minari-c2f-finereach-noisy-v0_top30.npz"
    assert len(load_episodes(path)) == 1


def test_a_run_that_dies_after_a_checkpoint_resumes_there(tmp_path, tiny_conf, monkeypatch):
    """The fast, in-process smoke of the SIGKILL test below (slow): the same resume, without the processes."""
    from sb3_c2f.benchmark import runner
    from sb3_c2f.common.demos import save_episodes

    out = tmp_path / "bench"
    demos = save_episodes(out / "demos" / "C2F-FineReach-v0_2.npz", c2f_envs.toy.fine_reach_demos(2))
    spec = RunSpec(TASK, "sac", 0, 300, 100, 3, 100, str(demos), str(out), conf_dir=str(tiny_conf))
    checkpoint = runner.RunState.checkpoint

    def die_after_the_first(self, model):
        checkpoint(self, model)
        raise RuntimeError("the process died here")

    threads = th.get_num_threads()
    try:
        monkeypatch.setattr(runner.RunState, "checkpoint", die_after_the_first)
        died = execute(spec)
        assert died["status"] == "failed" and "the process died here" in died["error"]
        monkeypatch.setattr(runner.RunState, "checkpoint", checkpoint)
        state = json.loads((spec.run_dir / "checkpoint" / "latest.json").read_text())
        assert state["timesteps"] == 100
        assert execute(spec)["status"] == "finished"
    finally:
        th.set_num_threads(threads)  # execute() set the run's thread budget in this process
    ev = load_evaluations(spec.run_dir / "evaluations.npz")
    assert ev["timesteps"].tolist() == [0, 100, 200, 300]  # none missing, none repeated
    np.testing.assert_array_equal(ev["results"][:2], [h["returns"] for h in state["history"]])
    info = json.loads((spec.run_dir / "run.json").read_text())
    assert info["status"] == "finished" and [r["timesteps"] for r in info["resumed"]] == [100]
    assert info["resumed"][0]["n_demo_rows"] == state["n_demo_rows"] >= 2


def test_checkpoints_between_evaluations_resume_on_the_evaluation_schedule(tmp_path, tiny_conf, monkeypatch):
    """``checkpoint_every`` below ``eval_every``: checkpoints at 50, 100, 150 with no evaluation there; a run that
    dies after the one at 150 resumes from it and still evaluates at 200 and 300, each once."""
    from sb3_c2f.benchmark import runner
    from sb3_c2f.common.demos import save_episodes

    out = tmp_path / "bench"
    demos = save_episodes(out / "demos" / "C2F-FineReach-v0_2.npz", c2f_envs.toy.fine_reach_demos(2))
    spec = RunSpec(TASK, "sac", 0, 300, 200, 3, 50, str(demos), str(out), conf_dir=str(tiny_conf))
    checkpoint = runner.RunState.checkpoint
    saved: list[tuple[int, list[int]]] = []

    def record_and_die_at_150(self, model):
        checkpoint(self, model)
        saved.append((int(model.num_timesteps), [p.timesteps for p in self.history.points]))
        if model.num_timesteps >= 150:
            raise RuntimeError("the process died here")

    threads = th.get_num_threads()
    try:
        monkeypatch.setattr(runner.RunState, "checkpoint", record_and_die_at_150)
        assert execute(spec)["status"] == "failed"
        assert saved == [(50, [0]), (100, [0]), (150, [0])]
        monkeypatch.setattr(runner.RunState, "checkpoint", checkpoint)
        assert execute(spec)["status"] == "finished"
    finally:
        th.set_num_threads(threads)  # execute() set the run's thread budget in this process
    assert load_evaluations(spec.run_dir / "evaluations.npz")["timesteps"].tolist() == [0, 200, 300]
    info = json.loads((spec.run_dir / "run.json").read_text())
    assert [r["timesteps"] for r in info["resumed"]] == [150]


def _start_grid_until_a_checkpoint(tmp_path: Path, tiny_conf: Path, steps: int, backend: str = "local"):
    """A ``steps``-step SAC grid in a subprocess, returned once its run has a checkpoint at step 100 or later:
    ``(proc, cmd, run_dir, checkpoint state)``."""
    out = tmp_path / "bench"
    args = _args(out, tiny_conf, ["sac"], steps, checkpoint_every="100", backend=backend)
    cmd = [sys.executable, "-m", "sb3_c2f.benchmark", *args]
    run_dir = out / "sac" / "C2F-FineReach-v0_1"
    latest = run_dir / "checkpoint" / "latest.json"
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=_env())
    deadline = time.time() + 240
    state = None
    while time.time() < deadline and proc.poll() is None:
        try:
            state = json.loads(latest.read_text())
        except (FileNotFoundError, json.JSONDecodeError):
            state = None
        if state is not None and state["timesteps"] >= 100:
            break
        time.sleep(0.05)
    assert proc.poll() is None, "the run finished before it could be killed: " + proc.stderr.read().decode()[-2000:]
    return proc, cmd, run_dir, state


def _wait_for_exit(pid: int, seconds: float = 30.0) -> bool:
    for _ in range(int(seconds * 10)):
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return True
        time.sleep(0.1)
    return False


def _assert_resumed_once_complete(run_dir: Path, steps: int) -> None:
    ev = load_evaluations(run_dir / "evaluations.npz")
    assert ev["timesteps"].tolist() == list(range(0, steps + 1, 100))  # none missing, none repeated
    info = json.loads((run_dir / "run.json").read_text())
    assert info["status"] == "finished" and len(info["resumed"]) == 1


@pytest.mark.slow
def test_resume_after_sigkill_keeps_the_eval_schedule_and_demo_store(tmp_path, tiny_conf):
    steps = 400
    proc, cmd, run_dir, state = _start_grid_until_a_checkpoint(tmp_path, tiny_conf, steps)
    latest = run_dir / "checkpoint" / "latest.json"
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    # The pool worker dies with the command (PR_SET_PDEATHSIG), so nothing trains the run any more.
    worker = json.loads((run_dir / "progress.json").read_text())["pid"]
    assert _wait_for_exit(worker, 10.0), "the worker outlived the killed command"
    state = json.loads(latest.read_text())
    killed_at = load_evaluations(run_dir / "evaluations.npz")["timesteps"].tolist()
    assert killed_at[: len(state["history"])] == [h["timesteps"] for h in state["history"]]

    result = subprocess.run(cmd, capture_output=True, text=True, timeout=300, env=_env())
    assert result.returncode == 0, result.stderr[-3000:]
    ev = load_evaluations(run_dir / "evaluations.npz")
    assert ev["timesteps"].tolist() == list(range(0, steps + 1, 100))  # none missing, none repeated
    kept = len(state["history"])
    np.testing.assert_array_equal(ev["results"][:kept], [h["returns"] for h in state["history"]])
    info = json.loads((run_dir / "run.json").read_text())
    assert info["status"] == "finished"
    assert [r["timesteps"] for r in info["resumed"]] == [state["timesteps"]]
    # The demo store came back as it was checkpointed (never overwritten, never emptied).
    assert info["resumed"][0]["n_demo_rows"] == state["n_demo_rows"] >= 2
    from stable_baselines3.common.monitor import load_results

    monitor = load_results(str(run_dir))
    assert monitor["l"].sum() <= steps


@pytest.mark.slow
@pytest.mark.parametrize("backend", ["local", "ray"])
def test_a_killed_worker_is_replaced_and_its_run_resumes(tmp_path, tiny_conf, backend):
    """Issue 28: SIGKILL of the worker mid-run (not of the command): the local backend makes a new pool, under Ray
    (its own retries off) the scheduler submits the run again; it resumes from its checkpoint and finishes, no
    evaluation lost or repeated."""
    if backend == "ray":
        pytest.importorskip("ray")
    steps = 400
    proc, _, run_dir, _ = _start_grid_until_a_checkpoint(tmp_path, tiny_conf, steps, backend=backend)
    worker = json.loads((run_dir / "progress.json").read_text())["pid"]
    assert worker != proc.pid
    os.kill(worker, signal.SIGKILL)
    _, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 0, stderr.decode()[-3000:]
    _assert_resumed_once_complete(run_dir, steps)


@pytest.mark.slow
def test_ray_driver_killed_then_restarted_resumes_the_run(tmp_path, tiny_conf):
    """Issue 28 under Ray: SIGKILL of the command; its Ray instance and the run's worker go with it (no process
    left training, the run's lock free), and the same command again resumes the run from its checkpoint."""
    pytest.importorskip("ray")
    steps = 400
    proc, cmd, run_dir, _ = _start_grid_until_a_checkpoint(tmp_path, tiny_conf, steps, backend="ray")
    worker = json.loads((run_dir / "progress.json").read_text())["pid"]
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    assert _wait_for_exit(worker), "the Ray worker outlived the killed command"
    result = subprocess.run(cmd, capture_output=True, text=True, timeout=300, env=_env())
    assert result.returncode == 0, result.stderr[-3000:]
    _assert_resumed_once_complete(run_dir, steps)


@pytest.mark.slow
def test_ray_two_nodes_on_one_machine_share_the_grid(tmp_path, tiny_conf, monkeypatch):
    """Issue 28: a cluster of two nodes (one CPU each) on this machine, reached with ``--ray-address``: the grid is
    spread over both, a run with a bad config fails alone (its error in run.json), and the files are those of the
    local backend."""
    pytest.importorskip("ray")
    from ray.cluster_utils import Cluster

    (tiny_conf / "td3.yml").write_text(yaml.safe_dump({TASK: {"policy": "MlpPolicy", "no_such_argument": 1}}))
    algos_ = ["cqn", "sac", "td3"]
    monkeypatch.setenv("RAY_worker_niceness", "0")  # as the docs' `ray start` recipe does
    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1, "include_dashboard": False})
    try:
        cluster.add_node(num_cpus=1)
        cluster.wait_for_nodes()
        out = tmp_path / "ray2"
        args = _args(out, tiny_conf, algos_, 100, workers="2", backend="ray", ray_address=cluster.address)
        assert cli.main(args) == 1  # the bad config's run
    finally:
        cluster.shutdown()
    assert cli.main(_args(tmp_path / "local", tiny_conf, algos_, 100, workers="2")) == 1
    trees = [sorted(str(p.relative_to(o)) for p in o.rglob("*") if p.is_file()) for o in (out, tmp_path / "local")]
    assert trees[0] == trees[1]
    info = {p.parent.parent.name: json.loads(p.read_text()) for p in out.rglob("run.json")}
    assert info["td3"]["status"] == "failed" and "no_such_argument" in info["td3"]["error"]
    workers = [info[a]["worker"] for a in ("cqn", "sac")]
    assert all(info[a]["status"] == "finished" for a in ("cqn", "sac"))
    assert len({w["ray_node"] for w in workers}) == 2  # one run on each node
    assert all(w["niceness"] == 0 for w in workers)


@pytest.mark.slow
def test_ray_backend_writes_the_same_files(tmp_path, tiny_conf):
    pytest.importorskip("ray")
    trees = []
    for backend in ("local", "ray"):
        out = tmp_path / backend
        assert cli.main(_args(out, tiny_conf, ["cqn", "sac"], 100, workers="2", backend=backend)) == 0
        trees.append(sorted(str(p.relative_to(out)) for p in out.rglob("*") if p.is_file()))
        header = (out / "results.csv").read_text().splitlines()[0]
    assert trees[0] == trees[1]
    assert "success_rate" in header
    # Issue 28: Ray's workers start at niceness 15 and lost the CPU to any other work; the runner's own instance
    # runs them at 0, and run.json says so.
    for run_json in (tmp_path / "ray").rglob("run.json"):
        worker = json.loads(run_json.read_text())["worker"]
        assert worker["niceness"] == 0 and "ray_node" in worker


def test_aggregate_iqm_matches_hand_computed_values():
    # 4 seeds x 2 tasks: the IQM drops the lowest and highest quarter (2 of 8 values each side).
    table = np.array([[0.0, 0.2], [0.4, 1.0], [0.6, 0.8], [0.1, 0.9]])
    ordered = np.sort(table.ravel())  # 0, .1, .2, .4, .6, .8, .9, 1
    iqm = ordered[2:6].mean()  # (.2 + .4 + .6 + .8) / 4 = 0.5
    assert iqm == pytest.approx(0.5)
    stats = report.aggregate_scores({"cqn": table, "sac": np.zeros((4, 2))}, reps=500)
    point, low, high = stats["cqn"]["iqm"]
    assert point == pytest.approx(0.5)
    assert low <= point <= high and 0.0 <= low and high <= 1.0
    assert stats["cqn"]["mean"][0] == pytest.approx(table.mean())
    assert stats["sac"]["iqm"] == (0.0, 0.0, 0.0)
    mean, low, high = report.mean_ci([0.2, 0.4, 0.6])
    assert mean == pytest.approx(0.4) and low == pytest.approx(0.4 - 4.302653 * 0.2 / 3**0.5, rel=1e-5)


def test_bootstrap_intervals_are_reproducible_and_independent_of_the_other_algorithms():
    # rliable 1.2 resamples from NumPy's global generator, whatever random_state it is given: the reports seed it.
    rng = np.random.default_rng(0)
    cqn, sac = rng.random((5, 3)), rng.random((5, 3))
    first = report.aggregate_scores({"cqn": cqn}, reps=300)
    np.random.seed(123)  # a caller's draws before the report change nothing
    np.random.random(7)
    assert report.aggregate_scores({"cqn": cqn, "sac": sac}, reps=300)["cqn"] == first["cqn"]
    assert report.aggregate_scores({"sac": sac, "cqn": cqn}, reps=300)["cqn"] == first["cqn"]
    state = np.random.get_state()
    tasks = {"cqn": ["a", "b", "c"], "sac": ["a", "b", "c"], "td3": ["a", "b", "c"]}
    p = report.probability_of_improvement({"cqn": cqn, "sac": sac}, tasks, reps=300)
    assert report.probability_of_improvement({"cqn": cqn, "td3": cqn, "sac": sac}, tasks, reps=300)["sac"] == p["sac"]
    # ... and the caller's generator is left where it was.
    np.testing.assert_array_equal(np.random.get_state()[1], state[1])


def test_probability_of_improvement_of_cqn_over_the_others_on_the_same_tasks():
    tasks = {"cqn": ["a", "b"], "sac": ["a", "b"], "td3": ["a", "b"], "arsq": ["a"]}
    better = np.ones((3, 2))
    matrices = {"cqn": better, "sac": np.zeros((3, 2)), "td3": better.copy(), "arsq": np.ones((3, 1))}
    p = report.probability_of_improvement(matrices, tasks, reps=200)
    assert set(p) == {"sac", "td3"}  # arsq ran on other tasks
    assert p["sac"][0] == pytest.approx(1.0) and p["td3"][0] == pytest.approx(0.5)  # ties count one half
    assert p["sac"][1] <= p["sac"][0] <= p["sac"][2]


def _run_data(
    seed: int, success: list[float], task: str = TASK, algo: str = "cqn", finished: bool = True
) -> report.RunData:
    n = len(success)
    t = np.arange(1, n + 1) * 100
    z = np.zeros(n)
    return report.RunData(
        task, algo, seed, int(t[-1]), finished, t, np.array(success), z, z, z, t / 10, t / 5, 3, Path(".")
    )


def test_steps_to_80_percent_uses_the_mean_over_seeds():
    runs = [_run_data(0, [0.0, 0.8, 1.0]), _run_data(1, [0.0, 0.6, 0.8])]
    assert report.steps_to_threshold(runs) == 300
    assert report.steps_to_threshold([_run_data(0, [0.0, 0.5])]) is None
    rows = report.per_task_rows(runs)
    assert rows[0]["to80"] == 300 and rows[0]["train_per_1k"] == pytest.approx(100.0)


def test_report_figures_are_returned_for_notebooks():
    runs = [_run_data(0, [0.0, 0.5, 1.0]), _run_data(1, [0.0, 0.5, 0.5]), _run_data(0, [0.2, 0.4, 0.6], "other")]
    curves = report.curves_figure(runs)
    assert [ax.get_title() for ax in curves.axes] == ["C2F/FineReach-v0", "other"]
    aggregate = report.aggregate_figure(runs, reps=50)
    assert aggregate is not None and len(aggregate.axes[0].lines) == 1  # one algorithm
    assert report.aggregate_figure([], reps=50) is None


def test_curves_leave_out_unfinished_runs_and_keep_one_colour_per_algorithm():
    runs = [
        _run_data(0, [0.0, 0.5, 1.0]),
        _run_data(1, [0.0], finished=False),  # a run in progress must not cut the finished curve
        _run_data(0, [0.1, 0.2, 0.3], algo="sac"),
        _run_data(0, [0.2, 0.4], "other", algo="sac", finished=False),
    ]
    first, other = report.curves_figure(runs).axes
    cqn, sac = first.lines
    assert cqn.get_label() == "cqn (1 seed)" and list(cqn.get_xdata()) == [100, 200, 300]
    (sac_other,) = other.lines
    assert sac_other.get_label() == "sac (1 seed, unfinished)" and sac_other.get_linestyle() == "--"
    assert sac.get_color() == sac_other.get_color() != cqn.get_color()


def test_write_configs_puts_overrides_on_the_packaged_entries(tmp_path):
    tasks = [TASK, "C2F/MW-drawer-open-v3"]
    conf = algos.write_configs(tmp_path / "conf", ["cqn", "sac"], tasks, {"batch_size": 16})
    assert sorted(p.name for p in conf.iterdir()) == ["cqn.yml", "sac.yml"]
    for algo in ("cqn", "sac"):
        for task in tasks:
            assert algos.load_hyperparams(algo, task, conf) == {**algos.load_hyperparams(algo, task), "batch_size": 16}


def test_bc_and_cbc_learn_offline_before_step_0_and_their_curves_are_flat(tmp_path, tiny_conf):
    out = tmp_path / "bench"
    assert cli.main(_args(out, tiny_conf, ["bc", "cbc"], 200, workers="2")) == 0
    for algo, updates in (("bc", 20), ("cbc", 5)):
        run_dir = out / algo / "C2F-FineReach-v0_1"
        ev = load_evaluations(run_dir / "evaluations.npz")
        assert ev["timesteps"].tolist() == [0, 100, 200]
        assert (ev["results"] == ev["results"][0]).all()  # deterministic policy, same eval seeds, no online learning
        info = json.loads((run_dir / "run.json").read_text())
        assert info["pretrain_updates"] == updates and info["status"] == "finished"
        assert info["commit"] is None or len(info["commit"]) == 40
        assert info["hardware"]["cpu_capability"]
        assert f"| C2F/FineReach-v0 | {algo} |" in (out / "results.md").read_text()


def test_bad_input_gives_clear_errors(tmp_path):
    choices = "cqn, arsq, bc, cbc, sac, td3, td3bc, drqv2plus, rlpd, tqc, crossq"
    with pytest.raises(SystemExit, match=f"Unknown algorithm.*choose from {choices}"):
        cli.main(["--algos", "ppo", "--out", str(tmp_path)])
    with pytest.raises(SystemExit, match="unknown task.*C2F/FineReach-v0"):
        cli.main(["--tasks", "Pendulum-v1", "--out", str(tmp_path)])


@pytest.mark.parametrize("algo", list(algos.ALGOS))
def test_every_task_has_a_valid_config_entry(algo):
    table = yaml.safe_load((config_dir() / f"{algo}.yml").read_text())
    obs_space = spaces.Box(-1, 1, (47,), np.float32)
    act_space = spaces.Box(-1, 1, (8,), np.float32)
    for env_id in [*c2f_envs.list_tasks(), TASK]:  # every suite
        assert env_id in table, f"zoo_configs/{algo}.yml lacks {env_id}"
        kwargs = algos.model_kwargs(algo, table[env_id], act_space, obs_space)
        # The class's constructor takes every key (no env and no networks: as SB3's load builds a model).
        model = algos.construct(algo, table[env_id].get("policy", "MlpPolicy"), None, kwargs, 1000, setup=False)
        assert model.buffer_size <= 1001
        if not algos.ALGOS[algo].takes_demos:
            assert issubclass(model.replay_buffer_class, DemoReplayBuffer)
            assert model.replay_buffer_kwargs["gamma"] == model.gamma  # the n-step discount is the model's
            assert "demo_fraction" not in model.replay_buffer_kwargs  # the buffer's default 0.5: 50/50


def test_a_baseline_config_with_cqns_demo_batch_size_is_told_to_set_demo_fraction():
    space = spaces.Box(-1, 1, (4,), np.float32)
    kwargs = algos.model_kwargs("sac", {"batch_size": 8, "demo_batch_size": 4}, space, space)
    with pytest.raises(ValueError, match=r"sac.yml: 'demo_batch_size' is not an argument of SAC.*set demo_fraction"):
        algos.construct("sac", "MlpPolicy", None, kwargs, 100, setup=False)
    kwargs = algos.model_kwargs("sac", {"batch_size": 8, "demo_fraction": 0.25}, space, space)
    assert kwargs["replay_buffer_kwargs"]["demo_fraction"] == 0.25


def test_zoo_configs_are_package_data():
    # The installed package sb3_c2f.zoo_configs is the folder (setup.py maps it), as a wheel install finds it.
    from importlib import resources

    packaged = Path(str(resources.files("sb3_c2f.zoo_configs")))
    assert packaged.resolve() == (ROOT / "zoo_configs").resolve() == config_dir().resolve()
    assert sorted(p.name for p in packaged.glob("*.yml")) == sorted(f"{algo}.yml" for algo in algos.ALGOS)


def critic_after_one_update(model, discount: float) -> th.Tensor:
    """The critic's weights after one update on a fixed batch whose discounts are all ``discount``
    (the model's networks, optimizers and update count are restored afterwards)."""
    import copy

    saved = copy.deepcopy(model.policy.state_dict())
    optimizers = [model.actor.optimizer, model.critic.optimizer]
    log_ent_coef = getattr(model, "log_ent_coef", None)  # SAC-style entropy temperature, outside the policy
    if log_ent_coef is not None:
        optimizers.append(model.ent_coef_optimizer)
        saved_temperature = log_ent_coef.detach().clone()
    saved_optim = [copy.deepcopy(o.state_dict()) for o in optimizers]
    n_updates, sample = model._n_updates, model.replay_buffer.sample
    np.random.seed(0)
    batch = sample(8)
    fixed = batch._replace(discounts=th.full_like(batch.discounts, discount))
    model.replay_buffer.sample = lambda *args, **kwargs: fixed
    if getattr(model, "_logger", None) is None:
        model.set_logger(configure(None, [""]))
    try:
        th.manual_seed(0)
        model.train(1, 8)
        return th.cat([p.detach().flatten().clone() for p in model.critic.parameters()])
    finally:
        model.replay_buffer.sample = sample
        model.policy.load_state_dict(saved)
        for optimizer, state in zip(optimizers, saved_optim, strict=True):
            optimizer.load_state_dict(state)
        if log_ent_coef is not None:
            with th.no_grad():
                log_ent_coef.copy_(saved_temperature)
        model._n_updates = n_updates


@pytest.mark.parametrize("algo", ["sac", "td3", "td3bc", "drqv2plus", "rlpd", "tqc", "crossq"])
def test_baselines_train_on_demo_buffer_batches(algo, tmp_path):
    demos = c2f_envs.fine_reach_demos(2, seed=0)
    env = gym.make(TASK)
    model = algos.build_model(algo, env, {"policy": "MlpPolicy", **TINY[algo]}, demos, seed=0, budget=40)
    assert isinstance(model.replay_buffer, DemoReplayBuffer)
    assert model.replay_buffer.n_demo_rows == algos.demo_rows(demos)
    # SB3 2.9's baselines bootstrap with the batch's discounts (the buffer's n-step returns): the same
    # update on the same batch but for its discounts moves the critic elsewhere.
    after = [critic_after_one_update(model, discount) for discount in (0.99, 0.99, 0.0)]
    assert th.equal(after[0], after[1]) and not th.equal(after[0], after[2])
    # batch_size rows in all (TQC and CrossQ assume it), half of them demos.
    batch = model.replay_buffer.sample(8)
    assert len(batch.rewards) == 8 and batch.is_demo.sum() >= 4 and batch.discounts is not None
    # The offline phase (--pretrain): train() on the demo buffer before any env step, then learn() as usual.
    algos.pretrain(model, 3)
    assert model._n_updates == 3 and model.num_timesteps == 0
    # Demo actions went in scaled to [-1, 1] as the policy stores its own.
    model.learn(40)
    assert model._n_updates > 3 and model.replay_buffer.n_demo_rows >= algos.demo_rows(demos)
    # Checkpoint round trip as the runner does it: the demo store comes back, training goes on.
    model.save(tmp_path / "model.zip")
    model.save_replay_buffer(tmp_path / "buffer.pkl")
    loaded = algos.load_model(algo, tmp_path / "model.zip", gym.make(TASK), device="cpu")
    loaded.load_replay_buffer(tmp_path / "buffer.pkl")
    assert type(loaded.replay_buffer) is DemoReplayBuffer
    assert loaded.replay_buffer.n_demo_rows == model.replay_buffer.n_demo_rows
    loaded.learn(10, reset_num_timesteps=False)
    assert loaded.num_timesteps == 50


def test_demo_action_scaling_key_wraps_env_and_scales_demos(tmp_path):
    demos = [{**ep, "actions": 0.3 * ep["actions"]} for ep in c2f_envs.fine_reach_demos(3, seed=0)]
    conf = tmp_path / "cqn.yml"
    conf.write_text(yaml.safe_dump({TASK: {"policy": "MlpPolicy", "demo_action_scaling": True}}))
    hyperparams, factory, scaled = algos.prepare("cqn", TASK, demos, tmp_path)
    assert factory.scaling is not None
    low, high = factory.scaling
    assert high[0] - low[0] < 1.0 and (low[-1], high[-1]) == (-1.0, 1.0)  # gripper-like last dim kept
    env = factory()
    assert env.action_space == spaces.Box(-1.0, 1.0, (2,), np.float32)
    assert all(np.abs(ep["actions"]).max() <= 1.0 for ep in scaled)
    assert "demo_action_scaling" not in algos.model_kwargs("cqn", hyperparams, env.action_space, env.observation_space)
    # The zoo wrapper honours the same key through an env_wrapper entry.
    path, zoo_demos = scaled_config(conf, TASK, demos, tmp_path / "zoo")
    entry = yaml.safe_load(path.read_text())[TASK]
    assert "demo_action_scaling" not in entry
    assert list(entry["env_wrapper"][0]) == ["sb3_c2f.common.wrappers.DemoActionScaling"]
    np.testing.assert_allclose(zoo_demos[0]["actions"], scaled[0]["actions"])
    with pytest.raises(SystemExit, match="needs demonstrations"):
        scaled_config(conf, TASK, [], tmp_path / "zoo")


def test_run_spec_paths_follow_the_zoo_layout(tmp_path):
    spec = RunSpec("C2F/MW-drawer-open-v3", "cqn", 0, 100, 50, 25, 50, "demos.npz", str(tmp_path))
    assert spec.run_dir == tmp_path / "cqn" / "C2F-MW-drawer-open-v3_1"
    assert th.get_num_threads() == 1  # conftest: tests run single-threaded


def test_bc_data_all_gives_every_algorithm_the_failed_episodes_too(tiny_conf):
    good, bad = c2f_envs.toy.fine_reach_demos(2)
    n_bad = len(bad["actions"])
    bad = {**bad, "terminations": np.zeros(n_bad, bool), "truncations": np.eye(n_bad, dtype=bool)[-1],
           "infos": {"is_success": np.zeros(n_bad, bool)}}  # fmt: skip
    rows = {"successes": len(good["actions"]), "all": len(good["actions"]) + n_bad}
    for algo in ("cqn", "sac", "drqv2plus", "bc"):
        for bc_data, expected in rows.items():
            hyperparams, factory, demos = algos.prepare(algo, TASK, [good, bad], tiny_conf)
            model = algos.build_model(algo, factory(), hyperparams, demos, 0, 100, bc_data=bc_data)
            n = model.n_demo_rows if algo == "bc" else model.replay_buffer.n_demo_rows
            assert n == expected, (algo, bc_data)
    # Set, it is a setting of the run folder; unset, old run folders stay compatible.
    spec = RunSpec(TASK, "cqn", 0, 100, 50, 3, 50, "d.npz", "out")
    assert "bc_data" not in spec.settings()
    assert RunSpec(TASK, "cqn", 0, 100, 50, 3, 50, "d.npz", "out", bc_data="all").settings()["bc_data"] == "all"
    assert "--bc-data" in cli.parser().format_help()


def test_dense_rewards_reach_the_demos_the_dataset_and_every_env_of_the_grid(tmp_path):
    """Issue 24: --reward dense records the demos and datasets with the simulator's shaped reward, names it in
    their files and in each run's settings, and makes the grid's envs with it; tasks without one are refused."""
    task = "C2F/MW-drawer-open-v3"
    args = cli.parser().parse_args(
        ["--tasks", task, "--algos", "cqn", "--reward", "dense", "--demos", "1", "--out", str(tmp_path)]
    )
    (spec,) = cli.build_specs(args)
    assert Path(spec.demos_path).name == "C2F-MW-drawer-open-v3_1_dense.npz"
    assert spec.env_overrides() == {"reward": "dense"} and spec.settings()["env"] == {"reward": "dense"}
    (demo,) = load_episodes(spec.demos_path)
    sparse = c2f_envs.generate_demos(task, 1, seed=0)[0]
    np.testing.assert_array_equal(demo["actions"], sparse["actions"])  # the same expert, the same episode
    assert set(np.unique(sparse["rewards"])) <= {0.0, 1.0} and len(np.unique(demo["rewards"])) > 2
    _, factory, _ = algos.prepare("cqn", task, [demo], env_overrides=spec.env_overrides())
    env = factory()
    env.reset(seed=0)
    assert env.unwrapped.reward_mode == "dense"
    env.close()
    path = cli.dataset_file(tmp_path, task, "noisy", 1, "dense")
    assert path.name == "C2F-MW-drawer-open-v3_noisy_dense_1.npz"
    assert len(np.unique(load_episodes(path)[0]["rewards"])) > 2
    for bad in (TASK, "Hopper-v5"):
        with pytest.raises(SystemExit, match="no shaped reward to switch to"):
            cli.build_specs(cli.parser().parse_args(
                ["--tasks", bad, "--reward", "dense", "--out", str(tmp_path), "--dataset", "minari:x/y-v0"]
                if bad == "Hopper-v5" else ["--tasks", bad, "--reward", "dense", "--out", str(tmp_path)]
            ))  # fmt: skip


class _GoalThenLeave(gym.Env):
    """Four steps to the time limit, the success flag set at the second only (a dense-reward task that runs on)."""

    observation_space = spaces.Box(-1, 1, (1,), np.float32)
    action_space = spaces.Box(-1, 1, (1,), np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return np.zeros(1, np.float32), {"is_success": False}

    def step(self, action):
        self.t += 1
        return np.zeros(1, np.float32), 1.0, False, self.t == 4, {"is_success": self.t == 2}


class _Still:
    def predict(self, obs, deterministic=True):
        return np.zeros(1, np.float32), None


def test_an_evaluation_episode_succeeds_if_its_flag_was_set_at_any_step():
    returns, lengths, successes = evaluate_policy(_Still(), _GoalThenLeave(), n_episodes=2)
    assert returns.tolist() == [4.0, 4.0] and lengths.tolist() == [4, 4] and successes.tolist() == [1.0, 1.0]
