"""Live MAVLink telemetry into a Rerun recording: the vehicle in 3D and the thesis' time series.

``TelemetryRecorder(airframe, recording)`` consumes pymavlink messages (``handle``), buffers them
and sends them in batches (``flush``, automatic every ``batch_s`` of sim time, and at
``close``): scalar series with one ``send_columns`` call per entity and batch, the 3D entities
at most ~50 Hz of sim time. It never logs one sample at a time and never changes the
recording's time cursor. A sample's time is the message's SIMULATION time (``time_boot_ms`` or
``time_usec``); messages without one (HEARTBEAT, STATUSTEXT) take the latest time seen.

Entities (timeline ``sim_time``, a duration in seconds; world NED, body FRD, SI; degrees only
where a name says ``_deg``):

- ``world`` (static): NED view coordinates (``RIGHT_HAND_Z_DOWN``);
- ``world/vehicle``: Transform3D, estimated position (LOCAL_POSITION_NED) and attitude
  (ATTITUDE_QUATERNION, body FRD -> NED), <= 50 Hz;
- ``world/vehicle/body`` (static): FRD view coordinates and a box; ``world/vehicle/arms``
  (static): line strips from the CG to each rotor position, from the airframe;
- ``world/vehicle/thrust``: Arrows3D, one arrow per rotor (``n_rotors`` instances per row),
  origin at the rotor position (body frame), along the rotor's thrust force direction
  ``t_i = cos(a) t0 + sin(a) e`` (t0 = ``thrust_axis``, e = ``lateral_axis``, a = the tilt
  command of ACTUATOR_OUTPUT_STATUS), length ``Kt Omega^2 * thrust_scale_m_per_n`` (hover
  thrust ~0.3 m), <= 50 Hz;
- ``world/path``, ``world/setpoint_path``: line strips of the estimated and the setpoint
  (POSITION_TARGET_LOCAL_NED) positions so far, re-logged whole at each flush (thinned to at
  most ``max_path_points`` points);
- ``world/setpoint``: Transform3D "ghost" at the setpoint position with the desired attitude
  (ATTITUDE_TARGET), <= 50 Hz, with a translucent box ``world/setpoint/body`` (static);
- scalar series, at the received rate: ``telemetry/position/{n,e,d}`` (m) and beside them
  ``telemetry/position/{n,e,d}_setpoint`` (POSITION_TARGET_LOCAL_NED),
  ``telemetry/position_error_m`` (|estimate - setpoint|, the latest setpoint at or before the
  estimate's time), ``telemetry/attitude_deg/{roll,pitch,yaw}`` (Z-Y-X Euler angles of the
  estimate; ``..._setpoint`` from ATTITUDE_TARGET beside them), ``telemetry/attitude_error_deg``
  (rotation angle of R_d^T R, latest target at or before), ``telemetry/throttle_pct/m{i}``,
  ``telemetry/tilt_deg/m{i}`` (tilting rotors only), ``telemetry/rotor_speed_rad_s/m{i}``,
  with i the 1-based rotor index of the airframe;
- ``events``: TextLog of STATUSTEXT and of arming and (PX4) mode changes from HEARTBEAT.

A message type that never arrives gives no entity; a NaN field is skipped (a series loses that
sample; a 3D entity skips the sample, or keeps the rotor's previous speed/tilt); unknown message
types are ignored. Pairs (pose, ghost, errors, arrows) are matched by time, not arrival order:
a sample waits (at most ``_HOLD_S`` of sim time) for its partner of the same tick.

Rotor speeds Omega come from ACTUATOR_OUTPUT_STATUS ``actuator[R+T:2R+T]`` (rad/s, present when
``active >= 2R+T`` for R rotors and T tilts; ``actuator[0:R]`` is the throttle in %,
``[R:R+T]`` the tilt commands in rad) or from ESC_STATUS ``rpm`` (id 291: not in the ``common``
dialect bundled with pymavlink 2.4.50; matched by type name and fields, so any dialect that
defines it works); whichever gives speeds first is the source, the other is then ignored.
ATTITUDE (Euler) stands in for the attitude only when no ATTITUDE_QUATERNION has arrived.

``default_blueprint(airframe)`` lays out the 3D view, the time-series views and the event log;
at ``close`` the recorder sends it again fitted to the flight (the 3D eye framing the path, the
actuator axes on their range while armed: ``TelemetryRecorder.blueprint``). A file recording is
sent in batches of ``FILE_BATCH_S`` (one chunk per entity and batch), so it opens at once;
``record_messages(messages, airframe, path)`` writes an ``.rrd`` with it embedded.
"""

from __future__ import annotations

