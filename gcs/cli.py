"""``tiltgcs``: the ground station command line.

Thin: argument parsing and printing; the work is :mod:`gcs.client` (vehicle commands) and
:mod:`gcs.replay`. Each vehicle command opens the link (``--url``, default
``udpin:0.0.0.0:14550``, where the flight stack sends), waits for the autopilot's heartbeat,
does its exchange and closes the link. Degrees on the command line, SI inside.

Exit codes: 0 success; 1 the vehicle rejected or failed the request (the MAV_RESULT and the
vehicle's STATUSTEXTs are printed); 2 bad usage or bad input (NaN, out-of-range numbers,
unreadable files); 3 timeout (no vehicle, or no answer); 70 an internal error, a bug (its
traceback saved, ``params.errors.command_failed``); 141 the output's reader went away (``| head``:
the command stops quietly, ``params.errors.run_command``).

File formats:

- mission (``mission upload FILE`` / ``mission download FILE``): CSV ``n,e,d,yaw_deg``, one
  waypoint per line in local NED metres (an optional header line, ``#`` comments; ``yaw_deg``
  may be omitted or empty: keep the heading; an optional 5th column ``kind``: waypoint (the
  default), takeoff (to -d m above home) or land), or ``.json``: a list of
  ``{"n": .., "e": .., "d": .., "yaw_deg": .., "kind": ..}`` (yaw_deg and kind optional).
- flight (``fly FILE.csv``): CSV ``t,n,e,d[,yaw_deg[,roll_deg,pitch_deg]]``, seconds and local
  NED metres (absolute: the vehicle first goes to the first row), >= 2 rows, t increasing.
- parameters (``param load FILE``): ``NAME VALUE`` per line (whitespace, comma or tab separated,
  ``#`` comments; what ``param list`` prints), or QGroundControl's ``.params`` lines
  ``SYS COMP NAME VALUE TYPE``.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import json
import math
import sys
import time
from pathlib import Path
from typing import Sequence

from autopilot.mavlink.endpoints import parse_endpoint
from autopilot.mavlink.px4 import FORCE_DISARM
from params.cli import (Parser, Terminated, add_json, airframe, emit_json, handle_stop_signals, input_file, json_mode,
                        number, output_file, port, resolve_json, signing_key)
from params.errors import BadInput, command_failed, output_closed, quiet_exit, run_command
from params.flightfile import is_number
from params.signing import read_key

EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_TIMEOUT = 0, 1, 2, 3


class InputError(BadInput):
    """Bad input found by the CLI itself (exit 2; ``params.errors``)."""


# -- argument types -----------------------------------------------------------------------------

_POS = number(-1e5, 1e5)
_DOWN = number(-1e4, 1e4)


# -- files --------------------------------------------------------------------------------------

def _rows(path: str, what: str) -> list[tuple[int, list[str]]]:
    """(line number, fields) of a CSV file, without blank lines, comments and a header line."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read {what} {path}: {getattr(exc, 'strerror', None) or exc}") from None
    out = []
    for i, fields in enumerate(csv.reader(text.splitlines()), 1):
        fields = [f.strip() for f in fields]
        if not fields or not any(fields) or fields[0].startswith("#"):
            continue
        if not out and fields[0] and not is_number(fields[0]):
            continue                                    # a header line
        out.append((i, fields))
    return out


def _field(path: str, line: int, name: str, text: str) -> float:
    from params.flightfile import FlightFileError, parse_number

    try:
        return parse_number(path, line, name, text)
    except FlightFileError as exc:
        raise InputError(str(exc)) from None


