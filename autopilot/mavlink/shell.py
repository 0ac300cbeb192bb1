"""What the two process shells (``python -m sim``, ``python -m autopilot``) share: stopping
that never raises, atomic log files, the launcher's readiness tokens, UDP sockets.

Stopping is a first-class path (docs/architecture.md §7): SIGINT and SIGTERM only set a flag
(:class:`StopSignal`); each process loop checks it between steps, ends its step, writes its log
atomically (:func:`atomic_savez`: a temporary file in the same directory, then ``os.replace``)
and exits. Nothing is raised from a signal handler, so no exception can land inside
``np.savez``, a socket call or a compiled (numba) kernel.

Readiness: a process tells the launcher where it stands with a fixed token line on stdout
(:func:`announce`; the launcher hides these lines and never matches prose).
"""

from __future__ import annotations

import errno
import signal
import socket
import struct
import time

import numpy as np

from params.errors import BadInput
from params.files import atomic_write

#: stdout token lines (``@tiltsitl <word> <details>``) the launcher waits for
TOKEN_PREFIX = "@tiltsitl "
READY = "ready"        #: the process is bound and waits for its peer
LINKED = "linked"      #: the HIL link is up (the physics heard the flight stack)


def announce(word: str, detail: str = "") -> None:
    """Print a readiness token line (flushed at once)."""
    print(f"{TOKEN_PREFIX}{word}{' ' + detail if detail else ''}", flush=True)


def parse_token(line: str) -> tuple[str, str] | None:
    """(word, detail) of a token line, None for any other line."""
    if not line.startswith(TOKEN_PREFIX):
        return None
    word, _, detail = line[len(TOKEN_PREFIX):].strip().partition(" ")
    return word, detail


def _set_disposition(signum: int, handler) -> None:
    """``signal.signal(signum, handler)``, taking the OSError a pending signal whose handler has
    just been set to SIG_IGN raises (one per pending signal, so a few tries)."""
    for _ in range(len(signal.Signals)):
        try:
            signal.signal(signum, handler)
            return
        except OSError:
            continue
    signal.signal(signum, handler)


class StopSignal:
    """SIGINT / SIGTERM set :attr:`signum`; the process loop polls :meth:`is_set`.

    A handler that only records the signal is safe anywhere (PEP 475 retries the interrupted
    system call; the loops poll with timeouts of at most a few hundred ms)."""

    def __init__(self, signals=(signal.SIGINT, signal.SIGTERM)):
        self.signum: int | None = None
        self._old = {s: signal.signal(s, self._handler) for s in signals}

    def _handler(self, signum, frame) -> None:
        self.signum = signum

    def is_set(self) -> bool:
        return self.signum is not None

    def restore(self) -> None:
        for s, h in self._old.items():
            signal.signal(s, h)

    def ignore_further(self) -> None:
        """From now on ignore these signals: the process is ending (its log being written, the
        interpreter finalizing, which would put back the default action and let a late SIGTERM
        kill it with exit -15)."""
        for s in self._old:
            _set_disposition(s, signal.SIG_IGN)
        # a signal that landed while a disposition changed (after Python's check of pending signals,
        # before the change: a Ctrl-C to the group beside the launcher's SIGTERM) would surface at
        # the next check as OSError "Signal N ignored due to race condition", inside the log's
        # write: ``signal.signal`` checks first, so one more call takes it here
        _set_disposition(signal.SIGINT, signal.SIG_IGN)

    @property
    def exit_code(self) -> int:
        """0 when nothing stopped us or the launcher did (SIGTERM), 130 after a Ctrl-C."""
        return 130 if self.signum == signal.SIGINT else 0


def atomic_savez(path: str, **arrays) -> str:
    """``np.savez`` to ``path`` atomically: the whole file appears at once or not at all (a
    temporary file in the same directory, fsynced, then renamed: ``params.files.atomic_write``).
    ``.npz`` is appended when missing, as ``np.savez`` does. Uncompressed: a long flight's log is
    written in well under a second at shutdown. Returns the path written."""
    if not path.endswith(".npz"):
        path += ".npz"
    atomic_write(path, lambda fh: np.savez(fh, **arrays), binary=True)
    return path


