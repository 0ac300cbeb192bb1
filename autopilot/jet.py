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

ORDER = 5   # coefficients 0..4: value up to 4th derivative (snap); the arithmetic is unrolled for 5


class Jet:
    """Taylor coefficients of a scalar function of time, truncated at :data:`ORDER` terms.

    The arithmetic is written out for ORDER = 5 (the Cauchy products unrolled, no generator
    expressions): a reference evaluation runs ~70 jet operations per control tick on the SITL's
    hot path.
    """

    __slots__ = ("c",)

    def __init__(self, coeffs: Sequence[float]):
        c = [float(v) for v in coeffs][:ORDER]
        self.c = c + [0.0] * (ORDER - len(c))

    @classmethod
    def _raw(cls, c: list) -> "Jet":
        """A jet on a list of exactly ORDER floats, without checks (internal fast path)."""
        j = object.__new__(cls)
        j.c = c
        return j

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
        c = self.c
        return Jet._raw([c[1], 2.0 * c[2], 3.0 * c[3], 4.0 * c[4], 0.0])

    # -- arithmetic ------------------------------------------------------------------------
    @staticmethod
    def _lift(o) -> "Jet":
        return o if isinstance(o, Jet) else Jet.const(o)

    def __add__(self, o):
        a = self.c
        if not isinstance(o, Jet):
            return Jet._raw([a[0] + o, a[1], a[2], a[3], a[4]])
        b = o.c
        return Jet._raw([a[0] + b[0], a[1] + b[1], a[2] + b[2], a[3] + b[3], a[4] + b[4]])

    __radd__ = __add__

    def __neg__(self):
        a = self.c
        return Jet._raw([-a[0], -a[1], -a[2], -a[3], -a[4]])

    def __sub__(self, o):
        a = self.c
        if not isinstance(o, Jet):
            return Jet._raw([a[0] - o, a[1], a[2], a[3], a[4]])
        b = o.c
        return Jet._raw([a[0] - b[0], a[1] - b[1], a[2] - b[2], a[3] - b[3], a[4] - b[4]])

    def __rsub__(self, o):
        a = self.c
        return Jet._raw([o - a[0], -a[1], -a[2], -a[3], -a[4]])

    def __mul__(self, o):
        a0, a1, a2, a3, a4 = self.c
        if not isinstance(o, Jet):
            o = float(o)
            return Jet._raw([a0 * o, a1 * o, a2 * o, a3 * o, a4 * o])
        b0, b1, b2, b3, b4 = o.c
        return Jet._raw([a0 * b0, a0 * b1 + a1 * b0, a0 * b2 + a1 * b1 + a2 * b0,
                         a0 * b3 + a1 * b2 + a2 * b1 + a3 * b0,
                         a0 * b4 + a1 * b3 + a2 * b2 + a3 * b1 + a4 * b0])

    __rmul__ = __mul__

    def __truediv__(self, o):
        a0, a1, a2, a3, a4 = self.c
        if not isinstance(o, Jet):
            return Jet._raw([a0 / o, a1 / o, a2 / o, a3 / o, a4 / o])
        b0, b1, b2, b3, b4 = o.c
        if b0 == 0.0:
            raise ZeroDivisionError("jet division by a series with zero value")
        q0 = a0 / b0
        q1 = (a1 - b1 * q0) / b0
        q2 = (a2 - b1 * q1 - b2 * q0) / b0
        q3 = (a3 - b1 * q2 - b2 * q1 - b3 * q0) / b0
        q4 = (a4 - b1 * q3 - b2 * q2 - b3 * q1 - b4 * q0) / b0
        return Jet._raw([q0, q1, q2, q3, q4])

    def __rtruediv__(self, o):
        return Jet._lift(o) / self

    @property
    def value(self) -> float:
        return self.c[0]


def sincos(u: Jet) -> tuple[Jet, Jet]:
    """(sin u, cos u) by the recurrences k s_k = sum j u_j c_{k-j}, k c_k = -sum j u_j s_{k-j}."""
    u0, u1, u2, u3, u4 = u.c
    d1, d2, d3, d4 = u1, 2.0 * u2, 3.0 * u3, 4.0 * u4          # j u_j
    s0, c0 = math.sin(u0), math.cos(u0)
    s1, c1 = d1 * c0, -d1 * s0
    s2 = (d1 * c1 + d2 * c0) / 2.0
    c2 = -(d1 * s1 + d2 * s0) / 2.0
    s3 = (d1 * c2 + d2 * c1 + d3 * c0) / 3.0
    c3 = -(d1 * s2 + d2 * s1 + d3 * s0) / 3.0
    s4 = (d1 * c3 + d2 * c2 + d3 * c1 + d4 * c0) / 4.0
    c4 = -(d1 * s3 + d2 * s2 + d3 * s1 + d4 * s0) / 4.0
    return Jet._raw([s0, s1, s2, s3, s4]), Jet._raw([c0, c1, c2, c3, c4])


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
    r = rate.c
    return Jet._raw([theta0, r[0], r[1] / 2.0, r[2] / 3.0, r[3] / 4.0])
