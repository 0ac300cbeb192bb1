"""Geometric control with dynamic reference attitude and thrust cone (thesis §3.2, App. A)."""

import math

import numpy as np
import pytest

from autopilot.control.geometric import Geometric
from autopilot.control.geometric_cone import GeometricCone, unit_derivatives, projection
from autopilot.messages import Setpoint, VehicleState
from autopilot.rotation import euler_to_quat, euler_to_rot
from sim.inprocess.fly import fly_scenario


def state(t=0.0, p=(0, 0, -1.0), v=(0, 0, 0), rpy=(0, 0, 0), w=(0, 0, 0)):
    return VehicleState(t=t, position=np.array(p, float), velocity=np.array(v, float),
                        quaternion=euler_to_quat(*rpy), angular_velocity=np.array(w, float))


def test_unit_vector_derivatives_a3_a6():
    x = lambda t: np.array([np.sin(t), 2 + t * t, np.cos(3 * t)])
    xd = lambda t: np.array([np.cos(t), 2 * t, -3 * np.sin(3 * t)])
    xdd = lambda t: np.array([-np.sin(t), 2.0, -9 * np.cos(3 * t)])
    t, h = 0.4, 1e-5
    n, nd, ndd = unit_derivatives(x(t), xd(t), xdd(t))
    unit = lambda s: x(s) / np.linalg.norm(x(s))
    np.testing.assert_allclose(n, unit(t))
    np.testing.assert_allclose(nd, (unit(t + h) - unit(t - h)) / (2 * h), atol=1e-8)
    np.testing.assert_allclose(ndd, (unit(t + h) - 2 * unit(t) + unit(t - h)) / h ** 2, atol=1e-4)


def test_projection_operator_3_60():
    delta, eps, gamma = math.sin(math.radians(15)), 0.1, np.eye(2) * 10
    inside = np.array([0.05, 0.0])
    y = np.array([1.0, 0.5])
    np.testing.assert_array_equal(projection(inside, y, delta, eps, gamma), y)     # f <= 0: untouched
    on_bound = np.array([delta, 0.0])                                           # f = 1 on the bound
    out = projection(on_bound, y, delta, eps, gamma)
    np.testing.assert_allclose(out, [0.0, 0.5], atol=1e-12)                      # radial part removed
    inward = np.array([-1.0, 0.5])
    np.testing.assert_array_equal(projection(on_bound, inward, delta, eps, gamma), inward)
    # in the smoothing band f in (0, 1) only a fraction f of the radial part goes
    mid = np.array([delta / math.sqrt(1 + eps / 2) / math.sqrt(1 + eps) * math.sqrt(1 + eps), 0.0])
    f = ((1 + eps) * mid @ mid - delta ** 2) / (eps * delta ** 2)
    assert 0 < f < 1
    np.testing.assert_allclose(projection(mid, y, delta, eps, gamma), [1.0 - f, 0.5], atol=1e-12)


def test_reduces_to_geometric_when_unconstrained(tiltarm):
    cone = GeometricCone(tiltarm)              # Table 3.2 gains
    geo = Geometric(tiltarm, kp=16.0, kv=4.0, kr=0.75, kw=0.1875)
    sp = Setpoint(t=0.0, position=np.array([0, 0, -1.0]), rotation=euler_to_rot(0.1, 0.0, 0.3))
    s = state(p=(0.02, -0.01, -1.0), rpy=(0.1, 0.0, 0.3))
    wc, wg = cone.update(s, sp), geo.update(s, sp)
    np.testing.assert_allclose(cone.last_rdc, sp.rotation, atol=1e-12)    # R_dc = R_d inside the cone
    np.testing.assert_allclose(wc.force, wg.force, atol=1e-9)
    np.testing.assert_allclose(wc.torque, wg.torque, atol=1e-9)


def test_cone_limits_the_reference_tilt(tiltarm):
    cone = GeometricCone(tiltarm, theta_m=math.radians(15))
    sp = Setpoint(t=0.0, position=np.array([0, 0, -1.0]), rotation=euler_to_rot(math.radians(40), 0, 0))
    w = cone.update(state(), sp)
    ang = math.degrees(math.acos(-w.force[2] / np.linalg.norm(w.force)))
    assert ang == pytest.approx(15.0, abs=1e-6)        # commanded thrust on the cone boundary
    b3 = cone.last_rdc[:, 2]
    assert math.degrees(math.acos(b3 @ [0, 0, 1.0])) == pytest.approx(15.0, abs=1e-6)
    with pytest.raises(ValueError):
        GeometricCone(tiltarm, theta_m=math.radians(95))


def test_eight_cone_flight():
    m, log = fly_scenario("eight-cone", "tiltarm", "geometric-cone")
    f = log.wrench_allocated[:, :3]      # what the allocation really asks of the rotors
    ang = np.degrees(np.arccos(-f[:, 2] / np.linalg.norm(f, axis=1)))
    assert ang.max() <= 15.0 + 1e-6                    # inside the theta_M cone (3.24)
    assert ang.max() > 14.9                            # and the constraint was active
    assert m["stable"] and m["pos_err_max_m"] <= 0.08  # the geometric law's `eight` band
    assert m["tilt_max_deg"] <= 35.0


def test_eight_and_poly_like_geometric():
    e, _ = fly_scenario("eight", "tiltarm", "geometric-cone")
    p, _ = fly_scenario("poly", "tiltarm", "geometric-cone")
    assert e["pos_err_max_m"] <= 0.08 and e["att_err_max_deg"] <= 6.0
    assert p["pos_err_max_m"] <= 0.08 and p["att_err_max_deg"] <= 3.0


def test_modified_reference_follows_the_desired_attitude_over_time(tiltarm):
    """Unconstrained, over many ticks: R_dc stays on R_d while the set-point rotates."""
    from autopilot.rotation import rot_to_quat
    cone = GeometricCone(tiltarm)
    rate = np.array([0.0, 0.0, 0.5])
    worst = 0.0
    for k in range(300):
        t = 0.01 * k
        rd = euler_to_rot(0.0, 0.0, 0.5 * t)
        sp = Setpoint(t=t, position=np.array([0, 0, -1.0]), rotation=rd, angular_velocity=rate)
        st = VehicleState(t=t, position=np.array([0, 0, -1.0]), velocity=np.zeros(3),
                          quaternion=rot_to_quat(rd), angular_velocity=rate)
        cone.update(st, sp)
        c = 0.5 * (np.trace(rd.T @ cone.last_rdc) - 1.0)
        worst = max(worst, math.degrees(math.acos(min(1.0, c))))
    assert worst < 0.5
