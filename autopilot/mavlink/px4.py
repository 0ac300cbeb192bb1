"""PX4 conventions on the wire: custom modes, magic numbers, type masks, result codes.

HEARTBEAT.custom_mode = main << 16 | sub << 24 (PX4 ``px4_custom_mode.h``): MANUAL 1, ALTCTL 2,
POSCTL 3, AUTO 4 (sub READY 1, TAKEOFF 2, LOITER 3, MISSION 4, RTL 5, LAND 6), ACRO 5,
OFFBOARD 6, STABILIZED 7. MAVSDK, MAVProxy and QGroundControl show modes from this.

The flight core (``autopilot.modes``) knows no wire format: its flight modes, command outcomes and
text severities (``Mode``, ``Outcome``, ``Severity``) are mapped to PX4 modes, MAV_RESULT and
MAV_SEVERITY here (:data:`PX4_MODE_OF`, :func:`custom_mode_of`, :func:`mav_result`,
:func:`mav_severity`), by their values: this module imports nothing of the core, so that the
ground station reads it without loading the flight stack.
"""

from __future__ import annotations

#: PX4 main modes and AUTO sub modes by number
PX4_MAIN = {1: "MANUAL", 2: "ALTCTL", 3: "POSCTL", 4: "AUTO", 5: "ACRO", 6: "OFFBOARD", 7: "STABILIZED",
            8: "RATTITUDE"}
PX4_AUTO_SUB = {1: "READY", 2: "TAKEOFF", 3: "LOITER", 4: "MISSION", 5: "RTL", 6: "LAND", 8: "FOLLOW_TARGET",
                9: "PRECLAND", 10: "VTOL_TAKEOFF"}
#: PX4 mode names (``AUTO.LOITER``) -> (main, sub)
PX4_MODES = {**{name: (main, 0) for main, name in PX4_MAIN.items() if main != 4},
             **{f"AUTO.{name}": (4, sub) for sub, name in PX4_AUTO_SUB.items()}}


#: COMPONENT_ARM_DISARM param2 that forces a disarm in the air
FORCE_DISARM = 21196

# SET_POSITION_TARGET_LOCAL_NED / POSITION_TARGET_LOCAL_NED type_mask bits (1 = ignore)
POS_IGNORE = 0b000_000_111
VEL_IGNORE = 0b000_111_000
ACC_IGNORE = 0b111_000_000
YAW_IGNORE = 1 << 10
YAW_RATE_IGNORE = 1 << 11
#: x, y, z (+ yaw): a position step, reached smoothly by the vehicle
POSITION_ONLY = VEL_IGNORE | ACC_IGNORE | YAW_RATE_IGNORE
#: position, velocity, acceleration, yaw: a streamed sample, tracked as given
TRACKED = YAW_RATE_IGNORE

# SET_ATTITUDE_TARGET / ATTITUDE_TARGET type_mask bits (1 = ignore)
RATES_IGNORE = 0b111
THRUST_IGNORE = 1 << 6
ATTITUDE_IGNORE = 1 << 7
#: the quaternion alone: an attitude step, reached smoothly
ATTITUDE_ONLY = RATES_IGNORE | THRUST_IGNORE
#: quaternion and body rates: a streamed attitude, tracked as given
ATTITUDE_AND_RATES = THRUST_IGNORE

# MAV_RESULT and MAV_SEVERITY values (common.xml), for modules that need no pymavlink
ACCEPTED, TEMPORARILY_REJECTED, DENIED, UNSUPPORTED, FAILED = 0, 1, 2, 3, 4
SEV_CRITICAL, SEV_WARNING, SEV_NOTICE, SEV_INFO = 2, 4, 5, 6

# -- the flight core's modes, outcomes and severities on the wire (keyed by their enum values) ---

#: the PX4 mode HEARTBEAT shows for each flight mode of the core (``autopilot.modes.Mode``)
PX4_MODE_OF = {"disarmed": "AUTO.LOITER", "idle": "AUTO.LOITER", "takeoff": "AUTO.TAKEOFF", "hold": "AUTO.LOITER",
               "offboard": "OFFBOARD", "trajectory": "AUTO.MISSION", "mission": "AUTO.MISSION", "rtl": "AUTO.RTL",
               "land": "AUTO.LAND", "failsafe": "AUTO.LAND", "posctl": "POSCTL", "altctl": "ALTCTL"}
#: PX4's vehicle_status.nav_state of each PX4 mode (``vehicle_status.msg``: NAVIGATION_STATE_*)
PX4_NAV_STATE = {"MANUAL": 0, "ALTCTL": 1, "POSCTL": 2, "AUTO.MISSION": 3, "AUTO.LOITER": 4, "AUTO.RTL": 5,
                 "ACRO": 10, "STABILIZED": 15, "OFFBOARD": 14, "AUTO.TAKEOFF": 17, "AUTO.LAND": 18,
                 "AUTO.FOLLOW_TARGET": 19, "AUTO.PRECLAND": 20}
