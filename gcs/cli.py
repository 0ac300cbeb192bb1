"""``tiltgcs``: the ground station command line.

Exit codes: 0 success, 2 bad usage or bad input.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Sequence

from sim.flightlog import FlightLogError, read_flight_log


def _cmd_replay(args: argparse.Namespace) -> int:
    from gcs.replay import flight_to_rrd

    log = read_flight_log(args.log)
    out = Path(args.output) if args.output else Path(args.log).with_suffix(".rrd")
    if out.suffix != ".rrd":
        raise FlightLogError(f"output must be a .rrd file, got {out}")
    flight_to_rrd(log, out)
    print(f"wrote {out}: {len(log['t'])} samples of {log['airframe']} over {log['t'][-1]:.2f} s "
          f"(open it with `rerun {out}`)")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="tiltgcs", description="tiltsitl ground station.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    p = sub.add_parser("replay", help="turn a flight log into a Rerun recording",
                       description="Convert a flight log (.npz, from `tiltsitl demo --log`) into a "
                                   "Rerun recording (.rrd): pose, paths and telemetry series.")
    p.add_argument("log", metavar="LOG.npz", help="flight log file")
    p.add_argument("-o", "--output", metavar="OUT.rrd", help="recording to write (default: LOG.rrd)")
    p.set_defaults(func=_cmd_replay)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except FlightLogError as exc:
        print(f"tiltgcs: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
