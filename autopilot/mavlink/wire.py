"""MAVLink 2 framing on precomputed ``struct`` layouts: the HIL link's codec.

pymavlink builds a message object per frame and re-derives its layout on every call (the costs
beside this codec's: ``BENCHMARKS.md``).
The lockstep link exchanges a handful of fixed messages thousands of times a second, so this
module precomputes, once per message, the layout pymavlink itself declares (the ``struct``
format of its fields in wire order, its ``crc_extra``, its id) and frames and parses bytes
with one ``struct`` call each:

- :class:`Layout` - one message's wire layout, taken from pymavlink's class for it (never typed
  in: the dialect is the one source of the formats and CRC extras).
- :class:`Framer` - a sender (system, component, sequence number): :meth:`Framer.frame`
  is the MAVLink 2 frame of a payload, byte-identical to pymavlink's ``msg.pack(mav)`` with
  ``mav.seq`` at the framer's sequence number (trailing zero bytes of the payload truncated, as
  MAVLink 2 requires; the X.25 CRC over the header and payload with the ``crc_extra``). Unlike
  ``pack``, which leaves ``mav.seq`` alone, each frame advances the sequence (as
  ``MAVLink.send`` does), so a receiver can count losses.
- :class:`FrameParser` - the frames of one datagram: the known layouts unpacked into flat
  tuples in wire order, the others left as raw frames for pymavlink (the rare messages of the
  link: HEARTBEAT, PARAM_SET).

What it rejects, counted as bad frames (everything pymavlink's parser rejects, and more):
bytes before a frame's start marker (one bad run, as pymavlink's robust parsing reports them),
a frame whose CRC (with the message's ``crc_extra``) fails, unknown incompatibility flags (the
MAVLink 2 spec; pymavlink too), a frame cut short by the datagram's end (pymavlink would wait
for the next datagram; a HIL datagram holds whole frames), and MAVLink 1 frames (the link speaks
MAVLink 2 only). A signed frame is accepted unverified, as pymavlink without a key does: the HIL
link is not signed. As in pymavlink, a payload shorter than the layout is zero-padded and a
longer one cut to the layout.

``tests/test_wire.py`` checks both directions against pymavlink over random values and random
corruptions (Hypothesis).
"""

from __future__ import annotations

import math
import struct

from fastcrc.crc16 import mcrf4xx

from autopilot.mavlink.dialect import mavlink

MAGIC_V2 = 0xFD
MAGIC_V1 = 0xFE
HEADER_LEN = 10
SIGNATURE_LEN = 13
IFLAG_SIGNED = 0x01
_HEADER = struct.Struct("<BBBBBBBHB")     # magic, len, incompat, compat, seq, sys, comp, id[0:16], id[16:24]
_CRC = struct.Struct("<H")
_MIN_FRAME = HEADER_LEN + 2


def all_finite(*values) -> bool:
    """Every value finite, by one sum: a NaN or an infinity makes the sum non-finite, and the
    float32 and integer fields of a MAVLink payload cannot overflow a float64 sum."""
    return math.isfinite(sum(values, 0.0))


class Layout:
    """The wire layout of one message of the dialect (pymavlink's declaration of it).

    ``fields``: the wire-order field names, an array field once per element (``controls[0]``,
    ...); a payload is the flat tuple of their values in that order (``struct`` packs it)."""

    __slots__ = ("name", "msgid", "crc_extra", "struct", "size", "fields", "_extra")

    def __init__(self, name: str):
        cls = mavlink.mavlink_map[getattr(mavlink, "MAVLINK_MSG_ID_" + name)]
        self.name = name
        self.msgid = int(cls.id)
        self.crc_extra = int(cls.crc_extra)
        self.struct = struct.Struct(cls.unpacker.format)
        self.size = self.struct.size
        fields = []
        types = dict(zip(cls.fieldnames, cls.fieldtypes))        # declared order
        for fname, n in zip(cls.ordered_fieldnames, cls.array_lengths):   # wire order
            if n and types[fname] != "char":
                fields.extend(f"{fname}[{i}]" for i in range(n))
            else:
                fields.append(fname)
        self.fields = tuple(fields)
        self._extra = bytes((self.crc_extra,))

    def index(self, field: str) -> int:
        """The position of ``field`` (``"controls[3]"`` for an array element) in a payload."""
        return self.fields.index(field)

    def payload(self, values) -> bytes:
        """The full (untruncated) payload of a flat tuple in wire order."""
        return self.struct.pack(*values)


