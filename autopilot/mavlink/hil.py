"""The hardware-in-the-loop link between the physics and the flight stack: its messages,
each with an encoder and a decoder (pure: pymavlink's ``MAVLink`` object packs bytes).

Physics -> flight stack, for each sensor sample at time ``t`` (microseconds of simulation
time), all in **one datagram** (as PX4's MAVLink module bundles messages into a UDP packet), in
this order:

1. ``ODOMETRY`` - the **position source**, only on position samples (50 Hz by default): a
   motion-capture-like system (``estimator_type`` MOCAP, frame LOCAL_NED) with NED position and
   velocity (thesis Table 4.1 noise, ``sim.sensors``). It measures no attitude: ``q`` and the
   rates are NaN and the covariances unknown (first element NaN), as the message spec says.
   Chosen over HIL_GPS (cm resolution, geodetic, no vertical speed precision) and ATT_POS_MOCAP
   (no velocity) because the thesis' feedback has position *and* velocity at this noise level.
2. ``HIL_GPS`` - the **GNSS receiver** (``sim.gnss``), on fix samples only (10 Hz by default)
   and only with a GNSS position source (``--position gps|both``): 3D fix, lat/lon 1e-7 deg and
   altitude mm AMSL about the physics' home (``--home``), NED velocity cm/s, eph/epv cm,
   satellites.
   ``BATTERY_STATUS`` - the **battery** (``sim.battery``: voltage under load, current, consumed
   charge and energy, remaining), on the same samples (10 Hz).
3. ``HIL_STATE_QUATERNION`` - the **ground truth** (attitude, body rates, lat/lon/alt about
   :data:`autopilot.geodesy.ORIGIN`, NED velocity cm/s, body specific force mG). Never
   noisy. On truth samples only (``python -m sim --truth-rate``; the launcher sends it on every
   sample to a flight stack that flies on it). Its quantization (about 1 cm horizontally, 1 cm/s)
   moves the `eight` metrics by < 0.5 % (measured in-process with the same quantization).
4. ``HIL_SENSOR`` - the **IMU** and barometer: accelerometer = specific force in body FRD,
   R^T (a - g e3) (m/s^2; -9.81 on z at rest), gyro (rad/s), magnetometer (gauss), barometer
   from the ISA atmosphere above the origin's altitude (abs pressure hPa, pressure altitude m,
   temperature degC); ``fields_updated`` has bits 0-12 set. It comes last: it closes the sample.

Flight stack -> physics: ``PARAM_SET`` of the physics' own parameters (``SIM_WIND_N/E/D``),
forwarded from a ground station, when one changes; ``COMMAND_LONG`` MAV_CMD_INJECT_FAILURE, an
actuator failure a ground station injected, forwarded one actuator at a time
(:func:`failure_command`; PX4's units and types, see :func:`failure_faults`);
``HIL_ACTUATOR_CONTROLS`` stamped with the
``time_usec`` of the sample it answers: ``controls[0:R]`` motor throttles in [0, 1],
``controls[R:R+T]`` tilt commands in [-1, 1] mapped linearly onto each servo's [min, max]
(:class:`ActuatorMap`); ``mode`` has MAV_MODE_FLAG_SAFETY_ARMED when armed; ``flags`` bit 0 =
lockstep.

The four per-sample messages (HIL_SENSOR, ODOMETRY, HIL_STATE_QUATERNION,
HIL_ACTUATOR_CONTROLS) go through the struct codec of :mod:`autopilot.mavlink.wire`: each
encoder takes a :class:`~autopilot.mavlink.wire.Framer` and returns the frame's bytes, each
decoder takes the flat payload tuple :class:`HilParser` unpacked (wire order, the field
positions below are computed from pymavlink's declarations). HIL_GPS and BATTERY_STATUS (10 Hz)
and the rare HEARTBEAT and PARAM_SET stay pymavlink messages: :class:`HilParser` hands their
frames to pymavlink's parser.

Each decoder checks what it returns (finite, in range) and raises :class:`HilError` otherwise.
The decoded frames are NamedTuples (immutable, and four times cheaper to build than frozen
dataclasses on this per-sample path).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from autopilot.mavlink.dialect import SIM_COMPONENT, mavlink, parse_datagram, parser
from autopilot.geodesy import ORIGIN, geodetic_to_local, local_to_geodetic
from autopilot.mavlink.wire import FrameParser, Layout, all_finite
from params.errors import BadInput
from params.faults import SLOW_FACTOR, ActuatorFault, FaultError, UnsupportedFault

#: public names only the tests use: the typed decoders beside the per-sample ``*_into`` and
#: ``decode`` forms the processes use (docs/architecture.md §4)
DIAGNOSTICS = ("decode_sensor", "decode_position", "ActuatorMap.decode_frame")
LOCKSTEP_FLAG = 1
FIELDS_ALL = (1 << 13) - 1
G0 = 9.80665                          #: m/s^2 per g (the mG of HIL_STATE_QUATERNION)
#: the messages of the physics' side of the link (the flight stack drops anything else)
PHYSICS_MESSAGES = frozenset(("HIL_SENSOR", "HIL_STATE_QUATERNION", "ODOMETRY", "HIL_GPS", "BATTERY_STATUS",
                              "HEARTBEAT"))
#: the messages of the flight stack's side of the link
FLIGHT_STACK_MESSAGES = frozenset(("HIL_ACTUATOR_CONTROLS", "HEARTBEAT", "PARAM_SET", "COMMAND_LONG"))
_NAN = float("nan")
#: the struct layouts of the four per-sample messages (``autopilot.mavlink.wire``)
SENSOR = Layout("HIL_SENSOR")
POSITION = Layout("ODOMETRY")
TRUTH = Layout("HIL_STATE_QUATERNION")
ACTUATORS = Layout("HIL_ACTUATOR_CONTROLS")
HIL_LAYOUTS = (SENSOR, POSITION, TRUTH, ACTUATORS)
#: ODOMETRY's payload after the NED position, for the position source: no attitude (q NaN), the
#: NED velocity, no rates, covariances unknown (first element NaN), frames LOCAL_NED, MOCAP
_ODOMETRY_Q = (_NAN,) * 4
_ODOMETRY_TAIL = ((_NAN,) * 3 + (_NAN,) + (0.0,) * 20 + (_NAN,) + (0.0,) * 20
                  + (mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_LOCAL_NED, 0,
                     mavlink.MAV_ESTIMATOR_TYPE_MOCAP, 100))


class HilError(BadInput):
    """A HIL message that cannot be used (wrong sizes, NaN, out-of-range values)."""


def isa(altitude_m: float) -> tuple[float, float]:
    """ISA troposphere: (pressure hPa, temperature degC) at an altitude above sea level (m)."""
    t = 288.15 - 0.0065 * altitude_m
    p = 1013.25 * (t / 288.15) ** 5.25588
    return p, t - 273.15


# -- HIL_SENSOR --------------------------------------------------------------------------------

class SensorFrame(NamedTuple):
    """One IMU + barometer sample as HIL_SENSOR carries it."""

    time_usec: int
    accel: np.ndarray          #: m/s^2, specific force, body FRD
    gyro: np.ndarray           #: rad/s, body FRD
    mag: np.ndarray            #: gauss, body FRD
    baro_alt_m: float          #: m above the origin (pressure altitude - origin altitude)


def encode_sensor(framer, time_usec: int, accel, gyro, mag, baro_alt_m: float) -> bytes:
    """HIL_SENSOR of one IMU sample (see :class:`SensorFrame` for units and frames)."""
    alt = ORIGIN[2] + baro_alt_m
    p, temp = isa(alt)
    return framer.frame(SENSOR, (time_usec, accel[0], accel[1], accel[2], gyro[0], gyro[1], gyro[2],
                                 mag[0], mag[1], mag[2], p, 0.0, alt, temp, FIELDS_ALL, 0))


_S_ALT = SENSOR.index("pressure_alt")


def sensor_into(v, out: np.ndarray) -> None:
    """A HIL_SENSOR payload (``v``: wire order, ``SENSOR.fields``) into ``out`` (float64, 10):
    accelerometer, gyro, magnetometer (3 each, see :class:`SensorFrame`), barometric altitude;
    HilError, ``out`` untouched, if an IMU value is not finite."""
    imu = v[1:10]
    if not all_finite(*imu):
        raise HilError("HIL_SENSOR with a non-finite IMU value")
    out[0:9] = imu
    out[9] = v[_S_ALT] - ORIGIN[2]


def decode_sensor(v) -> SensorFrame:
    """The IMU sample of a HIL_SENSOR payload as a :class:`SensorFrame` (:func:`sensor_into`)."""
    buf = np.empty(10)
    sensor_into(v, buf)
    return SensorFrame(v[0], buf[0:3], buf[3:6], buf[6:9], float(buf[9]))


# -- ODOMETRY (the position source) -------------------------------------------------------------

class PositionFrame(NamedTuple):
    """One sample of the motion-capture-like position source."""

    time_usec: int
    position: np.ndarray       #: m, world NED
    velocity: np.ndarray       #: m/s, world NED


def encode_position(framer, time_usec: int, position, velocity) -> bytes:
    """ODOMETRY of the position source (MOCAP, LOCAL_NED; no attitude)."""
    return framer.frame(POSITION, (time_usec, position[0], position[1], position[2], *_ODOMETRY_Q, velocity[0],
                                   velocity[1], velocity[2], *_ODOMETRY_TAIL))


_P_VX = POSITION.index("vx")


def position_into(v, out: np.ndarray) -> None:
    """An ODOMETRY payload (wire order, ``POSITION.fields``) into ``out`` (float64, 6): NED
    position and velocity; HilError, ``out`` untouched, if one is not finite."""
    pos, vel = v[1:4], v[_P_VX:_P_VX + 3]
    if not all_finite(*pos, *vel):
        raise HilError("ODOMETRY with a non-finite position or velocity")
    out[0:3] = pos
    out[3:6] = vel


def decode_position(v) -> PositionFrame:
    """The position-source sample of an ODOMETRY payload as a :class:`PositionFrame`."""
    buf = np.empty(6)
    position_into(v, buf)
    return PositionFrame(v[0], buf[0:3], buf[3:6])


# -- HIL_GPS (the GNSS receiver, sim.gnss) -------------------------------------------------------

class GpsFrame(NamedTuple):
    """One GNSS fix as HIL_GPS carries it (1e-7 deg, mm AMSL, cm/s, cm)."""

    time_usec: int
    fix_type: int              #: GPS_FIX_TYPE (3: 3D fix)
    lat_e7: int
    lon_e7: int
    alt_mm: int                #: AMSL
    velocity: np.ndarray       #: m/s, NED (cm/s resolution)
    eph_m: float               #: horizontal accuracy (1 sigma), m; NaN when unknown
    epv_m: float
    satellites: int


def accuracy_cm(v: float) -> int:
    """An accuracy or speed in m (m/s) as MAVLink's uint16 cm (cm/s); UINT16_MAX when unknown."""
    return 65535 if not math.isfinite(v) else max(0, min(65534, int(round(v * 100.0))))


