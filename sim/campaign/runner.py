"""Run a campaign: expand it, skip what ``--resume`` finds done, fly the rest on an engine,
record each flight as it finishes, then write the summary and the plots.

Stopping: SIGINT / SIGTERM (``autopilot.mavlink.shell.StopSignal``, a flag the loops poll)
stop the submitting; the flights already running finish and are recorded (``local``, ``serial``)
or are cancelled (``dask``), the summary of what is done is written, and the exit code says
the run was interrupted (130 after Ctrl-C). ``results.jsonl`` is valid at every moment, and
``--resume`` continues it.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from pathlib import Path

from params.errors import BadInput
from sim.campaign import ENGINES, engines
from sim.campaign.flight import FlightPlan
from sim.campaign.results import ResultsDir, summary, write_summary
from sim.progress import Progress



@dataclass
class RunResult:
    summary: dict
    interrupted: bool
    out: Path
    plots: list = dataclasses.field(default_factory=list)     #: the figures written (none with ``plots=False``)


def run_campaign(spec, plans: list[FlightPlan], meta: dict, out: str | Path, engine: str = "local",
                 workers: int = 1, address: str | None = None, resume: bool = False, stop=None,
                 progress: bool = True, plots: bool = True) -> RunResult:
    """Fly ``plans`` (from ``sim.campaign.plan.expand``) into ``out``; see the module docstring."""
    from autopilot.mavlink.shell import StopSignal

    if engine not in ENGINES:
        raise BadInput(f"unknown engine {engine!r}; known: {', '.join(ENGINES)}")
    rd = ResultsDir(out, meta, resume)
    own_stop = stop is None
    stop = StopSignal() if own_stop else stop
    todo = [p for p in plans if p.id not in rd.records]
    bar = Progress(f"campaign {spec.name}", len(plans), "flight", len(plans) - len(todo), enabled=progress,
                   failures=True)
    flown = 0

    def done(plan: FlightPlan, result) -> None:
        nonlocal flown
        record, trace = result
        rd.add(record, trace)
        flown += 1
        bar.update(failed="error" in record)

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
    figures = []
    if plots and rd.records:
        from sim.campaign.plots import plot_campaign

        figures = plot_campaign(rd, spec, plans, s)
    return RunResult(s, stop.is_set(), rd.dir, figures)
