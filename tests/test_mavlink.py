"""The MAVLink contract in memory: every HIL message encode -> bytes -> parse -> decode equals
its input to the wire's precision; PX4 tables, geodetic origin, endpoints; the process-shell
plumbing (stop flag, atomic logs, readiness tokens, peer probe)."""

import math
import os
import signal

import numpy as np
import pytest

from autopilot.mavlink import hil, px4
from autopilot.modes import Mode, Outcome, Severity
from autopilot.mavlink.wire import Framer
from autopilot.geodesy import geodetic_to_local, local_to_geodetic
from autopilot.mavlink.shell import PeerProbe, StopSignal, announce, atomic_savez, parse_token, udp_socket
from autopilot.rotation import euler_to_quat


def _wire(data: bytes, framer=None):
    """The frame's payload back, through the HIL link's own parser."""
    known, other, bad = hil.HilParser().parse(data)
    assert bad == 0 and not other and len(known) == 1
    return known[0][3]


def _with(payload, layout, field: str, value):
    v = list(payload)
    v[layout.index(field)] = value
    return tuple(v)


@pytest.fixture
def mav():
    return Framer(1, 1)


def test_sensor_round_trip(mav):
    rng = np.random.default_rng(0)
    for k in range(20):
        accel, gyro, mag = rng.normal(0, 5, 3), rng.normal(0, 1, 3), rng.normal(0, 0.5, 3)
        alt = float(rng.uniform(-5, 120))
        f = hil.decode_sensor(_wire(hil.encode_sensor(mav, 4000 * k, accel, gyro, mag, alt), mav))
        assert f.time_usec == 4000 * k
        for got, want in ((f.accel, accel), (f.gyro, gyro), (f.mag, mag)):
            np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-6)      # float32 on the wire
        assert f.baro_alt_m == pytest.approx(alt, abs=1e-3)


def test_position_round_trip(mav):
    p, v = np.array([1.25, -3.5, -2.0]), np.array([0.1, -0.2, 0.3])
    f = hil.decode_position(_wire(hil.encode_position(mav, 123_456, p, v), mav))
    assert f.time_usec == 123_456
    np.testing.assert_allclose(f.position, p, rtol=1e-6)
    np.testing.assert_allclose(f.velocity, v, rtol=1e-6)


def test_truth_round_trip_to_the_quantization(mav):
    p, v = np.array([12.3456, -7.891, -3.25]), np.array([1.234, -0.567, 0.089])
    q = euler_to_quat(0.1, -0.2, 2.5)
    w, force = np.array([0.01, -0.5, 1.25]), np.array([0.3, -0.4, -9.7])
    f = hil.decode_truth(_wire(hil.encode_truth(mav, 8000, p, v, q, w, force), mav))
    assert f.time_usec == 8000
    np.testing.assert_allclose(f.position, p, atol=0.012)          # 1e-7 deg ~ 1.1 cm, mm in altitude
    assert f.position[2] == pytest.approx(p[2], abs=0.001)
    np.testing.assert_allclose(f.velocity, v, atol=0.005)          # cm/s
    np.testing.assert_allclose(f.quaternion, q, rtol=1e-6)
    np.testing.assert_allclose(f.angular_velocity, w, rtol=1e-6)
    np.testing.assert_allclose(f.specific_force, force, atol=0.5 * 9.80665e-3)   # mG


def test_actuator_round_trip(mav, tiltarm):
    amap = hil.ActuatorMap.of(tiltarm)
    thr, tilt = np.array([0.0, 33.3, 58.791, 100.0]), np.radians([-30.0, 0.0, 12.5, 45.0])
    f = amap.decode_frame(_wire(amap.encode(mav, 4000, thr, tilt, True), mav))
    assert f.time_usec == 4000 and f.armed
    np.testing.assert_allclose(f.throttle_pct, thr, atol=1e-5)
    np.testing.assert_allclose(f.servo_cmd_rad, tilt, atol=1e-6)


@pytest.mark.parametrize("field,value", [("xacc", math.nan), ("zgyro", math.inf)])
def test_non_finite_sensor_values_are_refused(mav, field, value):
    m = _wire(hil.encode_sensor(mav, 0, np.zeros(3), np.zeros(3), np.zeros(3), 0.0), mav)
    with pytest.raises(hil.HilError, match="non-finite"):
        hil.decode_sensor(_with(m, hil.SENSOR, field, value))


