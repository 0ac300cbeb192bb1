"""Physics against first principles: conservation laws, free fall, RK4 order, ground contact,
actuator step responses, the paper's hover Jacobian (17) and the thesis' tilted hover."""

import dataclasses
import math

import numpy as np
import pytest
from scipy import signal

from autopilot.allocation import hover_wrench_at_attitude
from autopilot.rotation import euler_to_quat, euler_to_rot, quat_to_rot
from sim.dynamics import f, integrate, rk4_step
from sim.model import BASE, StateView, initial_state, pack_input, pack_params, servo_state_space

DT = 1e-3


def _disarmed(p):
    return pack_input(p, np.zeros(p.n_rotors), np.zeros(p.n_tilts), armed=False)


def _no_damping(af):
    return dataclasses.replace(af, rate_damping_n_m_s=np.zeros(3))


@pytest.mark.parametrize("name", ["tiltarm", "tandem"])
def test_torque_free_body_conserves_momentum_and_energy(request, name):
    af = _no_damping(request.getfixturevalue(name))
    p = pack_params(af)
    j = np.asarray(af.inertia_kg_m2)
    w0 = np.array([1.5, -0.7, 2.0])
    x = initial_state(p, position=(0, 0, -1000.0), angular_velocity=w0,
                      quaternion=euler_to_quat(0.3, -0.2, 1.0))
    u = _disarmed(p)

    def invariants(x):
        r = quat_to_rot(x[6:10])
        w = x[10:13]
        return r @ (j @ w), 0.5 * w @ j @ w

    h0, e0 = invariants(x)
    xf, hist = integrate(x, u, DT, 10_000, p, record=True)
    h1, e1 = invariants(xf)
    assert np.linalg.norm(h1 - h0) / np.linalg.norm(h0) < 1e-9
    assert abs(e1 - e0) / e0 < 1e-9
    assert abs(np.linalg.norm(xf[6:10]) - 1.0) < 1e-15
    # the body really tumbles or precesses (not a trivial spin about a principal axis)
    assert np.linalg.norm(xf[10:13] - w0) > 0.1


def test_free_fall(tiltarm_plant):
    p = tiltarm_plant
    x = initial_state(p, position=(1.0, 2.0, -100.0))
    xf, hist = integrate(x, _disarmed(p), DT, 3000, p, record=True)
    t = 3.0
    assert xf[2] == pytest.approx(-100.0 + 0.5 * 9.81 * t * t, abs=1e-9)
    assert xf[5] == pytest.approx(9.81 * t, abs=1e-9)
    np.testing.assert_allclose(xf[0:2], [1.0, 2.0], atol=0)


def test_rk4_fourth_order(tandem):
    af = _no_damping(tandem)
    p = pack_params(af)
    x0 = initial_state(p, position=(0, 0, -1000.0), angular_velocity=(3.0, 1.0, 2.0))
    u = _disarmed(p)
    t_end = 2.0

    def run(dt):
        return integrate(x0, u, dt, int(round(t_end / dt)), p)[0]

    ref = run(0.25e-3)
    e1 = np.linalg.norm(run(8e-3)[6:13] - ref[6:13])
    e2 = np.linalg.norm(run(4e-3)[6:13] - ref[6:13])
    assert 1e-11 < e2 < e1            # well above round-off (ref error ~1e-13)
    assert 13.0 < e1 / e2 < 19.0, e1 / e2


def test_ground_holds_disarmed_vehicle(tiltarm_plant):
    p = tiltarm_plant
    x = initial_state(p)
    xf, hist = integrate(x, _disarmed(p), DT, 5000, p, record=True)
    assert np.all(np.isfinite(hist))
    np.testing.assert_array_equal(hist[:, 0:6], 0.0)
    np.testing.assert_array_equal(hist[:, 6:10], np.tile([1.0, 0, 0, 0], (5000, 1)))


def test_drop_lands_without_bounce_or_sinking(tiltarm_plant):
    p = tiltarm_plant
    x = initial_state(p, position=(0, 0, -1.0), velocity=(0.5, 0.0, 0.0))
    xf, hist = integrate(x, _disarmed(p), DT, 2000, p, record=True)
    z = hist[:, 2]
    assert np.all(z <= 0.0)
    first = int(np.argmax(z == 0.0))
    assert first > 0 and abs(first * DT - math.sqrt(2 / 9.81)) < 2 * DT
    np.testing.assert_array_equal(z[first:], 0.0)            # never leaves the ground again
    np.testing.assert_array_equal(hist[first:, 3:6], 0.0)     # stopped by the ground


