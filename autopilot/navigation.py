"""The global position: GNSS fixes turned into the geodetic origin of the local frame, the
global position the ground station sees, the GPS health bits and (flying on GPS alone) the
position-source samples the estimator fuses. Pure: no sockets, files or clocks.

Position sources (``--position``):

- ``mocap``: the motion-capture source alone (the thesis' indoor set-up). No GNSS: no global
  position. The local frame's geodetic reference is then the conventional
  ``autopilot.geodesy.ORIGIN`` (what HOME_POSITION and missions in global frames are
  read against).
- ``both`` (the default): motion capture for the local estimate, GNSS for the global position,
  the home and the health PX4 tools expect. At the first good fix the origin of the local frame
  is placed so that the fix and the local estimate agree: ``origin = fix shifted by -p_est``.
  The global position is then the local estimate projected about that origin (it carries the
  receiver's error at that first fix, ~0.4 m, as a real vehicle's would).
- ``gps``: GNSS alone, as an outdoor PX4 vehicle (EKF2 sets its origin at the first good fix):
  the origin is the first good fix, each later good fix becomes a position/velocity sample of
  the estimator, in NED metres about the origin. The height comes from the barometer, as
  EKF2's default (``EKF2_HGT_REF`` baro): a receiver's vertical error is twice its horizontal
  one and wanders (a 3-sigma draw of the receiver's bias put a vehicle 2.8 m under its estimate,
  into the ground); the barometer's height is referenced to the fix's at the first good fix
  (to the origin's altitude when the origin is given).

A fix is *good* (PX4's EKF2 GPS checks, ``EKF2_REQ_NSATS`` 6, ``EKF2_REQ_EPH`` 3 m,
``EKF2_REQ_EPV`` 5 m) with a 3D fix or better, at least 6 satellites, eph <= 3 m, epv <= 5 m.
The GPS is *healthy* while the last good fix is at most :data:`GPS_TIMEOUT_S` old.
"""

from __future__ import annotations

import math

import numpy as np

from autopilot.estimator import PositionSample
from autopilot.geodesy import ORIGIN, geodetic_to_local, local_to_geodetic

SOURCES = ("mocap", "gps", "both")
MIN_SATELLITES = 6
MAX_EPH_M = 3.0
MAX_EPV_M = 5.0
GPS_TIMEOUT_S = 0.5          #: s of simulation time without a good fix -> unhealthy (5 fixes at 10 Hz)


def good_fix(frame) -> bool:
    """Whether a decoded HIL_GPS (``autopilot.mavlink.hil.GpsFrame``) passes PX4's checks."""
    return (frame.fix_type >= 3 and frame.satellites >= MIN_SATELLITES
            and math.isfinite(frame.eph_m) and frame.eph_m <= MAX_EPH_M
            and math.isfinite(frame.epv_m) and frame.epv_m <= MAX_EPV_M)


class GlobalPosition:
    """The GNSS side of one vehicle's navigation (see the module docstring)."""

    def __init__(self, source: str = "both", origin: tuple[float, float, float] | None = None):
        """``origin``: the local frame's geodetic origin when it is known in advance (PX4's
        SET_GPS_GLOBAL_ORIGIN; the launcher gives the physics' home to a scenario flight, whose
        reference is written in that frame); None: placed at the first good fix."""
        if source not in SOURCES:
            raise ValueError(f"unknown position source {source!r}: expected one of {', '.join(SOURCES)}")
        self.source = source
        #: (lat deg, lon deg, alt m AMSL) of the local frame's origin; None until the first good fix
        self.origin: tuple[float, float, float] | None = (
            tuple(float(v) for v in origin) if origin is not None else ORIGIN if source == "mocap" else None)
        self._given_origin = origin is not None
        self._baro0: float | None = None   #: barometer altitude at the origin's height (``gps``)
        self.last_fix = None          #: the last decoded fix (``GpsFrame``), good or not
        self._last_good_t: float | None = None
        self.fixes = 0
        self.rejected = 0

    @property
    def has_gps(self) -> bool:
        return self.source != "mocap"

    def healthy(self, t: float) -> bool:
        """A good fix within the last :data:`GPS_TIMEOUT_S` s (always False without GNSS)."""
        return self._last_good_t is not None and t - self._last_good_t <= GPS_TIMEOUT_S + 1e-9

    def fix(self, t: float, frame, estimate_position=None, baro_alt_m: float | None = None) -> PositionSample | None:
        """Take one fix at simulation time ``t``. ``estimate_position``: the local estimate now
        (``both``: it places the origin); ``baro_alt_m``: the barometer's altitude (m, up, the
        HIL_SENSOR of the same sample). Returns the estimator's sample (``gps`` only)."""
        if not self.has_gps:
            return None
        self.last_fix = frame
        self.fixes += 1
        if not good_fix(frame):
            self.rejected += 1
            return None
        self._last_good_t = t
        if self.source == "gps" and self._baro0 is None and baro_alt_m is not None and math.isfinite(baro_alt_m):
            # the barometer's zero: with a given origin (the physics' home) its own zero; else the
            # height of this first good fix, which becomes the origin
            self._baro0 = 0.0 if self._given_origin else baro_alt_m
        if self.origin is None:
            fix_deg = (frame.lat_e7 * 1e-7, frame.lon_e7 * 1e-7, frame.alt_mm * 1e-3)
            if self.source == "gps":
                self.origin = fix_deg
            elif estimate_position is not None:
                p = [float(v) for v in estimate_position]
                lat, lon, alt = local_to_geodetic(-p[0], -p[1], -p[2], fix_deg)
                self.origin = (lat * 1e-7, lon * 1e-7, alt * 1e-3)
            else:
                return None
        if self.source != "gps":
            return None
        p = self.to_local(frame.lat_e7, frame.lon_e7, frame.alt_mm)
        if self._baro0 is not None and baro_alt_m is not None and math.isfinite(baro_alt_m):
            p[2] = -(baro_alt_m - self._baro0)
        return PositionSample(t, p, frame.velocity)

    def to_local(self, lat_e7: int, lon_e7: int, alt_mm: int) -> np.ndarray:
        """Geodetic (MAVLink integers) -> NED metres about the origin (which must exist)."""
        return geodetic_to_local(lat_e7, lon_e7, alt_mm, self.origin)

    def to_geodetic(self, ned) -> tuple[int, int, int]:
        """NED metres about the origin -> (lat 1e-7 deg, lon 1e-7 deg, alt mm AMSL)."""
        return local_to_geodetic(float(ned[0]), float(ned[1]), float(ned[2]), self.origin)
