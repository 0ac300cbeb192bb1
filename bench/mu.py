"""Benchmark of the mu toolkit.

1. ``tiltsitl analyze skewed --models paper`` end to end (the acceptance budget: <= 60 s on this
   2-core machine): five runs with its default two worker processes (median and range), and one
   run with ``--jobs 1`` (the serial baseline, measured in the same run).
2. One D-G upper bound (the paper's 19 x 19 M11 at 4.4 rad/s, method of centers) with one BLAS
   thread (as each worker runs) and with the library's default threads.

    python bench/mu.py [--runs 5]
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


def skewed_once(jobs: int) -> tuple[float, float]:
    """(wall s, CPU use: the command's user + sys CPU seconds, its children's included, over
    its wall seconds) of one ``analyze skewed --models paper --jobs N``."""
    before = os.times()
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "sim.cli", "analyze", "skewed", "--models", "paper", "--jobs", str(jobs)],
                   cwd=ROOT, check=True, stdout=subprocess.DEVNULL, env=dict(os.environ, PYTHONPATH=ROOT))
    wall = time.perf_counter() - t0
    after = os.times()
    cpu = (after.children_user - before.children_user) + (after.children_system - before.children_system)
    return wall, cpu / wall


def gevp_times(reps: int = 5) -> tuple[float, float]:
    sys.path.insert(0, ROOT)
    from threadpoolctl import threadpool_limits

    from autopilot.analysis.mu import MuProblem, real_blocks
    from autopilot.analysis.uncertain import UncertainTandem
    from params import load_airframe

    loop = UncertainTandem.from_airframe(load_airframe("tandem")).loop()
    m = loop.m11(4.4)
    pr = MuProblem(real_blocks(loop.sizes), tol=1e-3)

    def once():
        t0 = time.perf_counter()
        pr.upper(m)
        return time.perf_counter() - t0
    once()
    with threadpool_limits(1):
        one = statistics.median(once() for _ in range(reps))
    many = statistics.median(once() for _ in range(reps))
    return one, many


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=5, help="skewed runs with two workers (default 5)")
    args = ap.parse_args()
    one, many = gevp_times()
    print(f"one D-G upper bound (19 x 19, method of centers, tol 1e-3): median {one:.3f} s with 1 BLAS thread, "
          f"{many:.3f} s with the default threads")
    runs = [skewed_once(2) for _ in range(args.runs)]
    serial, serial_cpu = skewed_once(1)
    times = [w for w, _ in runs]
    med = statistics.median(times)
    cpu = statistics.median(c for _, c in runs)
    print(f"tiltsitl analyze skewed --models paper: median {med:.1f} s over {args.runs} runs "
          f"(range {min(times):.1f}-{max(times):.1f} s) with 2 workers, CPU use {cpu * 100:.0f} % "
          f"(user+sys over wall); budget 60 s: {med / 60.0:.2f} of it")
    print(f"  baseline --jobs 1 (serial), same run: {serial:.1f} s, CPU use {serial_cpu * 100:.0f} %; "
          f"speed-up {serial / med:.2f}x (target >= 1.8x)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
