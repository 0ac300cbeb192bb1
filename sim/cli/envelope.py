"""``tiltsitl analyze trim`` and ``analyze power``: the truth's steady forward flight across speeds
(``sim.trim.flight_trim``) and the power, endurance and range of airframes side by side
(``sim.power``), as tables, JSON and plots.

The maths is in ``sim.trim`` (pure); this module only sweeps, prints, writes and plots. A sweep
stops being a table where a trim no longer exists: the first such speed and why are printed
(and in the JSON's ``no_trim``), the sweep goes on past it (a trim may exist again at a higher
speed only by another mechanism, so the rest is reported too).
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from params import load_airframe
from params.cli import add_json, airframe, choice, emit_json, number, output_file, vector3

#: the most speeds one sweep solves
MAX_SPEEDS = 1000


def speed_range(text: str) -> list[float]:
    """Argument type: ``V`` or ``START:STOP:STEP`` (m/s, STOP included when the steps reach it)."""
    parts = text.split(":")
    try:
        vals = [float(v) for v in parts]
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a speed or START:STOP:STEP: {text!r}") from None
    if not all(math.isfinite(v) for v in vals) or len(vals) not in (1, 3):
        raise argparse.ArgumentTypeError(f"not a speed or START:STOP:STEP: {text!r}")
    if len(vals) == 1:
        speeds = vals
    else:
        start, stop, step = vals
        if step <= 0.0 or stop < start:
            raise argparse.ArgumentTypeError(f"{text!r}: STEP must be positive and STOP at least START")
        n = int(math.floor((stop - start) / step + 1e-9)) + 1
        if n > MAX_SPEEDS:
            raise argparse.ArgumentTypeError(f"{text!r}: {n} speeds, at most {MAX_SPEEDS}")
        speeds = [start + k * step for k in range(n)]
    if any(v < 0.0 or v > 100.0 for v in speeds):
        raise argparse.ArgumentTypeError(f"{text!r}: speeds must be in [0, 100] m/s")
    return [round(v, 9) for v in speeds]


def cmd_analyze_trim(args) -> int:
    from sim.trim import trim_sweep
    from sim.model import pack_params

    af = load_airframe(args.airframe)
    p = pack_params(af)
    wind = args.wind or (0.0, 0.0, 0.0)
    trims, missing = trim_sweep(p, args.speed, math.radians(args.heading), args.climb, wind, args.attitude)
    names = [r.name for r in af.rotors]
    tilted = [af.rotors[i].name for i in af.tilting_rotors]
    aero = ", with its aerodynamics" if af.aero_active else ", no aerodynamics"
    print(f"steady flight of {af.name} (the truth{aero}),"
          f" heading {args.heading:g} deg, climb {args.climb:g} m/s, wind {tuple(wind)} m/s NED, attitude "
          f"policy {args.attitude}:")
    head = (f"  {'m/s':>6}{'roll':>8}{'pitch':>8}" + "".join(f"{'tilt ' + n[:9]:>16}" for n in tilted)
            + "".join(f"{'rad/s ' + n[:9]:>17}" for n in names) + f"{'shaft W':>10}  limits")
    print(head)
    rows = {t.speed_m_s: t for t in trims}
    for v in args.speed:
        t = rows.get(v)
        if t is None:
            print(f"  {v:>6.2f}  no trim")
            continue
        print(f"  {v:>6.2f}{math.degrees(t.roll_rad):>8.2f}{math.degrees(t.pitch_rad):>8.2f}"
              + "".join(f"{math.degrees(a):>16.2f}" for a in t.tilt_rad)
              + "".join(f"{om:>17.1f}" for om in t.rotor_speed_rad_s)
              + f"{t.shaft_power_w:>10.2f}  {', '.join(t.saturated) or '-'}")
    for v, why in missing[:1]:
        print(f"no trim from {v:g} m/s: {why}")
    if len(missing) > 1:
        print(f"no trim at {len(missing)} of the {len(args.speed)} speeds: "
              + ", ".join(f"{v:g}" for v, _ in missing))
    emit_json(args, {"airframe": af.name, "aero": af.aero_active, "attitude": args.attitude,
                     "heading_deg": args.heading, "climb_m_s": args.climb, "wind_ned_m_s": list(wind),
                     "trims": [t.as_dict(p) for t in trims],
                     "no_trim": [{"speed_m_s": v, "why": why} for v, why in missing]})
    if args.plot:
        plot_trims(af, trims, args.attitude, args.plot)
    return 0 if trims else 1


def plot_trims(af, trims, attitude: str, path) -> None:
    """Pitch and tilts, rotor speeds and shaft power against speed."""
    from sim.inprocess.plot import pyplot

    plt = pyplot()
    fig, axes = plt.subplots(3, 1, figsize=(9, 9), sharex=True)
    v = np.array([t.speed_m_s for t in trims])
    axes[0].plot(v, [math.degrees(t.pitch_rad) for t in trims], "-o", ms=3, label="pitch")
    axes[0].plot(v, [math.degrees(t.roll_rad) for t in trims], "-", lw=0.8, label="roll")
    for j, i in enumerate(af.tilting_rotors):
        axes[0].plot(v, [math.degrees(t.tilt_rad[j]) for t in trims], "--", label=f"tilt {af.rotors[i].name}")
    axes[0].set_ylabel("deg")
    for k, r in enumerate(af.rotors):
        axes[1].plot(v, [t.rotor_speed_rad_s[k] for t in trims], "-", label=r.name)
    axes[1].set_ylabel("rotor speed (rad/s)")
    axes[2].plot(v, [t.shaft_power_w for t in trims], "-o", ms=3)
    axes[2].set_ylabel("shaft power (W)")
    axes[2].set_xlabel("speed over the ground (m/s)")
    axes[0].set_title(f"{af.name}: steady flight, {attitude} policy")
    _finish(fig, axes, path, legends=2)


def register(an_sub) -> None:
    """``tiltsitl analyze trim``."""
    from sim.trim import ATTITUDES
    from sim.wind import MAX_WIND_M_S

    p = an_sub.add_parser("trim", help="the truth's steady forward flight across speeds (pitch, tilts, power)",
                          description="Solves the truth's steady straight flight (zero accelerations at constant "
                                      "velocity) at each speed: roll, pitch, tilts, rotor speeds, throttles, thrusts, "
                                      "the total shaft power (sum Kq Omega^3) and the actuators at a limit; says "
                                      "where no trim exists and why. Policies: pitch (the tilts held, the body "
                                      "pitches like a conventional multirotor) or level (the body level, the rotors "
                                      "tilt: the allocation's minimum-norm choice). The airframe's aerodynamics "
                                      "([aero] in its file) act; the wind is the air's velocity.")
    p.add_argument("--airframe", type=airframe, default="tiltarm", help="airframe name or file (default: tiltarm)")
    p.add_argument("--speed", type=speed_range, default=speed_range("0:12:1"), metavar="V|START:STOP:STEP",
                   help="speed over the ground, m/s (default 0:12:1)")
    p.add_argument("--climb", type=number(-20.0, 20.0), default=0.0, metavar="V", help="climb rate, m/s (default 0)")
    p.add_argument("--heading", type=number(-360.0, 360.0), default=0.0, metavar="DEG",
                   help="course over the ground and yaw, deg (default 0: north)")
    p.add_argument("--wind", type=vector3(MAX_WIND_M_S, "wind"), default=None, metavar="N,E,D",
                   help="the air's velocity, m/s NED (default 0,0,0)")
    p.add_argument("--attitude", type=choice(ATTITUDES, "attitude policy"), default="pitch",
                   help="pitch (default) or level")
    add_json(p, "the trims and the speeds without one")
    p.add_argument("--plot", type=output_file(".png"), metavar="FILE.png", help="also draw the sweep to FILE.png")
    p.set_defaults(func=cmd_analyze_trim)
    register_power(an_sub)
    register_envelope(an_sub)




def _with_drag(af, drag):
    """``af`` with the parasitic drag ``drag`` (N s^2/m^2 per body axis) instead of its own."""
    import dataclasses

    from params.airframe import AeroSpec

    if drag is None:
        return af
    return dataclasses.replace(af, aero=AeroSpec(np.array(drag, float), af.aero.ground_effect))


def power_table(af, speeds, attitude: str) -> dict:
    """One airframe's hover and cruise power, endurance and range (``sim.power``) over ``speeds``."""
    from sim.model import pack_params
    from sim.power import figure_of_merit, flight_power
    from sim.trim import hover_trim, trim_sweep

    p = pack_params(af)
    hover = flight_power(af, hover_trim(p))
    trims, missing = trim_sweep(p, speeds, 0.0, 0.0, (0.0, 0.0, 0.0), attitude)
    cruise = [flight_power(af, t) for t in trims]
    fm = {r.name: figure_of_merit(r.thrust_coef_n_s2, r.drag_coef_n_m_s2, r.aero.radius_m) for r in af.rotors}
    best_e = max(cruise, key=lambda c: c.endurance_momentum_s, default=None)
    best_r = max((c for c in cruise if c.speed_m_s > 0), key=lambda c: c.range_momentum_m, default=None)
    return {"airframe": af.name, "mass_kg": af.mass_kg, "disk_area_m2": float(sum(math.pi * r.aero.radius_m ** 2
                                                                                 for r in af.rotors)),
            "drag_n_s2_m2": [float(v) for v in af.aero.parasitic_drag_n_s2_m2], "figure_of_merit": fm,
            "pack_wh": af.battery.capacity_ah * af.battery.cells * 3.7, "hover": hover.as_dict(),
            "cruise": [c.as_dict() for c in cruise], "no_trim": [{"speed_m_s": v, "why": w} for v, w in missing],
            "best_endurance": None if best_e is None else best_e.as_dict(),
            "best_range": None if best_r is None else best_r.as_dict()}


