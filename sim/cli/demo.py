"""``tiltsitl demo [--in-process]``: fly the demo, print its figures, exit 0 only if it passed.

The figures and the verdicts come from ``sim.inprocess.demo``; here: the processes, the
printing and the exit code.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import sys
import tempfile
import time

import numpy as np

from params.cli import emit_json
from params.errors import BadInput


def cmd_demo(args: argparse.Namespace) -> int:
    if args.in_process:
        sitl_only = [o for o, v in (("-o/--output", args.output), ("--speed", args.speed), ("--seed", args.seed),
                                    ("--verbose", args.verbose)) if v is not None and v is not False]
        if sitl_only:
            raise BadInput(f"{', '.join(sitl_only)}: the SITL demo's (the in-process demo is noiseless, "
                             "unrecorded and not paced)")
        return demo_in_process(args)
    if args.output is None:                      # the default is checked like a given path
        from params.cli import check_output

        args.output = str(check_output("flight.rrd", "-o/--output", (".rrd",)))
    args.speed = 2.0 if args.speed is None else args.speed
    args.seed = 0 if args.seed is None else args.seed
    if args.airframe not in (None, "tiltarm"):
        raise BadInput(f"the SITL demo flies the tilt-arm: its mission (the eight with a roll sinusoid, a hover "
                         f"at roll 15 deg and pitch 25 deg) needs an attitude independent of the position, which "
                         f"only a fully actuated airframe has; for {args.airframe!r} use `tiltsitl demo --in-process "
                         f"--airframe {args.airframe}` or `tiltsitl run --airframe {args.airframe} --controller "
                         f"loopshaping --scenario eight-level`")
    if args.log:
        raise BadInput("--log is the in-process demo's flight log; the SITL demo's two process logs come from "
                         "`tiltsitl run --log FILE.npz --autopilot-log FILE.npz`")
    return demo_sitl(args)


def _fly_sitl_demo(args: argparse.Namespace, tmp: str):
    """Launch the SITL with `tiltgcs demo` as its client; (launcher exit code, the ground
    station's JSON report or None, the two logs' paths, wall seconds)."""
    from autopilot.mavlink.shell import free_udp_port as free_port
    from sim.cli.launcher import launch

    gport, hil = free_port(), free_port()
    jf, log, aplog = (os.path.join(tmp, n) for n in ("demo.json", "sim.npz", "ap.npz"))
    client = [sys.executable, "-m", "gcs.cli", "--url", f"udpin:127.0.0.1:{gport}", "--timeout", "120", "demo",
              "-o", args.output, "--json-out", jf]
    print(f"demo: SITL tiltarm + geometric (real time x{args.speed:g}), "
          f"flown by `tiltgcs demo` over MAVLink (udp 127.0.0.1:{gport})", flush=True)
    wall0 = time.monotonic()
    quiet = io.StringIO()
    with contextlib.redirect_stdout(quiet) if not args.verbose else contextlib.nullcontext():
        rc = launch("tiltarm", "geometric", None, hil_port=hil, speed=args.speed, duration=900.0, log=log,
                    autopilot_log=aplog, gcs=[f"udpout:127.0.0.1:{gport}"], client_cmd=client, seed=args.seed)
    wall = time.monotonic() - wall0
    if not os.path.exists(jf):
        print(quiet.getvalue(), end="")
        return rc, None, log, aplog, wall
    with open(jf, encoding="utf-8") as fh:
        return rc, json.load(fh), log, aplog, wall


def demo_sitl(args: argparse.Namespace) -> int:
    """The quick-start demo: the SITL (tilt-arm, geometric, estimator, sensor noise) flown by the
    ground station (`tiltgcs demo`, a separate process) through MAVLink: take-off, the `eight`
    with its roll sinusoid, a hover at roll 15 deg / pitch 25 deg, landing; Rerun recording."""
    from sim.inprocess.demo import sitl_demo_result

    with tempfile.TemporaryDirectory() as tmp:
        def stamp():
            try:
                st = os.stat(args.output)
            except FileNotFoundError:
                return None
            return st.st_mtime_ns, st.st_size
        before = stamp()
        rc, gcs_result, log, aplog, wall = _fly_sitl_demo(args, tmp)
        if rc == 130:
            after = stamp()
            fresh = after is not None and after != before
            partial = f" (the partial recording: {args.output})" if fresh else ""
            print(f"demo: interrupted{partial}", file=sys.stderr)
            return 130
        if gcs_result is None:
            print(f"demo: the ground station did not finish the mission (exit {rc})", file=sys.stderr)
            return rc or 1
        res = sitl_demo_result(rc, gcs_result, np.load(log), np.load(aplog), wall)
    e, h, m = res["eight"], res["hover_attitude"], res["tracking"]
    print(f"  eight with the roll sinusoid (streamed by the GCS): position error max {e['pos_err_max_m']:.3f} m, "
          f"attitude max {e['att_err_max_deg']:.2f} deg (bounds {res['bounds']['eight_pos_m']} m, "
          f"{res['bounds']['eight_att_deg']} deg)")
    print(f"  hover at roll 15 deg, pitch 25 deg: position max {h['pos_err_max_m'] * 100:.2f} cm, attitude max "
          f"{h['att_err_max_deg']:.2f} deg")
    print(f"  ground truth vs setpoints, {res['in_air_s']:.0f} s in the air: position rms "
          f"{m['pos_err_rms_m'] * 100:.2f} cm, attitude rms {m['att_err_rms_deg']:.2f} deg; estimator attitude rms "
          f"{m['est_att_err_rms_deg']:.3f} deg")
    print(f"  landed at ({res['landed'][0]:.3f}, {res['landed'][1]:.3f}, {res['landed'][2]:.3f}) m NED, disarmed")
    print(f"  {res['sim_time_s']:.0f} s simulated in {res['wall_time_s']:.1f} s wall "
          f"({res['realtime_factor']:.1f}x real time)")
    print(f"  recording: {args.output} (open it: `rerun {args.output}`; live: `tiltgcs view` during `tiltsitl run "
          f"--gcs udpout:127.0.0.1:14550`)")
    print("  result:", "OK" if res["ok"] else "FAILED (outside the bounds)")
    emit_json(args, res)
    return 0 if res["ok"] else 1


def demo_in_process(args: argparse.Namespace) -> int:
    from sim.inprocess.demo import in_process_demo

    res, log = in_process_demo(args.airframe or "tiltarm")
    final = res["final_position_m"]
    print(f"demo flight: {res['airframe']}, hover-hold PD, take-off to 2.5 m (0-8 s), hold, land (30-38 s)")
    print(f"  tracking error max {res['pos_err_max_m'] * 100:.2f} cm, during hold "
          f"{res['hold_pos_err_max_m'] * 1000:.4f} mm")
    print(f"  rotor speeds {res['rotor_speed_min_rad_s']:.1f}..{res['rotor_speed_max_rad_s']:.1f} rad/s, "
          f"saturated ticks {res['saturated_ticks']}")
    print(f"  landed at ({final[0]:.4f}, {final[1]:.4f}, {final[2]:.4f}) m NED, disarmed")
    print(f"  {res['sim_time_s']:.0f} s simulated in {res['wall_time_s']:.2f} s wall "
          f"({res['realtime_factor']:.0f}x real time)")
    print("  result:", "OK" if res["ok"] else "FAILED")
    emit_json(args, res)
    if args.log:
        from sim.inprocess.flightlog import write_flight_log

        write_flight_log(log, args.log)
        print(f"  flight log written to {args.log} (view it: tiltgcs replay {args.log})")
    return 0 if res["ok"] else 1
