"""MAVLink telemetry -> Rerun recording (gcs.telemetry), read back with rerun.chunk.RrdReader."""

import math
import random

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from autopilot.mavlink.px4 import mode_name
from autopilot.rotation import euler_to_quats, quat_angle, quats_to_euler, quats_to_rots
from gcs.telemetry import PathLine, TelemetryRecorder, record_messages, thrust_directions, thrust_scale_m_per_n
from params import load_airframe

RATE_HZ = 50
SECONDS = 10.0
N = int(RATE_HZ * SECONDS)
OMEGA = 2 * math.pi / SECONDS
SP_OFFSET = (0.3, 0.4, 0.0)                          # setpoint - estimate: 0.5 m
ROLL_EST, ROLL_SP, PITCH = math.radians(10), math.radians(15), math.radians(3)


@pytest.fixture(scope="module")
def af():
    return load_airframe("tiltarm")


class EscStatus:
    """ESC_STATUS (id 291) stand-in: not in the common dialect bundled with pymavlink 2.4.50."""

    def __init__(self, index, time_usec, rpm):
        self.index, self.time_usec, self.rpm = index, time_usec, list(rpm)
        self.voltage, self.current = [0.0] * 4, [0.0] * 4

    def get_type(self):
        return "ESC_STATUS"


_TX = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
_RX = mavlink.MAVLink(None)


def _wire(m):
    """Round trip through the wire format (float32 fields, decoded strings)."""
    out = _RX.parse_buffer(m.pack(_TX))
    assert out and len(out) == 1
    return out[0]


def _hover_rad_s(af):
    return math.sqrt(af.weight_n / (af.n_rotors * af.rotors[0].thrust_coef_n_s2))


def speeds_rad_s(af):
    """The rotor speeds of every tick: hover + 10 rad/s x index (ESC_STATUS: rounded rpm)."""
    return [_hover_rad_s(af) + 10 * i for i in range(4)]


def esc_rpm(af):
    return [round(w * 60 / (2 * math.pi)) for w in speeds_rad_s(af)]


def tilts_at(t):
    return [0.3 * math.sin(2 * math.pi * t / 5 + j) for j in range(4)]


def tick(af, k, rate=RATE_HZ, nan=None, speeds="aos"):
    """The messages of one telemetry tick k as the flight stack sends them (ATTITUDE too; the
    rotor speeds in ACTUATOR_OUTPUT_STATUS[8:12]) or with ESC_STATUS (``speeds="esc"``, before
    the actuators, or ``"both"``); the estimate before the setpoint."""
    ms = round(k * 1000 / rate)
    t = ms / 1000
    n, e, d = 2 * math.cos(OMEGA * t), 2 * math.sin(OMEGA * t), -2.5
    yaw = math.atan2(math.sin(OMEGA * t + math.pi / 2), math.cos(OMEGA * t + math.pi / 2))
    q = euler_to_quats(ROLL_EST, PITCH, yaw)
    qd = euler_to_quats(ROLL_SP, PITCH, yaw)
    x = math.nan if nan == "x" else n
    if nan == "q":
        q = [math.nan] * 4
    tilts = tilts_at(t)
    if nan == "tilt":
        tilts[1] = math.nan
    act = [50 + 5 * math.sin(t)] * 4 + tilts + (speeds_rad_s(af) if speeds != "esc" else []) + [0.0] * 32
    eul = quats_to_euler(q)
    out = [
        _wire(_TX.attitude_encode(ms, *eul, 0.0, 0.0, 0.0)),
        _wire(_TX.attitude_quaternion_encode(ms, *q, 0.0, 0.0, 0.0)),
        _wire(_TX.local_position_ned_encode(ms, x, e, d, 0.0, 0.0, 0.0)),
        _wire(_TX.position_target_local_ned_encode(ms, mavlink.MAV_FRAME_LOCAL_NED, 0, n + SP_OFFSET[0],
                                                   e + SP_OFFSET[1], d + SP_OFFSET[2], 0, 0, 0, 0, 0, 0, yaw, 0)),
        _wire(_TX.attitude_target_encode(ms, 0, list(qd), 0.0, 0.0, 0.0, 0.5)),
        _wire(_TX.actuator_output_status_encode(ms * 1000, 8 if speeds == "esc" else 12, act[:32])),
    ]
    if speeds != "aos":
        out.insert(-1, EscStatus(0, ms * 1000, esc_rpm(af)))
    return out


