"""End to end over loopback: real processes, the estimator, the flight modes and a GCS client.

Every wait is on simulated time (the telemetry's time_boot_ms) or on messages; wall-clock
timeouts only turn a hang into a failure.
"""

import math
import signal
import struct
import subprocess
import sys

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from autopilot.mavlink.px4 import TextAssembler
from sim.inprocess.fly import fly_scenario
from sim.cli.launcher import launch
from sim.inprocess.metrics import sitl_metrics
from sitl_helpers import children_of_this_process, free_port

pytestmark = [pytest.mark.e2e, pytest.mark.slow]


def _run(tmp_path, name, scenario, **kw):
    log, aplog = tmp_path / f"{name}.npz", tmp_path / f"{name}-ap.npz"
    rc = launch("tiltarm", kw.pop("controller", "geometric"), scenario, hil_port=free_port(), log=str(log),
                autopilot_log=str(aplog), **kw)
    assert rc == 0
    return np.load(log), np.load(aplog)


def test_eight_over_sitl_on_the_truth_matches_the_in_process_run_within_10_percent(tmp_path):
    sim, ap = _run(tmp_path, "eight", "eight", sensor_rate=100.0, control_rate=100.0, truth=True)
    m = sitl_metrics(sim, ap)
    ref, _ = fly_scenario("eight", "tiltarm", "geometric")
    for k in ("pos_err_max_m", "pos_err_rms_m", "att_err_max_deg", "att_err_rms_deg"):
        assert m[k] == pytest.approx(ref[k], rel=0.10), (k, m[k], ref[k])
    assert children_of_this_process() == []


def test_estimator_hover_and_eight_with_the_default_noise(tmp_path):
    sim, ap = _run(tmp_path, "hover", "hover", seed=5)
    m = sitl_metrics(sim, ap, t_from=10.0)
    hover = (ap["t"] >= 10.0) & (ap["t"] < 30.0)
    assert hover.sum() == 5000                                   # 20 s at 250 Hz
    print(m)
    assert m["est_pos_err_rms_m"] <= 0.02 and m["est_att_err_rms_deg"] <= 0.5, m
    mh = sitl_metrics({"t": sim["t"], "x": sim["x"]}, {k: ap[k][hover] for k in
                                                      ("t", "position", "velocity", "quaternion",
                                                       "setpoint_position", "setpoint_rotation")})
    assert mh["pos_err_rms_m"] <= 0.02 and mh["att_err_rms_deg"] <= 0.5, mh   # the truth, hovering
    assert sim["x"][-1, 2] == 0.0                                               # landed
    sim, ap = _run(tmp_path, "eight-est", "eight", seed=5)
    m = sitl_metrics(sim, ap)
    assert m["pos_err_max_m"] <= 0.08 * 1.5 and m["att_err_max_deg"] <= 6.0 * 1.5, m
    assert m["est_att_err_rms_deg"] <= 0.5, m


def test_two_lockstep_runs_with_the_same_seed_are_identical(tmp_path):
    # the two runs differ in where the processes run and how they wait, which changes the speed,
    # never the flight: (the default on two CPUs or more) each on its own spinning for the
    # answer, or both on one CPU blocking
    a, a_ap = _run(tmp_path, "a", "hover", seed=21, duration=5.0)
    d, d_ap = _run(tmp_path, "d", "hover", seed=21, duration=5.0, pin=True)
    c, _ = _run(tmp_path, "c", "hover", seed=22, duration=5.0)
    np.testing.assert_array_equal(a["x"], d["x"])
    for k in ("position", "quaternion", "throttle_pct", "tilt_cmd_rad"):
        np.testing.assert_array_equal(a_ap[k], d_ap[k])
    assert not np.array_equal(a["x"], c["x"])                       # the seed matters