import math
import threading
from bisect import bisect_right
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from autopilot.mavlink.px4 import ATTITUDE_IGNORE, POS_IGNORE, mode_name
from autopilot.mavlink.wire import all_finite
from autopilot.rotation import euler_to_quats, quat_angle, quats_to_euler
from params import load_airframe
from params.airframe import Airframe

TIMELINE = "sim_time"
POSE_PERIOD_S = 1.0 / 50.0          #: 3D entities at most this often (sim time)
_PERIOD_TOL = 0.25                  #: fraction of the period tolerated as timestamp jitter
_HOLD_S = 0.25                      #: how long a sample waits for its same-tick partner
HOVER_ARROW_M = 0.3                 #: arrow length of a rotor's share of the weight
FILE_BATCH_S = 600.0                #: a recording to a file is sent in batches this long (sim time):
                                    #: one chunk per entity and batch, <= 100 chunks for the demo
_AXIS_COLORS = {"n": (220, 60, 60), "e": (60, 170, 60), "d": (60, 110, 230),
                "roll": (220, 60, 60), "pitch": (60, 170, 60), "yaw": (60, 110, 230)}
#: one colour per rotor, the same in every view (the view names give the key: no legend over the data)
_ROTOR_COLORS = ((220, 60, 60), (60, 170, 60), (60, 110, 230), (230, 150, 20), (150, 70, 200), (20, 170, 180),
                 (120, 120, 120), (200, 90, 150))
_ROTOR_COLOR_NAMES = ("red", "green", "blue", "orange", "purple", "teal", "grey", "pink")

# common.xml values, here without pymavlink (this module reads messages, it never encodes one)
_SAFETY_ARMED = 128                 # MAV_MODE_FLAG_SAFETY_ARMED
_MAV_TYPE_GCS = 6
_MAV_AUTOPILOT_INVALID = 8
_RPM_TO_RAD_S = 2.0 * math.pi / 60.0

_AIRBORNE_M = 0.1                   #: above this height the vehicle counts as in the air
#: series groups whose y axis is set to their range while armed and in the air (the zeros on
#: the ground stay outside)
_IN_AIR_RANGE = ("telemetry/throttle_pct", "telemetry/rotor_speed_rad_s", "telemetry/tilt_deg")

_SEVERITY_LEVEL = {0: "CRITICAL", 1: "CRITICAL", 2: "CRITICAL", 3: "ERROR", 4: "WARN", 5: "INFO",
                   6: "INFO", 7: "DEBUG"}

_EST_COLOR = (80, 160, 255)
_SP_COLOR = (255, 160, 0)
_GHOST_COLOR = (255, 160, 0, 70)
_BODY_COLOR = (200, 200, 200)
_ARM_COLOR = (150, 150, 150)
_THRUST_COLOR = (230, 60, 60)


# --------------------------------------------------------------------------------------------
# Pure helpers (quaternions w, x, y, z; body FRD -> world NED; the maths: autopilot.rotation)
# --------------------------------------------------------------------------------------------


def thrust_directions(airframe: Airframe, tilt_rad: Any) -> np.ndarray:
    """Unit thrust force directions (n_rotors, 3) in body FRD; ``tilt_rad`` per tilting rotor
    (``airframe.tilting_rotors`` order): ``t_i = cos(a) t0 + sin(a) e``."""
    tilts = np.zeros(airframe.n_rotors)
    tilts[list(airframe.tilting_rotors)] = np.asarray(tilt_rad, dtype=float).reshape(-1)[:airframe.n_tilts]
    return np.array([r.thrust_direction(float(a)) for r, a in zip(airframe.rotors, tilts)])


def thrust_scale_m_per_n(airframe: Airframe) -> float:
    """Arrow length per newton: a rotor's share of the weight is drawn ``HOVER_ARROW_M`` long."""
    return HOVER_ARROW_M / (airframe.weight_n / airframe.n_rotors)


def thrust_vectors(airframe: Airframe, speed_rad_s: Any, tilt_rad: Any,
                   scale_m_per_n: float | None = None) -> np.ndarray:
    """Arrow vectors (n_rotors, 3), body FRD: ``Kt Omega^2 t_i`` times the length scale."""
    scale = thrust_scale_m_per_n(airframe) if scale_m_per_n is None else scale_m_per_n
    kt = np.array([r.thrust_coef_n_s2 for r in airframe.rotors])
    omega = np.asarray(speed_rad_s, dtype=float)
    return (scale * kt * omega * omega)[:, None] * thrust_directions(airframe, tilt_rad)



# --------------------------------------------------------------------------------------------
# Buffers
# --------------------------------------------------------------------------------------------