def test_takeoff_lifts_off_the_ground(tiltarm_plant):
    p = tiltarm_plant
    x = initial_state(p)
    u = pack_input(p, np.full(4, 70.0), np.zeros(4), armed=True)
    xf, hist = integrate(x, u, DT, 1500, p, record=True)
    assert xf[2] < -0.3
    assert np.all(np.diff(hist[:, 2]) <= 1e-12)               # monotonic climb, no dip into ground


def test_motor_step_matches_first_order_lag(tiltarm, tiltarm_plant):
    p = tiltarm_plant
    motor = tiltarm.rotors[0].motor
    om0 = motor.speed_from_throttle(40.0)
    om1 = motor.speed_from_throttle(60.0)
    x = initial_state(p, position=(0, 0, -1000.0), rotor_speed=np.full(4, om0))
    u = pack_input(p, np.full(4, 60.0), np.zeros(4), armed=True)
    _, hist = integrate(x, u, DT, 500, p, record=True)
    om = hist[:, BASE]
    t = np.arange(1, 501) * DT
    frac = (om - om0) / (om1 - om0)
    # time to 1 - 1/e, interpolated: the time constant
    k = int(np.argmax(frac >= 1 - math.exp(-1)))
    tau = t[k - 1] + (1 - math.exp(-1) - frac[k - 1]) / (frac[k] - frac[k - 1]) * DT
    assert tau == pytest.approx(0.055, rel=0.01)
    np.testing.assert_allclose(om, om1 + (om0 - om1) * np.exp(-t / 0.055), rtol=1e-9)
    # throttle saturates at 100 %: a 150 % command settles at the 100 % speed
    u = pack_input(p, np.full(4, 150.0), np.zeros(4), armed=True)
    xf, _ = integrate(x, u, DT, 2000, p)
    np.testing.assert_allclose(xf[BASE:BASE + 4], motor.speed_max_rad_s, rtol=1e-6)


def test_servo_step_matches_transfer_function(tiltarm, tiltarm_plant):
    p = tiltarm_plant
    servo = tiltarm.rotors[0].tilt.servo
    ref = math.radians(20.0)
    x = initial_state(p, position=(0, 0, -1000.0))
    u = pack_input(p, np.zeros(4), np.full(4, ref), armed=False)
    n = 2000
    _, hist = integrate(x, u, DT, n, p, record=True)
    alpha = np.array([StateView(p, xk).tilt[0] for xk in hist])
    t = np.arange(1, n + 1) * DT
    _, y = signal.step(signal.TransferFunction(servo.numerator, servo.denominator),
                       T=np.arange(n + 1) * DT)
    y = y[1:] * ref
    np.testing.assert_allclose(alpha, y, atol=1e-6 * ref)
    final = servo.dc_gain * ref
    overshoot = alpha.max() / final - 1.0
    expect = y.max() / final - 1.0
    assert overshoot == pytest.approx(expect, rel=0.01)
    assert t[np.argmax(alpha)] == pytest.approx(t[np.argmax(y)], rel=0.01)
    assert alpha[-1] == pytest.approx(final, rel=1e-4)


@pytest.mark.parametrize(("num", "den"), [
    ("airframe", None), ([4.0], [1.0, 3.0, 4.0]), ([1.0, 2.0], [2.0, 3.0, 4.0, 5.0]),
    ([7.0, 1.0], [0.5, 1.0, 0.25]), ([3.0], [2.0, 1.0])])
def test_servo_realisation_is_scipys_controllable_canonical_form(tiltarm, num, den):
    if num == "airframe":
        servo = tiltarm.rotors[0].tilt.servo
        num, den = servo.numerator, servo.denominator
    ss = servo_state_space(num, den)
    a, b, c, d = signal.tf2ss(num, den)
    np.testing.assert_allclose(ss.a, a, rtol=1e-15, atol=0.0)
    np.testing.assert_allclose(ss.b, b[:, 0], rtol=1e-15, atol=0.0)
    np.testing.assert_allclose(ss.c, c[0], rtol=1e-15, atol=0.0)
    assert d[0, 0] == 0.0
    np.testing.assert_array_equal(servo_state_space([0.0, *num], den).c, ss.c)   # a leading zero: the same


@pytest.mark.parametrize(("num", "den", "why"), [
    ([1.0, 2.0], [1.0, 3.0], "strictly proper"), ([1.0], [0.0, 1.0], "non-zero leading"),
    ([1.0], [2.0], "degree 1 or more"), ([np.nan], [1.0, 1.0], "finite")])
