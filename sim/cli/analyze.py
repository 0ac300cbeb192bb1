"""``tiltsitl analyze uncertain-model | mu | sensitivity | skewed``: the paper's robustness
analysis (§4) from the command line, with JSON and plots.

The maths is in ``autopilot.analysis`` (pure functions), run by ``sim.inprocess.analysis``
(which returns the figures as data); this module only chooses, prints, writes and plots.
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from params import load_airframe
from params.cli import add_json, airframe, choice, emit_json, number, output_file, positive, seed
from params.errors import BadInput
from sim.inprocess.analysis import PAPER_MU_TOP6


def _loop(args):
    """(UncertainLoop, a description dict, parameter names) for the chosen airframe/model."""
    from sim.inprocess.analysis import is_tandem, uncertain_loop

    # no option is silently ignored: each applies to one of the two models
    if is_tandem(load_airframe(args.airframe)):
        extra = [o for o, v in (("--controller", getattr(args, "controller", None)),
                                ("--mass", getattr(args, "mass", 0)), ("--no-lag", getattr(args, "no_lag", 0))) if v]
        if extra:
            raise BadInput(f"{', '.join(extra)}: tilt-arm only (the tandem's analysis is the paper's loop-shaping "
                             "design with its 13 parameters)")
    elif getattr(args, "exact", False):
        raise BadInput("--exact: tandem only (the tilt-arm's inertia enters exactly, through (20), already)")
    lp, desc, names = uncertain_loop(args.airframe, args.sigma, getattr(args, "controller", None),
                                     exact=getattr(args, "exact", False), mass=getattr(args, "mass", False),
                                     lag=not getattr(args, "no_lag", False))
    args.sigma = desc["sigma_c"]
    return lp, desc, names


# ---------------------------------------------------------------------------------------------


def cmd_uncertain_model(args) -> int:
    from autopilot.analysis.uncertain import UncertainTandem
    from sim.inprocess.analysis import DEFAULT_SIGMA, PARAM_SYMBOLS, uncertain_model_check

    af = load_airframe(args.airframe)
    args.sigma = args.sigma or DEFAULT_SIGMA["tandem"]
    ut = UncertainTandem.from_airframe(af, sigma_c=args.sigma)
    rng = np.random.default_rng(args.seed)
    doc = {"airframe": af.name, "sigma_c": args.sigma,
           "parameters": [{"delta": i + 1, "name": n, "nominal": float(v)}
                          for i, (n, v) in enumerate(zip(PARAM_SYMBOLS, ut.p_bar))],
           "T_u": ut.t_u.tolist(), "forms": []}
    print(f"uncertain {af.name} (paper §4.1): p = p_bar (1 + {args.sigma:g} delta), |delta| <= 1")
    for i, (n, v) in enumerate(zip(PARAM_SYMBOLS, ut.p_bar)):
        print(f"  delta_{i + 1:<3d}{n:<7}{v:.6g}")
    check = uncertain_model_check(ut, args.samples, rng)
    for form in check["forms"]:
        doc["forms"].append(form)
        print(f"{form['form']:>12} LFT (23): Delta = diag(" + ", ".join(f"d{i + 1}" + (f"*I{q}" if q > 1 else "")
                                                                 for i, q in enumerate(form["block_sizes"]))
              + f"), {form['n_channels']} channels")
        print(f"{'':>12} vs the directly built closed loop, {args.samples} random delta: max |A_lft - A| / max |A| = "
              f"{form['max_rel_diff_A']:.2e}, max eigenvalue difference = {form['max_eig_diff']:.2e}")
    print(f"first-order vs exact at delta_5 = 1 alone: max |A_exact - A_first| = {check['gap_single']:.3g} (products "
          f"are affine in one delta: they agree); at all delta = 1: {check['gap_all']:.3g}")
    emit_json(args, doc)
    if args.plot:
        samples = [ut.plant_gain(rng.uniform(-1.0, 1.0, 13), exact=True) for _ in range(60)]
        plot_plant_set(ut.plant_gain(np.zeros(13)), samples, args.sigma, args.plot)
    return 0


def plot_plant_set(nominal, samples, sigma: float, path) -> None:
    """Figures 3 and 4 of the paper: |P(jw)| / w^2 of the decoupled plant (4 x 4 DC gains
    ``nominal`` and of each of ``samples``), nominal and sampled, over 0.1-100 rad/s."""
    from sim.inprocess.plot import SMALL_PT, pyplot, readable_ticks, save_figure, wrap_to

    plt = pyplot()
    w = np.logspace(-1, 2, 200)
    fig, axes = plt.subplots(4, 4, figsize=(12, 10), sharex=True)
    names = ("roll", "pitch", "yaw", "z")
    for g in samples:
        for r in range(4):
            for c in range(4):
                axes[r, c].loglog(w, np.abs(g[r, c]) / w ** 2 + 1e-30, color="gold", lw=0.6, alpha=0.5)
    for r in range(4):
        for c in range(4):
            ax = axes[r, c]
            if abs(nominal[r, c]) > 0:
                ax.loglog(w, np.abs(nominal[r, c]) / w ** 2, color="red", lw=1.5)
            ax.set_title(f"{names[c]} -> {names[r]}", fontsize=9)
            ax.grid(True, which="both", lw=0.3)
            ax.tick_params(labelsize=SMALL_PT)
            readable_ticks(ax)
        axes[3, r].set_xlabel("w (rad/s)", fontsize=9)
    fig.suptitle(wrap_to(f"decoupled plant B2 B1 T_u / s^2: nominal (red) and {len(samples)} samples of the "
                         f"{100 * sigma:g} % set (exact)", 11.5, 12.0), fontsize=12)
    fig.tight_layout()
    save_figure(fig, path, 110)
    print(f"wrote {path}")


# ---------------------------------------------------------------------------------------------


def cmd_mu(args) -> int:
    from sim.inprocess.analysis import mu_analysis

    if args.w_min >= args.w_max:
        raise BadInput(f"--w-min {args.w_min:g} must be below --w-max {args.w_max:g}")
    lp, desc, names = _loop(args)
    doc, sw = mu_analysis(lp, desc, names, args.points, args.w_min, args.w_max, args.seed, lower=not args.no_lower)
    des = sw.destabilizing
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
    emit_json(args, doc)
    if args.plot:
        plot_mu(sw, desc, args.plot)
    return 0


def plot_mu(sw, desc, path) -> None:
    """The mu bounds of the sweep ``sw`` over frequency (``sim.inprocess.analysis.mu_analysis``)."""
    from sim.inprocess.plot import pyplot, readable_ticks, save_figure

    plt = pyplot()
    des = sw.destabilizing
    fig, ax = plt.subplots(figsize=(10, 5))
    w = np.maximum(sw.freqs, sw.freqs[sw.freqs > 0].min() / 3.0)
    ax.semilogx(w, sw.upper, "-o", ms=3, label="upper bound (D-G)")
    ax.semilogx(w, sw.lower, "s", ms=3, label="lower bound (direct search)")
    if des is not None:
        ax.axhline(1.0 / des.k, color="gray", ls="--", lw=0.8,
                   label=f"1/k of the destabilizing delta ({1 / des.k:.3f})")
    ax.set_xlabel("w (rad/s) (w = 0 drawn at the left edge)")
    ax.set_ylabel("mu(M11)")
    ax.set_title(f"{desc['airframe']}: peak {sw.peak_upper:.3f}, k = {sw.k_certified:.3f}")
    ax.grid(True, which="both", lw=0.3)
    ax.legend(fontsize=9)
    readable_ticks(ax)
    fig.tight_layout()
    save_figure(fig, path, 110)
    print(f"wrote {path}")


# ---------------------------------------------------------------------------------------------


def cmd_sensitivity(args) -> int:
    from sim.inprocess.analysis import sensitivity_analysis

    lp, desc, names = _loop(args)
    doc = sensitivity_analysis(lp, desc, names, args.points, args.seed, args.eps)
    sen_mu, sen_eig = doc["mu_sensitivity"], doc["eigenvalue_sensitivity"]
    print(f"sensitivities, {desc['airframe']} + {desc['controller']} (mu peak {doc['mu_peak']:.4f}):")
    print(f"  {'':>4}{'param':<8}{'mu (29)':>12}{'eig (26)':>12}")
    for i, n in enumerate(names):
        print(f"  d{i + 1:<3d}{n:<8}{sen_mu[i]:>12.4f}{sen_eig[i]:>12.4f}")
    print("ranking by mu-sensitivity:         " + ", ".join(f"d{i}" for i in doc["ranking_mu"]))
    print("ranking by eigenvalue sensitivity: " + ", ".join(f"d{i}" for i in doc["ranking_eigenvalue"]))
    if "top6_mu" in doc:
        top = doc["top6_mu"]
        print(f"six most important by mu: {', '.join(f'd{i}' for i in top)}; the paper's: "
              f"{', '.join(f'd{i}' for i in PAPER_MU_TOP6)} ({len(set(top) & set(PAPER_MU_TOP6))} in common)")
    print(f"{doc['seconds']:.1f} s")
    emit_json(args, doc)
    if args.plot:
        plot_sensitivity(names, sen_eig, sen_mu, args.eps, args.plot)
    return 0


def plot_sensitivity(names, sen_eig, sen_mu, eps: float, path) -> None:
    """Paper Figures 6 and 7: each parameter's eigenvalue (26) and mu (29) sensitivity."""
    from sim.inprocess.plot import SMALL_PT, pyplot, readable_ticks, save_figure

    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5))
    lab = [f"d{i + 1}\n{n}" for i, n in enumerate(names)]
    axes[0].bar(lab, sen_eig, color="tab:blue")
    axes[0].set_title("closed-loop eigenvalue sensitivity (26), delta_j = 1")
    axes[1].bar(lab, sen_mu, color="tab:orange")
    axes[1].set_title(f"mu sensitivity (29), eps = {eps:g}")
    for ax in axes:
        ax.tick_params(axis="x", labelsize=SMALL_PT)
        ax.grid(True, axis="y", lw=0.3)
        readable_ticks(ax)
    fig.tight_layout()
    save_figure(fig, path, 110)
    print(f"wrote {path}")


