"""The flight stack's GCS link in memory: a real FlightCore fed synthetic sensor samples at
rest, a GcsLink whose datagrams are captured, and a ground station's packer. PARAM, MISSION,
commands and the link-loss timers on simulated time, with no socket and no process."""

import math

import numpy as np
import pytest

from autopilot.core import FlightCore
from autopilot.estimator import MAG_NED, ImuSample, PositionSample
from autopilot.mavlink import px4
from autopilot.mavlink.dialect import mavlink, packer, parse_datagram, parser
from autopilot.mavlink.gcs_link import GcsLink
from autopilot.modes import Mode
from params import load_airframe
from params.parameters import ParameterError

GCS = ("127.0.0.1", 14550)


class MemoryStorage:
    def __init__(self):
        self.saved = None

    def save(self, values):
        self.saved = dict(values)

    def load(self):
        if self.saved is None:
            raise ParameterError("no file")
        return dict(self.saved)


class Bench:
    """A core, its link, a ground station's packer and what the link sent."""

    def __init__(self, storage=None):
        self.core = FlightCore(load_airframe("tiltarm"), "geometric")
        self.sent: list = []
        self.link = GcsLink(self.core, [GCS], lambda b, a: self.sent.append((b, a)), packer(1, 1), storage)
        self.gcs = packer(255, 190)
        self.rx = parser()
        self.t_us = 0

    def send(self, msg) -> list:
        """One message from the GCS; returns the messages the link answered with."""
        self.sent.clear()
        msgs, bad = parse_datagram(parser(), msg.pack(self.gcs))
        assert bad == 0
        self.link.handle(msgs, GCS)
        return self.received()

    def received(self) -> list:
        out = []
        for data, addr in self.sent:
            assert addr == GCS
            out += parse_datagram(self.rx, data)[0]
        self.sent.clear()
        return out

    def fly(self, seconds: float, heartbeat: bool = True) -> list:
        """Sensor samples of a vehicle at rest (250 Hz; position at 50 Hz), the link's telemetry
        and, each simulated second, a GCS heartbeat; returns what the link sent."""
        got = []
        g = self.core.g
        for _ in range(int(round(seconds * 250))):
            t = self.t_us * 1e-6
            imu = ImuSample(t, np.array([0.0, 0.0, -g]), np.zeros(3), np.array(MAG_NED))
            pos = PositionSample(t, np.zeros(3), np.zeros(3)) if self.t_us % 20_000 == 0 else None
            self.core.step(self.t_us, imu, pos)
            self.link.telemetry(self.t_us)
            got += self.received()
            if heartbeat and self.t_us % 1_000_000 == 0:
                self.send(self.gcs.heartbeat_encode(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0))
            self.t_us += 4000
        return got

    def command(self, cmd, *params) -> tuple[int, list[str]]:
        p = list(params) + [0.0] * (7 - len(params))
        out = self.send(self.gcs.command_long_encode(1, 1, cmd, 0, *p))
        acks = [m for m in out if m.get_type() == "COMMAND_ACK"]
        assert len(acks) == 1 and acks[0].command == cmd
        return acks[0].result, _texts(out)


def _texts(msgs):
    """The STATUSTEXTs' texts, chunked ones put together (MAVLink 2)."""
    asm = px4.TextAssembler()
    texts = (asm.add(1, m.text, m.id, m.chunk_seq) for m in msgs if m.get_type() == "STATUSTEXT")
    return [t for t in texts if t is not None]


def test_param_list_and_read():
    b = Bench()
    values = b.send(b.gcs.param_request_list_encode(1, 1))
    n = len(b.core.params)
    assert len(values) == n and n >= 20
    assert sorted(v.param_index for v in values) == list(range(n)) and {v.param_count for v in values} == {n}
    (v,) = b.send(b.gcs.param_request_read_encode(1, 1, b"MIS_TAKEOFF_ALT", -1))
    assert v.param_id == "MIS_TAKEOFF_ALT" and v.param_value == pytest.approx(2.5)
    assert v.param_type == mavlink.MAV_PARAM_TYPE_REAL32


