"""The truth's steady forward flight (``sim.trim.flight_trim``, ``tiltsitl analyze trim``): the
level-flight pitch of parasitic drag alone, the air-relative velocity, the over-actuated level
trim against a long in-process flight's steady state, and the limits where no trim exists."""

import dataclasses
import json
import math

import numpy as np
import pytest

from autopilot.rotation import quat_to_rot, rot_to_euler
from params import load_airframe
from params.airframe import AeroSpec, RotorAero
from params.errors import BadInput
from sim.cli.main import main as tiltsitl
from sim.model import StateView, pack_params
from sim.trim import TrimError, flight_trim, hover_trim


def _drag(name, c=(0.05, 0.05, 0.05), rotor=None):
    af = load_airframe(name)
    rotors = af.rotors if rotor is None else tuple(dataclasses.replace(r, aero=rotor) for r in af.rotors)
    return dataclasses.replace(af, aero=AeroSpec(np.array(c, float)), rotors=rotors)


@pytest.mark.parametrize("name", ["tiltarm", "tandem"])
def test_parasitic_drag_alone_pitches_a_level_flight_by_atan_of_drag_over_weight(name):
    af = _drag(name)
    p = pack_params(af)
    last = None
    for v in range(13):
        t = flight_trim(p, float(v), start=last)
        last = t
        want = -math.atan(0.05 * v * v / af.weight_n)                   # nose down into the drag
        assert t.pitch_rad == pytest.approx(want, abs=1e-6) and abs(t.roll_rad) < 1e-9
        np.testing.assert_allclose(t.tilt_rad, hover_trim(p).tilt_rad, atol=1e-12)  # the pitch policy's tilts
        assert t.residual < 1e-10 and t.saturated == ()
        total = float(np.sum(t.thrust_n))
        assert total == pytest.approx(math.hypot(af.weight_n, 0.05 * v * v), rel=1e-9)
    # a heading turns the trim with it: east at 6 m/s pitches the same, the yaw 90 deg
    east = flight_trim(p, 6.0, heading_rad=math.pi / 2)
    assert east.pitch_rad == pytest.approx(-math.atan(0.05 * 36 / af.weight_n), abs=1e-6)


def test_the_trim_sees_the_airspeed_a_wind_with_the_vehicle_is_a_hover():
    p = pack_params(_drag("tiltarm", rotor=RotorAero(rotor_drag_kg_rad=1e-4, translational_lift_kg_m=2e-3)))
    drift = flight_trim(p, 4.0, wind_ned_m_s=(4.0, 0.0, 0.0))            # carried by a 4 m/s wind north
    hover = hover_trim(p)
    assert abs(drift.pitch_rad) < 1e-12 and abs(drift.roll_rad) < 1e-12
    np.testing.assert_allclose(drift.rotor_speed_rad_s, hover.rotor_speed_rad_s, rtol=1e-10)
    headwind = flight_trim(p, 0.0, wind_ned_m_s=(-4.0, 0.0, 0.0))        # holding in a 4 m/s wind from the north
    still = flight_trim(p, 4.0)
    assert headwind.pitch_rad == pytest.approx(still.pitch_rad, abs=1e-9)
    np.testing.assert_allclose(headwind.rotor_speed_rad_s, still.rotor_speed_rad_s, rtol=1e-9)
    climb = flight_trim(p, 0.0, climb_m_s=2.0)
    assert climb.shaft_power_w > flight_trim(p, 0.0).shaft_power_w          # the drag of the climb, lifted


def test_the_level_trim_is_the_steady_state_of_a_long_flight_at_5_m_s(tmp_path):
    """The tilt-arm with parasitic drag flies north at 5 m/s with geometric-int, the body level:
    after 35 s its tilts, rotor speeds and attitude are the level trim's (the allocation's
    minimum-norm choice) to 0.01 deg and 0.01 rad/s, and it is at its setpoint within 1 mm."""
    from sim.inprocess.fly import fly_scenario

    src = load_airframe("tiltarm").source
    af_file = tmp_path / "tiltarm_drag.toml"
    af_file.write_text(open(src).read().replace('name = "tiltarm"', 'name = "tiltarm-drag"')
                       + "\n[aero]\nparasitic_drag_n_s2_m2 = [0.06, 0.06, 0.1]\n")
    leg = tmp_path / "leg5.py"
    leg.write_text("import numpy as np\nfrom autopilot.references import Bounds, Reference\n"
                   "from autopilot.trajectory import Leg, Trajectory, constant_attitude\n\n"
                   "def leg5():\n    leg = Leg(speed=5.0, cruise=40.0, ramp=4.0, t_start=2.0)\n"
                   "    return Reference('leg5', 'north at 5 m/s', Trajectory(leg, constant_attitude(np.eye(3))), "
                   "40.0, leg.start, np.eye(3), True, bounds=Bounds(1.0, 45.0, 1e3))\n")
    _, log = fly_scenario(f"{leg}:leg5", str(af_file), "geometric-int")
    p = pack_params(load_airframe(str(af_file)))
    trim = flight_trim(p, 5.0, attitude="level")
    assert 4.0 < abs(math.degrees(trim.tilt_rad[1])) < 20.0                # the rotors tilt, the body does not
    k = int(np.searchsorted(log.t, 39.0))
    s = StateView(p, log.x[k])
    roll, pitch, _ = rot_to_euler(quat_to_rot(s.quaternion))
    assert max(abs(math.degrees(roll)), abs(math.degrees(pitch))) < 0.01
    np.testing.assert_allclose(np.degrees(s.tilt), np.degrees(trim.tilt_rad), atol=0.01)
    np.testing.assert_allclose(s.rotor_speed, trim.rotor_speed_rad_s, atol=0.01)
    np.testing.assert_allclose(s.velocity, [5.0, 0.0, 0.0], atol=1e-6)
    sp = log.setpoint_position[int(np.searchsorted(log.t_ctrl, 39.0))]
    assert np.linalg.norm(log.x[k, 0:3] - sp) < 1e-3


