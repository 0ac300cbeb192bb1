"""``tiltsitl run`` (the two SITL processes, ``sim.cli.launcher``) and ``tiltsitl bench sitl``."""

from __future__ import annotations

import argparse
import os
import tempfile

import numpy as np

from params.cli import emit_json, json_mode


def cmd_run(args: argparse.Namespace) -> int:
    from sim.cli import launcher

    if not args.metrics and (args.metrics_from is not None or args.json or args.json_out):
        raise ValueError("--metrics-from, --json and --json-out are --metrics' options: give --metrics too")
    args.metrics_from = args.metrics_from or 0.0
    gcs = [u for u in (args.gcs, args.api) if u]
    # a ground station drives a vehicle in real time (its timers, PX4's COM_DL_LOSS_T and
    # COM_OF_LOSS_T, are simulation time); --lockstep asks for lockstep anyway
    speed = args.speed if args.speed is not None else (1.0 if gcs and not args.lockstep else None)
    launcher.check_launch(args.airframe, args.controller, args.scenario, args.duration, args.sensor_rate, args.rate,
                          gcs, args.hil_port, speed)         # before any file or process: the errors come first
    with tempfile.TemporaryDirectory() as tmp:
        log = args.log or (os.path.join(tmp, "sim.npz") if args.metrics else None)
        aplog = args.autopilot_log or (os.path.join(tmp, "autopilot.npz") if args.metrics else None)
        extra = ["--params", args.params] if args.params else []
        rc = launcher.launch(airframe=args.airframe, controller=args.controller, scenario=args.scenario,
                    hil_port=args.hil_port, sensor_rate=args.sensor_rate, control_rate=args.rate,
                    speed=speed, duration=args.duration, log=log, gcs=gcs, seed=args.seed,
                    noise=args.noise, truth=args.truth, autopilot_log=aplog, extra_autopilot=extra)
        if rc != 0 or not args.metrics:
            return rc
        from sim.inprocess.metrics import sitl_metrics

        m = sitl_metrics(np.load(log), np.load(aplog), t_from=args.metrics_from)
    emit_json(args, m)
    if json_mode(args):
        return 0
    print(f"tracking (truth vs setpoint, control ticks from {args.metrics_from:g} s): position max "
          f"{m['pos_err_max_m']:.4f} m, rms {m['pos_err_rms_m']:.4f} m; attitude max {m['att_err_max_deg']:.3f} deg, "
          f"rms {m['att_err_rms_deg']:.3f} deg")
    print(f"estimator (estimate vs truth): position rms {m['est_pos_err_rms_m'] * 1000:.2f} mm, velocity rms "
          f"{m['est_vel_err_rms_m_s'] * 1000:.2f} mm/s, attitude rms {m['est_att_err_rms_deg']:.3f} deg "
          f"(max {m['est_att_err_max_deg']:.3f} deg)")
    return 0


def cmd_bench_sitl(args: argparse.Namespace) -> int:
    from sim.cli.sitl_bench import bench_sitl

    if not (args.seconds > 0 and args.rt_seconds > 0):
        raise ValueError("--seconds and --rt-seconds must be positive")
    r = bench_sitl(args.seconds, args.rt_seconds)
    emit_json(args, r)
    if json_mode(args):
        return 0
    print(f"SITL lockstep, tiltarm + geometric + estimator, {r['control_rate_hz']:g} Hz control, "
          f"{r['physics_rate_hz']:g} Hz physics ({r['lockstep_sim_s']:g} s of `eight`):")
    print(f"  {r['steps_per_s']:,.0f} control steps/s = {r['real_time_factor']:.1f}x real time "
          f"({r['lockstep_resends']} resends)")
    print(f"  bare pymavlink ping-pong ceiling: {r['ceiling_steps_per_s']:,.0f} steps/s on one CPU "
          f"({r['ceiling_unpinned_steps_per_s']:,.0f} on two); ratio {r['ratio_to_ceiling']:.2f}")
    print(f"real time --speed 1 ({r['realtime_sim_s']:g} s of `hover`): step lateness p50 "
          f"{r['lateness_p50_ms']:.3f} ms, p99 {r['lateness_p99_ms']:.3f} ms")
    return 0
