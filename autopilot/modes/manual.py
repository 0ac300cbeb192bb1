"""``POSCTL`` and ``ALTCTL``: a pilot's sticks (MAVLink MANUAL_CONTROL) fly the vehicle, as PX4's
position and altitude modes (main modes 3 and 2).

The sticks are normalised (``Commander.manual_input``): ``x`` forward and ``y`` right on
[-1, 1], ``z`` the throttle on [0, 1] (0.5 centred), ``r`` the yaw on [-1, 1]; each has PX4's
dead zone of :data:`DEADZONE` about its centre.

- **POSCTL**: ``x``/``y`` command a horizontal velocity in the heading's frame up to
  ``MPC_VEL_MANUAL``, the throttle a climb or sink rate up to ``MPC_Z_VEL_MAX_UP``, ``r`` a yaw
  rate up to ``TS_MAN_Y_MAX``; the velocity setpoint follows the sticks at most ``MPC_ACC_HOR``
  (horizontally and vertically), and the position setpoint integrates it: sticks centred, the
  vehicle brakes and holds its position, its altitude and its heading.
- **ALTCTL**: the same, but the horizontal position is not held: the horizontal position
  setpoint is the estimate itself (the sticks' velocity is what is tracked), so the vehicle
  drifts with a disturbance when the sticks are centred; altitude and heading are held.
- On the ground (entered armed at idle, or landed): the motors idle until the throttle asks for a
  climb; landed with the throttle low for ``COM_DISARM_LAND`` after a flight (``COM_DISARM_PRFLT``
  before one) the vehicle disarms, as PX4's land detector does.
- The setpoint never goes below home's height (the ground), and its attitude is level at the
  integrated heading (the tilt-rotor holds it while it accelerates).

Stick loss (no MANUAL_CONTROL for ``COM_RC_LOSS_T``) is the commander's failsafe
(``NAV_RCL_ACT``, :meth:`autopilot.modes.Commander._stick_loss_check`).
"""

from __future__ import annotations

import math

import numpy as np

from autopilot.messages import Setpoint, VehicleState
from autopilot.modes.base import TRAITS, FlightMode, Mode, ModeOutput, Outcome, Result, Severity
from autopilot.modes.plans import Plan
from autopilot.rotation import euler_to_rot, rot_to_euler

DEADZONE = 0.1            #: of each stick about its centre (PX4 MPC_HOLD_DZ)
_CLIMB_ON_GROUND = 0.05   #: a climb rate above this (m/s) leaves the ground


def deadzoned(v: float) -> float:
    """A stick's deflection on [-1, 1] with the dead zone removed (continuous at its edge)."""
    v = max(-1.0, min(1.0, float(v)))
    if abs(v) <= DEADZONE:
        return 0.0
    return math.copysign((abs(v) - DEADZONE) / (1.0 - DEADZONE), v)


def _limited(v: np.ndarray, dv_max: float) -> np.ndarray:
    n = float(np.linalg.norm(v))
    return v if n <= dv_max else v * (dv_max / n)