@pytest.mark.parametrize("value,stored,refused", [(4.0, 4.0, False), (500.0, 2.5, True), (math.nan, 2.5, True)])
def test_param_set_answers_the_stored_value(value, stored, refused):
    b = Bench()
    out = b.send(b.gcs.param_set_encode(1, 1, b"MIS_TAKEOFF_ALT", value, mavlink.MAV_PARAM_TYPE_REAL32))
    (v,) = [m for m in out if m.get_type() == "PARAM_VALUE"]
    assert v.param_value == pytest.approx(stored)
    assert b.core.commander.cfg.takeoff_alt_m == pytest.approx(stored)
    assert bool(_texts(out)) is refused


def test_integer_parameters_are_int32_in_px4s_bytewise_encoding():
    """PX4 serves SYS_FAILURE_EN, NAV_DLL_ACT ... as INT32 whose four bytes fill the float field
    (MAVSDK's ``set_param_int`` works only so); a REAL32 set of one is refused."""
    import struct

    b = Bench()
    as_float = lambda i: struct.unpack("<f", struct.pack("<i", i))[0]      # noqa: E731
    (v,) = b.send(b.gcs.param_request_read_encode(1, 1, b"NAV_DLL_ACT", -1))
    assert (v.param_type, struct.unpack("<i", struct.pack("<f", v.param_value))[0]) == (
        mavlink.MAV_PARAM_TYPE_INT32, 0)
    out = b.send(b.gcs.param_set_encode(1, 1, b"SYS_FAILURE_EN", as_float(1), mavlink.MAV_PARAM_TYPE_INT32))
    (v,) = [m for m in out if m.get_type() == "PARAM_VALUE"]
    assert v.param_type == mavlink.MAV_PARAM_TYPE_INT32 and v.param_value == as_float(1)
    assert b.core.commander.cfg.failure_injection == 1                      # injection follows it
    out = b.send(b.gcs.param_set_encode(1, 1, b"NAV_DLL_ACT", 2.0, mavlink.MAV_PARAM_TYPE_REAL32))
    assert _texts(out) == ["param set NAV_DLL_ACT: type 9, not INT32"]
    assert b.core.commander.cfg.gcs_loss_action == 0
    out = b.send(b.gcs.param_set_encode(1, 1, b"NAV_DLL_ACT", as_float(7), mavlink.MAV_PARAM_TYPE_INT32))
    assert _texts(out) and b.core.commander.cfg.gcs_loss_action == 0       # out of range: refused
    (ver,) = [m for m in b.send(b.gcs.command_long_encode(1, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0,
                                                            mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0))
              if m.get_type() == "AUTOPILOT_VERSION"]
    assert ver.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    assert not ver.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST


def test_param_save_and_load_through_the_storage():
    store = MemoryStorage()
    b = Bench(store)
    assert b.command(mavlink.MAV_CMD_PREFLIGHT_STORAGE, 0.0)[0] == px4.FAILED       # nothing saved yet
    b.send(b.gcs.param_set_encode(1, 1, b"MIS_TAKEOFF_ALT", 3.5, mavlink.MAV_PARAM_TYPE_REAL32))
    assert b.command(mavlink.MAV_CMD_PREFLIGHT_STORAGE, 1.0) == (px4.ACCEPTED, ["parameters saved"])
    assert store.saved["MIS_TAKEOFF_ALT"] == pytest.approx(3.5)
    b.core.set_parameter("MIS_TAKEOFF_ALT", 2.0)
    res, texts = b.command(mavlink.MAV_CMD_PREFLIGHT_STORAGE, 0.0)
    assert res == px4.ACCEPTED and b.core.commander.cfg.takeoff_alt_m == pytest.approx(3.5)
    assert Bench().command(mavlink.MAV_CMD_PREFLIGHT_STORAGE, 1.0)[0] == px4.DENIED   # no --params file