def test_zero_quaternion_truth_is_refused(mav):
    m = _wire(hil.encode_truth(mav, 0, np.zeros(3), np.zeros(3), [1.0, 0, 0, 0], np.zeros(3), np.zeros(3)), mav)
    with pytest.raises(hil.HilError):
        hil.decode_truth(_with(m, hil.TRUTH, "attitude_quaternion[0]", 0.0))


def test_px4_modes_round_trip():
    for name, (main, sub) in px4.PX4_MODES.items():
        cm = px4.custom_mode(main, sub)
        assert px4.split_custom_mode(cm) == (main, sub)
        assert px4.mode_name(cm) == name
    assert px4.custom_mode_of(Mode.OFFBOARD) == 6 << 16
    assert px4.custom_mode_of(Mode.HOLD) == (4 << 16) | (3 << 24)
    assert px4.mode_name(9 << 16) == "MAIN9" and px4.mode_name((4 << 16) | (7 << 24)) == "AUTO.SUB7"
    assert set(px4.PX4_MODE_OF.values()) <= set(px4.PX4_MODES)
    # every flight mode's PX4 mode, as PX4 shows it (MAVSDK, MAVProxy and QGroundControl read it)
    assert {m.value: px4.mode_name(px4.custom_mode_of(m)) for m in Mode} == {
        "disarmed": "AUTO.LOITER", "idle": "AUTO.LOITER", "takeoff": "AUTO.TAKEOFF", "hold": "AUTO.LOITER",
        "offboard": "OFFBOARD", "trajectory": "AUTO.MISSION", "mission": "AUTO.MISSION", "rtl": "AUTO.RTL",
        "land": "AUTO.LAND", "failsafe": "AUTO.LAND", "posctl": "POSCTL", "altctl": "ALTCTL"}


def test_outcomes_and_severities_on_the_wire():
    """The core's command outcomes and text severities as MAV_RESULT and MAV_SEVERITY (common.xml)."""
    from autopilot.mavlink.dialect import mavlink as M

    assert {o: px4.mav_result(o) for o in Outcome} == {
        Outcome.ACCEPTED: M.MAV_RESULT_ACCEPTED, Outcome.TEMPORARILY_REJECTED: M.MAV_RESULT_TEMPORARILY_REJECTED,
        Outcome.DENIED: M.MAV_RESULT_DENIED, Outcome.UNSUPPORTED: M.MAV_RESULT_UNSUPPORTED,
        Outcome.FAILED: M.MAV_RESULT_FAILED}
    assert {s: px4.mav_severity(s) for s in Severity} == {
        Severity.CRITICAL: M.MAV_SEVERITY_CRITICAL, Severity.WARNING: M.MAV_SEVERITY_WARNING,
        Severity.NOTICE: M.MAV_SEVERITY_NOTICE, Severity.INFO: M.MAV_SEVERITY_INFO}
    # the type masks as MAVLink defines the bits (1 = ignore)
    assert px4.POSITION_ONLY == 0b0000_1001_1111_1000 and px4.TRACKED == 0b0000_1000_0000_0000
    assert px4.ATTITUDE_ONLY == 0b0100_0111 and px4.ATTITUDE_AND_RATES == 0b0100_0000


def test_geodetic_round_trip():
    for ned in [(0.0, 0.0, 0.0), (123.4, -56.7, -8.9), (-300.0, 250.0, -40.0)]:
        np.testing.assert_allclose(geodetic_to_local(*local_to_geodetic(*ned)), ned, atol=0.006)
    # 1e-7 deg of latitude is 1.11 cm about the origin
    assert geodetic_to_local(*np.add(local_to_geodetic(0, 0, 0), (1, 0, 0)))[0] == pytest.approx(0.0111, abs=1e-4)


def test_atomic_savez_is_complete_or_absent(tmp_path):
    path = atomic_savez(str(tmp_path / "log"), t=np.arange(5.0), x=np.ones((5, 3)))
    assert path.endswith("log.npz")
    d = np.load(path)
    np.testing.assert_array_equal(d["t"], np.arange(5.0))
    assert sorted(os.listdir(tmp_path)) == ["log.npz"]            # no temporary file left
    unpicklable = np.array([lambda: 0], dtype=object)             # fails in the middle of the write
    with pytest.raises(Exception, match="pickle|lambda"):
        atomic_savez(str(tmp_path / "bad.npz"), x=np.ones(3), y=unpicklable)
    assert sorted(os.listdir(tmp_path)) == ["log.npz"]            # nothing half-written either


