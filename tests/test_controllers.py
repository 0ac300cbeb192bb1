"""Every law against hand-computed values at chosen states (not only closed loops)."""

import math

import numpy as np
import pytest

from autopilot.control import make_controller, registered
from autopilot.control.base import Integrator, gains_from_roots
from autopilot.control.fl import FeedbackLinearization
from autopilot.control.fl_dynext import ActuatorSetpoint, FeedbackLinearizationDynExt, energy_gradient
from autopilot.control.geometric import Geometric, GeometricIntegral
from autopilot.messages import Setpoint, VehicleState
from autopilot.rotation import euler_to_quat, euler_to_rot

M, G = 1.9, 9.81
IXX, IZZ = 0.0074, 0.05


def state(t=0.0, p=(0, 0, -1.0), v=(0, 0, 0), rpy=(0, 0, 0), w=(0, 0, 0)):
    return VehicleState(t=t, position=np.array(p, float), velocity=np.array(v, float),
                        quaternion=euler_to_quat(*rpy), angular_velocity=np.array(w, float))


def sp(p=(0, 0, -1.0), **kw):
    return Setpoint(t=0.0, position=np.array(p, float), **kw)


def test_gains_from_roots_of_the_thesis():
    assert gains_from_roots((-0.3, -0.5, -1.5)) == pytest.approx((2.3, 1.35, 0.225))      # (2.57)
    assert gains_from_roots((-0.1, -3.0, -7.0)) == pytest.approx((10.1, 22.0, 2.1))       # (2.58)
    assert gains_from_roots((-0.5, -1.0, -1.2)) == pytest.approx((2.7, 2.3, 0.6))         # (2.38)
    with pytest.raises(ValueError, match="negative"):
        gains_from_roots((-1.0, 0.3))


def test_geometric_hover_is_weight_compensation(tiltarm):
    w = Geometric(tiltarm).update(state(), sp())
    np.testing.assert_allclose(w.vector, [0, 0, -M * G, 0, 0, 0], atol=1e-12)


def test_geometric_position_and_velocity_terms(tiltarm):
    # e_p = p - p_d = (0.1, 0, 0), e_v = (0, -0.2, 0): f_d = -12 e_p - 8 e_v - m g e3 (3.18)
    w = Geometric(tiltarm).update(state(p=(0.1, 0, -1), v=(0, -0.2, 0)), sp())
    np.testing.assert_allclose(w.force, [-1.2, 1.6, -M * G], atol=1e-12)
    # the same in a yawed body: f_c = R^T f_d (3.16)
    yaw = 0.5
    w = Geometric(tiltarm).update(state(p=(0.1, 0, -1), v=(0, -0.2, 0), rpy=(0, 0, yaw)),
                                  sp(rotation=euler_to_rot(0, 0, yaw)))
    np.testing.assert_allclose(w.force, euler_to_rot(0, 0, yaw).T @ [-1.2, 1.6, -M * G], atol=1e-12)


def test_geometric_attitude_terms(tiltarm):
    th = 0.1
    # body pitched by 0.1 rad from level: R_e = Ry(0.1), e_R = 0.4 (0, sin 0.1, 0), tau = -e_R (3.17)
    w = Geometric(tiltarm).update(state(rpy=(0, th, 0)), sp())
    np.testing.assert_allclose(w.torque, [0, -0.4 * math.sin(th), 0], atol=1e-12)
    # rate error: -K_w e_w; with w_d = 0 the w_d x J w term vanishes
    w = Geometric(tiltarm).update(state(w=(0.2, 0, -0.4)), sp())
    np.testing.assert_allclose(w.torque, [-0.03, 0, 0.06], atol=1e-12)
    # feed-forward J wdot_d + w_d x J w
    wd = np.array([0.0, 0.0, 1.0])
    w = Geometric(tiltarm).update(state(w=(0.3, 0, 1.0)), sp(angular_velocity=wd,
                                                             angular_acceleration=np.array([0.5, 0, 0])))
    expect = -0.15 * np.array([0.3, 0, 0]) + np.array([IXX * 0.5, 0, 0]) + np.cross(wd, [IXX * 0.3, 0, IZZ])
    np.testing.assert_allclose(w.torque, expect, atol=1e-12)


def test_geometric_integral_accumulates_in_sim_time(tiltarm):
    ctrl = GeometricIntegral(tiltarm)
    s0 = state(t=0.0, p=(0.1, 0, -1))
    ctrl.update(s0, sp())
    w = ctrl.update(state(t=0.01, p=(0.1, 0, -1)), sp())
    # int e_p = 0.1 * 0.01 -> extra force -6 * 0.001 along x
    np.testing.assert_allclose(w.force[0], -1.2 - 6.0 * 0.001, atol=1e-12)
    ctrl.reset()
    w = ctrl.update(state(t=5.0, p=(0.1, 0, -1)), sp())
    np.testing.assert_allclose(w.force[0], -1.2, atol=1e-12)


