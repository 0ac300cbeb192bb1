"""Benchmark: the in-process flight core's speed, per core, no sockets.

    python bench/flightcore.py [--runs 5] [--law geometric] [--rate 100 --rate 250] [--profile]

One flight of the `eight` (45 s) as a campaign flies it with ``feedback = "estimator"``
(``sim.campaign.flight.Lockstep``): the 1 kHz physics, the IMU at the sample rate and the
position source at 50 Hz with the default sensor noise (``sim.sensors.NoiseSpec``), the
estimator, the flight modes, the law and the allocation at the sample rate, the metrics; at
100 Hz (the campaigns' rate, ``params/campaigns/*.toml``) and at 250 Hz (the SITL's). Timed
with ``time.process_time`` (CPU of this process: one core), best and median of ``--runs``; the
real-time factor is simulated seconds over CPU seconds. Beside it, in the same run, the baseline
of ``bench/physics.py``: one 6x8 @ 8 numpy matmul, so that the figure can be compared across
machines of different speed.

``--profile``: one more flight with the core's stages accounted
(``autopilot.mavlink.shell.StageClock``: the sensors' sample, the estimator, the modes, the
controller, the allocation, the physics' 1 kHz steps over the sample, and the rest of the loop:
the recording, the command queue), in microseconds per sample.

``--against DIR``: the same flights of another checkout (a tree before a change, ``git worktree
add DIR REV``), in two worker processes flown in turn, A B A B ..., and the ratio of their CPU
per flight taken pair by pair (this machine's speed drifts within minutes: a pairwise ratio
stays meaningful where two separate runs do not), and the position errors of both, which say
whether the flights are the same.

Target: <= 25 us per sample at 100 Hz and at 250 Hz, about 26 baseline matmuls (issue 31).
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
from autopilot.references import Bounds  # noqa: E402
from params import load_airframe  # noqa: E402
from sim.campaign.flight import FlightPlan, Lockstep, default_parameters, flight_metrics  # noqa: E402

STAGES = ("sensors", "estimator", "modes", "controller", "allocation", "physics", "other")


def plan(law: str, rate_hz: float) -> FlightPlan:
    return FlightPlan("bench", "tiltarm", "eight", law, "estimator", rate_hz, 45.0, (0.5, 30.0, 0.5),
                      default_parameters(), {}, 0)


def one_flight(law: str, rate_hz: float, profile: bool = False) -> tuple[float, dict, dict]:
    """(CPU seconds, the flight's metrics, the stage split or {})."""
    p = plan(law, rate_hz)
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
        clock.steps = int(round(p.duration_s * p.rate_hz))
        split = clock.split_us()
    return cpu, flight_metrics(log, Bounds(*p.stable), cpu), split


def matmul_us() -> float:
    a, b = np.random.default_rng(0).normal(size=(6, 8)), np.random.default_rng(1).normal(size=8)
    return min(timeit.repeat(lambda: a @ b, number=20000, repeat=5)) / 20000 * 1e6


def timed_flights(law: str, rate_hz: float, runs: int, label: str) -> tuple[list[float], dict]:
    """(CPU seconds of each of ``runs`` flights, the last one's metrics) after a warm-up flight
    (compiled kernels, tables), each run printed after ``label``."""
    one_flight(law, rate_hz)
    cpus, metrics = [], None
    for i in range(runs):
        cpu, metrics, _ = one_flight(law, rate_hz)
        cpus.append(cpu)
        print(f"{label} run {i + 1}: {cpu:.3f} s CPU = {45.0 / cpu:.1f}x real time "
              f"(pos err max {metrics['pos_err_max_m'] * 100:.1f} cm)", flush=True)
    return cpus, metrics


def measure(law: str, rate_hz: float, runs: int, profile: bool) -> dict:
    cpus, metrics = timed_flights(law, rate_hz, runs, f"{rate_hz:g} Hz")
    med = statistics.median(cpus)
    out = {"law": law, "rate_hz": rate_hz, "cpu_s_median": med, "cpu_s_best": min(cpus),
           "real_time_factor_median": 45.0 / med, "real_time_factor_best": 45.0 / min(cpus),
           "us_per_sample_median": med / (45.0 * rate_hz) * 1e6, "pos_err_max_m": metrics["pos_err_max_m"],
           "att_err_max_deg": metrics["att_err_max_deg"]}
    if profile:
        out["profile_us"] = one_flight(law, rate_hz, profile=True)[2]
    return out


#: a worker flying one flight of a checkout per line read (``--against``): argv root, rate, law
_WORKER = """
import sys
root, rate, law = sys.argv[1], float(sys.argv[2]), sys.argv[3]
sys.path[:0] = [root + '/bench', root]
import flightcore
flightcore.one_flight(law, rate)
for _ in sys.stdin:
    cpu, m, _ = flightcore.one_flight(law, rate)
    print(cpu, m['pos_err_max_m'], flush=True)
"""


def against(other: str, law: str, rate_hz: float, pairs: int) -> dict:
    """The pairwise CPU ratio of this tree's flight to ``other``'s, flown in turn."""
    import subprocess

    here = str(Path(__file__).resolve().parents[1])
    procs = {k: subprocess.Popen([sys.executable, "-c", _WORKER, root, str(rate_hz), law], stdin=subprocess.PIPE,
                                 stdout=subprocess.PIPE, text=True) for k, root in (("this", here), ("other", other))}
    cpu = {"this": [], "other": []}
    err = {}
    try:
        for _ in range(pairs):
            for k, proc in procs.items():
                proc.stdin.write("go\n")
                proc.stdin.flush()
                c, e = proc.stdout.readline().split()
                cpu[k].append(float(c))
                err[k] = float(e)
    finally:
        for proc in procs.values():
            proc.stdin.close()
            proc.wait()
    ratios = [a / b for a, b in zip(cpu["this"], cpu["other"])]
    n = 45.0 * rate_hz
    return {"rate_hz": rate_hz, "pairs": pairs, "this_us_median": statistics.median(cpu["this"]) / n * 1e6,
            "other_us_median": statistics.median(cpu["other"]) / n * 1e6, "ratio_median": statistics.median(ratios),
            "ratio_min": min(ratios), "ratio_max": max(ratios), "pos_err_max_m": err}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--law", default="geometric")
    ap.add_argument("--rate", type=float, action="append", help="sample and control rate, Hz (default 100 and 250)")
    ap.add_argument("--profile", action="store_true")
    ap.add_argument("--json", metavar="FILE")
    ap.add_argument("--against", metavar="DIR", help="another checkout: the pairwise CPU ratio to its flights")
    ap.add_argument("--pairs", type=int, default=10, help="flights of each tree with --against (default 10)")
    args = ap.parse_args()
    if args.against:
        rows = [against(args.against, args.law, r, args.pairs) for r in (args.rate or [100.0, 250.0])]
        for r in rows:
            print(f"{r['rate_hz']:g} Hz: this tree {r['this_us_median']:.1f} us per sample, {args.against} "
                  f"{r['other_us_median']:.1f} us (medians of {r['pairs']}); this / that, pair by pair: median "
                  f"{r['ratio_median']:.3f} (range {r['ratio_min']:.3f}-{r['ratio_max']:.3f}); pos err max "
                  f"{r['pos_err_max_m']['this']:.9f} / {r['pos_err_max_m']['other']:.9f} m")
        if args.json:
            Path(args.json).write_text(json.dumps(rows, indent=2))
        return 0
    results = [measure(args.law, r, args.runs, args.profile) for r in (args.rate or [100.0, 250.0])]
    base = matmul_us()
    for out in results:
        out["baseline_matmul_us"] = base
        med = out["cpu_s_median"]
        print(f"{args.law} on the `eight` at {out['rate_hz']:g} Hz with the estimator and sensor noise, in process: "
              f"median {med:.3f} s CPU per 45 s flight = {45.0 / med:.1f}x real time per core "
              f"(best {out['real_time_factor_best']:.1f}x; {out['us_per_sample_median']:.1f} us per sample; "
              f"baseline matmul {base:.2f} us)")
        if args.profile:
            print("  CPU per sample by stage, us: " + ", ".join(f"{k} {v:.1f}" for k, v in out["profile_us"].items()))
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