def test_commands_before_and_after_the_estimate():
    b = Bench()
    res, texts = b.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
    assert res == px4.TEMPORARILY_REJECTED and texts == ["arming denied: estimator not ready"]
    assert b.command(12345)[0] == px4.UNSUPPORTED
    assert b.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0.0)[0] == px4.ACCEPTED     # idempotent
    b.fly(1.0)
    assert b.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0) == (px4.ACCEPTED, ["armed"])
    assert b.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)[0] == px4.ACCEPTED     # again: no change
    hb = [m for m in b.fly(1.0) if m.get_type() == "HEARTBEAT"]
    assert hb and hb[-1].base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb[-1].custom_mode == px4.custom_mode(4, 3)          # idle shows as AUTO.LOITER
    assert b.command(mavlink.MAV_CMD_NAV_TAKEOFF, *[math.nan] * 7)[0] == px4.ACCEPTED  # NaN: MIS_TAKEOFF_ALT
    assert b.core.commander.mode is Mode.TAKEOFF


def _item(b, seq, n, e, d, cmd=mavlink.MAV_CMD_NAV_WAYPOINT):
    return b.gcs.mission_item_int_encode(1, 1, seq, mavlink.MAV_FRAME_LOCAL_NED, cmd, 0, 1, 0, 0, 0, math.nan,
                                         int(n * 1e4), int(e * 1e4), d)


def test_mission_upload_and_download():
    b = Bench()
    (req,) = b.send(b.gcs.mission_count_encode(1, 1, 2))
    assert req.get_type() == "MISSION_REQUEST_INT" and req.seq == 0
    (req,) = b.send(_item(b, 0, 1.0, 2.0, -2.5))
    assert req.seq == 1
    out = b.send(_item(b, 1, -1.5, 0.5, -3.0))
    (ack,) = [m for m in out if m.get_type() == "MISSION_ACK"]
    assert ack.type == mavlink.MAV_MISSION_ACCEPTED
    mission = b.core.commander.mission
    assert len(mission) == 2 and mission[1].position == pytest.approx((-1.5, 0.5, -3.0))
    (count,) = b.send(b.gcs.mission_request_list_encode(1, 1))
    assert count.count == 2
    (item,) = b.send(b.gcs.mission_request_int_encode(1, 1, 0))
    assert (item.x, item.y, item.z) == (10000, 20000, pytest.approx(-2.5))


def test_mission_upload_is_idempotent_under_duplicates_reordering_and_a_lost_ack():
    b = Bench()
    count = b.gcs.mission_count_encode(1, 1, 2)
    (req,) = b.send(count)
    (again,) = b.send(count)                                       # duplicated: the request again
    assert (req.seq, again.seq) == (0, 0)
    first, second = _item(b, 0, 1.0, 0.0, -2.0), _item(b, 1, 2.0, 0.0, -2.0)
    assert b.send(second) == []                                     # overtook item 0: ignored
    (req,) = b.send(first)
    assert req.seq == 1
    assert b.send(first) == []                                      # item 0 duplicated: harmless
    (req,) = b.send(count)                                          # a late copy of the count:
    assert req.seq == 1                                             # the transfer goes on
    (ack,) = [m for m in b.send(second) if m.get_type() == "MISSION_ACK"]
    assert ack.type == mavlink.MAV_MISSION_ACCEPTED
    (ack2,) = [m for m in b.send(second) if m.get_type() == "MISSION_ACK"]   # our ACK was lost: again
    assert ack2.type == mavlink.MAV_MISSION_ACCEPTED
    mission = b.core.commander.mission
    assert [w.position for w in mission] == [pytest.approx((1.0, 0.0, -2.0)), pytest.approx((2.0, 0.0, -2.0))]
    value = b.send(b.gcs.param_set_encode(1, 1, b"MPC_XY_CRUISE", 3.0, mavlink.MAV_PARAM_TYPE_REAL32))
    again = b.send(b.gcs.param_set_encode(1, 1, b"MPC_XY_CRUISE", 3.0, mavlink.MAV_PARAM_TYPE_REAL32))
    assert [m.param_value for m in value + again] == [3.0, 3.0]      # a repeated PARAM_SET: same answer
    assert b.core.params.values["MPC_XY_CRUISE"] == 3.0