def course_cdeg(vn: float, ve: float) -> int:
    """Course over ground in cdeg [0, 36000), 0 north, from a horizontal velocity; UINT16_MAX at rest."""
    if vn == 0 and ve == 0:
        return 65535
    return int(round(math.degrees(math.atan2(ve, vn)) * 100.0)) % 36000


def encode_gps(mav, time_usec: int, fix_type: int, lat_e7: int, lon_e7: int, alt_mm: int, velocity,
               eph_m: float, epv_m: float, satellites: int):
    """HIL_GPS of a fix (``sim.gnss.GnssFix``): velocity NED m/s -> cm/s, ground speed and course
    over ground (cdeg, 0 north) from it; no yaw (0: not available)."""
    vn, ve, vd = (int(round(_clip(float(v) * 100.0, -32767.0, 32767.0))) for v in velocity)
    return mav.hil_gps_encode(time_usec, fix_type, lat_e7, lon_e7, alt_mm, accuracy_cm(eph_m), accuracy_cm(epv_m),
                              min(65534, int(round(math.hypot(vn, ve)))), vn, ve, vd, course_cdeg(vn, ve), satellites)


def _clip(v: float, lo: float, hi: float) -> float:
    return lo if v < lo else hi if v > hi else v


def decode_gps(m) -> GpsFrame:
    if not 0 <= m.fix_type <= 8:
        raise HilError(f"HIL_GPS with fix type {m.fix_type} (GPS_FIX_TYPE is 0-8)")
    if not (abs(m.lat) <= 900_000_000 and abs(m.lon) <= 1_800_000_000):
        raise HilError(f"HIL_GPS with latitude {m.lat * 1e-7:g} / longitude {m.lon * 1e-7:g} out of range")
    unknown = float("nan")
    return GpsFrame(m.time_usec, m.fix_type, m.lat, m.lon, m.alt, np.array([m.vn, m.ve, m.vd]) * 0.01,
                    unknown if m.eph == 65535 else m.eph * 0.01, unknown if m.epv == 65535 else m.epv * 0.01,
                    m.satellites_visible)


