"""``tiltsitl design loopshaping`` and ``tiltsitl analyze linearize | margins``: the per-channel
design-time figures (``autopilot.control.loopshaping``, ``autopilot.analysis``,
``sim.inprocess.linearize``), printed."""

from __future__ import annotations

import argparse
import numpy as np

from params import load_airframe
from params.cli import emit_json, json_mode


def cmd_design(args: argparse.Namespace) -> int:
    from autopilot.control.loopshaping import LoopShaping

    af = load_airframe(args.airframe)
    ctrl = LoopShaping(af)
    rows = [{"channel": d.name, "f_bw_hz": d.f_bw_hz, "p_lead": d.p_lead, "crossover_hz": d.crossover_hz,
             "phase_margin_deg": d.phase_margin_deg, "num": d.num.tolist(), "den": d.den.tolist()}
            for d in ctrl.designs]
    emit_json(args, {"airframe": af.name, "channels": rows})
    if json_mode(args):
        return 0
    print(f"loop-shaping design for {af.name} (paper §4.5, (25)): K = p_lead (s/(w/3)+1)/(s/(3w)+1) * (s+w/5)/s")
    print(f"  {'channel':<8}{'f_bw (Hz)':>10}{'p_lead':>12}{'crossover (Hz)':>16}{'phase margin':>14}")
    for r in rows:
        print(f"  {r['channel']:<8}{r['f_bw_hz']:>10.2f}{r['p_lead']:>12.5g}{r['crossover_hz']:>16.4f}"
              f"{r['phase_margin_deg']:>12.2f} deg")
    return 0


def cmd_analyze_linearize(args: argparse.Namespace) -> int:
    from sim.inprocess.linearize import compare_hover_models

    doc = compare_hover_models(load_airframe(args.airframe))
    np.set_printoptions(precision=5, suppress=True, linewidth=160)
    print(f"hover linearization of {doc['airframe']}, paper (15)-(17): x = [{', '.join(doc['states'])}], "
          f"u = [{', '.join(doc['inputs'])}]")
    print("A (analytic):")
    print(np.array(doc["A"]))
    print("B (analytic, from the allocation's input Jacobian and the belief inertia/mass):")
    print(np.array(doc["B"]))
    print(f"numerical Jacobian of the nonlinear physics: max |A - A_num| = {doc['max_abs_diff_A']:.3g}, "
          f"max |B - B_num| = {doc['max_abs_diff_B']:.3g} ({doc['max_rel_diff_B']:.3g} of max |B|)")
    emit_json(args, doc)
    return 0


def cmd_analyze_margins(args: argparse.Namespace) -> int:
    from autopilot.analysis.margins import design_margins
    from autopilot.control.loopshaping import LoopShaping

    paper = args.controller in (None, "loopshaping")
    af = load_airframe(args.airframe or ("tandem" if paper else "tiltarm"))
    eig = None
    if paper:
        ms = design_margins(LoopShaping(af).designs)
        what = "loop-shaping margins (paper §4.5; L = K(s) g/s^2 per channel of (17))"
        name = "loopshaping"
    else:
        from autopilot.analysis.tiltarm_robust import channel_margins, plant_and_gain
        from autopilot.control import load_law

        name = load_law(args.controller).name
        ms = channel_margins(af, args.controller, lag=not args.no_lag)
        a, b, k = plant_and_gain(af, args.controller, lag=not args.no_lag)
        eig = np.linalg.eigvals(a + b @ k)
        eig = eig[np.lexsort((eig.imag, eig.real))]
        what = (f"{name} linearized at hover, loop-at-a-time at each wrench request"
                + ("" if args.no_lag else " (motor lag on the wrench)"))
    doc = {"airframe": af.name, "controller": name, "channels": [m.as_dict() for m in ms]}
    if eig is not None:
        doc["closed_loop_eigenvalues"] = [[float(e.real), float(e.imag)] for e in eig]
        doc["stable"] = bool(np.all(eig.real < 0.0))
    print(f"{what}, {af.name}:")
    print(f"  {'channel':<8}{'crossover (Hz)':>15}{'phase margin':>14}{'gain margin':>13}{'gain reduction':>16}  "
          f"closed loop")
    for m in ms:
        gm = "inf" if m.gain_margin_db is None else f"{m.gain_margin_db:.2f} dB"
        gr = "none" if m.gain_reduction_margin_db is None else f"{m.gain_reduction_margin_db:.2f} dB"
        print(f"  {m.name:<8}{m.crossover_hz:>15.4f}{m.phase_margin_deg:>10.2f} deg{gm:>13}{gr:>16}  "
              f"{'stable' if m.stable else 'UNSTABLE'}")
    if eig is not None:
        print(f"closed loop A + B K ({len(eig)} states): {'stable' if doc['stable'] else 'UNSTABLE'}, eigenvalues "
              "(1/s): " + ", ".join(f"{e.real:.4g}{e.imag:+.4g}j" if abs(e.imag) > 1e-9 else f"{e.real:.4g}"
                                    for e in eig))
    emit_json(args, doc)
    return 0
