"""The hardware-in-the-loop link between the physics and the flight stack: MAVLink messages.

Pure encode (no sockets): pymavlink's ``MAVLink`` object packs bytes. Physics -> flight stack,
for each sensor sample at time ``t`` (microseconds of simulation time), all in **one datagram**
(as PX4's MAVLink module bundles messages into a UDP packet), in this order:

1. ``ODOMETRY`` - the **position source**, only on position samples (50 Hz by default): a
   motion-capture-like system (``estimator_type`` MOCAP, frame LOCAL_NED) with NED position and
   velocity (thesis Table 4.1 noise, ``sim.sensors``). It measures no attitude: ``q`` and the
   rates are NaN and the covariances unknown (first element NaN), as the message spec says.
   Chosen over HIL_GPS (cm resolution, geodetic, no vertical speed precision) and ATT_POS_MOCAP
   (no velocity) because the thesis' feedback has position *and* velocity at this noise level.
2. ``HIL_STATE_QUATERNION`` - the **ground truth** (attitude, body rates, lat/lon/alt about
   ``autopilot.hil_link.ORIGIN``, NED velocity cm/s, body specific force mG). Never noisy.
   On truth samples only: every ``--truth-rate`` (default 50 Hz, the position rate: it is for
   logs and checks; a flight stack that flies on the truth needs it on every sample, and the
   launcher then sets it to the sensor rate).
3. ``HIL_SENSOR`` - the **IMU** and barometer: accelerometer = specific force in body FRD,
   R^T (a - g e3) (m/s^2; -9.81 on z at rest), gyro (rad/s), magnetometer (gauss), barometer
   from the ISA atmosphere above the origin's altitude (abs pressure hPa, pressure altitude m,
   temperature degC); ``fields_updated`` has bits 0-12 set. It comes last: it closes the sample.

Flight stack -> physics: ``HIL_ACTUATOR_CONTROLS``, see ``autopilot.hil_link``.
"""

from __future__ import annotations

import math

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from autopilot.hil_link import ORIGIN, local_to_geodetic
from sim.sensors import ImuReading

FIELDS_ALL = (1 << 13) - 1
_NAN4 = [float("nan")] * 4
_NAN21 = [float("nan")] + [0.0] * 20


def isa(altitude_m: float) -> tuple[float, float]:
    """ISA troposphere: (pressure hPa, temperature degC) at an altitude above sea level (m)."""
    t = 288.15 - 0.0065 * altitude_m
    p = 1013.25 * (t / 288.15) ** 5.25588
    return p, t - 273.15


def sensor_message(mav: mavlink.MAVLink, time_usec: int, imu: ImuReading):
    """HIL_SENSOR from an IMU reading (``sim.sensors``)."""
    a, w, m = imu.accel, imu.gyro, imu.mag
    alt = ORIGIN[2] + imu.baro_alt_m
    p, temp = isa(alt)
    return mav.hil_sensor_encode(time_usec, a[0], a[1], a[2], w[0], w[1], w[2], m[0], m[1], m[2],
                                 p, 0.0, alt, temp, FIELDS_ALL, 0)


def position_message(mav: mavlink.MAVLink, time_usec: int, position: np.ndarray, velocity: np.ndarray):
    """ODOMETRY of the position source (MOCAP, LOCAL_NED; no attitude)."""
    return mav.odometry_encode(time_usec, mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_LOCAL_NED,
                               position[0], position[1], position[2], _NAN4, velocity[0], velocity[1],
                               velocity[2], float("nan"), float("nan"), float("nan"), _NAN21, _NAN21, 0,
                               mavlink.MAV_ESTIMATOR_TYPE_MOCAP, 100)


def truth_message(mav: mavlink.MAVLink, time_usec: int, x: np.ndarray, specific_force: np.ndarray):
    """HIL_STATE_QUATERNION: the ground truth of state ``x`` (layout of ``sim.model``) with its
    true specific force in body FRD (m/s^2; ``Sensors.measure`` gives it)."""
    lat, lon, alt = local_to_geodetic(x[0], x[1], x[2])
    f_mg = [float(v) * (1000.0 / 9.80665) for v in specific_force]
    vx, vy, vz = (float(v) for v in x[3:6])
    speed = min(int(round(math.sqrt(vx * vx + vy * vy + vz * vz) * 100.0)), 65535)
    return mav.hil_state_quaternion_encode(time_usec, x[6:10].tolist(), x[10], x[11], x[12], lat, lon, alt,
                                           _i16(vx * 100.0), _i16(vy * 100.0), _i16(vz * 100.0), speed, speed,
                                           _i16(f_mg[0]), _i16(f_mg[1]), _i16(f_mg[2]))


def _i16(v: float) -> int:
    return max(-32767, min(32767, int(round(v))))
