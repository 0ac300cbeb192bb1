"""``tiltsitl``: the launcher, scenarios and analysis command line.

Thin: argument parsing and printing only; the work is done by the library modules
(``sim.inprocess``, ``sim.cli.launcher``, ``autopilot.analysis``), which return data.
Exit codes (``docs/verdicts.md``): 0 success, 1 a flight degraded or lost or a check failed, 2 bad usage
or bad input.

``main`` (the parser and dispatch) is in ``sim.cli.main``; the commands are in ``airframe``,
``demo``, ``fly``, ``run``, ``design`` and ``analyze``; ``sitl_bench`` is ``tiltsitl bench sitl``.
"""

from sim.cli.main import main

__all__ = ["main"]