def heartbeat(armed, main, sub):
    base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (mavlink.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
    return _wire(_TX.heartbeat_encode(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4, base,
                                      (main << 16) | (sub << 24), mavlink.MAV_STATE_ACTIVE))


def flight(af, n=N, rate=RATE_HZ, shuffle=None, nan_every=None, extra=(), speeds="aos"):
    msgs = []
    for k in range(n):
        if k % rate == 0:
            s = k // rate
            msgs.append(heartbeat(s >= 1, 4, 2 if s < 2 else 4))
        if k == rate // 2:
            msgs.append(_wire(_TX.statustext_encode(mavlink.MAV_SEVERITY_WARNING, b"low battery")))
        nan = nan_every[0] if nan_every and k % nan_every[1] == 3 else None
        batch = tick(af, k, rate, nan, speeds)
        if shuffle is not None:
            shuffle.shuffle(batch)
        msgs += batch
        msgs += list(extra)
    return msgs


def read_rrd(path):
    """entity path -> list of record batches (pyarrow), from the first recording store."""
    from rerun.chunk import RrdReader

    out: dict[str, list] = {}
    for chunk in RrdReader(path).stream():
        out.setdefault(chunk.entity_path, []).append(chunk.to_record_batch())
    return out


def temporal(ent, path):
    """The chunks on the sim_time timeline (not the static style of a series)."""
    return [rb for rb in ent[path] if "sim_time" in rb.schema.names]


def rows(ent, path):
    return sum(rb.num_rows for rb in temporal(ent, path))


def column(ent, path, name):
    return [v for rb in ent[path] if name in rb.schema.names for v in rb.column(name).to_pylist()]


def times(ent, path):
    return np.concatenate([rb.column("sim_time").cast("int64").to_numpy() / 1e9 for rb in temporal(ent, path)])


def scalars(ent, path):
    t = times(ent, path)
    v = np.array([x[0] for x in column(ent, path, "Scalars:scalars")])
    order = np.argsort(t, kind="stable")
    return t[order], v[order]


SERIES = ([f"/telemetry/position/{a}" for a in "ned"] + ["/telemetry/position_error_m"]
          + [f"/telemetry/attitude_deg/{a}" for a in ("roll", "pitch", "yaw")] + ["/telemetry/attitude_error_deg"]
          + [f"/telemetry/{s}/m{i}" for s in ("throttle_pct", "tilt_deg", "rotor_speed_rad_s") for i in range(1, 5)])


@pytest.fixture(scope="module")
def recorded(af, tmp_path_factory):
    path = tmp_path_factory.mktemp("tel") / "flight.rrd"
    msgs = flight(af)
    counts = record_messages(msgs, af, path)
    return path, read_rrd(path), msgs, counts


# --------------------------------------------------------------------------------------------


def test_every_entity_with_its_row_count(recorded):
    _, ent, _, counts = recorded
    assert counts["LOCAL_POSITION_NED"] == N and counts["ATTITUDE"] == N and counts["HEARTBEAT"] == 10
    for path in SERIES:
        assert rows(ent, path) == N, path
        np.testing.assert_allclose(scalars(ent, path)[0], np.arange(N) / RATE_HZ, atol=1e-9)
        assert len(ent[path]) <= 2 * SECONDS + 2, f"{path}: not batched ({len(ent[path])} chunks)"
    for path in ("/world/vehicle", "/world/vehicle/thrust", "/world/setpoint"):
        assert rows(ent, path) == N, path
        np.testing.assert_allclose(np.sort(times(ent, path)), np.arange(N) / RATE_HZ, atol=1e-9)
    for path in ("/world", "/world/vehicle/body", "/world/vehicle/arms", "/world/setpoint/body"):
        assert path in ent, path
    assert len(column(ent, "/world/vehicle/arms", "LineStrips3D:strips")[0]) == 4
    for path in ("/world/path", "/world/setpoint_path"):
        assert 1 <= rows(ent, path) <= SECONDS + 2
        last = np.argmax(times(ent, path))
        assert len(column(ent, path, "LineStrips3D:strips")[last][0]) == N     # the whole path


def test_poses_are_unit_quaternions_at_the_estimate(recorded):
    _, ent, msgs, _ = recorded
    q = np.array([r[0] for r in column(ent, "/world/vehicle", "Transform3D:quaternion")])
    p = np.array([r[0] for r in column(ent, "/world/vehicle", "Transform3D:translation")])
    t = times(ent, "/world/vehicle")
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-6)
    lpn = {m.time_boot_ms: m for m in msgs if m.get_type() == "LOCAL_POSITION_NED"}
    aq = {m.time_boot_ms: m for m in msgs if m.get_type() == "ATTITUDE_QUATERNION"}
    for k in (0, 137, N - 1):
        j = int(np.argmin(abs(t - k / RATE_HZ)))
        m, a = lpn[20 * k], aq[20 * k]
        np.testing.assert_allclose(p[j], [m.x, m.y, m.z], atol=1e-6)
        np.testing.assert_allclose(q[j], np.array([a.q2, a.q3, a.q4, a.q1]) / math.hypot(a.q1, a.q2, a.q3, a.q4),
                                   atol=1e-6)   # xyzw, the same tick's attitude
    qg = np.array([r[0] for r in column(ent, "/world/setpoint", "Transform3D:quaternion")])
    np.testing.assert_allclose(np.linalg.norm(qg, axis=1), 1.0, atol=1e-6)


