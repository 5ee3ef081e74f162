"""benchmarks/h2h_fair.py: the fair head-to-head's tasks follow bc_ceiling's rule, and its runs come in tiers."""

import json
from collections import Counter
from pathlib import Path

import numpy as np
from conftest import load_benchmark_script

RESULTS = Path(__file__).resolve().parents[1] / "benchmarks" / "results"


def test_open_tasks_are_what_the_rule_picks_from_the_committed_bc_ceiling():
    import c2f_envs

    h2h, bc = load_benchmark_script("h2h_fair"), load_benchmark_script("bc_ceiling")
    data = json.loads((RESULTS / "bc_ceiling.json").read_text())
    pairs = {(r["task"], r["seed"]) for r in data["runs"]}
    assert pairs == {(t, s) for t in c2f_envs.list_tasks() for s in (0, 1)}  # every task, 2 seeds
    summary = bc.summarise(data["runs"], 0.5, 6, 2)
    assert h2h.OPEN_TASKS == (*summary["chosen"]["metaworld"], *summary["chosen"]["robosuite"])
    assert all(summary["tasks"][t]["mean_success"] < 0.5 for t in h2h.OPEN_TASKS)
    assert all(summary["tasks"][t]["mean_success"] >= 0.9 for t in h2h.EASY_TASKS)
    assert set(h2h.ARSQ_TASKS) <= set(h2h.OPEN_TASKS) and len(h2h.ARSQ_TASKS) >= 3


def test_the_grid_has_the_issues_seeds_and_submits_its_core_first(tmp_path, monkeypatch):
    import sb3_c2f.benchmark.cli as cli

    h2h = load_benchmark_script("h2h_fair")
    monkeypatch.setattr(cli, "demo_file", lambda out, task, n, _=None: Path(out) / f"{task.replace('/', '-')}_{n}.npz")
    args = h2h.runner_args(["--out", str(tmp_path)])
    grid = h2h.specs(args, [1, 2, 3, 4])
    n_tasks = len(h2h.tasks())
    seeds = Counter(s.algo for s in grid)
    assert {a: seeds[a] for a in ("cqn", "drqv2plus", "bc")} == dict.fromkeys(("cqn", "drqv2plus", "bc"), 3 * n_tasks)
    assert {a: seeds[a] for a in ("td3bc", "rlpd", "cbc", "sac")} == dict.fromkeys(
        ("td3bc", "rlpd", "cbc", "sac"), 2 * n_tasks
    )
    assert seeds["arsq"] == 2 * len(h2h.ARSQ_TASKS) and len(grid) == len(set(grid))
    assert {(s.steps, s.eval_every, s.eval_episodes) for s in grid} == {(10_000, 1_000, 25)}
    assert {Path(s.demos_path).name for s in grid} == {f"{t.replace('/', '-')}_10.npz" for t in h2h.tasks()}
    # Tier 1 (seeds 0 and 1 of cqn, drqv2plus, bc) first, seed 0 of it before seed 1; ARSQ last.
    core = 2 * 3 * n_tasks
    assert {(s.algo, s.seed) for s in grid[:core]} == {(a, s) for a in ("cqn", "drqv2plus", "bc") for s in (0, 1)}
    assert [s.seed for s in grid[:core]] == sorted(s.seed for s in grid[:core])
    assert {s.algo for s in grid[-seeds["arsq"] :]} == {"arsq"}
    assert [s.algo for s in h2h.specs(args, [3])] == ["cqn", "drqv2plus", "bc"] * n_tasks