def cmd_analyze_power(args) -> int:
    afs = [_with_drag(load_airframe(a), args.drag) for a in [args.airframe, *(args.compare or [])]]
    rows = [power_table(af, args.speed, args.attitude) for af in afs]
    print(f"power and endurance (sim.power: the model's sum Kq Omega^3 beside momentum theory with the figure of "
          f"merit Kt and Kq imply; rho 1.225 kg/m^3; {args.attitude} trims; parasitic drag "
          f"{'of each file' if args.drag is None else tuple(args.drag)} N s^2/m^2):")
    print(f"  {'airframe':<10}{'mass':>6}{'disc m2':>9}{'FM':>12}{'hover W':>9}{'ideal W':>9}{'elec W':>8}"
          f"{'hover min':>10}{'best endurance':>20}{'best range':>20}")
    for r in rows:
        h, fm = r["hover"], list(r["figure_of_merit"].values())
        fms = f"{min(fm):.2f}" if max(fm) - min(fm) < 5e-3 else f"{min(fm):.2f}-{max(fm):.2f}"
        be, br = r["best_endurance"], r["best_range"]
        print(f"  {r['airframe']:<10}{r['mass_kg']:>6.2f}{r['disk_area_m2']:>9.4f}{fms:>12}{h['model_shaft_w']:>9.2f}"
              f"{h['ideal_w']:>9.2f}{h['electrical_model_w']:>8.1f}{h['endurance_model_min']:>10.1f}"
              + (f"{be['endurance_momentum_min']:>10.1f} min {be['speed_m_s']:>4.1f}" if be else f"{'-':>20}")
              + (f"{br['range_momentum_km']:>10.2f} km {br['speed_m_s']:>4.1f}" if br else f"{'-':>20}"))
    print("  (hover: the model's shaft power and momentum theory's ideal; best endurance and range from the momentum "
          "estimate, m/s)")
    for r in rows:
        print(f"{r['airframe']}: speed, shaft W (model / momentum), endurance min (momentum), range km (momentum)")
        for c in r["cruise"]:
            print(f"  {c['speed_m_s']:>6.2f}{c['model_shaft_w']:>9.2f}{c['momentum_shaft_w']:>9.2f}"
                  f"{c['endurance_momentum_min']:>9.1f}{c['range_momentum_km']:>9.2f}")
        if r["no_trim"]:
            print(f"  no trim from {r['no_trim'][0]['speed_m_s']:g} m/s: {r['no_trim'][0]['why']}")
    emit_json(args, {"attitude": args.attitude, "airframes": rows})
    if args.plot:
        plot_power(rows, args.plot)
    return 0


