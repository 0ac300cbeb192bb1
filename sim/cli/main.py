"""The ``tiltsitl`` parser and dispatch: one builder per command, the commands in the sibling
modules, a command's errors sorted by kind (``params.errors.command_failed``: the user's exit 2,
a bug 70)."""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
from typing import Sequence

from params.cli import (Parser, Terminated, add_json, airframe, fault_text, handle_stop_signals,
                        json_mode, number, output_file, parameter_assignment, port, resolve_json, seed, signing_key)
from params.errors import BadInput, command_failed, run_command
from sim.cli.analyze import register as register_analysis
from sim.cli.envelope import register as register_envelope
from sim.cli.airframe import cmd_airframe_list, cmd_airframe_show
from sim.cli.campaign import register as register_campaign
from sim.cli.controller import register as register_controller
from sim.cli.laws import bounds_epilog, lazy_epilog, lazy_help, law_help, law_spec, scenario_help, scenario_spec
from sim.cli.linkfault import register as register_linkfault
from sim.cli.demo import cmd_demo
from sim.cli.design import cmd_analyze_linearize, cmd_analyze_margins, cmd_design
from sim.cli.fly import cmd_fly, cmd_results
from sim.cli.run import cmd_bench_sitl, cmd_logs, cmd_run


def _add_airframe(sub) -> None:
    """``tiltsitl airframe show | list``."""
    p_af = sub.add_parser("airframe", help="inspect airframes", description="Inspect airframe files.")
    af_sub = p_af.add_subparsers(dest="airframe_command", metavar="ACTION", required=True)
    p_show = af_sub.add_parser("show", help="mass, inertia, hover trim, effectiveness, allocation",
                               description="Print an airframe's mass, inertia, hover trim, effectiveness "
                                           "matrix, its pseudo-inverse, rank and condition number.")
    p_show.add_argument("name", metavar="NAME", help="a shipped airframe name or a path to a .toml file")
    add_json(p_show, "the report")
    p_show.set_defaults(func=cmd_airframe_show)
    p_list = af_sub.add_parser("list", help="the shipped airframes", description="List the shipped airframes.")
    p_list.set_defaults(func=cmd_airframe_list)


def _add_demo(sub) -> None:
    """``tiltsitl demo``."""
    p_demo = sub.add_parser("demo", help="the demo: the SITL flown by the ground station, recorded to Rerun",
                            description="Start the SITL (tilt-arm, geometric law, estimator, sensor noise) and "
                                        "fly it with the ground station over MAVLink: take off to 2.5 m, the "
                                        "`eight` with its roll sinusoid, hover at roll 15 deg and pitch 25 deg, "
                                        "land; write the Rerun recording; print the figures; exit 0 only within "
                                        "the tracking bounds. --in-process flies the short in-process demo "
                                        "(take-off, hold, land) instead.")
    p_demo.add_argument("-o", "--output", type=output_file(".rrd"), default=None, metavar="FILE.rrd",
                        help="the Rerun recording (default flight.rrd)")
    p_demo.add_argument("--speed", type=number(0.1, 50.0), default=None,
                        help="real time times SPEED (default 2: the ground station streams the `eight` and "
                             "records every message; in lockstep, 10-15x real time here, it falls behind)")
    p_demo.add_argument("--seed", type=seed, default=None, help="sensor-noise seed (default 0)")
    p_demo.add_argument("--verbose", action="store_true", help="show the processes' own output")
    p_demo.add_argument("--in-process", action="store_true",
                        help="the in-process demo: take off, hold, land on the physics with a 100 Hz controller")
    p_demo.add_argument("--airframe", type=airframe, default=None,
                        help="with --in-process: airframe name or file (default tiltarm); the SITL demo's "
                             "mission needs the fully actuated tilt-arm, it refuses another airframe")
    add_json(p_demo, "the figures", legacy_file=True)
    p_demo.add_argument("--log", type=output_file(".npz"), metavar="FILE.npz",
                        help="with --in-process: also write the flight log (100 Hz); the SITL demo refuses it "
                             "(its logs: `tiltsitl run --log/--autopilot-log`)")
    p_demo.set_defaults(func=cmd_demo)


