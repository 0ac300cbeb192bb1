"""The PARAM microservice: list, get, set (checked against the echo), save.

PARAM_REQUEST_LIST, with the missing indices asked again by PARAM_REQUEST_READ; PARAM_SET
checked against the echoed PARAM_VALUE. INT32 values travel byte-wise in the float field (PX4's
MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE); ``param_encoding="cast"`` selects the ArduPilot
C-cast instead; ``"auto"`` asks AUTOPILOT_VERSION once.
"""

from __future__ import annotations

import struct

from autopilot.mavlink.dialect import mavlink
from gcs.commands import Commands
from gcs.link import DEFAULT_URL, RESEND_PERIODS, RESEND_S, RETRIES, BadInput, VehicleError, VehicleTimeout, finite

PARAM_ENCODINGS = ("auto", "bytewise", "cast")
_REAL = (mavlink.MAV_PARAM_TYPE_REAL32, mavlink.MAV_PARAM_TYPE_REAL64)
#: integer MAV_PARAM_TYPE -> (bytes, signed); any other integer type is INT32
_INT_LAYOUT = {mavlink.MAV_PARAM_TYPE_UINT8: (1, False), mavlink.MAV_PARAM_TYPE_INT8: (1, True),
               mavlink.MAV_PARAM_TYPE_UINT16: (2, False), mavlink.MAV_PARAM_TYPE_INT16: (2, True),
               mavlink.MAV_PARAM_TYPE_UINT32: (4, False)}


def _int_range(ptype: int) -> tuple[int, int]:
    size, signed = _INT_LAYOUT.get(ptype, (4, True))
    bits = 8 * size
    return (-(1 << (bits - 1)), (1 << (bits - 1)) - 1) if signed else (0, (1 << bits) - 1)


