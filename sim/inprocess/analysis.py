"""Runners of the paper's robustness analysis (§4) for ``tiltsitl analyze``: they build the
uncertain loop of an airframe, run the maths of ``autopilot.analysis`` (pure functions) and
return the figures as data (JSON-ready dicts); the command line only prints, writes and plots.

Tandem: the paper's 13 uncertain parameters (``autopilot.analysis.uncertain``); tilt-arm: its
inertia (and optionally mass) with a static law linearized at hover
(``autopilot.analysis.tiltarm_robust``).
"""

from __future__ import annotations

import functools
import time
from concurrent.futures import ProcessPoolExecutor, as_completed

import numpy as np

from params import BadInput, load_airframe
from sim.progress import Progress

PARAM_SYMBOLS = ("I_xx", "I_yy", "I_zz", "m", "k_fs", "l_s", "w_eq2", "w_eq4", "k_ds", "k_fb", "l_b", "l_sh", "k_db")
#: the paper's ranking of the mu-sensitivities (§4.5): the six most important parameters
PAPER_MU_TOP6 = (5, 6, 7, 8, 9, 12)
#: default relative uncertainty sigma_c: the paper's 10 % for the tandem, thesis §4.2's 20 % of
#: the tilt-arm's inertia
DEFAULT_SIGMA = {"tandem": 0.1, "tiltarm": 0.2}


class NotATandemError(BadInput):
    """Table 2's models are defined on the tandem's 13 parameters only."""


def single_thread():
    """One BLAS thread in a worker process: two workers with OpenBLAS's own threads each would
    oversubscribe the two cores (on one process alone the default threads are as fast:
    bench/mu.py measures both)."""
    from threadpoolctl import threadpool_limits
    return threadpool_limits(1)


def is_tandem(af) -> bool:
    return af.n_rotors == 4 and list(af.tilting_rotors) == [1, 3]


def uncertain_loop(airframe: str, sigma: float | None = None, controller: str | None = None, exact: bool = False,
                   mass: bool = False, lag: bool = True):
    """(UncertainLoop, a description dict, parameter names) of the airframe: the tandem's 13
    parameters (first-order or ``exact``), or the tilt-arm's inertia (and ``mass``) with
    ``controller`` (default geometric) linearized at hover, with or without the motor ``lag``."""
    af = load_airframe(airframe)
    if is_tandem(af):
        sigma = sigma or DEFAULT_SIGMA["tandem"]
        from autopilot.analysis.uncertain import UncertainTandem
        ut = UncertainTandem.from_airframe(af, sigma_c=sigma)
        lp = ut.loop(exact=exact)
        return lp, {"airframe": af.name, "controller": "loopshaping", "sigma_c": sigma,
                    "form": "exact" if exact else "first-order (Remark R1)"}, PARAM_SYMBOLS
    from autopilot.analysis.tiltarm_robust import uncertain_hover_loop
    sigma = sigma or DEFAULT_SIGMA["tiltarm"]
    lp, names = uncertain_hover_loop(af, controller or "geometric", sigma, mass=mass, lag=lag)
    return lp, {"airframe": af.name, "controller": controller or "geometric", "sigma_c": sigma,
                "form": "exact (inertia" + (" and mass" if mass else "") + " through (20))"
                        + (", motor lag on the wrench" if lag else ", ideal actuators")}, names


# ---------------------------------------------------------------------------------------------