def _add_fly(sub) -> None:
    """``tiltsitl fly``."""
    from autopilot.names import REFERENCE_NAMES as SCENARIOS

    p_fly = sub.add_parser("fly", help="fly a scenario in-process and report its metrics",
                           description="Fly SCENARIO in-process (1 kHz physics, 100 Hz controller fed the "
                                       "true state, or the state with the thesis' Table 4.1 noise). "
                                       "Exit 0 if the flight is stable, 1 if degraded or lost, 2 for bad "
                                       "input (the verdicts and bounds: below). "
                                       f"Scenarios: {', '.join(SCENARIOS)}. --controller takes a "
                                       "registered law or your own (FILE.py:Class), see `tiltsitl controller "
                                       "list`.")
    p_fly.add_argument("scenario", type=scenario_spec, metavar="SCENARIO", help=scenario_help())
    p_fly.add_argument("--airframe", type=airframe, default="tiltarm", help="airframe name or file (default: tiltarm)")
    lazy_help(p_fly, p_fly.add_argument("--controller", type=law_spec, default="geometric", metavar="LAW"), law_help)
    p_fly.add_argument("--noise", choices=["thesis"], help="measurement noise on the fed-back state (Table 4.1)")
    p_fly.add_argument("--seed", type=seed, default=None, help="seed of the noise generator (default: 0)")
    p_fly.add_argument("--gyroscopic", choices=["on", "off"],
                       help="override the airframe file's rotor gyroscopic torque switch (truth model)")
    _add_faults(p_fly, *_FLY_FAULTS)
    add_json(p_fly, "the metrics", legacy_file=True)
    p_fly.add_argument("--plot", type=output_file(".png"), metavar="FILE.png",
                       help="write the thesis-style figure to FILE.png")
    lazy_epilog(p_fly, bounds_epilog)
    p_fly.set_defaults(func=cmd_fly)


def _world_option(text: str) -> str:
    """``--world KEY=VALUE``: checked against ``sim.world.WorldConfig`` at parse time."""
    from sim.world import WorldConfig

    try:
        WorldConfig().with_options([text])
    except BadInput as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text


def _udpout(text: str) -> str:
    from autopilot.mavlink.endpoints import parse_endpoint

    try:
        parse_endpoint(text, ("udpout",))
    except BadInput as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text


def _log_root() -> str:
    return os.environ.get("TILTSITL_LOG_DIR") or "logs"


def _instance(text: str) -> int:
    """``-i N``: PX4's instance numbering, bounded by the system id N + 1 <= 254 (its ports 4560 + N
    and 14540 + N then fit too)."""
    n = number(0, 1e9, integer=True)(text)
    if n > 253:
        raise argparse.ArgumentTypeError(f"instance {n} is beyond the MAVLink space: system id N+1 must be <= 254, "
                                         "so N <= 253 (ports 4560+N, 14540+N)")
    return n


