"""Component metadata, as PX4 serves it: the general metadata file and the parameter metadata,
over MAVLink FTP (``autopilot.mavlink.ftp``), found through COMPONENT_METADATA (397, asked for
with MAV_CMD_REQUEST_MESSAGE).

- :data:`GENERAL_PATH` (``/etc/extras/component_general.json``): ``{"version": 1,
  "metadataTypes": [{"type": 1, "uri": "mftp://etc/extras/parameters.json", "fileCrc": CRC}]}``
  (type 1: parameters), the schema MAVSDK's ``component_metadata`` and QGroundControl read.
- :data:`PARAMETERS_PATH`: every parameter the vehicle serves in PX4's ``parameters.json``
  schema: ``name``, ``type`` (``Int32`` / ``Float``, PX4's), ``default`` (a belief value's is
  the airframe file's, the value at start), ``min``, ``max``, ``units``, ``shortDesc``,
  ``longDesc``, ``group``, ``decimalPlaces``, ``rebootRequired``; built from the one parameter
  declaration the PARAM protocol serves (``autopilot.parameters.Parameters``: the flight
  stack's table and the flying law's own), so the two never disagree.
- :data:`autopilot.mavlink.events.EVENTS_PATH`: the events metadata (type 4), what the events
  and the health-and-arming-check report mean (``autopilot.mavlink.events``).
- COMPONENT_METADATA carries the general file's URI and its MAVLink CRC32. Plain JSON, not
  ``.xz``: MAVSDK and QGroundControl take both.
"""

from __future__ import annotations

import json
import math

from autopilot.mavlink.events import EVENTS_PATH, events_metadata
from autopilot.mavlink.ftp import crc32

GENERAL_PATH = "/etc/extras/component_general.json"
PARAMETERS_PATH = "/etc/extras/parameters.json"
METADATA_TYPE_PARAMETER = 1
METADATA_TYPE_EVENTS = 4
#: the group of each kind of parameter (QGroundControl's parameter editor shows them so)
_GROUPS = {"commander": "Commander", "controller": "Controller", "belief": "Belief airframe",
           "allocation": "Control allocation", "sim": "Simulator"}


def _decimals(spec) -> int:
    return 0 if spec.type == "int" else 3


def parameter_metadata(params) -> dict:
    """The PX4 ``parameters.json`` of ``params`` (``autopilot.parameters.Parameters``)."""
    out = []
    for s in params.specs:
        default = s.default if math.isfinite(s.default) else params.values[s.name]
        entry = {"name": s.name, "type": "Int32" if s.type == "int" else "Float",
                 "default": int(default) if s.type == "int" else float(default),
                 "min": int(s.min) if s.type == "int" else float(s.min),
                 "max": int(s.max) if s.type == "int" else float(s.max),
                 "units": s.unit, "shortDesc": s.description.split(";")[0][:120], "longDesc": s.description,
                 "group": _GROUPS.get(s.kind, s.kind.title()), "category": "Standard",
                 "decimalPlaces": _decimals(s), "rebootRequired": False, "volatile": False}
        out.append(entry)
    return {"version": 1, "parameters": out}


def metadata_files(params) -> dict[str, bytes]:
    """The files of the FTP tree: the parameter and events metadata and the general file pointing at them."""
    files = {PARAMETERS_PATH: json.dumps(parameter_metadata(params), indent=1).encode("utf-8"),
             EVENTS_PATH: json.dumps(events_metadata(), indent=1).encode("utf-8")}
    general = {"version": 1, "metadataTypes": [
        {"type": kind, "uri": "mftp:/" + path, "fileCrc": crc32(files[path])}
        for kind, path in ((METADATA_TYPE_PARAMETER, PARAMETERS_PATH), (METADATA_TYPE_EVENTS, EVENTS_PATH))]}
    return {**files, GENERAL_PATH: json.dumps(general, indent=1).encode("utf-8")}


def general_uri() -> str:
    """The general metadata file's URI, as COMPONENT_METADATA carries it."""
    return "mftp:/" + GENERAL_PATH
