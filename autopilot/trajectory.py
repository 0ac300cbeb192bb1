"""Reference trajectories (pure functions of simulation time).

So far: quintic rest-to-rest segments (continuous acceleration) and the take-off / hold / land
profile of the demo flight. Later work adds the thesis' lemniscate (2.40) and attitude segments.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from autopilot.messages import Setpoint


def quintic_blend(t: float, t0: float, t1: float) -> tuple[float, float, float]:
    """Rest-to-rest quintic s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 and its time derivatives.

    Returns (s, ds/dt, d2s/dt2); s = 0 before t0 and 1 after t1, with zero velocity and
    acceleration at both ends.
    """
    if t1 <= t0:
        raise ValueError(f"quintic segment needs t1 > t0, got [{t0}, {t1}]")
    if t <= t0:
        return 0.0, 0.0, 0.0
    if t >= t1:
        return 1.0, 0.0, 0.0
    d = t1 - t0
    x = (t - t0) / d
    s = x ** 3 * (10.0 - 15.0 * x + 6.0 * x * x)
    ds = 30.0 * x * x * (1.0 - x) ** 2 / d
    dds = 60.0 * x * (1.0 - x) * (1.0 - 2.0 * x) / (d * d)
    return s, ds, dds


@dataclass(frozen=True)
class TakeoffHoldLand:
    """Take off from ``start`` to ``hover`` over [0, t_up], hold, land back over [t_down, t_land].

    ``armed`` is True until ``t_land + disarm_delay``: the vehicle disarms on the ground.
    """

    start: tuple[float, float, float] = (0.0, 0.0, 0.0)
    hover: tuple[float, float, float] = (0.0, 0.0, -2.5)
    t_up: float = 8.0
    t_down: float = 30.0
    t_land: float = 38.0
    disarm_delay: float = 1.0

    def __call__(self, t: float) -> Setpoint:
        a = np.asarray(self.start, float)
        b = np.asarray(self.hover, float)
        if t < self.t_down:
            s, ds, dds = quintic_blend(t, 0.0, self.t_up)
            p0, p1 = a, b
        else:
            s, ds, dds = quintic_blend(t, self.t_down, self.t_land)
            p0, p1 = b, a
        d = p1 - p0
        return Setpoint(t=t, position=p0 + s * d, velocity=ds * d, acceleration=dds * d,
                        armed=t < self.t_land + self.disarm_delay)
