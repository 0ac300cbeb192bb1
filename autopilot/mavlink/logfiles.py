"""Log download over MAVLink, as PX4 serves it (``mavlink_log_handler``): LOG_REQUEST_LIST (117)
-> one LOG_ENTRY (118) per log, LOG_REQUEST_DATA (119) -> LOG_DATA (120) in 90-byte pieces,
LOG_ERASE (121), LOG_REQUEST_END (122).

- The logs are the ULogs of the vehicle's run folders (:class:`LogDirectory`): ``flight.ulg`` of
  every ``ROOT/YYYY-MM-DD/HH-MM-SS[-iN]`` folder of this instance, oldest first, ids ``0 ..
  n - 1`` (MAVSDK's ``log_files`` numbers them so); the run flying now is the last, with the size
  it had when listed. ``time_utc`` is the folder's name read as UTC (the wall clock named the
  folder; nothing here reads it). No log: one LOG_ENTRY with ``num_logs`` 0, as the protocol says.
- The list is taken at LOG_REQUEST_LIST and ids keep to it until the next list (a request
  before any list lists first).
- A LOG_REQUEST_DATA (``ofs``, ``count``; ``0xFFFFFFFF`` = to the end, MAVProxy's) replaces the
  transfer in progress, as PX4's: its data goes out :data:`PIECES_PER_STEP` LOG_DATA per
  sample (:meth:`LogServer.pump`), so a download never stalls the loop; a lost piece is asked
  for again by the client (MAVSDK re-requests its missing range, MAVProxy its gaps) and served
  again. An offset at or past the end gets one LOG_DATA with ``count`` 0 (the end of the log);
  an id out of the list gets the same, and a STATUSTEXT saying so.
- LOG_ERASE deletes the ULogs of the finished runs (never the one being written), as PX4 erases
  its log directory; LOG_REQUEST_END stops a transfer.

:class:`LogServer` is pure (no files, sockets or clocks: the store and the send callable are
given); :class:`LogDirectory` is the process shell's file side.
"""

from __future__ import annotations

import calendar
import os
import re
from typing import Callable, NamedTuple, Protocol

LOG_DATA_LEN = 90                     #: bytes of one LOG_DATA
PIECES_PER_STEP = 4                   #: LOG_DATA sent per sample at most (180 kB per simulated second at 500 Hz)
TO_THE_END = 0xFFFFFFFF
ULOG_NAME = "flight.ulg"

_FOLDER = re.compile(r"^(\d{4})-(\d{2})-(\d{2})/(\d{2})-(\d{2})-(\d{2})(-i(\d+))?(-\d+)?$")


class LogEntry(NamedTuple):
    path: str
    size: int                         #: bytes, when listed
    time_utc: int                     #: s since 1970 (0 when unknown)


class LogStore(Protocol):
    """Where the logs are (the process shell's files)."""

    def entries(self) -> list[LogEntry]: ...                  #: oldest first

    def read(self, entry: LogEntry, ofs: int, count: int) -> bytes: ...

    def erase(self, entries: list[LogEntry]) -> int: ...       #: how many were deleted


def folder_time(rel: str) -> tuple[int, int | None] | None:
    """(UTC seconds, instance or None) of a run folder ``YYYY-MM-DD/HH-MM-SS[-iN][-k]`` relative
    to the root, or None when the name is not one."""
    m = _FOLDER.match(rel.replace(os.sep, "/"))
    if m is None:
        return None
    y, mo, d, h, mi, s = (int(m.group(k)) for k in range(1, 7))
    try:
        t = calendar.timegm((y, mo, d, h, mi, s, 0, 0, 0))
    except (ValueError, OverflowError):
        return None
    return t, (int(m.group(8)) if m.group(8) is not None else None)