def plot_power(rows, path) -> None:
    """Shaft power and range against speed, every airframe."""
    from sim.inprocess.plot import pyplot

    plt = pyplot()
    fig, (a0, a1) = plt.subplots(2, 1, figsize=(9, 7), sharex=True)
    for r in rows:
        v = [c["speed_m_s"] for c in r["cruise"]]
        line, = a0.plot(v, [c["momentum_shaft_w"] for c in r["cruise"]], "-o", ms=3, label=f"{r['airframe']} momentum")
        a0.plot(v, [c["model_shaft_w"] for c in r["cruise"]], "--", color=line.get_color(),
                label=f"{r['airframe']} model Kq W^3")
        a1.plot(v, [c["range_momentum_km"] for c in r["cruise"]], "-o", ms=3, color=line.get_color(),
                label=r["airframe"])
    a0.set_ylabel("shaft power (W)")
    a1.set_ylabel("range (km, momentum)")
    a1.set_xlabel("speed (m/s)")
    _finish(fig, (a0, a1), path, legends=2)


def _finish(fig, axes, path, legends: int) -> None:
    """Grids and readable ticks on every axis, legends on the first ``legends``, written to ``path``."""
    from sim.inprocess.plot import readable_ticks, save_figure

    for k, ax in enumerate(axes):
        ax.grid(True, lw=0.3)
        readable_ticks(ax)
        if k < legends:
            ax.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path, 110)
    print(f"wrote {path}")


