"""The GNSS receiver model (sim/gnss.py): rate, geodesy, error statistics, seeds."""

from __future__ import annotations

import math

import numpy as np
import pytest

from autopilot.geodesy import ORIGIN, geodetic_to_local, local_to_geodetic
from sim.gnss import Gnss, GnssSpec, check_home


def _x(p=(0.0, 0.0, 0.0), v=(0.0, 0.0, 0.0)):
    x = np.zeros(13)
    x[0:3], x[3:6] = p, v
    return x


def test_ten_fixes_a_second_on_the_sensor_clock():
    g = Gnss(GnssSpec(), np.random.default_rng(0))
    n = 0
    for k in range(2500):                               # 10 s at 250 Hz
        t = k / 250.0
        if g.due(t):
            g.fix(t, _x())
            n += 1
    assert n == 100


def test_without_noise_the_fix_is_the_truth_in_geodetic_units():
    home = (46.5, 6.6, 372.0)
    g = Gnss(GnssSpec.named("off"), np.random.default_rng(0), home)
    f = g.fix(0.0, _x((12.0, -7.5, -30.0), (3.0, 4.0, -1.0)))
    assert (f.lat_e7, f.lon_e7, f.alt_mm) == local_to_geodetic(12.0, -7.5, -30.0, home)
    np.testing.assert_allclose(geodetic_to_local(f.lat_e7, f.lon_e7, f.alt_mm, home), [12.0, -7.5, -30.0], atol=0.02)
    assert f.alt_mm == 402_000                           # 30 m above a home at 372 m AMSL
    assert f.vel_ned_m_s == (3.0, 4.0, -1.0)
    assert f.fix_type == 3 and f.satellites == 12


def test_error_statistics_match_the_model():
    """The bias is stationary from the first fix (std 0.4 m horizontal, 0.8 m vertical across
    receivers), each period moves it by its Gauss-Markov drive (tau = 300 s), and a fix's error
    has std sqrt(bias^2 + noise^2)."""
    spec = GnssSpec()
    seeds = np.random.SeedSequence(7).spawn(3000)
    first = np.array([geodetic_to_local(*_geo(Gnss(spec, np.random.default_rng(s)).fix(0.0, _x()))) for s in seeds])
    np.testing.assert_allclose(first.std(axis=0), np.sqrt([0.4 ** 2 + 0.1 ** 2] * 2 + [0.8 ** 2 + 0.2 ** 2]),
                               rtol=0.05)
    # one period's step of the Gauss-Markov bias, across receivers: b1 - phi b0 has the std of
    # the drive, sigma_b sqrt(1 - phi^2) (0.0103 m horizontal: a slow wander, not a jump)
    phi = math.exp(-0.1 / 300.0)
    steps = []
    for s in seeds:
        g = Gnss(spec, np.random.default_rng(s))
        b0 = g.bias.copy()
        g.fix(0.0, _x())
        steps.append(g.bias - phi * b0)
    np.testing.assert_allclose(np.std(steps, axis=0), np.array([0.4, 0.4, 0.8]) * math.sqrt(1.0 - phi ** 2),
                               rtol=0.05)
    vel = np.array([Gnss(spec, np.random.default_rng(s)).fix(0.0, _x()).vel_ned_m_s for s in seeds[:2000]])
    np.testing.assert_allclose(vel.std(axis=0), 0.05, rtol=0.06)


def _geo(f):
    return f.lat_e7, f.lon_e7, f.alt_mm


def test_seeded_and_checked():
    a = [Gnss(GnssSpec(), np.random.default_rng(3)).fix(0.0, _x()) for _ in range(2)]
    assert a[0] == a[1]
    with pytest.raises(TypeError, match="Generator"):
        Gnss(GnssSpec(), np.random.RandomState(0))
    for bad, msg in (((91.0, 8.0, 400.0), "latitude"), ((47.0, 200.0, 400.0), "longitude"),
                     ((47.0, 8.0, math.nan), "altitude"), ((47.0, 8.0, 400.0, 720.0), "yaw")):
        with pytest.raises(ValueError, match=msg):
            check_home(*bad)
    with pytest.raises(ValueError, match="rate_hz must be positive"):
        GnssSpec(rate_hz=0.0)
    assert check_home(*ORIGIN) == ORIGIN


def test_hil_gps_round_trip_and_refusals():
    """A fix through HIL_GPS (autopilot.mavlink.hil): geodetic integers exact, velocity to 1 cm/s,
    accuracies to 1 cm, course over ground from the velocity; bad fields refused."""
    from autopilot.mavlink.dialect import mavlink
    from autopilot.mavlink.hil import HilError, decode_gps, encode_gps

    g = Gnss(GnssSpec(), np.random.default_rng(5))
    f = g.fix(0.0, _x((3.0, 4.0, -2.5), (1.234, -0.5, 0.25)))
    tx, rx = mavlink.MAVLink(None, 1, 1), mavlink.MAVLink(None)
    msg = encode_gps(tx, 123_456, f.fix_type, f.lat_e7, f.lon_e7, f.alt_mm, f.vel_ned_m_s, f.eph_m, f.epv_m,
                     f.satellites)
    back = decode_gps(rx.decode(bytearray(msg.pack(tx))))
    assert (back.time_usec, back.fix_type, back.lat_e7, back.lon_e7, back.alt_mm, back.satellites) == \
        (123_456, 3, f.lat_e7, f.lon_e7, f.alt_mm, 12)
    np.testing.assert_allclose(back.velocity, f.vel_ned_m_s, atol=0.005)
    assert (back.eph_m, back.epv_m) == (0.6, 1.0)
    assert msg.cog == round(math.degrees(math.atan2(msg.ve, msg.vn)) * 100) % 36000
    assert msg.vel == round(math.hypot(msg.vn, msg.ve))
    for field, value, text in (("fix_type", 9, "fix type"), ("lat", 910_000_000, "latitude")):
        bad = encode_gps(tx, 0, 3, f.lat_e7, f.lon_e7, f.alt_mm, (0, 0, 0), 0.6, 1.0, 12)
        setattr(bad, field, value)
        with pytest.raises(HilError, match=text):
            decode_gps(bad)
