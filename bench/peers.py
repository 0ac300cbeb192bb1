"""Benchmark: this project's in-process flight against RotorPy 3.0's two engines, on the same machine.

    python bench/peers.py [--runs 3] [--law geometric] [--flights 40] [--workers 2]
                          [--batch 100 --batch 1000 --batch 4000] [--json FILE]

RotorPy (https://github.com/spencerfolk/rotorpy) is an optional extra: ``pip install -e '.[peers]'``
(``rotorpy[batched]`` and torch; a CPU-only torch wheel is enough). Without it the script says so
in one line and prints the project's figures only; without torch it skips the batched engine.
All times in seconds, rates in Hz; a real-time factor is simulated seconds over CPU (one core) or
wall seconds (an aggregate).

The figures:

- the project's single flight (per core): ``bench/flightcore.py``'s ``one_flight``: the `eight`
  (45 s) at ``--rate`` (100 Hz, the campaigns' rate) with the estimator and the default sensor
  noise, 1 kHz RK4 physics, timed with ``time.process_time``; 45 s / median CPU of ``--runs``
  after one warm-up flight;
- the project's campaign aggregate: ``--flights`` copies of that flight's plan flown by the
  campaigns' own ``local`` engine (``sim.campaign.engines.run_local``, called in process: a
  ``ProcessPoolExecutor`` of ``--workers`` processes forked after its warm-up, one BLAS / numba
  thread each, ``fly_one`` per flight with its metrics and error trace), so the workers start
  warm (they inherit this process, which has flown the single flights); flights x 45 s / wall
  seconds of the whole ``run_local`` call (the pool's start and shut-down included);
- RotorPy's single-vehicle engine: ``rotorpy.environments.Environment`` with the Crazyflie
  (``Multirotor(crazyflie_params.quad_params)``: scipy ``solve_ivp`` RK45 over each step, with
  rotor drag), ``SE3Control``, a ``TwoDLissajous`` eight of the project's size and speed
  (x 0.354 m at 1 rad/s, y 1 m at 0.5 rad/s, 2.5 m up; the vehicle starts on it), its default
  IMU and mocap, no wind, at ``--rate`` for 45 s; ``Environment.run`` timed with
  ``time.process_time``, 45 s / median CPU of ``--runs``;
- RotorPy's batched engine: ``simulate_batch`` with ``BatchedMultirotor`` (torch on the CPU,
  ``integrator="rk4"``: one RK4 step per control step, i.e. physics at ``--rate``),
  ``BatchedSE3Control``, ``BatchedImu``, ``BatchedNoWind`` and N vehicles on the same eight
  (``BatchedTwoDLissajous``; its ``update`` is handed the time as a tensor: RotorPy 3.0.0's own
  class fails on the numpy time ``simulate_batch`` passes it); N from ``--batch`` (100, 1000,
  4000), each for min(``--batch-seconds``, ``--batch-budget`` / N) simulated seconds (10 s, and
  2.5 s at N = 4000: the factor is per simulated second, and RotorPy keeps every step's state
  in memory); ``torch.set_num_threads(1)``, and 2 threads as well for the largest N; the
  aggregate is N x simulated seconds / wall seconds of the ``simulate_batch`` call, after one
  small warm-up batch; the best of them is compared. ``peak_rss_mb`` is this process's peak
  so far (``ru_maxrss``), not the run's own.

Then the ratios: the project's campaign aggregate over RotorPy's best batched aggregate, the
project's single flight over RotorPy's ``Environment``, and, as in ``bench/flightcore.py``, the
baseline of one 6x8 @ 8 numpy matmul (us) so that the figures can be compared across machines.
Both sides fly on the same cores; with another load on the machine, the wall-clock aggregates
are the noisier figures.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import resource
import statistics
import sys
import threading
import time
import warnings
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np  # noqa: E402

from flightcore import matmul_us, plan, timed_flights  # noqa: E402  (it puts the project on sys.path)

FLIGHT_S = 45.0                             #: the `eight`'s duration, s
EIGHT = {"A": 0.354, "a": 1.0, "B": 1.0, "b": 0.5, "height": 2.5}    #: m, rad/s, m (z up)
HOVER_RAD_S = 1788.53                       #: the Crazyflie's hover rotor speed (RotorPy's examples)
WORLD_EXTENTS = (-5.0, 5.0, -5.0, 5.0, -5.0, 5.0)
INSTALL = "pip install -e '.[peers]'"


def missing(*modules: str) -> list[str]:
    return [m for m in modules if importlib.util.find_spec(m) is None]


def project_single(law: str, rate_hz: float, runs: int) -> dict:
    cpus, metrics = timed_flights(law, rate_hz, runs, "  project single flight,")
    med = statistics.median(cpus)
    return {"law": law, "rate_hz": rate_hz, "cpu_s": cpus, "cpu_s_median": med,
            "real_time_factor": FLIGHT_S / med, "pos_err_max_m": metrics["pos_err_max_m"]}


def project_campaign(law: str, rate_hz: float, flights: int, workers: int) -> dict:
    from sim.campaign.engines import run_local

    base = plan(law, rate_hz)
    plans = [base._replace(id=f"peers-{i}") for i in range(flights)]
    records = []
    t0 = time.perf_counter()
    retried = run_local(plans, lambda p, result: records.append(result[0]), threading.Event(), workers)
    wall = time.perf_counter() - t0
    errors = [r["error"] for r in records if "error" in r]
    if errors or len(records) != flights:
        raise SystemExit(f"the campaign's flights failed ({len(records)} of {flights} recorded): {errors[:3]}")
    per_flight = statistics.mean(r["wall_s"] for r in records)
    out = {"law": law, "rate_hz": rate_hz, "flights": flights, "workers": workers, "wall_s": wall,
           "retried": retried, "flight_wall_s_mean": per_flight,
           "aggregate_factor": flights * FLIGHT_S / wall}
    print(f"  project campaign: {flights} flights on {workers} workers in {wall:.2f} s wall "
          f"({per_flight:.3f} s per flight in its worker) = {out['aggregate_factor']:.1f}x real time", flush=True)
    return out


def rotorpy_env(rate_hz: float, runs: int) -> dict:
    from rotorpy.controllers.quadrotor_control import SE3Control
    from rotorpy.environments import Environment
    from rotorpy.trajectories.lissajous_traj import TwoDLissajous
    from rotorpy.vehicles.crazyflie_params import quad_params
    from rotorpy.vehicles.multirotor import Multirotor
    from rotorpy.world import World

    e = EIGHT
    x0 = {"x": np.array([0.0, 0.0, e["height"]]), "v": np.array([e["A"] * e["a"], e["B"] * e["b"], 0.0]),
          "q": np.array([0.0, 0.0, 0.0, 1.0]), "w": np.zeros(3), "wind": np.zeros(3),
          "rotor_speeds": np.full(4, HOVER_RAD_S)}
    cpus, err = [], float("nan")
    for i in range(runs):
        sim = Environment(vehicle=Multirotor(quad_params, initial_state=x0), controller=SE3Control(quad_params),
                          trajectory=TwoDLissajous(**e), world=World.empty(WORLD_EXTENTS), sim_rate=rate_hz)
        t0 = time.process_time()
        res = sim.run(t_final=FLIGHT_S, use_mocap=False, terminate=False, plot=False, animate_bool=False,
                      verbose=False)
        cpu = time.process_time() - t0
        cpus.append(cpu)
        err = float(np.max(np.linalg.norm(res["flat"]["x"] - res["state"]["x"], axis=-1)))
        print(f"  RotorPy Environment, run {i + 1}: {cpu:.3f} s CPU = {FLIGHT_S / cpu:.1f}x real time "
              f"(pos err max {err * 100:.1f} cm, {res['exit'].name})", flush=True)
    med = statistics.median(cpus)
    return {"vehicle": "crazyflie", "rate_hz": rate_hz, "cpu_s": cpus, "cpu_s_median": med,
            "real_time_factor": FLIGHT_S / med, "pos_err_max_m": err}


def batched_setup(n: int, rate_hz: float):
    """RotorPy's batched objects for n Crazyflies on the eight: (initial states, vehicle,
    controller, trajectory, wind, imu)."""
    import torch
    from rotorpy.controllers.quadrotor_control import BatchedSE3Control
    from rotorpy.sensors.imu import BatchedImu
    from rotorpy.trajectories.lissajous_traj import BatchedTwoDLissajous
    from rotorpy.vehicles.crazyflie_params import quad_params
    from rotorpy.vehicles.multirotor import BatchedMultirotor, BatchedMultirotorParams
    from rotorpy.wind.default_winds import BatchedNoWind

    class Eight(BatchedTwoDLissajous):
        def update(self, t):       # simulate_batch passes a numpy array, which the 3.0.0 class cannot use
            return super().update(torch.as_tensor(t))

    warnings.filterwarnings("ignore", message="__array_wrap__")   # numpy's sin of that tensor (the yaw)
    dev = torch.device("cpu")
    e = EIGHT
    x0 = {"x": torch.tensor([0.0, 0.0, e["height"]]).repeat(n, 1).double(),
          "v": torch.tensor([e["A"] * e["a"], e["B"] * e["b"], 0.0]).repeat(n, 1).double(),
          "q": torch.tensor([0.0, 0.0, 0.0, 1.0]).repeat(n, 1).double(), "w": torch.zeros(n, 3).double(),
          "wind": torch.zeros(n, 3).double(), "rotor_speeds": torch.full((n, 4), HOVER_RAD_S).double()}
    params = BatchedMultirotorParams([quad_params] * n, n, dev)
    vehicle = BatchedMultirotor(params, n, x0, dev, integrator="rk4")
    traj = Eight([e["A"]] * n, [e["B"]] * n, [e["a"]] * n, [e["b"]] * n, [0.0] * n, [0.0] * n, [0.0] * n,
                 [e["height"]] * n, [False] * n, device=dev)
    return (x0, vehicle, BatchedSE3Control(params, n, dev), traj, BatchedNoWind(n),
            BatchedImu(n, sampling_rate=int(rate_hz), device=dev))


def rotorpy_batched(n: int, sim_s: float, threads: int, rate_hz: float, quiet: bool = False) -> dict:
    import torch
    from rotorpy.simulate import simulate_batch
    from rotorpy.world import World

    torch.set_num_threads(threads)
    x0, vehicle, controller, traj, wind, imu = batched_setup(n, rate_hz)
    world = World.empty(WORLD_EXTENTS)
    w0, c0 = time.perf_counter(), time.process_time()
    res = simulate_batch(world, x0, vehicle, controller, traj, wind, imu, np.full(n, sim_s), 1.0 / rate_hz, 0.25,
                         terminate=False)
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    status = {s.name for s in res[6]}
    err = float(np.nanmax(np.linalg.norm(res[3]["x"] - res[1]["x"], axis=-1)))
    out = {"n": n, "sim_s": sim_s, "threads": torch.get_num_threads(), "wall_s": wall, "cpu_s": cpu,
           "aggregate_factor": n * sim_s / wall, "pos_err_max_m": err, "exit": sorted(status),
           "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}
    if not quiet:
        print(f"  RotorPy batched: N = {n}, {sim_s:g} s simulated, {out['threads']} thread(s): {wall:.2f} s wall "
              f"({cpu:.2f} s CPU) = {out['aggregate_factor']:.1f}x real time (pos err max {err * 100:.1f} cm, "
              f"{'/'.join(sorted(status))}; peak RSS so far {out['peak_rss_mb']:.0f} MB)", flush=True)
    return out


def batched_runs(batches: list[int], seconds: float, budget: float) -> list[tuple[int, float, int]]:
    """(N, simulated seconds, torch threads) of each batched run: one thread each, and two as
    well for the largest N."""
    runs = [(n, min(seconds, budget / n), 1) for n in batches]
    big = max(batches)
    return runs + [(big, min(seconds, budget / big), 2)]


def report(out: dict) -> None:
    single, camp = out["project_single"], out["project_campaign"]
    print(f"project, {single['law']} on the `eight` at {single['rate_hz']:g} Hz with the estimator and sensor noise: "
          f"single flight {single['real_time_factor']:.1f}x real time per core; campaign of {camp['flights']} "
          f"flights on {camp['workers']} workers {camp['aggregate_factor']:.1f}x real time")
    env, batched = out.get("rotorpy_env"), out.get("rotorpy_batched")
    if env:
        print(f"RotorPy Environment (crazyflie, SE3Control, {env['rate_hz']:g} Hz): "
              f"{env['real_time_factor']:.1f}x real time per core")
    if batched:
        best = max(batched, key=lambda r: r["aggregate_factor"])
        print("RotorPy batched (rk4, CPU): " + ", ".join(
            f"N {r['n']} on {r['threads']} thread(s) {r['aggregate_factor']:.0f}x" for r in batched)
            + f"; best {best['aggregate_factor']:.1f}x (N {best['n']}, {best['threads']} thread(s))")
        print(f"campaign vs RotorPy batched: {camp['aggregate_factor'] / best['aggregate_factor']:.2f}x")
    if env:
        print(f"single flight vs RotorPy Environment: {single['real_time_factor'] / env['real_time_factor']:.2f}x")
    print(f"baseline matmul {out['baseline_matmul_us']:.2f} us")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3, help="single-flight runs of each side (default 3)")
    ap.add_argument("--law", default="geometric")
    ap.add_argument("--rate", type=float, default=100.0, help="sample and control rate, Hz (default 100)")
    ap.add_argument("--flights", type=int, default=40, help="flights of the project's campaign (default 40)")
    ap.add_argument("--workers", type=int, default=2, help="worker processes of the campaign (default 2)")
    ap.add_argument("--batch", type=int, action="append", help="RotorPy batch sizes (default 100, 1000, 4000)")
    ap.add_argument("--batch-seconds", type=float, default=10.0, help="simulated s of a batch at most (10)")
    ap.add_argument("--batch-budget", type=float, default=1e4, help="vehicle-seconds of a batch at most (1e4)")
    ap.add_argument("--json", metavar="FILE")
    args = ap.parse_args(argv)
    no_rotorpy, no_torch = missing("rotorpy"), missing("torch", "torchdiffeq", "roma")
    if no_rotorpy:
        print(f"rotorpy not installed: {INSTALL}; the project's figures only")
    elif no_torch:
        print(f"{', '.join(no_torch)} not installed (RotorPy's batched engine): {INSTALL}; its figures skipped")
    out = {"project_single": project_single(args.law, args.rate, args.runs)}
    out["project_campaign"] = project_campaign(args.law, args.rate, args.flights, args.workers)
    if not no_rotorpy:                          # imported only now: the campaign's pool forks before torch
        out["rotorpy_env"] = rotorpy_env(args.rate, args.runs)
        if not no_torch:
            rotorpy_batched(10, 0.5, 1, args.rate, quiet=True)          # warm-up: torch's first calls
            out["rotorpy_batched"] = [rotorpy_batched(n, s, t, args.rate)
                                      for n, s, t in batched_runs(args.batch or [100, 1000, 4000],
                                                                  args.batch_seconds, args.batch_budget)]
    out["baseline_matmul_us"] = matmul_us()
    report(out)
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
