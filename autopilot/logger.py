"""The flight log: the flight core's state as PX4's logger writes it, a ULog (``params.ulog``)
with PX4's topic and field names and units, written as the vehicle flies.

:class:`FlightLogger` is called by the SITL's process shell after every sample
(:meth:`FlightLogger.update`); it reads the core (the estimate, the setpoint, the outputs, the
commander, the navigation, the battery, the parameters) and the sample's IMU reading, and logs
each topic on its own schedule in simulation time (:data:`RATES_HZ`):

=========================================  ======  =============================================
topic                                      rate    from
=========================================  ======  =============================================
``vehicle_attitude``                       50 Hz   the estimate's quaternion (w, x, y, z), FRD -> NED
``vehicle_angular_velocity``               50 Hz   the estimate's body rates, rad/s FRD
``vehicle_local_position``                 50 Hz   the estimate, m and m/s NED about the origin
``sensor_combined``                        50 Hz   the IMU sample: gyro rad/s, accelerometer m/s^2 FRD
``vehicle_attitude_setpoint``              50 Hz   the setpoint's attitude ``q_d``, its thrust (N, body)
``vehicle_rates_setpoint``                 50 Hz   the setpoint's body rates, rad/s
``vehicle_local_position_setpoint``        50 Hz   the setpoint: position, velocity, acceleration, yaw
``trajectory_setpoint``                    50 Hz   the same, as PX4's trajectory_setpoint
``actuator_motors``                        50 Hz   throttle / 100 per motor (0..1; NaN disarmed)
``actuator_servos``                        50 Hz   each tilt servo's command on [-1, 1] of its range
``tiltsitl_actuators``                     50 Hz   this project's, sized to the airframe: throttle %,
                                                   rotor speeds rad/s, tilt commands and wanted tilts
                                                   rad, the wrench asked for and the one allocated
                                                   (body FRD, N and N m)
``vehicle_local_position_groundtruth``     50 Hz   the physics' truth (HIL_STATE_QUATERNION; its
``vehicle_attitude_groundtruth``                   1e-7 deg, mm and cm/s), when it comes
``vehicle_angular_velocity_groundtruth``
``vehicle_global_position``                10 Hz   the estimate in lat/lon deg, alt m AMSL (GNSS only)
``vehicle_status``                         2 Hz    arming and navigation state (PX4 numbers), and at
                                                   once on each change
``battery_status``                         5 Hz    the physics' battery
``vehicle_gps_position``                   fix     each GNSS fix as it arrives
``home_position``                          change  home, local and geodetic
=========================================  ======  =============================================

Parameters are logged at start and at every change (their next check, at 50 Hz); the
STATUSTEXTs the vehicle says are logged texts (:meth:`FlightLogger.text`, which the ground
station link calls for each). PX4's arrays that an airframe does not fill (motors past its
own) are NaN. Truth topics exist only when the physics sends HIL_STATE_QUATERNION: the process shell
decodes it only on the samples :meth:`FlightLogger.wants_truth` names.
"""

from __future__ import annotations

import hashlib
import math
from importlib import metadata

import numpy as np

from autopilot.mavlink.px4 import NAV_STATE_OF, mav_severity
from autopilot.rotation import rot_to_euler, rot_to_quat
from params.ulog import Topic, UlogWriter, parameter_value
from params.errors import BadInput

N_MOTORS, N_SERVOS = 12, 8         #: PX4's actuator_motors / actuator_servos sizes

_F, _B, _U8, _U16, _U64, _D = "float", "bool", "uint8_t", "uint16_t", "uint64_t", "double"

_LOCAL_POSITION = ((_U64, "timestamp_sample"), (_B, "xy_valid"), (_B, "z_valid"), (_B, "v_xy_valid"),
                   (_B, "v_z_valid"), (_F, "x"), (_F, "y"), (_F, "z"), (_F, "vx"), (_F, "vy"), (_F, "vz"),
                   (_F, "z_deriv"), (_F, "ax"), (_F, "ay"), (_F, "az"), (_F, "heading"), (_B, "xy_global"),
                   (_B, "z_global"), (_U64, "ref_timestamp"), (_D, "ref_lat"), (_D, "ref_lon"), (_F, "ref_alt"),
                   (_F, "eph"), (_F, "epv"), (_F, "evh"), (_F, "evv"))
