"""Landing: ``LAND`` and ``FAILSAFE``.

- ``LAND``: descend at ``land_speed`` over the entry point, level at the current yaw; the land
  detector (within ``landed_alt_m`` of home, slower than ``landed_speed``) disarms after
  ``land_disarm_s``.
- ``FAILSAFE``: the position source is lost for ``position_loss_s``: land as ``LAND`` does, on
  the dead-reckoned estimate; only disarming leaves it.
"""

from __future__ import annotations

from autopilot.messages import VehicleState
from autopilot.modes.base import TRAITS, FlightMode, Mode, ModeOutput, Outcome, Result, Severity
from autopilot.modes.plans import Plan, descent


LAND_RESEND_S = 10.0          #: a land command this soon after a landing ended is that landing's re-send


class ModeLand(FlightMode):
    """LAND and FAILSAFE (one object: they fly the same descent and land detector)."""

    def __init__(self, commander):
        super().__init__(commander)
        self.t_entry = 0.0
        self.landed_since: float | None = None     #: when the land detector first said landed
        self.landed_at: float | None = None        #: when a landing last ended (disarmed)

    def start(self, t: float) -> Result:
        """The land command (on the ground in IDLE it disarms)."""
        com = self.com
        if TRAITS[com.mode].landing:
            return Result(Outcome.ACCEPTED, "already landing")
        if not com.armed:
            if self.landed_at is not None and 0.0 <= t - self.landed_at <= LAND_RESEND_S:
                # a re-sent land (its ACK was lost) that arrives after the landing ended: done
                return Result(Outcome.ACCEPTED, "already landed")
            return com._deny(Outcome.DENIED, "land denied: not flying")
        if com.mode is Mode.IDLE:
            com._disarm(t, "landed: disarmed")
            self.landed_at = t
            return Result(Outcome.ACCEPTED)
        com._enter(Mode.LAND, t, com._state)
        com.say(Severity.INFO, "landing")
        return Result(Outcome.ACCEPTED)

    def enter(self, t: float, state: VehicleState, plan: Plan | None = None) -> None:
        self.t_entry = t
        self.landed_since = None
        if plan is None:
            c = self.com.cfg
            home = self.com.home
            p, r = self.start_pose(state)
            plan = descent(t, p, r, c.land_speed, 0.3 + (0.0 if home is None else float(home[2])),
                           c.goto_rate, c.min_transition_s)
        super().enter(t, state, plan)

    def update(self, t: float, state: VehicleState) -> ModeOutput | None:
        com = self.com
        if com.landed(state) and t - self.t_entry > 0.5:
            if self.landed_since is None:
                self.landed_since = t
            elif t - self.landed_since >= com.cfg.land_disarm_s:
                com._disarm(t, "landed: disarmed")
                self.landed_at = t
                return None
        else:
            self.landed_since = None
        return super().update(t, state)