# -- BATTERY_STATUS (the battery model, sim.battery) ---------------------------------------------

class BatteryFrame(NamedTuple):
    """The battery as the physics reports it (``sim.battery``), at the sample it came with."""

    voltage_v: float           #: terminal voltage under load (mV resolution)
    current_a: float           #: cA resolution
    consumed_mah: float
    energy_wh: float           #: hJ resolution
    remaining: float           #: fraction 0..1 (1 % resolution)


def encode_battery(mav, voltage_v: float, current_a: float, consumed_mah: float, energy_wh: float,
                   remaining: float, charge_state: int = 0):
    """BATTERY_STATUS of a pack: the pack voltage as cell 1 (the rest UINT16_MAX); the physics
    sends it to the flight stack, which forwards it to the GCS with its ``charge_state``."""
    cells = [max(0, min(65534, int(round(voltage_v * 1000.0))))] + [65535] * 9
    return mav.battery_status_encode(0, mavlink.MAV_BATTERY_FUNCTION_ALL, mavlink.MAV_BATTERY_TYPE_LIPO, 32767,
                                     cells, max(-32767, min(32767, int(round(current_a * 100.0)))),
                                     int(round(consumed_mah)), int(round(energy_wh * 36.0)),
                                     max(0, min(100, int(round(remaining * 100.0)))), 0, charge_state)


