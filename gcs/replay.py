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

from autopilot.mavlink.px4 import PX4_MODES, PX4_NAV_STATE, custom_mode
from gcs.telemetry import eye_for
from params.errors import BadInput
from params.ulog import MAGIC as ULOG_MAGIC, read_ulog, topic_data

#: what ``tiltgcs replay`` reads, said when it is given anything else
REPLAYABLE = ("tiltgcs replay reads a ULog (.ulg: a `tiltsitl run` folder's flight.ulg, a PX4 flight's), a flight "
              "log (.npz, from `tiltsitl demo --log`) or a MAVLink telemetry log (.tlog: a `tiltsitl run` folder's, "
              "QGroundControl's, MAVProxy's)")
#: why a file of this name is not one of them, when the name tells
_NOT_A_LOG = {".toml": "an airframe file? give it as --airframe, beside a .tlog",
              ".rrd": "a recording already: `tiltgcs view FILE.rrd`",
              ".npy": "one NumPy array, not a flight log's .npz", ".npz": "not a .npz: no zip archive in it",
              ".tlog": "no MAVLink frame after its first time stamp"}
_ZIP = (b"PK\x03\x04", b"PK\x05\x06")           # a local file header; an empty archive's end record
_MAVLINK_STX = (0xFD, 0xFE)                        # MAVLink 2, MAVLink 1


def log_kind(path: str | Path) -> str:
    """``"ulog"`` (the ULog magic: ``params.ulog``), ``"npz"`` (a zip archive: a flight log,
    checked key by key by its reader) or ``"tlog"`` (an 8-byte time stamp, then a MAVLink frame's
    start byte: ``autopilot.mavlink.tlog``), by the file's first bytes; :class:`BadInput` naming
    what replay reads for anything else."""
    p = Path(path)
    if not p.is_file():
        raise BadInput(f"{path}: no such file" if not p.exists() else f"{path}: not a file; {REPLAYABLE}")
    with open(p, "rb") as fh:
        head = fh.read(9)
    if head[:len(ULOG_MAGIC)] == ULOG_MAGIC:
        return "ulog"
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


# -- a ULog through the live recorder -----------------------------------------------------------

class LogMessage:
    """A MAVLink message made from a ULog sample: its type and fields, as a pymavlink message
    gives them to the live recorder (``gcs.telemetry.TelemetryRecorder.handle``)."""

    def __init__(self, kind: str, **fields):
        self._kind = kind
        self.__dict__.update(fields)

    def get_type(self) -> str:
        return self._kind


#: PX4 custom_mode of each vehicle_status.nav_state (``autopilot.mavlink.px4``)
_MODE_OF_NAV_STATE = {nav: custom_mode(*PX4_MODES[name]) for name, nav in PX4_NAV_STATE.items()}
_ULOG_TOPICS = ("vehicle_local_position", "vehicle_attitude", "vehicle_angular_velocity",
                "vehicle_local_position_setpoint", "trajectory_setpoint", "vehicle_attitude_setpoint",
                "actuator_motors", "tiltsitl_actuators", "vehicle_status")


def _columns(d: dict, names) -> list:
    return [d[n].tolist() for n in names]


