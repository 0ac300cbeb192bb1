"""``tiltsitl run`` (the two SITL processes, ``sim.cli.launcher``) and ``tiltsitl bench sitl``."""

from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
import time

import numpy as np

from autopilot.mavlink.logfiles import ULOG_NAME
from params.ulog import last_timestamp
from params.cli import OutputPathError, check_output_dir, emit_json, json_mode
from params.errors import BadInput


GCS_PORT = 14550             #: PX4's ground-station port (shared by every instance)
API_PORT = 14540             #: PX4's API / offboard port (instance N: 14540 + N)
HIL_PORT = 4560              #: PX4's simulator port (instance N: 4560 + N)


def _instance_of(args) -> int:
    """The instance number (0 for a single vehicle); the parser has bounded it (N + 1 <= 254)."""
    return 0 if args.instance is None else int(args.instance)


def links_of(args, n: int) -> list[tuple[str, str]]:
    """The (name, URL) of the GCS and API links: PX4's by default without a scenario, as given,
    or none."""
    if args.no_gcs and args.gcs:
        raise BadInput("--no-gcs and --gcs contradict each other")
    if args.no_api and args.api:
        raise BadInput("--no-api and --api contradict each other")
    px4 = args.scenario is None
    gcs = args.gcs or (f"udpout:127.0.0.1:{GCS_PORT}" if px4 and not args.no_gcs else None)
    api = args.api or (f"udpout:127.0.0.1:{API_PORT + n}" if px4 and not args.no_api else None)
    return [(name, u) for name, u in (("gcs", gcs), ("api", api)) if u]


def run_folder(root: str, stamp: str | None, instance: int | None) -> str:
    """``ROOT/YYYY-MM-DD/HH-MM-SS[-iN]`` (the wall clock names the folder, nothing else reads it);
    created, with a ``-2``, ``-3`` ... suffix when a run of the same second exists."""
    import datetime

    day, hms = (stamp or datetime.datetime.now().strftime("%Y-%m-%d/%H-%M-%S")).split("/")
    base = os.path.join(root, day, hms + ("" if instance is None else f"-i{instance}"))
    path, k = base, 1
    while True:
        try:
            os.makedirs(path)
            return path
        except FileExistsError:
            k += 1
            path = f"{base}-{k}"
        except OSError as exc:               # before anything flies: the user's --log-dir, bad input
            raise OutputPathError(f"--log-dir {root}: cannot create the run folder {path} "
                                  f"({exc.strerror or exc}); --no-logs writes none") from None