def decode_battery(m) -> BatteryFrame:
    if m.voltages[0] == 65535 or not 0 <= m.battery_remaining <= 100 or m.current_battery < -1:
        raise HilError(f"BATTERY_STATUS with voltage {m.voltages[0]} mV, remaining {m.battery_remaining} %, current "
                       f"{m.current_battery} cA")
    return BatteryFrame(m.voltages[0] * 1e-3, m.current_battery * 0.01, float(m.current_consumed),
                        m.energy_consumed / 36.0, m.battery_remaining * 0.01)


# -- HIL_STATE_QUATERNION (the ground truth) ----------------------------------------------------

class TruthFrame(NamedTuple):
    """The ground truth as HIL_STATE_QUATERNION carries it (quantized: 1e-7 deg, mm, cm/s, mG)."""

    time_usec: int
    position: np.ndarray          #: m, world NED about the origin
    velocity: np.ndarray          #: m/s, world NED
    quaternion: np.ndarray        #: (w, x, y, z), body FRD -> world NED, unit
    angular_velocity: np.ndarray  #: rad/s, body FRD
    specific_force: np.ndarray    #: m/s^2, body FRD (what an ideal accelerometer reads)


def _i16(v: float) -> int:
    return max(-32767, min(32767, int(round(v))))


def encode_truth(framer, time_usec: int, position, velocity, quaternion, angular_velocity, specific_force) -> bytes:
    """HIL_STATE_QUATERNION of the true state (see :class:`TruthFrame`)."""
    lat, lon, alt = local_to_geodetic(position[0], position[1], position[2])
    f_mg = [float(v) * (1000.0 / G0) for v in specific_force]
    vx, vy, vz = (float(v) for v in velocity)
    speed = min(int(round(math.sqrt(vx * vx + vy * vy + vz * vz) * 100.0)), 65535)
    return framer.frame(TRUTH, (time_usec, float(quaternion[0]), float(quaternion[1]), float(quaternion[2]),
                                float(quaternion[3]), angular_velocity[0], angular_velocity[1], angular_velocity[2],
                                lat, lon, alt, _i16(vx * 100.0), _i16(vy * 100.0), _i16(vz * 100.0), speed, speed,
                                _i16(f_mg[0]), _i16(f_mg[1]), _i16(f_mg[2])))


