"""Flight controllers, selectable by name: pure laws from (state, setpoint) to a wrench request.

``make_controller(name, airframe, allocator)`` builds one from the *belief* airframe. Laws that
need a full wrench (6 independent axes) refuse an under-actuated airframe with a message that
says why.
"""

from __future__ import annotations

import inspect
from typing import Callable

from autopilot.allocation import Allocator
from autopilot.control.base import Controller, gains_from_roots
from autopilot.control.fl import FeedbackLinearization
from autopilot.control.fl_dynext import FeedbackLinearizationDynExt
from autopilot.control.geometric import Geometric, GeometricIntegral
from autopilot.control.geometric_cone import GeometricCone
from autopilot.control.hover_hold import HoverHold
from autopilot.control.loopshaping import LoopShaping
from autopilot.names import CONTROLLER_INFO
from params import Airframe

_FACTORIES: dict[str, Callable[..., Controller]] = {
    "geometric": lambda af, al, **o: Geometric(af, **o),
    "geometric-int": lambda af, al, **o: GeometricIntegral(af, **o),
    "geometric-cone": lambda af, al, **o: GeometricCone(af, **o),
    "fl-dynext": lambda af, al, **o: FeedbackLinearizationDynExt(af, al, **o),
    "fl": lambda af, al, **o: FeedbackLinearization(af, **o),
    "loopshaping": lambda af, al, **o: LoopShaping(af, **o),
    "hover-hold": lambda af, al, **o: HoverHold(af, al.rank, **o),
}

#: name -> (factory(airframe, allocator, **options), needs full actuation, one-line description);
#: the names and descriptions: ``autopilot.names.CONTROLLER_INFO``
CONTROLLERS: dict[str, tuple[Callable[..., Controller], bool, str]] = {
    name: (_FACTORIES[name], *info) for name, info in CONTROLLER_INFO.items()}


def make_controller(name: str, airframe: Airframe, allocator: Allocator, **options) -> Controller:
    """Build controller ``name`` for ``airframe`` (ValueError for an unknown name or a pair
    that cannot work). ``options`` go to the law's constructor (e.g. ``theta_m`` of
    ``geometric-cone``); a law that takes none refuses them."""
    if name not in CONTROLLERS:
        raise ValueError(f"unknown controller {name!r}; known controllers: {', '.join(CONTROLLERS)}")
    factory, full, _ = CONTROLLERS[name]
    if full and allocator.rank < 6:
        raise ValueError(f"controller {name!r} needs a fully actuated airframe (a full 6-axis wrench); "
                         f"{airframe.name!r} has effectiveness rank {allocator.rank}")
    if options:
        params = inspect.signature(factory).parameters
        if not any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values()):
            raise ValueError(f"controller {name!r} does not take options {sorted(options)}")
    return factory(airframe, allocator, **options)


__all__ = ["CONTROLLERS", "Controller", "make_controller", "gains_from_roots"]