def udp_socket(host: str, port: int, what: str) -> socket.socket:
    """A UDP socket bound to ``host:port`` (port 0: any free port); BadInput naming ``what``
    (the endpoint or port as the user wrote it) when it cannot be bound."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.bind((host, port))
    except OSError as exc:
        sock.close()
        raise BadInput(f"cannot bind {what}: {exc.strerror}"
                         + (" (port in use?)" if exc.errno == 98 else "")) from None
    return sock


class Receiver:
    """A UDP socket's receive side at one system call per datagram.

    A Python socket with a timeout polls before every receive (``poll`` then ``recvfrom``);
    this one keeps the socket blocking and gives the kernel the timeout instead
    (``SO_RCVTIMEO``, set again only when it changes: never in lockstep), receiving into one
    preallocated buffer. :meth:`recv` returns ``(None, None)`` when the timeout passes.

    ``spin_s`` > 0 (the lockstep SITL on two or more CPUs, ``sim.cli.launcher``): first poll the
    socket without blocking for up to ``spin_s`` seconds, then block. Each process then waits
    for its peer's answer on its own CPU awake: on a virtual machine a blocked process's vCPU
    halts, and waking it (an inter-processor interrupt, cold caches) cost more than the step's
    work here (``BENCHMARKS.md``). The spin turns itself off when it stops paying: when fewer
    than :data:`SPIN_MIN_HITS` of :data:`SPIN_WINDOW` receives were caught spinning (the peer
    is slow, or shares the CPU), the next :data:`SPIN_REST` receives block at once."""

    __slots__ = ("sock", "buf", "timeout", "spin_s", "tries", "hits", "rest", "spun", "caught", "rests")

    def __init__(self, sock: socket.socket, size: int = 4096, spin_s: float = 0.0):
        if not (0.0 <= spin_s <= 0.1):
            raise ValueError(f"the receive spin must be in [0, 100] ms, got {spin_s * 1e3:g} ms")
        sock.settimeout(None)
        self.sock = sock
        self.buf = bytearray(size)
        self.timeout = -1.0
        self.spin_s = spin_s
        self.tries = self.hits = self.rest = 0
        self.spun = self.caught = self.rests = 0     #: totals: spins, datagrams caught spinning, rests

    def recv(self, timeout: float):
        """``(data, address)`` of the next datagram within ``timeout`` seconds (at least 1 us;
        datagrams longer than the buffer are cut, as ``recvfrom(size)`` cuts them)."""
        if self.spin_s:
            if self.rest:
                self.rest -= 1
            else:
                window = min(self.spin_s, timeout)
                got = self._spin(window)
                if got is not None:
                    return got
                timeout -= window                # the whole wait stays ``timeout``
                if timeout <= 0.0:
                    return None, None
        if timeout != self.timeout:
            self.timeout = timeout
            us = max(1, int(timeout * 1e6))
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVTIMEO, struct.pack("ll", us // 1_000_000,
                                                                                     us % 1_000_000))
        try:
            n, addr = self.sock.recvfrom_into(self.buf)
        except BlockingIOError:
            return None, None
        return bytes(self.buf[:n]), addr

    def _spin(self, window: float):
        sock, buf = self.sock, self.buf
        t_end = time.perf_counter() + window
        self.tries += 1
        while True:
            try:
                n, addr = sock.recvfrom_into(buf, 0, socket.MSG_DONTWAIT)
            except BlockingIOError:
                if time.perf_counter() < t_end:
                    continue
                got = None
            else:
                self.hits += 1
                got = bytes(buf[:n]), addr
            if self.tries >= SPIN_WINDOW:
                self.spun += self.tries
                self.caught += self.hits
                if self.hits < SPIN_MIN_HITS:
                    self.rest = SPIN_REST
                    self.rests += 1
                self.tries = self.hits = 0
            return got

    def spin_summary(self) -> str:
        """How the spin did (for the processes' exit lines), or '' without one."""
        if not self.spin_s:
            return ""
        spun, caught = self.spun + self.tries, self.caught + self.hits
        return f"spin {caught} of {spun} caught" + (f", rested {self.rests}x" if self.rests else "")


#: the receive spin's accounting (:class:`Receiver`): of every SPIN_WINDOW spins, at least
#: SPIN_MIN_HITS must catch the datagram, or the next SPIN_REST receives do not spin
SPIN_WINDOW = 256
SPIN_MIN_HITS = 192
SPIN_REST = 8192


class StageClock:
    """The CPU time of a process's loop split by stage (``tiltsitl bench sitl --profile``).

    :meth:`mark` charges the thread's CPU time since the previous mark (user and system: the
    kernel's side of a ``sendto`` or ``recvfrom_into`` included, the time blocked in it not) to
    a stage. The loop marks after each piece of work; what a process does between its named
    stages goes to the stage it marks next. A mark costs one ``clock_gettime`` call, so profiled
    runs are that much slower; the flight core is handed one only when profiling
    (``FlightCore.clock``) and never reads it."""

    __slots__ = ("ns", "last", "steps")

    def __init__(self, stages):
        self.ns = dict.fromkeys(stages, 0)
        self.reset()

    def reset(self) -> None:
        """Start the accounts again from now (at link-up: start-up is not a step)."""
        for k in self.ns:
            self.ns[k] = 0
        self.last = time.thread_time_ns()
        self.steps = 0

    def mark(self, stage: str) -> None:
        now = time.thread_time_ns()
        self.ns[stage] += now - self.last
        self.last = now

    def split_us(self) -> dict:
        """Microseconds of CPU per step by stage, and their total."""
        n = max(self.steps, 1)
        out = {k: v / n / 1000.0 for k, v in self.ns.items()}
        out["total"] = sum(self.ns.values()) / n / 1000.0
        return out


class LawBudget:
    """Times the flight core's law call (between the ``modes`` and ``controller`` marks of
    ``FlightCore``) against its budget, on the wall clock (a slow law stalls the loop in wall
    time); counts the calls over it and keeps the longest. Passes every mark on to ``inner`` (a
    :class:`StageClock` when profiling). The flight core never reads it: the shell reports it."""

    __slots__ = ("budget_ns", "inner", "over", "calls", "worst_ns", "_t0")

    def __init__(self, budget_s: float, inner: StageClock | None = None):
        self.budget_ns = int(budget_s * 1e9)
        self.inner = inner
        self.over = 0
        self.calls = 0
        self.worst_ns = 0
        self._t0 = 0

    def mark(self, stage: str) -> None:
        if stage == "modes":
            self._t0 = time.perf_counter_ns()
        elif stage == "controller":
            dt = time.perf_counter_ns() - self._t0
            self.calls += 1
            if dt > self.budget_ns:
                self.over += 1
            if dt > self.worst_ns:
                self.worst_ns = dt
        if self.inner is not None:
            self.inner.mark(stage)

    def summary(self) -> str:
        """"" when every call was within the budget, else the exit line's words."""
        if not self.over:
            return ""
        return (f"the law took more than its {self.budget_ns / 1000:.0f} us budget on {self.over} of {self.calls} "
                f"control ticks (longest {self.worst_ns / 1000:.0f} us)")


class PeerProbe:
    """Tells whether the process behind a UDP peer address is still there.

    An empty datagram from a socket *connected* to the peer: when nothing is bound there any
    more (the process died), the kernel answers with ICMP port-unreachable and the socket's
    ``SO_ERROR`` becomes ECONNREFUSED (measured on loopback: at once). The empty datagram parses
    to no message at the peer (it is not counted as junk). Used only when a reply is overdue."""

    def __init__(self, peer: tuple[str, int]):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.connect(peer)

    def gone(self) -> bool:
        try:
            self.sock.send(b"")
        except ConnectionRefusedError:
            return True
        except OSError:
            return False
        return self.sock.getsockopt(socket.SOL_SOCKET, socket.SO_ERROR) == errno.ECONNREFUSED

    def close(self) -> None:
        self.sock.close()


def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 that was free a moment ago (for tests, benchmarks and the demo)."""
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port
