"""``tiltsitl``: the launcher, scenarios and analysis command line.

Thin: argument parsing and printing only; the work is done by the pure modules.
Exit codes: 0 success, 1 a flight that failed its own checks, 2 bad usage or bad input.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from typing import Sequence

import numpy as np

from autopilot.allocation import Allocator, AllocationError
from params import AirframeError, list_airframes, load_airframe


def _matrix_text(m: np.ndarray, row_names: Sequence[str], col_names: Sequence[str], fmt: str = "{:>11.5g}") -> str:
    width = max(len(n) for n in row_names)
    head = " " * (width + 1) + "".join(f"{c[:11]:>12}" for c in col_names)
    m = np.where(np.abs(m) < 1e-12, 0.0, m)  # print round-off as 0
    rows = [f"{n:<{width}} " + "".join(" " + fmt.format(v) for v in row) for n, row in zip(row_names, m)]
    return "\n".join([head] + rows)


def airframe_report(name: str) -> dict:
    """The ``airframe show`` figures as a JSON-ready dict (keys fixed by the CLI contract)."""
    af = load_airframe(name)
    al = Allocator(af)
    return {
        "name": af.name,
        "description": af.description,
        "source": af.source,
        "rotor_names": [r.name for r in af.rotors],
        "tilting_rotors": [af.rotors[i].name for i in af.tilting_rotors],
        "mass_kg": af.mass_kg,
        "inertia_kg_m2": np.asarray(af.inertia_kg_m2).tolist(),
        "hover": {
            "rotor_speed_rad_s": al.trim.rotor_speed_rad_s.tolist(),
            "throttle_pct": al.trim.throttle_pct.tolist(),
            "tilt_rad": al.trim.tilt_rad.tolist(),
        },
        "effectiveness": al.matrix.tolist(),
        "allocation": al.pinv.tolist(),
        "virtual_inputs": list(al.eff.inputs),
        "rank": al.rank,
        "condition": al.condition,
    }


def _cmd_airframe_show(args: argparse.Namespace) -> int:
    rep = airframe_report(args.name)
    if args.json:
        print(json.dumps(rep, indent=2))
        return 0
    print(f"airframe {rep['name']}  ({rep['source']})")
    print(f"  {rep['description']}")
    print(f"  mass {rep['mass_kg']:g} kg")
    print("  inertia (kg m^2):")
    for row in rep["inertia_kg_m2"]:
        print("    " + "  ".join(f"{v:10.5g}" for v in row))
    print("  hover trim:")
    for i, n in enumerate(rep["rotor_names"]):
        print(f"    {n:<12} {rep['hover']['rotor_speed_rad_s'][i]:9.3f} rad/s  "
              f"{rep['hover']['throttle_pct'][i]:7.3f} %")
    for j, n in enumerate(rep["tilting_rotors"]):
        print(f"    {n:<12} tilt {math.degrees(rep['hover']['tilt_rad'][j]):.3f} deg")
    cols = rep["virtual_inputs"]
    print("  effectiveness E (rows Fx Fy Fz L M N, body FRD, SI; wrench = E @ virtual):")
    print("    " + _matrix_text(np.array(rep["effectiveness"]), ["Fx", "Fy", "Fz", "L", "M", "N"],
                                cols).replace("\n", "\n    "))
    print("  allocation pinv(E):")
    print("    " + _matrix_text(np.array(rep["allocation"]), cols,
                                ["Fx", "Fy", "Fz", "L", "M", "N"]).replace("\n", "\n    "))
    print(f"  rank {rep['rank']} of 6, condition number {rep['condition']:.4g}")
    if rep["rank"] < 6:
        print("  under-actuated: some wrench directions cannot be produced")
    return 0


def _cmd_airframe_list(args: argparse.Namespace) -> int:
    for name in list_airframes():
        print(f"{name:<10} {load_airframe(name).description}")
    return 0


def _cmd_demo(args: argparse.Namespace) -> int:
    if args.in_process:
        return _demo_in_process(args)
    return _demo_sitl(args)


def _demo_sitl(args: argparse.Namespace) -> int:
    """The quick-start demo: the SITL (tilt-arm, geometric, estimator, sensor noise) flown by the
    ground station (`tiltgcs demo`, a separate process) through MAVLink: take-off, the `eight`
    with its roll sinusoid, a hover at roll 15 deg / pitch 25 deg, landing; Rerun recording."""
    import tempfile

    from sim.launcher import launch
    from sim.metrics import sitl_metrics
    from sim.sitl_bench import free_port as _free_port

    if not args.output.endswith(".rrd"):
        raise ValueError(f"--output must be a .rrd file, got {args.output!r}")
    gport, hil = _free_port(), _free_port()
    with tempfile.TemporaryDirectory() as tmp:
        jf, log, aplog = (os.path.join(tmp, n) for n in ("demo.json", "sim.npz", "ap.npz"))
        client = [sys.executable, "-m", "gcs.cli", "--url", f"udpin:127.0.0.1:{gport}", "--timeout", "120", "demo",
                  "-o", args.output, "--json", jf]
        if not (math.isfinite(args.speed) and 0.1 <= args.speed <= 50.0):
            raise ValueError(f"--speed must be in [0.1, 50], got {args.speed!r}")
        print(f"demo: SITL tiltarm + geometric (real time x{args.speed:g}), "
              f"flown by `tiltgcs demo` over MAVLink (udp 127.0.0.1:{gport})", flush=True)
        wall0 = time.monotonic()
        import contextlib
        import io
        quiet = io.StringIO()
        with contextlib.redirect_stdout(quiet) if not args.verbose else contextlib.nullcontext():
            rc = launch("tiltarm", "geometric", None, hil_port=hil, speed=args.speed, duration=900.0, log=log,
                        autopilot_log=aplog, gcs=[f"udpout:127.0.0.1:{gport}"], client_cmd=client, seed=args.seed)
        wall = time.monotonic() - wall0
        if not os.path.exists(jf):
            print(quiet.getvalue(), end="")
            print(f"demo: the ground station did not finish the mission (exit {rc})", file=sys.stderr)
            return rc or 1
        with open(jf, encoding="utf-8") as fh:
            res = json.load(fh)
        sim_log, ap_log = np.load(log), np.load(aplog)
        flying = np.isin(ap_log["mode"], ["takeoff", "hold", "offboard", "land"])
        t_fly = ap_log["t"][flying]
        m = sitl_metrics(sim_log, {k: ap_log[k][flying] for k in ("t", "position", "velocity", "quaternion",
                                                                   "setpoint_position", "setpoint_rotation")})
        sim_s = float(sim_log["t"][-1])
    e, h = res["eight"], res["hover_attitude"]
    print(f"  eight with the roll sinusoid (streamed by the GCS): position error max {e['pos_err_max_m']:.3f} m, "
          f"attitude max {e['att_err_max_deg']:.2f} deg (bounds {res['bounds']['eight_pos_m']} m, "
          f"{res['bounds']['eight_att_deg']} deg)")
    print(f"  hover at roll 15 deg, pitch 25 deg: position max {h['pos_err_max_m'] * 100:.2f} cm, attitude max "
          f"{h['att_err_max_deg']:.2f} deg")
    print(f"  ground truth vs setpoints, {t_fly[-1] - t_fly[0]:.0f} s in the air: position rms "
          f"{m['pos_err_rms_m'] * 100:.2f} cm, attitude rms {m['att_err_rms_deg']:.2f} deg; estimator attitude rms "
          f"{m['est_att_err_rms_deg']:.3f} deg")
    print(f"  landed at ({res['landed'][0]:.3f}, {res['landed'][1]:.3f}, {res['landed'][2]:.3f}) m NED, disarmed")
    print(f"  {sim_s:.0f} s simulated in {wall:.1f} s wall ({sim_s / wall:.1f}x real time)")
    print(f"  recording: {args.output} (open it: `rerun {args.output}`; live: `tiltgcs view` during `tiltsitl run "
          f"--gcs udpout:127.0.0.1:14550`)")
    ok = rc == 0 and res["ok"]
    print("  result:", "OK" if ok else "FAILED (outside the bounds)")
    return 0 if ok else 1


def _demo_in_process(args: argparse.Namespace) -> int:
    from autopilot.control.hover_hold import HoverHold
    from autopilot.trajectory import TakeoffHoldLand
    from sim.harness import fly
    from sim.model import initial_state, pack_params

    af = load_airframe(args.airframe)
    al = Allocator(af)
    controller = HoverHold(af, al.rank)
    truth = pack_params(af)
    ref = TakeoffHoldLand()
    wall0 = time.perf_counter()
    log = fly(truth, controller, al, ref, 40.0, initial_state(truth))
    wall = time.perf_counter() - wall0
    idx = log.control_indices()
    err = np.linalg.norm(log.position[idx] - log.setpoint_position, axis=1)
    hold = (log.t_ctrl >= 20.0) & (log.t_ctrl < 30.0)
    speeds = log.x[idx][:, truth.rotor_offset:truth.rotor_offset + truth.n_rotors][log.armed & (log.t_ctrl > 1.0)]
    final = log.position[-1]
    result = {
        "airframe": af.name, "controller": "hover-hold", "sim_time_s": float(log.t[-1]),
        "wall_time_s": wall, "realtime_factor": float(log.t[-1] / wall),
        "pos_err_max_m": float(err.max()), "hold_pos_err_max_m": float(err[hold].max()),
        "rotor_speed_min_rad_s": float(speeds.min()), "rotor_speed_max_rad_s": float(speeds.max()),
        "saturated_ticks": int(log.saturated.sum()), "final_position_m": final.tolist(),
        "final_z_m": float(final[2]),
    }
    ok = result["pos_err_max_m"] < 0.05 and abs(final[2]) < 1e-9 and result["saturated_ticks"] == 0
    result["ok"] = bool(ok)
    print(f"demo flight: {af.name}, hover-hold PD, take-off to 2.5 m (0-8 s), hold, land (30-38 s)")
    print(f"  tracking error max {err.max() * 100:.2f} cm, during hold {err[hold].max() * 1000:.4f} mm")
    print(f"  rotor speeds {speeds.min():.1f}..{speeds.max():.1f} rad/s, saturated ticks {result['saturated_ticks']}")
    print(f"  landed at ({final[0]:.4f}, {final[1]:.4f}, {final[2]:.4f}) m NED, disarmed")
    print(f"  {log.t[-1]:.0f} s simulated in {wall:.2f} s wall ({result['realtime_factor']:.0f}x real time)")
    print("  result:", "OK" if ok else "FAILED")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(result, fh, indent=2)
    if args.log:
        from sim.flightlog import write_flight_log

        write_flight_log(log, args.log)
        print(f"  flight log written to {args.log} (view it: tiltgcs replay {args.log})")
    return 0 if ok else 1


FLY_KEYS = ("scenario", "airframe", "controller", "seed", "stable", "pos_err_max_m", "pos_err_rms_m",
            "att_err_max_deg", "att_err_rms_deg", "tilt_max_deg", "rotor_speed_min_rad_s",
            "rotor_speed_max_rad_s", "throttle_saturated", "final_pos_err_m", "final_att_err_deg",
            "sim_time_s", "wall_time_s")


def fly_scenario(scenario: str, airframe: str, controller: str, noise: str | None = None,
                 seed: int = 0, gyroscopic: bool | None = None):
    """Fly a scenario in-process; returns (metrics dict with the FLY_KEYS, flight log)."""
    from autopilot.control import make_controller
    from sim.harness import fly
    from sim.metrics import flight_metrics
    from sim.model import pack_params
    from sim.noise import ThesisNoise
    from sim.scenarios import build_scenario

    sc = build_scenario(scenario)
    af = load_airframe(airframe)
    al = Allocator(af)
    ctrl = make_controller(controller, af, al, **sc.options_for(controller))
    if getattr(ctrl, "needs_airborne_start", False) and not sc.airborne:
        raise ValueError(f"controller {controller!r} needs an airborne start and scenario {scenario!r} "
                         f"starts on the ground (its integrated actuator states wind up while the "
                         f"ground holds the vehicle; the thesis flies it from hover)")
    truth = pack_params(af, gyroscopic=gyroscopic)
    sense = None
    if noise is not None:
        if noise != "thesis":
            raise ValueError(f"unknown noise model {noise!r}; known: thesis")
        sense = ThesisNoise(np.random.default_rng(seed))
    wall0 = time.perf_counter()
    log = fly(truth, ctrl, al, sc.reference, sc.duration, sc.initial_state(truth, al),
              disturbance=sc.disturbance, sense=sense)
    wall = time.perf_counter() - wall0
    m = flight_metrics(log, wall)
    m.update(scenario=scenario, airframe=af.name, controller=controller, seed=seed)
    return {k: m[k] for k in FLY_KEYS}, log


def _cmd_fly(args: argparse.Namespace) -> int:
    gyro = None if args.gyroscopic is None else args.gyroscopic == "on"
    res, log = fly_scenario(args.scenario, args.airframe, args.controller, args.noise, args.seed, gyro)
    print(f"{res['scenario']} on {res['airframe']} with {res['controller']}"
          f"{' (noise: ' + args.noise + f', seed {args.seed})' if args.noise else ''}: "
          f"{'stable' if res['stable'] else 'NOT STABLE'}")
    print(f"  position error max {res['pos_err_max_m']:.4f} m, rms {res['pos_err_rms_m']:.4f} m, "
          f"final {res['final_pos_err_m']:.4f} m")
    print(f"  attitude error max {res['att_err_max_deg']:.3f} deg, rms {res['att_err_rms_deg']:.3f} deg, "
          f"final {res['final_att_err_deg']:.3f} deg")
    print(f"  tilt max {res['tilt_max_deg']:.2f} deg, rotor speeds {res['rotor_speed_min_rad_s']:.1f}.."
          f"{res['rotor_speed_max_rad_s']:.1f} rad/s, throttle saturated: {res['throttle_saturated']}")
    print(f"  {res['sim_time_s']:.0f} s simulated in {res['wall_time_s']:.2f} s wall")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(res, fh, indent=2)
    if args.plot:
        from sim.plot import plot_flight

        plot_flight(log, args.plot, f"{res['scenario']}: {res['airframe']}, {res['controller']}")
    return 0 if res["stable"] else 1


def _cmd_design(args: argparse.Namespace) -> int:
    from autopilot.control.loopshaping import LoopShaping

    af = load_airframe(args.airframe)
    ctrl = LoopShaping(af)
    rows = [{"channel": d.name, "f_bw_hz": d.f_bw_hz, "p_lead": d.p_lead, "crossover_hz": d.crossover_hz,
             "phase_margin_deg": d.phase_margin_deg, "num": d.num.tolist(), "den": d.den.tolist()}
            for d in ctrl.designs]
    if args.json:
        print(json.dumps({"airframe": af.name, "channels": rows}, indent=2))
        return 0
    print(f"loop-shaping design for {af.name} (paper §4.5, (25)): K = p_lead (s/(w/3)+1)/(s/(3w)+1) * (s+w/5)/s")
    print(f"  {'channel':<8}{'f_bw (Hz)':>10}{'p_lead':>12}{'crossover (Hz)':>16}{'phase margin':>14}")
    for r in rows:
        print(f"  {r['channel']:<8}{r['f_bw_hz']:>10.2f}{r['p_lead']:>12.5g}{r['crossover_hz']:>16.4f}"
              f"{r['phase_margin_deg']:>12.2f} deg")
    return 0


def _cmd_analyze_linearize(args: argparse.Namespace) -> int:
    from autopilot.analysis.linear_model import STATES, hover_model, input_names
    from sim.linearize import numerical_hover_model

    af = load_airframe(args.airframe)
    al = Allocator(af)
    a, b = hover_model(af, al)
    an, bn = numerical_hover_model(af, al)
    scale = max(float(np.abs(b).max()), 1e-300)
    doc = {"airframe": af.name, "states": list(STATES), "inputs": input_names(af), "A": a.tolist(), "B": b.tolist(),
           "A_numerical": an.tolist(), "B_numerical": bn.tolist(), "max_abs_diff_A": float(np.abs(a - an).max()),
           "max_abs_diff_B": float(np.abs(b - bn).max()), "max_rel_diff_B": float(np.abs(b - bn).max() / scale)}
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(doc, fh, indent=2)
    np.set_printoptions(precision=5, suppress=True, linewidth=160)
    print(f"hover linearization of {af.name}, paper (15)-(17): x = [{', '.join(STATES)}], u = [{', '.join(doc['inputs'])}]")
    print("A (analytic):")
    print(a)
    print("B (analytic, from the allocation's input Jacobian and the belief inertia/mass):")
    print(b)
    print(f"numerical Jacobian of the nonlinear physics: max |A - A_num| = {doc['max_abs_diff_A']:.3g}, "
          f"max |B - B_num| = {doc['max_abs_diff_B']:.3g} ({doc['max_rel_diff_B']:.3g} of max |B|)")
    return 0


def _cmd_analyze_margins(args: argparse.Namespace) -> int:
    from autopilot.analysis.margins import design_margins
    from autopilot.control.loopshaping import LoopShaping

    af = load_airframe(args.airframe)
    if args.controller in (None, "loopshaping"):
        ms = design_margins(LoopShaping(af).designs)
        what = "loop-shaping margins (paper §4.5; L = K(s) g/s^2 per channel of (17))"
    else:
        from sim.tiltarm_robust import channel_margins
        ms = channel_margins(af, args.controller, lag=not args.no_lag)
        what = (f"{args.controller} linearized at hover, loop-at-a-time at each wrench request"
                + ("" if args.no_lag else " (motor lag on the wrench)"))
    doc = {"airframe": af.name, "controller": args.controller or "loopshaping", "channels": [m.as_dict() for m in ms]}
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(doc, fh, indent=2)
    print(f"{what}, {af.name}:")
    print(f"  {'channel':<8}{'crossover (Hz)':>15}{'phase margin':>14}{'gain margin':>13}{'gain reduction':>16}  closed loop")
    for m in ms:
        gm = "inf" if m.gain_margin_db is None else f"{m.gain_margin_db:.2f} dB"
        gr = "none" if m.gain_reduction_margin_db is None else f"{m.gain_reduction_margin_db:.2f} dB"
        print(f"  {m.name:<8}{m.crossover_hz:>15.4f}{m.phase_margin_deg:>10.2f} deg{gm:>13}{gr:>16}  "
              f"{'stable' if m.stable else 'UNSTABLE'}")
    return 0


def _cmd_run(args: argparse.Namespace) -> int:
    from sim.launcher import launch

    import tempfile

    gcs = [u for u in (args.gcs, args.api) if u]
    with tempfile.TemporaryDirectory() as tmp:
        log = args.log or (os.path.join(tmp, "sim.npz") if args.metrics else None)
        aplog = args.autopilot_log or (os.path.join(tmp, "autopilot.npz") if args.metrics else None)
        # a ground station drives a vehicle in real time (its timers, PX4's COM_DL_LOSS_T and
        # COM_OF_LOSS_T, are simulation time); --lockstep asks for lockstep anyway
        speed = args.speed if args.speed is not None else (1.0 if gcs and not args.lockstep else None)
        extra = ["--params", args.params] if args.params else []
        rc = launch(airframe=args.airframe, controller=args.controller, scenario=args.scenario,
                    hil_port=args.hil_port, sensor_rate=args.sensor_rate, control_rate=args.rate,
                    speed=speed, duration=args.duration, log=log, gcs=gcs, seed=args.seed,
                    noise=args.noise, truth=args.truth, autopilot_log=aplog, extra_autopilot=extra)
        if rc != 0 or not args.metrics:
            return rc
        from sim.metrics import sitl_metrics

        m = sitl_metrics(np.load(log), np.load(aplog), t_from=args.metrics_from)
    if args.json:
        print(json.dumps(m, indent=2))
        return 0
    print(f"tracking (truth vs setpoint, control ticks from {args.metrics_from:g} s): position max "
          f"{m['pos_err_max_m']:.4f} m, rms {m['pos_err_rms_m']:.4f} m; attitude max {m['att_err_max_deg']:.3f} deg, "
          f"rms {m['att_err_rms_deg']:.3f} deg")
    print(f"estimator (estimate vs truth): position rms {m['est_pos_err_rms_m'] * 1000:.2f} mm, velocity rms "
          f"{m['est_vel_err_rms_m_s'] * 1000:.2f} mm/s, attitude rms {m['est_att_err_rms_deg']:.3f} deg "
          f"(max {m['est_att_err_max_deg']:.3f} deg)")
    return 0


def _cmd_bench_sitl(args: argparse.Namespace) -> int:
    from sim.sitl_bench import bench_sitl

    if not (args.seconds > 0 and args.rt_seconds > 0):
        raise ValueError("--seconds and --rt-seconds must be positive")
    r = bench_sitl(args.seconds, args.rt_seconds)
    if args.json:
        print(json.dumps(r, indent=2))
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


def _cmd_results(args: argparse.Namespace) -> int:
    from sim.results import build_results

    text = build_results(lambda sc, af, law, noise, seed: fly_scenario(sc, af, law, noise, seed))
    if args.output:
        with open(args.output, "w", encoding="utf-8") as fh:
            fh.write(text)
        print(f"wrote {args.output}")
    else:
        print(text)
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="tiltsitl", description="Tilt-rotor SITL: airframes, flights, analysis.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    p_af = sub.add_parser("airframe", help="inspect airframes", description="Inspect airframe files.")
    af_sub = p_af.add_subparsers(dest="airframe_command", metavar="ACTION", required=True)
    p_show = af_sub.add_parser("show", help="mass, inertia, hover trim, effectiveness, allocation",
                               description="Print an airframe's mass, inertia, hover trim, effectiveness "
                                           "matrix, its pseudo-inverse, rank and condition number.")
    p_show.add_argument("name", metavar="NAME", help="a shipped airframe name or a path to a .toml file")
    p_show.add_argument("--json", action="store_true", help="machine-readable output")
    p_show.set_defaults(func=_cmd_airframe_show)
    p_list = af_sub.add_parser("list", help="the shipped airframes", description="List the shipped airframes.")
    p_list.set_defaults(func=_cmd_airframe_list)

    p_demo = sub.add_parser("demo", help="the demo: the SITL flown by the ground station, recorded to Rerun",
                            description="Start the SITL (tilt-arm, geometric law, estimator, sensor noise) and "
                                        "fly it with the ground station over MAVLink: take off to 2.5 m, the "
                                        "`eight` with its roll sinusoid, hover at roll 15 deg and pitch 25 deg, "
                                        "land; write the Rerun recording; print the figures; exit 0 only within "
                                        "the tracking bounds. --in-process flies the short in-process demo "
                                        "(take-off, hold, land) instead.")
    p_demo.add_argument("-o", "--output", default="flight.rrd", metavar="FILE.rrd",
                        help="the Rerun recording (default flight.rrd)")
    p_demo.add_argument("--speed", type=float, default=2.0,
                        help="real time times SPEED (default 2: the ground station streams the `eight` and "
                             "records every message; in lockstep, 10-15x real time here, it falls behind)")
    p_demo.add_argument("--seed", type=int, default=0, help="sensor-noise seed (default 0)")
    p_demo.add_argument("--verbose", action="store_true", help="show the processes' own output")
    p_demo.add_argument("--in-process", action="store_true",
                        help="the in-process demo: take off, hold, land on the physics with a 100 Hz controller")
    p_demo.add_argument("--airframe", default="tiltarm", help="with --in-process: airframe name or file")
    p_demo.add_argument("--json", metavar="FILE", help="with --in-process: also write the figures as JSON")
    p_demo.add_argument("--log", metavar="FILE.npz", help="with --in-process: also write the flight log (100 Hz)")
    p_demo.set_defaults(func=_cmd_demo)

    from autopilot.control import CONTROLLERS
    from sim.scenarios import SCENARIOS

    p_fly = sub.add_parser("fly", help="fly a scenario in-process and report its metrics",
                           description="Fly SCENARIO in-process (1 kHz physics, 100 Hz controller fed the "
                                       "true state, or the state with the thesis' Table 4.1 noise). "
                                       "Exit 0 if the flight is stable, 1 if not, 2 for bad input. "
                                       f"Scenarios: {', '.join(SCENARIOS)}. Controllers: "
                                       + "; ".join(f"{k}: {v[2]}" for k, v in CONTROLLERS.items()) + ".")
    p_fly.add_argument("scenario", metavar="SCENARIO", help=", ".join(SCENARIOS))
    p_fly.add_argument("--airframe", default="tiltarm", help="airframe name or file (default: tiltarm)")
    p_fly.add_argument("--controller", default="geometric", help=f"{', '.join(CONTROLLERS)} (default: geometric)")
    p_fly.add_argument("--noise", choices=["thesis"], help="measurement noise on the fed-back state (Table 4.1)")
    p_fly.add_argument("--seed", type=int, default=0, help="seed of the noise generator (default: 0)")
    p_fly.add_argument("--gyroscopic", choices=["on", "off"],
                       help="override the airframe file's rotor gyroscopic torque switch (truth model)")
    p_fly.add_argument("--json", metavar="FILE", help="write the metrics as JSON to FILE")
    p_fly.add_argument("--plot", metavar="FILE.png", help="write the thesis-style figure to FILE.png")
    p_fly.set_defaults(func=_cmd_fly)

    p_run = sub.add_parser("run", help="start the SITL: physics and flight-control processes over MAVLink",
                           description="Start `python -m sim` (physics, owns time) and `python -m autopilot` "
                                       "(flight control) linked by MAVLink HIL messages over UDP on 127.0.0.1, "
                                       "fly SCENARIO (or wait for a GCS on --gcs / --api), stop both. Lockstep "
                                       "by default; --speed X paces the physics to the wall clock times X. "
                                       "Ctrl-C stops and reaps both.")
    p_run.add_argument("--airframe", default="tiltarm", help="airframe (truth and belief; default: tiltarm)")
    p_run.add_argument("--controller", default="geometric", help="flight controller (default: geometric)")
    p_run.add_argument("--scenario", help="fly this reference flight from t = 0 (default: none, a GCS "
                       "flies the vehicle)")
    mode = p_run.add_mutually_exclusive_group()
    mode.add_argument("--lockstep", action="store_true",
                      help="lockstep (the default without --gcs/--api; with them the default is --speed 1)")
    mode.add_argument("--speed", type=float, help="real time times SPEED (0.1-50)")
    p_run.add_argument("--hil-port", type=int, default=4560, help="UDP port of the HIL link (default 4560)")
    p_run.add_argument("--sensor-rate", type=float, default=250.0, help="sensor samples per second (default 250)")
    p_run.add_argument("--rate", type=float, default=250.0, help="control rate in Hz (default 250)")
    p_run.add_argument("--duration", type=float, help="simulated seconds (default: the scenario's)")
    p_run.add_argument("--log", metavar="FILE.npz", help="the physics writes its truth states here")
    p_run.add_argument("--autopilot-log", metavar="FILE.npz",
                       help="the flight stack writes estimate, truth, setpoints and commands here")
    p_run.add_argument("--gcs", metavar="udpout:HOST:PORT", help="ground station link (PX4: udpout:127.0.0.1:14550)")
    p_run.add_argument("--api", metavar="udpout:HOST:PORT", help="API / offboard link (PX4: udpout:127.0.0.1:14540)")
    p_run.add_argument("--seed", type=int, default=0, help="sensor-noise seed (default 0)")
    p_run.add_argument("--params", metavar="FILE", help="the flight stack's parameter file (loaded if it exists; "
                       "written by `param save`)")
    p_run.add_argument("--noise", choices=["default", "off"], default="default", help="sensor noise (default: default)")
    p_run.add_argument("--truth", action="store_true", help="fly on the ground truth instead of the estimate")
    p_run.add_argument("--metrics", action="store_true",
                       help="after the run, print the tracking and estimator errors (from the two logs)")
    p_run.add_argument("--metrics-from", type=float, default=0.0, metavar="T",
                       help="with --metrics: count control ticks from T s on (default 0)")
    p_run.add_argument("--json", action="store_true", help="with --metrics: the figures as JSON")
    p_run.set_defaults(func=_cmd_run)

    p_des = sub.add_parser("design", help="print the loop-shaping design of an airframe",
                           description="Design the paper's per-channel PI + lead compensators for the "
                                       "airframe (as the loopshaping controller does at start-up) and print "
                                       "p_lead, crossover and phase margin per channel.")
    p_des.add_argument("law", choices=["loopshaping"], help="the law to design (loopshaping)")
    p_des.add_argument("--airframe", default="tandem", help="airframe name or file (default: tandem)")
    p_des.add_argument("--json", action="store_true", help="machine-readable output")
    p_des.set_defaults(func=_cmd_design)

    p_an = sub.add_parser("analyze", help="robust-stability analysis (the paper)",
                          description="Design-time analysis of the paper's loop-shaping design.")
    an_sub = p_an.add_subparsers(dest="what", required=True)
    p_al = an_sub.add_parser("linearize", help="the hover linearization (17) beside the nonlinear model's Jacobian",
                             description="The analytic hover model of paper (15)-(17) (states roll, pitch, yaw, "
                                         "rates, z, v_z; inputs squared rotor speeds and tilts) beside a "
                                         "numerical Jacobian of the nonlinear physics, and their difference.")
    p_al.add_argument("--airframe", default="tandem", help="airframe name or file (default: tandem)")
    p_al.add_argument("--json", metavar="FILE", help="also write the matrices and differences to FILE")
    p_al.set_defaults(func=_cmd_analyze_linearize)
    p_am = an_sub.add_parser("margins", help="per-channel crossover, phase and gain margins",
                             description="Crossover, phase margin, gain margin (upper; infinite for a PI + lead "
                                         "on a double integrator) and gain-reduction margin of each channel of "
                                         "the §4.5 loop-shaping design, and closed-loop stability.")
    p_am.add_argument("--airframe", default="tandem", help="airframe name or file (default: tandem)")
    p_am.add_argument("--json", metavar="FILE", help="also write {\"channels\": [...]} to FILE (gain_margin_db null = infinite)")
    p_am.add_argument("--controller", default=None,
                      help="loopshaping (default; the paper's design) or a static law of a fully actuated airframe "
                           "linearized at hover (e.g. geometric for the tilt-arm)")
    p_am.add_argument("--no-lag", action="store_true", help="with --controller: ideal actuators (no motor lag)")
    p_am.set_defaults(func=_cmd_analyze_margins)
    from sim.analyze import register as register_analysis
    register_analysis(an_sub)

    p_bench = sub.add_parser("bench", help="benchmarks", description="Benchmarks of the SITL.")
    b_sub = p_bench.add_subparsers(dest="what", required=True)
    p_bs = b_sub.add_parser("sitl", help="lockstep throughput vs the bare ping-pong ceiling; real-time lateness",
                            description="Lockstep throughput of the tilt-arm SITL with the geometric law over "
                                        "MAVLink/UDP beside a bare two-process pymavlink ping-pong measured in "
                                        "the same run, and the step lateness in real time at --speed 1.")
    p_bs.add_argument("--seconds", type=float, default=20.0, help="simulated seconds of lockstep flight (default 20)")
    p_bs.add_argument("--rt-seconds", type=float, default=10.0, help="simulated (= wall) seconds at --speed 1 (default 10)")
    p_bs.add_argument("--json", action="store_true", help="machine-readable output")
    p_bs.set_defaults(func=_cmd_bench_sitl)

    p_res = sub.add_parser("results", help="fly every controller on every scenario, write docs/results.md",
                           description="Fly every tilt-arm law on every scenario (and the eight with the "
                                       "thesis noise), the loop-shaping law on the tandem, and write the "
                                       "markdown report beside the seeds' claims (about two minutes).")
    p_res.add_argument("-o", "--output", metavar="FILE.md", help="write the report here (default: stdout)")
    p_res.set_defaults(func=_cmd_results)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except (AirframeError, AllocationError, ValueError) as exc:
        print(f"tiltsitl: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:          # e.g. `tiltsitl airframe show tiltarm | head`
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


if __name__ == "__main__":
    sys.exit(main())
