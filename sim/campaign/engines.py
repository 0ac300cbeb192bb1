"""Where a campaign's flights run: ``serial`` (this process), ``local`` (a process pool) or
``dask`` (a Dask distributed cluster: a running scheduler's address, or a local cluster started
and stopped here). Each engine calls ``done(plan, record)`` in the calling process, once per
flight, as flights finish; only the caller writes results, so nothing is written twice.

Faults. A flight that raises is a *record* with its error (:func:`fly_one` never raises for a
flight's own failure): the campaign goes on. A worker process that dies (killed, out of memory)
takes its flight with it; that flight is flown again, at most :data:`RETRIES` more times, then
recorded as failed:

- ``local``: a ``ProcessPoolExecutor`` with at most ``workers`` flights submitted at a time, so
  a broken pool's pending futures are exactly the flights that were running; the pool is
  rebuilt and they are resubmitted (a dead worker breaks the whole pool: docs/architecture.md §7). On
  Linux the workers are forked from this process after :func:`warm_up` (the kernels loaded,
  the scenario's reference table built, the heap frozen out of the collector): they start at
  once with everything a flight needs (spawned, each would import and build it all again);
  elsewhere they are spawned;
- ``dask``: the scheduler reschedules a dead worker's tasks by itself; a task that killed
  ``distributed.scheduler.allowed-failures`` workers (set to :data:`RETRIES` on a local
  cluster; the scheduler's own setting for ``--address``) comes back as ``KilledWorker``.

Workers run one thread each (BLAS, numba) and ignore SIGINT: Ctrl-C is the caller's, which
stops submitting, lets the running flights finish (and records them), and returns. SIGTERM
kills a ``local`` worker (the pool's own clean-up relies on it; a SIGTERM to the whole process
group loses the running flights, which ``--resume`` flies).
"""

from __future__ import annotations

import math
import os
import signal
import sys
import time
import traceback
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Callable

import numpy as np

from params.errors import BadInput
from sim.campaign.flight import FlightPlan, fly_plan

RETRIES = 2
#: the local cluster's workers without Dask's statistical profiler and with its housekeeping
#: timers slowed: each wakes a worker's event loop to take the GIL from the flight (the profiler
#: every 10 ms, the tick every 20 ms; BENCHMARKS.md, Dask against the pool)
DASK_QUIET = {"distributed.worker.profile.enabled": False, "distributed.admin.tick.interval": "1s",
              "distributed.admin.system-monitor.interval": "2s", "distributed.worker.memory.monitor-interval": "1s"}
THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")


class EngineError(BadInput):
    """An engine that cannot run as asked (Dask missing, its scheduler unreachable)."""


Done = Callable[[FlightPlan, tuple[dict, dict | None]], None]


