"""Execute a notebook through a Jupyter kernel of this interpreter and save it with its outputs (issue 25).

This is how the committed notebooks are run at a real budget (and how ``tests/test_notebooks.py`` runs them at
the smoke budget): a kernel spec written for ``sys.executable`` (so no other Python's ``python3`` kernel is
picked up), the repository as the kernel's working directory and first on ``PYTHONPATH``, one torch thread per
lane unless told otherwise. The notebook is replaced only once every cell has run (written beside it, then
renamed), so a failed or stopped run never leaves a half-executed notebook.

Usage (from the repository root)::

    python benchmarks/run_notebook.py notebooks/01_quickstart_pixels.ipynb --budget cpu
    python benchmarks/run_notebook.py notebooks/01_quickstart_pixels.ipynb --budget smoke --out /tmp/nb.ipynb

``--budget`` sets ``C2F_NOTEBOOK_BUDGET`` (``smoke`` sets ``C2F_NOTEBOOK_SMOKE=1``), the switch every notebook
reads. The wall-clock time is printed and written into the notebook's metadata (``sb3_c2f``: budget, seconds,
commit), so its first cell can quote it.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent


def kernel_manager(folder: Path) -> Any:
    """A kernel manager for an ipykernel of this interpreter, its kernel spec written under ``folder``."""
    from ipykernel.kernelspec import write_kernel_spec
    from jupyter_client.kernelspec import KernelSpecManager
    from jupyter_client.manager import AsyncKernelManager

    kernels = folder / "kernels"
    write_kernel_spec(kernels / "sb3-c2f")  # argv: sys.executable -m ipykernel_launcher
    return AsyncKernelManager(kernel_name="sb3-c2f", kernel_spec_manager=KernelSpecManager(kernel_dirs=[str(kernels)]))


def kernel_env(budget: str, out: Path | None = None, threads: int | None = 1) -> dict[str, str]:
    """The kernel's environment: this one, with the budget switch, the outputs folder and the thread budget."""
    env = {k: v for k, v in os.environ.items() if k != "MPLBACKEND"}  # keep ipykernel's inline backend
    env.update(
        PYTHONPATH=os.pathsep.join([str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])]),
        MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"),
    )
    if threads:
        env["OMP_NUM_THREADS"] = str(threads)
    if budget == "smoke":
        env["C2F_NOTEBOOK_SMOKE"] = "1"
    else:
        env.pop("C2F_NOTEBOOK_SMOKE", None)
        env["C2F_NOTEBOOK_BUDGET"] = budget
    if out is not None:
        env["C2F_NOTEBOOK_OUT"] = str(out)
    return env


def execute(path: Path, env: dict[str, str], timeout: int | None = None) -> tuple[Any, float]:
    """Run every cell of ``path`` in a fresh kernel (an error in a cell raises); the executed notebook and its
    wall-clock seconds."""
    import nbclient
    import nbformat

    nb = nbformat.read(path, as_version=4)
    with tempfile.TemporaryDirectory() as folder:
        client = nbclient.NotebookClient(nb, km=kernel_manager(Path(folder)), timeout=timeout, allow_errors=False)
        start = time.perf_counter()
        client.execute(cwd=str(ROOT), env=env)
    return nb, time.perf_counter() - start


def commit() -> str:
    import subprocess

    try:
        return subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True).stdout.strip()
    except OSError:
        return ""


def main(argv: list[str] | None = None) -> int:
    import nbformat

    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("notebook", type=Path)
    p.add_argument("--budget", default="cpu", choices=("smoke", "cpu", "gpu"))
    p.add_argument("--out", type=Path, help="where the executed notebook goes (default: in place)")
    p.add_argument("--runs", type=Path, help="C2F_NOTEBOOK_OUT, the notebook's run folder (default: its own)")
    p.add_argument("--threads", type=int, default=1, help="OMP_NUM_THREADS of the kernel (0: leave as it is)")
    p.add_argument("--timeout", type=int, default=None, help="seconds per cell (default: none)")
    args = p.parse_args(argv)
    if not args.notebook.exists():
        raise SystemExit(f"{args.notebook}: no such notebook (the committed ones are in {ROOT / 'notebooks'})")
    nb, seconds = execute(args.notebook, kernel_env(args.budget, args.runs, args.threads or None), args.timeout)
    nb.metadata["sb3_c2f"] = {"budget": args.budget, "seconds": round(seconds), "commit": commit()}
    target = args.out or args.notebook
    partial = target.with_name(f".{target.name}.partial")
    nbformat.write(nb, partial)
    partial.replace(target)  # atomic: the old notebook stays until the new one is whole
    print(f"{args.notebook}: {args.budget} budget, {seconds / 60:.1f} min, written to {target}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
