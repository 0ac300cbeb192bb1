"""Ground-station client: one :class:`Vehicle` over one pymavlink connection (PX4 dialect).

Background-free: nothing runs unless the caller waits. Every wait (:meth:`Vehicle.recv`,
:meth:`Vehicle.pump`, the command and protocol exchanges) reads the link, keeps the latest
HEARTBEAT, position, attitude, landed state and the STATUSTEXTs, sends the GCS heartbeat at 1 Hz
and feeds the active setpoint stream (offboard), so a stream never stalls while a command waits
for its ACK.

Units are SI (m, m/s, rad) everywhere in this module; degrees appear only on the wire where
MAVLink wants them (MISSION_ITEM_INT param4) and in the command line.

Clocks: the GCS waits on the wall clock (``timeout``: how long the link may stay silent) and
paces on the vehicle's simulation time (the telemetry's ``time_boot_ms``) where the flight is
concerned: a goto's settling, a streamed trajectory's time, the ``max_time`` of a manoeuvre. In
lockstep the simulation runs several times faster than the wall clock.

Exchanges:

- COMMAND_LONG, answered by COMMAND_ACK matched on the command id; re-sent up to 3 times at
  0.5 s (``confirmation`` incremented), as MAVSDK does. MAV_RESULT_IN_PROGRESS waits on.
- Offboard: SET_POSITION_TARGET_LOCAL_NED (+ SET_ATTITUDE_TARGET) streamed at 20 Hz of wall time
  *or* 20 Hz of simulation time, whichever is faster (in lockstep 20 Hz of wall time would be
  ~1.5 Hz of the vehicle's time, under its 2 Hz minimum); OFFBOARD is requested after 0.3 s of
  stream. A streamed trajectory (:meth:`Vehicle.stream`) sends one setpoint per telemetry
  time stamp (50 Hz of simulation time), for that time.
- Parameters (standard PARAM microservice): PARAM_REQUEST_LIST, with the missing indices asked
  again by PARAM_REQUEST_READ; PARAM_SET checked against the echoed PARAM_VALUE. INT32 values
  travel byte-wise in the float field (PX4's MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE);
  ``param_encoding="cast"`` selects the ArduPilot C-cast instead.
- Mission (standard mission microservice, MAV_MISSION_TYPE_MISSION): MISSION_ITEM_INT waypoints
  in MAV_FRAME_LOCAL_NED, x / y = metres * 1e4 (int), z metres, param4 yaw in degrees (NaN: keep).
"""

from __future__ import annotations

import math
import os
import select
import struct
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Callable, Iterable, Sequence

import numpy as np

os.environ.setdefault("MAVLINK20", "1")          # PX4 speaks MAVLink 2; pymavlink reads this at set_dialect
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

DEFAULT_URL = "udpin:0.0.0.0:14550"
GCS_SYSTEM, GCS_COMPONENT = 255, 190
RESEND_S = 0.5                 #: COMMAND_LONG / protocol re-send period (MAVSDK)
RETRIES = 3                    #: re-sends after the first send
FORCE_DISARM = 21196           #: COMPONENT_ARM_DISARM param2 magic

#: PX4 (main mode, sub mode) of the CLI's mode names; HEARTBEAT.custom_mode = main << 16 | sub << 24
PX4_MODES = {"hold": (4, 3), "takeoff": (4, 2), "land": (4, 6), "mission": (4, 4), "offboard": (6, 0)}
_MODE_NAMES = {v: k for k, v in PX4_MODES.items()}

#: SET_POSITION_TARGET_LOCAL_NED type masks (bit set = ignore)
POSITION_ONLY = 0b0000_1001_1111_1000       #: x, y, z (+ yaw): reached smoothly by the vehicle
IGNORE_YAW = 1 << 10
TRACKED = 0b0000_1000_0000_0000             #: position, velocity, acceleration, yaw: tracked as given
#: SET_ATTITUDE_TARGET type masks
ATTITUDE_ONLY = 0b0100_0111                 #: quaternion (ignore body rates and thrust): reached smoothly
ATTITUDE_AND_RATES = 0b0100_0000            #: quaternion and body rates: tracked as given

_TELEMETRY = ("LOCAL_POSITION_NED", "ATTITUDE", "ATTITUDE_QUATERNION")
_LANDED = {mavlink.MAV_LANDED_STATE_UNDEFINED: "undefined", mavlink.MAV_LANDED_STATE_ON_GROUND: "on_ground",
           mavlink.MAV_LANDED_STATE_IN_AIR: "in_air", mavlink.MAV_LANDED_STATE_TAKEOFF: "takeoff",
           mavlink.MAV_LANDED_STATE_LANDING: "landing"}


# -- errors -------------------------------------------------------------------------------------

class VehicleError(Exception):
    """The vehicle refused or failed a request (CLI exit 1)."""

    def __init__(self, message: str, texts: Sequence[str] = ()):
        self.texts = list(texts)
        super().__init__(message + "".join(f"; vehicle: {t!r}" for t in self.texts))


class Rejected(VehicleError):
    """A command answered with a MAV_RESULT other than ACCEPTED."""

    def __init__(self, what: str, result: int, texts: Sequence[str] = ()):
        self.result = result
        super().__init__(f"{what} rejected: {enum_name('MAV_RESULT', result)}", texts)


class VehicleTimeout(VehicleError):
    """No (or no expected) answer in time (CLI exit 3)."""


class BadInput(ValueError):
    """A value the client refuses before sending anything (CLI exit 2)."""


def enum_name(enum: str, value: int) -> str:
    entry = mavlink.enums.get(enum, {}).get(value)
    return entry.name if entry is not None else f"{enum} {value}"


