"""The MAVLink dialect (PX4 speaks ``common``) and its in-memory packer / parser.

pymavlink's ``MAVLink(file)`` object packs and parses bytes with no socket; the process shells
own the sockets. Everything else of the project takes MAVLink names from here.

pymavlink 2.4.50's ``common`` lacks messages of today's common.xml that PX4 and MAVSDK use
(:data:`EXTRA_MESSAGES`: COMPONENT_METADATA 397, the events protocol's EVENT 410,
CURRENT_EVENT_SEQUENCE 411, REQUEST_EVENT 412, RESPONSE_EVENT_ERROR 413); they are added to it here, from their
definitions in common.xml (name, id, fields in declaration order), by :func:`message_class`,
which lays them out as mavgen does (fields sorted by their type's size, largest first; the CRC
extra over the name and the wire-order fields): packed by ``<name>_encode``, parsed by every
parser of the dialect (``gcs.link``'s too, as the same module). A pymavlink that has them keeps
its own.
"""

from __future__ import annotations

import struct

from pymavlink.dialects.v20 import common as mavlink

#: the physics' component id (MAV_COMP_ID_SIM where the dialect has it)
SIM_COMPONENT = getattr(mavlink, "MAV_COMP_ID_SIM", 200)


def packer(system: int, component: int) -> mavlink.MAVLink:
    """A MAVLink 2 encoder for messages from ``system``/``component`` (no file: ``msg.pack``)."""
    return mavlink.MAVLink(None, srcSystem=system, srcComponent=component)


def parser() -> mavlink.MAVLink:
    """A MAVLink parser for raw datagrams (``parse_buffer``) that returns BAD_DATA for
    malformed frames instead of raising where pymavlink allows it."""
    rx = mavlink.MAVLink(None)
    rx.robust_parsing = True
    return rx


def parse_datagram(rx: mavlink.MAVLink, data: bytes) -> tuple[list, int]:
    """The good messages of one datagram and how many bad frames it held (pymavlink raises on
    some malformed frames even with robust parsing: those count as one bad frame).

    Each datagram is parsed on its own, as MAVLink over UDP frames it (a frame never spans two
    datagrams): what a truncated frame of an earlier datagram left in pymavlink's buffer is
    dropped first, or it would take this datagram's first frame with it."""
    rx.buf = bytearray()
    rx.buf_index = 0
    rx.expected_length = mavlink.HEADER_LEN_V1 + 2
    rx.have_prefix_error = False
    try:
        msgs = rx.parse_buffer(data) or []
    except Exception:
        return [], 1
    good = [m for m in msgs if m.get_type() != "BAD_DATA"]
    return good, len(msgs) - len(good)


_STRUCT = {"uint8_t": "B", "int8_t": "b", "uint16_t": "H", "int16_t": "h", "uint32_t": "I", "int32_t": "i",
           "uint64_t": "Q", "int64_t": "q", "float": "f", "double": "d", "char": "s"}

#: messages of common.xml pymavlink 2.4.50 does not have: (name, id, [(field, type, array length)])
EXTRA_MESSAGES = [
    ("COMPONENT_METADATA", 397, [("time_boot_ms", "uint32_t", 0), ("file_crc", "uint32_t", 0), ("uri", "char", 100)]),
    ("EVENT", 410, [("destination_component", "uint8_t", 0), ("destination_system", "uint8_t", 0),
                    ("id", "uint32_t", 0), ("event_time_boot_ms", "uint32_t", 0), ("sequence", "uint16_t", 0),
                    ("log_levels", "uint8_t", 0), ("arguments", "uint8_t", 40)]),
    ("CURRENT_EVENT_SEQUENCE", 411, [("sequence", "uint16_t", 0), ("flags", "uint8_t", 0)]),
    ("REQUEST_EVENT", 412, [("target_system", "uint8_t", 0), ("target_component", "uint8_t", 0),
                            ("first_sequence", "uint16_t", 0), ("last_sequence", "uint16_t", 0)]),
    ("RESPONSE_EVENT_ERROR", 413, [("target_system", "uint8_t", 0), ("target_component", "uint8_t", 0),
                                   ("sequence", "uint16_t", 0), ("sequence_oldest_available", "uint16_t", 0),
                                   ("reason", "uint8_t", 0)]),
]


def crc_extra(name: str, wire_fields) -> int:
    """A message's CRC extra (mavgen's ``message_checksum``): X.25 over ``NAME `` and each field
    in wire order as ``type name `` (its length byte after an array)."""
    text = bytearray((name + " ").encode("ascii"))
    for field, kind, n in wire_fields:
        text += f"{kind} {field} ".encode("ascii")
        if n:
            text.append(n)
    crc = mavlink.x25crc(bytes(text)).crc
    return (crc & 0xFF) ^ (crc >> 8)


def message_class(name: str, msg_id: int, fields):
    """A pymavlink message class of a common.xml definition (module docstring)."""
    size = {k: struct.calcsize(c if c != "s" else "c") for k, c in _STRUCT.items()}
    wire = sorted(fields, key=lambda f: -size[f[1]])          # stable: declaration order within a size
    codes = "".join((str(n) if n else "") + _STRUCT[k] for _, k, n in wire)
    names = [f[0] for f in fields]
    chars = {f for f, k, n in fields if k == "char"}

    def __init__(self, *values):
        mavlink.MAVLink_message.__init__(self, msg_id, name)
        self._fieldnames = names
        self._instance_field, self._instance_offset = None, -1
        for f, v in zip(names, values):
            if f in chars:
                raw = v if isinstance(v, bytes) else str(v).encode("ascii")
                setattr(self, "_" + f + "_raw", raw)
                v = raw.split(b"\x00", 1)[0].decode("ascii", errors="replace")
            setattr(self, f, v)

    def pack(self, mav, force_mavlink1: bool = False) -> bytes:
        vals = []
        for f, k, n in wire:
            v = getattr(self, "_" + f + "_raw") if f in chars else getattr(self, f)
            vals += list(v) if n and k != "char" else [v]
        return self._pack(mav, self.crc_extra, self.unpacker.pack(*vals), force_mavlink1=force_mavlink1)

    attrs = {"id": msg_id, "msgname": name, "fieldnames": names, "ordered_fieldnames": [f[0] for f in wire],
             "fieldtypes": [f[1] for f in fields], "fielddisplays_by_name": {}, "fieldenums_by_name": {},
             "fieldunits_by_name": {}, "native_format": bytearray(("<" + codes.replace("s", "c")).encode()),
             "orders": [wire.index(f) for f in fields], "lengths": [n if n and k != "char" else 1 for _, k, n in wire],
             "array_lengths": [f[2] for f in fields], "crc_extra": crc_extra(name, wire),
             "unpacker": struct.Struct("<" + codes), "instance_field": None, "instance_offset": -1,
             "__init__": __init__, "pack": pack}
    return type(f"MAVLink_{name.lower()}_message", (mavlink.MAVLink_message,), attrs)


def _add_extra_messages() -> None:
    for name, msg_id, fields in EXTRA_MESSAGES:
        if msg_id in mavlink.mavlink_map:
            continue
        cls = message_class(name, msg_id, fields)
        mavlink.mavlink_map[msg_id] = cls
        setattr(mavlink, f"MAVLINK_MSG_ID_{name}", msg_id)
        setattr(mavlink, cls.__name__, cls)

        def encode(self, *values, _cls=cls):
            return _cls(*values)
        setattr(mavlink.MAVLink, f"{name.lower()}_encode", encode)


_add_extra_messages()

__all__ = ["mavlink", "packer", "parser", "parse_datagram", "SIM_COMPONENT"]
