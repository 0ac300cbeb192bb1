"""Flight controllers: pure laws from (state, setpoint) to a wrench request (or actuator setpoints).

Each law declares itself beside its class with :func:`control_law` (name, description,
capabilities, parameters); :func:`registered` lists the shipped laws and the installed packages'
(entry-point group ``tiltsitl.controllers``), and :func:`load_law` also loads ``FILE.py:Class``
and ``package.module:Class``. ``make_controller(spec, airframe, allocator)`` builds one from the
*belief* airframe; a law that needs a full wrench refuses an under-actuated airframe with a
message that says why. See ``autopilot.control.registry`` and docs/extending.md.
"""

from __future__ import annotations

from autopilot.control.base import Controller, gains_from_roots
from autopilot.control.registry import (ENTRY_POINT_GROUP, Capabilities, ControlLaw, Declaration, LawContext,
                                        LawError, LawInfo, LawSource, Param, control_law, load_law,
                                        make_controller, registered)

__all__ = ["Capabilities", "ControlLaw", "Controller", "Declaration", "ENTRY_POINT_GROUP", "LawContext",
           "LawError", "LawInfo", "LawSource", "Param", "control_law", "gains_from_roots", "load_law",
           "make_controller", "registered"]
