"""Benchmark: the in-process flight core's speed (issue 16), per core, no sockets.

    python bench/flightcore.py [--runs 5] [--law geometric] [--profile]

One flight of the `eight` (45 s) as a campaign flies it with ``feedback = "estimator"``
(``sim.campaign.flight.Lockstep``): the 1 kHz physics, the IMU at 250 Hz and the position source
at 50 Hz with the default sensor noise (``sim.sensors.NoiseSpec``), the estimator, the flight
modes, the law and the allocation at 250 Hz, the metrics. Timed with ``time.process_time`` (CPU
of this process: one core), best and median of ``--runs``; the real-time factor is simulated
seconds over CPU seconds. Beside it, in the same run, the baseline of ``bench/physics.py``: one
6x8 @ 8 numpy matmul, so that the figure can be compared across machines of different speed.

``--profile``: one more flight with the core's stages accounted
(``autopilot.mavlink.shell.StageClock``: estimator, modes, controller, allocation, and the rest of
the loop: physics, sensors, recording), in microseconds per 4 ms sample.

Target (issue 16): >= 100x real time per core.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
import timeit
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from autopilot.mavlink.shell import StageClock  # noqa: E402
from params import load_airframe  # noqa: E402
from sim.campaign.flight import FlightPlan, Lockstep, default_parameters, flight_metrics  # noqa: E402

STAGES = ("estimator", "modes", "controller", "allocation", "other")


def plan(law: str) -> FlightPlan:
    return FlightPlan("bench", "tiltarm", "eight", law, "estimator", 250.0, 45.0, (0.5, 30.0, 0.5),
                      default_parameters(), {}, 0)


def one_flight(law: str, profile: bool = False) -> tuple[float, dict, dict]:
    """(CPU seconds, the flight's metrics, the stage split or {})."""
    p = plan(law)
    belief = load_airframe(p.airframe)
    lock = Lockstep(p, belief)
    clock = None
    if profile:
        clock = StageClock(STAGES)
        lock.core.clock = clock
    t0 = time.process_time()
    log = lock.run()
    cpu = time.process_time() - t0
    split = {}
    if clock is not None:
        clock.mark("other")
        clock.steps = len(log.t)
        split = clock.split_us()
    return cpu, flight_metrics(log, cpu), split


def matmul_us() -> float:
    a, b = np.random.default_rng(0).normal(size=(6, 8)), np.random.default_rng(1).normal(size=8)
    return min(timeit.repeat(lambda: a @ b, number=20000, repeat=5)) / 20000 * 1e6


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--law", default="geometric")
    ap.add_argument("--profile", action="store_true")
    ap.add_argument("--json", metavar="FILE")
    args = ap.parse_args()
    one_flight(args.law)                                   # warm-up: compiled kernels, tables
    cpus, metrics = [], None
    for i in range(args.runs):
        cpu, metrics, _ = one_flight(args.law)
        cpus.append(cpu)
        print(f"run {i + 1}: {cpu:.3f} s CPU = {45.0 / cpu:.1f}x real time "
              f"(pos err max {metrics['pos_err_max_m'] * 100:.1f} cm)", flush=True)
    base = matmul_us()
    med = statistics.median(cpus)
    out = {"law": args.law, "cpu_s_median": med, "cpu_s_best": min(cpus), "real_time_factor_median": 45.0 / med,
           "real_time_factor_best": 45.0 / min(cpus), "us_per_sample_median": med / 11250 * 1e6,
           "baseline_matmul_us": base, "pos_err_max_m": metrics["pos_err_max_m"],
           "att_err_max_deg": metrics["att_err_max_deg"]}
    if args.profile:
        out["profile_us"] = one_flight(args.law, profile=True)[2]
    print(f"{args.law} on the `eight` with the estimator and sensor noise, in process: "
          f"median {med:.3f} s CPU per 45 s flight = {45.0 / med:.1f}x real time per core "
          f"(best {45.0 / min(cpus):.1f}x; {out['us_per_sample_median']:.1f} us per 4 ms sample; "
          f"baseline matmul {base:.2f} us)")
    if args.profile:
        print("CPU per sample by stage, us: " + ", ".join(f"{k} {v:.1f}" for k, v in out["profile_us"].items()))
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
