"""A GNSS receiver for the SITL: the fixes a PX4 vehicle's GPS driver would deliver,
from the ground truth, about a home given in latitude, longitude and altitude (pure, seeded).

Model (every draw from the ``numpy.random.Generator`` passed in):

- a fix every ``1 / rate_hz`` s of simulation time (10 Hz by default, a u-blox M8/M9 setting);
- position = truth + bias + white noise. The bias is a first-order Gauss-Markov process per
  axis (a *bounded* random walk: ``b_k+1 = phi b_k + sigma_b sqrt(1 - phi^2) w``, ``phi =
  exp(-dt / tau)``), the slow wander of a single-frequency receiver's solution (ionosphere,
  multipath): ``tau`` = 300 s, stationary std 0.4 m horizontal and 0.8 m vertical. The white
  noise is 0.1 m horizontal, 0.2 m vertical. So the error's std is ~0.41 m horizontal and
  ~0.82 m vertical, and the fix reports eph 0.6 m and epv 1.0 m (its 1-sigma accuracy with
  margin, as u-blox receivers report it);
- velocity = truth + white noise 0.05 m/s per axis (Doppler velocity carries no bias);
- 3D fix, 12 satellites, course over ground from the horizontal velocity.

The bias starts at a draw from its stationary law (the receiver has been on for a while), so a
run's first fix is not better than its later ones. ``noise="off"`` gives exact fixes.

Geodesy: ``autopilot.geodesy`` (flat earth about the home), the same conversion the
flight stack uses to read missions in global frames.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from autopilot.geodesy import ORIGIN, local_to_geodetic
from params.cli import check_home
from params.errors import BadInput

__all__ = ["Gnss", "GnssFix", "GnssSpec", "check_home"]


@dataclass(frozen=True)
class GnssSpec:
    """The receiver's rates and error model (SI; see the module docstring)."""

    rate_hz: float = 10.0
    bias_tau_s: float = 300.0
    bias_h_m: float = 0.4              #: stationary std of the horizontal bias, per axis
    bias_v_m: float = 0.8
    noise_h_m: float = 0.1             #: white position noise, per axis
    noise_v_m: float = 0.2
    velocity_m_s: float = 0.05
    eph_m: float = 0.6
    epv_m: float = 1.0
    satellites: int = 12

    def __post_init__(self):
        for name in ("rate_hz", "bias_tau_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise BadInput(f"GNSS {name} must be positive, got {v!r}")
        for name in ("bias_h_m", "bias_v_m", "noise_h_m", "noise_v_m", "velocity_m_s", "eph_m", "epv_m"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise BadInput(f"GNSS {name} must be >= 0, got {v!r}")

    @classmethod
    def named(cls, name: str) -> GnssSpec:
        if name == "default":
            return cls()
        if name == "off":
            return cls(bias_h_m=0.0, bias_v_m=0.0, noise_h_m=0.0, noise_v_m=0.0, velocity_m_s=0.0)
        raise BadInput(f"unknown noise model {name!r}: expected 'default' or 'off'")


@dataclass(frozen=True)
class GnssFix:
    """One fix, in the units of MAVLink's HIL_GPS."""

    lat_e7: int
    lon_e7: int
    alt_mm: int                        #: AMSL
    vel_ned_m_s: tuple[float, float, float]
    eph_m: float
    epv_m: float
    satellites: int
    fix_type: int = 3                  #: GPS_FIX_TYPE_3D_FIX

class Gnss:
    """Fixes of the truth ``x`` (layout of ``sim.model``: position NED 0:3, velocity NED 3:6)."""

    def __init__(self, spec: GnssSpec, rng: np.random.Generator, home: tuple[float, float, float] = ORIGIN):
        if not isinstance(rng, np.random.Generator):
            raise TypeError("Gnss needs a numpy.random.Generator (seeded by the caller)")
        self.spec = spec
        self.rng = rng
        self.home = check_home(*home)
        self.period_s = 1.0 / spec.rate_hz
        self._bias_std = np.array([spec.bias_h_m, spec.bias_h_m, spec.bias_v_m])
        self._noise_std = np.array([spec.noise_h_m, spec.noise_h_m, spec.noise_v_m])
        phi = math.exp(-self.period_s / spec.bias_tau_s)
        self._phi, self._drive = phi, math.sqrt(1.0 - phi * phi)
        self.bias = self._bias_std * rng.standard_normal(3)        # stationary from the start
        self._next_t = 0.0

    def due(self, t: float) -> bool:
        """True when a fix is due at simulation time ``t`` (the first at t = 0)."""
        return t >= self._next_t - 1e-9

    def fix(self, t: float, x: np.ndarray) -> GnssFix:
        """The fix at ``t`` (call when :meth:`due`): advances the bias by one period."""
        self._next_t = max(self._next_t + self.period_s, t + 0.5 * self.period_s)
        w = self.rng.standard_normal(9)
        self.bias = self._phi * self.bias + self._drive * self._bias_std * w[0:3]
        p = np.asarray(x[0:3], float) + self.bias + self._noise_std * w[3:6]
        v = np.asarray(x[3:6], float) + self.spec.velocity_m_s * w[6:9]
        lat, lon, alt = local_to_geodetic(float(p[0]), float(p[1]), float(p[2]), self.home)
        return GnssFix(lat, lon, alt, (float(v[0]), float(v[1]), float(v[2])), self.spec.eph_m, self.spec.epv_m,
                       self.spec.satellites)