def cmd_run(args: argparse.Namespace) -> int:
    from sim.cli import launcher

    if not args.metrics and (args.metrics_from is not None or args.json or args.json_out):
        raise BadInput("--metrics-from, --json and --json-out are --metrics' options: give --metrics too")
    if args.config is not None:
        return rerun(args)
    if args.count > 1:
        return _run_many(args)
    args.metrics_from = args.metrics_from or 0.0
    n = _instance_of(args)
    links = links_of(args, n)
    link_fault_specs(args, links)
    gcs = [url for _, url in links]
    # without a scenario PX4's SITL runs in real time (a ground station's timers, COM_DL_LOSS_T
    # and COM_OF_LOSS_T, and MAVSDK's are wall clock); --lockstep asks for lockstep anyway
    speed = args.speed if args.speed is not None else (None if args.scenario is not None or args.lockstep else 1.0)
    hil_port = args.hil_port if args.hil_port is not None else HIL_PORT + n
    launcher.check_launch(args.airframe, args.controller, args.scenario, args.duration, args.sensor_rate, args.rate,
                          gcs, hil_port, speed)         # before any file or process: the errors come first
    check_parameters(args.controller, args.param)
    ratio = args.sensor_rate / args.gnss_rate
    if abs(ratio - round(ratio)) > 1e-9:
        raise BadInput(f"the GNSS rate {args.gnss_rate:g} Hz must divide the sensor rate {args.sensor_rate:g} Hz")
    extra_sim, extra_ap, start_q = world_options(args, n)
    extra_sim, extra_ap = link_options(args, extra_sim, extra_ap)
    if start_q is not None:
        extra_sim += ["--start-quaternion", *(repr(v) for v in start_q)]
    if not args.no_logs:                                # an argument's error before the machine's
        check_output_dir(args.log_dir, "--log-dir")
    launcher.check_port_free(hil_port)                  # the arguments' errors first, then the machine's
    folder = None if args.no_logs else run_folder(args.log_dir, args.log_stamp,
                                                  args.instance if args.instance is not None else None)
    with tempfile.TemporaryDirectory() as tmp:
        # the run folder's flight log is flight.ulg (written as it flies); the .npz logs are kept
        # in memory and written at the end: only when asked for (--log, --autopilot-log) and for
        # --metrics (every sample and tick, in a temporary folder)
        log = args.log or (os.path.join(tmp, "sim.npz") if args.metrics else None)
        aplog = args.autopilot_log or (os.path.join(tmp, "autopilot.npz") if args.metrics else None)
        if folder:                              # a tlog per link, in the order of the --gcs URLs; the ULog
            extra_ap += [arg for name, _ in links for arg in ("--tlog", os.path.join(folder, f"{name}.tlog"))]
            extra_ap += ["--ulog", os.path.join(folder, ULOG_NAME), "--log-root", args.log_dir]
        if args.params:
            extra_ap += ["--params", args.params]
        wall0 = time.monotonic()
        proxies = start_link_faults(args, links)
        try:
            rc = launcher.launch(airframe=args.airframe, controller=args.controller, scenario=args.scenario,
                                 hil_port=hil_port, sensor_rate=args.sensor_rate, control_rate=args.rate,
                                 speed=speed, duration=args.duration, log=log,
                                 gcs=[proxies[name].url if name in proxies else url for name, url in links],
                                 seed=args.seed, noise=args.noise, truth=args.truth, autopilot_log=aplog,
                                 extra_sim=extra_sim + [f"--world={w}" for w in args.world],
                                 extra_autopilot=extra_ap, spin_us=args.spin_us,
                                 config_path=os.path.join(folder, "config.json") if folder else None)
        finally:
            faults = stop_link_faults(proxies)
        if folder:
            _write_run_record(folder, args, n, gcs, speed, rc, time.monotonic() - wall0, faults)
        if rc != 0 or not args.metrics:
            return rc
        from sim.inprocess.metrics import sitl_metrics

        m = sitl_metrics(np.load(log), np.load(aplog), t_from=args.metrics_from, bounds=_bounds(args.scenario))
    emit_json(args, m)
    if not json_mode(args):
        print(f"tracking (truth vs setpoint, control ticks from {args.metrics_from:g} s): position max "
              f"{m['pos_err_max_m']:.4f} m, rms {m['pos_err_rms_m']:.4f} m; attitude max "
              f"{m['att_err_max_deg']:.3f} deg, rms {m['att_err_rms_deg']:.3f} deg")
        print(f"estimator (estimate vs truth): position rms {m['est_pos_err_rms_m'] * 1000:.2f} mm, velocity rms "
              f"{m['est_vel_err_rms_m_s'] * 1000:.2f} mm/s, attitude rms {m['est_att_err_rms_deg']:.3f} deg "
              f"(max {m['est_att_err_max_deg']:.3f} deg)")
    return _verdict_exit(m)


def _bounds(scenario: str | None):
    """The tracking bounds of the scenario flown (None: a GCS-driven run has no verdict)."""
    if scenario is None:
        return None
    from autopilot.references import build_reference

    return build_reference(scenario).bounds


def _verdict_exit(m: dict) -> int:
    """``tiltsitl: verdict: ...`` (the run's last line, on stderr with the launcher's) and the exit
    code of a scenario's flight: 0 stable, 1 degraded or lost (docs/verdicts.md)."""
    if "verdict" not in m:
        return 0
    from sim.inprocess.metrics import describe_verdict

    print(f"tiltsitl: verdict: {describe_verdict(m)}", file=sys.stderr, flush=True)
    return 0 if m["stable"] else 1