def test_where_no_trim_exists_it_says_which_actuator_and_why():
    p = pack_params(_drag("tandem"))
    t10 = flight_trim(p, 10.0, attitude="level")                          # small rotors at their tilt stop
    assert any("tilt at its stop" in s for s in t10.saturated)
    with pytest.raises(TrimError, match=r"no steady level flight of 'tandem' at 15 m/s: .* unbalanced, with .*"
                                         r"the tilt of small_left at its \+45 deg stop.*--attitude pitch"):
        flight_trim(p, 15.0, attitude="level")
    fast = pack_params(_drag("tiltarm", c=(0.5, 0.5, 0.5)))
    with pytest.raises(TrimError, match=r"at 30 m/s: .*full throttle"):
        flight_trim(fast, 30.0)
    for bad, match in (((math.nan,), "speed must be finite"), ((1.0, 0.0, 0.0, (1.0, math.inf, 0.0)), "wind")):
        with pytest.raises(BadInput, match=match):
            flight_trim(p, *bad)
    with pytest.raises(BadInput, match="attitude policy 'banked'"):
        flight_trim(p, 1.0, attitude="banked")


def test_analyze_trim_sweeps_prints_and_writes_json(tmp_path, capsys):
    af_file = tmp_path / "tandem_drag.toml"
    af_file.write_text(open(load_airframe("tandem").source).read()
                       + "\n[aero]\nparasitic_drag_n_s2_m2 = [0.05, 0.05, 0.05]\n")
    out = tmp_path / "trim.json"
    plot = tmp_path / "trim.png"
    assert tiltsitl(["analyze", "trim", "--airframe", str(af_file), "--speed", "0:20:5", "--attitude", "level",
                     "--json-out", str(out), "--plot", str(plot)]) == 0
    text = capsys.readouterr().out
    assert "no trim from 15 m/s:" in text and "no trim at 2 of the 5 speeds: 15, 20" in text
    doc = json.loads(out.read_text())
    assert [t["speed_m_s"] for t in doc["trims"]] == [0.0, 5.0, 10.0] and doc["aero"] is True
    assert [m["speed_m_s"] for m in doc["no_trim"]] == [15.0, 20.0]
    assert doc["trims"][0]["shaft_power_w"] == pytest.approx(hover_power(load_airframe("tandem")), rel=1e-9)
    assert plot.stat().st_size > 10_000


def hover_power(af) -> float:
    p = pack_params(af)
    h = hover_trim(p)
    return float(sum(r.drag_coef_n_m_s2 * w ** 3 for r, w in zip(af.rotors, h.rotor_speed_rad_s)))


