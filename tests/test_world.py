"""The SITL's world over MAVLink: the battery fed by the rotors' power and the low-battery
failsafe, the wind and its parameters, and a flight on GNSS alone. Each run is the real two
processes in lockstep (or real time x4 with a ground station), its figures read from the run
folder's logs, on simulated time."""

import math
import socket
import subprocess
import sys

import numpy as np
import pytest

from autopilot.mavlink.dialect import mavlink, packer, parse_datagram, parser
from params import load_airframe
from sim.cli.main import main as tiltsitl
from sitl_helpers import children_of_this_process, free_port

pytestmark = pytest.mark.e2e


def _run(tmp_path, *args, rc: int = 0) -> tuple[dict, dict]:
    """A lockstep `tiltsitl run` with its run folder under tmp_path: (its --log, its --autopilot-log);
    ``rc`` its exit code (1: the flight's verdict is degraded or lost)."""
    logs = tmp_path / "logs"
    sim, ap = tmp_path / "sim.npz", tmp_path / "autopilot.npz"          # the run folder's log is flight.ulg
    assert tiltsitl(["run", "--hil-port", str(free_port()), "--log-dir", str(logs), "--log", str(sim),
                     "--autopilot-log", str(ap), *args]) == rc
    assert children_of_this_process() == []
    return dict(np.load(sim)), dict(np.load(ap))


def _modes(ap) -> list[tuple[float, str]]:
    m = [str(v) for v in ap["mode"]]
    return [(float(ap["t"][i]), m[i]) for i in range(len(m)) if i == 0 or m[i] != m[i - 1]]


def test_the_battery_drains_at_the_rotor_power_and_a_tilted_hover_draws_more(tmp_path):
    sim, _ = _run(tmp_path, "--scenario", "hover-attitude")
    af = load_airframe("tiltarm")
    spec = af.battery
    t, x = sim["t"], sim["x"]
    speeds = x[:, 13:17]
    # the power the rotors' drag torque absorbs, Kq |Omega|^3 (thesis (1.51) times the speed),
    # through the motors' efficiency, plus the servos (holding) and the avionics
    kq = np.array([r.drag_coef_n_m_s2 for r in af.rotors])
    predicted = (kq * np.abs(speeds) ** 3).sum(axis=1) / spec.motor_efficiency + 4 * spec.servo_power_w \
        + spec.avionics_power_w
    level, tilted = (t > 0.5) & (t < 1.9), (t > 12.0) & (t < 30.0)       # roll 15, pitch 25 deg from 7 s on
    p = sim["battery_power_w"]
    assert np.abs(p[level] - predicted[level]).max() < 0.01 * p[level].mean()
    assert np.abs(p[tilted] - predicted[tilted]).mean() < 0.01 * p[tilted].mean()     # + the servos' slew
    omega_h = math.sqrt(af.mass_kg * af.gravity_m_s2 / (4 * af.rotors[0].thrust_coef_n_s2))
    hover = 4 * kq[0] * omega_h ** 3 / spec.motor_efficiency + 4 * spec.servo_power_w + spec.avionics_power_w
    print(f"level hover {p[level].mean():.1f} W (trim {hover:.1f} W), tilted hover {p[tilted].mean():.1f} W "
          f"(+{100 * (p[tilted].mean() / p[level].mean() - 1):.1f} %), drain "
          f"{-np.polyfit(t[tilted], sim['battery_remaining'][tilted], 1)[0] * 6000:.2f} %/min tilted")
    assert p[level].mean() == pytest.approx(hover, rel=0.005)
    assert p[tilted].mean() > 1.12 * p[level].mean()                   # measured +16 %
    # the charge drawn is the current's integral (Coulomb counting), and the current is the power's
    i, v = sim["battery_current_a"], sim["battery_voltage_v"]
    drawn_ah = -(sim["battery_remaining"][tilted][-1] - sim["battery_remaining"][tilted][0]) * spec.capacity_ah
    assert drawn_ah == pytest.approx(np.trapezoid(i[tilted], t[tilted]) / 3600.0, rel=0.01)
    np.testing.assert_allclose(v * i, p, rtol=1e-9)
    assert v[tilted].mean() < v[level].mean()                            # more sag at the higher current


def test_low_battery_returns_at_critical_and_lands_at_emergency_on_simulated_time(tmp_path):
    sim, ap = _run(tmp_path, "--scenario", "hover", "--battery-capacity", "0.06")
    t, r = sim["t"], sim["battery_remaining"]
    modes = _modes(ap)
    names = [m for _, m in modes]
    assert names[:4] == ["trajectory", "rtl", "land", "disarmed"], modes
    t_rtl, t_land = modes[1][0], modes[2][0]
    critical, emergency = t[np.argmax(r <= 0.07)], t[np.argmax(r <= 0.05)]
    print(f"BAT_CRIT_THR 7 % at {critical:.2f} s -> RTL at {t_rtl:.2f} s; BAT_EMERGEN_THR 5 % at {emergency:.2f} s "
          f"-> LAND at {t_land:.2f} s")
    # BATTERY_STATUS carries whole percent at 10 Hz: the level acts within that resolution
    assert abs(t_rtl - critical) < 0.25 and abs(t_land - emergency) < 0.25
    assert -sim["x"][-1, 2] < 0.05                                     # landed, then disarmed


def test_a_constant_wind_is_rejected_by_the_integral_law(tmp_path, capsys):
    import json

    out = tmp_path / "m.json"
    sim, _ = _run(tmp_path, "--scenario", "hover", "--controller", "geometric-int", "--wind", "3,0,0",
                  "--metrics", "--metrics-from", "20", "--json-out", str(out))
    m = json.loads(out.read_text())
    print("geometric-int in a 3 m/s wind:", m)
    assert m["pos_err_max_m"] < 0.05                                   # measured 4 mm
    np.testing.assert_array_equal(sim["wind_ned_m_s"][-1], [3.0, 0.0, 0.0])