def _add_run(sub) -> None:
    """``tiltsitl run``."""
    p_run = sub.add_parser("run", help="start the SITL: physics and flight-control processes over MAVLink",
                           description="Start `python -m sim` (physics, owns time) and `python -m autopilot` "
                                       "(flight control) linked by MAVLink HIL messages over UDP on 127.0.0.1. "
                                       "As PX4's `make px4_sitl`: without --scenario it runs in real time and "
                                       "sends MAVLink to a ground station on udp 14550 and to an API (MAVSDK) on "
                                       "14540, with a GNSS receiver at PX4's default home; -i N is PX4's instance "
                                       "N, --count K starts K vehicles. With --scenario it flies the reference "
                                       "in lockstep and exits. Every run writes its logs (flight.ulg, PX4's ULog, "
                                       "and a .tlog per link) under --log-dir. Ctrl-C stops and reaps "
                                       "every process.")

    p_run.add_argument("--airframe", type=airframe, default="tiltarm",
                       help="airframe (truth and belief; default: tiltarm)")
    lazy_help(p_run, p_run.add_argument("--controller", type=law_spec, default="geometric", metavar="LAW"),
              lambda: law_help() + "; the flight-control process loads it, a ground station reads and sets its "
                                   "declared parameters over MAVLink")
    p_run.add_argument("--scenario", type=scenario_spec, metavar="SCENARIO",
                       help=f"fly this from t = 0: {scenario_help()} (default: none, "
                            "a GCS or an API flies the vehicle)")
    mode = p_run.add_mutually_exclusive_group()
    mode.add_argument("--lockstep", action="store_true",
                      help="lockstep (the default with --scenario; without one the default is real time, --speed 1)")
    mode.add_argument("--speed", type=number(0.1, 50.0), help="real time times SPEED (0.1-50)")
    _add_faults(p_run, *_RUN_FAULTS)
    p_run.add_argument("--spin-us", type=number(0.0, 100_000.0), default=None, metavar="US",
                       help="lockstep: each process polls for its peer's answer for up to US microseconds before "
                            "blocking (default: 1000 with two or more CPUs, where it is faster, and 0 with one; 0 "
                            "blocks at once: one receive call per step, for a machine shared with other work)")
    p_run.add_argument("-i", "--instance", type=_instance, default=None, metavar="N",
                       help="PX4's instance N: system id N+1, HIL port 4560+N, API link to 14540+N, the GCS link "
                            "to 14550 (shared), its own log folder (default: a single vehicle, instance 0)")
    p_run.add_argument("--count", type=number(1, 16, integer=True), default=1, metavar="K",
                       help="start K instances (0..K-1) side by side, --spacing m apart to the east, instance N "
                            "with the noise seed SEED+N; Ctrl-C stops them all (default 1)")
    p_run.add_argument("--spacing", type=number(0.0, 1000.0), default=2.0, metavar="M",
                       help="with --count: metres between neighbouring vehicles' homes (default 2)")
    p_run.add_argument("--hil-port", type=port, default=None,
                       help="UDP port of the HIL link (default 4560+N, PX4's; another SITL on the machine may hold "
                            "it: then choose another)")
    p_run.add_argument("--sensor-rate", type=number(1.0, 10000.0), default=250.0,
                       help="sensor samples per second, a whole multiple of --rate (default 250)")
    p_run.add_argument("--rate", type=number(1.0, 10000.0), default=250.0, help="control rate in Hz (default 250)")
    p_run.add_argument("--duration", type=number(0.0, 1e7, lo_open=True),
                       help="simulated seconds (default: the scenario's; without one, until Ctrl-C)")
    p_run.add_argument("--gcs", type=_udpout, metavar="udpout:HOST:PORT",
                       help="ground station link (default without --scenario: udpout:127.0.0.1:14550, PX4's)")
    p_run.add_argument("--api", type=_udpout, metavar="udpout:HOST:PORT",
                       help="API / offboard link (default without --scenario: udpout:127.0.0.1:14540+N, PX4's)")
    p_run.add_argument("--no-gcs", action="store_true", help="no ground station link")
    p_run.add_argument("--no-api", action="store_true", help="no API link")
    _add_world(p_run)
    p_run.add_argument("--world", action="append", default=[], metavar="KEY=VALUE", type=_world_option,
                       help="any field of the physics' world (sim.world.WorldConfig) after the flags above, e.g. "
                            "gusts=1.5, inertia_scale=1.2, faults=motor 2 loss 0.3 at 10 (repeatable; a new world "
                            "option needs no new flag)")
    p_run.add_argument("--config", metavar="FILE.json",
                       help="fly a run folder's config.json again (the world, link, law and flight stack it holds; "
                            "with --log-dir, --no-logs and --metrics only)")
    _add_link_faults(p_run)
    p_run.add_argument("--seed", type=seed, default=0,
                       help="sensor-noise seed (default 0)")
    p_run.add_argument("--params", metavar="FILE", help="the flight stack's parameter file (loaded if it exists; "
                       "written by `param save`; instance N > 0 of --count uses FILE-iN)")
    p_run.add_argument("--noise", choices=["default", "off"], default="default", help="sensor noise (default: default)")
    p_run.add_argument("--truth", action="store_true", help="fly on the ground truth instead of the estimate")
    _add_run_logs(p_run)
    add_json(p_run, "the --metrics figures")
    p_run.set_defaults(func=cmd_run)


def _add_run_logs(p_run) -> None:
    """``tiltsitl run``'s run folder, logs and metrics."""
    p_run.add_argument("--log-dir", metavar="DIR", default=_log_root(),
                       help="root of the run folders: DIR/YYYY-MM-DD/HH-MM-SS[-iN]/ holds the flight log "
                            "(flight.ulg, PX4's ULog, written as it flies) and the .tlog of each link (default "
                            "$TILTSITL_LOG_DIR or ./logs; `tiltsitl logs` lists them)")
    p_run.add_argument("--no-logs", action="store_true", help="write no run folder")
    p_run.add_argument("--log-stamp", help=argparse.SUPPRESS)       # --count's children share the parent's
    p_run.add_argument("--log", type=output_file(".npz"), metavar="FILE.npz",
                       help="the physics also writes its truth states here at the end (every sample, kept in "
                            "memory: for runs of minutes; default: none, flight.ulg has the truth it sent)")
    p_run.add_argument("--autopilot-log", type=output_file(".npz"), metavar="FILE.npz",
                       help="the flight stack also writes estimate, truth, setpoints and commands here at the end "
                            "(every control tick, kept in memory: for runs of minutes; default: none, flight.ulg "
                            "has them)")
    p_run.add_argument("--metrics", action="store_true",
                       help="after the run, print the tracking and estimator errors (from the two .npz logs, "
                            "kept for it: every sample and tick in memory)")
    p_run.add_argument("--metrics-from", type=number(0.0, 1e7), default=None, metavar="T",
                       help="with --metrics: count control ticks from T s on (default 0)")


