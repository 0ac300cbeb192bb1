"""Classical stability margins of the paper's loop-shaping design, paper §4.5 and (25).

Each channel's loop is L(s) = G(s) K(s) with the hover plant of (17) per axis, G = g / s^2
(g = 1/J for roll, pitch, yaw; 1/m for z, after the T_u decoupling), and K the PI + lead of (25)
(``autopilot.control.loopshaping.design_channel``). From the frequency response:

- gain crossovers (|L| = 1) and their phase margins 180 deg + arg L;
- phase crossovers (arg L = -180 deg mod 360) and, at each, the gain factor 1/|L| that would put
  the loop on the critical point. Where |L| < 1 it is an *upper* gain margin (the gain may grow
  that much); where |L| > 1 a *lower* one (a conditionally stable loop: the gain may shrink only
  that much). A PI + lead on a double integrator has a phase crossover only below the crossover
  frequency (the phase starts at -270 deg, rises above -180 deg through the lead and tends to
  -180 deg from above at high frequency), so its upper gain margin is infinite, as the paper
  states, and its lower one finite; both are reported.
- closed-loop stability from the roots of den_L + num_L.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from params.errors import BadInput


@dataclass(frozen=True)
class Margins:
    name: str
    crossover_hz: float                    #: the (highest) gain crossover
    phase_margin_deg: float
    gain_margin_db: float | None           #: upper; None = infinite
    gain_reduction_margin_db: float | None  #: lower (negative dB); None = none
    phase_crossover_hz: tuple[float, ...]
    closed_loop_poles: np.ndarray
    stable: bool

    def as_dict(self) -> dict:
        return {"name": self.name, "crossover_hz": self.crossover_hz, "phase_margin_deg": self.phase_margin_deg,
                "gain_margin_db": self.gain_margin_db, "gain_reduction_margin_db": self.gain_reduction_margin_db,
                "phase_crossover_hz": list(self.phase_crossover_hz), "stable": self.stable}


def loop_margins(name: str, num: np.ndarray, den: np.ndarray, w_min: float = 1e-3, w_max: float = 1e4,
                 n: int = 20001) -> Margins:
    """Margins of the loop num(s)/den(s) (polynomial coefficients, highest power first)."""
    num = np.atleast_1d(np.asarray(num, float))
    den = np.atleast_1d(np.asarray(den, float))

    def resp(x):
        s = 1j * np.asarray(x, float)
        return np.polyval(num, s) / np.polyval(den, s)
    return response_margins(name, resp, np.roots(np.polyadd(den, num)), w_min, w_max, n)


def state_space_margins(name: str, a: np.ndarray, b: np.ndarray, k: np.ndarray, w_min: float = 1e-3,
                        w_max: float = 1e3, n: int = 20001) -> Margins:
    """Margins of L(s) = -k (sI - a)^-1 b (the loop broken at one input of x' = a x + b u,
    u = k x), evaluated from the state space (no polynomial round-off); poles of a + b k."""
    a, b, k = np.asarray(a, float), np.asarray(b, float).reshape(-1, 1), np.asarray(k, float).reshape(1, -1)
    eye = np.eye(a.shape[0])

    def resp(x):
        ws = np.atleast_1d(np.asarray(x, float))
        out = np.empty(ws.size, complex)
        for o in range(0, ws.size, 1000):       # batched solves, a chunk at a time
            s = 1j * ws[o:o + 1000]
            sol = np.linalg.solve(s[:, None, None] * eye[None] - a[None], np.broadcast_to(b, (s.size,) + b.shape))
            out[o:o + 1000] = -(k @ sol)[:, 0, 0]
        return out if np.ndim(x) else out[0]
    return response_margins(name, resp, np.linalg.eigvals(a + b @ k), w_min, w_max, n)


def response_margins(name: str, resp, poles: np.ndarray, w_min: float, w_max: float, n: int) -> Margins:
    """Margins from a frequency response resp(w) and the closed-loop poles."""
    w = np.logspace(math.log10(w_min), math.log10(w_max), n)
    mag = np.abs(resp(w))
    logmag = np.log(mag)
    gc = [brentq(lambda x: math.log(abs(resp(x))), w[k], w[k + 1], xtol=1e-14)
          for k in np.nonzero(np.sign(logmag[:-1]) != np.sign(logmag[1:]))[0]]
    if not gc:
        raise BadInput(f"channel {name}: no gain crossover in [{w_min:g}, {w_max:g}] rad/s")
    wc = max(gc)
    pm = 180.0 + math.degrees(float(np.angle(resp(wc))))
    pm = ((pm + 180.0) % 360.0) - 180.0
    # phase crossovers: arg L = -180 deg (mod 360) <=> Im L = 0 with Re L < 0
    lw = resp(w)
    pcs = [brentq(lambda x: float(np.imag(resp(x))), w[k], w[k + 1], xtol=1e-14)
           for k in np.nonzero((np.sign(lw.imag[:-1]) != np.sign(lw.imag[1:])) & (lw.real[:-1] < 0.0))[0]]
    upper = [1.0 / abs(resp(x)) for x in pcs if abs(resp(x)) < 1.0]
    lower = [1.0 / abs(resp(x)) for x in pcs if abs(resp(x)) > 1.0]
    return Margins(name, wc / (2.0 * math.pi), pm,
                   None if not upper else 20.0 * math.log10(min(upper)),
                   None if not lower else 20.0 * math.log10(max(lower)),
                   tuple(x / (2.0 * math.pi) for x in pcs), poles, bool(np.all(poles.real < 0.0)))


def design_margins(designs) -> list[Margins]:
    """Margins of each channel of a loop-shaping design (``LoopShaping.designs``): L = (g/s^2) K."""
    out = []
    for d in designs:
        num = d.plant_gain * np.asarray(d.num, float)
        den = np.polymul(np.asarray(d.den, float), [1.0, 0.0, 0.0])
        out.append(loop_margins(d.name, num, den))
    return out