def world_options(args, n: int) -> tuple[list[str], list[str], tuple | None]:
    """The physics' and the flight stack's options of the world: home (an instance of --count
    has its shifted home already), position sources, wind, battery, system id; the start
    attitude of the home's yaw (None: the scenario's or level)."""
    from autopilot.geodesy import ORIGIN
    from autopilot.rotation import euler_to_quat

    lat, lon, alt, yaw = args.home if args.home is not None else (*ORIGIN, 0.0)
    # VALUE joined with "=": a negative latitude or wind is not taken for an option
    sim = [f"--home={lat!r},{lon!r},{alt!r}", "--position", args.position, "--gnss-rate", repr(args.gnss_rate)]
    if args.wind is not None:
        sim += ["--wind=" + ",".join(repr(float(v)) for v in args.wind)]
    if args.gusts:
        sim += ["--gusts", repr(float(args.gusts))]
    if args.battery_capacity is not None:
        sim += ["--battery-capacity", repr(float(args.battery_capacity))]
    ap = ["--position", args.position, "--sysid", str(n + 1)]
    if args.scenario is not None:
        # a reference flight is written in the physics' frame: its home is the local origin
        ap += [f"--gps-origin={lat!r},{lon!r},{alt!r}"]
    if args.wind is not None:
        ap += ["--wind=" + ",".join(repr(float(v)) for v in args.wind)]
    for fault in args.fault:                    # the physics breaks it, the flight stack is told
        sim += ["--fault", str(fault)]
        ap += ["--fault", str(fault)]
    for name, value in [*args.param, *([("CA_FAULT_AWARE", 0.0)] if args.fault_unaware else [])]:
        ap += [f"--param={name}={value!r}"]
    start_q = None
    if yaw and args.scenario is None:
        start_q = tuple(float(v) for v in euler_to_quat(0.0, 0.0, math.radians(yaw)))
    return sim, ap, start_q


HIL_FAULT_RESEND_MS = 5.0    #: with --hil-fault: the physics re-sends a sample after 5 wall ms of silence


def link_options(args, extra_sim: list, extra_ap: list) -> tuple[list, list]:
    """The processes' options of --hil-fault (both sides, one seed; the physics re-sends after
    :data:`HIL_FAULT_RESEND_MS` instead of 200 ms, the answer of a lockstep step takes well under
    one) and --signing-key (the flight stack)."""
    from autopilot.mavlink.linkfault import check_hil_fault, parse_fault

    if args.hil_fault is not None:
        check_hil_fault(parse_fault(args.hil_fault))
        fseed = str(args.seed if args.fault_seed is None else args.fault_seed)
        extra_sim = [*extra_sim, "--hil-fault", args.hil_fault, "--fault-seed", fseed,
                     "--resend-ms", repr(HIL_FAULT_RESEND_MS)]
        extra_ap = [*extra_ap, "--hil-fault", args.hil_fault, "--fault-seed", fseed]
    if args.signing_key is not None:
        extra_ap = [*extra_ap, "--signing-key", os.path.abspath(args.signing_key)]
    return extra_sim, extra_ap


def link_fault_specs(args, links) -> dict:
    """{link name: FaultSpec} of --gcs-fault / --api-fault; BadInput for a fault on a link
    that the run does not have."""
    from autopilot.mavlink.linkfault import parse_fault

    names = {name for name, _ in links}
    specs = {}
    for name in ("gcs", "api"):
        spec = getattr(args, f"{name}_fault", None)
        if spec is None:
            continue
        if name not in names:
            raise BadInput(f"--{name}-fault: this run has no {name.upper()} link (--{name} URL, or the PX4 "
                             "default without --scenario)")
        specs[name] = parse_fault(spec)
    return specs


