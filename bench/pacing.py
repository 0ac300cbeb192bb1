"""Benchmark: what real-time pacing costs the machine, beside the same flight in lockstep.

    python bench/pacing.py [--runs 3] [--seconds 10] [--speeds 1,2,4] [--json FILE]

Each run flies `tiltsitl run --scenario hover` for SECONDS of simulated time in lockstep (the
baseline: the flight's own work, start-up included) and then paced at each speed, and takes
from the operating system the CPU seconds of the whole process tree (launcher, physics, flight
stack) and from the physics' log the step lateness. Prints, per speed, the medians over the
runs of the CPU seconds, the CPU share of one core over the wall time, the ratio of the CPU to
the lockstep baseline of the same run, and the lateness p50 / p99. A SITL paced on the wall
clock mostly waits: its CPU should stay near the lockstep flight's (a ratio near 1), not hold a
core (a share near 1) while it waits.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np


def _timed_run(seconds: float, speed: float | None, log: str) -> dict:
    """One `tiltsitl run`: wall seconds, CPU seconds of the process tree, the lateness (ms)."""
    from autopilot.mavlink.shell import free_udp_port

    cmd = [sys.executable, "-m", "sim.cli", "run", "--scenario", "hover", "--duration", repr(seconds),
           "--hil-port", str(free_udp_port()), "--no-logs", "--log", log]
    cmd += ["--speed", repr(speed)] if speed is not None else ["--lockstep"]
    before = os.times()
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    after = os.times()
    cpu = (after.children_user - before.children_user) + (after.children_system - before.children_system)
    late = np.load(log)["lateness_s"] * 1e3 if speed is not None else np.zeros(1)
    return {"wall_s": wall, "cpu_s": cpu, "cpu_share": cpu / wall,
            "lateness_p50_ms": float(np.median(late)), "lateness_p99_ms": float(np.percentile(late, 99))}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--speeds", default="1,2,4", help="comma-separated real-time factors")
    ap.add_argument("--json", metavar="FILE")
    args = ap.parse_args()
    speeds = [float(s) for s in args.speeds.split(",")]
    rows: dict[str, list[dict]] = {"lockstep": [], **{f"x{s:g}": [] for s in speeds}}
    with tempfile.TemporaryDirectory() as tmp:
        log = os.path.join(tmp, "sim.npz")
        for _ in range(args.runs):
            base = _timed_run(args.seconds, None, log)
            rows["lockstep"].append({**base, "ratio_to_lockstep": 1.0})
            for s in speeds:
                r = _timed_run(args.seconds, s, log)
                rows[f"x{s:g}"].append({**r, "ratio_to_lockstep": r["cpu_s"] / base["cpu_s"]})
    keys = ("wall_s", "cpu_s", "cpu_share", "ratio_to_lockstep", "lateness_p50_ms", "lateness_p99_ms")
    summary = {name: {k: statistics.median(r[k] for r in rs) for k in keys} for name, rs in rows.items()}
    print(f"{args.seconds:g} s of `hover` simulated, median of {args.runs} runs (CPU: the whole process tree)")
    print(f"{'run':>9} {'wall s':>8} {'CPU s':>7} {'CPU/wall':>9} {'CPU/lockstep':>13} {'late p50 ms':>12} "
          f"{'p99 ms':>7}")
    for name, m in summary.items():
        print(f"{name:>9} {m['wall_s']:8.2f} {m['cpu_s']:7.2f} {m['cpu_share']:9.2f} {m['ratio_to_lockstep']:13.2f} "
              f"{m['lateness_p50_ms']:12.3f} {m['lateness_p99_ms']:7.3f}")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump({"summary": summary, "runs": rows}, fh, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