def _ulog_pose_messages(log) -> list:
    """(time us, message) of the estimate and the setpoints."""
    out = []
    d = topic_data(log, "vehicle_local_position")
    if d is not None:
        for t, x, y, z, vx, vy, vz in zip(*_columns(d, ("timestamp", "x", "y", "z", "vx", "vy", "vz"))):
            out.append((t, LogMessage("LOCAL_POSITION_NED", time_boot_ms=t // 1000, x=x, y=y, z=z, vx=vx, vy=vy,
                                      vz=vz)))
    d = topic_data(log, "vehicle_attitude")
    if d is not None:
        for t, q0, q1, q2, q3 in zip(*_columns(d, ("timestamp", "q[0]", "q[1]", "q[2]", "q[3]"))):
            out.append((t, LogMessage("ATTITUDE_QUATERNION", time_boot_ms=t // 1000, q1=q0, q2=q1, q3=q2, q4=q3)))
    d = topic_data(log, "vehicle_local_position_setpoint")
    fields = ("timestamp", "x", "y", "z")
    if d is None:
        d, fields = topic_data(log, "trajectory_setpoint"), ("timestamp", "position[0]", "position[1]", "position[2]")
    if d is not None:
        for t, x, y, z in zip(*_columns(d, fields)):
            out.append((t, LogMessage("POSITION_TARGET_LOCAL_NED", time_boot_ms=t // 1000, type_mask=0, x=x, y=y,
                                      z=z)))
    d = topic_data(log, "vehicle_attitude_setpoint")
    if d is not None:
        for t, *q in zip(*_columns(d, ("timestamp", "q_d[0]", "q_d[1]", "q_d[2]", "q_d[3]"))):
            out.append((t, LogMessage("ATTITUDE_TARGET", time_boot_ms=t // 1000, type_mask=0, q=q)))
    return out


def _ulog_actuator_messages(log) -> list:
    """(time us, ACTUATOR_OUTPUT_STATUS): this project's actuator topic (throttle %, tilts rad,
    rotor speeds rad/s), or PX4's actuator_motors (control 0..1 as throttle %)."""
    out = []
    d = topic_data(log, "tiltsitl_actuators")
    if d is not None:
        n_r = sum(1 for k in d if k.startswith("throttle_pct["))
        n_t = sum(1 for k in d if k.startswith("tilt_cmd_rad["))
        names = ([f"throttle_pct[{i}]" for i in range(n_r)] + [f"tilt_cmd_rad[{j}]" for j in range(n_t)]
                 + [f"rotor_speed_rad_s[{i}]" for i in range(n_r)])
        for t, *act in zip(*_columns(d, ["timestamp", *names])):
            out.append((t, LogMessage("ACTUATOR_OUTPUT_STATUS", time_usec=t, active=len(act), actuator=act)))
        return out
    d = topic_data(log, "actuator_motors")
    if d is not None:
        n = sum(1 for k in d if k.startswith("control["))
        for t, *c in zip(*_columns(d, ["timestamp", *(f"control[{i}]" for i in range(n))])):
            act = [100.0 * v for v in c if v == v]             # NaN: a motor the vehicle does not have
            out.append((t, LogMessage("ACTUATOR_OUTPUT_STATUS", time_usec=t, active=len(act), actuator=act)))
    return out


def _ulog_status_messages(log) -> list:
    """(time us, HEARTBEAT) of each vehicle_status and (time us, STATUSTEXT) of each logged text."""
    out = []
    d = topic_data(log, "vehicle_status")
    if d is not None:
        for t, arming, nav in zip(*_columns(d, ("timestamp", "arming_state", "nav_state"))):
            out.append((t, LogMessage("HEARTBEAT", type=2, autopilot=12, base_mode=1 | (128 if arming == 2 else 0),
                                      custom_mode=_MODE_OF_NAV_STATE.get(nav, 0), system_status=4)))
    for m in log.logged_messages:
        level = m.log_level - ord("0") if ord("0") <= m.log_level <= ord("7") else m.log_level & 7
        out.append((m.timestamp, LogMessage("STATUSTEXT", severity=level, text=m.message)))
    return out


def ulog_messages(path: str | Path) -> tuple[list, str | None]:
    """The messages of a ULog (``tiltsitl run``'s flight.ulg or a PX4 flight's) as the live
    recorder takes them, in time order, and the airframe the log names (``sys_airframe``, this
    project's; None for another's). BadInput for a file that is not a readable ULog or holds
    none of the topics the recorder draws."""
    log = read_ulog(str(path), _ULOG_TOPICS)
    timed = _ulog_pose_messages(log) + _ulog_actuator_messages(log) + _ulog_status_messages(log)
    if not timed:
        raise BadInput(f"{path}: a ULog without any of {', '.join(_ULOG_TOPICS)}: nothing to draw")
    timed.sort(key=lambda tm: tm[0])
    return [m for _, m in timed], log.msg_info_dict.get("sys_airframe")
