"""A run's configuration file (``config.json`` in a ``tiltsitl run`` folder): the one typed
configuration the launcher validates, writes, and starts both children from (``python -m sim
--config FILE``, ``python -m autopilot --config FILE``); ``tiltsitl run --config FILE`` flies it
again. JSON with the sections ``world`` (``sim.world.WorldConfig``), ``link``
(``sim.app.LinkConfig``), ``physics`` (the physics process's run: duration, log), ``flight_stack``
(the flight-control process's command line, checked by its own parser) and ``run`` (what the
launcher was asked: airframe, controller, scenario, speed, the law's source). Depends on nothing
else here."""

from __future__ import annotations

import json
from pathlib import Path

from params.errors import BadInput

#: the file's format tag
CONFIG_FORMAT = "tiltsitl/run-config/1"
SECTIONS = ("format", "world", "link", "physics", "flight_stack", "run")


def read_run_config(path: str | Path) -> dict:
    """The configuration in ``path``; BadInput naming the file for anything that is not one."""
    try:
        with open(path, encoding="utf-8") as fh:
            doc = json.load(fh)
    except (OSError, UnicodeDecodeError) as exc:
        raise BadInput(f"cannot read the run configuration {path}: {getattr(exc, 'strerror', None) or exc}") from None
    except json.JSONDecodeError as exc:
        raise BadInput(f"{path}: not JSON: {exc}") from None
    if not isinstance(doc, dict) or doc.get("format") != CONFIG_FORMAT:
        raise BadInput(f"{path}: not a tiltsitl run configuration (format {CONFIG_FORMAT!r})")
    unknown = sorted(set(doc) - set(SECTIONS))
    if unknown:
        raise BadInput(f"{path}: unknown section(s) {', '.join(unknown)} (expected {', '.join(SECTIONS)})")
    fs = doc.get("flight_stack")
    if not isinstance(fs, list) or not all(isinstance(a, str) for a in fs):
        raise BadInput(f"{path}: flight_stack must be the flight-control process's arguments, a list of strings")
    return doc