def _json_safe(v):
    """JSON has no NaN or inf: a diverged flight's non-finite figures are recorded as null."""
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, dict):
        return {k: _json_safe(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_json_safe(x) for x in v]
    return v


TRACE_RATE_HZ = 10.0     #: the error traces kept for the envelope plots


def fly_one(plan: FlightPlan) -> tuple[dict, dict | None]:
    """Fly one plan; (its results line, its error trace). The line: ``id``, the coordinates,
    ``seed``, the ``tiltsitl fly --json`` figures and ``wall_s`` (or ``error`` instead of the
    figures, if the flight raised). The trace: ``t`` (s), ``pos_err`` (m) and ``att_err``
    (deg) at :data:`TRACE_RATE_HZ`, float32."""
    wall0 = time.perf_counter()
    record = {"id": plan.id, **plan.coords, "seed": plan.seed}
    trace = None
    try:
        metrics, log = fly_plan(plan)
        record.update({k: _json_safe(v) for k, v in metrics.items()})
        trace = _trace(log, plan.rate_hz)
    except Exception as exc:                       # a flight's own failure is data, not a crash
        where = traceback.extract_tb(exc.__traceback__)[-1]
        record["error"] = f"{type(exc).__name__}: {exc} ({os.path.basename(where.filename)}:{where.lineno})"
    record["wall_s"] = time.perf_counter() - wall0
    return record, trace


def _trace(log, rate_hz: float) -> dict:
    from sim.inprocess.metrics import errors

    step = max(1, int(round(rate_hz / TRACE_RATE_HZ)))
    idx = log.control_indices()[::step]
    xs = log.x[idx]
    pos, att = errors(xs[:, 0:3], xs[:, 6:10], log.setpoint_position[::step], log.setpoint_rotation[::step])
    return {"t": log.t_ctrl[::step].astype(np.float32), "pos_err": pos.astype(np.float32),
            "att_err": att.astype(np.float32)}


def failed_record(plan: FlightPlan, error: str) -> tuple[dict, None]:
    return {"id": plan.id, **plan.coords, "seed": plan.seed, "error": error, "wall_s": 0.0}, None


def one_thread_each() -> None:
    """Workers inherit one BLAS / numba thread each (set before they import numpy)."""
    for var in THREAD_VARS:
        os.environ.setdefault(var, "1")


def _quiet_single_thread() -> None:
    """A worker of ours: Ctrl-C is for the campaign's own process, one BLAS thread."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    from threadpoolctl import threadpool_limits

    threadpool_limits(1)                                # a forked worker inherits the parent's BLAS


def worker_init() -> None:
    """A ``local`` pool's worker: as :func:`_quiet_single_thread`, and SIGTERM kills it. Forked,
    it would otherwise inherit the campaign's SIGTERM handler (``StopSignal``, which only sets a
    flag) and outlive the ``terminate()`` with which ``ProcessPoolExecutor`` clears a broken
    pool: the pool's join then hangs for ever when the dead worker held the task queue's lock."""
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    _quiet_single_thread()


def kinds(plans: list[FlightPlan]) -> list[FlightPlan]:
    """One plan of each (law, scenario, rate, feedback): what :func:`warm_up` flies."""
    seen: dict = {}
    for plan in plans:
        seen.setdefault((plan.law, plan.scenario, plan.rate_hz, plan.feedback), plan)
    return list(seen.values())


def warm_up(plans: list[FlightPlan]) -> None:
    """Load every compiled kernel and build each scenario's reference table in this process by
    flying one sample of each law (what forked workers then inherit), and freeze the heap
    (a forked worker's collector then leaves the inherited objects, and their pages, alone; a
    Dask worker, warmed up so before its first flight, leaves its own start-up's objects alone)."""
    import gc

    for plan in kinds(plans):
        try:
            fly_plan(plan._replace(duration_s=1.0 / plan.rate_hz))
        except Exception:       # noqa: BLE001  the flight itself will be recorded with its error
            pass
    gc.collect()
    gc.freeze()


def _dask_worker_ready(plans: list[FlightPlan], ours: bool) -> None:
    """On each Dask worker before the flights: ours single-threaded and deaf to Ctrl-C, then
    :func:`warm_up` (a user's cluster keeps its settings and is warmed up too)."""
    if ours:
        _quiet_single_thread()
    warm_up(plans)


def run_serial(plans: list[FlightPlan], done: Done, stop) -> int:
    """In this process; returns 0 (no retries: nothing can die under it)."""
    for plan in plans:
        if stop.is_set():
            break
        done(plan, fly_one(plan))
    return 0


def run_local(plans: list[FlightPlan], done: Done, stop, workers: int) -> int:
    """A process pool of ``workers``; a broken pool is rebuilt and its flights resubmitted.
    Returns how many flights were flown again after a worker died."""
    import multiprocessing

    one_thread_each()
    todo = list(reversed(plans))
    attempts: dict[str, int] = {}
    fork = sys.platform.startswith("linux")
    if fork:
        warm_up(plans)
    ctx = multiprocessing.get_context("fork" if fork else "spawn")
    while todo and not stop.is_set():
        pool = ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=worker_init)
        running: dict = {}
        broken = False
        try:
            while (todo or running) and not broken:
                _fill(pool, running, todo, workers, stop)
                if not running:
                    break
                finished, _ = wait(running, timeout=0.25, return_when=FIRST_COMPLETED)
                results = []
                for fut in finished:
                    plan = running.pop(fut)
                    try:
                        results.append((plan, fut.result()))
                    except BrokenProcessPool:
                        broken = True
                        _retry(plan, attempts, todo, done)
                if not broken:
                    _fill(pool, running, todo, workers, stop)     # the workers go on while we record
                for plan, result in results:
                    done(plan, result)
            for fut, plan in running.items():           # the pool broke: these were running
                _retry(plan, attempts, todo, done)
        finally:
            pool.shutdown(wait=True, cancel_futures=True)
    return sum(n for n in attempts.values())