def test_thrust_arrows_follow_the_tilts(recorded, af):
    _, ent, msgs, _ = recorded
    vec = column(ent, "/world/vehicle/thrust", "Arrows3D:vectors")
    org = column(ent, "/world/vehicle/thrust", "Arrows3D:origins")
    t = times(ent, "/world/vehicle/thrust")
    assert all(len(v) == 4 for v in vec) and all(len(o) == 4 for o in org)
    aos = {m.time_usec: m for m in msgs if m.get_type() == "ACTUATOR_OUTPUT_STATUS"}
    hover_share = af.weight_n / 4
    for k in (5, 222, 401):
        j = int(np.argmin(abs(t - k / RATE_HZ)))
        a = aos[20_000 * k].actuator[4:8]                       # tilts of m1..m4 (rad)
        s, c = np.sin(a), np.cos(a)
        # hand-computed t_i = cos(a) t0 + sin(a) (axis x t0) with t0 = -z:
        # m1 axis +x -> +y, m2 axis +y -> -x, m3 axis -x -> -y, m4 axis -y -> +x
        want = np.array([[0, s[0], -c[0]], [-s[1], 0, -c[1]], [0, -s[2], -c[2]], [s[3], 0, -c[3]]])
        v = np.array(vec[j])
        np.testing.assert_allclose(v / np.linalg.norm(v, axis=1)[:, None], want, atol=1e-6)
        omega = np.array(aos[20_000 * k].actuator[8:12])
        length = 0.3 * af.rotors[0].thrust_coef_n_s2 * omega ** 2 / hover_share
        np.testing.assert_allclose(np.linalg.norm(v, axis=1), length, rtol=1e-6)
        np.testing.assert_allclose(org[j], [r.position_m for r in af.rotors], atol=1e-7)
    assert abs(length[0] - 0.3) < 0.01                            # hover thrust ~0.3 m


