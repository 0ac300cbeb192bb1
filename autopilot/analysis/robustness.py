"""Robust stability of an ``UncertainLoop`` over frequency: mu bounds, the certified margin,
the mu- and eigenvalue sensitivities and skewed mu, paper §4.5-4.6, (26)-(29), Tables 2-3.

All perturbations are the normalized delta_i (p_i = p_i_bar (1 + sigma delta_i)); a "size" k is
max |delta_i| over the blocks that grow.

- ``mu_sweep``: the D-G upper bound and a direct-search lower bound of mu(M11(jw)) on a grid,
  the peak of the upper bound refined between grid points, k = 1 / peak (stability certified
  for every |delta_i| < k, on the frequency grid), and a destabilizing delta found in the state
  space: the smallest box on which some delta puts a closed-loop eigenvalue on or right of the
  imaginary axis (verified by the eigenvalues of A(delta), ``destabilize``).
- ``mu_sensitivity``: (29), Sen_j = (mu(a M11) - mu(M11)) / Delta p_j, a = 1 + eps on the rows
  of delta_j's block; eps = 0.5 as the paper ("perturbing each normalized parameter with
  delta_i = 0.5", i.e. a 5 % change of the parameter: Delta p_j = eps sigma_c = 0.05); mu is the
  peak over frequency of the upper bound (Remark R2).
- ``eigen_sensitivity``: (26)-(27), the mean over the closed-loop eigenvalues of
  |lambda_i(delta_j = 1) - lambda_i(0)| / Delta p_j with Delta p_j = sigma_c = 0.1 (a 10 %
  change), eigenvalues paired by a minimum-distance assignment.
- ``skewed``: per model of Table 2, Delta_f within +-1 and Delta_v of size k: ``k_stable`` the
  largest k the skewed D-G bound certifies (on the grid, refined around its minimum), and
  ``k_unstable`` the size of a verified destabilizing delta (Delta_f within +-1).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linear_sum_assignment, minimize, minimize_scalar

from autopilot.analysis.lft import UncertainLoop
from autopilot.analysis.mu import MuProblem, mu_lower, real_blocks
from params.errors import BadInput

#: Table 2: the fixed set Delta_f of each model (1-based parameter numbers); the rest vary
PAPER_MODELS = {
    1: (),
    2: (1, 3),
    3: (1, 2, 3, 4),
    4: (1, 2, 3, 4, 6, 11),
    5: (1, 2, 3, 4, 6, 11, 12),
    6: (1, 2, 3, 4, 6, 7, 8, 11, 12),
}
#: Table 3's destabilizing perturbation size per model
PAPER_TABLE3_K = {1: 2.90, 2: 2.90, 3: 2.90, 4: 3.33, 5: 3.93, 6: 6.14}


def default_frequencies(n: int = 16, w_min: float = 0.3, w_max: float = 60.0) -> np.ndarray:
    """rad/s: 0 and n log-spaced from w_min to w_max (the loops cross over at 1.6 (z), 2.5 (yaw)
    and 12.8 (roll, pitch) rad/s). Zero is on the grid on purpose: real mu is discontinuous in
    frequency, and a real closed-loop eigenvalue through the origin (det A(delta) = 0, the
    crossing of the paper's Table 3 perturbations) is seen only at w = 0 exactly."""
    return np.concatenate([[0.0], np.logspace(math.log10(w_min), math.log10(w_max), n)])


def _neighbours(freqs: np.ndarray, j: int) -> tuple[float, float] | None:
    """The bracket around grid point j for a refinement on log w (None at w = 0)."""
    if freqs[j] <= 0.0:
        return None
    lo = freqs[j - 1] if j > 0 and freqs[j - 1] > 0.0 else freqs[j] / 1.5
    hi = freqs[j + 1] if j + 1 < len(freqs) else freqs[j] * 1.5
    return float(lo), float(hi)


def spectral_abscissa(a: np.ndarray) -> tuple[float, complex]:
    ev = np.linalg.eigvals(a)
    k = int(np.argmax(ev.real))
    return float(ev[k].real), complex(ev[k])


@dataclass(frozen=True)
class Destabilizing:
    k: float                    #: max |delta_i| over the varying parameters
    delta: np.ndarray           #: the 13 (or n) normalized perturbations
    eig: complex                #: the closed-loop eigenvalue with the largest real part at delta (>= 0)


def destabilize(loop: UncertainLoop, varying: np.ndarray, seed: np.ndarray, k_seed: float,
                k_max: float = math.inf) -> Destabilizing | None:
    """The smallest k (locally) for which some delta with |delta_f| <= 1 and |delta_v| <= k has a
    closed-loop eigenvalue with Re >= 0: SLSQP on (y, k), delta = (y_f, k y_v), |y| <= 1, from a
    seed delta (a frequency-domain lower bound's, nearly marginal), then pushed out along delta_v
    until the verified spectral abscissa is >= 0. None if no seed destabilizes."""
    var = np.asarray(varying, bool)
    npar = var.size

    def delta_of(z):
        y, k = z[:npar], z[npar]
        return np.where(var, k * y, y)

    def alpha(z):
        return spectral_abscissa(loop.a_of(delta_of(z)))[0]

    k0 = max(float(np.max(np.abs(seed[var]))), 1e-9)
    y0 = np.where(var, seed / k0, np.clip(seed, -1.0, 1.0))
    z0 = np.concatenate([np.clip(y0, -1.0, 1.0), [k0]])
    best = z0
    try:
        r = minimize(lambda z: z[npar], z0, method="SLSQP",
                     constraints=[{"type": "ineq", "fun": alpha}],
                     bounds=[(-1.0, 1.0)] * npar + [(0.0, min(10.0 * max(k_seed, k0), k_max))],
                     options={"maxiter": 100, "ftol": 1e-10})
        if np.all(np.isfinite(r.x)) and alpha(r.x) > -1e-6 and r.x[npar] <= k0 * 1.5:
            best = r.x
    except (ValueError, np.linalg.LinAlgError):
        pass
    # push delta_v outwards (y fixed) until the closed loop is verifiably not stable
    y, k = best[:npar], best[npar]
    for step in range(200):
        if k > k_max:
            return None
        d = np.where(var, k * y, y)
        a, ev = spectral_abscissa(loop.a_of(d))
        if a >= 0.0:
            return Destabilizing(float(np.max(np.abs(d[var]))), d, ev)
        k *= 1.0 + 1e-7 * 2 ** min(step, 30)
    return None


def vertex_scan(loop: UncertainLoop, varying: np.ndarray, k: float, chunk: int = 4096):
    """The vertex of the box (|delta_f| = 1, |delta_v| = k) with the largest closed-loop spectral
    abscissa: (alpha, delta). Worst cases of real parametric uncertainty sit on vertices more
    often than not (Table 3's mostly do); the 2^13 closed loops of the tandem are scanned in chunks."""
    var = np.asarray(varying, bool)
    npar = var.size
    if npar > 16:
        raise ValueError(f"{npar} parameters: 2^{npar} vertices is too many to scan")
    signs = ((np.arange(2 ** npar)[:, None] >> np.arange(npar)[None, :]) & 1) * 2.0 - 1.0
    scale = np.where(var, k, 1.0)
    best = (-np.inf, None)
    for o in range(0, len(signs), chunk):
        d = signs[o:o + chunk] * scale[None, :]
        ev = np.linalg.eigvals(loop.a_batch(d))
        a = ev.real.max(axis=1)
        i = int(np.argmax(a))
        if a[i] > best[0]:
            best = (float(a[i]), d[i].copy())
    return best


def smallest_destabilizing(loop: UncertainLoop, varying: np.ndarray, k_lo: float, seeds=(), rel_tol: float = 2e-3,
                           k_max: float = math.inf, below: float = 1.0) -> Destabilizing | None:
    """A destabilizing delta of small size: bisection on k for a destabilizing vertex (from k_lo,
    a certified size: nothing smaller destabilizes; from ``below`` k_lo when ``below`` < 1), then
    ``destabilize`` from that vertex and from the frequency-domain ``seeds``; the smallest verified one."""
    var = np.asarray(varying, bool)
    k_hi, d_hi = None, None
    if below < 1.0:
        # k_lo is a grid's certificate, which a narrow peak between its frequencies can undercut:
        # the scan starts below it and climbs in finer steps
        k, step = min(below * k_lo, k_max), 1.1
        k_lo = 0.5 * k
    else:
        k, step = min(k_lo * 1.05, k_max), 1.25
    for _ in range(40):
        a, d = vertex_scan(loop, var, k)
        if a >= 0.0:
            k_hi, d_hi = k, d
            break
        if k >= k_max:
            break
        k_lo, k = k, min(k * step, k_max)
    cands = []
    if k_hi is not None:
        while k_hi - k_lo > rel_tol * k_hi:
            mid = 0.5 * (k_lo + k_hi)
            a, d = vertex_scan(loop, var, mid)
            if a >= 0.0:
                k_hi, d_hi = mid, d
            else:
                k_lo = mid
        cands.append(destabilize(loop, var, d_hi, k_hi, k_max))
    for sd in seeds:
        if float(np.max(np.abs(sd[var]))) < k_max:
            cands.append(destabilize(loop, var, sd, float(np.max(np.abs(sd[var]))), k_max))
    cands = [c for c in cands if c is not None]
    return min(cands, key=lambda c: c.k) if cands else None


@dataclass
class MuSweep:
    freqs: np.ndarray           #: rad/s
    upper: np.ndarray
    lower: np.ndarray           #: 0 where the search found no singular Delta
    peak_upper: float
    peak_freq: float            #: rad/s
    k_certified: float          #: 1 / peak_upper
    destabilizing: Destabilizing | None
    seconds: float
    x_peak: np.ndarray = field(repr=False, default=None)


def _refine_peak(fun, w_lo: float, w_hi: float, xtol: float = 0.01):
    """Maximize fun(w) over [w_lo, w_hi] (bounded golden section on log w)."""
    r = minimize_scalar(lambda lw: -fun(math.exp(lw)), bounds=(math.log(w_lo), math.log(w_hi)), method="bounded",
                        options={"xatol": xtol})
    return math.exp(r.x), -r.fun


def _local_maxima(ups: np.ndarray, n: int, within: float = 0.9) -> list[int]:
    """The grid indices of the ``n`` largest local maxima of ``ups`` (ends included), largest first,
    those at least ``within`` of the largest (the others' neighbourhoods hide no peak above it
    unless the peak is over 10 % above its grid points: the grid's spacing is chosen for that)."""
    idx = [j for j in range(len(ups))
           if (j == 0 or ups[j] >= ups[j - 1]) and (j + 1 == len(ups) or ups[j] >= ups[j + 1])]
    top = float(np.max(ups))
    return [j for j in sorted(idx, key=lambda j: -ups[j])[:n] if ups[j] >= within * top]


def _grid_bounds(loop: UncertainLoop, freqs, pr: MuProblem, loose: MuProblem | None, refine: int, tick):
    """(the upper bounds on the grid, their values): each warm-started from the last, by ``loose``
    if given and then again by ``pr`` at the grid's maximum and the local maxima to refine (until
    the maximum is one of ``pr``'s)."""
    pg = pr if loose is None else loose
    sols = []
    for w in freqs:
        sols.append(pg.upper(loop.m11(w), warm=sols[-1] if sols else None))
        tick()
    ups = np.array([u.value for u in sols])
    if loose is not None:
        tight: set[int] = set()
        while True:
            todo = ({int(np.argmax(ups))} | set(_local_maxima(ups, refine))) - tight
            if not todo:
                break
            for j in todo:
                sols[j] = pr.upper(loop.m11(freqs[j]), warm=sols[j])
                ups[j] = sols[j].value
            tight |= todo
    return sols, ups


def mu_sweep(loop: UncertainLoop, freqs: np.ndarray, rng: np.random.Generator, lower: bool = True,
             tol: float = 1e-3, k_max: float = math.inf, progress: Callable[[], None] | None = None,
             refine: int = 1, lower_starts: int = 6, vertex_tol: float = 2e-3,
             grid_tol: float | None = None, vertex_below: float = 1.0) -> MuSweep:
    """``k_max``: the largest size that still means a physical parameter set (1/sigma for
    p = p_bar (1 + sigma delta) > 0): no destabilizing delta is sought beyond it. ``progress``
    is called after each grid frequency's upper bound, and after each lower bound (``lower``):
    ``len(freqs) * (2 if lower else 1)`` calls. ``refine``: how many of the grid's local maxima
    (largest first) are refined between their neighbours (the upper bound can have narrow peaks
    a coarse grid steps over; 1: the grid's maximum only). ``lower_starts``: the random starts of
    the lower bound at the peak that seeds the destabilizing delta (the vertex scan seeds one too);
    ``vertex_tol``: the relative width the vertex scan's bisection stops at (the state-space search
    then shrinks the delta it found); ``grid_tol``: a looser tolerance for the grid's bounds (they
    only locate the peaks: the local maxima refined and the grid's maximum are bounded again at
    ``tol``, so the peak and k are never a looser bound's; the other grid values stay looser upper
    bounds); ``vertex_below``: the vertex scan starts at this fraction of 1/peak (< 1: a narrow peak
    the grid stepped over is found through the delta, whose crossing frequency is then certified)."""
    tick = progress or (lambda: None)
    t0 = time.perf_counter()
    worst = float(np.max(np.linalg.eigvals(loop.a0).real))
    if worst >= 0.0:
        # mu measures how far the loop is from instability; a loop unstable at delta = 0 has k = 0
        raise BadInput(f"the nominal closed loop is unstable (an eigenvalue with real part {worst:+.3g} 1/s): "
                       "no robustness margin to measure")
    blocks = real_blocks(loop.sizes)
    pr = MuProblem(blocks, tol=tol)
    sols, ups = _grid_bounds(loop, freqs, pr, None if grid_tol is None else MuProblem(blocks, tol=grid_tol),
                             refine, tick)
    i = int(np.argmax(ups))
    w_pk, v_pk = float(freqs[i]), float(ups[i])
    for j in _local_maxima(ups, refine):
        br = _neighbours(np.asarray(freqs, float), j)
        if br is not None:
            w_r, v_r = _refine_peak(lambda w, j=j: pr.upper(loop.m11(w), warm=sols[j]).value, *br)
            if v_r > v_pk:
                w_pk, v_pk = w_r, v_r
    # a destabilizing delta: the frequency-domain lower bound at the peak, made marginal in the
    # state space
    des = None
    if v_pk > 0.0 and 1.0 / v_pk < k_max:
        lb = mu_lower(loop.m11(w_pk), blocks, rng, upper=v_pk, n_starts=lower_starts)
        seeds = [] if lb.delta is None else [_deltas_from_matrix(lb.delta, loop.sizes)]
        des = smallest_destabilizing(loop, np.ones(len(loop.sizes), bool), 1.0 / v_pk, seeds, rel_tol=vertex_tol,
                                     k_max=k_max, below=vertex_below)
        if des is not None:
            # certify the crossing frequency of the delta found as well (the grid may miss it)
            w_c = abs(des.eig.imag)
            v_c = pr.upper(loop.m11(w_c), warm=sols[i]).value
            if v_c > v_pk:
                w_pk, v_pk = w_c, v_c
    lows = np.zeros(len(freqs))
    if lower:
        prev = None
        for j, w in enumerate(freqs):      # continuation: each search also starts from the last Delta
            lb = mu_lower(loop.m11(w), blocks, rng, upper=ups[j], n_starts=3, seed_delta=prev)
            lows[j] = lb.value
            prev = lb.delta if lb.delta is not None else prev
            tick()
    freqs = np.asarray(freqs, float)
    if des is not None and abs(des.eig.imag) not in freqs:
        # the crossing frequency of the destabilizing delta joins the table: there mu >= 1/k exactly
        w_c = abs(des.eig.imag)
        k = int(np.searchsorted(freqs, w_c))
        freqs = np.insert(freqs, k, w_c)
        ups = np.insert(ups, k, pr.upper(loop.m11(w_c), warm=sols[i]).value)
        lows = np.insert(lows, k, 1.0 / des.k)
    return MuSweep(freqs, ups, lows, float(v_pk), float(w_pk),
                   1.0 / float(v_pk) if v_pk > 0.0 else math.inf, des,
                   time.perf_counter() - t0)


def _deltas_from_matrix(dlt: np.ndarray, sizes) -> np.ndarray:
    offs = np.cumsum([0] + list(sizes))
    return np.array([float(np.real(dlt[o, o])) for o in offs[:-1]])


def peak_mu(loop: UncertainLoop, w_guess: float, w_lo: float, w_hi: float, tol: float = 1e-3) -> tuple[float, float]:
    """(peak of the upper bound, its frequency) in [w_lo, w_hi], refined from w_guess."""
    pr = MuProblem(real_blocks(loop.sizes), tol=tol)
    state = {"warm": None}

    def f(w):
        up = pr.upper(loop.m11(w), warm=state["warm"])
        state["warm"] = up
        return up.value
    v_g = f(w_guess)
    if w_guess <= 0.0:
        return v_g, w_guess
    w, v = _refine_peak(f, w_lo, w_hi)
    return (v, w) if v >= v_g else (v_g, w_guess)


def mu_sensitivity(loop: UncertainLoop, sweep: MuSweep, sigma_c: float, eps: float = 0.5,
                   progress: Callable[[], None] | None = None) -> tuple[np.ndarray, float]:
    """(29) for each parameter; returns (Sen_j, Delta p_j). ``progress``: called per parameter."""
    dp = eps * sigma_c
    w_lo, w_hi = max(sweep.peak_freq / 1.6, 1e-3), max(sweep.peak_freq * 1.6, 2e-3)
    out = []
    for j in range(len(loop.sizes)):
        a = np.ones(len(loop.sizes))
        a[j] = 1.0 + eps
        v, _ = peak_mu(loop.scaled(a), sweep.peak_freq, w_lo, w_hi)
        out.append((v - sweep.peak_upper) / dp)
        if progress is not None:
            progress()
    return np.array(out), dp


def eigen_sensitivity(loop: UncertainLoop, sigma_c: float, delta: float = 1.0) -> tuple[np.ndarray, float]:
    """(26)-(27) for each parameter; returns (Sen_j, Delta p_j = delta sigma_c)."""
    npar = len(loop.sizes)
    lam0 = np.linalg.eigvals(loop.a_of(np.zeros(npar)))
    dp = delta * sigma_c
    out = []
    for j in range(npar):
        d = np.zeros(npar)
        d[j] = delta
        lam = np.linalg.eigvals(loop.a_of(d))
        cost = np.abs(lam0[:, None] - lam[None, :])
        r, c = linear_sum_assignment(cost)
        out.append(float(np.mean(cost[r, c])) / dp)
    return np.array(out), dp


@dataclass
class SkewedResult:
    model: int
    fixed: tuple[int, ...]           #: 1-based parameter numbers in Delta_f
    varying: tuple[int, ...]
    k_stable: float
    k_stable_freq: float             #: rad/s where the certified size is smallest
    destabilizing: Destabilizing | None
    seconds: float

    @property
    def k_unstable(self) -> float | None:
        return None if self.destabilizing is None else self.destabilizing.k


def plain_grid(loop: UncertainLoop, freqs: np.ndarray, tol: float = 1e-3) -> list:
    """The plain upper bound (``UpperBound``) at each grid frequency: the skewed bounds start there."""
    pr = MuProblem(real_blocks(loop.sizes), tol=tol)
    sols = []
    for w in freqs:
        sols.append(pr.upper(loop.m11(w), warm=sols[-1] if sols else None))
    return sols


def skewed_varying(npar: int, fixed: tuple[int, ...]) -> np.ndarray:
    """The mask of the varying parameters of a Table 2 model (``fixed``: 1-based numbers)."""
    var = np.ones(npar, bool)
    var[[i - 1 for i in fixed]] = False
    return var


def skewed_at(loop: UncertainLoop, fixed: tuple[int, ...], freqs: np.ndarray, plain: list, js,
              k_check: float | None = None, tol: float = 1e-3) -> list:
    """The skewed bound's ``(k, (D, G))`` of a model at the grid frequencies ``js`` (indices):
    full bounds, or with ``k_check`` stopped as soon as some k > k_check is certified. Each
    frequency is independent of the others (no warm start crosses them): the grid of a model
    can be split among worker processes (``sim.inprocess.analysis.skewed_analysis``)."""
    var = skewed_varying(len(loop.sizes), fixed)
    pr = MuProblem(real_blocks(loop.sizes), tol=tol)
    return [pr.skewed(loop.m11(freqs[j]), var, plain[j], k_check=k_check) for j in js]


def skewed_first(plain: list, n_full: int = 3) -> tuple[list, list]:
    """(the grid indices whose skewed bound is computed in full first: the ``n_full`` where the
    plain mu is largest, the rest), the split of :func:`skewed_model`."""
    order = [int(j) for j in np.argsort(-np.array([p.value for p in plain]))]
    return order[:n_full], order[n_full:]


def skewed_model(loop: UncertainLoop, model: int, fixed: tuple[int, ...], freqs: np.ndarray, plain: list,
                 rng: np.random.Generator, tol: float = 1e-3) -> SkewedResult:
    """Table 2 model ``model`` (``fixed``: 1-based numbers in Delta_f), in one process: the
    grid (:func:`skewed_grid`) then the refinement and the destabilizing delta
    (:func:`skewed_finish`)."""
    t0 = time.perf_counter()
    full, rest = skewed_first(plain)
    ks, warm = skewed_grid(lambda js, k_check=None: skewed_at(loop, fixed, freqs, plain, js, k_check, tol),
                           full, rest)
    res = skewed_finish(loop, model, fixed, freqs, plain, ks, warm, rng, tol)
    res.seconds = time.perf_counter() - t0
    return res


def skewed_grid(bounds, full: list, rest: list) -> tuple[np.ndarray, tuple]:
    """(k at each grid frequency, the (D, G) where k is smallest): full bounds at ``full``, the
    ``rest`` certified at the smallest of those (k_check), and the full bound again wherever a
    check finds a smaller k. ``bounds(js, k_check=None)`` computes a list of grid points (in
    this process, or in a pool's workers). The smallest k and its (D, G) are always a full
    bound's: the same whatever the split."""
    n = len(full) + len(rest)
    ks = np.full(n, np.inf)
    xs: dict[int, tuple] = {}
    for j, (k, x) in zip(full, bounds(full)):
        ks[j], xs[j] = k, x
    k_min = float(np.min(ks[full]))
    for j, (k, _) in zip(rest, bounds(rest, k_check=k_min)):
        ks[j] = k
    again = [j for j in rest if ks[j] < k_min]
    for j, (k, x) in zip(again, bounds(again) if again else []):
        ks[j], xs[j] = k, x
    return ks, xs[int(np.argmin(ks))]


def skewed_finish(loop: UncertainLoop, model: int, fixed: tuple[int, ...], freqs: np.ndarray, plain: list,
                  ks: np.ndarray, warm: tuple, rng: np.random.Generator, tol: float = 1e-3) -> SkewedResult:
    """A model's result from its grid (``ks``, and ``warm``: the (D, G) at the smallest): the
    certified size refined between the neighbours of the grid's minimum, the frequency-domain
    skewed lower bound there made a destabilizing delta in the state space, and the crossing
    frequency of that delta certified too."""
    t0 = time.perf_counter()
    npar = len(loop.sizes)
    var = skewed_varying(npar, fixed)
    blocks = real_blocks(loop.sizes)
    pr = MuProblem(blocks, tol=tol)
    j = int(np.argmin(ks))
    state = {"warm": warm}

    plain_pr = MuProblem(blocks, tol=tol)

    def kf(w):
        m = loop.m11(w)
        up = plain_pr.upper(m, warm=plain[j])          # the start must certify k = 1 at this very w
        k, x = pr.skewed(m, var, up, warm=state["warm"])
        state["warm"] = x
        return k
    k_stable, w_st = float(ks[j]), float(freqs[j])
    br = _neighbours(np.asarray(freqs, float), j)
    if br is not None:
        r = minimize_scalar(lambda lw: kf(math.exp(lw)), bounds=(math.log(br[0]), math.log(br[1])), method="bounded",
                            options={"xatol": 0.01})
        if r.fun < k_stable:
            k_stable, w_st = float(r.fun), math.exp(r.x)
    # a destabilizing delta: the frequency-domain skewed lower bound at that frequency, made
    # marginal (and then just unstable) in the state space
    lb = mu_lower(loop.m11(w_st), blocks, rng, upper=1.0 / k_stable, varying=var, n_starts=6)
    seeds = [] if lb.delta is None else [_deltas_from_matrix(lb.delta, loop.sizes)]
    des = smallest_destabilizing(loop, var, k_stable, seeds)
    if des is not None:
        # the crossing frequency of the delta found must be certified too: a grid can step over
        # it (at w_c a singular Delta of size k_unstable exists, so there k* <= k_unstable)
        w_c = abs(des.eig.imag)
        k_c = kf(w_c)
        if k_c < k_stable:
            k_stable, w_st = k_c, w_c
    return SkewedResult(model, tuple(fixed), tuple(i + 1 for i in range(npar) if var[i]), k_stable, w_st, des,
                        time.perf_counter() - t0)
