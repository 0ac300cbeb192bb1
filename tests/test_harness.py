"""In-process closed loop: the harness, the hover-hold PD and the demo flight."""

import numpy as np
import pytest

from autopilot.control.hover_hold import HoverHold
from autopilot.messages import Setpoint
from autopilot.trajectory import TakeoffHoldLand, quintic_profile
from sim.inprocess.harness import fly
from sim.model import initial_state


@pytest.fixture(scope="module")
def demo_log(tiltarm, tiltarm_alloc, tiltarm_plant):
    ctrl = HoverHold(tiltarm, tiltarm_alloc.rank)
    return fly(tiltarm_plant, ctrl, tiltarm_alloc, TakeoffHoldLand(), 40.0, initial_state(tiltarm_plant))


def test_demo_flight_tracks_and_lands(demo_log):
    log = demo_log
    idx = log.control_indices()
    err = np.linalg.norm(log.position[idx] - log.setpoint_position, axis=1)
    assert err.max() < 0.01                                   # m, over the whole flight
    hold = (log.t_ctrl >= 20.0) & (log.t_ctrl < 30.0)
    assert err[hold].max() < 1e-6
    z_hold = log.position[idx][hold, 2]
    np.testing.assert_allclose(z_hold, -2.5, atol=1e-6)
    assert not log.saturated.any()
    assert log.position[-1, 2] == 0.0                          # on the ground, not below
    np.testing.assert_allclose(log.position[-1, :2], 0.0, atol=1e-3)
    assert not log.armed[-1]
    speeds = log.x[-1, 13:17]
    assert np.all(speeds < 1e-3)                               # disarmed: motors stopped
    tilts = np.abs(log.tilt_cmd_rad).max()
    assert tilts < np.radians(1.0)


def test_control_rate_and_zero_order_hold(demo_log):
    log = demo_log
    np.testing.assert_allclose(np.diff(log.t_ctrl), 0.01, atol=1e-12)
    assert len(log.t) == 40_001 and log.t[-1] == pytest.approx(40.0)
    assert log.x.shape == (40_001, log.params.n_state)


def test_deterministic(tiltarm, tiltarm_alloc, tiltarm_plant, demo_log):
    ctrl = HoverHold(tiltarm, tiltarm_alloc.rank)
    again = fly(tiltarm_plant, ctrl, tiltarm_alloc, TakeoffHoldLand(), 40.0, initial_state(tiltarm_plant))
    np.testing.assert_array_equal(again.x, demo_log.x)


def test_disturbance_force_shows_as_pd_offset(tiltarm, tiltarm_alloc, tiltarm_plant):
    ctrl = HoverHold(tiltarm, tiltarm_alloc.rank)
    hold = lambda t: Setpoint(t=t, position=np.array([0.0, 0.0, -2.0]))
    x0 = initial_state(tiltarm_plant, position=(0, 0, -2.0), rotor_speed=tiltarm_alloc.trim.rotor_speed_rad_s)
    force = np.array([1.0, 0.0, 0.0])
    log = fly(tiltarm_plant, ctrl, tiltarm_alloc, hold, 15.0, x0,
              disturbance=lambda t: (force, np.zeros(3)))
    # a PD law without integral action settles at F / (m Kp), Kp = 4 1/s^2; the servo
    # references are divided by the servo's DC gain (1.0043), so the tilts are the ones asked for
    assert log.position[-1, 0] == pytest.approx(1.0 / (1.9 * 4.0), rel=1e-6)
    np.testing.assert_allclose(log.position[-1, 1:], [0.0, -2.0], atol=1e-6)


