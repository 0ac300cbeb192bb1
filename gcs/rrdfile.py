"""A Rerun recording written to a file the way every log here is: never over the user's file
before the new one exists.

``saved(rec, path)`` points the recording stream ``rec`` at ``.NAME.part`` beside ``path``;
when the block ends (normally, on Ctrl-C, on SIGTERM turned into an exception by the command
line, on an error) the stream is flushed and closed and the part file renamed onto ``path``:
the old recording stays whole until the new one replaces it, and an interrupted flight leaves
what was recorded. A process killed outright (SIGKILL) leaves the old file and the ``.part``.
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

from params.cli import stop_signals_held


def part_path(path: str | Path) -> Path:
    """Where the recording of ``path`` is written until it is closed."""
    p = Path(path)
    return p.with_name(f".{p.name}.part")


@contextlib.contextmanager
def saved(rec, path: str | Path):
    """Record ``rec`` (a ``rerun.RecordingStream``) into ``path`` (see the module docstring)."""
    part = part_path(path)
    try:
        rec.save(str(part))                   # inside: a Ctrl-C just after the file exists still renames it
        yield rec
    finally:
        with stop_signals_held():             # a second stop (the launcher's SIGTERM) waits for the rename
            try:
                rec.flush()
            finally:
                rec.disconnect()
                if part.exists():
                    os.replace(part, path)
