"""ULog, PX4's flight log format (<https://docs.px4.io/main/en/dev_log/ulog_file_format.html>),
written as the vehicle flies.

A file is a 16-byte header (``ULog`` magic ``55 4C 6F 67 01 12 35``, the version byte 1, the
uint64 start time in microseconds) and then messages, each a 3-byte header (uint16 payload size,
uint8 type) and its payload, little endian:

- the **definitions**: ``B`` flag bits first (no incompatible flag: nothing is appended later),
  ``F`` the formats (``name:type field;type[n] field;...``, the first field the uint64
  ``timestamp``), ``I`` the information (``sys_name``, ``ver_sw``, ...), ``P`` the parameters at
  start;
- the **data**: ``A`` a subscription (multi id, msg id, format name) before a topic's first
  sample, ``D`` a sample (msg id, then the format's fields packed without padding), ``P`` a
  parameter change, ``L`` a logged text (level ``'0'``..``'7'``, as syslog and MAV_SEVERITY;
  uint64 timestamp), ``S`` a sync marker (the 8 magic bytes pyulog resynchronises on).

:class:`UlogWriter` keeps the messages of the file in one buffer of whole messages and hands
it to the operating system when it passes :data:`FLUSH_BYTES` or at each sync marker: a
process killed at any point leaves a file that reads up to the last whole message written (the
reader stops at a message cut short); its memory stays that buffer however long the flight.
Closing writes what is left. Times are simulation microseconds (the header's start time too).
"""

from __future__ import annotations

import os
import struct
from dataclasses import dataclass, field
from typing import Sequence

from params.errors import BadInput

MAGIC = b"\x55\x4c\x6f\x67\x01\x12\x35"
VERSION = 1
SYNC_MAGIC = b"\x2f\x73\x13\x20\x25\x0c\xbb\x12"
FLUSH_BYTES = 1 << 16           #: the buffer handed to the file once it is this long

#: ULog field types and their ``struct`` codes
TYPES = {"int8_t": "b", "uint8_t": "B", "int16_t": "h", "uint16_t": "H", "int32_t": "i", "uint32_t": "I",
         "int64_t": "q", "uint64_t": "Q", "float": "f", "double": "d", "bool": "?", "char": "c"}

_HEADER = struct.Struct("<HB")
_MAX_PAYLOAD = 0xFFFF


@dataclass(frozen=True)
class Topic:
    """One ULog format: its name and its fields after the uint64 ``timestamp`` (``(type, name)``
    or ``(type, name, count)`` for an array), with the ``struct`` that packs a sample."""

    name: str
    fields: tuple = ()
    packer: struct.Struct = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        codes = "<HQ"                               # the msg id, then the timestamp
        for f in self.fields:
            kind, _name, *count = f
            if kind not in TYPES:
                raise ValueError(f"topic {self.name}: field {_name}: unknown ULog type {kind!r}")
            codes += (str(count[0]) if count else "") + TYPES[kind]
        object.__setattr__(self, "packer", struct.Struct(codes))

    def format_text(self) -> str:
        """The ``F`` message's text: ``name:uint64_t timestamp;float x;float[4] q;...``."""
        parts = ["uint64_t timestamp"]
        for kind, name, *count in self.fields:
            parts.append(f"{kind}[{count[0]}] {name}" if count else f"{kind} {name}")
        return f"{self.name}:" + "".join(p + ";" for p in parts)


def _message(kind: str, payload: bytes) -> bytes:
    if len(payload) > _MAX_PAYLOAD:
        raise ValueError(f"a ULog {kind!r} message of {len(payload)} bytes (at most {_MAX_PAYLOAD})")
    return _HEADER.pack(len(payload), ord(kind)) + payload


def _typed_value(name: str, value) -> tuple[str, bytes]:
    """An info or parameter value's ULog type and bytes: str -> ``char[n]``, bool and int ->
    ``int32_t``, float -> ``float`` (PX4's parameter types)."""
    if isinstance(value, str):
        data = value.encode("utf-8")
        return f"char[{len(data)}]", data
    if isinstance(value, (bool, int)):
        return "int32_t", struct.pack("<i", int(value))
    if isinstance(value, float):
        return "float", struct.pack("<f", value)
    raise TypeError(f"{name}: a ULog value is a str, an int or a float, not {type(value).__name__}")


