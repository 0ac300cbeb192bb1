"""``OFFBOARD``: fly the targets of SET_POSITION_TARGET_LOCAL_NED and SET_ATTITUDE_TARGET.

A position-only target (velocity ignored in the type mask) is reached by a smooth rest-to-rest
quintic at ``goto_speed`` peak, so a 5 m step is not a 5 m error; a target with velocity (and
acceleration) is *tracked* as given (a streamed trajectory). The attitude is that of the last
SET_ATTITUDE_TARGET (smoothly at ``goto_rate`` peak, unless body rates are given or it moves
by less than 3 deg from the previous target - a stream - then tracked),
or level at the position target's yaw when no attitude target came within the offboard loss
time. Position and attitude are independent: the tilt-rotor's point. Setpoint loss for
``offboard_loss_s`` (PX4 COM_OF_LOSS_T) -> ``HOLD``.

The targets are kept whatever the mode (OFFBOARD needs a stream before it is selected): the
last :class:`PositionTarget` and :class:`AttitudeTarget`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from autopilot.messages import Setpoint, VehicleState
from autopilot.modes.base import FlightMode, Mode, ModeOutput, Outcome, Result, Severity
from autopilot.modes.plans import Plan, transition
from autopilot.rotation import (
    euler_to_rot,
    quat_to_rot,
    rot_to_euler,
    rotation_angle,
    rotvec_to_rot,
)
from autopilot.trajectory import Trajectory

#: consecutive offboard attitude targets closer than this are a stream (tracked), farther a step
STREAM_STEP_RAD = math.radians(3.0)


@dataclass(frozen=True, eq=False)
class PositionTarget:
    """The last SET_POSITION_TARGET_LOCAL_NED (world NED, SI)."""

    t_received: float                   #: s, when it arrived
    position: np.ndarray
    velocity: np.ndarray | None         #: None: a position step (reached smoothly), else tracked
    acceleration: np.ndarray | None
    yaw: float | None                   #: rad, None: keep the heading
    t_sample: float                     #: s, the time it is for (a stream on the vehicle's clock)


@dataclass(frozen=True, eq=False)
class AttitudeTarget:
    """The last SET_ATTITUDE_TARGET."""

    t_received: float                   #: s, when it arrived
    rotation: np.ndarray                #: body FRD -> NED
    body_rates: np.ndarray | None       #: rad/s, None: not given
    t_sample: float                     #: s, the time it is for
    angular_acceleration: np.ndarray    #: rad/s^2, the rates' stream differenced (zero without one)


@dataclass(frozen=True, eq=False)
class _StreamPlan:
    """A tracked target (a stream): the position and/or attitude samples as given, carried
    forward from the time they are for with their own derivatives; what is not tracked comes
    from ``smooth``, the rest-to-rest transition to the target."""

    smooth: Trajectory
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    t_position: float
    rotation: np.ndarray
    rates: np.ndarray
    angular_acceleration: np.ndarray
    t_attitude: float
    track_position: bool
    track_attitude: bool
    rates_given: bool

    def __call__(self, tt: float) -> Setpoint:
        s = self.smooth(tt)
        if self.track_position:
            # the stream's sample, carried forward from the time it is for to now with its
            # own velocity and acceleration (the link's latency and a 50 Hz stream under
            # a 250 Hz loop would otherwise show as lag)
            p, vel, acc = self.position, self.velocity, self.acceleration
            dt = min(max(tt - self.t_position, 0.0), 0.5)
            pos_now, vel_now, acc_now = p + vel * dt + 0.5 * acc * dt * dt, vel + acc * dt, acc
        else:
            pos_now, vel_now, acc_now = s.position, s.velocity, s.acceleration
        r, w, wd = self.rotation, self.rates, self.angular_acceleration
        r_now, w_now = r, w
        track_att = self.track_attitude
        if track_att and self.rates_given:
            da = min(max(tt - self.t_attitude, 0.0), 0.5)              # carried forward too
            r_now = r @ rotvec_to_rot(w * da + 0.5 * wd * da * da)
            w_now = w + wd * da
        return Setpoint(t=tt, position=pos_now, velocity=vel_now, acceleration=acc_now,
                        rotation=r_now if track_att else s.rotation,
                        angular_velocity=w_now if track_att else s.angular_velocity,
                        angular_acceleration=wd if track_att else s.angular_acceleration)


class ModeOffboard(FlightMode):
    def __init__(self, commander):
        super().__init__(commander)
        self.position_target: PositionTarget | None = None
        self.attitude_target: AttitudeTarget | None = None
        self._key = None                          # the targets the plan was made for
        self._att_prev: np.ndarray | None = None  # the previous attitude target (stream or step)
        self._att_streaming = False
        self._yaw_hold: float | None = None       # the heading kept without attitude targets

    # -- the targets (received in any mode) ---------------------------------------------------
    def set_position_target(self, t: float, position, velocity=None, acceleration=None,
                            yaw: float | None = None, t_sample: float | None = None) -> Result:
        """A position target received at ``t``; ``t_sample``: the time it is for (a stream on
        the vehicle's clock), from which a tracked target is carried forward (default ``t``)."""
        com = self.com
        vals = [*position, *(velocity if velocity is not None else ()),
                *(acceleration if acceleration is not None else ()), *(() if yaw is None else (yaw,))]
        if len(position) != 3 or not all(math.isfinite(v) for v in vals):
            return com._deny(Outcome.DENIED, "position target rejected: non-finite value")
        # the ground itself is a valid target (MAVSDK's example starts offboard at (0, 0, 0) on
        # the ground): the home's height is an estimate, allow the land detector's band below it
        if float(position[2]) > (0.0 if com.home is None else float(com.home[2])) + com.cfg.landed_alt_m:
            return com._deny(Outcome.DENIED, "position target rejected: below the ground")
        self.position_target = PositionTarget(
            t, np.array(position, float), None if velocity is None else np.array(velocity, float),
            None if acceleration is None else np.array(acceleration, float), yaw,
            t if t_sample is None else float(t_sample))
        return Result(Outcome.ACCEPTED)

    def set_attitude_target(self, t: float, quaternion, body_rates=None, t_sample: float | None = None) -> Result:
        com = self.com
        q = np.asarray(quaternion, float)
        if q.shape != (4,) or not np.all(np.isfinite(q)) or abs(np.linalg.norm(q) - 1.0) > 1e-3 or (
                body_rates is not None and not np.all(np.isfinite(body_rates))):
            return com._deny(Outcome.DENIED, "attitude target rejected: not a unit quaternion")
        r = quat_to_rot(q / np.linalg.norm(q))
        eul = rot_to_euler(r)
        lim = com.cfg.max_tilt_target_rad
        for axis, angle in (("roll", eul[0]), ("pitch", eul[1])):
            if abs(angle) > lim + 1e-9:
                # <= 50 characters: one STATUSTEXT
                return com._deny(Outcome.DENIED, f"attitude target rejected: {axis} "
                                                 f"{math.degrees(abs(angle)):.0f} > {math.degrees(lim):.0f} deg")
        ts = t if t_sample is None else float(t_sample)
        w = None if body_rates is None else np.array(body_rates, float)
        prev = self.attitude_target
        wdot = np.zeros(3)
        if w is not None and prev is not None and prev.body_rates is not None and 0.0 < ts - prev.t_sample <= 0.2:
            wdot = (w - prev.body_rates) / (ts - prev.t_sample)   # the stream's angular acceleration, differenced
        self.attitude_target = AttitudeTarget(t, r, w, ts, wdot)
        return Result(Outcome.ACCEPTED)

    # -- the mode -------------------------------------------------------------------------------
    def stream_fresh(self, t: float) -> bool:
        """A position target heard within the offboard loss time (the ``no_offboard_setpoints`` check)."""
        pos = self.position_target
        return pos is not None and t - pos.t_received <= self.com.cfg.offboard_loss_s

    def start(self, t: float) -> Result:
        """OFFBOARD selected: armed (on the ground too, as PX4: the MAVSDK example arms, streams a
        set-point and starts offboard on the ground), with a live position target stream."""
        com = self.com
        if not self.stream_fresh(t):
            return com._deny(Outcome.TEMPORARILY_REJECTED, "offboard denied: no position setpoint stream")
        if com.mode in (Mode.DISARMED, Mode.FAILSAFE):
            return com._deny(Outcome.DENIED, f"offboard denied in {com.mode.value}: arm first"
                             if com.mode is Mode.DISARMED else "offboard denied: failsafe active")
        com._enter(Mode.OFFBOARD, t, com._state)
        return Result(Outcome.ACCEPTED)

    def enter(self, t: float, state: VehicleState, plan: Plan | None = None) -> None:
        """Hold the pose until the first tick plans for the targets; the heading to keep is taken anew."""
        super().enter(t, state, self.hold_here(t, state) if plan is None else plan)
        self._key = None
        self._yaw_hold = None

    def update(self, t: float, state: VehicleState) -> ModeOutput | None:
        c = self.com.cfg
        pos = self.position_target
        att = self.attitude_target
        if att is not None and t - att.t_received > c.offboard_loss_s:
            att = None
        if pos is None or (t - pos.t_received > c.offboard_loss_s and att is None):
            # an attitude-only stream keeps OFFBOARD (at the last position target): MAVSDK's
            # offboard plugin streams only the last setter used
            self.com._enter(Mode.HOLD, t, state)
            self.com.say(Severity.WARNING, "offboard setpoints lost: holding")
            return None
        self._replan(t, state, pos, att)
        return super().update(t, state)

    def _replan(self, t: float, state: VehicleState, pos: PositionTarget, att: AttitudeTarget | None) -> None:
        """A new plan when the targets changed (the same targets again change nothing)."""
        c = self.com.cfg
        p, v, a = pos.position, pos.velocity, pos.acceleration
        r_target, rates = self._attitude(state, pos, att)
        key = (p.tobytes(), None if v is None else v.tobytes(), None if a is None else a.tobytes(),
               r_target.tobytes(), None if rates is None else rates.tobytes())
        if key == self._key:
            return
        self._key = key
        att_stream = self._attitude_is_stream(r_target, rates, att)
        p0, r0 = self.start_pose(state)
        smooth = transition(t, p0, r0, p, r_target, c.goto_speed, c.goto_rate, c.min_transition_s)
        if v is None and not att_stream:
            self.plan = smooth
            return
        self.plan = _StreamPlan(
            smooth, p, np.zeros(3) if v is None else v, np.zeros(3) if a is None else a, pos.t_sample,
            r_target, np.zeros(3) if rates is None else rates,
            att.angular_acceleration if att is not None else np.zeros(3), att.t_sample if att is not None else t,
            track_position=v is not None, track_attitude=att_stream, rates_given=rates is not None)

    def _attitude(self, state: VehicleState, pos: PositionTarget,
                  att: AttitudeTarget | None) -> tuple[np.ndarray, np.ndarray | None]:
        """The attitude to fly and its body rates (or None): the attitude target's, else level
        at the position target's yaw, else at the heading held since the entry."""
        if att is not None:
            return att.rotation, att.body_rates
        if pos.yaw is not None:
            self._yaw_hold = pos.yaw
        elif self._yaw_hold is None:
            # the heading to keep is taken once: re-derived from the last setpoint each tick
            # it can move by an ulp for some headings, which would re-plan the transition
            # every tick and keep the vehicle where it is
            last = self.com._last_sp
            base = last.rotation if last is not None else state.rotation
            self._yaw_hold = float(rot_to_euler(base)[2])
        return euler_to_rot(0.0, 0.0, self._yaw_hold), None

    def _attitude_is_stream(self, r_target: np.ndarray, rates, att: AttitudeTarget | None) -> bool:
        """An attitude stream (small steps between consecutive targets) is tracked as given, a
        step (a new pose) is reached smoothly."""
        prev = self._att_prev
        self._att_prev = r_target
        step = None if prev is None or att is None else rotation_angle(prev, r_target)
        if rates is not None:
            att_stream = True
        elif step is None or step >= STREAM_STEP_RAD:
            att_stream = False
        elif step > 1e-12:
            att_stream = True
        else:                                   # the same target again: keep how it is flown
            att_stream = self._att_streaming
        self._att_streaming = att_stream
        return att_stream
