"""Allocation against the thesis' (1.53)-(1.69) and the paper's B1 (17)/(21), T_u (§4.4)."""

import math

import numpy as np
import pytest

from autopilot.allocation import (AllocationError, Allocator, hover_wrench_at_attitude,
                                  input_decoupling_matrix)
from autopilot.rotation import euler_to_rot

B = 0.275
KT = 2.4619e-5
KQ = 2.8893e-7
SIG = KQ / KT


def thesis_w():
    """W of (1.61), typed from the thesis."""
    b, s = B, SIG
    return np.array([
        [0, 0, 0, 0, 0, -1, 0, 1],
        [0, 0, 0, 0, 1, 0, -1, 0],
        [-1, -1, -1, -1, 0, 0, 0, 0],
        [0, -b, 0, b, 0, s, 0, -s],
        [b, 0, -b, 0, s, 0, -s, 0],
        [-s, s, -s, s, b, b, b, b],
    ], dtype=float)


def thesis_pinv():
    """Closed form (1.66)."""
    b, s = B, SIG
    d = s / (4 * (b * b + s * s))
    e = b / (4 * (b * b + s * s))
    return np.array([
        [0, -s / (2 * b), -0.25, 0, 1 / (2 * b), -d],
        [-s / (2 * b), 0, -0.25, -1 / (2 * b), 0, d],
        [0, s / (2 * b), -0.25, 0, -1 / (2 * b), -d],
        [s / (2 * b), 0, -0.25, 1 / (2 * b), 0, d],
        [0, 0.5, 0, 0, 0, e],
        [-0.5, 0, 0, 0, 0, e],
        [0, -0.5, 0, 0, 0, e],
        [0.5, 0, 0, 0, 0, e],
    ])


def thesis_wrench(om, al):
    """(1.53)-(1.58) term by term."""
    o2 = np.asarray(om) ** 2
    s, c = np.sin(al), np.cos(al)
    kt, kq, b = KT, KQ, B
    fx = -kt * s[1] * o2[1] + kt * s[3] * o2[3]
    fy = kt * s[0] * o2[0] - kt * s[2] * o2[2]
    fz = -kt * (c * o2).sum()
    l_ = kq * s[1] * o2[1] - kq * s[3] * o2[3] - kt * b * c[1] * o2[1] + kt * b * c[3] * o2[3]
    m_ = kq * s[0] * o2[0] - kq * s[2] * o2[2] + kt * b * c[0] * o2[0] - kt * b * c[2] * o2[2]
    n_ = (-kq * c[0] * o2[0] + kq * c[1] * o2[1] - kq * c[2] * o2[2] + kq * c[3] * o2[3]
          + kt * b * (s * o2).sum())
    return np.array([fx, fy, fz, l_, m_, n_])


def test_effectiveness_is_thesis_w(tiltarm_alloc):
    np.testing.assert_allclose(tiltarm_alloc.matrix, thesis_w(), rtol=0, atol=1e-15)
    assert tiltarm_alloc.eff.inputs[:2] == ("m1.vertical", "m2.vertical")
    assert tiltarm_alloc.eff.inputs[4] == "m1.lateral"


def test_pinv_equals_closed_form_1_66(tiltarm_alloc):
    np.testing.assert_allclose(tiltarm_alloc.pinv, thesis_pinv(), rtol=0, atol=1e-12)
    assert tiltarm_alloc.rank == 6


def test_effectiveness_reproduces_1_53_to_1_58(tiltarm_alloc, rng):
    for _ in range(200):
        om = rng.uniform(100, 680, 4)
        al = rng.uniform(-1.3, 1.3, 4)
        np.testing.assert_allclose(tiltarm_alloc.wrench_from_actuators(om, al), thesis_wrench(om, al),
                                   rtol=1e-12, atol=1e-12)


