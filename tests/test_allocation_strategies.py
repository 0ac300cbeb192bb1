"""The allocation strategies (weighted pseudo-inverse, sequential desaturation, the null-space
objective), the allocation over the actuators that work after a fault, and flights through
actuator faults in process, each against hand-computed values or the healthy flight."""

import math

import numpy as np
import pytest

from autopilot.control import registered
from autopilot.allocation import (AllocationConfig, AllocationError, Allocator, hover_wrench_at_attitude,
                                  weighted_pinv)
from autopilot.core import FlightCore
from autopilot.faults import FaultedAllocator, level_setpoint
from autopilot.messages import Setpoint
from autopilot.rotation import euler_to_rot, rot_to_euler
from params.faults import parse_fault
from sim.inprocess.fly import fly_scenario


def _request(af, k=1.05):
    return np.array([0.3, -0.2, -af.weight_n * k, 0.05, -0.04, 0.02])


def test_weighted_pinv_is_the_closed_form_on_a_diagonal_weight(tiltarm):
    e = Allocator(tiltarm).matrix
    q = np.array([1.0, 2.0, 3.0, 4.0, 0.5, 6.0, 7.0, 8.0])
    qi = np.diag(1.0 / q)
    closed = qi @ e.T @ np.linalg.inv(e @ qi @ e.T)              # least v^T Q v with W v = w
    np.testing.assert_allclose(weighted_pinv(e, q), closed, rtol=0, atol=1e-12)
    np.testing.assert_allclose(weighted_pinv(e, np.ones(8)), np.linalg.pinv(e), rtol=0, atol=1e-14)
    w = _request(tiltarm)
    v = weighted_pinv(e, q) @ w
    # any other solution of W v = w costs more: move along the null space
    null = np.linalg.svd(e)[2][6:].T
    for z in (np.array([0.1, 0.0]), np.array([0.0, -0.1]), np.array([0.05, 0.05])):
        other = v + null @ z
        assert np.allclose(e @ other, w, atol=1e-12) and other @ (q * other) > v @ (q * v)
    with pytest.raises(AllocationError, match="positive"):
        weighted_pinv(e, -q)


def test_lateral_weight_trades_tilt_for_speed(tiltarm):
    w = _request(tiltarm)
    plain = Allocator(tiltarm).allocate(w)
    heavy = Allocator(tiltarm, AllocationConfig(lateral_weight=10.0)).allocate(w)
    light = Allocator(tiltarm, AllocationConfig(lateral_weight=0.1)).allocate(w)
    for a in (plain, heavy, light):
        np.testing.assert_allclose(a.wrench, w, atol=1e-9)            # the same wrench...
    tilt = [np.abs(a.tilt_rad).sum() for a in (light, plain, heavy)]
    assert tilt[0] > tilt[1] > tilt[2]                                # ...with less tilt the heavier it weighs


def test_energy_weight_loads_the_rotors_that_cost_less_per_newton(tandem):
    a = Allocator(tandem)
    e = Allocator(tandem, AllocationConfig(energy_weight=1))
    sigma_omega = np.array([r.torque_ratio_m for r in tandem.rotors]) * a.trim.rotor_speed_rad_s
    np.testing.assert_allclose(e.weights[e.eff.vertical_index], sigma_omega / sigma_omega.mean(), rtol=1e-12)
    w = a.trim.wrench + np.array([0.0, 0.0, -2.0, 0.0, 0.0, 0.0])     # 2 N more thrust
    da = a.allocate(w).rotor_speed_rad_s - a.trim.rotor_speed_rad_s
    de = e.allocate(w).rotor_speed_rad_s - e.trim.rotor_speed_rad_s
    cheap = int(np.argmin(sigma_omega))
    dear = int(np.argmax(sigma_omega))
    # the cheaper rotor takes a larger share of the extra thrust when weighted by energy
    share = lambda d: (d[cheap] * a.trim.rotor_speed_rad_s[cheap]) / (d[dear] * a.trim.rotor_speed_rad_s[dear])  # noqa: E731
    assert share(de) > share(da)


def test_desaturation_keeps_the_moments_when_thrust_saturates(tiltarm):
    big = np.array([0.0, 0.0, -tiltarm.weight_n * 3.0, 0.05, -0.04, 0.02])     # beyond the motors
    plain = Allocator(tiltarm).allocate(big)
    desat = Allocator(tiltarm, AllocationConfig(method=1)).allocate(big)
    assert plain.saturated and np.abs(plain.wrench[3:] - big[3:]).max() > 1e-3   # clamping loses them
    assert not desat.saturated
    np.testing.assert_allclose(desat.wrench[3:], big[3:], rtol=0, atol=1e-9)      # the moments, exactly
    assert -tiltarm.weight_n * 3.0 < desat.wrench[2] < -tiltarm.weight_n          # the thrust gave way
    np.testing.assert_allclose(desat.requested, big)
    # a feasible request is untouched
    w = _request(tiltarm)
    np.testing.assert_allclose(Allocator(tiltarm, AllocationConfig(method=1)).allocate(w).wrench, w, atol=1e-9)