class Params(Commands):
    """A :class:`~gcs.commands.Commands` that reads and writes the vehicle's parameters."""

    def __init__(self, url: str = DEFAULT_URL, timeout: float = 10.0, param_encoding: str = "auto",
                 sysid: int | None = None, signing_key: bytes | None = None):
        if param_encoding not in PARAM_ENCODINGS:
            raise BadInput(f"param_encoding must be 'auto', 'bytewise' or 'cast', got {param_encoding!r}")
        super().__init__(url, timeout, sysid, signing_key)
        self.param_encoding = param_encoding
        self.param_types: dict[str, int] = {}
        self._asked_version = False

    # -- encodings ---------------------------------------------------------------------------
    def _decode_param(self, m) -> float | int:
        if m.param_type in _REAL:
            return float(m.param_value)
        if self._int_encoding() == "cast":
            return round(m.param_value)
        raw = struct.pack("<f", m.param_value)
        size, signed = _INT_LAYOUT.get(m.param_type, (4, True))
        return int.from_bytes(raw[:size], "little", signed=signed)

    def _encode_param(self, name: str, value: float, ptype: int) -> float:
        if ptype in _REAL:
            v = finite(name, value, -3.4e38, 3.4e38)
            return struct.unpack("<f", struct.pack("<f", v))[0]
        v = finite(name, value, -2 ** 31, 2 ** 32 - 1)
        if v != int(v):
            raise BadInput(f"{name} is an integer parameter, got {value!r}")
        iv = int(v)
        lo, hi = _int_range(ptype)
        if not lo <= iv <= hi:
            raise BadInput(f"{name} must be in [{lo}, {hi}], got {iv}")
        if self._int_encoding() == "cast":
            return float(iv)
        # byte-wise: the integer's bytes in the float's (sign-extended to 4 bytes)
        return struct.unpack("<f", iv.to_bytes(4, "little", signed=iv < 0))[0]

    def _int_encoding(self) -> str:
        """How integer parameters travel in PARAM_VALUE's float: ``param_encoding``, or with
        "auto" what AUTOPILOT_VERSION says (asked once), PX4's byte-wise without an answer."""
        if self.param_encoding != "auto":
            return self.param_encoding
        if self.capabilities is None and not self._asked_version:
            self._asked_version = True
            try:
                result, _ = self.command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
                if result == mavlink.MAV_RESULT_ACCEPTED and self.capabilities is None:
                    self.recv(["AUTOPILOT_VERSION"], RESEND_S)
            except VehicleTimeout:
                pass
        caps = self.capabilities or 0
        return "cast" if caps & mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST else "bytewise"

    @staticmethod
    def _check_name(name: str) -> str:
        if not name or len(name.encode()) > 16 or not name.isprintable() or " " in name:
            raise BadInput(f"parameter names are 1-16 printable characters without spaces, got {name!r}")
        return name

    # -- the exchanges -----------------------------------------------------------------------
    def param_list(self) -> dict[str, float | int]:
        """Every parameter, in index order (PARAM_REQUEST_LIST; missing indices re-read)."""
        ts, tc = self._target()
        got: dict[int, object] = {}
        count = None
        sends = 0
        idle_rounds = 0
        n_texts = len(self.texts)
        self.mav.param_request_list_send(ts, tc)

        def is_value(m):
            return m.param_count > 0 and 0 <= m.param_index < m.param_count
        while count is None or len(got) < count:
            m = self.recv(["PARAM_VALUE"], RESEND_PERIODS[min(idle_rounds if count is not None else sends, RETRIES)],
                          is_value)
            if m is not None:
                count = m.param_count
                if m.param_index not in got:
                    idle_rounds = 0
                got[m.param_index] = m
                continue
            if count is None:
                sends += 1
                if sends > RETRIES:
                    raise VehicleTimeout("param list: no PARAM_VALUE", self.texts[n_texts:])
                self.mav.param_request_list_send(ts, tc)
                continue
            idle_rounds += 1
            if idle_rounds > RETRIES:
                missing = sorted(set(range(count)) - set(got))
                raise VehicleTimeout(f"param list: {len(missing)} of {count} never arrived (indices "
                                     f"{missing[:10]})", self.texts[n_texts:])
            for i in sorted(set(range(count)) - set(got)):
                self.mav.param_request_read_send(ts, tc, b"", i)
        out = {}
        for i in range(count):
            m = got[i]
            self.param_types[m.param_id] = m.param_type
            out[m.param_id] = self._decode_param(m)
        return out

    def _read(self, name: str):
        """PARAM_VALUE of ``name`` (re-asked with back-off; None when the vehicle never answers, or
        answers with a STATUSTEXT only: an unknown name)."""
        ts, tc = self._target()
        n_texts = len(self.texts)
        for wait in RESEND_PERIODS:
            self.mav.param_request_read_send(ts, tc, name.encode(), -1)
            m = self.recv(["PARAM_VALUE"], wait, lambda m: m.param_id == name)
            if m is not None:
                self.param_types[name] = m.param_type
                return m
            if len(self.texts) > n_texts:
                return None
        return None

    def param_get(self, name: str) -> float | int:
        name = self._check_name(name)
        n_texts = len(self.texts)
        m = self._read(name)
        if m is None:
            self._no_param(name, n_texts)
        return self._decode_param(m)

    def _no_param(self, name: str, n_texts: int):
        if len(self.texts) > n_texts:
            raise VehicleError(f"param {name}: not read (no such parameter?)", self.texts[n_texts:])
        raise VehicleTimeout(f"param {name}: no PARAM_VALUE (no such parameter?)")

    def param_set(self, name: str, value: float) -> float | int:
        """PARAM_SET, checked against the echoed PARAM_VALUE: returns the stored value;
        :class:`VehicleError` (with the old value and the vehicle's STATUSTEXT) if it differs."""
        name = self._check_name(name)
        value = finite(name, value)
        n_texts = len(self.texts)
        if name not in self.param_types and self._read(name) is None:
            self._no_param(name, n_texts)
        ptype = self.param_types[name]
        wire = self._encode_param(name, value, ptype)
        ts, tc = self._target()
        m = None
        for wait in RESEND_PERIODS:
            self.mav.param_set_send(ts, tc, name.encode(), wire, ptype)
            m = self.recv(["PARAM_VALUE"], wait, lambda m: m.param_id == name)
            if m is not None:
                break
        if m is None:
            raise VehicleTimeout(f"param set {name}: no PARAM_VALUE echo", self.texts[n_texts:])
        self._drain_texts()
        stored = self._decode_param(m)
        wanted = wire if ptype in _REAL else int(value)
        if m.param_type != ptype or stored != wanted:
            raise VehicleError(f"param set {name} = {value:g} rejected: the vehicle kept {stored:g}",
                               self.texts[n_texts:])
        return stored

    def param_save(self) -> list[str]:
        """MAV_CMD_PREFLIGHT_STORAGE param1 = 1: write the parameters to storage."""
        return self._checked("param save", mavlink.MAV_CMD_PREFLIGHT_STORAGE, 1)