def read_mission(path: str):
    """Waypoints of a mission file (CSV n,e,d[,yaw_deg[,kind]] or JSON)."""
    from gcs.client import MISSION_KINDS, Waypoint

    def wp(line, n, e, d, yaw, kind=None):
        kind = kind or "waypoint"
        if kind not in MISSION_KINDS:
            raise InputError(f"{path}:{line}: kind must be one of {', '.join(MISSION_KINDS)}, got {kind!r}")
        vals = [_field(path, line, k, v) for k, v in (("n", n), ("e", e), ("d", d))]
        if any(abs(v) > 1e5 for v in vals):
            raise InputError(f"{path}:{line}: coordinates must be within 100 km")
        y = None if yaw in (None, "") else _field(path, line, "yaw_deg", yaw)
        if y is not None and abs(y) > 360.0:
            raise InputError(f"{path}:{line}: yaw_deg must be in [-360, 360], got {y:g}")
        return Waypoint(*vals, None if y is None else math.radians(y), kind)

    if path.endswith(".json"):
        try:
            data = json.loads(Path(path).read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise InputError(f"cannot read mission {path}: {getattr(exc, 'strerror', None) or exc}") from None
        if not isinstance(data, list) or not all(isinstance(x, dict) and {"n", "e", "d"} <= set(x) for x in data):
            raise InputError(f"{path}: expected a list of {{\"n\", \"e\", \"d\"[, \"yaw_deg\"]}} objects")
        return [wp(i + 1, str(x["n"]), str(x["e"]), str(x["d"]),
                   None if x.get("yaw_deg") is None else str(x["yaw_deg"]), x.get("kind")) for i, x in enumerate(data)]
    out = []
    for line, f in _rows(path, "mission"):
        if len(f) not in (3, 4, 5):
            raise InputError(f"{path}:{line}: expected n,e,d[,yaw_deg[,kind]], got {len(f)} fields")
        out.append(wp(line, *f[:3], f[3] if len(f) > 3 else None, f[4] if len(f) > 4 else None))
    return out


def write_mission(items, out) -> None:
    """CSV n,e,d,yaw_deg (+ kind when an item is not a plain waypoint): ``read_mission`` reads it."""
    kinds = any(w.kind != "waypoint" for w in items)
    out.write("n,e,d,yaw_deg" + (",kind" if kinds else "") + "\n")
    for w in items:
        yaw = "" if w.yaw is None else f"{math.degrees(w.yaw):.6g}"
        out.write(f"{w.n:.4f},{w.e:.4f},{w.d:.6g},{yaw}" + (f",{w.kind}" if kinds else "") + "\n")


def read_flight(path: str):
    """A flight file (``params.flightfile``: CSV t,n,e,d[,yaw_deg[,roll_deg,pitch_deg]]) as the plan
    to stream."""
    from gcs.client import CsvPlan
    from params.flightfile import FlightFileError, read_flight_file

    try:
        return CsvPlan(read_flight_file(path))
    except (FlightFileError, BadInput) as exc:
        raise InputError(str(exc)) from None


def read_params(path: str) -> list[tuple[str, float]]:
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read parameters {path}: {getattr(exc, 'strerror', None) or exc}") from None
    out = []
    for i, raw in enumerate(text.splitlines(), 1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        f = line.replace(",", " ").split()
        if len(f) == 5 and all(is_number(x) for x in (f[0], f[1], f[4])):
            f = f[2:4]                                  # QGroundControl: SYS COMP NAME VALUE TYPE
        if len(f) != 2:
            raise InputError(f"{path}:{i}: expected NAME VALUE, got {raw.strip()!r}")
        out.append((f[0], _field(path, i, f[0], f[1])))
    return out


# -- printing -----------------------------------------------------------------------------------

def _fmt_value(v) -> str:
    return str(v) if isinstance(v, int) else f"{v:.9g}"


def _status_dict(s) -> dict:
    return {"armed": s.armed, "mode": s.mode, "px4_mode": list(s.px4_mode),
            "position_m": None if s.position is None else [round(float(x), 4) for x in s.position],
            "velocity_m_s": None if s.velocity is None else [round(float(x), 4) for x in s.velocity],
            "attitude_deg": None if s.attitude is None else [round(math.degrees(a), 3) for a in s.attitude],
            "landed": s.landed, "sim_time_s": s.sim_time}


def _status_line(v) -> str:
    p, a = v.position, v.euler
    pos = "pos ?" if p is None else f"pos n {p[0]:7.3f} e {p[1]:7.3f} d {p[2]:7.3f} m"
    att = "att ?" if a is None else "att r {:6.2f} p {:6.2f} y {:7.2f} deg".format(*(math.degrees(x) for x in a))
    t = "t ?" if v.sim_time is None else f"t {v.sim_time:8.2f} s"
    landed = f" {v.landed_state}" if v.landed_state else ""
    return f"{t}  {v.mode:<8} {'ARMED   ' if v.armed else 'disarmed'}{landed}  {pos}  {att}"


def _texts(texts) -> None:
    for t in texts:
        print(f"  vehicle: {t}")


# -- commands -----------------------------------------------------------------------------------

def _cmd_replay(args: argparse.Namespace) -> int:
    from gcs.replay import REPLAYABLE, flight_to_rrd, log_kind

    kind = log_kind(args.log)                # by its first bytes; none of the kinds: one line saying them
    if kind == "tlog":
        return _replay_tlog(args)
    if kind == "ulog":
        return _replay_ulog(args)
    from sim.inprocess.flightlog import FlightLogError, read_flight_log

    try:
        log = read_flight_log(args.log)
        out = Path(args.output) if args.output else Path(args.log).with_suffix(".rrd")
        if out.suffix != ".rrd":
            raise FlightLogError(f"output must be a .rrd file, got {out}")
    except FlightLogError as exc:            # a zip archive, but not a flight log
        raise InputError(f"{exc}; {REPLAYABLE}") from None
    flight_to_rrd(log, out)
    print(f"wrote {out}: {len(log['t'])} samples of {log['airframe']} over {log['t'][-1]:.2f} s "
          f"(open it with `rerun {out}`)")
    return 0


def _replay_tlog(args: argparse.Namespace) -> int:
    """A telemetry log (any PX4-dialect .tlog: a `tiltsitl run` folder's, QGroundControl's,
    MAVProxy's) through the live recorder: the same entities and blueprint as `tiltgcs record`."""
    from gcs.link import tlog_messages
    from gcs.telemetry import record_messages

    out = Path(args.output) if args.output else Path(args.log).with_suffix(".rrd")
    try:
        messages, sysid = tlog_messages(args.log, getattr(args, "sysid", None))
    except BadInput as exc:
        raise InputError(str(exc)) from None
    counts = record_messages(messages, args.airframe or "tiltarm", out)
    print(f"wrote {out}: {sum(counts.values())} messages of system {sysid} from {args.log} "
          f"(open it with `rerun {out}`)")
    return 0


def _replay_ulog(args: argparse.Namespace) -> int:
    """A ULog (a `tiltsitl run` folder's flight.ulg, a PX4 flight's) through the live recorder:
    the entities and the blueprint of `tiltgcs record`; the airframe the log names, unless
    ``--airframe`` is given."""
    from gcs.replay import ulog_messages
    from gcs.telemetry import record_messages

    out = Path(args.output) if args.output else Path(args.log).with_suffix(".rrd")
    try:
        messages, named = ulog_messages(args.log)
    except BadInput as exc:
        raise InputError(str(exc)) from None
    frame = args.airframe
    if frame is None:
        frame = named if named is not None and _known_airframe(named) else "tiltarm"
    counts = record_messages(messages, frame, out)
    print(f"wrote {out}: {sum(counts.values())} messages from {args.log}, drawn as {frame} "
          f"(open it with `rerun {out}`)")
    return 0


def _known_airframe(name: str) -> bool:
    from params.airframe import list_airframes

    return name in list_airframes()


def _status(v, args) -> int:
    s = v.status()
    emit_json(args, _status_dict(s))
    if not json_mode(args):
        print(_status_line(v))
    return 0


def _arm(v, args) -> int:
    _texts(v.arm())
    print("armed")
    return 0


def _disarm(v, args) -> int:
    _texts(v.disarm(force=args.force))
    print("disarmed" + (" (forced)" if args.force else ""))
    return 0


def _takeoff(v, args) -> int:
    _texts(v.takeoff(args.alt, wait=not args.no_wait, max_time=args.max_time or 60.0))
    print("taking off" if args.no_wait else f"take-off complete: {_status_line(v)}")
    return 0


def _land(v, args) -> int:
    _texts(v.land(wait=not args.no_wait, max_time=args.max_time or 120.0))
    print("landing" if args.no_wait else f"landed and disarmed: {_status_line(v)}")
    return 0


def _mode(v, args) -> int:
    _texts(v.set_mode(args.name))
    print(f"mode {args.name}")
    return 0


def _goto(v, args) -> int:
    rad = (lambda x: None if x is None else math.radians(x))
    ep, ea = v.goto(args.n, args.e, args.d, rad(args.yaw), rad(args.roll), rad(args.pitch), max_time=args.max_time)
    print(f"reached {args.n:g} {args.e:g} {args.d:g} (position error {ep:.3f} m, attitude error "
          f"{math.degrees(ea):.2f} deg), holding: {_status_line(v)}")
    return 0


def _fly(v, args) -> int:
    import numpy as np

    from autopilot.rotation import euler_to_rot, rot_to_euler

    target = args.target
    if target.endswith(".csv"):
        plan = args.plan
        duration, note, relative = plan.duration, f"{target}: {plan.duration:g} s", False
    else:
        plan, duration, note = args.plan
        relative = True
    v.wait_state()
    start = plan(0.0)
    offset = (v.position - np.asarray(start.position)) if relative else np.zeros(3)
    p0 = np.asarray(start.position) + offset
    r0 = start.rotation
    roll, pitch, yaw = rot_to_euler(np.asarray(r0)) if r0 is not None else (None, None, None)
    if r0 is not None and np.allclose(euler_to_rot(roll, pitch, 0.0), np.eye(3), atol=1e-9):
        roll = pitch = None                    # level: a position target with yaw does
    print(f"fly {note} at speed {args.speed:g}, from {p0[0]:.3f} {p0[1]:.3f} {p0[2]:.3f}"
          + (f" (the reference shifted by {offset[0]:.3f} {offset[1]:.3f} {offset[2]:.3f} m)" if relative else ""))
    v.goto(*p0, yaw=yaw, roll=roll, pitch=pitch, max_time=args.max_time, hold=False)
    rep = v.stream(plan, duration, offset=offset, speed=args.speed)
    att = "" if math.isnan(rep.att_err_max) else f", attitude max {math.degrees(rep.att_err_max):.2f} deg"
    print(f"done: {rep.duration:.1f} s of vehicle time, {rep.samples} samples; position error max "
          f"{rep.pos_err_max:.3f} m, rms {rep.pos_err_rms:.3f} m{att}; holding: {_status_line(v)}")
    return 0


_PLAN_FILES = (".plan", ".waypoints")


def _mission_upload(v, args) -> int:
    plan = getattr(args, "plan_file", None)
    if plan is None:
        items = args.items
        v.mission_upload(items)
        print(f"uploaded {len(items)} waypoint(s)")
        return 0
    from gcs.plans import FENCE, MISSION, RALLY

    v.upload_items(plan.mission, MISSION)
    said = [f"{len(plan.mission)} mission item(s)"]
    if args.file.endswith(".plan"):                      # a plan holds all three: what it has replaces them
        v.upload_items(plan.fence, FENCE)
        v.upload_items(plan.rally, RALLY)
        said += [f"{len(plan.fence)} fence item(s)", f"{len(plan.rally)} rally point(s)"]
    print(f"uploaded {', '.join(said)} from {args.file}")
    return 0


def _plan_download(v, args) -> int:
    from gcs.plans import FENCE, MISSION, RALLY, Plan, plan_json, waypoints_text
    from params.files import atomic_write

    plan = Plan(v.download_items(MISSION))
    plan.home = v.home_position()
    if args.file.endswith(".plan"):
        plan.fence, plan.rally = v.download_items(FENCE), v.download_items(RALLY)
        text = json.dumps(plan_json(plan), indent=4) + "\n"
    else:
        text = waypoints_text(plan)
    try:
        atomic_write(args.file, lambda fh: fh.write(text))
    except OSError as exc:
        raise InputError(f"cannot write {args.file}: {exc.strerror}") from None
    print(f"downloaded {len(plan.mission)} mission item(s)"
          + (f", {len(plan.fence)} fence item(s), {len(plan.rally)} rally point(s)" if args.file.endswith(".plan")
             else "") + f" to {args.file}")
    return 0


def _mission_download(v, args) -> int:
    if args.file and args.file.endswith(_PLAN_FILES):
        return _plan_download(v, args)
    items = v.mission_download()
    if args.file:
        from params.files import atomic_write

        try:
            atomic_write(args.file, lambda fh: write_mission(items, fh))     # an old file whole until then
        except OSError as exc:
            raise InputError(f"cannot write {args.file}: {exc.strerror}") from None
        print(f"downloaded {len(items)} waypoint(s) to {args.file}")
    else:
        write_mission(items, sys.stdout)
    return 0


def read_sticks(path: str) -> list[tuple[float, float, float, float, float]]:
    """The rows (t, x, y, z, r) of a stick script (CSV; see ``tiltgcs sticks --help``)."""
    out = []
    for line, f in _rows(path, "stick script"):
        if len(f) != 5:
            raise InputError(f"{path}:{line}: expected t,x,y,z,r, got {len(f)} fields")
        t, x, y, z, r = (_field(path, line, k, v) for k, v in zip(("t", "x", "y", "z", "r"), f))
        if not (all(-1.0 <= v <= 1.0 for v in (x, y, r)) and 0.0 <= z <= 1.0):
            raise InputError(f"{path}:{line}: x, y and r must be in [-1, 1], z in [0, 1]")
        if (not out and t != 0.0) or (out and t <= out[-1][0]):
            raise InputError(f"{path}:{line}: t must start at 0 and increase, got {t:g}")
        out.append((t, x, y, z, r))
    if not out:
        raise InputError(f"{path}: no rows")
    return out


def _sticks(v, args) -> int:
    flown = v.sticks(args.rows, args.mode, max_time=args.max_time)
    print(f"sticks: {len(args.rows)} rows over {flown:.1f} s of vehicle time in {args.mode}; now {_status_line(v)}")
    return 0


def _mission_clear(v, args) -> int:
    v.mission_clear()
    print("mission cleared")
    return 0


def _mission_start(v, args) -> int:
    _texts(v.mission_start(wait=args.wait, max_time=args.max_time))
    print("mission complete" if args.wait else "mission started")
    return 0


def _param_list(v, args) -> int:
    for name, value in v.param_list().items():
        print(f"{name} {_fmt_value(value)}")
    return 0


def _param_get(v, args) -> int:
    print(f"{args.name} {_fmt_value(v.param_get(args.name))}")
    return 0


def _param_set(v, args) -> int:
    print(f"{args.name} {_fmt_value(v.param_set(args.name, args.value))}")
    return 0


def _param_save(v, args) -> int:
    _texts(v.param_save())
    print("parameters saved")
    return 0


def _param_load(v, args) -> int:
    from gcs.client import VehicleError

    failed = []
    for name, value in args.params:
        try:
            print(f"{name} {_fmt_value(v.param_set(name, value))}")
        except VehicleError as exc:
            print(f"tiltgcs: {exc}", file=sys.stderr)
            failed.append(name)
    if failed:
        print(f"tiltgcs: {len(failed)} of {len(args.params)} parameters not set: {', '.join(failed)}", file=sys.stderr)
        return EXIT_FAILED
    print(f"set {len(args.params)} parameter(s)")
    return 0


def _watch(v, args) -> int:
    n_texts = 0
    t_end = None if args.duration is None else time.monotonic() + args.duration
    try:
        while t_end is None or time.monotonic() < t_end:
            v.pump(0.5 if t_end is None else max(0.0, min(0.5, t_end - time.monotonic())))
            for t in v.texts[n_texts:]:
                print(f"vehicle: {t}")
            n_texts = len(v.texts)
            print(_status_line(v), flush=True)
    except KeyboardInterrupt:
        pass
    return 0


_rrd_path = output_file(".rrd")


def _url(text: str) -> str:
    """Argument type: a MAVLink URL (``udpin:HOST:PORT``, ``udpout:HOST:PORT``, ``tcp:HOST:PORT``)."""
    try:
        parse_endpoint(text, ("udpin", "udpout", "tcp"))
    except BadInput as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text


def _recorder(v, args, serve=False):
    """A TelemetryRecorder fed by every message the client receives (``gcs.telemetry``); a file's
    recording is ``gcs.rrdfile.saved`` around the flight."""
    import rerun as rr

    from gcs.telemetry import FILE_BATCH_S, TelemetryRecorder, default_blueprint
    from params import AirframeError, load_airframe

    try:
        af = load_airframe(args.airframe)
    except AirframeError as exc:
        raise InputError(str(exc)) from None
    rec = rr.RecordingStream("tiltsitl")
    url = None
    if serve:
        url = rr.serve_grpc(grpc_port=args.grpc_port, default_blueprint=default_blueprint(af), recording=rec)
    # a file is written in long batches (one chunk per entity and batch: it opens fast); a live
    # viewer gets a batch a second
    recorder = TelemetryRecorder(af, rec, batch_s=1.0 if serve else FILE_BATCH_S)
    v.on_message = recorder.handle
    return recorder, rec, url


def _record(v, args) -> int:
    from gcs.rrdfile import saved

    recorder, rec, _ = _recorder(v, args)
    t_end = None if args.duration is None else time.monotonic() + args.duration
    with saved(rec, args.file):               # the old file stays until this one is closed
        try:
            while t_end is None or time.monotonic() < t_end:
                v.pump(0.5 if t_end is None else max(0.0, min(0.5, t_end - time.monotonic())))
        except KeyboardInterrupt:
            pass
        finally:
            v.on_message = None
            recorder.close()                  # the blueprint: fitted to the flight, at close
    counts = recorder.message_counts
    kinds = ", ".join(f"{k} {n}" for k, n in sorted(counts.items()))
    print(f"wrote {args.file}: {sum(counts.values())} messages ({kinds}); "
          f"open it with `rerun {args.file}`")
    return 0


def viewer_url(web_port: int, grpc_port: int) -> str:
    """The web viewer's address, connected to the gRPC server on this machine."""
    from urllib.parse import quote

    return f"http://127.0.0.1:{web_port}/?url=" + quote(f"rerun+http://127.0.0.1:{grpc_port}/proxy", safe="")


def _view_file(args) -> int:
    """``tiltgcs view FILE.rrd``: Rerun's own server (``rerun --serve-web FILE``) on this machine,
    headless; prints the URL to open and runs until Ctrl-C or --duration."""
    import subprocess
    import tempfile

    cmd = [sys.executable, "-m", "rerun", "--serve-web", args.rrd, "--bind", "127.0.0.1",
           "--web-viewer-port", str(args.web_port), "--port", str(args.grpc_port)]
    log = subprocess.DEVNULL if not args.verbose else None
    import socket

    for opt, p in (("--web-port", args.web_port), ("--grpc-port", args.grpc_port)):
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
            try:
                probe.bind(("127.0.0.1", p))
            except OSError as exc:
                raise InputError(f"TCP port {p} is in use ({exc.strerror}); choose another with {opt} N") from None
    err_file = tempfile.TemporaryFile(mode="w+")      # not a pipe: nobody drains it while it serves
    proc = subprocess.Popen(cmd, stdout=log, stderr=err_file if log is not None else None, text=True)
    try:
        try:
            proc.wait(timeout=1.0)             # a busy port or a bad file ends it at once
        except subprocess.TimeoutExpired:
            pass
        if proc.poll() is not None:
            err_file.seek(0)
            err = [ln for ln in err_file.read().splitlines() if ln.strip()]
            raise InputError(f"rerun could not serve {args.rrd}: {err[-1] if err else f'exit {proc.returncode}'}")
        print(f"serving {args.rrd}: open {viewer_url(args.web_port, args.grpc_port)} (or `rerun --connect "
              f"rerun+http://127.0.0.1:{args.grpc_port}/proxy`); Ctrl-C stops", flush=True)
        try:
            proc.wait(timeout=args.duration)
        except subprocess.TimeoutExpired:
            pass
    except KeyboardInterrupt:
        pass
    finally:
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        err_file.close()
    return 0


def _view(v, args) -> int:
    import rerun as rr

    recorder, rec, url = _recorder(v, args, serve=True)
    rr.serve_web_viewer(web_port=args.web_port, open_browser=False, connect_to=url)
    print(f"live telemetry: gRPC {url}; web viewer {viewer_url(args.web_port, args.grpc_port)} "
          f"(or `rerun --connect {url}`); Ctrl-C stops", flush=True)
    t_end = None if args.duration is None else time.monotonic() + args.duration
    try:
        while t_end is None or time.monotonic() < t_end:
            v.pump(0.2)
            recorder.flush()
    except KeyboardInterrupt:
        pass
    finally:
        v.on_message = None
        recorder.close()
    return 0


def _demo(v, args) -> int:
    """The quick-start mission (``gcs.demo``), flown through the link and recorded to FILE.rrd."""
    from gcs.demo import fly_demo

    from gcs.rrdfile import saved

    recorder, rec, _ = _recorder(v, args)
    with saved(rec, args.output):             # Ctrl-C, SIGTERM: what was flown replaces the old file
        try:
            out = fly_demo(v, args.timeout)
        finally:
            v.on_message = None
            recorder.close()
    ok = out["ok"]
    emit_json(args, out)
    e, h = out["eight"], out["hover_attitude"]
    print(f"eight (streamed, estimate vs setpoint): position max {e['pos_err_max_m']:.3f} m, rms "
          f"{e['pos_err_rms_m']:.3f} m, attitude max {e['att_err_max_deg']:.2f} deg")
    print(f"hover at roll 15 deg, pitch 25 deg (5 s): position max {h['pos_err_max_m']:.4f} m, attitude max "
          f"{h['att_err_max_deg']:.3f} deg")
    print(f"landed at {out['landed'][0]:.3f} {out['landed'][1]:.3f} {out['landed'][2]:.3f} m NED, disarmed; "
          f"recording {args.output}")
    return 0 if ok else EXIT_FAILED


# -- the parser ---------------------------------------------------------------------------------

def build_parser() -> argparse.ArgumentParser:
    parser = Parser(
        prog="tiltgcs", description="tiltsitl ground station: fly and configure the vehicle over MAVLink, "
                                    "replay flight logs. Exit: 0 ok, 1 rejected/failed, 2 bad input, 3 timeout, "
                                    "70 internal error (a bug: report it).")
    def link_options(p, default):
        """--url and --timeout: before the command or after it (``default=SUPPRESS`` on the
        command's parser: given there, it overrides the global one)."""
        p.add_argument("--url", type=_url, default=None if default else argparse.SUPPRESS, metavar="URL",
                       help="MAVLink link: udpin:HOST:PORT, udpout:HOST:PORT or tcp:HOST:PORT (default "
                            "udpin:0.0.0.0:14550, where the flight stack sends)")
        p.add_argument("--timeout", type=number(0.01, 3600), default=10.0 if default else argparse.SUPPRESS,
                       metavar="S", help="s of wall time to wait for the vehicle's heartbeat or an answer "
                                         "(default 10)")
        p.add_argument("--sysid", type=number(1, 254, integer=True), default=None if default else argparse.SUPPRESS,
                       metavar="N", help="the vehicle's MAVLink system id (several vehicles share 14550: `tiltsitl "
                                         "run -i N` is system N+1; default: the first autopilot heard)")
        p.add_argument("--signing-key", type=signing_key, default=None if default else argparse.SUPPRESS,
                       metavar="FILE", help="sign with the 32-byte MAVLink 2 key of FILE (`tiltgcs key new FILE`; "
                                            "the vehicle's `tiltsitl run --signing-key FILE`)")
    link_options(parser, True)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    def vehicle_cmd(parent, name, func, help, description=None):
        p = parent.add_parser(name, help=help, description=description or help)
        p.set_defaults(func=func, vehicle=True)
        link_options(p, False)
        return p

    p_key = sub.add_parser("key", help="MAVLink 2 signing keys", description="MAVLink 2 signing keys.")
    sub_key = p_key.add_subparsers(dest="key_command", metavar="COMMAND", required=True)
    p = sub_key.add_parser("new", help="write a new random 32-byte signing key to FILE",
                           description="Write a new 32-byte MAVLink 2 signing key from the operating system's "
                                       "random source to FILE (64 hexadecimal digits, mode 0600); give it to "
                                       "`tiltsitl run --signing-key FILE` and `tiltgcs --signing-key FILE`.")
    p.add_argument("file", type=output_file(), metavar="FILE", help="the key file to write (not overwritten)")
    p.add_argument("--force", action="store_true", help="overwrite FILE if it exists")
    p.set_defaults(func=_key_new, vehicle=False)
    p = sub.add_parser("replay", help="turn a flight log or a telemetry log into a Rerun recording",
                       description="Convert a ULog (.ulg: a `tiltsitl run` folder's flight.ulg, or a real PX4 "
                                   "flight's), a flight log (.npz, from `tiltsitl demo --log`) or a MAVLink telemetry "
                                   "log (.tlog: a `tiltsitl run` folder's, or one of QGroundControl, MAVProxy, a "
                                   "real PX4 flight) into a Rerun recording (.rrd). A .tlog and a .ulg go through "
                                   "the live recorder: the entities and the blueprint of `tiltgcs record`, where "
                                   "the messages (the topics) exist.")
    p.add_argument("log", metavar="LOG.ulg|LOG.npz|LOG.tlog", help="ULog, flight log or telemetry log")
    p.add_argument("-o", "--output", "--rrd", type=_rrd_path, metavar="OUT.rrd",
                   help="recording to write (default: LOG.rrd)")
    p.add_argument("--airframe", type=airframe, default=None,
                   help="with a .tlog or a .ulg: the airframe drawn (arms, rotors; default: the one a tiltsitl ULog "
                        "names, else tiltarm)")
    p.add_argument("--sysid", type=number(1, 254, integer=True), default=None, metavar="N",
                   help="with a .tlog: the vehicle's system id (default: the first autopilot in the log)")
    p.set_defaults(func=_cmd_replay, vehicle=False)

    p = vehicle_cmd(sub, "status", _status, "print mode, arming, position, attitude, landed state")
    add_json(p, "one object (degrees, metres)")
    vehicle_cmd(sub, "arm", _arm, "arm the motors (COMPONENT_ARM_DISARM 1)")
    p = vehicle_cmd(sub, "disarm", _disarm, "disarm the motors (refused in the air unless --force)")
    p.add_argument("--force", action="store_true", help=f"force (param2 {FORCE_DISARM}): also in the air")
    p = vehicle_cmd(sub, "takeoff", _takeoff, "take off (NAV_TAKEOFF) and wait until the altitude is reached",
                    "Take off to ALT m above home (default: the vehicle's take-off altitude) and wait until the "
                    "vehicle holds there (HOLD, within 0.1 m).")
    p.add_argument("alt", nargs="?", type=number(0.0, 1000.0), metavar="ALT", help="metres above home")
    p.add_argument("--no-wait", action="store_true", help="return after the ACK")
    p.add_argument("--max-time", type=number(0.1, 1e5), default=None, metavar="S",
                   help="give up after S s of vehicle time (default 60)")
    p = vehicle_cmd(sub, "land", _land, "land (NAV_LAND) and wait until the vehicle disarms")
    p.add_argument("--no-wait", action="store_true", help="return after the ACK")
    p.add_argument("--max-time", type=number(0.1, 1e5), default=None, metavar="S",
                   help="give up after S s of vehicle time (default 120)")
    from gcs.client import PX4_MODES

    p = vehicle_cmd(sub, "mode", _mode, "set the flight mode (DO_SET_MODE, PX4 custom modes)")
    p.add_argument("name", choices=list(PX4_MODES), metavar="NAME", help=", ".join(PX4_MODES))
    p = vehicle_cmd(sub, "goto", _goto, "fly to a pose in OFFBOARD and hold it",
                    "Stream the position target N E D (m, local NED) and, with --roll/--pitch, the attitude "
                    "target (independent of the position: the tilt-rotor's point) until the vehicle is within "
                    "0.1 m and 2 deg of them for 0.5 s; then HOLD. The vehicle must be flying.")
    p.add_argument("n", type=_POS, metavar="N", help="north, m")
    p.add_argument("e", type=_POS, metavar="E", help="east, m")
    p.add_argument("d", type=_DOWN, metavar="D", help="down, m (negative: above home)")
    p.add_argument("--yaw", type=number(-360, 360), metavar="DEG", help="heading (default: keep)")
    p.add_argument("--roll", type=number(-90, 90), metavar="DEG", help="roll (default 0)")
    p.add_argument("--pitch", type=number(-90, 90), metavar="DEG", help="pitch (default 0)")
    p.add_argument("--max-time", type=number(0.1, 1e5), default=60.0, metavar="S",
                   help="give up after S s of vehicle time (default 60)")
    p = vehicle_cmd(sub, "fly", _fly, "stream a reference flight or a CSV trajectory in OFFBOARD",
                    "Fly a reference of autopilot.references (eight, poly, ...: shifted to start where the "
                    "vehicle is; a reference that starts on the ground is flown from the end of its take-off "
                    "to the start of its landing) or FILE.csv (t,n,e,d[,yaw_deg[,roll_deg,pitch_deg]], "
                    "absolute) as offboard setpoints with velocity/acceleration feed-forward and the attitude, "
                    "one per telemetry sample (50 Hz of vehicle time). The vehicle first goes to the start "
                    "pose; at the end it holds.")
    p.add_argument("target", metavar="eight|poly|FILE.csv", help="a reference name or a CSV file")
    p.add_argument("--speed", type=number(0.05, 2.0), default=1.0, metavar="X",
                   help="time scale of the trajectory (default 1)")
    p.add_argument("--max-time", type=number(0.1, 1e5), default=60.0, metavar="S",
                   help="give up reaching the start pose after S s of vehicle time (default 60)")

    p = vehicle_cmd(sub, "sticks", _sticks, "fly a stick script in position (or altitude) control",
                    "Fly FILE.csv, rows t,x,y,z,r (t s of vehicle time from the start, the first 0; x forward, "
                    "y right, r yaw on [-1, 1]; z the throttle on [0, 1], 0.5 centred), as a joystick would: "
                    "MANUAL_CONTROL streamed every 50 ms, each row's sticks held until the next row, the vehicle "
                    "put in POSCTL (or --mode altctl) after 0.3 s of them. Arm and take off first (or raise "
                    "the throttle on the ground). After the last row the sticks stop and the vehicle's "
                    "stick-loss failsafe acts (COM_RC_LOSS_T, NAV_RCL_ACT: return by default).")
    p.add_argument("file", metavar="FILE.csv", help="rows t,x,y,z,r (a header line is skipped)")
    p.add_argument("--mode", choices=("posctl", "altctl"), default="posctl",
                   help="position control (default) or altitude control")
    p.add_argument("--max-time", type=number(0.1, 1e5), default=None, metavar="S",
                   help="give up after S s of vehicle time (default: the script's length + 30 s)")

    p_m = sub.add_parser("mission", help="upload, download, clear, start the mission",
                         description="The MAVLink mission. FILE: a QGroundControl .plan (its mission, geofence "
                                     "and rally points), a QGC WPL 110 .waypoints file (MAVProxy's, Mission "
                                     "Planner's: the mission; item 0 the home when it is a global waypoint), or "
                                     "this client's local NED waypoints: CSV n,e,d,yaw_deg per line (header "
                                     "optional; yaw_deg empty = keep "
                                     "the heading; an optional 5th column kind: waypoint, takeoff, land) or a .json "
                                     "list of {n, e, d, yaw_deg, kind}.")
    m_sub = p_m.add_subparsers(dest="mission_command", metavar="ACTION", required=True)
    p = vehicle_cmd(m_sub, "upload", _mission_upload, "upload the mission (and fence, rally points) of FILE")
    p.add_argument("file", metavar="FILE", help="FILE.plan, FILE.waypoints, CSV n,e,d,yaw_deg or JSON")
    p = vehicle_cmd(m_sub, "download", _mission_download,
                    "download the mission (FILE.plan with the fence and rally points, FILE.waypoints, or CSV to "
                    "FILE or stdout)")
    p.add_argument("file", nargs="?", type=output_file(), metavar="FILE", help="write here (default: stdout)")
    vehicle_cmd(m_sub, "clear", _mission_clear, "clear the mission (MISSION_CLEAR_ALL)")
    p = vehicle_cmd(m_sub, "start", _mission_start, "start the mission (mode AUTO.MISSION)")
    p.add_argument("--wait", action="store_true", help="until the vehicle says the mission is complete")
    p.add_argument("--max-time", type=number(0.1, 1e5), default=None, metavar="S",
                   help="with --wait: give up after S s of vehicle time (default: no bound)")

    p_p = sub.add_parser("param", help="list, get, set, save, load parameters",
                         description="The vehicle's parameters (MAVLink parameter protocol).")
    p_sub = p_p.add_subparsers(dest="param_command", metavar="ACTION", required=True)
    vehicle_cmd(p_sub, "list", _param_list, "print every parameter as NAME VALUE")
    p = vehicle_cmd(p_sub, "get", _param_get, "print one parameter")
    p.add_argument("name", metavar="NAME")
    p = vehicle_cmd(p_sub, "set", _param_set, "set one parameter (checked against the vehicle's echo)")
    p.add_argument("name", metavar="NAME")
    p.add_argument("value", type=number(), metavar="VALUE")
    vehicle_cmd(p_sub, "save", _param_save, "write the parameters to the vehicle's storage")
    p = vehicle_cmd(p_sub, "load", _param_load, "set every NAME VALUE line of FILE")
    p.add_argument("file", metavar="FILE", help="NAME VALUE lines (or a QGroundControl .params file)")

    p = vehicle_cmd(sub, "watch", _watch, "print live telemetry at ~2 Hz until Ctrl-C")
    p.add_argument("--duration", type=number(0.0, 1e6), metavar="S", help="stop after S s of wall time")
    p = vehicle_cmd(sub, "record", _record, "record the live telemetry to a Rerun file (.rrd)",
                    "Record the vehicle's telemetry into FILE.rrd (the entities of gcs.telemetry, the default "
                    "blueprint embedded) until Ctrl-C or --duration; open it with `rerun FILE.rrd`.")
    p.add_argument("file", type=_rrd_path, metavar="FILE.rrd")
    p.add_argument("--duration", type=number(0.0, 1e6), metavar="S", help="stop after S s of wall time")
    p.add_argument("--airframe", type=airframe, default="tiltarm",
                   help="the vehicle's airframe, for arms and thrust arrows")
    p = vehicle_cmd(sub, "view", _view, "Rerun web viewer (headless): the live telemetry, or a saved FILE.rrd",
                    "Serve the live telemetry (or, with FILE.rrd, a saved recording: `rerun --serve-web "
                    "FILE.rrd`) over Rerun's gRPC and a web viewer on this machine and print the URL to open "
                    "(works headless, e.g. through an SSH tunnel of both ports); Ctrl-C stops.")
    p.add_argument("rrd", nargs="?", type=input_file, metavar="FILE.rrd", help="a saved recording (no vehicle)")
    p.add_argument("--verbose", action="store_true", help="with FILE.rrd: show rerun's own output")
    p.add_argument("--grpc-port", type=port, default=9876, help="Rerun gRPC port (default 9876)")
    p.add_argument("--web-port", type=port, default=9090, help="web viewer port (default 9090)")
    p.add_argument("--duration", type=number(0.0, 1e6), metavar="S", help="stop after S s of wall time")
    p.add_argument("--airframe", type=airframe, default="tiltarm", help="the vehicle's airframe")
    p = vehicle_cmd(sub, "demo", _demo, "fly the quick-start mission and record it",
                    "Arm, take off to 2.5 m, fly the `eight` with its roll sinusoid, hover at roll 15 deg and "
                    "pitch 25 deg, land; record everything to --output; exit 0 only within the bounds.")
    p.add_argument("-o", "--output", type=_rrd_path, default="flight.rrd", metavar="FILE.rrd")
    add_json(p, "the figures", legacy_file=True)
    p.add_argument("--airframe", type=airframe, default="tiltarm", help="the vehicle's airframe")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """The command's exit code, once its output is written out (141, quietly, when the reader
    went away: ``tiltgcs param list | head``, ``params.errors.run_command``)."""
    return run_command(lambda: _tiltgcs(argv))


def _tiltgcs(argv: Sequence[str] | None) -> int:
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:                # usage errors return 2; --help still exits 0
        if exc.code in (0, None):
            raise
        return EXIT_USAGE
    except Exception as exc:                 # noqa: BLE001 - a bug in an argument's check (70)
        return command_failed("tiltgcs", exc)
    args.stdout = sys.stdout                 # --json: the document goes here, the text to stderr
    if argv is None:                         # a process of its own (not a test calling main)
        handle_stop_signals()
    with contextlib.redirect_stdout(sys.stderr) if json_mode(args) else contextlib.nullcontext():
        try:
            return _dispatch(args)
        except Exception as exc:             # noqa: BLE001 - not the user's: the machine's (1) or a bug (70)
            return command_failed("tiltgcs", exc)


def _dispatch(args: argparse.Namespace) -> int:
    try:
        resolve_json(args, "tiltgcs")
        # files are read before the link opens: bad input never reaches the vehicle
        if args.func is _mission_upload and args.file.endswith(_PLAN_FILES):
            from gcs.plans import read_plan_file

            try:
                args.plan_file = read_plan_file(args.file)
            except BadInput as exc:
                raise InputError(str(exc)) from None
        elif args.func is _mission_upload:
            args.items = read_mission(args.file)
        elif args.func is _sticks:
            args.rows = read_sticks(args.file)
        elif args.func is _param_load:
            args.params = read_params(args.file)
        elif args.func is _fly:
            if args.target.endswith(".csv"):
                args.plan = read_flight(args.target)
            else:
                from gcs.client import reference_plan
                try:
                    args.plan = reference_plan(args.target)
                except BadInput as exc:
                    raise InputError(str(exc)) from None
        # no option is silently ignored
        if args.func is _view and args.verbose and not args.rrd:
            raise InputError("--verbose shows rerun's own output: with FILE.rrd only")
        if args.func in (_takeoff, _land) and args.no_wait and args.max_time is not None:
            raise InputError("--max-time bounds the wait: it has no meaning with --no-wait")
        if args.func is _mission_start and args.max_time is not None and not args.wait:
            raise InputError("--max-time bounds the wait: give --wait too")
        if getattr(args, "rrd", None):
            return _view_file(args)
        if not args.vehicle:
            return args.func(args)
        from gcs.client import DEFAULT_URL, Rejected, Vehicle, VehicleError, VehicleTimeout
    except BadInput as exc:                  # InputError, OutputPathError, a module's (AirframeError, ...)
        print(f"tiltgcs: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt as exc:
        return _interrupted(exc)
    url = args.url or DEFAULT_URL
    try:
        key = None if args.signing_key is None else read_key(args.signing_key)
        with Vehicle.connect(url, args.timeout, sysid=getattr(args, "sysid", None), signing_key=key) as v:
            return args.func(v, args)
    except BadInput as exc:
        print(f"tiltgcs: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except VehicleTimeout as exc:
        print(f"tiltgcs: timeout: {exc}", file=sys.stderr)
        return EXIT_TIMEOUT
    except (Rejected, VehicleError) as exc:
        print(f"tiltgcs: {exc}", file=sys.stderr)
        return EXIT_FAILED
    except OSError as exc:
        if output_closed(exc):               # `tiltgcs param list | head`: the reader went, not the link
            return quiet_exit()
        print(f"tiltgcs: error: cannot use {url}: {exc.strerror or exc}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt as exc:
        return _interrupted(exc)


def _key_new(args: argparse.Namespace) -> int:
    from params.signing import new_key, write_key

    try:
        write_key(args.file, new_key(), overwrite=args.force)
    except FileExistsError as exc:
        raise InputError(f"{exc} or give --force") from None
    print(f"tiltgcs: a new MAVLink 2 signing key in {args.file} (keep it secret: whoever has it may command "
          "the vehicle)")
    return EXIT_OK


def _interrupted(exc: KeyboardInterrupt) -> int:
    terminated = isinstance(exc, Terminated)
    print(f"tiltgcs: {'terminated' if terminated else 'interrupted'}", file=sys.stderr)
    return 143 if terminated else 130


if __name__ == "__main__":
    sys.exit(main())