def test_series_values(recorded):
    _, ent, _, _ = recorded
    np.testing.assert_allclose(scalars(ent, "/telemetry/attitude_error_deg")[1], 5.0, atol=1e-4)
    np.testing.assert_allclose(scalars(ent, "/telemetry/position_error_m")[1], 0.5, atol=1e-5)
    np.testing.assert_allclose(scalars(ent, "/telemetry/attitude_deg/roll")[1], 10.0, atol=1e-4)
    np.testing.assert_allclose(scalars(ent, "/telemetry/attitude_deg/pitch")[1], 3.0, atol=1e-4)
    t, yaw = scalars(ent, "/telemetry/attitude_deg/yaw")
    want = np.degrees(np.arctan2(np.sin(OMEGA * t + np.pi / 2), np.cos(OMEGA * t + np.pi / 2)))
    np.testing.assert_allclose(np.mod(yaw - want + 180, 360) - 180, 0, atol=1e-4)
    t, n = scalars(ent, "/telemetry/position/n")
    np.testing.assert_allclose(n, 2 * np.cos(OMEGA * t), atol=1e-6)
    t, tilt = scalars(ent, "/telemetry/tilt_deg/m3")
    np.testing.assert_allclose(tilt, np.degrees(0.3 * np.sin(2 * np.pi * t / 5 + 2)), atol=1e-5)
    t, w = scalars(ent, "/telemetry/rotor_speed_rad_s/m2")
    np.testing.assert_allclose(w, speeds_rad_s(load_airframe("tiltarm"))[1], rtol=1e-7)


def test_events(recorded):
    _, ent, _, _ = recorded
    text = [v[0] for v in column(ent, "/events", "TextLog:text")]
    level = [v[0] for v in column(ent, "/events", "TextLog:level")]
    t = times(ent, "/events")
    assert text == ["mode AUTO.TAKEOFF", "low battery", "armed", "mode AUTO.MISSION"]
    assert level[1] == "WARN"
    np.testing.assert_allclose(t, [0.0, 0.48, 0.98, 1.98], atol=1e-9)   # the latest sim time seen


def test_blueprint_is_embedded(recorded):
    from rerun.chunk import RrdReader

    path = recorded[0]
    reader = RrdReader(path)
    (bp,) = reader.blueprints()
    views = {}
    for chunk in reader.stream(store=bp):
        names = chunk.to_record_batch().schema.names
        if "ViewBlueprint:space_origin" in names:
            rb = chunk.to_record_batch()
            views[rb.column("ViewBlueprint:space_origin").to_pylist()[0][0]] = \
                rb.column("ViewBlueprint:class_identifier").to_pylist()[0][0]
    assert views == {"world": "3D", "events": "TextLog",
                     **{f"telemetry/{s}": "TimeSeries" for s in
                        ("position", "position_error_m", "attitude_deg", "attitude_error_deg", "throttle_pct",
                         "tilt_deg", "rotor_speed_rad_s")}}


def _blueprint_parts(path):
    """(view origin -> view id, entity path -> record batch) of the recording's one blueprint."""
    from rerun.chunk import RrdReader

    reader = RrdReader(path)
    (bp,) = reader.blueprints()
    parts = {ch.entity_path: ch.to_record_batch() for ch in reader.stream(store=bp)}
    origins = {rb.column("ViewBlueprint:space_origin").to_pylist()[0][0]: p.rsplit("/", 1)[-1]
               for p, rb in parts.items() if "ViewBlueprint:space_origin" in rb.schema.names}
    return origins, parts