_T_LAT = TRUTH.index("lat")


def decode_truth(v) -> TruthFrame:
    """The ground truth of a HIL_STATE_QUATERNION payload (wire order, ``TRUTH.fields``)."""
    q = np.array(v[1:5], dtype=float)
    if not (all_finite(*v[1:8]) and any(v[1:5])):
        raise HilError("HIL_STATE_QUATERNION with a non-finite or zero attitude")
    q /= np.linalg.norm(q)
    i = _T_LAT
    return TruthFrame(v[0], geodetic_to_local(v[i], v[i + 1], v[i + 2]), np.array(v[i + 3:i + 6]) * 0.01,
                      q, np.array(v[5:8]), np.array(v[i + 8:i + 11]) * (G0 / 1000.0))


# -- HIL_ACTUATOR_CONTROLS ----------------------------------------------------------------------

class ActuatorFrame(NamedTuple):
    """The flight stack's answer to one sample."""

    time_usec: int
    throttle_pct: np.ndarray     #: % per rotor, [0, 100]
    servo_cmd_rad: np.ndarray    #: rad per tilt servo, within its range
    armed: bool


_A_MODE = ACTUATORS.index("mode")


def _clip01(x: float) -> float:
    """``min(1, max(0, x))`` without the two calls (NaN -> 0, as there)."""
    return x if 0.0 <= x <= 1.0 else (1.0 if x > 1.0 else 0.0)


def _clip11(x: float) -> float:
    """``min(1, max(-1, x))`` without the two calls (NaN -> -1, as there)."""
    return x if -1.0 <= x <= 1.0 else (1.0 if x > 1.0 else -1.0)
_ZEROS16 = [0.0] * 16


@dataclass(frozen=True)
class ActuatorMap:
    """How an airframe's actuators sit in HIL_ACTUATOR_CONTROLS.controls."""

    n_rotors: int
    tilt_min: np.ndarray
    tilt_max: np.ndarray

    @classmethod
    def of(cls, airframe) -> "ActuatorMap":
        """The map of a ``params.Airframe`` (motors first, then the tilt servos in
        ``airframe.tilting_rotors`` order)."""
        if airframe.n_rotors + airframe.n_tilts > 16:
            raise HilError(f"{airframe.name!r}: {airframe.n_rotors} motors + {airframe.n_tilts} servos "
                           "do not fit the 16 HIL controls")
        tilts = [airframe.rotors[i].tilt for i in airframe.tilting_rotors]
        return cls(airframe.n_rotors, np.array([t.min_rad for t in tilts]), np.array([t.max_rad for t in tilts]))

    def __post_init__(self):
        # plain-float copies for the per-sample codecs (on 4-vectors numpy's per-call overhead is the cost)
        object.__setattr__(self, "_lo", [float(v) for v in self.tilt_min])
        object.__setattr__(self, "_span", [float(b - a) for a, b in zip(self.tilt_min, self.tilt_max)])

    def encode(self, framer, time_usec: int, throttle_pct, servo_cmd_rad, armed: bool, lockstep: bool = True) -> bytes:
        """The HIL_ACTUATOR_CONTROLS frame of an answer (see the module's docstring)."""
        thr = throttle_pct.tolist() if type(throttle_pct) is np.ndarray else throttle_pct
        controls = [_clip01(float(v) / 100.0) for v in thr[:self.n_rotors]]
        controls += self.normalized_tilt(servo_cmd_rad)
        controls += _ZEROS16[len(controls):]
        mode = mavlink.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0
        return framer.frame(ACTUATORS, (time_usec, LOCKSTEP_FLAG if lockstep else 0, *controls, mode))

    def normalized_tilt(self, servo_cmd_rad) -> list[float]:
        """Tilt commands mapped onto [-1, 1] over each servo's range (as in ``encode``)."""
        cmd = servo_cmd_rad.tolist() if type(servo_cmd_rad) is np.ndarray else servo_cmd_rad
        return [_clip11(2.0 * (float(v) - lo) / span - 1.0) for v, lo, span in zip(cmd, self._lo, self._span)]

    def decode(self, v) -> tuple[np.ndarray, np.ndarray, bool]:
        """(throttle %, servo commands rad, armed) from a HIL_ACTUATOR_CONTROLS payload (wire
        order: time_usec, flags, controls[16], mode); HilError if bad."""
        values, armed = self.values(v)
        n = self.n_rotors
        return np.array(values[:n]), np.array(values[n:]), armed

    def values(self, v) -> tuple[list[float], bool]:
        """(throttle % of each motor then servo command rad of each servo, as one list; armed)
        of a HIL_ACTUATOR_CONTROLS payload, as :meth:`decode` gives them (the physics writes the
        list into its input vector in one assignment); HilError if bad."""
        n = self.n_rotors
        k = len(self._lo)
        thr = v[2:2 + n]
        til = v[2 + n:2 + n + k]
        for c in thr:
            if not -1e-6 <= c <= 1 + 1e-6:      # also False for NaN
                raise HilError("HIL_ACTUATOR_CONTROLS with a motor control out of [0, 1] or NaN")
        for c in til:
            if not -1 - 1e-6 <= c <= 1 + 1e-6:
                raise HilError("HIL_ACTUATOR_CONTROLS with a tilt control out of [-1, 1] or NaN")
        values = [_clip01(c) * 100.0 for c in thr]
        values += [lo + (_clip11(c) + 1.0) * 0.5 * span for c, lo, span in zip(til, self._lo, self._span)]
        return values, bool(v[_A_MODE] & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)

    def decode_frame(self, v) -> ActuatorFrame:
        thr, tilt, armed = self.decode(v)
        return ActuatorFrame(v[0], thr, tilt, armed)


