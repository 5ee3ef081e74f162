"""What the benchmark scripts share: where results go, the record of the run that made them, file writes and
the declaration of their plain numeric options.

The scripts import it as a sibling module (``from _shared import ...``: Python puts the script's folder on
``sys.path``); ``tests/conftest.py``'s loader does the same for the tests that import a script.
"""

from __future__ import annotations

import argparse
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


def write_json(path: Path, data: Any, indent: int = 2) -> None:
    """Write ``data`` as JSON atomically (a killed run never leaves half a results file)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps(data, indent=indent, default=float) + "\n"
    atomic_write(path, "json", lambda f: f.write(text.encode()))