def start_link_faults(args, links) -> dict:
    """A seeded impairment proxy (``sim.linkproxy``) in front of each link with a fault: the
    flight stack sends to the proxy's port on 127.0.0.1, the proxy to the link's URL; its seed
    is a child stream of --fault-seed (default --seed) per link."""
    from autopilot.mavlink.endpoints import parse_endpoint
    from sim.linkproxy import LinkProxy, ProxyThread, fault_seed

    specs = link_fault_specs(args, links)
    index = {"gcs": 0, "api": 1}
    base = args.seed if args.fault_seed is None else args.fault_seed
    out = {}
    try:
        for name, url in links:
            if name not in specs:
                continue
            _, host, p = parse_endpoint(url, ("udpout",))
            proxy = LinkProxy(0, (host, p), specs[name], specs[name], fault_seed(base, index[name]))
            out[name] = ProxyThread(proxy, name)
            print(f"tiltsitl: {name.upper()} link through an impairment proxy on 127.0.0.1:{proxy.port} -> "
                  f"{host}:{p} (fault seed {base})", flush=True)
    except BaseException:
        stop_link_faults(out)
        raise
    return out


def stop_link_faults(proxies: dict) -> dict:
    """Stop the proxies; {link: {up: counters, down: counters}}, printed."""
    faults = {}
    for name, thread in proxies.items():
        faults[name] = thread.stop()
        for way, c in faults[name].items():
            print(f"tiltsitl: {name} link {'vehicle -> peer' if way == 'up' else 'peer -> vehicle'}: "
                  + ", ".join(f"{k} {v}" for k, v in c.items() if v), flush=True)
    return faults


#: the ``tiltsitl run`` options a re-run from a configuration takes (the rest are in the file)
RERUN_OPTIONS = {"config", "log_dir", "no_logs", "metrics", "metrics_from", "json", "json_out", "log_stamp", "func",
                 "command", "stdout"}


def rerun(args: argparse.Namespace) -> int:
    """``tiltsitl run --config FILE``: fly a run folder's configuration again (the same world,
    link, law and flight stack), its logs in a new run folder; the HIL port must be free."""
    import copy

    from params.runconfig import read_run_config
    from sim.cli import launcher
    from sim.cli.main import build_parser
    from sim.config import config_sections

    defaults = vars(build_parser().parse_args(["run"]))
    given = sorted(k for k, v in vars(args).items() if k not in RERUN_OPTIONS and defaults.get(k, v) != v)
    if given:
        raise BadInput(f"--config holds the whole flight: not with --{given[0].replace('_', '-')} (only --log-dir, "
                         "--no-logs and --metrics go with it)")
    doc = copy.deepcopy(read_run_config(args.config))
    config_sections(doc, args.config)                  # the physics' sections checked before any process
    hil_port = launcher.parse_endpoint(doc["link"]["hil_url"], ("udpin",))[2]
    if not args.no_logs:
        check_output_dir(args.log_dir, "--log-dir")
    launcher.check_port_free(hil_port)
    folder = None if args.no_logs else run_folder(args.log_dir, args.log_stamp, None)
    with tempfile.TemporaryDirectory() as tmp:
        where = folder or tmp
        sim_log = os.path.join(tmp, "sim.npz") if args.metrics else None          # flight.ulg is the run's log
        ap_log = os.path.join(tmp, "autopilot.npz") if args.metrics else None
        doc["physics"]["log"] = sim_log
        doc["flight_stack"] = _relogged(doc["flight_stack"], where, ap_log, args.log_dir if folder else None)
        if args.metrics:
            doc["physics"]["log_every"] = 1
        path = os.path.join(where, "config.json")
        launcher.check_flight_stack_args(doc["flight_stack"])
        from params.cli import write_json_atomic

        write_json_atomic(path, doc)
        wall0 = time.monotonic()
        rc = launcher.launch_config(doc, path)
        if folder:
            _write_rerun_record(folder, args.config, doc, rc, time.monotonic() - wall0)
        if rc != 0 or not args.metrics:
            return rc
        from sim.inprocess.metrics import sitl_metrics

        m = sitl_metrics(np.load(sim_log), np.load(ap_log), t_from=args.metrics_from or 0.0,
                         bounds=_bounds((doc.get("run") or {}).get("scenario")))
    emit_json(args, m)
    if not json_mode(args):
        print(f"tracking (truth vs setpoint): position max {m['pos_err_max_m']:.4f} m, attitude max "
              f"{m['att_err_max_deg']:.3f} deg")
    return _verdict_exit(m)


