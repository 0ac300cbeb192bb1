"""Files written atomically: the whole file appears at once or not at all (depends on nothing
else of the project; the parameter files and the process shells' logs use it)."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Callable, IO


def atomic_write(path: str | Path, write: Callable[[IO], None], binary: bool = False) -> None:
    """Call ``write(fh)`` on a temporary file in ``path``'s directory, fsync it, then rename it
    onto ``path``: a crash or an exception leaves the old file (or none), never half of a new one,
    and no temporary file behind."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)                          # opened again by its name: ``fh.name`` is the temporary file's
    try:
        with open(tmp, "wb" if binary else "w", **({} if binary else {"encoding": "utf-8"})) as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
