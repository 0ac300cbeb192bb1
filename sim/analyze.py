"""``tiltsitl analyze uncertain-model | mu | sensitivity | skewed``: the paper's robustness
analysis (§4) from the command line, with JSON and plots (design-time: it may use both the
flight stack's analysis and the physics).

The maths is in ``autopilot.analysis`` (pure functions); this module only chooses, prints,
writes and plots. The tilt-arm's closed loops come from ``sim.tiltarm_robust``.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from params import load_airframe

PARAM_SYMBOLS = ("I_xx", "I_yy", "I_zz", "m", "k_fs", "l_s", "w_eq2", "w_eq4", "k_ds", "k_fb", "l_b", "l_sh", "k_db")
#: the paper's ranking of the mu-sensitivities (§4.5): the six most important parameters
PAPER_MU_TOP6 = (5, 6, 7, 8, 9, 12)


def _single_thread():
    """One BLAS thread in a worker process: two workers with OpenBLAS's own threads each would
    oversubscribe the two cores (on one process alone the default threads are as fast:
    bench/mu.py measures both)."""
    from threadpoolctl import threadpool_limits
    return threadpool_limits(1)


def _write_json(path: str | None, doc: dict) -> None:
    if path:
        with open(path, "w", encoding="utf-8") as fh:
            json.dump(doc, fh, indent=2)
        print(f"wrote {path}")


def _figure():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _is_tandem(af) -> bool:
    return af.n_rotors == 4 and list(af.tilting_rotors) == [1, 3]


def _loop(args):
    """(UncertainLoop, a description dict, parameter names) for the chosen airframe/model."""
    af = load_airframe(args.airframe)
    if _is_tandem(af):
        args.sigma = args.sigma or 0.1
        from autopilot.analysis.uncertain import UncertainTandem
        ut = UncertainTandem.from_airframe(af, sigma_c=args.sigma)
        lp = ut.loop(exact=getattr(args, "exact", False))
        return lp, {"airframe": af.name, "controller": "loopshaping", "sigma_c": args.sigma,
                    "form": "exact" if getattr(args, "exact", False) else "first-order (Remark R1)"}, PARAM_SYMBOLS
    from sim.tiltarm_robust import uncertain_hover_loop
    args.sigma = args.sigma or 0.2
    lag = not getattr(args, "no_lag", False)
    lp, names = uncertain_hover_loop(af, args.controller or "geometric", args.sigma, mass=getattr(args, "mass", False),
                                     lag=lag)
    return lp, {"airframe": af.name, "controller": args.controller or "geometric", "sigma_c": args.sigma,
                "form": "exact (inertia" + (" and mass" if getattr(args, "mass", False) else "") + " through (20))"
                        + (", motor lag on the wrench" if lag else ", ideal actuators")}, names


# ---------------------------------------------------------------------------------------------


def cmd_uncertain_model(args) -> int:
    from autopilot.analysis.uncertain import UncertainTandem
    from scipy.optimize import linear_sum_assignment

    af = load_airframe(args.airframe)
    args.sigma = args.sigma or 0.1
    ut = UncertainTandem.from_airframe(af, sigma_c=args.sigma)
    rng = np.random.default_rng(args.seed)
    doc = {"airframe": af.name, "sigma_c": args.sigma,
           "parameters": [{"delta": i + 1, "name": n, "nominal": float(v)} for i, (n, v) in enumerate(zip(PARAM_SYMBOLS, ut.p_bar))],
           "T_u": ut.t_u.tolist(), "forms": []}
    print(f"uncertain {af.name} (paper §4.1): p = p_bar (1 + {args.sigma:g} delta), |delta| <= 1")
    for i, (n, v) in enumerate(zip(PARAM_SYMBOLS, ut.p_bar)):
        print(f"  delta_{i + 1:<3d}{n:<7}{v:.6g}")
    for exact in (False, True):
        lp = ut.loop(exact)
        worst_a = worst_eig = 0.0
        for _ in range(args.samples):
            d = rng.uniform(-1.0, 1.0, 13)
            a_direct = ut.closed_loop(d, exact)
            a_lft = lp.a_of(d)
            worst_a = max(worst_a, float(np.abs(a_direct - a_lft).max() / np.abs(a_direct).max()))
            e1, e2 = np.linalg.eigvals(a_direct), np.linalg.eigvals(a_lft)
            c = np.abs(e1[:, None] - e2[None, :])
            r, cc = linear_sum_assignment(c)
            worst_eig = max(worst_eig, float(c[r, cc].max()))
        form = "exact" if exact else "first-order"
        doc["forms"].append({"form": form, "block_sizes": list(lp.sizes), "n_channels": int(sum(lp.sizes)),
                             "samples": args.samples, "max_rel_diff_A": worst_a, "max_eig_diff": worst_eig})
        print(f"{form:>12} LFT (23): Delta = diag(" + ", ".join(f"d{i + 1}" + (f"*I{q}" if q > 1 else "")
                                                          for i, q in enumerate(lp.sizes)) + f"), {sum(lp.sizes)} channels")
        print(f"{'':>12} vs the directly built closed loop, {args.samples} random delta: max |A_lft - A| / max |A| = "
              f"{worst_a:.2e}, max eigenvalue difference = {worst_eig:.2e}")
    d = np.zeros(13)
    d[4] = 1.0
    gap = float(np.abs(ut.closed_loop(d, True) - ut.closed_loop(d, False)).max())
    print(f"first-order vs exact at delta_5 = 1 alone: max |A_exact - A_first| = {gap:.3g} (products are affine "
          f"in one delta: they agree); at all delta = 1: "
          f"{float(np.abs(ut.closed_loop(np.ones(13), True) - ut.closed_loop(np.ones(13), False)).max()):.3g}")
    _write_json(args.json, doc)
    if args.plot:
        _plot_plant_set(ut, rng, args.plot)
    return 0


def _plot_plant_set(ut, rng, path):
    """Figures 3 and 4 of the paper: |P(jw)| of the decoupled plant, nominal and sampled."""
    plt = _figure()
    w = np.logspace(-1, 2, 200)
    fig, axes = plt.subplots(4, 4, figsize=(11, 9), sharex=True)
    names = ("roll", "pitch", "yaw", "z")
    samples = [rng.uniform(-1.0, 1.0, 13) for _ in range(60)]
    for d in samples:
        g = ut.plant_gain(d, exact=True)
        for r in range(4):
            for c in range(4):
                axes[r, c].loglog(w, np.abs(g[r, c]) / w ** 2 + 1e-30, color="gold", lw=0.6, alpha=0.5)
    g0 = ut.plant_gain(np.zeros(13))
    for r in range(4):
        for c in range(4):
            ax = axes[r, c]
            if abs(g0[r, c]) > 0:
                ax.loglog(w, np.abs(g0[r, c]) / w ** 2, color="red", lw=1.5)
            ax.set_title(f"{names[c]} -> {names[r]}", fontsize=8)
            ax.grid(True, which="both", lw=0.3)
    fig.suptitle("decoupled plant B2 B1 T_u / s^2: nominal (red) and 60 samples of the 10 % set (exact)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    print(f"wrote {path}")


# ---------------------------------------------------------------------------------------------


def cmd_mu(args) -> int:
    from autopilot.analysis.robustness import default_frequencies, mu_sweep

    lp, desc, names = _loop(args)
    freqs = default_frequencies(args.points, args.w_min, args.w_max)
    sw = mu_sweep(lp, freqs, np.random.default_rng(args.seed), lower=not args.no_lower,
                  k_max=(1.0 - 1e-9) / desc["sigma_c"])
    des = sw.destabilizing
    doc = dict(desc, parameters=list(names), block_sizes=list(lp.sizes),
               frequencies_rad_s=sw.freqs.tolist(), upper=sw.upper.tolist(), lower=sw.lower.tolist(),
               peak_upper=sw.peak_upper, peak_frequency_rad_s=sw.peak_freq, k_certified=sw.k_certified,
               k_unstable=None if des is None else des.k, mu_lower_peak=None if des is None else 1.0 / des.k,
               delta=None if des is None else des.delta.tolist(),
               eig_at_delta=None if des is None else [des.eig.real, des.eig.imag], seconds=sw.seconds)
    print(f"robust stability mu of M11(jw), {desc['airframe']} + {desc['controller']}, sigma = {desc['sigma_c']:g}, "
          f"{desc['form']}; blocks {list(lp.sizes)}")
    print(f"  {'w (rad/s)':>10}{'upper':>10}{'lower':>10}")
    for w, u, lo in zip(sw.freqs, sw.upper, sw.lower):
        print(f"  {w:>10.3f}{u:>10.4f}{lo:>10.4f}")
    print(f"peak upper bound {sw.peak_upper:.4f} at {sw.peak_freq:.3f} rad/s: stability certified for every "
          f"|delta_i| < k = {sw.k_certified:.4f} ({100 * sw.k_certified * desc['sigma_c']:.1f} % of each parameter)")
    if des is None:
        print(f"no destabilizing delta with every parameter positive (|delta| < 1/sigma = {1 / desc['sigma_c']:.3g})")
    else:
        print(f"destabilizing delta of size {des.k:.4f} (mu >= {1 / des.k:.4f}): closed-loop eigenvalue "
              f"{des.eig.real:+.3e} {des.eig.imag:+.4f}j")
        print("  delta = " + ", ".join(f"{v:+.3f}" for v in des.delta))
    print(f"{sw.seconds:.1f} s")
    _write_json(args.json, doc)
    if args.plot:
        plt = _figure()
        fig, ax = plt.subplots(figsize=(8, 4.5))
        w = np.maximum(sw.freqs, sw.freqs[sw.freqs > 0].min() / 3.0)
        ax.semilogx(w, sw.upper, "-o", ms=3, label="upper bound (D-G)")
        ax.semilogx(w, sw.lower, "s", ms=3, label="lower bound (direct search)")
        if des is not None:
            ax.axhline(1.0 / des.k, color="gray", ls="--", lw=0.8, label=f"1/k of the destabilizing delta ({1 / des.k:.3f})")
        ax.set_xlabel("w (rad/s) (w = 0 drawn at the left edge)")
        ax.set_ylabel("mu(M11)")
        ax.set_title(f"{desc['airframe']}: peak {sw.peak_upper:.3f}, k = {sw.k_certified:.3f}")
        ax.grid(True, which="both", lw=0.3)
        ax.legend()
        fig.tight_layout()
        fig.savefig(args.plot, dpi=110)
        print(f"wrote {args.plot}")
    return 0


# ---------------------------------------------------------------------------------------------


def cmd_sensitivity(args) -> int:
    from autopilot.analysis.robustness import default_frequencies, eigen_sensitivity, mu_sensitivity, mu_sweep

    lp, desc, names = _loop(args)
    t0 = time.perf_counter()
    sw = mu_sweep(lp, default_frequencies(args.points), np.random.default_rng(args.seed), lower=False)
    sen_mu, dp_mu = mu_sensitivity(lp, sw, desc["sigma_c"], eps=args.eps)
    sen_eig, dp_eig = eigen_sensitivity(lp, desc["sigma_c"])
    secs = time.perf_counter() - t0
    rank_mu = [int(i) + 1 for i in np.argsort(-sen_mu)]
    rank_eig = [int(i) + 1 for i in np.argsort(-sen_eig)]
    doc = dict(desc, parameters=list(names), eps=args.eps, delta_p_mu=dp_mu, delta_p_eig=dp_eig,
               mu_peak=sw.peak_upper, mu_sensitivity=sen_mu.tolist(), eigenvalue_sensitivity=sen_eig.tolist(),
               ranking_mu=rank_mu, ranking_eigenvalue=rank_eig, seconds=secs)
    print(f"sensitivities, {desc['airframe']} + {desc['controller']} (mu peak {sw.peak_upper:.4f}):")
    print(f"  {'':>4}{'param':<8}{'mu (29)':>12}{'eig (26)':>12}")
    for i, n in enumerate(names):
        print(f"  d{i + 1:<3d}{n:<8}{sen_mu[i]:>12.4f}{sen_eig[i]:>12.4f}")
    print("ranking by mu-sensitivity:         " + ", ".join(f"d{i}" for i in rank_mu))
    print("ranking by eigenvalue sensitivity: " + ", ".join(f"d{i}" for i in rank_eig))
    if len(names) == 13:
        top = sorted(rank_mu[:6])
        doc["paper_top6_mu"] = list(PAPER_MU_TOP6)
        doc["top6_mu"] = top
        print(f"six most important by mu: {', '.join(f'd{i}' for i in top)}; the paper's: "
              f"{', '.join(f'd{i}' for i in PAPER_MU_TOP6)} ({len(set(top) & set(PAPER_MU_TOP6))} in common)")
    print(f"{secs:.1f} s")
    _write_json(args.json, doc)
    if args.plot:
        plt = _figure()
        fig, axes = plt.subplots(1, 2, figsize=(11, 4))
        lab = [f"d{i + 1}\n{n}" for i, n in enumerate(names)]
        axes[0].bar(lab, sen_eig, color="tab:blue")
        axes[0].set_title("closed-loop eigenvalue sensitivity (26), delta_j = 1")
        axes[1].bar(lab, sen_mu, color="tab:orange")
        axes[1].set_title(f"mu sensitivity (29), eps = {args.eps:g}")
        for ax in axes:
            ax.tick_params(axis="x", labelsize=7)
            ax.grid(True, axis="y", lw=0.3)
        fig.tight_layout()
        fig.savefig(args.plot, dpi=110)
        print(f"wrote {args.plot}")
    return 0


# ---------------------------------------------------------------------------------------------


def _tandem_loop(airframe: str, sigma: float, exact: bool):
    from autopilot.analysis.uncertain import UncertainTandem
    return UncertainTandem.from_airframe(load_airframe(airframe), sigma_c=sigma).loop(exact)


def _plain_worker(job):
    """The plain upper bound on a chunk of the grid, in a worker process."""
    airframe, sigma, exact, freqs = job
    from autopilot.analysis.robustness import plain_grid
    with _single_thread():
        return plain_grid(_tandem_loop(airframe, sigma, exact), np.asarray(freqs))


def _skewed_worker(job):
    """One Table 2 model in a worker process (single-threaded BLAS)."""
    airframe, sigma, exact, freqs, plain, model, fixed, seed = job
    from autopilot.analysis.robustness import skewed_model
    with _single_thread():
        lp = _tandem_loop(airframe, sigma, exact)
        return skewed_model(lp, model, fixed, np.asarray(freqs), plain, np.random.default_rng([seed, model]))


def cmd_skewed(args) -> int:
    from autopilot.analysis.robustness import PAPER_MODELS, PAPER_TABLE3_K

    if args.models != "paper":
        raise SystemExit("--models: only 'paper' (Table 2's six models) is defined")
    args.sigma = args.sigma or 0.1
    if not _is_tandem(load_airframe(args.airframe)):
        raise SystemExit(f"skewed: Table 2's models are the tandem's 13 parameters; {args.airframe!r} is not a tandem")
    from autopilot.analysis.robustness import default_frequencies

    t0 = time.perf_counter()
    freqs = default_frequencies(args.points)
    workers = max(1, args.jobs)
    # 1. the plain bound on the grid (shared by the six models), the grid split among the workers;
    # 2. the models, one job each
    chunks = [c for c in np.array_split(freqs, workers) if len(c)]
    pjobs = [(args.airframe, args.sigma, args.exact, c.tolist()) for c in chunks]
    with ProcessPoolExecutor(max_workers=workers) as ex:
        parts = list(ex.map(_plain_worker, pjobs))
        plain = [p for part in parts for p in part]
        t_plain = time.perf_counter() - t0
        jobs = [(args.airframe, args.sigma, args.exact, freqs.tolist(), plain, m, f, args.seed)
                for m, f in PAPER_MODELS.items()]
        results = list(ex.map(_skewed_worker, jobs))
    total = time.perf_counter() - t0
    rows = []
    form = "exact" if args.exact else "first-order (Remark R1)"
    print(f"skewed mu, Table 2 models, {form} model, sigma_c = {args.sigma:g}: Delta_f within +-1, Delta_v of size k")
    print(f"  {'model':<6}{'k_stable':>10}{'at w':>8}{'k_unstable':>12}{'paper':>7}  eigenvalue at delta       seconds")
    for r in results:
        des = r.destabilizing
        ok = des is not None and des.eig.real >= 0.0
        rows.append({"model": r.model, "fixed": list(r.fixed), "varying": list(r.varying), "k_stable": r.k_stable,
                     "k_stable_frequency_rad_s": r.k_stable_freq,
                     "k_unstable": None if des is None else des.k,
                     "delta": None if des is None else des.delta.tolist(),
                     "eig_at_delta": None if des is None else [des.eig.real, des.eig.imag],
                     "verified": ok, "paper_k": PAPER_TABLE3_K[r.model], "seconds": r.seconds})
        ku = "-" if des is None else f"{des.k:.4f}"
        ev = "-" if des is None else f"{des.eig.real:+.2e} {des.eig.imag:+.4f}j"
        print(f"  {r.model:<6}{r.k_stable:>10.4f}{r.k_stable_freq:>8.3f}{ku:>12}{PAPER_TABLE3_K[r.model]:>7.2f}  "
              f"{ev:<26}{r.seconds:>6.1f}")
    print("destabilizing delta (delta_1 .. delta_13; |delta_f| <= 1, |delta_v| <= k_unstable):")
    for row in rows:
        if row["delta"] is not None:
            print(f"  {row['model']}: " + " ".join(f"{v:+.2f}" for v in row["delta"]))
    bad = [row["model"] for row in rows if not row["verified"]]
    print(f"all {len(rows)} destabilizing deltas verified (Re lambda >= 0)" if not bad
          else f"NOT verified for models {bad}")
    print(f"total {total:.1f} s ({workers} worker process{'es' if workers > 1 else ''}; the plain bound on the "
          f"{len(freqs)}-point grid {t_plain:.1f} s, shared)")
    _write_json(args.json, {"form": form, "sigma_c": args.sigma, "models": rows, "seconds": total})
    if args.plot:
        plt = _figure()
        fig, ax = plt.subplots(figsize=(8, 4))
        x = np.arange(len(rows))
        ax.bar(x - 0.27, [r["k_stable"] for r in rows], 0.27, label="k_stable (certified)")
        ax.bar(x, [r["k_unstable"] or 0 for r in rows], 0.27, label="k_unstable (verified delta)")
        ax.bar(x + 0.27, [r["paper_k"] for r in rows], 0.27, label="paper Table 3")
        ax.set_xticks(x, [f"model {r['model']}" for r in rows])
        ax.set_ylabel("size of Delta_v (x sigma_c)")
        ax.legend()
        ax.grid(True, axis="y", lw=0.3)
        fig.tight_layout()
        fig.savefig(args.plot, dpi=110)
        print(f"wrote {args.plot}")
    return 0 if not bad else 1


# ---------------------------------------------------------------------------------------------


def register(an_sub) -> None:
    def common(p, sigma=0.1, controller=False):
        p.add_argument("--airframe", default="tandem", help="airframe name or file (default: tandem)")
        p.add_argument("--sigma", type=_fraction, default=None,
                       help="relative uncertainty sigma_c of each parameter (default 0.1 for the tandem, as the "
                            "paper; 0.2 for the tilt-arm's inertia, as thesis §4.2)")
        p.add_argument("--json", metavar="FILE", help="also write the results to FILE")
        p.add_argument("--plot", metavar="FILE.png", help="also draw the results to FILE.png")
        p.add_argument("--seed", type=int, default=1, help="seed of the lower-bound searches (default 1)")
        if controller:
            p.add_argument("--controller", default=None,
                           help="tilt-arm only: the (static) law linearized at hover (default geometric)")
            p.add_argument("--mass", action="store_true", help="tilt-arm only: the mass uncertain too")
            p.add_argument("--no-lag", action="store_true",
                           help="tilt-arm only: ideal actuators (default: the motors' first-order lag on the wrench)")

    p = an_sub.add_parser("uncertain-model", help="the 13 uncertain parameters and the LFT M-Delta (18)-(23)",
                          description="The uncertain tandem of paper §4.1 (13 parameters), its first-order "
                                      "(Remark R1) and exact forms, their LFTs with minimal repeated real blocks, "
                                      "checked against the directly built closed loop at random delta.")
    common(p)
    p.add_argument("--samples", type=int, default=100, help="random delta for the LFT check (default 100)")
    p.set_defaults(func=cmd_uncertain_model)

    p = an_sub.add_parser("mu", help="robust stability mu over frequency: upper and lower bounds, certified k",
                          description="mu(M11(jw)) of the uncertain closed loop: the D-G upper bound (method of "
                                      "centers) and a direct-search lower bound on a frequency grid (w = 0 "
                                      "included), the peak, k = 1/peak, and a verified destabilizing delta. "
                                      "Tandem: the paper's 13 parameters; tilt-arm: its inertia (thesis §4.2, "
                                      "sigma 0.2 by default) with a static law linearized at hover.")
    common(p, controller=True)
    p.add_argument("--exact", action="store_true", help="tandem: the exact parametric model (default first-order)")
    p.add_argument("--points", type=int, default=24, help="log-spaced frequencies besides w = 0 (default 24)")
    p.add_argument("--w-min", type=float, default=0.3, help="rad/s (default 0.3)")
    p.add_argument("--w-max", type=float, default=60.0, help="rad/s (default 60)")
    p.add_argument("--no-lower", action="store_true", help="skip the per-frequency lower bounds (faster)")
    p.set_defaults(func=cmd_mu)

    p = an_sub.add_parser("sensitivity", help="mu-sensitivities (29) and eigenvalue sensitivities (26)-(27)",
                          description="mu-sensitivity of each parameter (29) (a = 1 + eps on its rows of M11, "
                                      "peak upper bound) and the closed-loop eigenvalue sensitivity (26)-(27) at "
                                      "delta_j = 1, with their rankings (paper Figures 6 and 7).")
    common(p, controller=True)
    p.add_argument("--exact", action="store_true", help="tandem: the exact parametric model")
    p.add_argument("--eps", type=float, default=0.5, help="the perturbation of a_j (default 0.5, as the paper)")
    p.add_argument("--points", type=int, default=16, help="frequencies for the nominal peak (default 16)")
    p.set_defaults(func=cmd_sensitivity)

    p = an_sub.add_parser("skewed", help="skewed mu for the six models of Table 2: k_stable, k_unstable, verified delta",
                          description="For each model of Table 2 (Delta_f within +-1, Delta_v of size k): the "
                                      "largest k certified by the skewed D-G bound and a destabilizing delta "
                                      "of size k_unstable, verified by the closed-loop eigenvalues, beside "
                                      "Table 3.")
    common(p)
    p.add_argument("--models", default="paper", help="the model set (only 'paper': Table 2)")
    p.add_argument("--exact", action="store_true", help="the exact parametric model (default: first-order, as the paper)")
    p.add_argument("--points", type=int, default=15, help="log-spaced frequencies besides w = 0 (default 15)")
    p.add_argument("--jobs", type=int, default=2, help="worker processes (default 2)")
    p.set_defaults(func=cmd_skewed)


def _fraction(text: str) -> float:
    v = float(text)
    if not (0.0 < v < 1.0) or math.isnan(v):
        raise argparse.ArgumentTypeError(f"sigma must be in (0, 1), got {text}")
    return v
