"""Flight-log files: a recorded flight as a compressed ``.npz``, written and read back checked.

Format ``tiltsitl-flight-log/1``, one row per control tick (100 Hz in the harness):

=====================  ===========  ===========================================
key                    shape        meaning
=====================  ===========  ===========================================
format                 ()           the format tag above
airframe               ()           airframe name
rotor_names            (R,)         rotor names, file order
tilt_names             (T,)         names of the tilting rotors
t                      (M,)         s, simulation time
position               (M, 3)       m, world NED (truth)
velocity               (M, 3)       m/s, world NED
quaternion             (M, 4)       (w, x, y, z) body FRD -> NED
angular_velocity       (M, 3)       rad/s, body FRD
rotor_speed            (M, R)       rad/s
tilt                   (M, T)       rad, servo outputs
setpoint_position      (M, 3)       m, world NED
throttle_pct           (M, R)       %, commands
tilt_cmd               (M, T)       rad, commands
armed                  (M,)         bool
saturated              (M,)         bool, the allocation clamped something
=====================  ===========  ===========================================
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from params.errors import BadInput

FORMAT = "tiltsitl-flight-log/1"
_SHAPES = {
    "t": ("M",), "position": ("M", 3), "velocity": ("M", 3), "quaternion": ("M", 4),
    "angular_velocity": ("M", 3), "rotor_speed": ("M", "R"), "tilt": ("M", "T"),
    "setpoint_position": ("M", 3), "throttle_pct": ("M", "R"), "tilt_cmd": ("M", "T"),
    "armed": ("M",), "saturated": ("M",),
}


class FlightLogError(BadInput):
    """A file that is not a readable tiltsitl flight log (the message says what is wrong)."""


def write_flight_log(log: Any, path: str | Path) -> None:
    """Write a :class:`sim.inprocess.harness.FlightLog` at control rate to ``path`` (.npz),
    atomically (``params.files.atomic_write``: an old file stays whole until the new one is)."""
    from params.files import atomic_write
    from sim.model import tilts

    p = log.params
    af = p.airframe
    idx = log.control_indices()
    xs = log.x[idx]
    tilt = tilts(p, xs)
    arrays = dict(
        format=np.array(FORMAT), airframe=np.array(af.name),
        rotor_names=np.array([r.name for r in af.rotors]),
        tilt_names=np.array([af.rotors[i].name for i in af.tilting_rotors], dtype=str).reshape(p.n_tilts),
        t=log.t_ctrl, position=xs[:, 0:3], velocity=xs[:, 3:6], quaternion=xs[:, 6:10],
        angular_velocity=xs[:, 10:13], rotor_speed=xs[:, p.rotor_offset:p.rotor_offset + p.n_rotors],
        tilt=tilt, setpoint_position=log.setpoint_position, throttle_pct=log.throttle_pct,
        tilt_cmd=log.tilt_cmd_rad, armed=log.armed, saturated=log.saturated)
    atomic_write(path, lambda fh: np.savez_compressed(fh, **arrays), binary=True)


def read_flight_log(path: str | Path) -> dict[str, np.ndarray]:
    """Read and check a flight log; raises :class:`FlightLogError` naming the file and the key."""
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except FileNotFoundError as exc:
        raise FlightLogError(f"{path}: no such file") from exc
    except (OSError, ValueError) as exc:
        raise FlightLogError(f"{path}: not a flight log (.npz): {exc}") from exc
    if "format" not in data or str(data["format"]) != FORMAT:
        found = str(data["format"]) if "format" in data else "no format tag"
        raise FlightLogError(f"{path}: not a {FORMAT} file ({found})")
    for key in ("airframe", "rotor_names", "tilt_names"):
        if key not in data:
            raise FlightLogError(f"{path}: key '{key}' missing")
    sizes = {"R": len(data["rotor_names"]), "T": len(data["tilt_names"])}
    if "t" not in data or data["t"].ndim != 1:
        raise FlightLogError(f"{path}: key 't' missing or not 1-D")
    sizes["M"] = len(data["t"])
    for key, shape in _SHAPES.items():
        if key not in data:
            raise FlightLogError(f"{path}: key '{key}' missing")
        want = tuple(sizes[s] if isinstance(s, str) else s for s in shape)
        if data[key].shape != want:
            raise FlightLogError(f"{path}: key '{key}' has shape {data[key].shape}, expected {want}")
        if data[key].dtype.kind == "f" and not np.all(np.isfinite(data[key])):
            raise FlightLogError(f"{path}: key '{key}' holds NaN or inf")
    if sizes["M"] > 1 and np.any(np.diff(data["t"]) <= 0):
        raise FlightLogError(f"{path}: key 't' is not strictly increasing")
    return data
