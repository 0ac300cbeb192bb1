"""A third airframe is a new file, not new code: a fixed-rotor hexacopter written here."""

import math

import numpy as np
import pytest

from autopilot.allocation import Allocator
from params import load_airframe
from sim.cli import main
from sim.dynamics import f, integrate
from sim.model import initial_state, pack_input, pack_params

KT = 1.2e-5
KQ = 2.0e-7


def hexa_toml() -> str:
    parts = ['name = "hexa"', 'description = "flat hexacopter, no tilt"', "",
             "[body]", "mass_kg = 2.4",
             "inertia_kg_m2 = [[0.03, 0.0, 0.001], [0.0, 0.03, 0.0], [0.001, 0.0, 0.055]]",
             "rate_damping_n_m_s = [-0.01, -0.01, -0.005]", "gravity_m_s2 = 9.81", "gyroscopic = true",
             "rotor_reaction = true", "",
             "[motors.m]", "map_slope_rad_s_per_pct = 8.0", "map_offset_rad_s = 50.0",
             "time_constant_s = 0.04", "throttle_min_pct = 5.0", "throttle_max_pct = 100.0", ""]
    for i in range(6):
        ang = math.radians(30 + 60 * i)
        parts += ["[[rotors]]", f'name = "r{i + 1}"',
                  f"position_m = [{0.3 * math.cos(ang)!r}, {0.3 * math.sin(ang)!r}, -0.02]",
                  "thrust_axis = [0.0, 0.0, -1.0]", f'spin = "{"cw" if i % 2 == 0 else "ccw"}"',
                  f"thrust_coef_n_s2 = {KT}", f"drag_coef_n_m_s2 = {KQ}", "prop_inertia_kg_m2 = 4e-5",
                  'motor = "m"', ""]
    return "\n".join(parts)


@pytest.fixture(scope="module")
def hexa_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("af") / "hexa.toml"
    path.write_text(hexa_toml())
    return path


def test_hexa_loads_allocates_and_hovers(hexa_path):
    af = load_airframe(hexa_path)
    assert af.n_rotors == 6 and af.n_tilts == 0
    al = Allocator(af)
    assert al.rank == 4                                        # no lateral force
    np.testing.assert_array_equal(al.matrix[:2], 0.0)
    om = math.sqrt(2.4 * 9.81 / (6 * KT))
    np.testing.assert_allclose(al.trim.rotor_speed_rad_s, om, rtol=1e-12)
    np.testing.assert_allclose(al.trim.throttle_pct, (om - 50.0) / 8.0, rtol=1e-12)
    # a yaw moment request is met exactly by the spin-drag pattern
    w = al.trim.wrench + np.array([0, 0, 0, 0, 0, 0.05])
    a = al.allocate(w)
    np.testing.assert_allclose(a.wrench, w, atol=1e-10)
    # the physics agrees: trim is an equilibrium of the nonlinear model
    p = pack_params(af)
    x = initial_state(p, position=(0, 0, -5.0), rotor_speed=al.trim.rotor_speed_rad_s)
    u = pack_input(p, al.trim.throttle_pct)
    xd = f(0.0, x, u, p)
    np.testing.assert_allclose(xd[3:6], 0.0, atol=1e-12)
    np.testing.assert_allclose(xd[10:13], 0.0, atol=1e-12)
    xf, _ = integrate(x, u, 1e-3, 2000, p)
    np.testing.assert_allclose(xf[0:3], [0, 0, -5.0], atol=1e-9)
    # and the yaw allocation spins the body the right way (non-diagonal inertia included)
    u = pack_input(p, a.throttle_pct)
    x = initial_state(p, position=(0, 0, -5.0), rotor_speed=a.rotor_speed_rad_s)
    xd = f(0.0, x, u, p)
    np.testing.assert_allclose(np.asarray(af.inertia_kg_m2) @ xd[10:13], [0, 0, 0.05], atol=1e-10)


def test_hexa_show(hexa_path, capsys):
    assert main(["airframe", "show", str(hexa_path)]) == 0
    out = capsys.readouterr().out
    assert "rank 4 of 6" in out and "r6.vertical" in out
