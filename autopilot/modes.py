"""Flight modes: small state machines that produce setpoints (never actuator commands).

Pure logic (no sockets, no clocks: ``t`` is simulation time). The :class:`Commander` holds the
arming state and the current mode; the flight-control process calls its command methods
(arm, disarm, takeoff, land, set_mode, offboard targets) with plain values parsed from MAVLink
and :meth:`Commander.step` once per control tick, which returns the setpoint to fly.

Modes (ArduCopter ``mode.h`` / PX4 navigator style; PX4 custom-mode encoding in :data:`PX4_MODE`):

- ``DISARMED``: motors stopped.
- ``IDLE``: armed on the ground, motors at idle; auto-disarm after ``disarm_idle_s`` (PX4
  COM_DISARM_PRFLT) without a take-off.
- ``TAKEOFF``: a rest-to-rest quintic straight up to ``altitude`` above home at
  ``takeoff_speed`` peak, level at the current yaw; then ``HOLD``.
- ``HOLD``: hold the pose of the last setpoint (position, attitude) at rest (PX4 AUTO.LOITER).
- ``OFFBOARD``: fly the targets of SET_POSITION_TARGET_LOCAL_NED and SET_ATTITUDE_TARGET. A
  position-only target (velocity ignored in the type mask) is reached by a smooth rest-to-rest
  quintic at ``goto_speed`` peak, so a 5 m step is not a 5 m error; a target with velocity (and
  acceleration) is *tracked* as given (a streamed trajectory). The attitude is that of the last
  SET_ATTITUDE_TARGET (smoothly at ``goto_rate`` peak, unless body rates are given or it moves
  by less than 3 deg from the previous target - a stream - then tracked),
  or level at the position target's yaw when no attitude target came within the offboard loss
  time. Position and attitude are independent: the tilt-rotor's point. Setpoint loss for
  ``offboard_loss_s`` (PX4 COM_OF_LOSS_T) -> ``HOLD``.
- ``TRAJECTORY``: fly a reference flight (``autopilot.references``) on its own clock from the
  moment of entry; its ``armed`` schedule disarms the vehicle; at its end -> ``HOLD``.
- ``MISSION``: fly the uploaded waypoints (position + yaw, ``Waypoint``) one after the other,
  each reached by a rest-to-rest transition at ``goto_speed``; a waypoint is reached when the
  transition is over and the vehicle is within ``acceptance_radius_m``; a take-off item climbs
  first (from the ground), a land item lands; after the last waypoint -> ``HOLD``. Reached items
  are queued in ``events`` (MISSION_ITEM_REACHED).
- ``LAND``: descend at ``land_speed`` over the entry point, level at the current yaw; the land
  detector (within ``landed_alt_m`` of home, slower than ``landed_speed``) disarms after
  ``land_disarm_s``.
- ``FAILSAFE``: the position source is lost for ``position_loss_s``: land as ``LAND`` does, on
  the dead-reckoned estimate; only disarming leaves it.
- GCS link loss (PX4 COM_DL_LOSS_T / NAV_DLL_ACT): once a ground station has been heard, no
  HEARTBEAT from it for ``gcs_loss_s`` while flying -> ``HOLD``; still lost ``gcs_loss_land_s``
  later -> ``LAND`` (``gcs_loss_action`` 0 = off, 1 = hold only, 3 = hold then land).

Every command returns a :class:`Result` with a MAVLink MAV_RESULT code and the reason; a repeat
of a command already in effect is ACCEPTED and changes nothing (MAVSDK re-sends commands).
"""

from __future__ import annotations

import dataclasses
import enum
import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from autopilot.messages import Setpoint, VehicleState
from autopilot.rotation import euler_to_rot, quat_to_rot, rot_to_euler, rotation_angle
from autopilot.trajectory import (AttitudeSegments, QuinticPath, Trajectory, constant_attitude, quintic_integral,
                                  quintic_profile)

# MAV_RESULT values (MAVLink common.xml), so this module needs no MAVLink import
ACCEPTED, TEMPORARILY_REJECTED, DENIED, UNSUPPORTED, FAILED = 0, 1, 2, 3, 4
# MAV_SEVERITY values
SEV_CRITICAL, SEV_WARNING, SEV_NOTICE, SEV_INFO = 2, 4, 5, 6


class Mode(enum.Enum):
    DISARMED = "disarmed"
    IDLE = "idle"
    TAKEOFF = "takeoff"
    HOLD = "hold"
    OFFBOARD = "offboard"
    TRAJECTORY = "trajectory"
    MISSION = "mission"
    LAND = "land"
    FAILSAFE = "failsafe"