def test_wrench_actuator_round_trip(tiltarm_alloc, rng):
    for _ in range(200):
        om = rng.uniform(380, 500, 4)
        al = rng.uniform(-0.4, 0.4, 4)
        w = tiltarm_alloc.wrench_from_actuators(om, al)
        a = tiltarm_alloc.allocate(w)
        assert not a.saturated
        np.testing.assert_allclose(a.wrench, w, rtol=0, atol=1e-9)
        np.testing.assert_allclose(tiltarm_alloc.wrench_from_actuators(a.rotor_speed_rad_s, a.tilt_rad), w,
                                   rtol=0, atol=1e-9)
        # and back again: the allocation is a fixed point
        b = tiltarm_alloc.allocate(a.wrench)
        np.testing.assert_allclose(b.rotor_speed_rad_s, a.rotor_speed_rad_s, rtol=1e-9)
        np.testing.assert_allclose(b.tilt_rad, a.tilt_rad, atol=1e-9)


def test_tiltarm_hover_trim(tiltarm_alloc):
    trim = tiltarm_alloc.trim
    np.testing.assert_allclose(trim.rotor_speed_rad_s, 435.06, atol=0.05)
    np.testing.assert_allclose(trim.throttle_pct, 58.79, atol=0.02)
    np.testing.assert_allclose(trim.tilt_rad, 0.0, atol=1e-12)
    assert trim.rotor_speed_rad_s[0] == pytest.approx(math.sqrt(1.9 * 9.81 / (4 * KT)), rel=1e-12)


def test_tilted_hover_pins_spin_convention(tiltarm, tiltarm_alloc):
    r = euler_to_rot(math.radians(15), math.radians(25), 0.0)
    w = hover_wrench_at_attitude(tiltarm, r)
    a = tiltarm_alloc.allocate(w)
    np.testing.assert_allclose(np.degrees(a.tilt_rad), [-27.7, -45.2, 28.7, 42.8], atol=0.05)
    np.testing.assert_allclose(a.rotor_speed_rad_s, [437, 475, 430, 485], atol=0.5)
    np.testing.assert_allclose(a.wrench, w, atol=1e-12)
    # flipped spins in the mixer's belief: the same request gives other tilts, and the true
    # airframe then produces roll/pitch moments instead of zero (the class of sign error this pins)
    flipped = Allocator(_flip_spins(tiltarm))
    b = flipped.allocate(w)
    true_wrench = tiltarm_alloc.wrench_from_actuators(b.rotor_speed_rad_s, b.tilt_rad)
    np.testing.assert_allclose(true_wrench[:3], w[:3], atol=1e-9)
    assert np.linalg.norm(true_wrench[3:5]) > 0.2     # about 0.185 and 0.103 N*m


def _flip_spins(af):
    import dataclasses
    rotors = tuple(dataclasses.replace(r, spin=-r.spin) for r in af.rotors)
    return dataclasses.replace(af, rotors=rotors)


def test_saturation_clamps_and_reports(tiltarm, tiltarm_alloc):
    w = np.array([30.0, 0.0, -80.0, 0.0, 0.0, 3.0])
    a = tiltarm_alloc.allocate(w)
    assert a.saturated and a.rotor_saturated.any()
    lo, hi = tiltarm.rotors[0].motor.speed_min_rad_s, tiltarm.rotors[0].motor.speed_max_rad_s
    assert np.all(a.rotor_speed_rad_s >= lo - 1e-12) and np.all(a.rotor_speed_rad_s <= hi + 1e-12)
    assert np.all(np.abs(a.tilt_rad) <= math.radians(80) + 1e-12)
    np.testing.assert_allclose(a.throttle_pct[a.rotor_saturated & (a.rotor_speed_rad_s > 600)], 100.0)
    # the returned wrench is what the clamped actuators really make, and it is not the request
    np.testing.assert_allclose(a.wrench, tiltarm_alloc.wrench_from_actuators(a.rotor_speed_rad_s, a.tilt_rad),
                               atol=1e-12)
    assert np.linalg.norm(a.wrench - w) > 1.0


