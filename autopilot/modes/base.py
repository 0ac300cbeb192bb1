"""What the flight modes share: their names (:class:`Mode`), command results, settings, the
tick's output, mission items, and :class:`FlightMode`, the base of the mode objects.

No wire format here: a command's :class:`Outcome` and a text's :class:`Severity` are the core's
own; the MAVLink layer (``autopilot.mavlink.px4``) maps them, and each mode, to MAV_RESULT,
MAV_SEVERITY and PX4's custom modes."""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from autopilot.messages import Setpoint, VehicleState
from autopilot.modes.plans import Plan, hold_pose, motion_end, start_pose

if TYPE_CHECKING:
    from autopilot.modes.commander import Commander


class Mode(enum.Enum):
    DISARMED = "disarmed"
    IDLE = "idle"
    TAKEOFF = "takeoff"
    HOLD = "hold"
    OFFBOARD = "offboard"
    TRAJECTORY = "trajectory"
    MISSION = "mission"
    RTL = "rtl"
    LAND = "land"
    FAILSAFE = "failsafe"
    POSCTL = "posctl"
    ALTCTL = "altctl"


class ModeTraits(NamedTuple):
    """What every consumer asks of a mode (the one table, :data:`TRAITS`; never a tuple of modes)."""

    on_ground: bool           #: disarmed or armed at idle on the ground
    landing: bool             #: descending to land (LAND, the position-loss FAILSAFE)
    taking_off: bool          #: climbing to the take-off altitude
    selectable: bool          #: a ground station may select it (MAVLink: DO_SET_MODE, by its PX4 mode)

    @property
    def flying(self) -> bool:
        """In the air and not landing: a failsafe or a fault may still act (hold, return, land)."""
        return not (self.on_ground or self.landing)

    @property
    def landed_state(self) -> str:
        """EXTENDED_SYS_STATE's: ``on_ground``, ``takeoff``, ``landing`` or ``in_air``."""
        return ("on_ground" if self.on_ground else "takeoff" if self.taking_off else
                "landing" if self.landing else "in_air")


#: the flight modes' traits (on the ground, landing, taking off, selectable); the PX4 mode each
#: shows is the MAVLink layer's (``autopilot.mavlink.px4.PX4_MODE_OF``)
TRAITS: dict[Mode, ModeTraits] = {
    Mode.DISARMED: ModeTraits(True, False, False, False),
    Mode.IDLE: ModeTraits(True, False, False, False),
    Mode.TAKEOFF: ModeTraits(False, False, True, True),
    Mode.HOLD: ModeTraits(False, False, False, True),
    Mode.OFFBOARD: ModeTraits(False, False, False, True),
    Mode.TRAJECTORY: ModeTraits(False, False, False, True),
    Mode.MISSION: ModeTraits(False, False, False, False),
    Mode.RTL: ModeTraits(False, False, False, True),
    Mode.LAND: ModeTraits(False, True, False, True),
    Mode.FAILSAFE: ModeTraits(False, True, False, False),
    Mode.POSCTL: ModeTraits(False, False, False, True),
    Mode.ALTCTL: ModeTraits(False, False, False, True),
}


class Outcome(enum.Enum):
    """How a command ended (the MAVLink layer answers it as a MAV_RESULT: ``autopilot.mavlink.px4``)."""

    ACCEPTED = "accepted"
    TEMPORARILY_REJECTED = "temporarily_rejected"      #: may succeed later (no estimate yet, no setpoints yet)
    DENIED = "denied"                                  #: not in this state, or a bad value
    UNSUPPORTED = "unsupported"                        #: not something this vehicle does
    FAILED = "failed"                                  #: accepted, but it could not be done (a file)


class Severity(enum.Enum):
    """How urgent a text to the operator is (MAVLink: STATUSTEXT's MAV_SEVERITY, ``autopilot.mavlink.px4``)."""

    CRITICAL = "critical"
    WARNING = "warning"
    NOTICE = "notice"
    INFO = "info"


@dataclass(frozen=True)
class Result:
    """What a command returns: its :class:`Outcome` and why."""

    outcome: Outcome
    reason: str = ""

    @property
    def ok(self) -> bool:
        return self.outcome is Outcome.ACCEPTED


