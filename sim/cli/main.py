"""The ``tiltsitl`` parser and dispatch: one builder per command, the commands in the sibling
modules, the library errors mapped to exit code 2."""

from __future__ import annotations

import argparse
import os
import sys
from typing import Sequence

from autopilot.allocation import AllocationError
from params import AirframeError
from sim.cli.analyze import register as register_analysis
from sim.cli.airframe import cmd_airframe_list, cmd_airframe_show
from sim.cli.campaign import register as register_campaign
from sim.cli.demo import cmd_demo
from sim.cli.design import cmd_analyze_linearize, cmd_analyze_margins, cmd_design
from sim.cli.fly import cmd_fly, cmd_results
from sim.cli.run import cmd_bench_sitl, cmd_run


def _add_airframe(sub) -> None:
    """``tiltsitl airframe show | list``."""
    p_af = sub.add_parser("airframe", help="inspect airframes", description="Inspect airframe files.")
    af_sub = p_af.add_subparsers(dest="airframe_command", metavar="ACTION", required=True)
    p_show = af_sub.add_parser("show", help="mass, inertia, hover trim, effectiveness, allocation",
                               description="Print an airframe's mass, inertia, hover trim, effectiveness "
                                           "matrix, its pseudo-inverse, rank and condition number.")
    p_show.add_argument("name", metavar="NAME", help="a shipped airframe name or a path to a .toml file")
    p_show.add_argument("--json", action="store_true", help="machine-readable output")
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
    p_demo.set_defaults(func=cmd_demo)


def _add_fly(sub) -> None:
    """``tiltsitl fly``."""
    from autopilot.control import CONTROLLERS
    from sim.inprocess.scenarios import SCENARIOS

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
    p_fly.set_defaults(func=cmd_fly)


def _add_run(sub) -> None:
    """``tiltsitl run``."""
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
    p_run.set_defaults(func=cmd_run)


def _add_design(sub) -> None:
    """``tiltsitl design``."""
    p_des = sub.add_parser("design", help="print the loop-shaping design of an airframe",
                           description="Design the paper's per-channel PI + lead compensators for the "
                                       "airframe (as the loopshaping controller does at start-up) and print "
                                       "p_lead, crossover and phase margin per channel.")
    p_des.add_argument("law", choices=["loopshaping"], help="the law to design (loopshaping)")
    p_des.add_argument("--airframe", default="tandem", help="airframe name or file (default: tandem)")
    p_des.add_argument("--json", action="store_true", help="machine-readable output")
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
    p_al.add_argument("--airframe", default="tandem", help="airframe name or file (default: tandem)")
    p_al.add_argument("--json", metavar="FILE", help="also write the matrices and differences to FILE")
    p_al.set_defaults(func=cmd_analyze_linearize)
    p_am = an_sub.add_parser("margins", help="per-channel crossover, phase and gain margins",
                             description="Crossover, phase margin, gain margin (upper; infinite for a PI + lead "
                                         "on a double integrator) and gain-reduction margin of each channel of "
                                         "the §4.5 loop-shaping design, and closed-loop stability.")
    p_am.add_argument("--airframe", default="tandem", help="airframe name or file (default: tandem)")
    p_am.add_argument("--json", metavar="FILE",
                      help="also write {\"channels\": [...]} to FILE (gain_margin_db null = infinite)")
    p_am.add_argument("--controller", default=None,
                      help="loopshaping (default; the paper's design) or a static law of a fully actuated airframe "
                           "linearized at hover (e.g. geometric for the tilt-arm)")
    p_am.add_argument("--no-lag", action="store_true", help="with --controller: ideal actuators (no motor lag)")
    p_am.set_defaults(func=cmd_analyze_margins)
    register_analysis(an_sub)


def _add_bench(sub) -> None:
    """``tiltsitl bench sitl``."""
    p_bench = sub.add_parser("bench", help="benchmarks", description="Benchmarks of the SITL.")
    b_sub = p_bench.add_subparsers(dest="what", required=True)
    p_bs = b_sub.add_parser("sitl", help="lockstep throughput vs the bare ping-pong ceiling; real-time lateness",
                            description="Lockstep throughput of the tilt-arm SITL with the geometric law over "
                                        "MAVLink/UDP beside a bare two-process pymavlink ping-pong measured in "
                                        "the same run, and the step lateness in real time at --speed 1.")
    p_bs.add_argument("--seconds", type=float, default=20.0, help="simulated seconds of lockstep flight (default 20)")
    p_bs.add_argument("--rt-seconds", type=float, default=10.0,
                      help="simulated (= wall) seconds at --speed 1 (default 10)")
    p_bs.add_argument("--json", action="store_true", help="machine-readable output")
    p_bs.set_defaults(func=cmd_bench_sitl)


def _add_results(sub) -> None:
    """``tiltsitl results``."""
    p_res = sub.add_parser("results", help="fly every controller on every scenario, write docs/results.md",
                           description="Fly every tilt-arm law on every scenario (and the eight with the "
                                       "thesis noise), the loop-shaping law on the tandem, and write the "
                                       "markdown report beside the seeds' claims (about two minutes).")
    p_res.add_argument("-o", "--output", metavar="FILE.md", help="write the report here (default: stdout)")
    p_res.set_defaults(func=cmd_results)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="tiltsitl", description="Tilt-rotor SITL: airframes, flights, analysis.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for add in (_add_airframe, _add_demo, _add_fly, _add_run, _add_design, _add_analyze, _add_bench, _add_results,
                register_campaign):
        add(sub)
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