# ---------------------------------------------------------------------------------------------


def cmd_skewed(args) -> int:
    from sim.inprocess.analysis import NotATandemError, skewed_analysis

    try:
        res = skewed_analysis(args.airframe, args.sigma, args.exact, args.points, args.jobs, args.seed)
    except NotATandemError as exc:
        raise SystemExit(str(exc)) from None
    rows, form, workers = res["models"], res["form"], res["workers"]
    print(f"skewed mu, Table 2 models, {form} model, sigma_c = {res['sigma_c']:g}: Delta_f within +-1, "
          f"Delta_v of size k")
    print(f"  {'model':<6}{'k_stable':>10}{'at w':>8}{'k_unstable':>12}{'paper':>7}  eigenvalue at delta       seconds")
    for r in rows:
        ku = "-" if r["k_unstable"] is None else f"{r['k_unstable']:.4f}"
        ev = "-" if r["eig_at_delta"] is None else f"{r['eig_at_delta'][0]:+.2e} {r['eig_at_delta'][1]:+.4f}j"
        print(f"  {r['model']:<6}{r['k_stable']:>10.4f}{r['k_stable_frequency_rad_s']:>8.3f}{ku:>12}"
              f"{r['paper_k']:>7.2f}  {ev:<26}{r['seconds']:>6.1f}")
    print("destabilizing delta (delta_1 .. delta_13; |delta_f| <= 1, |delta_v| <= k_unstable):")
    for row in rows:
        if row["delta"] is not None:
            print(f"  {row['model']}: " + " ".join(f"{v:+.2f}" for v in row["delta"]))
    bad = res["unverified"]
    print(f"all {len(rows)} destabilizing deltas verified (Re lambda >= 0)" if not bad
          else f"NOT verified for models {bad}")
    print(f"total {res['seconds']:.1f} s ({workers} worker process{'es' if workers > 1 else ''}; the plain bound on "
          f"the {res['n_frequencies']}-point grid {res['plain_seconds']:.1f} s, shared)")
    emit_json(args, {"form": form, "sigma_c": res["sigma_c"], "models": rows, "seconds": res["seconds"]})
    if args.plot:
        plot_skewed(rows, args.plot)
    return 0 if res["ok"] else 1


