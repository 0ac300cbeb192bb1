"""The project's errors: the kind of failure is a type, not a message (depends on nothing else
of the project, so every package may raise and catch them).

::

    TiltsitlError                      every error of the project
    ├── BadInput (also a ValueError)   the user's (or a peer's) input is wrong: a command exits 2, one line
    │   └── UnknownParameter           a name that is no parameter
    ├── Unsupported                    understood, but not done or not simulated (MAV_RESULT_UNSUPPORTED)
    ├── Denied                         refused in the present state (MAV_RESULT_DENIED)
    └── InternalError                  a broken invariant: a bug (a command exits 70)

Each module's own error subclasses one of them (``params.airframe.AirframeError``,
``autopilot.control.LawError``, ``sim.trim.TrimError``, ... are ``BadInput``); a caller catches
the kind it means, never a message text. ``BadInput`` is a ``ValueError`` so that callers of
before keep working, but the reverse does not hold: a plain ``ValueError`` (numpy's, a check of
a function's arguments) is a bug, not the user's mistake.

The command lines (``tiltsitl``, ``tiltgcs``, ``python -m sim``, ``python -m autopilot``) end a
command that raised with :func:`command_failed`: ``BadInput``, ``Unsupported`` and ``Denied``
are one line ``PROG: error: MESSAGE`` and exit 2; an ``OSError`` (a file or a port of the
machine) one line and exit 1; anything else is a bug: ``PROG: internal error: TYPE: MESSAGE``,
the traceback saved to a file in the temporary directory (:func:`save_traceback`, the path
printed) and exit 70 (sysexits' EX_SOFTWARE). Exit 1 otherwise keeps meaning "the flight did
not hold", 130 / 143 an interrupted / terminated command.

A command whose reader went away (``tiltgcs param list | head``) stops writing, quietly, and exits
141 (:data:`EX_PIPE`, 128 + SIGPIPE: what a shell reports of a C tool that SIGPIPE ended, as
``seq 100000 | head -1`` under ``set -o pipefail``): :func:`run_command` wraps each command line's
``main`` and :func:`command_failed` tells that ``BrokenPipeError`` from a link's (the pattern of
the note on SIGPIPE in Python's ``signal`` documentation).
"""

from __future__ import annotations

import itertools
import os
import select
import sys
import tempfile
import traceback
from collections.abc import Callable
from pathlib import Path

#: the exit code of a command given bad input (argparse's usage error too)
EX_USAGE = 2
#: the exit code of an internal error, a bug (sysexits.h's EX_SOFTWARE)
EX_SOFTWARE = 70
#: the exit code of a command whose output's reader went away (``| head``): 128 + SIGPIPE, as a shell
#: reports a program that SIGPIPE ended
EX_PIPE = 141


class TiltsitlError(Exception):
    """Every error of the project (its subclasses tell the kinds apart)."""


class BadInput(TiltsitlError, ValueError):
    """The user's (or a peer's) input is wrong: a value, a name, a file. A command line reports
    it on one line and exits 2."""


class UnknownParameter(BadInput):
    """A name that is not a parameter (of the flight stack, of the law flown)."""


class Unsupported(TiltsitlError):
    """A request understood but not done, or not simulated (MAVLink's MAV_RESULT_UNSUPPORTED)."""


class Denied(TiltsitlError):
    """A request refused in the present state, that another state would accept (MAV_RESULT_DENIED)."""


class InternalError(TiltsitlError):
    """A broken invariant: a bug of the program, never the user's (a command line exits 70)."""


#: the user's errors, as a command line reports them (one line, exit 2)
USER_ERRORS = (BadInput, Unsupported, Denied)

_crash_numbers = itertools.count(1)