def test_desaturation_gives_up_lateral_force_before_thrust(tiltarm):
    # a lateral force too large for the tilt limits, with an ordinary thrust and moments
    w = np.array([tiltarm.weight_n * 2.0, 0.0, -tiltarm.weight_n, 0.02, 0.0, 0.0])
    a = Allocator(tiltarm, AllocationConfig(method=1)).allocate(w)
    assert not a.saturated
    np.testing.assert_allclose(a.wrench[2:], w[2:], atol=1e-9)
    assert 0.0 < a.wrench[0] < w[0]


@pytest.mark.parametrize("objective", [1, 2])
def test_null_space_objective_moves_the_actuators_not_the_wrench(tiltarm, objective):
    w = _request(tiltarm)
    plain = Allocator(tiltarm).allocate(w)
    alloc = Allocator(tiltarm, AllocationConfig(null_objective=objective))
    moved = alloc.allocate(w)
    assert not moved.saturated
    np.testing.assert_allclose(moved.wrench, w, rtol=0, atol=1e-9)
    np.testing.assert_allclose(alloc.wrench_from_actuators(moved.rotor_speed_rad_s, moved.tilt_rad), w, atol=1e-9)
    change = max(np.abs(moved.rotor_speed_rad_s - plain.rotor_speed_rad_s).max(),
                 np.degrees(np.abs(moved.tilt_rad - plain.tilt_rad)).max())
    assert change > 1e-3
    if objective == 1:                                     # less total shaft power, sum Kq Omega^3
        kq = np.array([r.drag_coef_n_m_s2 for r in tiltarm.rotors])
        assert np.sum(kq * moved.rotor_speed_rad_s ** 3) < np.sum(kq * plain.rotor_speed_rad_s ** 3)
    else:                                                  # tilts nearer the middle of their range
        assert np.sum(moved.tilt_rad ** 2) < np.sum(plain.tilt_rad ** 2)


def test_allocation_parameters_reach_the_flight_core(tiltarm):
    core = FlightCore(tiltarm, "geometric", parameters={"CA_METHOD": 1, "CA_NULL": 2, "CA_W_LAT": 3.0})
    cfg = core.alloc.config
    assert (cfg.method, cfg.null_objective, cfg.lateral_weight) == (1, 2, 3.0)
    assert core.set_parameter("CA_NULL", 0) == "" and core.alloc.config.null_objective == 0
    assert "out of range" in core.set_parameter("CA_METHOD", 7) and core.alloc.config.method == 1


# -- the allocation over what works -----------------------------------------------------------------

def test_a_stuck_servo_becomes_a_fixed_rotor(tiltarm):
    full = Allocator(tiltarm)
    fa = FaultedAllocator(full, [parse_fault("servo 3 stuck 10deg at 0")])
    for att in ((0.0, 0.0, 0.0), (math.radians(8), 0.0, 0.3), (0.0, math.radians(-8), 1.0)):
        w = hover_wrench_at_attitude(tiltarm, euler_to_rot(*att)) + np.array([0.2, -0.1, 0.0, 0.01, 0.0, 0.005])
        a = fa.allocate(w)
        assert not a.saturated
        np.testing.assert_allclose(a.wrench, w, atol=1e-9)
        assert a.tilt_rad[2] == pytest.approx(math.radians(10), abs=1e-15)       # it holds its angle
        # the physics' forward model of those actuators gives the same wrench
        np.testing.assert_allclose(full.wrench_from_actuators(a.rotor_speed_rad_s, a.tilt_rad), w, atol=1e-9)
    assert fa.rank == 6 and fa.can_hover and fa.level_only
    assert "servo 3 (stuck at 10.0 deg): 7 actuators left" in fa.authority()


def test_a_weak_motor_is_given_more_speed(tiltarm):
    full = Allocator(tiltarm)
    w = full.trim.wrench
    fa = FaultedAllocator(full, [parse_fault("motor 2 loss 0.3 at 0")])
    a = fa.allocate(w)
    healthy = full.allocate(w)
    # the same thrust from 70 % effectiveness needs 1/sqrt(0.7) of the speed
    assert a.rotor_speed_rad_s[1] == pytest.approx(healthy.rotor_speed_rad_s[1] / math.sqrt(0.7), rel=1e-9)
    truth_wrench = full.wrench_from_actuators(a.rotor_speed_rad_s * np.array([1, math.sqrt(0.7), 1, 1]), a.tilt_rad)
    np.testing.assert_allclose(truth_wrench, w, atol=1e-9)
    assert fa.can_hover and not fa.level_only
    assert "motor 2 (70% effective): 8 actuators left, every axis" in fa.authority()


