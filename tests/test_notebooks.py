"""The notebooks run through a real Jupyter kernel at the smoke budget, and produce their figures and results.

Each notebook is executed as ``benchmarks/run_notebook.py`` executes the committed ones: nbclient, a fresh
ipykernel of this interpreter (a kernel spec written for ``sys.executable``, so no other Python's ``python3``
kernel is picked up), the repository as the kernel's working directory and first on ``PYTHONPATH``; here with
``C2F_NOTEBOOK_SMOKE=1`` and its outputs under ``tmp_path``.
Each notebook ends with a cell that prints one JSON line of its key results, which the checks below read.

The executions are end-to-end jobs (a minute or more each on 2 cores) and are marked ``slow`` (``make
test-all`` runs them). The default run keeps fast smokes of every notebook: its cells compile and every name
it imports exists; the code paths the notebooks drive are tested on their own (``cli.main`` in
``test_benchmark.py``, pixel CQN in ``test_integration.py`` and ``envs/test_frame_stack.py``, the motivating
example in ``test_arsq_motivating.py``).
"""

from __future__ import annotations

import ast
import importlib
import json
import os
import sys
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parent.parent
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))
EXPECTED = ["01_quickstart_pixels.ipynb", "02_head_to_head.ipynb", "03_arsq_suboptimal_data.ipynb"]


def test_notebooks_are_valid_json_with_code():
    assert [p.name for p in NOTEBOOKS] == EXPECTED
    for path in NOTEBOOKS:
        nb = json.loads(path.read_text())
        assert nb["nbformat"] == 4
        sources = ["".join(c["source"]) for c in nb["cells"] if c["cell_type"] == "code"]
        assert sources
        for src in sources:
            # IPython line magics (``%matplotlib inline``) are not Python: compile the rest.
            compile("\n".join("pass" if line.startswith("%") else line for line in src.splitlines()), path.name, "exec")
        # One budget switch, read by every notebook; MuJoCo's GL backend set in the first code cell.
        assert any('os.environ.get("C2F_NOTEBOOK_SMOKE") == "1"' in src for src in sources), path.name
        assert 'os.environ.setdefault("MUJOCO_GL", "egl")' in sources[0], path.name


def _code(path: Path) -> str:
    """The notebook's code cells as one Python source (IPython magics and shell lines as ``pass``)."""
    nb = json.loads(path.read_text())
    sources = ["".join(c["source"]) for c in nb["cells"] if c["cell_type"] == "code"]
    lines = ("pass" if line.lstrip().startswith(("%", "!")) else line for src in sources for line in src.splitlines())
    return "\n".join(lines)


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_every_name_a_notebook_imports_exists(path, monkeypatch):
    """The fast smoke of each notebook: an API it uses that was renamed or removed fails here, not in a kernel."""
    pytest.importorskip("metaworld")
    monkeypatch.syspath_prepend(str(ROOT / "examples"))  # as notebook 03 does
    imported = 0
    for node in ast.walk(ast.parse(_code(path))):
        if isinstance(node, ast.Import):
            for alias in node.names:
                importlib.import_module(alias.name)
                imported += 1
        elif isinstance(node, ast.ImportFrom) and node.module is not None:
            module = importlib.import_module(node.module)
            for alias in node.names:
                if not hasattr(module, alias.name):  # a submodule (``from sb3_c2f.benchmark import cli``)
                    importlib.import_module(f"{node.module}.{alias.name}")
                imported += 1
    assert imported >= 3, f"{path.name} imports almost nothing: is it parsed?"


def execute(path: Path, tmp_path: Path) -> tuple[Any, dict[str, Any], float]:
    """Run ``path`` at the smoke budget (``benchmarks/run_notebook.py``'s kernel and environment); return the
    executed notebook, its JSON results and the seconds taken."""
    pytest.importorskip("nbformat")
    pytest.importorskip("nbclient")
    from conftest import load_benchmark_script

    runner = load_benchmark_script("run_notebook")
    threads = int(os.environ.get("OMP_NUM_THREADS", "1"))
    nb, seconds = runner.execute(path, runner.kernel_env("smoke", tmp_path / "runs", threads), timeout=600)
    stdout = "".join(o.get("text", "") for o in nb.cells[-1].get("outputs", []) if o.get("name") == "stdout")
    lines = [line for line in stdout.splitlines() if line.startswith("{")]
    assert lines, f"{path.name}: its last cell printed no JSON line: {stdout[-500:]!r}"
    return nb, json.loads(lines[-1]), seconds


def images(nb: Any) -> int:
    return sum(
        "image/png" in o.get("data", {}) for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
    )


def rate(x: Any) -> bool:
    return isinstance(x, int | float) and 0.0 <= x <= 1.0


@pytest.fixture(scope="module")
def kernel_deps():
    for module in ("nbclient", "nbformat", "ipykernel", "matplotlib"):
        pytest.importorskip(module)
    pytest.importorskip("metaworld")
    pytest.importorskip("rliable")