def info_message(kind: str, key: str, value) -> bytes:
    """An ``I`` (information) or ``P`` (parameter) message: ``uint8 key length``, the key
    ``type name``, the value's bytes."""
    type_name, data = _typed_value(key, value)
    k = f"{type_name} {key}".encode("utf-8")
    if len(k) > 255:
        raise ValueError(f"ULog key {key!r} is longer than 255 bytes")
    return _message(kind, bytes([len(k)]) + k + data)


def parameter_value(spec_type: str, value: float):
    """A parameter's value as ULog stores it: an ``int`` parameter as int32, a ``float`` as float."""
    return int(value) if spec_type == "int" else float(value)


class UlogWriter:
    """A ULog file written as the flight goes (see the module docstring).

    ``topics``: every format the file may hold (their ``F`` messages are definitions; a topic is
    subscribed, ``A``, at its first sample); ``info``: key -> str, int or float; ``parameters``:
    name -> int or float (PX4 types: int32, float)."""

    def __init__(self, path: str, topics: Sequence[Topic], info: dict, parameters: dict, start_us: int = 0):
        if not path.endswith(".ulg"):
            raise BadInput(f"a ULog file must end with .ulg, got {path!r}")
        names = [t.name for t in topics]
        if len(set(names)) != len(names):
            raise ValueError(f"ULog topics named twice: {sorted({n for n in names if names.count(n) > 1})}")
        self.path = path
        self._ids: dict[str, int] = {}
        self._topics = {t.name: t for t in topics}
        self._buf = bytearray()
        self._fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        self.messages = 0
        self.bytes_written = 0
        self._buf += MAGIC + bytes([VERSION]) + struct.pack("<Q", max(0, int(start_us)))
        self._buf += _message("B", bytes(8) + bytes(8) + bytes(24))      # no flags, no appended data
        for t in topics:
            self._buf += _message("F", t.format_text().encode("ascii"))
        for key, value in info.items():
            self._buf += info_message("I", key, value)
        for name, value in parameters.items():
            self._buf += info_message("P", name, value)
        self._flush()

    def data(self, topic: Topic, t_us: int, *values) -> None:
        """One sample of ``topic`` at ``t_us``: ``values`` in the order of its fields, an array's
        elements one by one."""
        msg_id = self._ids.get(topic.name)
        if msg_id is None:
            if self._topics.get(topic.name) is not topic:
                raise KeyError(f"topic {topic.name!r} is not one of this log's formats")
            msg_id = self._ids[topic.name] = len(self._ids)
            self._append(_message("A", struct.pack("<BH", 0, msg_id) + topic.name.encode("ascii")))
        payload = topic.packer.pack(msg_id, max(0, int(t_us)), *values)
        self._buf += _HEADER.pack(len(payload), 68) + payload          # 68: 'D'
        self.messages += 1
        if len(self._buf) >= FLUSH_BYTES:
            self._flush()

    def parameter(self, name: str, value) -> None:
        """A parameter's new value (a ``P`` message in the data section; the reader stamps it
        with the last sample's time)."""
        self._append(info_message("P", name, value))

    def text(self, level: int, t_us: int, text: str) -> None:
        """A logged text (``L``) of syslog / MAV_SEVERITY ``level`` 0..7 at ``t_us``."""
        if not 0 <= level <= 7:
            raise ValueError(f"a ULog log level is 0..7, got {level}")
        self._append(_message("L", struct.pack("<BQ", ord("0") + level, max(0, int(t_us)))
                              + text.encode("utf-8")[:_MAX_PAYLOAD - 9]))

    def sync(self) -> None:
        """A sync marker, and the buffer to the file."""
        self._append(_message("S", SYNC_MAGIC))
        self._flush()

    def _append(self, message: bytes) -> None:
        self._buf += message
        self.messages += 1
        if len(self._buf) >= FLUSH_BYTES:
            self._flush()

    def _flush(self) -> None:
        if self._fd is None or not self._buf:
            return
        with memoryview(self._buf) as whole:
            view = whole
            while view:
                n = os.write(self._fd, view)
                view = view[n:]
            del view
        self.bytes_written += len(self._buf)
        self._buf.clear()

    @property
    def closed(self) -> bool:
        return self._fd is None

    def close(self) -> str:
        """Write what is left, fsync and close (idempotent); returns the path."""
        if self._fd is not None:
            self._flush()
            os.fsync(self._fd)
            os.close(self._fd)
            self._fd = None
        return self.path