class _History:
    """Time-sorted samples of one signal (usually appended in order): latest-at look-ups."""

    def __init__(self) -> None:
        self.t: list[float] = []
        self.v: list[Any] = []

    def add(self, t: float, v: Any) -> None:
        if not self.t or t >= self.t[-1]:
            self.t.append(t)
            self.v.append(v)
        else:
            k = bisect_right(self.t, t)
            self.t.insert(k, t)
            self.v.insert(k, v)

    @property
    def last_t(self) -> float:
        return self.t[-1] if self.t else -math.inf

    def at(self, t: float, after_ok: bool = False) -> Any:
        """The latest value at or before ``t``; else the first after it if ``after_ok``; else None."""
        k = bisect_right(self.t, t)
        if k:
            return self.v[k - 1]
        return self.v[0] if after_ok and self.v else None

    def trim(self, t: float) -> None:
        """Forget what no look-up at or after ``t`` needs (keeps the last sample before ``t``)."""
        k = bisect_right(self.t, t) - 1
        if k > 0:
            del self.t[:k]
            del self.v[:k]


class _Decimator:
    """Keeps a sample when it is at least ~one period away (sim time) from the last kept one."""

    def __init__(self, period_s: float) -> None:
        self.min_dt = period_s * (1.0 - _PERIOD_TOL)
        self.last = -math.inf

    def keep(self, t: float) -> bool:
        if abs(t - self.last) >= self.min_dt:
            self.last = t
            return True
        return False


class PathLine:
    """A growing polyline, thinned by halving (and doubling its stride) past ``max_points``."""

    def __init__(self, max_points: int) -> None:
        self.max_points = max(4, int(max_points))
        self.points: list[tuple[float, float, float]] = []
        self.stride = 1
        self._count = 0
        self.t_last = -math.inf
        self.dirty = False

    def add(self, t: float, p: tuple[float, float, float]) -> None:
        self._count += 1
        self.t_last = max(self.t_last, t)
        self.dirty = True
        if (self._count - 1) % self.stride:
            return
        self.points.append(p)
        if len(self.points) > self.max_points:
            self.points = self.points[::2]
            self.stride *= 2




class _Series:
    """Scalar samples of one entity path, sent with one ``send_columns`` per flush."""

    __slots__ = ("t", "v")

    def __init__(self) -> None:
        self.t: list[float] = []
        self.v: list[float] = []

    def add(self, t: float, v: float) -> None:
        if math.isfinite(v):
            self.t.append(t)
            self.v.append(v)


# --------------------------------------------------------------------------------------------
# The recorder
# --------------------------------------------------------------------------------------------