def test_a_tiltarm_with_a_motor_off_cannot_hover_level(tiltarm):
    fa = FaultedAllocator(Allocator(tiltarm), [parse_fault("motor 1 off at 0")])
    assert fa.rank == 6 and not fa.can_hover
    # the moment balance about the remaining side rotors leaves the opposite one no thrust
    speeds = fa.inner.trim.rotor_speed_rad_s
    assert speeds[1] == pytest.approx(tiltarm.rotors[2].motor.speed_min_rad_s)    # clamped from 0
    assert "no level hover" in fa.authority() and fa.authority().endswith("landing")
    a = fa.allocate(fa.full.trim.wrench)
    assert a.rotor_speed_rad_s[0] == 0.0 and a.throttle_pct[0] == pytest.approx(fa.full.throttle([0.0])[0])


def test_tandem_loses_yaw_with_a_stuck_servo(tandem):
    fa = FaultedAllocator(Allocator(tandem), [parse_fault("servo 1 stuck at 0")])
    assert fa.lost_axes == ("N",) and not fa.can_hover
    ok = FaultedAllocator(Allocator(tandem), [parse_fault("servo 1 stuck at 0"), parse_fault("servo 1 ok at 1")])
    assert ok.can_hover and ok.authority().startswith("every actuator healthy")


def test_level_setpoint_keeps_heading_and_yaw_rate():
    r = euler_to_rot(0.2, -0.1, 1.3)
    w = np.array([0.1, -0.2, 0.7])
    sp = Setpoint(t=1.0, position=np.array([1.0, 2.0, -3.0]), rotation=r, angular_velocity=w,
                  angular_acceleration=np.array([0.0, 0.0, 0.3]))
    lv = level_setpoint(sp)
    roll, pitch, yaw = rot_to_euler(lv.rotation)
    assert (roll, pitch) == (pytest.approx(0.0, abs=1e-15), pytest.approx(0.0, abs=1e-15))
    assert yaw == pytest.approx(math.atan2(r[1, 0], r[0, 0]), abs=1e-15)
    assert lv.angular_velocity[2] == pytest.approx((r @ w)[2]) and lv.angular_velocity[:2].tolist() == [0.0, 0.0]
    np.testing.assert_array_equal(lv.position, sp.position)


# -- flights through faults, in process -----------------------------------------------------------

def test_eight_with_a_servo_stuck_at_zero_aware_against_unaware():
    fault = [parse_fault("servo 3 stuck 0deg at 10")]
    aware, log = fly_scenario("eight", "tiltarm", "geometric", faults=fault)
    unaware, _ = fly_scenario("eight", "tiltarm", "geometric", faults=fault, fault_aware=False)
    assert aware["stable"] and aware["pos_err_after_fault_max_m"] < 0.06      # healthy eight: 0.053 m
    assert not unaware["stable"] and unaware["att_err_after_fault_max_deg"] > 90.0
    assert log.faults[0][0] == pytest.approx(10.0) and "attitude held level" in log.faults[0][2]


def test_eight_with_a_weak_motor_aware_against_unaware():
    fault = [parse_fault("motor 2 loss 0.3 at 10")]
    aware, _ = fly_scenario("eight", "tiltarm", "geometric", faults=fault)
    unaware, _ = fly_scenario("eight", "tiltarm", "geometric", faults=fault, fault_aware=False)
    healthy, _ = fly_scenario("eight", "tiltarm", "geometric")
    assert aware["stable"] and aware["pos_err_after_fault_max_m"] < healthy["pos_err_max_m"] + 0.005
    assert unaware["final_pos_err_m"] > 0.05 > aware["final_pos_err_m"]       # a steady offset unaware


def test_an_airframe_file_chooses_its_allocation(tmp_path):
    from autopilot.parameters import Parameters
    from params import AIRFRAME_DIR, AirframeError, load_airframe

    text = (AIRFRAME_DIR / "tiltarm.toml").read_text()
    path = tmp_path / "tiltarm-desat.toml"
    path.write_text(text + '\n[allocation]\nmethod = "desaturation"\nlateral_weight = 2.5\nnull_objective = "power"\n')
    af = load_airframe(str(path))
    cfg = Allocator(af).config
    assert (cfg.method, cfg.lateral_weight, cfg.energy_weight, cfg.null_objective) == (1, 2.5, 0, 1)
    params = Parameters(registered()["geometric"].parameters, af)
    assert (params.values["CA_METHOD"], params.values["CA_W_LAT"], params.values["CA_NULL"]) == (1.0, 2.5, 1.0)
    core = FlightCore(af, "geometric")
    assert core.alloc.config == cfg                       # and a ground station may still change it
    assert core.set_parameter("CA_METHOD", 0) == "" and core.alloc.config.method == 0
    assert Allocator(load_airframe("tiltarm")).config == AllocationConfig()
    for bad, key, what in (('method = "magic"', "allocation.method", "'pseudo-inverse', 'desaturation'"),
                           ("lateral_weight = 0.0", "allocation.lateral_weight", "[0.001, 1000]"),
                           ("weights = 3", "allocation.weights", "unknown key")):
        path.write_text(text + f"\n[allocation]\n{bad}\n")
        with pytest.raises(AirframeError, match=r"'" + key.replace(".", r"\.") + r"'.*" + what.replace("[", r"\[")):
            load_airframe(str(path))
