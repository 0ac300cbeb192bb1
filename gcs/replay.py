"""Replay a recorded flight into a Rerun recording (``.rrd``), column-wise (a MAVLink telemetry
log goes through the live recorder instead: ``gcs.link.tlog_messages``, ``gcs.telemetry``).

Entities (timeline ``sim_time``, a duration in seconds):

- ``world`` (static): NED view coordinates; ``world/path`` and ``world/setpoint_path`` (static
  line strips of the flown and the commanded path);
- ``world/vehicle``: the body pose (translation + quaternion) per sample, with a static
  ``world/vehicle/body`` box in FRD view coordinates;
- ``telemetry/position/{n,e,d}``, ``telemetry/position_error_m``,
  ``telemetry/rotor_speed/<rotor>`` (rad/s), ``telemetry/throttle_pct/<rotor>``,
  ``telemetry/tilt_deg/<rotor>``: scalar time series.

Everything is sent with ``send_columns`` (one call per entity, not one ``log`` per sample). The
recording carries its blueprint (``replay_blueprint``): the 3D view's eye on the flown and the
commanded paths (``gcs.telemetry.eye_for``, as a telemetry recording's), the series beside it.
What a file is, is read from its first bytes (:func:`log_kind`), not its name: anything else is
refused on one line that says what ``tiltgcs replay`` reads.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from gcs.telemetry import eye_for
from params.errors import BadInput

#: what ``tiltgcs replay`` reads, said when it is given anything else
REPLAYABLE = ("tiltgcs replay reads a flight log (.npz, from `tiltsitl demo --log`) or a MAVLink telemetry log "
              "(.tlog: a `tiltsitl run` folder's, QGroundControl's, MAVProxy's)")
#: why a file of this name is not one of them, when the name tells
_NOT_A_LOG = {".toml": "an airframe file? give it as --airframe, beside a .tlog",
              ".rrd": "a recording already: `tiltgcs view FILE.rrd`",
              ".npy": "one NumPy array, not a flight log's .npz", ".npz": "not a .npz: no zip archive in it",
              ".tlog": "no MAVLink frame after its first time stamp"}
_ZIP = (b"PK\x03\x04", b"PK\x05\x06")           # a local file header; an empty archive's end record
_MAVLINK_STX = (0xFD, 0xFE)                        # MAVLink 2, MAVLink 1


def log_kind(path: str | Path) -> str:
    """``"npz"`` (a zip archive: a flight log, checked key by key by its reader) or ``"tlog"`` (an
    8-byte time stamp, then a MAVLink frame's start byte: ``autopilot.mavlink.tlog``), by the
    file's first bytes; :class:`BadInput` naming what replay reads for anything else."""
    p = Path(path)
    if not p.is_file():
        raise BadInput(f"{path}: no such file" if not p.exists() else f"{path}: not a file; {REPLAYABLE}")
    with open(p, "rb") as fh:
        head = fh.read(9)
    if head[:4] in _ZIP:
        return "npz"
    if len(head) == 9 and head[8] in _MAVLINK_STX:
        return "tlog"
    why = "empty" if not head else _NOT_A_LOG.get(p.suffix.lower())
    raise BadInput(f"{path}: cannot replay it" + (f" ({why})" if why else "") + f": {REPLAYABLE}")


def flight_to_rrd(log: dict[str, np.ndarray], out: str | Path, application_id: str = "tiltsitl") -> None:
    """Write the flight log ``log`` (as read by ``sim.inprocess.flightlog.read_flight_log``) to
    ``out`` (beside it until the recording is closed: ``gcs.rrdfile.saved``)."""
    from gcs.rrdfile import saved

    rec = rr.RecordingStream(application_id)
    with saved(rec, out):
        _log_flight(rec, log)


def _log_flight(rec, log: dict[str, np.ndarray]) -> None:
    times = [rr.TimeColumn("sim_time", duration=log["t"])]

    def series(path: str, values: np.ndarray) -> None:
        rr.send_columns(path, indexes=times, columns=rr.Scalars.columns(scalars=values), recording=rec)

    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_DOWN, static=True)     # x N, y E, z D
    rec.log("world/path", rr.LineStrips3D([log["position"]], colors=[(80, 160, 255)]), static=True)
    rec.log("world/setpoint_path", rr.LineStrips3D([log["setpoint_position"]], colors=[(255, 160, 0)]),
            static=True)
    q = log["quaternion"]
    rr.send_columns("world/vehicle", indexes=times,
                    columns=rr.Transform3D.columns(translation=log["position"],
                                                   quaternion=np.column_stack([q[:, 1:4], q[:, 0]])),
                    recording=rec)
    rec.log("world/vehicle/body", rr.ViewCoordinates.FRD, static=True)
    rec.log("world/vehicle/body", rr.Boxes3D(half_sizes=[[0.3, 0.3, 0.05]], colors=[(200, 200, 200)]),
            static=True)
    for k, axis in enumerate("ned"):
        series(f"telemetry/position/{axis}", log["position"][:, k])
    series("telemetry/position_error_m", np.linalg.norm(log["position"] - log["setpoint_position"], axis=1))
    for i, name in enumerate(log["rotor_names"]):
        series(f"telemetry/rotor_speed/{name}", log["rotor_speed"][:, i])
        series(f"telemetry/throttle_pct/{name}", log["throttle_pct"][:, i])
    for j, name in enumerate(log["tilt_names"]):
        series(f"telemetry/tilt_deg/{name}", np.degrees(log["tilt"][:, j]))
    rr.send_blueprint(replay_blueprint(log), make_active=True, make_default=True, recording=rec)


def replay_blueprint(log: dict[str, np.ndarray]) -> rrb.Blueprint:
    """The 3D view of ``world`` (left) with its eye on the box of the flown and the commanded
    paths, from 35 deg above (``gcs.telemetry.eye_for``): the path in view wherever it was
    flown, not wherever the viewer's default eye falls; the series (right) on the whole flight."""
    from rerun.encodings import TimeRange, TimeRangeBoundary

    both = np.concatenate([log["position"], log["setpoint_position"]])
    both = both[np.all(np.isfinite(both), axis=1)]
    eye = eye_for((both.min(axis=0), both.max(axis=0))) if len(both) else None
    whole = rrb.TimeAxis(view_range=TimeRange(start=TimeRangeBoundary.absolute(seconds=float(log["t"][0])),
                                              end=TimeRangeBoundary.absolute(seconds=float(log["t"][-1]))))
    groups = [("telemetry/position", "Position m (NED)"), ("telemetry/position_error_m", "Position error m"),
              ("telemetry/throttle_pct", "Throttle %"), ("telemetry/rotor_speed", "Rotor speed rad/s")]
    if len(log["tilt_names"]):
        groups.append(("telemetry/tilt_deg", "Tilt deg"))
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(origin="world", name=f"{log['airframe']} (NED)", eye_controls=eye),
            rrb.Grid(*(rrb.TimeSeriesView(origin=o, name=n, axis_x=whole) for o, n in groups), grid_columns=2),
            column_shares=[1, 1],
        ),
        collapse_panels=True,
    )
