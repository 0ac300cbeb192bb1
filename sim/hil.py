"""The hardware-in-the-loop link between the physics and the flight stack: MAVLink messages.

Pure encode/decode (no sockets): pymavlink's ``MAVLink`` object packs and parses bytes.

Physics -> flight stack, once per sensor sample (time ``t`` in microseconds of simulation time):

- ``HIL_SENSOR``: accelerometer = specific force in body FRD, R^T (a - g e3) (m/s^2; -9.81 on z at
  rest), gyro = body rates (rad/s), magnetometer = the world field rotated into the body (gauss),
  barometer from the ISA atmosphere (abs pressure hPa, pressure altitude m, temperature degC);
  ``fields_updated`` has bits 0-12 set.
- ``ODOMETRY`` (frame LOCAL_NED, velocity frame LOCAL_NED, ``estimator_type`` NAIVE): the ground
  truth pose, NED velocity and body rates in float precision (HIL_STATE_QUATERNION carries
  velocity in cm/s, too coarse for a truth feed).

Flight stack -> physics: ``HIL_ACTUATOR_CONTROLS`` stamped with the sensor sample's ``time_usec``:
``controls[0:R]`` motor throttles in [0, 1], ``controls[R:R+T]`` tilt commands in [-1, 1] mapped
linearly onto each servo's [min, max]; ``mode`` has MAV_MODE_FLAG_SAFETY_ARMED when armed;
``flags`` bit 0 = lockstep.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from autopilot.rotation import quat_to_rot
from params import Airframe

FIELDS_ALL = (1 << 13) - 1
#: Earth field in NED (gauss): 0.47 G, inclination 63 deg, declination 2.5 deg (northern Italy)
MAG_NED = 0.47 * np.array([math.cos(math.radians(63)) * math.cos(math.radians(2.5)),
                           math.cos(math.radians(63)) * math.sin(math.radians(2.5)),
                           math.sin(math.radians(63))])
LOCKSTEP_FLAG = 1


class HilError(ValueError):
    """A HIL message that cannot be used (wrong sizes, NaN, out-of-range values)."""


def isa(altitude_m: float) -> tuple[float, float]:
    """ISA troposphere: (pressure hPa, temperature degC) at an altitude above sea level (m)."""
    t = 288.15 - 0.0065 * altitude_m
    p = 1013.25 * (t / 288.15) ** 5.25588
    return p, t - 273.15


def sensor_message(mav: mavlink.MAVLink, time_usec: int, x: np.ndarray, xdot: np.ndarray, g: float):
    """HIL_SENSOR for the state ``x`` and its derivative ``xdot`` (layout of ``sim.model``)."""
    r = quat_to_rot(x[6:10])
    f = r.T @ (xdot[3:6] - np.array([0.0, 0.0, g]))
    mag = r.T @ MAG_NED
    alt = -float(x[2])
    p, temp = isa(alt)
    return mav.hil_sensor_encode(time_usec, f[0], f[1], f[2], x[10], x[11], x[12], mag[0], mag[1], mag[2],
                                 p, 0.0, alt, temp, FIELDS_ALL, 0)


def truth_message(mav: mavlink.MAVLink, time_usec: int, x: np.ndarray):
    """ODOMETRY with the ground truth (NED position and velocity, attitude, body rates)."""
    nan21 = [float("nan")] * 21
    return mav.odometry_encode(time_usec, mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_LOCAL_NED,
                               x[0], x[1], x[2], list(x[6:10]), x[3], x[4], x[5], x[10], x[11], x[12],
                               nan21, nan21, 0, mavlink.MAV_ESTIMATOR_TYPE_NAIVE, 100)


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

    def encode(self, mav: mavlink.MAVLink, time_usec: int, throttle_pct: np.ndarray,
               servo_cmd_rad: np.ndarray, armed: bool, lockstep: bool = True):
        controls = np.zeros(16)
        n = self.n_rotors
        controls[:n] = np.clip(np.asarray(throttle_pct) / 100.0, 0.0, 1.0)
        span = self.tilt_max - self.tilt_min
        controls[n:n + len(span)] = np.clip(2.0 * (np.asarray(servo_cmd_rad) - self.tilt_min) / span - 1.0, -1.0, 1.0)
        mode = mavlink.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0
        return mav.hil_actuator_controls_encode(time_usec, list(controls), mode,
                                                LOCKSTEP_FLAG if lockstep else 0)

    def decode(self, msg) -> tuple[np.ndarray, np.ndarray, bool]:
        """(throttle %, servo commands rad, armed) from a HIL_ACTUATOR_CONTROLS; HilError if bad."""
        c = np.asarray(msg.controls, dtype=float)
        n = self.n_rotors
        k = len(self.tilt_min)
        if c.shape != (16,) or not np.all(np.isfinite(c[:n + k])):
            raise HilError("HIL_ACTUATOR_CONTROLS with non-finite controls")
        if np.any(c[:n] < -1e-6) or np.any(c[:n] > 1 + 1e-6) or np.any(np.abs(c[n:n + k]) > 1 + 1e-6):
            raise HilError("HIL_ACTUATOR_CONTROLS with controls out of range")
        throttle = np.clip(c[:n], 0.0, 1.0) * 100.0
        tilt = self.tilt_min + (np.clip(c[n:n + k], -1.0, 1.0) + 1.0) / 2.0 * (self.tilt_max - self.tilt_min)
        return throttle, tilt, bool(msg.mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
