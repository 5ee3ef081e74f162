"""Small helpers: atomic file writes."""

from __future__ import annotations

import io
import os
import pathlib
import tempfile
from collections.abc import Callable


def atomic_write(path: str | pathlib.Path, suffix: str, write: Callable[[io.BufferedIOBase], None]) -> pathlib.Path:
    """Write a file through ``write(fileobj)`` into a temp file, then rename it into place.

    A crash mid-write leaves the previous file intact instead of a truncated one.
    ``suffix`` is appended when ``path`` has none, as SB3 does for ``.zip`` and ``.pkl``.

    :return: the final path
    """
    path = pathlib.Path(path)
    if path.suffix == "":
        path = path.with_suffix("." + suffix)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix="." + path.name, suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)  # type: ignore[arg-type]
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path
