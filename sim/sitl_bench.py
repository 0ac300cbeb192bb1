"""``tiltsitl bench sitl``: SITL throughput in lockstep and step lateness in real time.

Three measurements, in the same run so that the ratio means something on a loaded machine:

1. **Ceiling**: a bare two-process pymavlink ping-pong over UDP loopback, one HIL_SENSOR packed
   and sent, one HIL_ACTUATOR_CONTROLS parsed, packed and answered per step, no other work
   (this process pings, ``python -m sim.sitl_bench --pong PORT`` answers). Both ends on one CPU,
   as the launcher places the lockstep SITL (the ratio compares like with like); the unpinned
   figure is reported beside it.
2. **Lockstep**: the real SITL (tilt-arm, geometric law, estimator, default noise; 250 Hz
   control and sensors, 1 kHz physics) flying ``eight`` for ``seconds`` of simulated time;
   control steps per wall second of the physics' loop (start-up excluded).
3. **Real time** at ``--speed 1``: ``hover`` for ``rt_seconds``; how late each sample left
   against its wall-clock deadline (p50, p99).
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import tempfile
import time

import numpy as np
from pymavlink.dialects.v20 import common as mavlink


def _pong(port: int) -> None:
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
    on one CPU, as the launcher places the lockstep SITL (``sim.launcher``)."""
    port = free_port()
    proc = subprocess.Popen([python, "-m", "sim.sitl_bench", "--pong", str(port)], stdout=subprocess.PIPE, text=True)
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


def free_port() -> int:
    """A UDP port on 127.0.0.1 that is free now."""
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def _sitl_run(scenario: str, seconds: float, speed: float | None) -> dict:
    from sim.launcher import launch
    with tempfile.TemporaryDirectory() as tmp:
        log = os.path.join(tmp, "sim.npz")
        import contextlib
        import io
        out = io.StringIO()
        with contextlib.redirect_stdout(out):
            rc = launch("tiltarm", "geometric", scenario, hil_port=free_port(), duration=seconds, speed=speed,
                        log=log)
        if rc != 0:
            raise RuntimeError(f"the SITL run failed (exit {rc}):\n{out.getvalue()}")
        d = np.load(log)
        return {"samples": int(d["x"].shape[0]), "wall_s": float(d["run_wall_s"]),
                "lateness_s": np.asarray(d["lateness_s"]), "resends": int(d["resends"])}


def bench_sitl(seconds: float = 20.0, rt_seconds: float = 10.0, ceiling_seconds: float = 3.0) -> dict:
    control_rate, physics_rate = 250.0, 1000.0
    ceil = ceiling(ceiling_seconds, pin=True)
    ceil_unpinned = ceiling(ceiling_seconds, pin=False)
    run = _sitl_run("eight", seconds, None)
    steps = run["samples"] / run["wall_s"]
    rt = _sitl_run("hover", rt_seconds, 1.0)
    late = rt["lateness_s"] * 1e3
    return {"control_rate_hz": control_rate, "physics_rate_hz": physics_rate, "steps_per_s": steps,
            "real_time_factor": steps / control_rate, "ceiling_steps_per_s": ceil,
            "ratio_to_ceiling": steps / ceil, "ceiling_unpinned_steps_per_s": ceil_unpinned, "lateness_p50_ms": float(np.percentile(late, 50)),
            "lateness_p99_ms": float(np.percentile(late, 99)), "lockstep_sim_s": seconds,
            "lockstep_resends": run["resends"], "realtime_sim_s": rt_seconds}


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "--pong":
        _pong(int(sys.argv[2]))
    else:
        print("usage: python -m sim.sitl_bench --pong PORT (the ceiling's answering end; "
              "use `tiltsitl bench sitl`)", file=sys.stderr)
        sys.exit(2)
