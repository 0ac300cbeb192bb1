"""The ground station's MAVLink link: one pymavlink connection to one PX4-dialect vehicle.

The one module of ``gcs`` that imports pymavlink (``tests/test_architecture.py``): the other
client modules take MAVLink names from :mod:`autopilot.mavlink.dialect` and PX4 numbers from
:mod:`autopilot.mavlink.px4`.

:class:`Link` is background-free: nothing runs unless the caller waits. Every wait
(:meth:`Link.recv`, :meth:`Link.pump`, :meth:`Link.wait_until`) reads the link, keeps the latest
HEARTBEAT, position, attitude, landed state and the STATUSTEXTs (:meth:`Link._track`), sends the
GCS heartbeat at 1 Hz and calls the active setpoint stream (``_streamer``, set by
:mod:`gcs.offboard`), so a stream never stalls while a command waits for its ACK.

Clocks: the GCS waits on the wall clock (``timeout``: how long the link may stay silent) and
paces on the vehicle's simulation time (the telemetry's ``time_boot_ms``, :attr:`Link.sim_time`).
"""

from __future__ import annotations

import math
import os
import select
import struct
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Self

import numpy as np

os.environ.setdefault("MAVLINK20", "1")          # PX4 speaks MAVLink 2; pymavlink reads this at set_dialect
from pymavlink import mavutil

from autopilot.mavlink import px4
from autopilot.mavlink.dialect import mavlink
from autopilot.rotation import euler_to_rot, quat_to_rot, rot_to_euler
from params.errors import BadInput, TiltsitlError

DEFAULT_URL = "udpin:0.0.0.0:14550"
GCS_SYSTEM, GCS_COMPONENT = 255, 190
RESEND_S = 0.5                 #: the first re-send period of every request (MAVSDK's 0.5 s)
RETRIES = 6                    #: re-sends after the first send
BACKOFF = 1.5                  #: each wait is 1.5 times the last ...
MAX_RESEND_S = 2.0             #: ... up to 2 s
#: the waits for an answer before each re-send: 0.5, 0.75, 1.1, 1.7, 2, 2, 2 s (10 s in all).
#: A lossy link (30 % each way: a round trip fails one time in two) is outlasted 99 times in
#: 100 by 7 sends; a dead one is given up on after 10 s, naming the request.
RESEND_PERIODS = tuple(min(RESEND_S * BACKOFF ** k, MAX_RESEND_S) for k in range(RETRIES + 1))

#: the command line's mode names -> PX4 (main mode, sub mode) (numbers: ``autopilot.mavlink.px4``)
MODES = {"hold": px4.PX4_MODES["AUTO.LOITER"], "takeoff": px4.PX4_MODES["AUTO.TAKEOFF"],
         "land": px4.PX4_MODES["AUTO.LAND"], "mission": px4.PX4_MODES["AUTO.MISSION"],
         "offboard": px4.PX4_MODES["OFFBOARD"], "rtl": px4.PX4_MODES["AUTO.RTL"],
         "posctl": px4.PX4_MODES["POSCTL"], "altctl": px4.PX4_MODES["ALTCTL"]}
_MODE_NAMES = {v: k for k, v in MODES.items()}

#: the telemetry messages that carry the vehicle's pose (and its time)
TELEMETRY = ("LOCAL_POSITION_NED", "ATTITUDE", "ATTITUDE_QUATERNION")
#: s of the vehicle's time :meth:`Link.status` waits for EXTENDED_SYS_STATE after the pose: two
#: periods of its stream (1 Hz, PX4's on a normal link), one of them lost
LANDED_WAIT_S = 2.0
_LANDED = {mavlink.MAV_LANDED_STATE_UNDEFINED: "undefined", mavlink.MAV_LANDED_STATE_ON_GROUND: "on_ground",
           mavlink.MAV_LANDED_STATE_IN_AIR: "in_air", mavlink.MAV_LANDED_STATE_TAKEOFF: "takeoff",
           mavlink.MAV_LANDED_STATE_LANDING: "landing"}
_URL_PREFIXES = ("udpin:", "udpout:", "udp:", "tcp:", "tcpin:", "/dev/")


# -- errors -------------------------------------------------------------------------------------
# (a value the client refuses before sending anything, CLI exit 2, is ``params.errors.BadInput``)

class VehicleError(TiltsitlError):
    """The vehicle refused or failed a request (CLI exit 1)."""

    def __init__(self, message: str, texts: Sequence[str] = ()):
        self.texts = list(texts)
        counts: dict[str, int] = {}
        for t in self.texts:                     # a text repeated per rejected message: once, counted
            counts[t] = counts.get(t, 0) + 1
        super().__init__(message + "".join(f"; vehicle: {t!r}" + (f" (x{n})" if n > 1 else "")
                                           for t, n in counts.items()))


