"""What the benchmark scripts share: where results go, the record of the run that made them, file writes and
the declaration of their plain numeric options.

The scripts import it as a sibling module (``from _shared import ...``: Python puts the script's folder on
``sys.path``); ``tests/conftest.py``'s loader does the same for the tests that import a script.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

from c2f_episodes.storage import atomic_write

RESULTS = Path(__file__).resolve().parent / "results"
ROOT = Path(__file__).resolve().parent.parent


def add_numbers(parser: argparse.ArgumentParser, **defaults: float) -> None:
    """Declare an option ``--<name>`` (underscores become dashes) for each keyword, in their order, typed as its
    default (``int`` or ``float``) and without help text: the sizes and counts that most scripts take.

    :param parser: the script's parser
    :param defaults: each option's default, e.g. ``batch_size=256, lr=1e-3``
    :raises TypeError: where a default is not an ``int`` or a ``float`` (a ``bool`` would parse any text as true)
    """
    for name, default in defaults.items():
        kind = type(default)
        if kind not in (int, float):
            raise TypeError(f"--{name}: the default is {default!r}, not an int or a float")
        parser.add_argument("--" + name.replace("_", "-"), type=kind, default=default)


def machine() -> str:
    """One line naming the CPU, its cores and Python (the results' ``machine``)."""
    return f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, python {platform.python_version()}"


def commit() -> str:
    """The checkout's commit (``git rev-parse HEAD``), or ``"unknown"`` outside a git checkout."""
    done = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True)
    return done.stdout.strip() or "unknown"


def run_meta(args: Any, **extra: Any) -> dict[str, Any]:
    """The record of a run: its command line, arguments, torch version, platform, CPU and commit."""
    import torch as th

    return {
        "command": "python " + " ".join(sys.argv),
        "args": vars(args),
        "torch": th.__version__,
        "threads": th.get_num_threads(),
        "platform": platform.platform(),
        "processor": platform.processor(),
        "cpu_count": os.cpu_count(),
        "commit": commit(),
        **extra,
    }


def signed(x: float) -> str:
    """``x`` rounded to a signed whole number, for differences in points; one that rounds to 0 is ``+0``, not ``-0``
    (``nan`` stays ``nan``)."""
    return f"{round(x) + 0:+d}" if math.isfinite(x) else f"{x:+.0f}"


def ratio_of_means(arsq: float | None, cqn: float | None, floor: float) -> float | None:
    """ARSQ's mean over CQN's (the paper's "1.62x CQN"), or None where CQN's mean is below ``floor``, ARSQ's is
    below 0 or either is missing: near the random policy's 0 a ratio is noise over noise (6% against 3% success
    reads "2.00x"); the paired difference and its interval say what there is to say there.

    :param floor: the smallest CQN mean a ratio is given for, in the means' units (success 0.1, scores 10.0)
    """
    if arsq is None or cqn is None or cqn < floor or arsq < 0:
        return None
    return arsq / cqn


def write_text(path: Path, text: str) -> None:
    """Write a text file atomically, as :func:`write_json` does."""
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(path, path.suffix or "txt", lambda f: f.write(text.encode()))


def write_json(path: Path, data: Any, indent: int = 2) -> None:
    """Write ``data`` as JSON atomically (a killed run never leaves half a results file)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps(data, indent=indent, default=float) + "\n"
    atomic_write(path, "json", lambda f: f.write(text.encode()))


def lane_hours(finished: dict[tuple[str, str], list[float]], left: list[tuple[str, str]]) -> float:
    """The lane-hours that the runs ``left`` (an ``(algo, task)`` each) should take: each at the mean wall-clock of
    the ``finished`` runs of its algorithm on its task (seconds, per ``(algo, task)``), else of its algorithm on
    any task, else 0 (the caller says so). What ``--list`` of a grid script prints beside the runs left."""
    by_algo: dict[str, list[float]] = {}
    for (algo, _), values in finished.items():
        by_algo.setdefault(algo, []).extend(values)
    total = 0.0
    for algo, task in left:
        values = finished.get((algo, task)) or by_algo.get(algo) or [0.0]
        total += sum(values) / len(values)
    return total / 3600


# --- grid snapshots: a grid's finished runs carried across machines and sessions --------------------------------

#: A grid's report files, copied into its snapshot beside the runs.
REPORTS = ("results.md", "results.csv", "learning_curves.png", "aggregate.png", "claims.md", "seeds.md")
#: Demo and dataset files up to this size travel in the snapshot. Larger ones (pixel demos, the locomotion datasets)
#: do not: the grid makes them again, and only runs whose data has the recorded digest are restored.
SNAPSHOT_DEMO_BYTES = 2_000_000


def arrays_digest(path: Path) -> str:
    """SHA-256 of an ``.npz`` file's arrays (names, dtypes, shapes and bytes, in name order): equal for equal data
    whatever the zip's timestamps or compression."""
    import hashlib

    import numpy as np

    digest = hashlib.sha256()
    with np.load(path, allow_pickle=False) as data:
        for name in sorted(data.files):
            arr = np.ascontiguousarray(data[name])
            digest.update(f"{name}|{arr.dtype.str}|{arr.shape}|".encode())
            digest.update(arr.tobytes())
    return digest.hexdigest()


