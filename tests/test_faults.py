"""Actuator faults: the text form (``params.faults``) and their physics (``sim.faults`` on the
kernels of ``sim.dynamics``), each against the model's own equations."""

import math

import numpy as np
import pytest

from params.faults import ActuatorFault, FaultError, check_faults, parse_fault
from sim.dynamics import f, integrate
from sim.faults import PlantFaults
from sim.model import BASE, StateView, initial_state, pack_input
from sim.trim import hover_trim

DT = 1e-3


# -- the text form -----------------------------------------------------------------------------

@pytest.mark.parametrize("text, unit, index, kind, value, t_s", [
    ("motor 2 loss 0.3 at 10", "motor", 1, "loss", 0.3, 10.0),
    ("motor 2 loss 30% at 10", "motor", 1, "loss", 0.3, 10.0),
    ("motor 1 off at 12", "motor", 0, "off", None, 12.0),
    ("Motor 4 STUCK at 1.5s", "motor", 3, "stuck", None, 1.5),
    ("motor 1 slow at 3", "motor", 0, "slow", 5.0, 3.0),
    ("motor 1 slow 2x at 3", "motor", 0, "slow", 2.0, 3.0),
    ("servo 3 stuck at 10", "servo", 2, "stuck", None, 10.0),
    ("servo 3 stuck 0deg at 10", "servo", 2, "stuck", 0.0, 10.0),
    ("servo 3 stuck -20 at 10", "servo", 2, "stuck", math.radians(-20), 10.0),
    ("servo 1 stuck 0.1rad at 0", "servo", 0, "stuck", 0.1, 0.0),
    ("servo 1 rate 30deg/s at 5", "servo", 0, "rate", math.radians(30), 5.0),
    ("servo 1 rate 0.5rad/s at 5", "servo", 0, "rate", 0.5, 5.0),
    ("servo 2 lag 50ms at 5", "servo", 1, "lag", 0.05, 5.0),
    ("servo 2 lag 0.2 at 5", "servo", 1, "lag", 0.2, 5.0),
    ("motor 2 ok at 20", "motor", 1, "ok", None, 20.0),
])
def test_fault_text(text, unit, index, kind, value, t_s):
    fault = parse_fault(text)
    assert (fault.unit, fault.index, fault.kind, fault.t_s) == (unit, index, kind, t_s)
    assert fault.value == (None if value is None else pytest.approx(value, rel=1e-12))
    again = parse_fault(str(fault))                       # the description reads back the same
    assert again.key == fault.key and again.kind == kind and again.t_s == t_s
    assert again.value == (None if value is None else pytest.approx(value, rel=1e-5))


@pytest.mark.parametrize("text, message", [
    ("motor 1 off", "expected ACTUATOR N FAULT"),
    ("wing 1 off at 2", "'motor' or 'servo'"),
    ("motor 0 off at 1", "count from 1"),
    ("motor x off at 1", "whole number"),
    ("motor 1 explode at 1", "one of loss, off, stuck, slow, ok"),
    ("servo 1 off at 1", "one of stuck, rate, lag, ok"),
    ("motor 1 loss 1.5 at 1", "fraction in [0, 1]"),
    ("motor 1 loss at 1", "needs a finite value"),
    ("motor 1 off 3 at 1", "takes no value"),
    ("motor 1 stuck 3 at 1", "takes no value"),
    ("servo 1 stuck 5furlongs at 1", "not a value for 'stuck'"),
    ("servo 1 lag 0 at 1", "(0, 10] s"),
    ("servo 1 rate -3 at 1", "(0, 100] rad/s"),
    ("motor 1 off at -1", ">= 0"),
    ("motor 1 off at soon", "seconds"),
])
def test_bad_fault_text_says_what_is_wrong(text, message):
    with pytest.raises(FaultError, match=message.replace("[", r"\[").replace("(", r"\(")):
        parse_fault(text)