def register_power(an_sub) -> None:
    """``tiltsitl analyze power``."""
    from sim.trim import ATTITUDES

    p = an_sub.add_parser("power", help="hover and cruise power, endurance and range; airframes side by side",
                          description="Hover and cruise power of each airframe: the model's shaft power (sum Kq "
                                      "Omega^3 at the trim of `analyze trim`) beside momentum theory (Glauert's "
                                      "induced velocity, the figure of merit Kt and Kq imply, each rotor's "
                                      "aero.radius_m), the pack's load, the endurance and range on the airframe's "
                                      "battery, and the speeds of best endurance and best range.")
    p.add_argument("--airframe", type=airframe, default="tandem", help="airframe name or file (default: tandem)")
    p.add_argument("--compare", type=airframe, action="append", metavar="AIRFRAME",
                   help="another airframe beside it (repeatable)")
    p.add_argument("--speed", type=speed_range, default=speed_range("0:15:1"), metavar="V|START:STOP:STEP",
                   help="cruise speeds, m/s (default 0:15:1)")
    p.add_argument("--drag", type=vector3(100.0, "drag", "X,Y,Z"), default=None, metavar="CX,CY,CZ",
                   help="parasitic drag N s^2/m^2 per body axis for every airframe (default: each file's [aero])")
    p.add_argument("--attitude", type=choice(ATTITUDES, "attitude policy"), default="pitch",
                   help="the trims' policy: pitch (default) or level")
    add_json(p, "the power tables")
    p.add_argument("--plot", type=output_file(".png"), metavar="FILE.png", help="also draw power and range")
    p.set_defaults(func=cmd_analyze_power)


def cmd_analyze_envelope(args) -> int:
    from sim.inprocess.envelope import envelope

    af = _with_drag(load_airframe(args.airframe), args.drag)
    acts = ("ideal", "modelled") if args.actuators == "both" else (args.actuators,)
    doc = envelope(af, args.speed, args.attitude, acts, args.mixing, args.sigma, args.points, args.jobs, args.seed)
    aero = ("no aerodynamics: every speed flies the hover's plant (--drag or an [aero] file)" if not af.aero_active
            else f"parasitic drag {tuple(round(float(v), 6) for v in af.aero.parasitic_drag_n_s2_m2)} N s^2/m^2"
            + (" and rotor terms" if any(r.aero.active for r in af.rotors) else ""))
    print(f"mu across the envelope of {af.name} ({aero}; {args.attitude} trims, still air): the hover design "
          f"(K(s) (25), the {args.mixing} mixing) flown at each trim, sigma_c {args.sigma:g}, "
          f"{len(doc['frequencies_rad_s'])} frequencies (the peak refined):")
    print(f"  {'m/s':>5}{'pitch':>7}  {'actuators':<9}{'k':>8}{'at rad/s':>9}{'|delta|':>9}{'eig at delta':>20}"
          f"  mu-sensitivity ranking")
    for r in doc["rows"]:
        head = f"  {r['speed_m_s']:>5.1f}{r['pitch_deg']:>7.2f}  {r['actuators']:<9}"
        if r["nominal_unstable"] is not None:
            ev = r["nominal_unstable"]
            print(head + f"{0.0:>8.3f}{'-':>9}{0.0:>9.3f}{ev[0]:>+9.3f}{ev[1]:>+9.3f}j  unstable at delta = 0")
            continue
        ev = r["eig_direct"]
        des = (f"{r['k_unstable']:>9.3f}{ev[0]:>+9.1e}{ev[1]:>+10.3f}j" if ev is not None else f"{'none':>9}{'':>20}")
        print(head + f"{r['k_certified']:>8.3f}{r['peak_frequency_rad_s']:>9.3f}" + des
              + "  " + " ".join(str(i) for i in r["ranking_mu"][:6]))
    for m in doc["no_trim"][:1]:
        print(f"no trim from {m['speed_m_s']:g} m/s: {m['why']}")
    print("  (k: every |delta_i| < k certified stable; |delta|: a destabilizing delta's size, its eigenvalue from the "
          "closed loop built at it; ranking: parameters 1-13 by mu-sensitivity (29), the first six)")
    emit_json(args, doc)
    if args.plot:
        plot_envelope(doc, args.plot)
    return 0 if doc["rows"] else 1