def finite(name: str, value: float, lo: float = -math.inf, hi: float = math.inf) -> float:
    """``value`` as a float if finite and in [lo, hi], else :class:`BadInput`."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise BadInput(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(v):
        raise BadInput(f"{name} must be finite, got {value!r}")
    if not lo <= v <= hi:
        raise BadInput(f"{name} must be in [{lo:g}, {hi:g}], got {v:g}")
    return v


# -- rotation maths (Z-Y-X Euler, quaternions (w, x, y, z), body FRD -> NED) ---------------------

def euler_to_rot(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """``R = Rz(yaw) Ry(pitch) Rx(roll)`` (body FRD -> NED)."""
    cr, sr, cp, sp, cy, sy = (math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch),
                              math.cos(yaw), math.sin(yaw))
    return np.array([[cp * cy, sr * sp * cy - cr * sy, cr * sp * cy + sr * sy],
                     [cp * sy, sr * sp * sy + cr * cy, cr * sp * sy - sr * cy],
                     [-sp, sr * cp, cr * cp]])


def rot_to_euler(r: np.ndarray) -> tuple[float, float, float]:
    """(roll, pitch, yaw) of ``R = Rz Ry Rx``."""
    return (math.atan2(r[2, 1], r[2, 2]), -math.asin(max(-1.0, min(1.0, r[2, 0]))), math.atan2(r[1, 0], r[0, 0]))


def quat_to_rot(q: Sequence[float]) -> np.ndarray:
    w, x, y, z = (float(c) for c in q)
    n = math.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / n, x / n, y / n, z / n
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def rot_to_quat(r: np.ndarray) -> list[float]:
    """Unit quaternion (w, x, y, z), w >= 0 (Shepperd)."""
    tr = r[0, 0] + r[1, 1] + r[2, 2]
    if tr > 0.0:
        s = 2.0 * math.sqrt(1.0 + tr)
        q = [0.25 * s, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s]
    elif r[0, 0] > r[1, 1] and r[0, 0] > r[2, 2]:
        s = 2.0 * math.sqrt(1.0 + r[0, 0] - r[1, 1] - r[2, 2])
        q = [(r[2, 1] - r[1, 2]) / s, 0.25 * s, (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s]
    elif r[1, 1] > r[2, 2]:
        s = 2.0 * math.sqrt(1.0 + r[1, 1] - r[0, 0] - r[2, 2])
        q = [(r[0, 2] - r[2, 0]) / s, (r[0, 1] + r[1, 0]) / s, 0.25 * s, (r[1, 2] + r[2, 1]) / s]
    else:
        s = 2.0 * math.sqrt(1.0 + r[2, 2] - r[0, 0] - r[1, 1])
        q = [(r[1, 0] - r[0, 1]) / s, (r[0, 2] + r[2, 0]) / s, (r[1, 2] + r[2, 1]) / s, 0.25 * s]
    n = math.sqrt(sum(c * c for c in q))
    q = [float(c) / n for c in q]
    return q if q[0] >= 0.0 else [-c for c in q]


def rotation_angle(a: np.ndarray, b: np.ndarray) -> float:
    """Angle (rad) of ``a^T b``."""
    return math.acos(max(-1.0, min(1.0, 0.5 * (float(np.trace(a.T @ b)) - 1.0))))


# -- data ---------------------------------------------------------------------------------------

@dataclass
class Status:
    armed: bool
    mode: str                                  #: hold, takeoff, land, mission, offboard, or "px4 M/S"
    px4_mode: tuple[int, int]
    position: np.ndarray | None                #: m, NED (the vehicle's estimate)
    velocity: np.ndarray | None                #: m/s, NED
    attitude: tuple[float, float, float] | None  #: (roll, pitch, yaw) rad
    landed: str | None                         #: EXTENDED_SYS_STATE landed state, None if not sent
    sim_time: float | None                     #: s, the vehicle's time_boot_ms
    texts: list[str] = field(default_factory=list)


#: mission item kinds and their MAV_CMD
MISSION_KINDS = {"waypoint": mavlink.MAV_CMD_NAV_WAYPOINT, "takeoff": mavlink.MAV_CMD_NAV_TAKEOFF,
                 "land": mavlink.MAV_CMD_NAV_LAND}
_KIND_OF = {v: k for k, v in MISSION_KINDS.items()}


@dataclass(frozen=True)
class Waypoint:
    """A mission item in local NED (m); ``yaw`` in rad, None = keep the heading; ``kind``
    waypoint (NAV_WAYPOINT), takeoff (NAV_TAKEOFF: to -d above home) or land (NAV_LAND)."""

    n: float
    e: float
    d: float
    yaw: float | None = None
    kind: str = "waypoint"


@dataclass(frozen=True)
class Sample:
    """A streamed setpoint (what :meth:`Vehicle.stream` reads; ``autopilot.messages.Setpoint``
    has the same attributes). ``rotation`` None: no attitude target (level at ``yaw``)."""

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    rotation: np.ndarray | None = None
    angular_velocity: np.ndarray | None = None   #: rad/s, body FRD


@dataclass
class StreamReport:
    samples: int                 #: telemetry samples compared with the setpoint
    pos_err_max: float           #: m
    pos_err_rms: float           #: m
    att_err_max: float           #: rad (nan without attitude targets)
    duration: float              #: s of simulation time streamed
    final_position: np.ndarray


# -- the vehicle --------------------------------------------------------------------------------

class Vehicle:
    """A PX4-dialect vehicle behind one MAVLink connection (the GCS is system 255/190)."""

    def __init__(self, url: str = DEFAULT_URL, timeout: float = 10.0, param_encoding: str = "auto"):
        if not (math.isfinite(timeout) and timeout > 0):
            raise BadInput(f"timeout must be positive, got {timeout!r}")
        if param_encoding not in ("auto", "bytewise", "cast"):
            raise BadInput(f"param_encoding must be 'auto', 'bytewise' or 'cast', got {param_encoding!r}")
        if not any(url.startswith(p) for p in ("udpin:", "udpout:", "udp:", "tcp:", "tcpin:", "/dev/")):
            raise BadInput(f"unsupported URL {url!r} (udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT)")
        self.url = url
        self.timeout = float(timeout)
        self.param_encoding = param_encoding
        try:
            self.conn = mavutil.mavlink_connection(url, source_system=GCS_SYSTEM, source_component=GCS_COMPONENT,
                                                   dialect="common")
        except ValueError as exc:
            raise BadInput(f"bad URL {url!r}: {exc}") from None
        self.mav = self.conn.mav
        self.sysid: int | None = None
        self.compid: int | None = None
        self.heartbeat = None
        self._hb_seq = -1            # rx sequence number of the latest heartbeat
        self._rx_seq = 0             # tracked messages so far
        self.local_position = None   # LOCAL_POSITION_NED
        self.attitude_msg = None     # ATTITUDE
        self.quaternion_msg = None   # ATTITUDE_QUATERNION
        self.extended_state = None   # EXTENDED_SYS_STATE
        self.sys_status = None
        self.position_target = None
        self.attitude_target = None
        self.texts: list[str] = []
        self.sim_time_ms: int | None = None
        self.param_types: dict[str, int] = {}
        self.on_message: Callable | None = None          # called with every tracked message
        self._streamer: Callable[[], None] | None = None
        self._next_gcs_hb = 0.0
        self._next_gcs_hb_sim = 0
        self.capabilities: int | None = None     # AUTOPILOT_VERSION.capabilities, once received
        self._asked_version = False
        self._t0 = time.monotonic()

    # -- connection ---------------------------------------------------------------------------
    @classmethod
    def connect(cls, url: str = DEFAULT_URL, timeout: float = 10.0, **kw) -> "Vehicle":
        """Open the link and wait up to ``timeout`` s for the autopilot's heartbeat."""
        v = cls(url, timeout, **kw)
        try:
            v.wait_heartbeat(timeout)
        except BaseException:
            v.close()
            raise
        return v

    def wait_heartbeat(self, timeout: float | None = None):
        t = self.timeout if timeout is None else timeout
        if self.recv(["HEARTBEAT"], t) is None:
            raise VehicleTimeout(f"no vehicle heartbeat on {self.url} within {t:g} s")
        return self.heartbeat

    def close(self) -> None:
        self._streamer = None
        try:
            self.conn.close()
        except OSError:
            pass

    def __enter__(self) -> "Vehicle":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- receiving ------------------------------------------------------------------------------
    def _track(self, m) -> bool:
        """Keep the state a message carries; False for messages not from our vehicle."""
        kind = m.get_type()
        if kind == "BAD_DATA":
            return False
        src = m.get_srcSystem()
        if self.sysid is None:
            if kind != "HEARTBEAT" or m.autopilot == mavlink.MAV_AUTOPILOT_INVALID or src == GCS_SYSTEM:
                return False
            self.sysid, self.compid = src, m.get_srcComponent()
        if src != self.sysid:
            return False
        self._rx_seq += 1
        if kind == "HEARTBEAT":
            if m.get_srcComponent() != self.compid:
                return True
            self.heartbeat = m
            self._hb_seq = self._rx_seq
        elif kind == "LOCAL_POSITION_NED":
            self.local_position = m
            self._sim_ms(m.time_boot_ms)
        elif kind == "ATTITUDE":
            self.attitude_msg = m
            self._sim_ms(m.time_boot_ms)
        elif kind == "ATTITUDE_QUATERNION":
            self.quaternion_msg = m
            self._sim_ms(m.time_boot_ms)
        elif kind == "EXTENDED_SYS_STATE":
            self.extended_state = m
        elif kind == "SYS_STATUS":
            self.sys_status = m
        elif kind == "POSITION_TARGET_LOCAL_NED":
            self.position_target = m
        elif kind == "ATTITUDE_TARGET":
            self.attitude_target = m
        elif kind == "STATUSTEXT":
            self.texts.append(m.text)
        elif kind == "AUTOPILOT_VERSION":
            self.capabilities = int(m.capabilities)
        if self.on_message is not None:
            self.on_message(m)
        return True

    def _sim_ms(self, ms: int) -> None:
        if self.sim_time_ms is None or ms > self.sim_time_ms:
            self.sim_time_ms = int(ms)

    @property
    def sim_time(self) -> float | None:
        """The vehicle's simulation time (s) of its latest telemetry."""
        return None if self.sim_time_ms is None else self.sim_time_ms * 1e-3

    def _service(self) -> None:
        now = time.monotonic()
        st = self.sim_time_ms
        if self.sysid is not None and (now >= self._next_gcs_hb or (st is not None and st >= self._next_gcs_hb_sim)):
            # 1 Hz of wall time or of the vehicle's time, whichever is faster: the vehicle's
            # link-loss failsafe counts its own time (in lockstep 1 s of wall is ~10 s of it)
            self._next_gcs_hb = now + 1.0
            self._next_gcs_hb_sim = (st or 0) + 1000
            self.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, mavlink.MAV_STATE_ACTIVE)
        if self._streamer is not None:
            self._streamer()

    def _next(self, deadline: float):
        """The next message from the vehicle, or None at ``deadline`` (monotonic)."""
        while True:
            self._service()
            m = self.conn.recv_msg()
            if m is not None:
                if self._track(m):
                    return m
                continue
            now = time.monotonic()
            if now >= deadline:
                return None
            try:
                select.select([self.conn.fd], [], [], min(deadline - now, 0.02))
            except (OSError, ValueError):
                time.sleep(min(deadline - now, 0.02))

    def recv(self, types: Iterable[str] | None, timeout: float, cond: Callable | None = None):
        """The first message of ``types`` (None: any) satisfying ``cond`` within ``timeout`` s
        of wall time, or None. Everything received meanwhile is tracked."""
        types = None if types is None else set(types)
        deadline = time.monotonic() + timeout
        while True:
            m = self._next(deadline)
            if m is None:
                return None
            if (types is None or m.get_type() in types) and (cond is None or cond(m)):
                return m

    def pump(self, duration: float = 0.0) -> int:
        """Read (and track) everything that arrives for ``duration`` s; returns the count."""
        n = 0
        deadline = time.monotonic() + duration
        while self._next(deadline) is not None:
            n += 1
        return n

    def wait_until(self, pred: Callable[[], bool], what: str, max_time: float | None = None,
                   types: Iterable[str] | None = None):
        """Pump until ``pred()`` holds (checked after each message of ``types``). Fails if the
        link is silent for ``timeout`` s of wall time, or after ``max_time`` s of the vehicle's
        simulation time."""
        types = None if types is None else set(types)
        t0 = self.sim_time
        n_texts = len(self.texts)
        while not pred():
            m = self.recv(types, self.timeout)
            if m is None:
                raise VehicleTimeout(f"{what}: nothing from the vehicle for {self.timeout:g} s", self.texts[n_texts:])
            if max_time is not None and self.sim_time is not None:
                if t0 is None:
                    t0 = self.sim_time
                elif self.sim_time - t0 > max_time:
                    raise VehicleTimeout(f"{what}: not done after {max_time:g} s of vehicle time",
                                         self.texts[n_texts:])

    def _drain_texts(self, limit: float = 0.3) -> None:
        """STATUSTEXTs follow the answer they explain: read until the next other message."""
        deadline = time.monotonic() + limit
        while True:
            m = self._next(deadline)
            if m is None or m.get_type() != "STATUSTEXT":
                return

    # -- state ---------------------------------------------------------------------------------
    @property
    def armed(self) -> bool:
        return self.heartbeat is not None and bool(self.heartbeat.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)

    @property
    def px4_mode(self) -> tuple[int, int]:
        c = self.heartbeat.custom_mode if self.heartbeat is not None else 0
        return (c >> 16) & 0xFF, (c >> 24) & 0xFF

    @property
    def mode(self) -> str:
        pm = self.px4_mode
        return _MODE_NAMES.get(pm, f"px4 {pm[0]}/{pm[1]}")

    @property
    def position(self) -> np.ndarray | None:
        p = self.local_position
        return None if p is None else np.array([p.x, p.y, p.z])

    @property
    def velocity(self) -> np.ndarray | None:
        p = self.local_position
        return None if p is None else np.array([p.vx, p.vy, p.vz])

    @property
    def rotation(self) -> np.ndarray | None:
        """Body FRD -> NED, from ATTITUDE_QUATERNION if the vehicle sends it, else ATTITUDE."""
        if self.quaternion_msg is not None:
            q = self.quaternion_msg
            return quat_to_rot((q.q1, q.q2, q.q3, q.q4))
        a = self.attitude_msg
        return None if a is None else euler_to_rot(a.roll, a.pitch, a.yaw)

    @property
    def euler(self) -> tuple[float, float, float] | None:
        r = self.rotation
        return None if r is None else rot_to_euler(r)

    @property
    def landed_state(self) -> str | None:
        s = self.extended_state
        return None if s is None else _LANDED.get(s.landed_state, str(s.landed_state))

    def wait_state(self) -> None:
        """Wait for the first position and attitude (the vehicle sends them once its estimator runs)."""
        self.wait_until(lambda: self.local_position is not None and self.rotation is not None
                        and self.heartbeat is not None, "waiting for telemetry")

    def status(self) -> Status:
        """Armed, mode, position, attitude, landed state (waits for the first telemetry)."""
        if self.heartbeat is None:
            self.wait_heartbeat()
        try:
            self.wait_state()
        except VehicleTimeout:
            pass                         # report what is known
        return Status(self.armed, self.mode, self.px4_mode, self.position, self.velocity, self.euler,
                      self.landed_state, self.sim_time, list(self.texts))

    # -- commands ------------------------------------------------------------------------------
    def _target(self) -> tuple[int, int]:
        return (self.sysid or 1), (self.compid or 1)

    def command(self, cmd: int, *params: float) -> tuple[int, list[str]]:
        """Send COMMAND_LONG ``cmd`` (up to 7 params, the rest 0) and wait for its COMMAND_ACK;
        re-sent up to 3 times at 0.5 s. Returns (MAV_RESULT, STATUSTEXTs received meanwhile
        and right after the ACK). :class:`VehicleTimeout` without an ACK."""
        if len(params) > 7:
            raise BadInput("COMMAND_LONG has 7 params")
        p = [float(x) for x in params] + [0.0] * (7 - len(params))
        n_texts = len(self.texts)
        ts, tc = self._target()

        def is_ack(m):
            return m.command == cmd and m.target_system in (0, GCS_SYSTEM)
        ack = None
        for confirmation in range(RETRIES + 1):
            self.mav.command_long_send(ts, tc, cmd, confirmation, *p)
            ack = self.recv(["COMMAND_ACK"], RESEND_S, is_ack)
            if ack is not None:
                break
        if ack is None:
            raise VehicleTimeout(f"no COMMAND_ACK for {enum_name('MAV_CMD', cmd)} after {RETRIES + 1} sends",
                                 self.texts[n_texts:])
        deadline = time.monotonic() + self.timeout
        while ack.result == mavlink.MAV_RESULT_IN_PROGRESS:
            ack = self.recv(["COMMAND_ACK"], max(0.0, deadline - time.monotonic()), is_ack)
            if ack is None:
                raise VehicleTimeout(f"{enum_name('MAV_CMD', cmd)} still in progress after {self.timeout:g} s",
                                     self.texts[n_texts:])
        self._drain_texts()
        return ack.result, self.texts[n_texts:]

    def _checked(self, what: str, cmd: int, *params: float) -> list[str]:
        result, texts = self.command(cmd, *params)
        if result != mavlink.MAV_RESULT_ACCEPTED:
            raise Rejected(what, result, texts)
        return texts

    def arm(self) -> list[str]:
        return self._checked("arm", mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)

    def disarm(self, force: bool = False) -> list[str]:
        return self._checked("disarm", mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, FORCE_DISARM if force else 0)

    def takeoff(self, alt: float | None = None, wait: bool = True, max_time: float = 60.0) -> list[str]:
        """NAV_TAKEOFF to ``alt`` m above home (None: the vehicle's default). With ``wait``,
        until the vehicle reports HOLD (take-off complete) and, with ``alt``, is within 0.1 m
        of that altitude above where it took off."""
        if alt is not None:
            alt = finite("takeoff altitude", alt, 0.0, 1000.0)
        z0 = None
        if wait:
            self.wait_state()
            z0 = float(self.position[2])
        texts = self._checked("takeoff", mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan,
                              math.nan if alt is None else alt)
        if wait:
            seq = self._rx_seq
            target = None if alt is None else z0 - alt

            def done():
                if self._hb_seq > seq and not self.armed:
                    raise VehicleError("take-off: the vehicle disarmed", self.texts[-5:])
                return (self._hb_seq > seq and self.mode == "hold"
                        and (target is None or abs(self.position[2] - target) <= 0.1))
            self.wait_until(done, "take-off", max_time)
        return texts

    def land(self, wait: bool = True, max_time: float = 120.0) -> list[str]:
        """NAV_LAND; with ``wait``, until the vehicle disarms (its land detector)."""
        texts = self._checked("land", mavlink.MAV_CMD_NAV_LAND)
        if wait:
            seq = self._rx_seq
            self.wait_until(lambda: self._hb_seq > seq and not self.armed, "landing", max_time)
        return texts

    def set_mode(self, name: str) -> list[str]:
        if name not in PX4_MODES:
            raise BadInput(f"unknown mode {name!r}; modes: {', '.join(PX4_MODES)}")
        main, sub = PX4_MODES[name]
        return self._checked(f"mode {name}", mavlink.MAV_CMD_DO_SET_MODE,
                             mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, main, sub)

    # -- offboard ------------------------------------------------------------------------------
    def _wall_ms(self) -> int:
        return int((time.monotonic() - self._t0) * 1000) & 0xFFFFFFFF

    def send_position_target(self, position, velocity=None, acceleration=None, yaw: float | None = None,
                             time_ms: int | None = None) -> None:
        """SET_POSITION_TARGET_LOCAL_NED: position only (reached smoothly) or with velocity (and
        acceleration) feed-forward (tracked as given)."""
        ts, tc = self._target()
        mask = POSITION_ONLY if velocity is None else TRACKED | (0 if acceleration is not None else 0b111 << 6)
        if yaw is None:
            mask |= IGNORE_YAW
        v = (0.0, 0.0, 0.0) if velocity is None else velocity
        a = (0.0, 0.0, 0.0) if acceleration is None else acceleration
        self.mav.set_position_target_local_ned_send(self._wall_ms() if time_ms is None else int(time_ms), ts, tc,
                                                    mavlink.MAV_FRAME_LOCAL_NED, mask,
                                                    *map(float, position), *map(float, v), *map(float, a),
                                                    0.0 if yaw is None else float(yaw), 0.0)

    def send_attitude_target(self, rotation: np.ndarray, body_rates=None, time_ms: int | None = None) -> None:
        """SET_ATTITUDE_TARGET with the quaternion of ``rotation`` (body FRD -> NED); with
        ``body_rates`` (rad/s, FRD) tracked as given, else reached smoothly."""
        ts, tc = self._target()
        mask = ATTITUDE_ONLY if body_rates is None else ATTITUDE_AND_RATES
        w = (0.0, 0.0, 0.0) if body_rates is None else tuple(float(x) for x in body_rates)
        self.mav.set_attitude_target_send(self._wall_ms() if time_ms is None else int(time_ms), ts, tc, mask,
                                          rot_to_quat(rotation), *w, 0.0)

    @contextmanager
    def _streaming(self, send: Callable[[], None], period_wall: float = 0.05, period_sim_ms: int = 50):
        """Call ``send`` every ``period_wall`` s of wall time or ``period_sim_ms`` of the vehicle's
        time, whichever comes first, from every wait, until the block ends."""
        last = [-math.inf, None]

        def tick():
            now = time.monotonic()
            st = self.sim_time_ms
            if now - last[0] >= period_wall or (st is not None and (last[1] is None or st - last[1] >= period_sim_ms)):
                last[0], last[1] = now, st
                send()
        prev = self._streamer
        self._streamer = tick
        try:
            tick()
            yield
        finally:
            self._streamer = prev

    def _enter_offboard(self) -> int:
        """With a stream running: ~0.3 s of it (vehicle or wall time, the shorter), then OFFBOARD.
        Returns the rx sequence number after the mode's ACK."""
        if self.mode != "offboard":
            t_wall = time.monotonic()
            t_sim = self.sim_time
            self.wait_until(lambda: time.monotonic() - t_wall >= 0.3
                            or (self.sim_time is not None and t_sim is not None and self.sim_time - t_sim >= 0.3),
                            "offboard pre-stream")
        self.set_mode("offboard")
        return self._rx_seq

    def _check_offboard(self, seq: int, what: str, n_texts: int) -> None:
        if self._hb_seq > seq and (self.mode != "offboard" or not self.armed):
            raise VehicleError(f"{what}: the vehicle left offboard (now {self.mode}"
                               f"{'' if self.armed else ', disarmed'})", self.texts[n_texts:])

    def goto(self, n: float, e: float, d: float, yaw: float | None = None, roll: float | None = None,
             pitch: float | None = None, max_time: float = 60.0, hold: bool = True,
             pos_tol: float = 0.1, att_tol: float = math.radians(2.0), settle: float = 0.5) -> tuple[float, float]:
        """Fly to (n, e, d) m NED at attitude (roll, pitch, yaw) rad in OFFBOARD: stream the
        position target (and, with roll or pitch, the attitude target: position and attitude
        are independent on a tilt-rotor) until the vehicle is within ``pos_tol`` m and
        ``att_tol`` rad of them for ``settle`` s of its time; then HOLD (unless ``hold`` is
        False: the caller streams on). Yaw None keeps the current heading; roll/pitch None are
        0 (level). Returns the final (position error m, attitude error rad)."""
        n, e, d = finite("north", n, -1e5, 1e5), finite("east", e, -1e5, 1e5), finite("down", d, -1e4, 1e4)
        for name, v in (("yaw", yaw), ("roll", roll), ("pitch", pitch)):
            if v is not None:
                finite(name, v, -2 * math.pi, 2 * math.pi)
        self.wait_state()
        yaw_t = rot_to_euler(self.rotation)[2] if yaw is None else float(yaw)
        r_target = euler_to_rot(roll or 0.0, pitch or 0.0, yaw_t)
        with_att = roll is not None or pitch is not None
        target = np.array([n, e, d])

        def send():
            self.send_position_target(target, yaw=yaw_t if (yaw is not None or with_att) else None)
            if with_att:
                self.send_attitude_target(r_target)
        n_texts = len(self.texts)
        errs = [math.inf, math.inf]
        with self._streaming(send):
            seq = self._enter_offboard()
            since = [None]

            def reached():
                self._check_offboard(seq, "goto", n_texts)
                errs[0] = float(np.linalg.norm(self.position - target))
                errs[1] = rotation_angle(self.rotation, r_target)
                if errs[0] <= pos_tol and errs[1] <= att_tol:
                    if since[0] is None:
                        since[0] = self.sim_time
                    return self.sim_time - since[0] >= settle
                since[0] = None
                return False
            self.wait_until(reached, f"goto {n:g} {e:g} {d:g}", max_time, types=_TELEMETRY)
            if hold:
                self.set_mode("hold")
        return errs[0], errs[1]

    def stream(self, setpoints: Callable[[float], object], duration: float | None = None,
               offset: Sequence[float] = (0, 0, 0),
               speed: float = 1.0, hold: bool = True, max_time: float | None = None) -> StreamReport:
        """Fly ``setpoints(tau)`` (an object with position, velocity, acceleration, rotation
        (3x3 or None) and angular_velocity (body, or None): :class:`Sample` or
        ``autopilot.messages.Setpoint``) for tau in [0, duration] (default ``setpoints.duration``)
        in OFFBOARD, on the vehicle's clock: one setpoint per telemetry time stamp, for that time,
        tau = speed * (t - t0);
        position + ``offset``, with velocity and acceleration feed-forward and the attitude as
        SET_ATTITUDE_TARGET with body rates (both tracked as given). The first setpoint is
        streamed ~0.3 s before OFFBOARD is requested and the clock starts; after the last the
        vehicle is put in HOLD (unless ``hold`` is False). Returns the tracking errors."""
        speed = finite("speed", speed, 1e-3, 10.0)
        duration = finite("duration", getattr(setpoints, "duration", None) if duration is None else duration, 0.0, 1e6)
        off = np.asarray(offset, float)
        self.wait_state()
        t0 = [None]

        def tau_at(ms):
            if t0[0] is None:
                return 0.0
            return min(duration, max(0.0, speed * (ms * 1e-3 - t0[0])))

        def send():
            sp = setpoints(tau_at(self.sim_time_ms))
            r = sp.rotation
            yaw = rot_to_euler(np.asarray(r))[2] if r is not None else None
            # stamped with the vehicle time the sample is for: the vehicle carries it forward
            # over the link's latency (autopilot.gcs_link)
            ms = self.sim_time_ms
            self.send_position_target(np.asarray(sp.position) + off, speed * np.asarray(sp.velocity),
                                      speed ** 2 * np.asarray(sp.acceleration), yaw, time_ms=ms)
            if r is not None:
                w = sp.angular_velocity
                self.send_attitude_target(np.asarray(r), speed * (np.zeros(3) if w is None else np.asarray(w)),
                                          time_ms=ms)
        n_texts = len(self.texts)
        errs_p: list[float] = []
        errs_a: list[float] = []
        done_ms = [None]

        def compare(m):
            if t0[0] is None or m.get_type() not in _TELEMETRY:
                return
            p = self.local_position
            a = self.quaternion_msg if self.quaternion_msg is not None else self.attitude_msg
            if p is None or a is None or p.time_boot_ms != a.time_boot_ms or p.time_boot_ms == done_ms[0]:
                return
            if self.quaternion_msg is not None and self.attitude_msg is not None \
                    and self.attitude_msg.time_boot_ms != p.time_boot_ms:
                return
            done_ms[0] = p.time_boot_ms
            sp = setpoints(tau_at(p.time_boot_ms))
            errs_p.append(float(np.linalg.norm(self.position - (np.asarray(sp.position) + off))))
            if sp.rotation is not None:
                errs_a.append(rotation_angle(self.rotation, np.asarray(sp.rotation)))
        with self._streaming(send, period_sim_ms=20):
            seq = self._enter_offboard()
            t0[0] = self.sim_time
            end = t0[0] + duration / speed
            previous = self.on_message             # e.g. a telemetry recorder: keep feeding it

            def both(m):
                if previous is not None:
                    previous(m)
                compare(m)
            self.on_message = both

            def finished():
                self._check_offboard(seq, "stream", n_texts)
                return self.sim_time >= end
            try:
                self.wait_until(finished, "stream", max_time if max_time is not None else duration / speed + 30.0,
                                types=_TELEMETRY)
            finally:
                self.on_message = previous
            if hold:
                self.set_mode("hold")
        e = np.array(errs_p) if errs_p else np.array([math.nan])
        return StreamReport(len(errs_p), float(e.max()), float(np.sqrt(np.mean(e ** 2))),
                            float(max(errs_a)) if errs_a else math.nan, duration / speed, self.position)

    # -- parameters ------------------------------------------------------------------------------
    def _decode_param(self, m) -> float | int:
        if m.param_type in (mavlink.MAV_PARAM_TYPE_REAL32, mavlink.MAV_PARAM_TYPE_REAL64):
            return float(m.param_value)
        if self._int_encoding() == "cast":
            return int(round(m.param_value))
        raw = struct.pack("<f", m.param_value)
        size, signed = {mavlink.MAV_PARAM_TYPE_UINT8: (1, False), mavlink.MAV_PARAM_TYPE_INT8: (1, True),
                        mavlink.MAV_PARAM_TYPE_UINT16: (2, False), mavlink.MAV_PARAM_TYPE_INT16: (2, True),
                        mavlink.MAV_PARAM_TYPE_UINT32: (4, False)}.get(m.param_type, (4, True))
        return int.from_bytes(raw[:size], "little", signed=signed)

    def _encode_param(self, name: str, value: float, ptype: int) -> float:
        if ptype in (mavlink.MAV_PARAM_TYPE_REAL32, mavlink.MAV_PARAM_TYPE_REAL64):
            v = finite(name, value, -3.4e38, 3.4e38)
            return struct.unpack("<f", struct.pack("<f", v))[0]
        v = finite(name, value, -2 ** 31, 2 ** 32 - 1)
        if v != int(v):
            raise BadInput(f"{name} is an integer parameter, got {value!r}")
        iv = int(v)
        lo, hi = {mavlink.MAV_PARAM_TYPE_UINT8: (0, 255), mavlink.MAV_PARAM_TYPE_INT8: (-128, 127),
                  mavlink.MAV_PARAM_TYPE_UINT16: (0, 65535), mavlink.MAV_PARAM_TYPE_INT16: (-32768, 32767),
                  mavlink.MAV_PARAM_TYPE_UINT32: (0, 2 ** 32 - 1)}.get(ptype, (-2 ** 31, 2 ** 31 - 1))
        if not lo <= iv <= hi:
            raise BadInput(f"{name} must be in [{lo}, {hi}], got {iv}")
        if self._int_encoding() == "cast":
            return float(iv)
        # byte-wise: the integer's bytes in the float's (sign-extended to 4 bytes)
        return struct.unpack("<f", iv.to_bytes(4, "little", signed=iv < 0))[0]

    def _int_encoding(self) -> str:
        """How integer parameters travel in PARAM_VALUE's float: ``param_encoding``, or with
        "auto" what AUTOPILOT_VERSION says (asked once), PX4's byte-wise without an answer."""
        if self.param_encoding != "auto":
            return self.param_encoding
        if self.capabilities is None and not self._asked_version:
            self._asked_version = True
            try:
                result, _ = self.command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
                if result == mavlink.MAV_RESULT_ACCEPTED and self.capabilities is None:
                    self.recv(["AUTOPILOT_VERSION"], RESEND_S)
            except VehicleTimeout:
                pass
        caps = self.capabilities or 0
        return "cast" if caps & mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST else "bytewise"

    @staticmethod
    def _check_name(name: str) -> str:
        if not name or len(name.encode()) > 16 or not name.isprintable() or " " in name:
            raise BadInput(f"parameter names are 1-16 printable characters without spaces, got {name!r}")
        return name

    def param_list(self) -> dict[str, float | int]:
        """Every parameter, in index order (PARAM_REQUEST_LIST; missing indices re-read)."""
        ts, tc = self._target()
        got: dict[int, object] = {}
        count = None
        sends = 0
        idle_rounds = 0
        n_texts = len(self.texts)
        self.mav.param_request_list_send(ts, tc)

        def is_value(m):
            return m.param_count > 0 and 0 <= m.param_index < m.param_count
        while count is None or len(got) < count:
            m = self.recv(["PARAM_VALUE"], RESEND_S if count is not None else 2 * RESEND_S, is_value)
            if m is not None:
                count = m.param_count
                if m.param_index not in got:
                    idle_rounds = 0
                got[m.param_index] = m
                continue
            if count is None:
                sends += 1
                if sends > RETRIES:
                    raise VehicleTimeout("param list: no PARAM_VALUE", self.texts[n_texts:])
                self.mav.param_request_list_send(ts, tc)
                continue
            idle_rounds += 1
            if idle_rounds > RETRIES:
                missing = sorted(set(range(count)) - set(got))
                raise VehicleTimeout(f"param list: {len(missing)} of {count} never arrived (indices "
                                     f"{missing[:10]})", self.texts[n_texts:])
            for i in sorted(set(range(count)) - set(got)):
                self.mav.param_request_read_send(ts, tc, b"", i)
        out = {}
        for i in range(count):
            m = got[i]
            self.param_types[m.param_id] = m.param_type
            out[m.param_id] = self._decode_param(m)
        return out

    def _read(self, name: str):
        """PARAM_VALUE of ``name`` (re-asked at 0.5 s; None when the vehicle never answers, or
        answers with a STATUSTEXT only: an unknown name)."""
        ts, tc = self._target()
        n_texts = len(self.texts)
        for _ in range(RETRIES + 1):
            self.mav.param_request_read_send(ts, tc, name.encode(), -1)
            m = self.recv(["PARAM_VALUE"], RESEND_S, lambda m: m.param_id == name)
            if m is not None:
                self.param_types[name] = m.param_type
                return m
            if len(self.texts) > n_texts:
                return None
        return None

    def param_get(self, name: str) -> float | int:
        name = self._check_name(name)
        n_texts = len(self.texts)
        m = self._read(name)
        if m is None:
            self._no_param(name, n_texts)
        return self._decode_param(m)

    def _no_param(self, name: str, n_texts: int):
        if len(self.texts) > n_texts:
            raise VehicleError(f"param {name}: not read (no such parameter?)", self.texts[n_texts:])
        raise VehicleTimeout(f"param {name}: no PARAM_VALUE (no such parameter?)")

    def param_set(self, name: str, value: float) -> float | int:
        """PARAM_SET, checked against the echoed PARAM_VALUE: returns the stored value;
        :class:`VehicleError` (with the old value and the vehicle's STATUSTEXT) if it differs."""
        name = self._check_name(name)
        value = finite(name, value)
        n_texts = len(self.texts)
        if name not in self.param_types and self._read(name) is None:
            self._no_param(name, n_texts)
        ptype = self.param_types[name]
        wire = self._encode_param(name, value, ptype)
        ts, tc = self._target()
        m = None
        for _ in range(RETRIES + 1):
            self.mav.param_set_send(ts, tc, name.encode(), wire, ptype)
            m = self.recv(["PARAM_VALUE"], RESEND_S, lambda m: m.param_id == name)
            if m is not None:
                break
        if m is None:
            raise VehicleTimeout(f"param set {name}: no PARAM_VALUE echo", self.texts[n_texts:])
        self._drain_texts()
        stored = self._decode_param(m)
        wanted = wire if ptype in (mavlink.MAV_PARAM_TYPE_REAL32, mavlink.MAV_PARAM_TYPE_REAL64) else int(value)
        if m.param_type != ptype or stored != wanted:
            raise VehicleError(f"param set {name} = {value:g} rejected: the vehicle kept {stored:g}",
                               self.texts[n_texts:])
        return stored

    def param_save(self) -> list[str]:
        """MAV_CMD_PREFLIGHT_STORAGE param1 = 1: write the parameters to storage."""
        return self._checked("param save", mavlink.MAV_CMD_PREFLIGHT_STORAGE, 1)

    # -- mission ---------------------------------------------------------------------------------
    def _mission_msg(self, types, timeout, cond=None):
        def ok(m):
            return (getattr(m, "mission_type", 0) == mavlink.MAV_MISSION_TYPE_MISSION
                    and m.target_system in (0, GCS_SYSTEM) and (cond is None or cond(m)))
        return self.recv(types, timeout, ok)

    def mission_upload(self, items: Sequence[Waypoint]) -> None:
        """MISSION_COUNT, then answer every MISSION_REQUEST_INT (repeats included: the vehicle
        re-requests what it lost) until the MISSION_ACK."""
        wps = [Waypoint(finite("north", w.n, -2e5, 2e5), finite("east", w.e, -2e5, 2e5),
                        finite("down", w.d, -1e4, 1e4), None if w.yaw is None else finite("yaw", w.yaw), w.kind)
               for w in items]
        for k, w in enumerate(wps):
            if w.kind not in MISSION_KINDS:
                raise BadInput(f"mission item {k}: kind must be one of {', '.join(MISSION_KINDS)}, got {w.kind!r}")
        if len(wps) > 65535:
            raise BadInput("at most 65535 mission items")
        ts, tc = self._target()
        n_texts = len(self.texts)
        self.mav.mission_count_send(ts, tc, len(wps), mavlink.MAV_MISSION_TYPE_MISSION)
        sends = 1
        requested = False
        while True:
            m = self._mission_msg(["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"],
                                  self.timeout if requested else RESEND_S)
            if m is None:
                if not requested and sends <= RETRIES:
                    self.mav.mission_count_send(ts, tc, len(wps), mavlink.MAV_MISSION_TYPE_MISSION)
                    sends += 1
                    continue
                raise VehicleTimeout("mission upload: the vehicle stopped asking for items", self.texts[n_texts:])
            if m.get_type() == "MISSION_ACK":
                if m.type != mavlink.MAV_MISSION_ACCEPTED:
                    self._drain_texts()
                    raise VehicleError(f"mission upload rejected: {enum_name('MAV_MISSION_RESULT', m.type)}",
                                       self.texts[n_texts:])
                return
            if not 0 <= m.seq < len(wps):
                continue                      # the vehicle will fail the transfer and say so
            requested = True
            w = wps[m.seq]
            yaw_deg = math.nan if w.yaw is None else math.degrees(w.yaw)
            self.mav.mission_item_int_send(ts, tc, m.seq, mavlink.MAV_FRAME_LOCAL_NED, MISSION_KINDS[w.kind],
                                           int(m.seq == 0), 1, 0.0, 0.0, 0.0, yaw_deg,
                                           int(round(w.n * 1e4)), int(round(w.e * 1e4)), float(w.d),
                                           mavlink.MAV_MISSION_TYPE_MISSION)

    def mission_download(self) -> list[Waypoint]:
        """MISSION_REQUEST_LIST -> MISSION_COUNT, then MISSION_REQUEST_INT each item (re-asked
        at 0.5 s), then MISSION_ACK."""
        ts, tc = self._target()
        n_texts = len(self.texts)
        count = None
        for _ in range(RETRIES + 1):
            self.mav.mission_request_list_send(ts, tc, mavlink.MAV_MISSION_TYPE_MISSION)
            count = self._mission_msg(["MISSION_COUNT"], RESEND_S)
            if count is not None:
                break
        if count is None:
            raise VehicleTimeout("mission download: no MISSION_COUNT", self.texts[n_texts:])
        out = []
        for seq in range(count.count):
            item = None
            for _ in range(RETRIES + 1):
                self.mav.mission_request_int_send(ts, tc, seq, mavlink.MAV_MISSION_TYPE_MISSION)
                item = self._mission_msg(["MISSION_ITEM_INT", "MISSION_ACK"], RESEND_S,
                                         lambda m: m.get_type() == "MISSION_ACK" or m.seq == seq)
                if item is not None:
                    break
            if item is None:
                raise VehicleTimeout(f"mission download: item {seq} never arrived", self.texts[n_texts:])
            if item.get_type() == "MISSION_ACK":
                raise VehicleError(f"mission download failed: {enum_name('MAV_MISSION_RESULT', item.type)}",
                                   self.texts[n_texts:])
            if item.frame != mavlink.MAV_FRAME_LOCAL_NED or item.command not in _KIND_OF:
                self.mav.mission_ack_send(ts, tc, mavlink.MAV_MISSION_UNSUPPORTED, mavlink.MAV_MISSION_TYPE_MISSION)
                raise VehicleError(f"mission item {seq}: {enum_name('MAV_FRAME', item.frame)} "
                                   f"{enum_name('MAV_CMD', item.command)}: this client reads local NED waypoint, "
                                   "takeoff and land items only")
            out.append(Waypoint(item.x * 1e-4, item.y * 1e-4, float(item.z),
                                None if not math.isfinite(item.param4) else math.radians(item.param4),
                                _KIND_OF[item.command]))
        self.mav.mission_ack_send(ts, tc, mavlink.MAV_MISSION_ACCEPTED, mavlink.MAV_MISSION_TYPE_MISSION)
        return out

    def mission_clear(self) -> None:
        ts, tc = self._target()
        n_texts = len(self.texts)
        for _ in range(RETRIES + 1):
            self.mav.mission_clear_all_send(ts, tc, mavlink.MAV_MISSION_TYPE_MISSION)
            ack = self._mission_msg(["MISSION_ACK"], RESEND_S)
            if ack is not None:
                if ack.type != mavlink.MAV_MISSION_ACCEPTED:
                    self._drain_texts()
                    raise VehicleError(f"mission clear rejected: {enum_name('MAV_MISSION_RESULT', ack.type)}",
                                       self.texts[n_texts:])
                return
        raise VehicleTimeout("mission clear: no MISSION_ACK", self.texts[n_texts:])

    def mission_start(self) -> list[str]:
        """DO_SET_MODE AUTO.MISSION (4/4)."""
        return self.set_mode("mission")


