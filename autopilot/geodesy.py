"""Geodesy: the local origin and the conversion between NED metres and geodetic integers (lat,
lon 1e-7 deg, alt mm AMSL, the units MAVLink carries them in).

Maths, not wire (beside :mod:`autopilot.rotation`): the flight core, the physics and the MAVLink
layer all convert with it.

:data:`ORIGIN` is PX4's default SITL home (Zurich; ``PX4_HOME_LAT/LON/ALT``). The projection is
flat-earth (equirectangular) about it, exact to well under a millimetre over the few hundred
metres a SITL flies.
"""

from __future__ import annotations

import math

import numpy as np

#: local origin (lat deg, lon deg, alt m AMSL): PX4's default SITL home
ORIGIN = (47.397742, 8.545594, 488.0)
EARTH_RADIUS_M = 6_371_000.0


def local_to_geodetic(n: float, e: float, d: float, origin=ORIGIN) -> tuple[int, int, int]:
    """NED metres about ``origin`` -> (lat 1e-7 deg, lon 1e-7 deg, alt mm AMSL), as MAVLink ints."""
    lat0, lon0, alt0 = origin
    lat = lat0 + math.degrees(n / EARTH_RADIUS_M)
    lon = lon0 + math.degrees(e / (EARTH_RADIUS_M * math.cos(math.radians(lat0))))
    return int(round(lat * 1e7)), int(round(lon * 1e7)), int(round((alt0 - d) * 1000.0))


def geodetic_to_local(lat_e7: int, lon_e7: int, alt_mm: int, origin=ORIGIN) -> np.ndarray:
    """Inverse of :func:`local_to_geodetic`: NED metres about ``origin``."""
    lat0, lon0, alt0 = origin
    n = math.radians(lat_e7 * 1e-7 - lat0) * EARTH_RADIUS_M
    e = math.radians(lon_e7 * 1e-7 - lon0) * EARTH_RADIUS_M * math.cos(math.radians(lat0))
    return np.array([n, e, alt0 - alt_mm * 1e-3])
