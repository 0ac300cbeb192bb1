"""Measurement-noise levels as data: thesis Table 4.1 (``params/noise.toml``) and its loader.

The table is stored once, here, and read by everything that uses it: the in-process runs'
noise on the fed-back state (``sim.inprocess.noise.ThesisNoise``) and the default noise of the
SITL's position source (``sim.sensors.NoiseSpec``) and the flight stack's estimator's model of
that source (``autopilot.estimator.EstimatorConfig``). Depends on nothing else of the project.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, fields
from pathlib import Path

from params.errors import BadInput

NOISE_FILE = Path(__file__).with_name("noise.toml")

Triple = tuple[float, float, float]


class NoiseTableError(BadInput):
    """A bad noise file: the message names the file and the key."""


@dataclass(frozen=True)
class MeasurementNoise:
    """Standard deviations (SI) of white, zero-mean measurement noise, per axis."""

    position_m: Triple          #: north, east, down
    velocity_m_s: Triple        #: north, east, down
    euler_rad: Triple           #: roll, pitch, yaw (added to the Z-Y-X Euler angles)
    rate_rad_s: Triple          #: body rates p, q, r


def _triple(value, key: str, file: str) -> Triple:
    ok = (isinstance(value, list) and len(value) == 3
          and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value))
    if not ok or not all(math.isfinite(v) and v >= 0.0 for v in value):
        raise NoiseTableError(f"{file}: key {key!r}: must be 3 finite numbers >= 0, got {value!r}")
    return tuple(float(v) for v in value)


def load_noise_table(table: str = "table_4_1", path: str | Path = NOISE_FILE) -> MeasurementNoise:
    """The noise table ``table`` of ``path`` (default: thesis Table 4.1), checked."""
    file = str(path)
    with open(path, "rb") as fh:
        data = tomllib.load(fh)
    if table not in data or not isinstance(data[table], dict):
        raise NoiseTableError(f"{file}: no table [{table}]")
    entry = data[table]
    keys = [f.name for f in fields(MeasurementNoise)]
    missing, unknown = set(keys) - set(entry), set(entry) - set(keys)
    if missing or unknown:
        what = [f"{n} keys {sorted(ks)}" for n, ks in (("missing", missing), ("unknown", unknown)) if ks]
        raise NoiseTableError(f"{file}: [{table}]: " + ", ".join(what))
    return MeasurementNoise(**{k: _triple(entry[k], f"{table}.{k}", file) for k in keys})


#: thesis Table 4.1
TABLE_4_1: MeasurementNoise = load_noise_table()