def test_tilt_saturation_projects_the_request(tiltarm_alloc):
    # a large lateral force at low thrust needs tilts beyond 80 deg
    w = np.array([0.0, 15.0, -1.0, 0.0, 0.0, 0.0])
    a = tiltarm_alloc.allocate(w)
    assert list(a.tilt_saturated) == [True, False, True, False]
    np.testing.assert_allclose(np.degrees(a.tilt_rad[[0, 2]]), [80.0, -80.0])
    # the thrust of a clamped rotor is the projection of its requested force on the reachable
    # direction (1.67)-(1.69): recompute it from the unclamped virtual inputs
    v = tiltarm_alloc.pinv @ w
    for i, j in ((0, 4), (2, 6)):
        proj = v[i] * math.cos(a.tilt_rad[i]) + v[j] * math.sin(a.tilt_rad[i])
        f = max(proj, 0.0)
        om = min(max(math.sqrt(f / KT), 80.49), 683.59)
        assert a.rotor_speed_rad_s[i] == pytest.approx(om, rel=1e-12)
    np.testing.assert_allclose(a.wrench, tiltarm_alloc.wrench_from_actuators(a.rotor_speed_rad_s, a.tilt_rad),
                               atol=1e-12)
    # clamping is per actuator: the achieved wrench has moments that were not asked for
    assert np.abs(a.wrench[3:]).max() > 0.05


def test_downward_demand_keeps_trim_tilt_deterministically(tiltarm_alloc):
    """A rotor asked to push down idles at its trim tilt; round-off cannot flip it +-80 deg."""
    base = tiltarm_alloc.trim.wrench + np.array([0.0, 0.0, 0.0, 3.0, 0.0, 0.0])
    results = []
    for fx in (1e-9, -1e-9, 0.0):
        a = tiltarm_alloc.allocate(base + np.array([fx, 0, 0, 0, 0, 0]))
        results.append(a)
        assert a.tilt_rad[1] == 0.0                     # m2 would need to push downwards
        assert a.rotor_speed_rad_s[1] == pytest.approx(80.49)   # idle
    np.testing.assert_allclose(results[0].wrench, results[1].wrench, atol=1e-6)


def test_input_jacobian_at_a_tilted_point(tiltarm_alloc, rng):
    om = rng.uniform(380, 500, 4)
    al = rng.uniform(-0.6, 0.6, 4)
    jac = tiltarm_alloc.input_jacobian(om, al)
    num = np.zeros_like(jac)
    for i in range(4):
        h = 1e-4 * om[i] ** 2
        d = np.zeros(4)
        d[i] = h
        num[:, i] = (tiltarm_alloc.wrench_from_actuators(np.sqrt(om ** 2 + d), al)
                     - tiltarm_alloc.wrench_from_actuators(np.sqrt(om ** 2 - d), al)) / (2 * h)
        d = np.zeros(4)
        d[i] = 1e-6
        num[:, 4 + i] = (tiltarm_alloc.wrench_from_actuators(om, al + d)
                         - tiltarm_alloc.wrench_from_actuators(om, al - d)) / 2e-6
    np.testing.assert_allclose(jac, num, rtol=1e-6, atol=1e-9)


def test_bad_wrench_rejected(tiltarm_alloc):
    for bad in ([np.nan, 0, 0, 0, 0, 0], [0, 0, 0], [0, 0, np.inf, 0, 0, 0]):
        with pytest.raises(AllocationError, match="6 finite numbers"):
            tiltarm_alloc.allocate(np.array(bad, dtype=float))


# ---------------- tandem (paper) -------------------------------------------------------------

M, G = 0.8, 9.81
IXX, IYY, IZZ = 15.67e-3, 62.68e-3, 75.20e-3
LB, LS, LSH = 0.6, 0.3, 0.03
KFB, KFS, KDB, KDS = 769.28e-7, 192.32e-7, 16.012e-7, 4.003e-7
WEQ2 = WEQ4 = 110.0 ** 2
WEQ1 = (M * G - 2 * KFS * WEQ2) / (2 * KFB)     # thrust balance

#: (17)/(21): rows roll, pitch, yaw, z in the paper's z-up frame; columns w1..w4 (squared), a2, a4
PAPER_B1 = np.array([
    [0, KFS * LS, 0, -KFS * LS, KDS * WEQ2, -KDS * WEQ4],
    [-KFB * LB, 0, KFB * LB, 0, KFS * LSH * WEQ2, KFS * LSH * WEQ4],
    [KDB, KDS, -KDB, -KDS, -KFS * LS * WEQ2, KFS * LS * WEQ4],
    [KFB, KFS, KFB, KFS, 0, 0],
])
#: z-up (x fwd, y left, z up) -> FRD: the pitch, yaw and z rows change sign
ZUP_TO_FRD = np.diag([1.0, -1.0, -1.0, -1.0])


