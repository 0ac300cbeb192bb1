"""Benchmark: physics step (RK4, 1 kHz) and allocation call, beside a numpy baseline.

    python bench/physics.py [--calls N] [--json FILE]

Prints the median microseconds per call over blocks of calls (median of block means, so one
lucky or unlucky block does not move it), for:
  - baseline: a numpy 6x8 @ 8 matmul (the unit every figure is also given in),
  - physics: one ``rk4_step`` call (one 1 kHz step, Python dispatch included),
  - physics (batched): one step inside ``integrate`` (the harness' ZOH loop),
  - allocation: one ``Allocator.allocate`` call,
for both shipped airframes. Targets: physics step <= 40 us, allocation <= 15 us.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from autopilot.allocation import Allocator, hover_wrench_at_attitude  # noqa: E402
from autopilot.rotation import euler_to_rot  # noqa: E402
from params import load_airframe  # noqa: E402
from sim.dynamics import integrate, rk4_step  # noqa: E402
from sim.model import initial_state, pack_input, pack_params  # noqa: E402

BLOCK = 100


def median_us(fn, calls: int) -> float:
    """Median over blocks of BLOCK calls of the mean microseconds per call."""
    for _ in range(BLOCK):   # warm-up (JIT, caches)
        fn()
    blocks = []
    for _ in range(max(1, calls // BLOCK)):
        t0 = time.perf_counter_ns()
        for _ in range(BLOCK):
            fn()
        blocks.append((time.perf_counter_ns() - t0) / BLOCK / 1e3)
    return statistics.median(blocks)


def bench(calls: int) -> dict:
    rng = np.random.default_rng(1)
    a68 = rng.standard_normal((6, 8))
    v8 = rng.standard_normal(8)
    results = {"calls_per_figure": calls, "baseline_matmul_6x8_us": median_us(lambda: a68 @ v8, calls)}
    for name in ("tiltarm", "tandem"):
        af = load_airframe(name)
        al = Allocator(af)
        p = pack_params(af)
        x = initial_state(p, position=(0, 0, -2.0), rotor_speed=al.trim.rotor_speed_rad_s)
        u = pack_input(p, al.trim.throttle_pct, al.trim.tilt_rad)
        step = median_us(lambda: rk4_step(x, u, 1e-3, p), calls)
        batch_n = 1000
        batched = median_us(lambda: integrate(x, u, 1e-3, batch_n, p), max(BLOCK, calls // batch_n)) / batch_n
        w = hover_wrench_at_attitude(af, euler_to_rot(0.1, 0.2, 0.0)) + np.array([0.1, 0.0, 0.0, 0.01, -0.02, 0.005])
        alloc = median_us(lambda: al.allocate(w), calls)
        base = results["baseline_matmul_6x8_us"]
        results[name] = {
            "physics_step_us": step, "physics_step_batched_us": batched, "allocation_us": alloc,
            "physics_step_per_matmul": step / base, "allocation_per_matmul": alloc / base,
        }
    return results


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--calls", type=int, default=20_000, help="calls per figure (default 20000)")
    ap.add_argument("--json", metavar="FILE", help="also write the figures as JSON")
    args = ap.parse_args(argv)
    if args.calls < 10_000:
        ap.error("--calls must be at least 10000")
    r = bench(args.calls)
    base = r["baseline_matmul_6x8_us"]
    print(f"median us per call over {args.calls} calls (blocks of {BLOCK}); baseline numpy 6x8 @ 8: {base:.3f} us")
    print(f"{'airframe':<9} {'physics step':>13} {'(x matmul)':>10} {'batched step':>13} {'allocation':>11} "
          f"{'(x matmul)':>10}")
    for name in ("tiltarm", "tandem"):
        f = r[name]
        print(f"{name:<9} {f['physics_step_us']:>10.3f} us {f['physics_step_per_matmul']:>9.1f}x "
              f"{f['physics_step_batched_us']:>10.3f} us {f['allocation_us']:>8.3f} us "
              f"{f['allocation_per_matmul']:>9.1f}x")
    ok = all(r[n]["physics_step_us"] <= 40.0 and r[n]["allocation_us"] <= 15.0 for n in ("tiltarm", "tandem"))
    print("targets (physics step <= 40 us, allocation <= 15 us):", "met" if ok else "NOT met")
    if args.json:
        Path(args.json).write_text(json.dumps(r, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
