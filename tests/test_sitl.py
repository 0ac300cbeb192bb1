"""End to end: the physics and flight-control processes over MAVLink/UDP on 127.0.0.1, lockstep.

These start real processes (`python -m sim`, `python -m autopilot`) through the launcher and wait
on simulated time (the run ends when the physics has simulated the scenario), never on sleeps.
"""

import socket
import subprocess
import sys

import numpy as np
import pytest

from sim.cli import fly_scenario, main
from sim.launcher import launch


def free_udp_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def _processes() -> list[tuple[int, int, str]]:
    """(pid, parent pid, command line) of every process, read from /proc (no `ps`: its output
    width depends on the environment)."""
    import os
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
    import os
    me = os.getpid()
    return [cmd for pid, ppid, cmd in _processes() if ppid == me and ("-m sim" in cmd or "-m autopilot" in cmd)]


def test_lockstep_hover_reproduces_the_in_process_flight(tmp_path, capsys):
    log = tmp_path / "sitl.npz"
    rc = launch("tiltarm", "geometric", "hover", hil_port=free_udp_port(), sensor_rate=100.0,
                control_rate=100.0, log=str(log))
    out = capsys.readouterr().out
    assert rc == 0, out
    import re
    # a resend under CPU load is legitimate (the sample is sent again, the physics does not move)
    assert re.search(r"sim: 4000 samples, \d+ resends, 0 datagrams dropped", out), out
    assert re.search(r"autopilot: \d+ samples answered, 4000 control ticks, 0 dropped", out), out
    d = np.load(log)
    assert d["x"].shape[0] == 4000
    # the same flight in-process: 100 Hz control on the truth, zero-order hold
    _, ref = fly_scenario("hover", "tiltarm", "geometric")
    idx = np.rint(d["t"] / 1e-3).astype(int)
    np.testing.assert_allclose(d["x"][:, 0:3], ref.x[idx, 0:3], atol=1e-5)   # float32 truth on the wire
    assert d["x"][-1, 2] == 0.0                                               # landed
    np.testing.assert_allclose(d["x"][2000, 2], -2.5, atol=1e-4)              # hovering at 2.5 m
    assert children_of_this_process() == []


def test_port_in_use_is_a_clear_error(capsys):
    busy = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    busy.bind(("127.0.0.1", 0))
    port = busy.getsockname()[1]
    try:
        rc = launch("tiltarm", "geometric", "hover", hil_port=port, duration=1.0)
    finally:
        busy.close()
    captured = capsys.readouterr()
    assert rc == 2
    assert f"cannot bind udpin:127.0.0.1:{port}" in captured.out
    assert f"HIL port {port}" in captured.err
    assert children_of_this_process() == []


def test_bad_input_exits_2_without_processes(capsys):
    with pytest.raises(ValueError, match="unknown scenario"):
        launch("tiltarm", "geometric", "loop", hil_port=free_udp_port())
    assert main(["run", "--scenario", "eight"]) == 2          # starts airborne: not for the SITL yet
    assert "starts in the air" in capsys.readouterr().err
    assert children_of_this_process() == []


def test_process_help():
    for mod in ("sim", "autopilot"):
        r = subprocess.run([sys.executable, "-m", mod, "--help"], capture_output=True, text=True, timeout=60)
        assert r.returncode == 0 and "usage: python -m " + mod in r.stdout


def _processes_with(token: str) -> list[str]:
    return [cmd for _, _, cmd in _processes() if token in cmd and ("-m sim" in cmd or "-m autopilot" in cmd)]


def test_sigint_stops_and_reaps_both_processes():
    import signal
    port = free_udp_port()
    proc = subprocess.Popen([sys.executable, "-m", "sim.cli", "run", "--scenario", "poly", "--hil-port", str(port)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        for line in proc.stdout:                 # wait on the launcher's own message, not on time
            if "SITL running" in line:
                break
        assert _processes_with(f"127.0.0.1:{port}"), "children should be running"
        proc.send_signal(signal.SIGINT)
        rest = proc.communicate(timeout=60)[0]
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode in (0, 130), rest
    assert _processes_with(f"127.0.0.1:{port}") == []


def test_foreign_and_malformed_datagrams_are_dropped_and_the_flight_unchanged(tmp_path, capsys):
    """10k junk datagrams (random bytes, truncated and CRC-broken frames, NaN and out-of-range
    actuator values, other messages) sent to the physics' HIL port during a lockstep hover."""
    import threading
    import time
    from pymavlink.dialects.v20 import common as mavlink
    port = free_udp_port()
    rng = np.random.default_rng(3)
    mav = mavlink.MAVLink(None, srcSystem=7, srcComponent=1)
    good = mav.hil_actuator_controls_encode(0, [0.6] * 16, 128, 1).pack(mav)
    junk = []
    for k in range(10_000):
        kind = k % 5
        if kind == 0:
            junk.append(rng.bytes(int(rng.integers(1, 120))))
        elif kind == 1:
            junk.append(good[: int(rng.integers(1, len(good) - 1))])
        elif kind == 2:
            b = bytearray(good)
            b[-1] ^= 0xFF
            junk.append(bytes(b))
        elif kind == 3:
            junk.append(mav.hil_actuator_controls_encode(0, [float("nan")] * 16, 128, 1).pack(mav))
        else:
            junk.append(mav.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(mav))
    stop = threading.Event()
    sent: list[int] = []

    def spray():
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        i = 0
        while not stop.is_set() and i < len(junk):
            try:
                s.sendto(junk[i], ("127.0.0.1", port))
            except OSError:
                pass
            i += 1
            if i % 50 == 0:
                time.sleep(0.001)        # pacing, so the socket buffer does not overflow
        sent.append(i)
        s.close()

    log = tmp_path / "sitl.npz"
    t = threading.Thread(target=spray, daemon=True)
    try:
        rc = launch("tiltarm", "geometric", "hover", hil_port=port, sensor_rate=100.0, control_rate=100.0,
                    log=str(log), on_running=t.start)
    finally:
        stop.set()
        if t.is_alive():
            t.join()
    assert rc == 0, capsys.readouterr().out
    d = np.load(log)
    assert sent == [10_000]                             # all sent while the SITL was flying
    assert 0 < int(d["dropped"]) <= 10_000              # received, counted, dropped
    _, ref = fly_scenario("hover", "tiltarm", "geometric")
    idx = np.rint(d["t"] / 1e-3).astype(int)
    np.testing.assert_allclose(d["x"][:, 0:3], ref.x[idx, 0:3], atol=1e-5)   # the flight did not change
