"""The MAVLink dialect (PX4 speaks ``common``) and its in-memory packer / parser.

pymavlink's ``MAVLink(file)`` object packs and parses bytes with no socket; the process shells
own the sockets. Everything else of the project takes MAVLink names from here.
"""

from __future__ import annotations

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


__all__ = ["mavlink", "packer", "parser", "parse_datagram", "SIM_COMPONENT"]
