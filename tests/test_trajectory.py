"""Trajectories: analytic derivatives against finite differences and the seeds' formulas."""

import math

import numpy as np
import pytest

from autopilot.rotation import euler_to_rot, rot_to_euler, vee
from autopilot.trajectory import (AttitudeSegments, EulerAttitude, Lemniscate, QuinticPath,
                                  quintic_integral, quintic_profile)
from autopilot import jet as J
from sim.inprocess.scenarios import build_scenario


def fd(fun, t, h=1e-5):
    return (np.asarray(fun(t + h)) - np.asarray(fun(t - h))) / (2 * h)


def test_quintic_path_derivatives_and_rest_ends():
    path = QuinticPath(((0.0, (0, 0, 0)), (4.0, (1, -2, -3)), (6.0, (1, -2, -3))))
    for t in (0.5, 1.7, 3.2):
        p, v, a, j, s = path(t)
        np.testing.assert_allclose(fd(lambda x: path(x)[0], t), v, rtol=1e-7)
        np.testing.assert_allclose(fd(lambda x: path(x)[1], t), a, rtol=1e-6)
        np.testing.assert_allclose(fd(lambda x: path(x)[2], t), j, rtol=1e-5)
        np.testing.assert_allclose(fd(lambda x: path(x)[3], t), s, rtol=1e-4)
    for t in (0.0, 4.0, 7.0):
        p, v, a, _, _ = path(t)
        np.testing.assert_allclose(v, 0.0, atol=1e-12)
        np.testing.assert_allclose(a, 0.0, atol=1e-12)
    np.testing.assert_allclose(path(5.0)[0], [1, -2, -3])
    with pytest.raises(ValueError):
        QuinticPath(((1.0, (0, 0, 0)), (1.0, (1, 1, 1))))


def test_quintic_integral():
    ts = np.linspace(0, 3, 30001)
    s = np.array([quintic_profile(t, 0.5, 2.5)[0] for t in ts])
    num = np.concatenate([[0], np.cumsum((s[1:] + s[:-1]) / 2 * np.diff(ts))])
    np.testing.assert_allclose([quintic_integral(t, 0.5, 2.5) for t in ts[::1000]], num[::1000], atol=1e-8)


def test_lemniscate_is_2_40():
    lem = Lemniscate(omega=0.5, ramp=5.0, laps=3.0)
    for t in (7.0, 13.3, 20.0):        # cruise: phase = phase0 + omega (t - ramp/2)
        phi = lem.phase0 + 0.5 * (t - 2.5)
        p = lem(t)[0]
        np.testing.assert_allclose(p, [math.sin(2 * phi) / (3 - math.cos(2 * phi)),
                                       2 * math.cos(phi) / (3 - math.cos(2 * phi)), -2.5], atol=1e-12)
    np.testing.assert_allclose(lem(0.0)[0], [0, 0, -2.5], atol=1e-15)      # the crossing point
    np.testing.assert_allclose(lem(lem.t_end + 1.0)[0], [0, 0, -2.5], atol=1e-12)   # back after 3 laps
    np.testing.assert_allclose(lem(lem.t_end + 1.0)[1], 0.0, atol=1e-12)


@pytest.mark.parametrize("t", [2.0, 9.0, 17.5, 39.0])
def test_lemniscate_derivatives(t):
    lem = Lemniscate()
    for k in range(4):
        np.testing.assert_allclose(fd(lambda x: lem(x)[k], t), lem(t)[k + 1], rtol=1e-5, atol=1e-7)


def test_tangent_yaw_follows_velocity_and_is_defined_at_rest():
    lem = Lemniscate()
    for t in (3.0, 11.0, 25.0):
        v = lem(t)[1]
        assert lem.tangent_yaw(t).value == pytest.approx(math.atan2(v[1], v[0]), abs=1e-12)
    assert np.linalg.norm(lem(0.0)[1]) == 0.0
    assert lem.tangent_yaw(0.0).value == pytest.approx(-3 * math.pi / 4)   # (2.41) is 0/0 here
    yaw = [lem.tangent_yaw(t).value for t in np.linspace(0, lem.t_end, 4001)]
    assert np.max(np.abs(np.diff(yaw))) < 0.03                # continuous: < 2 rad/s x 10.7 ms, no 2 pi jump


def test_attitude_segments_rates_and_poly_attitudes():
    sc = build_scenario("poly")
    att = sc.reference.attitude
    for t in (3.0, 22.0, 30.0, 50.0, 80.0):
        r, w, wd, wdd = att(t)
        rdot = fd(lambda x: att(x)[0], t)
        np.testing.assert_allclose(vee(r.T @ rdot), w, atol=1e-8)
        np.testing.assert_allclose(fd(lambda x: att(x)[1], t), wd, atol=1e-7)
        np.testing.assert_allclose(fd(lambda x: att(x)[2], t), wdd, atol=1e-6)
    d = math.degrees
    np.testing.assert_allclose([d(a) for a in rot_to_euler(att(0.0)[0])], [0, 0, 70], atol=1e-9)
    np.testing.assert_allclose([d(a) for a in rot_to_euler(att(40.0)[0])], [0, 25, 90], atol=1e-9)
    # thesis: "-180 deg around Z_b ... final attitude [0 -25 -90] deg"
    np.testing.assert_allclose([d(a) for a in rot_to_euler(att(60.0)[0])], [0, -25, -90], atol=1e-9)
    np.testing.assert_allclose(att(90.0)[0], np.eye(3), atol=1e-12)
    with pytest.raises(ValueError, match="no unique axis"):
        AttitudeSegments(np.eye(3), ((0.0, 1.0, ("to", euler_to_rot(0, 0, math.pi))),))(0.5)


def test_euler_attitude_rates_match_1_26():
    def angles(t):
        tt = J.Jet([t, 1.0])
        return 0.3 * J.sin(tt), 0.2 * J.cos(0.5 * tt), 0.7 * tt
    att = EulerAttitude(angles)
    for t in (0.4, 2.0):
        r, w, wd, wdd = att(t)
        np.testing.assert_allclose(vee(r.T @ fd(lambda x: att(x)[0], t)), w, atol=1e-8)
        np.testing.assert_allclose(fd(lambda x: att(x)[1], t), wd, atol=1e-7)
        np.testing.assert_allclose(fd(lambda x: att(x)[2], t), wdd, atol=1e-6)


def test_eight_scenario_reference():
    sc = build_scenario("eight")
    sp0 = sc.reference(0.0)
    np.testing.assert_allclose(sp0.position, [0, 0, -2.5], atol=1e-15)
    np.testing.assert_allclose(sp0.rotation, sc.start_rotation)
    rolls = [rot_to_euler(sc.reference(t).rotation)[0] for t in np.linspace(6, 35, 600)]
    assert max(rolls) == pytest.approx(math.radians(15), abs=math.radians(0.2))
    cone_rolls = [rot_to_euler(build_scenario("eight-cone").reference(t).rotation)[0] for t in np.linspace(6, 35, 600)]
    assert max(cone_rolls) == pytest.approx(math.radians(30), abs=math.radians(0.3))
    assert abs(rot_to_euler(sc.reference(0.5).rotation)[0]) < math.radians(0.1)   # amplitude ramps in
    lvl = build_scenario("eight-level")
    assert max(abs(rot_to_euler(lvl.reference(t).rotation)[0]) for t in np.linspace(0, 60, 200)) < 1e-12