def uncertain_model_check(ut, samples: int, rng: np.random.Generator) -> dict:
    """The LFTs (23) of the first-order and exact forms against the directly built closed loop at
    ``samples`` random delta (drawn from ``rng``): ``forms`` (per form: block sizes, channels,
    largest relative difference of A, largest eigenvalue difference), and the two forms' gap at
    delta_5 = 1 alone (``gap_single``) and at every delta = 1 (``gap_all``)."""
    from scipy.optimize import linear_sum_assignment

    forms = []
    for exact in (False, True):
        lp = ut.loop(exact)
        worst_a = worst_eig = 0.0
        for _ in range(samples):
            d = rng.uniform(-1.0, 1.0, 13)
            a_direct = ut.closed_loop(d, exact)
            a_lft = lp.a_of(d)
            worst_a = max(worst_a, float(np.abs(a_direct - a_lft).max() / np.abs(a_direct).max()))
            e1, e2 = np.linalg.eigvals(a_direct), np.linalg.eigvals(a_lft)
            c = np.abs(e1[:, None] - e2[None, :])
            r, cc = linear_sum_assignment(c)
            worst_eig = max(worst_eig, float(c[r, cc].max()))
        forms.append({"form": "exact" if exact else "first-order", "block_sizes": list(lp.sizes),
                      "n_channels": int(sum(lp.sizes)), "samples": samples, "max_rel_diff_A": worst_a,
                      "max_eig_diff": worst_eig})
    d = np.zeros(13)
    d[4] = 1.0
    gap = float(np.abs(ut.closed_loop(d, True) - ut.closed_loop(d, False)).max())
    gap_all = float(np.abs(ut.closed_loop(np.ones(13), True) - ut.closed_loop(np.ones(13), False)).max())
    return {"forms": forms, "gap_single": gap, "gap_all": gap_all}


def mu_analysis(lp, desc: dict, names, points: int, w_min: float, w_max: float, seed: int, lower: bool = True,
                progress: bool = True):
    """The mu sweep of M11(jw) and its figures: (JSON-ready dict, the ``MuSweep``); progress on
    stderr (``sim.progress``)."""
    from autopilot.analysis.robustness import default_frequencies, mu_sweep

    freqs = default_frequencies(points, w_min, w_max)
    with Progress("mu sweep", len(freqs) * (2 if lower else 1), "bound", enabled=progress) as bar:
        sw = mu_sweep(lp, freqs, np.random.default_rng(seed), lower=lower, k_max=(1.0 - 1e-9) / desc["sigma_c"],
                      progress=bar.update)
    des = sw.destabilizing
    doc = dict(desc, parameters=list(names), block_sizes=list(lp.sizes),
               frequencies_rad_s=sw.freqs.tolist(), upper=sw.upper.tolist(), lower=sw.lower.tolist(),
               peak_upper=sw.peak_upper, peak_frequency_rad_s=sw.peak_freq, k_certified=sw.k_certified,
               k_unstable=None if des is None else des.k, mu_lower_peak=None if des is None else 1.0 / des.k,
               delta=None if des is None else des.delta.tolist(),
               eig_at_delta=None if des is None else [des.eig.real, des.eig.imag], seconds=sw.seconds)
    return doc, sw


def sensitivity_analysis(lp, desc: dict, names, points: int, seed: int, eps: float, progress: bool = True) -> dict:
    """mu-sensitivities (29) and eigenvalue sensitivities (26)-(27), their rankings (1-based) and,
    for the 13 tandem parameters, the six most important by mu beside the paper's."""
    from autopilot.analysis.robustness import default_frequencies, eigen_sensitivity, mu_sensitivity, mu_sweep

    t0 = time.perf_counter()
    freqs = default_frequencies(points)
    with Progress("mu sensitivity", len(freqs) + len(lp.sizes), "step", enabled=progress) as bar:
        sw = mu_sweep(lp, freqs, np.random.default_rng(seed), lower=False, progress=bar.update)
        sen_mu, dp_mu = mu_sensitivity(lp, sw, desc["sigma_c"], eps=eps, progress=bar.update)
    sen_eig, dp_eig = eigen_sensitivity(lp, desc["sigma_c"])
    secs = time.perf_counter() - t0
    rank_mu = [int(i) + 1 for i in np.argsort(-sen_mu)]
    rank_eig = [int(i) + 1 for i in np.argsort(-sen_eig)]
    doc = dict(desc, parameters=list(names), eps=eps, delta_p_mu=dp_mu, delta_p_eig=dp_eig,
               mu_peak=sw.peak_upper, mu_sensitivity=sen_mu.tolist(), eigenvalue_sensitivity=sen_eig.tolist(),
               ranking_mu=rank_mu, ranking_eigenvalue=rank_eig, seconds=secs)
    if len(names) == 13:
        doc["paper_top6_mu"] = list(PAPER_MU_TOP6)
        doc["top6_mu"] = sorted(rank_mu[:6])
    return doc