def test_faults_are_checked_against_the_airframe(tiltarm, tandem):
    with pytest.raises(FaultError, match="has 4 motors"):
        check_faults([parse_fault("motor 5 off at 1")], tiltarm)
    with pytest.raises(FaultError, match="has 2 tilt servos"):
        check_faults([parse_fault("servo 3 stuck at 1")], tandem)
    with pytest.raises(FaultError, match=r"moves in \[-45, 45\] deg"):
        check_faults([parse_fault("servo 1 stuck 50deg at 1")], tandem)
    got = check_faults([parse_fault("motor 1 off at 5"), parse_fault("servo 2 lag 0.1 at 1")], tandem)
    assert [f.t_s for f in got] == [1.0, 5.0]                   # in time order


# -- the physics ---------------------------------------------------------------------------------

def _hover(p):
    trim = hover_trim(p)
    x = trim.state(p, position=(0.0, 0.0, -5.0))
    u = pack_input(p, trim.throttle_pct, trim.tilt_rad, True)
    return trim, x, u


def test_a_healthy_schedule_keeps_the_plant_as_it_is(tiltarm_plant):
    p = tiltarm_plant
    _, x, u = _hover(p)
    faults = PlantFaults(p, [parse_fault("motor 2 off at 1")])
    assert faults.apply(0.5, u, 0.004) is p and faults.any
    ok = PlantFaults(p, [])
    assert not ok.any and ok.apply(3.0, u, 0.004) is p
    faults.apply(1.0, u, 0.004)
    faults.apply(2.0, u, 0.004)
    back = PlantFaults(p, [parse_fault("motor 2 off at 1"), parse_fault("motor 2 ok at 2")])
    back.apply(1.0, u, 0.004)
    assert back.apply(2.0, u, 0.004) is p                       # ok restores the healthy plant
    assert back.describe() == ["t = 1.000 s: motor 2 off", "t = 2.000 s: motor 2 ok"]


def test_motor_loss_scales_thrust_and_drag_torque(tiltarm_plant):
    p = tiltarm_plant
    trim, x, u = _hover(p)
    healthy = f(0.0, x, u, p)
    assert np.abs(healthy[3:6]).max() < 1e-9 and np.abs(healthy[10:13]).max() < 1e-9      # a hover
    q = PlantFaults(p, [parse_fault("motor 2 loss 0.3 at 0")]).apply(0.0, u, 0.004)
    d = f(0.0, x, u, q)
    af = p.airframe
    r = af.rotors[1]
    thrust = r.thrust_coef_n_s2 * trim.rotor_speed_rad_s[1] ** 2
    lost = 0.3 * thrust * r.thrust_direction(trim.tilt_rad[1])              # body FRD, level: world
    np.testing.assert_allclose(d[3:6], -lost / af.mass_kg, atol=1e-9)
    drag = r.spin * r.drag_coef_n_m_s2 * trim.rotor_speed_rad_s[1] ** 2 * r.thrust_direction(trim.tilt_rad[1])
    moment = np.cross(r.position_m, -lost) - 0.3 * drag
    np.testing.assert_allclose(np.asarray(af.inertia_kg_m2) @ d[10:13], moment, atol=1e-9)


def test_motor_off_spins_down_stuck_holds_slow_lags(tiltarm_plant):
    p = tiltarm_plant
    _, x, u = _hover(p)
    om = x[BASE + 0]
    tau = p.airframe.rotors[0].motor.time_constant_s
    off = PlantFaults(p, [parse_fault("motor 1 off at 0")]).apply(0.0, u, 0.004)
    assert f(0.0, x, u, off)[BASE] == pytest.approx(-om / tau, rel=1e-12)     # commanded to 0 rad/s
    u2 = u.copy()
    u2[0] += 10.0                                                             # a new command...
    stuck = PlantFaults(p, [parse_fault("motor 1 stuck at 0")]).apply(0.0, u2, 0.004)
    assert f(0.0, x, u2, stuck)[BASE] == 0.0                                  # ...ignored
    healthy = f(0.0, x, u2, p)[BASE]
    slow = PlantFaults(p, [parse_fault("motor 1 slow 4 at 0")]).apply(0.0, u2, 0.004)
    assert f(0.0, x, u2, slow)[BASE] == pytest.approx(healthy / 4.0, rel=1e-12)