def test_fl_values(tiltarm):
    ctrl = FeedbackLinearization(tiltarm)
    # desired - actual: p_d - p = (0.1, 0, 0) -> pddot_r = 1.35 * 0.1 (2.47), F = m R^T (pddot_r - g e3)
    w = ctrl.update(state(p=(-0.1, 0, -1)), sp())
    np.testing.assert_allclose(w.force, [M * 0.135, 0, -M * G], atol=1e-12)
    # attitude: pitched 0.1 rad, e_R = -sin(0.1) about y (2.23), wdot_r = 22.0 e_R (2.48)
    ctrl.reset()
    w = ctrl.update(state(rpy=(0, 0.1, 0)), sp(rotation=np.eye(3)))
    np.testing.assert_allclose(w.torque, [0, IXX * 22.0 * -math.sin(0.1), 0], atol=1e-12)
    # rates: wdot_r = 10.1 (w_d - w); M = J wdot_r + w x J w
    ctrl.reset()
    om = np.array([0.2, 0.0, 0.3])
    w = ctrl.update(state(w=om), sp())
    expect = np.diag([IXX, IXX, IZZ]) @ (-10.1 * om) + np.cross(om, np.diag([IXX, IXX, IZZ]) @ om)
    np.testing.assert_allclose(w.torque, expect, atol=1e-12)
    # integral: second sample 0.01 s later adds K_p3 * 0.1 * 0.01
    ctrl.reset()
    ctrl.update(state(t=1.0, p=(-0.1, 0, -1)), sp())
    w = ctrl.update(state(t=1.01, p=(-0.1, 0, -1)), sp())
    np.testing.assert_allclose(w.force[0], M * (0.135 + 0.225 * 0.001), atol=1e-12)


def test_integrator_clamp_and_restart():
    i = Integrator(limit=0.5)
    i.step(0.0, np.ones(3))
    assert np.all(i.step(10.0, np.ones(3)) == 0.5)
    assert np.all(i.step(5.0, np.ones(3)) == 0.0)          # time went backwards: restart


def test_registry_and_refusals(tiltarm, tiltarm_alloc, tandem, tandem_alloc):
    for name in registered():
        ctrl = make_controller(name, tiltarm, tiltarm_alloc)
        out = ctrl.update(state(), sp())
        if isinstance(out, ActuatorSetpoint):      # fl-dynext works at actuator level
            vec = tiltarm_alloc.wrench_from_actuators(out.rotor_speed_rad_s, out.tilt_rad)
        else:
            vec = out.vector
        np.testing.assert_allclose(vec, [0, 0, -M * G, 0, 0, 0], atol=1e-9)
    with pytest.raises(ValueError, match="unknown controller 'pid'; known controllers: geometric"):
        make_controller("pid", tiltarm, tiltarm_alloc)
    with pytest.raises(ValueError, match="needs a fully actuated airframe.*'tandem' has effectiveness rank 5"):
        make_controller("geometric", tandem, tandem_alloc)


def test_fl_dynext_values(tiltarm, tiltarm_alloc):
    ctrl = FeedbackLinearizationDynExt(tiltarm, tiltarm_alloc)
    assert ctrl.kp == pytest.approx((2.7, 2.3, 0.6)) and ctrl.kw == pytest.approx((8.5, 19.0, 7.5))
    trim = tiltarm_alloc.trim
    # at the hover trim with zero errors nothing moves: udot = A^+ (0 - d) + null-space term = 0
    out = ctrl.update(state(t=0.0), sp())
    np.testing.assert_allclose(out.rotor_speed_rad_s, trim.rotor_speed_rad_s, rtol=1e-12)
    out = ctrl.update(state(t=0.01), sp())
    np.testing.assert_allclose(out.rotor_speed_rad_s, trim.rotor_speed_rad_s, rtol=1e-9)
    np.testing.assert_allclose(out.tilt_rad, 0.0, atol=1e-9)
    # a position error (p_d - p = +0.1 m north) commands a jerk K_p3 * 0.1 = 0.06 m/s^3 north:
    # the rates of u that (2.17) picks produce exactly that jerk through A (2.16)
    ctrl.reset()
    ctrl.update(state(t=0.0, p=(-0.1, 0, -1)), sp())
    om, al = trim.rotor_speed_rad_s, trim.tilt_rad
    jac = tiltarm_alloc.input_jacobian(om, al)
    a = np.vstack([jac[:3] / M, np.diag(1 / np.array([IXX, IXX, IZZ])) @ jac[3:]])
    np.testing.assert_allclose(a @ ctrl._udot, [0.06, 0, 0, 0, 0, 0], atol=1e-9)