# -- reading ---------------------------------------------------------------------------------------

def is_ulog(path: str) -> bool:
    """Whether the file at ``path`` starts with the ULog magic (False for a file too short)."""
    with open(path, "rb") as fh:
        return fh.read(len(MAGIC)) == MAGIC


def read_ulog(path: str, topics: Sequence[str] | None = None):
    """A ULog file read by pyulog (``pyulog.ULog``: ``data_list``, ``msg_info_dict``,
    ``initial_parameters``, ``changed_parameters``, ``logged_messages``), only ``topics`` when
    given; BadInput naming the file when it is missing, not a ULog, or unreadable. A file cut
    short (a killed writer's) reads up to its last whole message."""
    import pyulog

    if not os.path.isfile(path):
        raise BadInput(f"{path}: no such file" if not os.path.exists(path) else f"{path}: not a file")
    if not is_ulog(path):
        raise BadInput(f"{path}: not a ULog file (no ULog header)")
    try:
        return pyulog.ULog(path, list(topics) if topics is not None else None, disable_str_exceptions=True)
    except (pyulog.core.ULogException, ValueError, KeyError, IndexError, struct.error) as exc:
        raise BadInput(f"{path}: an unreadable ULog file ({exc})") from None


def topic_data(log, name: str) -> dict | None:
    """A topic's fields (name -> array, ``timestamp`` in us) of a read log, or None when the log
    has no sample of it (its first instance, multi id 0, when there are several)."""
    for d in log.data_list:
        if d.name == name and d.multi_id == 0:
            return d.data
    return None


def last_timestamp(path: str, tail: int = 1 << 20) -> int | None:
    """The latest sample time (us) of a ULog file, read from its last ``tail`` bytes only (from
    the first sync marker in them whose messages walk cleanly to the end, or from the header when
    the file is that short): what a run record needs of a long log without reading it. None when
    no sample is there (or the file cannot be read)."""
    try:
        with open(path, "rb") as fh:
            size = fh.seek(0, os.SEEK_END)
            start = max(0, size - tail)
            fh.seek(start)
            blob = fh.read()
    except OSError:
        return None
    if start == 0:
        return _walk(blob, 16)[1] if blob.startswith(MAGIC) else None
    pattern = _HEADER.pack(len(SYNC_MAGIC), ord("S")) + SYNC_MAGIC
    marker = blob.find(pattern)
    while marker >= 0:                       # the magic inside a sample's bytes misleads the walk: next one
        clean, last = _walk(blob, marker + len(pattern))
        if clean:
            return last
        marker = blob.find(pattern, marker + 1)
    return None


_KINDS = frozenset(b"ABDFILMOPQRS")


def _walk(blob: bytes, at: int) -> tuple[bool, int | None]:
    """(whether the messages from ``at`` walk to the end of ``blob`` with known types, the latest
    data sample's time among them)."""
    last = None
    while at + _HEADER.size <= len(blob):
        size, kind = _HEADER.unpack_from(blob, at)
        if kind not in _KINDS:
            return False, None
        end = at + _HEADER.size + size
        if end > len(blob):
            break                                         # a message cut short: the file ends before it
        if kind == 68 and size >= 10:                     # 'D': msg id (uint16), then the uint64 timestamp
            t = struct.unpack_from("<Q", blob, at + _HEADER.size + 2)[0]
            last = t if last is None else max(last, t)
        at = end
    return True, last
