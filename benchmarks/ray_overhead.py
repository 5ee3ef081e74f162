"""What the Ray backend costs against the local one on one machine (issue 28), and why it once cost 16-30x.

The same tiny grid (issue 28's: ``C2F/MW-reach-v3``, CQN and SAC, 300 steps, 2 demos) is run by the runner's
command line in a fresh output folder per variant, the variants interleaved round by round:

- ``local``: the process-pool backend;
- ``ray``: a local Ray instance started by the runner, whose workers now run at the driver's niceness;
- ``ray_before_fix``: the same with the runner of ``--before`` (default: the commit before the fix), run from a
  temporary git worktree of it, whose Ray workers keep Ray's default niceness of 15 (given ``--old-limit``
  seconds; a run that has not finished by then is reported with its speed so far).

Recorded per variant: the command's wall-clock, each run's ``steps_per_second`` (``progress.json``), the
niceness of each run's training process (read every 2 s while it runs), and the load average before and after.
The niceness matters only when something else wants the CPU: at niceness 15 a process gets about 1/30 of a core
that a niceness-0 process also wants, so the cost shows beside other work (``--load N`` starts N busy-looping
processes at niceness 0 for the whole measurement, to make that case on an idle machine) and hides on an idle
one.

Usage::

    python benchmarks/ray_overhead.py                 # results/ray_overhead.{json,md}
    python benchmarks/ray_overhead.py --load 2        # beside two busy processes
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from _shared import RESULTS, ROOT, add_numbers, run_meta, write_json

GRID = [
    "--tasks", "C2F/MW-reach-v3", "--algos", "cqn", "sac", "--seeds", "0", "--steps", "300",
    "--eval-every", "150", "--eval-episodes", "3", "--demos", "2", "--no-progress",
]  # fmt: skip
#: variant -> (backend, whether it runs the code of ``--before``)
VARIANTS = {"local": ("local", False), "ray": ("ray", False), "ray_before_fix": ("ray", True)}
#: The commit before issue 28's fix of the Ray workers' niceness.
BEFORE_FIX = "5616975"


def busy() -> None:  # pragma: no cover - runs in a child process
    while True:
        pass


def ray_workers() -> list[int]:
    """The pids of the Ray worker processes on this machine (their command line starts with ``ray::``)."""
    pids = []
    for cmdline in Path("/proc").glob("[0-9]*/cmdline"):
        try:
            if cmdline.read_bytes().startswith(b"ray::"):
                pids.append(int(cmdline.parent.name))
        except OSError:
            pass
    return pids


def autogroup() -> str:
    """Whether Linux's autogroup scheduling is on (niceness then counts only among a session's processes)."""
    path = Path("/proc/sys/kernel/sched_autogroup_enabled")
    return {"1": "on", "0": "off"}.get(path.read_text().strip(), "unknown") if path.exists() else "unknown"


def run_variant(name: str, out: Path, limit: float, before: Path | None) -> dict[str, Any]:
    """One run of the grid under the variant ``name`` in the fresh folder ``out`` (``before``: the worktree of
    the old code, for the variant that runs it)."""
    backend, old_code = VARIANTS[name]
    code = before if old_code and before is not None else ROOT
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"), "PYTHONPATH": str(code)}
    env.pop("RAY_worker_niceness", None)
    cmd = [sys.executable, "-m", "sb3_c2f.benchmark", *GRID, "--out", str(out), "--backend", backend]
    load_before = os.getloadavg()[0]
    start = time.perf_counter()
    # A process group of its own, so that a timed-out command goes with everything it started (its Ray instance
    # too); not a session of its own: with Linux's autogroup scheduling niceness counts only within a session, and a
    # command in a new session would be shielded from the other work that the measurement is about.
    log_path = out.with_suffix(".log")  # a file, not a pipe: a full pipe would stall the command
    log = log_path.open("wb")
    proc = subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT, process_group=0)
    observed: dict[str, set[int]] = {}  # the niceness of each run's training process, read while it runs
    returncode: int | None = None
    while returncode is None and time.perf_counter() - start < limit:
        try:
            returncode = proc.wait(timeout=2.0)
        except subprocess.TimeoutExpired:
            for progress in out.rglob("progress.json"):
                try:
                    pid = json.loads(progress.read_text())["pid"]
                    observed.setdefault(progress.parent.parent.name, set()).add(os.getpriority(os.PRIO_PROCESS, pid))
                except (OSError, ValueError, KeyError):  # half written, or the process just ended
                    pass
            for pid in ray_workers():
                try:
                    observed.setdefault("ray workers", set()).add(os.getpriority(os.PRIO_PROCESS, pid))
                except OSError:
                    pass
    if returncode is None:
        os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    log.close()
    tail = log_path.read_text(errors="replace")[-1500:]
    wall = time.perf_counter() - start
    runs: dict[str, Any] = {"ray workers": {"niceness": sorted(observed.get("ray workers", ()))}}
    for progress in sorted(out.rglob("progress.json")):
        p = json.loads(progress.read_text())
        algo = progress.parent.parent.name
        runs[algo] = {
            "status": p.get("status"),
            "timesteps": p.get("timesteps"),
            "steps_per_second": p.get("steps_per_second"),
            "niceness": sorted(observed.get(algo, ())),
        }
    return {
        "variant": name,
        "code": "before" if code != ROOT else "current",
        "wall_seconds": wall,
        "finished": returncode == 0,
        "returncode": returncode,
        "runs": runs,
        "load_before": load_before,
        "load_after": os.getloadavg()[0],
        "output_tail": tail if returncode not in (0, None) else "",
    }


def summarise(rounds: list[list[dict[str, Any]]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for name in VARIANTS:
        mine = [r for round_ in rounds for r in round_ if r["variant"] == name]
        if not mine:
            continue
        sps: dict[str, list[float]] = {}
        for r in mine:
            for algo, run in r["runs"].items():
                if run.get("steps_per_second") is not None:
                    sps.setdefault(algo, []).append(run["steps_per_second"])
        out[name] = {
            "wall_seconds_median": statistics.median(r["wall_seconds"] for r in mine),
            "all_finished": all(r["finished"] for r in mine),
            "steps_per_second_median": {a: statistics.median(v) for a, v in sps.items()},
            "env_steps_done_median": statistics.median(
                sum(run.get("timesteps") or 0 for run in r["runs"].values()) for r in mine
            ),
        }
    if "local" in out:
        base = out["local"]["wall_seconds_median"]
        for s in out.values():
            s["wall_over_local"] = s["wall_seconds_median"] / base if s["all_finished"] else None
    return out


def markdown(results: dict[str, Any]) -> str:
    meta, summary = results["meta"], results["summary"]
    lines = [
        "# The Ray backend against the local one on one machine",
        "",
        f"Command: `{meta['command']}` (commit `{meta['commit'][:7]}`, {meta['cpu_count']} cores, "
        f"{meta['args']['load']} extra busy process(es), autogroup scheduling {meta['autogroup']}, "
        f"load average {results['load_at_start']:.2f} at the start; "
        f"{meta['args']['rounds']} round(s), variants interleaved, medians).",
        "",
        f"Grid: `{' '.join(GRID)}`.",
        "",
        "| variant | wall-clock s | / local | env steps done (of 600) | CQN steps/s | SAC steps/s "
        "| niceness seen (runs, Ray workers) |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for name, s in summary.items():
        nice = sorted(
            {
                n
                for round_ in results["rounds"]
                for r in round_
                if r["variant"] == name
                for run in r["runs"].values()
                for n in run.get("niceness", ())
            }
        )
        sps = s["steps_per_second_median"]
        ratio = "—" if s.get("wall_over_local") is None else f"{s['wall_over_local']:.2f}x"
        wall = f"{s['wall_seconds_median']:.0f}" + ("" if s["all_finished"] else " (stopped)")
        speeds = " | ".join(f"{sps[a]:.2f}" if a in sps else "—" for a in ("cqn", "sac"))
        lines.append(
            f"| {name} | {wall} | {ratio} | {s['env_steps_done_median']:.0f} | {speeds} "
            f"| {', '.join(map(str, nice)) or '—'} |"
        )
    lines += [
        "",
        "Ray starts its worker processes at niceness 15 (its `worker_niceness` setting). Beside niceness-0 work "
        "the kernel gives such a process about 1/30 of a contended core: the 16-30x of issue 28, which was measured "
        "while other runs used this machine; on an idle machine it costs nothing, which is why it hid. With Linux's "
        "autogroup scheduling (on here) niceness counts only among the processes of one session, so the starving "
        "needs the other work in the same session as the Ray instance (a second grid from the same shell, as in "
        "the issue, or `--load` here); with autogroup off, any other work will do. The runner now starts its local "
        "Ray instance with `RAY_worker_niceness=0` (a value the user set is kept), each Ray worker lowers its "
        "niceness to 0 where it may, `run.json` records the niceness a run ran at (`worker.niceness`), and the "
        "driver warns when a cluster's node keeps it above 0 (start those nodes with "
        "`RAY_worker_niceness=0 ray start ...`). What is left of the difference is Ray's start-up and its own "
        "processes, and noise.",
        "",
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_numbers(parser, rounds=1, load=0, old_limit=240.0)
    parser.add_argument("--variants", nargs="+", choices=tuple(VARIANTS), default=list(VARIANTS))
    parser.add_argument("--before", default=BEFORE_FIX, help="the commit whose runner ray_before_fix runs")
    parser.add_argument("--out", type=Path, default=RESULTS)
    args = parser.parse_args(argv)
    load_at_start = os.getloadavg()[0]
    hogs = [mp.Process(target=busy, daemon=True) for _ in range(args.load)]
    for hog in hogs:
        hog.start()
    rounds = []
    try:
        with tempfile.TemporaryDirectory() as tmp:
            before = None
            if "ray_before_fix" in args.variants:
                before = Path(tmp) / "before"
                git = ["git", "-C", str(ROOT), "worktree"]
                subprocess.run([*git, "add", "--detach", str(before), args.before], check=True, capture_output=True)
            for i in range(args.rounds):
                round_ = []
                for name in args.variants:
                    limit = args.old_limit if name == "ray_before_fix" else 1800.0
                    result = run_variant(name, Path(tmp) / f"{name}_{i}", limit, before)
                    print(f"{name}: {result['wall_seconds']:.0f} s, finished {result['finished']}", flush=True)
                    round_.append(result)
                rounds.append(round_)
            if before is not None:
                subprocess.run([*git, "remove", "--force", str(before)], check=True, capture_output=True)
    finally:
        for hog in hogs:
            hog.terminate()
    results = {
        "meta": run_meta(argparse.Namespace(**{**vars(args), "out": str(args.out)}), autogroup=autogroup()),
        "load_at_start": load_at_start,
        "rounds": rounds,
        "summary": summarise(rounds),
    }
    write_json(args.out / "ray_overhead.json", results)
    (args.out / "ray_overhead.md").write_text(markdown(results))
    print(markdown(results))
    return results


if __name__ == "__main__":
    main()