# the --fault and --param help of `tiltsitl fly` (in process) and `tiltsitl run` (the SITL)
_FLY_FAULTS = (
    'an actuator fault of the truth, "ACTUATOR N FAULT [VALUE] at T" (repeatable), e.g. '
    '"motor 2 loss 0.3 at 10", "motor 1 off at 12", "servo 3 stuck at 10", "servo 3 stuck 0deg '
    'at 10", "servo 1 rate 30deg/s at 5", "servo 2 lag 50ms at 5"; announced to the flight stack '
    "when it acts",
    (parameter_assignment, "NAME=VALUE",
     "an allocation parameter or one the law declares (repeatable): CA_METHOD (0 pseudo-inverse, 1 sequential "
     "desaturation), CA_W_LAT, CA_W_ENERGY, CA_NULL (0, 1 minimum rotor power, 2 tilts from their limits), or "
     "e.g. GEO_KP=10 for the geometric law (`tiltsitl controller list --params`)"),
)
_RUN_FAULTS = (
    'an actuator fault, "ACTUATOR N FAULT [VALUE] at T" (repeatable; e.g. "motor 2 loss 0.3 at '
    '10", "servo 3 stuck 0deg at 10"): the physics breaks the actuator at T s of simulated time '
    "and the flight stack is told then (see --fault-unaware)",
    (parameter_assignment, "NAME=VALUE",
     "a flight-stack parameter at start (repeatable; e.g. SYS_FAILURE_EN=1 to accept "
     "MAV_CMD_INJECT_FAILURE, CA_METHOD=1); checked against its declaration"),
)


def _add_faults(p, fault_help: str, param: tuple) -> None:
    """--fault, --fault-unaware and --param of ``tiltsitl fly`` and ``tiltsitl run``; ``param`` is
    the (type, metavar, help) of --param (allocation parameters in process, any flight-stack
    parameter for the SITL)."""
    p.add_argument("--fault", type=fault_text, action="append", default=[], metavar="FAULT", help=fault_help)
    p.add_argument("--fault-unaware", action="store_true",
                   help="the flight stack's allocation is not re-solved when a fault acts (CA_FAULT_AWARE 0)")
    kind, metavar, text = param
    p.add_argument("--param", type=kind, action="append", default=[], metavar=metavar, help=text)


def _add_link_faults(p) -> None:
    """``tiltsitl run``'s link impairments and signing."""
    from sim.cli.linkfault import fault_text

    spec = ("SPEC: a preset (lossy10, lossy30, lte, satcom) or key=value pairs, e.g. "
            "drop=0.3,jitter=100ms (see `tiltsitl linkfault --help`)")
    p.add_argument("--gcs-fault", type=fault_text, default=None, metavar="SPEC",
                   help="impair the GCS link both ways through a seeded proxy on 127.0.0.1 (wall clock); " + spec)
    p.add_argument("--api-fault", type=fault_text, default=None, metavar="SPEC",
                   help="impair the API link the same way")
    p.add_argument("--hil-fault", type=fault_text, default=None, metavar="SPEC",
                   help="impair the HIL link inside both processes in simulated time (lockstep: drop, dup, "
                        "reorder, ge, corrupt, mutate; deterministic under --fault-seed); the physics re-sends "
                        "what is lost")
    p.add_argument("--fault-seed", type=seed, default=None, metavar="N",
                   help="seed of the link impairments (default: --seed)")
    p.add_argument("--signing-key", type=signing_key, default=None, metavar="FILE",
                   help="MAVLink 2 signing on the GCS and API links with this 32-byte secret (`tiltgcs key new "
                        "FILE` makes one): unsigned frames (but RADIO_STATUS), other keys and replays are refused")