class Gcs:
    """A minimal GCS on 127.0.0.1 (what QGroundControl / MAVSDK do): listens, answers."""

    def __init__(self, port: int):
        import socket
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", port))
        self.sock.settimeout(60.0)                # a silent vehicle becomes a failure, never a wait
        # seconds of telemetry while this Python loop is starved on a loaded machine (the kernel
        # drops what overflows, e.g. the one COMMAND_ACK a test waits for)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
        self.mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
        self.rx = mavlink.MAVLink(None)
        self.peer = None
        self.t_ms = 0
        self.heartbeat = None
        self.position = None
        self.attitude = None
        self.texts: list[str] = []
        self.assembler = TextAssembler()          # chunked STATUSTEXTs (MAVLink 2) as whole texts
        self.acks: list = []
        self.params: dict = {}
        self.other: list = []
        self.heartbeats = False           # send a GCS HEARTBEAT every 0.5 s of simulation time
        self._hb_ms = -1000

    def pump(self):
        data, addr = self.sock.recvfrom(65536)
        self.peer = addr
        for m in self.rx.parse_buffer(data) or []:
            kind = m.get_type()
            if kind == "HEARTBEAT":
                self.heartbeat = m
            elif kind == "LOCAL_POSITION_NED":
                self.position = m
                self.t_ms = m.time_boot_ms
            elif kind == "ATTITUDE":
                self.attitude = m
            elif kind == "STATUSTEXT":
                text = self.assembler.add(m.get_srcSystem(), m.text, m.id, m.chunk_seq)
                if text is not None:
                    self.texts.append(text)
            elif kind == "COMMAND_ACK":
                self.acks.append(m)
            elif kind == "PARAM_VALUE":
                self.params[m.param_id] = m
                self.other.append(m)
            else:
                self.other.append(m)
        if self.heartbeats and self.peer is not None and self.t_ms - self._hb_ms >= 500:
            self._hb_ms = self.t_ms
            self.send(self.mav.heartbeat_encode(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0))
        return self

    def send(self, msg):
        self.sock.sendto(msg.pack(self.mav), self.peer)

    #: the longest wait for a message or a condition, in the vehicle's time (its telemetry's
    #: time_boot_ms): a wait that outlasts it fails, whatever the wall clock did meanwhile
    WAIT_MS = 120_000

    def _bounded(self, t0: int, what: str) -> None:
        assert self.t_ms - t0 <= self.WAIT_MS, f"{what}: not within {self.WAIT_MS / 1000:g} s of the vehicle's time"

    def wait_for(self, kind, cond=lambda m: True, start=None):
        """The first message of ``kind`` satisfying ``cond`` received after index ``start`` of
        ``other`` (default: from now on)."""
        n = len(self.other) if start is None else start
        t0 = self.t_ms
        while True:
            for m in self.other[n:]:
                if m.get_type() == kind and cond(m):
                    return m
            n = len(self.other)
            self._bounded(t0, f"waiting for {kind}")
            self.pump()

    def until(self, cond, each=None):
        t0 = self.t_ms
        while not cond():
            self._bounded(t0, "waiting")
            self.pump()
            if each is not None:
                each()

    def command(self, cmd, *params, target=1):
        """COMMAND_LONG, re-sent every second of the vehicle's time without its ACK (as MAVSDK
        re-sends; the vehicle answers a repeat the same): the ACK's result."""
        p = list(params) + [0.0] * (7 - len(params))
        n = len(self.acks)
        for _ in range(5):
            self.send(self.mav.command_long_encode(target, 1 if target else 0, cmd, 0, *p))
            t0 = self.t_ms
            while not any(a.command == cmd for a in self.acks[n:]) and self.t_ms - t0 < 1000:
                self.pump()
            if any(a.command == cmd for a in self.acks[n:]):
                return next(a for a in self.acks[n:] if a.command == cmd).result
        raise AssertionError(f"no COMMAND_ACK of command {cmd} to 5 sends")

    @property
    def armed(self):
        return bool(self.heartbeat.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)

    @property
    def px4_mode(self):
        c = self.heartbeat.custom_mode
        return (c >> 16) & 0xFF, (c >> 24) & 0xFF

    def pos(self):
        p = self.position
        return np.array([p.x, p.y, p.z])