def test_blueprint_is_fitted_to_the_flight(recorded):
    """At close: the 3D eye looks at the centre of the flown path from 35 deg above it, every
    time series opens on the whole recording (its x axis), the actuator axes span their range
    while armed and in the air (not the zeros on the ground), the side panels are collapsed."""
    path, ent, msgs, _ = recorded
    origins, parts = _blueprint_parts(path)
    eye = parts[f"/view/{origins['world']}/EyeControls3D"]
    target = np.array(eye.column("EyeControls3D:look_target").to_pylist()[0][0])
    pos = np.array([scalars(ent, f"/telemetry/position/{a}")[1] for a in "ned"]).T
    centre = 0.5 * (pos.min(axis=0) + pos.max(axis=0))
    np.testing.assert_allclose(target, centre, atol=1e-5)
    offset = np.array(eye.column("EyeControls3D:position").to_pylist()[0][0]) - target
    assert math.degrees(math.asin(-offset[2] / np.linalg.norm(offset))) == pytest.approx(35.0, abs=1e-3)
    assert np.linalg.norm(offset) == pytest.approx(1.6 * max(np.ptp(pos, axis=0).max(), 2.0), rel=1e-5)
    for origin, vid in origins.items():
        if origin.startswith("telemetry/"):
            # the x axis opens on the whole flight: first to last sample (ns of sim time)
            view_range = parts[f"/view/{vid}/TimeAxis"].column("TimeAxis:view_range").to_pylist()[0]
            assert view_range == [{"start": 0, "end": round((N - 1) / RATE_HZ * 1e9)}], (origin, view_range)
    armed_from = 0.98                                        # the test flight's arming heartbeat
    for group in ("throttle_pct", "rotor_speed_rad_s"):
        vals = np.concatenate([scalars(ent, f"/telemetry/{group}/m{i}")[1][scalars(ent, f"/telemetry/{group}/m{i}")[0]
                                                                            >= armed_from] for i in range(1, 5)])
        lo, hi = parts[f"/view/{origins['telemetry/' + group]}/ScalarAxis"].column("ScalarAxis:range").to_pylist()[0][0]
        pad = 0.08 * (vals.max() - vals.min())
        assert lo == pytest.approx(vals.min() - pad, rel=1e-6, abs=1e-6)
        assert hi == pytest.approx(vals.max() + pad, rel=1e-6, abs=1e-6)
    import rerun.blueprint as rrb

    for panel, column_name in (("/blueprint_panel", "PanelBlueprint:state"),
                               ("/time_panel", "TimePanelBlueprint:state")):
        assert parts[panel].column(column_name).to_pylist() == [[rrb.components.PanelState.Collapsed.value]]


def test_arrival_order_within_a_tick_does_not_matter(af, tmp_path, recorded):
    path = tmp_path / "shuffled.rrd"
    record_messages(flight(af, shuffle=random.Random(7)), af, path)
    ent = read_rrd(path)
    ref = recorded[1]
    for p in SERIES:
        np.testing.assert_array_equal(scalars(ent, p)[1], scalars(ref, p)[1], err_msg=p)
    for p, name in (("/world/vehicle", "Transform3D:quaternion"), ("/world/setpoint", "Transform3D:quaternion"),
                    ("/world/vehicle/thrust", "Arrows3D:vectors")):
        a, b = (np.array(column(e, p, name))[np.argsort(times(e, p), kind="stable")] for e in (ent, ref))
        np.testing.assert_array_equal(a, b, err_msg=p)


def test_3d_entities_at_most_50_hz(af, tmp_path):
    path = tmp_path / "fast.rrd"
    record_messages(flight(af, n=200, rate=100), af, path)      # 2 s at 100 Hz
    ent = read_rrd(path)
    assert rows(ent, "/telemetry/position/n") == 200 and rows(ent, "/telemetry/attitude_error_deg") == 200
    for p in ("/world/vehicle", "/world/vehicle/thrust", "/world/setpoint"):
        assert rows(ent, p) == 100, p
        assert np.min(np.diff(np.sort(times(ent, p)))) >= 0.02 - 1e-6


def test_nan_fields_are_skipped(af, tmp_path):
    for what, lost in (("x", ["/telemetry/position/n", "/telemetry/position_error_m", "/world/vehicle"]),
                       ("q", [f"/telemetry/attitude_deg/{a}" for a in ("roll", "pitch", "yaw")]
                        + ["/telemetry/attitude_error_deg"]),
                       ("tilt", ["/telemetry/tilt_deg/m2"])):
        path = tmp_path / f"nan_{what}.rrd"
        record_messages(flight(af, n=100, nan_every=(what, 10)), af, path)
        ent = read_rrd(path)
        for p in SERIES + ["/world/vehicle", "/world/vehicle/thrust", "/world/setpoint"]:
            assert rows(ent, p) == (90 if p in lost else 100), (what, p)
        q = np.array([r[0] for r in column(ent, "/world/vehicle", "Transform3D:quaternion")])
        np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-6)
        assert np.all(np.isfinite(np.array(column(ent, "/world/vehicle/thrust", "Arrows3D:vectors"))))