# ---------------------------------------------------------------------------------------------


@functools.lru_cache(maxsize=4)
def _tandem_loop(airframe: str, sigma: float, exact: bool):
    """The uncertain loop, built once per worker process (every task of a run needs the same)."""
    from autopilot.analysis.uncertain import UncertainTandem
    return UncertainTandem.from_airframe(load_airframe(airframe), sigma_c=sigma).loop(exact)


def _plain_worker(job):
    """The plain upper bound on a chunk of the grid, in a worker process."""
    airframe, sigma, exact, freqs = job
    from autopilot.analysis.robustness import plain_grid
    with single_thread():
        return plain_grid(_tandem_loop(airframe, sigma, exact), np.asarray(freqs))


def _grid_worker(job):
    """A model's skewed bound at some grid frequencies, in a worker process."""
    airframe, sigma, exact, freqs, plain, fixed, js, k_check = job
    from autopilot.analysis.robustness import skewed_at
    with single_thread():
        return skewed_at(_tandem_loop(airframe, sigma, exact), fixed, np.asarray(freqs), plain, js, k_check)


def _finish_worker(job):
    """A model's refinement and destabilizing delta from its grid, in a worker process."""
    airframe, sigma, exact, freqs, plain, model, fixed, ks, warm, seed = job
    from autopilot.analysis.robustness import skewed_finish
    with single_thread():
        return skewed_finish(_tandem_loop(airframe, sigma, exact), model, fixed, np.asarray(freqs), plain, ks, warm,
                             np.random.default_rng([seed, model]))


def _skewed_row(r) -> dict:
    from autopilot.analysis.robustness import PAPER_TABLE3_K

    des = r.destabilizing
    return {"model": r.model, "fixed": list(r.fixed), "varying": list(r.varying), "k_stable": r.k_stable,
            "k_stable_frequency_rad_s": r.k_stable_freq,
            "k_unstable": None if des is None else des.k,
            "delta": None if des is None else des.delta.tolist(),
            "eig_at_delta": None if des is None else [des.eig.real, des.eig.imag],
            "verified": des is not None and des.eig.real >= 0.0,        # the delta destabilizes: Re lambda >= 0
            "paper_k": PAPER_TABLE3_K[r.model], "seconds": r.seconds}


def _gather(ex, fn, jobs: list, bar) -> list:
    """``fn`` over ``jobs`` on the pool, the results in job order, ``bar`` ticked as each ends."""
    futures = [ex.submit(fn, j) for j in jobs]
    for _ in as_completed(futures):
        bar.update()
    return [f.result() for f in futures]


#: the plain bound's grid is cut into this many runs of frequencies, whatever the number of
#: workers: each run warm-starts frequency to frequency, so the cut moves the bounds within their
#: tolerance, and a fixed cut gives the same figures with ``--jobs 1`` as with 2 or more
PLAIN_CHUNKS = 4


def _plain_on_pool(ex, airframe: str, sigma: float, exact: bool, freqs: np.ndarray, bar) -> list:
    """The plain bound on the grid (shared by the six models), in :data:`PLAIN_CHUNKS` tasks."""
    chunks = [c for c in np.array_split(freqs, PLAIN_CHUNKS) if len(c)]
    return [p for part in _gather(ex, _plain_worker, [(airframe, sigma, exact, c.tolist()) for c in chunks], bar)
            for p in part]


