"""``TAKEOFF``: a rest-to-rest quintic straight up to ``altitude`` above home at ``takeoff_speed``
peak, level at the current yaw; then ``HOLD``.
"""

from __future__ import annotations

import math

import numpy as np

from autopilot.messages import VehicleState
from autopilot.modes.base import FlightMode, Mode, ModeOutput, Outcome, Result, Severity
from autopilot.modes.plans import transition
from autopilot.rotation import yaw_only

TAKEOFF_DONE_TOL_M = 0.2      #: a take-off repeated within this of its altitude, holding, is done


class ModeTakeoff(FlightMode):
    def start(self, t: float, altitude_m: float | None = None) -> Result:
        """The take-off command (from IDLE): ``altitude_m`` above home, None or NaN for the parameter."""
        com = self.com
        alt = com.cfg.takeoff_alt_m if altitude_m is None or math.isnan(altitude_m) else float(altitude_m)
        if not (math.isfinite(alt) and 0.5 <= alt <= 100.0):
            return com._deny(Outcome.DENIED, f"takeoff denied: altitude {alt:g} m not in [0.5, 100]")
        if com.mode is Mode.TAKEOFF:
            return Result(Outcome.ACCEPTED, "already taking off")
        if not com.armed:
            return com._deny(Outcome.DENIED, "takeoff denied: not armed")
        if com.mode is Mode.HOLD and com.home is not None and com._state is not None and abs(
                float(com._state.position[2]) - (com.home[2] - alt)) <= TAKEOFF_DONE_TOL_M:
            # a re-sent take-off (its ACK was lost) that arrives once the take-off has ended:
            # the vehicle is where it asks for, so the command is done, as a re-send must be
            return Result(Outcome.ACCEPTED, "already at take-off altitude")
        if com.mode is not Mode.IDLE:
            return com._deny(Outcome.DENIED, f"takeoff denied: already flying ({com.mode.value})")
        s = com._state
        target = np.array([s.position[0], s.position[1], com.home[2] - alt])
        r = yaw_only(s.rotation)
        com._enter(Mode.TAKEOFF, t, s, plan=transition(t, s.position, r, target, r, com.cfg.takeoff_speed,
                                                        1.0, com.cfg.min_transition_s))
        com.say(Severity.INFO, f"taking off to {alt:g} m")
        return Result(Outcome.ACCEPTED)

    def update(self, t: float, state: VehicleState) -> ModeOutput | None:
        if t >= self.plan_end:
            com = self.com
            com._last_sp = self.plan(t)          # the take-off's end point, exactly
            com._enter(Mode.HOLD, t, state)
            com.say(Severity.INFO, "take-off complete")
            return None
        return super().update(t, state)