def test_snapshot_keeps_the_finished_runs_light_files_and_restore_brings_them_back(tmp_path, monkeypatch):
    import sb3_c2f.benchmark.cli as cli
    from sb3_c2f.benchmark.runner import run_status

    h2h = load_benchmark_script("h2h_fair")
    out, dest, fresh = tmp_path / "out", tmp_path / "snap", tmp_path / "fresh"
    monkeypatch.setattr(cli, "demo_file", lambda o, t, n, _=None: Path(o) / "demos" / f"{t.replace('/', '-')}_{n}.npz")
    finished, running = h2h.specs(h2h.runner_args(["--out", str(out)]), [1])[:2]
    for spec, status in ((finished, "finished"), (running, "running")):
        (spec.run_dir / "checkpoint").mkdir(parents=True)
        (spec.run_dir / "run.json").write_text(json.dumps({"status": status}))
        for name in ("evaluations.npz", "model.zip", "checkpoint/replay_buffer.pkl"):
            (spec.run_dir / name).write_bytes(b"x")
    (out / "demos").mkdir()
    np.savez_compressed(out / "demos" / "task_10.npz", actions=np.arange(6.0))
    (out / "results.md").write_text("# table")
    assert h2h.snapshot(out, dest, [finished, running]) == 1
    kept = sorted(str(f.relative_to(dest)) for f in dest.rglob("*") if f.is_file())
    run = f"runs/{finished.run_dir.relative_to(out)}"
    expected = ["results.md", "runs/demos/task_10.npz", "runs/demos.json", f"{run}/evaluations.npz", f"{run}/run.json"]
    assert kept == sorted(expected)
    assert h2h.restore_demos(dest, fresh) == 1 and h2h.restore_runs(dest, fresh) == 1
    assert h2h.restore_demos(dest, fresh) == 0 and h2h.restore_runs(dest, fresh) == 0  # nothing is overwritten
    moved = h2h.specs(h2h.runner_args(["--out", str(fresh)]), [1])[0]
    assert run_status(moved) == "finished"
    assert np.array_equal(np.load(fresh / "demos" / "task_10.npz")["actions"], np.arange(6.0))


def test_differences_in_points_print_signed_and_never_minus_zero():
    signed = load_benchmark_script("_shared").signed
    assert [signed(x) for x in (-0.4, 0.0, 0.4, -0.6, 12.7, -19.2)] == ["+0", "+0", "+0", "-1", "+13", "-19"]
    assert signed(float("nan")) == "+nan"