# -- MAV_CMD_INJECT_FAILURE ----------------------------------------------------------------------

MOTOR_UNIT = mavlink.FAILURE_UNIT_SYSTEM_MOTOR
SERVO_UNIT = mavlink.FAILURE_UNIT_SYSTEM_SERVO
#: (unit, MAVLink failure type) -> (fault kind, param4's unit: the ActuatorFault value = param4 x it,
#: the default when param4 is 0 or NaN, None: a value is required / none is taken)
FAILURES = {
    (MOTOR_UNIT, mavlink.FAILURE_TYPE_OK): ("ok", None, None),
    (MOTOR_UNIT, mavlink.FAILURE_TYPE_OFF): ("off", None, None),
    (MOTOR_UNIT, mavlink.FAILURE_TYPE_STUCK): ("stuck", None, None),
    (MOTOR_UNIT, mavlink.FAILURE_TYPE_SLOW): ("slow", 1.0, SLOW_FACTOR),
    (MOTOR_UNIT, mavlink.FAILURE_TYPE_WRONG): ("loss", 1.0, None),
    (SERVO_UNIT, mavlink.FAILURE_TYPE_OK): ("ok", None, None),
    (SERVO_UNIT, mavlink.FAILURE_TYPE_STUCK): ("stuck", math.pi / 180.0, _NAN),
    (SERVO_UNIT, mavlink.FAILURE_TYPE_SLOW): ("rate", math.pi / 180.0, 30.0),
    (SERVO_UNIT, mavlink.FAILURE_TYPE_DELAYED): ("lag", 1.0, 0.1),
}


