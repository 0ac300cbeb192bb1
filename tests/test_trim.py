"""The truth's hover trim from the physics (``sim.trim``: f(x, u) = 0) against the flight
stack's belief trim from its allocation: equal to 1e-9 on both shipped airframes, and a sign
error on one side only (a flipped spin in the physics) is caught."""

import numpy as np
import pytest

from autopilot.allocation import Allocator
from params import load_airframe
from sim.dynamics import f
from sim.model import R_SPIN, pack_input, pack_params
from sim.trim import hover_trim


@pytest.mark.parametrize("name", ["tiltarm", "tandem"])
def test_physics_trim_equals_the_allocation_trim(name):
    af = load_airframe(name)
    p = pack_params(af)
    trim = hover_trim(p)
    belief = Allocator(af).trim
    np.testing.assert_allclose(trim.rotor_speed_rad_s, belief.rotor_speed_rad_s, rtol=0, atol=1e-9)
    np.testing.assert_allclose(trim.tilt_rad, belief.tilt_rad, rtol=0, atol=1e-9)
    np.testing.assert_allclose(trim.throttle_pct, belief.throttle_pct, rtol=0, atol=1e-9)
    # the whole state derivative vanishes at the trim: rigid body, motors and servos at rest
    x = trim.state(p, position=(0.0, 0.0, -5.0))
    xdot = f(0.0, x, pack_input(p, trim.throttle_pct, trim.tilt_rad, armed=True), p)
    assert np.max(np.abs(xdot[3:])) < 1e-9


def test_tiltarm_trim_values():
    trim = hover_trim(pack_params(load_airframe("tiltarm")))
    np.testing.assert_allclose(trim.rotor_speed_rad_s, 435.057, atol=1e-3)     # thesis: sqrt(mg / 4 Kt)
    np.testing.assert_allclose(trim.throttle_pct, 58.791, atol=1e-3)


def test_a_spin_sign_error_in_the_physics_is_caught():
    af = load_airframe("tiltarm")
    p = pack_params(af)
    p.rotor[0, R_SPIN] *= -1.0            # rotor 1 spins the other way in the physics only
    trim = hover_trim(p)                  # the physics still hovers, with another trim...
    belief = Allocator(af).trim
    assert np.max(np.abs(trim.rotor_speed_rad_s - belief.rotor_speed_rad_s)) > 0.1   # ...which differs
    assert np.max(np.abs(trim.tilt_rad - belief.tilt_rad)) > 1e-3                     # (tilts to cancel the yaw)
