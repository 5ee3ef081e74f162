"""Small helpers: atomic file writes, version stamps of saved files, free memory, finiteness checks."""

from __future__ import annotations

import errno
import io
import os
import pathlib
import stat
import tempfile
import warnings
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

#: Values of ``check_finite`` (algorithms, policies and buffers): ``"raise"`` (default) raises a
#: ``ValueError`` naming what is non-finite; ``"warn"`` warns once and lets the values through, as
#: SB3's ``VecCheckNan(raise_exception=False, warn_once=True)`` does.
CHECK_FINITE_MODES = ("raise", "warn")
#: Errors of a write that ran out of space (disk full, quota, file size limit).
_NO_SPACE = (errno.ENOSPC, errno.EDQUOT, errno.EFBIG)


def _umask() -> int:
    """The process umask, read without changing it where the platform allows."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    mask = os.umask(0o022)  # elsewhere the only way to read it is to set it (briefly)
    os.umask(mask)
    return mask


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's live process
        return True
    return True


def _remove_stale_temps(path: pathlib.Path) -> None:
    """Delete the temp files of ``path`` left by writers that died mid-write (a ``kill -9``)."""
    for tmp in path.parent.glob(f".{path.name}.*.tmp"):
        try:
            pid = int(tmp.name[len(path.name) + 2 :].split(".", 1)[0])
        except ValueError:
            continue
        if pid != os.getpid() and not _pid_alive(pid):
            tmp.unlink(missing_ok=True)


def atomic_write(path: str | pathlib.Path, suffix: str, write: Callable[[io.BufferedIOBase], None]) -> pathlib.Path:
    """Write a file through ``write(fileobj)`` into a temp file, then rename it into place.

    A crash, a ``kill -9`` or a full disk mid-write leaves the previous file intact instead of a
    truncated one. The file gets the permissions ``open(path, "w")`` would give it (those of the
    file it replaces, else ``0o666`` less the umask), not the ``0o600`` of a temp file. Temp files
    that killed writers left behind are removed on the next write of the same path.
    ``suffix`` is appended when ``path`` has none, as SB3 does for ``.zip`` and ``.pkl``.

    :return: the final path
    :raises OSError: when the write fails; for a full disk the message says that the previous file is intact
    """
    path = pathlib.Path(path)
    if path.suffix == "":
        path = path.with_suffix("." + suffix)
    path.parent.mkdir(parents=True, exist_ok=True)
    _remove_stale_temps(path)
    try:
        mode = stat.S_IMODE(path.stat().st_mode)
    except FileNotFoundError:
        mode = 0o666 & ~_umask()
    # The writer's pid in the name tells later writers whether the temp file is abandoned.
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.{os.getpid()}.", suffix=".tmp")
    try:
        os.fchmod(fd, mode)
        with os.fdopen(fd, "wb") as f:
            write(f)  # type: ignore[arg-type]
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException as exc:
        if os.path.exists(tmp):
            os.unlink(tmp)
        if isinstance(exc, OSError) and exc.errno in _NO_SPACE:
            raise OSError(
                exc.errno,
                f"Could not write {path}: {exc.strerror or exc}. Nothing was replaced (the previous file, if any, is "
                "intact); free some disk space (or raise the quota or file size limit) and save again",
            ) from exc
        raise
    _fsync_dir(path.parent)
    return path


def _fsync_dir(folder: pathlib.Path) -> None:
    """Make the rename durable (a power cut after it must not bring back the old file)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:  # pragma: no cover - platforms without directory handles
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover - some filesystems refuse fsync on directories
        pass
    finally:
        os.close(fd)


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


# --- finiteness ---------------------------------------------------------------------------------------


def first_non_finite(value: Any) -> tuple[str | None, int, int] | None:
    """Where a float array (or a dict of them) first holds NaN or inf.

    :return: ``(key, row, count)``: the dict key (``None`` for an array), the first row along the
        leading axis with a non-finite value and the number of non-finite values; ``None`` if all
        values are finite (integer and bool arrays always are)
    """
    items = value.items() if isinstance(value, Mapping) else [(None, value)]
    for key, arr in items:
        arr = np.asarray(arr)
        if arr.dtype.kind not in "fc" or np.isfinite(arr).all():
            continue
        bad = ~np.isfinite(arr)
        rows = bad.reshape(len(arr), -1).any(axis=1) if arr.ndim else bad.reshape(1)
        return key, int(np.argmax(rows)), int(bad.sum())
    return None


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
