"""Progress display of a grid: one line per run with its steps, latest success rate and ETA.

The runs write ``progress.json`` in their folders (whichever process or machine runs them); the
display reads those files, so it works the same for the local pool and for Ray.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.live import Live
from rich.table import Table

from sb3_c2f.benchmark.runner import RunSpec, read_json


def _eta(seconds: float | None) -> str:
    if seconds is None or seconds != seconds or seconds == float("inf"):
        return ""
    seconds = int(seconds)
    return f"{seconds // 3600}:{seconds // 60 % 60:02d}:{seconds % 60:02d}"


class GridProgress:
    """Live table of the runs of a grid (a plain line per finished run when not on a terminal).

    :param specs: every run of the grid (skipped ones included); runs of several grids (``out`` folders) in one
        pool are shown as ``<out folder>/<algo>/<task>_<seed>``
    :param console: where to draw
    :param live: draw a live table; ``None``: only if the console is a terminal
    """

    def __init__(self, specs: Sequence[RunSpec], console: Console | None = None, live: bool | None = None) -> None:
        self.specs = list(specs)
        self.console = console or Console()
        self.status: dict[str, str] = {}  # by label
        several = len({Path(s.out) for s in self.specs}) > 1
        self.labels = {s.run_dir: f"{Path(s.out).name}/{s.name}" if several else s.name for s in self.specs}
        self.use_live = self.console.is_terminal if live is None else live
        self._live: Live | None = None
        self._start = time.perf_counter()
        self._start_wall = time.time()

    def __enter__(self) -> GridProgress:
        if self.use_live:
            self._live = Live(self.table(), console=self.console, refresh_per_second=1, transient=False)
            self._live.__enter__()
        return self

    def __exit__(self, *exc: Any) -> None:
        if self._live is not None:
            self._live.update(self.table())
            self._live.__exit__(*exc)

    def label(self, spec: RunSpec) -> str:
        """The run's name in the display (unique over the specs)."""
        return self.labels.get(spec.run_dir, spec.name)

    def mark(self, spec: RunSpec, status: str) -> None:
        """Set a run's status without a line or a redraw (before the pool starts)."""
        self.status[self.label(spec)] = status

    def set_status(self, spec: RunSpec, status: str, note: str = "") -> None:
        self.mark(spec, status)
        if not self.use_live:
            self.console.print(f"{self.label(spec)}: {status}{' ' + note if note else ''}", highlight=False)
        self.refresh()

    def refresh(self) -> None:
        if self._live is not None:
            self._live.update(self.table())

    def table(self) -> Table:
        elapsed = time.perf_counter() - self._start
        table = Table(title=f"sb3-c2f benchmark ({len(self.specs)} runs, {_eta(elapsed)} elapsed)", expand=False)
        for column in ("run", "status", "steps", "latest success", "steps/s", "ETA"):
            table.add_column(column, justify="left" if column in ("run", "status") else "right")
        for spec in self.specs:
            path = spec.run_dir / "progress.json"
            name = self.label(spec)
            status = self.status.get(name, "queued")
            # A progress file from before this command belongs to an earlier attempt.
            fresh = path.exists() and path.stat().st_mtime >= self._start_wall - 1
            info = read_json(path) if fresh else None
            if status == "submitted" and info is not None:
                status = "running"
            if info is None or status in ("queued", "submitted", "skipped (finished)"):
                table.add_row(name, status, f"0/{spec.steps:,}" if status == "queued" else "", "", "", "")
                continue
            t, rate = int(info["timesteps"]), float(info.get("steps_per_second") or 0.0)
            success = info.get("success")
            latest = "" if success is None else f"{100 * success:.0f}% @ {int(info['success_at']):,}"
            if "score" in info:  # a run scored by return: D4RL's normalised score
                latest = f"score {info['score']:.1f} @ {int(info['success_at']):,}"
            eta = (spec.steps - t) / rate if rate > 0 and status == "running" else None
            if status == "running":
                status = "resumed" if info.get("resumed") else status
            table.add_row(name, status, f"{t:,}/{spec.steps:,}", latest, f"{rate:.1f}", _eta(eta))
        return table