def test_servo_realisation_refuses_what_is_not_a_strictly_proper_servo(num, den, why):
    with pytest.raises(ValueError, match=why):
        servo_state_space(num, den)


def test_servo_limits(tiltarm_plant):
    p = tiltarm_plant
    x = initial_state(p, position=(0, 0, -1000.0))
    u = pack_input(p, np.zeros(4), np.full(4, math.radians(120.0)), armed=False)
    _, hist = integrate(x, u, DT, 2000, p, record=True)
    alpha = np.array([StateView(p, xk).tilt for xk in hist])
    assert alpha.max() == pytest.approx(math.radians(80.0), abs=1e-12)


def _hover_state(p, trim, quaternion=(1.0, 0, 0, 0), tilt=None):
    return initial_state(p, position=(0, 0, -10.0), quaternion=quaternion,
                         rotor_speed=trim.rotor_speed_rad_s if not hasattr(trim, "shape") else trim,
                         tilt=tilt)


def test_tandem_hover_jacobian_equals_paper_17(tandem, tandem_alloc, tandem_plant):
    from test_allocation import PAPER_B1, ZUP_TO_FRD
    p = pack_params(tandem, gyroscopic=False, rotor_reaction=False)   # the paper's simplified (10)
    trim = tandem_alloc.trim
    om2 = trim.rotor_speed_rad_s ** 2
    u = pack_input(p, trim.throttle_pct, np.zeros(2))

    def accel(w2, tilt):
        x = initial_state(p, position=(0, 0, -10.0), rotor_speed=np.sqrt(w2), tilt=tilt)
        xd = f(0.0, x, u, p)
        return np.concatenate([xd[10:13], xd[5:6]])   # p q r dot, z ddot (NED)

    a0 = accel(om2, np.zeros(2))
    np.testing.assert_allclose(a0, 0.0, atol=1e-12)           # the trim is an equilibrium
    jac = np.zeros((4, 6))
    for i in range(4):
        h = 1e-3 * om2[i]
        d = np.zeros(4)
        d[i] = h
        jac[:, i] = (accel(om2 + d, np.zeros(2)) - accel(om2 - d, np.zeros(2))) / (2 * h)
    for j in range(2):
        h = 1e-4
        d = np.zeros(2)
        d[j] = h
        jac[:, 4 + j] = (accel(om2, d) - accel(om2, -d)) / (2 * h)
    inv = np.diag([1 / 15.67e-3, 1 / 62.68e-3, 1 / 75.20e-3, 1 / 0.8])
    expected = ZUP_TO_FRD @ inv @ PAPER_B1
    nz = expected != 0.0
    np.testing.assert_allclose(jac[nz], expected[nz], rtol=1e-6)
    np.testing.assert_allclose(jac[~nz], 0.0, atol=1e-9)


def test_thesis_tilted_hover_is_equilibrium(tiltarm, tiltarm_alloc, tiltarm_plant):
    p = tiltarm_plant
    roll, pitch = math.radians(15), math.radians(25)
    w = hover_wrench_at_attitude(tiltarm, euler_to_rot(roll, pitch, 0.0))
    a = tiltarm_alloc.allocate(w)
    x = initial_state(p, position=(0, 0, -10.0), quaternion=euler_to_quat(roll, pitch, 0.0),
                      rotor_speed=a.rotor_speed_rad_s, tilt=a.tilt_rad)
    u = pack_input(p, a.throttle_pct, a.tilt_rad)
    xd = f(0.0, x, u, p)
    np.testing.assert_allclose(xd[3:6], 0.0, atol=1e-12)      # no linear acceleration
    np.testing.assert_allclose(xd[10:13], 0.0, atol=1e-11)    # no angular acceleration
    np.testing.assert_allclose(xd[BASE:BASE + 4], 0.0, atol=1e-9)  # motors at their commanded speed
    # with the spins flipped in the physics the same commands do not hold the attitude
    flipped = pack_params(dataclasses.replace(
        tiltarm, rotors=tuple(dataclasses.replace(r, spin=-r.spin) for r in tiltarm.rotors)))
    xd = f(0.0, x, u, flipped)
    assert np.linalg.norm(xd[10:12]) > 10.0                   # rad/s^2 of roll/pitch acceleration