#: PX4 (main mode, sub mode) reported in HEARTBEAT.custom_mode = main << 16 | sub << 24
PX4_MODE = {
    Mode.DISARMED: (4, 3), Mode.IDLE: (4, 3), Mode.HOLD: (4, 3),        # AUTO.LOITER ("Hold")
    Mode.TAKEOFF: (4, 2), Mode.LAND: (4, 6), Mode.FAILSAFE: (4, 6),     # AUTO.TAKEOFF, AUTO.LAND
    Mode.TRAJECTORY: (4, 4), Mode.MISSION: (4, 4),                      # AUTO.MISSION
    Mode.OFFBOARD: (6, 0),
}
#: modes a GCS may select with DO_SET_MODE, by PX4 (main, sub); sub 0 = any
SELECTABLE = {(4, 3): Mode.HOLD, (4, 6): Mode.LAND, (4, 2): Mode.TAKEOFF, (4, 4): Mode.TRAJECTORY,
              (6, 0): Mode.OFFBOARD}


def px4_custom_mode(mode: Mode) -> int:
    main, sub = PX4_MODE[mode]
    return (main << 16) | (sub << 24)


@dataclass(frozen=True)
class Result:
    code: int            #: MAV_RESULT
    reason: str = ""

    @property
    def ok(self) -> bool:
        return self.code == ACCEPTED


@dataclass(frozen=True)
class CommanderConfig:
    """Mode and failsafe settings (SI)."""

    takeoff_alt_m: float = 2.5        #: take-off altitude above home (PX4 MIS_TAKEOFF_ALT)
    takeoff_speed: float = 1.0        #: m/s, peak climb speed of the take-off
    land_speed: float = 0.5           #: m/s, descent speed (PX4 MPC_LAND_SPEED)
    goto_speed: float = 1.0           #: m/s, peak speed of an offboard position step
    goto_rate: float = 0.5            #: rad/s, peak rate of an offboard attitude step
    min_transition_s: float = 1.0     #: shortest smoothing transition
    offboard_loss_s: float = 1.0      #: PX4 COM_OF_LOSS_T
    position_loss_s: float = 0.5      #: position source silent this long -> failsafe
    disarm_idle_s: float = 10.0       #: PX4 COM_DISARM_PRFLT
    land_disarm_s: float = 1.0        #: landed this long -> disarm (PX4 COM_DISARM_LAND)
    landed_alt_m: float = 0.1         #: land detector: height above home
    landed_speed: float = 0.2         #: land detector: speed
    max_tilt_target_rad: float = math.radians(80.0)   #: largest roll/pitch an offboard target may ask
    acceptance_radius_m: float = 0.2  #: a mission waypoint is reached within this distance (PX4 NAV_ACC_RAD)
    gcs_loss_s: float = 10.0          #: PX4 COM_DL_LOSS_T
    gcs_loss_land_s: float = 5.0      #: after the hold, land when still lost this long
    gcs_loss_action: int = 3          #: PX4 NAV_DLL_ACT: 0 off, 1 hold, 3 hold then land


@dataclass(frozen=True)
class ModeOutput:
    setpoint: Setpoint
    armed: bool          #: motors may spin
    idle: bool           #: armed on the ground: motors at idle, controller bypassed and reset


Plan = Callable[[float], Setpoint]
#: consecutive offboard attitude targets closer than this are a stream (tracked), farther a step
STREAM_STEP_RAD = math.radians(3.0)

WAYPOINT, TAKEOFF_ITEM, LAND_ITEM = "waypoint", "takeoff", "land"


@dataclass(frozen=True)
class Waypoint:
    """A mission item: ``kind`` waypoint / takeoff / land; ``position`` NED m (a take-off's
    altitude is -position[2] above home); ``yaw`` rad or None (keep the heading)."""

    kind: str
    position: tuple[float, float, float]
    yaw: float | None = None


def _yaw_only(r: np.ndarray) -> np.ndarray:
    return euler_to_rot(0.0, 0.0, float(rot_to_euler(r)[2]))


