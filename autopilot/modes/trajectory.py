"""``TRAJECTORY``: fly a reference flight (``autopilot.references``) on its own clock from the
moment of entry; its ``armed`` schedule disarms the vehicle; at its end -> ``HOLD``.
"""

from __future__ import annotations

import numpy as np

from autopilot.messages import Setpoint, VehicleState
from autopilot.modes.base import FlightMode, Mode, ModeOutput, Outcome, Result, Severity
from autopilot.modes.plans import shifted


class ModeTrajectory(FlightMode):
    """The commander's reference flight (``Commander.reference``, with its precomputed samples
    ``Commander.trajectory_table``)."""

    def __init__(self, commander):
        super().__init__(commander)
        self.clock_start = 0.0          #: the flight time at which the reference's clock is 0

    def start(self, t: float, arm: bool = False, state: VehicleState | None = None,
              clock_start: float | None = None) -> Result:
        """Fly the reference on its own clock, which starts now or at ``clock_start`` (a batch
        run's scenario keeps the flight's clock, t = 0 at the first sample, whenever the
        estimator becomes ready). With ``arm`` (a batch run from the ground or an airborne
        start) arm first, without the landed check. ``state``: the current estimate, when no
        tick has given it yet."""
        com = self.com
        ref = com.reference
        if state is not None:
            com._state = state
        if ref is None:
            return com._deny(Outcome.DENIED, "trajectory denied: no reference flight loaded")
        s = com._state
        if s is None:
            return com._deny(Outcome.TEMPORARILY_REJECTED, "trajectory denied: estimator not ready")
        # a batch start (``arm``) is where the physics put the vehicle: its estimate may be off by
        # the position source's error (GNSS alone: ~0.5 m, more with an unlucky bias), flown as is
        if not arm and float(np.linalg.norm(np.asarray(s.position) - np.asarray(ref.start_position))) > 0.5:
            p = ref.start_position
            return com._deny(Outcome.DENIED, f"trajectory denied: go to {p[0]:g} {p[1]:g} {p[2]:g} first")
        if com.mode is Mode.FAILSAFE:
            return com._deny(Outcome.DENIED, "trajectory denied: failsafe active")
        if not com.armed:
            if not arm:
                return com._deny(Outcome.DENIED, "trajectory denied: not armed")
            com.home = np.array([s.position[0], s.position[1], 0.0 if ref.airborne else s.position[2]])
            com.arming_count += 1
        elif com.mode is Mode.IDLE and ref.airborne:
            return com._deny(Outcome.DENIED, "trajectory denied: it starts in the air")
        start = t if clock_start is None else clock_start
        self.clock_start = start
        traj = com.trajectory_table if start == 0.0 and com.trajectory_table is not None else ref.trajectory
        com._enter(Mode.TRAJECTORY, t, s, plan=lambda tt: shifted(traj, tt, start))
        com.say(Severity.INFO, f"trajectory {ref.name}")
        return Result(Outcome.ACCEPTED)

    def update(self, t: float, state: VehicleState) -> ModeOutput | None:
        com = self.com
        sp = self.plan(t)
        if not sp.armed:
            com._disarm(t, "trajectory done: disarmed")
            return ModeOutput(Setpoint(t=t, position=state.position, armed=False), armed=False, idle=True)
        if t - self.clock_start >= com.reference.duration:
            com._enter(Mode.HOLD, t, state)
            com.say(Severity.INFO, "trajectory complete: holding")
            return None
        return ModeOutput(sp, armed=True, idle=False)
