"""What every flight controller shares: the interface, gains from closed-loop roots, integrators.

A controller is a small object built from the *belief* airframe (and its allocator, for laws
that need the mixer); ``update(state, setpoint)`` is a pure function of its arguments and of the
controller's own integrator state, which advances with the difference of successive sample times
(simulation time, never the wall clock). ``reset()`` clears that state.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, Sequence

import numba as nb
import numpy as np

from autopilot.messages import Setpoint, VehicleState, WrenchSetpoint
from autopilot.rotation import JIT
from params.errors import BadInput


class Controller(Protocol):
    name: str

    def reset(self) -> None: ...

    def update(self, state: VehicleState, sp: Setpoint) -> WrenchSetpoint: ...


def gains_from_roots(roots: Sequence[float]) -> tuple[float, ...]:
    """Coefficients of prod(lambda - p_i): for roots p (negative reals) the gains K1..Kn of
    ``lambda^n + K1 lambda^(n-1) + ... + Kn``, i.e. K1 = -sum p, K2 = sum p_i p_j, K3 = -prod p.

    The thesis' (2.35)-(2.39) and (2.54)-(2.58) call p "eigenvalues" and write the polynomial as
    (lambda + p)...; with p = -0.3, -0.5, -1.5 taken literally that would be unstable: the roots
    *are* p (docs/architecture.md §6), so (2.57) gives 2.3, 1.35, 0.225 and (2.58) 10.1, 22.0, 2.1.
    """
    r = np.asarray(roots, dtype=float)
    if np.any(r >= 0.0):
        raise BadInput(f"closed-loop roots must be negative, got {list(r)}")
    coeffs = np.poly(r)            # [1, K1, K2, ...]
    return tuple(float(c) for c in coeffs[1:])


@nb.njit(**JIT)
def _integrate_clamped(value, x, dt, limit):
    out = np.empty(3)
    for i in range(3):
        out[i] = min(max(value[i] + x[i] * dt, -limit), limit)
    return out


@dataclass
class Integrator:
    """Rectangle-rule integral of a 3-vector in simulation time (the sample given times the time
    since the previous one), with a symmetric clamp."""

    limit: float = np.inf
    value: np.ndarray | None = None
    t_last: float | None = None

    def reset(self) -> None:
        self.value = None
        self.t_last = None

    def step(self, t: float, x: np.ndarray, hold: bool = False) -> np.ndarray:
        """Add x * (t - t_last); a first call, or time going backwards, restarts from zero.
        ``hold``: keep the value (conditional integration while the actuators saturate)."""
        if self.value is None or self.t_last is None or t < self.t_last:
            self.value = np.zeros(3)
        elif not hold:
            self.value = _integrate_clamped(self.value, x, t - self.t_last, self.limit)
        self.t_last = t
        return self.value


class SaturationAware:
    """For laws with integral action: the flight core hands them the previous tick's
    allocation (``autopilot.core.FlightCore``, each control tick) and they hold their integrators while it was
    saturated (conditional integration: no wind-up against an actuator limit)."""

    _saturated = False

    def allocation_feedback(self, allocation) -> None:
        self._saturated = bool(allocation is not None and allocation.saturated)
