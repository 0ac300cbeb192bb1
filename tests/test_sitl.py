"""End to end: the physics and flight-control processes over MAVLink/UDP on 127.0.0.1, lockstep.

These start real processes (`python -m sim`, `python -m autopilot`) through the launcher and wait
on simulated time (the run ends when the physics has simulated the scenario), never on sleeps.
"""

import socket
import subprocess
import sys

import numpy as np
import pytest

from sim.inprocess.fly import fly_scenario
from sim.cli.launcher import launch
from sitl_helpers import children_of_this_process, free_port, processes

pytestmark = [pytest.mark.e2e]


def test_lockstep_hover_on_the_truth_reproduces_the_in_process_flight(tmp_path, capsys):
    log = tmp_path / "sitl.npz"
    rc = launch("tiltarm", "geometric", "hover", hil_port=free_port(), sensor_rate=100.0,
                control_rate=100.0, log=str(log), noise="off", truth=True)
    out = capsys.readouterr().out
    assert rc == 0, out
    import re
    # a resend under CPU load is legitimate (the sample is sent again, the physics does not move)
    assert re.search(r"sim: 4000 samples, \d+ resends, 0 datagrams dropped", out), out
    assert re.search(r"autopilot: \d+ samples answered, 4000 control ticks, 0 dropped", out), out
    d = np.load(log)
    assert d["x"].shape[0] == 4000
    # the same flight in-process: 100 Hz control on the truth, zero-order hold; the wire carries
    # the truth as HIL_STATE_QUATERNION (1e-7 deg ~ 1.1 cm, 1 cm/s): a few mm of difference
    _, ref = fly_scenario("hover", "tiltarm", "geometric")
    idx = np.rint(d["t"] / 1e-3).astype(int)
    np.testing.assert_allclose(d["x"][:, 0:3], ref.x[idx, 0:3], atol=3e-3)
    assert d["x"][-1, 2] == 0.0                                               # landed
    np.testing.assert_allclose(d["x"][2000, 2], -2.5, atol=3e-3)              # hovering at 2.5 m
    assert children_of_this_process() == []


def test_port_in_use_is_a_clear_error(capsys):
    """A busy HIL port (another SITL, PX4's holds 4560 too) is named by the launcher, with the way
    out, before any child starts."""
    from sim.cli.main import main

    busy = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    busy.bind(("127.0.0.1", 0))
    port = busy.getsockname()[1]
    try:
        rc = main(["run", "--scenario", "hover", "--hil-port", str(port), "--duration", "1"])
    finally:
        busy.close()
    captured = capsys.readouterr()
    assert rc == 2
    assert captured.err.count("\n") == 1
    assert f"HIL port {port} (UDP on 127.0.0.1) is in use" in captured.err and "--hil-port N" in captured.err
    assert children_of_this_process() == []


def test_bad_input_exits_2_without_processes(capsys):
    with pytest.raises(ValueError, match="unknown scenario"):
        launch("tiltarm", "geometric", "loop", hil_port=free_port())
    with pytest.raises(ValueError, match="whole multiple of the control rate"):
        launch("tiltarm", "geometric", "hover", sensor_rate=250.0, control_rate=100.0)
    with pytest.raises(ValueError, match="udpout:HOST:PORT"):
        launch("tiltarm", "geometric", "hover", gcs=["tcp:1.2.3.4:5"])
    with pytest.raises(ValueError, match="unknown controller 'pid'"):
        launch("tiltarm", "pid", "hover")
    with pytest.raises(ValueError, match="the sensor rate must be positive, got -5 Hz"):
        launch("tiltarm", "geometric", "hover", sensor_rate=-5.0)
    assert children_of_this_process() == []


def test_process_help():
    for mod in ("sim", "autopilot"):
        r = subprocess.run([sys.executable, "-m", mod, "--help"], capture_output=True, text=True, timeout=60)
        assert r.returncode == 0 and "usage: python -m " + mod in r.stdout


def _processes_with(token: str) -> list[str]:
    return [cmd for _, _, cmd in processes() if token in cmd and ("-m sim" in cmd or "-m autopilot" in cmd)]


