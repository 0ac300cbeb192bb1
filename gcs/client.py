"""Ground-station client: one :class:`Vehicle` over one pymavlink connection (PX4 dialect).

:class:`Vehicle` is the facade; the work is layered in modules, each a class the next builds on:

- :mod:`gcs.link` - the connection, receiving and waiting, the tracked vehicle state, the GCS
  heartbeat, the errors and :class:`Status` (the one ``gcs`` module that imports pymavlink);
- :mod:`gcs.commands` - COMMAND_LONG with ACK and re-sends; arm, disarm, take-off, land, modes;
- :mod:`gcs.offboard` - position / attitude targets, goto, streamed flights, their setpoint
  sources (:func:`reference_plan`, :class:`CsvPlan`);
- :mod:`gcs.params` - the PARAM microservice;
- :mod:`gcs.mission` - the mission microservice and :class:`Waypoint`.

Units are SI (m, m/s, rad) everywhere; degrees appear only on the wire where MAVLink wants them
(MISSION_ITEM_INT param4) and in the command line. Rotation maths: :mod:`autopilot.rotation`;
PX4 numbers (modes, type masks, the force-disarm magic): :mod:`autopilot.mavlink.px4`.
"""

from __future__ import annotations

from autopilot.rotation import euler_to_rot, quat_to_rot, rot_to_euler, rot_to_quat, rotation_angle
from gcs.link import (DEFAULT_URL, GCS_COMPONENT, GCS_SYSTEM, RESEND_S, RETRIES, BadInput, Rejected, Status,
                      VehicleError, VehicleTimeout, enum_name, finite)
from gcs.link import MODES as PX4_MODES
from gcs.mission import MISSION_KINDS, Mission, Waypoint
from gcs.offboard import CsvPlan, Offboard, Sample, StreamReport, reference_plan
from gcs.params import Params


class Vehicle(Offboard, Params, Mission):
    """A PX4-dialect vehicle behind one MAVLink connection (the GCS is system 255/190): the link
    and its state (:class:`gcs.link.Link`), commands (:class:`gcs.commands.Commands`), offboard
    (:class:`gcs.offboard.Offboard`), parameters (:class:`gcs.params.Params`) and missions
    (:class:`gcs.mission.Mission`)."""

    def __init__(self, url: str = DEFAULT_URL, timeout: float = 10.0, param_encoding: str = "auto",
                 sysid: int | None = None, signing_key: bytes | None = None):
        super().__init__(url, timeout, param_encoding, sysid, signing_key)


__all__ = ["DEFAULT_URL", "GCS_COMPONENT", "GCS_SYSTEM", "MISSION_KINDS", "PX4_MODES", "RESEND_S", "RETRIES",
           "BadInput", "CsvPlan", "Rejected", "Sample", "Status", "StreamReport", "Vehicle", "VehicleError",
           "VehicleTimeout", "Waypoint", "enum_name", "euler_to_rot", "finite", "quat_to_rot", "reference_plan",
           "rot_to_euler", "rot_to_quat", "rotation_angle"]