def test_mission_upload_retries_on_simulated_time_then_cancels():
    b = Bench()
    from autopilot.mavlink.missions import MISSION_RETRIES, MISSION_RETRY_S

    b.send(b.gcs.mission_count_encode(1, 1, 3))                 # then silence
    got = b.fly((MISSION_RETRIES + 1) * MISSION_RETRY_S + 0.2, heartbeat=False)
    requests = [m for m in got if m.get_type() == "MISSION_REQUEST_INT"]
    acks = [m for m in got if m.get_type() == "MISSION_ACK"]
    assert (MISSION_RETRIES, MISSION_RETRY_S) == (30, 0.5)
    assert len(requests) == 30 and {m.seq for m in requests} == {0}         # every 0.5 s of sim time
    assert len(acks) == 1 and acks[0].type == mavlink.MAV_MISSION_OPERATION_CANCELLED
    assert "mission upload timed out" in _texts(got)


def test_gcs_link_loss_is_off_by_default_as_in_px4_sitl():
    b = Bench()
    assert b.core.params.values["NAV_DLL_ACT"] == 0
    b.fly(1.0)
    b.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
    b.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 2.5)
    got = b.fly(b.core.commander.cfg.gcs_loss_s + b.core.commander.cfg.gcs_loss_land_s + 1.0, heartbeat=False)
    assert not any("link lost" in t for t in _texts(got))
    assert b.core.commander.mode in (Mode.TAKEOFF, Mode.HOLD)


def test_gcs_link_loss_on_the_ground_is_said_without_an_action():
    """Disarmed on the ground nothing holds or returns: the vehicle says the link is lost (a
    warning, as PX4's "connection to ground station lost"), not that it holds (it said so)."""
    b = Bench()
    assert b.core.set_parameter("NAV_DLL_ACT", 2) == ""
    b.fly(1.0)
    cfg = b.core.commander.cfg
    got = b.fly(cfg.gcs_loss_s + cfg.gcs_loss_land_s + 1.0, heartbeat=False)
    lost = [m for m in got if m.get_type() == "STATUSTEXT" and "link lost" in m.text]
    assert [(m.text, m.severity) for m in lost] == [("ground station link lost", mavlink.MAV_SEVERITY_WARNING)]
    assert b.core.commander.mode is Mode.DISARMED


@pytest.mark.parametrize("action, then, text", [(3, (Mode.LAND, Mode.DISARMED), "landing"),
                                                (2, (Mode.RTL,), "returning")])
def test_gcs_link_loss_holds_then_acts_on_simulated_time(action, then, text):
    b = Bench()
    assert b.core.set_parameter("NAV_DLL_ACT", action) == ""        # a user turns it on by parameter
    b.fly(1.0)
    b.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
    b.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 2.5)
    b.fly(0.5)
    assert b.core.commander.mode is Mode.TAKEOFF
    t_last_hb = (b.t_us - 4000) // 1_000_000 * 1.0              # the last heartbeat the GCS sent
    got = b.fly(b.core.commander.cfg.gcs_loss_s + 0.2, heartbeat=False)
    assert b.core.commander.mode is Mode.HOLD
    assert "ground station link lost: holding" in _texts(got)
    assert b.t_us * 1e-6 - t_last_hb >= b.core.commander.cfg.gcs_loss_s
    got = b.fly(b.core.commander.cfg.gcs_loss_land_s + 0.2, heartbeat=False)
    assert f"ground station link lost: {text}" in _texts(got)
    assert b.core.commander.mode in then


def test_a_mode_chosen_during_a_gcs_link_loss_is_a_takeover_the_failsafe_does_not_undo():
    """Link lost, the vehicle holds; the user takes it over in OFFBOARD (its commands and
    setpoints arrive, its heartbeats do not: the link is still "lost"): the failsafe's return
    does not follow ``NAV_DLL_ACT``'s delay later (it escalates from its own hold only), and
    nothing more is said of the link. Before, the vehicle went to RTL under the OFFBOARD it had
    accepted (seen over the SITL as "the vehicle left offboard (now rtl)" after a blackout)."""
    b = Bench()
    assert b.core.set_parameter("NAV_DLL_ACT", 2) == ""
    b.fly(1.0)
    b.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
    b.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 2.5)
    cfg = b.core.commander.cfg
    got = b.fly(cfg.gcs_loss_s + 0.2, heartbeat=False)
    assert b.core.commander.mode is Mode.HOLD and "ground station link lost: holding" in _texts(got)
    setpoint = b.gcs.set_position_target_local_ned_encode(0, 1, 1, mavlink.MAV_FRAME_LOCAL_NED, 0b0000_1111_1111_1000,
                                                          0.0, 0.0, -2.5, 0, 0, 0, 0, 0, 0, 0, 0)

    def stream(seconds):
        out = []
        for _ in range(int(round(seconds / 0.02))):
            b.send(setpoint)
            out += b.fly(0.02, heartbeat=False)
        return out
    stream(0.5)
    result, _ = b.command(mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 6)  # PX4 OFFBOARD
    assert result == mavlink.MAV_RESULT_ACCEPTED and b.core.commander.mode is Mode.OFFBOARD
    got = stream(cfg.gcs_loss_land_s + 0.5)
    assert b.core.commander.mode is Mode.OFFBOARD
    assert not any("link lost" in t for t in _texts(got)), _texts(got)


