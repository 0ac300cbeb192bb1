"""The ULog writer (``params.ulog``) and the flight log (``autopilot.logger``), read back with
pyulog: formats, information, parameters and their changes, samples to their type's
resolution, logged texts, a file cut at any byte, and a flight core's topics at their rates."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest
from pyulog import ULog

from autopilot.logger import release_number
from params.ulog import FLUSH_BYTES, MAGIC, SYNC_MAGIC, Topic, UlogWriter, info_message, last_timestamp

POS = Topic("vehicle_local_position", (("float", "x"), ("float", "y"), ("double", "lat"), ("bool", "ok"),
                                       ("uint8_t", "n"), ("float", "q", 4)))
STATUS = Topic("vehicle_status", (("uint8_t", "nav_state"),))


def _log(tmp_path, n=5, **kw):
    path = str(tmp_path / "x.ulg")
    w = UlogWriter(path, [POS, STATUS], {"sys_name": "tiltsitl", "ver_sw": "0.1.0", "time_ref_utc": 0},
                   {"MPC_XY_VEL_MAX": 12.0, "NAV_DLL_ACT": 0}, **kw)
    for k in range(n):
        w.data(POS, 20_000 * k, 0.1 * k, -0.25 * k, 47.397742 + 1e-9 * k, k % 2 == 0, k, 1.0, 0.0, 0.0, 0.5 * k)
    w.text(6, 40_000, "takeoff: climbing to 2.5 m")
    w.data(STATUS, 50_000, 4)
    w.parameter("NAV_DLL_ACT", 2)
    w.sync()
    w.data(STATUS, 90_000, 5)
    return w, path


def test_pyulog_reads_the_formats_info_parameters_samples_and_texts(tmp_path):
    w, path = _log(tmp_path)
    w.close()
    raw = open(path, "rb").read()
    assert raw[:7] == MAGIC and raw[7] == 1 and struct.unpack("<Q", raw[8:16])[0] == 0
    u = ULog(path)
    assert u.msg_info_dict["sys_name"] == "tiltsitl" and u.msg_info_dict["ver_sw"] == "0.1.0"
    assert u.msg_info_dict["time_ref_utc"] == 0
    assert u.initial_parameters["NAV_DLL_ACT"] == 0 and u.initial_parameters["MPC_XY_VEL_MAX"] == 12.0
    assert [(name, value) for _, name, value in u.changed_parameters] == [("NAV_DLL_ACT", 2)]
    pos = u.get_dataset("vehicle_local_position").data
    np.testing.assert_array_equal(pos["timestamp"], [0, 20_000, 40_000, 60_000, 80_000])
    np.testing.assert_allclose(pos["x"], [0.0, 0.1, 0.2, 0.3, 0.4], rtol=1e-7)       # float32
    np.testing.assert_allclose(pos["lat"], 47.397742 + 1e-9 * np.arange(5), rtol=0, atol=1e-15)  # double
    np.testing.assert_array_equal(pos["ok"], [1, 0, 1, 0, 1])
    np.testing.assert_array_equal(pos["q[3]"], [0.0, 0.5, 1.0, 1.5, 2.0])
    st = u.get_dataset("vehicle_status").data
    np.testing.assert_array_equal(st["timestamp"], [50_000, 90_000])
    np.testing.assert_array_equal(st["nav_state"], [4, 5])
    (text,) = u.logged_messages
    assert (text.timestamp, text.log_level_str(), text.message) == (40_000, "INFO", "takeoff: climbing to 2.5 m")
    assert not u.file_corruption


def test_a_file_cut_at_any_byte_reads_up_to_its_last_whole_message(tmp_path):
    w, path = _log(tmp_path, n=40)
    w.close()
    raw = open(path, "rb").read()
    whole = ULog(path).get_dataset("vehicle_local_position").data["timestamp"]
    header_end = raw.index(b"vehicle_local_position", raw.index(b"A", 16)) + 30
    for cut in range(header_end, len(raw), 37):
        part = tmp_path / "cut.ulg"
        part.write_bytes(raw[:cut])
        got = ULog(str(part))
        ts = [] if not got.data_list else got.get_dataset("vehicle_local_position").data["timestamp"]
        np.testing.assert_array_equal(ts, whole[:len(ts)])          # a prefix, every sample whole
        assert len(raw) - cut > 400 or len(ts) >= len(whole) - 8


def test_the_last_sample_time_is_read_from_the_tail_alone_and_from_a_cut_file(tmp_path):
    """``last_timestamp`` (a run record's simulated seconds): the latest sample's time from the
    tail's first sync marker on, or from the header for a short file; a cut file's last whole one."""
    w, path = _log(tmp_path, n=5)
    for k in range(200):                                    # after the sync: samples whose bytes hold no marker
        w.data(STATUS, 100_000 + 1000 * k, k % 7)
    w.close()
    raw = open(path, "rb").read()
    assert last_timestamp(path) == 100_000 + 199_000                  # the whole file
    tail = len(raw) - raw.rindex(b"S" + SYNC_MAGIC) + 20
    assert last_timestamp(path, tail=tail) == 299_000                # only the bytes from the last marker
    assert last_timestamp(path, tail=tail - 30) is None              # no marker in the tail: nothing said
    for cut in (len(raw) - 1, len(raw) - 6, len(raw) - 11):       # within the last sample (11 bytes)
        part = tmp_path / "cut.ulg"
        part.write_bytes(raw[:cut])
        assert last_timestamp(str(part), tail=tail) == 298_000 and last_timestamp(str(part)) == 298_000
    (tmp_path / "no.ulg").write_bytes(b"not a log at all")
    assert last_timestamp(str(tmp_path / "no.ulg")) is None and last_timestamp(str(tmp_path / "gone.ulg")) is None


def test_the_file_holds_whole_messages_whenever_the_buffer_is_handed_over(tmp_path):
    path = str(tmp_path / "big.ulg")
    w = UlogWriter(path, [POS], {}, {})
    k = 0
    while w.bytes_written < 3 * FLUSH_BYTES:                   # three hand-overs, nothing closed
        w.data(POS, 1000 * k, float(k), 0.0, 0.0, True, 0, 1.0, 0.0, 0.0, 0.0)
        k += 1
    on_disk = open(path, "rb").read()                           # what a killed process leaves
    assert len(on_disk) == w.bytes_written
    got = ULog(path).get_dataset("vehicle_local_position").data
    assert not ULog(path).file_corruption and len(got["x"]) > 1000
    np.testing.assert_array_equal(got["x"], np.arange(len(got["x"]), dtype=float))
    w.close()
    assert len(ULog(path).get_dataset("vehicle_local_position").data["x"]) == k


def test_bad_names_types_and_values_are_refused(tmp_path):
    from params.errors import BadInput

    with pytest.raises(BadInput, match="must end with .ulg"):
        UlogWriter(str(tmp_path / "x.log"), [POS], {}, {})
    with pytest.raises(ValueError, match="unknown ULog type 'float32'"):
        Topic("t", (("float32", "x"),))
    with pytest.raises(ValueError, match="named twice"):
        UlogWriter(str(tmp_path / "y.ulg"), [POS, POS], {}, {})
    with pytest.raises(TypeError, match="a ULog value is a str, an int or a float"):
        info_message("I", "k", [1])
    w = UlogWriter(str(tmp_path / "z.ulg"), [POS], {}, {})
    with pytest.raises(KeyError, match="not one of this log's formats"):
        w.data(STATUS, 0, 1)
    with pytest.raises(ValueError, match="log level is 0..7"):
        w.text(9, 0, "x")
    w.close()
    assert w.close() == str(tmp_path / "z.ulg")                 # idempotent


def test_release_numbers_are_px4s():
    assert release_number("1.14.3") == (1 << 24) | (14 << 16) | (3 << 8) | 255
    assert release_number("0.1.0") == 65791
    assert release_number("0.1.0.dev3") == 0 and release_number("unknown") == 0


def _flight(tmp_path, seconds=3.0):
    """A flight core flying the hover scenario on its truth, logged by a FlightLogger at the
    sensor rate of 500 Hz (as the SITL's shell does it)."""
    from autopilot.core import FlightCore
    from autopilot.logger import FlightLogger
    from autopilot.mavlink.hil import ActuatorMap
    from autopilot.messages import VehicleState
    from params import load_airframe

    af = load_airframe("tiltarm")
    core = FlightCore(af, "geometric", 250.0, "hover", "truth")
    lg = FlightLogger(str(tmp_path / "flight.ulg"), core, 3, ActuatorMap.of(core.af))
    accel, gyro = np.array([0.0, 0.0, -9.81]), np.zeros(3)
    for k in range(int(seconds * 500) + 1):
        t_us = 2000 * k
        truth = VehicleState(t=t_us * 1e-6, position=np.array([0.01 * k / 500, 0.0, -1.0]), velocity=np.zeros(3),
                             quaternion=np.array([1.0, 0.0, 0.0, 0.0]), angular_velocity=np.zeros(3),
                             acceleration=np.zeros(3))
        core.step(t_us, None, None, truth)
        if k == 700:
            core.set_parameter("MPC_XY_CRUISE", 3.0)
            core.commander.say(__import__("autopilot.modes", fromlist=["Severity"]).Severity.WARNING, "a test text")
            lg.text(*core.commander.messages.pop())
        lg.update(t_us, accel, gyro)
    return lg.close(), core


def test_a_flight_cores_topics_are_px4s_at_their_rates(tmp_path):
    from autopilot.logger import RATES_HZ, TOPICS

    path, core = _flight(tmp_path)
    u = ULog(path)
    names = {d.name for d in u.data_list}
    assert {"vehicle_attitude", "vehicle_local_position", "vehicle_attitude_setpoint", "actuator_motors",
            "actuator_servos", "vehicle_status", "trajectory_setpoint", "vehicle_local_position_setpoint",
            "sensor_combined", "tiltsitl_actuators", "vehicle_local_position_groundtruth",
            "home_position"} <= names <= {t.name for t in TOPICS} | {"tiltsitl_actuators"}
    for name in ("vehicle_attitude", "vehicle_local_position", "actuator_motors", "sensor_combined"):
        ts = u.get_dataset(name).data["timestamp"]
        np.testing.assert_allclose(np.diff(ts), 1e6 / RATES_HZ["fast"])                 # 50 Hz of sim time
    pos = u.get_dataset("vehicle_local_position_groundtruth").data
    np.testing.assert_allclose(pos["x"], 0.01 * pos["timestamp"] * 1e-6, atol=1e-6)     # the truth given
    np.testing.assert_allclose(pos["z"], -1.0)
    mot = u.get_dataset("actuator_motors").data
    last = [mot[f"control[{i}]"][-1] for i in range(12)]
    assert all(0.2 < v < 0.9 for v in last[:4]) and all(math.isnan(v) for v in last[4:])   # 4 motors, 0..1
    own = u.get_dataset("tiltsitl_actuators").data
    np.testing.assert_allclose(own["throttle_pct[0]"][-1], 100.0 * mot["control[0]"][-1], rtol=1e-6)
    st = u.get_dataset("vehicle_status").data
    assert st["arming_state"][-1] == 2 and st["nav_state"][-1] == 3 and st["system_id"][-1] == 3   # armed, mission
    assert [(n, v) for _, n, v in u.changed_parameters] == [("MPC_XY_CRUISE", 3.0)]
    assert [(m.log_level_str(), m.message) for m in u.logged_messages] == [("WARNING", "a test text")]
    assert u.msg_info_dict["sys_name"] == "tiltsitl" and u.msg_info_dict["sys_airframe"] == "tiltarm"
    assert u.initial_parameters["MPC_XY_CRUISE"] == core.params.spec("MPC_XY_CRUISE").default


def _rrd_rows(path) -> dict:
    from rerun.chunk import RrdReader

    rows: dict[str, list] = {}
    for chunk in RrdReader(path).stream():
        rows.setdefault(chunk.entity_path, []).append(chunk)
    return rows


def _series(chunks) -> tuple[np.ndarray, np.ndarray]:
    t, v = [], []
    for c in chunks:
        rb = c.to_record_batch()
        t += list(rb.column("sim_time").cast("int64").to_numpy() / 1e9)
        v += [x[0] for x in rb.column("Scalars:scalars").to_pylist()]
    order = np.argsort(t)
    return np.array(t)[order], np.array(v)[order]


def test_tiltgcs_replays_a_flight_ulog_through_the_live_recorder(tmp_path, capsys):
    from gcs.cli import main as gcs_main

    path, core = _flight(tmp_path)
    out = tmp_path / "f.rrd"
    assert gcs_main(["replay", path, "--rrd", str(out)]) == 0
    assert "drawn as tiltarm" in capsys.readouterr().out
    rows = _rrd_rows(out)
    u = ULog(path)
    lp = u.get_dataset("vehicle_local_position").data
    t, z = _series(rows["/telemetry/position/d"])
    np.testing.assert_allclose(t, lp["timestamp"] // 1000 * 1e-3, atol=1e-9)      # time_boot_ms, as a tlog's
    np.testing.assert_allclose(z, lp["z"], atol=1e-7)
    own = u.get_dataset("tiltsitl_actuators").data
    names = [r.name for r in core.af.rotors]
    for i, name in enumerate(names):
        _, thr = _series(rows[f"/telemetry/throttle_pct/{name}"])
        np.testing.assert_allclose(thr, own[f"throttle_pct[{i}]"], rtol=1e-6)
        _, tilt = _series(rows[f"/telemetry/tilt_deg/{name}"])
        np.testing.assert_allclose(tilt, np.degrees(own[f"tilt_cmd_rad[{i}]"]), rtol=1e-5, atol=1e-6)
        assert f"/telemetry/rotor_speed_rad_s/{name}" in rows
    for entity in ("/world/vehicle", "/world/setpoint", "/telemetry/attitude_deg/roll_setpoint",
                   "/telemetry/position_error_m", "/events"):
        assert entity in rows, entity


def test_a_px4_ulog_replays_with_px4s_topics_alone(tmp_path, capsys):
    """A PX4 flight's log (PX4's topics, no tiltsitl topic, no airframe key): the estimate, the
    setpoint and the motors (actuator_motors' 0..1 as %), the modes from vehicle_status."""
    from gcs.cli import main as gcs_main
    from autopilot.logger import ACTUATOR_MOTORS, ATTITUDE, LOCAL_POSITION, POSITION_SETPOINT, VEHICLE_STATUS

    path = str(tmp_path / "px4.ulg")
    w = UlogWriter(path, [LOCAL_POSITION, ATTITUDE, POSITION_SETPOINT, ACTUATOR_MOTORS, VEHICLE_STATUS],
                   {"sys_name": "PX4", "ver_hw": "PX4_SITL"}, {})
    nan = math.nan
    for k in range(100):
        t = 10_000 * k
        w.data(LOCAL_POSITION, t, t, True, True, True, True, 0.01 * k, 0.0, -2.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
               0.0, False, False, 0, nan, nan, nan, nan, nan, nan, nan)
        w.data(ATTITUDE, t, t, 1.0, 0.0, 0.0, 0.0, nan, nan, nan, nan, 0)
        w.data(POSITION_SETPOINT, t, 1.0, 0.0, -2.0, *(0.0,) * 11)
        w.data(ACTUATOR_MOTORS, t, t, 0, 0.5, 0.6, 0.7, 0.8, *(nan,) * 8)
        if k % 50 == 0:
            w.data(VEHICLE_STATUS, t, 0, 0, 2, 4 if k else 17, t, 2, False, 2, 1, 1, False, False)
    w.text(4, 500_000, "a warning")
    w.close()
    out = tmp_path / "px4.rrd"
    assert gcs_main(["replay", path, "-o", str(out)]) == 0
    assert "drawn as tiltarm" in capsys.readouterr().out
    rows = _rrd_rows(out)
    _, n = _series(rows["/telemetry/position/n"])
    np.testing.assert_allclose(n, 0.01 * np.arange(100), atol=1e-6)
    _, thr = _series(rows["/telemetry/throttle_pct/m3"])
    np.testing.assert_allclose(thr, 70.0, rtol=1e-6)
    _, sp = _series(rows["/telemetry/position/n_setpoint"])
    np.testing.assert_allclose(sp, 1.0)
    events = [e for c in rows["/events"] for e in c.to_record_batch().to_pylist()]
    text = str(events)
    assert "AUTO.TAKEOFF" in text and "AUTO.LOITER" in text and "a warning" in text


def test_replay_refuses_what_is_not_a_readable_ulog(tmp_path, capsys):
    from gcs.cli import main as gcs_main

    bad = tmp_path / "bad.ulg"
    bad.write_bytes(b"not a log at all")
    assert gcs_main(["replay", str(bad)]) == 2
    assert "cannot replay it" in capsys.readouterr().err
    empty = str(tmp_path / "empty.ulg")
    UlogWriter(empty, [STATUS], {}, {}).close()
    assert gcs_main(["replay", empty]) == 2
    err = capsys.readouterr().err
    assert "a ULog without any of vehicle_local_position" in err and "Traceback" not in err