_ATTITUDE = ((_U64, "timestamp_sample"), (_F, "q", 4), (_F, "delta_q_reset", 4), (_U8, "quat_reset_counter"))
_ANGULAR_VELOCITY = ((_U64, "timestamp_sample"), (_F, "xyz", 3), (_F, "xyz_derivative", 3))

LOCAL_POSITION = Topic("vehicle_local_position", _LOCAL_POSITION)
ATTITUDE = Topic("vehicle_attitude", _ATTITUDE)
ANGULAR_VELOCITY = Topic("vehicle_angular_velocity", _ANGULAR_VELOCITY)
LOCAL_POSITION_TRUTH = Topic("vehicle_local_position_groundtruth", _LOCAL_POSITION)
ATTITUDE_TRUTH = Topic("vehicle_attitude_groundtruth", _ATTITUDE)
ANGULAR_VELOCITY_TRUTH = Topic("vehicle_angular_velocity_groundtruth", _ANGULAR_VELOCITY)
SENSOR_COMBINED = Topic("sensor_combined", (
    (_F, "gyro_rad", 3), ("uint32_t", "gyro_integral_dt"), ("int32_t", "accelerometer_timestamp_relative"),
    (_F, "accelerometer_m_s2", 3), ("uint32_t", "accelerometer_integral_dt"), (_U8, "accelerometer_clipping"),
    (_U8, "gyro_clipping"), (_U8, "accel_calibration_count"), (_U8, "gyro_calibration_count")))
ATTITUDE_SETPOINT = Topic("vehicle_attitude_setpoint", (
    (_F, "yaw_sp_move_rate"), (_F, "q_d", 4), (_F, "thrust_body", 3), (_B, "reset_integral"),
    (_B, "fw_control_yaw_wheel")))
RATES_SETPOINT = Topic("vehicle_rates_setpoint", (
    (_F, "roll"), (_F, "pitch"), (_F, "yaw"), (_F, "thrust_body", 3), (_B, "reset_integral")))
POSITION_SETPOINT = Topic("vehicle_local_position_setpoint", (
    (_F, "x"), (_F, "y"), (_F, "z"), (_F, "vx"), (_F, "vy"), (_F, "vz"), (_F, "acceleration", 3),
    (_F, "thrust", 3), (_F, "yaw"), (_F, "yawspeed")))
TRAJECTORY_SETPOINT = Topic("trajectory_setpoint", (
    (_F, "position", 3), (_F, "velocity", 3), (_F, "acceleration", 3), (_F, "jerk", 3), (_F, "yaw"),
    (_F, "yawspeed")))
ACTUATOR_MOTORS = Topic("actuator_motors", ((_U64, "timestamp_sample"), (_U16, "reversible_flags"),
                                            (_F, "control", N_MOTORS)))
ACTUATOR_SERVOS = Topic("actuator_servos", ((_U64, "timestamp_sample"), (_F, "control", N_SERVOS)))
OWN_ACTUATORS_NAME = "tiltsitl_actuators"


def own_actuators(n_rotors: int, n_tilts: int) -> Topic:
    """This project's actuator topic, sized to the airframe (a tilt-free airframe has no tilt arrays)."""
    tilts = ((_F, "tilt_cmd_rad", n_tilts), (_F, "tilt_rad", n_tilts)) if n_tilts else ()
    return Topic(OWN_ACTUATORS_NAME, ((_F, "throttle_pct", n_rotors), (_F, "rotor_speed_rad_s", n_rotors), *tilts,
                                      (_F, "wrench_requested", 6), (_F, "wrench", 6), (_B, "armed")))
GLOBAL_POSITION = Topic("vehicle_global_position", (
    (_U64, "timestamp_sample"), (_D, "lat"), (_D, "lon"), (_F, "alt"), (_F, "alt_ellipsoid"), (_F, "eph"),
    (_F, "epv"), (_B, "lat_lon_valid"), (_B, "alt_valid")))
