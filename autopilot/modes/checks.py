"""The health and arming checks: why the vehicle may or may not arm, or enter a mode, now.

One table (:data:`CHECKS`) of every check the commander makes; :meth:`Commander.checks
<autopilot.modes.commander.Commander.checks>` returns the ones failing now, and the same list
refuses an arm (:meth:`Commander.arm`: the first error of the group the vehicle arms in) and is
what the MAVLink layer reports in PX4's health-and-arming-check events
(``autopilot.mavlink.events``), so that the report and a refusal never disagree.

The flight modes fall in three *groups* (PX4's navigation mode groups: all the modes of a group
share their checks): ``auto`` (the ones the vehicle arms in - it is AUTO.LOITER disarmed - and
take-off, hold, mission, trajectory, return, land), ``manual`` (POSCTL, ALTCTL: they need stick
input) and ``offboard`` (it needs a setpoint stream). A check names the groups it affects; an
*error* stops arming (and entering) in them, a *warning* is said and stops nothing.

Each check says which *health component* it is about (PX4's ``health_component_t`` names, the
ones this vehicle has: :data:`HEALTH_COMPONENTS`), or ``none``: a mode's requirement (sticks, a
setpoint stream) flags no component, so that a report of a vehicle that can arm shows no
component in error for it (the sticks' absence shows as ``remote_control`` not present).

Today's checks, and what refuses them:

- ``estimator_not_ready`` (error, all groups): no estimate yet; an arm is TEMPORARILY_REJECTED;
- ``not_landed`` (error, all groups, disarmed only): moving or above the ground; an arm is DENIED;
- ``no_manual_control`` (error, manual group): no MANUAL_CONTROL within COM_RC_LOSS_T; POSCTL and
  ALTCTL are TEMPORARILY_REJECTED (``autopilot.modes.manual``);
- ``no_offboard_setpoints`` (error, offboard group): no position target within the offboard
  loss time; OFFBOARD is TEMPORARILY_REJECTED (``autopilot.modes.offboard``);
- ``battery_low`` / ``battery_critical`` (warnings, all groups): the battery at BAT_LOW_THR /
  BAT_CRIT_THR or below. PX4 refuses an arm at the critical level; this vehicle does not (its
  failsafe acts in flight), so the report says a warning, as the refusal does not exist.
"""

from __future__ import annotations

from dataclasses import dataclass

from autopilot.modes.base import Mode, Outcome

#: the mode groups, in bit order (PX4's navigation mode groups; module docstring)
MODE_GROUPS = ("auto", "manual", "offboard")
#: the group of each flight mode
GROUP_OF = {Mode.POSCTL: "manual", Mode.ALTCTL: "manual", Mode.OFFBOARD: "offboard"}
#: the health components reported, in bit order from 1 (bit 0 is PX4's ``none``)
HEALTH_COMPONENTS = ("gyro", "accel", "magnetometer", "absolute_pressure", "gps", "local_position_estimate",
                     "global_position_estimate", "battery", "motors_escs", "remote_control", "system")
_LABELS = {"gyro": "Gyro", "accel": "Accelerometer", "magnetometer": "Magnetometer",
           "absolute_pressure": "Barometer", "gps": "GPS", "local_position_estimate": "Local position estimate",
           "global_position_estimate": "Global position estimate", "battery": "Battery",
           "motors_escs": "Motors/ESCs", "remote_control": "Manual control input", "system": "System"}


def group_of(mode: Mode) -> str:
    """The mode group of ``mode`` (module docstring)."""
    return GROUP_OF.get(mode, "auto")


def component_label(name: str) -> str:
    """What a ground station shows for a health component."""
    return _LABELS[name]


@dataclass(frozen=True)
class CheckKind:
    """One check of the table: its name (the event's), the text, the health component, whether it
    is an error (refuses) and the outcome a refused command gets."""

    name: str
    message: str
    description: str
    component: str
    error: bool
    outcome: Outcome = Outcome.DENIED


CHECKS = {k.name: k for k in (
    CheckKind("estimator_not_ready", "Estimator not ready",
              "No state estimate yet: the vehicle arms once the estimator has converged.",
              "local_position_estimate", True, Outcome.TEMPORARILY_REJECTED),
    CheckKind("not_landed", "Not landed",
              "The vehicle is moving or above the ground: it arms only at rest on it.", "system", True),
    CheckKind("no_manual_control", "No manual control input",
              "Position and altitude control need MANUAL_CONTROL within COM_RC_LOSS_T.",
              "none", True, Outcome.TEMPORARILY_REJECTED),
    CheckKind("no_offboard_setpoints", "No offboard setpoint stream",
              "Offboard needs a stream of position targets before it is selected.", "none", True,
              Outcome.TEMPORARILY_REJECTED),
    CheckKind("battery_low", "Battery low", "The battery is at or below BAT_LOW_THR.", "battery", False),
    CheckKind("battery_critical", "Battery critical",
              "The battery is at or below BAT_CRIT_THR: a flight would return or land at once.", "battery", False),
)}


@dataclass(frozen=True)
class Check:
    """A failing check: its kind and the mode groups it affects."""

    kind: CheckKind
    groups: tuple[str, ...] = MODE_GROUPS

    @property
    def reason(self) -> str:
        """The refusal's text (``arming denied: estimator not ready``)."""
        return self.kind.message.lower()


def refusal(checks, group: str) -> Check | None:
    """The first error among ``checks`` that affects ``group``, or None: the group may arm or run."""
    return next((c for c in checks if c.kind.error and group in c.groups), None)


def check(name: str, groups: tuple[str, ...] = MODE_GROUPS) -> Check:
    """The failing check ``name`` of :data:`CHECKS` for ``groups``."""
    return Check(CHECKS[name], groups)
