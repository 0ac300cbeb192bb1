"""MAVLink FTP on the vehicle's side (FILE_TRANSFER_PROTOCOL, 110): the read side, as PX4 serves
it and MAVSDK's ``ftp`` plugin and ``component_metadata`` read it, over a small read-only tree.

Payload (251 bytes, little endian): uint16 ``seq``, uint8 ``session``, ``opcode``, ``size``,
``req_opcode``, ``burst_complete``, padding, uint32 ``offset``, 239 bytes of ``data``. Every
answer has ``seq`` + 1 of its request (a burst's packets + 1, + 2, ...), its ``req_opcode``, and
is an ACK (128) or a NAK (129, ``data[0]`` the error: 1 Fail, 3 InvalidDataSize, 4
InvalidSession, 6 EOF, 7 UnknownCommand, 9 FileProtected, 10 FileNotFound).

- ListDirectory (3): ``offset`` the first entry; entries ``F<name>\\t<size>\\0`` and
  ``D<name>\\0`` as many as fit; NAK EOF past the last. ListDirectoryWithTime (16) is NAKed
  UnknownCommand, and MAVSDK falls back to 3.
- OpenFileRO (4): session 0 (one, as PX4; an open session is reopened, as a client re-sending
  its open after a lost answer expects), ACK with the file's size (uint32).
- ReadFile (5): ``size`` bytes (at most 239) from ``offset``, the offset echoed; NAK EOF at or
  past the end.
- BurstReadFile (15): the file from ``offset`` in 239-byte packets, :data:`BURST_PER_STEP` per
  sample (:meth:`FtpServer.pump`), the last with ``burst_complete`` 1; a new request stops the
  old burst; a client fills a lost packet with ReadFile.
- TerminateSession (1) and ResetSessions (2): ACK (whether a session was open or not).
- CalcFileCRC32 (14): the file's MAVLink CRC32 (:func:`crc32`).
- Writing (create, write, remove, mkdir, rmdir, truncate, rename): NAK FileProtected; anything
  else NAK UnknownCommand.

Paths are absolute or relative to the root; ``..`` never leaves it. :class:`FtpServer` is pure
(the tree and the send callable are given); :class:`VirtualTree` is the files it serves: blobs
built in memory (the component metadata) and read-only mounts of directories (the run folders).
"""

from __future__ import annotations

import os
import posixpath
import struct
import zlib
from typing import Callable, Protocol

DATA_LEN = 239
PAYLOAD_LEN = 12 + DATA_LEN
BURST_PER_STEP = 8                   #: burst packets sent per sample at most
ACK, NAK = 128, 129
TERMINATE, RESET, LIST, OPEN_RO, READ, BURST, CRC32, LIST_WITH_TIME = 1, 2, 3, 4, 5, 15, 14, 16
WRITES = {6, 7, 8, 9, 10, 11, 12, 13}    # create, write, remove, mkdir, rmdir, open for writing, truncate, rename
E_FAIL, E_SIZE, E_SESSION, E_EOF, E_UNKNOWN, E_PROTECTED, E_NOT_FOUND = 1, 3, 4, 6, 7, 9, 10
_HEADER = struct.Struct("<HBBBBBBI")


def crc32(data: bytes) -> int:
    """MAVLink's CRC32 (``crc32.cpp`` of MAVSDK, PX4's ``crc32_part``): the reflected polynomial
    0xEDB88320 from 0 with no final XOR, i.e. zlib's register without its two inversions."""
    return zlib.crc32(data, 0xFFFFFFFF) ^ 0xFFFFFFFF


class FtpTree(Protocol):
    """A read-only tree: a directory's entries, a file's size and bytes (normalised paths)."""

    def entries(self, path: str) -> list[tuple[str, bool, int]] | None: ...   #: (name, is_dir, size); None: none

    def size(self, path: str) -> int | None: ...                           #: None: not a file

    def read(self, path: str, offset: int, count: int) -> bytes: ...


def normalise(raw: bytes) -> str | None:
    """A request's path as ``/a/b`` (None for one that climbs above the root or is not text)."""
    try:
        text = raw.split(b"\0", 1)[0].decode("utf-8")
    except UnicodeDecodeError:
        return None
    parts = []
    for p in text.replace("\\", "/").split("/"):
        if p in ("", "."):
            continue
        if p == "..":
            if not parts:
                return None
            parts.pop()
            continue
        parts.append(p)
    return "/" + "/".join(parts)


class VirtualTree:
    """Files held in memory (``files``: path -> bytes, e.g. ``/etc/extras/parameters.json``) and
    directories of the disk mounted read-only (``mounts``: path -> directory)."""

    def __init__(self, files: dict[str, bytes] | None = None, mounts: dict[str, str] | None = None):
        self.files = {posixpath.normpath("/" + k.lstrip("/")): bytes(v) for k, v in (files or {}).items()}
        self.mounts = {posixpath.normpath("/" + k.lstrip("/")): os.path.abspath(v) for k, v in (mounts or {}).items()}

    def _disk(self, path: str) -> str | None:
        for mount, root in self.mounts.items():
            if path == mount or path.startswith(mount + "/"):
                return os.path.join(root, *path[len(mount):].split("/"))
        return None

    def _virtual_dirs(self) -> set[str]:
        dirs = {"/"}
        for p in [*self.files, *self.mounts]:
            parts = p.split("/")[1:-1]
            for k in range(len(parts)):
                dirs.add("/" + "/".join(parts[:k + 1]))
        return dirs

    def entries(self, path: str):
        disk = self._disk(path)
        if disk is not None:
            try:
                names = sorted(os.listdir(disk))
            except OSError:
                return None
            out = []
            for n in names:
                full = os.path.join(disk, n)
                if os.path.isdir(full):
                    out.append((n, True, 0))
                elif os.path.isfile(full):
                    out.append((n, False, os.path.getsize(full)))
            return out
        if path not in self._virtual_dirs():
            return None
        prefix = "" if path == "/" else path
        seen: dict[str, tuple[str, bool, int]] = {}
        for p in [*self.files, *self.mounts]:
            if p.startswith(prefix + "/"):
                name, *rest = p[len(prefix) + 1:].split("/")
                is_dir = bool(rest) or p in self.mounts
                seen[name] = (name, is_dir, 0 if is_dir else len(self.files[p]))
        return [seen[k] for k in sorted(seen)]

    def size(self, path: str):
        if path in self.files:
            return len(self.files[path])
        disk = self._disk(path)
        if disk is not None and os.path.isfile(disk):
            return os.path.getsize(disk)
        return None

    def read(self, path: str, offset: int, count: int) -> bytes:
        if path in self.files:
            return self.files[path][offset:offset + count]
        disk = self._disk(path)
        try:
            with open(disk, "rb") as fh:
                fh.seek(offset)
                return fh.read(count)
        except (OSError, TypeError):
            return b""


