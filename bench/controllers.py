"""Benchmark: median microseconds per controller call, and wall time of a whole 120 s flight.

    python bench/controllers.py [--calls N] [--json FILE]

Each law is called on the states and set-points of a recorded `eight` flight (so the calls see
realistic, varying inputs), in blocks of 100 calls; the figure is the median of the block means.
A numpy 6x8 @ 8 matmul is timed in the same run as the baseline. The whole-flight figure is the
median wall time of three in-process runs of the 120 s `disturbance` scenario with the geometric
law (1 kHz physics, 100 Hz control, allocation, trajectory and metrics included).
Targets: geometric and fl <= 30 us per call, fl-dynext and geometric-cone <= 80 us,
a 120 s fly <= 10 s wall.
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

from autopilot.allocation import Allocator  # noqa: E402
from autopilot.control import make_controller, registered  # noqa: E402
from params import load_airframe  # noqa: E402
from sim.inprocess.fly import fly_scenario  # noqa: E402
from sim.inprocess.harness import vehicle_state  # noqa: E402

BLOCK = 100


def bench(calls: int) -> dict:
    rng = np.random.default_rng(1)
    a68, v8 = rng.standard_normal((6, 8)), rng.standard_normal(8)
    _, log = fly_scenario("eight", "tiltarm", "geometric")
    scenario_ref = __import__("sim.inprocess.scenarios", fromlist=["build_scenario"]).build_scenario("eight").reference
    idx = log.control_indices()
    states = [vehicle_state(t, log.x[k]) for t, k in zip(log.t_ctrl, idx)]
    sps = [scenario_ref(t) for t in log.t_ctrl]
    n = len(states)

    def per_call(fn_factory) -> float:
        blocks = []
        fn = fn_factory()
        k = 0
        for _ in range(max(1, calls // BLOCK)):
            t0 = time.perf_counter_ns()
            for _ in range(BLOCK):
                fn(k % n)
                k += 1
            blocks.append((time.perf_counter_ns() - t0) / BLOCK / 1e3)
        return statistics.median(blocks)

    out = {"calls_per_figure": calls}
    out["baseline_matmul_6x8_us"] = per_call(lambda: (lambda k: a68 @ v8))
    af = load_airframe("tiltarm")
    al = Allocator(af)
    for name in registered():
        if name == "loopshaping":
            continue

        def factory(name=name):
            ctrl = make_controller(name, af, al)
            return lambda k: ctrl.update(states[k], sps[k])
        out[name] = per_call(factory)
    tandem = load_airframe("tandem")
    tal = Allocator(tandem)

    def ls_factory():
        ctrl = make_controller("loopshaping", tandem, tal)
        clock = iter(range(10 ** 9))
        # loopshaping is discretised for 100 Hz: feed it samples 10 ms apart
        return lambda k: ctrl.update(vehicle_state(0.01 * next(clock), log.x[idx[k % n]]), sps[k % n])
    out["loopshaping"] = per_call(ls_factory)
    walls = []
    for _ in range(3):
        t0 = time.perf_counter()
        fly_scenario("disturbance", "tiltarm", "geometric")
        walls.append(time.perf_counter() - t0)
    out["fly_120s_wall_s"] = statistics.median(walls)
    out["fly_120s_realtime_factor"] = 120.0 / out["fly_120s_wall_s"]
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--calls", type=int, default=20_000, help="calls per figure (default 20000)")
    ap.add_argument("--json", metavar="FILE", help="also write the figures as JSON")
    args = ap.parse_args(argv)
    if args.calls < 1000:
        ap.error("--calls must be at least 1000")
    r = bench(args.calls)
    base = r["baseline_matmul_6x8_us"]
    print(f"median us per call over {args.calls} calls; baseline numpy 6x8 @ 8: {base:.3f} us")
    targets = {"geometric": 30, "fl": 30, "geometric-int": 30, "fl-dynext": 80, "geometric-cone": 80}
    ok = True
    for name in list(registered()):
        tgt = targets.get(name)
        flag = "" if tgt is None else (" (target <= %d us: %s)" % (tgt, "met" if r[name] <= tgt else "NOT met"))
        ok &= tgt is None or r[name] <= tgt
        print(f"  {name:<15} {r[name]:8.2f} us  {r[name] / base:6.1f}x matmul{flag}")
    print(f"  120 s fly (disturbance, geometric): {r['fly_120s_wall_s']:.2f} s wall, "
          f"{r['fly_120s_realtime_factor']:.0f}x real time (target <= 10 s)")
    ok &= r["fly_120s_wall_s"] <= 10.0
    print("targets:", "met" if ok else "NOT met")
    if args.json:
        Path(args.json).write_text(json.dumps(r, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
