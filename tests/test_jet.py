"""Jets: exact Taylor arithmetic against closed-form derivatives."""

import math

import numpy as np
import pytest

from autopilot import jet as J


def t_jet(t):
    return J.Jet([t, 1.0])


def test_sin_of_polynomial():
    t = 0.7
    u = 2.0 * t_jet(t) * t_jet(t) + 0.5       # u = 2 t^2 + 1/2
    s = J.sin(u).derivatives()
    uv, du, ddu = 2 * t * t + 0.5, 4 * t, 4.0
    expect = [math.sin(uv), math.cos(uv) * du, -math.sin(uv) * du ** 2 + math.cos(uv) * ddu,
              -math.cos(uv) * du ** 3 - 3 * math.sin(uv) * du * ddu]
    np.testing.assert_allclose(s[:4], expect, rtol=1e-12)


def test_division_and_exp_like_series():
    t = 0.3
    q = 1.0 / (1.0 - t_jet(t))                 # derivatives k! / (1 - t)^(k+1)
    np.testing.assert_allclose(q.derivatives(), [math.factorial(k) / (1 - t) ** (k + 1) for k in range(J.ORDER)],
                               rtol=1e-12)
    with pytest.raises(ZeroDivisionError):
        J.Jet([1.0]) / J.Jet([0.0, 1.0])


def test_atan2_rate_and_branch():
    t = 1.1
    th = J.atan2(J.sin(t_jet(t)), J.cos(t_jet(t)))   # = t
    np.testing.assert_allclose(th.derivatives()[:4], [t, 1.0, 0.0, 0.0], atol=1e-12)
    th = J.atan2(J.Jet([-1e-3, -1.0]), J.Jet([-1.0]), branch=math.pi)
    assert th.value == pytest.approx(math.pi + 1e-3, abs=1e-9)   # unwrapped next to +pi


def test_diff_shifts_coefficients():
    j = J.Jet.from_derivatives([1.0, 2.0, 3.0, 4.0, 5.0])
    assert j.diff().derivatives()[:4] == pytest.approx([2.0, 3.0, 4.0, 5.0])