@pytest.mark.render
@pytest.mark.slow
def test_quickstart_pixels(kernel_deps, tmp_path):
    nb, res, seconds = execute(ROOT / "notebooks" / "01_quickstart_pixels.ipynb", tmp_path)
    print(f"01_quickstart_pixels: {seconds:.0f} s")
    # The camera frame, the demo strip, the success curves and the rollout strip.
    assert images(nb) >= 4
    assert res["smoke"] is True and res["budget"] == "smoke" and res["demos"] == 2
    assert set(res["final_success"]) == {"CnnPolicy", "MultiInputPolicy"}
    assert all(rate(v) for v in res["final_success"].values())
    assert res["eval_points"] == 3  # the step-0 point, then EvalCallback every 20 of 40 steps
    assert all(list(curve) == ["0", "20", "40"] and all(map(rate, curve.values())) for curve in res["curves"].values())
    assert res["same_actions_after_load"] is True
    assert isinstance(res["rollout"]["success"], bool) and res["rollout"]["steps"] > 0
    assert (tmp_path / "runs" / "01_quickstart_pixels_smoke" / "cqn_pixels_state.zip").exists()


@pytest.mark.slow
def test_head_to_head(kernel_deps, tmp_path):
    nb, res, seconds = execute(ROOT / "notebooks" / "02_head_to_head.ipynb", tmp_path)
    print(f"02_head_to_head: {seconds:.0f} s")
    # Learning curves, IQM curve, final-score intervals.
    assert images(nb) >= 3
    assert res["exit_code"] == 0 and res["runs_finished"] == res["runs_expected"] == 12
    assert sorted(res["final_success"]) == ["cqn", "sac", "td3"]
    assert all(rate(v) for v in res["final_success"].values())
    for stats in res["aggregate"].values():
        for point, low, high in stats.values():
            assert all(rate(x) for x in (point, low, high)) and low <= point <= high
    out = tmp_path / "runs" / "02_head_to_head_smoke"
    assert (out / "results.csv").exists() and (out / "learning_curves.png").exists()


@pytest.mark.slow
def test_arsq_suboptimal_data(kernel_deps, tmp_path):
    nb, res, seconds = execute(ROOT / "notebooks" / "03_arsq_suboptimal_data.ipynb", tmp_path)
    print(f"03_arsq_suboptimal_data: {seconds:.0f} s")
    # Data with both algorithms' choices (1 x 2 bins), Q maps (3 x 5 bins), the noisy-data learning curves.
    assert images(nb) >= 3
    motivating = res["motivating"]["1x2"]
    # The paper's claim on the 1 level x 2 bins example: ARSQ finds the rare optimum, CQN the frequent mode.
    assert motivating["ARSQ"]["optimal"] == motivating["ARSQ"]["seeds"] == 3
    assert motivating["CQN"]["frequent"] == motivating["CQN"]["seeds"] == 3
    noisy = res["noisy"]
    assert noisy["exit_code"] == 0 and noisy["dataset_episodes"] == 6 and rate(noisy["dataset_success"])
    for key in ("offline_success", "final_success"):
        assert sorted(noisy[key]) == ["arsq", "cqn"] and all(rate(v) for v in noisy[key].values())


def test_kernel_runs_this_interpreter(kernel_deps, tmp_path):
    """The test kernel is this venv's Python, whatever ``python3`` kernels the machine has registered."""
    from conftest import load_benchmark_script

    km = load_benchmark_script("run_notebook").kernel_manager(tmp_path)
    assert km.kernel_spec.argv[0] == sys.executable


def test_run_notebook_sets_the_budget_and_replaces_the_notebook_only_when_every_cell_ran(kernel_deps, tmp_path):
    """``benchmarks/run_notebook.py``: the budget switch the notebooks read, the outputs and the budget saved in
    the notebook; a cell that fails leaves the notebook as it was (no half-executed file)."""
    import nbformat
    from conftest import load_benchmark_script

    runner = load_benchmark_script("run_notebook")
    assert runner.kernel_env("smoke")["C2F_NOTEBOOK_SMOKE"] == "1"
    cpu = runner.kernel_env("cpu", tmp_path / "runs", threads=1)
    assert "C2F_NOTEBOOK_SMOKE" not in cpu and cpu["C2F_NOTEBOOK_BUDGET"] == "cpu"
    assert (cpu["C2F_NOTEBOOK_OUT"], cpu["OMP_NUM_THREADS"]) == (str(tmp_path / "runs"), "1")
    path = tmp_path / "tiny.ipynb"
    cell = 'import os\nprint(os.environ["C2F_NOTEBOOK_BUDGET"], os.environ["OMP_NUM_THREADS"])'
    nbformat.write(nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(cell)]), path)
    assert runner.main([str(path), "--budget", "cpu"]) == 0
    nb = nbformat.read(path, as_version=4)
    assert nb.cells[0].outputs[0]["text"] == "cpu 1\n"
    assert nb.metadata["sb3_c2f"]["budget"] == "cpu" and nb.metadata["sb3_c2f"]["seconds"] >= 0
    nb.cells.append(nbformat.v4.new_code_cell("raise RuntimeError('a failing cell')"))
    nbformat.write(nb, path)
    before = path.read_text()
    with pytest.raises(Exception, match="a failing cell"):
        runner.main([str(path), "--budget", "cpu"])
    assert path.read_text() == before and not list(tmp_path.glob(".*.partial"))
    with pytest.raises(SystemExit, match="no such notebook"):
        runner.main([str(tmp_path / "missing.ipynb")])
