"""Helpers of the end-to-end tests: free loopback ports and the processes a test started.

(pytest puts this directory on sys.path, so the test modules import it as ``sitl_helpers``.)
"""

import contextlib
import itertools
import os
import socket

#: the test ports: below Linux's ephemeral range (32768-60999), so no socket bound to port 0
#: (a client's, a flight stack's local port) can take one between its choice and its use, and
#: one block of 1000 per pytest-xdist worker, so two workers never choose the same one
PORT_BASE, PORT_BLOCK = 20_000, 1_000


def _worker_index() -> int:
    name = os.environ.get("PYTEST_XDIST_WORKER", "gw0")        # "gw3"; absent without xdist
    return int(name[2:]) if name.startswith("gw") and name[2:].isdigit() else 0


_candidates = itertools.cycle(range(PORT_BASE + PORT_BLOCK * (_worker_index() % 12),
                                    PORT_BASE + PORT_BLOCK * (_worker_index() % 12 + 1)))


def free_port() -> int:
    """A UDP and TCP port on 127.0.0.1 that is free now and that no other test of the session
    (in this worker or another) is handed: the next of this worker's block that binds."""
    for _ in range(PORT_BLOCK):
        port = next(_candidates)
        try:
            for kind in (socket.SOCK_DGRAM, socket.SOCK_STREAM):
                with socket.socket(socket.AF_INET, kind) as s:
                    s.bind(("127.0.0.1", port))
        except OSError:
            continue
        return port
    raise RuntimeError(f"no free port in this worker's block of {PORT_BLOCK} from {PORT_BASE}")


def processes() -> list[tuple[int, int, str]]:
    """(pid, parent pid, command line) of every process, read from /proc (no `ps`: its output
    width depends on the environment)."""
    out = []
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/cmdline", "rb") as fh:
                cmd = fh.read().replace(b"\0", b" ").decode(errors="replace").strip()
            with open(f"/proc/{d}/stat") as fh:
                ppid = int(fh.read().rsplit(")", 1)[1].split()[1])
        except (OSError, ValueError, IndexError):
            continue
        out.append((int(d), ppid, cmd))
    return out


def children_of_this_process() -> list[str]:
    me = os.getpid()
    return [cmd for pid, ppid, cmd in processes() if ppid == me and ("-m sim" in cmd or "-m autopilot" in cmd)]


def descendants_of_this_process() -> list[str]:
    """The SITL processes below this one at any depth (`--count` starts launchers that start
    the physics and the flight stacks)."""
    procs = processes()
    below, frontier = set(), {os.getpid()}
    while frontier:
        frontier = {pid for pid, ppid, _ in procs if ppid in frontier} - below
        below |= frontier
    return [cmd for pid, _, cmd in procs if pid in below and ("-m sim" in cmd or "-m autopilot" in cmd)]


@contextlib.contextmanager
def mavsdk_plugins(system, *plugins):
    """MAVSDK-Python 4 plugins of ``system``, destroyed with it on the event loop's thread
    when the block ends.

    Left to the garbage collector, a plugin's last reference can die in the thread pool that
    ran its last call: its ``__del__`` destroys it there, and the System it holds after it,
    while ``Mavsdk.__aexit__`` destroys the instance on the loop's thread; the native library
    then aborts the whole process (``Fatal Python error: Aborted`` in ``mavsdk_destroy``
    beside ``telemetry.__del__``). Destroyed here first, in order, the late
    ``__del__`` calls find nothing to do."""
    try:
        yield plugins
    finally:
        for plugin in plugins:
            plugin.destroy()
        # the asyncio System wraps the native one and has no destroy() of its own
        getattr(system, "_system", system).destroy()


def start_sitl(*args, env=None):
    """``tiltsitl run ARGS`` in its own session (so that a stuck one is killed whole), its output
    piped."""
    import subprocess
    import sys

    return subprocess.Popen([sys.executable, "-m", "sim.cli", "run", *map(str, args)], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, env=dict(env or os.environ, PYTHONUNBUFFERED="1"),
                            start_new_session=True)


def stop_sitl(proc, timeout: float = 60) -> str:
    """Ctrl-C (SIGINT) a SITL started by :func:`start_sitl`, its session killed if it does not
    end within ``timeout`` s; returns its output."""
    import signal
    import subprocess

    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    try:
        out, _ = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        out, _ = proc.communicate()
    return out or ""
