"""Hypothesis strategies for MAVLink frames, shared by the fuzz tests and
``bench/fuzz.py``: structurally valid messages of every message of the common dialect with random
fields (NaN, +-inf, extremes, random target ids) packed with a correct CRC, and the random-value
tables behind them (also usable with a seeded ``numpy.random.Generator``, no Hypothesis)."""

from __future__ import annotations

import math
import struct

import numpy as np

from autopilot.mavlink.dialect import mavlink as M

INT_RANGES = {"int8_t": (-2**7, 2**7 - 1), "uint8_t": (0, 2**8 - 1), "int16_t": (-2**15, 2**15 - 1),
              "uint16_t": (0, 2**16 - 1), "int32_t": (-2**31, 2**31 - 1), "uint32_t": (0, 2**32 - 1),
              "int64_t": (-2**63, 2**63 - 1), "uint64_t": (0, 2**64 - 1)}
SPECIAL_FLOATS = (math.nan, math.inf, -math.inf, 0.0, -0.0, 1e38, -1e38, 3.4e38, 1e-45, 1.0, -1.0, 21196.0)
TARGETS = (0, 1, 2, 254, 255)

#: every message class of the dialect, by name (HEARTBEAT ... the last id)
MESSAGES = {cls.msgname: cls for cls in M.mavlink_map.values()}


def fields_of(cls) -> list[tuple[str, str, int]]:
    """(name, C type, array length or 0) of a message class, in constructor order."""
    order = list(cls.ordered_fieldnames)
    lengths = dict(zip(order, cls.array_lengths))
    types = dict(zip(cls.fieldnames, cls.fieldtypes))
    return [(name, types[name], lengths[name]) for name in cls.fieldnames]


def random_value(rng: np.random.Generator, name: str, ctype: str, length: int):
    """One field's value: extremes and specials often, uniform otherwise."""
    if name in ("target_system", "target_component"):
        return int(rng.choice(TARGETS)) if rng.random() < 0.8 else int(rng.integers(0, 256))
    if ctype == "char":
        n = int(rng.integers(0, length + 1)) if length else 1
        return bytes(rng.integers(0, 256, size=n, dtype=np.uint8))
    if ctype in ("float", "double"):
        vals = [_float(rng) for _ in range(max(length, 1))]
        return vals if length else vals[0]
    lo, hi = INT_RANGES[ctype]
    vals = [_int(rng, lo, hi) for _ in range(max(length, 1))]
    return vals if length else vals[0]


def _float(rng) -> float:
    u = rng.random()
    if u < 0.35:
        return float(rng.choice(SPECIAL_FLOATS))
    if u < 0.7:
        return float(rng.normal(0.0, 10.0))
    return struct.unpack("<f", rng.bytes(4))[0]            # any bit pattern, NaN payloads included


def _int(rng, lo: int, hi: int) -> int:
    u = rng.random()
    if u < 0.3:
        return int(rng.choice([lo, hi, 0, 1, min(hi, 255)]))
    if u < 0.6:
        return int(rng.integers(0, min(hi, 1000) + 1)) if lo <= 0 else int(rng.integers(lo, hi + 1))
    return int(rng.integers(lo, hi, endpoint=True, dtype=np.int64 if hi < 2**63 else np.uint64))


def random_message(rng: np.random.Generator, cls):
    """A message of class ``cls`` with random fields (char fields as bytes, as pymavlink's
    parser gives them to the constructor)."""
    return cls(*[random_value(rng, name, ctype, n) for name, ctype, n in fields_of(cls)])


def pack(msg, mav) -> bytes | None:
    """The frame of ``msg`` packed by ``mav`` (correct CRC), or None when pymavlink refuses the
    values (e.g. a char field that does not encode)."""
    try:
        return msg.pack(mav)
    except (struct.error, UnicodeEncodeError, TypeError, ValueError, OverflowError):
        return None


def random_frame(rng: np.random.Generator, mav, names=None) -> bytes | None:
    """A valid-CRC frame of a random message (of ``names``, default every message)."""
    pool = list(MESSAGES) if names is None else list(names)
    return pack(random_message(rng, MESSAGES[pool[int(rng.integers(0, len(pool)))]]), mav)