class FtpServer:
    """The vehicle's FTP (module docstring). ``send(msg, addr)`` sends a pymavlink message."""

    def __init__(self, tree: FtpTree, mav, send: Callable):
        self.tree = tree
        self.mav = mav
        self._send = send
        self._open: tuple[str, int] | None = None        # session 0: (path, size)
        self._burst: tuple | None = None                 # (addr, target, seq, offset)
        self.requests = 0

    def _reply(self, addr, target, seq: int, session: int, opcode: int, req: int, data: bytes = b"",
               offset: int = 0, burst_complete: int = 0) -> None:
        payload = _HEADER.pack(seq & 0xFFFF, session, opcode, len(data), req, burst_complete, 0, offset) + data
        self._send(self.mav.file_transfer_protocol_encode(0, target[0], target[1],
                                                          list(payload.ljust(PAYLOAD_LEN, b"\0"))), addr)

    def _nak(self, addr, target, seq, session, req, error: int) -> None:
        self._reply(addr, target, seq, session, NAK, req, bytes([error]))

    def handle(self, m, addr) -> None:
        """One FILE_TRANSFER_PROTOCOL from a client."""
        p = bytes(m.payload)
        if len(p) < 12:
            return
        seq, session, opcode, size, _req, _burst, _pad, offset = _HEADER.unpack_from(p)
        if opcode in (ACK, NAK):
            return                                   # the other side's answers: not ours to take
        self.requests += 1
        target = (m.get_srcSystem(), m.get_srcComponent())
        data = p[12:12 + min(size, DATA_LEN)]
        reply = seq + 1
        if opcode != BURST:
            self._burst = None                       # any other request ends a burst in progress
        if opcode in (TERMINATE, RESET):
            self._open = None
            self._reply(addr, target, reply, session, ACK, opcode)
        elif opcode == LIST:
            self._list(addr, target, reply, session, data, offset)
        elif opcode in (OPEN_RO, CRC32):
            path = normalise(data)
            size = None if path is None else self.tree.size(path)
            if size is None:
                self._nak(addr, target, reply, session, opcode, E_NOT_FOUND)
            elif opcode == CRC32:
                self._reply(addr, target, reply, session, ACK, opcode,
                            struct.pack("<I", crc32(self.tree.read(path, 0, size))))
            else:
                self._open = (path, size)
                self._reply(addr, target, reply, 0, ACK, opcode, struct.pack("<I", size))
        elif opcode in (READ, BURST):
            if self._open is None or session != 0:
                self._nak(addr, target, reply, session, opcode, E_SESSION)
            elif offset >= self._open[1]:
                self._nak(addr, target, reply, session, opcode, E_EOF)
            elif opcode == READ:
                chunk = self.tree.read(self._open[0], offset, min(size or DATA_LEN, DATA_LEN))
                self._reply(addr, target, reply, session, ACK, opcode, chunk, offset)
            else:
                self._burst = (addr, target, reply, offset)
                self.pump()
        elif opcode in WRITES:
            self._nak(addr, target, reply, session, opcode, E_PROTECTED)
        else:
            self._nak(addr, target, reply, session, opcode, E_UNKNOWN)

    def _list(self, addr, target, reply, session, data, offset) -> None:
        path = normalise(data)
        entries = None if path is None else self.tree.entries(path)
        if entries is None:
            self._nak(addr, target, reply, session, LIST, E_NOT_FOUND)
            return
        if offset >= len(entries):
            self._nak(addr, target, reply, session, LIST, E_EOF)
            return
        out = b""
        for name, is_dir, size in entries[offset:]:
            entry = (f"D{name}" if is_dir else f"F{name}\t{size}").encode("utf-8") + b"\0"
            if len(out) + len(entry) > DATA_LEN:
                break
            out += entry
        self._reply(addr, target, reply, session, ACK, LIST, out, offset)

    def pump(self) -> None:
        """The next packets of a burst in progress (called once per sample)."""
        if self._burst is None or self._open is None:
            self._burst = None
            return
        addr, target, seq, offset = self._burst
        path, size = self._open
        for _ in range(BURST_PER_STEP):
            chunk = self.tree.read(path, offset, DATA_LEN)
            last = not chunk or offset + len(chunk) >= size
            self._reply(addr, target, seq, 0, ACK, BURST, chunk, offset, burst_complete=int(last))
            seq += 1
            offset += len(chunk)
            if last:
                self._burst = None
                return
        self._burst = (addr, target, seq, offset)