def _add_world(p) -> None:
    """``tiltsitl run``'s world: home, position sources, wind, battery."""
    from params.cli import home, vector3
    from sim.wind import MAX_WIND_M_S

    p.add_argument("--home", type=home, default=None, metavar="LAT,LON,ALT[,YAW]",
                       help="home of the GNSS receiver and start heading: degrees, metres AMSL, degrees (default "
                            "PX4's 47.397742,8.545594,488,0)")
    p.add_argument("--position", choices=["mocap", "gps", "both"], default="both",
                       help="position sources: motion capture (the thesis' indoor set-up), GNSS alone (an outdoor "
                            "PX4 vehicle), or both: motion capture for the local estimate and GNSS for the global "
                            "position, home and health (default)")
    p.add_argument("--gnss-rate", type=number(0.1, 100.0), default=10.0, metavar="HZ",
                   help="GNSS fixes per second, a whole divisor of --sensor-rate (default 10, a u-blox M8's)")
    p.add_argument("--wind", type=vector3(MAX_WIND_M_S, "wind"), default=None, metavar="N,E,D",
                       help="constant wind, m/s NED (the air's velocity; default 0,0,0; SIM_WIND_N/E/D change it "
                            "while flying)")
    p.add_argument("--gusts", type=number(0.0, 20.0), default=0.0, metavar="SIGMA",
                       help="Dryden turbulence intensity sigma, m/s (MIL-F-8785C; default 0: none)")
    p.add_argument("--battery-capacity", type=number(0.0, 1000.0, lo_open=True), default=None, metavar="AH",
                       help="the pack's capacity, Ah (default: the airframe file's [battery]; a small one tries the "
                            "low-battery failsafe, COM_LOW_BAT_ACT, in seconds)")


def _add_logs(sub) -> None:
    """``tiltsitl logs``."""
    p = sub.add_parser("logs", help="list the run folders under --log-dir",
                       description="List the runs `tiltsitl run` wrote: date, time, instance, what flew, simulated "
                                   "and wall seconds, exit code, and the files (flight.ulg, a .tlog per link, "
                                   "config.json) with their sizes.")
    p.add_argument("--log-dir", metavar="DIR", default=_log_root(),
                   help="root of the run folders (default $TILTSITL_LOG_DIR or ./logs)")
    p.add_argument("-n", "--last", type=number(1, 1e6, integer=True), default=None, metavar="N",
                   help="only the N most recent runs")
    add_json(p, "the runs")
    p.set_defaults(func=cmd_logs)


def _add_design(sub) -> None:
    """``tiltsitl design``."""
    p_des = sub.add_parser("design", help="print the loop-shaping design of an airframe",
                           description="Design the paper's per-channel PI + lead compensators for the "
                                       "airframe (as the loopshaping controller does at start-up) and print "
                                       "p_lead, crossover and phase margin per channel.")
    p_des.add_argument("law", choices=["loopshaping"], help="the law to design (loopshaping)")
    p_des.add_argument("--airframe", type=airframe, default="tandem", help="airframe name or file (default: tandem)")
    add_json(p_des, "the design")
    p_des.set_defaults(func=cmd_design)


def _add_analyze(sub) -> None:
    """``tiltsitl analyze``: linearize and margins (``sim.cli.design``), the robustness analysis
    (``sim.cli.analyze``)."""
    p_an = sub.add_parser("analyze", help="robust-stability analysis (the paper)",
                          description="Design-time analysis of the paper's loop-shaping design.")
    an_sub = p_an.add_subparsers(dest="what", required=True)
    p_al = an_sub.add_parser("linearize", help="the hover linearization (17) beside the nonlinear model's Jacobian",
                             description="The analytic hover model of paper (15)-(17) (states roll, pitch, yaw, "
                                         "rates, z, v_z; inputs squared rotor speeds and tilts) beside a "
                                         "numerical Jacobian of the nonlinear physics, and their difference.")
    p_al.add_argument("--airframe", type=airframe, default="tandem", help="airframe name or file (default: tandem)")
    add_json(p_al, "the matrices and differences", legacy_file=True)
    p_al.set_defaults(func=cmd_analyze_linearize)
    p_am = an_sub.add_parser("margins", help="per-channel crossover, phase and gain margins",
                             description="Crossover, phase margin, gain margin (upper; infinite for a PI + lead "
                                         "on a double integrator) and gain-reduction margin of each channel of "
                                         "the §4.5 loop-shaping design, and closed-loop stability.")
    p_am.add_argument("--airframe", type=airframe, default=None,
                      help="airframe name or file (default: tandem for loopshaping, else tiltarm)")
    add_json(p_am, "{\"channels\": [...]} (gain_margin_db null = infinite)", legacy_file=True)
    p_am.add_argument("--controller", type=law_spec, default=None, metavar="LAW",
                      help="loopshaping (default; the paper's design) or any static law of a fully actuated airframe "
                           "(a registered name, FILE.py:Class, package.module:Class), linearized numerically at "
                           "hover: the margins of each wrench loop and the closed loop's eigenvalues")
    p_am.add_argument("--no-lag", action="store_true", help="with --controller: ideal actuators (no motor lag)")
    p_am.set_defaults(func=cmd_analyze_margins)
    register_analysis(an_sub)
    register_envelope(an_sub)