class ModeManual(FlightMode):
    """POSCTL (``hold_position``) or ALTCTL (module docstring)."""

    def __init__(self, commander, mode: Mode):
        super().__init__(commander)
        self.mode = mode
        self.p = np.zeros(3)
        self.v = np.zeros(3)
        self.yaw = 0.0
        self.t_last = 0.0
        self.on_ground = False
        self.flown = False
        self._ground_since: float | None = None

    @property
    def hold_position(self) -> bool:
        return self.mode is Mode.POSCTL

    def start(self, t: float) -> Result:
        """The mode selected by a ground station: armed, with sticks heard within COM_RC_LOSS_T."""
        com = self.com
        name = "position control" if self.hold_position else "altitude control"
        if not com.armed:
            return com._deny(Outcome.DENIED, f"{name} denied: arm first")
        if com.mode is Mode.FAILSAFE:
            return com._deny(Outcome.DENIED, "mode denied: failsafe active")
        if not com.sticks_fresh(t):
            return com._deny(Outcome.TEMPORARILY_REJECTED, f"{name} denied: no manual control input")
        com._enter(self.mode, t, com._state)
        com.say(Severity.INFO, name)
        return Result(Outcome.ACCEPTED)

    def enter(self, t: float, state: VehicleState | None, plan: Plan | None = None) -> None:
        super().enter(t, state, None)
        com = self.com
        p, r = self.start_pose(state)
        self.p = np.array(p, float)
        self.v = np.array(state.velocity, float) if not com.landed(state) else np.zeros(3)
        self.yaw = float(rot_to_euler(np.asarray(r))[2])
        self.t_last = t
        self.on_ground = TRAITS[com.mode].on_ground or com.landed(state)
        self.flown = not self.on_ground
        self._ground_since = t if self.on_ground else None

    def update(self, t: float, state: VehicleState) -> ModeOutput | None:
        com, c = self.com, self.com.cfg
        dt = min(max(t - self.t_last, 0.0), 0.1)
        self.t_last = t
        sx, sy, sz, sr = com.sticks
        x, y, z, r = deadzoned(sx), deadzoned(sy), deadzoned(2.0 * sz - 1.0), deadzoned(sr)
        climb = z * c.manual_climb                             # m/s up
        yaw_rate = r * c.manual_yaw_rate
        ground = 0.0 if com.home is None else float(com.home[2])
        if self.on_ground:
            if climb <= _CLIMB_ON_GROUND:
                return self._on_ground(t, state)
            self.on_ground, self.flown, self._ground_since = False, True, None
            self.p = np.array(state.position, float)
            self.p[2] = min(self.p[2], ground)
            self.v = np.zeros(3)
        self.yaw = math.remainder(self.yaw + yaw_rate * dt, 2.0 * math.pi)
        cy, sy = math.cos(self.yaw), math.sin(self.yaw)
        v_want = np.array([(cy * x - sy * y) * c.manual_speed, (sy * x + cy * y) * c.manual_speed, -climb])
        dv = _limited(v_want - self.v, c.manual_accel * dt)
        accel = dv / dt if dt > 0 else np.zeros(3)
        v_new = self.v + dv
        self.p = self.p + 0.5 * (self.v + v_new) * dt
        self.v = v_new
        if not self.hold_position:
            self.p[:2] = np.asarray(state.position, float)[:2]   # ALTCTL: no horizontal position hold
        if self.p[2] > ground:                                    # not into the ground
            self.p[2], self.v[2], accel[2] = ground, min(self.v[2], 0.0), 0.0
        if climb < 0.0 and com.landed(state) and self.p[2] >= ground - 1e-6:
            self.on_ground, self._ground_since = True, t
            return self._on_ground(t, state)
        sp = Setpoint(t=t, position=self.p.copy(), rotation=euler_to_rot(0.0, 0.0, self.yaw), velocity=self.v.copy(),
                      acceleration=accel, angular_velocity=np.array([0.0, 0.0, yaw_rate]))
        return ModeOutput(sp, armed=True, idle=False)

    def _on_ground(self, t: float, state: VehicleState) -> ModeOutput | None:
        """Motors at idle; disarmed after COM_DISARM_LAND (landed after a flight) or COM_DISARM_PRFLT."""
        com, c = self.com, self.com.cfg
        if self._ground_since is None:
            self._ground_since = t
        wait = c.land_disarm_s if self.flown else c.disarm_idle_s
        if t - self._ground_since >= wait:
            com._disarm(t, "landed: disarmed" if self.flown else "auto-disarmed: no take-off")
            return None
        p = np.array(state.position, float)
        sp = Setpoint(t=t, position=p, rotation=euler_to_rot(0.0, 0.0, self.yaw))
        return ModeOutput(sp, armed=True, idle=True)
