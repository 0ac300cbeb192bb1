"""``RTL``: return to home, or to the nearest rally point when one is nearer (PX4 AUTO.RTL, custom
mode main 4 sub 5), as a mode and as a failsafe action (data-link loss ``NAV_DLL_ACT`` 2, low
battery ``COM_LOW_BAT_ACT`` 3, a geofence breach ``GF_ACTION`` 3).

PX4's multicopter return (``RTL_TYPE`` 0): climb to the return altitude if below it, fly
straight to above home at that altitude, descend and land. Here: a rest-to-rest climb over the
entry point to ``rtl_alt_m`` above home (PX4 ``RTL_RETURN_ALT``; its 60 m default is an
outdoor one: 5 m here, the size of the thesis' flight volume; a vehicle already higher keeps
its altitude), then a rest-to-rest leg to above home at ``goto_speed`` keeping the yaw, then
``LAND`` (whose land detector disarms).
"""

from __future__ import annotations

import numpy as np

from autopilot.messages import VehicleState
from autopilot.modes.base import TRAITS, FlightMode, Mode, ModeOutput, Outcome, Result, Severity
from autopilot.modes.plans import Plan, motion_end, transition
from autopilot.rotation import yaw_only


class ModeRtl(FlightMode):
    def __init__(self, commander):
        super().__init__(commander)
        self.leg = 0                  #: 0 climbing, 1 flying home (or to a rally point)
        self.z_return = 0.0
        self.destination = np.zeros(3)    #: where the return goes: home or the nearest rally point
        self.destination_name = "home"

    def start(self, t: float) -> Result:
        """RTL selected by a ground station (or a failsafe)."""
        com = self.com
        if com.mode is Mode.RTL:
            return Result(Outcome.ACCEPTED, "already returning")
        if TRAITS[com.mode].on_ground:
            return com._deny(Outcome.DENIED, "return denied: not flying")
        if com.mode is Mode.FAILSAFE:
            return com._deny(Outcome.DENIED, "return denied: failsafe active")
        com._enter(Mode.RTL, t, com._state)
        com.say(Severity.INFO, "returning to home")
        return Result(Outcome.ACCEPTED)

    def enter(self, t: float, state: VehicleState, plan: Plan | None = None) -> None:
        com = self.com
        c = com.cfg
        home = np.zeros(3) if com.home is None else np.asarray(com.home, float)
        p0, r0 = self.start_pose(state)
        self.destination, self.destination_name = com.return_point(p0)
        self.z_return = min(float(p0[2]), float(home[2]) - c.rtl_alt_m)      # NED: higher is more negative
        self.leg = 0
        r = yaw_only(np.asarray(r0))
        climb = transition(t, p0, r0, (float(p0[0]), float(p0[1]), self.z_return), r, c.takeoff_speed, c.goto_rate,
                           c.min_transition_s)
        super().enter(t, state, climb)

    def update(self, t: float, state: VehicleState) -> ModeOutput | None:
        com = self.com
        if t >= self.plan_end:
            end = self.plan(t)
            if self.leg == 0:
                dest = self.destination
                self.leg = 1
                self.plan = transition(t, end.position, end.rotation, (float(dest[0]), float(dest[1]),
                                                                       self.z_return),
                                       end.rotation, com.cfg.goto_speed, com.cfg.goto_rate, com.cfg.min_transition_s)
                self.plan_end = motion_end(self.plan, t)
            else:
                com._last_sp = end
                com._enter(Mode.LAND, t, state)
                com.say(Severity.INFO, f"{self.destination_name} reached: landing")
                return None
        return super().update(t, state)