class _Broken:
    def get_type(self):
        raise RuntimeError("no type")


def test_unknown_and_malformed_messages_are_ignored(af, tmp_path):
    extra = [_wire(_TX.named_value_float_encode(0, b"x", 1.0)),
             _wire(_TX.sys_status_encode(0, 0, 0, 0, 12000, -1, -1, 0, 0, 0, 0, 0, 0)), _Broken()]
    malformed = type("M", (), {"get_type": lambda self: "LOCAL_POSITION_NED"})()   # no fields
    path = tmp_path / "unknown.rrd"
    counts = record_messages(flight(af, n=50, extra=extra) + [malformed], af, path)
    assert set(counts) == {"HEARTBEAT", "STATUSTEXT", "LOCAL_POSITION_NED", "ATTITUDE_QUATERNION", "ATTITUDE",
                           "POSITION_TARGET_LOCAL_NED", "ATTITUDE_TARGET", "ACTUATOR_OUTPUT_STATUS"}
    assert counts["LOCAL_POSITION_NED"] == 50
    ent = read_rrd(path)
    assert rows(ent, "/telemetry/position/n") == 50 and not any("named" in p or "sys" in p for p in ent)


def test_a_missing_message_type_gives_no_entity(af, tmp_path):
    keep = {"LOCAL_POSITION_NED", "ATTITUDE_QUATERNION", "HEARTBEAT"}
    path = tmp_path / "pose_only.rrd"
    record_messages([m for m in flight(af, n=100) if m.get_type() in keep], af, path)
    ent = read_rrd(path)
    assert rows(ent, "/world/vehicle") == 100 and rows(ent, "/telemetry/attitude_deg/roll") == 100
    for p in ("/world/vehicle/thrust", "/world/setpoint", "/world/setpoint/body", "/world/setpoint_path",
              "/telemetry/position_error_m", "/telemetry/attitude_error_deg", "/telemetry/throttle_pct/m1",
              "/telemetry/tilt_deg/m1", "/telemetry/rotor_speed_rad_s/m1"):
        assert p not in ent, p
    # no attitude at all: the pose keeps the position with the identity rotation
    path = tmp_path / "position_only.rrd"
    record_messages([m for m in flight(af, n=100) if m.get_type() == "LOCAL_POSITION_NED"], af, path)
    q = np.array([r[0] for r in column(read_rrd(path), "/world/vehicle", "Transform3D:quaternion")])
    np.testing.assert_array_equal(q, np.tile([0, 0, 0, 1.0], (100, 1)))


def test_recorder_batches_in_sim_time(af):
    import rerun as rr

    rec = rr.RecordingStream("tiltsitl-test")
    rec.memory_recording()
    sent = []
    recorder = TelemetryRecorder(af, rec, batch_s=0.5)
    recorder._send = lambda path, t, cols: sent.append((path, len(t)))        # noqa: SLF001
    for m in flight(af, n=100):
        recorder.handle(m)
    n_before_close = len([s for s in sent if s[0] == "telemetry/position/n"])
    recorder.close()
    pos = [n for p, n in sent if p == "telemetry/position/n"]
    assert sum(pos) == 100 and n_before_close == 3 and len(pos) == 4      # 0.5 s batches of 2 s


# -- pure helpers ---------------------------------------------------------------------------------


