"""The truth's aerodynamics (``sim.dynamics``, ``[aero]`` in an airframe file): each term against
a hand computation at a chosen state, the wind through them, and an airframe without them equal,
bit for bit, to the physics before they existed."""

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from params import load_airframe
from params.airframe import AeroSpec, AirframeError, RotorAero, parse_airframe
from sim.dynamics import f
from sim.model import BASE, StateView, initial_state, pack_input, pack_params, set_wind
from sim.wind import Wind, WindSpec
from sim.world import World, start_state

DATA = Path(__file__).resolve().parent / "data"


def reference_flight(name: str) -> np.ndarray:
    """200 sample periods (250 Hz, 1 kHz RK4) of airframe ``name`` from its hover trim, its
    commands swept about the trim, in a 3 m/s mean wind with 0.5 m/s Dryden gusts (the world's
    quadratic drag); the states, one row per period. ``tests/data/physics_before_aero.npz`` holds
    these flights flown by the tree before the aerodynamics (commit 1cf4b82)."""
    p = pack_params(load_airframe(name))
    x0, thr, tilt, armed = start_state(p, (0.0, 0.0, -5.0), airborne=True)
    wind = Wind(WindSpec((3.0, -1.0, 0.2), 0.5), np.random.default_rng(7), 1.0 / 250.0)
    w = World(p, x0, (thr, tilt, armed), 250.0, 1000.0, wind=wind)
    base = np.concatenate([np.asarray(thr, float), np.asarray(tilt, float)])
    rows = []
    for k in range(200):
        phase = 0.05 * k + np.arange(base.size)
        w.fly((base + np.where(np.arange(base.size) < p.n_rotors, 3.0, 0.1) * np.sin(phase)).tolist(), True)
        rows.append(w.x.copy())
    return np.array(rows)


def test_an_airframe_without_aerodynamics_flies_as_before_bit_for_bit():
    before = np.load(DATA / "physics_before_aero.npz")
    for name in ("tiltarm", "tandem"):
        assert not load_airframe(name).aero_active
        np.testing.assert_array_equal(reference_flight(name), before[name])


def _with(af, rotor_aero=None, **aero):
    """``af`` with every rotor's aerodynamics ``rotor_aero`` and the body's ``aero``."""
    rotors = af.rotors if rotor_aero is None else tuple(dataclasses.replace(r, aero=rotor_aero) for r in af.rotors)
    spec = AeroSpec(**{k: (np.array(v, float) if k == "parasitic_drag_n_s2_m2" else v) for k, v in aero.items()})
    return dataclasses.replace(af, rotors=rotors, aero=spec)


def _state(p, speeds, tilts=None, velocity=(0.0, 0.0, 0.0), z=-10.0, w=(0.0, 0.0, 0.0)):
    return initial_state(p, (0.0, 0.0, z), velocity=velocity, angular_velocity=w, rotor_speed=speeds, tilt=tilts)


def _delta(af_on, af_off, x_args, wind=(0.0, 0.0, 0.0)):
    """(acceleration, angular acceleration) that the aerodynamics add at a state: f with them
    minus f without, the same state and input (hover throttles, armed)."""
    out = []
    for af in (af_on, af_off):
        p = pack_params(af)
        x = _state(p, *x_args[:2], **x_args[2])
        u = pack_input(p, [50.0] * p.n_rotors, [0.0] * p.n_tilts, True)
        set_wind(p, u, wind)
        out.append(f(0.0, x, u, p))
    d = out[0] - out[1]
    return d[3:6], d[10:13]


def test_parasitic_drag_is_quadratic_in_the_body_airspeed_per_axis_and_the_wind_acts_through_it():
    af = load_airframe("tiltarm")
    cd = (0.1, 0.2, 0.4)
    on = _with(af, parasitic_drag_n_s2_m2=cd)
    speeds = [400.0] * 4
    acc, ang = _delta(on, af, (speeds, None, {"velocity": (3.0, -2.0, 1.0)}), wind=(1.0, 0.0, 0.0))
    air = np.array([2.0, -2.0, 1.0])                   # level attitude: body = world; v - wind
    np.testing.assert_allclose(acc, -3.0 * np.array(cd) * air / af.mass_kg, rtol=1e-12)
    np.testing.assert_allclose(ang, 0.0, atol=1e-15)    # at the CG: no moment
    # yawed 90 deg: body x is world east, so the per-axis drag follows the body
    p_on = pack_params(on)
    q = (math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4))
    x = initial_state(p_on, (0.0, 0.0, -10.0), q, velocity=(0.0, 2.0, 0.0), rotor_speed=speeds)
    u = pack_input(p_on, [50.0] * 4, [0.0] * 4, True)
    x_off = x.copy()
    d = f(0.0, x, u, p_on) - f(0.0, x_off, u, pack_params(af))
    np.testing.assert_allclose(d[3:6], [0.0, -2.0 * 2.0 * 0.1 / af.mass_kg, 0.0], atol=1e-14)