def plot_envelope(doc, path) -> None:
    """k (certified) and the destabilizing size against speed, one line per actuator setting."""
    from sim.inprocess.plot import pyplot

    plt = pyplot()
    fig, ax = plt.subplots(1, 1, figsize=(9, 5))
    for act in ("ideal", "modelled"):
        rows = [r for r in doc["rows"] if r["actuators"] == act]
        if not rows:
            continue
        v = [r["speed_m_s"] for r in rows]
        line, = ax.plot(v, [r["k_certified"] for r in rows], "-o", ms=4, label=f"k certified, {act} actuators")
        ax.plot(v, [r["k_unstable"] if r["k_unstable"] is not None else np.nan for r in rows], "--x",
                color=line.get_color(), label=f"destabilizing delta, {act} actuators")
    ax.axhline(1.0, color="k", lw=0.6)
    ax.set_xlabel("speed (m/s)")
    ax.set_ylabel("perturbation size (max |delta_i|)")
    ax.set_title(f"{doc['airframe']}: robust stability of the hover design, {doc['mixing']} mixing, "
                 f"sigma_c {doc['sigma_c']:g}")
    _finish(fig, (ax,), path, legends=1)


def register_envelope(an_sub) -> None:
    """``tiltsitl analyze envelope``."""
    from sim.inprocess.envelope import MIXINGS
    from sim.trim import ATTITUDES

    p = an_sub.add_parser("envelope", help="mu across forward speed, ideal or modelled actuators (tandem)",
                          description="The paper's 13-parameter uncertain model at each trim speed of the truth "
                                      "(`analyze trim`), the hover design (K(s) (25) and its mixing) flown on it, "
                                      "with ideal actuators or the airframe file's motor lags and tilt servos "
                                      "between the mixing and the rotors: per speed the certified k (1/peak of "
                                      "mu's upper bound), a destabilizing delta verified by the eigenvalues of "
                                      "the closed loop built at it, and the mu-sensitivity ranking (29).")
    p.add_argument("--airframe", type=airframe, default="tandem", help="a tandem-layout airframe (default: tandem)")
    p.add_argument("--speeds", "--speed", dest="speed", type=speed_range, default=speed_range("0:12:1"),
                   metavar="V|START:STOP:STEP", help="trim speeds, m/s (default 0:12:1, 13 speeds)")
    p.add_argument("--actuators", type=choice(("ideal", "modelled", "both"), "actuators"), default="both",
                   help="ideal, modelled (the file's motors and servos) or both (default)")
    p.add_argument("--mixing", type=choice(MIXINGS, "mixing"), default="paper",
                   help="paper (T_u of §4.4, default) or allocation (the flight stack's, linearized at each trim)")
    p.add_argument("--drag", type=vector3(100.0, "drag", "X,Y,Z"), default=None, metavar="CX,CY,CZ",
                   help="parasitic drag N s^2/m^2 per body axis (default: the file's [aero])")
    p.add_argument("--attitude", type=choice(ATTITUDES, "attitude policy"), default="pitch",
                   help="the trims' policy: pitch (default) or level")
    p.add_argument("--sigma", type=number(0.0, 0.99, lo_open=True), default=0.1,
                   help="relative uncertainty sigma_c of every parameter (default 0.1, the paper's)")
    p.add_argument("--points", type=number(4, 200, integer=True), default=12,
                   help="log-spaced frequencies besides w = 0 (default 12; the peak is refined between them)")
    p.add_argument("--jobs", type=number(1, 256, integer=True), default=2, help="worker processes (default 2)")
    p.add_argument("--seed", type=number(0, 2 ** 32 - 1, integer=True), default=0,
                   help="seed of the lower-bound searches (default 0)")
    add_json(p, "every row")
    p.add_argument("--plot", type=output_file(".png"), metavar="FILE.png", help="also draw k against speed")
    p.set_defaults(func=cmd_analyze_envelope)


__all__ = ["cmd_analyze_envelope", "cmd_analyze_power", "cmd_analyze_trim", "power_table", "register", "speed_range"]