class TelemetryRecorder:
    """Turns the flight stack's MAVLink telemetry into Rerun entities (see the module docstring).

    ``handle`` is cheap (appends to lists); the Rerun calls happen in ``flush``, every
    ``batch_s`` of sim time. Thread-safe. One recorder records one flight (sim time from 0).
    """

    def __init__(self, airframe: Airframe, recording: rr.RecordingStream, batch_s: float = 1.0,
                 max_path_points: int = 2000) -> None:
        self.airframe = airframe
        self.recording = recording
        self.batch_s = float(batch_s)
        self._lock = threading.RLock()
        n = airframe.n_rotors
        self._n = n
        self._tilting = list(airframe.tilting_rotors)
        self._labels = [f"m{i + 1}" for i in range(n)]
        self._origins = np.array([r.position_m for r in airframe.rotors], dtype=float)
        self._scale = thrust_scale_m_per_n(airframe)

        self.message_counts: dict[str, int] = {}
        self._t_now = 0.0                 # time of the latest timed message
        self._t_max = -math.inf           # latest time seen
        self._t_flushed = -math.inf

        self._series: dict[str, _Series] = {}
        # latest-at histories (partners)
        self._att = _History()            # t -> q (w, x, y, z)
        self._att_tgt = _History()        # t -> q_d
        self._sp_pos = _History()         # t -> (x, y, z)
        self._tilt = _History()           # t -> tilt vector (n_tilts)
        # samples waiting for their partner: (t, payload)
        self._pend_pose: list[tuple[float, tuple]] = []      # estimate positions (3D, decimated)
        self._pend_poserr: list[tuple[float, tuple]] = []    # estimate positions (error series)
        self._pend_atterr: list[tuple[float, np.ndarray]] = []
        self._pend_ghost: list[tuple[float, tuple]] = []
        self._pend_arrows: list[tuple[float, np.ndarray]] = []
        self._pend_euler: list[tuple[float, np.ndarray]] = []   # ATTITUDE, unless quaternions come
        # ready 3D rows
        self._pose_rows: tuple[list, list, list] = ([], [], [])
        self._ghost_rows: tuple[list, list, list] = ([], [], [])
        self._arrow_rows: tuple[list, list] = ([], [])
        self._events: tuple[list, list, list] = ([], [], [])
        self._dec_pose = _Decimator(POSE_PERIOD_S)
        self._dec_ghost = _Decimator(POSE_PERIOD_S)
        self._dec_arrows = _Decimator(POSE_PERIOD_S)
        self._path = PathLine(max_path_points)
        self._sp_path = PathLine(max_path_points)
        # actuator state (a NaN field keeps the previous value)
        self._speed = np.full(n, np.nan)
        self._tilt_state = np.zeros(airframe.n_tilts)
        self._have_att_quat = False
        self._speed_source: str | None = None       # "ESC_STATUS" or "ACTUATOR_OUTPUT_STATUS"
        self._armed: bool | None = None
        self._mode: int | None = None
        self._ghost_logged = False
        self._ranges: dict[str, tuple[float, float]] = {}     # series group -> (min, max) armed, in the air
        self._airborne = False            # the estimate above _AIRBORNE_M (home at the origin)
        self._t_range = [math.inf, -math.inf]                   # first and last sample time
        self._bounds = [np.full(3, np.inf), np.full(3, -np.inf)]   # estimated positions: min, max

        self._handlers = {
            "LOCAL_POSITION_NED": self._on_local_position,
            "ATTITUDE_QUATERNION": self._on_attitude_quaternion,
            "ATTITUDE": self._on_attitude_euler,
            "POSITION_TARGET_LOCAL_NED": self._on_position_target,
            "ATTITUDE_TARGET": self._on_attitude_target,
            "ACTUATOR_OUTPUT_STATUS": self._on_actuator_outputs,
            "ESC_STATUS": self._on_esc_status,
            "HEARTBEAT": self._on_heartbeat,
            "STATUSTEXT": self._on_statustext,
        }
        self._styles = self._series_styles()
        self._log_static()

    # -- input ----------------------------------------------------------------------------------
    def handle(self, msg: Any) -> None:
        """Consume one pymavlink message; unknown types (and malformed messages) are ignored."""
        try:
            kind = msg.get_type()
        except Exception:  # noqa: BLE001 - anything that is not a message, whatever it raises
            return
        handler = self._handlers.get(kind)
        if handler is None:
            return
        with self._lock:
            try:
                handler(msg)
            except (AttributeError, TypeError, ValueError, IndexError):
                return                    # a message without the expected fields
            self.message_counts[kind] = self.message_counts.get(kind, 0) + 1
            if self._t_max - self._t_flushed >= self.batch_s:
                self.flush()

    def _time(self, seconds: float) -> float:
        self._t_now = seconds
        if math.isfinite(seconds):
            self._t_range[0] = min(self._t_range[0], seconds)
            self._t_range[1] = max(self._t_range[1], seconds)
        if seconds > self._t_max:
            self._t_max = seconds
            if self._t_flushed == -math.inf:
                self._t_flushed = seconds
        return seconds

    def _add(self, path: str, t: float, value: float) -> None:
        s = self._series.get(path)
        if s is None:
            s = self._series[path] = _Series()
        value = float(value)
        s.add(t, value)
        group = path.rsplit("/", 1)[0]
        if self._armed and self._airborne and math.isfinite(value) and group in _IN_AIR_RANGE:
            lo, hi = self._ranges.get(group, (math.inf, -math.inf))
            self._ranges[group] = (min(lo, value), max(hi, value))

    def _on_local_position(self, m) -> None:
        t = self._time(m.time_boot_ms * 1e-3)
        p = (float(m.x), float(m.y), float(m.z))
        for axis, v in zip("ned", p):
            self._add(f"telemetry/position/{axis}", t, v)
        if all_finite(*p):
            self._airborne = p[2] < -_AIRBORNE_M
            self._bounds[0] = np.minimum(self._bounds[0], p)
            self._bounds[1] = np.maximum(self._bounds[1], p)
            self._pend_poserr.append((t, p))
            if self._dec_pose.keep(t):
                self._pend_pose.append((t, p))

    def _quat(self, q) -> np.ndarray | None:
        q = np.array(q, dtype=float)
        norm = float(np.linalg.norm(q))
        if not math.isfinite(norm) or norm < 1e-6:
            return None
        return q / norm

    def _add_attitude(self, t: float, q: np.ndarray) -> None:
        self._att.add(t, q)
        for name, v in zip(("roll", "pitch", "yaw"), np.degrees(quats_to_euler(q))):
            self._add(f"telemetry/attitude_deg/{name}", t, v)
        self._pend_atterr.append((t, q))

    def _on_attitude_quaternion(self, m) -> None:
        t = self._time(m.time_boot_ms * 1e-3)
        self._have_att_quat = True
        q = self._quat((m.q1, m.q2, m.q3, m.q4))
        if q is not None:
            self._add_attitude(t, q)

    def _on_attitude_euler(self, m) -> None:
        if self._have_att_quat:
            return
        t = self._time(m.time_boot_ms * 1e-3)
        if all_finite(m.roll, m.pitch, m.yaw):
            self._pend_euler.append((t, euler_to_quats(m.roll, m.pitch, m.yaw)))

    def _on_position_target(self, m) -> None:
        t = self._time(m.time_boot_ms * 1e-3)
        p = (float(m.x), float(m.y), float(m.z))
        if int(getattr(m, "type_mask", 0)) & POS_IGNORE or not all_finite(*p):
            return
        self._sp_pos.add(t, p)
        for axis, v in zip("ned", p):
            self._add(f"telemetry/position/{axis}_setpoint", t, v)
        if self._dec_ghost.keep(t):
            self._pend_ghost.append((t, p))
            self._sp_path.add(t, p)

    def _on_attitude_target(self, m) -> None:
        t = self._time(m.time_boot_ms * 1e-3)
        if int(getattr(m, "type_mask", 0)) & ATTITUDE_IGNORE:
            return
        q = self._quat(m.q)
        if q is not None:
            self._att_tgt.add(t, q)
            for name, v in zip(("roll", "pitch", "yaw"), np.degrees(quats_to_euler(q))):
                self._add(f"telemetry/attitude_deg/{name}_setpoint", t, v)

    def _on_actuator_outputs(self, m) -> None:
        t = self._time(m.time_usec * 1e-6)
        act = m.actuator
        active = min(int(m.active), len(act))
        for i in range(min(self._n, active)):
            self._add(f"telemetry/throttle_pct/{self._labels[i]}", t, act[i])
        if self._tilting:
            for j, i in enumerate(self._tilting):
                k = self._n + j
                if k < active and math.isfinite(act[k]):
                    self._tilt_state[j] = act[k]
                    self._add(f"telemetry/tilt_deg/{self._labels[i]}", t, math.degrees(act[k]))
            self._tilt.add(t, self._tilt_state.copy())
        first = self._n + len(self._tilting)
        if active >= first + self._n and self._speed_source in (None, "ACTUATOR_OUTPUT_STATUS"):
            self._speed_source = "ACTUATOR_OUTPUT_STATUS"
            self._add_speeds(t, 0, act[first:first + self._n])

    def _on_esc_status(self, m) -> None:
        t = self._time(m.time_usec * 1e-6)
        if self._speed_source in (None, "ESC_STATUS"):
            self._speed_source = "ESC_STATUS"
            self._add_speeds(t, int(m.index), [float(r) * _RPM_TO_RAD_S for r in m.rpm])

    def _add_speeds(self, t: float, first: int, speeds_rad_s) -> None:
        """Rotor speeds of rotors ``first, first + 1, ...``; an arrow row once the last is known."""
        last = -1
        for k, w in enumerate(speeds_rad_s):
            i = first + k
            if i >= self._n:
                break
            last = i
            w = float(w)
            if math.isfinite(w):
                self._speed[i] = w
                self._add(f"telemetry/rotor_speed_rad_s/{self._labels[i]}", t, w)
        # one arrow row per tick: on the message that carries the last rotor
        if last == self._n - 1 and np.all(np.isfinite(self._speed)) and self._dec_arrows.keep(t):
            self._pend_arrows.append((t, self._speed.copy()))

    def _event(self, text: str, level: str) -> None:
        self._events[0].append(self._t_now)
        self._events[1].append(text)
        self._events[2].append(level)

    def _on_heartbeat(self, m) -> None:
        if m.type == _MAV_TYPE_GCS or m.autopilot == _MAV_AUTOPILOT_INVALID:
            return                        # another ground station, not the vehicle
        armed = bool(m.base_mode & _SAFETY_ARMED)
        if armed != self._armed:
            if self._armed is not None or armed:
                self._event("armed" if armed else "disarmed", "INFO")
            self._armed = armed
        mode = int(m.custom_mode)
        if mode != self._mode:
            self._event(f"mode {mode_name(mode)}", "INFO")
            self._mode = mode

    def _on_statustext(self, m) -> None:
        text = m.text
        if isinstance(text, (bytes, bytearray)):
            text = text.decode("utf-8", "replace")
        text = text.rstrip("\x00").strip()
        if text:
            self._event(text, _SEVERITY_LEVEL.get(int(m.severity), "INFO"))

    # -- output ---------------------------------------------------------------------------------
    def _log_static(self) -> None:
        rec = self.recording
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_DOWN, static=True)
        rec.log("world/vehicle/body", rr.ViewCoordinates.FRD, static=True)
        rec.log("world/vehicle/body", rr.Boxes3D(half_sizes=[self._body_half_sizes()], colors=[_BODY_COLOR]),
                static=True)
        rec.log("world/vehicle/arms",
                rr.LineStrips3D([[[0.0, 0.0, 0.0], list(p)] for p in self._origins], colors=[_ARM_COLOR],
                                radii=0.008, labels=self._labels),
                static=True)

    def _series_styles(self) -> dict[str, tuple[int, float]]:
        """The line colour (packed 0xRRGGBBAA) and width of each known series, sent as columns
        beside its samples (not as a static chunk per series: the file stays compact)."""
        def packed(c) -> int:
            return (int(c[0]) << 24) | (int(c[1]) << 16) | (int(c[2]) << 8) | 0xFF
        styles = {}
        for group, names in (("telemetry/position", "ned"), ("telemetry/attitude_deg", ("roll", "pitch", "yaw"))):
            for name in names:
                c = _AXIS_COLORS[name]
                styles[f"{group}/{name}"] = (packed(c), 2.0)
                styles[f"{group}/{name}_setpoint"] = (packed(tuple(int(0.55 * x + 115) for x in c)), 1.0)
        for group in ("telemetry/throttle_pct", "telemetry/tilt_deg", "telemetry/rotor_speed_rad_s"):
            for i, label in enumerate(self._labels):
                styles[f"{group}/{label}"] = (packed(_ROTOR_COLORS[i % len(_ROTOR_COLORS)]), 1.5)
        return styles

    def _body_half_sizes(self) -> list[float]:
        ext = np.max(np.abs(self._origins), axis=0) if self._n else np.zeros(3)
        return [max(0.4 * ext[0], 0.05), max(0.4 * ext[1], 0.05), 0.03]

    def _resolve(self, pending: list, partner: _History, final: bool) -> tuple[list, list]:
        """Split ``pending`` into (ready, waiting): ready once the partner has a sample at or
        after it, once it is ``_HOLD_S`` old, or at the final flush."""
        ready, waiting = [], []
        horizon = self._t_max - _HOLD_S
        for item in pending:
            t = item[0]
            (ready if final or t <= partner.last_t or t <= horizon else waiting).append(item)
        return ready, waiting

    def _resolve_all(self, final: bool) -> None:
        # Euler attitude (ATTITUDE), when no quaternion has come by the time it is due
        if self._have_att_quat:
            self._pend_euler = []
        else:
            ready, self._pend_euler = self._resolve(self._pend_euler, _History(), final)
            for t, q in ready:
                self._add_attitude(t, q)
        # pose: estimate position + attitude (nearest when none before; identity when none at all)
        ready, self._pend_pose = self._resolve(self._pend_pose, self._att, final)
        for t, p in ready:
            q = self._att.at(t, after_ok=True)
            q = np.array([1.0, 0.0, 0.0, 0.0]) if q is None else q
            self._pose_rows[0].append(t)
            self._pose_rows[1].append(p)
            self._pose_rows[2].append((q[1], q[2], q[3], q[0]))
            self._path.add(t, p)
        # position error: the latest setpoint at or before the estimate
        ready, self._pend_poserr = self._resolve(self._pend_poserr, self._sp_pos, final)
        for t, p in ready:
            sp = self._sp_pos.at(t)
            if sp is not None:
                self._add("telemetry/position_error_m", t, math.dist(p, sp))
        # attitude error: the latest target at or before the estimate
        ready, self._pend_atterr = self._resolve(self._pend_atterr, self._att_tgt, final)
        for t, q in ready:
            qd = self._att_tgt.at(t)
            if qd is not None:
                self._add("telemetry/attitude_error_deg", t, math.degrees(float(quat_angle(qd, q))))
        # ghost: setpoint position + desired attitude
        ready, self._pend_ghost = self._resolve(self._pend_ghost, self._att_tgt, final)
        for t, p in ready:
            q = self._att_tgt.at(t, after_ok=True)
            q = np.array([1.0, 0.0, 0.0, 0.0]) if q is None else q
            self._ghost_rows[0].append(t)
            self._ghost_rows[1].append(p)
            self._ghost_rows[2].append((q[1], q[2], q[3], q[0]))
        # thrust arrows: rotor speeds + tilt commands (zero tilt before any command)
        ready, self._pend_arrows = (self._resolve(self._pend_arrows, self._tilt, final) if self._tilting
                                    else (self._pend_arrows, []))
        for t, speed in ready:
            tilt = self._tilt.at(t, after_ok=True) if self._tilting else None
            tilt = np.zeros(self.airframe.n_tilts) if tilt is None else tilt
            self._arrow_rows[0].append(t)
            self._arrow_rows[1].append(thrust_vectors(self.airframe, speed, tilt, self._scale))
        # forget partner samples nobody waiting can need
        for hist, pend in ((self._att, (self._pend_pose, self._pend_atterr)),
                           (self._att_tgt, (self._pend_atterr, self._pend_ghost)),
                           (self._sp_pos, (self._pend_poserr,)),
                           (self._tilt, (self._pend_arrows,))):
            t_need = min((item[0] for lst in pend for item in lst), default=hist.last_t)
            hist.trim(t_need)

    def _send(self, path: str, times: list[float], columns) -> None:
        rr.send_columns(path, indexes=[rr.TimeColumn(TIMELINE, duration=np.asarray(times, dtype=float))],
                        columns=columns, recording=self.recording)

    def flush(self, final: bool = False) -> None:
        """Send everything buffered (samples still waiting for a same-tick partner stay, unless
        ``final``)."""
        with self._lock:
            self._resolve_all(final)
            for path, s in self._series.items():
                if s.t:
                    cols = list(rr.Scalars.columns(scalars=np.asarray(s.v, dtype=float)))
                    style = self._styles.get(path)
                    if style is not None:
                        n = len(s.t)
                        cols += list(rr.SeriesLines.columns(colors=np.full(n, style[0], dtype=np.uint32),
                                                            widths=np.full(n, style[1], dtype=np.float32)))
                    self._send(path, s.t, cols)
                    s.t, s.v = [], []
            t, p, q = self._pose_rows
            if t:
                self._send("world/vehicle", t, rr.Transform3D.columns(translation=np.asarray(p),
                                                                      quaternion=np.asarray(q)))
                self._pose_rows = ([], [], [])
            t, p, q = self._ghost_rows
            if t:
                if not self._ghost_logged:
                    self.recording.log("world/setpoint/body",
                                       rr.Boxes3D(half_sizes=[self._body_half_sizes()], colors=[_GHOST_COLOR]),
                                       static=True)
                    self._ghost_logged = True
                self._send("world/setpoint", t, rr.Transform3D.columns(translation=np.asarray(p),
                                                                       quaternion=np.asarray(q)))
                self._ghost_rows = ([], [], [])
            t, v = self._arrow_rows
            if t:
                k = len(t)
                cols = rr.Arrows3D.columns(vectors=np.concatenate(v), origins=np.tile(self._origins, (k, 1)),
                                           colors=np.tile(np.array(_THRUST_COLOR, dtype=np.uint8), (k * self._n, 1)))
                self._send("world/vehicle/thrust", t, cols.partition([self._n] * k))
                self._arrow_rows = ([], [])
            for path, line, color in (("world/path", self._path, _EST_COLOR),
                                      ("world/setpoint_path", self._sp_path, _SP_COLOR)):
                if line.dirty and len(line.points) >= 2:
                    self._send(path, [line.t_last],
                               rr.LineStrips3D.columns(strips=[np.asarray(line.points)], colors=[color]))
                    line.dirty = False
            t, text, level = self._events
            if t:
                self._send("events", t, rr.TextLog.columns(text=text, level=level))
                self._events = ([], [], [])
            self._t_flushed = self._t_max

    def close(self) -> None:
        """Send everything and the blueprint fitted to the flight (``blueprint``), then wait until
        the recording has taken it."""
        with self._lock:
            self.flush(final=True)
            rr.send_blueprint(self.blueprint(), make_active=True, make_default=True, recording=self.recording)
            self.recording.flush()

    def blueprint(self) -> rrb.Blueprint:
        """``default_blueprint`` fitted to what was recorded: the 3D eye framing the estimated path,
        the throttle, tilt and rotor-speed axes on their range while armed."""
        lo, hi = self._bounds
        bounds = (lo, hi) if np.all(np.isfinite(lo)) else None
        t_range = tuple(self._t_range) if self._t_range[0] < self._t_range[1] else None
        return default_blueprint(self.airframe, bounds, dict(self._ranges), t_range)