def test_attitude_helpers(rng):
    q = rng.normal(size=(200, 4))
    q /= np.linalg.norm(q, axis=1)[:, None]
    qd = rng.normal(size=(200, 4))
    qd /= np.linalg.norm(qd, axis=1)[:, None]
    r, rd = quats_to_rots(q), quats_to_rots(qd)
    np.testing.assert_allclose(np.einsum("nij,nik->njk", r, r), np.broadcast_to(np.eye(3), r.shape), atol=1e-12)
    tr = np.einsum("nji,nji->n", rd, r)                       # trace(R_d^T R)
    np.testing.assert_allclose(quat_angle(qd, q), np.arccos(np.clip((tr - 1) / 2, -1, 1)), atol=1e-6)
    np.testing.assert_allclose(quat_angle(q, -q), 0.0, atol=1e-12)   # double cover
    eul = quats_to_euler(q)
    back = euler_to_quats(eul[:, 0], eul[:, 1], eul[:, 2])
    np.testing.assert_allclose(np.abs(np.sum(back * q, axis=1)), 1.0, atol=1e-12)
    rz = quats_to_rots(euler_to_quats(0.1, -0.2, 0.3))
    c, s = np.cos, np.sin
    want = (np.array([[c(0.3), -s(0.3), 0], [s(0.3), c(0.3), 0], [0, 0, 1]])
            @ np.array([[c(-0.2), 0, s(-0.2)], [0, 1, 0], [-s(-0.2), 0, c(-0.2)]])
            @ np.array([[1, 0, 0], [0, c(0.1), -s(0.1)], [0, s(0.1), c(0.1)]]))
    np.testing.assert_allclose(rz, want, atol=1e-12)


def test_thrust_and_mode_helpers(af):
    a = [0.1, -0.4, 0.7, 0.0]
    d = thrust_directions(af, a)
    for i, r in enumerate(af.rotors):
        np.testing.assert_allclose(d[i], r.thrust_direction(a[i]), atol=1e-15)
    tandem = load_airframe("tandem")
    d = thrust_directions(tandem, [0.2, -0.3])
    for j, i in enumerate(tandem.tilting_rotors):
        np.testing.assert_allclose(d[i], tandem.rotors[i].thrust_direction([0.2, -0.3][j]), atol=1e-15)
    assert thrust_scale_m_per_n(af) * af.weight_n / 4 == pytest.approx(0.3)
    assert mode_name((4 << 16) | (3 << 24)) == "AUTO.LOITER" and mode_name(6 << 16) == "OFFBOARD"


def test_path_thinning():
    p = PathLine(max_points=100)
    for k in range(1000):
        p.add(k * 0.02, (float(k), 0.0, 0.0))
    assert len(p.points) <= 100 and p.points[0] == (0.0, 0.0, 0.0) and p.t_last == pytest.approx(19.98)
    assert np.all(np.diff([q[0] for q in p.points]) == p.stride)


def test_attitude_from_euler_when_no_quaternion_comes(af, tmp_path):
    path = tmp_path / "euler.rrd"
    record_messages([m for m in flight(af, n=100) if m.get_type() != "ATTITUDE_QUATERNION"], af, path)
    ent = read_rrd(path)
    for a, want in (("roll", 10.0), ("pitch", 3.0)):
        t, v = scalars(ent, f"/telemetry/attitude_deg/{a}")
        assert len(t) == 100
        np.testing.assert_allclose(v, want, atol=1e-4)
    np.testing.assert_allclose(scalars(ent, "/telemetry/attitude_error_deg")[1], 5.0, atol=1e-4)
    assert rows(ent, "/world/vehicle") == 100


@pytest.mark.parametrize("speeds", ["esc", "both"])
def test_rotor_speeds_from_esc_status(af, tmp_path, speeds):
    path = tmp_path / f"esc_{speeds}.rrd"
    record_messages(flight(af, n=100, speeds=speeds), af, path)
    ent = read_rrd(path)
    omega = np.array(esc_rpm(af)) * 2 * math.pi / 60                 # ESC_STATUS came first: its rpm
    for i in range(4):
        t, w = scalars(ent, f"/telemetry/rotor_speed_rad_s/m{i + 1}")
        assert len(t) == 100
        np.testing.assert_allclose(w, omega[i], rtol=1e-12)
    v = np.array(column(ent, "/world/vehicle/thrust", "Arrows3D:vectors"))
    assert v.shape == (100, 4, 3)
    np.testing.assert_allclose(np.linalg.norm(v, axis=2),
                               np.broadcast_to(0.3 * af.rotors[0].thrust_coef_n_s2 * omega ** 2 / (af.weight_n / 4),
                                               (100, 4)), rtol=1e-6)
