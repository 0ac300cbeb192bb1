"""Benchmark of ``tiltsitl analyze envelope`` (issue 30's budget: the 13 speeds within 5 minutes
on this 2-core machine).

1. The whole sweep, 13 speeds x both actuator settings, with the flight stack's allocation as the
   mixing (every one of the 26 points a full mu problem) and with the paper's T_u (its modelled
   rows are unstable at delta = 0: 13 problems), two worker processes: wall seconds and CPU use.
2. The baseline, measured in the same run: the allocation sweep at three speeds (0, 6, 12 m/s)
   with ``--jobs 1``, per point, against the two-worker figure per point.

    python bench/envelope.py [--runs 1]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
DRAG = "0.02,0.02,0.02"


def envelope_once(mixing: str, speeds: str, jobs: int) -> tuple[float, float]:
    """(wall s, CPU use: user + sys CPU seconds of the command and its workers over its wall) of one
    ``analyze envelope --airframe tandem --drag 0.02,0.02,0.02``."""
    before = os.times()
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "sim.cli", "analyze", "envelope", "--airframe", "tandem", "--drag", DRAG,
                    "--mixing", mixing, "--speeds", speeds, "--jobs", str(jobs)],
                   cwd=ROOT, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                   env=dict(os.environ, PYTHONPATH=ROOT))
    wall = time.perf_counter() - t0
    after = os.times()
    cpu = (after.children_user - before.children_user) + (after.children_system - before.children_system)
    return wall, cpu / wall


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=1, help="runs of each whole sweep (default 1)")
    args = ap.parse_args(argv)
    figures = {}
    for mixing, points in (("allocation", 26), ("paper", 13)):
        runs = [envelope_once(mixing, "0:12:1", 2) for _ in range(args.runs)]
        walls = [w for w, _ in runs]
        figures[mixing] = statistics.median(walls) / points
        cpu = statistics.median(c for _, c in runs)
        print(f"analyze envelope --mixing {mixing}, 13 speeds, 2 workers: median {statistics.median(walls):.1f} s "
              f"({min(walls):.1f}-{max(walls):.1f} s over {args.runs}), CPU use {cpu:.2f}"
              f"; budget 300 s: {statistics.median(walls) / 300.0:.2f} of it; {figures[mixing]:.2f} s per mu problem")
    wall, cpu = envelope_once("allocation", "0:12:6", 1)
    serial = wall / 6
    print(f"baseline, --mixing allocation at 0, 6, 12 m/s with --jobs 1: {wall:.1f} s, {serial:.2f} s per mu problem "
          f"(CPU use {cpu:.2f}); two workers {serial / figures['allocation']:.2f}x faster per problem")
    return 0


if __name__ == "__main__":
    sys.exit(main())