@pytest.mark.seconds(35)
@pytest.mark.realtime
def test_gcs_mission_arm_takeoff_hold_goto_roll_land_disarm(tmp_path):
    gport, hil = free_port(), free_port()
    gcs = Gcs(gport)
    # real time x2, not lockstep: this GCS streams one setpoint per message it reads, and in
    # lockstep a stall of the test process of ~0.1 s wall outran COM_OF_LOSS_T (1 s of sim time)
    proc = subprocess.Popen([sys.executable, "-m", "sim.cli", "run", "--hil-port", str(hil), "--no-api", "--gcs",
                             f"udpout:127.0.0.1:{gport}", "--duration", "400", "--seed", "4", "--speed", "2"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        gcs.until(lambda: gcs.position is not None and gcs.heartbeat is not None)
        assert gcs.heartbeat.autopilot == mavlink.MAV_AUTOPILOT_PX4 and gcs.heartbeat.type == mavlink.MAV_TYPE_QUADROTOR
        assert not gcs.armed and gcs.px4_mode == (4, 3)
        OK = mavlink.MAV_RESULT_ACCEPTED
        # a starved test process streams late (one setpoint per message read): 1 s of the
        # vehicle's time is 0.5 s of wall at x2, which a loaded worker outran (the vehicle held,
        # level, and the roll below read 0); the offboard checks are of the flight, not of loss
        n = len(gcs.other)
        gcs.send(gcs.mav.param_set_encode(1, 1, b"COM_OF_LOSS_T", 5.0, mavlink.MAV_PARAM_TYPE_REAL32))
        assert gcs.wait_for("PARAM_VALUE", lambda m: m.param_id == "COM_OF_LOSS_T", start=n).param_value == 5.0
        # bad input first: refused, nothing changes
        assert gcs.command(mavlink.MAV_CMD_NAV_TAKEOFF, *[math.nan] * 7) == mavlink.MAV_RESULT_DENIED
        assert gcs.command(12345) == mavlink.MAV_RESULT_UNSUPPORTED
        assert gcs.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, target=0) == OK     # broadcast target
        assert gcs.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == OK               # a re-send: idempotent
        gcs.until(lambda: gcs.armed)
        assert gcs.command(mavlink.MAV_CMD_NAV_TAKEOFF, *[math.nan] * 7) == OK         # NaN -> 2.5 m
        gcs.until(lambda: gcs.px4_mode == (4, 3) and gcs.pos()[2] < -2.4)               # take-off done -> HOLD
        t0 = gcs.t_ms
        held = []
        gcs.until(lambda: gcs.t_ms >= t0 + 3000, lambda: held.append(gcs.pos()))
        assert np.abs(np.array(held) - [0, 0, -2.5]).max() <= 0.05                       # hold, 3 s
        # offboard: a position target streamed at the telemetry rate (50 Hz of sim time)
        target = (2.0, 1.0, -2.5)

        def stream(q=None):
            def each():
                gcs.send(gcs.mav.set_position_target_local_ned_encode(
                    gcs.t_ms, 1, 1, mavlink.MAV_FRAME_LOCAL_NED, 0b0000_1001_1111_1000, *target, 0, 0, 0, 0, 0, 0,
                    0.0, 0.0))
                if q is not None:
                    gcs.send(gcs.mav.set_attitude_target_encode(gcs.t_ms, 1, 1, 0b0100_0111, q, 0, 0, 0, 0.0))
            return each
        nan_target = gcs.mav.set_position_target_local_ned_encode(0, 1, 1, 1, 0b0000_1001_1111_1000, math.nan, 0,
                                                                  -2.5, 0, 0, 0, 0, 0, 0, 0, 0)
        gcs.send(nan_target)
        gcs.until(lambda: any("non-finite" in t for t in gcs.texts))
        t0 = gcs.t_ms
        gcs.until(lambda: gcs.t_ms >= t0 + 200, stream())
        assert gcs.command(mavlink.MAV_CMD_DO_SET_MODE, 1, 6, 0) == OK
        gcs.until(lambda: gcs.px4_mode == (6, 0), stream())
        t0 = gcs.t_ms
        gcs.until(lambda: gcs.t_ms >= t0 + 8000, stream())                              # 2.24 m at 1 m/s peak
        assert np.linalg.norm(gcs.pos() - target) <= 0.05
        # roll 15 deg while keeping the position (the tilt-arm's point)
        from autopilot.rotation import euler_to_quat
        q = list(euler_to_quat(math.radians(15.0), 0.0, 0.0))
        t0 = gcs.t_ms
        gcs.until(lambda: gcs.t_ms >= t0 + 3000, stream(q))
        rows = []
        gcs.until(lambda: gcs.t_ms >= t0 + 6000, lambda: (stream(q)(), rows.append(
            (gcs.pos(), gcs.attitude.roll, gcs.attitude.pitch))))
        pos = np.array([r[0] for r in rows])
        roll = np.degrees([r[1] for r in rows])
        assert gcs.px4_mode == (6, 0), (gcs.px4_mode, gcs.texts[-3:])                    # still OFFBOARD
        assert np.abs(roll - 15.0).max() <= 1.0, roll
        assert np.abs(np.degrees([r[2] for r in rows])).max() <= 1.0
        assert np.linalg.norm(pos - target, axis=1).max() <= 0.05
        # land where it is; the land detector disarms
        assert gcs.command(mavlink.MAV_CMD_NAV_LAND) == OK
        gcs.until(lambda: not gcs.armed)
        assert gcs.pos()[2] == pytest.approx(0.0, abs=0.05)
        np.testing.assert_allclose(gcs.pos()[:2], target[:2], atol=0.1)
        assert gcs.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0) == OK               # already disarmed
        assert any("landed" in t for t in gcs.texts)
    finally:
        _stop(proc, gcs)
    assert children_of_this_process() == [] and proc.returncode in (0, 130)


