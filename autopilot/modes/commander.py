"""The commander: arming state, the current mode, the failsafes, and the tick.

The flight-control process calls its command methods (arm, disarm, takeoff, land, set_mode,
missions, offboard targets) with plain values parsed from MAVLink and :meth:`Commander.step`
once per control tick, which returns the setpoint to fly. Each mode is an object
(``autopilot.modes.idle`` ... ``autopilot.modes.land``); a mode command runs that mode's checks
and enters it, and ``step`` runs the failsafe checks and then the current mode's ``update``.

Failsafe checks, before the mode flies the tick:

- position loss: the position source silent for ``position_loss_s`` while flying -> ``FAILSAFE``;
- GCS link loss (PX4 COM_DL_LOSS_T / NAV_DLL_ACT): once a ground station has been heard, no
  HEARTBEAT from it for ``gcs_loss_s`` while flying -> ``HOLD``; still lost and still in that
  hold ``gcs_loss_land_s`` later -> ``RTL`` or ``LAND``: a mode chosen meanwhile is a takeover
  (``gcs_loss_action`` 0 = off, PX4's SITL default; 1 = hold only; 2 = hold then return; 3 =
  hold then land);
- low battery (PX4 BAT_LOW_THR / BAT_CRIT_THR / BAT_EMERGEN_THR, COM_LOW_BAT_ACT), from the
  battery's remaining fraction (:meth:`Commander.battery`): at the low level a warning; at the
  critical level a warning and, flying, ``LAND`` (action 2) or ``RTL`` (action 3; 1, PX4's old
  "return", acts as 3); at the emergency level ``LAND`` (actions 1-3); each level acts once (a mode chosen afterwards
  is not overridden until the next level);
- auto-disarm: ``IDLE`` for ``disarm_idle_s`` (PX4 COM_DISARM_PRFLT) without a take-off.

Every command returns a :class:`~autopilot.modes.Result`, its :class:`~autopilot.modes.Outcome`
and the reason; a repeat of a command already in effect is accepted and changes nothing (MAVSDK
re-sends commands). The MAVLink layer answers outcomes as MAV_RESULT and sends the texts of
:meth:`Commander.say` as STATUSTEXT (``autopilot.mavlink.px4`` maps the :class:`~autopilot.modes.Severity`).
"""

from __future__ import annotations

import math

import numpy as np

from autopilot.geofence import Geofence, nearest
from autopilot.modes.checks import Check, check, group_of, refusal
from autopilot.messages import Setpoint, VehicleState
from autopilot.modes.manual import ModeManual
from autopilot.modes.base import (
    LAND_ITEM,
    TRAITS,
    CommanderConfig,
    FlightMode,
    Mode,
    ModeOutput,
    Outcome,
    Result,
    Severity,
    Waypoint,
)
from autopilot.modes.hold import ModeHold
from autopilot.modes.idle import ModeIdle
from autopilot.modes.land import ModeLand
from autopilot.modes.mission import ModeMission
from autopilot.modes.offboard import AttitudeTarget, ModeOffboard, PositionTarget
from autopilot.modes.plans import Plan, start_pose, transition
from autopilot.modes.rtl import ModeRtl
from autopilot.modes.takeoff import ModeTakeoff
from autopilot.modes.trajectory import ModeTrajectory
from autopilot.rotation import euler_to_rot, rot_to_euler

FENCE_REARM_S = 1.0           #: s inside the geofence again before a new breach acts (``Commander._fence_check``)
FENCE_REARM_M = 1.0           #: m from where it breached, inside, before a new breach acts (the same check)

#: the settings of a commander made without any (the defaults of :class:`CommanderConfig`)
DEFAULT_CONFIG = CommanderConfig()


