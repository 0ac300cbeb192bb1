"""A MAVProxy module that makes ``mode NAME`` work for PX4 vehicles (this one, and PX4 itself):
``module load gcs.mavproxy_px4modes`` in MAVProxy (or a line of ``~/.mavinit.scr``).

Why: MAVProxy 1.8.x maps a PX4 vehicle's mode names (the HEARTBEAT says MAV_AUTOPILOT_PX4) to
pymavlink's ``px4_map`` entries, (base mode, PX4 main mode, PX4 sub mode) tuples, and hands the
tuple to ``mavfile.set_mode``; pymavlink 2.4.x's ``set_mode_px4`` unpacks only mode *names*, so
it packs the tuple as DO_SET_MODE's param1 and fails ("required argument is not a float"):
nothing is sent, for every PX4 mode (MISSION, LOITER, RTL, LAND, OFFBOARD, TAKEOFF, ...). This
module teaches ``set_mode_px4`` the tuple: MAV_CMD_DO_SET_MODE with param1 the tuple's base
mode (MAV_MODE_FLAG_CUSTOM_MODE_ENABLED set), param2 the main mode, param3 the sub mode, exactly
what pymavlink sends for a name and QGroundControl sends from its mode list. A mode the vehicle
does not fly is answered UNSUPPORTED with a STATUSTEXT (``autopilot.mavlink.gcs_link``).

Importing it needs MAVProxy (it is a MAVProxy plugin, not part of ``tiltgcs``).
"""

from __future__ import annotations

from MAVProxy.modules.lib import mp_module
from pymavlink import mavutil

_ORIGINAL = getattr(mavutil.mavfile.set_mode_px4, "__wrapped__", mavutil.mavfile.set_mode_px4)


def set_mode_px4(self, mode, custom_mode=0, custom_sub_mode=0):
    """pymavlink's ``set_mode_px4``, also for a ``px4_map`` (base, main, sub) tuple."""
    if isinstance(mode, tuple) and len(mode) == 3:
        mode, custom_mode, custom_sub_mode = mode
    return _ORIGINAL(self, mode, custom_mode, custom_sub_mode)


set_mode_px4.__wrapped__ = _ORIGINAL


class PX4ModesModule(mp_module.MPModule):
    """Installs :func:`set_mode_px4` on pymavlink's connections while loaded."""

    def __init__(self, mpstate):
        super().__init__(mpstate, "px4modes", "PX4 mode names for `mode NAME`")
        mavutil.mavfile.set_mode_px4 = set_mode_px4
        print("px4modes: `mode NAME` sends PX4's DO_SET_MODE for " + ", ".join(sorted(mavutil.px4_map)))

    def unload(self):
        mavutil.mavfile.set_mode_px4 = _ORIGINAL


def init(mpstate):
    """MAVProxy's module entry point."""
    return PX4ModesModule(mpstate)