def transition(t0: float, p0, r0, p1, r1, speed: float, rate: float, t_min: float) -> Trajectory:
    """Rest-to-rest pose transition: a quintic in position (peak speed ``speed``: the quintic's
    peak is 1.875 d / T) and a quintic rotation (peak rate ``rate``), each at least ``t_min`` s."""
    p0 = tuple(float(v) for v in p0)
    p1 = tuple(float(v) for v in p1)
    d = math.dist(p0, p1)
    path = (QuinticPath(((t0, p0), (t0 + max(t_min, 1.875 * d / speed), p1))) if d > 1e-9
            else QuinticPath(((t0, p1),)))
    angle = rotation_angle(np.asarray(r0), np.asarray(r1))
    att = (AttitudeSegments(np.asarray(r0, float), ((t0, t0 + max(t_min, 1.875 * angle / rate), ("to", r1)),))
           if angle > 1e-9 else constant_attitude(r1))
    return Trajectory(path, att)


class Commander:
    """Arming state, mode, and the setpoint of the current mode."""

    def __init__(self, config: CommanderConfig = CommanderConfig(), trajectory=None, trajectory_table=None):
        """``trajectory``: the reference flight (``autopilot.references.Reference``) that the
        TRAJECTORY mode flies, or None; ``trajectory_table``: its samples precomputed on the
        control grid (``autopilot.trajectory.SampledTrajectory``), used when it starts at t = 0."""
        self.cfg = config
        self.reference = trajectory
        self.trajectory_table = trajectory_table
        self.mode = Mode.DISARMED
        self.home: np.ndarray | None = None
        self.messages: list[tuple[int, str]] = []     # (MAV_SEVERITY, text) for STATUSTEXT
        self._plan: Plan | None = None
        self._t_entry = 0.0
        self._last_sp: Setpoint | None = None
        self._landed_since: float | None = None
        self._state: VehicleState | None = None
        self._t = 0.0
        self._last_position_t: float | None = None
        # offboard targets
        self._ob_pos: tuple | None = None          # (t, p, v or None, a or None, yaw or None)
        self._ob_att: tuple | None = None          # (t, R, body rates or None)
        self._ob_key = None
        self._ob_att_prev = None
        self._ob_att_streaming = False
        self._ob_yaw_hold: float | None = None
        self._plan_end = 0.0
        self._traj_start = 0.0
        self.mission: tuple[Waypoint, ...] = ()
        self.mission_seq = 0                         # the current mission item
        self.events: list[tuple[str, int]] = []      # ("item_reached", seq) for the link
        self._gcs_last: float | None = None
        self._gcs_lost_at: float | None = None
        self.arming_count = 0                       # incremented at each arming (controller reset)

    # -- state the app feeds ---------------------------------------------------------------
    @property
    def armed(self) -> bool:
        return self.mode is not Mode.DISARMED

    def landed(self, s: VehicleState | None = None) -> bool:
        s = self._state if s is None else s
        if s is None:
            return True
        ground = 0.0 if self.home is None else float(self.home[2])
        return (ground - float(s.position[2]) < self.cfg.landed_alt_m
                and float(np.linalg.norm(s.velocity)) < self.cfg.landed_speed)

    def position_received(self, t: float) -> None:
        """The estimator fused a position-source sample at ``t``."""
        self._last_position_t = t

    def say(self, severity: int, text: str) -> None:
        self.messages.append((severity, text[:50]))

    # -- commands --------------------------------------------------------------------------
    def arm(self, t: float, state: VehicleState | None) -> Result:
        if self.armed:
            return Result(ACCEPTED, "already armed")
        if state is None:
            return self._deny(TEMPORARILY_REJECTED, "arming denied: estimator not ready")
        if not self.landed(state):
            return self._deny(DENIED, "arming denied: not landed")
        self.home = np.array(state.position, dtype=float)
        self.arming_count += 1
        self._enter(Mode.IDLE, t, state)
        self.say(SEV_INFO, "armed")
        return Result(ACCEPTED)

    def disarm(self, t: float, force: bool = False) -> Result:
        if not self.armed:
            return Result(ACCEPTED, "already disarmed")
        if not force and not self.landed():
            return self._deny(DENIED, "disarming denied: not landed")
        self._disarm(t, "disarmed" + (" (forced)" if force else ""))
        return Result(ACCEPTED)

    def takeoff(self, t: float, altitude_m: float | None = None) -> Result:
        alt = self.cfg.takeoff_alt_m if altitude_m is None or math.isnan(altitude_m) else float(altitude_m)
        if not (math.isfinite(alt) and 0.5 <= alt <= 100.0):
            return self._deny(DENIED, f"takeoff denied: altitude {alt:g} m not in [0.5, 100]")
        if self.mode is Mode.TAKEOFF:
            return Result(ACCEPTED, "already taking off")
        if not self.armed:
            return self._deny(DENIED, "takeoff denied: not armed")
        if self.mode is not Mode.IDLE:
            return self._deny(DENIED, f"takeoff denied: already flying ({self.mode.value})")
        s = self._state
        target = np.array([s.position[0], s.position[1], self.home[2] - alt])
        r = _yaw_only(s.rotation)
        self._enter(Mode.TAKEOFF, t, s, plan=transition(t, s.position, r, target, r, self.cfg.takeoff_speed,
                                                         1.0, self.cfg.min_transition_s))
        self.say(SEV_INFO, f"taking off to {alt:g} m")
        return Result(ACCEPTED)

    def land(self, t: float) -> Result:
        if self.mode in (Mode.LAND, Mode.FAILSAFE):
            return Result(ACCEPTED, "already landing")
        if not self.armed:
            return self._deny(DENIED, "land denied: not flying")
        if self.mode is Mode.IDLE:
            self._disarm(t, "landed: disarmed")
            return Result(ACCEPTED)
        self._enter(Mode.LAND, t, self._state)
        self.say(SEV_INFO, "landing")
        return Result(ACCEPTED)

    def set_mode(self, t: float, mode: Mode) -> Result:
        if mode is self.mode:
            return Result(ACCEPTED, "already in that mode")
        if mode is Mode.TAKEOFF:
            return self.takeoff(t)
        if mode is Mode.LAND:
            return self.land(t)
        if mode is Mode.HOLD:
            if self.mode in (Mode.DISARMED, Mode.IDLE):
                return Result(ACCEPTED, "hold on the ground")
            if self.mode is Mode.FAILSAFE:
                return self._deny(DENIED, "mode denied: failsafe active")
            self._enter(Mode.HOLD, t, self._state)
            return Result(ACCEPTED)
        if mode is Mode.OFFBOARD:
            if self._ob_pos is None or t - self._ob_pos[0] > self.cfg.offboard_loss_s:
                return self._deny(TEMPORARILY_REJECTED, "offboard denied: no position setpoint stream")
            if self.mode in (Mode.DISARMED, Mode.IDLE, Mode.FAILSAFE):
                return self._deny(DENIED, f"offboard denied in {self.mode.value}: take off first")
            self._enter(Mode.OFFBOARD, t, self._state)
            self._ob_key = None
            self._ob_yaw_hold = None
            return Result(ACCEPTED)
        if mode is Mode.TRAJECTORY:
            return self.start_trajectory(t)
        if mode is Mode.MISSION:
            return self.start_mission(t)
        return self._deny(UNSUPPORTED, f"mode {mode.value} cannot be selected")

    # -- missions ------------------------------------------------------------------------------
    def set_mission(self, t: float, items) -> Result:
        """Replace the mission (an upload or a clear); a mission being flown stops (HOLD)."""
        items = tuple(items)
        for k, w in enumerate(items):
            if w.kind not in (WAYPOINT, TAKEOFF_ITEM, LAND_ITEM):
                return self._deny(DENIED, f"mission item {k}: unknown kind {w.kind!r}")
            if not all(math.isfinite(v) for v in w.position) or (w.yaw is not None and not math.isfinite(w.yaw)):
                return self._deny(DENIED, f"mission item {k}: non-finite value")
            if w.kind == WAYPOINT and w.position[2] > (0.0 if self.home is None else float(self.home[2])):
                return self._deny(DENIED, f"mission item {k}: below the ground")
        if self.mode is Mode.MISSION:
            self._enter(Mode.HOLD, t, self._state)
            self.say(SEV_WARNING, "mission replaced: holding")
        self.mission = items
        self.mission_seq = 0
        return Result(ACCEPTED)

    def start_mission(self, t: float) -> Result:
        if not self.mission:
            return self._deny(DENIED, "mission denied: no mission uploaded")
        if not self.armed:
            return self._deny(DENIED, "mission denied: not armed")
        if self.mode is Mode.FAILSAFE:
            return self._deny(DENIED, "mission denied: failsafe active")
        seq = 0
        if self.mode is Mode.IDLE:
            if self.mission[0].kind != TAKEOFF_ITEM:
                return self._deny(DENIED, "mission denied: on the ground, the first item must be a take-off")
        else:
            while seq < len(self.mission) and self.mission[seq].kind == TAKEOFF_ITEM:
                seq += 1                          # already flying: skip the take-off items
            if seq == len(self.mission):
                return self._deny(DENIED, "mission denied: nothing to fly")
        self.mission_seq = seq
        self._enter(Mode.MISSION, t, self._state, plan=self._item_plan(t, seq))
        self.say(SEV_INFO, f"mission: item {seq}")
        return Result(ACCEPTED)

    def _item_plan(self, t: float, seq: int):
        w = self.mission[seq]
        c = self.cfg
        p0, r0 = self._start_pose(self._state)
        yaw = float(rot_to_euler(r0)[2]) if w.yaw is None else w.yaw
        r1 = euler_to_rot(0.0, 0.0, yaw)
        if w.kind == TAKEOFF_ITEM:
            target = (float(p0[0]), float(p0[1]), float(self.home[2]) - abs(w.position[2]))
            return transition(t, p0, r1, target, r1, c.takeoff_speed, c.goto_rate, c.min_transition_s)
        if w.kind == LAND_ITEM:
            return None
        return transition(t, p0, r0, w.position, r1, c.goto_speed, c.goto_rate, c.min_transition_s)

    def _mission_tick(self, t: float, state: VehicleState) -> None:
        if t < self._plan_end:
            return
        target = self._plan(t).position
        if float(np.linalg.norm(np.asarray(state.position) - target)) > self.cfg.acceptance_radius_m:
            return
        self.events.append(("item_reached", self.mission_seq))
        self._last_sp = self._plan(t)
        nxt = self.mission_seq + 1
        if nxt == len(self.mission):
            self._enter(Mode.HOLD, t, state)
            self.say(SEV_INFO, "mission complete: holding")
            return
        self.mission_seq = nxt
        if self.mission[nxt].kind == LAND_ITEM:
            self._enter(Mode.LAND, t, state)
            self.say(SEV_INFO, f"mission: item {nxt}, landing")
            return
        self._enter(Mode.MISSION, t, state, plan=self._item_plan(t, nxt))
        self.say(SEV_INFO, f"mission: item {nxt}")

    # -- the ground-station link ---------------------------------------------------------------
    def gcs_heartbeat(self, t: float) -> None:
        """A ground station's HEARTBEAT arrived at (simulation) time ``t``."""
        self._gcs_last = t
        if self._gcs_lost_at is not None:
            self._gcs_lost_at = None
            self.say(SEV_INFO, "ground station link regained")

    def _gcs_link_check(self, t: float, state: VehicleState) -> None:
        c = self.cfg
        if c.gcs_loss_action == 0 or self._gcs_last is None:
            return
        flying = self.mode not in (Mode.DISARMED, Mode.IDLE, Mode.LAND, Mode.FAILSAFE)
        if self._gcs_lost_at is None:
            if t - self._gcs_last > c.gcs_loss_s:
                self._gcs_lost_at = t
                if flying and self.mode is not Mode.HOLD:
                    self._enter(Mode.HOLD, t, state)
                self.say(SEV_CRITICAL, "ground station link lost: holding")
        elif (c.gcs_loss_action == 3 and flying and t - self._gcs_lost_at > c.gcs_loss_land_s):
            self._enter(Mode.LAND, t, state)
            self.say(SEV_CRITICAL, "ground station link lost: landing")

    def start_trajectory(self, t: float, arm: bool = False, state: VehicleState | None = None,
                         clock_start: float | None = None) -> Result:
        """Fly the reference on its own clock, which starts now or at ``clock_start`` (a batch
        run's scenario keeps the flight's clock, t = 0 at the first sample, whenever the
        estimator becomes ready). With ``arm`` (a batch run from the ground or an airborne
        start) arm first, without the landed check. ``state``: the current estimate, when no
        tick has given it yet."""
        ref = self.reference
        if state is not None:
            self._state = state
        if ref is None:
            return self._deny(DENIED, "trajectory denied: no reference flight loaded")
        s = self._state
        if s is None:
            return self._deny(TEMPORARILY_REJECTED, "trajectory denied: estimator not ready")
        if float(np.linalg.norm(np.asarray(s.position) - np.asarray(ref.start_position))) > 0.5:
            p = ref.start_position
            return self._deny(DENIED, f"trajectory denied: go to {p[0]:g} {p[1]:g} {p[2]:g} first")
        if self.mode is Mode.FAILSAFE:
            return self._deny(DENIED, "trajectory denied: failsafe active")
        if not self.armed:
            if not arm:
                return self._deny(DENIED, "trajectory denied: not armed")
            self.home = np.array([s.position[0], s.position[1], 0.0 if ref.airborne else s.position[2]])
            self.arming_count += 1
        elif self.mode is Mode.IDLE and ref.airborne:
            return self._deny(DENIED, "trajectory denied: it starts in the air")
        start = t if clock_start is None else clock_start
        self._traj_start = start
        traj = self.trajectory_table if start == 0.0 and self.trajectory_table is not None else ref.trajectory
        self._enter(Mode.TRAJECTORY, t, s, plan=lambda tt: _shifted(traj, tt, start))
        self.say(SEV_INFO, f"trajectory {ref.name}")
        return Result(ACCEPTED)

    def offboard_position(self, t: float, position, velocity=None, acceleration=None,
                          yaw: float | None = None, t_sample: float | None = None) -> Result:
        """A position target received at ``t``; ``t_sample``: the time it is for (a stream on
        the vehicle's clock), from which a tracked target is carried forward (default ``t``)."""
        vals = [*position, *(velocity if velocity is not None else ()),
                *(acceleration if acceleration is not None else ()), *(() if yaw is None else (yaw,))]
        if len(position) != 3 or not all(math.isfinite(v) for v in vals):
            return self._deny(DENIED, "position target rejected: non-finite value")
        if float(position[2]) > (0.0 if self.home is None else float(self.home[2])) + 1e-9:
            return self._deny(DENIED, "position target rejected: below the ground")
        self._ob_pos = (t, np.array(position, float), None if velocity is None else np.array(velocity, float),
                        None if acceleration is None else np.array(acceleration, float), yaw,
                        t if t_sample is None else float(t_sample))
        return Result(ACCEPTED)

    def offboard_attitude(self, t: float, quaternion, body_rates=None, t_sample: float | None = None) -> Result:
        q = np.asarray(quaternion, float)
        if q.shape != (4,) or not np.all(np.isfinite(q)) or abs(np.linalg.norm(q) - 1.0) > 1e-3 or (
                body_rates is not None and not np.all(np.isfinite(body_rates))):
            return self._deny(DENIED, "attitude target rejected: not a unit quaternion")
        r = quat_to_rot(q / np.linalg.norm(q))
        eul = rot_to_euler(r)
        if abs(eul[0]) > self.cfg.max_tilt_target_rad or abs(eul[1]) > self.cfg.max_tilt_target_rad:
            return self._deny(DENIED, "attitude target rejected: roll/pitch too large")
        ts = t if t_sample is None else float(t_sample)
        w = None if body_rates is None else np.array(body_rates, float)
        prev = self._ob_att
        wdot = np.zeros(3)
        if w is not None and prev is not None and prev[2] is not None and 0.0 < ts - prev[3] <= 0.2:
            wdot = (w - prev[2]) / (ts - prev[3])     # the stream's angular acceleration, differenced
        self._ob_att = (t, r, w, ts, wdot)
        return Result(ACCEPTED)

    # -- the tick ---------------------------------------------------------------------------
    def step(self, t: float, state: VehicleState) -> ModeOutput:
        self._state = state
        self._t = t
        c = self.cfg
        m = self.mode
        if m not in (Mode.DISARMED, Mode.IDLE, Mode.FAILSAFE) and self._position_lost(t):
            self._enter(Mode.FAILSAFE, t, state)
            self.say(SEV_CRITICAL, "failsafe: position source lost, landing")
            m = self.mode
        self._gcs_link_check(t, state)
        m = self.mode
        if m is Mode.IDLE and t - self._t_entry > c.disarm_idle_s:
            self._disarm(t, "auto-disarmed: no take-off")
            m = self.mode
        if m is Mode.OFFBOARD:
            self._offboard_replan(t)
            m = self.mode
        if m is Mode.MISSION:
            self._mission_tick(t, state)
            m = self.mode
        if m is Mode.TAKEOFF and t >= self._plan_end:
            self._last_sp = self._plan(t)          # the take-off's end point, exactly
            self._enter(Mode.HOLD, t, state)
            self.say(SEV_INFO, "take-off complete")
            m = self.mode
        if m in (Mode.LAND, Mode.FAILSAFE):
            if self.landed(state) and t - self._t_entry > 0.5:
                if self._landed_since is None:
                    self._landed_since = t
                elif t - self._landed_since >= c.land_disarm_s:
                    self._disarm(t, "landed: disarmed")
                    m = self.mode
            else:
                self._landed_since = None
        if m is Mode.DISARMED or m is Mode.IDLE:
            sp = Setpoint(t=t, position=state.position, rotation=_yaw_only(state.rotation), armed=m is Mode.IDLE)
            self._last_sp = None
            return ModeOutput(sp, armed=m is Mode.IDLE, idle=True)
        sp = self._plan(t)
        if m is Mode.TRAJECTORY:
            if not sp.armed:
                self._disarm(t, "trajectory done: disarmed")
                return ModeOutput(Setpoint(t=t, position=state.position, armed=False), armed=False, idle=True)
            if t - self._traj_start >= self.reference.duration:
                self._enter(Mode.HOLD, t, state)
                self.say(SEV_INFO, "trajectory complete: holding")
                sp = self._plan(t)
        self._last_sp = sp
        return ModeOutput(sp, armed=True, idle=False)

    # -- internals ---------------------------------------------------------------------------
    def _position_lost(self, t: float) -> bool:
        return self._last_position_t is None or t - self._last_position_t > self.cfg.position_loss_s

    def _deny(self, code: int, reason: str) -> Result:
        self.say(SEV_WARNING, reason)
        return Result(code, reason)

    def _disarm(self, t: float, text: str) -> None:
        self.mode = Mode.DISARMED
        self._plan = None
        self._last_sp = None
        self._landed_since = None
        self._t_entry = t
        self.say(SEV_INFO, text)

    def _start_pose(self, state: VehicleState) -> tuple[np.ndarray, np.ndarray]:
        """Where a new plan starts: the last setpoint's pose when it is near the vehicle (no
        jump in the setpoint), else the estimate."""
        sp = self._last_sp
        if sp is not None and float(np.linalg.norm(sp.position - state.position)) < 1.0:
            return sp.position, sp.rotation
        return np.asarray(state.position), state.rotation

    def _enter(self, mode: Mode, t: float, state: VehicleState, plan: Trajectory | Plan | None = None) -> None:
        self.mode = mode
        self._t_entry = t
        self._landed_since = None
        c = self.cfg
        if plan is None and mode in (Mode.HOLD, Mode.LAND, Mode.FAILSAFE, Mode.OFFBOARD):
            p, r = self._start_pose(state)
            if mode in (Mode.HOLD, Mode.OFFBOARD):
                plan = transition(t, p, r, p, r, 1.0, 1.0, c.min_transition_s)
            else:
                plan = _descent(t, p, r, c.land_speed, 0.3 + (0.0 if self.home is None else float(self.home[2])),
                                c.goto_rate, c.min_transition_s)
        self._plan = plan
        self._plan_end = _motion_end(plan, t)

    def _offboard_replan(self, t: float) -> None:
        c = self.cfg
        pos = self._ob_pos
        att_fresh = self._ob_att is not None and t - self._ob_att[0] <= c.offboard_loss_s
        if pos is None or (t - pos[0] > c.offboard_loss_s and not att_fresh):
            # an attitude-only stream keeps OFFBOARD (at the last position target): MAVSDK's
            # offboard plugin streams only the last setter used
            self._enter(Mode.HOLD, t, self._state)
            self.say(SEV_WARNING, "offboard setpoints lost: holding")
            return
        att = self._ob_att if self._ob_att is not None and t - self._ob_att[0] <= c.offboard_loss_s else None
        _, p, v, a, yaw, t_pos = pos
        if att is not None:
            r_target, rates = att[1], att[2]
        else:
            if yaw is not None:
                self._ob_yaw_hold = yaw
            elif self._ob_yaw_hold is None:
                # the heading to keep is taken once: re-deriving it from the last setpoint each
                # tick moved it by an ulp for some headings, which re-planned the transition
                # every tick and kept the vehicle where it was (found by the MAVProxy test)
                base = self._last_sp.rotation if self._last_sp is not None else self._state.rotation
                self._ob_yaw_hold = float(rot_to_euler(base)[2])
            r_target = euler_to_rot(0.0, 0.0, self._ob_yaw_hold)
            rates = None
        key = (p.tobytes(), None if v is None else v.tobytes(), None if a is None else a.tobytes(),
               r_target.tobytes(), None if rates is None else rates.tobytes())
        if key == self._ob_key:
            return
        self._ob_key = key
        # an attitude stream (small steps between consecutive targets) is tracked as given, a
        # step (a new pose) is reached smoothly
        prev = self._ob_att_prev
        self._ob_att_prev = r_target
        step = None if prev is None or att is None else rotation_angle(prev, r_target)
        if rates is not None:
            att_stream = True
        elif step is None or step >= STREAM_STEP_RAD:
            att_stream = False
        elif step > 1e-12:
            att_stream = True
        else:                                   # the same target again: keep how it is flown
            att_stream = self._ob_att_streaming
        self._ob_att_streaming = att_stream
        if v is not None or att_stream:
            p0, r0 = self._start_pose(self._state)
            smooth = transition(t, p0, r0, p, r_target, c.goto_speed, c.goto_rate, c.min_transition_s)
            vel = np.zeros(3) if v is None else v
            acc = np.zeros(3) if a is None else a
            w = np.zeros(3) if rates is None else rates
            t_att = att[3] if att is not None else t
            wd = att[4] if att is not None else np.zeros(3)

            def plan(tt, smooth=smooth, p=p, vel=vel, acc=acc, r=r_target, w=w, track_pos=v is not None,
                     track_att=att_stream):
                s = smooth(tt)
                if track_pos:
                    # the stream's sample, carried forward from the time it is for to now with its
                    # own velocity and acceleration (the link's latency and a 50 Hz stream under
                    # a 250 Hz loop would otherwise show as lag)
                    dt = min(max(tt - t_pos, 0.0), 0.5)
                    pos_now, vel_now, acc_now = p + vel * dt + 0.5 * acc * dt * dt, vel + acc * dt, acc
                else:
                    pos_now, vel_now, acc_now = s.position, s.velocity, s.acceleration
                r_now, w_now = r, w
                if track_att and rates is not None:
                    da = min(max(tt - t_att, 0.0), 0.5)              # carried forward too
                    r_now = r @ _rotvec(w * da + 0.5 * wd * da * da)
                    w_now = w + wd * da
                return Setpoint(t=tt, position=pos_now, velocity=vel_now, acceleration=acc_now,
                                rotation=r_now if track_att else s.rotation,
                                angular_velocity=w_now if track_att else s.angular_velocity,
                                angular_acceleration=wd if track_att else s.angular_acceleration)
            self._plan = plan
            return
        p0, r0 = self._start_pose(self._state)
        self._plan = transition(t, p0, r0, p, r_target, c.goto_speed, c.goto_rate, c.min_transition_s)


