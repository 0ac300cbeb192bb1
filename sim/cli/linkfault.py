"""``tiltsitl linkfault``: a seeded UDP impairment proxy between two endpoints on 127.0.0.1
(``sim.linkproxy``, the model ``autopilot.mavlink.linkfault``)."""

from __future__ import annotations

import argparse
import time

from params.cli import add_json, emit_json, json_mode, number, port, seed
from params.errors import BadInput


def _fault(text: str):
    from autopilot.mavlink.linkfault import parse_fault

    try:
        return parse_fault(text)
    except BadInput as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def fault_text(text: str) -> str:
    """An argparse type: a valid link-fault SPEC, kept as written (it is passed on to children)."""
    _fault(text)
    return text.strip()


def _target(text: str) -> tuple[str, int]:
    host, sep, p = text.rpartition(":")
    if not sep or not host:
        raise argparse.ArgumentTypeError(f"expected HOST:PORT, got {text!r}")
    return host, port(p)


def cmd_linkfault(args: argparse.Namespace) -> int:
    from autopilot.mavlink.linkfault import FaultSpec
    from sim.linkproxy import LinkProxy

    both = args.fault or FaultSpec()
    proxy = LinkProxy(args.listen, args.to, args.up or both, args.down or both, args.seed)
    print(f"linkfault: 127.0.0.1:{proxy.port} <-> {args.to[0]}:{args.to[1]}, seed {args.seed}"
          + ("" if args.duration is None else f", for {args.duration:g} s"), flush=True)
    t_end = None if args.duration is None else time.monotonic() + args.duration
    try:
        while t_end is None or time.monotonic() < t_end:
            proxy.pump(0.05)
    except KeyboardInterrupt:
        pass
    finally:
        counts = proxy.counts()
        proxy.close()
    emit_json(args, counts)
    if not json_mode(args):
        for way, c in counts.items():
            print(f"  {way}: " + ", ".join(f"{k} {v}" for k, v in c.items()))
    return 0


def register(sub) -> None:
    """``tiltsitl linkfault``."""
    p = sub.add_parser("linkfault", help="a seeded UDP impairment proxy (loss, bursts, delay, duplicates, ...)",
                       description="Forward UDP between a client (whatever sends to --listen) and --to, "
                                   "impairing each direction: drop, Gilbert-Elliott bursts, delay and jitter "
                                   "(reordering), explicit reordering, duplicates, bit-flip corruption or "
                                   "CRC-correct payload mutation, scheduled blackouts, a rate limit. SPEC is a "
                                   "preset (lossy10, lossy30, lte, satcom) or key=value pairs, e.g. "
                                   "drop=0.05,dup=0.02,delay=20ms,jitter=100ms,ge=0.01/0.3,blackout=10-22s. "
                                   "Prints the counters of both directions at the end (Ctrl-C or --duration).")
    p.add_argument("--listen", type=port, required=True, metavar="PORT", help="UDP port on 127.0.0.1 to listen on")
    p.add_argument("--to", type=_target, required=True, metavar="HOST:PORT", help="where to forward")
    p.add_argument("--fault", type=_fault, default=None, metavar="SPEC", help="both directions (default: none)")
    p.add_argument("--up", type=_fault, default=None, metavar="SPEC", help="client -> target (overrides --fault)")
    p.add_argument("--down", type=_fault, default=None, metavar="SPEC", help="target -> client (overrides --fault)")
    p.add_argument("--seed", type=seed, default=0, help="seed of the impairments (default 0)")
    p.add_argument("--duration", type=number(0.0, 1e7, lo_open=True), default=None, metavar="S",
                   help="wall seconds to run (default: until Ctrl-C)")
    add_json(p, "the counters")
    p.set_defaults(func=cmd_linkfault)