class Commander:
    """Arming state, mode, and the setpoint of the current mode."""

    def __init__(self, config: CommanderConfig = DEFAULT_CONFIG, trajectory=None, trajectory_table=None):
        """``trajectory``: the reference flight (``autopilot.references.Reference``) that the
        TRAJECTORY mode flies, or None; ``trajectory_table``: its samples precomputed on the
        control grid (``autopilot.trajectory.SampledTrajectory``), used when it starts at t = 0."""
        self.cfg = config
        self.reference = trajectory
        self.trajectory_table = trajectory_table
        self.mode = Mode.DISARMED
        self.home: np.ndarray | None = None
        self.messages: list[tuple[Severity, str]] = []  # (severity, text) for the operator (STATUSTEXT)
        self._t_entry = 0.0                           # when the current mode was entered
        self._last_sp: Setpoint | None = None         # the last setpoint flown (None on the ground)
        self._state: VehicleState | None = None
        self._t = 0.0
        self._last_position_t: float | None = None
        self.mission: tuple[Waypoint, ...] = ()
        self.mission_seq = 0                         # the current mission item
        self.events: list[tuple[str, int, int]] = []   # ("item_reached", seq, the next current seq) for the link
        self._gcs_last: float | None = None
        self._gcs_lost_at: float | None = None
        self.arming_count = 0                       # incremented at each arming (controller reset)
        self.mission_started = False                 # the mission has been started since its upload
        self.mission_finished = False                # its last item was reached (or its final landing began)
        self.battery_remaining: float | None = None  # fraction 0..1 (None: no battery reported)
        self.battery_level = 0                       # 0 ok, 1 low, 2 critical, 3 emergency (acted on)
        self.fence = Geofence()                      # the uploaded shapes (``set_fence``; limits: the config)
        self._fence_inside = True                    # inside at the last check (a breach acts once)
        self._fence_inside_since: float | None = None  # since when inside again after a breach
        self._fence_breach_at: np.ndarray | None = None   # where the last breach acted
        self.rally: tuple[np.ndarray, ...] = ()      # rally points, NED m (``set_rally``)
        # the mode objects (LAND and FAILSAFE share one, DISARMED and IDLE too)
        self._idle = ModeIdle(self)
        self._takeoff = ModeTakeoff(self)
        self._hold = ModeHold(self)
        self._offboard = ModeOffboard(self)
        self._trajectory = ModeTrajectory(self)
        self._mission = ModeMission(self)
        self._land = ModeLand(self)
        self._rtl = ModeRtl(self)
        self._posctl = ModeManual(self, Mode.POSCTL)
        self._altctl = ModeManual(self, Mode.ALTCTL)
        self.sticks = (0.0, 0.0, 0.5, 0.0)            # the last MANUAL_CONTROL: x, y, z (0..1), r
        self._sticks_t: float | None = None           # when it came
        self._sticks_lost = False                     # the stick loss acted on (once)
        self._modes: dict[Mode, FlightMode] = {
            Mode.DISARMED: self._idle, Mode.IDLE: self._idle, Mode.TAKEOFF: self._takeoff, Mode.HOLD: self._hold,
            Mode.OFFBOARD: self._offboard, Mode.TRAJECTORY: self._trajectory, Mode.MISSION: self._mission,
            Mode.LAND: self._land, Mode.FAILSAFE: self._land, Mode.RTL: self._rtl,
            Mode.POSCTL: self._posctl, Mode.ALTCTL: self._altctl,
        }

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

    def say(self, severity: Severity, text: str) -> None:
        """A text for the operator (the GCS link sends it as STATUSTEXT, over 50 bytes in MAVLink 2 chunks)."""
        self.messages.append((severity, text))

    @property
    def _ob_pos(self) -> PositionTarget | None:
        """The last offboard position target (the OFFBOARD mode's)."""
        return self._offboard.position_target

    @property
    def _ob_att(self) -> AttitudeTarget | None:
        """The last offboard attitude target (the OFFBOARD mode's)."""
        return self._offboard.attitude_target

    # -- commands --------------------------------------------------------------------------
    def arm(self, t: float, state: VehicleState | None) -> Result:
        """Arm, unless a check of the group the vehicle arms in fails (:meth:`checks`)."""
        if self.armed:
            return Result(Outcome.ACCEPTED, "already armed")
        refused = refusal(self.checks(t, state), group_of(Mode.IDLE))
        if refused is not None:
            return self._deny(refused.kind.outcome, "arming denied: " + refused.reason)
        self.home = np.array(state.position, dtype=float)
        self.arming_count += 1
        self._enter(Mode.IDLE, t, state)
        self.say(Severity.INFO, "armed")
        return Result(Outcome.ACCEPTED)

    def checks(self, t: float, state: VehicleState | None) -> list[Check]:
        """The health and arming checks failing at ``t`` (``autopilot.modes.checks``): what refuses
        an arm or a mode now, and the warnings."""
        out = []
        if state is None:
            out.append(check("estimator_not_ready"))
        elif not self.armed and not self.landed(state):
            out.append(check("not_landed"))
        if not self.sticks_fresh(t):
            out.append(check("no_manual_control", ("manual",)))
        if not self._offboard.stream_fresh(t):
            out.append(check("no_offboard_setpoints", ("offboard",)))
        if self.battery_level >= 2:
            out.append(check("battery_critical"))
        elif self.battery_level == 1:
            out.append(check("battery_low"))
        return out

    def disarm(self, t: float, force: bool = False) -> Result:
        if not self.armed:
            return Result(Outcome.ACCEPTED, "already disarmed")
        if not force and not self.landed():
            return self._deny(Outcome.DENIED, "disarming denied: not landed")
        self._disarm(t, "disarmed" + (" (forced)" if force else ""))
        return Result(Outcome.ACCEPTED)

    def takeoff(self, t: float, altitude_m: float | None = None) -> Result:
        return self._takeoff.start(t, altitude_m)

    def land(self, t: float) -> Result:
        return self._land.start(t)

    def set_mode(self, t: float, mode: Mode) -> Result:
        if mode is self.mode:
            return Result(Outcome.ACCEPTED, "already in that mode")
        start = {Mode.TAKEOFF: self.takeoff, Mode.LAND: self.land, Mode.HOLD: self._hold.start,
                 Mode.OFFBOARD: self._offboard.start, Mode.TRAJECTORY: self.start_trajectory,
                 Mode.MISSION: self.start_mission, Mode.RTL: self._rtl.start, Mode.POSCTL: self._posctl.start,
                 Mode.ALTCTL: self._altctl.start}.get(mode)
        if start is None:
            return self._deny(Outcome.UNSUPPORTED, f"mode {mode.value} cannot be selected")
        return start(t)

    def set_mission(self, t: float, items) -> Result:
        """Replace the mission (an upload or a clear); a mission being flown stops (HOLD)."""
        return self._mission.upload(t, items)

    def start_mission(self, t: float) -> Result:
        return self._mission.start(t)

    def reposition(self, t: float, position, yaw: float | None = None) -> Result:
        """Fly to ``position`` (NED m) and hold there, heading ``yaw`` (rad; None keeps it): PX4's
        MAV_CMD_DO_REPOSITION (MAVSDK's ``goto_location``), a rest-to-rest leg at MPC_XY_CRUISE in
        HOLD (AUTO.LOITER). In flight only."""
        if not all(math.isfinite(float(v)) for v in position) or (yaw is not None and not math.isfinite(yaw)):
            return self._deny(Outcome.DENIED, "reposition denied: not a position")
        if self.mode is Mode.FAILSAFE:
            return self._deny(Outcome.DENIED, "reposition denied: failsafe active")
        if not TRAITS[self.mode].flying or self._state is None:
            return self._deny(Outcome.DENIED, "reposition denied: not flying")
        c = self.cfg
        p0, r0 = start_pose(self._last_sp, self._state)
        r1 = euler_to_rot(0.0, 0.0, float(rot_to_euler(np.asarray(r0))[2]) if yaw is None else yaw)
        plan = transition(t, p0, r0, tuple(float(v) for v in position), r1, c.goto_speed, c.goto_rate,
                          c.min_transition_s)
        self._enter(Mode.HOLD, t, self._state, plan)
        n, e, d = (float(v) for v in position)
        self.say(Severity.INFO, f"repositioning to {n:.1f} m N, {e:.1f} m E, {-d:.1f} m up")
        return Result(Outcome.ACCEPTED)

    def manual_input(self, t: float, x: float, y: float, z: float, r: float) -> Result:
        """The sticks (MANUAL_CONTROL, normalised: x forward, y right, r yaw on [-1, 1], z the
        throttle on [0, 1]) at ``t``; a non-finite or out-of-range value is refused and changes
        nothing."""
        vals = (x, y, z, r)
        in_range = all(-1.0 <= v <= 1.0 for v in (x, y, r)) and 0.0 <= z <= 1.0
        if not all(math.isfinite(v) for v in vals) or not in_range:
            return self._deny(Outcome.DENIED, "manual control: sticks out of range")
        self.sticks = tuple(float(v) for v in vals)
        self._sticks_t = t
        self._sticks_lost = False
        return Result(Outcome.ACCEPTED)

    def sticks_fresh(self, t: float) -> bool:
        """Sticks heard within COM_RC_LOSS_T."""
        return self._sticks_t is not None and t - self._sticks_t <= self.cfg.rc_loss_s + 1e-9

    def set_fence(self, shapes) -> Result:
        """Replace the geofence's shapes (``autopilot.geofence.FenceShape``; an upload or a
        clear). Refused when home is known and outside the new fence (PX4 refuses such a fence
        too): nothing changes then."""
        fence = Geofence(tuple(shapes))
        if self.home is not None and fence.shapes:
            why = fence.violation(self.home, None)
            if why is not None:
                return self._deny(Outcome.DENIED, f"fence refused: home is {why}")
        self.fence = fence
        self._fence_inside = True
        return Result(Outcome.ACCEPTED)

    def set_rally(self, points) -> Result:
        """Replace the rally points (NED m): a return goes to the nearest of them and home."""
        self.rally = tuple(np.asarray(p, float) for p in points)
        return Result(Outcome.ACCEPTED)

    def return_point(self, position) -> tuple[np.ndarray, str]:
        """Where a return goes from ``position`` and what it is (``home``, ``rally point``): the
        nearest (horizontally) of home and the rally points, home on a tie (PX4's return to the
        closest safe point); the origin before home is known."""
        home = np.zeros(3) if self.home is None else np.asarray(self.home, float)
        rally = nearest(self.rally, position)
        if rally is None or (math.hypot(*(rally[:2] - np.asarray(position, float)[:2]))
                             >= math.hypot(*(home[:2] - np.asarray(position, float)[:2]))):
            return home, "home"
        return rally, "rally point"

    def start_trajectory(self, t: float, arm: bool = False, state: VehicleState | None = None,
                         clock_start: float | None = None) -> Result:
        """Fly the reference on its own clock (:meth:`ModeTrajectory.start
        <autopilot.modes.trajectory.ModeTrajectory.start>`)."""
        return self._trajectory.start(t, arm, state, clock_start)

    def offboard_position(self, t: float, position, velocity=None, acceleration=None,
                          yaw: float | None = None, t_sample: float | None = None) -> Result:
        """A position target received at ``t``; ``t_sample``: the time it is for (a stream on
        the vehicle's clock), from which a tracked target is carried forward (default ``t``)."""
        return self._offboard.set_position_target(t, position, velocity, acceleration, yaw, t_sample)

    def offboard_attitude(self, t: float, quaternion, body_rates=None, t_sample: float | None = None) -> Result:
        return self._offboard.set_attitude_target(t, quaternion, body_rates, t_sample)

    @property
    def mission_state(self) -> int:
        """MISSION_CURRENT.mission_state (MISSION_STATE: 1 no mission, 2 not started, 3 active,
        4 paused, 5 complete)."""
        if not self.mission:
            return 1
        if self.mission_finished:
            return 5
        if self.mode is Mode.MISSION or (self.mode is Mode.LAND and self.mission_started
                                         and self.mission[self.mission_seq].kind == LAND_ITEM):
            return 3
        return 4 if self.mission_started else 2

    def battery(self, t: float, remaining: float) -> None:
        """The battery's remaining fraction (0..1) at ``t``; the low-battery levels act at the
        next tick (see the module docstring)."""
        if remaining == remaining:                   # NaN: not known, ignored
            self.battery_remaining = min(1.0, max(0.0, float(remaining)))

    # -- the ground-station link ---------------------------------------------------------------
    def gcs_heartbeat(self, t: float) -> None:
        """A ground station's HEARTBEAT arrived at (simulation) time ``t``."""
        self._gcs_last = t
        if self._gcs_lost_at is not None:
            self._gcs_lost_at = None
            self.say(Severity.INFO, "ground station link regained")

    # -- the tick ---------------------------------------------------------------------------
    def step(self, t: float, state: VehicleState) -> ModeOutput:
        self._state = state
        self._t = t
        self._failsafe_checks(t, state)
        out = None
        while out is None:          # a mode that hands over returns None: the new one flies this tick
            out = self._modes[self.mode].update(t, state)
        self._last_sp = None if out.idle else out.setpoint
        return out

    # -- internals (the mode objects use _deny, _disarm, _enter, _last_sp, _state) -------------
    def _failsafe_checks(self, t: float, state: VehicleState) -> None:
        if not TRAITS[self.mode].on_ground and self.mode is not Mode.FAILSAFE and self._position_lost(t):
            self._enter(Mode.FAILSAFE, t, state)
            self.say(Severity.CRITICAL, "failsafe: position source lost, landing")
        self._gcs_link_check(t, state)
        self._battery_check(t, state)
        self._fence_check(t, state)
        self._stick_loss_check(t, state)
        if self.mode is Mode.IDLE and t - self._t_entry > self.cfg.disarm_idle_s:
            self._disarm(t, "auto-disarmed: no take-off")

    def _position_lost(self, t: float) -> bool:
        return self._last_position_t is None or t - self._last_position_t > self.cfg.position_loss_s

    def _gcs_link_check(self, t: float, state: VehicleState) -> None:
        c = self.cfg
        if c.gcs_loss_action == 0 or self._gcs_last is None:
            return
        flying = TRAITS[self.mode].flying
        if self._gcs_lost_at is None:
            if t - self._gcs_last > c.gcs_loss_s:
                self._gcs_lost_at = t
                if flying and self.mode is not Mode.HOLD:
                    self._enter(Mode.HOLD, t, state)
                # on the ground nothing holds: said as a warning, as PX4 says it (no action)
                self.say(*((Severity.CRITICAL, "ground station link lost: holding") if flying
                           else (Severity.WARNING, "ground station link lost")))
        elif (c.gcs_loss_action in (2, 3) and self.mode is Mode.HOLD
              and t - self._gcs_lost_at > c.gcs_loss_land_s):
            # from the hold only: a mode the user chose since (a command on another link, or
            # on this one before its next heartbeat) is a takeover, as PX4's failsafes allow
            if c.gcs_loss_action == 2:
                self._enter(Mode.RTL, t, state)
                self.say(Severity.CRITICAL, "ground station link lost: returning")
            else:
                self._enter(Mode.LAND, t, state)
                self.say(Severity.CRITICAL, "ground station link lost: landing")

    def _battery_check(self, t: float, state: VehicleState) -> None:
        c = self.cfg
        r = self.battery_remaining
        if r is None:
            return
        level = 3 if r <= c.battery_emergency else 2 if r <= c.battery_critical else 1 if r <= c.battery_low else 0
        if level <= self.battery_level:
            return
        self.battery_level = level
        pct = f"{100.0 * r:.0f}%"
        flying = TRAITS[self.mode].flying
        act = c.low_battery_action
        if level == 1 or act == 0 or not flying:
            self.say(Severity.WARNING if level == 1 else Severity.CRITICAL,
                     f"battery {('low', 'critical', 'emergency')[level - 1]}: {pct} remaining")
        elif level == 2 and act in (1, 3) and self.mode is not Mode.RTL:
            self._enter(Mode.RTL, t, state)
            self.say(Severity.CRITICAL, f"battery critical: {pct}, returning")
        elif level == 3 or act == 2:
            self._enter(Mode.LAND, t, state)
            self.say(Severity.CRITICAL, f"battery {'emergency' if level == 3 else 'critical'}: {pct}, landing")

    def _stick_loss_check(self, t: float, state: VehicleState) -> None:
        """No sticks for COM_RC_LOSS_T in POSCTL / ALTCTL: NAV_RCL_ACT, once (sticks centred
        meanwhile); on the ground it is said, nothing else."""
        if self.mode not in (Mode.POSCTL, Mode.ALTCTL) or self.sticks_fresh(t) or self._sticks_lost:
            return
        self._sticks_lost = True
        self.sticks = (0.0, 0.0, 0.5, 0.0)
        act = self.cfg.rc_loss_action
        on_ground = self._modes[self.mode].on_ground
        if act == 0 or on_ground:
            self.say(Severity.WARNING, "manual control lost")
        elif act == 1:
            self._enter(Mode.HOLD, t, state)
            self.say(Severity.CRITICAL, "manual control lost: holding")
        elif act == 2:
            self._enter(Mode.RTL, t, state)
            self.say(Severity.CRITICAL, "manual control lost: returning")
        else:
            self._enter(Mode.LAND, t, state)
            self.say(Severity.CRITICAL, "manual control lost: landing")

    def _fence_check(self, t: float, state: VehicleState) -> None:
        """A geofence breach acts once (``GF_ACTION``), in flight; again after coming back inside
        (:data:`FENCE_REARM_S`, :data:`FENCE_REARM_M`)."""
        c = self.cfg
        if not (self.fence.shapes or c.fence_max_horizontal_m > 0 or c.fence_max_vertical_m > 0):
            return
        if not TRAITS[self.mode].flying:
            self._fence_inside = True
            return
        why = self.fence.with_limits(c.fence_max_horizontal_m, c.fence_max_vertical_m).violation(
            state.position, self.home)
        if why is None:
            # back inside: a new breach acts only after FENCE_REARM_S inside and FENCE_REARM_M from
            # where it breached (a vehicle held at the fence's edge crosses it back and forth with
            # its estimate's noise, for seconds at a time: one breach, not many)
            near = (self._fence_breach_at is not None
                    and float(np.linalg.norm(np.asarray(state.position) - self._fence_breach_at)) < FENCE_REARM_M)
            if near:
                self._fence_inside_since = None
                return
            if self._fence_inside_since is None:
                self._fence_inside_since = t
            if t - self._fence_inside_since >= FENCE_REARM_S:
                self._fence_inside = True
            return
        self._fence_inside_since = None
        if not self._fence_inside:
            return
        self._fence_inside = False
        self._fence_breach_at = np.array(state.position, dtype=float)
        act = c.fence_action
        if act == 0:
            return
        if act == 1:
            self.say(Severity.WARNING, f"geofence breached: {why}")
        elif act == 2:                        # held here (a reposition in HOLD stops too)
            self._enter(Mode.HOLD, t, state)
            self.say(Severity.CRITICAL, f"geofence breached: {why}, holding")
        elif act == 3 and self.mode is not Mode.RTL:
            self._enter(Mode.RTL, t, state)
            self.say(Severity.CRITICAL, f"geofence breached: {why}, returning")
        elif act == 4:
            self._disarm(t, f"geofence breached: {why}, flight terminated")
        elif act == 5 and self.mode is not Mode.LAND:
            self._enter(Mode.LAND, t, state)
            self.say(Severity.CRITICAL, f"geofence breached: {why}, landing")

    def _deny(self, outcome: Outcome, reason: str) -> Result:
        self.say(Severity.WARNING, reason)
        return Result(outcome, reason)

    def _disarm(self, t: float, text: str) -> None:
        if (self.mode is Mode.LAND and self.mission_started and self.mission_seq == len(self.mission) - 1
                and self.mission[-1].kind == LAND_ITEM):
            self.mission_finished = True             # the mission's final landing is over: its item reached
            self.events.append(("item_reached", self.mission_seq, self.mission_seq))
        self._enter(Mode.DISARMED, t, self._state)
        self._last_sp = None
        self.say(Severity.INFO, text)

    def _enter(self, mode: Mode, t: float, state: VehicleState | None, plan: Plan | None = None) -> None:
        """Switch to ``mode`` (no checks: the commands and failsafes have made them)."""
        self.mode = mode
        self._t_entry = t
        self._modes[mode].enter(t, state, plan)