def test_stop_signal_sets_a_flag_and_raises_nothing():
    before = signal.getsignal(signal.SIGINT)       # the default, or SIG_IGN under a shell's `&`
    stop = StopSignal()
    try:
        assert not stop.is_set() and stop.exit_code == 0
        os.kill(os.getpid(), signal.SIGTERM)       # handled: no exception, just the flag
        assert stop.is_set() and stop.exit_code == 0
        os.kill(os.getpid(), signal.SIGINT)
        assert stop.exit_code == 130
        stop.ignore_further()                      # the process is ending: late signals are ignored
        os.kill(os.getpid(), signal.SIGTERM)
        assert stop.exit_code == 130
    finally:
        stop.restore()
    assert signal.getsignal(signal.SIGINT) is before


def test_readiness_tokens(capsys):
    announce("ready", "udpin:127.0.0.1:4560")
    line = capsys.readouterr().out
    assert parse_token(line) == ("ready", "udpin:127.0.0.1:4560")
    assert parse_token("sim: waiting for the flight stack") is None


def test_peer_probe_and_bind_errors():
    peer = udp_socket("127.0.0.1", 0, "the test port")
    probe = PeerProbe(peer.getsockname())
    assert not probe.gone()
    port = peer.getsockname()[1]
    with pytest.raises(ValueError, match=rf"cannot bind udpin:127\.0\.0\.1:{port}: .*in use"):
        udp_socket("127.0.0.1", port, f"udpin:127.0.0.1:{port}")
    peer.close()
    assert probe.gone()
    probe.close()


def test_a_long_statustext_goes_in_chunks_and_comes_back_whole():
    from autopilot.mavlink.px4 import MAX_CHUNKS, TEXT_FIELD, TextAssembler, statustext_chunks

    short = "motor 2 loss 30%"
    assert statustext_chunks(short, 7) == [(short.encode(), 0, 0)]
    for n in (51, 100, 120, 150):
        text = "".join(chr(ord("a") + k % 26) for k in range(n))
        chunks = statustext_chunks(text, 9)
        assert [c[1] for c in chunks] == [9] * len(chunks) and [c[2] for c in chunks] == list(range(len(chunks)))
        assert all(len(c[0]) == TEXT_FIELD for c in chunks[:-1]) and len(chunks[-1][0]) < TEXT_FIELD
        assert b"".join(c[0] for c in chunks).decode() == text
        asm = TextAssembler()
        out = [asm.add(1, c[0].decode(), c[1], c[2]) for c in reversed(chunks)]     # any order
        assert out[:-1] == [None] * (len(chunks) - 1) and out[-1] == text
    cut = statustext_chunks("x" * 1000, 1)
    assert len(cut) == MAX_CHUNKS and b"".join(c[0] for c in cut).endswith(b"...")
    with pytest.raises(ValueError, match="1-65535"):
        statustext_chunks("y" * 60, 0)


def test_ignoring_further_signals_takes_one_that_landed_while_the_disposition_changed(monkeypatch):
    """A signal that lands inside ``signal.signal`` (after its check of pending signals, before
    the change) surfaces at the next check as OSError "Signal 2 ignored due to race condition";
    in the SITL's processes that check was inside the log's write at shutdown (a traceback in a
    demo's Ctrl-C). ``StopSignal.ignore_further`` takes it: every disposition is SIG_IGN after."""
    import signal as sig

    from autopilot.mavlink import shell

    real = sig.signal
    calls, raised = [], []

    def racing(signum, handler):
        calls.append((signum, handler))
        if len(calls) == 3 and not raised:           # the first call after both handlers changed
            raised.append(signum)
            raise OSError(f"Signal {signum} ignored due to race condition")
        return real(signum, handler)
    stop = shell.StopSignal()
    try:
        monkeypatch.setattr(shell.signal, "signal", racing)
        stop.ignore_further()
        assert raised and sig.getsignal(sig.SIGINT) is sig.SIG_IGN and sig.getsignal(sig.SIGTERM) is sig.SIG_IGN
    finally:
        monkeypatch.setattr(shell.signal, "signal", real)
        stop.restore()