class TargetRejected(VehicleError):
    """The vehicle rejected a streamed setpoint (its STATUSTEXT gives the reason); the stream is
    stopped and the vehicle holds."""


class Rejected(VehicleError):
    """A command answered with a MAV_RESULT other than ACCEPTED."""

    def __init__(self, what: str, result: int, texts: Sequence[str] = ()):
        self.result = result
        super().__init__(f"{what} rejected: {enum_name('MAV_RESULT', result)}", texts)


class VehicleTimeout(VehicleError):
    """No (or no expected) answer in time (CLI exit 3)."""


def enum_name(enum: str, value: int) -> str:
    """``MAV_RESULT_DENIED``-style name of a MAVLink enum value (``MAV_RESULT 9`` if unknown)."""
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


# -- the link -----------------------------------------------------------------------------------

class Link:
    """One MAVLink connection to a PX4-dialect vehicle (the GCS is system 255/190): receiving,
    tracking the vehicle's state, the GCS heartbeat."""

    def __init__(self, url: str = DEFAULT_URL, timeout: float = 10.0, sysid: int | None = None,
                 signing_key: bytes | None = None):
        """``sysid``: talk to that vehicle only (several share the GCS port 14550, PX4's multi-
        vehicle SITL); None: the first autopilot heard. ``signing_key``: MAVLink 2 signing with
        this 32-byte secret (pymavlink's): every frame sent is signed, frames that are not signed
        with it are not read."""
        if not (math.isfinite(timeout) and timeout > 0):
            raise BadInput(f"timeout must be positive, got {timeout!r}")
        if sysid is not None and not 1 <= sysid <= 254:
            raise BadInput(f"system id must be in [1, 254], got {sysid!r}")
        if not url.startswith(_URL_PREFIXES):
            raise BadInput(f"unsupported URL {url!r} (udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT)")
        self.url = url
        self.timeout = float(timeout)
        try:
            self.conn = mavutil.mavlink_connection(url, source_system=GCS_SYSTEM, source_component=GCS_COMPONENT,
                                                   dialect="common")
        except ValueError as exc:
            raise BadInput(f"bad URL {url!r}: {exc}") from None
        self.mav = self.conn.mav
        if signing_key is not None:
            if len(signing_key) != 32:
                raise BadInput(f"a MAVLink 2 signing key is 32 bytes, got {len(signing_key)}")
            self.conn.setup_signing(bytes(signing_key), sign_outgoing=True)
        self.sysid: int | None = sysid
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
        self._assembler = px4.TextAssembler()     # chunked STATUSTEXTs back into their texts
        self.sim_time_ms: int | None = None
        self.capabilities: int | None = None     # AUTOPILOT_VERSION.capabilities, once received
        self.mission_current = None              # MISSION_CURRENT (seq, total, mission_state)
        self.home = None                         # HOME_POSITION, the last received
        self.on_message: Callable | None = None          # called with every tracked message
        self._streamer: Callable[[], None] | None = None  # the active setpoint stream (gcs.offboard)
        self._next_gcs_hb = 0.0
        self._next_gcs_hb_sim = 0
        self._t0 = time.monotonic()

    # -- connection ---------------------------------------------------------------------------
    @classmethod
    def connect(cls, url: str = DEFAULT_URL, timeout: float = 10.0, **kw) -> Self:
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
            who = "vehicle" if self.compid is not None or self.sysid is None else f"system {self.sysid}"
            raise VehicleTimeout(f"no {who} heartbeat on {self.url} within {t:g} s")
        return self.heartbeat

    def close(self) -> None:
        self._streamer = None
        try:
            self.conn.close()
        except OSError:
            pass

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _target(self) -> tuple[int, int]:
        return (self.sysid or 1), (self.compid or 1)

    # -- receiving ------------------------------------------------------------------------------
    def _track(self, m) -> bool:
        """Keep the state a message carries; False for messages not from our vehicle."""
        kind = m.get_type()
        if kind == "BAD_DATA":
            return False
        src = m.get_srcSystem()
        if self.compid is None:
            if (kind != "HEARTBEAT" or m.autopilot == mavlink.MAV_AUTOPILOT_INVALID or src == GCS_SYSTEM
                    or (self.sysid is not None and src != self.sysid)):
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
            text = self._assembler.add(m.get_srcSystem(), m.text, getattr(m, "id", 0) or 0,
                                       getattr(m, "chunk_seq", 0) or 0)
            if text is not None:
                self.texts.append(text)
        elif kind == "AUTOPILOT_VERSION":
            self.capabilities = int(m.capabilities)
        elif kind == "MISSION_CURRENT":
            self.mission_current = m
        elif kind == "HOME_POSITION":
            self.home = m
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
            # link-loss failsafe counts its own time (in lockstep faster than the wall clock)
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
        return px4.split_custom_mode(self.heartbeat.custom_mode if self.heartbeat is not None else 0)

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
            m = self.quaternion_msg
            q = np.array([m.q1, m.q2, m.q3, m.q4], dtype=float)
            return quat_to_rot(q / np.linalg.norm(q))      # the wire's float32 quaternion, re-normalized
        a = self.attitude_msg
        return None if a is None else euler_to_rot(a.roll, a.pitch, a.yaw)

    @property
    def euler(self) -> tuple[float, float, float] | None:
        r = self.rotation
        return None if r is None else tuple(float(x) for x in rot_to_euler(r))

    @property
    def landed_state(self) -> str | None:
        s = self.extended_state
        return None if s is None else _LANDED.get(s.landed_state, str(s.landed_state))

    def wait_state(self) -> None:
        """Wait for the first position and attitude (the vehicle sends them once its estimator runs)."""
        self.wait_until(lambda: self.local_position is not None and self.rotation is not None
                        and self.heartbeat is not None, "waiting for telemetry")

    @property
    def ready(self) -> bool:
        """The vehicle's pre-arm checks pass (SYS_STATUS health bit ``MAV_SYS_STATUS_PREARM_CHECK``,
        what QGroundControl shows as "Ready To Fly" and MAVSDK as ``health().is_armable``)."""
        s = self.sys_status
        return s is not None and bool(s.onboard_control_sensors_health & mavlink.MAV_SYS_STATUS_PREARM_CHECK)

    def wait_ready(self, max_time: float | None = 60.0) -> None:
        """Wait until :attr:`ready` (the estimator has converged): a script that arms at once
        after connecting would otherwise be refused. Fails after ``max_time`` s of the vehicle's
        time, or when the link is silent for ``timeout`` s of wall time."""
        self.wait_until(lambda: self.ready, "waiting for the pre-arm checks", max_time)

    def status(self) -> Status:
        """Armed, mode, position, attitude, landed state: each field once the vehicle has sent it
        (waits for the first telemetry, then up to :data:`LANDED_WAIT_S` of the vehicle's time for
        EXTENDED_SYS_STATE; None only for what it does not send)."""
        if self.heartbeat is None:
            self.wait_heartbeat()
        try:
            self.wait_state()
            if self.extended_state is None:
                self.wait_until(lambda: self.extended_state is not None, "waiting for the landed state",
                                LANDED_WAIT_S)
        except VehicleTimeout:
            pass                         # report what is known
        return Status(self.armed, self.mode, self.px4_mode, self.position, self.velocity, self.euler,
                      self.landed_state, self.sim_time, list(self.texts))


