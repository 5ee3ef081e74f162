"""What the benchmark scripts share: where results go, the record of the run that made them, and file writes.

The scripts import it as a sibling module (``from _shared import ...``: Python puts the script's folder on
``sys.path``); ``tests/conftest.py``'s loader does the same for the tests that import a script.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
from pathlib import Path
from typing import Any

from c2f_episodes.storage import atomic_write

RESULTS = Path(__file__).resolve().parent / "results"
ROOT = Path(__file__).resolve().parent.parent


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


def write_json(path: Path, data: Any, indent: int = 2) -> None:
    """Write ``data`` as JSON atomically (a killed run never leaves half a results file)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps(data, indent=indent, default=float) + "\n"
    atomic_write(path, "json", lambda f: f.write(text.encode()))