def test_sigint_stops_and_reaps_both_processes():
    import signal
    port = free_port()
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


def _junk(rng, mav, good: bytes, n: int) -> list[bytes]:
    """Random bytes, truncated frames, broken CRCs, NaN / out-of-range actuators, unknown
    message ids, commands for other systems: every kind the acceptance list names."""
    from pymavlink.dialects.v20 import common as mavlink
    out = []
    for k in range(n):
        kind = k % 8
        if kind == 0:
            out.append(rng.bytes(int(rng.integers(1, 120))))
        elif kind == 1:
            out.append(good[: int(rng.integers(1, len(good) - 1))])
        elif kind == 2:
            b = bytearray(good)
            b[-1] ^= 0xFF
            out.append(bytes(b))
        elif kind == 3:
            out.append(mav.hil_actuator_controls_encode(0, [float("nan")] * 16, 128, 1).pack(mav))
        elif kind == 4:
            out.append(mav.hil_actuator_controls_encode(0, [7.0] * 16, 128, 1).pack(mav))
        elif kind == 5:
            b = bytearray(good)                      # an unknown message id (0xABCDE)
            b[7:10] = bytes([0xDE, 0xBC, 0x0A])
            out.append(bytes(b))
        elif kind == 6:
            out.append(mav.command_long_encode(9, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 21196,
                                               0, 0, 0, 0, 0).pack(mav))
        else:
            out.append(mav.set_position_target_local_ned_encode(0, 1, 1, 1, 0, float("nan"), 0, -9, 0, 0, 0,
                                                                0, 0, 0, 0, 0).pack(mav))
    return out


def test_foreign_and_malformed_datagrams_are_dropped_and_the_flight_unchanged(tmp_path, capsys):
    """10k junk datagrams on each port (the physics' HIL port and the flight stack's MAVLink
    port) during a lockstep hover with the estimator and sensor noise: dropped, counted, and the
    flight is bit-for-bit the flight without them (same seed)."""
    import threading
    import time
    from pymavlink.dialects.v20 import common as mavlink
    rng = np.random.default_rng(3)
    mav = mavlink.MAVLink(None, srcSystem=7, srcComponent=1)
    good = mav.hil_actuator_controls_encode(0, [0.6] * 16, 128, 1).pack(mav)
    junk = _junk(rng, mav, good, 10_000)

    def run(spray_junk: bool, name: str):
        hil, ap = free_port(), free_port()
        stop = threading.Event()
        sent: list[int] = []

        def spray():
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            i = 0
            while not stop.is_set() and i < len(junk):
                for port in (hil, ap):
                    try:
                        s.sendto(junk[i], ("127.0.0.1", port))
                    except OSError:
                        pass
                i += 1
                if i % 25 == 0:
                    time.sleep(0.001)        # pacing, so the socket buffers do not overflow
            sent.append(i)
            s.close()

        log, aplog = tmp_path / f"{name}.npz", tmp_path / f"{name}-ap.npz"
        t = threading.Thread(target=spray, daemon=True)
        try:
            rc = launch("tiltarm", "geometric", "hover", hil_port=hil, log=str(log), autopilot_log=str(aplog),
                        seed=11, duration=30.0, extra_autopilot=["--local-port", str(ap)],
                        on_running=t.start if spray_junk else None)
        finally:
            stop.set()
            if t.is_alive():
                t.join()
        out = capsys.readouterr().out
        assert rc == 0, out
        return np.load(log), np.load(aplog), sent, out

    clean, clean_ap, _, _ = run(False, "clean")
    d, dap, sent, out = run(True, "junk")
    assert sent == [10_000], out                          # all sent while the SITL was flying
    assert 0 < int(d["dropped"]) <= 10_000                # received, counted, dropped
    assert 0 < int(dap["dropped"]) <= 10_000
    np.testing.assert_array_equal(d["x"], clean["x"])     # the flight did not change at all
    np.testing.assert_array_equal(dap["position"], clean_ap["position"])
    assert children_of_this_process() == []