def test_energy_gradient_2_24_2_27():
    h2 = 435.0 ** 2
    m2 = 120.0 ** 2
    g = energy_gradient(np.array([h2, h2 + 1000.0, h2 - 1000.0, -(h2 + 1000.0)]), m2, h2, 1e10, 4.5)
    assert g[0] == pytest.approx(0.0, abs=1e-9)
    assert g[1] == pytest.approx(2 * 4.5 * 1000.0)                    # quadratic above hover
    g1 = math.pi / (2 * (h2 - m2))
    x = g1 * (h2 - 1000.0) - g1 * h2
    assert g[2] == pytest.approx(1e10 * 2 * math.tan(x) / math.cos(x) ** 2 * g1)   # tan^2 barrier
    assert g[2] < 0 and g[3] == pytest.approx(-g[1])                  # signed squared speeds


def test_integer_arrays_are_accepted(tiltarm):
    w = Geometric(tiltarm).update(state(), sp(angular_velocity=np.array([0, 0, 1]),
                                                angular_acceleration=np.array([0, 0, 0])))
    assert np.all(np.isfinite(w.vector))


def test_integrators_do_not_wind_up_while_disarmed(tiltarm):
    ctrl = FeedbackLinearization(tiltarm)
    off = Setpoint(t=0.0, position=np.array([0, 0, -1.0]), armed=False)
    for k in range(100):                       # 1 s on the ground with a 0.1 m error, disarmed
        ctrl.update(state(t=0.01 * k, p=(-0.1, 0, -1)), off)
    w = ctrl.update(state(t=1.0, p=(-0.1, 0, -1)), sp())
    np.testing.assert_allclose(w.force[0], M * (0.135 + 0.225 * 0.001), atol=1e-9)   # one tick, not 1 s


def test_fl_dynext_refused_on_ground_starts(capsys):
    from sim.cli import main
    assert main(["fly", "hover", "--controller", "fl-dynext"]) == 2
    assert "needs an airborne start" in capsys.readouterr().err


def test_flight_metrics_definitions(tiltarm_plant):
    from sim.inprocess.harness import FlightLog
    from sim.inprocess.metrics import flight_metrics
    from sim.model import initial_state
    p = tiltarm_plant
    n = 300                                    # 3 s at 100 Hz, physics at 1 kHz
    xs = np.tile(initial_state(p, position=(0, 0, -1.0)), (n * 10 + 1, 1))
    xs[:, 0] = np.linspace(0, 0.3, n * 10 + 1)  # drifting north: error 0.1 m/s * t
    rot = np.tile(np.eye(3), (n, 1, 1))
    rot[-50:] = euler_to_rot(0.0, 0.0, math.radians(10.0))   # a 10 deg yaw set-point at the end
    log = FlightLog(params=p, dt=1e-3, t=np.arange(n * 10 + 1) * 1e-3, x=xs, t_ctrl=np.arange(n) * 0.01,
                    setpoint_position=np.tile([0, 0, -1.0], (n, 1)), setpoint_rotation=rot,
                    wrench_requested=np.zeros((n, 6)), wrench_allocated=np.zeros((n, 6)),
                    throttle_pct=np.full((n, 4), 50.0), tilt_cmd_rad=np.zeros((n, 4)),
                    armed=np.ones(n, bool), saturated=np.zeros(n, bool))
    from autopilot.references import Bounds

    m = flight_metrics(log, Bounds(0.5, 15.0, 0.3))
    assert m["pos_err_max_m"] == pytest.approx(0.1 * 2.99, rel=1e-9)
    assert m["final_pos_err_m"] == pytest.approx(0.299, rel=1e-9)          # largest over the last second
    assert m["att_err_max_deg"] == pytest.approx(10.0, rel=1e-9)           # angle of R_d^T R
    assert m["final_att_err_deg"] == pytest.approx(10.0, rel=1e-9)
    assert m["stable"] and m["verdict"] == "stable" and not m["throttle_saturated"]
    assert flight_metrics(log, Bounds(0.5, 15.0, 0.25))["exceeded"] == [      # the final bound, from 2.5 s
        {"bound": "final_pos_err_m", "limit": 0.25, "value": pytest.approx(0.299), "by": pytest.approx(0.049),
         "from_s": pytest.approx(2.5, abs=0.011)}]
    assert m["rotor_speed_max_rad_s"] == 0.0 and m["tilt_max_deg"] == 0.0