VEHICLE_STATUS = Topic("vehicle_status", (
    (_U64, "armed_time"), (_U64, "takeoff_time"), (_U8, "arming_state"), (_U8, "nav_state"),
    (_U64, "nav_state_timestamp"), (_U8, "vehicle_type"), (_B, "failsafe"), (_U8, "system_type"),
    (_U8, "system_id"), (_U8, "component_id"), (_B, "is_vtol"), (_B, "gcs_connection_lost")))
BATTERY_STATUS = Topic("battery_status", (
    (_B, "connected"), (_F, "voltage_v"), (_F, "current_a"), (_F, "current_average_a"), (_F, "discharged_mah"),
    (_F, "remaining"), (_F, "scale"), (_F, "time_remaining_s"), (_F, "temperature"), (_U8, "cell_count"),
    (_U8, "source"), (_U8, "priority"), (_U16, "capacity"), (_U8, "id"), (_U8, "warning")))
GPS_POSITION = Topic("vehicle_gps_position", (
    (_U64, "timestamp_sample"), ("uint32_t", "device_id"), (_D, "latitude_deg"), (_D, "longitude_deg"),
    (_D, "altitude_msl_m"), (_D, "altitude_ellipsoid_m"), (_F, "s_variance_m_s"), (_F, "c_variance_rad"),
    (_U8, "fix_type"), (_F, "eph"), (_F, "epv"), (_F, "hdop"), (_F, "vdop"), (_F, "vel_m_s"), (_F, "vel_n_m_s"),
    (_F, "vel_e_m_s"), (_F, "vel_d_m_s"), (_F, "cog_rad"), (_B, "vel_ned_valid"), (_U8, "satellites_used")))
HOME_POSITION = Topic("home_position", (
    (_D, "lat"), (_D, "lon"), (_F, "alt"), (_F, "x"), (_F, "y"), (_F, "z"), (_F, "yaw"), (_B, "valid_alt"),
    (_B, "valid_hpos"), (_B, "valid_lpos"), (_B, "manual_home"), ("uint32_t", "update_count")))

TOPICS = (ATTITUDE, ANGULAR_VELOCITY, LOCAL_POSITION, SENSOR_COMBINED, ATTITUDE_SETPOINT, RATES_SETPOINT,
          POSITION_SETPOINT, TRAJECTORY_SETPOINT, ACTUATOR_MOTORS, ACTUATOR_SERVOS,
          LOCAL_POSITION_TRUTH, ATTITUDE_TRUTH, ANGULAR_VELOCITY_TRUTH, GLOBAL_POSITION, VEHICLE_STATUS,
          BATTERY_STATUS, GPS_POSITION, HOME_POSITION)    #: and :func:`own_actuators` of the airframe

#: the schedules, Hz of simulation time (the module docstring's table)
RATES_HZ = {"fast": 50.0, "global": 10.0, "status": 2.0, "battery": 5.0}
SYNC_INTERVAL_US = 1_000_000           #: a sync marker (and the buffer to the file) every simulated second

_ARMING_DISARMED, _ARMING_ARMED = 1, 2        #: PX4 vehicle_status.arming_state
_ROTARY_WING = 2                               #: vehicle_status.vehicle_type
_MAV_TYPE_QUADROTOR = 2
_NAN4 = (math.nan,) * 4


def _padded(values, n: int) -> list[float]:
    """``values`` as floats, NaN past their own up to ``n``."""
    out = [float(v) for v in values][:n]
    return out + [math.nan] * (n - len(out))


def software_version() -> str:
    """The installed tiltsitl's version (``ver_sw``), or ``unknown`` run from a source tree."""
    try:
        return metadata.version("tiltsitl")
    except metadata.PackageNotFoundError:
        return "unknown"


def release_number(version: str) -> int:
    """PX4's ``ver_sw_release`` (major << 24 | minor << 16 | patch << 8 | 255 for a release) of
    ``X.Y.Z``; 0 when the version is not three numbers."""
    parts = version.split(".")
    if len(parts) != 3 or not all(p.isdigit() for p in parts):
        return 0
    major, minor, patch = (int(p) & 0xFF for p in parts)
    return (major << 24) | (minor << 16) | (patch << 8) | 0xFF