def _grids_on_pool(ex, common: tuple, bar) -> tuple[dict, dict, float]:
    """Every model's grid (``robustness.skewed_grid``) with each grid frequency a task of its
    own, all models' tasks in the pool at once: the workers share many short tasks instead of
    six long ones (one per model). Returns, per model, k on the grid and the (D,
    G) at its smallest, and the phase's wall seconds."""
    from autopilot.analysis.robustness import PAPER_MODELS, skewed_first, skewed_grid

    airframe, sigma, exact, freqs, plain = common
    full, rest = skewed_first(plain)
    t0 = time.perf_counter()
    # the full bounds of every model first (their minimum is each model's k_check), then the checks
    first = {m: [ex.submit(_grid_worker, (*common, f, [j], None)) for j in full] for m, f in PAPER_MODELS.items()}
    _tick(first, bar)
    k_min = {m: min(fu.result()[0][0] for fu in fus) for m, fus in first.items()}
    checks = {m: [ex.submit(_grid_worker, (*common, f, [j], k_min[m])) for j in rest] for m, f in PAPER_MODELS.items()}
    _tick(checks, bar)
    ks, warm = {}, {}
    for m, f in PAPER_MODELS.items():
        done = {j: fu.result()[0] for j, fu in zip(full, first[m])}
        done.update({j: fu.result()[0] for j, fu in zip(rest, checks[m])})

        def bounds(js, k_check=None, m=m, f=f, done=done):
            if js and all(j in done for j in js) and (k_check is None) == all(j in full for j in js):
                return [done[j] for j in js]
            return [p for fu in [ex.submit(_grid_worker, (*common, f, list(js), k_check))] for p in fu.result()]
        ks[m], warm[m] = skewed_grid(bounds, full, rest)
    return ks, warm, time.perf_counter() - t0


def _tick(futures: dict, bar) -> None:
    """Tick ``bar`` as each of the models' futures ends."""
    for _ in as_completed([fu for fus in futures.values() for fu in fus]):
        bar.update()


def skewed_analysis(airframe: str, sigma: float | None, exact: bool, points: int, jobs: int, seed: int,
                    progress: bool = True) -> dict:
    """Skewed mu of Table 2's six models on the tandem, in ``jobs`` worker processes: per model
    k_stable (certified), a destabilizing delta of size k_unstable and whether the closed-loop
    eigenvalues verify it (``models``); ``ok`` if every delta is verified."""
    from autopilot.analysis.robustness import PAPER_MODELS, default_frequencies

    sigma = sigma or DEFAULT_SIGMA["tandem"]
    if not is_tandem(load_airframe(airframe)):
        raise NotATandemError(f"skewed: Table 2's models are the tandem's 13 parameters; {airframe!r} is not a tandem")
    t0 = time.perf_counter()
    freqs = default_frequencies(points)
    workers = max(1, jobs)
    n_tasks = PLAIN_CHUNKS + len(PAPER_MODELS) * (len(freqs) + 1)
    with ProcessPoolExecutor(max_workers=workers) as ex, \
            Progress("skewed mu", n_tasks, "task", enabled=progress) as bar:
        plain = _plain_on_pool(ex, airframe, sigma, exact, freqs, bar)
        worst = max(range(len(plain)), key=lambda j: plain[j].value)
        if not plain[worst].value < 1.0:        # the skewed bounds start from a certified unit box
            raise BadInput(f"with sigma {sigma:g} the plain mu bound is {plain[worst].value:.4g} >= 1 at "
                           f"w = {freqs[worst]:.4g} rad/s: the unit box is not certified, so there is no "
                           "skewed bound to compute; choose a smaller --sigma")
        t_plain = time.perf_counter() - t0
        ks, warm, t_grid = _grids_on_pool(ex, (airframe, sigma, exact, freqs.tolist(), plain), bar)
        fjobs = [(airframe, sigma, exact, freqs.tolist(), plain, m, f, ks[m], warm[m], seed)
                 for m, f in PAPER_MODELS.items()]
        results = _gather(ex, _finish_worker, fjobs, bar)
    total = time.perf_counter() - t0
    for r in results:
        r.seconds += t_grid / len(results)      # the grids ran interleaved: each model its share
    rows = [_skewed_row(r) for r in results]
    unverified = [row["model"] for row in rows if not row["verified"]]
    return {"form": "exact" if exact else "first-order (Remark R1)", "sigma_c": sigma, "models": rows,
            "seconds": total, "plain_seconds": t_plain, "n_frequencies": len(freqs),
            "workers": workers, "unverified": unverified, "ok": not unverified}
