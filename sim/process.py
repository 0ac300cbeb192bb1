"""``python -m sim``: the physics process's command line. Its flags make one
``sim.world.WorldConfig`` (the world) and one ``sim.config.LinkConfig`` (the HIL link), checked
before any socket is opened (exit 2 with one line otherwise); ``sim.app.PhysicsServer`` runs them.
Readiness is announced to the launcher with token lines (``@tiltsitl ready`` once bound,
``@tiltsitl linked`` once the flight stack is heard); the counters are printed at exit and the
truth log (``--log``) is written atomically on every exit path."""

from __future__ import annotations

import argparse
import gc
import math
import sys
from typing import Sequence

from autopilot.geodesy import ORIGIN
from autopilot.mavlink.linkfault import hil_fault_argument
from autopilot.mavlink.shell import LINKED, READY, StageClock, StopSignal, announce
from params.cli import fault_text, home as home_type, vector3
from params.errors import BadInput, command_failed
from params.runconfig import read_run_config
from sim.app import STAGES, PeerGone, PhysicsServer
from sim.config import LinkConfig, config_sections
from sim.wind import MAX_WIND_M_S
from sim.world import POSITION_SOURCES, WorldConfig


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m sim", description="tiltsitl physics process (HIL over MAVLink/UDP).")
    ap.add_argument("--fault", type=fault_text, action="append", default=[], metavar="FAULT",
                    help='an actuator fault of the truth, "ACTUATOR N FAULT [VALUE] at T" (repeatable; sim.faults)')
    ap.add_argument("--airframe", default="tiltarm", help="truth airframe name or file (default: tiltarm)")
    ap.add_argument("--hil", default="udpin:127.0.0.1:4560", help="HIL endpoint (default: udpin:127.0.0.1:4560)")
    ap.add_argument("--physics-rate", type=float, default=1000.0, help="Hz (default 1000)")
    ap.add_argument("--sensor-rate", type=float, default=250.0, help="IMU / lockstep exchange rate, Hz (default 250)")
    ap.add_argument("--position-rate", type=float, default=50.0, help="position source rate, Hz (default 50)")
    ap.add_argument("--truth-rate", type=float,
                    help="ground-truth HIL_STATE_QUATERNION rate, Hz (default: the position rate; the "
                         "sensor rate for a flight stack that flies on the truth)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the sensor-noise generator (default 0)")
    ap.add_argument("--noise", choices=["default", "off"], default="default",
                    help="sensor noise: Table 4.1 + IMU defaults, or none (default: default)")
    ap.add_argument("--inertia-scale", type=float, default=1.0,
                    help="scale the truth inertia (model-mismatch experiments; default 1)")
    ap.add_argument("--start", type=float, nargs=3, default=(0.0, 0.0, 0.0), metavar=("N", "E", "D"),
                    help="start position, NED m (default 0 0 0: on the ground)")
    ap.add_argument("--start-quaternion", type=float, nargs=4, default=(1.0, 0.0, 0.0, 0.0),
                    metavar=("W", "X", "Y", "Z"), help="start attitude, body FRD -> NED (default level)")
    ap.add_argument("--airborne", action="store_true",
                    help="start in the air at the truth's hover trim (motors spinning, holding the trim)")
    ap.add_argument("--home", type=home_type, default=ORIGIN, metavar="LAT,LON,ALT",
                    help="the GNSS receiver's home: latitude, longitude (deg), altitude (m AMSL) of the local "
                         "origin (default PX4's 47.397742,8.545594,488)")
    ap.add_argument("--gnss-rate", type=float, default=10.0, metavar="HZ",
                    help="GNSS fixes per second, a whole divisor of the sensor rate (default 10)")
    ap.add_argument("--position", choices=POSITION_SOURCES, default="both",
                    help="position sources sent: motion capture (ODOMETRY), GNSS (HIL_GPS) or both (default)")
    ap.add_argument("--battery-capacity", type=float, default=None, metavar="AH",
                    help="the pack's capacity in Ah (default: the airframe file's [battery]; a small one drains fast)")
    ap.add_argument("--wind", type=vector3(MAX_WIND_M_S, "wind"), default=(0.0, 0.0, 0.0), metavar="N,E,D",
                    help="constant wind, m/s NED (the air's velocity; default calm)")
    ap.add_argument("--gusts", type=float, default=0.0, metavar="SIGMA",
                    help="Dryden turbulence intensity, m/s (MIL-F-8785C, sim.wind; default 0)")
    ap.add_argument("--disturbance", help="external disturbance schedule (thesis section 4.3: 'disturbance')")
    mode = ap.add_mutually_exclusive_group()
    mode.add_argument("--lockstep", action="store_true", help="wait for each actuator reply (default)")
    mode.add_argument("--speed", type=float, help="real time times SPEED (0.1-50) instead of lockstep")
    ap.add_argument("--duration", type=float, default=60.0, help="simulated seconds (default 60)")
    ap.add_argument("--link-timeout", type=float, default=30.0, help="s to wait for the flight stack (default 30)")
    ap.add_argument("--log", metavar="FILE.npz", help="write the truth states (sensor rate) to FILE.npz")
    ap.add_argument("--log-every", type=int, default=1, metavar="K", help="with --log: every K-th sample (default 1)")
    ap.add_argument("--resend-ms", type=float, default=200.0, metavar="MS",
                    help="lockstep: wall ms without an answer before the sample is sent again (default 200)")
    ap.add_argument("--hil-fault", type=hil_fault_argument, default=None, metavar="SPEC",
                    help="impair this side of the HIL link in simulated time (autopilot.mavlink.linkfault)")
    ap.add_argument("--fault-seed", type=int, default=0, help="seed of --hil-fault (default 0)")
    ap.add_argument("--spin-us", type=float, default=0.0, metavar="US",
                    help="poll for each answer for up to US microseconds before blocking (the launcher's lockstep "
                         "on two or more CPUs; autopilot.mavlink.shell.Receiver; default 0: block at once)")
    ap.add_argument("--profile", action="store_true",
                    help="account the loop's CPU per sample by stage (sensors, codec, syscalls, physics, battery, "
                         "log); printed at exit and written to --log as profile_us")
    ap.add_argument("--world", action="append", default=[], metavar="KEY=VALUE",
                    help="any field of the world's configuration (sim.world.WorldConfig), after the flags above, "
                         "e.g. gusts=1.5, wind=2,0,0, faults=motor 2 loss 0.3 at 10 (repeatable)")
    ap.add_argument("--config", metavar="FILE.json",
                    help="a run's configuration (`tiltsitl run` writes config.json into its run folder): its world, "
                         "link and physics sections; no other option with it but --hil (which must be its own)")
    return ap


