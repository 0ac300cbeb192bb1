"""Flight modes: small state machines that produce setpoints (never actuator commands).

Pure logic (no sockets, no clocks: ``t`` is simulation time). The :class:`Commander` holds the
arming state and the current mode; the flight-control process calls its command methods
(arm, disarm, takeoff, land, set_mode, offboard targets) with plain values parsed from MAVLink
and :meth:`Commander.step` once per control tick, which returns the setpoint to fly.

Modes (ArduCopter ``mode.h`` / PX4 navigator style; :data:`autopilot.modes.base.TRAITS` is the one
table of what each mode is, ``autopilot.mavlink.px4`` the PX4 mode each shows), one object each with
``enter`` (ArduCopter ``init()``) and ``update`` (``run()``), described in their modules:

- :mod:`autopilot.modes.idle` - ``DISARMED`` (motors stopped) and ``IDLE`` (armed on the ground);
- :mod:`autopilot.modes.takeoff` - ``TAKEOFF``: straight up to the take-off altitude, then ``HOLD``;
- :mod:`autopilot.modes.hold` - ``HOLD``: the last setpoint's pose at rest (PX4 AUTO.LOITER);
- :mod:`autopilot.modes.offboard` - ``OFFBOARD``: the targets of SET_POSITION_TARGET_LOCAL_NED and
  SET_ATTITUDE_TARGET, stepped to smoothly or streamed and tracked;
- :mod:`autopilot.modes.trajectory` - ``TRAJECTORY``: a reference flight on its own clock;
- :mod:`autopilot.modes.mission` - ``MISSION``: the uploaded waypoints one after the other;
- :mod:`autopilot.modes.land` - ``LAND`` and ``FAILSAFE`` (position source lost): descend, detect
  the landing, disarm.

The rest: :mod:`autopilot.modes.commander` (the :class:`Commander`: arming, the failsafe checks -
position loss, GCS link loss, auto-disarm - and the dispatch to the current mode),
:mod:`autopilot.modes.base` (mode names, results, settings, :class:`FlightMode`) and
:mod:`autopilot.modes.plans` (the pose transitions and the descent the modes share).

Every command returns a :class:`Result`, its :class:`Outcome` and the reason; a repeat of a
command already in effect is accepted and changes nothing (MAVSDK re-sends commands). The texts
for the operator are :class:`Severity`-tagged. No wire format here: the MAVLink layer
(``autopilot.mavlink.px4``) maps outcomes, severities and modes to MAV_RESULT, MAV_SEVERITY and
PX4 custom modes.
"""

from autopilot.modes.base import (
    LAND_ITEM,
    TRAITS,
    ModeTraits,
    TAKEOFF_ITEM,
    WAYPOINT,
    CommanderConfig,
    FlightMode,
    Mode,
    ModeOutput,
    Outcome,
    Result,
    Severity,
    Waypoint,
)
from autopilot.modes.commander import Commander
from autopilot.modes.hold import ModeHold
from autopilot.modes.idle import ModeIdle
from autopilot.modes.land import ModeLand
from autopilot.modes.mission import ModeMission
from autopilot.modes.offboard import (
    STREAM_STEP_RAD,
    AttitudeTarget,
    ModeOffboard,
    PositionTarget,
)
from autopilot.modes.plans import Plan, transition
from autopilot.modes.takeoff import ModeTakeoff
from autopilot.modes.trajectory import ModeTrajectory

__all__ = [
    "LAND_ITEM", "ModeTraits", "TRAITS", "STREAM_STEP_RAD", "TAKEOFF_ITEM", "WAYPOINT",
    "AttitudeTarget", "Commander", "CommanderConfig", "FlightMode", "Mode", "ModeHold", "ModeIdle", "ModeLand",
    "ModeMission", "ModeOffboard", "ModeOutput", "ModeTakeoff", "ModeTrajectory", "Outcome", "Plan",
    "PositionTarget", "Result", "Severity", "Waypoint", "transition",
]
