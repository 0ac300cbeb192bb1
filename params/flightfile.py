"""Flight files: a reference flight as CSV rows ``t,n,e,d[,yaw_deg[,roll_deg,pitch_deg]]``
(seconds, metres NED in the local frame, degrees), one per line; blank lines, ``#`` comments and
one header line are skipped. Read by ``tiltgcs fly FILE.csv`` (streamed over MAVLink) and by
``tiltsitl fly FILE.csv`` (in process, ``autopilot.references``). Depends on nothing else here."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from params.errors import BadInput

COLUMNS = ("t", "n", "e", "d", "yaw_deg", "roll_deg", "pitch_deg")


class FlightFileError(BadInput):
    """A flight file that cannot be read or flown: the file and line, and what is wrong."""


def parse_number(path, line: int, name: str, text: str) -> float:
    """The finite number ``text`` of field ``name`` at ``path:line``; FlightFileError otherwise."""
    try:
        v = float(text)
    except ValueError:
        raise FlightFileError(f"{path}:{line}: {name} is not a number: {text!r}") from None
    if not math.isfinite(v):
        raise FlightFileError(f"{path}:{line}: {name} must be finite, got {text!r}")
    return v


def read_flight_file(path: str | Path) -> np.ndarray:
    """The rows of a flight file, angles in radians: shape (N, 4), (N, 5) or (N, 7), at least two
    rows, times strictly increasing, positions within 100 km, roll and pitch within 90 deg;
    FlightFileError naming the file and line otherwise."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise FlightFileError(f"cannot read flight file {path}: {getattr(exc, 'strerror', None) or exc}") from None
    rows, width, last_t = [], None, None
    for line, raw in enumerate(csv.reader(text.splitlines()), 1):
        f = [x.strip() for x in raw]
        if not f or not any(f) or f[0].startswith("#"):
            continue
        if not rows and width is None and f[0] and not is_number(f[0]):
            width = -1                                   # a header line
            continue
        if len(f) not in (4, 5, 7):
            raise FlightFileError(f"{path}:{line}: expected t,n,e,d[,yaw_deg[,roll_deg,pitch_deg]], got {len(f)} "
                                  "fields")
        if width not in (None, -1) and len(f) != width:
            raise FlightFileError(f"{path}:{line}: {len(f)} fields, the first row has {width}")
        width = len(f)
        v = [parse_number(path, line, k, x) for k, x in zip(COLUMNS, f)]
        if any(abs(x) > 1e5 for x in v[1:4]):
            raise FlightFileError(f"{path}:{line}: coordinates must be within 100 km")
        if len(v) == 7 and (abs(v[5]) > 90 or abs(v[6]) > 90):
            raise FlightFileError(f"{path}:{line}: roll and pitch must be within 90 deg")
        if last_t is not None and v[0] <= last_t:
            raise FlightFileError(f"{path}:{line}: times must be strictly increasing ({v[0]:g} s after {last_t:g} s)")
        last_t = v[0]
        rows.append(v[:4] + [math.radians(x) for x in v[4:]])
    if len(rows) < 2:
        raise FlightFileError(f"{path}: a flight file needs at least two rows of t,n,e,d[,yaw_deg[,roll_deg,"
                              "pitch_deg]]")
    return np.array(rows)


def is_number(text: str) -> bool:
    """Whether ``text`` reads as a float (a CSV header line's first field does not)."""
    try:
        float(text)
        return True
    except ValueError:
        return False