def _serve(srv: PhysicsServer, args: argparse.Namespace, stop: StopSignal) -> int:
    try:
        print(f"sim: {srv.af.name}, HIL on {args.hil}, waiting for the flight stack", flush=True)
        announce(READY, args.hil)
        gc.freeze()        # the start-up objects (tables, compiled code) leave the collector's sweeps
        if not srv.wait_for_peer(args.link_timeout, stop):
            return stop.exit_code
        print(f"sim: linked to {srv.peer[0]}:{srv.peer[1]}", flush=True)
        announce(LINKED, f"{srv.peer[0]}:{srv.peer[1]}")
        srv.run(args.duration, stop)
    except (TimeoutError, PeerGone) as exc:
        print(f"sim: error: {exc}", file=sys.stderr, flush=True)
        return 1
    return stop.exit_code




def only_config(argv: Sequence[str]) -> None:
    """BadInput unless ``argv`` is ``--config FILE`` with at most ``--hil URL`` beside it (the
    launcher adds it: a process list then shows which SITL a process belongs to)."""
    rest = list(argv)
    for opt in ("--config", "--hil"):
        for i, a in enumerate(rest):
            if a == opt and i + 1 < len(rest):
                del rest[i:i + 2]
                break
            if a.startswith(opt + "="):
                del rest[i]
                break
    if rest:
        raise BadInput(f"--config holds the whole configuration: not with {rest[0]} (only --hil, as a label)")


