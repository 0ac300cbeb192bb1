"""Benchmark: the SITL over MAVLink/UDP, ``tiltsitl bench sitl`` run several times, medians.

    python bench/sitl.py [--runs 5] [--seconds 20] [--rt-seconds 10] [--json FILE]

Each run measures, in the same run: the bare two-process pymavlink ping-pong ceiling (one CPU,
and two), the same ping-pong on the SITL's own link layer (struct codec, placed as the launcher
places the SITL), the lockstep throughput of the tilt-arm SITL with the geometric law and the
estimator on the `eight` (250 Hz control, 1 kHz physics), and the step lateness at --speed 1 on
`hover`. Prints the median of each figure over the runs and its range. Targets:
lockstep >= 0.6 of the one-CPU pymavlink ceiling (``ratio_to_ceiling``); real-time p99
lateness <= 2 ms.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sim.cli.sitl_bench import bench_sitl  # noqa: E402

KEYS = ("steps_per_s", "real_time_factor", "ceiling_steps_per_s", "ceiling_unpinned_steps_per_s",
        "ratio_to_ceiling", "ceiling_struct_steps_per_s", "ratio_to_struct_ceiling", "lateness_p50_ms",
        "lateness_p99_ms")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--rt-seconds", type=float, default=10.0)
    ap.add_argument("--json", metavar="FILE")
    args = ap.parse_args()
    runs = []
    for i in range(args.runs):
        r = bench_sitl(args.seconds, args.rt_seconds)
        runs.append(r)
        print(f"run {i + 1}: " + ", ".join(f"{k} {r[k]:.3f}" for k in KEYS), flush=True)
    med = {k: statistics.median(r[k] for r in runs) for k in KEYS}
    print(f"medians over {args.runs} runs (range):")
    for k in KEYS:
        vals = [r[k] for r in runs]
        print(f"  {k:30s} {med[k]:12.3f}  ({min(vals):.3f} - {max(vals):.3f})")
    if args.json:
        Path(args.json).write_text(json.dumps({"runs": runs, "median": med}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