def failure_faults(unit: float, ftype: float, instance: float, param4: float, n_motors: int, n_servos: int,
                   t_s: float = 0.0, param5: float = 0.0) -> list[ActuatorFault]:
    """The actuator faults of a MAV_CMD_INJECT_FAILURE (param1 ``unit``, param2 ``ftype``,
    param3 ``instance``: 1-based, 0 = every actuator of the unit, as PX4; param4 our value).

    Motors (FAILURE_UNIT_SYSTEM_MOTOR): OK, OFF, STUCK (the speed it has), SLOW (lag time
    constant times param4, default 5), WRONG (loss of effectiveness, param4 the lost fraction
    in (0, 1]). Servos (FAILURE_UNIT_SYSTEM_SERVO): OK, STUCK (where it is, or at param4 deg),
    SLOW (slews at most param4 deg/s, default 30), DELAYED (an extra lag of param4 s, default
    0.1). A param4 of 0 or NaN means the default (PX4 leaves param4 unused: clients send 0),
    unless ``param5`` is 1: then param4 is the value as it is (a servo stuck at exactly 0 deg).
    FaultError saying why for anything else: an UnsupportedFault (the caller answers UNSUPPORTED)
    for a unit or a type that is not simulated, a FaultError (DENIED) for the rest."""
    if not all(math.isfinite(v) for v in (unit, ftype, instance)):
        raise FaultError("inject failure: unit, type and instance must be finite")
    key = (int(unit), int(ftype))
    if key not in FAILURES:
        units = {MOTOR_UNIT: "motor", SERVO_UNIT: "servo"}
        if key[0] not in units:
            raise UnsupportedFault(f"inject failure: unit {key[0]} is not simulated (motors {MOTOR_UNIT}, "
                             f"servos {SERVO_UNIT}, GPS {mavlink.FAILURE_UNIT_SENSOR_GPS} off/ok)")
        raise UnsupportedFault(f"inject failure: type {key[1]} is not simulated for a {units[key[0]]}")
    kind, scale, default = FAILURES[key]
    what = "motor" if key[0] == MOTOR_UNIT else "servo"
    count = n_motors if what == "motor" else n_servos
    n = int(instance)
    if not 0 <= n <= count or instance != n:
        raise FaultError(f"inject failure: {what} instance {instance:g} not in 1-{count} (0: all)")
    value = None
    if scale is not None:
        given = param4 if math.isfinite(param4) and (param4 != 0.0 or param5 == 1.0) else default
        if given is None:
            raise FaultError(f"inject failure: a {what} {kind} needs param4")
        value = None if math.isnan(given) else float(given) * scale
    return [ActuatorFault(what, i, kind, value, t_s) for i in (range(count) if n == 0 else [n - 1])]


def failure_command(mav, fault: ActuatorFault):
    """COMMAND_LONG MAV_CMD_INJECT_FAILURE of one actuator fault, to the physics (the inverse
    of :func:`failure_faults` for a single instance)."""
    unit = MOTOR_UNIT if fault.unit == "motor" else SERVO_UNIT
    ftype, scale = next((t, sc) for (u, t), (k, sc, _) in FAILURES.items() if u == unit and k == fault.kind)
    param4 = 0.0 if fault.value is None or scale is None else fault.value / scale
    if fault.kind == "stuck" and fault.unit == "servo" and fault.value is None:
        param4 = _NAN
    exact = 0.0 if math.isnan(param4) or scale is None else 1.0           # param5: param4 as it is
    return mav.command_long_encode(1, SIM_COMPONENT, mavlink.MAV_CMD_INJECT_FAILURE, 0, float(unit), float(ftype),
                                   float(fault.index + 1), param4, exact, 0.0, 0.0)


def sim_parameter(mav, name: str, value: float):
    """PARAM_SET of one of the physics' parameters (``sim.*`` of ``params/parameters.toml``)."""
    return mav.param_set_encode(1, SIM_COMPONENT, name.encode(), float(value), mavlink.MAV_PARAM_TYPE_REAL32)


def power_off(mav):
    """HEARTBEAT with MAV_STATE_POWEROFF: the physics tells the flight stack the run is over."""
    return mav.heartbeat_encode(mavlink.MAV_TYPE_GENERIC, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                                mavlink.MAV_STATE_POWEROFF)


class HilParser:
    """The HIL link's receiver: the four per-sample messages through the struct codec
    (:class:`~autopilot.mavlink.wire.FrameParser`), every other frame through pymavlink's parser
    (HIL_GPS, BATTERY_STATUS, HEARTBEAT, PARAM_SET, and whatever a stranger sends)."""

    __slots__ = ("frames", "rx")

    def __init__(self):
        self.frames = FrameParser(HIL_LAYOUTS)
        self.rx = parser()

    def parse(self, data: bytes) -> tuple[list, list, int]:
        """``(known, other, bad)``: ``known`` as :meth:`FrameParser.parse` gives them ``(layout,
        system, component, payload)``, ``other`` pymavlink messages, ``bad`` rejected frames."""
        known, raw, bad = self.frames.parse(data)
        other = []
        for frame in raw:
            msgs, b = parse_datagram(self.rx, frame)
            other.extend(msgs)
            bad += b
        return known, other, bad
