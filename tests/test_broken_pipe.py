"""Both command lines into a reader that went away (``tiltgcs param list | head``): the command
stops quietly, exit 141 (128 + SIGPIPE, as a C tool that SIGPIPE ends), nothing on stderr: no
traceback, no "Exception ignored", no "Broken pipe" error (``params.errors.run_command``).

The reader here is a pipe whose read end is closed before the command writes: what ``head`` is
once it has its lines, without the race of when it closes. Both of Python's output modes: block
buffered (a user's shell; the interpreter's final flush is the write that fails) and unbuffered
(``PYTHONUNBUFFERED``: the first ``print`` fails)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from params.errors import EX_PIPE, command_failed

BIN = Path(sys.executable).parent


def _into_closed_pipe(argv: list[str], buffered: bool, stderr_too: bool = False) -> tuple[int, str]:
    """Run ``argv`` (a console script of the venv and its arguments) with stdout a pipe that has
    no reader; its exit code and stderr."""
    env = dict(os.environ)
    env.pop("PYTHONUNBUFFERED", None)
    if not buffered:
        env["PYTHONUNBUFFERED"] = "1"
    read_end, write_end = os.pipe()
    os.close(read_end)
    try:
        done = subprocess.run([str(BIN / argv[0]), *argv[1:]], stdout=write_end,
                              stderr=write_end if stderr_too else subprocess.PIPE, env=env, timeout=120)
    finally:
        os.close(write_end)
    return done.returncode, (done.stderr or b"").decode()


@pytest.mark.parametrize("buffered", [True, False], ids=["buffered", "unbuffered"])
@pytest.mark.parametrize("argv", [["tiltsitl", "airframe", "show", "tiltarm"], ["tiltsitl", "airframe", "list"],
                                  ["tiltsitl", "airframe", "show", "tandem", "--json"],
                                  ["tiltsitl", "controller", "list"], ["tiltsitl", "--help"],
                                  ["tiltgcs", "--help"], ["tiltgcs", "replay", "--help"]],
                         ids=lambda a: " ".join(a) if isinstance(a, list) else a)
def test_an_offline_command_into_a_closed_pipe_exits_141_quietly(argv, buffered):
    rc, err = _into_closed_pipe(argv, buffered)
    assert (rc, err) == (EX_PIPE, ""), err


def test_an_error_line_into_a_closed_pipe_exits_141_quietly(tmp_path):
    """``2>&1 | head``: the error line itself has nowhere to go."""
    assert _into_closed_pipe(["tiltgcs", "replay", str(tmp_path / "none.npz")], True, stderr_too=True) == (EX_PIPE, "")


def test_a_broken_pipe_of_a_link_stays_an_error():
    """A ``BrokenPipeError`` while stdout still has its reader is the machine's (a TCP link to the
    vehicle that broke): one line, exit 1, as before."""
    import io

    err = io.StringIO()
    assert command_failed("tiltgcs", BrokenPipeError(32, "Broken pipe"), err) == 1
    assert err.getvalue() == "tiltgcs: error: Broken pipe\n"


@pytest.mark.e2e
@pytest.mark.realtime
@pytest.mark.parametrize("buffered", [True, False], ids=["buffered", "unbuffered"])
def test_tiltgcs_param_list_into_a_closed_pipe_exits_141_quietly(buffered):
    """Against the in-test fake vehicle of the PARAM protocol (``tests/test_gcs_client.py``):
    into a pipe with a reader the 4 parameters, exit 0; into one without, exit 141 and nothing
    on stderr (before: "Exception ignored ... BrokenPipeError", exit 120, or "cannot use
    udpin:...: Broken pipe", exit 1)."""
    from sitl_helpers import free_port
    from test_gcs_client import FakeVehicle

    port = free_port()
    fake = FakeVehicle(port)
    fake.start()
    try:
        argv = ["tiltgcs", "--url", f"udpin:127.0.0.1:{port}", "param", "list"]
        read = subprocess.run([str(BIN / argv[0]), *argv[1:]], capture_output=True, text=True, timeout=60)
        assert read.returncode == 0, read.stderr
        assert read.stdout.split("\n")[:4] == ["MPC_XY_VEL_MAX 12", "COM_DISARM_PRFLT 10", "NAV_DLL_ACT 3",
                                               "MPC_Z_VEL_MAX_UP 3"]
        rc, err = _into_closed_pipe(argv, buffered)
        assert (rc, err) == (EX_PIPE, ""), err
    finally:
        fake.stop()
    assert fake.errors == []