@pytest.mark.e2e
def test_the_sitl_flies_the_leg_with_the_truths_aerodynamics_at_the_level_trim(tmp_path):
    """``tiltsitl run --scenario leg`` (lockstep, the estimator on the SITL's sensors) of a tilt-arm
    with parasitic drag: within 0.5 m of its setpoint, and in the cruise its truth's tilts are the level trim's at
    8 m/s to 0.3 deg (the estimate's noise, not a model difference), the body level."""
    from sitl_helpers import children_of_this_process, free_port

    af_file = tmp_path / "tiltarm_drag.toml"
    af_file.write_text(open(load_airframe("tiltarm").source).read().replace('name = "tiltarm"', 'name = "td"')
                       + "\n[aero]\nparasitic_drag_n_s2_m2 = [0.06, 0.06, 0.1]\n")
    log = tmp_path / "sim.npz"
    assert tiltsitl(["run", "--scenario", "leg", "--airframe", str(af_file), "--lockstep", "--no-logs",
                     "--hil-port", str(free_port()), "--log", str(log)]) == 0
    assert children_of_this_process() == []
    d = np.load(log)
    p = pack_params(load_airframe(str(af_file)))
    cruise = (d["t"] > 16.0) & (d["t"] < 24.0)                            # 8 m/s from 8 s to 28 s
    xs = d["x"][cruise]
    np.testing.assert_allclose(xs[:, 3], 8.0, atol=0.05)
    from autopilot.references import build_reference

    ref = build_reference("leg").trajectory
    err = [np.linalg.norm(x[:3] - ref(t).position) for t, x in zip(d["t"][::50], d["x"][::50])]
    assert max(err) < 0.5
    trim = flight_trim(p, 8.0, attitude="level")
    from sim.model import tilts

    got = np.degrees(np.median(tilts(p, xs), axis=0))
    np.testing.assert_allclose(got, np.degrees(trim.tilt_rad), atol=0.3)
    assert abs(math.degrees(trim.tilt_rad[1])) > 10.0                    # the drag is felt: the arms tilt


def test_the_leg_and_the_turn_are_steady_forward_flight_and_are_flown():
    from autopilot.references import build_reference
    from sim.inprocess.fly import fly_scenario

    leg = build_reference("leg").trajectory
    turn = build_reference("turn").trajectory
    for t in np.arange(8.5, 27.5, 1.7):                 # the leg's cruise: 8 m/s north, no acceleration
        sp = leg(t)
        np.testing.assert_allclose(sp.velocity, [8.0, 0.0, 0.0], atol=1e-12)
        np.testing.assert_allclose(sp.acceleration, 0.0, atol=1e-12)
    for t in np.arange(6.5, 14.5, 1.3):                 # the turn's cruise: 8 m/s on 16 m, 4 m/s^2 inwards
        sp = turn(t)
        assert np.linalg.norm(sp.velocity) == pytest.approx(8.0, abs=1e-9)
        assert np.linalg.norm(sp.acceleration) == pytest.approx(64.0 / 16.0, abs=1e-9)
        np.testing.assert_allclose(np.linalg.norm(sp.position[:2] - [16.0, 0.0]), 16.0, atol=1e-9)
        heading = math.atan2(sp.velocity[1], sp.velocity[0])
        yaw = math.atan2(sp.rotation[1, 0], sp.rotation[0, 0])            # yaw along the path
        assert math.cos(yaw - heading) == pytest.approx(1.0, abs=1e-9)
    for name in ("leg", "turn"):
        m, _ = fly_scenario(name, "tiltarm", "geometric")
        assert m["verdict"] == "stable" and m["pos_err_max_m"] < 0.1 and m["att_err_max_deg"] < 2.5


def test_the_quad_x_flies_the_leg_and_the_turn_with_the_under_actuated_geometric_law():
    """``geometric-quad`` (Lee et al.) on ``quadx``: gains from the file's mass and inertia
    (K_p = m w_p^2, K_R = J w_R^2, ...); the leg and the turn within 0.1 m, the body banking and
    pitching into them as an under-actuated vehicle must: in the turn's cruise its tilt is the
    coordinated turn's atan(a/g) = atan(4/9.81) = 22.2 deg (the level setpoint's attitude is not
    flown); the thesis' fully actuated laws refuse the airframe."""
    from autopilot.control import load_law
    from autopilot.control.geometric_quad import GeometricQuad
    from sim.inprocess.fly import fly_scenario

    af = load_airframe("quadx")
    law = GeometricQuad(af)
    assert law.kp == pytest.approx(0.8 * 2.5 ** 2) and law.kv == pytest.approx(2 * 0.9 * 2.5 * 0.8)
    np.testing.assert_allclose(law.kr, [0.0128 * 225.0, 0.0128 * 225.0, 0.0246 * 225.0])
    for name, bound in (("leg", 0.06), ("turn", 0.1)):
        m, log = fly_scenario(name, "quadx", "geometric-quad")
        assert m["verdict"] == "stable" and m["pos_err_max_m"] < bound, (name, m["pos_err_max_m"])
    q = log.x[:, 6:10][(log.t > 7.0) & (log.t < 14.0)]                   # (w, x, y, z)
    r22 = 1.0 - 2.0 * (q[:, 1] ** 2 + q[:, 2] ** 2)                         # the body z axis against down
    tilt = np.degrees(np.arccos(np.clip(r22, -1.0, 1.0)))
    assert np.median(tilt) == pytest.approx(math.degrees(math.atan(4.0 / 9.81)), abs=0.5)
    with pytest.raises(Exception, match="fully actuated"):
        fly_scenario("leg", "quadx", "geometric")
    assert load_law("geometric-quad").name == "geometric-quad"
