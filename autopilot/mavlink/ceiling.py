"""The ceilings the SITL's lockstep speed is measured against: a bare two-process ping-pong
over UDP loopback, one HIL_SENSOR packed and sent, one HIL_ACTUATOR_CONTROLS parsed, packed and
answered per step, no other work (``tiltsitl bench sitl``, ``bench/sitl.py``).

- ``codec="pymavlink"``: pymavlink's encoders and parser called directly, sockets with a
  timeout (poll, then recvfrom): the bare library's speed, the issue's reference.
- ``codec="struct"``: the project's struct codec (:mod:`autopilot.mavlink.wire`) and one
  ``recvfrom_into`` per datagram (:class:`autopilot.mavlink.shell.Receiver`, with ``spin_us``
  its receive spin): the bare loop of the SITL's own link layer, placed as the launcher places
  the SITL, what the SITL would reach if its flight stack and physics cost nothing.

``python -m autopilot.mavlink.ceiling --pong PORT [struct [SPIN_US]]`` is the answering end.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time

from autopilot.mavlink.dialect import mavlink
from autopilot.mavlink.shell import Receiver, free_udp_port
from autopilot.mavlink.wire import FrameParser, Framer, Layout

CODECS = ("pymavlink", "struct")
_SENSOR_ARGS = (0.1, 0.2, -9.8, 0.01, 0.02, 0.03, 0.2, 0.0, 0.4, 950.0, 0.0, 488.0, 15.0, 8191, 0)


def pong_struct(port: int, spin_us: float = 0.0) -> None:
    """The answering end on the struct codec: parse each HIL_SENSOR, answer its time."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", port))
    rx = Receiver(sock, spin_s=spin_us * 1e-6)
    sensor, actuators = Layout("HIL_SENSOR"), Layout("HIL_ACTUATOR_CONTROLS")
    frames = FrameParser((sensor, actuators))
    tx = Framer(1, 1)
    controls = (0.5,) * 16
    print("ready", flush=True)
    while True:
        data, addr = rx.recv(60.0)
        if data is None:
            return
        known, other, _ = frames.parse(data)
        if other:
            return                                   # the HEARTBEAT that ends the run
        for _lay, _s, _c, v in known:
            sock.sendto(tx.frame(actuators, (v[0], 1, *controls, 128)), addr)


def pong(port: int) -> None:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", port))
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    rx = mavlink.MAVLink(None)
    controls = [0.5] * 16
    print("ready", flush=True)
    while True:
        data, addr = sock.recvfrom(4096)
        msgs = rx.parse_buffer(data) or []
        for m in msgs:
            if m.get_type() == "HEARTBEAT":
                return
            sock.sendto(mav.hil_actuator_controls_encode(m.time_usec, controls, 128, 1).pack(mav), addr)


def ceiling(seconds: float, pin: bool = True, python: str = sys.executable, codec: str = "pymavlink",
            spin_us: float = 0.0) -> float:
    """Bare ping-pong exchanges per second over ``seconds`` of wall time; with ``pin`` both ends
    on one CPU; ``codec`` and ``spin_us`` (struct codec only): see the module's docstring."""
    if codec not in CODECS:
        raise ValueError(f"codec must be one of {', '.join(CODECS)}, got {codec!r}")
    if spin_us and codec != "struct":
        raise ValueError("the receive spin is the struct codec's link layer (codec='struct')")
    port = free_udp_port()
    proc = subprocess.Popen([python, "-m", "autopilot.mavlink.ceiling", "--pong", str(port), codec, repr(spin_us)],
                            stdout=subprocess.PIPE, text=True)
    mask = os.sched_getaffinity(0)
    if pin:
        cpu = max(mask)
        os.sched_setaffinity(proc.pid, {cpu})
        os.sched_setaffinity(0, {cpu})
    try:
        proc.stdout.readline()
        mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=200)
        peer = ("127.0.0.1", port)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            t0 = time.monotonic()
            if codec == "struct":
                n = _ping_struct(sock, peer, t0 + seconds, spin_us)
            else:
                n = _ping_pymavlink(sock, peer, t0 + seconds)
            rate = n / (time.monotonic() - t0)
            sock.sendto(mav.heartbeat_encode(0, 0, 0, 0, 0).pack(mav), peer)
        proc.wait(timeout=10)
        return rate
    finally:
        os.sched_setaffinity(0, mask)
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def _ping_pymavlink(sock, peer, t_end: float) -> int:
    sock.settimeout(5.0)
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=200)
    rx = mavlink.MAVLink(None)
    n = 0
    while True:
        sock.sendto(mav.hil_sensor_encode(n * 4000, *_SENSOR_ARGS).pack(mav), peer)
        data, _ = sock.recvfrom(4096)
        rx.parse_buffer(data)
        n += 1
        if n % 256 == 0 and time.monotonic() >= t_end:
            return n


def _ping_struct(sock, peer, t_end: float, spin_us: float = 0.0) -> int:
    rx = Receiver(sock, spin_s=spin_us * 1e-6)
    sensor, actuators = Layout("HIL_SENSOR"), Layout("HIL_ACTUATOR_CONTROLS")
    frames = FrameParser((sensor, actuators))
    tx = Framer(1, 200)
    n = 0
    while True:
        sock.sendto(tx.frame(sensor, (n * 4000, *_SENSOR_ARGS)), peer)
        data, _ = rx.recv(5.0)
        if data is None:
            raise TimeoutError("the ceiling's answering end fell silent")
        frames.parse(data)
        n += 1
        if n % 256 == 0 and time.monotonic() >= t_end:
            return n


if __name__ == "__main__":
    if len(sys.argv) in (3, 4, 5) and sys.argv[1] == "--pong":
        if sys.argv[3:4] == ["struct"]:
            pong_struct(int(sys.argv[2]), float(sys.argv[4]) if len(sys.argv) == 5 else 0.0)
        else:
            pong(int(sys.argv[2]))
    else:
        print("usage: python -m autopilot.mavlink.ceiling --pong PORT [struct [SPIN_US]] (the ceiling's answering end; "
              "use `tiltsitl bench sitl`)", file=sys.stderr)
        sys.exit(2)
