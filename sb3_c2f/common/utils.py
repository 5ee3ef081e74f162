"""Small helpers: atomic file writes, version stamps of saved files, free memory, finiteness checks."""

from __future__ import annotations

import os
import pathlib
import warnings
from typing import Any

import numpy as np

# The atomic writer and the finiteness scan live with the episode file format (numpy only); sb3_c2f uses them
# for every file it writes and every array it checks.
from c2f_episodes.episode import first_non_finite
from c2f_episodes.storage import atomic_write

__all__ = [
    "CHECK_FINITE_MODES",
    "atomic_write",
    "available_memory",
    "check_choice",
    "import_env_suite",
    "check_saved_version",
    "describe_non_finite",
    "first_non_finite",
    "package_version",
    "source_commit",
]

#: Values of ``check_finite`` (algorithms, policies and buffers): ``"raise"`` (default) raises a
#: ``ValueError`` naming what is non-finite; ``"warn"`` warns once and lets the values through, as
#: SB3's ``VecCheckNan(raise_exception=False, warn_once=True)`` does.
CHECK_FINITE_MODES = ("raise", "warn")


# --- version stamps -------------------------------------------------------------------------------


def package_version() -> str:
    from sb3_c2f.version import __version__

    return __version__


def check_saved_version(saved: str | None, what: str) -> None:
    """Refuse a file written by another version of sb3-c2f; warn for one without a stamp (older files).

    Models, replay buffers and benchmark checkpoints hold objects whose layout changes between versions
    (buffer arrays, network modules), so a file is read only by the version that wrote it.

    :param saved: the version stamped in the file (``None``: no stamp)
    :param what: the file, for the messages
    :raises ValueError: when the versions differ
    """
    current = package_version()
    if saved is None:
        warnings.warn(f"{what} carries no sb3-c2f version stamp (written before 0.1.0 stamped files); loading it as is")
    elif saved != current:
        raise ValueError(
            f"{what} was written by sb3-c2f {saved}, this is sb3-c2f {current}: its layout may differ. Load it with "
            f"the version that wrote it (pip install sb3-c2f=={saved}), or start the run again with this one."
        )


# --- memory -----------------------------------------------------------------------------------------


def available_memory() -> int | None:
    """Bytes of memory a new allocation can get without swapping (Linux ``MemAvailable``), None if unknown."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:  # free pages only: a lower bound where the page cache could be reclaimed
        return int(os.sysconf("SC_AVPHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return None


def check_choice(name: str, value: Any, choices: tuple[Any, ...]) -> None:
    """A ``ValueError`` that names the setting and its choices when ``value`` is not one of them."""
    if value not in choices:
        raise ValueError(f"{name} must be one of {choices}, got {value!r}")


# --- finiteness ---------------------------------------------------------------------------------------


def describe_non_finite(name: str, value: Any) -> str | None:
    """``"nan in observations['proprio'] (row 3, 2 values)"``, or None when ``value`` is finite."""
    found = first_non_finite(value)
    if found is None:
        return None
    key, row, count = found
    arr = np.asarray(value[key] if key is not None else value)
    kinds = sorted({"nan" if np.isnan(x) else "inf" for x in arr.reshape(-1)[~np.isfinite(arr.reshape(-1))][:100]})
    where = f"{name}[{key!r}]" if key is not None else name
    return f"{'/'.join(kinds)} in {where} (row {row}, {count} value{'s' * (count != 1)})"


def source_commit() -> str | None:
    """The git commit of the checkout this package runs from (``None`` outside a git checkout, e.g. a wheel).

    Benchmark results record it, so that a number can be traced to the code that made it.
    """
    import subprocess

    folder = pathlib.Path(__file__).resolve().parent
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=folder, capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    if out.returncode != 0:
        return None
    return out.stdout.strip() or None


def import_env_suite(env: Any) -> None:
    """Register the ``C2F/*`` tasks when ``env`` is one of their ids and they are not registered yet.

    ``import c2f_envs`` registers them (Gymnasium's convention); ``import sb3_c2f`` does not import the env suite,
    so the algorithms call this before ``gym.make``: ``CQN("MlpPolicy", "C2F/MW-drawer-open-v3")`` works without it.
    """
    if isinstance(env, str) and env.startswith("C2F/"):
        import gymnasium as gym

        if env not in gym.registry:
            import c2f_envs  # noqa: F401  (registers the tasks, the toy one included)
