"""Truncated Taylor series ("jets") in time: exact derivatives of composed trajectory formulas.

A :class:`Jet` holds the Taylor coefficients ``c[k] = f^(k)(t0) / k!`` of a scalar function of
time up to a fixed order. Arithmetic, ``sin``, ``cos`` and ``atan2`` on jets propagate them
exactly (to round-off), so a trajectory written once as a formula — the lemniscate (2.40)
composed with a ramped phase, a yaw along its tangent, a roll sinusoid — yields its velocity,
acceleration, jerk and snap, and the attitude's rates, analytically: no finite differences and
no hand-derived chains of derivatives.
"""

from __future__ import annotations

import math
from typing import Sequence

ORDER = 5   # coefficients 0..4: value up to 4th derivative (snap)


class Jet:
    """Taylor coefficients of a scalar function of time, truncated at :data:`ORDER` terms."""

    __slots__ = ("c",)

    def __init__(self, coeffs: Sequence[float]):
        c = [float(v) for v in coeffs][:ORDER]
        self.c = c + [0.0] * (ORDER - len(c))

    @classmethod
    def from_derivatives(cls, derivs: Sequence[float]) -> "Jet":
        """From (f, f', f'', ...) at t0."""
        return cls([d / math.factorial(k) for k, d in enumerate(derivs)])

    @classmethod
    def const(cls, v: float) -> "Jet":
        return cls([v])

    def derivative(self, k: int) -> float:
        """k-th time derivative at t0."""
        return self.c[k] * math.factorial(k)

    def derivatives(self) -> list[float]:
        return [self.derivative(k) for k in range(ORDER)]

    def diff(self) -> "Jet":
        """The jet of the time derivative (one order of accuracy is lost: the last term is 0)."""
        return Jet([(k + 1) * self.c[k + 1] for k in range(ORDER - 1)])

    # -- arithmetic ------------------------------------------------------------------------
    @staticmethod
    def _lift(o) -> "Jet":
        return o if isinstance(o, Jet) else Jet.const(o)

    def __add__(self, o):
        o = Jet._lift(o)
        return Jet([a + b for a, b in zip(self.c, o.c)])

    __radd__ = __add__

    def __neg__(self):
        return Jet([-a for a in self.c])

    def __sub__(self, o):
        return self + (-Jet._lift(o))

    def __rsub__(self, o):
        return Jet._lift(o) - self

    def __mul__(self, o):
        if not isinstance(o, Jet):
            return Jet([a * o for a in self.c])
        a, b = self.c, o.c
        return Jet([sum(a[i] * b[k - i] for i in range(k + 1)) for k in range(ORDER)])

    __rmul__ = __mul__

    def __truediv__(self, o):
        if not isinstance(o, Jet):
            return Jet([a / o for a in self.c])
        a, b = self.c, o.c
        if b[0] == 0.0:
            raise ZeroDivisionError("jet division by a series with zero value")
        q = [0.0] * ORDER
        for k in range(ORDER):
            q[k] = (a[k] - sum(b[i] * q[k - i] for i in range(1, k + 1))) / b[0]
        return Jet(q)

    def __rtruediv__(self, o):
        return Jet._lift(o) / self

    @property
    def value(self) -> float:
        return self.c[0]


def sincos(u: Jet) -> tuple[Jet, Jet]:
    """(sin u, cos u) by the recurrences k s_k = sum j u_j c_{k-j}, k c_k = -sum j u_j s_{k-j}."""
    s = [0.0] * ORDER
    c = [0.0] * ORDER
    s[0], c[0] = math.sin(u.c[0]), math.cos(u.c[0])
    for k in range(1, ORDER):
        s[k] = sum(j * u.c[j] * c[k - j] for j in range(1, k + 1)) / k
        c[k] = -sum(j * u.c[j] * s[k - j] for j in range(1, k + 1)) / k
    return Jet(s), Jet(c)


def sin(u: Jet) -> Jet:
    return sincos(u)[0]


def cos(u: Jet) -> Jet:
    return sincos(u)[1]


def atan2(y: Jet, x: Jet, branch: float | None = None) -> Jet:
    """atan2 of jets: the value from ``math.atan2`` (or unwrapped next to ``branch``), the
    derivatives from theta' = (x y' - y x') / (x^2 + y^2)."""
    theta0 = math.atan2(y.c[0], x.c[0])
    if branch is not None:
        theta0 += 2.0 * math.pi * round((branch - theta0) / (2.0 * math.pi))
    rate = (x * y.diff() - y * x.diff()) / (x * x + y * y)
    return Jet([theta0] + [rate.c[k - 1] / k for k in range(1, ORDER)])
