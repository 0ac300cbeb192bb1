"""On the ground: ``DISARMED`` and ``IDLE``.

- ``DISARMED``: motors stopped.
- ``IDLE``: armed on the ground, motors at idle; auto-disarm after ``disarm_idle_s`` (PX4
  COM_DISARM_PRFLT) without a take-off (a check of the :class:`~autopilot.modes.Commander`).

The setpoint is the estimate's position, level at its heading; the output is ``idle`` (the
controller is bypassed and reset).
"""

from __future__ import annotations

from autopilot.messages import Setpoint, VehicleState
from autopilot.modes.base import FlightMode, Mode, ModeOutput
from autopilot.rotation import yaw_only


class ModeIdle(FlightMode):
    """DISARMED and IDLE: no plan; the vehicle sits where it is."""

    def update(self, t: float, state: VehicleState) -> ModeOutput:
        armed = self.com.mode is Mode.IDLE
        sp = Setpoint(t=t, position=state.position, rotation=yaw_only(state.rotation), armed=armed)
        return ModeOutput(sp, armed=armed, idle=True)