def _rotvec(v: np.ndarray) -> np.ndarray:
    """exp(hat(v)): the rotation by |v| about v (Rodrigues)."""
    angle = float(np.linalg.norm(v))
    if angle < 1e-12:
        return np.eye(3)
    k = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]]) / angle
    return np.eye(3) + math.sin(angle) * k + (1.0 - math.cos(angle)) * (k @ k)


def _motion_end(plan, t: float) -> float:
    """When a plan's motion (position and attitude) is over; ``t`` for a plan of another kind.
    The take-off hands over to HOLD and a mission leg counts as reached only then."""
    if not isinstance(plan, Trajectory):
        return t
    end = t
    if isinstance(plan.position, QuinticPath):
        end = max(end, max(w[0] for w in plan.position.waypoints))
    if isinstance(plan.attitude, AttitudeSegments) and plan.attitude.segments:
        end = max(end, max(seg[1] for seg in plan.attitude.segments))
    return end


def _shifted(traj: Trajectory, t: float, t0: float) -> Setpoint:
    """The reference at its own time t - t0, stamped with the flight's time t (a copy only when
    the stamps differ: a reference started at t0 = 0 is served as it is)."""
    sp = traj(t - t0)
    return sp if sp.t == t else dataclasses.replace(sp, t=t)


def _descent(t0: float, p0, r0, speed: float, z_floor: float, rate: float, t_min: float) -> Plan:
    """Descend at ``speed`` from ``p0`` down to ``z_floor`` (NED, below the ground so that the
    vehicle settles), levelling to the current yaw; quintic start so the velocity is smooth."""
    p0 = np.asarray(p0, float)
    level = _yaw_only(np.asarray(r0))
    att = transition(t0, p0, r0, p0, level, 1.0, rate, t_min).attitude
    t_ramp = 1.0

    def plan(t: float) -> Setpoint:
        # velocity ramps 0 -> speed over t_ramp (quintic integral), then constant
        dz = speed * quintic_integral(t, t0, t0 + t_ramp)
        prof = quintic_profile(t, t0, t0 + t_ramp)
        vz, az = speed * prof[0], speed * prof[1]
        z = p0[2] + dz
        if z >= z_floor:
            z, vz, az = z_floor, 0.0, 0.0
        r, w, wd, _ = att(t)
        return Setpoint(t=t, position=np.array([p0[0], p0[1], z]), rotation=r,
                        velocity=np.array([0.0, 0.0, vz]), acceleration=np.array([0.0, 0.0, az]),
                        angular_velocity=w, angular_acceleration=wd)
    return plan
