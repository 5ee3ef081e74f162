"""The docs site: every public name has an API entry (issue 26).

The fast tests check the checker and that every module defining a public name is in the API pages; the
slow one builds the site as ``make docs`` does (CI runs ``make docs`` itself, after the test suite).
"""

from __future__ import annotations

import importlib
import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

DOCS = Path(__file__).resolve().parent.parent / "docs"


def load_checker():
    spec = importlib.util.spec_from_file_location("c2f_docs_check_api", DOCS / "check_api.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def public_objects(checker) -> list[tuple[str, object]]:
    return [
        (f"{package}.{name}", getattr(importlib.import_module(package), name))
        for package in checker.PACKAGES
        for name in importlib.import_module(package).__all__
    ]


def test_checker_names_exactly_the_public_names_without_an_entry():
    checker = load_checker()
    objects = public_objects(checker)
    canonical = {f"{obj.__module__}.{obj.__qualname__}" for _, obj in objects if hasattr(obj, "__qualname__")}
    constants = {  # a constant counts in any module of its package
        f"{name.split('.')[0]}.somewhere.{name.rsplit('.', 1)[1]}"
        for name, obj in objects
        if not hasattr(obj, "__qualname__")
    }
    assert checker.missing_entries(canonical | constants) == []
    assert checker.missing_entries((canonical | constants) - {"sb3_c2f.cqn.cqn.CQN"}) == ["sb3_c2f.CQN"]
    assert "c2f_envs.TASKS" in checker.missing_entries(canonical)  # a constant needs an entry too
    # An entry of another package does not count for a constant.
    assert "c2f_envs.TASKS" in checker.missing_entries(canonical | {"sb3_c2f.tasks.TASKS"})


def test_every_module_defining_a_public_name_is_in_the_api_pages():
    checker = load_checker()
    pages = "\n".join(p.read_text() for p in (DOCS / "api").glob("*.rst"))
    documented = set(re.findall(r"^\.\. automodule:: (\S+)", pages, flags=re.M))
    for name, obj in public_objects(checker):
        module = getattr(obj, "__module__", None)
        if module is not None and hasattr(obj, "__qualname__"):
            assert module in documented, f"{name} is defined in {module}, which no page of docs/api/ documents"


@pytest.mark.slow
def test_the_site_builds_without_warnings_and_documents_every_public_name(tmp_path):
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    cmd = [
        sys.executable,
        "-m",
        "sphinx",
        "-E",
        "-W",
        "--keep-going",
        "-n",
        "-q",
        "-b",
        "html",
        str(DOCS),
        str(tmp_path),
    ]
    result = subprocess.run(cmd, capture_output=True, text=True, timeout=900, env=env)
    assert result.returncode == 0, result.stderr[-4000:]
    assert load_checker().main([str(tmp_path)]) == 0