@dataclass(frozen=True)
class CommanderConfig:
    """Mode and failsafe settings (SI)."""

    takeoff_alt_m: float = 2.5        #: take-off altitude above home (PX4 MIS_TAKEOFF_ALT)
    takeoff_speed: float = 1.0        #: m/s, peak climb speed of the take-off
    land_speed: float = 0.5           #: m/s, descent speed (PX4 MPC_LAND_SPEED)
    goto_speed: float = 1.0           #: m/s, peak speed of an offboard position step
    goto_rate: float = 0.5            #: rad/s, peak rate of an offboard attitude step
    min_transition_s: float = 1.0     #: shortest smoothing transition
    offboard_loss_s: float = 1.0      #: PX4 COM_OF_LOSS_T
    position_loss_s: float = 0.5      #: position source silent this long -> failsafe
    disarm_idle_s: float = 10.0       #: PX4 COM_DISARM_PRFLT
    land_disarm_s: float = 1.0        #: landed this long -> disarm (PX4 COM_DISARM_LAND)
    landed_alt_m: float = 0.1         #: land detector: height above home
    landed_speed: float = 0.2         #: land detector: speed
    #: largest roll/pitch an offboard target may ask (parameter TS_MAX_TILT): the tilt-arm's +-80 deg
    #: arm travel (hovering at roll phi tilts the arms by about phi) less a 20 deg margin for control
    max_tilt_target_rad: float = math.radians(60.0)
    acceptance_radius_m: float = 0.2  #: a mission waypoint is reached within this distance (PX4 NAV_ACC_RAD)
    gcs_loss_s: float = 10.0          #: PX4 COM_DL_LOSS_T
    gcs_loss_land_s: float = 5.0      #: after the hold, land when still lost this long
    #: PX4 NAV_DLL_ACT: 0 off (PX4's SITL default), 1 hold, 2 hold then return, 3 hold then land
    gcs_loss_action: int = 0
    rtl_alt_m: float = 5.0            #: return altitude above home (PX4 RTL_RETURN_ALT; see modes.rtl)
    #: PX4 COM_LOW_BAT_ACT: 0 warn only, 2 land at the critical level, 3 return at critical, land at emergency
    low_battery_action: int = 3
    battery_low: float = 0.15         #: PX4 BAT_LOW_THR: remaining fraction -> warning
    battery_critical: float = 0.07    #: PX4 BAT_CRIT_THR
    battery_emergency: float = 0.05   #: PX4 BAT_EMERGEN_THR
    failure_injection: int = 0        #: PX4 SYS_FAILURE_EN: 1 accepts MAV_CMD_INJECT_FAILURE
    #: PX4 GF_ACTION on a geofence breach (``autopilot.geofence``): 0 none, 1 warning, 2 hold,
    #: 3 return, 4 flight termination, 5 land
    fence_action: int = 2
    fence_max_horizontal_m: float = 0.0   #: PX4 GF_MAX_HOR_DIST from home (0: off)
    fence_max_vertical_m: float = 0.0     #: PX4 GF_MAX_VER_DIST above home (0: off)
    # the sticks (POSCTL / ALTCTL, ``autopilot.modes.manual``)
    manual_speed: float = 2.0         #: m/s, full horizontal stick (PX4 MPC_VEL_MANUAL; its default 10)
    manual_climb: float = 1.0         #: m/s, full throttle up or down (PX4 MPC_Z_VEL_MAX_UP; its default 3)
    manual_yaw_rate: float = math.radians(45.0)   #: rad/s, full yaw stick
    manual_accel: float = 2.0         #: m/s^2, how fast the velocity follows the sticks (PX4 MPC_ACC_HOR)
    rc_loss_s: float = 0.5            #: PX4 COM_RC_LOSS_T: no MANUAL_CONTROL this long is a stick loss
    #: PX4 NAV_RCL_ACT on a stick loss in POSCTL / ALTCTL: 0 warn (hold the sticks centred), 1 hold,
    #: 2 return, 3 land
    rc_loss_action: int = 2


@dataclass(frozen=True)
class ModeOutput:
    setpoint: Setpoint
    armed: bool          #: motors may spin
    idle: bool           #: armed on the ground: motors at idle, controller bypassed and reset


WAYPOINT, TAKEOFF_ITEM, LAND_ITEM = "waypoint", "takeoff", "land"
#: items that fly nowhere: a speed change (``value`` m/s, the legs after it), return to launch
#: (the mission ends in RTL), and accepted commands the vehicle has nothing for (gimbal, camera:
#: ``value`` keeps the MAV_CMD, so a download returns it)
SPEED_ITEM, RTL_ITEM, NOOP_ITEM = "speed", "rtl", "noop"
ITEM_KINDS = (WAYPOINT, TAKEOFF_ITEM, LAND_ITEM, SPEED_ITEM, RTL_ITEM, NOOP_ITEM)
NAV_KINDS = (WAYPOINT, TAKEOFF_ITEM, LAND_ITEM, RTL_ITEM)


@dataclass(frozen=True)
class Waypoint:
    """A mission item: ``kind`` one of :data:`ITEM_KINDS`; ``position`` NED m (a take-off's
    altitude is -position[2] above home; zeros for the items that fly nowhere); ``yaw`` rad or
    None (keep the heading); ``value``: a speed item's m/s, a no-op item's MAV_CMD."""

    kind: str
    position: tuple[float, float, float]
    yaw: float | None = None
    value: float | None = None


class FlightMode:
    """One flight mode (ArduCopter ``Mode``): :meth:`enter` when the vehicle switches to it
    (``init()``, after the checks of the command that asked for it), :meth:`update` at each
    control tick while it is the current mode (``run()``).

    A mode that flies owns its plan (the setpoint as a function of time); by default it flies
    it. The arming state, the setpoint history and the mode switches are the :class:`Commander`'s
    (``com``), which the mode objects of this package use directly."""

    def __init__(self, commander: Commander):
        self.com = commander
        self.plan: Plan | None = None
        self.plan_end = 0.0             #: when the plan's motion is over

    def enter(self, t: float, state: VehicleState | None, plan: Plan | None = None) -> None:
        self.plan = plan
        self.plan_end = motion_end(plan, t)

    def update(self, t: float, state: VehicleState) -> ModeOutput | None:
        """The tick's output; None after handing over to another mode, which then flies this tick."""
        return ModeOutput(self.plan(t), armed=True, idle=False)

    def start_pose(self, state: VehicleState) -> tuple[np.ndarray, np.ndarray]:
        """Where a new plan starts: the last setpoint's pose when it is near the vehicle, else the estimate."""
        return start_pose(self.com._last_sp, state)

    def hold_here(self, t: float, state: VehicleState) -> Plan:
        """Rest at the pose where a new plan starts (HOLD, and OFFBOARD until its first target)."""
        p, r = self.start_pose(state)
        return hold_pose(t, p, r, self.com.cfg.min_transition_s)