class LogDirectory:
    """The ULogs of the run folders under ``root`` of one instance (the instance of
    ``current``, the ULog being written now: its folder's ``-iN``, or none)."""

    def __init__(self, root: str, current: str | None = None):
        self.root = os.path.abspath(root)
        self.current = os.path.abspath(current) if current is not None else None
        self.instance = None
        if self.current is not None:
            rel = os.path.relpath(os.path.dirname(self.current), self.root)
            named = folder_time(rel)
            self.instance = named[1] if named is not None else None

    def entries(self) -> list[LogEntry]:
        out = []
        try:
            days = sorted(os.listdir(self.root))
        except OSError:
            return []
        for day in days:
            try:
                runs = sorted(os.listdir(os.path.join(self.root, day)))
            except OSError:
                continue
            for run in runs:
                named = folder_time(f"{day}/{run}")
                path = os.path.join(self.root, day, run, ULOG_NAME)
                if named is None or named[1] != self.instance:
                    continue
                try:
                    size = os.path.getsize(path)
                except OSError:
                    continue
                out.append(LogEntry(path, size, named[0]))
        return out

    def read(self, entry: LogEntry, ofs: int, count: int) -> bytes:
        try:
            with open(entry.path, "rb") as fh:
                fh.seek(ofs)
                return fh.read(max(0, min(count, entry.size - ofs)))
        except OSError:
            return b""

    def erase(self, entries: list[LogEntry]) -> int:
        n = 0
        for e in entries:
            if e.path == self.current:
                continue
            try:
                os.remove(e.path)
                n += 1
            except OSError:
                pass
        return n


class LogServer:
    """The vehicle's side of the log protocol (module docstring). ``send(msg, addr)`` sends a
    pymavlink message to one link; ``say(text)`` tells the operator (a STATUSTEXT)."""

    def __init__(self, store: LogStore | None, mav, send: Callable, say: Callable[[str], None]):
        self.store = store
        self.mav = mav
        self._send = send
        self._say = say
        self._list: list[LogEntry] | None = None
        self._transfer: tuple | None = None          # (addr, id, entry, next offset, end offset)
        self.served_pieces = 0

    def _entries(self) -> list[LogEntry]:
        if self._list is None:
            self._list = self.store.entries() if self.store is not None else []
        return self._list

    def request_list(self, m, addr) -> None:
        self._list = None
        logs = self._entries()
        n = len(logs)
        if n == 0:
            self._send(self.mav.log_entry_encode(0, 0, 0, 0, 0), addr)
            return
        first, last = max(0, int(m.start)), min(n - 1, int(m.end))
        for i in range(first, last + 1):
            e = logs[i]
            self._send(self.mav.log_entry_encode(i, n, n - 1, e.time_utc & 0xFFFFFFFF, e.size & 0xFFFFFFFF), addr)

    def request_data(self, m, addr) -> None:
        logs = self._entries()
        i, ofs, count = int(m.id), int(m.ofs), int(m.count)
        if not 0 <= i < len(logs):
            self._transfer = None
            have = f"{len(logs)}: 0..{len(logs) - 1}" if logs else "none"
            self._say(f"log {i}: no such log (the vehicle has {have})")
            self._send(self.mav.log_data_encode(i & 0xFFFF, ofs & 0xFFFFFFFF, 0, [0] * LOG_DATA_LEN), addr)
            return
        e = logs[i]
        end = e.size if count == TO_THE_END else min(e.size, ofs + max(0, count))
        if ofs >= end:
            self._transfer = None
            self._send(self.mav.log_data_encode(i, ofs & 0xFFFFFFFF, 0, [0] * LOG_DATA_LEN), addr)
            return
        self._transfer = (addr, i, e, ofs, end)

    def erase(self, m, addr) -> None:
        self._transfer = None
        logs = self.store.entries() if self.store is not None else []
        n = self.store.erase(logs) if self.store is not None else 0
        self._list = None
        self._say(f"logs erased: {n} of {len(logs)}, the current one kept")

    def request_end(self, m, addr) -> None:
        self._transfer = None

    @property
    def busy(self) -> bool:
        return self._transfer is not None

    def pump(self) -> None:
        """Send the next pieces of the transfer in progress (called once per sample)."""
        if self._transfer is None:
            return
        addr, i, e, ofs, end = self._transfer
        data = self.store.read(e, ofs, min(end - ofs, LOG_DATA_LEN * PIECES_PER_STEP))
        if not data:                                   # the file went away: the end
            self._transfer = None
            self._send(self.mav.log_data_encode(i, ofs, 0, [0] * LOG_DATA_LEN), addr)
            return
        for k in range(0, len(data), LOG_DATA_LEN):
            piece = data[k:k + LOG_DATA_LEN]
            self._send(self.mav.log_data_encode(i, ofs + k, len(piece), list(piece.ljust(LOG_DATA_LEN, b"\0"))), addr)
            self.served_pieces += 1
        ofs += len(data)
        self._transfer = None if ofs >= end else (addr, i, e, ofs, end)
