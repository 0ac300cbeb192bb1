"""Benchmark: what the one world and the law registry cost per sample.

    python bench/world.py [--runs 5] [--samples 2000]

Per sample, without sockets, medians of ``--runs`` blocks:

- ``physics_shell_us``: the SITL physics process's loop body on the world (``PhysicsServer``:
  the measurement encoded as the HIL datagram, the battery's drain, the commands flown through
  the world's step: 4 RK4 substeps), tilt-arm airborne at 250 Hz;
- ``world_step_us``: the world alone (``World.measure`` + ``World.fly``), as the campaigns and
  ``tiltsitl fly`` step it;
- ``core_step_us`` / ``core_step_budget_us``: the flight core's step on a recorded sample
  (estimator, modes, geometric law, allocation) without and with the SITL's law-budget clock
  (``autopilot.mavlink.shell.LawBudget``): the cost of the exit line's counter;
- ``baseline_matmul_us``: a numpy 6x8 @ 8 product in the same run, for comparisons across machines.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402


def _per_call(fn, n: int) -> float:
    t0 = time.perf_counter()
    for k in range(n):
        fn(k)
    return (time.perf_counter() - t0) / n * 1e6


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--samples", type=int, default=2000)
    args = ap.parse_args()
    from autopilot.core import FlightCore
    from autopilot.mavlink.shell import LawBudget, free_udp_port
    from params import load_airframe
    from sim.app import PhysicsServer
    from sim.config import LinkConfig
    from sim.world import WorldConfig

    srv = PhysicsServer(WorldConfig(airborne=True, start=(0.0, 0.0, -2.5)),
                        LinkConfig(f"udpin:127.0.0.1:{free_udp_port()}"))
    hover = [float(v) for v in srv.world.commands]

    def shell(k):
        srv.sample_bytes()
        srv.world.settle()
        srv.world.fly(hover, True)

    world = WorldConfig(airborne=True, start=(0.0, 0.0, -2.5)).build()

    def step(k):
        world.measure()
        world.fly(hover, True)

    af = load_airframe("tiltarm")
    core = FlightCore(af, "geometric", 250.0, "hover-attitude")
    m = world.measure()
    o = m.imu
    accel, gyro, mag = o[3:6].copy(), o[6:9].copy(), o[9:12].copy()
    pos, vel = world.x[0:3].copy(), world.x[3:6].copy()

    tick = [0]

    def core_step(k):                       # simulation time goes on across the blocks
        tick[0] += 1
        j = tick[0]
        core.step_arrays(j * 4000, accel, gyro, mag, 2.5, pos if j % 5 == 0 else None, vel if j % 5 == 0 else None)

    a68, v8 = np.random.default_rng(0).standard_normal((6, 8)), np.ones(8)
    rows = {"baseline_matmul_us": [], "physics_shell_us": [], "world_step_us": [], "core_step_us": [],
            "core_step_budget_us": []}
    for fn in (shell, step, core_step):
        _per_call(fn, 200)                                   # warm: compiled, cached
    for _ in range(args.runs):
        rows["baseline_matmul_us"].append(_per_call(lambda k: a68 @ v8, args.samples))
        rows["physics_shell_us"].append(_per_call(shell, args.samples))
        rows["world_step_us"].append(_per_call(step, args.samples))
        core.clock = None
        rows["core_step_us"].append(_per_call(core_step, args.samples))
        core.clock = LawBudget(0.25 / 250.0)
        rows["core_step_budget_us"].append(_per_call(core_step, args.samples))
    srv.close()
    print(f"medians of {args.runs} runs of {args.samples} samples (range):")
    for k, v in rows.items():
        print(f"  {k:<22}{statistics.median(v):9.2f}  ({min(v):.2f} - {max(v):.2f})")
    med = {k: statistics.median(v) for k, v in rows.items()}
    print(f"  the law-budget clock: +{med['core_step_budget_us'] - med['core_step_us']:.2f} us per flight-core step")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