# -- setpoint sources for `fly` ---------------------------------------------------------------------

def reference_plan(name: str) -> tuple[Callable[[float], object], float, str]:
    """A reference flight of ``autopilot.references`` as (setpoints(tau), duration, note): an
    airborne reference whole; one that starts on the ground between the end of its take-off and
    the start of its landing (offboard flies airborne only), re-timed to start at tau = 0."""
    from autopilot.references import REFERENCES, build_reference

    if name not in REFERENCES:
        raise BadInput(f"unknown reference {name!r}; references: {', '.join(REFERENCES)}")
    ref = build_reference(name)
    if ref.airborne:
        return ref.trajectory, float(ref.duration), f"{name}: {ref.duration:g} s"
    wps = getattr(ref.trajectory.position, "waypoints", None)
    ground = float(ref.start_position[2])
    air = [t for t, p in (wps or ()) if ground - p[2] > 0.3]
    if not air or max(air) <= min(air):
        raise BadInput(f"reference {name!r} has no airborne part to fly offboard")
    t_a, t_b = min(air), max(air)
    traj = ref.trajectory
    return (lambda tau: traj(t_a + tau)), t_b - t_a, f"{name}: its airborne part, {t_a:g}-{t_b:g} s"


class CsvPlan:
    """Setpoints from rows (t, n, e, d[, yaw[, roll, pitch]]) (s, m, rad): position linear
    between rows with the segment's velocity as feed-forward; the Euler angles linear too (yaw
    unwrapped), with the matching body rates. Times start at tau = 0 (the first row's t)."""

    def __init__(self, rows: np.ndarray):
        rows = np.asarray(rows, float)
        if rows.ndim != 2 or rows.shape[0] < 2 or rows.shape[1] not in (4, 5, 7):
            raise BadInput("a flight file needs >= 2 rows of t,n,e,d[,yaw_deg[,roll_deg,pitch_deg]]")
        if not np.all(np.isfinite(rows)):
            raise BadInput("a flight file holds NaN or infinite values")
        t = rows[:, 0] - rows[0, 0]
        if np.any(np.diff(t) <= 0):
            raise BadInput("flight file times must be strictly increasing")
        self.t = t
        self.p = rows[:, 1:4]
        self.has_att = rows.shape[1] >= 5
        self.eul = np.zeros((len(t), 3))
        if self.has_att:
            self.eul[:, 2] = np.unwrap(rows[:, 4])
        if rows.shape[1] == 7:
            self.eul[:, 0], self.eul[:, 1] = rows[:, 5], rows[:, 6]
        self.duration = float(t[-1])

    def __call__(self, tau: float) -> Sample:
        t = self.t
        k = int(np.clip(np.searchsorted(t, tau, side="right") - 1, 0, len(t) - 2))
        dt = t[k + 1] - t[k]
        s = min(1.0, max(0.0, (tau - t[k]) / dt))
        moving = tau < t[-1]
        vel = (self.p[k + 1] - self.p[k]) / dt if moving else np.zeros(3)
        pos = self.p[k] + s * (self.p[k + 1] - self.p[k])
        if not self.has_att:
            return Sample(pos, vel, np.zeros(3))
        rate = (self.eul[k + 1] - self.eul[k]) / dt if moving else np.zeros(3)
        roll, pitch, yaw = self.eul[k] + s * (self.eul[k + 1] - self.eul[k])
        dr, dp, dy = rate
        # Z-Y-X Euler rates -> body rates
        w = np.array([dr - dy * math.sin(pitch),
                      dp * math.cos(roll) + dy * math.cos(pitch) * math.sin(roll),
                      -dp * math.sin(roll) + dy * math.cos(pitch) * math.cos(roll)])
        return Sample(pos, vel, np.zeros(3), euler_to_rot(roll, pitch, yaw), w)