def _law_and_time(folder, controller: str):
    """(the law flown, the simulated seconds of its flight log, ``flight.ulg``, or None); a user's
    law file is copied into the run folder (``law.py``)."""
    from autopilot.control import load_law
    from params.files import atomic_write

    law = load_law(controller)
    if law.source.kind == "file":
        atomic_write(os.path.join(folder, "law.py"), lambda fh: fh.write(law.source.text))
    last = last_timestamp(os.path.join(folder, ULOG_NAME))
    return law, (None if last is None else last * 1e-6)


def _write_rerun_record(folder, source: str, doc: dict, rc: int, wall_s: float) -> None:
    """A re-run's ``run.json``: what the configuration flew (its ``run`` section), where it came
    from, how it ended; a user's law file copied beside it, as for a first run."""
    from params.cli import write_json_atomic

    law, simulated = _law_and_time(folder, doc["run"]["controller"])
    write_json_atomic(os.path.join(folder, "run.json"), {
        **doc["run"], "controller": law.name, "law": law.source.as_dict(), "config_of": os.path.abspath(source),
        "exit_code": rc, "simulated_s": simulated, "wall_s": round(wall_s, 3)})


def _relogged(argv: list[str], folder: str, ap_log: str | None, root: str | None) -> list[str]:
    """The flight stack's arguments with its logs in ``folder`` (``--log``; each ``--tlog`` and the
    ``--ulog`` by its file name) and the logs it serves under ``root`` (``--log-root``); without a
    run folder (``root`` None) the tlogs, the ULog and the served logs are dropped; with one, a
    configuration without a ULog gets one."""
    out, i = [], 0
    while i < len(argv):
        a = argv[i]
        if a in ("--log", "--tlog", "--ulog", "--log-root") and i + 1 < len(argv):
            if a == "--log" and ap_log is not None:
                out += ["--log", ap_log]
            elif a in ("--tlog", "--ulog") and root is not None:
                out += [a, os.path.join(folder, os.path.basename(argv[i + 1]))]
            i += 2
            continue
        out.append(a)
        i += 1
    if ap_log is not None and "--log" not in out:
        out += ["--log", ap_log]
    if root is not None:
        out += ([] if "--ulog" in out else ["--ulog", os.path.join(folder, ULOG_NAME)]) + ["--log-root", root]
    return out


def check_parameters(controller: str, params) -> None:
    """``--param`` names the flight stack will know: its own (``params/parameters.toml``, checked
    at parse time) or the law's declared ones (checked here, with the range); BadInput before
    any process starts otherwise."""
    from autopilot.control import load_law
    from params.parameters import load_parameter_specs

    law = load_law(controller)
    stack = {s.name for specs in load_parameter_specs().values() for s in specs}
    mine = {s.name: s for s in law.parameters}
    for name, value in params:
        if name in mine:
            mine[name].check(value)
        elif name not in stack:
            raise BadInput(f"--param {name}: not a parameter of the flight stack nor of law {law.name!r} "
                             f"({', '.join(mine) or 'it declares none'})")


def _write_run_record(folder, args, n, gcs, speed, rc, wall_s, faults=None) -> None:
    """``run.json``: what flew, how, how it ended (``tiltsitl logs`` reads it); a user's law file
    is copied beside it (``law.py``) and its source and SHA-256 recorded (``law``)."""
    from params.cli import write_json_atomic

    law, simulated = _law_and_time(folder, args.controller)
    write_json_atomic(os.path.join(folder, "run.json"), {
        "instance": n, "sysid": n + 1, "airframe": args.airframe, "controller": law.name,
        "law": law.source.as_dict(),
        "scenario": args.scenario, "speed": speed, "links": gcs, "position": args.position,
        "home": list(args.home) if args.home is not None else None, "seed": args.seed, "exit_code": rc,
        "simulated_s": simulated, "wall_s": round(wall_s, 3), "link_faults": faults or {}})