def test_belief_mass_error_shows_as_height_offset(tiltarm, tiltarm_plant):
    """Truth and belief differ: the controller and mixer believe the vehicle is 10 % heavier."""
    import dataclasses

    from autopilot.allocation import Allocator

    belief = dataclasses.replace(tiltarm, mass_kg=1.1 * tiltarm.mass_kg)
    alloc = Allocator(belief)
    ctrl = HoverHold(belief, alloc.rank)
    hold = lambda t: Setpoint(t=t, position=np.array([0.0, 0.0, -2.0]))
    x0 = initial_state(tiltarm_plant, position=(0, 0, -2.0), rotor_speed=alloc.trim.rotor_speed_rad_s)
    log = fly(tiltarm_plant, ctrl, alloc, hold, 15.0, x0)
    # equilibrium: m_b (g - Kp dz) = m_t g  ->  dz = g (1 - m_t / m_b) / Kp above the setpoint
    dz = 9.81 * (1 - 1 / 1.1) / 4.0
    assert log.position[-1, 2] == pytest.approx(-2.0 - dz, rel=1e-6)


def test_disarm_in_flight_falls_and_rests(tiltarm, tiltarm_alloc, tiltarm_plant):
    ctrl = HoverHold(tiltarm, tiltarm_alloc.rank)
    ref = lambda t: Setpoint(t=t, position=np.array([0.0, 0.0, -1.0]), armed=t < 1.0)
    x0 = initial_state(tiltarm_plant, position=(0, 0, -1.0), rotor_speed=tiltarm_alloc.trim.rotor_speed_rad_s)
    log = fly(tiltarm_plant, ctrl, tiltarm_alloc, ref, 4.0, x0)
    z = log.position[:, 2]
    assert np.all(np.isfinite(log.x)) and np.all(z <= 0.0)
    assert z[-1] == 0.0 and np.all(log.x[-1, 3:6] == 0.0)
    assert np.all(log.x[-1, 13:17] < 1.0)                      # motors spun down (55 ms lag)


def test_hover_hold_refuses_underactuated(tandem, tandem_alloc):
    with pytest.raises(ValueError, match="fully actuated.*rank 5"):
        HoverHold(tandem, tandem_alloc.rank)


def test_fly_input_validation(tiltarm, tiltarm_alloc, tiltarm_plant):
    ctrl = HoverHold(tiltarm, tiltarm_alloc.rank)
    x0 = initial_state(tiltarm_plant)
    ref = TakeoffHoldLand()
    with pytest.raises(ValueError, match="whole number of physics steps"):
        fly(tiltarm_plant, ctrl, tiltarm_alloc, ref, 1.0, x0, control_rate_hz=300.0)
    with pytest.raises(ValueError, match="positive"):
        fly(tiltarm_plant, ctrl, tiltarm_alloc, ref, float("nan"), x0)
    with pytest.raises(ValueError, match="x0 must have"):
        fly(tiltarm_plant, ctrl, tiltarm_alloc, ref, 1.0, x0[:-1])
    with pytest.raises(ValueError, match="control rate must be a positive"):
        fly(tiltarm_plant, ctrl, tiltarm_alloc, ref, 1.0, x0, control_rate_hz=0.0)
    with pytest.raises(ValueError, match="whole number of control periods"):
        fly(tiltarm_plant, ctrl, tiltarm_alloc, ref, 0.015, x0)
    with pytest.raises(ValueError, match="below the ground"):
        initial_state(tiltarm_plant, position=(0, 0, 0.1))


def test_quintic_profile_derivatives():
    t = np.linspace(1.0, 3.0, 2001)
    s = np.array([quintic_profile(ti, 1.0, 3.0)[:3] for ti in t])
    assert s[0, 0] == 0.0 and s[-1, 0] == 1.0
    np.testing.assert_allclose(np.gradient(s[:, 0], t)[5:-5], s[5:-5, 1], atol=1e-5)
    np.testing.assert_allclose(np.gradient(s[:, 1], t)[5:-5], s[5:-5, 2], atol=1e-4)
    assert abs(s[0, 2]) < 1e-12 and abs(s[-1, 2]) < 1e-12
    with pytest.raises(ValueError):
        quintic_profile(0.0, 2.0, 2.0)
