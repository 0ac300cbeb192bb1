"""The ceiling the SITL's lockstep speed is measured against: a bare two-process pymavlink
ping-pong over UDP loopback, one HIL_SENSOR packed and sent, one HIL_ACTUATOR_CONTROLS parsed,
packed and answered per step, no other work (``tiltsitl bench sitl``, ``bench/sitl.py``).

It calls pymavlink's encoders directly on purpose (not the project's codecs in
:mod:`autopilot.mavlink.hil`): it is the bare library's speed. ``python -m
autopilot.mavlink.ceiling --pong PORT`` is the answering end.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time

from autopilot.mavlink.dialect import mavlink
from autopilot.mavlink.shell import free_udp_port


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


def ceiling(seconds: float, pin: bool = True, python: str = sys.executable) -> float:
    """Bare ping-pong exchanges per second over ``seconds`` of wall time; with ``pin`` both ends
    on one CPU, as the launcher places the lockstep SITL (``sim.cli.launcher``)."""
    port = free_udp_port()
    proc = subprocess.Popen([python, "-m", "autopilot.mavlink.ceiling", "--pong", str(port)], stdout=subprocess.PIPE,
                            text=True)
    mask = os.sched_getaffinity(0)
    if pin:
        cpu = max(mask)
        os.sched_setaffinity(proc.pid, {cpu})
        os.sched_setaffinity(0, {cpu})
    try:
        proc.stdout.readline()
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.settimeout(5.0)
        mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=200)
        rx = mavlink.MAVLink(None)
        peer = ("127.0.0.1", port)
        n = 0
        t0 = time.monotonic()
        t_end = t0 + seconds
        while True:
            msg = mav.hil_sensor_encode(n * 4000, 0.1, 0.2, -9.8, 0.01, 0.02, 0.03, 0.2, 0.0, 0.4,
                                        950.0, 0.0, 488.0, 15.0, 8191, 0)
            sock.sendto(msg.pack(mav), peer)
            data, _ = sock.recvfrom(4096)
            rx.parse_buffer(data)
            n += 1
            if n % 256 == 0 and time.monotonic() >= t_end:
                break
        rate = n / (time.monotonic() - t0)
        sock.sendto(mav.heartbeat_encode(0, 0, 0, 0, 0).pack(mav), peer)
        proc.wait(timeout=10)
        return rate
    finally:
        os.sched_setaffinity(0, mask)
        if proc.poll() is None:
            proc.kill()
            proc.wait()


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "--pong":
        pong(int(sys.argv[2]))
    else:
        print("usage: python -m autopilot.mavlink.ceiling --pong PORT (the ceiling's answering end; "
              "use `tiltsitl bench sitl`)", file=sys.stderr)
        sys.exit(2)