def flight_info(airframe: str, law: str, sysid: int) -> dict:
    """The ULog information keys a reader looks for (Flight Review, pyulog's ``ulog_info``):
    ``sys_name``, ``ver_hw``, ``ver_sw``, ``ver_sw_release``, ``sys_uuid`` (a stable id of the
    airframe and system id, as PX4's board id is of its board), ``time_ref_utc`` (0: the
    simulation's times are UTC offsets of nothing), and this project's airframe and law."""
    version = software_version()
    uuid = hashlib.sha256(f"tiltsitl/{airframe}/{sysid}".encode()).hexdigest()[:24]
    return {"sys_name": "tiltsitl", "ver_hw": "TILTSITL_SITL", "ver_sw": version,
            "ver_sw_release": release_number(version), "sys_os_name": "python", "sys_uuid": uuid,
            "sys_mcu": "simulation", "time_ref_utc": 0, "sys_airframe": airframe, "sys_controller": law}


class FlightLogger:
    """One flight's ULog (see the module docstring): ``core`` an ``autopilot.core.FlightCore``."""

    def __init__(self, path: str, core, sysid: int = 1, amap=None):
        self.core = core
        self.sysid = sysid
        self.amap = amap                               #: the HIL actuator map (the servos' ranges)
        ps = core.params
        self._spec_type = {s.name: s.type for s in ps.specs}
        self._params = dict(ps.values)
        params = {n: parameter_value(self._spec_type[n], v) for n, v in self._params.items()}
        af = core.af
        if af.n_rotors > N_MOTORS or af.n_tilts > N_SERVOS:
            raise BadInput(f"the flight log holds {N_MOTORS} motors and {N_SERVOS} servos (PX4's actuator_motors "
                           f"and actuator_servos); {af.name} has {af.n_rotors} and {af.n_tilts}")
        self._own = own_actuators(af.n_rotors, af.n_tilts)
        self.writer = UlogWriter(path, (*TOPICS, self._own), flight_info(af.name, core.law.name, sysid), params)
        period = {k: int(round(1e6 / hz)) for k, hz in RATES_HZ.items()}
        self._period = period
        self._next = dict.fromkeys(period, 0)
        self._next_sync = SYNC_INTERVAL_US
        self._status = None                            #: (arming state, nav state) last logged
        self._nav_since = 0
        self._armed_since = 0
        self._takeoff_at = 0
        self._home = None
        self._home_src = None
        self._home_updates = 0
        self._fixes = 0

    @property
    def path(self) -> str:
        return self.writer.path

    def wants_truth(self, t_us: int) -> bool:
        """Whether the sample at ``t_us`` is one the truth topics are logged on."""
        return t_us >= self._next["fast"]

    def text(self, severity, text: str, t_us: int | None = None) -> None:
        """A STATUSTEXT the vehicle said (``severity`` an ``autopilot.modes.Severity``)."""
        if not self.writer.closed:
            self.writer.text(mav_severity(severity), self.core.t_us if t_us is None else t_us, text)

    def update(self, t_us: int, accel=None, gyro=None) -> None:
        """Log what is due at ``t_us`` (after the core's step of that sample; ``accel`` and
        ``gyro`` its IMU reading, m/s^2 and rad/s body FRD, or None)."""
        if self.writer.closed:
            return
        nxt = self._next
        if t_us >= nxt["fast"]:
            nxt["fast"] = self._advance(nxt["fast"], "fast", t_us)
            self._fast(t_us, accel, gyro)
            if self.core.params.values != self._params:
                self._parameter_changes()
        if t_us >= nxt["global"]:
            nxt["global"] = self._advance(nxt["global"], "global", t_us)
            self._global_position(t_us)
        if t_us >= nxt["battery"]:
            nxt["battery"] = self._advance(nxt["battery"], "battery", t_us)
            self._battery(t_us)
        self._status_topic(t_us, t_us >= nxt["status"])
        self._events(t_us)
        if t_us >= self._next_sync:
            self._next_sync = t_us + SYNC_INTERVAL_US
            self.writer.sync()

    def _advance(self, due: int, group: str, t_us: int) -> int:
        """The next due time of a schedule: phase-locked, restarted after a gap."""
        period = self._period[group]
        return due + period if t_us - due < period else t_us + period

    # -- the topics ------------------------------------------------------------------------------
    def _fast(self, t_us: int, accel, gyro) -> None:
        core, w = self.core, self.writer
        s = core.state
        if s is not None:
            self._state_topics(t_us, s, ATTITUDE, ANGULAR_VELOCITY, LOCAL_POSITION, True)
        tr = core.truth
        if tr is not None:
            self._state_topics(t_us, tr, ATTITUDE_TRUTH, ANGULAR_VELOCITY_TRUTH, LOCAL_POSITION_TRUTH, False)
        if accel is not None:
            w.data(SENSOR_COMBINED, t_us, *gyro.tolist(), 0, 0, *accel.tolist(), 0, 0, 0, 0, 0)
        sp = core.last_setpoint
        a = core.last_allocation
        if sp is not None:
            self._setpoint_topics(t_us, sp, a)
        self._actuator_topics(t_us, a)

    def _state_topics(self, t_us: int, s, att_topic, rate_topic, pos_topic, estimate: bool) -> None:
        w = self.writer
        q = s.quaternion.tolist()
        w.data(att_topic, t_us, t_us, *q, *_NAN4, 0)
        w.data(rate_topic, t_us, t_us, *s.angular_velocity.tolist(), math.nan, math.nan, math.nan)
        p, v = s.position.tolist(), s.velocity.tolist()
        acc = s.acceleration.tolist() if s.acceleration is not None else [math.nan] * 3
        yaw = math.atan2(2.0 * (q[0] * q[3] + q[1] * q[2]), 1.0 - 2.0 * (q[2] * q[2] + q[3] * q[3]))
        nav = self.core.nav
        origin = nav.origin if nav.has_gps else None
        ref = (0, math.nan, math.nan, math.nan) if origin is None else (0, origin[0], origin[1], origin[2])
        glob = origin is not None
        w.data(pos_topic, t_us, t_us, True, True, True, True, *p, *v, v[2], *acc, yaw, glob, glob, *ref,
               *((math.nan,) * 4 if estimate else (0.0, 0.0, 0.0, 0.0)))

    def _setpoint_topics(self, t_us: int, sp, a) -> None:
        w = self.writer
        q_d = rot_to_quat(sp.rotation).tolist()
        thrust = [math.nan] * 3 if a is None else a.wrench[:3].tolist()
        yaw = float(rot_to_euler(sp.rotation)[2])
        rates = sp.angular_velocity.tolist()
        w.data(ATTITUDE_SETPOINT, t_us, rates[2], *q_d, *thrust, False, False)
        w.data(RATES_SETPOINT, t_us, *rates, *thrust, False)
        p, v, acc, jerk = sp.position.tolist(), sp.velocity.tolist(), sp.acceleration.tolist(), sp.jerk.tolist()
        w.data(POSITION_SETPOINT, t_us, *p, *v, *acc, *thrust, yaw, rates[2])
        w.data(TRAJECTORY_SETPOINT, t_us, *p, *v, *acc, *jerk, yaw, rates[2])

    def _actuator_topics(self, t_us: int, a) -> None:
        core, w = self.core, self.writer
        out = core.outputs
        thr = out.throttle_pct.tolist()
        motors = [v * 0.01 if out.armed else math.nan for v in thr]
        w.data(ACTUATOR_MOTORS, t_us, t_us, 0, *_padded(motors, N_MOTORS))
        servos = self.amap.normalized_tilt(out.servo_cmd_rad) if self.amap is not None else []
        w.data(ACTUATOR_SERVOS, t_us, t_us, *_padded(servos, N_SERVOS))
        tilt = [math.nan] * core.af.n_tilts if a is None else a.tilt_rad.tolist()
        req = [math.nan] * 6 if a is None else a.requested.tolist()
        got = [math.nan] * 6 if a is None else a.wrench.tolist()
        tilts = (*out.servo_cmd_rad.tolist(), *tilt) if core.af.n_tilts else ()
        w.data(self._own, t_us, *thr, *out.rotor_speed_rad_s.tolist(), *tilts, *req, *got, bool(out.armed))

    def _global_position(self, t_us: int) -> None:
        core = self.core
        nav, s = core.nav, core.state
        if s is None or not nav.has_gps or nav.origin is None:
            return
        lat, lon, alt = nav.to_geodetic(s.position)
        self.writer.data(GLOBAL_POSITION, t_us, t_us, lat * 1e-7, lon * 1e-7, alt * 1e-3, alt * 1e-3,
                         math.nan, math.nan, True, True)

    def _battery(self, t_us: int) -> None:
        bat = self.core.battery
        if bat is None:
            return
        self.writer.data(BATTERY_STATUS, t_us, True, bat.voltage_v, bat.current_a, bat.current_a,
                         bat.consumed_mah, bat.remaining, 1.0, math.nan, math.nan, 0, 0, 0, 0, 0,
                         self.core.commander.battery_level)

    def _status_topic(self, t_us: int, due: bool) -> None:
        com = self.core.commander
        status = (_ARMING_ARMED if com.armed else _ARMING_DISARMED, NAV_STATE_OF[com.mode.value])
        if status == self._status and not due:
            return
        if status != self._status:
            if self._status is None or status[1] != self._status[1]:
                self._nav_since = t_us
            if status[0] == _ARMING_ARMED and (self._status is None or self._status[0] != _ARMING_ARMED):
                self._armed_since = self._takeoff_at = t_us
        if due:
            self._next["status"] = self._advance(self._next["status"], "status", t_us)
        self._status = status
        self.writer.data(VEHICLE_STATUS, t_us, self._armed_since, self._takeoff_at, status[0], status[1],
                         self._nav_since, _ROTARY_WING, com.mode.value == "failsafe", _MAV_TYPE_QUADROTOR,
                         self.sysid, 1, False, False)

    def _events(self, t_us: int) -> None:
        """The topics logged when they change: home, a GNSS fix."""
        core = self.core
        home = core.commander.home
        if home is not None and home is not self._home_src and (
                self._home is None or not np.array_equal(home, self._home)):
            self._home_src = home                     # the commander sets a new array when home moves
            self._home = np.array(home)
            self._home_updates += 1
            nav = core.nav
            geo = nav.to_geodetic(home) if nav.has_gps and nav.origin is not None else None
            lat, lon, alt = (math.nan,) * 3 if geo is None else (geo[0] * 1e-7, geo[1] * 1e-7, geo[2] * 1e-3)
            h = self._home.tolist()
            self.writer.data(HOME_POSITION, t_us, lat, lon, alt, *h, 0.0, geo is not None, geo is not None, True,
                             False, self._home_updates)
        nav = core.nav
        if nav.fixes != self._fixes and nav.last_fix is not None:
            self._fixes = nav.fixes
            self._gps(t_us, nav.last_fix)

    def _gps(self, t_us: int, fx) -> None:
        vn, ve, vd = (float(v) for v in fx.velocity)
        self.writer.data(GPS_POSITION, t_us, fx.time_usec, 0, fx.lat_e7 * 1e-7, fx.lon_e7 * 1e-7, fx.alt_mm * 1e-3,
                         fx.alt_mm * 1e-3, math.nan, math.nan, fx.fix_type, fx.eph_m, fx.epv_m, math.nan, math.nan,
                         math.sqrt(vn * vn + ve * ve), vn, ve, vd, math.atan2(ve, vn), True, fx.satellites)

    def _parameter_changes(self) -> None:
        values = self.core.params.values
        for name, v in values.items():
            if self._params.get(name) != v:
                self.writer.parameter(name, parameter_value(self._spec_type[name], v))
        self._params = dict(values)

    def close(self) -> str:
        """The last samples to the file (idempotent); returns the path."""
        return self.writer.close()
