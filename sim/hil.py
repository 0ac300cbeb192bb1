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

Flight stack -> physics: ``HIL_ACTUATOR_CONTROLS``, see ``autopilot.hil_link``.
"""

from __future__ import annotations

import math

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from autopilot.rotation import quat_to_rot

FIELDS_ALL = (1 << 13) - 1
#: Earth field in NED (gauss): 0.47 G, inclination 63 deg, declination 2.5 deg (northern Italy)
MAG_NED = 0.47 * np.array([math.cos(math.radians(63)) * math.cos(math.radians(2.5)),
                           math.cos(math.radians(63)) * math.sin(math.radians(2.5)),
                           math.sin(math.radians(63))])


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


