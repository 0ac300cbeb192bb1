"""The flight stack's ground-station side of MAVLink (PX4 dialect): telemetry, commands, offboard
targets, the PARAM and MISSION protocols.

No sockets here: :class:`GcsLink` is handed parsed messages with their sender's address and
returns datagrams through the ``send(data, addr)`` callable it was built with; time is always
simulation time (the telemetry of a lockstep run is as dense per simulated second as in real
time). The vehicle is system ``sysid`` (1, or N + 1 for PX4's instance N: the packer ``mav``'s
source system), component 1; target system/component 0 (broadcast) is accepted.
It talks to the flight core (``autopilot.core.FlightCore``) only through the narrow surface of
:class:`VehicleCore`, and to the parameter file through a :class:`ParameterStorage` the process
shell gives it (or none: PREFLIGHT_STORAGE is then DENIED).

Telemetry to every GCS endpoint (default intervals of simulation time; SET_MESSAGE_INTERVAL
changes them, REQUEST_MESSAGE sends one now):

- 1 Hz: HEARTBEAT (QUADROTOR, PX4, CUSTOM_MODE_ENABLED | SAFETY_ARMED, PX4 custom mode),
  SYS_STATUS (gyro, accelerometer, magnetometer, barometer, position source, motor outputs and
  the prearm check as present / enabled / healthy bits), EXTENDED_SYS_STATE (landed state, PX4's
  1 Hz; also at once on every change, the 1 Hz schedule kept),
  MISSION_CURRENT (with ``mission_state``), HOME_POSITION (from the first good GNSS fix, before
  arming, as PX4; with motion capture alone once the estimate exists, about the conventional
  origin); the SYS_STATUS GPS bit is present and enabled with a GNSS source, healthy while its
  fixes are good (``autopilot.navigation``);
- 20 Hz: GLOBAL_POSITION_INT (the local estimate about the GNSS origin; with a GNSS source only);
  5 Hz: GPS_RAW_INT (the last fix as received);
- 50 Hz: ATTITUDE, ATTITUDE_QUATERNION, LOCAL_POSITION_NED (the estimate), POSITION_TARGET_LOCAL_NED
  and ATTITUDE_TARGET (the setpoint), SERVO_OUTPUT_RAW (motors 1000 + 10 x throttle %, tilts
  1500 + 500 x the normalised command), ACTUATOR_OUTPUT_STATUS (SI values, not PWM: for R
  rotors and T tilts, actuator[0:R] throttle in %, [R:R+T] tilt commands in rad, [R+T:2R+T]
  the commanded rotor speeds in rad/s; ``active`` = 2R+T; common.xml has no ESC_STATUS);
- on events: STATUSTEXT, COMMAND_ACK, PARAM_VALUE, MISSION_ITEM_REACHED; AUTOPILOT_VERSION on
  request; LOG_ENTRY and LOG_DATA of the log protocol (``autopilot.mavlink.logfiles``: the
  run folders' ULogs the shell's :class:`~autopilot.mavlink.logfiles.LogStore` lists); EVENT
  (the health-and-arming-check report, ``autopilot.mavlink.events``), with CURRENT_EVENT_SEQUENCE
  at 1 Hz and REQUEST_EVENT answered.

Commands (COMMAND_LONG and COMMAND_INT, each answered by COMMAND_ACK, idempotent under
re-sends): COMPONENT_ARM_DISARM (param2 21196 forces), NAV_TAKEOFF (param7: altitude above
home, or AMSL when above the home's AMSL altitude as PX4/QGroundControl/MAVSDK send it; NaN ->
MIS_TAKEOFF_ALT), NAV_LAND, DO_SET_MODE (param1 custom flag, param2 main, param3 sub),
MISSION_START, REQUEST_MESSAGE, SET_MESSAGE_INTERVAL, PREFLIGHT_STORAGE (param1 0 = load, 1 =
save the parameter file, written atomically), RUN_PREARM_CHECKS (the events report at once),
INJECT_FAILURE (behind SYS_FAILURE_EN: motors, servos, GPS off). Anything else: UNSUPPORTED and
a STATUSTEXT. A parameter changed by PARAM_SET is answered and then sent to every ground
station, as PX4 does (MAVSDK's ``failure`` plugin learns SYS_FAILURE_EN from that).

MISSION, FENCE and RALLY lists (``autopilot.mavlink.missions``): uploads, downloads and clears
of the mission, the geofence and the rally points.

Signing (:meth:`GcsLink.require_signing`, ``autopilot.mavlink.signing``): every frame sent is
signed, :meth:`GcsLink.authenticate` passes on only frames signed with the key (RADIO_STATUS may
come unsigned), counts the refused ones by reason (unsigned, bad signature, replay) and says so
in a STATUSTEXT at most every 5 simulated seconds; SETUP_SIGNING (itself signed) sets a new key.
"""

from __future__ import annotations

import math
import struct
from typing import Callable, Protocol

from autopilot.mavlink import hil, px4
from autopilot.mavlink.dialect import mavlink
from autopilot.mavlink.hil import ActuatorMap, accuracy_cm, course_cdeg, encode_battery
from autopilot.mavlink.logfiles import LogServer, LogStore
from autopilot.mavlink.ftp import FtpServer, FtpTree, crc32
from autopilot.mavlink.events import EventServer
from autopilot.mavlink.metadata import GENERAL_PATH, general_uri
from autopilot.mavlink.missions import MissionServer
from autopilot.mavlink.px4 import FORCE_DISARM
from autopilot.mavlink.signing import Verifier, sign_with
from autopilot.modes import TRAITS, Mode, Outcome, Result, Severity
from autopilot.rotation import quat_to_rot, rot_to_euler, rot_to_quat
from params.errors import Unsupported
from params.faults import FaultError, check_faults
from params.parameters import ParameterError

