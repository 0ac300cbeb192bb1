"""PX4's events protocol and the health-and-arming-check report, in memory: the events metadata
(libevents' schema) decodes what the link sends, the report is the commander's checks (the ones
that refuse an arm), lost events are served again or answered with RESPONSE_EVENT_ERROR, and a
GPS failure injected shows in the report and clears."""

import json
import math
import struct

import numpy as np

from autopilot.estimator import MAG_NED, ImuSample, PositionSample
from autopilot.mavlink import hil, px4
from autopilot.mavlink.dialect import mavlink as M
from autopilot.mavlink.events import COMPONENT, HISTORY, events_metadata
from autopilot.modes import Mode
from autopilot.modes.checks import CHECKS, MODE_GROUPS
from test_gcs_link import Bench

_FORMATS = {"uint8_t": "B", "int8_t": "b", "uint16_t": "H", "int16_t": "h", "uint32_t": "I", "int32_t": "i",
            "float": "f"}


class Decoder:
    """What a receiver (libevents' parser) makes of EVENTs with the vehicle's metadata."""

    def __init__(self):
        doc = json.loads(json.dumps(events_metadata()))              # as it goes over FTP
        assert doc["version"] == 2
        (cid, comp), = doc["components"].items()
        self.comp = comp
        self.enums = comp["enums"]
        self.events = {}
        for group, g in comp["event_groups"].items():
            for sub, e in g["events"].items():
                assert int(sub) < 1 << 24 and e["message"]
                self.events[int(cid) << 24 | int(sub)] = (group, e)

    def decode(self, msg) -> tuple[str, str, dict]:
        group, e = self.events[msg.id]
        raw, out, at = bytes(msg.arguments), {}, 0
        for a in e["arguments"]:
            kind = a["type"]
            kind = self.enums[kind]["type"] if kind in self.enums else kind
            (out[a["name"]],) = struct.unpack_from("<" + _FORMATS[kind], raw, at)
            at += struct.calcsize(_FORMATS[kind])
        return group, e["name"], out

    def bits(self, enum: str, mask: int) -> set[str]:
        return {v["name"] for k, v in self.enums[enum]["entries"].items() if mask & int(k)}


def _events(msgs):
    return [m for m in msgs if m.get_type() == "EVENT"]


def _report(dec: Decoder, events) -> dict:
    """The last whole report among ``events`` (arming summary, checks, health summary)."""
    names = [dec.decode(e)[1] for e in events]
    start = max(i for i, n in enumerate(names) if n == "arming_check_summary")
    end = names.index("health_summary", start)
    _, _, arming = dec.decode(events[start])
    _, _, health = dec.decode(events[end])
    checks = {}
    for e in events[start + 1:end]:
        group, name, args = dec.decode(e)
        assert group == "arming_check" and e.log_levels in (0x33, 0x44)
        checks[name.removeprefix("check_")] = (dec.bits("navigation_mode_group_t", args["modes"]),
                                               args["health_component_index"])
    return {"can_arm": dec.bits("navigation_mode_group_t", arming["can_arm"]),
            "arming_error": dec.bits("health_component_t", arming["error"]), "checks": checks,
            "present": dec.bits("health_component_t", health["is_present"]),
            "error": dec.bits("health_component_t", health["error"]),
            "warning": dec.bits("health_component_t", health["warning"])}


def _fly_with_gps(b: Bench, seconds: float) -> list:
    """:meth:`Bench.fly` with a GNSS fix at 10 Hz beside the position samples."""
    got = []
    g = b.core.g
    for _ in range(int(round(seconds * 250))):
        t = b.t_us * 1e-6
        imu = ImuSample(t, np.array([0.0, 0.0, -g]), np.zeros(3), np.array(MAG_NED))
        pos = PositionSample(t, np.zeros(3), np.zeros(3)) if b.t_us % 20_000 == 0 else None
        fix = (hil.GpsFrame(b.t_us, 3, 473977420, 85455940, 488_000, np.zeros(3), 0.6, 1.0, 12)
               if b.t_us % 100_000 == 0 else None)
        b.core.step(b.t_us, imu, pos, gps=fix)
        b.link.telemetry(b.t_us)
        got += b.received()
        b.t_us += 4000
    return got


def test_the_metadata_is_libevents_schema_with_every_check_and_every_mode_in_a_group():
    dec = Decoder()
    names = {e["name"] for _, e in dec.events.values()}
    assert names == {"arming_check_summary", "health_summary"} | {"check_" + k for k in CHECKS}
    assert len(dec.events) == len(names)                               # distinct ids
    assert all(i >> 24 == COMPONENT for i in dec.events)
    for enum in dec.enums.values():                                    # the C++ parser needs every description
        assert enum["is_bitfield"] and all(v["description"] for v in enum["entries"].values())
    groups = dec.comp["navigation_mode_groups"]["groups"]
    assert [int(k) for k in groups] == list(range(len(MODE_GROUPS)))
    every = [c for modes in groups.values() for c in modes]
    assert sorted(every) == sorted({px4.custom_mode_of(m) for m in Mode})   # each shown mode once
    assert px4.custom_mode_of(Mode.POSCTL) in groups[str(MODE_GROUPS.index("manual"))]
    assert dec.comp["supported_protocols"] == ["health_and_arming_check"]


