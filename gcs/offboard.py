"""Offboard control: position / attitude targets, the setpoint stream, goto and streamed flights.

SET_POSITION_TARGET_LOCAL_NED (+ SET_ATTITUDE_TARGET) are streamed at 20 Hz of wall time *or*
20 Hz of simulation time, whichever is faster (in lockstep 20 Hz of wall time would be ~1.5 Hz
of the vehicle's time, under its 2 Hz minimum); OFFBOARD is requested after 0.3 s of stream. A
streamed trajectory (:meth:`Offboard.stream`) sends one setpoint per telemetry time stamp
(50 Hz of simulation time), for that time. Type masks: :mod:`autopilot.mavlink.px4`.

Setpoint sources for ``tiltgcs fly``: :func:`reference_plan` (a reference flight of
``autopilot.references``) and :class:`CsvPlan` (rows of a CSV file).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np

from autopilot.mavlink.dialect import mavlink
from autopilot.mavlink.px4 import ACC_IGNORE, ATTITUDE_AND_RATES, ATTITUDE_ONLY, POSITION_ONLY, TRACKED, YAW_IGNORE
from autopilot.rotation import euler_to_rot, rot_to_euler, rot_to_quat, rotation_angle
from gcs.commands import Commands
from gcs.link import TELEMETRY, BadInput, TargetRejected, VehicleError, finite


@dataclass(frozen=True)
class Sample:
    """A streamed setpoint (what :meth:`Offboard.stream` reads; ``autopilot.messages.Setpoint``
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


class _StreamClock:
    """tau = speed * (t - t0) on the vehicle's clock, in [0, duration]; 0 until ``t0`` is set."""

    def __init__(self, duration: float, speed: float):
        self.duration, self.speed = duration, speed
        self.t0: float | None = None

    def tau(self, ms: int | None) -> float:
        if self.t0 is None:
            return 0.0
        return min(self.duration, max(0.0, self.speed * (ms * 1e-3 - self.t0)))


class _TrackingErrors:
    """The streamed flight's errors: the vehicle's pose against the setpoint for the same
    telemetry time stamp, once per time stamp (position and attitude of the same tick)."""

    def __init__(self, vehicle: Offboard, setpoints: Callable[[float], object], clock: _StreamClock,
                 offset: np.ndarray):
        self.v, self.setpoints, self.clock, self.offset = vehicle, setpoints, clock, offset
        self.pos: list[float] = []
        self.att: list[float] = []
        self._done_ms = None

    def compare(self, m) -> None:
        v = self.v
        if self.clock.t0 is None or m.get_type() not in TELEMETRY:
            return
        p = v.local_position
        a = v.quaternion_msg if v.quaternion_msg is not None else v.attitude_msg
        if p is None or a is None or p.time_boot_ms != a.time_boot_ms or p.time_boot_ms == self._done_ms:
            return
        if v.quaternion_msg is not None and v.attitude_msg is not None \
                and v.attitude_msg.time_boot_ms != p.time_boot_ms:
            return
        self._done_ms = p.time_boot_ms
        sp = self.setpoints(self.clock.tau(p.time_boot_ms))
        self.pos.append(float(np.linalg.norm(v.position - (np.asarray(sp.position) + self.offset))))
        if sp.rotation is not None:
            self.att.append(rotation_angle(v.rotation, np.asarray(sp.rotation)))

    def report(self, duration: float, final_position: np.ndarray) -> StreamReport:
        e = np.array(self.pos) if self.pos else np.array([math.nan])
        return StreamReport(len(self.pos), float(e.max()), float(np.sqrt(np.mean(e ** 2))),
                            float(max(self.att)) if self.att else math.nan, duration, final_position)


class Offboard(Commands):
    """A :class:`~gcs.commands.Commands` that flies OFFBOARD: targets, goto, streamed flights."""

    def _wall_ms(self) -> int:
        return int((time.monotonic() - self._t0) * 1000) & 0xFFFFFFFF

    def send_position_target(self, position, velocity=None, acceleration=None, yaw: float | None = None,
                             time_ms: int | None = None) -> None:
        """SET_POSITION_TARGET_LOCAL_NED: position only (reached smoothly) or with velocity (and
        acceleration) feed-forward (tracked as given)."""
        ts, tc = self._target()
        mask = POSITION_ONLY if velocity is None else TRACKED | (0 if acceleration is not None else ACC_IGNORE)
        if yaw is None:
            mask |= YAW_IGNORE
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
                                          rot_to_quat(rotation).tolist(), *w, 0.0)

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

    def _enter_offboard(self, what: str, n_texts: int) -> int:
        """With a stream running: ~0.3 s of it (vehicle or wall time, the shorter), then OFFBOARD.
        Returns the rx sequence number after the mode's ACK. A setpoint the vehicle rejects during
        the pre-stream ends it here: the vehicle never enters OFFBOARD."""
        if self.mode != "offboard":
            t_wall = time.monotonic()
            t_sim = self.sim_time

            def streamed():
                self._check_targets(what, n_texts)
                return (time.monotonic() - t_wall >= 0.3
                        or (self.sim_time is not None and t_sim is not None and self.sim_time - t_sim >= 0.3))
            self.wait_until(streamed, "offboard pre-stream")
        self.set_mode("offboard")
        return self._rx_seq

    def _check_targets(self, what: str, n_texts: int) -> None:
        """VehicleError (once, with the vehicle's reason) when it rejected a streamed setpoint."""
        for text in self.texts[n_texts:]:
            if "target rejected" in text:
                limit = " (the limit is its parameter TS_MAX_TILT)" if text.startswith("attitude") else ""
                raise TargetRejected(f"{what}: the vehicle {text}{limit}; it holds")

    def _check_offboard(self, seq: int, what: str, n_texts: int) -> None:
        self._check_targets(what, n_texts)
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
        yaw_t = float(rot_to_euler(self.rotation)[2]) if yaw is None else float(yaw)
        r_target = euler_to_rot(roll or 0.0, pitch or 0.0, yaw_t)
        with_att = roll is not None or pitch is not None
        target = np.array([n, e, d])

        def send():
            self.send_position_target(target, yaw=yaw_t if (yaw is not None or with_att) else None)
            if with_att:
                self.send_attitude_target(r_target)
        n_texts = len(self.texts)
        errs = [math.inf, math.inf]
        try:
            with self._streaming(send):
                seq = self._enter_offboard("goto", n_texts)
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
                self.wait_until(reached, f"goto {n:g} {e:g} {d:g}", max_time, types=TELEMETRY)
                if hold:
                    self.set_mode("hold")
        except TargetRejected:
            self._hold_after_rejection()
            raise
        return errs[0], errs[1]

    def _hold_after_rejection(self) -> None:
        """After a rejected setpoint stream: the vehicle holds where it is (it left or never
        entered OFFBOARD)."""
        if self.mode == "offboard":
            self.set_mode("hold")

    def _send_sample(self, sp, offset: np.ndarray, speed: float, time_ms: int | None) -> None:
        """One streamed setpoint ``sp`` (time-scaled by ``speed``), stamped with the vehicle time
        it is for: the vehicle carries it forward over the link's latency (autopilot.mavlink.gcs_link)."""
        r = sp.rotation
        yaw = float(rot_to_euler(np.asarray(r))[2]) if r is not None else None
        self.send_position_target(np.asarray(sp.position) + offset, speed * np.asarray(sp.velocity),
                                  speed ** 2 * np.asarray(sp.acceleration), yaw, time_ms=time_ms)
        if r is not None:
            w = sp.angular_velocity
            self.send_attitude_target(np.asarray(r), speed * (np.zeros(3) if w is None else np.asarray(w)),
                                      time_ms=time_ms)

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
        clock = _StreamClock(duration, speed)
        errors = _TrackingErrors(self, setpoints, clock, off)
        n_texts = len(self.texts)

        def send():
            ms = self.sim_time_ms
            self._send_sample(setpoints(clock.tau(ms)), off, speed, ms)
        try:
            with self._streaming(send, period_sim_ms=20):
                seq = self._enter_offboard("stream", n_texts)
                clock.t0 = self.sim_time
                end = clock.t0 + duration / speed
                previous = self.on_message             # e.g. a telemetry recorder: keep feeding it

                def both(m):
                    if previous is not None:
                        previous(m)
                    errors.compare(m)
                self.on_message = both

                def finished():
                    self._check_offboard(seq, "stream", n_texts)
                    return self.sim_time >= end
                try:
                    self.wait_until(finished, "stream", max_time if max_time is not None else duration / speed + 30.0,
                                    types=TELEMETRY)
                finally:
                    self.on_message = previous
                if hold:
                    self.set_mode("hold")
        except TargetRejected:
            self._hold_after_rejection()
            raise
        return errors.report(duration / speed, self.position)


    def sticks(self, rows: Sequence[tuple[float, float, float, float, float]], mode: str = "posctl",
               max_time: float | None = None) -> float:
        """Fly a stick script in ``mode`` (``posctl`` or ``altctl``): ``rows`` of (t, x, y, z, r),
        t in s of the vehicle's time from the start (the first 0), each row's sticks held until
        the next one's t and the last one's for its own line (a row at the end of the script ends
        it), x forward, y right, r yaw on [-1, 1], z the throttle on [0, 1] (PX4's MANUAL_CONTROL
        scale, x 1000). MANUAL_CONTROL is streamed every 50 ms of the vehicle's or the wall's time,
        the first 0.3 s before the mode is asked for (as MAVSDK's ``start_position_control``
        wants). Returns the vehicle seconds flown. After the script the sticks stop: the vehicle's
        stick-loss failsafe acts (NAV_RCL_ACT) unless another mode is chosen."""
        if mode not in ("posctl", "altctl"):
            raise BadInput(f"sticks: mode must be posctl or altctl, got {mode!r}")
        rows = [tuple(float(v) for v in r) for r in rows]
        if not rows or rows[0][0] != 0.0 or any(b[0] <= a[0] for a, b in zip(rows, rows[1:])):
            raise BadInput("sticks: the rows' times start at 0 and increase")
        for t, x, y, z, r in rows:
            if not all(-1.0 <= v <= 1.0 for v in (x, y, r)) or not 0.0 <= z <= 1.0:
                raise BadInput(f"sticks at t = {t:g} s: x, y, r must be in [-1, 1] and z in [0, 1]")
        end = rows[-1][0]
        self.wait_state()
        ts, tc = self._target()
        t0 = [None]

        def current():
            st = self.sim_time
            tau = 0.0 if t0[0] is None or st is None else st - t0[0]
            row = rows[0]
            for r in rows:
                if r[0] <= tau:
                    row = r
            return row

        def send():
            _, x, y, z, r = current()
            self.mav.manual_control_send(ts, int(round(x * 1000)), int(round(y * 1000)), int(round(z * 1000)),
                                         int(round(r * 1000)), 0)
        n_texts = len(self.texts)
        with self._streaming(send, period_sim_ms=50):
            start = self.sim_time
            self.wait_until(lambda: self.sim_time is not None and start is not None and self.sim_time - start >= 0.3,
                            "sticks pre-stream", types=TELEMETRY)
            self.set_mode(mode)
            t0[0] = self.sim_time
            seq = self._rx_seq                          # the mode is judged by the heartbeats after the ACK

            def finished():
                if self._hb_seq > seq and self.mode != mode:
                    raise VehicleError(f"sticks: the vehicle left {mode} (now {self.mode})", self.texts[n_texts:])
                return self.sim_time - t0[0] >= end
            self.wait_until(finished, "sticks", max_time if max_time is not None else end + 30.0, types=TELEMETRY)
        return self.sim_time - t0[0]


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
    """Setpoints from rows (t, n, e, d[, yaw[, roll, pitch]]) (s, m, rad): the flight file's
    trajectory (``autopilot.trajectory.RowTrajectory``) as streamed samples; no attitude target
    without a yaw column. Times start at tau = 0 (the first row's t)."""

    def __init__(self, rows: np.ndarray):
        from autopilot.trajectory import RowTrajectory

        try:
            self.rows = RowTrajectory(rows)
        except BadInput as exc:
            raise BadInput(str(exc).replace("a flight", "a flight file", 1)) from None
        self.duration = self.rows.duration

    def __call__(self, tau: float) -> Sample:
        pos, vel, rot, w = self.rows.sample(tau)
        return Sample(pos, vel, np.zeros(3), rot, w)