def test_restore_brings_back_only_the_runs_whose_data_has_the_recorded_digest(tmp_path, capsys):
    """A snapshot without the (large) data file: a fresh folder restores a run only where the data it makes again
    has the digest the snapshot recorded; different or missing data: the run is not restored, and it says why."""
    shared = load_benchmark_script("_shared")
    from sb3_c2f.benchmark.runner import RunSpec

    out, dest = tmp_path / "out", tmp_path / "snap"
    specs = [
        RunSpec(f"Task{i}-v0", "cqn", 0, 10, 5, 1, 5, str(out / "demos" / f"data{i}.npz"), str(out)) for i in range(2)
    ]
    (out / "demos").mkdir(parents=True)
    rng = np.random.default_rng(0)  # random floats do not compress: each file is over the size that travels
    for i, spec in enumerate(specs):
        np.savez_compressed(spec.demos_path, observations=rng.standard_normal(shared.SNAPSHOT_DEMO_BYTES // 4), step=i)
        spec.run_dir.mkdir(parents=True)
        (spec.run_dir / "run.json").write_text(json.dumps({"status": "finished", "settings": spec.settings()}))
    assert shared.snapshot(out, dest, specs) == 2
    assert not (dest / "runs" / "demos").exists()  # too large to travel: only the digests do
    digests = json.loads((dest / "runs" / "demos.json").read_text())
    assert digests == {f"data{i}.npz": shared.arrays_digest(Path(s.demos_path)) for i, s in enumerate(specs)}
    fresh = tmp_path / "fresh"
    (fresh / "demos").mkdir(parents=True)
    with np.load(specs[0].demos_path) as same:  # the same arrays written again (another zip: same digest)
        np.savez(fresh / "demos" / "data0.npz", **same)
    np.savez_compressed(fresh / "demos" / "data1.npz", observations=np.zeros(3), step=np.array(1))  # other data
    assert shared.restore_runs(dest, fresh) == 1
    assert (fresh / "cqn" / "Task0-v0_1" / "run.json").exists() and not (fresh / "cqn" / "Task1-v0_1").exists()
    assert "differs from the one it used" in capsys.readouterr().out
    (fresh / "demos" / "data1.npz").unlink()
    assert shared.restore_runs(dest, fresh) == 0 and "is missing" in capsys.readouterr().out


def test_claims_pick_the_strongest_fair_baseline_and_judge_only_outside_the_interval():
    import numpy as np

    from sb3_c2f.benchmark.report import RunData

    h2h = load_benchmark_script("h2h_fair")
    task = h2h.tasks()[0]

    def run(algo, seed, final, finished=True):
        return RunData(task, algo, seed, 10_000, finished, np.array([0, 10_000]), np.array([0.0, final]),
                       np.zeros(2), np.zeros(2), np.zeros(2), np.zeros(2), np.zeros(2), 25, Path("."))  # fmt: skip

    runs = [
        *(run("cqn", s, v) for s, v in enumerate((0.80, 0.84, 0.76))),
        *(run("bc", s, v) for s, v in enumerate((0.40, 0.48, 0.44))),
        *(run("drqv2plus", s, v) for s, v in enumerate((0.60, 0.96, 0.80))),
        run("td3bc", 0, 0.20), run("td3bc", 1, 0.24),
        run("rlpd", 0, 1.0, finished=False),  # unfinished: not a candidate
    ]  # fmt: skip
    row = h2h.claims(runs)[0]
    assert row["task"] == task and row["strongest_fair_baseline"] == "drqv2plus"
    assert row["cqn"] == {"mean": np.mean([0.80, 0.84, 0.76]), "seeds": 3}
    vs_bc, vs_fair = row["cqn_minus_bc"], row["cqn_minus_fair"]
    assert vs_bc["seeds"] == 3 and vs_bc["diff"] == np.mean([0.40, 0.36, 0.32])
    # differences 0.40, 0.36, 0.32: mean 0.36, sd 0.04, t(0.975, 2) = 4.303 -> half width 0.0994
    assert np.allclose(vs_bc["ci95"], [0.36 - 0.09937, 0.36 + 0.09937], atol=1e-4) and vs_bc["verdict"] == "ahead"
    assert vs_fair["verdict"] == "level (CI includes 0)"  # +0.20, -0.12, -0.04
    assert h2h.claims(runs[:1] + runs[3:4])[0]["cqn_minus_bc"]["verdict"] == "n/a"
    # The same difference on both seeds (8% against 4%: 2 episodes of 25 against 1): a zero-width t-interval,
    # so no interval and no verdict.
    same = h2h.paired_difference({0: 0.08, 1: 0.08}, {0: 0.04, 1: 0.04})
    assert same["ci95"] is None and same["verdict"] == "n/a (the same difference on every seed)"
    assert np.isclose(same["diff"], 0.04) and h2h.diff(same) == "+4 (2 seeds): n/a (the same difference on every seed)"
    # Evaluation noise (25 episodes per run): pooled rates 0.60, 0.66, 0.60 -> variance
    # (0.24 + 0.2244 + 0.24) * (2 / 25) / 9, half width 1.96 * 0.0791 = 0.155: +36 is beyond it.
    assert np.isclose(vs_bc["noise95"], 1.959964 * (0.7044 * 0.08 / 9) ** 0.5) and vs_bc["beyond_noise"]
    text = h2h.claims_markdown([row])
    cell = "+36 [+26, +46] (3 seeds): ahead, beyond the evaluation noise (±16)"
    assert f"| `{task}` | 80% (3) | 44% (3) | drqv2plus 79% (3) | {cell} |" in text


def test_a_verdict_no_larger_than_the_evaluation_noise_is_marked_weak():
    """Three seeds that agree make a narrow t-interval: 28%, 28%, 36% against 36%, 40%, 48% (the fair grid's
    shelf-place, CQN against DrQ-v2+) is 'behind' by the t-interval, but 25 episodes per evaluation alone move a
    difference of rates by more than its 11 points: the verdict stays, marked; a verdict beyond the bound says so."""
    h2h = load_benchmark_script("h2h_fair")
    weak = h2h.paired_difference({0: 0.28, 1: 0.28, 2: 0.36}, {0: 0.36, 1: 0.40, 2: 0.48}, (25, 25))
    # pooled 0.32, 0.34, 0.42: (0.2176 + 0.2244 + 0.2436) * (2 / 25) / 9 = 0.0060942, sqrt 0.078066, x 1.96
    assert np.isclose(weak["noise95"], 0.15301, atol=1e-5) and weak["beyond_noise"] is False
    assert weak["verdict"] == "behind" and weak["ci95"][1] < 0
    assert h2h.diff(weak) == "-11 [-16, -5] (3 seeds): behind, within the evaluation noise (±15)"
    # 0% against 80% on every seed is beyond it; a level verdict is never marked; without episodes, no bound.
    far = h2h.paired_difference({0: 0.80, 1: 0.76, 2: 0.84}, {0: 0.0, 1: 0.0, 2: 0.0}, (25, 25))
    assert far["beyond_noise"] and h2h.diff(far).endswith(": ahead, beyond the evaluation noise (±16)")
    level = h2h.paired_difference({0: 0.2, 1: 0.5}, {0: 0.4, 1: 0.3}, (25, 25))
    assert level["beyond_noise"] is False and h2h.diff(level).endswith(": level (CI includes 0)")
    assert "noise95" not in h2h.paired_difference({0: 0.2, 1: 0.5}, {0: 0.4, 1: 0.3})
    # Unequal episode counts: p (1 - p) (1 / n1 + 1 / n2) with the rates pooled by episodes.
    one = h2h.evaluation_noise([0.5], [0.0], (10, 30))
    assert np.isclose(one, 1.959964 * (0.125 * 0.875 * (1 / 10 + 1 / 30)) ** 0.5)


def test_seeds_table_lists_every_finished_run_seed_by_seed():
    """``seeds.md``: per task and algorithm the finished seeds' final success in seed order, '-' for a seed not
    finished where another is, '-' for a task without runs; unfinished runs and absent algorithms are left out."""
    from sb3_c2f.benchmark.report import RunData

    h2h = load_benchmark_script("h2h_fair")
    first, second = h2h.tasks()[:2]

    def run(task, algo, seed, final, finished=True):
        return RunData(task, algo, seed, 10_000, finished, np.array([0, 10_000]), np.array([0.0, final]),
                       np.zeros(2), np.zeros(2), np.zeros(2), np.zeros(2), np.zeros(2), 25, Path("."))  # fmt: skip

    runs = [
        run(first, "cqn", 0, 0.28), run(first, "cqn", 1, 0.76), run(second, "cqn", 0, 0.5),
        run(first, "bc", 0, 0.36), run(first, "sac", 0, 1.0, finished=False),
    ]  # fmt: skip
    text = h2h.seeds_markdown(runs, [first, second])
    assert "4 finished runs" in text and "sac" not in text
    assert "| task | cqn (seeds 0, 1) | bc (seed 0) |" in text  # SEED_TABLE_ALGOS order: cqn before bc
    assert f"| `{first}` | 28%, 76% | 36% |" in text
    assert f"| `{second}` | 50%, - | - |" in text


def test_lane_hours_left_prices_each_run_at_its_algorithms_finished_runs(tmp_path, monkeypatch):
    """``--list``'s estimate: a run not finished costs the mean wall-clock of its algorithm's finished runs on its
    task, else on any task; an algorithm without a finished run costs 0."""
    from sb3_c2f.benchmark.runner import RunSpec

    h2h = load_benchmark_script("h2h_fair")

    def spec(task, algo, seed, elapsed=None):
        s = RunSpec(task, algo, seed, 10, 5, 1, 5, str(tmp_path / "demos" / "d.npz"), str(tmp_path))
        if elapsed is not None:
            s.run_dir.mkdir(parents=True)
            (s.run_dir / "run.json").write_text(json.dumps({"status": "finished", "elapsed_seconds": elapsed}))
        return s

    grid = [
        spec("A-v0", "cqn", 0, 3600.0), spec("A-v0", "cqn", 1, 7200.0), spec("B-v0", "cqn", 0, 360.0),
        spec("A-v0", "cqn", 2), spec("C-v0", "cqn", 0), spec("A-v0", "arsq", 0),
    ]  # fmt: skip
    n_left, hours = h2h.lane_hours_left(grid)
    # A's seed 2 at A's mean (1.5 h); C at cqn's mean over all tasks (1.1 h); arsq unknown (0).
    assert n_left == 3 and hours == (5400.0 + (3600.0 + 7200.0 + 360.0) / 3) / 3600