M = mavlink
#: the flight modes a GCS may select with DO_SET_MODE, by PX4 (main, sub): the selectable ones of
#: ``autopilot.modes.TRAITS``, each at the PX4 mode it shows (``px4.PX4_MODE_OF``)
SELECTABLE = {px4.PX4_MODES[px4.PX4_MODE_OF[m.value]]: m for m, t in TRAITS.items() if t.selectable}
#: EXTENDED_SYS_STATE's landed state of a mode's (``autopilot.modes.TRAITS``)
_LANDED = {"on_ground": M.MAV_LANDED_STATE_ON_GROUND, "takeoff": M.MAV_LANDED_STATE_TAKEOFF,
           "landing": M.MAV_LANDED_STATE_LANDING, "in_air": M.MAV_LANDED_STATE_IN_AIR}
DEFAULT_INTERVALS_US = {
    M.MAVLINK_MSG_ID_HEARTBEAT: 1_000_000, M.MAVLINK_MSG_ID_SYS_STATUS: 1_000_000,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1_000_000, M.MAVLINK_MSG_ID_MISSION_CURRENT: 1_000_000,
    M.MAVLINK_MSG_ID_HOME_POSITION: 1_000_000,
    M.MAVLINK_MSG_ID_ATTITUDE: 20_000, M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 20_000,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 20_000, M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: 20_000,
    M.MAVLINK_MSG_ID_ATTITUDE_TARGET: 20_000, M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: 20_000,
    M.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS: 20_000,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 50_000, M.MAVLINK_MSG_ID_GPS_RAW_INT: 200_000,
    M.MAVLINK_MSG_ID_BATTERY_STATUS: 500_000, M.MAVLINK_MSG_ID_CURRENT_EVENT_SEQUENCE: 1_000_000,
}
_SENSORS = (M.MAV_SYS_STATUS_SENSOR_3D_GYRO | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL | M.MAV_SYS_STATUS_SENSOR_3D_MAG
            | M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE | M.MAV_SYS_STATUS_SENSOR_VISION_POSITION
            | M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS | M.MAV_SYS_STATUS_PREARM_CHECK)
_CAPABILITIES = (M.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                 | M.MAV_PROTOCOL_CAPABILITY_MISSION_INT | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                 | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                 | M.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET | M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE)
#: the messages of the estimate, the setpoint and the outputs (``GcsLink._state_message``)
_STATE_MESSAGES = frozenset((M.MAVLINK_MSG_ID_ATTITUDE, M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION,
                             M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
                             M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED, M.MAVLINK_MSG_ID_ATTITUDE_TARGET,
                             M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW, M.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS))
SIGNING_SAY_US = 5_000_000     # simulation µs between two STATUSTEXTs about refused (unsigned ...) frames


class VehicleCore(Protocol):
    """What the GCS link reads and calls on the flight core (``autopilot.core.FlightCore``)."""

    commander: object          #: ``autopilot.modes.Commander``: mode, arming, commands, mission
    state: object              #: the current estimate (``VehicleState``) or None
    last_setpoint: object      #: the setpoint of the last control tick or None
    outputs: object            #: ``autopilot.core.ActuatorOutputs``
    params: object             #: ``autopilot.parameters.Parameters``
    t_us: int                  #: the time of the last sample (-1 before the first)
    af: object                 #: the belief airframe
    nav: object                #: ``autopilot.navigation.GlobalPosition``: GPS health, geodetic origin
    battery: object            #: the last ``autopilot.mavlink.hil.BatteryFrame`` or None
    gps_failed: bool           #: a GPS OFF failure injected: fixes dropped

    def set_parameter(self, name: str, value) -> str: ...


class ParameterStorage(Protocol):
    """The parameter file of PREFLIGHT_STORAGE (the process shell owns the file)."""

    def save(self, values: dict) -> None: ...          #: OSError when it cannot be written

    def load(self) -> dict: ...                        #: ParameterError when it cannot be read