@pytest.mark.seconds(18)
@pytest.mark.realtime
def test_real_time_mode_flies_and_paces_on_the_wall_clock(tmp_path):
    """--speed 5: the physics paces itself (0.8 s of wall for 4 s simulated); the flight stack
    follows simulation time, so the hover is the same flight as in lockstep to the noise."""
    sim, ap = _run(tmp_path, "rt", "hover", speed=5.0, duration=4.0, seed=2)
    assert sim["x"].shape[0] == 1000 and len(sim["lateness_s"]) == 1000
    assert np.all(np.isfinite(sim["lateness_s"])) and np.all(sim["lateness_s"] >= 0.0)
    lock, _ = _run(tmp_path, "ls", "hover", duration=4.0, seed=2)
    # a late reply in real time keeps the previous command for one sample: a few mm at most
    np.testing.assert_allclose(sim["x"][:, 0:3], lock["x"][:, 0:3], atol=0.01)


def _launch_gcs(tmp_path, gport, hil, *extra):
    # real time x4: in lockstep (10-15x here) a busy test process falls behind the telemetry and
    # the kernel drops datagrams, which would blur the timing checks below
    # --no-api: the PX4 API port 14540 is another test's (a MAVSDK example listens there)
    return subprocess.Popen([sys.executable, "-m", "sim.cli", "run", "--hil-port", str(hil), "--gcs",
                             f"udpout:127.0.0.1:{gport}", "--no-api", "--duration", "3600", "--speed", "4", *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _stop(proc, gcs):
    proc.send_signal(signal.SIGINT)
    try:
        proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        gcs.sock.close()


@pytest.mark.seconds(18)
@pytest.mark.realtime
def test_gcs_params_messages_mission_and_link_loss(tmp_path):
    gport, hil = free_port(), free_port()
    gcs = Gcs(gport)
    proc = _launch_gcs(tmp_path, gport, hil)
    M = mavlink
    try:
        gcs.until(lambda: gcs.position is not None)
        gcs.heartbeats = True
        # -- the PARAM protocol
        gcs.send(gcs.mav.param_request_list_encode(1, 1))
        gcs.until(lambda: len(gcs.params) >= 1)
        count = next(iter(gcs.params.values())).param_count
        gcs.until(lambda: len(gcs.params) == count)
        from autopilot.control import load_law
        from autopilot.parameters import Parameters
        from params import load_airframe

        assert count == len(Parameters(load_law("geometric").parameters, load_airframe("tiltarm")))
        assert {"GEO_KP", "MIS_TAKEOFF_ALT", "AF_MASS", "NAV_DLL_ACT", "SIM_WIND_N", "CA_METHOD", "COM_LOW_BAT_ACT",
                "RTL_RETURN_ALT"} <= set(gcs.params)
        assert sorted(p.param_index for p in gcs.params.values()) == list(range(count))
        assert gcs.params["GEO_KP"].param_value == pytest.approx(12.0)
        from params import load_airframe
        assert gcs.params["AF_MASS"].param_value == pytest.approx(load_airframe("tiltarm").mass_kg, rel=1e-6)

        def param_set(name, value, ptype=M.MAV_PARAM_TYPE_REAL32):
            n = len(gcs.other)
            gcs.send(gcs.mav.param_set_encode(1, 1, name.encode(), value, ptype))
            return gcs.wait_for("PARAM_VALUE", lambda m: m.param_id == name, start=n).param_value

        assert param_set("GEO_KP", 10.0) == pytest.approx(10.0)
        for bad, why in ((5000.0, "out of range"), (math.nan, "not finite")):
            assert param_set("GEO_KP", bad) == pytest.approx(10.0)                 # the old value
            gcs.until(lambda: any(why in t for t in gcs.texts))
        assert param_set("GEO_KP", 9.0, M.MAV_PARAM_TYPE_UINT8) == pytest.approx(10.0)
        gcs.until(lambda: any("not REAL32" in t for t in gcs.texts))
        # an INT32 parameter travels bytewise (PX4's): a REAL32 set of it is refused, an INT32 one taken
        as_float = lambda i: struct.unpack("<f", struct.pack("<i", i))[0]       # noqa: E731
        assert param_set("NAV_DLL_ACT", 3.0) == as_float(0)
        gcs.until(lambda: any("type 9, not INT32" in t for t in gcs.texts))
        assert param_set("NAV_DLL_ACT", as_float(3), M.MAV_PARAM_TYPE_INT32) == as_float(3)   # PX4 SITL: off; on
        assert param_set("COM_DL_LOSS_T", 3.0) == pytest.approx(3.0)
        assert param_set("MIS_TAKEOFF_ALT", 2.0) == pytest.approx(2.0)
        # no parameter file configured: saving is refused with the reason
        assert gcs.command(M.MAV_CMD_PREFLIGHT_STORAGE, 1) == M.MAV_RESULT_DENIED
        # -- messages on request and intervals
        n = len(gcs.other)
        assert gcs.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == M.MAV_RESULT_ACCEPTED
        v = gcs.wait_for("AUTOPILOT_VERSION", start=n)
        assert v.capabilities & M.MAV_PROTOCOL_CAPABILITY_MISSION_INT
        for kind in ("SYS_STATUS", "EXTENDED_SYS_STATE", "ATTITUDE_QUATERNION", "ACTUATOR_OUTPUT_STATUS"):
            gcs.wait_for(kind)
        assert gcs.wait_for("EXTENDED_SYS_STATE").landed_state == M.MAV_LANDED_STATE_ON_GROUND
        assert gcs.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW, 100_000) == 0
        # 10 Hz now: over 1 s of the vehicle's time, once 0.3 s have settled the schedule (a
        # starved test process may have lost the ACK to the kernel and sent the command again)
        t0 = gcs.t_ms
        gcs.until(lambda: gcs.t_ms >= t0 + 300)
        n = len(gcs.other)
        gcs.until(lambda: gcs.t_ms >= t0 + 1300)
        ts = np.array([m.time_usec for m in gcs.other[n:] if m.get_type() == "SERVO_OUTPUT_RAW"])
        gaps = np.diff(ts)
        assert len(ts) >= 8 and gaps.min() == 100_000 and np.all(gaps % 100_000 == 0), gaps
        # -- a mission: take off, two waypoints with yaw, then hold
        items = [(M.MAV_CMD_NAV_TAKEOFF, 0.0, 0.0, -2.0, math.nan), (M.MAV_CMD_NAV_WAYPOINT, 1.5, 0.0, -2.0, 0.0),
                 (M.MAV_CMD_NAV_WAYPOINT, 1.5, 1.0, -2.5, 90.0)]
        gcs.send(gcs.mav.mission_count_encode(1, 1, len(items)))
        seen = set()
        while True:
            m = gcs.wait_for("MISSION_REQUEST_INT") if len(seen) < len(items) else None
            if m is None:
                break
            if m.seq in seen and m.seq != max(seen):
                continue
            seen.add(m.seq)
            cmd, n, e, d, yaw = items[m.seq]
            gcs.send(gcs.mav.mission_item_int_encode(1, 1, m.seq, M.MAV_FRAME_LOCAL_NED, cmd, 0, 1, 0, 0, 0, yaw,
                                                     int(n * 1e4), int(e * 1e4), d))
        assert gcs.wait_for("MISSION_ACK").type == M.MAV_MISSION_ACCEPTED
        gcs.send(gcs.mav.mission_request_list_encode(1, 1))
        assert gcs.wait_for("MISSION_COUNT").count == 3
        gcs.send(gcs.mav.mission_request_int_encode(1, 1, 2))
        back = gcs.wait_for("MISSION_ITEM_INT")
        assert (back.seq, back.x, back.y, back.z, back.param4) == (2, 15000, 10000, -2.5, 90.0)
        assert gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
        assert gcs.command(M.MAV_CMD_DO_SET_MODE, 1, 4, 4) == 0                           # AUTO.MISSION
        reached = []
        gcs.until(lambda: len(reached) == 3,
                  lambda: reached.extend(m.seq for m in gcs.other[-5:] if m.get_type() == "MISSION_ITEM_REACHED"
                                         and m.seq not in reached))
        gcs.until(lambda: gcs.px4_mode == (4, 3))                                         # complete: HOLD
        np.testing.assert_allclose(gcs.pos(), [1.5, 1.0, -2.5], atol=0.2)
        gcs.until(lambda: gcs.attitude is not None and abs(math.degrees(gcs.attitude.yaw) - 90.0) < 2.0)
        assert reached == [0, 1, 2]
        # -- ground-station link loss: no HEARTBEAT for COM_DL_LOSS_T (3 s) -> hold, 5 s later land
        gcs.heartbeats = False
        gcs.until(lambda: any("link lost: holding" in t for t in gcs.texts))
        t_lost = gcs.t_ms
        gcs.until(lambda: gcs.px4_mode == (4, 6))                                         # AUTO.LAND
        assert 4500 <= gcs.t_ms - t_lost <= 7000          # TS_DLL_LAND_T = 5 s (+ a heartbeat period)
        gcs.until(lambda: not gcs.armed)                                                  # landed, disarmed
        assert gcs.pos()[2] == pytest.approx(0.0, abs=0.05)
    finally:
        _stop(proc, gcs)
    assert children_of_this_process() == []


@pytest.mark.seconds(17)
@pytest.mark.realtime
def test_inject_failure_during_an_offboard_hold(tmp_path):
    """PX4's ``failure servo stuck -i 3`` over MAVLink: refused while SYS_FAILURE_EN is 0; then
    the physics' servo freezes, the flight stack says which actuator is out and what it still
    does, re-solves the allocation, and holds the offboard position."""
    gport, hil = free_port(), free_port()
    gcs = Gcs(gport)
    proc = _launch_gcs(tmp_path, gport, hil, "--no-logs")
    M = mavlink
    OK = M.MAV_RESULT_ACCEPTED
    target = (0.0, 0.0, -2.5)

    def stream():
        gcs.send(gcs.mav.set_position_target_local_ned_encode(
            gcs.t_ms, 1, 1, M.MAV_FRAME_LOCAL_NED, 0b0000_1001_1111_1000, *target, 0, 0, 0, 0, 0, 0, 0.0, 0.0))

    stuck = (M.FAILURE_UNIT_SYSTEM_SERVO, M.FAILURE_TYPE_STUCK, 3)
    try:
        gcs.until(lambda: gcs.position is not None)
        gcs.heartbeats = True
        # the stream pauses while a command waits for its ACK (up to a second of vehicle time per
        # send when the worker is starved): no offboard-loss hold for that (COM_OF_LOSS_T 1 s)
        n = len(gcs.other)
        gcs.send(gcs.mav.param_set_encode(1, 1, b"COM_OF_LOSS_T", 10.0, M.MAV_PARAM_TYPE_REAL32))
        assert gcs.wait_for("PARAM_VALUE", lambda m: m.param_id == "COM_OF_LOSS_T", start=n).param_value == 10.0
        assert gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == OK
        assert gcs.command(M.MAV_CMD_NAV_TAKEOFF, *[math.nan] * 7) == OK
        gcs.until(lambda: gcs.px4_mode == (4, 3) and gcs.pos()[2] < -2.4)
        t0 = gcs.t_ms
        gcs.until(lambda: gcs.t_ms >= t0 + 300, stream)
        assert gcs.command(M.MAV_CMD_DO_SET_MODE, 1, 6, 0) == OK
        gcs.until(lambda: gcs.px4_mode == (6, 0), stream)
        # refused while failure injection is off, as PX4
        assert gcs.command(M.MAV_CMD_INJECT_FAILURE, *stuck) == M.MAV_RESULT_DENIED
        gcs.until(lambda: any("SYS_FAILURE_EN 0" in t for t in gcs.texts), stream)
        n = len(gcs.other)
        one = struct.unpack("<f", struct.pack("<i", 1))[0]                    # INT32 1, PX4's bytewise
        gcs.send(gcs.mav.param_set_encode(1, 1, b"SYS_FAILURE_EN", one, M.MAV_PARAM_TYPE_INT32))
        assert gcs.wait_for("PARAM_VALUE", lambda m: m.param_id == "SYS_FAILURE_EN", start=n).param_value == one
        assert gcs.command(M.MAV_CMD_INJECT_FAILURE, M.FAILURE_UNIT_SENSOR_GYRO, 1, 1) == \
            M.MAV_RESULT_UNSUPPORTED                                          # not a simulated failure
        assert gcs.command(M.MAV_CMD_INJECT_FAILURE, M.FAILURE_UNIT_SYSTEM_SERVO, 2, 9) == M.MAV_RESULT_DENIED
        assert gcs.command(M.MAV_CMD_INJECT_FAILURE, *stuck) == OK
        gcs.until(lambda: any("servo 3 stuck: servo 3 (stuck at" in t for t in gcs.texts), stream)
        said = next(t for t in gcs.texts if "servo 3 stuck:" in t)
        t0 = gcs.t_ms
        rows = []
        gcs.until(lambda: gcs.t_ms >= t0 + 5000, lambda: (stream(), rows.append(gcs.pos())))
        assert np.linalg.norm(np.array(rows) - target, axis=1).max() <= 0.05       # the hold goes on
        assert gcs.px4_mode == (6, 0) and gcs.armed
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            out = proc.communicate(timeout=60)[0]
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
            gcs.sock.close()
    assert "7 actuators left, every axis, attitude held level" in said, said
    assert "sim: actuator fault at" in out and "servo 3 stuck" in out, out[-2000:]
    assert children_of_this_process() == [] and proc.returncode in (0, 130)


def test_a_scheduled_fault_over_the_sitl(tmp_path):
    """``tiltsitl run --fault``: the physics freezes servo 3 at 0 deg at 10 s of the eight, the
    flight stack is told then and, re-solved, stays within the SITL's bounds for the next 15 s
    (unaware it tumbles: the in-process and campaign tests fly that side)."""
    from sim.cli.main import main as tiltsitl

    log, aplog = tmp_path / "sim.npz", tmp_path / "ap.npz"
    assert tiltsitl(["run", "--scenario", "eight", "--truth", "--duration", "25", "--hil-port", str(free_port()),
                     "--no-logs", "--log", str(log), "--autopilot-log", str(aplog),
                     "--fault", "servo 3 stuck 0deg at 10"]) == 0
    d = np.load(log)
    assert [str(v) for v in d["faults"]] == ["t = 10.000 s: servo 3 stuck 0deg"]
    m = sitl_metrics(d, np.load(aplog), t_from=10.0)
    assert m["pos_err_max_m"] <= 0.06 and m["att_err_max_deg"] <= 9.0                  # the SITL bounds
    assert children_of_this_process() == []