def test_foreign_targets_and_unknown_messages_are_dropped():
    b = Bench()
    assert b.send(b.gcs.command_long_encode(9, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)) == []
    assert b.send(b.gcs.system_time_encode(0, 0)) == []
    assert b.link.dropped == 2
    assert b.core.commander.mode is Mode.DISARMED


def test_inject_failure_needs_sys_failure_en_and_names_what_is_out():
    b = Bench()
    M = mavlink
    servo_stuck = (M.FAILURE_UNIT_SYSTEM_SERVO, M.FAILURE_TYPE_STUCK, 2, 5.0)
    res, texts = b.command(M.MAV_CMD_INJECT_FAILURE, *servo_stuck)
    assert res == M.MAV_RESULT_DENIED and any("SYS_FAILURE_EN 0" in t for t in texts)
    assert b.core.faults == [] and b.core.injected == []                    # nothing changed
    assert b.core.set_parameter("SYS_FAILURE_EN", 1) == ""
    res, texts = b.command(M.MAV_CMD_INJECT_FAILURE, M.FAILURE_UNIT_SENSOR_GYRO, M.FAILURE_TYPE_OFF, 1)
    assert res == M.MAV_RESULT_UNSUPPORTED and any("not simulated" in t for t in texts)
    res, texts = b.command(M.MAV_CMD_INJECT_FAILURE, M.FAILURE_UNIT_SYSTEM_MOTOR, M.FAILURE_TYPE_OFF, 7)
    assert res == M.MAV_RESULT_DENIED and any("motor instance 7 not in 1-4" in t for t in texts)
    res, texts = b.command(M.MAV_CMD_INJECT_FAILURE, M.FAILURE_UNIT_SYSTEM_SERVO, M.FAILURE_TYPE_STUCK, 2, 95.0)
    assert res == M.MAV_RESULT_DENIED and any("moves in [-80, 80] deg" in t for t in texts)
    assert b.core.faults == []
    res, _ = b.command(M.MAV_CMD_INJECT_FAILURE, *servo_stuck)
    assert res == M.MAV_RESULT_ACCEPTED
    (fault,) = b.core.faults
    assert (fault.unit, fault.index, fault.kind, fault.value) == ("servo", 1, "stuck", pytest.approx(math.radians(5)))
    assert b.core.injected == [fault]                         # for the shell to forward to the physics
    assert b.core.alloc.held_tilt == {1: pytest.approx(math.radians(5))}
    # the whole STATUSTEXT, over 50 bytes: MAVLink 2 chunks with one id
    b.sent.clear()
    b.core.announce_fault(fault)
    b.link.statustexts()
    chunks = [m for m in b.received() if m.get_type() == "STATUSTEXT"]
    assert len(chunks) >= 2 and len({m.id for m in chunks}) == 1 and chunks[0].id != 0
    text = "".join(m.text for m in sorted(chunks, key=lambda m: m.chunk_seq))
    assert text == "servo 2 stuck 5deg: servo 2 (stuck at 5.0 deg): 7 actuators left, every axis, attitude held " \
                   "level: allocation re-solved"
    # every motor at once (instance 0), as PX4
    res, _ = b.command(M.MAV_CMD_INJECT_FAILURE, M.FAILURE_UNIT_SYSTEM_MOTOR, M.FAILURE_TYPE_OK, 0)
    assert res == M.MAV_RESULT_ACCEPTED and [f.index for f in b.core.faults[-4:]] == [0, 1, 2, 3]