def test_disturbances_damping_and_gyroscopic_torque(tiltarm):
    af = tiltarm
    p = pack_params(af)
    j = np.asarray(af.inertia_kg_m2)
    x = initial_state(p, position=(0, 0, -10.0), quaternion=euler_to_quat(0.0, 0.0, 0.7))
    force = np.array([1.0, -2.0, 0.5])
    torque = np.array([0.01, 0.1, -0.02])
    u = pack_input(p, np.zeros(4), np.zeros(4), armed=False, force_ned=force, torque_frd=torque)
    xd = f(0.0, x, u, p)
    np.testing.assert_allclose(xd[3:6], force / af.mass_kg + [0, 0, 9.81], rtol=1e-12)  # world force
    np.testing.assert_allclose(xd[10:13], np.linalg.solve(j, torque), rtol=1e-12)       # body torque
    # rate damping (1.49)
    w = np.array([0.3, -0.2, 0.5])
    x = initial_state(p, position=(0, 0, -10.0), angular_velocity=w)
    xd = f(0.0, x, _disarmed(p), p)
    expect = np.linalg.solve(j, af.rate_damping_n_m_s * w - np.cross(w, j @ w))
    np.testing.assert_allclose(xd[10:13], expect, rtol=1e-12)


def _total_angular_momentum(p, x):
    """World-frame R (J w + sum_i h_i), h_i = -s_i I_R,i Omega_i t_i(alpha_i)."""
    af = p.airframe
    v = StateView(p, x)
    tilts = dict(zip(af.tilting_rotors, v.tilt))
    h = sum(-r.spin * r.prop_inertia_kg_m2 * v.rotor_speed[i] * r.thrust_direction(tilts.get(i, 0.0))
            for i, r in enumerate(af.rotors))
    return v.rotation @ (np.asarray(af.inertia_kg_m2) @ v.angular_velocity + h)


def test_rotor_momentum_with_spin_up_and_tilting_is_conserved(tiltarm):
    """With gyroscopic and reaction torques on, no thrust/drag/damping: total momentum is constant
    while the motors accelerate and the servos turn; without the reaction it is not."""
    rotors = tuple(dataclasses.replace(r, thrust_coef_n_s2=0.0, drag_coef_n_m_s2=0.0) for r in tiltarm.rotors)
    af = dataclasses.replace(tiltarm, rotors=rotors, rate_damping_n_m_s=np.zeros(3))
    p = pack_params(af, gyroscopic=True, rotor_reaction=True)
    x = initial_state(p, position=(0, 0, -1000.0), angular_velocity=(0.5, -0.3, 0.8),
                      rotor_speed=[300, 200, 400, 100], quaternion=euler_to_quat(0.2, 0.1, 0.3))
    u = pack_input(p, [80, 20, 60, 10], np.radians([30, -20, 10, 40]))
    h0 = _total_angular_momentum(p, x)
    xf, _ = integrate(x, u, DT, 3000, p)
    assert np.linalg.norm(_total_angular_momentum(p, xf) - h0) / np.linalg.norm(h0) < 1e-9
    v = StateView(p, xf)
    assert v.rotor_speed[0] > 500 and abs(v.tilt[3] - math.radians(40) * 1.0043) < 1e-3  # they moved
    p_off = pack_params(af, gyroscopic=True, rotor_reaction=False)
    xf, _ = integrate(x, u, DT, 3000, p_off)
    assert np.linalg.norm(_total_angular_momentum(p_off, xf) - h0) / np.linalg.norm(h0) > 0.1
    # gyroscopic off: a spinning rotor does not affect the body at all
    x = initial_state(p, position=(0, 0, -10.0), angular_velocity=(0.3, -0.2, 0.5), rotor_speed=[400, 0, 0, 0])
    u = _disarmed(p)
    xd_on = f(0.0, x, u, pack_params(af, gyroscopic=True, rotor_reaction=False))
    xd_off = f(0.0, x, u, pack_params(af, gyroscopic=False, rotor_reaction=False))
    assert np.linalg.norm(xd_on[10:13] - xd_off[10:13]) > 1.0


def test_inputs_are_converted_and_checked(tiltarm_plant):
    p = tiltarm_plant
    x = initial_state(p, position=(0, 0, -10.0)).astype(int)   # an integer state
    xd = f(0.0, x, _disarmed(p).tolist(), p)
    assert xd[5] == pytest.approx(9.81)
    assert rk4_step(list(x), _disarmed(p), DT, p)[5] == pytest.approx(9.81e-3)
    with pytest.raises(ValueError, match="needs a state of"):
        f(0.0, x[:-1], _disarmed(p), p)