def plot_skewed(rows, path) -> None:
    """Each Table 2 model's certified and verified sizes beside the paper's Table 3."""
    from sim.inprocess.plot import pyplot, readable_ticks, save_figure

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(10, 4.5))
    x = np.arange(len(rows))
    ax.bar(x - 0.27, [r["k_stable"] for r in rows], 0.27, label="k_stable (certified)")
    ax.bar(x, [r["k_unstable"] or 0 for r in rows], 0.27, label="k_unstable (verified delta)")
    ax.bar(x + 0.27, [r["paper_k"] for r in rows], 0.27, label="paper Table 3")
    ax.set_xticks(x, [f"model {r['model']}" for r in rows])
    ax.set_ylabel("size of Delta_v (x sigma_c)")
    ax.legend(fontsize=9)
    ax.grid(True, axis="y", lw=0.3)
    readable_ticks(ax)
    fig.tight_layout()
    save_figure(fig, path, 110)
    print(f"wrote {path}")


# ---------------------------------------------------------------------------------------------


def register(an_sub) -> None:
    def common(p, sigma=0.1, controller=False):
        p.add_argument("--airframe", type=airframe, default="tandem", help="airframe name or file (default: tandem)")
        p.add_argument("--sigma", type=_fraction, default=None,
                       help="relative uncertainty sigma_c of each parameter (default 0.1 for the tandem, as the "
                            "paper; 0.2 for the tilt-arm's inertia, as thesis §4.2)")
        add_json(p, "the results", legacy_file=True)
        p.add_argument("--plot", type=output_file(".png"), metavar="FILE.png", help="also draw the results to FILE.png")
        p.add_argument("--seed", type=seed, default=1, help="seed of the lower-bound searches (default 1)")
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
    p.add_argument("--samples", type=_count, default=100, help="random delta for the LFT check (default 100)")
    p.set_defaults(func=cmd_uncertain_model)

    p = an_sub.add_parser("mu", help="robust stability mu over frequency: upper and lower bounds, certified k",
                          description="mu(M11(jw)) of the uncertain closed loop: the D-G upper bound (method of "
                                      "centers) and a direct-search lower bound on a frequency grid (w = 0 "
                                      "included), the peak, k = 1/peak, and a verified destabilizing delta. "
                                      "Tandem: the paper's 13 parameters; tilt-arm: its inertia (thesis §4.2, "
                                      "sigma 0.2 by default) with a static law linearized at hover.")
    common(p, controller=True)
    p.add_argument("--exact", action="store_true", help="tandem: the exact parametric model (default first-order)")
    p.add_argument("--points", type=_count, default=24, help="log-spaced frequencies besides w = 0 (default 24)")
    p.add_argument("--w-min", type=positive, default=0.3, help="rad/s (default 0.3)")
    p.add_argument("--w-max", type=positive, default=60.0, help="rad/s (default 60)")
    p.add_argument("--no-lower", action="store_true", help="skip the per-frequency lower bounds (faster)")
    p.set_defaults(func=cmd_mu)

    p = an_sub.add_parser("sensitivity", help="mu-sensitivities (29) and eigenvalue sensitivities (26)-(27)",
                          description="mu-sensitivity of each parameter (29) (a = 1 + eps on its rows of M11, "
                                      "peak upper bound) and the closed-loop eigenvalue sensitivity (26)-(27) at "
                                      "delta_j = 1, with their rankings (paper Figures 6 and 7).")
    common(p, controller=True)
    p.add_argument("--exact", action="store_true", help="tandem: the exact parametric model")
    p.add_argument("--eps", type=positive, default=0.5, help="the perturbation of a_j (default 0.5, as the paper)")
    p.add_argument("--points", type=_count, default=16, help="frequencies for the nominal peak (default 16)")
    p.set_defaults(func=cmd_sensitivity)

    p = an_sub.add_parser("skewed",
                          help="skewed mu for the six models of Table 2: k_stable, k_unstable, verified delta",
                          description="For each model of Table 2 (Delta_f within +-1, Delta_v of size k): the "
                                      "largest k certified by the skewed D-G bound and a destabilizing delta "
                                      "of size k_unstable, verified by the closed-loop eigenvalues, beside "
                                      "Table 3.")
    common(p)
    p.add_argument("--models", type=choice(["paper"], "model set"), default="paper",
                   help="the model set (only 'paper': Table 2)")
    p.add_argument("--exact", action="store_true",
                   help="the exact parametric model (default: first-order, as the paper)")
    p.add_argument("--points", type=_count, default=15, help="log-spaced frequencies besides w = 0 (default 15)")
    p.add_argument("--jobs", type=number(1, 256, integer=True), default=2, help="worker processes (default 2)")
    p.set_defaults(func=cmd_skewed)


_count = number(1, 100000, integer=True)


def _fraction(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not (0.0 < v < 1.0) or math.isnan(v):
        raise argparse.ArgumentTypeError(f"sigma must be in (0, 1), got {text}")
    return v