# --------------------------------------------------------------------------------------------
# Blueprint and the one-shot writer
# --------------------------------------------------------------------------------------------


def eye_for(bounds: tuple[np.ndarray, np.ndarray] | None) -> rrb.EyeControls3D | None:
    """An orbital eye (world NED) south-west of and above the box ``bounds`` (min, max), at a
    distance that frames it: the path seen from 35 deg above its plane, not edge-on."""
    if bounds is None:
        return None
    lo, hi = (np.asarray(b, float) for b in bounds)
    centre = 0.5 * (lo + hi)
    size = max(float(np.max(hi - lo)), 2.0)
    elev = math.radians(35.0)
    direction = np.array([-math.cos(elev) * math.sqrt(0.5), -math.cos(elev) * math.sqrt(0.5), -math.sin(elev)])
    return rrb.EyeControls3D(kind=rrb.Eye3DKind.Orbital, position=centre + 1.6 * size * direction,
                             look_target=centre, eye_up=[0.0, 0.0, -1.0])


def _y_axis(ranges: dict[str, tuple[float, float]], group: str) -> rrb.ScalarAxis | None:
    if group not in ranges:
        return None
    lo, hi = ranges[group]
    pad = max(0.08 * (hi - lo), 1e-3 * max(abs(lo), abs(hi), 1.0))
    return rrb.ScalarAxis(range=(lo - pad, hi + pad))