def light_files(run_dir: Path) -> list[Path]:
    """A run folder's files without models and checkpoints (a few hundred kB)."""
    return [
        f for f in run_dir.rglob("*")
        if f.is_file() and f.suffix != ".zip" and "checkpoint" not in f.relative_to(run_dir).parts and f.name != ".lock"
    ]  # fmt: skip


def snapshot(out: Path, dest: Path, grid: Any, reports: Any = REPORTS) -> int:
    """Copy a grid's reports, its small demo files, the digests of all of them (``runs/demos.json``) and the
    finished runs' light files from ``out`` to ``dest``; returns the number of finished runs copied.

    :param grid: the runner's specs of the grid (:class:`~sb3_c2f.benchmark.runner.RunSpec`)
    """
    from sb3_c2f.benchmark.runner import run_status

    dest.mkdir(parents=True, exist_ok=True)
    for name in reports:
        if (out / name).exists():
            shutil.copy2(out / name, dest / name)
    digests = {}
    for demo in sorted((out / "demos").glob("*.npz")):
        digests[demo.name] = arrays_digest(demo)
        if demo.stat().st_size <= SNAPSHOT_DEMO_BYTES:
            (dest / "runs" / "demos").mkdir(parents=True, exist_ok=True)
            shutil.copy2(demo, dest / "runs" / "demos" / demo.name)
    if digests:
        write_json(dest / "runs" / "demos.json", digests, indent=1)
    done = [spec for spec in grid if run_status(spec) == "finished"]
    for spec in done:
        for f in light_files(spec.run_dir):
            target = dest / "runs" / f.relative_to(out)
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(f, target)
    return len(done)


def restore_demos(source: Path, out: Path) -> int:
    """Copy the snapshot's demo files into ``out/demos`` where ``out`` has none of that name (before the grid
    makes its demos, so that it reuses the runs' own files); returns the number copied."""
    copied = 0
    for demo in (source / "runs" / "demos").glob("*.npz"):
        if not (out / "demos" / demo.name).exists():
            (out / "demos").mkdir(parents=True, exist_ok=True)
            shutil.copy2(demo, out / "demos" / demo.name)
            copied += 1
    return copied


def restore_runs(source: Path, out: Path) -> int:
    """Copy the snapshot's finished runs into ``out`` where ``out`` has no such run, each only if its demo file in
    ``out/demos`` has the digest the snapshot recorded (a snapshot without digests: every run); returns the number
    restored and prints why any was not (its data missing or different: the run starts again)."""
    recorded = source / "runs" / "demos.json"
    digests = json.loads(recorded.read_text()) if recorded.exists() else {}
    local: dict[str, str | None] = {}
    restored = 0
    for info in sorted((source / "runs").glob("*/*/run.json")):
        run_dir = out / info.parent.relative_to(source / "runs")
        if (run_dir / "run.json").exists():
            continue
        name = json.loads(info.read_text()).get("settings", {}).get("demos")
        if name in digests:
            if name not in local:
                path = out / "demos" / name
                local[name] = arrays_digest(path) if path.exists() else None
            if local[name] != digests[name]:
                why = "is missing" if local[name] is None else "differs from the one it used"
                print(f"not restored: {run_dir} (its data, {out / 'demos' / name}, {why})", flush=True)
                continue
        shutil.copytree(info.parent, run_dir)
        restored += 1
    return restored