class GcsLink:
    """The ground-station protocol state of one flight core."""

    def __init__(self, fs: VehicleCore, peers: list, send: Callable[[bytes, tuple], None], mav,
                 storage: ParameterStorage | None = None, logs: LogStore | None = None, ftp: FtpTree | None = None):
        self.fs = fs
        self.peers = list(peers)
        self._send = send
        self.mav = mav
        self.sysid = mav.srcSystem                 #: this vehicle's system id (PX4 instance N: N + 1)
        self.storage = storage
        self.amap = ActuatorMap.of(fs.af)
        self.intervals = dict(DEFAULT_INTERVALS_US)
        self._next: dict[int, int] = {}
        #: the mission, fence and rally lists' transfers (``autopilot.mavlink.missions``)
        self.missions = MissionServer(fs, mav, self._to)
        self.rejected = 0
        self.dropped = 0
        self._changed_params: list[str] = []        # set by PARAM_SET, to every ground station next
        self._text_id = 0                    # the id of the last chunked STATUSTEXT (1-65535)
        self._landed_sent = None
        self._status_builders = self._builders()
        self.signing: Verifier | None = None        #: MAVLink 2 signing (:meth:`require_signing`)
        self.on_new_key: Callable[[bytes], None] | None = None
        self._signing_said_us: int | None = None
        self._signing_told = 0
        #: log download (``autopilot.mavlink.logfiles``) from the shell's run folders, or none to list
        self.logs = LogServer(logs, mav, self._to, lambda text: self.fs.commander.say(Severity.INFO, text))
        #: MAVLink FTP over the shell's read-only tree (``autopilot.mavlink.ftp``; None: every request NAKed)
        self.ftp = FtpServer(ftp, mav, self._to) if ftp is not None else None
        #: the events protocol and the health-and-arming-check report (``autopilot.mavlink.events``)
        self.events = EventServer(mav, self.broadcast, self._to)
        #: called with (severity, text) for each text said, before it is sent (the flight log's)
        self.on_text: Callable[[object, str], None] | None = None

    # -- signing -------------------------------------------------------------------------------------
    def require_signing(self, key: bytes, timestamp: int, on_new_key: Callable[[bytes], None] | None = None) -> None:
        """Sign every frame sent with ``key`` from ``timestamp`` (10 µs since 2015) and refuse
        received frames that are not signed with it (``autopilot.mavlink.signing``);
        ``on_new_key`` keeps a key that ``SETUP_SIGNING`` sets."""
        sign_with(self.mav, key, timestamp)
        self.signing = Verifier(key, self.mav)
        self.on_new_key = on_new_key

    def authenticate(self, msgs) -> list:
        """The messages that pass the signing check (all of them without a key); the refused
        ones are counted, and said in a STATUSTEXT at most every :data:`SIGNING_SAY_US` of
        simulated time."""
        v = self.signing
        if v is None:
            return list(msgs)
        good = [m for m in msgs if v.check(m.get_msgbuf(), m.get_msgId(), m.get_srcSystem(),
                                           m.get_srcComponent()) is None]
        if v.refused > self._signing_told:
            t_us = self.fs.t_us
            if self._signing_said_us is None or t_us - self._signing_said_us >= SIGNING_SAY_US:
                c = v.counts
                # within STATUSTEXT's 50 characters up to 9999 of each
                self.fs.commander.say(Severity.WARNING, f"signing refused {c['unsigned']} unsigned, "
                                                        f"{c['bad_signature']} bad, {c['replay']} replay")
                self._signing_said_us = t_us
                self._signing_told = v.refused
        return good

    # -- sending -------------------------------------------------------------------------------------
    def _to(self, msg, addr) -> None:
        self._send(msg.pack(self.mav), addr)

    def broadcast(self, msg) -> None:
        if self.peers:
            b = msg.pack(self.mav)
            for p in self.peers:
                self._send(b, p)

    def statustexts(self) -> None:
        msgs = self.fs.commander.messages
        while msgs:
            severity, text = msgs.pop(0)
            if self.on_text is not None:
                self.on_text(severity, text)
            sev = px4.mav_severity(severity)          # the core's Severity -> MAV_SEVERITY
            if len(text.encode("utf-8", "replace")) > px4.TEXT_FIELD:
                self._text_id = self._text_id % 0xFFFF + 1
            for chunk, text_id, seq in px4.statustext_chunks(text, self._text_id):
                self.broadcast(self.mav.statustext_encode(sev, chunk, text_id, seq))
        events = self.fs.commander.events
        while events:
            kind, seq, current = events.pop(0)
            if kind == "item_reached":              # each item once, in order, then the item now current
                self.broadcast(self.mav.mission_item_reached_encode(seq))
                self.broadcast(self._mission_current(self.fs.t_us, current))

    def heartbeat_msg(self):
        com = self.fs.commander
        armed = com.armed
        base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (M.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
        status = M.MAV_STATE_ACTIVE if armed else M.MAV_STATE_STANDBY
        if com.mode is Mode.FAILSAFE:
            status = M.MAV_STATE_CRITICAL
        return self.mav.heartbeat_encode(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, base,
                                         px4.custom_mode_of(com.mode), status)

    def _landed_state(self) -> int:
        return _LANDED[TRAITS[self.fs.commander.mode].landed_state]

    def _message(self, msg_id: int, t_us: int):
        """The message ``msg_id`` now, or None when there is nothing to say yet."""
        build = self._status_builders.get(msg_id)
        if build is not None:
            return build(t_us)
        s = self.fs.state
        if s is None:
            return None
        return self._state_message(msg_id, t_us, s)

    def _builders(self) -> dict:
        """The builders of the messages that need no estimate, by id."""
        return {M.MAVLINK_MSG_ID_HEARTBEAT: lambda t_us: self.heartbeat_msg(),
                M.MAVLINK_MSG_ID_SYS_STATUS: self._sys_status,
                M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: lambda t_us: self.mav.extended_sys_state_encode(
                    M.MAV_VTOL_STATE_UNDEFINED, self._landed_state()),
                M.MAVLINK_MSG_ID_MISSION_CURRENT: self._mission_current,
                M.MAVLINK_MSG_ID_HOME_POSITION: self._home_position,
                M.MAVLINK_MSG_ID_GPS_RAW_INT: self._gps_raw,
                M.MAVLINK_MSG_ID_BATTERY_STATUS: self._battery_status,
                M.MAVLINK_MSG_ID_AUTOPILOT_VERSION: lambda t_us: self.mav.autopilot_version_encode(
                    _CAPABILITIES | (M.MAV_PROTOCOL_CAPABILITY_FTP if self.ftp is not None else 0), 0x01000000,
                    0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, 1),
                M.MAVLINK_MSG_ID_COMPONENT_METADATA: self._component_metadata,
                M.MAVLINK_MSG_ID_CURRENT_EVENT_SEQUENCE: lambda t_us: self.events.current_sequence(),
                M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN: self._gps_global_origin,
                M.MAVLINK_MSG_ID_FLIGHT_INFORMATION: lambda t_us: self.mav.flight_information_encode(
                    (max(t_us, 0) // 1000) & 0xFFFFFFFF, 0, 0, self.fs.commander.arming_count)}

    def _gps_global_origin(self, t_us: int):
        """GPS_GLOBAL_ORIGIN: the local frame's geodetic origin, once known (``autopilot.navigation``)."""
        origin = self.fs.nav.origin if self.fs.nav.has_gps else None
        if origin is None:
            return None
        return self.mav.gps_global_origin_encode(int(round(origin[0] * 1e7)), int(round(origin[1] * 1e7)),
                                                 int(round(origin[2] * 1e3)), max(t_us, 0))

    def _component_metadata(self, t_us: int):
        """COMPONENT_METADATA: the general metadata file on the FTP tree (``autopilot.mavlink.metadata``)."""
        tree = self.ftp.tree if self.ftp is not None else None
        size = None if tree is None else tree.size(GENERAL_PATH)
        if size is None:
            return None
        return self.mav.component_metadata_encode((max(t_us, 0) // 1000) & 0xFFFFFFFF,
                                                  crc32(tree.read(GENERAL_PATH, 0, size)), general_uri().encode())

    def _sys_status(self, t_us: int):
        nav = self.fs.nav
        present = _SENSORS
        if nav.source == "gps":
            present &= ~M.MAV_SYS_STATUS_SENSOR_VISION_POSITION
        if nav.has_gps:
            present |= M.MAV_SYS_STATUS_SENSOR_GPS
        bat = self.fs.battery
        if bat is not None:
            present |= M.MAV_SYS_STATUS_SENSOR_BATTERY
        healthy = present if self.fs.state is not None else present & ~(M.MAV_SYS_STATUS_PREARM_CHECK
                                                                        | M.MAV_SYS_STATUS_SENSOR_VISION_POSITION)
        if not nav.healthy(t_us * 1e-6):
            healthy &= ~M.MAV_SYS_STATUS_SENSOR_GPS
        if bat is None:
            return self.mav.sys_status_encode(present, present, healthy, 0, 0, -1, -1, 0, 0, 0, 0, 0, 0)
        if self.fs.commander.battery_level >= 2:
            healthy &= ~M.MAV_SYS_STATUS_SENSOR_BATTERY
        return self.mav.sys_status_encode(present, present, healthy, 0, int(round(bat.voltage_v * 1000.0)),
                                          int(round(bat.current_a * 100.0)), int(round(bat.remaining * 100.0)),
                                          0, 0, 0, 0, 0, 0)

    def _mission_current(self, t_us: int, seq: int | None = None):
        """MISSION_CURRENT of the current item (``seq``: of that one, an item passed this step)."""
        com = self.fs.commander
        return self.mav.mission_current_encode(com.mission_seq if seq is None else seq, len(com.mission),
                                               com.mission_state, int(com.mode is Mode.MISSION))

    def _home_position(self, t_us: int):
        home = self.fs.commander.home
        nav = self.fs.nav
        if home is None or nav.origin is None:
            return None                        # PX4: a home once the (global) position is good
        lat, lon, alt = nav.to_geodetic(home)
        return self.mav.home_position_encode(lat, lon, alt, home[0], home[1], home[2], [1.0, 0.0, 0.0, 0.0],
                                             0.0, 0.0, 0.0, t_us)

    def _gps_raw(self, t_us: int):
        fx = self.fs.nav.last_fix
        if fx is None:
            return None
        vn, ve = float(fx.velocity[0]), float(fx.velocity[1])
        return self.mav.gps_raw_int_encode(fx.time_usec, fx.fix_type, fx.lat_e7, fx.lon_e7, fx.alt_mm,
                                           accuracy_cm(fx.eph_m), accuracy_cm(fx.epv_m),
                                           accuracy_cm(math.hypot(vn, ve)), course_cdeg(vn, ve), fx.satellites)

    def _battery_status(self, t_us: int):
        """BATTERY_STATUS of the battery the physics reports (``autopilot.mavlink.hil.BatteryFrame``):
        one pack, its voltage as cell 1 (the others UINT16_MAX), current cA, consumed mAh, energy hJ,
        remaining %, charge state from the low-battery levels."""
        bat = self.fs.battery
        if bat is None:
            return None
        state = (M.MAV_BATTERY_CHARGE_STATE_OK, M.MAV_BATTERY_CHARGE_STATE_LOW, M.MAV_BATTERY_CHARGE_STATE_CRITICAL,
                 M.MAV_BATTERY_CHARGE_STATE_EMERGENCY)[self.fs.commander.battery_level]
        return encode_battery(self.mav, bat.voltage_v, bat.current_a, bat.consumed_mah, bat.energy_wh, bat.remaining,
                              state)

    def _state_message(self, msg_id: int, t_us: int, s):
        """The messages of the estimate, the setpoint and the outputs (``s``: the estimate)."""
        fs = self.fs
        ms = (max(t_us, 0) // 1000) & 0xFFFFFFFF          # time_boot_ms is uint32 (49 days)
        if msg_id == M.MAVLINK_MSG_ID_ATTITUDE:
            eul = rot_to_euler(quat_to_rot(s.quaternion))
            w = s.angular_velocity
            return self.mav.attitude_encode(ms, eul[0], eul[1], eul[2], w[0], w[1], w[2])
        if msg_id == M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION:
            q, w = s.quaternion, s.angular_velocity
            return self.mav.attitude_quaternion_encode(ms, q[0], q[1], q[2], q[3], w[0], w[1], w[2])
        if msg_id == M.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
            p, v = s.position, s.velocity
            return self.mav.local_position_ned_encode(ms, p[0], p[1], p[2], v[0], v[1], v[2])
        if msg_id == M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
            return self._global_position(ms, s)
        sp = fs.last_setpoint
        if msg_id == M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED:
            if sp is None:
                return None
            p, v, a = sp.position, sp.velocity, sp.acceleration
            yaw = float(rot_to_euler(sp.rotation)[2])
            return self.mav.position_target_local_ned_encode(ms, M.MAV_FRAME_LOCAL_NED, px4.TRACKED,
                                                             p[0], p[1], p[2], v[0], v[1], v[2], a[0], a[1], a[2],
                                                             yaw, 0.0)
        if msg_id == M.MAVLINK_MSG_ID_ATTITUDE_TARGET:
            if sp is None:
                return None
            w = sp.angular_velocity
            return self.mav.attitude_target_encode(ms, px4.ATTITUDE_AND_RATES, list(rot_to_quat(sp.rotation)),
                                                   w[0], w[1], w[2], 0.0)
        return self._output_message(msg_id, t_us)

    def _global_position(self, ms: int, s):
        nav = self.fs.nav
        if not nav.has_gps or nav.origin is None:
            return None
        p, v = s.position, s.velocity
        lat, lon, alt = nav.to_geodetic(p)
        home = self.fs.commander.home
        home_d = 0.0 if home is None else float(home[2])
        yaw = float(rot_to_euler(quat_to_rot(s.quaternion))[2])
        relative_mm = int(round((home_d - float(p[2])) * 1000.0))
        return self.mav.global_position_int_encode(ms, lat, lon, alt, relative_mm, *(_cm_s(c) for c in v),
                                                   int(round(math.degrees(yaw) * 100.0)) % 36000)

    def _output_message(self, msg_id: int, t_us: int):
        out = self.fs.outputs
        thr, tilt, armed = out.throttle_pct, out.servo_cmd_rad, out.armed
        n_r, n_t = len(thr), len(tilt)
        if msg_id == M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW:
            pwm = [0] * 16
            for i in range(min(n_r, 8)):
                pwm[i] = int(round(1000 + 10 * float(thr[i]))) if armed else 900
            norm = self.amap.normalized_tilt(tilt)
            for j in range(min(n_t, 8 - min(n_r, 8))):
                pwm[n_r + j] = int(round(1500 + 500 * norm[j]))
            return self.mav.servo_output_raw_encode(t_us & 0xFFFFFFFF, 0, *pwm)   # uint32 us: wraps at 71 min
        if msg_id == M.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS:
            vals = [0.0] * 32
            vals[:n_r] = [float(v) for v in thr]
            vals[n_r:n_r + n_t] = [float(v) for v in tilt]
            vals[n_r + n_t:2 * n_r + n_t] = [float(v) for v in out.rotor_speed_rad_s]
            return self.mav.actuator_output_status_encode(t_us, 2 * n_r + n_t, vals)
        return None

    def telemetry(self, t_us: int) -> None:
        """Send what is due at simulation time ``t_us``."""
        if not self.peers:
            if self.on_text is not None:
                self.statustexts()              # to the flight log
            return
        landed = self._landed_state()
        if landed != self._landed_sent:
            # EXTENDED_SYS_STATE also at once on every change, beside its stream: the stream keeps
            # its schedule (1 Hz since boot, as PX4's on a normal link), in step with HEARTBEAT
            self._landed_sent = landed
            ess = M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE
            if self.intervals[ess] > 0 and self._next.get(ess, 0) > t_us:     # (else the stream sends it now)
                self.broadcast(self._message(ess, t_us))
        for msg_id, interval in self.intervals.items():
            due = self._next.get(msg_id, 0)
            if interval <= 0 or t_us < due:
                continue
            # phase-locked to the schedule (an interval that is not a whole number of samples
            # keeps its mean rate), restarted after a gap
            self._next[msg_id] = due + interval if t_us - due < interval else t_us + interval
            msg = self._message(msg_id, t_us)
            if msg is not None:
                self.broadcast(msg)
        self.statustexts()
        while self._changed_params:
            # a changed parameter to every ground station, as PX4 sends it (its setter too, after
            # the answer: MAVSDK's failure plugin learns SYS_FAILURE_EN only so)
            self.broadcast(self._param_value(self._changed_params.pop(0)))
        self.events.update(t_us, self.fs)
        self.missions.retry(t_us * 1e-6)
        self.logs.pump()
        if self.ftp is not None:
            self.ftp.pump()

    # -- receiving -----------------------------------------------------------------------------------
    def handle(self, msgs, addr) -> None:
        fs = self.fs
        t = max(fs.t_us, 0) * 1e-6
        for m in msgs:
            kind = m.get_type()
            if kind == "HEARTBEAT":
                fs.commander.gcs_heartbeat(t)          # the link-loss failsafe's watchdog
                continue
            ts = getattr(m, "target_system", 0)
            tc = getattr(m, "target_component", 0)
            if ts not in (0, self.sysid) or tc not in (0, 1):
                self.dropped += 1
                continue
            handler = getattr(self, "_on_" + kind.lower(), None)
            if handler is None:
                self.dropped += 1
                continue
            handler(t, m, addr)
        self.statustexts()

    def _reject(self, outcome: Outcome, text: str) -> Result:
        self.fs.commander.say(Severity.WARNING, text)
        self.rejected += 1
        return Result(outcome, text)

    # commands
    def _on_command_long(self, t, m, addr):
        if m.command == M.MAV_CMD_DO_REPOSITION:                 # latitude, longitude in degrees
            self._ack(m, self._reposition(t, m.param4, m.param5, m.param6, m.param7), addr)
            return
        self._ack(m, self._command(t, m.command, (m.param1, m.param2, m.param3, m.param4, m.param5, m.param6,
                                                  m.param7), addr), addr)

    def _on_command_int(self, t, m, addr):
        if m.command == M.MAV_CMD_DO_REPOSITION:                 # latitude, longitude in 1e-7 degrees
            if m.frame not in (M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT):
                self._ack(m, self._reject(Outcome.UNSUPPORTED, f"reposition: frame {m.frame} (AMSL only)"), addr)
                return
            self._ack(m, self._reposition(t, m.param4, m.x * 1e-7, m.y * 1e-7, m.z), addr)
            return
        self._ack(m, self._command(t, m.command, (m.param1, m.param2, m.param3, m.param4, float(m.x), float(m.y),
                                                  m.z), addr), addr)

    def _reposition(self, t: float, yaw_deg: float, lat: float, lon: float, alt_amsl: float) -> Result:
        """MAV_CMD_DO_REPOSITION (MAVSDK's ``goto_location``): to latitude / longitude (deg) and an
        AMSL altitude, each NaN keeping the vehicle's own, heading ``yaw_deg`` (NaN keeps it)."""
        nav, s = self.fs.nav, self.fs.state
        if nav.origin is None or s is None:
            return self._reject(Outcome.TEMPORARILY_REJECTED, "reposition: no global position yet")
        n, e, d = (float(v) for v in s.position)
        if math.isfinite(lat) and math.isfinite(lon):
            n, e = (float(v) for v in nav.to_local(int(round(lat * 1e7)), int(round(lon * 1e7)), 0)[:2])
        if math.isfinite(alt_amsl):
            d = nav.origin[2] - float(alt_amsl)
        yaw = math.radians(yaw_deg) if math.isfinite(yaw_deg) else None
        return self.fs.commander.reposition(t, (n, e, d), yaw)

    def _ack(self, m, res: Result, addr) -> None:
        self._to(self.mav.command_ack_encode(m.command, px4.mav_result(res.outcome), 0, 0, m.get_srcSystem(),
                                             m.get_srcComponent()), addr)

    def _command(self, t: float, cmd: int, p: tuple, addr) -> Result:
        com = self.fs.commander
        if cmd == M.MAV_CMD_COMPONENT_ARM_DISARM:
            if p[0] == 1.0:
                return com.arm(t, self.fs.state)
            if p[0] == 0.0:
                return com.disarm(t, force=p[1] == FORCE_DISARM)
            return self._reject(Outcome.DENIED, f"arm/disarm: param1 must be 0 or 1, got {p[0]:g}")
        if cmd == M.MAV_CMD_NAV_TAKEOFF:
            alt = p[6]
            origin = self.fs.nav.origin
            if math.isfinite(alt) and com.home is not None and origin is not None:
                home_amsl = origin[2] - float(com.home[2])
                if alt > home_amsl:                     # PX4 semantics: AMSL
                    alt -= home_amsl
            return com.takeoff(t, alt)
        if cmd == M.MAV_CMD_NAV_LAND:
            return com.land(t)
        if cmd == M.MAV_CMD_DO_SET_MODE:
            if not (all(math.isfinite(v) for v in p[:3]) and int(p[0]) & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED):
                return self._reject(Outcome.DENIED, "set mode: custom mode flag required (PX4 modes)")
            key = (int(p[1]), int(p[2]) if int(p[1]) == 4 else 0)
            if key not in SELECTABLE:
                return self._reject(Outcome.UNSUPPORTED, f"set mode: PX4 mode {key[0]}/{key[1]} not supported")
            mode = SELECTABLE[key]
            if mode is Mode.TRAJECTORY and com.mission:
                mode = Mode.MISSION                     # AUTO.MISSION flies the uploaded mission first
            return com.set_mode(t, mode)
        if cmd == M.MAV_CMD_MISSION_START:
            return com.set_mode(t, Mode.MISSION)
        if cmd == M.MAV_CMD_REQUEST_MESSAGE:
            if not math.isfinite(p[0]):
                return self._reject(Outcome.DENIED, "request message: bad message id")
            # answered as PX4 answers: a message it has, now; one it has but not yet (HOME_POSITION
            # before home, GPS_GLOBAL_ORIGIN before a fix) TEMPORARILY_REJECTED; one it never sends
            # (a camera's, a gimbal's) UNSUPPORTED; with no STATUSTEXT (clients ask again and again)
            msg_id = int(p[0])
            msg = self._message(msg_id, self.fs.t_us)
            if msg is None:
                known = msg_id in self._status_builders or msg_id in _STATE_MESSAGES
                self.rejected += 1
                return Result(Outcome.TEMPORARILY_REJECTED if known else Outcome.UNSUPPORTED,
                              f"request message: {msg_id} " + ("not yet available" if known else "not sent"))
            self._to(msg, addr)
            return Result(Outcome.ACCEPTED)
        if cmd == M.MAV_CMD_SET_MESSAGE_INTERVAL:
            if not (math.isfinite(p[0]) and math.isfinite(p[1])):
                return self._reject(Outcome.DENIED, "message interval: non-finite value")
            msg_id, us = int(p[0]), int(p[1])
            # any message the vehicle builds may be streamed (FLIGHT_INFORMATION at 1 Hz for MAVSDK's
            # info plugin, ...); the others are UNSUPPORTED
            if (msg_id not in DEFAULT_INTERVALS_US and msg_id not in self._status_builders
                    and msg_id not in _STATE_MESSAGES):
                return self._reject(Outcome.UNSUPPORTED, f"message interval: {msg_id} is not sent")
            if us == 0:
                self.intervals[msg_id] = DEFAULT_INTERVALS_US.get(msg_id, -1)
            elif us < 0:
                self.intervals[msg_id] = -1
            elif us < 1000:
                return self._reject(Outcome.DENIED, f"message interval: {us} us is faster than 1 kHz")
            else:
                self.intervals[msg_id] = us
            self._next.pop(msg_id, None)
            return Result(Outcome.ACCEPTED)
        if cmd == M.MAV_CMD_INJECT_FAILURE:
            return self._inject_failure(t, p)
        if cmd == M.MAV_CMD_RUN_PREARM_CHECKS:         # the health-and-arming-check report, at once
            self.events.asked = True
            return Result(Outcome.ACCEPTED)
        if cmd == M.MAV_CMD_PREFLIGHT_STORAGE:
            if p[0] == 1.0:
                return self.save_parameters()
            if p[0] == 0.0:
                return self.load_parameters()
            return self._reject(Outcome.UNSUPPORTED, "storage: param1 must be 0 (load) or 1 (save)")
        return self._reject(Outcome.UNSUPPORTED, f"command {cmd} not supported")

    def _inject_failure(self, t: float, p: tuple) -> Result:
        """MAV_CMD_INJECT_FAILURE (PX4's ``failure motor off -i 2``): refused unless
        SYS_FAILURE_EN is 1; the actuator faults it names (``hil.failure_faults``) are announced
        to the flight core and forwarded to the physics."""
        fs = self.fs
        if not fs.commander.cfg.failure_injection:
            return self._reject(Outcome.DENIED, "failure injection disabled: SYS_FAILURE_EN 0")
        if p[0] == M.FAILURE_UNIT_SENSOR_GPS:
            return self._gps_failure(p[1], p[2])
        try:
            faults = check_faults(hil.failure_faults(p[0], p[1], p[2], p[3], fs.af.n_rotors, fs.af.n_tilts, t, p[4]),
                                  fs.af)
        except FaultError as exc:
            return self._reject(Outcome.UNSUPPORTED if isinstance(exc, Unsupported) else Outcome.DENIED,
                                str(exc).removeprefix("inject failure: "))
        for fault in faults:
            fs.inject_fault(fault)
        return Result(Outcome.ACCEPTED)

    def _gps_failure(self, ftype: float, instance: float) -> Result:
        """GPS OFF / OK (PX4's ``failure gps off``, MAVSDK's example): the receiver's fixes are
        dropped by the flight stack, as PX4's simulated GPS stops publishing; instance 0 or 1."""
        if instance not in (0.0, 1.0):
            return self._reject(Outcome.DENIED, f"inject failure: GPS instance {instance:g} not 0 or 1")
        if ftype not in (M.FAILURE_TYPE_OK, M.FAILURE_TYPE_OFF):
            return self._reject(Outcome.UNSUPPORTED, f"inject failure: type {ftype:g} is not simulated for a GPS")
        off = ftype == M.FAILURE_TYPE_OFF
        if off != self.fs.gps_failed:
            self.fs.gps_failed = off
            self.fs.commander.say(Severity.CRITICAL if off else Severity.INFO,
                                  "GPS failure injected: receiver off" if off else "GPS failure cleared")
        return Result(Outcome.ACCEPTED)

    def save_parameters(self) -> Result:
        if self.storage is None:
            return self._reject(Outcome.DENIED, "save: no parameter file (--params FILE)")
        try:
            self.storage.save(dict(self.fs.params.values))
        except OSError as exc:
            return self._reject(Outcome.FAILED, f"save failed: {exc.strerror}"[:50])
        self.fs.commander.say(Severity.INFO, "parameters saved")
        return Result(Outcome.ACCEPTED)

    def load_parameters(self) -> Result:
        if self.storage is None:
            return self._reject(Outcome.DENIED, "load: no parameter file (--params FILE)")
        try:
            values = self.storage.load()
        except ParameterError as exc:
            return self._reject(Outcome.FAILED, str(exc)[-50:])
        for name, v in values.items():
            err = self.fs.set_parameter(name, v) if name in self.fs.params else f"unknown parameter {name}"
            if err:
                return self._reject(Outcome.FAILED, err[:50])
        self.fs.commander.say(Severity.INFO, f"{len(values)} parameters loaded")
        return Result(Outcome.ACCEPTED)

    # offboard
    def _on_set_position_target_local_ned(self, t, m, addr):
        mask = m.type_mask
        if m.coordinate_frame != M.MAV_FRAME_LOCAL_NED:
            self._reject(Outcome.DENIED, f"position target: frame {m.coordinate_frame} not LOCAL_NED")
            return
        if mask & px4.POS_IGNORE:
            self._reject(Outcome.UNSUPPORTED, "position target: x, y, z required")
            return
        vel = None if mask & px4.VEL_IGNORE else (m.vx, m.vy, m.vz)
        acc = None if mask & px4.ACC_IGNORE else (m.afx, m.afy, m.afz)
        yaw = None if mask & px4.YAW_IGNORE else m.yaw
        self.fs.commander.offboard_position(t, (m.x, m.y, m.z), vel, acc, yaw, _sample_time(t, m.time_boot_ms))

    def _on_set_attitude_target(self, t, m, addr):
        mask = m.type_mask
        if mask & px4.ATTITUDE_IGNORE:
            self._reject(Outcome.UNSUPPORTED, "attitude target: the quaternion is required")
            return
        rates = None if mask & px4.RATES_IGNORE else (m.body_roll_rate, m.body_pitch_rate, m.body_yaw_rate)
        self.fs.commander.offboard_attitude(t, m.q, rates, _sample_time(t, m.time_boot_ms))

    # parameters
    def _param_value(self, name: str):
        """PARAM_VALUE with PX4's types: an ``int`` parameter as INT32 whose bytes fill the float
        field (PX4's bytewise encoding, MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE), a
        ``float`` one as REAL32."""
        ps = self.fs.params
        if ps.spec(name).type == "int":
            wire, kind = _int_bits(int(ps.values[name])), M.MAV_PARAM_TYPE_INT32
        else:
            wire, kind = ps.values[name], M.MAV_PARAM_TYPE_REAL32
        return self.mav.param_value_encode(name.encode(), wire, kind, len(ps), ps.index(name))

    def _on_param_request_list(self, t, m, addr):
        for s in self.fs.params.specs:
            self._to(self._param_value(s.name), addr)

    def _on_param_request_read(self, t, m, addr):
        ps = self.fs.params
        name = _param_name(m.param_id)
        if m.param_index >= 0:
            if m.param_index >= len(ps):
                self._reject(Outcome.DENIED, f"param read: index {m.param_index} out of range")
                return
            name = ps.specs[m.param_index].name
        if name not in ps:
            self._reject(Outcome.DENIED, f"param read: unknown {name!r}"[:50])
            return
        self._to(self._param_value(name), addr)

    def _on_param_set(self, t, m, addr):
        name = _param_name(m.param_id)
        ps = self.fs.params
        if name not in ps:
            self._reject(Outcome.DENIED, f"param set: unknown {name!r}"[:50])
            return
        integer = ps.spec(name).type == "int"
        if m.param_type != (M.MAV_PARAM_TYPE_INT32 if integer else M.MAV_PARAM_TYPE_REAL32):
            self._reject(Outcome.DENIED, f"param set {name}: type {m.param_type}, not "
                         f"{'INT32' if integer else 'REAL32'}"[:50])
        else:
            err = self.fs.set_parameter(name, _bits_int(m.param_value) if integer else m.param_value)
            if err:
                self._reject(Outcome.DENIED, err[:50])
            elif name not in self._changed_params:
                self._changed_params.append(name)
        self._to(self._param_value(name), addr)          # the stored value: new, or the old one

    # missions (``autopilot.mavlink.missions``: the mission, the fence, the rally points)
    def _on_mission_count(self, t, m, addr):
        self.missions.count(t, m, addr)

    def _on_mission_item_int(self, t, m, addr):
        self.missions.item(t, m, addr)

    def _on_mission_request_list(self, t, m, addr):
        self.missions.request_list(t, m, addr)

    def _on_mission_request_int(self, t, m, addr):
        self.missions.request_item(t, m, addr)

    _on_mission_request = _on_mission_request_int    # old clients ask with MISSION_REQUEST; answer INT

    def _on_mission_ack(self, t, m, addr):
        pass                                          # the end of a download

    def _on_file_transfer_protocol(self, t, m, addr):
        """MAVLink FTP (``autopilot.mavlink.ftp``). Without a tree every request gets a NAK
        (UnknownCommand; FileNotFound for an open), so a client falls back to the PARAM /
        MISSION protocols at once instead of waiting out its retries (MAVProxy asks for
        @PARAM/param.pck first)."""
        if self.ftp is not None:
            self.ftp.handle(m, addr)
            return
        p = bytes(m.payload)
        if len(p) < 12:
            return
        seq = p[0] | p[1] << 8
        opcode = p[3]
        if opcode == 128 or opcode == 129:               # an ACK / NAK from the other side
            return
        err = 10 if opcode in (4, 6, 9) else 7           # OpenFileRO/WO, CreateFile: not found
        out = bytearray(251)
        out[0], out[1] = (seq + 1) & 0xFF, ((seq + 1) >> 8) & 0xFF
        out[2], out[3], out[4], out[5] = p[2], 129, 1, opcode
        out[12] = err
        self._to(self.mav.file_transfer_protocol_encode(0, m.get_srcSystem(), m.get_srcComponent(), list(out)), addr)

    def _on_log_request_list(self, t, m, addr):
        self.logs.request_list(m, addr)

    def _on_log_request_data(self, t, m, addr):
        self.logs.request_data(m, addr)

    def _on_log_erase(self, t, m, addr):
        self.logs.erase(m, addr)

    def _on_log_request_end(self, t, m, addr):
        self.logs.request_end(m, addr)

    def _on_manual_control(self, t, m, addr):
        """MANUAL_CONTROL (PX4's scale: x, y, r on [-1000, 1000], z, the throttle, on [0, 1000];
        INT16_MAX: an axis not given, centred) -> the commander's sticks (POSCTL, ALTCTL)."""
        if getattr(m, "target", 0) not in (0, self.sysid):
            self.dropped += 1
            return

        def axis(v, centre):
            return centre if v == 32767 else v / 1000.0
        self.fs.commander.manual_input(t, axis(m.x, 0.0), axis(m.y, 0.0), axis(m.z, 0.5), axis(m.r, 0.0))

    def _on_request_event(self, t, m, addr):
        self.events.on_request(m, addr)

    def _on_ping(self, t, m, addr):
        """The PING protocol: answer a request (target 0) addressed to everyone or to us."""
        if m.target_system == 0:
            self._to(self.mav.ping_encode(m.time_usec, m.seq, m.get_srcSystem(), m.get_srcComponent()), addr)

    def _on_setup_signing(self, t, m, addr):
        """A new key from a GCS whose frame passed the current key (PX4: from a signed link)."""
        if self.signing is None:
            self._reject(Outcome.DENIED, "SETUP_SIGNING refused: signing is off")
            return
        key = bytes(m.secret_key)
        if len(key) != 32 or not any(key):
            self._reject(Outcome.DENIED, "SETUP_SIGNING refused: an all-zero key")
            return
        self.signing.set_key(key, int(m.initial_timestamp))
        try:
            if self.on_new_key is not None:
                self.on_new_key(key)
        except OSError:
            self.fs.commander.say(Severity.WARNING, "signing: new key set, but not saved")
            return
        self.fs.commander.say(Severity.INFO, "signing: new key set")

    def _on_mission_clear_all(self, t, m, addr):
        self.missions.clear_all(t, m, addr)

    def _on_mission_set_current(self, t, m, addr):
        com = self.fs.commander
        if not 0 <= m.seq < len(com.mission):
            self._reject(Outcome.DENIED, f"mission: no item {m.seq}")
            return
        com.mission_seq = m.seq
        self.broadcast(self._message(M.MAVLINK_MSG_ID_MISSION_CURRENT, self.fs.t_us))


def _int_bits(v: int) -> float:
    """An INT32 value as PARAM_VALUE's float field holds it (its four bytes, PX4's bytewise encoding)."""
    return struct.unpack("<f", struct.pack("<i", v))[0]


def _bits_int(f: float) -> int:
    """The INT32 value whose bytes a PARAM_SET's float field holds."""
    return struct.unpack("<i", struct.pack("<f", f))[0]


def _sample_time(t: float, time_boot_ms: int) -> float:
    """The time an offboard target is for: its ``time_boot_ms`` when that lies in the vehicle's
    last 0.5 s of simulation time (a GCS streaming on the vehicle's clock, as ``tiltgcs fly``
    does, stamps each sample with the telemetry time it answers), else its arrival time."""
    ts = time_boot_ms * 1e-3
    return ts if t - 0.5 <= ts <= t + 1e-9 else t


def _param_name(raw) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return raw.split("\x00", 1)[0].strip()


def _cm_s(v) -> int:
    return max(-32767, min(32767, int(round(float(v) * 100.0))))


__all__ = ["GcsLink", "ParameterStorage", "VehicleCore", "SELECTABLE"]