def config_document(args: argparse.Namespace) -> dict:
    """The physics' sections of a run configuration, from its command line (checked)."""
    world, link = configs(args)
    return {"world": world.to_dict(), "link": link.to_dict(),
            "physics": {"duration_s": args.duration, "log": args.log, "log_every": args.log_every,
                        "link_timeout_s": args.link_timeout, "profile": args.profile}}


def configs(args: argparse.Namespace) -> tuple[WorldConfig, LinkConfig]:
    """The world's and the link's configurations of the command line (checked)."""
    world = WorldConfig(airframe=args.airframe, physics_rate_hz=args.physics_rate, sensor_rate_hz=args.sensor_rate,
                        position_rate_hz=args.position_rate, truth_rate_hz=args.truth_rate,
                        gnss_rate_hz=args.gnss_rate, seed=args.seed, noise=args.noise,
                        inertia_scale=args.inertia_scale, start=tuple(args.start),
                        start_quaternion=tuple(args.start_quaternion), airborne=args.airborne,
                        disturbance=args.disturbance, home=tuple(args.home[:3]), position_source=args.position,
                        battery_capacity_ah=args.battery_capacity, wind=tuple(args.wind), gusts=args.gusts,
                        faults=tuple(args.fault)).with_options(args.world)
    link = LinkConfig(hil_url=args.hil, speed=args.speed, resend_ms=args.resend_ms, hil_fault=args.hil_fault,
                      fault_seed=args.fault_seed, spin_us=args.spin_us)
    return world.check(), link.check()


def main(argv: Sequence[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    try:
        args = build_parser().parse_args(argv)
    except Exception as exc:                    # noqa: BLE001 - a bug in an argument's check (a usage error exits)
        return command_failed("sim", exc)
    stop = StopSignal()
    try:
        if args.config is not None:
            only_config(argv)
            world, link, phys = config_sections(read_run_config(args.config), args.config)
            if "--hil" in argv and args.hil != link.hil_url:
                raise BadInput(f"--hil {args.hil} is not the configuration's {link.hil_url}")
            args.duration, args.log, args.log_every = phys["duration_s"], phys["log"], phys["log_every"]
            args.link_timeout, args.profile, args.hil = phys["link_timeout_s"], phys["profile"], link.hil_url
        else:
            world, link = configs(args)
        if not (math.isfinite(args.duration) and args.duration > 0):
            raise BadInput(f"--duration must be positive, got {args.duration!r}")
        if args.log_every < 1:
            raise BadInput(f"--log-every must be >= 1, got {args.log_every}")
        srv = PhysicsServer(world, link)
        srv.log_every = args.log_every
        srv.logging = args.log is not None
        if args.profile:
            srv.clock = StageClock(STAGES)
    except (BadInput, OSError) as exc:         # the user's (AirframeError, TrimError, ...), a file, a port
        print(f"sim: error: {exc}", file=sys.stderr)
        return 2
    except Exception as exc:                    # noqa: BLE001 - a bug: reported, its traceback saved (exit 70)
        return command_failed("sim", exc)
    try:
        code = _serve(srv, args, stop)
    except Exception as exc:                    # noqa: BLE001 - a bug: reported (exit 70), the log still written
        code = command_failed("sim", exc)
    finally:
        stop.ignore_further()
        srv.close()
        if args.log:
            srv.save_log(args.log)
    print(f"sim: {srv.samples} samples, {srv.resends} resends, {srv.dropped} datagrams dropped"
          + (f", {srv.stale} stale answers" if srv.stale else "")
          + (f", {srv.receiver.spin_summary()}" if srv.receiver.spin_s else "")
          + ("" if srv.hil_fault is None else ", HIL fault " + ", ".join(
              f"{k} {v}" for k, v in srv.hil_fault.counts.items() if v)), flush=True)
    for line in srv.world.faults.describe():
        print(f"sim: actuator fault at {line.removeprefix('t = ')}", flush=True)
    if srv.clock is not None:
        print("sim: CPU per sample, us: " + ", ".join(f"{k} {v:.1f}" for k, v in srv.clock.split_us().items()),
              flush=True)
    return code


if __name__ == "__main__":
    sys.exit(main())
