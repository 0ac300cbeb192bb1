"""Typed reads from TOML tables, shared by the airframe and campaign loaders.

Units are carried by key names (``mass_kg``); a key that differs from a known one only by its
unit suffix gets a hint. Depends on nothing else of the project.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from params.errors import BadInput

_UNIT_SUFFIXES = ("_kg_m2", "_n_m_s2", "_n_m_s", "_n_s2", "_rad_s_per_pct", "_rad_s", "_m_s2",
                  "_kg", "_m", "_s", "_pct", "_deg", "_rad", "_g", "_mm", "_cm", "_ms")


def _strip_unit(key: str) -> str:
    for suffix in _UNIT_SUFFIXES:
        if key.endswith(suffix):
            return key[: -len(suffix)]
    return key


def _fmt_range(lo: float, hi: float, lo_open: bool, hi_open: bool, unit: str) -> str:
    left = "(" if lo_open else "["
    right = ")" if hi_open else "]"
    return f"{left}{lo:g}, {hi:g}{right}{(' ' + unit) if unit else ''}"


class TomlTable:
    """Typed, range-checked reads from one TOML table; unknown keys are an error at ``done``.

    Every error is an ``error`` (a :class:`~params.errors.BadInput` subclass) whose message names the file and the
    dotted key path, and says what is allowed."""

    def __init__(self, data: Any, where: str, file: str, error: type[BadInput] = BadInput):
        self.file = file
        self.error = error
        self.where = where
        if not isinstance(data, dict):
            raise self.err("", f"must be a table, got {type(data).__name__}")
        self.data = data
        self.used: set[str] = set()

    def _path(self, key: str) -> str:
        return f"{self.where}.{key}" if self.where and key else (self.where or key)

    def err(self, key: str, msg: str) -> BadInput:
        return self.error(f"{self.file}: key '{self._path(key)}': {msg}")

    def has(self, key: str) -> bool:
        return key in self.data

    def _get(self, key: str, required: bool = True, expect: str = "a value") -> Any:
        self.used.add(key)
        if key not in self.data:
            if required:
                raise self.err(key, f"missing (required: {expect})")
            return None
        return self.data[key]

    def _number(self, key: str, value: Any, unit: str, lo: float, hi: float,
                lo_open: bool = False, hi_open: bool = False) -> float:
        rng = _fmt_range(lo, hi, lo_open, hi_open, unit)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.err(key, f"must be a number in {rng}, got {value!r}")
        x = float(value)
        if not math.isfinite(x):
            raise self.err(key, f"must be a finite number in {rng}, got {x}")
        if x < lo or x > hi or (lo_open and x == lo) or (hi_open and x == hi):
            raise self.err(key, f"out of range: {x:g} not in {rng}")
        return x

    def number(self, key: str, unit: str, lo: float, hi: float, lo_open: bool = False,
               hi_open: bool = False, required: bool = True) -> float | None:
        rng = _fmt_range(lo, hi, lo_open, hi_open, unit)
        value = self._get(key, required, f"a number in {rng}")
        if value is None:
            return None
        return self._number(key, value, unit, lo, hi, lo_open, hi_open)

    def vector(self, key: str, n: int, unit: str, lo: float, hi: float) -> np.ndarray:
        value = self._get(key, True, f"a list of {n} numbers in {_fmt_range(lo, hi, False, False, unit)}")
        if not isinstance(value, list) or len(value) != n:
            raise self.err(key, f"must be a list of {n} numbers in {_fmt_range(lo, hi, False, False, unit)}, "
                                 f"got {value!r}")
        return np.array([self._number(f"{key}[{i}]", v, unit, lo, hi) for i, v in enumerate(value)])

    def matrix3(self, key: str, unit: str, lo: float, hi: float) -> np.ndarray:
        value = self._get(key, True, f"a 3x3 list of lists in {unit}")
        if not isinstance(value, list) or len(value) != 3 or not all(
                isinstance(row, list) and len(row) == 3 for row in value):
            raise self.err(key, f"must be a 3x3 list of lists in {unit}, got {value!r}")
        return np.array([[self._number(f"{key}[{i}][{j}]", v, unit, lo, hi)
                          for j, v in enumerate(row)] for i, row in enumerate(value)])

    def coeffs(self, key: str, unit: str) -> tuple[float, ...]:
        value = self._get(key, True, f"a non-empty list of numbers ({unit})")
        if not isinstance(value, list) or not value:
            raise self.err(key, f"must be a non-empty list of numbers ({unit}), got {value!r}")
        big = 1e12
        return tuple(self._number(f"{key}[{i}]", v, unit, -big, big) for i, v in enumerate(value))

    def string(self, key: str, choices: tuple[str, ...] | None = None,
               required: bool = True) -> str | None:
        expect = "a string" if choices is None else "one of " + ", ".join(repr(c) for c in choices)
        value = self._get(key, required, expect)
        if value is None:
            return None
        if not isinstance(value, str):
            raise self.err(key, f"must be a string, got {value!r}")
        if choices is not None and value not in choices:
            raise self.err(key, f"must be one of {', '.join(repr(c) for c in choices)}, got {value!r}")
        return value

    def boolean(self, key: str) -> bool:
        value = self._get(key, True, "true or false")
        if not isinstance(value, bool):
            raise self.err(key, f"must be true or false, got {value!r}")
        return value

    def table(self, key: str, required: bool = True) -> Any:
        value = self._get(key, required, "a table")
        if value is None:
            return None
        if not isinstance(value, dict):
            raise self.err(key, f"must be a table, got {type(value).__name__}")
        return value

    def done(self) -> None:
        unknown = [k for k in self.data if k not in self.used]
        if not unknown:
            return
        key = unknown[0]
        hint = ""
        for known in sorted(self.used):
            if _strip_unit(known) == _strip_unit(key):
                hint = f" (did you mean '{known}'? units are fixed by the key name)"
                break
        allowed = ", ".join(sorted(self.used))
        raise self.err(key, f"unknown key{hint}; allowed here: {allowed}")