def _add_bench(sub) -> None:
    """``tiltsitl bench sitl``."""
    p_bench = sub.add_parser("bench", help="benchmarks", description="Benchmarks of the SITL.")
    b_sub = p_bench.add_subparsers(dest="what", required=True)
    p_bs = b_sub.add_parser("sitl", help="lockstep throughput vs the bare ping-pong ceiling; real-time lateness",
                            description="Lockstep throughput of the tilt-arm SITL with the geometric law over "
                                        "MAVLink/UDP beside a bare two-process pymavlink ping-pong measured in "
                                        "the same run, and the step lateness in real time at --speed 1.")
    p_bs.add_argument("--seconds", type=number(0.0, 1e5, lo_open=True), default=20.0,
                      help="simulated seconds of lockstep flight (default 20)")
    p_bs.add_argument("--rt-seconds", type=number(0.0, 1e5, lo_open=True), default=10.0,
                      help="simulated (= wall) seconds at --speed 1 (default 10)")
    p_bs.add_argument("--profile", action="store_true",
                      help="also run the lockstep flight with both processes' CPU accounted by stage (codec, "
                           "estimator, modes, controller, allocation, physics, syscalls) and report it")
    add_json(p_bs, "the figures")
    p_bs.set_defaults(func=cmd_bench_sitl)


def _add_results(sub) -> None:
    """``tiltsitl results``."""
    p_res = sub.add_parser("results", help="fly every controller on every scenario, write docs/results.md",
                           description="Fly every tilt-arm law on every scenario (and the eight with the "
                                       "thesis noise), the loop-shaping law on the tandem, and write the "
                                       "markdown report beside the seeds' claims (about two minutes).")
    p_res.add_argument("-o", "--output", type=output_file(".md"), metavar="FILE.md",
                       help="write the report here (default: stdout)")
    p_res.set_defaults(func=cmd_results)


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(prog="tiltsitl", description="Tilt-rotor SITL: airframes, flights, analysis. Exit: 0 ok "
                                                 "(a flight stable), 1 failed (a flight degraded or lost, a check "
                                                 "failed), 2 bad input, 70 internal error (a bug: report it), 130 "
                                                 "interrupted, 141 output closed. Verdicts and exit codes: "
                                                 "docs/verdicts.md; conventions: docs/cli.md.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for add in (_add_airframe, _add_demo, _add_fly, _add_run, _add_logs, _add_design, _add_analyze, _add_bench,
                _add_results, register_linkfault, register_campaign, register_controller):
        add(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """The command's exit code, once its output is written out (141, quietly, when the reader
    went away: ``tiltsitl airframe show tiltarm | head``, ``params.errors.run_command``)."""
    return run_command(lambda: _tiltsitl(argv))


def _tiltsitl(argv: Sequence[str] | None) -> int:
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:                # a usage error returns 2, as tiltgcs; --help still exits 0
        if exc.code in (0, None):
            raise
        return 2
    except Exception as exc:                 # noqa: BLE001 - an installed law's entry point (2), or a bug in
        return command_failed("tiltsitl", exc)   # an argument's check (70; its ValueError is a usage error)
    args.stdout = sys.stdout                 # --json: the document goes here, the text to stderr
    if argv is None:                         # a process of its own (not a test calling main)
        handle_stop_signals()
    try:
        resolve_json(args, "tiltsitl")
        with contextlib.redirect_stdout(sys.stderr) if json_mode(args) else contextlib.nullcontext():
            return args.func(args)
    except KeyboardInterrupt as exc:
        terminated = isinstance(exc, Terminated)
        print(f"tiltsitl: {'terminated' if terminated else 'interrupted'}", file=sys.stderr)
        return 143 if terminated else 130
    except Exception as exc:                 # noqa: BLE001 - sorted by kind (params.errors.command_failed):
        return command_failed("tiltsitl", exc)   # the user's (2), a file that became unwritable (1), the
        #                                          output's reader gone (`| head`, 141), a bug (70)