def default_blueprint(airframe: Airframe, bounds: tuple[np.ndarray, np.ndarray] | None = None,
                      ranges: dict[str, tuple[float, float]] | None = None,
                      t_range: tuple[float, float] | None = None) -> rrb.Blueprint:
    """The 3D view of ``world`` (left), the time series of the thesis figures with the setpoints
    beside the measured series, pale and thin, and the event log (right, a 2-column grid). No
    legend covers the data: the view names give the colour keys (every rotor has one colour in
    every view; Z-Y-X Euler angles, NED). The
    side panels are collapsed. Fitted to a flight (``TelemetryRecorder.blueprint``): ``bounds``
    (min, max of the path, m NED) aims the 3D eye; ``ranges`` fixes the y axes of the series
    groups ``_IN_AIR_RANGE`` (armed, in the air); ``t_range`` (s) is every plot's x axis, the
    whole recording."""
    ranges = ranges or {}
    axis_x = None
    if t_range is not None:
        from rerun.encodings import TimeRange, TimeRangeBoundary

        axis_x = rrb.TimeAxis(view_range=TimeRange(start=TimeRangeBoundary.absolute(seconds=float(t_range[0])),
                                                   end=TimeRangeBoundary.absolute(seconds=float(t_range[1]))))
    # short names: a view's title bar is ~45 characters wide in a 1600 px window
    rotors = " ".join(f"m{i + 1} {_ROTOR_COLOR_NAMES[i % len(_ROTOR_COLOR_NAMES)]}" for i in range(airframe.n_rotors))
    tilting = " ".join(f"m{i + 1} {_ROTOR_COLOR_NAMES[i % len(_ROTOR_COLOR_NAMES)]}" for i in airframe.tilting_rotors)

    def series(origin: str, name: str) -> rrb.TimeSeriesView:
        return rrb.TimeSeriesView(origin=origin, name=name, axis_x=axis_x,
                                  axis_y=_y_axis(ranges, origin), plot_legend=rrb.PlotLegend(visible=False))
    plots = [
        series("telemetry/position", "Position m: n red e green d blue"),
        series("telemetry/position_error_m", "Position error m"),
        series("telemetry/attitude_deg", "Attitude deg: roll red pitch green yaw blue"),
        series("telemetry/attitude_error_deg", "Attitude error deg"),
        series("telemetry/throttle_pct", f"Throttle %: {rotors}"),
        series("telemetry/rotor_speed_rad_s", f"Rotor rad/s: {rotors}"),
    ]
    if airframe.n_tilts:
        plots.append(series("telemetry/tilt_deg", f"Tilt deg: {tilting}"))
    plots.append(rrb.TextLogView(origin="events", name="Events"))
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(origin="world", name=f"{airframe.name} (NED)", eye_controls=eye_for(bounds)),
            rrb.Grid(*plots, grid_columns=2),
            column_shares=[1, 1],
        ),
        collapse_panels=True,
    )


def record_messages(messages: Iterable[Any], airframe: Airframe | str, path: str | Path,
                    application_id: str = "tiltsitl") -> dict[str, int]:
    """Write the pymavlink ``messages`` to the recording ``path`` (.rrd) with the default
    blueprint embedded; returns the count of consumed messages per type."""
    af = load_airframe(airframe) if isinstance(airframe, str) else airframe
    from gcs.rrdfile import saved

    rec = rr.RecordingStream(application_id)
    recorder = TelemetryRecorder(af, rec, batch_s=FILE_BATCH_S)
    with saved(rec, path):                    # an old recording stays whole until this one is
        for msg in messages:
            recorder.handle(msg)
        recorder.close()                      # the blueprint: fitted to the flight, at close
    return dict(recorder.message_counts)