def _fill(pool, running: dict, todo: list, workers: int, stop) -> None:
    """Keep exactly ``workers`` flights submitted (so a broken pool's pending futures are the
    flights that were running)."""
    while todo and len(running) < workers and not stop.is_set():
        plan = todo.pop()
        running[pool.submit(fly_one, plan)] = plan


def _retry(plan: FlightPlan, attempts: dict, todo: list, done: Done) -> None:
    n = attempts.get(plan.id, 0) + 1
    attempts[plan.id] = n
    if n > RETRIES:
        done(plan, failed_record(plan, f"WorkerDied: the worker process flying it died {n} times"))
    else:
        todo.append(plan)


def run_dask(plans: list[FlightPlan], done: Done, stop, workers: int, address: str | None) -> None:
    """On the cluster at ``address`` (``tcp://host:port``), or on a local cluster of ``workers``
    single-threaded worker processes started (about a second) and stopped here. Returns None:
    the scheduler reschedules a dead worker's tasks without saying so."""
    try:
        import dask
        from distributed import Client, LocalCluster
        from distributed import wait as dwait
    except ImportError:
        raise EngineError("the dask engine needs Dask distributed: pip install 'tiltsitl[dask]'") from None
    one_thread_each()
    cluster = None
    with dask.config.set({"distributed.scheduler.allowed-failures": RETRIES, **DASK_QUIET}):
        if address is None:
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
                                   worker_dashboard_address=None)
        try:
            client = Client(cluster if cluster is not None else address, timeout="10s")
        except OSError as exc:
            if cluster is not None:
                cluster.close()
            raise EngineError(f"cannot reach the Dask scheduler at {address}: {exc}") from None
    try:
        try:
            client.run(_dask_worker_ready, kinds(plans), cluster is not None)
        except Exception as exc:                # noqa: BLE001 - a user's workers: said in one line
            raise EngineError(f"the Dask workers at {address or 'the local cluster'} cannot fly: "
                              f"{type(exc).__name__}: {exc} (is tiltsitl installed on every worker?)") from None
        by_key = {}
        futures = []
        for plan in plans:
            fut = client.submit(fly_one, plan, key=f"flight-{plan.id}", pure=False)
            by_key[fut.key] = plan
            futures.append(fut)
        remaining = set(futures)
        while remaining:
            if stop.is_set():
                client.cancel(list(remaining))      # not recorded: --resume flies them again
                return None
            try:
                dwait(list(remaining), timeout=0.25, return_when="FIRST_COMPLETED")
            except TimeoutError:
                pass
            for fut in [f for f in remaining if f.done()]:
                remaining.discard(fut)
                plan = by_key[fut.key]
                if fut.status == "finished":
                    done(plan, fut.result())
                elif fut.status == "error":         # KilledWorker: it took RETRIES + 1 workers down
                    exc = fut.exception()
                    done(plan, failed_record(plan, f"{type(exc).__name__}: {exc}"))
                else:
                    done(plan, failed_record(plan, f"Dask: the task ended {fut.status}"))
    finally:
        client.close()
        if cluster is not None:
            cluster.close()

