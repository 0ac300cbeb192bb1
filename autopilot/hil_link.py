"""The flight stack's side of the HIL link: actuator outputs as HIL_ACTUATOR_CONTROLS.

``HIL_ACTUATOR_CONTROLS`` is stamped with the ``time_usec`` of the sensor sample it answers:
``controls[0:R]`` motor throttles in [0, 1], ``controls[R:R+T]`` tilt commands in [-1, 1] mapped
linearly onto each servo's [min, max]; ``mode`` has MAV_MODE_FLAG_SAFETY_ARMED when armed;
``flags`` bit 0 = lockstep. The physics decodes with the same map (``sim.hil``).

Ground truth arrives as HIL_STATE_QUATERNION, whose position is geodetic (lat/lon 1e-7 deg,
altitude mm): :func:`local_to_geodetic` / :func:`geodetic_to_local` convert about the local
origin :data:`ORIGIN` (PX4's default SITL home) with a flat-earth (equirectangular) projection,
exact to well under a millimetre over the few hundred metres a SITL flies. The quantization of
the message (about 1 cm horizontally, 1 cm/s) moves the `eight` metrics by < 0.5 % (measured
in-process with the same quantization).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from params import Airframe

LOCKSTEP_FLAG = 1
#: local origin (lat deg, lon deg, alt m AMSL): PX4's default SITL home (Zurich)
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


class HilError(ValueError):
    """A HIL message that cannot be used (wrong sizes, NaN, out-of-range values)."""


def parse_endpoint(url: str, kinds=("udpin", "udpout")) -> tuple[str, str, int]:
    """``udpin:HOST:PORT`` / ``udpout:HOST:PORT`` -> (kind, host, port); ValueError otherwise."""
    parts = url.split(":")
    if len(parts) != 3 or parts[0] not in kinds:
        raise ValueError(f"endpoint {url!r}: expected {' or '.join(k + ':HOST:PORT' for k in kinds)}")
    try:
        port = int(parts[2])
    except ValueError:
        raise ValueError(f"endpoint {url!r}: port must be a number") from None
    if not 0 < port < 65536:
        raise ValueError(f"endpoint {url!r}: port out of range")
    return parts[0], parts[1], port


def sigterm_as_interrupt() -> None:
    """Make SIGTERM (the launcher's stop) end a process like Ctrl-C, so its log is written."""
    import signal

    def handler(signum, frame):
        raise KeyboardInterrupt
    signal.signal(signal.SIGTERM, handler)


@dataclass(frozen=True)
class ActuatorMap:
    """How an airframe's actuators sit in HIL_ACTUATOR_CONTROLS.controls."""

    n_rotors: int
    tilt_min: np.ndarray
    tilt_max: np.ndarray
    throttle_min: np.ndarray
    throttle_max: np.ndarray

    @classmethod
    def of(cls, airframe: Airframe) -> "ActuatorMap":
        if airframe.n_rotors + airframe.n_tilts > 16:
            raise HilError(f"{airframe.name!r}: {airframe.n_rotors} motors + {airframe.n_tilts} servos "
                           "do not fit the 16 HIL controls")
        tilts = [airframe.rotors[i].tilt for i in airframe.tilting_rotors]
        return cls(airframe.n_rotors, np.array([t.min_rad for t in tilts]), np.array([t.max_rad for t in tilts]),
                   np.array([r.motor.throttle_min_pct for r in airframe.rotors]),
                   np.array([r.motor.throttle_max_pct for r in airframe.rotors]))

    def __post_init__(self):
        # plain-float copies for the per-sample codecs (numpy costs ~1 us per call on 4-vectors)
        object.__setattr__(self, "_lo", [float(v) for v in self.tilt_min])
        object.__setattr__(self, "_span", [float(b - a) for a, b in zip(self.tilt_min, self.tilt_max)])

    def encode(self, mav: mavlink.MAVLink, time_usec: int, throttle_pct, servo_cmd_rad, armed: bool,
               lockstep: bool = True):
        n = self.n_rotors
        controls = [0.0] * 16
        for i in range(n):
            controls[i] = min(1.0, max(0.0, float(throttle_pct[i]) / 100.0))
        controls[n:n + len(self._lo)] = self.normalized_tilt(servo_cmd_rad)
        mode = mavlink.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0
        return mav.hil_actuator_controls_encode(time_usec, controls, mode, LOCKSTEP_FLAG if lockstep else 0)

    def normalized_tilt(self, servo_cmd_rad) -> list[float]:
        """Tilt commands mapped onto [-1, 1] over each servo's range (as in ``encode``)."""
        return [min(1.0, max(-1.0, 2.0 * (float(v) - lo) / span - 1.0))
                for v, lo, span in zip(servo_cmd_rad, self._lo, self._span)]

    def decode(self, msg) -> tuple[np.ndarray, np.ndarray, bool]:
        """(throttle %, servo commands rad, armed) from a HIL_ACTUATOR_CONTROLS; HilError if bad."""
        c = msg.controls
        n = self.n_rotors
        k = len(self._lo)
        if len(c) != 16:
            raise HilError("HIL_ACTUATOR_CONTROLS with the wrong number of controls")
        thr = c[:n]
        til = c[n:n + k]
        for v in thr:
            if not -1e-6 <= v <= 1 + 1e-6:      # also False for NaN
                raise HilError("HIL_ACTUATOR_CONTROLS with a motor control out of [0, 1] or NaN")
        for v in til:
            if not -1 - 1e-6 <= v <= 1 + 1e-6:
                raise HilError("HIL_ACTUATOR_CONTROLS with a tilt control out of [-1, 1] or NaN")
        throttle = np.array([min(1.0, max(0.0, v)) * 100.0 for v in thr])
        tilt = np.array([lo + (min(1.0, max(-1.0, v)) + 1.0) * 0.5 * span
                         for v, lo, span in zip(til, self._lo, self._span)])
        return throttle, tilt, bool(msg.mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