#: the nav_state the flight log (``autopilot.logger``) writes for each flight mode of the core
NAV_STATE_OF = {mode: PX4_NAV_STATE[name] for mode, name in PX4_MODE_OF.items()}
#: the MAV_RESULT of each command outcome (``autopilot.modes.Outcome``)
MAV_RESULT_OF = {"accepted": ACCEPTED, "temporarily_rejected": TEMPORARILY_REJECTED, "denied": DENIED,
                 "unsupported": UNSUPPORTED, "failed": FAILED}
#: the MAV_SEVERITY of each text severity (``autopilot.modes.Severity``)
MAV_SEVERITY_OF = {"critical": SEV_CRITICAL, "warning": SEV_WARNING, "notice": SEV_NOTICE, "info": SEV_INFO}


def custom_mode(main: int, sub: int = 0) -> int:
    """HEARTBEAT.custom_mode of a PX4 (main, sub) mode."""
    return (main << 16) | (sub << 24)


def custom_mode_of(mode) -> int:
    """HEARTBEAT.custom_mode of a flight mode of the core (``autopilot.modes.Mode``): its PX4
    mode in :data:`PX4_MODE_OF`."""
    return custom_mode(*PX4_MODES[PX4_MODE_OF[mode.value]])


def mav_result(outcome) -> int:
    """COMMAND_ACK's MAV_RESULT of a command's outcome (``autopilot.modes.Outcome``)."""
    return MAV_RESULT_OF[outcome.value]


def mav_severity(severity) -> int:
    """STATUSTEXT's MAV_SEVERITY of a text's severity (``autopilot.modes.Severity``)."""
    return MAV_SEVERITY_OF[severity.value]


def split_custom_mode(custom: int) -> tuple[int, int]:
    """(main, sub) of a HEARTBEAT.custom_mode."""
    return (custom >> 16) & 0xFF, (custom >> 24) & 0xFF


def mode_name(custom: int) -> str:
    """``AUTO.LOITER``-style name of a HEARTBEAT.custom_mode (``MAIN9``, ``AUTO.SUB7`` for
    numbers PX4 does not define)."""
    main, sub = split_custom_mode(custom)
    name = PX4_MAIN.get(main, f"MAIN{main}")
    if main == 4:
        name += "." + PX4_AUTO_SUB.get(sub, f"SUB{sub}")
    elif sub:
        name += f".{sub}"
    return name


# -- STATUSTEXT chunks (MAVLink 2: a text longer than the 50-byte field is sent in chunks) --------

#: the text field of one STATUSTEXT, bytes
TEXT_FIELD = 50
#: the most chunks one text is sent in (200 bytes: a longer text is cut, with "...")
MAX_CHUNKS = 4


def statustext_chunks(text: str, text_id: int) -> list[tuple[bytes, int, int]]:
    """(text bytes, id, chunk_seq) of each STATUSTEXT of ``text``: one with id 0 when it fits
    the field; else chunks of 50 bytes sharing ``text_id`` (1-65535), indexed from 0, the last
    one shorter than 50 (an empty one after an exact multiple: a NUL ends the text), as the
    message's ``id`` and ``chunk_seq`` fields define (QGroundControl and MAVProxy put them
    together)."""
    data = text.encode("utf-8", "replace")
    if len(data) <= TEXT_FIELD:
        return [(data, 0, 0)]
    if not 1 <= text_id <= 0xFFFF:
        raise ValueError(f"a chunked STATUSTEXT's id must be 1-65535, got {text_id}")
    limit = TEXT_FIELD * MAX_CHUNKS - 1
    if len(data) > limit:
        data = data[:limit - 3] + b"..."
    chunks = [data[i:i + TEXT_FIELD] for i in range(0, len(data), TEXT_FIELD)]
    if len(chunks[-1]) == TEXT_FIELD:
        chunks.append(b"")
    return [(c, text_id, k) for k, c in enumerate(chunks)]


class TextAssembler:
    """STATUSTEXTs back into whole texts: :meth:`add` returns a text when it is complete (at
    once for id 0), None while chunks are missing."""

    def __init__(self):
        self._parts: dict[tuple[int, int], dict[int, str]] = {}

    def add(self, source: int, text: str, text_id: int = 0, chunk_seq: int = 0) -> str | None:
        text = text.split("\x00", 1)[0]
        if not text_id:
            return text
        parts = self._parts.setdefault((source, text_id), {})
        parts[chunk_seq] = text
        last = next((k for k, v in parts.items() if len(v.encode("utf-8", "replace")) < TEXT_FIELD), None)
        if last is None or any(k not in parts for k in range(last)):
            if len(self._parts) > 64:                  # chunks of texts that never ended
                self._parts.pop(next(iter(self._parts)))
            return None
        del self._parts[(source, text_id)]
        return "".join(parts[k] for k in range(last + 1))
