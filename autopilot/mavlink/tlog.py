"""Telemetry logs (``.tlog``) of the ground-station and API links, as QGroundControl and
MAVProxy write them: per MAVLink frame an 8-byte big-endian timestamp in microseconds, then the
raw frame. pymavlink's ``mavutil.mavlink_connection("x.tlog")``, ``mavlogdump.py`` and
MAVExplorer read them.

Timestamps are **simulation** time (microseconds since the start of the run), not the wall
clock: a lockstep run's log has the same timing as a real-time one. Both directions are
logged, each frame on its own (a datagram holding several frames gives several records, so the
reader never mistakes a frame for a timestamp). Frames are stored as received or sent; a MAVLink
2 signature, when one is present, is stripped (its 13 bytes and the incompat flag) so that no
key material reaches a log.

The file is written as ``NAME.tlog.part`` and renamed to ``NAME.tlog`` when the log is closed
(the process's stop path): a finished run's log appears whole; a killed process leaves the
``.part``, readable up to its last whole frame.
"""

from __future__ import annotations

import os
import struct

from params.errors import BadInput

_STAMP = struct.Struct(">Q")
_SIGNED = 0x01          #: MAVLINK_IFLAG_SIGNED
_SIGNATURE_LEN = 13


def strip_signature(frame: bytes) -> bytes:
    """A MAVLink 2 frame without its signature (MAVLink 1 and unsigned frames unchanged)."""
    if len(frame) > 2 and frame[0] == 0xFD and frame[2] & _SIGNED and len(frame) >= 12 + frame[1] + _SIGNATURE_LEN:
        body = bytearray(frame[:len(frame) - _SIGNATURE_LEN])
        body[2] &= ~_SIGNED & 0xFF
        return bytes(body)
    return frame


class TlogWriter:
    """One link's telemetry log (see the module docstring)."""

    def __init__(self, path: str):
        if not path.endswith(".tlog"):
            raise BadInput(f"a telemetry log must end with .tlog, got {path!r}")
        self.path = path
        self.part = path + ".part"
        self._fh = open(self.part, "wb", buffering=1 << 16)
        self.frames = 0

    def write(self, t_us: int, frame: bytes) -> None:
        """Log one frame at simulation time ``t_us``."""
        if self._fh is None:
            return
        self._fh.write(_STAMP.pack(max(0, int(t_us))))
        self._fh.write(strip_signature(frame))
        self.frames += 1

    def close(self) -> str:
        """Flush, fsync and rename to the final name (idempotent); returns the path."""
        if self._fh is not None:
            self._fh.flush()
            os.fsync(self._fh.fileno())
            self._fh.close()
            self._fh = None
            os.replace(self.part, self.path)
        return self.path
