"""The project's episode file format (one compressed ``.npz`` per dataset) and atomic file writes.

:func:`save_episodes` writes through :func:`atomic_write` (a temp file, then a rename), so a crash mid-write
leaves the previous file; :func:`load_episodes` reads the file back. The format is versioned
(``format_version`` in the file).
"""

from __future__ import annotations

import errno
import io
import os
import pathlib
import stat
import tempfile
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, cast

import numpy as np

from c2f_episodes.episode import Episode, validate_episode

#: Version of the episode file format.
FORMAT_VERSION = 1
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


def save_episodes(path: str | os.PathLike, episodes: Sequence[Episode]) -> Path:
    """Write episodes to one compressed ``.npz`` file, atomically (a temp file then rename).

    :return: the path written (``.npz`` appended if missing)
    """
    path = Path(path)
    if path.suffix != ".npz":
        path = path.with_suffix(path.suffix + ".npz")
    arrays: dict[str, np.ndarray] = {"format_version": np.array(FORMAT_VERSION), "n_episodes": np.array(len(episodes))}
    for i, ep in enumerate(episodes):
        validate_episode(ep, i)
        for key, value in ep.items():
            if key == "seed":
                arrays[f"ep{i}/seed"] = np.array(-1 if value is None else value, dtype=np.int64)
            elif isinstance(value, Mapping):
                for sub, arr in value.items():
                    arrays[f"ep{i}/{key}/{sub}"] = np.asarray(arr)
            else:
                arrays[f"ep{i}/{key}"] = np.asarray(value)
    atomic_write(path, "npz", lambda f: np.savez_compressed(f, **arrays))
    return path


def load_episodes(path: str | os.PathLike) -> list[Episode]:
    """Read a file written by :func:`save_episodes`."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"No demonstration file at {path}")
    with np.load(path, allow_pickle=False) as data:
        if "n_episodes" not in data:
            raise ValueError(
                f"{path} is not a demonstration file written by c2f_episodes.save_episodes (sb3_c2f.save_episodes)"
            )
        episodes: list[dict[str, Any]] = [{} for _ in range(int(data["n_episodes"]))]
        for name in data.files:
            if not name.startswith("ep"):
                continue
            head, *rest = name.split("/")
            ep = episodes[int(head[2:])]
            if rest == ["seed"]:
                seed = int(data[name])
                ep["seed"] = None if seed < 0 else seed
            elif len(rest) == 1:
                ep[rest[0]] = data[name]
            else:
                ep.setdefault(rest[0], {})[rest[1]] = data[name]
    return cast(list[Episode], episodes)