def _run_many(args) -> int:
    """``--count K``: K ``tiltsitl run -i N`` processes (each its own launcher), their homes
    ``--spacing`` m apart to the east; Ctrl-C or SIGTERM stops them all; the worst exit code."""
    import datetime
    import signal
    import subprocess
    import sys

    for name in ("instance", "hil_port", "api", "log", "autopilot_log"):
        if getattr(args, name) is not None:
            raise BadInput(f"--count starts instances 0..K-1 with their own ports and logs: "
                             f"--{name.replace('_', '-')} cannot be given with it")
    if args.metrics:
        raise BadInput("--metrics is for one vehicle: not with --count")
    stamp = args.log_stamp or datetime.datetime.now().strftime("%Y-%m-%d/%H-%M-%S")
    procs = []
    for n in range(int(args.count)):
        cmd = [sys.executable, "-m", "sim.cli", "run", "-i", str(n), "--log-stamp", stamp]
        cmd += instance_options(args, n)
        procs.append(subprocess.Popen(cmd))
    signals = []

    def stop(signum, frame):
        signals.append(signum)
        for p in procs:
            if p.poll() is None:
                p.send_signal(signal.SIGTERM if signum == signal.SIGTERM else signal.SIGINT)

    old = {sg: signal.signal(sg, stop) for sg in (signal.SIGINT, signal.SIGTERM)}
    try:
        codes = [p.wait() for p in procs]
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait()
        for sg, h in old.items():
            signal.signal(sg, h)
    print(f"tiltsitl: {len(procs)} instances ended: exit codes {codes}", flush=True)
    if signals:
        return 130 if signal.SIGINT in signals else 0
    return max(codes, key=abs)


def instance_options(args, n: int) -> list[str]:
    """The options of one --count instance: its home shifted by n * spacing to the east, its
    noise seed SEED + n (K vehicles do not share one noise sequence)."""
    from autopilot.geodesy import ORIGIN, local_to_geodetic

    out = ["--airframe", args.airframe, "--controller", args.controller, "--sensor-rate", repr(args.sensor_rate),
           "--rate", repr(args.rate), "--seed", str(args.seed + n), "--noise", args.noise, "--position", args.position,
           "--log-dir", args.log_dir, "--gusts", repr(args.gusts), "--gnss-rate", repr(args.gnss_rate)]
    lat, lon, alt, yaw = args.home if args.home is not None else (*ORIGIN, 0.0)
    lat_e7, lon_e7, _ = local_to_geodetic(0.0, n * args.spacing, 0.0, (lat, lon, alt))
    out += [f"--home={lat_e7 * 1e-7!r},{lon_e7 * 1e-7!r},{alt!r},{yaw!r}"]
    for flag, value in (("--scenario", args.scenario), ("--speed", args.speed), ("--duration", args.duration),
                        ("--gcs", args.gcs), ("--gcs-fault", args.gcs_fault), ("--api-fault", args.api_fault),
                        ("--hil-fault", args.hil_fault), ("--signing-key", args.signing_key),
                        ("--spin-us", args.spin_us),
                        ("--fault-seed", None if args.fault_seed is None else args.fault_seed + n)):
        if value is not None:
            out += [flag, str(value)]
    if args.wind is not None:
        out += ["--wind=" + ",".join(repr(float(v)) for v in args.wind)]
    if args.battery_capacity is not None:
        out += ["--battery-capacity", repr(float(args.battery_capacity))]
    if args.params:
        out += ["--params", args.params if n == 0 else f"{args.params}-i{n}"]
    out += [arg for fault in args.fault for arg in ("--fault", str(fault))]
    out += [f"--param={name}={value!r}" for name, value in args.param]
    out += [f"--world={w}" for w in args.world]
    for flag in ("lockstep", "truth", "no_gcs", "no_api", "no_logs", "fault_unaware"):
        if getattr(args, flag):
            out.append("--" + flag.replace("_", "-"))
    return out