class Framer:
    """A MAVLink 2 sender: its system and component ids and its sequence number."""

    __slots__ = ("system", "component", "seq")

    def __init__(self, system: int, component: int, seq: int = 0):
        if not (0 <= system <= 255 and 0 <= component <= 255):
            raise ValueError(f"MAVLink ids are 0-255, got system {system}, component {component}")
        self.system = system
        self.component = component
        self.seq = seq & 0xFF

    def frame(self, layout: Layout, values) -> bytes:
        """The frame of one message (``values``: the flat payload in wire order, see
        :class:`Layout`); advances the sequence number."""
        payload = layout.struct.pack(*values).rstrip(b"\x00") or b"\x00"
        msgid = layout.msgid
        head = _HEADER.pack(MAGIC_V2, len(payload), 0, 0, self.seq, self.system, self.component, msgid & 0xFFFF,
                            msgid >> 16)
        self.seq = (self.seq + 1) & 0xFF
        body = head + payload
        return body + _CRC.pack(mcrf4xx(body[1:] + layout._extra))


class FrameParser:
    """The frames of a datagram, the known ``layouts`` unpacked (see :meth:`parse`)."""

    __slots__ = ("layouts",)

    def __init__(self, layouts):
        self.layouts = {lay.msgid: lay for lay in layouts}

    def parse(self, data: bytes) -> tuple[list, list, int]:
        """``(known, other, bad)``: ``known`` the frames of a known layout as ``(layout, system,
        component, values)`` (``values`` the flat payload, wire order), ``other`` the raw bytes of
        each other well-delimited MAVLink 2 frame (its CRC is not checked here: its message's
        extra is pymavlink's to know), ``bad`` the number of rejected frames and junk runs."""
        known = []
        other = []
        bad = 0
        n = len(data)
        i = 0
        layouts = self.layouts
        while i < n:
            magic = data[i]
            if magic != MAGIC_V2 and magic != MAGIC_V1:
                j = i + 1
                while j < n and data[j] != MAGIC_V2 and data[j] != MAGIC_V1:
                    j += 1
                bad += 1
                i = j
                continue
            if n - i < 3:
                return known, other, bad + 1
            mlen = data[i + 1]
            if magic == MAGIC_V1:
                bad += 1                               # MAVLink 1: not spoken on this link
                i += 6 + mlen + 2
                continue
            flags = data[i + 2]
            end = i + HEADER_LEN + mlen + 2 + (SIGNATURE_LEN if flags & IFLAG_SIGNED else 0)
            if end > n:
                return known, other, bad + 1           # cut short
            if flags & ~IFLAG_SIGNED:
                bad += 1
                i = end
                continue
            msgid = data[i + 7] | data[i + 8] << 8 | data[i + 9] << 16
            lay = layouts.get(msgid)
            if lay is None:
                other.append(data[i:end])
                i = end
                continue
            p_end = i + HEADER_LEN + mlen
            if mcrf4xx(data[i + 1:p_end] + lay._extra) != data[p_end] | data[p_end + 1] << 8:
                bad += 1
                i = end
                continue
            payload = data[i + HEADER_LEN:p_end]
            if mlen < lay.size:
                payload += bytes(lay.size - mlen)
            elif mlen > lay.size:
                payload = payload[:lay.size]
            known.append((lay, data[i + 5], data[i + 6], lay.struct.unpack(payload)))
            i = end
        return known, other, bad
