"""Stopping is a first-class path: Ctrl-C on the launcher's process group, SIGTERM to the
launcher and the death of a child all end with both logs complete and loadable, no traceback,
and every child reaped within 2 s. The tests wait on the vehicle's telemetry
(simulation time), never on wall-clock sleeps."""

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from sitl_helpers import free_port, processes

pytestmark = [pytest.mark.e2e]


def _ours(port: int) -> list[tuple[int, str]]:
    token = f"127.0.0.1:{port}"
    return [(pid, cmd) for pid, _, cmd in processes()
            if token in cmd and ("-m sim " in cmd or "-m autopilot" in cmd)]


def _start(tmp_path, scenario="eight"):
    hil, gcs = free_port(), free_port()
    logs = tmp_path / "truth.npz", tmp_path / "ap.npz"
    listener = mavlink.MAVLink(None)
    import socket
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", gcs))
    sock.settimeout(120.0)                         # a guard: the test waits on telemetry, not on time
    proc = subprocess.Popen([sys.executable, "-m", "sim.cli", "run", "--scenario", scenario, "--lockstep",
                             "--hil-port", str(hil), "--gcs", f"udpout:127.0.0.1:{gcs}", "--duration", "900",
                             "--log", str(logs[0]), "--autopilot-log", str(logs[1])],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)
    return proc, hil, sock, listener, logs


def _wait_sim_time(sock, listener, t_s: float) -> float:
    """Block until the vehicle's telemetry says its simulation time has reached ``t_s``."""
    while True:
        data, _ = sock.recvfrom(4096)
        for m in listener.parse_buffer(data) or []:
            if m.get_type() == "LOCAL_POSITION_NED" and m.time_boot_ms * 1e-3 >= t_s:
                return m.time_boot_ms * 1e-3


def _finish(proc, hil, sock):
    try:
        out = proc.communicate(timeout=60)[0]
    finally:
        sock.close()
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    t_end = time.monotonic() + 2.0                 # every child reaped within 2 s of the launcher
    while _ours(hil) and time.monotonic() < t_end:
        time.sleep(0.05)
    assert _ours(hil) == [], out
    return out


def _check_logs(logs, t_stop: float, out: str):
    truth, ap = (np.load(p) for p in logs)
    assert truth["x"].shape == (len(truth["t"]), truth["x"].shape[1]) and len(truth["t"]) > 0, out
    assert truth["t"][-1] >= t_stop - 0.05, out                      # complete to where it stopped
    np.testing.assert_allclose(np.diff(truth["t"]), 0.004, atol=1e-9)
    assert np.all(np.isfinite(truth["x"]))
    n = len(ap["t"])
    assert n > 0 and ap["t"][-1] >= t_stop - 0.05, out
    for key in ("position", "quaternion", "setpoint_position", "throttle_pct", "armed"):
        assert len(ap[key]) == n, key
    assert "Traceback" not in out, out
    assert "error" not in out, out                     # a stop is not a failure of either process


@pytest.mark.parametrize("seed", [1, 2])
def test_ctrl_c_on_the_process_group_writes_both_logs(tmp_path, seed):
    rng = np.random.default_rng(seed)
    proc, hil, sock, listener, logs = _start(tmp_path)
    try:
        t_stop = _wait_sim_time(sock, listener, float(rng.uniform(0.5, 5.0)))
        os.killpg(proc.pid, signal.SIGINT)             # what a terminal's Ctrl-C does
    finally:
        out = _finish(proc, hil, sock)
    assert proc.returncode == 130, out                # a shell's code for an interrupted command
    assert "stopped after" in out, out
    _check_logs(logs, t_stop, out)


@pytest.mark.realtime
def test_ctrl_c_on_the_demo_exits_130_with_one_line_and_a_readable_partial_recording(tmp_path):
    """Ctrl-C on `tiltsitl demo` (its terminal's process group: the launcher, both SITL processes
    and the ground station) once the ground station records: exit 130, no traceback, one line
    saying so and where the partial recording is, which Rerun reads. The user's old recording
    stays whole while the new one is written (beside it, ``gcs.rrdfile``), until the new one,
    with what was flown, replaces it (before, the demo truncated it when it started)."""
    import select

    from gcs.rrdfile import part_path
    from rerun.chunk import RrdReader

    rrd = tmp_path / "flight.rrd"
    old = b"the user's earlier recording"
    rrd.write_bytes(old)
    part = part_path(rrd)
    proc = subprocess.Popen([sys.executable, "-m", "sim.cli", "demo", "--verbose", "-o", str(rrd)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        seen = b""
        while b"SITL running" not in seen:                            # the launcher's message
            # the pipe's own bytes (os.read): a buffered readline() may hold the line select() waits for
            ready, _, _ = select.select([proc.stdout], [], [], 120.0)
            assert ready and proc.poll() is None, seen
            seen += os.read(proc.stdout.fileno(), 65536)
        t_guard = time.monotonic() + 120.0
        while not (part.exists() and part.stat().st_size > 0):     # the ground station is recording
            assert time.monotonic() < t_guard and proc.poll() is None
            time.sleep(0.05)
        assert rrd.read_bytes() == old                              # not truncated, not replaced yet
        os.killpg(proc.pid, signal.SIGINT)
        out, err = proc.communicate(timeout=60)
        out = seen.decode(errors="replace") + out
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 130, (out, err)
    assert "Traceback" not in out + err, out + err
    assert err.strip().splitlines()[-1] == f"demo: interrupted (the partial recording: {rrd})", out + err
    assert sum(1 for _ in RrdReader(rrd).stream()) > 0 and not part.exists()


def test_sigterm_to_the_launcher_writes_both_logs(tmp_path):
    proc, hil, sock, listener, logs = _start(tmp_path)
    try:
        t_stop = _wait_sim_time(sock, listener, 3.0)
        proc.terminate()
    finally:
        out = _finish(proc, hil, sock)
    assert proc.returncode == 0, out
    _check_logs(logs, t_stop, out)


def test_kill_9_of_the_flight_stack_ends_the_physics_with_its_log(tmp_path):
    proc, hil, sock, listener, logs = _start(tmp_path, "hover")
    try:
        t_stop = _wait_sim_time(sock, listener, 2.0)
        (pid,) = [pid for pid, cmd in _ours(hil) if "-m autopilot" in cmd]
        os.kill(pid, signal.SIGKILL)
    finally:
        out = _finish(proc, hil, sock)
    assert proc.returncode == 1, out
    assert "sim: error: the flight stack at 127.0.0.1:" in out and "is gone" in out, out
    assert "the flight stack process was killed by signal 9" in out, out
    truth = np.load(logs[0])
    assert truth["t"][-1] >= t_stop - 0.05 and np.all(np.isfinite(truth["x"]))
    assert not os.path.exists(logs[1])                 # the killed process wrote nothing
    assert "Traceback" not in out, out