def cmd_logs(args: argparse.Namespace) -> int:
    """``tiltsitl logs``: the run folders, newest last."""
    import glob
    import json

    root = args.log_dir
    if not os.path.isdir(root):
        raise BadInput(f"no run folders: {root} does not exist (`tiltsitl run` writes them; --log-dir DIR)")
    runs = []
    for folder in sorted(glob.glob(os.path.join(root, "????-??-??", "*"))):
        if not os.path.isdir(folder):
            continue
        rec = {}
        try:
            with open(os.path.join(folder, "run.json")) as fh:
                rec = json.load(fh)
        except (OSError, ValueError):
            rec = {"exit_code": None}            # a run still going, or one that was killed
        files = {f: os.path.getsize(os.path.join(folder, f)) for f in sorted(os.listdir(folder)) if f != "run.json"}
        runs.append({"folder": folder, **rec, "files": files})
    if args.last is not None:
        runs = runs[-int(args.last):]
    emit_json(args, {"runs": runs})
    if json_mode(args):
        return 0
    if not runs:
        print(f"no runs in {root}")
    for r in runs:
        what = (r.get("scenario") or "GCS/API") if "airframe" in r else "(no run.json: running or killed)"
        sim = r.get("simulated_s")
        print(f"{r['folder']}  {r.get('airframe', '?')} {r.get('controller', '')} {what}"
              + (f"  {sim:.1f} s simulated" if isinstance(sim, (int, float)) else "")
              + (f", exit {r['exit_code']}" if r.get("exit_code") is not None else ""))
        print("    " + ", ".join(f"{name} {_size(size)}" for name, size in r["files"].items()))
    return 0


def _size(n: int) -> str:
    for unit in ("B", "kB", "MB", "GB"):
        if n < 1000 or unit == "GB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1000.0
    return f"{n} B"


def cmd_bench_sitl(args: argparse.Namespace) -> int:
    from sim.cli.sitl_bench import bench_sitl

    if not (args.seconds > 0 and args.rt_seconds > 0):
        raise BadInput("--seconds and --rt-seconds must be positive")
    r = bench_sitl(args.seconds, args.rt_seconds, profile=args.profile)
    emit_json(args, r)
    if json_mode(args):
        return 0
    print(f"SITL lockstep, tiltarm + geometric + estimator, {r['control_rate_hz']:g} Hz control, "
          f"{r['physics_rate_hz']:g} Hz physics ({r['lockstep_sim_s']:g} s of `eight`):")
    print(f"  {r['steps_per_s']:,.0f} control steps/s = {r['real_time_factor']:.1f}x real time "
          f"({r['lockstep_resends']} resends)")
    print(f"  bare pymavlink ping-pong ceiling: {r['ceiling_steps_per_s']:,.0f} steps/s on one CPU "
          f"({r['ceiling_unpinned_steps_per_s']:,.0f} on two); ratio {r['ratio_to_ceiling']:.2f}")
    print(f"  bare ping-pong on the SITL's struct codec: {r['ceiling_struct_steps_per_s']:,.0f} steps/s; "
          f"ratio {r['ratio_to_struct_ceiling']:.2f}")
    print(f"  floor: the in-process flight core {r['core_us_per_sample']:.1f} us per sample + one exchange "
          f"{r['exchange_us']:.1f} us = {r['floor_steps_per_s']:,.0f} steps/s; ratio to the floor "
          f"{r['ratio_to_floor']:.2f}")
    print(f"real time --speed 1 ({r['realtime_sim_s']:g} s of `hover`): step lateness p50 "
          f"{r['lateness_p50_ms']:.3f} ms, p99 {r['lateness_p99_ms']:.3f} ms")
    if "profile" in r:
        p = r["profile"]
        print(f"CPU per step by stage, us (profiled lockstep run: {p['steps_per_s']:,.0f} steps/s):")
        for side in ("flight_stack_us", "physics_us"):
            print(f"  {side[:-3].replace('_', ' ')}: " + ", ".join(f"{k} {v:.1f}" for k, v in p[side].items()))
    return 0