def _tilt_after(p, x, u, seconds, faults=None, period=0.004):
    """Fly the held command ``u`` (faults applied per sample of ``period``); the tilts per sample."""
    out = []
    for k in range(int(round(seconds / period))):
        q = p if faults is None else faults.apply(k * period, u, period)
        x, _ = integrate(x, u, DT, int(round(period / DT)), q)
        out.append(StateView(p, x).tilt)
    return np.array(out), x


def test_stuck_servo_freezes_or_drives_to_its_angle(tiltarm_plant):
    p = tiltarm_plant
    x = initial_state(p, position=(0.0, 0.0, -50.0), tilt=[0.2, 0.0, 0.0, 0.0])
    u = pack_input(p, np.zeros(4), [math.radians(-30), 0.3, 0.0, 0.0], False)
    frozen, _ = _tilt_after(p, x, u.copy(), 0.5, PlantFaults(p, [parse_fault("servo 1 stuck at 0")]))
    assert np.all(frozen[:, 0] == frozen[0, 0]) and frozen[0, 0] == pytest.approx(0.2, abs=1e-12)
    assert frozen[-1, 1] == pytest.approx(0.3 * p.airframe.rotors[1].tilt.servo.dc_gain, abs=5e-3)   # the others move
    held, _ = _tilt_after(p, x, u.copy(), 1.0, PlantFaults(p, [parse_fault("servo 1 stuck 10deg at 0")]))
    assert held[-1, 0] == pytest.approx(math.radians(10), abs=1e-5)            # whatever it is commanded


def test_rate_limited_servo_slews_at_its_limit(tiltarm_plant):
    p = tiltarm_plant
    x = initial_state(p, position=(0.0, 0.0, -50.0))
    u = pack_input(p, np.zeros(4), [math.radians(40), 0.0, 0.0, 0.0], False)
    free, _ = _tilt_after(p, x, u.copy(), 1.0, period=0.001)
    slow, _ = _tilt_after(p, x, u.copy(), 1.0, PlantFaults(p, [parse_fault("servo 1 rate 60deg/s at 0")]), period=0.001)
    rate_free = np.abs(np.diff(free[:, 0])).max() / 0.001
    rate_slow = np.abs(np.diff(slow[:, 0])).max() / 0.001
    assert rate_free > math.radians(200)                                       # the servo is fast...
    assert rate_slow <= math.radians(60) * (1 + 1e-6)                          # ...and slewed here
    # 18 deg in 0.3 s at the limit, less the servo's own start (16.9 deg here)
    assert math.radians(60) * 0.3 * 0.9 < slow[299, 0] <= math.radians(60) * 0.3
    assert slow[-1, 0] == pytest.approx(free[-1, 0], abs=1e-3)                 # then it gets there


def test_servo_lag_filters_the_command_sample_by_sample(tiltarm_plant):
    p = tiltarm_plant
    faults = PlantFaults(p, [parse_fault("servo 2 lag 0.1 at 0")])
    u = pack_input(p, np.zeros(4), [0.0, 0.0, 0.0, 0.0], False)
    faults.apply(0.0, u, 0.004)                                                 # the lag starts at 0 rad
    for k in range(1, 51):
        u[4 + 1] = 0.5                                                          # a step to 0.5 rad
        faults.apply(k * 0.004, u, 0.004)
        assert u[5] == pytest.approx(0.5 * (1.0 - math.exp(-k * 0.004 / 0.1)), rel=1e-12)
    assert isinstance(faults.log[0][1], ActuatorFault)