def test_rotor_drag_inflow_and_lift_act_along_the_tilted_rotor_and_flapping_is_a_moment():
    af = load_airframe("tiltarm")
    kd, kz, kh, kf = 2e-4, 3e-4, 4e-3, 5e-5
    on = _with(af, RotorAero(kd, kz, kh, kf))
    p = pack_params(on)
    speeds = [380.0, 400.0, 420.0, 440.0]
    tilts = [0.3, -0.2, 0.1, 0.0]
    v, w = np.array([4.0, 1.0, -0.5]), np.array([0.2, -0.1, 0.3])
    acc, ang = _delta(on, af, (speeds, tilts, {"velocity": tuple(v), "w": tuple(w)}))
    x = _state(p, speeds, tilts, tuple(v), w=tuple(w))
    alphas = StateView(p, x).tilt
    force, moment = np.zeros(3), np.zeros(3)
    for r, om, a in zip(on.rotors, speeds, alphas):
        t = r.thrust_direction(a)
        local = v + np.cross(w, r.position_m)           # level attitude: body airspeed = velocity
        axial = local @ t
        inplane = local - axial * t
        fi = -om * (kd * inplane + kz * axial * t) + kh * (inplane @ inplane) * t
        force += fi
        moment += np.cross(r.position_m, fi) - kf * om * np.cross(local, t)
    np.testing.assert_allclose(acc, force / on.mass_kg, rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(ang, np.linalg.solve(on.inertia_kg_m2, moment), rtol=1e-10, atol=1e-13)
    # a stopped rotor: no H-force, no inflow, no flapping, no translational lift
    acc0, ang0 = _delta(on, af, ([0.0] * 4, tilts, {"velocity": tuple(v)}))
    np.testing.assert_allclose(acc0, 0.0, atol=1e-15)
    np.testing.assert_allclose(ang0, 0.0, atol=1e-15)


def test_forward_flight_with_rotor_drag_alone_is_the_h_force_of_hand_computation():
    """Each term alone at one state: the in-plane H-force of RotorPy's hummingbird coefficient."""
    af = load_airframe("tandem")
    on = _with(af, RotorAero(rotor_drag_kg_rad=1.19e-4))
    speeds = [300.0, 110.0, 300.0, 110.0]
    acc, ang = _delta(on, af, (speeds, [0.0, 0.0], {"velocity": (5.0, 0.0, 0.0)}))
    assert acc[0] == pytest.approx(-1.19e-4 * 5.0 * sum(speeds) / 0.8, rel=1e-12)
    assert abs(acc[1]) < 1e-15 and abs(acc[2]) < 1e-15
    # pitch: the small rotors sit 3 cm above the CG (z = -0.03): their backward force pitches the nose up
    expected_my = 2 * (-0.03) * (-1.19e-4 * 110.0 * 5.0)            # sum of p_z F_x
    assert expected_my > 0.0 and ang[1] == pytest.approx(expected_my / 62.68e-3, rel=1e-10)
    assert abs(ang[0]) < 1e-15 and abs(ang[2]) < 1e-12


def test_ground_effect_is_cheeseman_bennett_held_below_half_a_radius():
    af = load_airframe("tiltarm")
    radius = 0.127
    on = _with(af, RotorAero(radius_m=radius), ground_effect=True)
    p = pack_params(on)
    speeds = [400.0] * 4
    kt = sum(r.thrust_coef_n_s2 for r in af.rotors) * 400.0 ** 2
    for height, ratio in ((2.0 * radius, 1.0 / (1.0 - 1.0 / 64.0)), (0.1 * radius, 4.0 / 3.0), (10.0, None)):
        z_hub = -height
        z_cg = z_hub - af.rotors[0].position_m[2]          # level: each hub at z_cg + p_z
        acc, _ = _delta(on, af, (speeds, None, {"z": z_cg}))
        want = 1.0 / (1.0 - (radius / (4.0 * 10.0)) ** 2) if ratio is None else ratio
        assert -acc[2] * af.mass_kg == pytest.approx(kt * (want - 1.0), rel=1e-9)
    assert p.scalars[14] == 1.0                                            # S_GE


def test_the_aero_tables_are_read_and_checked():
    text = (Path(load_airframe("tiltarm").source).read_text()
            + "\n[aero]\nparasitic_drag_n_s2_m2 = [0.01, 0.02, 0.03]\n")
    import tomllib

    doc = tomllib.loads(text)
    for r in doc["rotors"]:
        r["aero"] = {"rotor_drag_kg_rad": 1e-4, "flapping_kg_m_rad": -2e-5, "radius_m": 0.12}
    af = parse_airframe(doc, "x.toml")
    assert af.aero_active and tuple(af.aero.parasitic_drag_n_s2_m2) == (0.01, 0.02, 0.03)
    assert af.rotors[0].aero == RotorAero(1e-4, 0.0, 0.0, -2e-5, 0.12)
    doc["aero"]["ground_effect"] = True
    assert parse_airframe(doc, "x.toml").aero.ground_effect
    del doc["rotors"][2]["aero"]["radius_m"]
    with pytest.raises(AirframeError, match=r"ground_effect.*radius_m.*missing for"):
        parse_airframe(doc, "x.toml")
    doc["aero"]["ground_effect"] = False
    doc["rotors"][0]["aero"]["rotor_drag_kg_rad"] = -1.0
    with pytest.raises(AirframeError, match=r"rotors\[0\]\.aero\.rotor_drag_kg_rad.*out of range"):
        parse_airframe(doc, "x.toml")
    doc["rotors"][0]["aero"] = {"rotor_drag": 1e-4}
    with pytest.raises(AirframeError, match=r"rotor_drag"):
        parse_airframe(doc, "x.toml")


def test_in_a_wind_an_aero_airframe_feels_the_air_through_its_terms_not_the_worlds_drag():
    af = _with(load_airframe("tiltarm"), parasitic_drag_n_s2_m2=(0.05, 0.05, 0.1))
    p = pack_params(af)
    x0, thr, tilt, armed = start_state(p, (0.0, 0.0, -5.0), airborne=True)
    wind = Wind(WindSpec((4.0, 0.0, 0.0)), np.random.default_rng(1), 1.0 / 250.0)
    w = World(p, x0, (thr, tilt, armed), 250.0, 1000.0, wind=wind)
    commands = np.concatenate([thr, tilt]).tolist()
    w.fly(commands, True)
    n = p.n_rotors + p.n_tilts
    np.testing.assert_array_equal(w.u[n + 7:n + 10], [4.0, 0.0, 0.0])      # the wind in the input
    np.testing.assert_array_equal(w.u[n + 1:n + 4], [0.0, 0.0, 0.0])       # no world drag as well
    # at rest in a 4 m/s wind from the south... blowing north: the drag pushes north, 0.05 * 16 N
    acc = w.derivative()[3]
    assert acc == pytest.approx(0.05 * 16.0 / af.mass_kg, rel=0.02)
    assert BASE == 13


def test_a_campaign_sets_and_scales_the_truths_aerodynamics():
    from sim.campaign.flight import default_parameters, truth_airframe

    af = load_airframe("tiltarm")
    p = default_parameters()
    assert truth_airframe(af, p).aero_active is False                        # none set: the file's (none)
    p.update(parasitic_drag_n_s2_m2=(0.02, 0.02, 0.04), rotor_drag_kg_rad=1.9e-4, translational_lift_kg_m=5.5e-3,
             aero_scale=0.5)
    t = truth_airframe(af, p)
    assert t.aero_active and tuple(t.aero.parasitic_drag_n_s2_m2) == (0.01, 0.01, 0.02)
    assert all(r.aero == RotorAero(0.95e-4, 0.0, 2.75e-3, 0.0, 0.127) for r in t.rotors)   # radius kept
    assert t.mass_kg == af.mass_kg
