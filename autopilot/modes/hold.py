"""``HOLD``: hold the pose of the last setpoint (position, attitude) at rest (PX4 AUTO.LOITER).
"""

from __future__ import annotations

from autopilot.messages import VehicleState
from autopilot.modes.base import TRAITS, FlightMode, Mode, Outcome, Result
from autopilot.modes.plans import Plan


class ModeHold(FlightMode):
    def start(self, t: float) -> Result:
        """HOLD selected by a ground station (on the ground it is a no-op)."""
        com = self.com
        if TRAITS[com.mode].on_ground:
            return Result(Outcome.ACCEPTED, "hold on the ground")
        if com.mode is Mode.FAILSAFE:
            return com._deny(Outcome.DENIED, "mode denied: failsafe active")
        com._enter(Mode.HOLD, t, com._state)
        return Result(Outcome.ACCEPTED)

    def enter(self, t: float, state: VehicleState, plan: Plan | None = None) -> None:
        super().enter(t, state, self.hold_here(t, state) if plan is None else plan)
