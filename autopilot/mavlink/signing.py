"""MAVLink 2 message signing on the GCS and API links, as PX4 applies it.

A signed frame ends with a 13-byte trailer: link id (1 byte), a 48-bit timestamp in 10 µs units
since 2015-01-01 00:00 UTC, and the first 6 bytes of SHA-256(secret ‖ header ‖ payload ‖ CRC ‖
link id ‖ timestamp). With a key set, :meth:`Verifier.check` accepts a frame when:

- it is signed with this key (the 6 bytes match), and
- its timestamp is newer than the last one accepted on its *stream* (link id, system,
  component), or, for a stream not seen yet, at most one minute behind the newest timestamp
  this side knows (its own clock or any accepted frame's);

and otherwise refuses it as ``unsigned`` (no trailer; ``RADIO_STATUS`` is accepted unsigned, as
PX4 does, since radios inject it), ``bad_signature`` (another key, or a frame altered after
signing) or ``replay`` (a timestamp not newer than its stream's, or too old a new stream).

The signature is checked *before* a stream's timestamp is recorded: a forged frame cannot move a
stream ahead and lock out its real sender (pymavlink's own ``check_signature`` records first).

Sending: the same ``MAVLink`` packer signs every frame it packs (pymavlink's ``signing``
fields); its timestamp goes up by one per frame and never goes below the newest accepted one.
The starting timestamp comes from the caller (the process shell reads the wall clock once, as
the protocol defines it; the logic here never does).
"""

from __future__ import annotations

import hashlib
import struct

from autopilot.mavlink.dialect import mavlink

SIGNATURE_LEN = 13                        #: link id, 6-byte timestamp, 6-byte signature
NEW_STREAM_WINDOW = 6_000_000             #: one minute in 10 µs units
EPOCH_2015_S = 1_420_070_400              #: 2015-01-01 00:00:00 UTC, Unix seconds
UNSIGNED_OK = frozenset({mavlink.MAVLINK_MSG_ID_RADIO_STATUS})
REASONS = ("unsigned", "bad_signature", "replay")


def timestamp_of(unix_s: float) -> int:
    """MAVLink 2's signing timestamp (10 µs units since 2015-01-01) of a Unix time."""
    return max(0, int((unix_s - EPOCH_2015_S) * 100_000))


def sign_with(mav, key: bytes, timestamp: int, link_id: int = 0) -> None:
    """Make the pymavlink packer ``mav`` sign every frame with ``key`` from ``timestamp`` on."""
    if len(key) != 32:
        raise ValueError(f"a MAVLink 2 signing key is 32 bytes, got {len(key)}")
    mav.signing.secret_key = bytes(key)
    mav.signing.sign_outgoing = True
    mav.signing.link_id = int(link_id)
    mav.signing.timestamp = max(int(timestamp), int(mav.signing.timestamp))


def frame_signature(frame: bytes) -> tuple[int, int, bytes] | None:
    """(link id, timestamp, 6 signature bytes) of a signed MAVLink 2 frame, None if unsigned."""
    if len(frame) < 12 + SIGNATURE_LEN or frame[0] != 0xFD or not frame[2] & 0x01:
        return None
    lo, hi = struct.unpack("<IH", frame[-12:-6])
    return frame[-13], lo | hi << 32, bytes(frame[-6:])


def signature(key: bytes, frame: bytes) -> bytes:
    """The 6-byte signature of a signed frame's bytes before its signature."""
    return hashlib.sha256(key + bytes(frame[:-6])).digest()[:6]


class Verifier:
    """Checks received frames against a key; ``packer`` is the sending side whose timestamp
    follows the newest accepted one. :attr:`counts` by outcome."""

    def __init__(self, key: bytes, packer):
        self.key = bytes(key)
        self.packer = packer
        self.streams: dict[tuple[int, int, int], int] = {}
        self.counts = {"accepted": 0, "unsigned_allowed": 0, **{r: 0 for r in REASONS}}

    def set_key(self, key: bytes, timestamp: int) -> None:
        """A new key (``SETUP_SIGNING``): new streams, the sender signs with it from ``timestamp``."""
        self.key = bytes(key)
        self.streams.clear()
        sign_with(self.packer, key, timestamp, self.packer.signing.link_id)

    def check(self, frame: bytes, msg_id: int, src_system: int, src_component: int) -> str | None:
        """None when the frame is accepted, else the reason it is refused (one of :data:`REASONS`)."""
        sig = frame_signature(frame)
        if sig is None:
            if msg_id in UNSIGNED_OK:
                self.counts["unsigned_allowed"] += 1
                return None
            return self._refuse("unsigned")
        link_id, ts, sig6 = sig
        if signature(self.key, frame) != sig6:
            return self._refuse("bad_signature")
        stream = (link_id, src_system, src_component)
        last = self.streams.get(stream)
        if last is not None and ts <= last:
            return self._refuse("replay")
        if last is None and ts + NEW_STREAM_WINDOW < self.newest:
            return self._refuse("replay")
        self.streams[stream] = ts
        self.packer.signing.timestamp = max(self.packer.signing.timestamp, ts)
        self.counts["accepted"] += 1
        return None

    @property
    def newest(self) -> int:
        """The newest timestamp this side knows: its own (it only goes up) or an accepted one's."""
        return int(self.packer.signing.timestamp)

    def _refuse(self, reason: str) -> str:
        self.counts[reason] += 1
        return reason

    @property
    def refused(self) -> int:
        return sum(self.counts[r] for r in REASONS)