def tandem_b1_frd(alloc):
    jac = alloc.input_jacobian()
    return jac[[3, 4, 5, 2], :]   # rows L, M, N, Fz


def test_tandem_hover_trim(tandem_alloc):
    w2 = tandem_alloc.trim.rotor_speed_rad_s ** 2
    np.testing.assert_allclose(w2[[1, 3]], 110.0 ** 2, rtol=1e-12)
    np.testing.assert_allclose(w2[[0, 2]], WEQ1, rtol=1e-10)
    np.testing.assert_allclose(tandem_alloc.trim.tilt_rad, 0.0, atol=1e-12)


def test_tandem_b1_equals_paper_17(tandem_alloc):
    np.testing.assert_allclose(tandem_b1_frd(tandem_alloc), ZUP_TO_FRD @ PAPER_B1, rtol=1e-12, atol=1e-15)


def test_tandem_decoupling_tu(tandem_alloc):
    b1 = tandem_b1_frd(tandem_alloc)
    tu = input_decoupling_matrix(b1)
    np.testing.assert_allclose(b1 @ tu, np.eye(4), atol=1e-10)   # cond(B1) ~ 1.2e4
    # the same T_u from the paper's own (z-up) B1 up to the frame change
    tu_paper = input_decoupling_matrix(PAPER_B1)
    np.testing.assert_allclose(tu, tu_paper @ ZUP_TO_FRD, rtol=1e-9, atol=1e-9)
    with pytest.raises(AllocationError, match="rank"):
        input_decoupling_matrix(np.vstack([b1, b1[:1]]))


def test_tandem_missing_lateral_force(tandem_alloc):
    assert tandem_alloc.rank == 5
    np.testing.assert_array_equal(tandem_alloc.matrix[1], 0.0)   # no Fy from any input
    extra = np.array([0.2, 0.0, -0.3, 0.01, -0.02, 0.005])
    w = tandem_alloc.trim.wrench + extra
    a = tandem_alloc.allocate(w)
    assert not a.saturated
    np.testing.assert_allclose(a.wrench, w, atol=1e-9)      # every producible axis is met
    b = tandem_alloc.allocate(w + np.array([0.0, 0.5, 0.0, 0.0, 0.0, 0.0]))
    np.testing.assert_allclose(b.rotor_speed_rad_s, a.rotor_speed_rad_s, rtol=1e-12)  # Fy ignored
    np.testing.assert_allclose(b.tilt_rad, a.tilt_rad, atol=1e-12)
    assert b.wrench[1] == 0.0 and b.requested[1] == 0.5


def test_unhoverable_airframes_rejected(tandem, tiltarm):
    import dataclasses

    def with_rotor(af, i, **changes):
        rotors = list(af.rotors)
        rotors[i] = dataclasses.replace(rotors[i], **changes)
        return dataclasses.replace(af, rotors=tuple(rotors))

    with pytest.raises(AllocationError, match="cannot hover level: wrench residual"):
        Allocator(with_rotor(tandem, 1, hover_speed_rad_s=300.0))       # unbalances roll
    both = with_rotor(with_rotor(tandem, 1, hover_speed_rad_s=460.0), 3, hover_speed_rad_s=460.0)
    with pytest.raises(AllocationError, match="big_front, big_rear would have to push downwards"):
        Allocator(both)                                                  # small rotors out-lift the weight
    with pytest.raises(AllocationError, match="outside the motors' range"):
        Allocator(dataclasses.replace(tiltarm, mass_kg=8.0))             # 683 rad/s is not enough
    tilt = dataclasses.replace(tiltarm.rotors[0].tilt, min_rad=math.radians(-5), max_rad=math.radians(5))
    canted = with_rotor(tiltarm, 0, thrust_axis=np.array([0.0, math.sin(0.35), -math.cos(0.35)]), tilt=tilt)
    with pytest.raises(AllocationError, match="outside the servo limits"):
        Allocator(canted)
