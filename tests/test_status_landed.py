"""``tiltgcs status`` knows the landed state whenever the vehicle has sent it: the vehicle streams
EXTENDED_SYS_STATE at 1 Hz (PX4's rate on a normal link) on a schedule that a landing does not
move, plus one at once on each change; the ground station's ``status()`` waits for it as for the
pose (``None`` only from a vehicle that does not send it).

Before: a change of the landed state restarted the 1 Hz stream at that instant, out of step with
HEARTBEAT, and ``status()`` returned at the first pose after the heartbeat, so a status after a
take-off or a landing said ``landed: null`` (the next EXTENDED_SYS_STATE was up to 1 s away)."""

from __future__ import annotations

import json
import signal
import socket
import subprocess
import sys

import pytest

from autopilot.mavlink.dialect import mavlink, packer
from gcs.cli import main as gcs
from gcs.link import LANDED_WAIT_S, Link
from sitl_helpers import children_of_this_process, free_port
from test_gcs_link import Bench

M = mavlink


def test_the_landed_state_streams_at_1_hz_in_step_through_a_take_off_and_a_landing():
    """In memory (a real flight core at rest, ``tests/test_gcs_link.py``): arm and take off at
    1.5 s, land at 2.3 s, the land detector disarms: EXTENDED_SYS_STATE at every whole second
    of 0-6 s beside HEARTBEAT, and once more at each change, with the new state."""
    b = Bench()
    ess, heartbeats, changes = [], [], []
    mode = b.core.commander.mode

    def run(seconds):
        nonlocal mode
        for _ in range(int(round(seconds * 250))):
            t = b.t_us / 1e6
            for m in b.fly(0.004):
                if m.get_type() == "EXTENDED_SYS_STATE":
                    ess.append((t, m.landed_state))
                elif m.get_type() == "HEARTBEAT":
                    heartbeats.append(t)
            if b.core.commander.mode is not mode:
                mode = b.core.commander.mode
                changes.append(t)
    run(1.5)
    assert b.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)[0] == M.MAV_RESULT_ACCEPTED
    assert b.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 2.5)[0] == M.MAV_RESULT_ACCEPTED
    run(0.8)
    assert b.command(M.MAV_CMD_NAV_LAND)[0] == M.MAV_RESULT_ACCEPTED
    run(4.2)
    assert b.core.commander.mode.name == "DISARMED" and b.t_us == 6_500_000
    assert heartbeats == [0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
    stream = [(t, s) for t, s in ess if t in heartbeats]
    extra = [(t, s) for t, s in ess if t not in heartbeats]
    G, TAKEOFF, LANDING = M.MAV_LANDED_STATE_ON_GROUND, M.MAV_LANDED_STATE_TAKEOFF, M.MAV_LANDED_STATE_LANDING
    assert stream == [(0.0, G), (1.0, G), (2.0, TAKEOFF), (3.0, LANDING), (4.0, G), (5.0, G), (6.0, G)]
    t_disarmed = changes[-1]
    assert 3.0 < t_disarmed < 4.0
    assert extra == [(1.5, TAKEOFF), (2.3, LANDING), (t_disarmed, G)]


def _queue(port: int, ess_at_s: float | None, seconds: float) -> socket.socket:
    """Datagrams of a vehicle waiting in the link's socket: a HEARTBEAT, then the pose at 10 Hz of
    its time for ``seconds``, and one EXTENDED_SYS_STATE (on the ground) at ``ess_at_s``."""
    mav = packer(1, 1)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))

    def send(msg):
        sock.sendto(msg.pack(mav), ("127.0.0.1", port))
    send(mav.heartbeat_encode(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                              4 << 16 | 3 << 24, M.MAV_STATE_STANDBY))
    for k in range(int(round(seconds * 10))):
        ms = 100 * k
        send(mav.local_position_ned_encode(ms, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
        send(mav.attitude_quaternion_encode(ms, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, [0.0] * 4))
        if ess_at_s is not None and ms == round(ess_at_s * 1000):
            send(mav.extended_sys_state_encode(M.MAV_VTOL_STATE_UNDEFINED, M.MAV_LANDED_STATE_ON_GROUND))
    return sock


@pytest.mark.parametrize("ess_at_s, landed", [(0.5, "on_ground"), (None, None)])
def test_status_waits_for_the_landed_state_as_for_the_pose(ess_at_s, landed):
    """The vehicle's messages already queued (no clock of the test's): the landed state sent
    0.5 s of its time after the pose is in the status; from a vehicle that sends none, status
    gives up after LANDED_WAIT_S of its time, not the link's 10 s timeout."""
    port = free_port()
    with Link(f"udpin:127.0.0.1:{port}", timeout=10.0) as link:
        sock = _queue(port, ess_at_s, 3.0)
        try:
            s = link.status()
        finally:
            sock.close()
    assert s.landed == landed and s.mode == "hold" and list(s.position) == [0.0, 0.0, 0.0]
    assert s.sim_time == (0.5 if ess_at_s is not None else pytest.approx(LANDED_WAIT_S + 0.1))


def _status(url, capsys) -> dict:
    assert gcs(["--url", url, "status", "--json"]) == 0
    out = capsys.readouterr().out
    return json.loads(out[out.index("{\n"):])


@pytest.mark.e2e
@pytest.mark.slow
def test_tiltgcs_status_after_a_take_off_and_after_a_landing_knows_the_landed_state(capsys):
    """The lockstep SITL and the ground station's commands, each its own connection as on the
    command line: status in the air says in_air, after the landing on_ground, every time."""
    gport, hil = free_port(), free_port()
    url = f"udpin:127.0.0.1:{gport}"
    proc = subprocess.Popen([sys.executable, "-m", "sim.cli", "run", "--hil-port", str(hil), "--gcs",
                             f"udpout:127.0.0.1:{gport}", "--no-api", "--duration", "300", "--lockstep"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        with Link.connect(url, timeout=120.0) as v:       # the SITL's start-up: a generous bound
            v.wait_ready()
        assert _status(url, capsys)["landed"] == "on_ground"
        assert gcs(["--url", url, "arm"]) == 0
        assert gcs(["--url", url, "takeoff", "1.0"]) == 0
        capsys.readouterr()
        for _ in range(3):
            s = _status(url, capsys)
            assert (s["armed"], s["mode"], s["landed"]) == (True, "hold", "in_air")
        assert gcs(["--url", url, "land"]) == 0
        assert "landed and disarmed" in capsys.readouterr().out
        for _ in range(3):
            s = _status(url, capsys)
            assert (s["armed"], s["landed"]) == (False, "on_ground")
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            proc.communicate(timeout=60)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    assert children_of_this_process() == []