def tlog_messages(path: str | os.PathLike, sysid: int | None = None) -> tuple[list, int]:
    """The messages of one vehicle in a telemetry log (.tlog: 8-byte big-endian microsecond
    stamps, then MAVLink frames; pymavlink's reader), in order, and its system id: ``sysid``, or
    the first autopilot whose HEARTBEAT the log holds. BadInput for a file that holds no
    MAVLink, or no message of that vehicle."""
    conn = mavutil.mavlink_connection(str(path), dialect="common", robust_parsing=True)
    out, seen = [], 0
    try:
        while True:
            try:
                m = conn.recv_msg()
            except (ValueError, struct.error) as exc:        # pymavlink on a file that is not a tlog
                raise BadInput(f"{path}: not a readable .tlog ({exc})") from None
            if m is None:
                break
            if m.get_type() == "BAD_DATA":
                continue
            seen += 1
            src = m.get_srcSystem()
            if sysid is None:
                if (m.get_type() != "HEARTBEAT" or src == 255
                        or m.autopilot == mavutil.mavlink.MAV_AUTOPILOT_INVALID):
                    continue
                sysid = src
            if src == sysid:
                out.append(m)
    finally:
        conn.close()
    if not seen:
        raise BadInput(f"{path}: no MAVLink message in it (not a .tlog?)")
    if not out:
        raise BadInput(f"{path}: no message of " + ("an autopilot" if sysid is None else f"system {sysid}"))
    return out, sysid