def test_a_truncated_frame_in_one_datagram_does_not_take_the_next_datagrams_frame():
    """A datagram with a cut frame (corrupted, hostile) leaves nothing behind: the command in the
    next datagram is parsed whole (found by the fuzz test: an arm lost after a junk datagram)."""
    mav, rx = packer(255, 190), parser()
    frame = mav.command_long_encode(1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0).pack(mav)
    assert parse_datagram(rx, frame[:7]) == ([], 0)
    good, bad = parse_datagram(rx, frame)
    assert bad == 0 and [(m.get_type(), m.command, m.param1) for m in good] == [("COMMAND_LONG", 400, 1.0)]


def test_manual_control_sets_the_sticks_on_px4s_scale():
    b = Bench()
    b.send(b.gcs.manual_control_encode(1, 500, -250, 1000, 32767, 0))         # r not given: centred
    assert b.core.commander.sticks == (0.5, -0.25, 1.0, 0.0)
    b.send(b.gcs.manual_control_encode(1, 32767, 32767, 32767, -1000, 0))     # z not given: throttle centred
    assert b.core.commander.sticks == (0.0, 0.0, 0.5, -1.0)
    out = b.send(b.gcs.manual_control_encode(1, 2000, 0, 500, 0, 0))          # out of range: refused
    assert b.core.commander.sticks == (0.0, 0.0, 0.5, -1.0)
    assert _texts(out + b.fly(0.01)) == ["manual control: sticks out of range"]
    b.send(b.gcs.manual_control_encode(7, 0, 0, 0, 0, 0))                      # for another vehicle
    assert b.core.commander.sticks == (0.0, 0.0, 0.5, -1.0)


def test_request_message_answers_as_px4_without_a_statustext():
    b = Bench()
    ask = lambda msg_id: b.send(b.gcs.command_long_encode(1, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0, msg_id,  # noqa: E731
                                                           0, 0, 0, 0, 0, 0))
    for msg_id, result in ((mavlink.MAVLINK_MSG_ID_HOME_POSITION, mavlink.MAV_RESULT_TEMPORARILY_REJECTED),
                           (mavlink.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN, mavlink.MAV_RESULT_TEMPORARILY_REJECTED),
                           (mavlink.MAVLINK_MSG_ID_CAMERA_INFORMATION, mavlink.MAV_RESULT_UNSUPPORTED),
                           (mavlink.MAVLINK_MSG_ID_FLIGHT_INFORMATION, mavlink.MAV_RESULT_ACCEPTED),
                           (mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION, mavlink.MAV_RESULT_ACCEPTED)):
        out = ask(msg_id)
        (ack,) = [m for m in out if m.get_type() == "COMMAND_ACK"]
        assert ack.result == result, msg_id
        assert _texts(out + b.fly(0.01, heartbeat=False)) == [], msg_id
    (info,) = [m for m in ask(mavlink.MAVLINK_MSG_ID_FLIGHT_INFORMATION) if m.get_type() == "FLIGHT_INFORMATION"]
    assert info.flight_uuid == 0 and info.arming_time_utc == 0               # no arming yet; no UTC here


def test_any_message_the_vehicle_builds_can_be_streamed_at_an_interval():
    b = Bench()
    ask = lambda msg_id, us: [m for m in b.send(b.gcs.command_long_encode(  # noqa: E731
        1, 1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0, msg_id, us, 0, 0, 0, 0, 0)) if m.get_type() == "COMMAND_ACK"]
    (ack,) = ask(mavlink.MAVLINK_MSG_ID_FLIGHT_INFORMATION, 1_000_000)      # MAVSDK's info plugin: 1 Hz
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    got = [m for m in b.fly(3.0) if m.get_type() == "FLIGHT_INFORMATION"]
    assert len(got) in (3, 4)
    (ack,) = ask(mavlink.MAVLINK_MSG_ID_CAMERA_INFORMATION, 1_000_000)
    assert ack.result == mavlink.MAV_RESULT_UNSUPPORTED
    (ack,) = ask(mavlink.MAVLINK_MSG_ID_FLIGHT_INFORMATION, 0)               # back to its default: off
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    assert [m for m in b.fly(2.0) if m.get_type() == "FLIGHT_INFORMATION"] == []
