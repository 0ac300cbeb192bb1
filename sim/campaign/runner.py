"""Run a campaign: expand it, skip what ``--resume`` finds done, fly the rest on an engine,
record each flight as it finishes, then write the summary and the plots.

Stopping: SIGINT / SIGTERM (``autopilot.mavlink.shell.StopSignal``, a flag the loops poll)
stop the submitting; the flights already running finish and are recorded (``local``, ``serial``)
or are cancelled (``dask``), the summary of what is done is written, and the exit code says
the run was interrupted (130 after Ctrl-C). ``results.jsonl`` is valid at every moment, and
``--resume`` continues it.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from pathlib import Path

from sim.campaign import ENGINES, engines
from sim.campaign.flight import FlightPlan
from sim.campaign.results import ResultsDir, summary, write_summary

PLAIN_EVERY_S = 5.0      #: a progress line this often when stderr is not a terminal


class Progress:
    """done / total, failures and ETA: a tqdm bar on a terminal, a plain line every few seconds
    otherwise (wall-clock time is for the display only)."""

    def __init__(self, name: str, total: int, done: int, stream=None, enabled: bool = True):
        self.name, self.total, self.done, self.failed = name, total, done, 0
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = enabled
        self.start_done = done
        self.t0 = self.t_last = time.monotonic()
        self.bar = None
        if enabled and getattr(self.stream, "isatty", lambda: False)():
            from tqdm import tqdm

            self.bar = tqdm(total=total, initial=done, desc=f"campaign {name}", unit="flight", file=self.stream,
                            dynamic_ncols=True)

    def update(self, failed: bool) -> None:
        self.done += 1
        self.failed += failed
        if self.bar is not None:
            self.bar.update(1)
            self.bar.set_postfix(failed=self.failed, refresh=False)
            return
        now = time.monotonic()
        if self.enabled and (now - self.t_last >= PLAIN_EVERY_S or self.done == self.total):
            self.t_last = now
            print(self.line(now), file=self.stream, flush=True)

    def line(self, now: float) -> str:
        rate = (self.done - self.start_done) / max(now - self.t0, 1e-9)
        eta = (self.total - self.done) / rate if rate > 0 else float("inf")
        return (f"campaign {self.name}: {self.done}/{self.total} flights, {self.failed} failed, "
                f"{rate:.2f} flights/s, ETA {eta:.0f} s")

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


@dataclass
class RunResult:
    summary: dict
    interrupted: bool
    out: Path


def run_campaign(spec, plans: list[FlightPlan], meta: dict, out: str | Path, engine: str = "local",
                 workers: int = 1, address: str | None = None, resume: bool = False, stop=None,
                 progress: bool = True, plots: bool = True) -> RunResult:
    """Fly ``plans`` (from ``sim.campaign.plan.expand``) into ``out``; see the module docstring."""
    from autopilot.mavlink.shell import StopSignal

    if engine not in ENGINES:
        raise ValueError(f"unknown engine {engine!r}; known: {', '.join(ENGINES)}")
    rd = ResultsDir(out, meta, resume)
    own_stop = stop is None
    stop = StopSignal() if own_stop else stop
    todo = [p for p in plans if p.id not in rd.records]
    bar = Progress(spec.name, len(plans), len(plans) - len(todo), enabled=progress)
    flown = 0

    def done(plan: FlightPlan, result) -> None:
        nonlocal flown
        record, trace = result
        rd.add(record, trace)
        flown += 1
        bar.update("error" in record)

    wall0 = time.monotonic()
    retried = None
    try:
        if engine == "serial":
            retried = engines.run_serial(todo, done, stop)
        elif engine == "local":
            retried = engines.run_local(todo, done, stop, workers)
        else:
            retried = engines.run_dask(todo, done, stop, workers, address)
    finally:
        wall = time.monotonic() - wall0
        bar.close()
        rd.close()
        s = summary(spec, plans, rd.records, engine, workers, wall, flown, retried)
        write_summary(rd.dir, spec, s)
        if own_stop:
            stop.restore()
    if plots and rd.records:
        from sim.campaign.plots import plot_campaign

        plot_campaign(rd, spec, plans, s)
    return RunResult(s, stop.is_set(), rd.dir)