def test_the_report_is_the_checks_that_refuse_an_arm_and_it_follows_the_vehicle():
    b = Bench()
    dec = Decoder()
    b.core.step(0, ImuSample(0.0, np.array([0.0, 0.0, -b.core.g]), np.zeros(3), np.array(MAG_NED)))
    res, texts = b.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert res == M.MAV_RESULT_TEMPORARILY_REJECTED and texts == ["arming denied: estimator not ready"]
    res, _ = b.command(M.MAV_CMD_RUN_PREARM_CHECKS)
    assert res == M.MAV_RESULT_ACCEPTED
    b.link.telemetry(b.t_us)
    first = _events(b.received())
    r = _report(dec, first)
    assert r["can_arm"] == set() and r["arming_error"] == {"local_position_estimate"}
    assert r["checks"]["estimator_not_ready"] == (set(MODE_GROUPS), 6)     # local_position_estimate: bit 6
    assert r["checks"]["no_manual_control"] == ({"manual"}, 0) and "no_offboard_setpoints" in r["checks"]
    assert "local_position_estimate" in r["error"] and "remote_control" not in r["present"]
    assert {"gyro", "accel", "gps"} <= r["present"] and "battery" not in r["present"]   # no battery frame yet
    got = b.fly(3.0)                                                   # the estimate converges
    r = _report(dec, _events(got))
    assert r["can_arm"] == {"auto"} and r["arming_error"] == set()
    assert r["error"] == {"gps"}                                       # present, and never a fix here
    assert set(r["checks"]) == {"no_manual_control", "no_offboard_setpoints"}
    seqs = [e.sequence for e in first + _events(got)]
    assert seqs == list(range(len(seqs)))                              # one sequence, no gap
    (cur,) = [m for m in got if m.get_type() == "CURRENT_EVENT_SEQUENCE"][-1:]
    assert cur.sequence == seqs[-1]
    assert b.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)[0] == M.MAV_RESULT_ACCEPTED    # as the report said
    # a manual-control stream lifts the manual group's check at the next look (and no other change)
    sticks = []
    for _ in range(8):                                                 # a 10 Hz stream for 0.8 s
        b.send(b.gcs.manual_control_encode(1, 0, 0, 500, 0, 0))
        sticks += _events(b.fly(0.1))
    r = _report(dec, sticks)
    assert set(r["checks"]) == {"no_offboard_setpoints"} and r["can_arm"] == {"auto", "manual"}
    assert "remote_control" in r["present"]


def test_a_lost_event_is_served_again_and_one_too_old_gets_the_protocol_error():
    b = Bench()
    got = _events(b.fly(2.0))
    for _ in range(HISTORY // 3 + 2):                                  # reports until the first are gone
        b.command(M.MAV_CMD_RUN_PREARM_CHECKS)
        got += _events(b.fly(0.004))
    last = got[-1].sequence
    assert last >= HISTORY
    (again,) = b.send(b.gcs.request_event_encode(1, 1, last - 1, last - 1))
    assert again.get_type() == "EVENT" and again.get_msgbuf() == got[-2].get_msgbuf()     # the same bytes
    both = b.send(b.gcs.request_event_encode(1, 1, last - 1, last))
    assert [m.sequence for m in both] == [last - 1, last]
    (err,) = b.send(b.gcs.request_event_encode(1, 1, 0, 0))
    assert err.get_type() == "RESPONSE_EVENT_ERROR" and (err.target_system, err.target_component) == (255, 190)
    assert (err.sequence, err.sequence_oldest_available, err.reason) == (0, last - HISTORY + 1, 0)
    assert b.send(b.gcs.request_event_encode(9, 1, 0, 0)) == []          # another vehicle's: dropped


def test_a_gps_failure_shows_in_the_report_and_clears_behind_sys_failure_en():
    b = Bench()
    dec = Decoder()
    r = _report(dec, _events(_fly_with_gps(b, 3.0)))
    assert {"gps", "global_position_estimate"} <= r["present"] and "gps" not in r["error"]
    res, texts = b.command(M.MAV_CMD_INJECT_FAILURE, M.FAILURE_UNIT_SENSOR_GPS, M.FAILURE_TYPE_OFF, 0)
    assert res == M.MAV_RESULT_DENIED and not b.core.gps_failed                # SYS_FAILURE_EN 0
    set_ = b.send(b.gcs.param_set_encode(1, 1, b"SYS_FAILURE_EN", struct.unpack("<f", struct.pack("<i", 1))[0],
                                         M.MAV_PARAM_TYPE_INT32))
    assert [m.get_type() for m in set_] == ["PARAM_VALUE"]
    b.link.telemetry(b.t_us)                                           # and to every station, as PX4
    (again,) = [m for m in b.received() if m.get_type() == "PARAM_VALUE"]
    assert again.param_id == "SYS_FAILURE_EN" and again.get_msgbuf() == set_[0].get_msgbuf()
    for bad, why in (((M.FAILURE_TYPE_STUCK, 0), M.MAV_RESULT_UNSUPPORTED), ((M.FAILURE_TYPE_OFF, 2),
                                                                             M.MAV_RESULT_DENIED)):
        assert b.command(M.MAV_CMD_INJECT_FAILURE, M.FAILURE_UNIT_SENSOR_GPS, *bad)[0] == why
    res, texts = b.command(M.MAV_CMD_INJECT_FAILURE, M.FAILURE_UNIT_SENSOR_GPS, M.FAILURE_TYPE_OFF, 0)
    assert res == M.MAV_RESULT_ACCEPTED and texts == ["GPS failure injected: receiver off"]
    fixes = b.core.nav.fixes
    r = _report(dec, _events(_fly_with_gps(b, 1.0)))
    assert b.core.nav.fixes == fixes and r["error"] == {"gps"}              # no fix taken since
    b.command(M.MAV_CMD_INJECT_FAILURE, M.FAILURE_UNIT_SENSOR_GPS, M.FAILURE_TYPE_OK, 0)
    r = _report(dec, _events(_fly_with_gps(b, 1.0)))
    assert b.core.nav.fixes > fixes and r["error"] == set()
    assert math.isclose(b.core.nav.last_fix.time_usec * 1e-6, b.t_us * 1e-6, abs_tol=0.11)