def test_gnss_alone_flies_the_eight_within_the_receivers_error(tmp_path):
    import json

    out = tmp_path / "m.json"
    _run(tmp_path, "--scenario", "eight", "--position", "gps", "--metrics", "--metrics-from", "5",
         "--json-out", str(out), rc=1)
    m = json.loads(out.read_text())
    print("eight on GNSS alone:", m)
    # the receiver's slow bias (0.4 m per horizontal axis) is what the vehicle cannot see: the
    # tracking error is the estimate's error; the attitude tracking is the motion-capture one's.
    # The truth is that far from the eight's setpoints: degraded (its 0.5 m bound), not stable
    assert m["pos_err_rms_m"] < 1.5 and abs(m["pos_err_rms_m"] - m["est_pos_err_rms_m"]) < 0.1
    assert m["verdict"] == "degraded" and m["lost"] is None
    assert m["att_err_rms_deg"] < 3.0 and m["est_vel_err_rms_m_s"] < 0.05


@pytest.mark.realtime
def test_sim_wind_parameters_change_the_physics_wind_while_running(tmp_path):
    gport, hil = free_port(), free_port()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", gport))
    sock.settimeout(20.0)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)     # room while this test is starved
    logs = tmp_path / "logs"
    proc = subprocess.Popen([sys.executable, "-m", "sim.cli", "run", "--hil-port", str(hil), "--gcs",
                             f"udpout:127.0.0.1:{gport}", "--no-api", "--speed", "4", "--wind", "1,0,0",
                             "--log-dir", str(logs), "--log", str(tmp_path / "sim.npz")],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    gcs, rx = packer(255, 190), parser()
    vehicle = None

    def messages():
        nonlocal vehicle
        data, vehicle = sock.recvfrom(65536)
        return parse_datagram(rx, data)[0]

    def until(pred, within_ms=None):
        """The first message ``pred`` takes; None after ``within_ms`` of the vehicle's time."""
        t0 = None
        while True:
            for m in messages():
                if pred(m):
                    return m
                if within_ms is not None and m.get_type() == "ATTITUDE":
                    t0 = m.time_boot_ms if t0 is None else t0
                    if m.time_boot_ms - t0 > within_ms:
                        return None

    def param(name, value=None):
        """PARAM_REQUEST_READ or PARAM_SET, re-sent after a second of the vehicle's time without
        its PARAM_VALUE (as a ground station does; a set is idempotent): the value answered."""
        msg = (gcs.param_request_read_encode(1, 1, name.encode(), -1) if value is None else
               gcs.param_set_encode(1, 1, name.encode(), value, mavlink.MAV_PARAM_TYPE_REAL32))
        for _ in range(5):
            sock.sendto(msg.pack(gcs), vehicle)
            got = until(lambda m: m.get_type() == "PARAM_VALUE" and m.param_id == name, within_ms=1000)
            if got is not None:
                return got.param_value
        raise AssertionError(f"no PARAM_VALUE of {name} to 5 sends")

    try:
        t0 = until(lambda m: m.get_type() == "ATTITUDE").time_boot_ms
        assert param("SIM_WIND_N") == pytest.approx(1.0)                  # --wind sets the parameters
        t_set = until(lambda m: m.get_type() == "ATTITUDE").time_boot_ms
        assert param("SIM_WIND_E", 4.0) == pytest.approx(4.0)
        assert param("SIM_WIND_E", 99.0) == pytest.approx(4.0)           # out of range: refused, unchanged
        until(lambda m: m.get_type() == "ATTITUDE" and m.time_boot_ms > t_set + 2000)
    finally:
        proc.send_signal(2)
        out, _ = proc.communicate(timeout=60)
        sock.close()
    assert "Traceback" not in out, out[-3000:]
    sim = np.load(tmp_path / "sim.npz")
    t, w = sim["t"], sim["wind_ned_m_s"]
    before, after = w[t < t_set * 1e-3], w[t > t_set * 1e-3 + 1.0]
    assert t0 >= 0 and len(before) and len(after)
    np.testing.assert_array_equal(before[-1], [1.0, 0.0, 0.0])
    np.testing.assert_array_equal(np.unique(after, axis=0), [[1.0, 4.0, 0.0]])


def test_the_home_yaw_is_the_start_heading_and_the_home_the_gnss_position(tmp_path):
    from pymavlink import mavutil

    from autopilot.rotation import quat_to_rot, rot_to_euler

    sim, ap = _run(tmp_path, "--home", "-33.8688,151.2093,58,90", "--lockstep", "--duration", "2.5", "--no-api",
                   "--gcs", f"udpout:127.0.0.1:{free_port()}", "--noise", "off")
    assert math.degrees(rot_to_euler(quat_to_rot(sim["x"][0, 6:10]))[2]) == pytest.approx(90.0, abs=1e-9)
    np.testing.assert_allclose(ap["position"][-1], 0.0, atol=0.01)
    # the noise-free receiver at Sydney: HOME_POSITION (in the run's GCS tlog) is the home itself
    conn = mavutil.mavlink_connection(str(next((tmp_path / "logs").glob("*/*/gcs.tlog"))), dialect="common")
    home = conn.recv_match(type="HOME_POSITION")
    conn.close()
    assert (home.latitude, home.longitude) == pytest.approx((-338688000, 1512093000), abs=2)
    assert home.altitude == pytest.approx(58000, abs=20)