def save_traceback(prog: str, exc: BaseException, directory: str | os.PathLike | None = None) -> Path:
    """Write the command line and ``exc``'s traceback to a new file
    ``PROG-crash-<pid>-<n>.txt`` in ``directory`` (default: the temporary directory),
    atomically (``params.files.atomic_write``); its path."""
    from params.files import atomic_write

    folder = Path(tempfile.gettempdir() if directory is None else directory)
    stem = "".join(c if c.isalnum() or c in "-_" else "-" for c in (prog.split() or ["tiltsitl"])[-1])
    while True:                 # a number not taken yet (a pid reused since an earlier crash)
        path = folder / f"{stem}-crash-{os.getpid()}-{next(_crash_numbers)}.txt"
        if not path.exists():
            break
    text = (f"{prog}: internal error\ncommand: {' '.join(sys.argv)}\ntiltsitl: {_version()}\n"
            f"python: {sys.version.split()[0]}\n\n"
            + "".join(traceback.format_exception(type(exc), exc, exc.__traceback__)))
    atomic_write(path, lambda fh: fh.write(text))
    return path


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("tiltsitl")
    except PackageNotFoundError:
        return "not installed"


def _reader_gone(stream) -> bool:
    """Whether ``stream``'s file is a pipe (or socket) with no reader left: poll says POLLERR
    (POLLHUP for a socket). False for a stream without a file descriptor (a test's capture)."""
    try:
        poller = select.poll()
        poller.register(stream.fileno(), select.POLLOUT)
        return any(events & (select.POLLERR | select.POLLHUP) for _, events in poller.poll(0))
    except (AttributeError, OSError, ValueError):
        return False


def output_closed(exc: BaseException) -> bool:
    """Whether ``exc`` is the reader of the command's output gone (``| head`` has read its
    lines): a ``BrokenPipeError`` while stdout has no reader left, not one of a link's socket
    (that stays the machine's error, exit 1)."""
    return isinstance(exc, BrokenPipeError) and _reader_gone(sys.__stdout__)


def quiet_exit() -> int:
    """Point stdout (and stderr when its reader is gone too: ``2>&1 | head``) at os.devnull, so
    that nothing written after, the interpreter's final flush included, can fail; :data:`EX_PIPE`."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        for stream in (sys.__stdout__, sys.__stderr__):
            if stream is not None and (stream is sys.__stdout__ or _reader_gone(stream)):
                try:
                    os.dup2(devnull, stream.fileno())
                except (OSError, ValueError):        # no file descriptor: nothing to point elsewhere
                    pass
    finally:
        os.close(devnull)
    return EX_PIPE


def run_command(body: Callable[[], int]) -> int:
    """``body()``'s exit code once stdout is written out; when stdout's reader has gone, stop
    quietly with :data:`EX_PIPE` (:func:`quiet_exit`). A ``SystemExit`` (``--help``) passes on
    after the flush (argparse drops a failed write of its help: the reader gone is asked of poll)."""
    try:
        try:
            code = body()
        except SystemExit:
            sys.stdout.flush()
            if _reader_gone(sys.__stdout__):
                return quiet_exit()
            raise
        sys.stdout.flush()
        return code
    except BrokenPipeError:
        return quiet_exit()


def command_failed(prog: str, exc: Exception, stream=None) -> int:
    """Report on ``stream`` (default stderr) why a command stopped with ``exc`` and return its
    exit code: the user's error (:data:`USER_ERRORS`) one line ``PROG: error: MESSAGE``, 2; an
    ``OSError`` one line naming the file, 1; stdout's reader gone (:func:`output_closed`) nothing,
    :data:`EX_PIPE`; anything else a bug: ``PROG: internal error: TYPE: MESSAGE`` and the file its
    traceback was saved to (:func:`save_traceback`), 70."""
    if output_closed(exc):
        return quiet_exit()
    out = sys.stderr if stream is None else stream
    if isinstance(exc, USER_ERRORS):
        print(f"{prog}: error: {exc}", file=out, flush=True)
        return EX_USAGE
    if isinstance(exc, OSError):
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"{prog}: error: {where}{exc.strerror or exc}", file=out, flush=True)
        return 1
    message = " ".join(str(exc).split())
    print(f"{prog}: internal error: {type(exc).__name__}{': ' + message if message else ''}", file=out, flush=True)
    try:
        path = save_traceback(prog, exc)
    except OSError as save_exc:                  # no temporary directory: the traceback here, then
        print(f"{prog}: this is a bug (the traceback could not be saved: {save_exc}); please report it:",
              file=out, flush=True)
        traceback.print_exception(type(exc), exc, exc.__traceback__, file=out)
        return EX_SOFTWARE
    print(f"{prog}: this is a bug; the traceback is saved in {path}: please report it with that file",
          file=out, flush=True)
    return EX_SOFTWARE
